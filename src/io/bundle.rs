//! Which components a weights file holds, and the bundle layout (see `weights_schema/README.md`).
//!
//! Bundle keys: the VQ-VAE and the transformer keep their official names (`vqvae.…`,
//! `trans_base.…`, `trans_head.…`; they never collide), the CLIP text tower lives under `clip.`
//! (OpenAI names), and the feature statistics are the f32 tensors `mean` and `std`. A file that
//! holds one component uses that component's own names with no prefix.

use crate::error::{Error, Result};
use crate::io::schema::Component;
use crate::io::weights::{DType, StoredTensor, WeightStore};

/// Prefix of the CLIP text tower inside a bundle.
pub const CLIP_PREFIX: &str = "clip.";
/// Names of the normalisation statistics inside a bundle.
pub const STATS: [&str; 2] = ["mean", "std"];
/// Format tag of a single-component file written by `convert`.
pub const SINGLE_FORMAT: &str = "attt2m-weights/1";
/// Format tag of a T2M evaluator file (`synth --evaluator`, `eval`'s safetensors form).
pub const EVALUATOR_FORMAT: &str = "t2m-evaluator";

/// Tensors never narrowed to f16: the VQ codebook and the statistics.
pub fn keeps_f32(name: &str) -> bool {
    name.ends_with("quantizer.codebook") || STATS.contains(&name)
}

/// The float storage the `dtype` metadata names for these tensors: F16 where every weight (each
/// float but those [`keeps_f32`] names) is F16, F32 where every float is F32, None for a mix.
pub fn stored_dtype(tensors: &std::collections::BTreeMap<String, StoredTensor>) -> Option<DType> {
    let floats = || tensors.iter().filter(|(_, t)| t.dtype.is_float());
    let mut weights = floats().filter(|(k, _)| !keeps_f32(k)).peekable();
    if weights.peek().is_some() && weights.all(|(_, t)| t.dtype == DType::F16) {
        Some(DType::F16)
    } else if floats().all(|(_, t)| t.dtype == DType::F32) {
        Some(DType::F32)
    } else {
        None
    }
}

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
    let (parts, leftovers) = assign(store);
    let parts = parts
        .into_iter()
        .map(|p| {
            let tensors = p.names.into_iter().map(|(name, key)| (name, store.tensors[key].clone())).collect();
            (p.component, WeightStore { path: store.path.clone(), tensors, metadata: store.metadata.clone() })
        })
        .collect();
    (parts, leftovers)
}

/// The keys of one component in a file.
pub(crate) struct Part<'a> {
    pub component: Component,
    /// The prefix its keys have in the file (`clip.` in a bundle), for messages.
    pub shown: &'static str,
    /// `(name the schema sees, key in the file)`.
    pub names: Vec<(String, &'a str)>,
}

/// Which component each key of `store` belongs to, and the keys that belong to none. Borrows
/// only: validation needs no tensor copies.
pub(crate) fn assign(store: &WeightStore) -> (Vec<Part<'_>>, Vec<String>) {
    let prefixed_clip = store.tensors.keys().any(|k| k.starts_with(CLIP_PREFIX));
    let keys = |f: &dyn Fn(&str) -> bool| -> Vec<(String, &str)> {
        store.tensors.keys().filter(|k| f(k)).map(|k| (k.clone(), k.as_str())).collect()
    };
    let mut parts = Vec::new();
    for c in detect(store) {
        let names = match c {
            Component::ClipText if prefixed_clip => store
                .tensors
                .keys()
                .filter_map(|k| k.strip_prefix(CLIP_PREFIX).map(|n| (n.to_string(), k.as_str())))
                .collect(),
            // A CLIP-only file: every key not claimed by another component is CLIP's to judge.
            Component::ClipText => keys(&|k| !is_vq(k) && !is_trans(k) && !is_stat(k)),
            Component::Vqvae => keys(&is_vq),
            Component::Transformer => keys(&is_trans),
        };
        let shown = if c == Component::ClipText && prefixed_clip { CLIP_PREFIX } else { "" };
        parts.push(Part { component: c, shown, names });
    }
    let claimed = |k: &str| {
        is_vq(k)
            || is_trans(k)
            || is_stat(k)
            || (if prefixed_clip { k.starts_with(CLIP_PREFIX) } else { unprefixed_clip(store) })
    };
    let leftovers = store.tensors.keys().filter(|k| !claimed(k)).cloned().collect();
    (parts, leftovers)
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
