//! Hyper-parameters of the global-local transformer, read from tensor shapes (spec §3.5, §5.3).

use crate::io::weights::WeightStore;
use crate::{Error, Result};

/// Sizes of a `Text2Motion_Cross_Transformer`, all from weight shapes except `n_head`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TransformerConfig {
    /// Width of the residual stream (1024 released).
    pub embed_dim: usize,
    /// Width of the CLIP features (512).
    pub clip_dim: usize,
    /// Motion codes; class `num_vq` is END, `num_vq + 1` PAD (only in `tok_emb`).
    pub num_vq: usize,
    /// Longest sequence (sentence token + codes), 51 released.
    pub block_size: usize,
    /// GPT blocks in `trans_base`.
    pub num_layers_base: usize,
    /// GPT blocks in `trans_head`.
    pub num_layers_head: usize,
    /// Motion-word cross-attention blocks.
    pub num_layers_cross: usize,
    /// MLP hidden width over `embed_dim`.
    pub fc_rate: usize,
    /// Attention heads (metadata `n_head`, default 16: not recoverable from shapes).
    pub n_head: usize,
    /// CLIP word positions the cross mask was built for (77), when the checkpoint has the mask.
    pub word_positions: Option<usize>,
}

fn count(store: &WeightStore, prefix: &str) -> usize {
    (0..).take_while(|i| store.contains(&format!("{prefix}.{i}.ln1.weight"))).count()
}

fn shape2(store: &WeightStore, name: &str) -> Result<(usize, usize)> {
    match store.get(name)?.shape.as_slice() {
        &[a, b] => Ok((a, b)),
        s => Err(Error::Shape { name: name.into(), expected: "a 2-D matrix".into(), got: format!("{s:?}") }),
    }
}

impl TransformerConfig {
    /// Reads the configuration of the state_dict in `store` (official key names, no prefix).
    pub fn from_store(store: &WeightStore) -> Result<Self> {
        let (tok_rows, embed_dim) = shape2(store, "trans_base.tok_emb.weight")?;
        let (head_rows, head_in) = shape2(store, "trans_head.head.weight")?;
        let (_, clip_dim) = shape2(store, "trans_base.cond_emb.weight")?;
        if head_rows < 2 || head_in != embed_dim || tok_rows < head_rows {
            return Err(Error::Shape {
                name: "trans_head.head.weight".into(),
                expected: format!("[num_vq + 1, {embed_dim}] with num_vq + 1 <= tok_emb rows ({tok_rows})"),
                got: format!("[{head_rows}, {head_in}]"),
            });
        }
        // The schema's sources, in its order (weights_schema/transformer.json), so the engine
        // runs the block_size `inspect` reports.
        let block_size = [("trans_base.pos_embed.embed", 0), ("trans_base.pos_embedding.weight", 0), ("trans_base.blocks.0.attn.mask", 2)]
            .into_iter()
            .find_map(|(k, d)| store.shape(k).and_then(|s| s.get(d).copied()))
            .or_else(|| store.meta_usize("block_size"))
            .unwrap_or(51);
        let num_layers_base = count(store, "trans_base.blocks");
        let num_layers_head = count(store, "trans_head.blocks");
        let num_layers_cross = count(store, "trans_base.cross_att");
        let mlp = if num_layers_base > 0 { "trans_base.blocks.0.mlp.0.weight" } else { "trans_head.blocks.0.mlp.0.weight" };
        let (hidden, _) = shape2(store, mlp)?;
        let n_head = store.meta_usize("n_head").unwrap_or(16);
        if n_head == 0 || embed_dim % n_head != 0 {
            return Err(Error::invalid(format!("{}: n_head {n_head} does not divide embed_dim {embed_dim}", store.path.display())));
        }
        // The attention kernels take head dims that are whole quads, up to 128 (as the schema).
        let hd = embed_dim / n_head;
        if !hd.is_multiple_of(4) || hd > 128 {
            return Err(Error::invalid(format!(
                "{}: n_head {n_head} gives head dim {hd} (embed_dim {embed_dim}); attention needs a head dim that is a multiple of 4 up to 128",
                store.path.display()
            )));
        }
        if hidden % embed_dim != 0 {
            return Err(Error::Shape { name: mlp.into(), expected: format!("rows a multiple of {embed_dim}"), got: format!("{hidden}") });
        }
        Ok(TransformerConfig {
            embed_dim,
            clip_dim,
            num_vq: head_rows - 1,
            block_size,
            num_layers_base,
            num_layers_head,
            num_layers_cross,
            fc_rate: hidden / embed_dim,
            n_head,
            word_positions: store.shape("trans_base.cross_att.0.attn.mask").and_then(|s| s.last().copied()),
        })
    }

    /// The END class id.
    pub fn end_id(&self) -> u32 {
        self.num_vq as u32
    }
    /// Width of one head.
    pub fn head_dim(&self) -> usize {
        self.embed_dim / self.n_head
    }
    /// Logit classes (codes + END).
    pub fn classes(&self) -> usize {
        self.num_vq + 1
    }
    /// GPT blocks of both trunks.
    pub fn num_layers(&self) -> usize {
        self.num_layers_base + self.num_layers_head
    }
}

/// The fixed sinusoidal table (`PositionEmbedding`): `pe[j, 2i] = sin(j w_i)`, `pe[j, 2i+1] =
/// cos(j w_i)` with `w_i = 10000^(-2i/dim)`, used when the checkpoint lacks `pos_embed.embed`.
pub fn sinusoidal_table(rows: usize, dim: usize) -> Vec<f32> {
    let mut pe = vec![0f32; rows * dim];
    for j in 0..rows {
        for i in 0..dim.div_ceil(2) {
            let w = (10000f64).powf(-((2 * i) as f64) / dim as f64);
            let a = j as f64 * w;
            pe[j * dim + 2 * i] = a.sin() as f32;
            if 2 * i + 1 < dim {
                pe[j * dim + 2 * i + 1] = a.cos() as f32;
            }
        }
    }
    pe
}
