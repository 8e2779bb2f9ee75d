//! One pass of validation of a component's tensors against a schema variant, with given symbol
//! overrides: symbols, derived strings, constraints, then every expected and unexpected key.

use super::infer::{infer_symbols, Outcome, Source};
use super::{expand_keys, expr, Component, Config, ShapeTable, Variant, Vars};
use std::collections::{BTreeMap, BTreeSet};

/// Checks `table` against `variant`; `value` is the config when every symbol was inferred.
pub fn check_variant(
    component: Component,
    variant: &Variant,
    table: &ShapeTable,
    metadata: &BTreeMap<String, String>,
    shown: &str,
    overrides: &Vars,
) -> Outcome<Option<Config>> {
    let schema = component.schema();
    let inferred = infer_symbols(variant, table, metadata, shown, overrides);
    let mut problems = inferred.problems;
    let done = |value, problems, complete, odd| Outcome { value, symbols: inferred.symbols.clone(), problems, complete, odd };
    if !inferred.complete {
        return done(None, problems, false, 0);
    }
    let mut cfg = Config::new(component, &variant.name, inferred.symbols.clone());
    for (name, d) in &variant.derived {
        let v = cfg.symbols.get(&d.from).copied().unwrap_or(0);
        match d.map.get(&v.to_string()) {
            Some(s) => {
                cfg.strings.insert(name.clone(), s.clone());
            }
            None => {
                let known: Vec<_> = d.map.iter().map(|(k, s)| format!("{k} → {s}")).collect();
                problems.push(format!("{} = {v} matches no {name} ({})", d.from, known.join(", ")))
            }
        }
    }
    // A failed constraint makes the later ones over the same symbols meaningless (a head count
    // of 0 would also be "division by zero" twice): each symbol is blamed once.
    let mut blamed: BTreeSet<String> = BTreeSet::new();
    for c in &variant.constraints {
        let syms = expr::symbols(c.check());
        if syms.iter().any(|s| blamed.contains(s)) {
            continue;
        }
        let failed = match expr::check(c.check(), &cfg.symbols) {
            Ok(true) => None,
            Ok(false) => Some(String::new()),
            Err(m) => Some(format!(": {m}")),
        };
        if let Some(how) = failed {
            let values: Vec<String> = syms.iter().filter_map(|s| describe(s, &cfg.symbols, &inferred.sources)).collect();
            let why = c.why().map(|w| format!("; {w}")).unwrap_or_default();
            problems.push(format!("constraint `{}` fails{how}: {}{why}", c.check(), values.join(", ")));
            blamed.extend(syms);
        }
    }
    let expected = match expand_keys(variant, &cfg.symbols) {
        Ok(e) => e,
        Err(m) => {
            problems.push(m);
            return done(None, problems, false, 0);
        }
    };
    let names: BTreeSet<&str> = expected.iter().map(|e| e.name.as_str()).collect();
    let mut odd = 0;
    for e in &expected {
        match table.get(&e.name) {
            None if e.optional => {}
            None => problems.push(format!("missing tensor `{shown}{}` (expected shape {:?})", e.name, e.shape)),
            Some((dt, shape)) => {
                if *shape != e.shape {
                    let hint = if shape.len() == 2 && shape[0] == e.shape[1] && shape[1] == e.shape[0] { " (transposed)" } else { "" };
                    let (mut a, mut b) = (shape.clone(), e.shape.clone());
                    a.sort_unstable();
                    b.sort_unstable();
                    odd += usize::from(a != b);
                    problems.push(format!("tensor `{shown}{}`: expected shape {:?}, got {:?}{hint}", e.name, e.shape, shape));
                }
                let allowed = if e.float { &schema.dtypes.float } else { &schema.dtypes.int };
                if !allowed.iter().any(|a| a == dt.name()) {
                    problems.push(format!("tensor `{shown}{}`: dtype {dt}, expected one of {}", e.name, allowed.join("/")));
                }
            }
        }
    }
    for k in table.keys() {
        if !names.contains(k.as_str()) && !schema.ignore.matches(k) {
            problems.push(format!("unexpected tensor `{shown}{k}`"));
        }
    }
    done(Some(cfg), problems, true, odd)
}

/// `n_head = 3 (metadata `n_head`)`, for a symbol a constraint uses.
fn describe(sym: &str, vars: &Vars, sources: &BTreeMap<String, Source>) -> Option<String> {
    let v = vars.get(sym)?;
    Some(match sources.get(sym) {
        Some(src) => format!("{sym} = {v} ({src})"),
        None => format!("{sym} = {v}"),
    })
}
