//! Fuzzing on stable: seeded mutations (bit flips, byte changes, insertions, deletions,
//! truncations, splices, random bytes) of valid seeds for the readers a user's files reach that
//! `tests/weights.rs` does not cover: `.npy` (floats and ids), codes JSON, compose scripts
//! (`TEXT#SECONDS` lines and files) and the tune cache. Each input must give a result or an error,
//! never a panic or a hang. The budget is `ATTT2M_FUZZ_SECS` per target (default 2 s, as CI runs
//! it); a longer run is `ATTT2M_FUZZ_SECS=600 cargo test --release --test fuzz` (docs/formats.md).
//! A crash found becomes a case in `REGRESSIONS`.

#[path = "common/files.rs"]
mod files;

use files::{mutate, npy_bytes};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn budget() -> Duration {
    let secs = std::env::var("ATTT2M_FUZZ_SECS").ok().and_then(|s| s.parse::<f64>().ok()).unwrap_or(2.0);
    Duration::from_secs_f64(secs.max(0.1))
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("fuzz-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `target` on mutated inputs for the budget in a thread; fails on a panic or a hang
/// (a case running past 20 s). Returns the number of cases.
fn fuzz(name: &'static str, seeds: Vec<Vec<u8>>, target: impl Fn(&[u8]) + Send + 'static) -> usize {
    let (tx, rx) = std::sync::mpsc::channel();
    let last = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = last.clone();
    std::thread::spawn(move || {
        let mut rng = attt2m::Rng::new(0xF0221 ^ name.len() as u64);
        let (start, mut cases) = (Instant::now(), 0usize);
        while start.elapsed() < budget() {
            let input = mutate(&mut rng, &seeds);
            *seen.lock().unwrap() = input.clone();
            if let Err(p) = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| target(&input))) {
                let _ = tx.send(Err(format!("{name}: panic {:?} on case {cases}: {:?}", p.downcast_ref::<String>(), String::from_utf8_lossy(&input[..input.len().min(200)]))));
                return;
            }
            cases += 1;
        }
        let _ = tx.send(Ok(cases));
    });
    match rx.recv_timeout(budget() + Duration::from_secs(20)) {
        Ok(Ok(n)) => {
            assert!(n >= 20, "{name}: only {n} cases ran");
            eprintln!("{name}: {n} cases");
            n
        }
        Ok(Err(m)) => panic!("{m}"),
        Err(_) => panic!("{name}: hung on {:?}", String::from_utf8_lossy(&last.lock().unwrap()[..])),
    }
}

/// Inputs that crashed a reader once (none yet): kept as cases.
const REGRESSIONS: &[(&str, &[u8])] = &[];

#[test]
fn npy_readers() {
    let d = scratch("npy");
    let f32s: Vec<u8> = (0..12).flat_map(|i| (i as f32 * 0.5).to_le_bytes()).collect();
    let ids: Vec<u8> = (0..5i64).flat_map(|i| i.to_le_bytes()).collect();
    let seeds = vec![npy_bytes("<f4", &[3, 4], &f32s), npy_bytes("<f8", &[6], &f32s), npy_bytes("<i8", &[5], &ids), npy_bytes("<f2", &[2, 3], &f32s[..12])];
    let path = d.join("x.npy");
    fuzz("npy", seeds, move |bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _ = attt2m::io::npy::read_npy_f32(&path);
        let _ = attt2m::io::npy::read_npy_ids(&path);
    });
}

#[test]
fn codes_json() {
    let d = scratch("codes");
    let seeds = vec![b"[1, 2, 3, 511]".to_vec(), b"[[1, 2], [3]]".to_vec(), b"[]".to_vec(), br#"{"codes": [1]}"#.to_vec()];
    let path = d.join("c.json");
    fuzz("codes", seeds, move |bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _ = attt2m::cli::vq::read_codes(&path);
    });
}

#[test]
fn compose_scripts() {
    let d = scratch("compose");
    let seeds = vec![
        b"a person walks forward#6\na person jumps twice#5\n// a comment\n\na person sits down#\n".to_vec(),
        "\u{feff}walk#2\r\nrun#1.5\r".as_bytes().to_vec(),
        b"x#0.2".to_vec(),
    ];
    let path = d.join("s.txt");
    fuzz("compose", seeds, move |bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _ = attt2m::cli::compose::script(&[], Some(&path));
        let spec = String::from_utf8_lossy(bytes).into_owned();
        let _ = attt2m::engine::Segment::parse(&spec);
    });
    for (what, bytes) in REGRESSIONS {
        std::fs::write(d.join("r.txt"), bytes).unwrap();
        let _ = attt2m::cli::compose::script(&[], Some(&d.join("r.txt")));
        eprintln!("regression {what} ok");
    }
}

#[test]
fn tune_cache() {
    use attt2m::diag::tune::TuneCache;
    let d = scratch("tune");
    let good = br#"{"entries":[{"key":{"backend":"Vulkan","vendor":65541,"device":0,"name":"llvmpipe","driver":"llvmpipe","subgroups":[8,8],"crate_version":"0.1.0","wgpu_version":"30","kernels_hash":"ab"},"choices":[["linear",{"family":"subgroup","wide":true,"texture":true}]],"measurements":[{"class":"norm","case":"layernorm 1x1024","variant":{"family":"portable","wide":false,"texture":false},"ms":0.5,"pass":true}]}]}"#;
    let seeds = vec![good.to_vec(), br#"{"entries":[]}"#.to_vec()];
    let path = d.join("tune.json");
    fuzz("tune cache", seeds, move |bytes| {
        std::fs::write(&path, bytes).unwrap();
        let _ = TuneCache::load(&path);
        let _ = TuneCache::load_or_warn(&path);
    });
}
