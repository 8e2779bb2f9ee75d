//! Data movement: gather (three sources), embedding (f32 and f16 tables), nearest upsampling,
//! strided copy into a persistent state (in 32-byte words, vec4s or elements by alignment). All exact.

use crate::harness::*;
use attt2m::backend::{strides, Backend};
use attt2m::gpu::WeightDType;
use attt2m::reference::gather::{gather_index, GATHER_ZERO};
use attt2m::{Rng, Tensor};

fn run<B: Backend>(b: &mut B, a: &Tensor, bb: &Tensor, c: &Tensor, map: &[u32], table: &Tensor, ids: &[u32]) -> Vec<Tensor> {
    let (at, bt, ct) = (b.input(a), b.input(bb), b.input(c));
    let g = b.gather(&[&at, &bt, &ct], map, &[map.len()]);
    let tw = b.matrix("table", table).unwrap();
    let it = b.input_ids(ids);
    let e = b.embedding(&tw, &it, 1, ids.len() - 1);
    let x3 = b.reshape(&at, &[1, a.numel() / 4, 4]);
    let up = b.upsample(&x3, 2);
    let st = b.state("cache", &[2, 5, 4]).unwrap();
    b.copy_into(&x3, strides(0, 4, 0), &st, strides(4, 4, 20), 2, 3, 4);
    let sel = b.select(&st, strides(4, 4, 20), 2, 1, 4);
    let mut out = b.read(&[&g, &e, &up, &sel]).unwrap();
    out.extend(b.read(&[&st]).unwrap()); // states persist across passes
    out
}

/// `copy_into` of `cols`-wide rows of `x` `[2, 3, cols]` at `offset` into a `[2, 5, stride]` state.
fn strided_copy<B: Backend>(b: &mut B, x: &Tensor, cols: usize, offset: usize, stride: usize) -> B::T {
    let xt = b.input(x);
    let st = b.state("cache", &[2, 5, stride]).unwrap();
    b.copy_into(&xt, strides(0, cols, 3 * cols), &st, strides(offset, stride, 5 * stride), 2, 3, cols);
    st
}

#[test]
fn strided_copy_is_exact_at_every_alignment() {
    // (cols, dst offset, dst row stride, words): 32-byte words (8-aligned, where shaders have
    // 64-bit integers), vec4s (4-aligned) and single elements.
    // The wide rows take several runs per row, the last one short (runs shrink for small copies).
    let cases = [(8, 8, 16, 8), (24, 16, 40, 8), (16, 4, 20, 4), (12, 0, 12, 4), (7, 3, 11, 1), (8, 1, 9, 1), (1624, 8, 1632, 8), (812, 4, 820, 4), (403, 1, 405, 1)];
    for (i, &(cols, offset, stride, unit)) in cases.iter().enumerate() {
        let x = Rng::new(20 + i as u64).tensor(&[2, 3, cols], 1.0);
        let mut c = cpu();
        let st = strided_copy(&mut c, &x, cols, offset, stride);
        let want = c.read(&[&st]).unwrap().remove(0);
        let _g = lock();
        let mut g = gpu_backend(WeightDType::F32);
        let unit = if unit == 8 && !g.gpu.int64 { 4 } else { unit };
        let st = strided_copy(&mut g, &x, cols, offset, stride);
        let plan = g.describe_plan(&[&st]);
        assert!(plan.contains(&format!("copy x{unit} ")), "copy of {cols} at {offset}/{stride} should move {unit}-element words:\n{plan}");
        let got = g.read(&[&st]).unwrap().remove(0);
        assert_eq!(got, want, "copy of {cols} columns at {offset}, stride {stride}");
    }
}

#[test]
fn embedding_from_interleaved_tables() {
    // A table with whole 32-value rows is stored interleaved where the wide kernels run (70 rows:
    // one full 64-row group and a padded one), in a buffer or a texture; lookups must read the
    // same rows as row-major.
    let table = Rng::new(7).tensor(&[70, 64], 1.0);
    let ids = [0u32, 63, 64, 69, 8, 9, 17, 3];
    for dtype in [WeightDType::F32, WeightDType::F16] {
        let table = table.rounded_to_f16();
        let mut c = cpu();
        let (tw, it) = (c.matrix("table", &table).unwrap(), c.input_ids(&ids));
        let e = c.embedding(&tw, &it, 0, ids.len());
        let want = c.read(&[&e]).unwrap().remove(0);
        let _g = lock();
        for (interleave, texture) in [(false, false), (true, false), (true, true)] {
            let mut g = gpu_backend(dtype);
            g.interleave = interleave;
            g.textures = texture;
            let tw = g.matrix("table", &table).unwrap();
            assert_eq!(tw.interleaved, interleave && g.gpu.wide, "layout of the table");
            assert_eq!(tw.is_texture(), tw.interleaved && texture && g.gpu.textures, "store of the table");
            let it = g.input_ids(&ids);
            let e = g.embedding(&tw, &it, 0, ids.len());
            let got = g.read(&[&e]).unwrap().remove(0);
            assert_eq!(got, want, "embedding {dtype:?} interleaved={} texture={}", tw.interleaved, tw.is_texture());
        }
    }
}

#[test]
fn data_movement_is_exact() {
    let mut rng = Rng::new(5);
    let a = rng.tensor(&[12 * 4], 1.0);
    let bb = rng.tensor(&[7], 1.0);
    let c = rng.tensor(&[3], 1.0);
    let mut map: Vec<u32> = (0..101).map(|i| gather_index((i % 3) as u32, [rng.below(48), rng.below(7), rng.below(3)][i % 3])).collect();
    map[17] = GATHER_ZERO;
    for dtype in [WeightDType::F32, WeightDType::F16] {
        let table = rng.tensor(&[9, 13], 1.0);
        let table = table.rounded_to_f16();
        let ids = [3, 0, 8, 5, 5, 2];
        let want = run(&mut cpu(), &a, &bb, &c, &map, &table, &ids);
        let _g = lock();
        let got = run(&mut gpu_backend(dtype), &a, &bb, &c, &map, &table, &ids);
        for (i, name) in ["gather", "embedding", "upsample", "select", "state"].iter().enumerate() {
            assert_eq!(got[i], want[i], "{name} ({dtype:?})");
        }
    }
}

/// The roofline's FMA kernel (`shaders/fma_peak.wgsl`, `attt2m bench`) against its scalar twin:
/// 1 vec4, a prime count, a count past one workgroup; 0, 1, a prime and many iterations.
#[test]
fn fma_peak_matches_its_reference() {
    let gpu = gpu();
    let mut rng = Rng::new(41);
    for n in [1usize, 7, 131, 1000] {
        let x: Vec<f32> = (0..4 * n).map(|_| rng.range(-2.0, 2.0)).collect();
        for iters in [0usize, 1, 37, 600] {
            let (got, _) = attt2m::diag::roofline::run_fma(&gpu, &x, iters, 1).unwrap();
            let want = attt2m::reference::peak::fma_chains(&x, iters);
            let (g, w) = (Tensor::new(vec![4 * n], got).unwrap(), Tensor::new(vec![4 * n], want).unwrap());
            // Fused or not, a multiply-add rounds at most once more per step; the chains contract.
            assert_close(&format!("fma_peak n{n} iters{iters}"), &g, &w, 1e-5, 1e-5);
        }
    }
    assert!(attt2m::diag::roofline::run_fma(&gpu, &[1.0; 3], 1, 1).is_err(), "not whole vec4s");
}
