//! `attt2m tune`: measure each operator class's kernel variants on this adapter and cache the
//! winners, which `generate` and the library then use on this adapter and build.

use crate::diag::tune;
use crate::gpu::Gpu;
use std::sync::Arc;

/// Options of `attt2m tune`.
#[derive(clap::Args, Debug)]
pub struct TuneArgs {
    /// Adapter to use (substring of its name).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Repetitions per measurement.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub reps: u32,
    /// The cache file (default: `$ATTT2M_TUNE_CACHE`, else `$XDG_CACHE_HOME/attt2m/tune.json`,
    /// else `~/.cache/attt2m/tune.json`).
    #[arg(long)]
    pub cache: Option<std::path::PathBuf>,
    /// Print the entry as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the tuner and stores its entry.
pub fn run(args: &TuneArgs) -> anyhow::Result<()> {
    let gpu = Arc::new(Gpu::new(args.adapter.as_deref())?);
    let path = args.cache.clone().or_else(tune::default_cache_path).ok_or_else(|| anyhow::anyhow!("no cache path: set --cache or $ATTT2M_TUNE_CACHE (no $HOME)"))?;
    // A cache that is not a regular file is refused before minutes of timing; a corrupt one is
    // replaced (warned about), which is how it is repaired.
    if std::fs::metadata(&path).is_ok_and(|m| !m.is_file()) {
        anyhow::bail!("{}: is not a regular file; the tune cache must be a file (--cache)", path.display());
    }
    if let Err(e) = tune::TuneCache::load(&path) {
        note!("warning: {e}; it will be replaced");
    }
    if !args.json {
        println!("adapter: {}", gpu.describe());
        println!("before: {}", tune::describe(&tune::choices_for(&gpu, Some(&path))?));
        note!("timing each class's candidates at the model's sizes (decode-step shapes weighted x50, prompt shapes x1):");
    }
    let entry = tune::tune(&gpu, args.reps as usize, !args.json)?;
    let chosen = tune::choices_of(&entry, &gpu, &path);
    // Read, add, write under a lock: two tune runs at once both keep their entries.
    tune::TuneCache::update(&path, |cache| cache.put(entry.clone()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&entry)?);
    } else {
        println!("after:  {}", tune::describe(&chosen));
    }
    Ok(())
}
