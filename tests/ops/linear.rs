//! Linear: matmul (4x4 register tiles, and 8 x 2·LANES subgroup tiles where subgroups have a fixed width) and GEMV paths
//! (row-streaming, cooperative with coalesced reads, subgroup, subgroup with 32-byte weight words),
//! f32 and f16 weights, bias, fused
//! activations, input ReLU and residual. Tolerance f32: atol 1e-5 + rtol 1e-4 (scaled by sqrt k);
//! f16 storage: the reference uses the same f16-rounded weights, so f32 tolerances still hold.

use crate::harness::*;
use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::ops::{Act, LinearOpts};
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, x: &Tensor, w: &Tensor, bias: Option<&Tensor>, opts: LinearOpts, res: Option<&Tensor>) -> Tensor {
    let wt = b.matrix("w", w).unwrap();
    let bt = bias.map(|t| b.constant("b", t).unwrap());
    let xt = b.input(x);
    let rt = res.map(|r| b.input(r));
    let y = b.linear(&xt, &wt, bt.as_ref(), opts, rt.as_ref());
    b.read(&[&y]).unwrap().remove(0)
}


#[allow(clippy::too_many_arguments)] // one case: shape, dtype, epilogue and seed
fn check(m: usize, k: usize, n: usize, dtype: WeightDType, opts: LinearOpts, with_bias: bool, with_res: bool, seed: u64) {
    let mut rng = Rng::new(seed);
    let x = rng.tensor(&[m, k], 1.0);
    let mut w = rng.tensor(&[n, k], 1.0 / (k as f32).sqrt());
    if dtype == WeightDType::F16 {
        w = w.rounded_to_f16();
    }
    let bias = with_bias.then(|| rng.tensor(&[n], 0.5));
    let res = with_res.then(|| rng.tensor(&[m, n], 1.0));
    let want = run(&mut cpu(), &x, &w, bias.as_ref(), opts, res.as_ref());
    let _g = lock();
    // Every kernel family the adapter runs (portable and subgroup tiles, 32- and 64-bit f16 loads).
    for (variant, mut b) in gpu_variants(dtype, true, true) {
        let got = run(&mut b, &x, &w, bias.as_ref(), opts, res.as_ref());
        let what = format!("linear {m}x{k}->{n} {dtype:?} {opts:?} bias={with_bias} res={with_res} {variant}");
        assert_close(&what, &got, &want, 1e-5 * (k as f32).sqrt(), 1e-4);
    }
}

#[test]
fn odd_shapes_all_variants() {
    let shapes = [(1, 1, 1), (1, 7, 32), (3, 5, 2), (5, 13, 7), (7, 12, 31), (9, 17, 5), (13, 64, 33), (2, 3, 130), (31, 131, 67), (8, 16, 16), (17, 29, 47), (1, 131, 67), (1, 64, 200)];
    let acts = [Act::None, Act::Relu, Act::Gelu, Act::QuickGelu];
    for (i, &(m, k, n)) in shapes.iter().enumerate() {
        for dtype in [WeightDType::F32, WeightDType::F16] {
            let opts = LinearOpts { act: acts[i % 4], x_relu: i % 3 == 0 };
            check(m, k, n, dtype, opts, i % 2 == 0, i % 3 != 1, i as u64);
        }
    }
}

#[test]
fn model_sizes() {
    // CLIP MLP (77x512->2048), decode GEMV (1x1024->4096), a prefix of the global transformer (51x1024->1024).
    check(77, 512, 2048, WeightDType::F32, LinearOpts { act: Act::QuickGelu, x_relu: false }, true, false, 11);
    check(1, 1024, 4096, WeightDType::F16, LinearOpts { act: Act::Gelu, x_relu: false }, true, false, 12);
    check(51, 1024, 1024, WeightDType::F32, LinearOpts::default(), true, true, 13);
    check(8, 4096, 1024, WeightDType::F16, LinearOpts::default(), true, true, 14);
}

#[test]
fn decode_gemv_shapes() {
    // One row (a decode step): k a multiple of 32 takes gemv_wide where it runs (a multiple of 64:
    // its X8 form), including n of 1, primes and non-multiples of its 8 columns per lane and 64 per
    // workgroup; k = 48 and 100 fall back to gemv_sg.
    let shapes = [(32, 1), (32, 9), (96, 13), (160, 67), (224, 130), (512, 61), (48, 5), (100, 33), (4096, 37)];
    let acts = [Act::None, Act::Relu, Act::Gelu, Act::QuickGelu];
    for (i, &(k, n)) in shapes.iter().enumerate() {
        for dtype in [WeightDType::F32, WeightDType::F16] {
            let opts = LinearOpts { act: acts[i % 4], x_relu: i % 3 == 0 };
            check(1, k, n, dtype, opts, i % 2 == 0, i % 3 != 1, 100 + i as u64);
        }
    }
}

#[test]
fn multi_row_gemv_shapes() {
    // 2 to 4 rows (a small batch's decode step): the wide GEMV's passes of 2 and 4 rows (3 rows: a
    // pass of 4 with one row computed and never stored), both input forms (k a multiple of 32 or
    // of 64), n of 1, primes and non-multiples of 8 columns per lane; and 5 rows, the tiles.
    let shapes = [(2, 32, 1), (3, 64, 9), (4, 96, 13), (2, 160, 67), (3, 224, 130), (4, 512, 61), (2, 48, 5), (5, 64, 33), (4, 1024, 37)];
    let acts = [Act::None, Act::Relu, Act::Gelu, Act::QuickGelu];
    for (i, &(m, k, n)) in shapes.iter().enumerate() {
        for dtype in [WeightDType::F32, WeightDType::F16] {
            let opts = LinearOpts { act: acts[i % 4], x_relu: i % 3 == 0 };
            check(m, k, n, dtype, opts, i % 2 == 1, i % 3 != 2, 200 + i as u64);
        }
    }
}

#[test]
fn a_row_of_a_small_batch_is_the_row_alone_bit_for_bit() {
    // What makes a server's batched request the bytes of the same request alone: each row's sums
    // in the wide GEMV's passes of 2 and 4 rows are those of its one-row pass.
    let mut b = gpu_backend(WeightDType::F16);
    let mut rng = Rng::new(77);
    let (k, n) = (1024, 200);
    let w = b.matrix("w", &rng.tensor(&[n, k], 0.03).rounded_to_f16()).unwrap();
    let bias = b.constant("b", &rng.tensor(&[n], 0.5)).unwrap();
    for m in 2..=4 {
        let x = rng.tensor(&[m, k], 1.0);
        let xt = b.input(&x);
        let y = b.linear(&xt, &w, Some(&bias), LinearOpts { act: Act::Gelu, x_relu: false }, None);
        let plan = b.describe_plan(&[&y]);
        let all = b.read(&[&y]).unwrap().remove(0);
        for r in 0..m {
            let xr = b.input(&Tensor::new(vec![1, k], x.data[r * k..(r + 1) * k].to_vec()).unwrap());
            let yr = b.linear(&xr, &w, Some(&bias), LinearOpts { act: Act::Gelu, x_relu: false }, None);
            let one = b.read(&[&yr]).unwrap().remove(0);
            assert!(one.data.iter().zip(&all.data[r * n..(r + 1) * n]).all(|(a, c)| a.to_bits() == c.to_bits()), "row {r} of {m} differs from the row alone:\n{plan}");
        }
        if lavapipe_on_vulkan(&b) && b.gpu.wide && std::env::var_os("ATTT2M_ADAPTER_PROFILE").is_none() {
            assert!(plan.contains(&format!("gemv_wide {m}x{k}->{n}")), "{m} rows did not take the wide GEMV:\n{plan}");
        }
    }
}

#[test]
fn strided_input_views() {
    // linear_into with input views that are not 4-aligned (offset 3, row stride 70) or 4- but not
    // 8-aligned (offset 4, row stride 68): the interleaved weights' kernels (in a buffer or a
    // texture) need aligned rows (the matmuls 8-aligned; the GEMV takes its X4 form then), so the
    // launcher copies the input first; row-major weights take the unaligned loaders.
    use attt2m::gpu::Graph;
    use attt2m::ops::linear::{linear_into, LinearKernel, RowViews};
    let (m, k, n) = (3, 64, 70);
    let gpu = gpu();
    for (offset, xs) in [(3, 70), (4, 68)] {
        let mut rng = Rng::new(9);
        let xbig = rng.tensor(&[m * xs + offset], 1.0);
        let w = rng.tensor(&[n, k], 0.1).rounded_to_f16();
        let x = Tensor::new(vec![m, k], (0..m).flat_map(|r| xbig.data[offset + r * xs..offset + r * xs + k].to_vec()).collect()).unwrap();
        let want = run(&mut cpu(), &x, &w, None, LinearOpts::default(), None);
        let _g = lock();
        for (interleaved, texture) in [(false, false), (true, false), (true, true)] {
            for rows in [1, m] {
                if (interleaved && !gpu.wide) || (texture && !gpu.textures) {
                    continue;
                }
                let wt = match (interleaved, texture) {
                    (false, _) => gpu.weight("w", &w.data, n, k, WeightDType::F16),
                    (true, false) => gpu.weight_interleaved("w", &w.data, n, k, WeightDType::F16),
                    (true, true) => gpu.weight_texture("w", &w.data, n, k, WeightDType::F16),
                }
                .unwrap();
                let mut g = Graph::for_gpu(&gpu);
                let xt = g.input_f32("x", &[xbig.numel()], &xbig.data);
                let out = g.temp("y", &[rows, n]);
                let views = RowViews { x_offset: offset, x_stride: xs, ..Default::default() };
                linear_into(&mut g, &xt, rows, &wt, None, LinearOpts::default(), None, &out, None, views, LinearKernel::Auto);
                let got = Tensor::new(vec![rows, n], g.run_f32(&gpu, &[&out]).unwrap().remove(0)).unwrap();
                let want = Tensor::new(vec![rows, n], want.data[..rows * n].to_vec()).unwrap();
                let what = format!("input at {offset}, stride {xs}, {rows} rows, interleaved={interleaved}, texture={texture}");
                assert_close(&what, &got, &want, 1e-5 * (k as f32).sqrt(), 1e-4);
            }
        }
    }
}

/// `linear_split` of `x` `[batch, rows, k]` into a `[batch, 7, stride]` state at row `pos`.
fn split_run<B: Backend>(b: &mut B, x: &Tensor, w: &Tensor, bias: &Tensor, split: usize, pos: usize, stride: usize) -> Vec<Tensor> {
    let (batch, n) = (x.shape[0], w.shape[0]);
    let (wt, bt, xt) = (b.matrix("w", w).unwrap(), b.constant("b", bias).unwrap(), b.input(x));
    let st = b.state("cache", &[batch, 7, stride]).unwrap();
    let at = attt2m::backend::strides(pos * stride + 1, stride, 7 * stride);
    assert!(1 + n - split <= stride);
    let q = b.linear_split(&xt, &wt, Some(&bt), LinearOpts { act: Act::Gelu, x_relu: false }, split, &st, at);
    let mut out = b.read(&[&q]).unwrap();
    out.extend(b.read(&[&st]).unwrap());
    out
}

#[test]
fn split_output_into_a_cache() {
    // A fused projection's columns split.. written straight into a state at a position, the rest
    // returned: one row (the GEMVs), several rows and batch entries (the matmuls), k that does and
    // does not fit the wide kernels, f32 and f16.
    for (i, &(batch, rows, k, n, split)) in [(1, 1, 64, 96, 32), (2, 1, 64, 96, 32), (1, 5, 64, 30, 11), (2, 3, 13, 17, 5), (1, 1, 512, 1536, 512)].iter().enumerate() {
        for dtype in [WeightDType::F32, WeightDType::F16] {
            let mut rng = Rng::new(40 + i as u64);
            let x = rng.tensor(&[batch, rows, k], 1.0);
            let w = rng.tensor(&[n, k], 1.0 / (k as f32).sqrt()).rounded_to_f16();
            let bias = rng.tensor(&[n], 0.5);
            let (pos, stride) = (7 - rows, n - split + 3);
            let want = split_run(&mut cpu(), &x, &w, &bias, split, pos, stride);
            let _g = lock();
            for (variant, mut b) in gpu_variants(dtype, true, true) {
                let got = split_run(&mut b, &x, &w, &bias, split, pos, stride);
                for (j, what) in ["returned columns", "cache"].iter().enumerate() {
                    let label = format!("split {batch}x{rows}x{k}->{n} at {split} {dtype:?} {what} {variant}");
                    assert_close(&label, &got[j], &want[j], 1e-5 * (k as f32).sqrt(), 1e-4);
                }
            }
        }
    }
}

#[test]
fn lavapipe_takes_the_wide_gemv() {
    // gemv_wide on texture weights is what CI's device runs for decode steps; make sure it is not
    // silently skipped.
    let mut b = gpu_backend(WeightDType::F16);
    if lavapipe_on_vulkan(&b) && std::env::var_os("ATTT2M_WIDE").is_none() {
        assert!(b.gpu.wide, "lavapipe should get the wide GEMV (fixed-width subgroups and 64-bit integers)");
        let mut rng = Rng::new(5);
        let w = b.matrix("w", &rng.tensor(&[64, 1024], 0.03)).unwrap();
        let x = b.input(&rng.tensor(&[1, 1024], 1.0));
        let y = b.linear(&x, &w, None, LinearOpts::default(), None);
        let plan = b.describe_plan(&[&y]);
        assert!(plan.contains("gemv_wide 1x1024->64"), "decode GEMV did not take gemv_wide:\n{plan}");
        // ... reading its weights from a texture, llvmpipe's fastest load path.
        if std::env::var_os("ATTT2M_TEXTURES").is_none() && std::env::var_os("ATTT2M_INTERLEAVE").is_none() {
            assert!(b.gpu.textures && w.is_texture(), "llvmpipe should keep interleaved weights in textures");
            assert!(plan.contains("texture["), "the GEMV should bind the weight texture:\n{plan}");
        }
    }
}

/// Mesa's lavapipe (llvmpipe through Vulkan; through GL it has no subgroups).
fn lavapipe_on_vulkan(b: &attt2m::backend::GpuBackend) -> bool {
    b.gpu.info.name.contains("llvmpipe") && b.gpu.info.backend == wgpu::Backend::Vulkan
}

#[test]
fn subgroup_kernels_follow_the_adapters_subgroup_size() {
    // An adapter with subgroups of one fixed width the kernels are built for gets the subgroup
    // family at the width it executes (the probe's; where that differs from its report, the note
    // says so); one whose width varies (or that has no subgroups, wgpu's GL backend) gets none.
    // lavapipe executes its SIMD width up to 16 lanes (LP_NATIVE_VECTOR_WIDTH=128/256/512: 4, 8,
    // 16) and 16 at 1024/2048 bits, where it reports 32/64.
    let b = gpu_backend(WeightDType::F32);
    let (min, max) = (b.gpu.info.subgroup_min_size, b.gpu.info.subgroup_max_size);
    let fixed = b.gpu.subgroup_ops && min == max && attt2m::gpu::shaders::LANE_WIDTHS.contains(&min) && std::env::var_os("ATTT2M_SUBGROUPS").is_none();
    match &b.gpu.lanes_note {
        None => assert_eq!(b.gpu.lanes, if fixed { min } else { 0 }, "subgroup width {min}..{max}"),
        Some(note) => assert!(fixed && note.contains(&format!("reports subgroups of {min} lanes")) && (b.gpu.lanes == 0 || note.contains(&format!("executes {}", b.gpu.lanes))), "{note}"),
    }
    if lavapipe_on_vulkan(&b) {
        // The subgroup variants are what CI's device runs; make sure they are not silently skipped.
        assert!(b.gpu.lanes != 0, "lavapipe should report fixed-width subgroups (subgroup feature missing?)");
        let width: u32 = b.gpu.info.name.split('(').nth(1).and_then(|s| s.split(", ").nth(1)).and_then(|s| s.split(' ').next()).and_then(|s| s.parse().ok()).expect("llvmpipe names its SIMD width");
        assert_eq!(b.gpu.lanes, (width / 32).min(16), "llvmpipe at {width} bits executes {} lanes", (width / 32).min(16));
        assert_eq!(b.gpu.lanes_note.is_some(), width > 512, "the probe sees the report differ exactly above 512 bits: {:?}", b.gpu.lanes_note);
        assert!(b.gpu.int64, "llvmpipe should have 64-bit shader integers");
        // A CPU device: the row-streaming kernels, not the coalesced ones, are its default.
        assert!(!b.gpu.coalesced || std::env::var_os("ATTT2M_COALESCED").is_some(), "llvmpipe should not default to the coalesced family");
    }
}

/// Three chained linears in one pass: `x [m, 64] -> 96 (ReLU) -> 40`, then `x -> 32` again, so
/// that matmuls of different input sizes take turns with the device's input texture.
fn chain<B: Backend>(b: &mut B, x: &Tensor, w1: &Tensor, w2: &Tensor, w3: &Tensor) -> (Tensor, Tensor) {
    let (w1t, w2t, w3t) = (b.matrix("w1", w1).unwrap(), b.matrix("w2", w2).unwrap(), b.matrix("w3", w3).unwrap());
    let xt = b.input(x);
    let h = b.linear(&xt, &w1t, None, LinearOpts { act: Act::Relu, x_relu: false }, None);
    let y = b.linear(&h, &w2t, None, LinearOpts::default(), None);
    let z = b.linear(&xt, &w3t, None, LinearOpts::default(), None);
    let mut r = b.read(&[&y, &z]).unwrap();
    let z = r.pop().unwrap();
    (r.pop().unwrap(), z)
}

#[test]
fn matmuls_share_the_input_texture() {
    // Where weights are textures (llvmpipe), a matmul copies its input rows into the device's
    // input texture and reads them from there; every matmul of a pass uses the same texture (from
    // 5 rows: fewer take the wide GEMV).
    let mut rng = Rng::new(21);
    let (w1, w2, w3) = (rng.tensor(&[96, 64], 0.1).rounded_to_f16(), rng.tensor(&[40, 96], 0.1).rounded_to_f16(), rng.tensor(&[32, 64], 0.1).rounded_to_f16());
    for m in [5, 6, 37] {
        let x = rng.tensor(&[m, 64], 1.0);
        let (want_y, want_z) = chain(&mut cpu(), &x, &w1, &w2, &w3);
        let _g = lock();
        let mut b = gpu_backend(WeightDType::F16);
        if b.gpu.textures {
            // The plan, recorded separately: three copies into the input texture.
            let mut p = gpu_backend(WeightDType::F16);
            let (w1t, xt) = (p.matrix("w1", &w1).unwrap(), p.input(&x));
            let h = p.linear(&xt, &w1t, None, LinearOpts::default(), None);
            let plan = p.describe_plan(&[&h]);
            assert!(plan.contains("copy to texture") && plan.contains("input texture 0["), "matmul on texture weights:\n{plan}");
        }
        let (y, z) = chain(&mut b, &x, &w1, &w2, &w3);
        assert_close(&format!("chained linears, {m} rows"), &y, &want_y, 1e-4, 1e-4);
        assert_close(&format!("second input, {m} rows"), &z, &want_z, 1e-4, 1e-4);
    }
}
