//! The one validator of weights files. `inspect`, `convert` (before it writes), `synth` and
//! every load (the engine, `encode`/`decode`/`reconstruct`, `sample`, `embed-text`, `plan`)
//! call [`validate_all`], so a file one of them calls valid the others load, and a file a load
//! refuses `inspect` refuses with the same words.
//!
//! A file is valid when each component matches its schema (`weights_schema/*.json`: tensors,
//! shapes, dtypes, and the sizes the model can run), the components fit together, the metadata
//! agrees with the tensors, every float is finite, and the feature statistics can be used.

use crate::error::{Error, Result};
use crate::io::bundle::{assign, detect, keeps_f32, stored_dtype, Dataset, EVALUATOR_FORMAT, SINGLE_FORMAT, STATS};
use crate::io::synth::BUNDLE_FORMAT;
use crate::io::finite;
use crate::io::schema::{check_table, Component, Config, ShapeTable};
use crate::io::weights::{DType, StoredTensor, WeightStore};
use std::collections::BTreeMap;

/// Tensors with non-finite values named one by one; the rest are counted.
const NAMED_NON_FINITE: usize = 8;

/// Validates every component of a file, its metadata, values and statistics, reporting all
/// problems at once in one [`Error::Schema`].
pub fn validate_all(store: &WeightStore) -> Result<BTreeMap<Component, Config>> {
    let (parts, leftovers) = assign(store);
    let mut problems = Vec::new();
    if parts.is_empty() {
        problems.push("no known component (CLIP text, VQ-VAE or transformer) found".to_string());
    }
    let mut configs = BTreeMap::new();
    for part in &parts {
        let table: ShapeTable = part
            .names
            .iter()
            .map(|(name, key)| {
                let t = &store.tensors[*key];
                (name.clone(), (t.dtype, t.shape.clone()))
            })
            .collect();
        if let Some(cfg) = check_table(part.component, &table, &store.metadata, part.shown, &mut problems) {
            configs.insert(part.component, cfg);
        }
    }
    for k in leftovers {
        problems.push(format!("unexpected tensor `{k}` (belongs to no component)"));
    }
    let present: Vec<Component> = parts.iter().map(|p| p.component).collect();
    check_metadata(store, &present, &configs, &mut problems);
    check_stats(store, configs.get(&Component::Vqvae), &mut problems);
    check_consistency(&configs, &mut problems);
    check_finite(&store.tensors, &mut problems);
    if problems.is_empty() {
        Ok(configs)
    } else {
        Err(Error::Schema { path: store.path.clone(), problems })
    }
}

/// The check of a command that loads `needs` from a file: the whole file valid (refused with
/// the words `inspect` uses), then each needed component there.
pub fn for_load(store: &WeightStore, needs: &[Component]) -> Result<BTreeMap<Component, Config>> {
    let configs = validate_all(store)?;
    let present = detect(store);
    let missing: Vec<&str> = needs.iter().filter(|c| !present.contains(c)).map(|c| c.name()).collect();
    if !missing.is_empty() {
        let found: Vec<&str> = present.iter().map(|c| c.name()).collect();
        let found = if found.is_empty() { "none".to_string() } else { found.join(", ") };
        return Err(Error::format(
            &store.path,
            format!("holds no {} weights (components found: {found})", missing.join(" or ")),
        ));
    }
    Ok(configs)
}

/// Every float tensor must be finite (`mean` and `std` are checked as statistics): the first bad
/// element of each is named, by its multi-dimensional index.
pub fn check_finite<'a>(tensors: impl IntoIterator<Item = (&'a String, &'a StoredTensor)>, problems: &mut Vec<String>) {
    let mut bad = 0usize;
    for (name, t) in tensors {
        if STATS.contains(&name.as_str()) {
            continue;
        }
        let found = finite::first_non_finite(t);
        t.bytes.release();
        if let Some((i, v)) = found {
            bad += 1;
            if bad <= NAMED_NON_FINITE {
                problems.push(format!(
                    "tensor `{name}`: {} at {} (weights must be finite)",
                    finite::name(v),
                    finite::index(&t.shape, i)
                ));
            }
        }
    }
    if bad > NAMED_NON_FINITE {
        problems.push(format!("{} more tensors hold non-finite values", bad - NAMED_NON_FINITE));
    }
}

/// Metadata must agree with the tensors: `components` lists exactly the components present,
/// each `config.NAME` is a JSON object of the sizes the file has, and `dataset` (or the
/// official `dataname`) names the dataset whose features the VQ-VAE and statistics have.
fn check_metadata(
    store: &WeightStore,
    present: &[Component],
    configs: &BTreeMap<Component, Config>,
    problems: &mut Vec<String>,
) {
    let m = &store.metadata;
    let by_name = |n: &str| Component::ALL.into_iter().find(|c| c.name() == n);
    if let Some(list) = m.get("components") {
        let listed: Vec<&str> = list.split(',').map(str::trim).filter(|s| !s.is_empty()).collect();
        for name in &listed {
            match by_name(name) {
                None => problems.push(format!(
                    "metadata `components`: unknown component `{name}` (known: clip_text, vqvae, transformer)"
                )),
                Some(c) if !present.contains(&c) => {
                    problems.push(format!("metadata `components` lists {c}, but the file holds no {c} tensors"))
                }
                Some(_) => {}
            }
        }
        for c in present {
            if !listed.contains(&c.name()) {
                problems.push(format!("metadata `components` = {list:?} does not list the {c} the file holds"));
            }
        }
    }
    for (key, value) in m {
        let Some(name) = key.strip_prefix("config.") else { continue };
        let Some(c) = by_name(name) else {
            problems.push(format!("metadata `{key}`: unknown component `{name}`"));
            continue;
        };
        let sizes: BTreeMap<String, usize> = match serde_json::from_str(value) {
            Ok(s) => s,
            Err(e) => {
                problems.push(format!("metadata `{key}` is not a JSON object of sizes: {e}"));
                continue;
            }
        };
        if !present.contains(&c) {
            problems.push(format!("metadata `{key}` describes a {c}, but the file holds no {c} tensors"));
            continue;
        }
        let Some(cfg) = configs.get(&c) else { continue };
        for (sym, want) in &sizes {
            match cfg.get(sym) {
                None => problems.push(format!("metadata `{key}`: `{sym}` is not a {c} size")),
                Some(got) if got != *want => {
                    problems.push(format!("metadata `{key}` says {sym} = {want}, but the file has {sym} = {got}"))
                }
                Some(_) => {}
            }
        }
    }
    if let Some(f) = m.get("format").filter(|f| f.as_str() == EVALUATOR_FORMAT) {
        problems.push(format!("metadata `format` = {f:?}: a T2M evaluator (for `attt2m eval --evaluator`), not AttT2M weights"));
    } else if let Some(f) = m.get("format").filter(|f| f.starts_with("attt2m-")) {
        // Others' tags (HuggingFace's "pt", the fixtures' class names) say nothing about ours.
        // A single component's tag on a bundle is a contradiction; a bundle's tag on one
        // component is a bundle's part (a component taken out of it) and reads as one.
        let bundle = present.len() > 1 || store.contains("mean");
        if f == SINGLE_FORMAT && bundle {
            problems.push(format!("metadata `format` = {f:?} (one component), but the file holds a bundle (format {BUNDLE_FORMAT:?})"));
        } else if f != SINGLE_FORMAT && f != BUNDLE_FORMAT {
            problems.push(format!("metadata `format` = {f:?} is not a format this attt2m reads ({BUNDLE_FORMAT:?}, {SINGLE_FORMAT:?}): written by a newer version?"));
        }
    }
    let ours = m.get("format").is_some_and(|f| f.starts_with("attt2m-"));
    if let Some(d) = m.get("dtype").filter(|_| ours) {
        // What `convert`/`synth --dtype` write: every float in that type but the f32 ones.
        let want = match d.as_str() {
            "f32" => Some(DType::F32),
            "f16" => Some(DType::F16),
            _ => None,
        };
        match want {
            None => problems.push(format!("metadata `dtype` = {d:?} is neither f32 nor f16")),
            Some(want) if stored_dtype(&store.tensors) != Some(want) => {
                // Named by the first float tensor of another type (one kept in f32 is no witness
                // against f16).
                let odd = store.tensors.iter().find(|(k, t)| t.dtype.is_float() && t.dtype != want && !(want == DType::F16 && keeps_f32(k)));
                match odd.or_else(|| store.tensors.iter().find(|(_, t)| t.dtype.is_float())) {
                    Some((k, t)) => problems.push(format!("metadata `dtype` = {d:?}, but tensor `{k}` is {}", t.dtype)),
                    None => problems.push(format!("metadata `dtype` = {d:?}, but the file holds no float weights")),
                }
            }
            Some(_) => {}
        }
    }
    for key in ["dataset", "dataname"] {
        let Some(v) = m.get(key) else { continue };
        let d = match Dataset::parse(v.trim().trim_matches('"')) {
            Ok(d) => d,
            Err(_) => {
                problems.push(format!("metadata `{key}` = {v:?} is neither t2m nor kit"));
                continue;
            }
        };
        let vq = configs.get(&Component::Vqvae).and_then(|c| c.get("out_channels"));
        let stats = store.tensors.get("mean").map(|t| t.numel());
        if let Some((what, n)) = vq.map(|n| ("the VQ-VAE decodes", n)).or(stats.map(|n| ("the statistics have", n))) {
            if n != d.channels() {
                problems.push(format!(
                    "metadata `{key}` = {d} ({}-d features), but {what} {n} channels",
                    d.channels()
                ));
            }
        }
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

/// `mean`/`std` must come together, be f32 vectors of a dataset's width (the VQ-VAE's
/// channels when there is one), the mean finite and the std finite and > 0.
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
        if t.dtype != DType::F32 {
            problems.push(format!("stats: `{s}` is {}, expected F32", t.dtype));
        }
        let want = vq.and_then(|c| c.get("out_channels"));
        match (t.shape.as_slice(), want) {
            ([n], Some(w)) if *n != w => {
                problems.push(format!("stats: `{s}` has {n} channels, the VQ-VAE decodes {w}"))
            }
            ([n], None) if Dataset::from_channels(*n).is_none() => {
                problems.push(format!("stats: `{s}` has {n} channels: neither t2m (263) nor kit (251)"))
            }
            ([_], _) => {}
            (other, _) => {
                problems.push(format!("stats: `{s}` has shape {other:?}, expected a vector"))
            }
        }
        if t.dtype.is_float() {
            if let Some(m) = finite::stats_problem(&t.to_f32(), &t.shape, *s == "std") {
                problems.push(format!("stats: `{s}` is {m}"));
            }
        }
    }
}
