//! `attt2m convert`: official checkpoints (`.pth` or safetensors) to one validated safetensors
//! file — a single component under its official names, or a bundle (layout in
//! `weights_schema/README.md`).
//!
//! CLIP is always written with OpenAI names: HuggingFace q/k/v projections are concatenated
//! into `in_proj_*` and `text_projection.weight` is transposed, both exact byte moves, so one
//! loader serves every source. Keys the schema ignores (vision tower, `logit_scale`) are dropped.

use crate::error::{Error, Result};
use crate::io::bundle::{self, Dataset, CLIP_PREFIX};
use crate::io::checkpoint::load_checkpoint_bytes_preferring;
use crate::io::schema::{self, expected_keys, Component, Config};
use crate::io::synth::BUNDLE_FORMAT;
use crate::io::validate;
use crate::io::weights::{write_safetensors, DType, StoredTensor, WeightStore};
use sha2::{Digest, Sha256};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

pub use crate::io::bundle::{keeps_f32, SINGLE_FORMAT};

/// Storage type of float weights in the output.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FloatDType {
    /// Each tensor as the input stores it (a conversion never doubles a file's size silently).
    #[default]
    Keep,
    /// f32 (f16/bf16 inputs widen exactly).
    F32,
    /// Round float weights to f16 — except the VQ codebook (nearest-code search is sensitive to
    /// rounding, and it is small) and `mean`/`std`, which stay f32.
    F16,
}

impl std::str::FromStr for FloatDType {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "keep" => Ok(FloatDType::Keep),
            "f32" | "float32" => Ok(FloatDType::F32),
            "f16" | "float16" | "half" => Ok(FloatDType::F16),
            o => Err(Error::invalid(format!("unknown dtype `{o}` (expected keep, f32 or f16)"))),
        }
    }
}

/// What to convert.
#[derive(Clone, Debug, Default)]
pub struct ConvertOptions {
    pub vqvae: Option<PathBuf>,
    pub transformer: Option<PathBuf>,
    pub clip: Option<PathBuf>,
    pub mean: Option<PathBuf>,
    pub std: Option<PathBuf>,
    pub dataset: Option<Dataset>,
    pub dtype: FloatDType,
    /// Overrides of the shape-invisible hyper-parameters (else input metadata, else the
    /// official defaults 16 / 8 / 3). A `.pth` carries no metadata, so e.g. a 4-head
    /// transformer checkpoint needs `n_head: Some(4)`.
    pub n_head: Option<usize>,
    pub transformer_heads: Option<usize>,
    pub dilation_growth_rate: Option<usize>,
    pub out: PathBuf,
}

/// What was written.
#[derive(Clone, Debug)]
pub struct ConvertReport {
    pub out: PathBuf,
    pub bundle: bool,
    pub configs: BTreeMap<Component, Config>,
    pub tensors: usize,
    pub bytes: usize,
}

/// Runs the conversion; validates the result against the schema before writing it atomically.
pub fn convert(opts: &ConvertOptions) -> Result<ConvertReport> {
    let inputs: Vec<(Component, &PathBuf)> = [
        (Component::ClipText, &opts.clip),
        (Component::Vqvae, &opts.vqvae),
        (Component::Transformer, &opts.transformer),
    ]
    .into_iter()
    .filter_map(|(c, p)| p.as_ref().map(|p| (c, p)))
    .collect();
    if inputs.is_empty() {
        return Err(Error::invalid("convert: give at least one of --vqvae, --transformer, --clip"));
    }
    if opts.mean.is_some() != opts.std.is_some() {
        return Err(Error::invalid("convert: --mean and --std go together"));
    }
    let bundle = inputs.len() > 1 || opts.mean.is_some();
    let mut tensors = BTreeMap::new();
    let mut meta = BTreeMap::new();
    let mut configs = BTreeMap::new();
    for (c, path) in &inputs {
        let (mut store, sha) = load_component(path, *c)?;
        let overrides = [
            (Component::Transformer, "n_head", opts.n_head),
            (Component::ClipText, "transformer_heads", opts.transformer_heads),
            (Component::Vqvae, "dilation_growth_rate", opts.dilation_growth_rate),
        ];
        for (oc, key, v) in overrides {
            if let (true, Some(v)) = (oc == *c, v) {
                store.metadata.insert(key.into(), v.to_string());
            }
        }
        let cfg = schema::validate(*c, &store)?;
        let mut part = keep_expected(&store, &cfg)?;
        // Non-finite weights are blamed on the input that holds them.
        let mut problems = Vec::new();
        validate::check_finite(&part, &mut problems);
        if !problems.is_empty() {
            return Err(Error::Schema { path: store.path.clone(), problems });
        }
        if *c == Component::ClipText && cfg.variant == "huggingface" {
            part = hf_clip_to_openai(&store.path, &part, &cfg)?;
        }
        let prefix = if bundle && *c == Component::ClipText { CLIP_PREFIX } else { "" };
        tensors.extend(part.into_iter().map(|(k, v)| (format!("{prefix}{k}"), v)));
        let file = path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
        meta.insert(format!("source.{c}"), file);
        meta.insert(format!("sha256.{c}"), sha);
        meta.insert(format!("config.{c}"), serde_json::to_string(&cfg.symbols).expect("numbers"));
        configs.insert(*c, cfg);
    }
    // Hyper-parameters invisible in shapes: the schema already took them from the input's
    // metadata or the official defaults.
    for (c, sym) in [
        (Component::Transformer, "n_head"),
        (Component::ClipText, "transformer_heads"),
        (Component::Vqvae, "dilation_growth_rate"),
        (Component::Vqvae, "bpst_heads"),
    ] {
        if let Some(v) = configs.get(&c).and_then(|cfg| cfg.get(sym)) {
            meta.insert(sym.into(), v.to_string());
        }
    }
    if let (Some(m), Some(s)) = (&opts.mean, &opts.std) {
        for (name, p) in [("mean", m), ("std", s)] {
            let (t, sha) = read_npy_vector(p, name == "std")?;
            meta.insert(
                format!("source.{name}"),
                p.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
            );
            meta.insert(format!("sha256.{name}"), sha);
            tensors.insert(name.to_string(), t);
        }
    }
    if let Some(d) = resolve_dataset(opts, &configs, &tensors)? {
        meta.insert("dataset".into(), d.name().into());
    }
    meta.insert("format".into(), if bundle { BUNDLE_FORMAT } else { SINGLE_FORMAT }.into());
    meta.insert(
        "components".into(),
        configs.keys().map(|c| c.name()).collect::<Vec<_>>().join(","),
    );
    match opts.dtype {
        FloatDType::F16 => cast_floats_f16(&mut tensors, keeps_f32),
        FloatDType::F32 => widen_floats_f32(&mut tensors),
        FloatDType::Keep => {}
    }
    // What the tensors are (a mixed input gets no `dtype`).
    if let Some(d) = bundle::stored_dtype(&tensors) {
        meta.insert("dtype".into(), d.name().to_ascii_lowercase());
    }
    let out_store = WeightStore::from_parts(&opts.out, tensors, meta);
    let configs = schema::validate_all(&out_store)?;
    write_safetensors(&opts.out, &out_store.tensors, &out_store.metadata)?;
    Ok(ConvertReport {
        out: opts.out.clone(),
        bundle,
        configs,
        tensors: out_store.tensors.len(),
        bytes: out_store.nbytes(),
    })
}

/// The dataset from the VQ-VAE's channels, the statistics and `--dataset`, which must agree.
fn resolve_dataset(
    opts: &ConvertOptions,
    configs: &BTreeMap<Component, Config>,
    tensors: &BTreeMap<String, StoredTensor>,
) -> Result<Option<Dataset>> {
    let mut found: Vec<(String, Dataset)> = Vec::new();
    if let Some(d) = configs.get(&Component::Vqvae).and_then(|c| c.dataset()) {
        found.push(("the VQ-VAE".into(), Dataset::parse(d)?));
    }
    if let Some(t) = tensors.get("mean") {
        match Dataset::from_channels(t.numel()) {
            Some(d) => found.push(("--mean".into(), d)),
            None => {
                return Err(Error::invalid(format!(
                    "--mean has {} channels: neither t2m (263) nor kit (251)",
                    t.numel()
                )))
            }
        }
    }
    if let Some(d) = opts.dataset {
        found.push(("--dataset".into(), d));
    }
    if let Some((src, d)) = found.iter().find(|(_, d)| *d != found[0].1) {
        return Err(Error::invalid(format!(
            "dataset conflict: {} says {}, {src} says {d}",
            found[0].0, found[0].1
        )));
    }
    Ok(found.first().map(|(_, d)| *d))
}

/// Reads one input (a torch zip checkpoint or safetensors, told apart by content) and returns
/// the component's tensors with schema names, plus the file's sha256.
pub fn load_component(path: &Path, c: Component) -> Result<(WeightStore, String)> {
    let bytes = crate::io::read_file(path)?;
    let sha = hex(&Sha256::digest(&bytes));
    let store = if bytes.starts_with(b"PK\x03\x04") {
        let key = c.schema().checkpoint_key.as_deref().unwrap_or("state_dict");
        let tensors = load_checkpoint_bytes_preferring(path, &bytes, key)?;
        WeightStore::from_parts(path, tensors, BTreeMap::new())
    } else {
        WeightStore::from_bytes(path, &bytes)?
    };
    if !bundle::detect(&store).contains(&c) {
        return Err(Error::format(
            path,
            format!("holds no {c} weights (found: {:?})", bundle::detect(&store)),
        ));
    }
    Ok((bundle::component(&store, c)?, sha))
}

/// The tensors of `store` that the schema expects (drops ignored keys such as the vision tower).
fn keep_expected(store: &WeightStore, cfg: &Config) -> Result<BTreeMap<String, StoredTensor>> {
    let names: BTreeSet<String> = expected_keys(cfg)?.into_iter().map(|e| e.name).collect();
    Ok(store
        .tensors
        .iter()
        .filter(|(k, _)| names.contains(*k))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect())
}

/// Renames a HuggingFace CLIP text tower to OpenAI names (exact: concatenation and transpose).
pub fn hf_clip_to_openai(
    path: &Path,
    t: &BTreeMap<String, StoredTensor>,
    cfg: &Config,
) -> Result<BTreeMap<String, StoredTensor>> {
    let get =
        |k: &str| t.get(k).ok_or_else(|| Error::format(path, format!("missing tensor `{k}`")));
    let mut out = BTreeMap::new();
    let mv = |out: &mut BTreeMap<String, StoredTensor>, from: &str, to: &str| -> Result<()> {
        out.insert(to.to_string(), get(from)?.clone());
        Ok(())
    };
    mv(&mut out, "text_model.embeddings.token_embedding.weight", "token_embedding.weight")?;
    mv(&mut out, "text_model.embeddings.position_embedding.weight", "positional_embedding")?;
    for i in 0..cfg.req("layers")? {
        let (h, o) =
            (format!("text_model.encoder.layers.{i}"), format!("transformer.resblocks.{i}"));
        for (suffix, osuffix) in [("weight", "in_proj_weight"), ("bias", "in_proj_bias")] {
            let parts = ["q", "k", "v"].map(|p| format!("{h}.self_attn.{p}_proj.{suffix}"));
            let qkv = parts.iter().map(|p| get(p)).collect::<Result<Vec<_>>>()?;
            out.insert(format!("{o}.attn.{osuffix}"), concat_rows(path, &qkv)?);
        }
        for (a, b) in [
            ("self_attn.out_proj", "attn.out_proj"),
            ("layer_norm1", "ln_1"),
            ("layer_norm2", "ln_2"),
            ("mlp.fc1", "mlp.c_fc"),
            ("mlp.fc2", "mlp.c_proj"),
        ] {
            for s in ["weight", "bias"] {
                mv(&mut out, &format!("{h}.{a}.{s}"), &format!("{o}.{b}.{s}"))?;
            }
        }
    }
    for s in ["weight", "bias"] {
        mv(&mut out, &format!("text_model.final_layer_norm.{s}"), &format!("ln_final.{s}"))?;
    }
    out.insert("text_projection".into(), transpose2(get("text_projection.weight")?));
    Ok(out)
}

/// Concatenates tensors along dim 0 (same dtype and trailing dims).
fn concat_rows(path: &Path, ts: &[&StoredTensor]) -> Result<StoredTensor> {
    let first = ts[0];
    if ts.iter().any(|t| t.dtype != first.dtype || t.shape[1..] != first.shape[1..]) {
        return Err(Error::format(path, "q/k/v projections differ in dtype or shape"));
    }
    let mut shape = first.shape.clone();
    shape[0] = ts.iter().map(|t| t.shape[0]).sum();
    let bytes: Vec<u8> = ts.iter().flat_map(|t| t.bytes.iter().copied()).collect();
    Ok(StoredTensor { dtype: first.dtype, shape, bytes: bytes.into() })
}

/// Transposes a 2-D tensor, moving whole elements.
fn transpose2(t: &StoredTensor) -> StoredTensor {
    let (r, c, es) = (t.shape[0], t.shape[1], t.dtype.size());
    let mut bytes = vec![0u8; t.bytes.len()];
    for i in 0..r {
        for j in 0..c {
            let (s, d) = ((i * c + j) * es, (j * r + i) * es);
            bytes[d..d + es].copy_from_slice(&t.bytes[s..s + es]);
        }
    }
    StoredTensor { dtype: t.dtype, shape: vec![c, r], bytes: bytes.into() }
}

/// Widens every f16/bf16 tensor to f32 (exactly).
pub fn widen_floats_f32(tensors: &mut BTreeMap<String, StoredTensor>) {
    for t in tensors.values_mut() {
        if t.dtype.is_float() && t.dtype != DType::F32 {
            *t = StoredTensor::from_f32(&t.shape, &t.to_f32());
        }
    }
}

/// Rounds every float tensor to f16 except those `keep` names.
pub fn cast_floats_f16(tensors: &mut BTreeMap<String, StoredTensor>, keep: impl Fn(&str) -> bool) {
    for (k, t) in tensors.iter_mut() {
        if t.dtype.is_float() && t.dtype != DType::F16 && !keep(k) {
            *t = StoredTensor::from_f16(&t.shape, &t.to_f32());
        }
    }
}

/// A 1-D f32 (or f64, narrowed) `.npy` array of feature statistics as a tensor, plus the
/// file's sha256; a mean must be finite, a std finite and > 0.
fn read_npy_vector(path: &Path, is_std: bool) -> Result<(StoredTensor, String)> {
    let bytes = crate::io::read_file(path)?;
    let sha = hex(&Sha256::digest(&bytes));
    let bad = |m: String| Error::format(path, m);
    let open = || npyz::NpyFile::new(&bytes[..]).map_err(|e| bad(format!("not a .npy file: {e}")));
    let f = open()?;
    let shape: Vec<u64> = f.shape().to_vec();
    if shape.len() != 1 {
        return Err(bad(format!("expected a 1-D array, got shape {shape:?}")));
    }
    let v: Vec<f32> = match f.into_vec::<f32>() {
        Ok(v) => v,
        Err(_) => open()?
            .into_vec::<f64>()
            .map_err(|e| bad(format!("expected float32 or float64 values: {e}")))?
            .into_iter()
            .map(|x| x as f32)
            .collect(),
    };
    crate::io::finite::check_stats_file(path, &v, &[v.len()], is_std)?;
    Ok((StoredTensor::from_f32(&[v.len()], &v), sha))
}

/// Lower-case hex of a digest.
pub fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}
