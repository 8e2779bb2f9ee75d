//! Output paths checked against the inputs and each other before any work: an output that is an
//! input file (the same inode, however it is spelled, through symlinks too) or that another output
//! of the same run also names is refused, naming both flags, so nothing is destroyed or silently
//! overwritten; and every destination is checked writable before any work
//! ([`crate::io::check_destination`]). A run's outputs are every name it will write, numbered
//! ones (`NAME-pP-sS.EXT`) included ([`check_output_set`]).

use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// A file argument and the flag it came from.
pub type Named<'a> = (&'a str, &'a Path);

/// The file arguments that were given, of `(flag, optional path)` pairs.
pub fn given<'a>(args: &[(&'a str, Option<&'a Path>)]) -> Vec<Named<'a>> {
    args.iter().filter_map(|&(f, p)| p.map(|p| (f, p))).collect()
}

/// The file `p` as one spelling: the file itself canonicalized where it exists (a symlink is its
/// target), else its parent directory canonicalized, then its name.
fn spelled(p: &Path) -> PathBuf {
    if let Ok(c) = p.canonicalize() {
        return c;
    }
    let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    match p.file_name() {
        Some(name) => dir.join(name),
        None => dir,
    }
}

/// [`check_output_set`] for outputs of one name each.
pub fn check_outputs(inputs: &[Named], outputs: &[Named]) -> Result<()> {
    let sets: Vec<OutputSet> = outputs.iter().map(|(flag, p)| (*flag, vec![p.to_path_buf()])).collect();
    check_output_set(inputs, &sets)
}

/// An output flag and every path it writes (one, or its numbered names).
pub type OutputSet<'a> = (&'a str, Vec<PathBuf>);

/// Every name a run writes, for any number of them, before any work: each destination checked
/// writable, then each name against the inputs' files (by inode) and every other output (by
/// spelling, symlinks resolved). Hash sets, so 10^5 numbered names cost little.
pub fn check_output_set(inputs: &[Named], outputs: &[OutputSet]) -> Result<()> {
    use std::collections::HashMap;
    // Each destination first (a directory, a missing one, an unwritable one), as a user reads
    // them: one probe per directory.
    for (flag, paths) in outputs {
        for o in paths {
            crate::io::check_destination(o).map_err(|e| anyhow::anyhow!("{flag}: {e}"))?;
        }
    }
    #[cfg(unix)]
    let inode = |p: &Path| {
        use std::os::unix::fs::MetadataExt;
        std::fs::metadata(p).ok().map(|m| (m.dev(), m.ino()))
    };
    #[cfg(not(unix))]
    let inode = |p: &Path| p.canonicalize().ok();
    // The first flag that names a file is the one a refusal names.
    let mut input_files: HashMap<_, &str> = HashMap::new();
    for (flag, p) in inputs {
        if let Some(i) = inode(p) {
            input_files.entry(i).or_insert(*flag);
        }
    }
    let mut seen: HashMap<PathBuf, (&str, &Path)> = HashMap::new();
    for (flag, paths) in outputs {
        for o in paths {
            if let Some(iflag) = inode(o).and_then(|i| input_files.get(&i)) {
                bail!("{}: {flag} is the {iflag} input file; writing it would destroy the input (choose another output path)", o.display());
            }
            if let Some((other, first)) = seen.insert(spelled(o), (flag, o)) {
                if other == *flag {
                    bail!("{}: {flag} names the same file twice ({}); each output needs its own path", o.display(), first.display());
                }
                bail!("{}: {other} and {flag} name the same file; each output needs its own path", o.display());
            }
        }
    }
    Ok(())
}

/// Refuses an output inside one of the input directories (a dataset, GloVe files): whatever
/// file of theirs it names, the run reads them.
pub fn check_outside(dirs: &[Named], outputs: &[Named]) -> Result<()> {
    for (dflag, d) in dirs {
        let Ok(dir) = d.canonicalize() else { continue };
        for (oflag, o) in outputs {
            if spelled(o).starts_with(&dir) {
                bail!("{}: {oflag} is inside the {dflag} directory {}, which this run reads; write it elsewhere", o.display(), d.display());
            }
        }
    }
    Ok(())
}

/// Refuses an output whose extension is not its command's one format (`decode --out x.bvh`
/// would write npy bytes under a BVH name).
pub fn check_ext(flag: &str, path: &Path, ext: &str) -> Result<()> {
    // `.st` is safetensors' short form.
    let also = if ext == "safetensors" { "st" } else { ext };
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case(ext) || e.eq_ignore_ascii_case(also)) {
        bail!("{}: {flag} writes a `.{ext}` file; give it a `.{ext}` name", path.display());
    }
    Ok(())
}
