//! The spatial half of the body-part spatio-temporal encoder (spec §2.1): each frame is split
//! into root / joint / contact tokens, embedded, given a token-index PE, prefixed with the learned
//! body-part tokens and run through a 2-layer post-norm transformer under the body-part mask;
//! the part-token outputs, part-major, are the frame's features.

use super::config::{Names, VqConfig, ST};
use super::mask;
use crate::backend::{strides, Backend};
use crate::ops::{Act, AttnSpec, LinearOpts, MaskKind};
use crate::reference::gather::gather_index;
use crate::{Error, Result, Tensor};

/// Torch's LayerNorm default.
const LN_EPS: f32 = 1e-5;

/// An `nn.Linear` (weight `[out, in]`, bias `[out]`).
pub struct Linear<B: Backend> {
    w: B::W,
    b: B::T,
}

impl<B: Backend> Linear<B> {
    /// Loads `{name}.weight` and `{name}.bias` (or `{name}_weight` / `{name}_bias` when `packed`).
    fn load(b: &mut B, n: &Names, name: &str, out: usize, inp: usize, packed: bool) -> Result<Self> {
        let sep = if packed { "_" } else { "." };
        let w = n.tensor(&format!("{name}{sep}weight"), &[out, inp])?;
        let bias = n.tensor(&format!("{name}{sep}bias"), &[out])?;
        let full = n.full(name);
        Ok(Linear { w: b.matrix(&full, &w)?, b: b.constant(&full, &bias)? })
    }

    fn forward(&self, b: &mut B, x: &B::T, act: Act, residual: Option<&B::T>) -> B::T {
        b.linear(x, &self.w, Some(&self.b), LinearOpts { act, x_relu: false }, residual)
    }
}

struct Norm<B: Backend> {
    gamma: B::T,
    beta: B::T,
}

impl<B: Backend> Norm<B> {
    fn load(b: &mut B, n: &Names, name: &str, d: usize) -> Result<Self> {
        let g = n.tensor(&format!("{name}.weight"), &[d])?;
        let be = n.tensor(&format!("{name}.bias"), &[d])?;
        let full = n.full(name);
        Ok(Norm { gamma: b.constant(&full, &g)?, beta: b.constant(&full, &be)? })
    }

    fn forward(&self, b: &mut B, x: &B::T) -> B::T {
        b.layernorm(x, &self.gamma, &self.beta, LN_EPS)
    }
}

/// One post-norm `nn.TransformerEncoderLayer` (GELU, packed QKV).
struct Layer<B: Backend> {
    in_proj: Linear<B>,
    out_proj: Linear<B>,
    norm1: Norm<B>,
    linear1: Linear<B>,
    linear2: Linear<B>,
    norm2: Norm<B>,
}

impl<B: Backend> Layer<B> {
    fn load(b: &mut B, n: &Names, cfg: &VqConfig, l: usize) -> Result<Self> {
        let p = format!("{ST}spatialTransEncoder.layers.{l}.");
        let d = cfg.d_model;
        Ok(Layer {
            in_proj: Linear::load(b, n, &format!("{p}self_attn.in_proj"), 3 * d, d, true)?,
            out_proj: Linear::load(b, n, &format!("{p}self_attn.out_proj"), d, d, false)?,
            norm1: Norm::load(b, n, &format!("{p}norm1"), d)?,
            linear1: Linear::load(b, n, &format!("{p}linear1"), cfg.ffn, d, false)?,
            linear2: Linear::load(b, n, &format!("{p}linear2"), d, cfg.ffn, false)?,
            norm2: Norm::load(b, n, &format!("{p}norm2"), d)?,
        })
    }

    /// `x`: `[frames · seq, d]`; returns the first `keep` rows of every frame's output,
    /// `[frames · keep, d]`. Every row but attention's keys and values is independent, so rows
    /// nobody reads later (the joint tokens after the last layer) are never computed.
    fn forward(&self, b: &mut B, x: &B::T, spec: &AttnSpec, mask: &B::T, keep: usize) -> B::T {
        let d = spec.heads * spec.head_dim;
        let seq = spec.kv_len;
        let qkv = self.in_proj.forward(b, x, Act::None, None);
        let (rs, bs) = (3 * d, seq * 3 * d);
        let q = (&qkv, strides(0, rs, bs));
        let k = (&qkv, strides(d, rs, bs));
        let v = (&qkv, strides(2 * d, rs, bs));
        // Query rows 0..keep read the first `keep` rows of the [seq, seq] mask, as they should.
        let spec = AttnSpec { q_len: keep, ..*spec };
        let a = b.attention(q, k, v, &spec, Some(mask));
        let a = b.reshape(&a, &[spec.batch * keep, d]);
        let res = if keep == seq {
            x.clone()
        } else {
            let r = b.select(x, strides(0, d, seq * d), spec.batch, keep, d);
            b.reshape(&r, &[spec.batch * keep, d])
        };
        let y = self.out_proj.forward(b, &a, Act::None, Some(&res));
        let x = self.norm1.forward(b, &y);
        let f = self.linear1.forward(b, &x, Act::Gelu, None);
        let y = self.linear2.forward(b, &f, Act::None, Some(&x));
        self.norm2.forward(b, &y)
    }
}

/// Feature indices of each token of a frame with `joints` joints (spec §2.1 step 1):
/// root `[0..4] ++ vel(0)`, joint j `pos(j) ++ rot6d(j) ++ vel(j)`, contacts the last 4.
pub fn token_sources(joints: usize) -> Vec<Vec<usize>> {
    let rot = 4 + 3 * (joints - 1);
    let vel = rot + 6 * (joints - 1);
    let contact = vel + 3 * joints;
    let mut tokens = vec![[0, 1, 2, 3, vel, vel + 1, vel + 2].to_vec()];
    for j in 1..joints {
        let pos = 4 + 3 * (j - 1);
        let r6 = rot + 6 * (j - 1);
        let v = vel + 3 * j;
        tokens.push((pos..pos + 3).chain(r6..r6 + 6).chain(v..v + 3).collect());
    }
    tokens.push((contact..contact + 4).collect());
    tokens
}

/// The interleaved sinusoidal table `pe[j, 2i] = sin(j·10000^(−2i/d))`, `pe[j, 2i+1] = cos(..)`.
pub fn sinusoid(rows: usize, d: usize) -> Tensor {
    let mut data = vec![0f32; rows * d];
    for j in 0..rows {
        for i in (0..d).step_by(2) {
            let div = (i as f32 * (-(10000f32).ln() / d as f32)).exp();
            let a = j as f32 * div;
            data[j * d + i] = a.sin();
            if i + 1 < d {
                data[j * d + i + 1] = a.cos();
            }
        }
    }
    Tensor { shape: vec![rows, d], data }
}

/// The body-part spatial transformer with its three token embeddings.
pub struct Bpst<B: Backend> {
    cfg: VqConfig,
    sources: Vec<Vec<usize>>,
    root: Linear<B>,
    joint: Linear<B>,
    contact: Linear<B>,
    mlp1: Linear<B>,
    mlp2: Linear<B>,
    /// `[tokens, d_model]`.
    pe: B::T,
    /// `[parts, d_model]`.
    parts: B::T,
    layers: Vec<Layer<B>>,
    /// Additive `[seq, seq]`.
    mask: B::T,
}

impl<B: Backend> Bpst<B> {
    /// Loads `encoder.{root_joint,other_joint,contact}_embed` and `encoder.spatial_transformer.*`.
    pub fn load(b: &mut B, n: &Names, cfg: &VqConfig) -> Result<Self> {
        let sources = token_sources(cfg.joints);
        let (td, d, nj) = (cfg.token_dim, cfg.d_model, cfg.tokens());
        let root = Linear::load(b, n, "encoder.root_joint_embed", td, sources[0].len(), false)?;
        let joint = Linear::load(b, n, "encoder.other_joint_embed", td, sources[1].len(), false)?;
        let contact = Linear::load(b, n, "encoder.contact_embed", td, sources[nj - 1].len(), false)?;
        let mlp1 = Linear::load(b, n, &format!("{ST}joint_pos_encoder.linear1"), cfg.token_hidden, td, false)?;
        let mlp2 = Linear::load(b, n, &format!("{ST}joint_pos_encoder.linear2"), d, cfg.token_hidden, false)?;
        let pe_name = format!("{ST}joint_pos_encoder.pe");
        let pe = if n.contains(&pe_name) {
            let sh = n.shape(&pe_name)?;
            if sh.len() != 3 || sh[0] < nj || sh[1] != 1 || sh[2] != d {
                return Err(Error::Shape { name: n.full(&pe_name), expected: format!("(>= {nj}, 1, {d})"), got: format!("{sh:?}") });
            }
            let full = n.tensor(&pe_name, sh)?;
            Tensor::new(vec![nj, d], full.data[..nj * d].to_vec())?
        } else {
            sinusoid(nj, d)
        };
        let parts = n.tensor(&format!("{ST}parameter_part"), &[cfg.parts, 1, d])?.reshape(&[cfg.parts, d])?;
        let layers = (0..cfg.layers).map(|l| Layer::load(b, n, cfg, l)).collect::<Result<Vec<_>>>()?;
        let lists = mask::part_lists(cfg.dataset);
        if lists.len() != cfg.parts {
            return Err(Error::Shape {
                name: n.full(&format!("{ST}parameter_part")),
                expected: format!("{} body parts ({})", lists.len(), cfg.dataset),
                got: format!("{} part tokens", cfg.parts),
            });
        }
        let m = mask::additive_mask(&lists, nj);
        Ok(Bpst {
            cfg: cfg.clone(),
            sources,
            root,
            joint,
            contact,
            mlp1,
            mlp2,
            pe: b.constant(&pe_name, &pe)?,
            parts: b.constant("parameter_part", &parts)?,
            layers,
            mask: b.constant("body-part mask", &m)?,
        })
    }

    /// Gather map picking token `tok`'s source features for every frame (source 0 = motion).
    fn token_map(&self, frames: usize, toks: std::ops::Range<usize>) -> Vec<u32> {
        let c = self.cfg.channels;
        let mut map = Vec::new();
        for f in 0..frames {
            for tok in toks.clone() {
                map.extend(self.sources[tok].iter().map(|&i| gather_index(0, f * c + i)));
            }
        }
        map
    }

    /// `x`: `[frames, channels]` normalised motion → `[frames, parts · d_model]`.
    pub fn forward(&self, b: &mut B, x: &B::T, frames: usize) -> B::T {
        let cfg = &self.cfg;
        let (td, d, nj, np, seq) = (cfg.token_dim, cfg.d_model, cfg.tokens(), cfg.parts, cfg.seq_len());
        let (dr, dj, dc) = (self.sources[0].len(), self.sources[1].len(), self.sources[nj - 1].len());
        let inner = nj - 2;
        let root_in = b.gather(&[x], &self.token_map(frames, 0..1), &[frames, dr]);
        let joint_in = b.gather(&[x], &self.token_map(frames, 1..nj - 1), &[frames * inner, dj]);
        let contact_in = b.gather(&[x], &self.token_map(frames, nj - 1..nj), &[frames, dc]);
        let r = self.root.forward(b, &root_in, Act::None, None);
        let j = self.joint.forward(b, &joint_in, Act::None, None);
        let c = self.contact.forward(b, &contact_in, Act::None, None);
        // Interleave to [frames, tokens, token_dim]: root, joints 1..J-1, contacts.
        let mut map = Vec::with_capacity(frames * nj * td);
        for f in 0..frames {
            map.extend((0..td).map(|e| gather_index(0, f * td + e)));
            for t in 0..inner {
                map.extend((0..td).map(|e| gather_index(1, (f * inner + t) * td + e)));
            }
            map.extend((0..td).map(|e| gather_index(2, f * td + e)));
        }
        let tok = b.gather(&[&r, &j, &c], &map, &[frames * nj, td]);
        let h = self.mlp1.forward(b, &tok, Act::Relu, None);
        let h = self.mlp2.forward(b, &h, Act::None, None);
        let h = b.axpby(&h, &self.pe, (d as f32).sqrt(), 1.0);
        // Prefix the part tokens (no PE): [frames, parts + tokens, d].
        let mut map = Vec::with_capacity(frames * seq * d);
        for f in 0..frames {
            map.extend((0..np * d).map(|e| gather_index(0, e)));
            map.extend((0..nj * d).map(|e| gather_index(1, f * nj * d + e)));
        }
        let mut s = b.gather(&[&self.parts, &h], &map, &[frames * seq, d]);
        let head_dim = d / cfg.heads;
        let spec = AttnSpec {
            batch: frames,
            q_len: seq,
            kv_len: seq,
            heads: cfg.heads,
            head_dim,
            scale: 1.0 / (head_dim as f32).sqrt(),
            mask: MaskKind::Additive,
            q_pos0: 0,
        };
        // Only the part tokens are read out, and they lead each frame's sequence: the last
        // layer computes just those rows, giving [frames, parts · d] directly (part-major).
        let last = self.layers.len() - 1;
        for (l, layer) in self.layers.iter().enumerate() {
            s = layer.forward(b, &s, &spec, &self.mask, if l == last { np } else { seq });
        }
        b.reshape(&s, &[frames, np * d])
    }
}
