//! Binding ranges (`gpu/bounds.rs`): every launcher refuses a spec that reaches past a bound
//! buffer (too small a buffer, an offset or stride that runs off its end) with an error naming the
//! op, the binding and the sizes, and nothing of that pass runs; the next pass runs as usual. Only
//! kernels whose launchers check every range run without wgpu's bounds checks by default (not the
//! gather, whose map is checked on the host but read from device memory, nor the per-query
//! attention, which is faster checked).

use crate::harness::*;
use attt2m::backend::{strides, Backend, GpuBackend};
use attt2m::gpu::{BoundsChecks, GTensor, Graph, WeightDType};
use attt2m::ops::{Act, AttnSpec, ConvOpts, ConvSpec, LinearOpts, MaskKind, RowDraw, SampleSpec};
use attt2m::{Rng, Tensor};

/// Records with `f` on `b` and reads what it returns: the read must fail naming `op` and
/// `binding`, with no pass prepared or reused (nothing submitted); then a small pass on the same
/// backend still runs.
fn refused<F>(what: &str, b: &mut GpuBackend, op: &str, binding: &str, f: F)
where
    F: FnOnce(&mut GpuBackend) -> Vec<<GpuBackend as Backend>::T>,
{
    let before = b.gpu.pass_cache_stats();
    let outs = f(b);
    let refs: Vec<_> = outs.iter().collect();
    let err = b.read(&refs).expect_err(&format!("{what}: an out-of-range spec ran")).to_string();
    assert!(err.contains(op) && err.contains(&format!("binding `{binding}`")) && err.contains("bytes"), "{what}: the error should name `{op}` and binding `{binding}`: {err}");
    let after = b.gpu.pass_cache_stats();
    assert_eq!((before.prepared, before.reused), (after.prepared, after.reused), "{what}: a refused pass must submit nothing");
    let x = b.input(&Tensor::new(vec![1, 3], vec![1.0, -2.0, 3.0]).unwrap());
    let y = b.activation(&x, Act::Relu);
    assert_eq!(b.read(&[&y]).unwrap()[0].data, vec![1.0, 0.0, 3.0], "{what}: the next pass");
}

/// As [`refused`] for a refusal of the spec itself (no binding involved): the error names `op`
/// and says `why`.
fn spec_refused<F>(what: &str, b: &mut GpuBackend, op: &str, why: &str, f: F)
where
    F: FnOnce(&mut GpuBackend) -> Vec<<GpuBackend as Backend>::T>,
{
    let outs = f(b);
    let refs: Vec<_> = outs.iter().collect();
    let err = b.read(&refs).expect_err(&format!("{what}: a bad spec ran")).to_string();
    assert!(err.contains(op) && err.contains(why), "{what}: the error should name `{op}` and say `{why}`: {err}");
}

#[test]
fn linear_refuses_short_operands() {
    let mut rng = Rng::new(1);
    let (w, bias, short) = (rng.tensor(&[96, 64], 0.1), rng.tensor(&[96], 0.1), rng.tensor(&[90], 0.1));
    let _g = lock();
    // Every kernel family and weight store: the GEMV (one row) and the matmuls (five).
    for (variant, mut b) in gpu_variants(WeightDType::F16, true, true) {
        for m in [1, 5] {
            let x = rng.tensor(&[m, 64], 1.0);
            let what = format!("{variant}, {m} rows");
            let wt = b.matrix("w", &w).unwrap();
            refused(&format!("{what}: bias of 90 for 96 columns"), &mut b, "linear", "bias", |b| {
                let (xt, bt) = (b.input(&x), b.constant("b", &short).unwrap());
                vec![b.linear(&xt, &wt, Some(&bt), LinearOpts::default(), None)]
            });
            refused(&format!("{what}: residual of 90 columns"), &mut b, "linear", "residual", |b| {
                let (xt, bt) = (b.input(&x), b.constant("b", &bias).unwrap());
                let rt = b.input(&rng.tensor(&[m, 90], 1.0));
                vec![b.linear(&xt, &wt, Some(&bt), LinearOpts::default(), Some(&rt))]
            });
            // A weight claiming more rows than its store holds (past a texture's padding too).
            let mut lie = wt.clone();
            lie.rows = 96 * 40;
            refused(&format!("{what}: weight of 3840 rows in a 96-row store"), &mut b, "linear", "w", |b| {
                let xt = b.input(&x);
                vec![b.linear(&xt, &lie, None, LinearOpts::default(), None)]
            });
        }
    }
}

#[test]
fn linear_split_refuses_a_destination_past_its_state() {
    let mut rng = Rng::new(2);
    let (w, x) = (rng.tensor(&[96, 64], 0.1), rng.tensor(&[2, 3, 64], 1.0));
    let _g = lock();
    for (variant, mut b) in gpu_variants(WeightDType::F32, true, true) {
        let wt = b.matrix("w", &w).unwrap();
        // 64 split columns of 3 rows into a [2, 7, 64] state from row 5: rows 5..8 of 7.
        refused(&format!("{variant}: split rows 5..8 of 7"), &mut b, "linear", "out2", |b| {
            let (xt, st) = (b.input(&x), b.state("cache", &[2, 7, 64]).unwrap());
            vec![b.linear_split(&xt, &wt, None, LinearOpts::default(), 32, &st, strides(5 * 64, 64, 7 * 64)), st]
        });
    }
}

#[test]
fn linear_into_refuses_an_input_view_past_its_tensor() {
    use attt2m::ops::linear::{linear_into, LinearKernel, RowViews};
    let gpu = gpu();
    let mut rng = Rng::new(3);
    let w = gpu.weight("w", &rng.tensor(&[70, 64], 0.1).data, 70, 64, WeightDType::F32).unwrap();
    let _g = lock();
    for (offset, stride) in [(8, 72), (3, 70)] {
        for rows in [1, 3] {
            let mut g = Graph::for_gpu(&gpu);
            // One element short of the last row's end.
            let end = offset + (rows - 1) * stride + 64;
            let x = g.input_f32("x", &[end - 1], &vec![0.0; end - 1]);
            let out = g.temp("y", &[rows, 70]);
            let views = RowViews { x_offset: offset, x_stride: stride, ..Default::default() };
            linear_into(&mut g, &x, rows, &w, None, LinearOpts::default(), None, &out, None, views, LinearKernel::Auto);
            let why = g.refusal().unwrap_or_else(|| panic!("{rows} rows at {offset}/{stride} over {} elements recorded", end - 1)).to_string();
            assert!(why.starts_with("linear") && why.contains("binding `x`") && why.contains(&format!("needs {} bytes", end * 4)), "{why}");
            let err = g.run(&gpu, &[&out]).unwrap_err().to_string();
            assert!(err.contains("binding `x`"), "{err}");
        }
    }
}

#[test]
fn conv1d_refuses_short_operands() {
    let mut rng = Rng::new(4);
    let (x, w) = (rng.tensor(&[2, 9, 16], 1.0), rng.tensor(&[12, 16, 3], 0.1));
    let spec = ConvSpec { ksize: 3, stride: 1, pad: 1, dil: 1, up: 1 };
    let _g = lock();
    for (variant, mut b) in gpu_variants(WeightDType::F32, true, true) {
        let wt = b.conv_weight("w", &w).unwrap();
        refused(&format!("{variant}: bias of 11 for 12 channels"), &mut b, "conv1d", "bias", |b| {
            let (xt, bt) = (b.input(&x), b.constant("b", &rng.tensor(&[11], 0.1)).unwrap());
            vec![b.conv1d(&xt, &wt, &bt, spec, ConvOpts::default(), None)]
        });
        refused(&format!("{variant}: residual of 8 steps for 9"), &mut b, "conv1d", "residual", |b| {
            let (xt, bt) = (b.input(&x), b.constant("b", &rng.tensor(&[12], 0.1)).unwrap());
            let rt = b.input(&rng.tensor(&[2, 9, 12], 1.0));
            let short = b.select(&rt, strides(0, 8 * 12, 8 * 12), 2, 1, 8 * 12);
            let short = b.reshape(&short, &[2, 8, 12]);
            vec![b.conv1d(&xt, &wt, &bt, spec, ConvOpts::default(), Some(&short))]
        });
        spec_refused(&format!("{variant}: no taps"), &mut b, "conv1d", "taps", |b| {
            let (xt, bt) = (b.input(&x), b.constant("b", &rng.tensor(&[12], 0.1)).unwrap());
            vec![b.conv1d(&xt, &wt, &bt, ConvSpec { ksize: 0, ..spec }, ConvOpts::default(), None)]
        });
    }
}

#[test]
fn layernorm_refuses_short_parameters() {
    let mut rng = Rng::new(5);
    let x = rng.tensor(&[3, 64], 1.0);
    let _g = lock();
    for (variant, mut b) in gpu_variants(WeightDType::F32, true, false) {
        refused(&format!("{variant}: gamma of 60 for 64 channels"), &mut b, "layernorm", "gamma", |b| {
            let (xt, gt, bt) = (b.input(&x), b.constant("g", &rng.tensor(&[60], 1.0)).unwrap(), b.constant("b", &rng.tensor(&[64], 1.0)).unwrap());
            vec![b.layernorm(&xt, &gt, &bt, 1e-5)]
        });
        refused(&format!("{variant}: beta of 32"), &mut b, "layernorm", "beta", |b| {
            let (xt, gt, bt) = (b.input(&x), b.constant("g", &rng.tensor(&[64], 1.0)).unwrap(), b.constant("b", &rng.tensor(&[32], 1.0)).unwrap());
            vec![b.layernorm(&xt, &gt, &bt, 1e-5)]
        });
    }
}

#[test]
fn attention_refuses_views_past_their_tensors() {
    // A [batch 2, 10 rows, K|V] tensor read as 12 keys, or values from an offset past the heads.
    let (heads, hd) = (4, 64);
    let c = heads * hd;
    let mut rng = Rng::new(6);
    let (q, kv) = (rng.tensor(&[2, 1, c], 1.0), rng.tensor(&[2, 10, 2 * c], 1.0));
    let _g = lock();
    let families = if gpu_backend(WeightDType::F32).gpu.lanes != 0 { vec![attt2m::gpu::KernelFamily::Portable, attt2m::gpu::KernelFamily::Subgroup] } else { vec![attt2m::gpu::KernelFamily::Portable] };
    for family in families {
        for q_len in [1, 3] {
            let mut b = gpu_backend(WeightDType::F32);
            b.use_kernel_family(family);
            let q = rng.tensor(&[2, q_len, c], 1.0);
            let spec = |kv_len| AttnSpec { batch: 2, q_len, kv_len, heads, head_dim: hd, scale: 0.125, mask: MaskKind::Causal, q_pos0: 5 };
            let kvs = |off| strides(off, 2 * c, 10 * 2 * c);
            let what = format!("{} family, {q_len} queries", family.label());
            refused(&format!("{what}: 12 keys of 10"), &mut b, "attention", "k", |b| {
                let (qt, kt) = (b.input(&q), b.input(&kv));
                vec![b.attention((&qt, strides(0, c, q_len * c)), (&kt, kvs(0)), (&kt, kvs(c)), &spec(12), None)]
            });
            refused(&format!("{what}: values from column 2c"), &mut b, "attention", "v", |b| {
                let (qt, kt) = (b.input(&q), b.input(&kv));
                vec![b.attention((&qt, strides(0, c, q_len * c)), (&kt, kvs(0)), (&kt, kvs(2 * c)), &spec(10), None)]
            });
            refused(&format!("{what}: queries with a batch stride past the end"), &mut b, "attention", "q", |b| {
                let (qt, kt) = (b.input(&q), b.input(&kv));
                vec![b.attention((&qt, strides(0, c, (q_len + 1) * c)), (&kt, kvs(0)), (&kt, kvs(c)), &spec(10), None)]
            });
            refused(&format!("{what}: weights of 12 keys of 10"), &mut b, "attention_weights", "k", |b| {
                let (qt, kt) = (b.input(&q), b.input(&kv));
                vec![b.attention_weights((&qt, strides(0, c, q_len * c)), (&kt, kvs(0)), &spec(12), None)]
            });
        }
    }
    // The additive mask: [q_len, kv_len].
    let mut b = gpu_backend(WeightDType::F32);
    let spec = AttnSpec { batch: 2, q_len: 1, kv_len: 10, heads, head_dim: hd, scale: 0.125, mask: MaskKind::Additive, q_pos0: 0 };
    refused("additive mask of 9 for 10 keys", &mut b, "attention", "mask", |b| {
        let (qt, kt, mt) = (b.input(&q), b.input(&kv), b.constant("mask", &Tensor::zeros(&[1, 9])).unwrap());
        vec![b.attention((&qt, strides(0, c, c)), (&kt, strides(0, 2 * c, 20 * c)), (&kt, strides(c, 2 * c, 20 * c)), &spec, Some(&mt))]
    });
    // A head dim no kernel takes is an error too, not a panic.
    spec_refused("head dim 6", &mut b, "attention", "head dim 6", |b| {
        let (qt, kt) = (b.input(&q), b.input(&kv));
        vec![b.attention((&qt, strides(0, 6, 6)), (&kt, strides(0, 12, 120)), (&kt, strides(6, 12, 120)), &AttnSpec { heads: 1, head_dim: 6, mask: MaskKind::None, ..spec }, None)]
    });
}

#[test]
fn copy_into_and_select_refuse_blocks_past_their_tensors() {
    let x = Rng::new(7).tensor(&[2, 3, 8], 1.0);
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    // 2 x 3 rows of 8 into a [2, 5, 8] state from row 3: the last rows run past it. Alignments 8,
    // 4 and 1 take the three copy kernels.
    for (cols, off) in [(8, 24), (4, 24), (3, 25)] {
        refused(&format!("{cols} columns into rows 3..6 of 5"), &mut b, "copy", "dst", |b| {
            let (xt, st) = (b.input(&x), b.state("cache", &[2, 5, 8]).unwrap());
            b.copy_into(&xt, strides(0, 8, 24), &st, strides(off, 8, 40), 2, 3, cols);
            vec![st]
        });
    }
    refused("a source row stride past the input", &mut b, "copy", "src", |b| {
        let (xt, st) = (b.input(&x), b.state("cache", &[2, 5, 8]).unwrap());
        b.copy_into(&xt, strides(0, 9, 24), &st, strides(0, 8, 40), 2, 3, 8);
        vec![st]
    });
    refused("a selected batch entry past the input", &mut b, "copy", "src", |b| {
        let xt = b.input(&x);
        vec![b.select(&xt, strides(0, 8, 25), 2, 3, 8)]
    });
    // Into a KV cache in a texture (where they are made): past its texels.
    let kv = b.kv_cache("kv", &[1, 4, 64], 64).unwrap();
    if b.in_texture(&kv) {
        refused("rows past a KV texture", &mut b, "copy", "dst", |b| {
            let xt = b.input(&Rng::new(8).tensor(&[1, 8, 64], 1.0));
            // The texture holds whole rows of 4096 texels: 16384 floats.
            b.copy_into(&xt, strides(0, 64, 512), &kv, strides(16384 - 64 * 4, 64, 0), 1, 8, 64);
            vec![kv.clone()]
        });
    }
}

#[test]
fn sample_refuses_rows_past_the_logits_or_its_ids() {
    let logits = Rng::new(9).tensor(&[4, 33], 1.0);
    let spec = SampleSpec::same(4, RowDraw { greedy: true, seed: 1, ..RowDraw::default() }, 0, None);
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    refused("4 rows of 33 at stride 34", &mut b, "sample", "logits", |b| {
        let lt = b.input(&logits);
        vec![b.sample(&lt, 4, 33, 0, 34, &spec)]
    });
    refused("4 rows from offset 1", &mut b, "sample", "logits", |b| {
        let lt = b.input(&logits);
        vec![b.sample(&lt, 4, 33, 1, 33, &spec)]
    });
    refused("4 ids into a state of 3", &mut b, "sample", "ids", |b| {
        let (lt, ids) = (b.input(&logits), b.state("ids", &[3]).unwrap());
        b.sample_into(&lt, 4, 33, 0, 33, &spec, &ids);
        vec![ids]
    });
    let three = SampleSpec { rows: spec.rows[..3].to_vec(), ..spec.clone() };
    refused("4 rows with 3 draws", &mut b, "sample", "draws", |b| {
        let lt = b.input(&logits);
        vec![b.sample(&lt, 4, 33, 0, 33, &three)]
    });
}

#[test]
fn embedding_refuses_ids_past_their_tensor_and_a_table_past_its_store() {
    let table = Rng::new(10).tensor(&[9, 13], 1.0);
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F16);
    let tw = b.matrix("table", &table).unwrap();
    refused("ids 2..8 of 6", &mut b, "embedding", "ids", |b| {
        let it = b.input_ids(&[0, 1, 2, 3, 4, 5]);
        vec![b.embedding(&tw, &it, 2, 6)]
    });
    let mut lie = tw.clone();
    lie.rows = 20;
    refused("a table of 20 rows in a 9-row store", &mut b, "embedding", "table", |b| {
        let it = b.input_ids(&[0, 1]);
        vec![b.embedding(&lie, &it, 0, 2)]
    });
}

#[test]
fn elementwise_launchers_refuse_tensors_larger_than_their_buffers() {
    // Tensors whose shape claims more than their buffer holds (their fields are public): each
    // launcher reads by shape, and must refuse.
    let gpu = gpu();
    let _g = lock();
    let short = |g: &mut Graph, shape: &[usize]| {
        let t = g.input_f32("x", &[10], &[0.5; 10]);
        GTensor { buf: t.buf, shape: shape.to_vec() }
    };
    type Launch = fn(&mut Graph, &GTensor, &GTensor);
    let cases: [(&str, &str, Launch); 6] = [
        ("activation", "x", |g, x, _| { let _ = attt2m::ops::activation::activation(g, x, Act::Gelu); }),
        ("softmax", "x", |g, x, _| { let _ = attt2m::ops::softmax::softmax(g, x); }),
        ("upsample", "x", |g, x, _| { let _ = attt2m::ops::upsample::upsample_nearest(g, &GTensor { shape: vec![1, 4, 4], ..x.clone() }, 2); }),
        ("axpby", "a", |g, x, ok| { let _ = attt2m::ops::elementwise::axpby(g, x, ok, 1.0, 1.0); }),
        ("axpby", "b", |g, x, ok| { let _ = attt2m::ops::elementwise::axpby(g, &GTensor { shape: vec![2, 16], ..ok.clone() }, &GTensor { shape: vec![16], ..x.clone() }, 1.0, 1.0); }),
        ("layernorm", "x", |g, x, ok| { let _ = attt2m::ops::layernorm::layernorm(g, x, &GTensor { shape: vec![4], ..ok.clone() }, &GTensor { shape: vec![4], ..ok.clone() }, 1e-5); }),
    ];
    for (op, binding, launch) in cases {
        let mut g = Graph::for_gpu(&gpu);
        let x = short(&mut g, &[4, 4]);
        let ok = g.input_f32("ok", &[32], &[1.0; 32]);
        let ok = GTensor { shape: vec![4, 4], ..ok };
        launch(&mut g, &x, &ok);
        let why = g.refusal().unwrap_or_else(|| panic!("{op} of 16 elements over a buffer of 10 recorded")).to_string();
        assert!(why.starts_with(op) && why.contains(&format!("binding `{binding}`")), "{why}");
        assert!(g.run(&gpu, &[&ok]).is_err(), "{op}: the pass ran");
    }
    // The codebook search reads x in its x.c matmul first.
    let mut g = Graph::for_gpu(&gpu);
    let cb = gpu.weight("codebook", &[0.25; 4 * 8], 4, 8, WeightDType::F32).unwrap();
    let x = short(&mut g, &[3, 8]);
    attt2m::ops::codebook::nearest_code(&mut g, &x, &cb);
    let why = g.refusal().expect("nearest_code over a short input recorded").to_string();
    assert!(why.contains("binding `x`"), "{why}");
}

#[test]
fn only_kernels_whose_launchers_check_ranges_run_unchecked() {
    let gpu = gpu();
    let gather = attt2m::gpu::Kernel { shader: "gather", entry: "main", defines: &[] };
    let attention = attt2m::gpu::Kernel { shader: "attention", entry: "main", defines: &[] };
    assert!(!attt2m::ops::compiled_unchecked(&gather), "the gather reads its map from device memory: it keeps the checks");
    assert!(!attt2m::ops::compiled_unchecked(&attention), "the per-query attention runs faster checked");
    for k in attt2m::ops::all_kernels() {
        let want = match gpu.checks {
            BoundsChecks::Launchers => !attt2m::ops::compiled_unchecked(&k),
            BoundsChecks::All => true,
            BoundsChecks::None(_) => false,
        };
        assert_eq!(gpu.is_checked(&k), want, "{k:?} under {:?}", gpu.checks);
    }
    if std::env::var_os("ATTT2M_CHECKED").is_none() {
        assert_eq!(gpu.checks, BoundsChecks::Launchers);
        assert!(gpu.is_checked(&gather) && gpu.is_checked(&attention), "the gather and the per-query attention keep wgpu's bounds checks by default");
        let gemv = attt2m::ops::all_kernels().into_iter().find(|k| k.shader == "gemv_wide").unwrap();
        assert!(!gpu.is_checked(&gemv), "a range-checked kernel runs unchecked by default");
    }
    // A gather over a map is still refused where the map's own length is wrong.
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    spec_refused("a 3-element map for 4 outputs", &mut b, "gather", "a map of 3 for 4", |b| {
        let a = b.input(&Tensor::zeros(&[5]));
        vec![b.gather(&[&a], &[0, 1, 2], &[4])]
    });
}

/// The gather's map is checked on the host against its sources, on both backends alike: an entry
/// past its source, or naming a source that is not there, is an error naming the entry (the GPU
/// used to clamp it, the CPU to panic); the next pass runs.
#[test]
fn gather_maps_past_their_sources_are_refused_on_both_backends() {
    use attt2m::reference::gather::{gather_index, GATHER_ZERO};
    fn go<B: Backend>(b: &mut B, map: &[u32]) -> attt2m::Result<Vec<Tensor>> {
        let (a, c) = (b.input(&Tensor::zeros(&[5])), b.input(&Tensor::zeros(&[3])));
        let o = b.gather(&[&a, &c], map, &[map.len()]);
        b.read(&[&o])
    }
    let _g = lock();
    for (map, why) in [
        (vec![gather_index(0, 4), gather_index(1, 3)], "map entry 1 names element 3 of source 1, which has 3"),
        (vec![GATHER_ZERO, gather_index(2, 0)], "map entry 1 names source 2, but there are 2"),
        (vec![gather_index(0, 5)], "map entry 0 names element 5 of source 0, which has 5"),
    ] {
        let cpu_err = go(&mut cpu(), &map).unwrap_err().to_string();
        let mut g = gpu_backend(WeightDType::F32);
        let gpu_err = go(&mut g, &map).unwrap_err().to_string();
        for e in [&cpu_err, &gpu_err] {
            assert!(e.contains("gather") && e.contains(why), "{map:?}: {e}");
        }
        assert_eq!(go(&mut g, &[gather_index(0, 4), GATHER_ZERO, gather_index(1, 2)]).unwrap()[0].data, [0.0; 3], "the next pass runs");
    }
}

/// A GRU step over operands of the wrong shapes is refused naming the operand, not a panic.
#[test]
fn gru_refuses_shapes_it_cannot_take() {
    let gpu = gpu();
    for (gi, gh, h, lens, why) in [
        (vec![2, 3, 10], vec![2, 9], vec![2, 3], 2, "not 3 x hidden"),
        (vec![2, 3, 9], vec![2, 6], vec![2, 3], 2, "gh must be"),
        (vec![2, 3, 9], vec![2, 9], vec![2, 2], 2, "h must be"),
        (vec![2, 3, 9], vec![2, 9], vec![2, 3], 3, "one length per sequence"),
        (vec![6, 9], vec![2, 9], vec![2, 3], 2, "gi must be [batch, t, 3 hidden]"),
    ] {
        let mut g = Graph::for_gpu(&gpu);
        let t = |g: &mut Graph, shape: &[usize]| g.input_f32("x", shape, &vec![0.0; shape.iter().product()]);
        let (gi, gh, h) = (t(&mut g, &gi), t(&mut g, &gh), t(&mut g, &h));
        let lens = g.input_u32("lens", &[lens], &vec![1; lens]);
        let out = attt2m::ops::gru::gru_cell(&mut g, &gi, &gh, &h, &lens, 0, false);
        let e = g.run(&gpu, &[&out]).unwrap_err().to_string();
        assert!(e.contains("gru") && e.contains(why), "{e}");
    }
}
