//! Which components a weights file holds, and the bundle layout (see `weights_schema/README.md`).
//!
//! Bundle keys: the VQ-VAE and the transformer keep their official names (`vqvae.…`,
//! `trans_base.…`, `trans_head.…`; they never collide), the CLIP text tower lives under `clip.`
//! (OpenAI names), and the feature statistics are the f32 tensors `mean` and `std`. A file that
//! holds one component uses that component's own names with no prefix.

use crate::error::{Error, Result};
use crate::io::schema::{check_table, shape_table, Component, Config};
use crate::io::weights::WeightStore;
use std::collections::BTreeMap;

/// Prefix of the CLIP text tower inside a bundle.
pub const CLIP_PREFIX: &str = "clip.";
/// Names of the normalisation statistics inside a bundle.
pub const STATS: [&str; 2] = ["mean", "std"];

fn is_vq(k: &str) -> bool {
    k.starts_with("vqvae.")
}
fn is_trans(k: &str) -> bool {
    k.starts_with("trans_base.") || k.starts_with("trans_head.")
}
fn is_stat(k: &str) -> bool {
    STATS.contains(&k)
}
fn unprefixed_clip(store: &WeightStore) -> bool {
    Component::ClipText.schema().variants.iter().any(|v| store.contains(&v.marker))
}

/// The components present in `store` (a single-component file or a bundle).
pub fn detect(store: &WeightStore) -> Vec<Component> {
    let mut out = Vec::new();
    let keys = || store.tensors.keys();
    if keys().any(|k| k.starts_with(CLIP_PREFIX)) || unprefixed_clip(store) {
        out.push(Component::ClipText);
    }
    if keys().any(|k| is_vq(k)) {
        out.push(Component::Vqvae);
    }
    if keys().any(|k| is_trans(k)) {
        out.push(Component::Transformer);
    }
    out
}

/// True when the file is a bundle (CLIP under `clip.`, statistics, or several components).
pub fn is_bundle(store: &WeightStore) -> bool {
    detect(store).len() > 1
        || store.tensors.keys().any(|k| k.starts_with(CLIP_PREFIX) || is_stat(k))
}

/// Splits a file into per-component stores (names as the schema expects them) and the keys
/// that belong to none of them.
pub fn split(store: &WeightStore) -> (Vec<(Component, WeightStore)>, Vec<String>) {
    let mut parts = Vec::new();
    let prefixed_clip = store.tensors.keys().any(|k| k.starts_with(CLIP_PREFIX));
    let filtered = |f: &dyn Fn(&str) -> bool| WeightStore {
        path: store.path.clone(),
        tensors: store
            .tensors
            .iter()
            .filter(|(k, _)| f(k))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect(),
        metadata: store.metadata.clone(),
    };
    let mut leftovers = Vec::new();
    for c in detect(store) {
        let part = match c {
            Component::ClipText if prefixed_clip => store.sub(CLIP_PREFIX),
            // A CLIP-only file: every key not claimed by another component is CLIP's to judge.
            Component::ClipText => filtered(&|k| !is_vq(k) && !is_trans(k) && !is_stat(k)),
            Component::Vqvae => filtered(&is_vq),
            Component::Transformer => filtered(&is_trans),
        };
        parts.push((c, part));
    }
    let claimed = |k: &str| {
        is_vq(k)
            || is_trans(k)
            || is_stat(k)
            || (if prefixed_clip { k.starts_with(CLIP_PREFIX) } else { unprefixed_clip(store) })
    };
    for k in store.tensors.keys() {
        if !claimed(k) {
            leftovers.push(k.clone());
        }
    }
    (parts, leftovers)
}

/// Validates every component of a file (and the statistics of a bundle), reporting all
/// problems of all components in one [`Error::Schema`].
pub fn validate_all(store: &WeightStore) -> Result<BTreeMap<Component, Config>> {
    let (parts, leftovers) = split(store);
    let mut problems = Vec::new();
    if parts.is_empty() {
        problems.push("no known component (CLIP text, VQ-VAE or transformer) found".to_string());
    }
    let mut configs = BTreeMap::new();
    for (c, part) in &parts {
        if let Some(cfg) = check_table(*c, &shape_table(part), &part.metadata, "", &mut problems) {
            configs.insert(*c, cfg);
        }
    }
    for k in leftovers {
        problems.push(format!("unexpected tensor `{k}` (belongs to no component)"));
    }
    check_stats(store, configs.get(&Component::Vqvae), &mut problems);
    check_consistency(&configs, &mut problems);
    if problems.is_empty() {
        Ok(configs)
    } else {
        Err(Error::Schema { path: store.path.clone(), problems })
    }
}

/// Components of one bundle must fit together: the transformer predicts the VQ-VAE's codes and
/// reads CLIP's word (width) and sentence (embed_dim) features.
fn check_consistency(configs: &BTreeMap<Component, Config>, problems: &mut Vec<String>) {
    let get = |c: Component, s: &str| configs.get(&c).and_then(|cfg| cfg.get(s));
    let pairs = [
        ((Component::Transformer, "num_vq"), (Component::Vqvae, "nb_code")),
        ((Component::Transformer, "clip_dim"), (Component::ClipText, "width")),
        ((Component::Transformer, "clip_dim"), (Component::ClipText, "embed_dim")),
        ((Component::Transformer, "word_len"), (Component::ClipText, "context")),
    ];
    for ((ca, a), (cb, b)) in pairs {
        if let (Some(x), Some(y)) = (get(ca, a), get(cb, b)) {
            if x != y {
                problems.push(format!("bundle: {ca} {a} = {x} but {cb} {b} = {y}"));
            }
        }
    }
}

/// `mean`/`std` must come together, be f32 vectors and match the VQ-VAE's channel count.
fn check_stats(store: &WeightStore, vq: Option<&Config>, problems: &mut Vec<String>) {
    let present: Vec<_> = STATS.iter().filter(|s| store.contains(s)).collect();
    if present.is_empty() {
        return;
    }
    if present.len() == 1 {
        problems.push(format!("stats: `{}` without its partner", present[0]));
    }
    for s in present {
        let t = &store.tensors[*s];
        if t.dtype != crate::io::weights::DType::F32 {
            problems.push(format!("stats: `{s}` is {}, expected F32", t.dtype));
        }
        let want = vq.and_then(|c| c.get("out_channels"));
        match (t.shape.as_slice(), want) {
            ([n], Some(w)) if *n != w => {
                problems.push(format!("stats: `{s}` has {n} channels, the VQ-VAE decodes {w}"))
            }
            ([_], _) => {}
            (other, _) => {
                problems.push(format!("stats: `{s}` has shape {other:?}, expected a vector"))
            }
        }
    }
}

/// The component store of `c` inside `store`, or an error if absent.
pub fn component(store: &WeightStore, c: Component) -> Result<WeightStore> {
    split(store)
        .0
        .into_iter()
        .find(|(k, _)| *k == c)
        .map(|(_, s)| s)
        .ok_or_else(|| Error::format(&store.path, format!("file holds no {c} weights")))
}

/// The motion dataset a model was trained on; fixes the feature width.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dataset {
    /// HumanML3D, 263-d features.
    T2m,
    /// KIT-ML, 251-d features.
    Kit,
}

impl Dataset {
    /// Feature channels (263 or 251).
    pub fn channels(self) -> usize {
        match self {
            Dataset::T2m => 263,
            Dataset::Kit => 251,
        }
    }
    /// `t2m` or `kit`, as the official code and the metadata spell it.
    pub fn name(self) -> &'static str {
        match self {
            Dataset::T2m => "t2m",
            Dataset::Kit => "kit",
        }
    }
    /// Parses `t2m`/`humanml3d` or `kit`/`kit-ml`.
    pub fn parse(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "t2m" | "humanml3d" | "humanml" => Ok(Dataset::T2m),
            "kit" | "kit-ml" | "kitml" => Ok(Dataset::Kit),
            other => {
                Err(Error::invalid(format!("unknown dataset `{other}` (expected t2m or kit)")))
            }
        }
    }
    /// The dataset whose features have `channels` channels.
    pub fn from_channels(channels: usize) -> Option<Self> {
        [Dataset::T2m, Dataset::Kit].into_iter().find(|d| d.channels() == channels)
    }
}

impl std::str::FromStr for Dataset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Dataset::parse(s)
    }
}

impl std::fmt::Display for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
