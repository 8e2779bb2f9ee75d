//! Config symbols from a file: each from a tensor's shape, a count of keys, metadata or its
//! default (in the schema's order), and the search that keeps one odd tensor from defining a
//! symbol that every other tensor contradicts.
//!
//! A symbol such as `embed_dim` is read from one tensor (`tok_emb.weight` dim 1) but appears in
//! hundreds. If that one tensor is transposed, reading it blindly makes every correct tensor look
//! mis-shaped. So when a file has problems, the other values the file offers for each
//! shape-read symbol (its other sources, and the dims of every tensor whose shape is that symbol
//! alone) are tried, and the assignment with the fewest problems wins: the odd tensor is then
//! the one reported.

use super::expr::{self, Vars};
use super::{Dim, KeyRule, ShapeTable, SymbolRule, Variant};
use std::collections::BTreeMap;

/// Where a symbol's value came from, for messages.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Source {
    /// A dimension of a tensor.
    Tensor { key: String, dim: usize },
    /// How many consecutive keys of a template exist.
    Count(String),
    /// A metadata key.
    Meta(String),
    /// The schema's default.
    Default,
    /// The value most tensors agree on (the first source disagreed).
    Majority,
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Source::Tensor { key, dim } => write!(f, "`{key}` dim {dim}"),
            Source::Count(t) => write!(f, "count of `{t}`"),
            Source::Meta(k) => write!(f, "metadata `{k}`"),
            Source::Default => f.write_str("default"),
            Source::Majority => f.write_str("most tensors"),
        }
    }
}

/// The symbols of a variant as far as they could be inferred.
#[derive(Clone, Debug, Default)]
pub struct Inferred {
    pub symbols: Vars,
    pub sources: BTreeMap<String, Source>,
    /// Symbols that could not be inferred, and metadata that contradicts shapes.
    pub problems: Vec<String>,
    /// False when some symbol could not be inferred (nothing else can be checked then).
    pub complete: bool,
}

/// Infers every symbol of `variant` in order; `overrides` replace shape-read values (the search).
/// Tensor names in messages get the prefix `shown` they have in the file.
pub fn infer_symbols(variant: &Variant, table: &ShapeTable, meta: &BTreeMap<String, String>, shown: &str, overrides: &Vars) -> Inferred {
    let mut out = Inferred { complete: true, ..Default::default() };
    for rule in &variant.symbols {
        let got = match overrides.get(&rule.name) {
            Some(&v) => Ok((v, Source::Majority)),
            None => infer(rule, table, meta, shown, &out.symbols),
        };
        match got {
            Ok((v, src)) => {
                if let Some(m) = meta_disagrees(rule, v, &src, meta) {
                    out.problems.push(m);
                }
                out.symbols.insert(rule.name.clone(), v);
                out.sources.insert(rule.name.clone(), src);
            }
            Err(m) => {
                out.problems.push(format!("cannot infer `{}`: {m}", rule.name));
                out.complete = false;
            }
        }
    }
    out
}

/// A symbol read from shapes may also be given in metadata (`block_size`, `stride_t`): the two
/// must agree, else the file says two things and the engine would follow one of them.
fn meta_disagrees(rule: &SymbolRule, v: usize, src: &Source, meta: &BTreeMap<String, String>) -> Option<String> {
    if !matches!(src, Source::Tensor { .. } | Source::Count(_) | Source::Majority) {
        return None;
    }
    let k = rule.meta.as_ref()?;
    let s = meta.get(k)?;
    match parse_meta(s) {
        Ok(m) if m == v => None,
        Ok(m) => Some(format!("metadata `{k}` = {m} but the shapes give {} = {v} ({src})", rule.name)),
        Err(_) => Some(format!("metadata `{k}` = {s:?} is not an integer")),
    }
}

fn parse_meta(s: &str) -> Result<usize, std::num::ParseIntError> {
    s.trim().trim_matches('"').trim().parse()
}

/// `shape(key)[dim]` mapped by the rule's `value`, if `key` is present; the key is returned
/// with the prefix `shown` it has in the file.
fn from_value(f: &super::FromRule, table: &ShapeTable, shown: &str, vars: &Vars) -> Result<Option<(usize, String)>, String> {
    let key = expr::expand(&f.key, vars)?;
    let Some((_, shape)) = table.get(&key) else { return Ok(None) };
    let key = format!("{shown}{key}");
    let x = *shape.get(f.dim).ok_or_else(|| format!("tensor `{key}` has rank {}, needs dim {}", shape.len(), f.dim))?;
    let v = match &f.value {
        None => x,
        Some(e) => {
            let mut v = vars.clone();
            v.insert("x".into(), x);
            expr::eval_usize(e, &v).map_err(|m| format!("from `{key}` dim {} = {x}: {m}", f.dim))?
        }
    };
    Ok(Some((v, key)))
}

/// Infers one symbol: the first present `from` source, else `count`, else metadata, else default.
fn infer(rule: &SymbolRule, table: &ShapeTable, meta: &BTreeMap<String, String>, shown: &str, vars: &Vars) -> Result<(usize, Source), String> {
    let mut tried = Vec::new();
    for f in &rule.from {
        if let Some((v, key)) = from_value(f, table, shown, vars)? {
            return Ok((v, Source::Tensor { key, dim: f.dim }));
        }
        tried.push(format!("`{shown}{}`", expr::expand(&f.key, vars)?));
    }
    if let Some(c) = &rule.count {
        let mut n = 0usize;
        // Bounded so a forged file cannot make us loop for long.
        while n < 4096 {
            let mut v = vars.clone();
            v.insert("i".into(), c.start + n);
            if !table.contains_key(&expr::expand(&c.key, &v)?) {
                break;
            }
            n += 1;
        }
        return Ok((n, Source::Count(format!("{shown}{}", c.key))));
    }
    if let Some(k) = &rule.meta {
        if let Some(s) = meta.get(k) {
            return parse_meta(s)
                .map(|v| (v, Source::Meta(k.clone())))
                .map_err(|_| format!("metadata `{k}` = {s:?} is not an integer"));
        }
    }
    match &rule.default {
        Some(Dim::N(d)) => Ok((*d, Source::Default)),
        Some(Dim::E(e)) => expr::eval_usize(e, vars).map(|v| (v, Source::Default)).map_err(|m| {
            let set = rule.meta.as_ref().map(|k| format!("; set metadata `{k}`")).unwrap_or_default();
            format!("default `{e}`: {m}{set}")
        }),
        None => Err(format!("none of {} present", tried.join(", "))),
    }
}

/// The result of checking a file with one assignment of symbols.
pub struct Outcome<T> {
    pub value: T,
    pub symbols: Vars,
    pub problems: Vec<String>,
    pub complete: bool,
    /// Mis-shaped tensors whose shape is not even a permutation of the expected one.
    pub odd: usize,
}

impl<T> Outcome<T> {
    /// Lower is better: an assignment that lets every symbol be inferred beats one that does
    /// not, then fewer problems win, then the one whose mis-shaped tensors are only transposed
    /// (a codebook `[64, 32]` stored as `[32, 64]` is one transposed tensor, not one of 32 codes).
    fn score(&self) -> (bool, usize, usize) {
        (!self.complete, self.problems.len(), self.odd)
    }
}

/// Re-checks with other values of the shape-read symbols while that lowers the problem count
/// (coordinate descent, a few rounds: each round tries every candidate of every symbol).
pub fn search<T>(variant: &Variant, table: &ShapeTable, first: Outcome<T>, check: impl Fn(&Vars) -> Outcome<T>) -> Outcome<T> {
    let mut best = first;
    let mut overrides = Vars::new();
    for _round in 0..3 {
        let mut improved = false;
        for rule in variant.symbols.iter().filter(|r| !r.from.is_empty()) {
            for v in candidates(rule, variant, table, &best.symbols) {
                if best.symbols.get(&rule.name) == Some(&v) {
                    continue;
                }
                let mut o = overrides.clone();
                o.insert(rule.name.clone(), v);
                let out = check(&o);
                if out.score() < best.score() {
                    best = out;
                    overrides = o;
                    improved = true;
                }
            }
        }
        if !improved || best.problems.is_empty() {
            break;
        }
    }
    best
}

/// Values the file offers for `rule`'s symbol, most often seen first: every `from` source (and
/// its other dims, in case it is transposed), and the dims of every tensor whose schema shape is
/// the symbol alone at that position.
fn candidates(rule: &SymbolRule, variant: &Variant, table: &ShapeTable, vars: &Vars) -> Vec<usize> {
    let mut votes: BTreeMap<usize, usize> = BTreeMap::new();
    for f in &rule.from {
        if let Ok(Some((v, _))) = from_value(f, table, "", vars) {
            *votes.entry(v).or_default() += 1;
        }
        let rank = expr::expand(&f.key, vars).ok().and_then(|k| table.get(&k)).map_or(0, |(_, s)| s.len());
        for dim in (0..rank).filter(|&d| d != f.dim) {
            let other = super::FromRule { key: f.key.clone(), dim, value: f.value.clone() };
            if let Ok(Some((v, _))) = from_value(&other, table, "", vars) {
                votes.entry(v).or_default();
            }
        }
    }
    for k in &variant.keys {
        let dims: Vec<usize> =
            k.shape.iter().enumerate().filter(|(_, d)| matches!(d, Dim::E(e) if e.trim() == rule.name)).map(|(i, _)| i).collect();
        if dims.is_empty() {
            continue;
        }
        for name in key_names(k, vars) {
            if let Some((_, shape)) = table.get(&name).filter(|(_, s)| s.len() == k.shape.len()) {
                for &d in &dims {
                    *votes.entry(shape[d]).or_default() += 1;
                }
            }
        }
    }
    let mut v: Vec<(usize, usize)> = votes.into_iter().collect();
    v.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    v.into_iter().take(4).map(|(x, _)| x).collect()
}

/// The names a key template expands to under `vars` (none if a range or name cannot expand).
fn key_names(rule: &KeyRule, vars: &Vars) -> Vec<String> {
    super::combos(rule, vars).ok().unwrap_or_default().iter().filter_map(|v| expr::expand(&rule.key, v).ok()).collect()
}
