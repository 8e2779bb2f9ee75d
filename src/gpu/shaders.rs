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
    ("attention_params", include_str!("../../shaders/attention_params.wgsl")),
    ("attention_out", include_str!("../../shaders/attention_out.wgsl")),
    ("lanes", include_str!("../../shaders/lanes.wgsl")),
    ("linear_io", include_str!("../../shaders/linear_io.wgsl")),
    ("conv_io", include_str!("../../shaders/conv_io.wgsl")),
    ("subgroup_tile", include_str!("../../shaders/subgroup_tile.wgsl")),
    ("workgroup_tile", include_str!("../../shaders/workgroup_tile.wgsl")),
    ("matmul", include_str!("../../shaders/matmul.wgsl")),
    ("matmul_sg", include_str!("../../shaders/matmul_sg.wgsl")),
    ("matmul_wg", include_str!("../../shaders/matmul_wg.wgsl")),
    ("gemv", include_str!("../../shaders/gemv.wgsl")),
    ("gemv_sg", include_str!("../../shaders/gemv_sg.wgsl")),
    ("gemv_wide", include_str!("../../shaders/gemv_wide.wgsl")),
    ("gemv_coop", include_str!("../../shaders/gemv_coop.wgsl")),
    ("conv1d", include_str!("../../shaders/conv1d.wgsl")),
    ("conv1d_sg", include_str!("../../shaders/conv1d_sg.wgsl")),
    ("conv1d_wg", include_str!("../../shaders/conv1d_wg.wgsl")),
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
    ("gru", include_str!("../../shaders/gru.wgsl")),
    ("embedding", include_str!("../../shaders/embedding.wgsl")),
    ("upsample", include_str!("../../shaders/upsample.wgsl")),
    ("codebook", include_str!("../../shaders/codebook.wgsl")),
    ("sample", include_str!("../../shaders/sample.wgsl")),
    ("copy", include_str!("../../shaders/copy.wgsl")),
    ("subgroup_probe", include_str!("../../shaders/subgroup_probe.wgsl")),
    ("fma_peak", include_str!("../../shaders/fma_peak.wgsl")),
];

/// The raw source of a shader file: the embedded copy, or the development directory's
/// ([`load_shader_dir`]).
pub fn source(stem: &str) -> &'static str {
    let embedded = SOURCES
        .iter()
        .find(|(s, _)| *s == stem)
        .map(|(_, src)| *src)
        .unwrap_or_else(|| panic!("unknown shader `{stem}`"));
    match SHADER_DIR.get() {
        Some(Ok((_, dir))) => dir.iter().find(|(s, _)| *s == stem).map(|(_, src)| *src).expect("the directory holds every shader"),
        _ => embedded,
    }
}

/// Every shader of [`SOURCES`] read from `dir` (`DIR/<stem>.wgsl`), or the first that is missing
/// or unreadable as an error naming its path.
pub fn read_shader_dir(dir: &std::path::Path) -> crate::Result<Vec<(&'static str, String)>> {
    read_files(dir).map_err(|(path, e)| crate::Error::io(path, e))
}

fn read_files(dir: &std::path::Path) -> std::result::Result<Vec<(&'static str, String)>, (std::path::PathBuf, std::io::Error)> {
    SOURCES
        .iter()
        .map(|(stem, _)| {
            let path = dir.join(format!("{stem}.wgsl"));
            std::fs::read_to_string(&path).map(|text| (*stem, text)).map_err(|e| (path, e))
        })
        .collect()
}

/// Kernel development: every shader from `dir` (edited and re-benchmarked without a rebuild),
/// for the rest of the process ([`crate::gpu::RuntimeOptions::shader_dir`]; the command line
/// reads `ATTT2M_SHADER_DIR`). A file missing or unreadable there is an error naming its path,
/// not a silent fall back to the embedded copy (which would run other code than the one being
/// edited); start the directory from a copy of `shaders/`. None: nothing is read (the embedded
/// sources, unless an earlier device of this process named a directory). A second, different
/// directory in one process is an error.
pub fn load_shader_dir(dir: Option<&std::path::Path>) -> crate::Result<()> {
    let Some(dir) = dir.filter(|d| !d.as_os_str().is_empty()) else { return Ok(()) };
    let loaded = SHADER_DIR.get_or_init(|| {
        let files = read_files(dir)?;
        Ok((dir.to_path_buf(), files.into_iter().map(|(stem, text)| (stem, &*Box::leak(text.into_boxed_str()))).collect()))
    });
    match loaded {
        Ok((d, _)) if d == dir => Ok(()),
        Ok((d, _)) => Err(crate::Error::invalid(format!("shader directory {}: this process already runs the shaders of {}", dir.display(), d.display()))),
        Err((path, e)) => {
            let why = format!("{e} (a shader directory must hold every shader, as a copy of shaders/ does)");
            Err(crate::Error::io(path, std::io::Error::new(e.kind(), why)))
        }
    }
}

type ShaderDir = std::result::Result<(std::path::PathBuf, Vec<(&'static str, &'static str)>), (std::path::PathBuf, std::io::Error)>;

static SHADER_DIR: std::sync::OnceLock<ShaderDir> = std::sync::OnceLock::new();

/// The shaders compiled without wgpu's bounds checks by default ([`crate::gpu::Gpu::is_checked`]).
/// Each one's launcher gives `Graph::dispatch` the range of every binding from the op's spec
/// (gpu/bounds.rs; `Graph::dispatch` asserts it, tests/ops/bindings.rs tries each launcher with
/// out-of-range specs). Every launcher does, but two shaders stay checked: the gather, whose
/// map the launcher checks on the host but the kernel reads from device memory, and the per-query attention kernel
/// (`attention.wgsl`), which llvmpipe runs 1.4-2.8x faster with the checks than without
/// (docs/performance.md, "Bounds checks"). A new shader is checked until it is listed here.
pub const UNCHECKED_SHADERS: [&str; 23] = [
    "matmul", "matmul_sg", "matmul_wg", "gemv", "gemv_sg", "gemv_wide", "gemv_coop",
    "conv1d", "conv1d_sg", "conv1d_wg", "layernorm", "layernorm_sg", "layernorm_coop",
    "attention_sg", "attention_dec", "copy", "sample", "codebook", "embedding",
    "elementwise", "activation", "softmax", "upsample",
];

/// Whether `kernel` is compiled without wgpu's bounds checks by default ([`UNCHECKED_SHADERS`]).
pub fn compiled_unchecked(kernel: &Kernel) -> bool {
    UNCHECKED_SHADERS.contains(&kernel.shader)
}

/// Snippets that are only ever included (`#include NAME`), never dispatched on their own.
pub const SNIPPETS: &[&str] = &["common", "weight_io", "words", "kv_io", "attention_params", "attention_out", "lanes", "linear_io", "conv_io", "subgroup_tile", "workgroup_tile", "layernorm_io"];

/// The full WGSL of a kernel variant: `common.wgsl` prepended, `#include NAME` inlined,
/// `#ifdef NAME` / `#ifndef NAME` / `#else` / `#endif` lines resolved against `defines`
/// (`#ifdef A | B`: any of them; `#ifndef A | B`: none). Defines of the form `NAME=N` are integer
/// values (`LANES=16`: the subgroup width a kernel is built for, also emitted as `const LANES`);
/// with them `#let NAME = EXPR`, `#if EXPR` (a comparison such as `LANES >= 8`), `#for J in A..B` / `#endfor` (the
/// lines between repeated for J = A..B-1) and `$(EXPR)` in a line (replaced by its value) unroll
/// code that must be unrolled: `subgroupBroadcast` takes a constant lane.
pub fn expand(kernel: &Kernel) -> String {
    let mut out = String::new();
    let vars = define_values(kernel.defines);
    if let Some(l) = vars.get("LANES") {
        out.push_str(&format!("const LANES: u32 = {l}u;\n"));
    }
    preprocess(source("common"), kernel.defines, &vars, &mut out);
    preprocess(source(kernel.shader), kernel.defines, &vars, &mut out);
    out
}

/// The `NAME=N` defines as values.
fn define_values(defines: &[&str]) -> Vars {
    let mut vars: Vars = defines
        .iter()
        .filter_map(|d| d.split_once('='))
        .map(|(k, v)| (k.trim().to_string(), v.trim().parse().unwrap_or_else(|_| panic!("define `{k}={v}`: not an integer"))))
        .collect();
    // Butterfly reductions take log2(LANES) steps.
    if let Some(&l) = vars.get("LANES") {
        assert!(l.is_power_of_two(), "LANES={l}: not a power of two");
        vars.insert("LANES_LOG2".into(), l.trailing_zeros() as usize);
    }
    vars
}

/// The define `LANES=N` for kernels built for subgroups of `lanes` lanes (a static string, so
/// kernels stay `Copy` keys).
pub fn lanes_define(lanes: u32) -> &'static str {
    match lanes {
        4 => "LANES=4",
        8 => "LANES=8",
        16 => "LANES=16",
        32 => "LANES=32",
        64 => "LANES=64",
        _ => panic!("no kernels for subgroups of {lanes} lanes"),
    }
}

/// The subgroup widths the lane-generic kernels are built for.
pub const LANE_WIDTHS: [u32; 5] = [4, 8, 16, 32, 64];

use crate::expr::{self, Vars};

fn preprocess(src: &str, defines: &[&str], vars: &Vars, out: &mut String) {
    let lines: Vec<&str> = src.lines().collect();
    preprocess_lines(&lines, defines, vars, out);
}

fn preprocess_lines(lines: &[&str], defines: &[&str], vars: &Vars, out: &mut String) {
    // `#let NAME = EXPR` adds to the values for the rest of this file and what it includes.
    let mut vars = vars.clone();
    let vars = &mut vars;
    // Stack of (this branch active, parent active).
    let mut stack: Vec<(bool, bool)> = Vec::new();
    let active = |stack: &Vec<(bool, bool)>| stack.last().map(|&(a, p)| a && p).unwrap_or(true);
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        i += 1;
        let t = line.trim_start();
        let any = |names: &str| names.split('|').any(|n| defines.contains(&n.trim()));
        if let Some(names) = t.strip_prefix("#ifdef ") {
            let parent = active(&stack);
            stack.push((any(names), parent));
        } else if let Some(names) = t.strip_prefix("#ifndef ") {
            let parent = active(&stack);
            stack.push((!any(names), parent));
        } else if let Some(def) = t.strip_prefix("#let ") {
            if active(&stack) {
                let (name, e) = def.split_once('=').unwrap_or_else(|| panic!("`#let {def}`: not `#let NAME = EXPR`"));
                let v = expr::eval_usize(e, vars).unwrap_or_else(|err| panic!("`#let {def}`: {err}"));
                vars.insert(name.trim().to_string(), v);
            }
            out.push('\n');
        } else if let Some(cond) = t.strip_prefix("#if ") {
            let parent = active(&stack);
            let on = parent && expr::check(cond, vars).unwrap_or_else(|e| panic!("`#if {cond}`: {e}"));
            stack.push((on, parent));
        } else if t.starts_with("#else") {
            let top = stack.last_mut().expect("#else without #ifdef");
            top.0 = !top.0;
        } else if t.starts_with("#endif") {
            stack.pop().expect("#endif without #ifdef");
        } else if let Some(head) = t.strip_prefix("#for ") {
            // The body runs to the matching #endfor.
            let (start, mut depth) = (i, 1);
            while depth > 0 {
                let l = lines.get(i).expect("#for without #endfor").trim_start();
                depth += l.starts_with("#for ") as i32 - l.starts_with("#endfor") as i32;
                i += 1;
            }
            let body = &lines[start..i - 1];
            if active(&stack) {
                let (var, range) = head.split_once(" in ").unwrap_or_else(|| panic!("`#for {head}`: not `#for J in A..B`"));
                let (a, b) = expr::range(range, vars).unwrap_or_else(|e| panic!("`#for {head}`: {e}"));
                for j in a..b {
                    let mut inner = vars.clone();
                    inner.insert(var.trim().to_string(), j);
                    preprocess_lines(body, defines, &inner, out);
                }
            }
        } else if let Some(name) = t.strip_prefix("#include ") {
            if active(&stack) {
                preprocess(source(name.trim()), defines, vars, out);
            }
        } else if active(&stack) {
            substitute(line, vars, out);
            out.push('\n');
        } else {
            out.push('\n'); // keep line numbers for naga's error messages
        }
    }
    assert!(stack.is_empty(), "unterminated #ifdef");
}

/// `line` with every `$(EXPR)` replaced by its value.
fn substitute(line: &str, vars: &Vars, out: &mut String) {
    let mut rest = line;
    while let Some(open) = rest.find("$(") {
        out.push_str(&rest[..open]);
        let body = &rest[open + 2..];
        // The matching parenthesis.
        let mut depth = 1;
        let close = body
            .char_indices()
            .find(|&(_, c)| {
                depth += (c == '(') as i32 - (c == ')') as i32;
                depth == 0
            })
            .map(|(at, _)| at)
            .unwrap_or_else(|| panic!("unclosed `$(` in `{line}`"));
        let v = expr::eval(&body[..close], vars).unwrap_or_else(|e| panic!("`$({})`: {e}", &body[..close]));
        out.push_str(&v.to_string());
        rest = &body[close + 1..];
    }
    out.push_str(rest);
}

/// Reads `const NAME: u32 = 4u;` from a shader's source (tile sizes live once, in the WGSL).
/// Memoised: launchers ask on every dispatch they record.
pub fn const_u32(stem: &'static str, name: &'static str) -> u32 {
    const_u32_for(stem, name, &[])
}

/// [`const_u32`] of the kernel built with `defines` (`const MMS_TN: u32 = $(2 * LANES)u;` with
/// `LANES=16` reads 32).
pub fn const_u32_for(stem: &'static str, name: &'static str, defines: &'static [&'static str]) -> u32 {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    type Key = (&'static str, &'static str, &'static [&'static str]);
    static CACHE: OnceLock<Mutex<HashMap<Key, u32>>> = OnceLock::new();
    let cache = CACHE.get_or_init(Default::default);
    if let Some(&v) = cache.lock().unwrap().get(&(stem, name, defines)) {
        return v;
    }
    let v = parse_const_u32(stem, name, defines);
    cache.lock().unwrap().insert((stem, name, defines), v);
    v
}

fn parse_const_u32(stem: &str, name: &str, defines: &[&str]) -> u32 {
    // Without defines the raw source: a constant that depends on them (`$(..)`) then fails to
    // parse, naming itself.
    let mut src = String::new();
    if defines.is_empty() {
        src.push_str(source(stem));
    } else {
        preprocess(source(stem), defines, &define_values(defines), &mut src);
    }
    let pat = format!("const {name}: u32 =");
    let line = src
        .lines()
        .find(|l| l.trim_start().starts_with(&pat))
        .unwrap_or_else(|| panic!("shader `{stem}` has no `{pat}`"));
    let v = line.split('=').nth(1).unwrap().split(';').next().unwrap().trim().trim_end_matches('u');
    v.trim().parse().unwrap_or_else(|_| panic!("shader `{stem}`: bad constant `{name}`"))
}
