//! Every WGSL kernel variant `ops::all_kernels` lists parses and validates with naga (a generation's
//! compiled kernels are checked against that list in `tests/cli_generate.rs`), so a broken
//! shader fails here rather than on a user's device.

use attt2m::gpu::shaders::{expand, SNIPPETS, SOURCES};
use attt2m::ops::all_kernels;

#[test]
fn every_kernel_variant_validates() {
    let kernels = all_kernels();
    for k in &kernels {
        let src = expand(k);
        let module = naga::front::wgsl::parse_str(&src).unwrap_or_else(|e| panic!("{k:?} does not parse:\n{}", e.emit_to_string(&src)));
        let mut v = naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all());
        v.validate(&module).unwrap_or_else(|e| panic!("{k:?} does not validate: {e:?}"));
        assert!(module.entry_points.iter().any(|e| e.name == k.entry), "{k:?}: no entry point `{}`", k.entry);
    }
    // Every shader file is used by at least one variant (snippets are included by the others).
    for (stem, _) in SOURCES {
        assert!(SNIPPETS.contains(stem) || kernels.iter().any(|k| k.shader == *stem), "shaders/{stem}.wgsl is never dispatched");
    }
    // And every file in shaders/ is registered.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("shaders");
    for e in std::fs::read_dir(dir).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        let stem = name.trim_end_matches(".wgsl");
        assert!(SOURCES.iter().any(|(s, _)| *s == stem), "shaders/{name} is not registered in gpu::shaders::SOURCES");
    }
}

#[test]
fn tile_constants_are_read_from_the_shaders() {
    use attt2m::gpu::shaders::const_u32;
    assert_eq!(const_u32("common", "WG"), attt2m::gpu::WG);
    assert!(const_u32("matmul", "MM_TM") >= 1 && const_u32("matmul", "MM_TN") == 4);
    assert!(const_u32("gemv", "GEMV_MAX_M") >= 1);
}


/// A fresh directory holding every embedded shader, as a kernel developer's `ATTT2M_SHADER_DIR`.
fn shader_copy(name: &str) -> std::path::PathBuf {
    let d = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("shader-dir-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    for (stem, src) in SOURCES {
        std::fs::write(d.join(format!("{stem}.wgsl")), src).unwrap();
    }
    d
}

#[test]
fn a_shader_dir_is_read_whole_or_refused() {
    use attt2m::gpu::shaders::read_shader_dir;
    let dir = shader_copy("lib");
    let edited = "// edited\n".to_string() + SOURCES.iter().find(|(s, _)| *s == "softmax").unwrap().1;
    std::fs::write(dir.join("softmax.wgsl"), &edited).unwrap();
    let files = read_shader_dir(&dir).unwrap();
    assert_eq!(files.len(), SOURCES.len());
    assert_eq!(files.iter().find(|(s, _)| *s == "softmax").unwrap().1, edited, "the directory's copy, not the embedded one");
    // Missing, a directory in the file's place, not UTF-8: each an error naming the file, never
    // the embedded copy in its stead.
    let path = dir.join("softmax.wgsl");
    type Spoil = fn(&std::path::Path);
    let spoils: [(&str, Spoil); 3] = [
        ("missing", |p| std::fs::remove_file(p).unwrap()),
        ("a directory", |p| std::fs::create_dir(p).unwrap()),
        ("not UTF-8", |p| {
            std::fs::remove_dir(p).unwrap();
            std::fs::write(p, [0xff, 0xfe, 0x00]).unwrap()
        }),
    ];
    for (what, spoil) in spoils {
        spoil(&path);
        let err = read_shader_dir(&dir).expect_err(what).to_string();
        assert!(err.contains(&path.display().to_string()), "{what}: the error should name {}: {err}", path.display());
    }
}

/// Every kernel variant fits `attt2m::gpu::required_limits()` (what an application's device must
/// allow, `Gpu::from_device`): storage buffers and textures per kernel, workgroup size and
/// workgroup memory, read from naga's module of each expansion.
#[test]
fn every_kernel_fits_the_required_limits() {
    let need = attt2m::gpu::required_limits();
    let mut most = (0u32, 0u32, 0u32, 0u32);
    for k in all_kernels() {
        let src = expand(&k);
        let module = naga::front::wgsl::parse_str(&src).unwrap();
        let (mut buffers, mut textures, mut shared) = (0u32, 0u32, 0u32);
        for (_, g) in module.global_variables.iter() {
            match g.space {
                naga::AddressSpace::Storage { .. } => buffers += 1,
                naga::AddressSpace::WorkGroup => {
                    let mut layouter = naga::proc::Layouter::default();
                    layouter.update(module.to_ctx()).unwrap();
                    shared += layouter[g.ty].size;
                }
                naga::AddressSpace::Handle => {
                    if matches!(module.types[g.ty].inner, naga::TypeInner::Image { class: naga::ImageClass::Storage { .. }, .. }) {
                        textures += 1;
                    }
                }
                _ => {}
            }
        }
        let ep = module.entry_points.iter().find(|e| e.name == k.entry).unwrap();
        let invocations = ep.workgroup_size.iter().product::<u32>();
        most = (most.0.max(buffers), most.1.max(textures), most.2.max(invocations), most.3.max(shared));
        assert!(buffers <= need.max_storage_buffers_per_shader_stage, "{k:?}: {buffers} storage buffers");
        assert!(textures <= need.max_storage_textures_per_shader_stage, "{k:?}: {textures} storage textures");
        assert!(invocations <= need.max_compute_invocations_per_workgroup && ep.workgroup_size[0] <= need.max_compute_workgroup_size_x, "{k:?}: workgroup {:?}", ep.workgroup_size);
        assert!(shared <= need.max_compute_workgroup_storage_size, "{k:?}: {shared} bytes of workgroup memory");
    }
    // The limits are what the kernels use, not far above it.
    let stated = (need.max_storage_buffers_per_shader_stage, need.max_storage_textures_per_shader_stage, need.max_compute_invocations_per_workgroup, need.max_compute_workgroup_storage_size);
    assert_eq!(most, stated, "the most any kernel uses (buffers, textures, invocations, workgroup bytes)");
}

/// Every typed uniform (`attt2m::ops::uniforms`) against naga's reflection of the WGSL `Params`
/// of every registered variant of its shaders: the same member names at the same offsets, the
/// same size. A field added, dropped, renamed or reordered on either side fails here.
#[test]
fn typed_uniforms_match_the_wgsl_params() {
    let registered = attt2m::ops::uniforms::registered();
    let mut checked = std::collections::HashSet::new();
    for k in attt2m::ops::all_kernels() {
        let Some((_, fields, size)) = registered.iter().find(|(s, _, _)| *s == k.shader) else { continue };
        let module = naga::front::wgsl::parse_str(&expand(&k)).unwrap();
        let p = module.global_variables.iter().find(|(_, g)| g.space == naga::AddressSpace::Uniform).unwrap_or_else(|| panic!("{k:?} has no uniform block")).1;
        let naga::TypeInner::Struct { members, span } = &module.types[p.ty].inner else { panic!("{k:?}: the uniform is not a struct") };
        let wgsl: Vec<(String, usize)> = members.iter().map(|m| (m.name.clone().unwrap_or_default(), m.offset as usize)).collect();
        let rust: Vec<(String, usize)> = fields.iter().map(|(n, o)| (n.to_string(), *o)).collect();
        assert_eq!(rust, wgsl, "{k:?}: the Rust uniform's fields differ from the WGSL Params");
        assert_eq!(*size, *span as usize, "{k:?}: sizes differ");
        checked.insert(k.shader);
    }
    for (s, _, _) in &registered {
        assert!(checked.contains(s), "{s}: registered with a uniform but no kernel of it is");
    }
}
