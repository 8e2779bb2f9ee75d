//! The CLIP text tower's weights read from either naming (OpenAI state_dict or HuggingFace
//! `CLIPTextModelWithProjection`), optionally under a bundle's `clip.` prefix, into one host-side
//! layout: f32, linear weights `[out, in]`, Q/K/V packed as `[3W, W]`.

use crate::error::{Error, Result};
use crate::io::weights::WeightStore;
use crate::Tensor;

/// Hyper-parameters of a CLIP text tower, all read from shapes except `heads`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClipTextConfig {
    /// Token vocabulary (49408).
    pub vocab: usize,
    /// Positions (77).
    pub context: usize,
    /// Residual width (512).
    pub width: usize,
    /// Residual blocks (12).
    pub layers: usize,
    /// Attention heads (8): metadata `transformer_heads`, else OpenAI's rule `width / 64`.
    pub heads: usize,
    /// Hidden width of the MLP (4 * width).
    pub mlp_width: usize,
    /// Sentence feature size after `text_projection` (512).
    pub embed_dim: usize,
}

/// LayerNorm parameters (gamma, beta).
pub(crate) type Norm = (Tensor, Tensor);

/// One residual block in engine layout.
pub(crate) struct HostBlock {
    pub ln_1: Norm,
    pub qkv_w: Tensor,
    pub qkv_b: Tensor,
    pub out_w: Tensor,
    pub out_b: Tensor,
    pub ln_2: Norm,
    pub fc_w: Tensor,
    pub fc_b: Tensor,
    pub proj_w: Tensor,
    pub proj_b: Tensor,
}

/// The whole text tower in engine layout.
pub(crate) struct HostWeights {
    pub config: ClipTextConfig,
    pub token_embedding: Tensor,
    pub positional: Tensor,
    pub blocks: Vec<HostBlock>,
    pub ln_final: Norm,
    /// `[embed_dim, width]`: a linear weight (OpenAI's `x @ P` transposed).
    pub projection: Tensor,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Naming {
    OpenAi,
    HuggingFace,
}

const OPENAI_TOKENS: &str = "token_embedding.weight";
const HF_TOKENS: &str = "text_model.embeddings.token_embedding.weight";
/// The prefix a bundle stores CLIP under.
pub const BUNDLE_PREFIX: &str = "clip.";

fn detect(store: &WeightStore) -> Option<Naming> {
    if store.contains(OPENAI_TOKENS) {
        Some(Naming::OpenAi)
    } else if store.contains(HF_TOKENS) {
        Some(Naming::HuggingFace)
    } else {
        None
    }
}

/// Reads the text tower; the vision tower (`visual.*`, `vision_model.*`) is never touched.
pub(crate) fn load_host(store: &WeightStore) -> Result<HostWeights> {
    if let Some(n) = detect(store) {
        return load_named(store, n);
    }
    let sub = store.sub(BUNDLE_PREFIX);
    match detect(&sub) {
        Some(n) => load_named(&sub, n),
        None => Err(Error::Shape {
            name: OPENAI_TOKENS.into(),
            expected: format!(
                "shape [vocab, width] (or `{HF_TOKENS}` in HuggingFace naming, optionally under `{BUNDLE_PREFIX}`)"
            ),
            got: format!("no CLIP text tower in {}", store.path.display()),
        }),
    }
}

/// A tensor of exactly `shape`; missing or mis-shaped ones give an error naming both.
fn get(store: &WeightStore, name: &str, shape: &[usize]) -> Result<Tensor> {
    if !store.contains(name) {
        return Err(Error::Shape {
            name: name.into(),
            expected: format!("shape {shape:?}"),
            got: format!("nothing: it is missing from {}", store.path.display()),
        });
    }
    store.f32_shaped(name, shape)
}

/// Shape of a 2-D tensor whose sizes define hyper-parameters (`what` describes it).
fn dims2(store: &WeightStore, name: &str, what: &str) -> Result<(usize, usize)> {
    match store.shape(name) {
        Some(&[a, b]) if a > 0 && b > 0 => Ok((a, b)),
        Some(s) => Err(Error::Shape { name: name.into(), expected: format!("shape {what}"), got: format!("shape {s:?}") }),
        None => Err(Error::Shape {
            name: name.into(),
            expected: format!("shape {what}"),
            got: format!("nothing: it is missing from {}", store.path.display()),
        }),
    }
}

/// Blocks present: one past the largest `{prefix}{i}.` index.
fn count_layers(store: &WeightStore, prefix: &str) -> usize {
    store
        .tensors
        .keys()
        .filter_map(|k| k.strip_prefix(prefix)?.split('.').next()?.parse::<usize>().ok())
        .map(|i| i + 1)
        .max()
        .unwrap_or(0)
}

fn heads_for(store: &WeightStore, width: usize) -> Result<usize> {
    // As the schema (weights_schema/clip_text.json): metadata `transformer_heads`, else width / 64.
    let heads = match store.meta_usize("transformer_heads") {
        Some(h) => h,
        // OpenAI's build_model: heads = width // 64 (8 for ViT-B/32).
        None if width.is_multiple_of(64) => width / 64,
        None => {
            return Err(Error::invalid(format!(
                "{}: width {width} is not a multiple of 64; set metadata `transformer_heads`",
                store.path.display()
            )))
        }
    };
    if heads == 0 || !width.is_multiple_of(heads) || !(width / heads).is_multiple_of(4) || width / heads > 128 {
        return Err(Error::invalid(format!(
            "{}: {heads} heads do not split width {width} into heads of a multiple of 4 up to 128",
            store.path.display()
        )));
    }
    Ok(heads)
}

fn load_named(store: &WeightStore, naming: Naming) -> Result<HostWeights> {
    let hf = naming == Naming::HuggingFace;
    let tok_name = if hf { HF_TOKENS } else { OPENAI_TOKENS };
    let pos_name = if hf { "text_model.embeddings.position_embedding.weight" } else { "positional_embedding" };
    let proj_name = if hf { "text_projection.weight" } else { "text_projection" };
    let block_prefix = if hf { "text_model.encoder.layers." } else { "transformer.resblocks." };
    let fc_name = |i: usize| if hf { format!("{block_prefix}{i}.mlp.fc1.weight") } else { format!("{block_prefix}{i}.mlp.c_fc.weight") };

    let (vocab, width) = dims2(store, tok_name, "[vocab, width]")?;
    let (context, _) = dims2(store, pos_name, &format!("[context, {width}]"))?;
    let embed_dim = if hf {
        dims2(store, proj_name, &format!("[embed_dim, {width}]"))?.0
    } else {
        dims2(store, proj_name, &format!("[{width}, embed_dim]"))?.1
    };
    let layers = count_layers(store, block_prefix);
    if layers == 0 {
        return Err(Error::Shape {
            name: fc_name(0),
            expected: format!("shape [mlp_width, {width}]"),
            got: format!("nothing: {} has no text transformer blocks", store.path.display()),
        });
    }
    let (mlp_width, _) = dims2(store, &fc_name(0), &format!("[mlp_width, {width}]"))?;
    let heads = heads_for(store, width)?;
    let config = ClipTextConfig { vocab, context, width, layers, heads, mlp_width, embed_dim };

    let w = width;
    let norm = |g: &str, b: &str| -> Result<Norm> { Ok((get(store, g, &[w])?, get(store, b, &[w])?)) };
    let token_embedding = get(store, tok_name, &[vocab, w])?;
    let positional = get(store, pos_name, &[context, w])?;
    let mut blocks = Vec::with_capacity(layers);
    for i in 0..layers {
        let p = format!("{block_prefix}{i}.");
        let n = |s: &str| format!("{p}{s}");
        let block = if hf {
            let (qkv_w, qkv_b) = pack_qkv(store, &p, w)?;
            HostBlock {
                ln_1: norm(&n("layer_norm1.weight"), &n("layer_norm1.bias"))?,
                qkv_w,
                qkv_b,
                out_w: get(store, &n("self_attn.out_proj.weight"), &[w, w])?,
                out_b: get(store, &n("self_attn.out_proj.bias"), &[w])?,
                ln_2: norm(&n("layer_norm2.weight"), &n("layer_norm2.bias"))?,
                fc_w: get(store, &n("mlp.fc1.weight"), &[mlp_width, w])?,
                fc_b: get(store, &n("mlp.fc1.bias"), &[mlp_width])?,
                proj_w: get(store, &n("mlp.fc2.weight"), &[w, mlp_width])?,
                proj_b: get(store, &n("mlp.fc2.bias"), &[w])?,
            }
        } else {
            HostBlock {
                ln_1: norm(&n("ln_1.weight"), &n("ln_1.bias"))?,
                qkv_w: get(store, &n("attn.in_proj_weight"), &[3 * w, w])?,
                qkv_b: get(store, &n("attn.in_proj_bias"), &[3 * w])?,
                out_w: get(store, &n("attn.out_proj.weight"), &[w, w])?,
                out_b: get(store, &n("attn.out_proj.bias"), &[w])?,
                ln_2: norm(&n("ln_2.weight"), &n("ln_2.bias"))?,
                fc_w: get(store, &n("mlp.c_fc.weight"), &[mlp_width, w])?,
                fc_b: get(store, &n("mlp.c_fc.bias"), &[mlp_width])?,
                proj_w: get(store, &n("mlp.c_proj.weight"), &[w, mlp_width])?,
                proj_b: get(store, &n("mlp.c_proj.bias"), &[w])?,
            }
        };
        blocks.push(block);
    }
    let ln_final = if hf {
        norm("text_model.final_layer_norm.weight", "text_model.final_layer_norm.bias")?
    } else {
        norm("ln_final.weight", "ln_final.bias")?
    };
    let projection = if hf {
        get(store, proj_name, &[embed_dim, w])?
    } else {
        transpose(&get(store, proj_name, &[w, embed_dim])?)
    };
    Ok(HostWeights { config, token_embedding, positional, blocks, ln_final, projection })
}

/// HuggingFace's separate q/k/v projections concatenated into OpenAI's packed `[3W, W]` layout.
fn pack_qkv(store: &WeightStore, prefix: &str, w: usize) -> Result<(Tensor, Tensor)> {
    let mut weight = Vec::with_capacity(3 * w * w);
    let mut bias = Vec::with_capacity(3 * w);
    for part in ["q", "k", "v"] {
        weight.extend(get(store, &format!("{prefix}self_attn.{part}_proj.weight"), &[w, w])?.data);
        bias.extend(get(store, &format!("{prefix}self_attn.{part}_proj.bias"), &[w])?.data);
    }
    Ok((Tensor { shape: vec![3 * w, w], data: weight }, Tensor { shape: vec![3 * w], data: bias }))
}

fn transpose(t: &Tensor) -> Tensor {
    let (r, c) = (t.shape[0], t.shape[1]);
    let mut data = vec![0f32; r * c];
    for i in 0..r {
        for j in 0..c {
            data[j * r + i] = t.data[i * c + j];
        }
    }
    Tensor { shape: vec![c, r], data }
}
