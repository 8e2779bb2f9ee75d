//! Machine-readable weight schemas (`weights_schema/*.json`, embedded at build time) and the
//! validator that checks a weights file against them.
//!
//! A schema lists every tensor of a component as a key template with a shape in config symbols
//! (`["width", "width", 3]`, ranges such as `"s": "2..2+down_t"`), says which keys are optional
//! buffers the engine rebuilds, and how each config symbol is inferred from shapes (or read from
//! metadata, with the official default). [`validate`] reports **all** problems at once.

mod check;
/// The expressions are the crate's (`crate::expr`: the shader preprocessor evaluates them too).
pub(crate) use crate::expr;
mod infer;

pub use crate::io::bundle::detect;
pub use crate::io::validate::validate_all;
pub use expr::Vars;
pub use infer::Source;

use crate::error::{Error, Result};
use crate::io::weights::{DType, WeightStore};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

/// The model components a weights file can hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Component {
    ClipText,
    Vqvae,
    Transformer,
}

impl Component {
    /// All components, in pipeline order.
    pub const ALL: [Component; 3] = [Component::ClipText, Component::Vqvae, Component::Transformer];

    /// The schema's name (`clip_text`, `vqvae`, `transformer`).
    pub fn name(self) -> &'static str {
        match self {
            Component::ClipText => "clip_text",
            Component::Vqvae => "vqvae",
            Component::Transformer => "transformer",
        }
    }

    /// The parsed schema of this component.
    pub fn schema(self) -> &'static Schema {
        static S: OnceLock<[Schema; 3]> = OnceLock::new();
        let all = S.get_or_init(|| {
            let parse = |name: &str, src: &str| -> Schema {
                serde_json::from_str(src)
                    .unwrap_or_else(|e| panic!("weights_schema/{name}.json is invalid: {e}"))
            };
            [
                parse("clip_text", include_str!("../../weights_schema/clip_text.json")),
                parse("vqvae", include_str!("../../weights_schema/vqvae.json")),
                parse("transformer", include_str!("../../weights_schema/transformer.json")),
            ]
        });
        &all[self as usize]
    }
}

impl std::fmt::Display for Component {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One schema file.
#[derive(Debug, Deserialize)]
pub struct Schema {
    pub component: String,
    pub description: String,
    /// Dict key of the official `.pth` checkpoint (`net`, `trans`).
    #[serde(default)]
    pub checkpoint_key: Option<String>,
    pub dtypes: DtypeRules,
    #[serde(default)]
    pub ignore: Ignore,
    pub variants: Vec<Variant>,
}

/// Which stored dtypes count as float / int.
#[derive(Debug, Deserialize)]
pub struct DtypeRules {
    pub float: Vec<String>,
    pub int: Vec<String>,
}

/// Keys that belong to the same checkpoint but not to this component (e.g. CLIP's vision tower).
#[derive(Debug, Default, Deserialize)]
pub struct Ignore {
    #[serde(default)]
    pub prefixes: Vec<String>,
    #[serde(default)]
    pub keys: Vec<String>,
}

impl Ignore {
    fn matches(&self, key: &str) -> bool {
        self.keys.iter().any(|k| k == key)
            || self.prefixes.iter().any(|p| key.starts_with(p.as_str()))
    }
}

/// A naming variant (OpenAI vs HuggingFace CLIP); VQ and transformer have one each.
#[derive(Debug, Deserialize)]
pub struct Variant {
    pub name: String,
    /// A key whose presence selects this variant.
    pub marker: String,
    pub symbols: Vec<SymbolRule>,
    #[serde(default)]
    pub derived: BTreeMap<String, Derived>,
    #[serde(default)]
    pub constraints: Vec<Constraint>,
    pub keys: Vec<KeyRule>,
}

/// A condition on symbols (`embed_dim % n_head == 0`), optionally with the reason the engine
/// needs it, which a failure message repeats.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
pub enum Constraint {
    Plain(String),
    Explained { check: String, why: String },
}

impl Constraint {
    /// The comparison.
    pub fn check(&self) -> &str {
        match self {
            Constraint::Plain(c) | Constraint::Explained { check: c, .. } => c,
        }
    }
    /// Why the engine needs it, if the schema says.
    pub fn why(&self) -> Option<&str> {
        match self {
            Constraint::Plain(_) => None,
            Constraint::Explained { why, .. } => Some(why),
        }
    }
}

/// How one config symbol is found: shapes first (`from`, `count`), then metadata, then default.
#[derive(Debug, Deserialize)]
pub struct SymbolRule {
    pub name: String,
    #[serde(default)]
    pub from: Vec<FromRule>,
    #[serde(default)]
    pub count: Option<CountRule>,
    #[serde(default)]
    pub meta: Option<String>,
    /// A number, or an expression in the symbols inferred before (`width/64`).
    #[serde(default)]
    pub default: Option<Dim>,
    #[serde(default)]
    pub note: Option<String>,
}

/// `shape(key)[dim]`, optionally mapped by `value` (an expression in `x`).
#[derive(Debug, Deserialize)]
pub struct FromRule {
    pub key: String,
    pub dim: usize,
    #[serde(default)]
    pub value: Option<String>,
}

/// The number of consecutive `i = start, start+1, ...` for which `key` exists.
#[derive(Debug, Deserialize)]
pub struct CountRule {
    pub key: String,
    pub start: usize,
}

/// A string symbol looked up from a numeric one (e.g. 263 → `t2m`).
#[derive(Debug, Deserialize)]
pub struct Derived {
    pub from: String,
    pub map: BTreeMap<String, String>,
}

/// A dimension: a number or an expression in symbols.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum Dim {
    N(usize),
    E(String),
}

/// One key template.
#[derive(Debug, Deserialize)]
pub struct KeyRule {
    pub key: String,
    pub shape: Vec<Dim>,
    #[serde(default)]
    pub ranges: BTreeMap<String, String>,
    #[serde(default)]
    pub optional: bool,
    /// `buffer` (rebuilt by the engine), `unused`, or absent for parameters.
    #[serde(default)]
    pub kind: Option<String>,
    /// Synthetic init: `fan_in` (default for weights), `bias`, `ones`, `zeros`, `embed`,
    /// `sinusoidal`, `tril`, `arange`.
    #[serde(default)]
    pub init: Option<String>,
    /// `float` (default) or `int`.
    #[serde(default)]
    pub dtype: Option<String>,
    #[serde(default)]
    pub note: Option<String>,
}

/// A concrete expected tensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpectedKey {
    pub name: String,
    pub shape: Vec<usize>,
    /// True for float weights, false for integer buffers.
    pub float: bool,
    pub optional: bool,
    pub kind: Option<String>,
    pub init: String,
}

/// Config inferred from a weights file.
#[derive(Debug, Clone, PartialEq)]
pub struct Config {
    pub component: Component,
    /// Schema variant (`official`, `openai`, `huggingface`).
    pub variant: String,
    /// Numeric symbols (`width`, `nb_code`, `n_head`, ...).
    pub symbols: BTreeMap<String, usize>,
    /// String symbols (`dataset`).
    pub strings: BTreeMap<String, String>,
}

impl Config {
    /// A config from known symbols (synthetic weights); no validation.
    pub fn new(component: Component, variant: &str, symbols: BTreeMap<String, usize>) -> Self {
        Config { component, variant: variant.into(), symbols, strings: BTreeMap::new() }
    }
    /// Symbol `name`, if known.
    pub fn get(&self, name: &str) -> Option<usize> {
        self.symbols.get(name).copied()
    }
    /// Symbol `name`, or an error naming it.
    pub fn req(&self, name: &str) -> Result<usize> {
        self.get(name).ok_or_else(|| {
            Error::invalid(format!("{} config has no symbol `{name}`", self.component))
        })
    }
    /// The dataset (`t2m` or `kit`) a VQ-VAE was built for.
    pub fn dataset(&self) -> Option<&str> {
        self.strings.get("dataset").map(String::as_str)
    }
    /// Typed VQ-VAE config.
    pub fn vqvae(&self) -> Result<VqConfig> {
        Ok(VqConfig {
            width: self.req("width")?,
            code_dim: self.req("code_dim")?,
            nb_code: self.req("nb_code")?,
            down_t: self.req("down_t")?,
            stride_t: self.req("stride_t")?,
            depth: self.req("depth")?,
            out_channels: self.req("out_channels")?,
            dilation_growth_rate: self.req("dilation_growth_rate")?,
        })
    }
    /// Typed transformer config.
    pub fn transformer(&self) -> Result<TransformerConfig> {
        Ok(TransformerConfig {
            embed_dim: self.req("embed_dim")?,
            clip_dim: self.req("clip_dim")?,
            num_vq: self.req("num_vq")?,
            block_size: self.req("block_size")?,
            num_layers: self.req("num_layers")?,
            num_layers_cross: self.req("num_layers_cross")?,
            fc_rate: self.req("fc_rate")?,
            n_head: self.req("n_head")?,
            word_len: self.req("word_len")?,
        })
    }
    /// Typed CLIP text config.
    pub fn clip(&self) -> Result<ClipConfig> {
        Ok(ClipConfig {
            width: self.req("width")?,
            layers: self.req("layers")?,
            vocab: self.req("vocab")?,
            context: self.req("context")?,
            embed_dim: self.req("embed_dim")?,
            heads: self.req("transformer_heads")?,
            huggingface_names: self.variant == "huggingface",
        })
    }
}

/// VQ-VAE hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VqConfig {
    pub width: usize,
    pub code_dim: usize,
    pub nb_code: usize,
    pub down_t: usize,
    pub stride_t: usize,
    pub depth: usize,
    /// 263 (HumanML3D) or 251 (KIT-ML).
    pub out_channels: usize,
    pub dilation_growth_rate: usize,
}

/// Transformer hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TransformerConfig {
    pub embed_dim: usize,
    pub clip_dim: usize,
    pub num_vq: usize,
    pub block_size: usize,
    pub num_layers: usize,
    pub num_layers_cross: usize,
    pub fc_rate: usize,
    pub n_head: usize,
    pub word_len: usize,
}

/// CLIP text-tower hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClipConfig {
    pub width: usize,
    pub layers: usize,
    pub vocab: usize,
    pub context: usize,
    pub embed_dim: usize,
    pub heads: usize,
    pub huggingface_names: bool,
}

/// Shapes and dtypes of a file's tensors: enough to validate without the data.
pub type ShapeTable = BTreeMap<String, (DType, Vec<usize>)>;

/// The shape table of a store.
pub fn shape_table(store: &WeightStore) -> ShapeTable {
    store.tensors.iter().map(|(k, t)| (k.clone(), (t.dtype, t.shape.clone()))).collect()
}

/// Validates one component (unprefixed names) and infers its config. Every problem — missing,
/// unexpected, mis-shaped or mis-typed tensors, failed constraints — is reported in one
/// [`Error::Schema`].
pub fn validate(component: Component, store: &WeightStore) -> Result<Config> {
    validate_table(component, &store.path, &shape_table(store), &store.metadata)
}

/// [`validate`] on a shape table (e.g. parsed from a key listing).
pub fn validate_table(
    component: Component,
    path: &Path,
    table: &ShapeTable,
    metadata: &BTreeMap<String, String>,
) -> Result<Config> {
    let mut problems = Vec::new();
    let cfg = check_table(component, table, metadata, "", &mut problems);
    match cfg {
        Some(c) if problems.is_empty() => Ok(c),
        _ => Err(Error::Schema { path: path.to_path_buf(), problems }),
    }
}

/// Core of validation: pushes problems (prefixed with the component) and returns the config
/// when symbols could be inferred. A file with problems is re-checked with the other sizes its
/// tensors offer ([`infer::search`]), so that one mis-shaped tensor is reported as itself.
/// `shown` is the prefix the table's names have in the file (`clip.` in a bundle), for messages.
pub(crate) fn check_table(
    component: Component,
    table: &ShapeTable,
    metadata: &BTreeMap<String, String>,
    shown: &str,
    problems: &mut Vec<String>,
) -> Option<Config> {
    let schema = component.schema();
    let Some(variant) = schema.variants.iter().find(|v| table.contains_key(&v.marker)) else {
        let markers: Vec<_> = schema.variants.iter().map(|v| format!("`{}`", v.marker)).collect();
        problems.push(format!("{component}: not a {component} file: none of {} present", markers.join(" / ")));
        return None;
    };
    let run = |overrides: &Vars| check::check_variant(component, variant, table, metadata, shown, overrides);
    let mut best = run(&Vars::new());
    if !best.problems.is_empty() {
        best = infer::search(variant, table, best, run);
    }
    problems.extend(best.problems.into_iter().map(|m| format!("{component}: {m}")));
    best.value
}

/// Every binding of a key rule's range variables (the Cartesian product of its ranges).
pub(crate) fn combos(rule: &KeyRule, vars: &Vars) -> std::result::Result<Vec<Vars>, String> {
    let mut combos: Vec<Vars> = vec![vars.clone()];
    for (name, r) in &rule.ranges {
        let (a, b) = expr::range(r, vars)?;
        combos = combos
            .into_iter()
            .flat_map(|v| {
                (a..b).map(move |i| {
                    let mut v = v.clone();
                    v.insert(name.clone(), i);
                    v
                })
            })
            .collect();
    }
    Ok(combos)
}

/// Expands every key template of `variant` with `vars`.
pub(crate) fn expand_keys(variant: &Variant, vars: &Vars) -> std::result::Result<Vec<ExpectedKey>, String> {
    let mut out = Vec::new();
    for rule in &variant.keys {
        for v in combos(rule, vars)? {
            let name = expr::expand(&rule.key, &v)?;
            let shape = rule
                .shape
                .iter()
                .map(|d| match d {
                    Dim::N(n) => Ok(*n),
                    Dim::E(e) => expr::eval_usize(e, &v),
                })
                .collect::<std::result::Result<Vec<_>, _>>()
                .map_err(|m| format!("shape of `{name}`: {m}"))?;
            let init = rule.init.clone().unwrap_or_else(|| {
                if name.ends_with("bias") {
                    "bias".into()
                } else {
                    "fan_in".into()
                }
            });
            out.push(ExpectedKey {
                name,
                shape,
                float: rule.dtype.as_deref() != Some("int"),
                optional: rule.optional,
                kind: rule.kind.clone(),
                init,
            });
        }
    }
    Ok(out)
}

/// Every tensor a component with `config` has (optional ones included, in schema order).
pub fn expected_keys(config: &Config) -> Result<Vec<ExpectedKey>> {
    let schema = config.component.schema();
    let variant = schema.variants.iter().find(|v| v.name == config.variant).ok_or_else(|| {
        Error::invalid(format!("{} schema has no variant `{}`", config.component, config.variant))
    })?;
    expand_keys(variant, &config.symbols).map_err(Error::invalid)
}
