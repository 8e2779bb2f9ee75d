//! Output paths checked against the inputs and each other before any work: an output that is an
//! input file (the same inode, however it is spelled) or that another output of the same run also
//! names is refused, naming both flags, so nothing is destroyed or silently overwritten; and every
//! destination is checked writable before any work ([`crate::io::check_destination`]).

use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// A file argument and the flag it came from.
pub type Named<'a> = (&'a str, &'a Path);

/// The file arguments that were given, of `(flag, optional path)` pairs.
pub fn given<'a>(args: &[(&'a str, Option<&'a Path>)]) -> Vec<Named<'a>> {
    args.iter().filter_map(|&(f, p)| p.map(|p| (f, p))).collect()
}

/// The file `p` as one spelling: its parent directory canonicalized, then its name.
fn spelled(p: &Path) -> PathBuf {
    let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    match p.file_name() {
        Some(name) => dir.join(name),
        None => dir,
    }
}

/// Whether `a` and `b` are the same existing file.
fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        #[cfg(unix)]
        (Ok(x), Ok(y)) => {
            use std::os::unix::fs::MetadataExt;
            x.dev() == y.dev() && x.ino() == y.ino()
        }
        #[cfg(not(unix))]
        (Ok(_), Ok(_)) => a.canonicalize().ok() == b.canonicalize().ok(),
        _ => false,
    }
}

/// Refuses an output that is one of the inputs, or that two outputs share.
pub fn check_distinct(inputs: &[Named], outputs: &[Named]) -> Result<()> {
    for (oflag, o) in outputs {
        for (iflag, i) in inputs {
            if same_file(o, i) {
                bail!("{}: {oflag} is the {iflag} input file; writing it would destroy the input (choose another output path)", o.display());
            }
        }
    }
    for (n, (aflag, a)) in outputs.iter().enumerate() {
        for (bflag, b) in &outputs[n + 1..] {
            if spelled(a) == spelled(b) {
                bail!("{}: {aflag} and {bflag} name the same file; each output needs its own path", a.display());
            }
        }
    }
    Ok(())
}

/// [`check_distinct`], then every output's destination ([`crate::io::check_destination`]): run
/// before any work, so a run that would fail to write fails before computing.
pub fn check_outputs(inputs: &[Named], outputs: &[Named]) -> Result<()> {
    for (flag, o) in outputs {
        crate::io::check_destination(o).map_err(|e| anyhow::anyhow!("{flag}: {e}"))?;
    }
    check_distinct(inputs, outputs)
}
