//! Shader sources (plain WGSL under `shaders/`), a tiny `#ifdef` preprocessor for variants,
//! and compile-time constants read back from the source so dispatch geometry cannot drift.

/// One compute kernel: a shader file, an entry point and the preprocessor defines of its variant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Kernel {
    /// File stem under `shaders/`.
    pub shader: &'static str,
    /// Entry point.
    pub entry: &'static str,
    /// Defines switched on for this variant (e.g. `W_F16`).
    pub defines: &'static [&'static str],
}

/// `base` and then `extra` as one static define list. Each distinct combination is built once and
/// kept (the variants the engine dispatches are a small, fixed set), so kernels stay `Copy` keys
/// of the pipeline cache.
pub fn with_defines(base: &'static [&'static str], extra: &[&'static str]) -> &'static [&'static str] {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    if extra.is_empty() {
        return base;
    }
    static LISTS: OnceLock<Mutex<HashMap<Vec<&'static str>, &'static [&'static str]>>> = OnceLock::new();
    let key: Vec<&'static str> = base.iter().chain(extra).copied().collect();
    let mut lists = LISTS.get_or_init(Default::default).lock().unwrap();
    lists.entry(key.clone()).or_insert_with(|| Box::leak(key.into_boxed_slice()))
}

/// Every shader file, by stem. `tests/shaders.rs` validates each with naga.
pub const SOURCES: &[(&str, &str)] = &[
    ("common", include_str!("../../shaders/common.wgsl")),
    ("weight_io", include_str!("../../shaders/weight_io.wgsl")),
    ("words", include_str!("../../shaders/words.wgsl")),
    ("kv_io", include_str!("../../shaders/kv_io.wgsl")),
    ("attention_out", include_str!("../../shaders/attention_out.wgsl")),
    ("lanes", include_str!("../../shaders/lanes.wgsl")),
    ("linear_io", include_str!("../../shaders/linear_io.wgsl")),
    ("conv_io", include_str!("../../shaders/conv_io.wgsl")),
    ("subgroup_tile", include_str!("../../shaders/subgroup_tile.wgsl")),
    ("matmul", include_str!("../../shaders/matmul.wgsl")),
    ("matmul_sg", include_str!("../../shaders/matmul_sg.wgsl")),
    ("matmul_sg16", include_str!("../../shaders/matmul_sg16.wgsl")),
    ("gemv", include_str!("../../shaders/gemv.wgsl")),
    ("gemv_sg", include_str!("../../shaders/gemv_sg.wgsl")),
    ("gemv_wide", include_str!("../../shaders/gemv_wide.wgsl")),
    ("gemv_coop", include_str!("../../shaders/gemv_coop.wgsl")),
    ("conv1d", include_str!("../../shaders/conv1d.wgsl")),
    ("conv1d_sg", include_str!("../../shaders/conv1d_sg.wgsl")),
    ("layernorm_io", include_str!("../../shaders/layernorm_io.wgsl")),
    ("layernorm", include_str!("../../shaders/layernorm.wgsl")),
    ("layernorm_coop", include_str!("../../shaders/layernorm_coop.wgsl")),
    ("layernorm_sg", include_str!("../../shaders/layernorm_sg.wgsl")),
    ("activation", include_str!("../../shaders/activation.wgsl")),
    ("softmax", include_str!("../../shaders/softmax.wgsl")),
    ("attention", include_str!("../../shaders/attention.wgsl")),
    ("attention_sg", include_str!("../../shaders/attention_sg.wgsl")),
    ("attention_dec", include_str!("../../shaders/attention_dec.wgsl")),
    ("elementwise", include_str!("../../shaders/elementwise.wgsl")),
    ("gather", include_str!("../../shaders/gather.wgsl")),
    ("embedding", include_str!("../../shaders/embedding.wgsl")),
    ("upsample", include_str!("../../shaders/upsample.wgsl")),
    ("codebook", include_str!("../../shaders/codebook.wgsl")),
    ("sample", include_str!("../../shaders/sample.wgsl")),
    ("copy", include_str!("../../shaders/copy.wgsl")),
];

/// The raw source of a shader file. With `ATTT2M_SHADER_DIR` set (kernel development), files there
/// replace the embedded copies, so a kernel can be edited and re-benchmarked without a rebuild.
pub fn source(stem: &str) -> &'static str {
    let embedded = SOURCES
        .iter()
        .find(|(s, _)| *s == stem)
        .map(|(_, src)| *src)
        .unwrap_or_else(|| panic!("unknown shader `{stem}`"));
    shader_dir_override(stem).unwrap_or(embedded)
}

fn shader_dir_override(stem: &str) -> Option<&'static str> {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<HashMap<String, &'static str>>> = OnceLock::new();
    let dir = std::env::var_os("ATTT2M_SHADER_DIR")?;
    let mut cache = CACHE.get_or_init(Default::default).lock().unwrap();
    if let Some(src) = cache.get(stem) {
        return Some(src);
    }
    let path = std::path::Path::new(&dir).join(format!("{stem}.wgsl"));
    let text = std::fs::read_to_string(&path).ok()?;
    let leaked: &'static str = Box::leak(text.into_boxed_str());
    cache.insert(stem.to_string(), leaked);
    Some(leaked)
}

/// Snippets that are only ever included (`#include NAME`), never dispatched on their own.
pub const SNIPPETS: &[&str] = &["common", "weight_io", "words", "kv_io", "attention_out", "lanes", "linear_io", "conv_io", "subgroup_tile", "layernorm_io"];

/// The full WGSL of a kernel variant: `common.wgsl` prepended, `#include NAME` inlined,
/// `#ifdef NAME` / `#ifndef NAME` / `#else` / `#endif` lines resolved against `defines`
/// (`#ifdef A | B`: any of them; `#ifndef A | B`: none).
pub fn expand(kernel: &Kernel) -> String {
    let mut out = String::new();
    preprocess(source("common"), kernel.defines, &mut out);
    preprocess(source(kernel.shader), kernel.defines, &mut out);
    out
}

fn preprocess(src: &str, defines: &[&str], out: &mut String) {
    // Stack of (this branch active, parent active).
    let mut stack: Vec<(bool, bool)> = Vec::new();
    let active = |stack: &Vec<(bool, bool)>| stack.last().map(|&(a, p)| a && p).unwrap_or(true);
    for line in src.lines() {
        let t = line.trim_start();
        let any = |names: &str| names.split('|').any(|n| defines.contains(&n.trim()));
        if let Some(names) = t.strip_prefix("#ifdef ") {
            let parent = active(&stack);
            stack.push((any(names), parent));
        } else if let Some(names) = t.strip_prefix("#ifndef ") {
            let parent = active(&stack);
            stack.push((!any(names), parent));
        } else if t.starts_with("#else") {
            let top = stack.last_mut().expect("#else without #ifdef");
            top.0 = !top.0;
        } else if t.starts_with("#endif") {
            stack.pop().expect("#endif without #ifdef");
        } else if let Some(name) = t.strip_prefix("#include ") {
            if active(&stack) {
                preprocess(source(name.trim()), defines, out);
            }
        } else if active(&stack) {
            out.push_str(line);
            out.push('\n');
        } else {
            out.push('\n'); // keep line numbers for naga's error messages
        }
    }
    assert!(stack.is_empty(), "unterminated #ifdef");
}

/// Reads `const NAME: u32 = 4u;` from a shader's source (tile sizes live once, in the WGSL).
/// Memoised: launchers ask on every dispatch they record.
pub fn const_u32(stem: &'static str, name: &'static str) -> u32 {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    static CACHE: OnceLock<Mutex<HashMap<(&'static str, &'static str), u32>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(&v) = cache.lock().unwrap().get(&(stem, name)) {
        return v;
    }
    let v = parse_const_u32(stem, name);
    cache.lock().unwrap().insert((stem, name), v);
    v
}

fn parse_const_u32(stem: &str, name: &str) -> u32 {
    let src = source(stem);
    let pat = format!("const {name}: u32 =");
    let line = src
        .lines()
        .find(|l| l.trim_start().starts_with(&pat))
        .unwrap_or_else(|| panic!("shader `{stem}` has no `{pat}`"));
    let v = line.split('=').nth(1).unwrap().split(';').next().unwrap().trim().trim_end_matches('u');
    v.trim().parse().unwrap_or_else(|_| panic!("shader `{stem}`: bad constant `{name}`"))
}
