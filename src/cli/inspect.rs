//! `attt2m inspect FILE`: what a weights file holds and whether it matches the schema.

use crate::io::bundle::{self, STATS};
use crate::io::checkpoint::load_checkpoint;
use crate::io::schema::{self, Component};
use crate::io::weights::WeightStore;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// Print the components, inferred config, tensor counts, bytes, dtypes, metadata and schema
/// verdict of a weights file (safetensors or a torch `.pth`). Exits non-zero when invalid.
#[derive(clap::Args, Debug, Clone)]
pub struct InspectArgs {
    /// Weights file.
    pub file: PathBuf,
}

/// Prints the report; an invalid file is an error.
pub fn run(args: &InspectArgs) -> anyhow::Result<()> {
    let (text, verdict) = report(&args.file)?;
    print!("{text}");
    verdict.map_err(Into::into)
}

/// Loads `path` (safetensors, or a torch zip checkpoint) as a store.
fn open_any(path: &Path) -> crate::Result<WeightStore> {
    let mut head = [0u8; 4];
    let n = std::io::Read::read(
        &mut crate::io::open_file(path)?,
        &mut head,
    )
    .map_err(|e| crate::Error::io(path, e))?;
    if n == 4 && &head == b"PK\x03\x04" {
        return Ok(WeightStore::from_parts(path, load_checkpoint(path, None)?, BTreeMap::new()));
    }
    WeightStore::open(path)
}

/// The report text and the schema verdict. Unreadable files are an `Err` of the outer result.
pub fn report(path: &Path) -> crate::Result<(String, crate::Result<()>)> {
    let store = open_any(path)?;
    let mut s = String::new();
    let w = &mut s;
    let _ = writeln!(w, "file: {}", path.display());
    let kind = if bundle::is_bundle(&store) { "bundle" } else { "single component" };
    let _ = writeln!(w, "layout: {kind}, {} tensors, {}", store.tensors.len(), mb(store.nbytes()));
    let verdict = schema::validate_all(&store);
    let configs = verdict.as_ref().ok();
    for (c, part) in bundle::split(&store).0 {
        let _ = writeln!(
            w,
            "component {c}: {} tensors, {}, dtypes {}",
            part.tensors.len(),
            mb(part.nbytes()),
            dtypes(&part)
        );
        let cfg =
            configs.and_then(|m| m.get(&c)).cloned().or_else(|| schema::validate(c, &part).ok());
        if let Some(cfg) = cfg {
            let syms: Vec<_> = cfg
                .symbols
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .chain(cfg.strings.iter().map(|(k, v)| format!("{k}={v}")))
                .collect();
            let _ = writeln!(w, "  config ({}): {}", cfg.variant, syms.join(" "));
        }
        if c == Component::Vqvae && !part.contains("vqvae.quantizer.codebook") {
            let _ = writeln!(w, "  warning: no codebook");
        }
    }
    for st in STATS {
        if let Some(t) = store.tensors.get(st) {
            let _ = writeln!(w, "stats {st}: {:?} {}", t.shape, t.dtype);
        }
    }
    if !store.metadata.is_empty() {
        let _ = writeln!(w, "metadata:");
        for (k, v) in &store.metadata {
            let _ = writeln!(w, "  {k} = {v}");
        }
    }
    match &verdict {
        Ok(_) => {
            let _ = writeln!(w, "schema: OK");
        }
        Err(e) => {
            let _ = writeln!(w, "schema: INVALID\n{e}");
        }
    }
    Ok((s, verdict.map(|_| ())))
}

fn mb(b: usize) -> String {
    format!("{:.2} MB", b as f64 / 1e6)
}

fn dtypes(store: &WeightStore) -> String {
    let mut m: BTreeMap<String, usize> = BTreeMap::new();
    for t in store.tensors.values() {
        *m.entry(t.dtype.to_string()).or_default() += 1;
    }
    m.iter().map(|(d, n)| format!("{d}×{n}")).collect::<Vec<_>>().join(" ")
}
