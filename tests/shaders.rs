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

