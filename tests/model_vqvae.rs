//! The body-part VQ-VAE against the official PyTorch goldens (t2m and KIT fixtures), on the
//! scalar CPU reference and on the GPU (f32 and f16 weights), plus a real HumanML3D clip, the
//! released configuration with synthetic weights, and bad inputs.

#[path = "ops/harness.rs"]
#[allow(dead_code)]
mod harness;

mod model_vqvae {
    pub mod bad_input;
    pub mod cli;
    pub mod synthetic;
}

use attt2m::backend::Backend;
use attt2m::gpu::WeightDType;
use attt2m::io::weights::WeightStore;
use attt2m::model::vqvae::VqVae;
use attt2m::Tensor;
use harness::{assert_close, cpu, gpu_backend, lock, max_abs};
use std::path::PathBuf;

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

pub fn open(name: &str) -> WeightStore {
    let p = fixture(name);
    WeightStore::open(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// PyTorch `[1, C, T]` to time-major `[T, C]`.
fn channels_last(t: &Tensor) -> Tensor {
    let (c, n) = (t.shape[1], t.shape[2]);
    let mut data = vec![0f32; c * n];
    for ci in 0..c {
        for ti in 0..n {
            data[ti * c + ci] = t.data[ci * n + ti];
        }
    }
    Tensor { shape: vec![n, c], data }
}

fn squeeze(t: Tensor) -> Tensor {
    let s = t.shape[1..].to_vec();
    t.reshape(&s).unwrap()
}

/// Largest errors of one backend on one fixture (printed).
#[derive(Debug)]
#[allow(dead_code)]
struct Errors {
    bpst: f32,
    encoder_out: f32,
    codes_equal: usize,
    codes: usize,
    decoded: f32,
    reconstructed: f32,
}

/// Runs every stage on fixture `case`; asserts closeness within `atol` and exact codes when
/// `exact_codes`. Returns the measured errors.
fn check_case<B: Backend>(b: &mut B, case: &str, atol: f32, exact_codes: bool) -> Errors {
    let w = open(&format!("official/{case}.weights.safetensors"));
    let io = open(&format!("official/{case}.io.safetensors"));
    let vq = VqVae::load(b, &w).unwrap();
    let motion = io.f32("motion").unwrap();
    let want_bpst = channels_last(&io.f32("bpst_features").unwrap());
    let want_z = channels_last(&io.f32("encoder_out").unwrap());
    let want_codes: Vec<u32> = io.i32s("codes").unwrap().1.into_iter().map(|c| c as u32).collect();
    let want_dec = squeeze(io.f32("decoded").unwrap());
    let want_rec = squeeze(io.f32("reconstructed").unwrap());

    let parts = vq.encode_parts(b, &motion).unwrap();
    let dev = b.describe();
    let label = |s: &str| format!("{case} on {dev}: {s}");
    assert_close(&label("bpst_features"), &parts.bpst_features, &want_bpst, atol, 0.0);
    assert_close(&label("encoder_out"), &parts.encoder_out, &want_z, atol, 0.0);
    let codes_equal = parts.codes.iter().zip(&want_codes).filter(|(a, b)| a == b).count();
    assert_eq!(parts.codes.len(), want_codes.len(), "{}", label("code count"));
    if exact_codes {
        assert_eq!(parts.codes, want_codes, "{}", label("codes"));
        assert_eq!(vq.encode(b, &motion).unwrap(), want_codes, "{}", label("encode"));
    }
    let dec = vq.decode(b, &want_codes).unwrap();
    assert_close(&label("decoded"), &dec, &want_dec, atol, 0.0);
    let rec = vq.reconstruct(b, &motion).unwrap();
    if exact_codes {
        assert_eq!(rec.codes, want_codes);
        assert_close(&label("reconstructed"), &rec.motion, &want_rec, atol, 0.0);
    }
    let e = Errors {
        bpst: max_abs(&parts.bpst_features, &want_bpst),
        encoder_out: max_abs(&parts.encoder_out, &want_z),
        codes_equal,
        codes: want_codes.len(),
        decoded: max_abs(&dec, &want_dec),
        reconstructed: max_abs(&rec.motion, &want_rec),
    };
    eprintln!("{}: {e:?}", label("max abs errors"));
    e
}

const F32_ATOL: f32 = 1e-4;

#[test]
fn t2m_fixture_cpu_reference() {
    check_case(&mut cpu(), "vqvae_t2m", F32_ATOL, true);
}

#[test]
fn kit_fixture_cpu_reference() {
    check_case(&mut cpu(), "vqvae_kit", F32_ATOL, true);
}

#[test]
fn t2m_fixture_gpu_f32() {
    let _g = lock();
    check_case(&mut gpu_backend(WeightDType::F32), "vqvae_t2m", F32_ATOL, true);
}

#[test]
fn kit_fixture_gpu_f32() {
    let _g = lock();
    check_case(&mut gpu_backend(WeightDType::F32), "vqvae_kit", F32_ATOL, true);
}

/// f16 weights (codebook kept f32): measured max abs 1.9e-3 (BPST features), 1.8e-4 (encoder
/// output), 4.4e-5 (decoded); all codes equal. Checked within F16_ATOL, codes asserted equal; the
/// decoder is judged on the golden codes.
const F16_ATOL: f32 = 5e-3;

#[test]
fn fixtures_gpu_f16_weights() {
    let _g = lock();
    for case in ["vqvae_t2m", "vqvae_kit"] {
        let e = check_case(&mut gpu_backend(WeightDType::F16), case, F16_ATOL, false);
        eprintln!("{case} f16: {}/{} codes equal to the f32 goldens", e.codes_equal, e.codes);
        // The fixtures' nearest-code margins exceed what f16 weights move the encoder output.
        assert_eq!(e.codes_equal, e.codes, "{case} f16: every code equal to the f32 goldens");
    }
}

#[test]
fn decode_batch_equals_single_decodes() {
    let _g = lock();
    let mut b = gpu_backend(WeightDType::F32);
    let vq = VqVae::load(&mut b, &open("official/vqvae_t2m.weights.safetensors")).unwrap();
    let seqs = vec![vec![1, 2, 3], vec![5, 0, 63, 7, 9], vec![4, 4, 4], vec![63]];
    let batch = vq.decode_batch(&mut b, &seqs).unwrap();
    for (s, got) in seqs.iter().zip(&batch) {
        let one = vq.decode(&mut b, s).unwrap();
        assert_eq!(got.shape, vec![4 * s.len(), 263]);
        assert_close("decode_batch", got, &one, 1e-5, 0.0);
    }
}

/// The real HumanML3D clip 012314 (170 frames), normalised with its statistics, through the
/// t2m fixture weights: 170 frames floor to 42 codes and 168 frames, the same bits twice.
#[test]
fn real_clip_round_trip_gpu() {
    let _g = lock();
    let feats = attt2m::io::npy::read_npy_f32(fixture("humanml3d/012314_features.npy")).unwrap();
    let mean = attt2m::io::npy::read_npy_f32(fixture("humanml3d/Mean.npy")).unwrap();
    let std = attt2m::io::npy::read_npy_f32(fixture("humanml3d/Std.npy")).unwrap();
    assert_eq!(feats.shape, vec![170, 263]);
    let motion = attt2m::io::motion::normalize(&feats, &mean, &std).unwrap();
    let mut b = gpu_backend(WeightDType::F32);
    let vq = VqVae::load(&mut b, &open("official/vqvae_t2m.weights.safetensors")).unwrap();
    let r1 = vq.reconstruct(&mut b, &motion).unwrap();
    let r2 = vq.reconstruct(&mut b, &motion).unwrap();
    assert_eq!(r1.codes.len(), 42);
    assert_eq!(r1.motion.shape, vec![168, 263]);
    assert_eq!(r1.codes, r2.codes, "codes deterministic");
    assert_eq!(r1.motion.data, r2.motion.data, "decode deterministic");
    assert!(r1.motion.data.iter().all(|v| v.is_finite()));
    assert_eq!(vq.encode(&mut b, &motion).unwrap(), r1.codes);
    let dec = vq.decode(&mut b, &r1.codes).unwrap();
    assert_eq!(dec.data, r1.motion.data, "reconstruct = decode(encode)");
    // The scalar reference agrees on the codes and the decoded features.
    let mut c = cpu();
    let vqc = VqVae::load(&mut c, &open("official/vqvae_t2m.weights.safetensors")).unwrap();
    let rc = vqc.reconstruct(&mut c, &motion).unwrap();
    assert_eq!(rc.codes, r1.codes);
    assert_close("real clip GPU vs CPU", &r1.motion, &rc.motion, 1e-4, 1e-4);
}

/// The released configuration (width 512, codebook 512×512) with synthetic weights, on a
/// 196-frame motion: the GPU agrees with the scalar reference on codes and decoded features.
#[test]
fn released_configuration_gpu_matches_reference() {
    let _g = lock();
    let store = model_vqvae::synthetic::released_vq(&fixture("official/state_dict_keys.txt"), 7);
    let mut rng = attt2m::Rng::new(11);
    let motion = rng.tensor(&[196, 263], 1.0);
    let mut g = gpu_backend(WeightDType::F32);
    let vqg = VqVae::load(&mut g, &store).unwrap();
    let cfg = vqg.config();
    assert_eq!((cfg.width, cfg.code_dim, cfg.nb_code, cfg.down_t, cfg.depth), (512, 512, 512, 2, 3));
    assert_eq!((cfg.d_model, cfg.heads, cfg.ffn, cfg.parts, cfg.tokens()), (128, 4, 512, 5, 23));
    let t0 = std::time::Instant::now();
    let pg = vqg.encode_parts(&mut g, &motion).unwrap();
    let t_enc_gpu = t0.elapsed();
    let t0 = std::time::Instant::now();
    let dg = vqg.decode(&mut g, &pg.codes).unwrap();
    let t_dec_gpu = t0.elapsed();

    let mut c = cpu();
    let vqc = VqVae::load(&mut c, &store).unwrap();
    let t0 = std::time::Instant::now();
    let pc = vqc.encode_parts(&mut c, &motion).unwrap();
    let t_enc_cpu = t0.elapsed();
    let t0 = std::time::Instant::now();
    let dc = vqc.decode(&mut c, &pc.codes).unwrap();
    let t_dec_cpu = t0.elapsed();
    eprintln!(
        "released config, 196 frames: encode GPU {t_enc_gpu:?} / CPU ref {t_enc_cpu:?}; decode GPU {t_dec_gpu:?} / CPU ref {t_dec_cpu:?}; \
         bpst max abs {:.2e}, encoder_out max abs {:.2e}, decoded max abs {:.2e}",
        max_abs(&pg.bpst_features, &pc.bpst_features),
        max_abs(&pg.encoder_out, &pc.encoder_out),
        max_abs(&dg, &dc)
    );
    assert_eq!(pg.codes.len(), 49);
    assert_eq!(pg.codes, pc.codes, "codes");
    assert_close("released bpst", &pg.bpst_features, &pc.bpst_features, 1e-4, 1e-4);
    assert_close("released encoder_out", &pg.encoder_out, &pc.encoder_out, 1e-3, 1e-3);
    assert_eq!(dg.shape, vec![196, 263]);
    assert_close("released decoded", &dg, &dc, 1e-3, 1e-3);
}

/// Sizes inferred from the fixture weights, and the per-token feature indices of spec §2.1.
#[test]
fn config_and_token_layout() {
    use attt2m::io::motion::Dataset;
    use attt2m::model::vqvae::bpst::token_sources;
    let mut c = cpu();
    let t2m = VqVae::load(&mut c, &open("official/vqvae_t2m.weights.safetensors")).unwrap();
    let k = t2m.config();
    assert_eq!((k.dataset, k.channels, k.joints, k.tokens(), k.seq_len()), (Dataset::HumanML3D, 263, 22, 23, 28));
    assert_eq!((k.width, k.code_dim, k.nb_code, k.down_t, k.stride_t, k.depth), (64, 64, 64, 2, 2, 3));
    assert_eq!((k.d_model, k.heads, k.ffn, k.layers, k.token_dim, k.token_hidden, k.parts), (128, 4, 512, 2, 32, 512, 5));
    assert_eq!(k.dilations(), vec![9, 3, 1]);
    assert_eq!((k.latents(170), k.min_frames()), (42, 4));
    let kit = VqVae::load(&mut c, &open("official/vqvae_kit.weights.safetensors")).unwrap();
    let k = kit.config();
    assert_eq!((k.dataset, k.channels, k.joints, k.tokens(), k.seq_len()), (Dataset::Kit, 251, 21, 22, 27));
    assert_eq!((k.width, k.code_dim, k.nb_code), (48, 48, 32));

    let s = token_sources(22);
    assert_eq!(s.len(), 23);
    assert_eq!(s[0], vec![0, 1, 2, 3, 193, 194, 195]);
    assert_eq!(s[1], vec![4, 5, 6, 67, 68, 69, 70, 71, 72, 196, 197, 198]);
    assert_eq!(s[21], vec![64, 65, 66, 187, 188, 189, 190, 191, 192, 256, 257, 258]);
    assert_eq!(s[22], vec![259, 260, 261, 262]);
    let s = token_sources(21);
    assert_eq!(s.len(), 22);
    assert_eq!(s[0], vec![0, 1, 2, 3, 184, 185, 186]);
    assert_eq!(s[1], vec![4, 5, 6, 64, 65, 66, 67, 68, 69, 187, 188, 189]);
    assert_eq!(s[20], vec![61, 62, 63, 178, 179, 180, 181, 182, 183, 244, 245, 246]);
    assert_eq!(s[21], vec![247, 248, 249, 250]);
    // Every channel is used exactly once.
    for (j, c) in [(22usize, 263usize), (21, 251)] {
        let mut all: Vec<usize> = token_sources(j).concat();
        all.sort_unstable();
        assert_eq!(all, (0..c).collect::<Vec<_>>());
    }
}

/// Without the `pe` buffer the table is recomputed: same features.
#[test]
fn pe_buffer_is_optional() {
    let mut w = open("official/vqvae_t2m.weights.safetensors");
    let io = open("official/vqvae_t2m.io.safetensors");
    let motion = io.f32("motion").unwrap();
    let mut c = cpu();
    let with = VqVae::load(&mut c, &w).unwrap().encode_parts(&mut c, &motion).unwrap();
    w.tensors.remove("vqvae.encoder.spatial_transformer.joint_pos_encoder.pe").unwrap();
    let without = VqVae::load(&mut c, &w).unwrap().encode_parts(&mut c, &motion).unwrap();
    assert_close("pe recomputed", &without.bpst_features, &with.bpst_features, 1e-5, 0.0);
    assert_eq!(without.codes, with.codes);
}
