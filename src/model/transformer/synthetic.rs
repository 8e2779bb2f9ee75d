//! Seeded random transformer weights at any size described by a `state_dict_keys.txt` listing
//! (tests and benches of the full-size configuration without the released checkpoint).

use super::config::sinusoidal_table;
use crate::io::weights::{StoredTensor, WeightStore};
use crate::{Error, Result, Rng};
use std::collections::BTreeMap;

/// Parses `key (d0, d1, ...) dtype` lines of the `## Transformer` section of `listing`.
pub fn transformer_shapes(listing: &str) -> Result<Vec<(String, Vec<usize>)>> {
    let mut out = Vec::new();
    let mut inside = false;
    for line in listing.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            inside = h.starts_with("Transformer");
            continue;
        }
        if !inside || line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let (name, rest) = line.split_once(' ').ok_or_else(|| Error::invalid(format!("bad listing line `{line}`")))?;
        let dims = rest.split_once('(').and_then(|(_, r)| r.split_once(')')).map(|(d, _)| d);
        let dims = dims.ok_or_else(|| Error::invalid(format!("bad listing line `{line}`")))?;
        let shape = dims
            .split(',')
            .map(str::trim)
            .filter(|d| !d.is_empty())
            .map(|d| d.parse::<usize>().map_err(|_| Error::invalid(format!("bad dimension in `{line}`"))))
            .collect::<Result<Vec<_>>>()?;
        out.push((name.to_string(), shape));
    }
    if out.is_empty() {
        return Err(Error::invalid("no `## Transformer` section in the key listing"));
    }
    Ok(out)
}

/// A state_dict with those shapes: linears uniform in ±1/sqrt(in), norms near 1, small biases,
/// tril masks and the sinusoidal table, so activations stay in a realistic range at depth.
pub fn synthetic_transformer(shapes: &[(String, Vec<usize>)], n_head: usize, seed: u64) -> WeightStore {
    let mut rng = Rng::new(seed);
    let mut tensors = BTreeMap::new();
    for (name, shape) in shapes {
        let n: usize = shape.iter().product();
        let values: Vec<f32> = if name.ends_with("attn.mask") {
            let (r, c) = (shape[shape.len() - 2], shape[shape.len() - 1]);
            (0..n).map(|i| if (i % c) <= (i / c) % r { 1.0 } else { 0.0 }).collect()
        } else if name.ends_with("pos_embed.embed") {
            sinusoidal_table(shape[0], shape[shape.len() - 1])
        } else if name.contains(".ln") && name.ends_with(".weight") {
            (0..n).map(|_| 1.0 + rng.range(-0.1, 0.1)).collect()
        } else if name.ends_with(".bias") {
            rng.vec(n, 0.02)
        } else if shape.len() == 2 && !name.ends_with("tok_emb.weight") && !name.contains("pos_embedding") {
            rng.vec(n, 1.0 / (shape[1] as f32).sqrt())
        } else {
            rng.vec(n, 1.0)
        };
        tensors.insert(name.clone(), StoredTensor::from_f32(shape, &values));
    }
    let mut meta = BTreeMap::new();
    meta.insert("n_head".to_string(), n_head.to_string());
    WeightStore::from_parts("synthetic transformer", tensors, meta)
}
