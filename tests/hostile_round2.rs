//! Hostile and careless input, round 2 (issue 32). Outputs as a set: every name a run will
//! write, numbered `NAME-pP-sS.EXT` ones included, is checked before any work against the inputs
//! (files inside `--dataset`/`--glove` too), each other and symlinks; an output symlink is
//! written through, not replaced. Each refusal: exit 1, a message naming both flags, inputs
//! byte-for-byte unchanged, no file or temporary left. And diagnostics never change results.

#[path = "common/files.rs"]
mod files;

use std::path::{Path, PathBuf};
use std::process::Command;

const FIX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_WEIGHTS").env_remove("ATTT2M_PROFILE").env("ATTT2M_TUNE", "0");
    c
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("hostile-outputs-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn listing(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

/// The small synthetic bundle, once per test.
fn bundle(d: &Path) -> PathBuf {
    let p = d.join("small.st");
    let o = bin().args(["synth", "--small", "--seed", "3", "--out"]).arg(&p).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    p
}

/// Runs `args` in `dir`: refused with every needle in the message, `keep` unchanged, the
/// directory listing as before.
fn refused(dir: &Path, args: &[&str], needles: &[&str], keep: &[&Path]) {
    let before: Vec<Vec<u8>> = keep.iter().map(|k| std::fs::read(k).unwrap()).collect();
    let files = listing(dir);
    let o = bin().args(args).current_dir(dir).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
    }
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    for (k, b) in keep.iter().zip(&before) {
        assert_eq!(&std::fs::read(k).unwrap(), b, "{args:?} changed {}", k.display());
    }
    assert_eq!(listing(dir), files, "{args:?} left files behind");
}

#[test]
fn numbered_outputs_never_replace_inputs_or_each_other() {
    let d = scratch("numbered");
    let st = bundle(&d);
    let prompts = d.join("w-p0-s0.bvh");
    std::fs::write(&prompts, "a person walks\n").unwrap();
    refused(&d, &["generate", "--weights", "small.st", "--prompts", "w-p0-s0.bvh", "--samples", "2", "--out", "w.bvh"], &["w-p0-s0.bvh", "--out", "--prompts", "destroy"], &[&prompts, &st]);
    // The second prompt's name.
    std::fs::write(d.join("two.txt"), "a person walks\na person runs\n").unwrap();
    let second = d.join("m-p1-s0.json");
    std::fs::write(&second, "[1, 2]").unwrap();
    refused(&d, &["generate", "--weights", "small.st", "--prompts", "two.txt", "--out", "m.json", "--codes-out", "m-p1-s0.json"], &["--out", "--codes-out", "same file"], &[&second]);
    // A side output that is one of the numbered motions.
    refused(&d, &["generate", "--weights", "small.st", "--text", "a person walks", "--samples", "2", "--out", "a.json", "--codes-out", "a-p0-s0.json"], &["--out", "--codes-out", "same file"], &[&st]);
    // A continued clip named like a numbered output.
    let clip = d.join("clip-p0-s0.npy");
    std::fs::copy(Path::new(FIX).join("humanml3d/012314_features.npy"), &clip).unwrap();
    refused(&d, &["generate", "--weights", "small.st", "--continue-from", "clip-p0-s0.npy", "--text", "then jumps", "--samples", "2", "--out", "clip.npy"], &["--out", "--continue-from", "destroy"], &[&clip]);
    // A numbered name that is a directory, and one over 255 bytes: refused before any work.
    std::fs::create_dir(d.join("x-p0-s1.bvh")).unwrap();
    refused(&d, &["generate", "--weights", "small.st", "--text", "a person walks", "--samples", "2", "--out", "x.bvh"], &["x-p0-s1.bvh", "is a directory"], &[&st]);
    let long = format!("{}.bvh", "n".repeat(246));
    refused(&d, &["generate", "--weights", "small.st", "--text", "a person walks", "--samples", "2", "--out", &long], &["-p0-s0.bvh", "at most 255"], &[&st]);
}

#[cfg(unix)]
#[test]
fn symlinks_are_seen_through_and_written_through() {
    let d = scratch("symlinks");
    let st = bundle(&d);
    // Two outputs that are one file through a symlink.
    std::fs::write(d.join("real.json"), "old").unwrap();
    std::os::unix::fs::symlink("real.json", d.join("alias.json")).unwrap();
    refused(&d, &["generate", "--weights", "small.st", "--text", "a person walks", "--out", "real.json", "--codes-out", "alias.json"], &["--out", "--codes-out", "same file"], &[&st, &d.join("real.json")]);
    // An input behind a symlink.
    std::os::unix::fs::symlink("small.st", d.join("bundle-link.json")).unwrap();
    refused(&d, &["generate", "--weights", "small.st", "--text", "a person walks", "--out", "bundle-link.json"], &["--out", "--weights", "destroy"], &[&st]);
    // An output symlink is written through: the link stays, its target gets the motion.
    let o = bin().args(["generate", "--weights", "small.st", "--seed", "1", "--text", "a person walks", "--quiet", "--out", "alias.json"]).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::symlink_metadata(d.join("alias.json")).unwrap().file_type().is_symlink(), "the link was replaced");
    let written = std::fs::read_to_string(d.join("real.json")).unwrap();
    assert!(written.starts_with('{'), "the target holds the motion: {}", &written[..written.len().min(40)]);
    assert!(listing(&d).iter().all(|f| !f.ends_with(".tmp")), "{:?}", listing(&d));
}

#[test]
fn an_eval_report_inside_the_dataset_or_glove_is_refused() {
    let d = scratch("eval");
    let st = bundle(&d);
    let copy_dir = |from: &Path, to: &Path| {
        let o = Command::new("cp").arg("-r").arg(from).arg(to).output().unwrap();
        assert!(o.status.success());
    };
    copy_dir(&Path::new(FIX).join("humanml3d_mini"), &d.join("mini"));
    copy_dir(&Path::new(FIX).join("humanml3d_mini/glove"), &d.join("glove"));
    let test_txt = d.join("mini/test.txt");
    let glove = d.join("glove/our_vab_data.npy");
    let evaluator = Path::new(FIX).join("evaluator/evaluator_dev.finest.tar");
    let ev = evaluator.to_str().unwrap();
    for (out, flag) in [("mini/test.txt", "--dataset"), ("glove/our_vab_data.npy", "--glove"), ("mini/new.json", "--dataset")] {
        refused(&d, &["eval", "--weights", "small.st", "--dataset", "mini", "--evaluator", ev, "--glove", "glove", "--out", out], &["--out", flag, "inside"], &[&test_txt, &glove, &st]);
    }
}

/// `ATTT2M_PROFILE=2` times every dispatch on copies after its pass: the files a run writes are
/// byte-identical with and without it (it used to re-run dispatches in place, so residual adds
/// and cache writes happened twice), and selftest passes under it.
#[test]
fn per_dispatch_profiling_changes_no_result() {
    let d = scratch("profile");
    bundle(&d);
    let run = |profile: Option<&str>, tag: &str| -> Vec<Vec<u8>> {
        let mut c = bin();
        if let Some(p) = profile {
            c.env("ATTT2M_PROFILE", p);
        }
        let names = [format!("{tag}.npy"), format!("{tag}.json"), format!("{tag}-codes.json")];
        let o = c.args(["generate", "--weights", "small.st", "--seed", "4", "--text", "a person walks", "--samples", "2", "--quiet", "--out", &names[0], "--out", &names[1], "--codes-out", &names[2]]).current_dir(&d).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        if profile == Some("2") {
            assert!(String::from_utf8_lossy(&o.stderr).contains(" ms  "), "per-dispatch times printed");
        }
        let files = ["-p0-s0.npy", "-p0-s1.npy", "-p0-s0.json", "-p0-s1.json", "-codes.json"];
        files.iter().map(|f| std::fs::read(d.join(format!("{tag}{f}"))).unwrap()).collect()
    };
    let plain = run(None, "plain");
    assert_eq!(run(Some("2"), "timed"), plain, "ATTT2M_PROFILE=2 changed an output");
    assert_eq!(run(Some("1"), "summary"), plain, "ATTT2M_PROFILE=1 changed an output");
    let o = bin().args(["selftest", "--quick"]).env("ATTT2M_PROFILE", "2").output().unwrap();
    assert!(o.status.success(), "selftest under ATTT2M_PROFILE=2: {}", String::from_utf8_lossy(&o.stdout));
}

/// An unwritable stderr (`2>/dev/full`) or one whose reader is gone loses messages, never the
/// run: the outputs are written and the exit status is the run's (it was 101, a panic in
/// `eprintln!`); SIGINT still stops a run whose stderr is a broken pipe, with exit 130 and
/// nothing left behind.
#[cfg(unix)]
#[test]
fn a_stderr_that_cannot_be_written_never_panics() {
    use std::process::Stdio;
    let d = scratch("stderr");
    bundle(&d);
    let full = || Stdio::from(std::fs::OpenOptions::new().write(true).open("/dev/full").unwrap());
    let o = bin().args(["generate", "--weights", "small.st", "--text", "a person walks", "--out", "w.bvh"]).current_dir(&d).stderr(full()).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "a good run with stderr on /dev/full");
    assert!(d.join("w.bvh").exists());
    let o = bin().args(["generate", "--weights", "missing.st", "--text", "a person walks", "--out", "x.bvh"]).current_dir(&d).stderr(full()).output().unwrap();
    assert_eq!(o.status.code(), Some(1), "a refused run with stderr on /dev/full");
    let o = bin().args(["generate", "--weights", "small.st", "--text", "a person walks", "--temperature", "-1", "--out", "x.bvh"]).current_dir(&d).stderr(full()).output().unwrap();
    assert_eq!(o.status.code(), Some(2), "a usage error with stderr on /dev/full");
    assert!(!d.join("x.bvh").exists());
    // stderr a pipe nobody reads any more, then SIGINT while the run works.
    let out = d.join("sig");
    std::fs::create_dir_all(&out).unwrap();
    let mut child = bin()
        .args(["generate", "--text", "a person walks", "--samples", "40", "--out", "m.gif", "--weights"])
        .arg(d.join("small.st"))
        .current_dir(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    std::thread::sleep(std::time::Duration::from_millis(600));
    assert!(Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap().success());
    let t0 = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed().as_secs() < 60, "SIGINT was ignored");
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    match status.code() {
        Some(130) => assert!(listing(&out).is_empty(), "{:?}", listing(&out)),
        Some(0) => assert_eq!(listing(&out).len(), 40, "finished before the signal"),
        c => panic!("exit {c:?} after SIGINT with a broken stderr"),
    }
}

/// A small `.pth` whose deflated storage claims far more than the memory free is refused before
/// anything is inflated, naming the storage and both sizes (it used to inflate, then copy, the
/// whole claim). Under a 1 GB address-space limit: a 512 MiB claim, a ~0.5 MB file.
#[cfg(unix)]
#[test]
fn a_pth_storage_claiming_more_than_the_memory_is_refused_before_inflating() {
    use std::io::Write;
    let d = scratch("pth-bomb");
    // {'w': tensor (3, 2) over a float storage of 2^27 elements (512 MiB)}.
    let pkl = b"\x80\x02}X\x01\x00\x00\x00wctorch._utils\n_rebuild_tensor_v2\n((X\x07\x00\x00\x00storagectorch\nFloatStorage\nX\x01\x00\x00\x000X\x03\x00\x00\x00cpuJ\x00\x00\x00\x08tQK\x00K\x03K\x02\x86K\x02K\x01\x86\x89ccollections\nOrderedDict\n)RtRs.";
    let path = d.join("bomb.pth");
    {
        let mut w = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        let stored = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
        let deflated = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated).large_file(false);
        w.start_file("archive/data.pkl", stored).unwrap();
        w.write_all(pkl).unwrap();
        w.start_file("archive/data/0", deflated).unwrap();
        let zeros = vec![0u8; 1 << 20];
        for _ in 0..512 {
            w.write_all(&zeros).unwrap();
        }
        w.finish().unwrap();
    }
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size < 4 << 20, "the bomb is small: {size} bytes");
    let exe = env!("CARGO_BIN_EXE_attt2m");
    let o = Command::new("sh").arg("-c").arg(format!("ulimit -v 1000000; exec '{exe}' inspect bomb.pth")).current_dir(&d).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("bomb.pth") && err.contains("storages claim 512 MB") && err.contains("free"), "{err}");
}

/// encode, decode and reconstruct take motions of any length, in windows where one pass would not
/// fit (they failed past ~3100 frames with a message about `generate --batch-size`); the windowed
/// results equal the one-pass ones (tests/compose.rs) and are consistent with each other here.
#[test]
fn stage_commands_take_long_motions() {
    let d = scratch("long-vq");
    bundle(&d);
    let frames = 4000;
    let mut rng = attt2m::Rng::new(5);
    let data: Vec<f32> = (0..frames * 263).map(|_| rng.range(-1.0, 1.0)).collect();
    std::fs::write(d.join("m.npy"), files::npy_bytes("<f4", &[frames, 263], &files::f32_bytes(&data))).unwrap();
    let ok = |args: &[&str]| {
        let o = bin().args(args).current_dir(&d).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    };
    ok(&["encode", "--vqvae", "small.st", "--motion", "m.npy", "--out", "codes.json"]);
    let codes: Vec<u32> = serde_json::from_str(&std::fs::read_to_string(d.join("codes.json")).unwrap()).unwrap();
    assert_eq!(codes.len(), frames / 4);
    ok(&["decode", "--vqvae", "small.st", "--codes", "codes.json", "--out", "dec.npy"]);
    ok(&["reconstruct", "--vqvae", "small.st", "--motion", "m.npy", "--out", "rec.npy", "--codes-out", "rec.json"]);
    let rec: Vec<u32> = serde_json::from_str(&std::fs::read_to_string(d.join("rec.json")).unwrap()).unwrap();
    assert_eq!(rec, codes, "reconstruct's codes are encode's");
    assert_eq!(std::fs::read(d.join("rec.npy")).unwrap(), std::fs::read(d.join("dec.npy")).unwrap(), "reconstruct's motion is decode's");
}

/// Outputs of one format refuse other extensions before any work; a path ending in `/` is
/// refused; a junk value of a switch variable is an error naming it; stale temporaries of a
/// killed run (older than a day) are removed when a run starts writing in their directory.
#[test]
fn formats_slashes_switches_and_stale_temporaries() {
    let d = scratch("formats");
    let st = bundle(&d);
    std::fs::write(d.join("codes.json"), "[1, 2, 3]").unwrap();
    for (args, needles) in [
        (vec!["decode", "--vqvae", "small.st", "--codes", "codes.json", "--out", "x.bvh"], vec!["x.bvh", "--out", "`.npy`"]),
        (vec!["encode", "--vqvae", "small.st", "--motion", "codes.json", "--out", "x.npy"], vec!["x.npy", "`.json`"]),
        (vec!["synth", "--small", "--out", "x.json"], vec!["x.json", "`.safetensors`"]),
        (vec!["generate", "--weights", "small.st", "--text", "a person walks", "--out", "x.bvh/"], vec!["x.bvh", "ends with `/`"]),
    ] {
        refused(&d, &args, &needles, &[&st]);
    }
    let o = bin().args(["selftest", "--quick"]).env("ATTT2M_SUBGROUPS", "no").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("ATTT2M_SUBGROUPS=no") && err.contains("expected 1"), "{err}");
    let o = bin().args(["selftest", "--quick"]).env("ATTT2M_PROFILE", "yes").output().unwrap();
    assert!(String::from_utf8_lossy(&o.stderr).contains("ATTT2M_PROFILE=yes"), "{}", String::from_utf8_lossy(&o.stderr));
    // Stale temporaries: ours and old go, recent ones and others' stay.
    let w = d.join("stale");
    std::fs::create_dir_all(&w).unwrap();
    for f in [".old.bvh.4242-0.tmp", ".new.bvh.4242-1.tmp", ".notes.tmp", "keep.txt"] {
        std::fs::write(w.join(f), "x").unwrap();
    }
    for f in [".old.bvh.4242-0.tmp", ".notes.tmp"] {
        assert!(Command::new("touch").args(["-d", "3 days ago"]).arg(w.join(f)).status().unwrap().success());
    }
    let o = bin().args(["generate", "--quiet", "--text", "a person walks", "--out", "m.json", "--weights"]).arg(&st).current_dir(&w).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(listing(&w), [".new.bvh.4242-1.tmp", ".notes.tmp", "keep.txt", "m.json"]);
}

/// Options that would be ignored or absurd are refused naming the flag: `--keep` without a long
/// motion, a top-k past the model's classes, `--min-tokens 0`, a temperature whose reciprocal
/// overflows, empty and control-character prompts, a script line holding NUL.
#[test]
fn options_the_run_would_ignore_or_misuse_are_refused() {
    let d = scratch("options");
    let st = bundle(&d);
    std::fs::write(d.join("nul.txt"), "walk#2\nru\0n#1\n").unwrap();
    std::fs::write(d.join("blank.txt"), "a person walks\n \t \nx\u{7}y\n").unwrap();
    for (args, needles) in [
        (vec!["--text", "a person walks", "--keep", "8"], vec!["--keep 8", "--compose"]),
        (vec!["--text", "a person walks", "--top-k", "1000"], vec!["top-k 1000", "classes"]),
        (vec!["--compose", "walk#2", "--top-k", "1000"], vec!["top-k 1000", "classes"]),
        (vec!["--text", "a person walks", "--min-tokens", "0"], vec!["min tokens must be at least 1"]),
        (vec!["--text", "a person walks", "--temperature", "1e-39"], vec!["temperature", "1/T"]),
        (vec!["--text", "   "], vec!["--text", "empty"]),
        (vec!["--text", "walk\u{1b}[31m"], vec!["control character U+001B"]),
        (vec!["--compose-file", "nul.txt"], vec!["nul.txt", "line 2", "NUL"]),
        (vec!["--prompts", "blank.txt"], vec!["blank.txt:3", "control character U+0007"]),
        (vec!["--compose", "  #3"], vec!["--compose", "no text"]),
    ] {
        let mut a = vec!["generate", "--weights", "small.st", "--out", "o.bvh"];
        a.extend(args);
        refused(&d, &a, &needles, &[&st]);
    }
}

/// Destinations a rename could not replace are refused before any work, so no earlier output
/// of the set is in place: a numbered name that is a directory, a FIFO, an immutable file, an
/// append-only directory, another user's file in a sticky directory.
#[test]
fn destinations_that_cannot_be_replaced_are_refused_up_front() {
    let d = scratch("replace");
    let st = bundle(&d);
    std::fs::create_dir(d.join("w-p0-s1.bvh")).unwrap();
    assert!(Command::new("mkfifo").arg(d.join("pipe-p0-s1.json")).status().unwrap().success());
    fn gen<'a>(out: &[&'a str]) -> Vec<&'a str> {
        let mut a = vec!["generate", "--weights", "small.st", "--text", "a person walks", "--samples", "2"];
        for o in out {
            a.extend(["--out", o]);
        }
        a
    }
    refused(&d, &gen(&["w.json", "w.bvh"]), &["--out", "w-p0-s1.bvh", "is a directory"], &[&st]);
    refused(&d, &gen(&["a.bvh", "pipe.json"]), &["pipe-p0-s1.json", "not a regular file"], &[&st]);
    let root = Command::new("id").arg("-u").output().unwrap().stdout == b"0\n";
    // chattr needs CAP_LINUX_IMMUTABLE and a file system with inode flags (ext4, xfs, btrfs).
    let locked = d.join("locked");
    std::fs::create_dir(&locked).unwrap();
    std::fs::write(locked.join("m.json"), "keep").unwrap();
    let chattr = |flag: &str, p: &Path| Command::new("chattr").arg(flag).arg(p).status().is_ok_and(|s| s.success());
    if chattr("+i", &locked.join("m.json")) {
        refused(&locked, &["generate", "--weights", st.to_str().unwrap(), "--text", "a person walks", "--out", "a.bvh", "--out", "m.json"], &["m.json", "cannot be replaced", "immutable"], &[&locked.join("m.json")]);
        assert!(chattr("-i", &locked.join("m.json")));
        assert!(chattr("+a", &locked));
        refused(&locked, &["generate", "--weights", st.to_str().unwrap(), "--text", "a person walks", "--out", "n.bvh"], &["n.bvh", "append-only"], &[]);
        assert!(chattr("-a", &locked));
    } else {
        assert!(!root, "chattr +i failed as root on {}", d.display());
        eprintln!("not tested here (needs root and inode flags): immutable files, append-only directories");
    }
    if root {
        // Another user's file in a sticky directory, seen by a third user.
        let sticky = d.join("sticky");
        std::fs::create_dir(&sticky).unwrap();
        assert!(Command::new("chmod").args(["1777"]).arg(&sticky).status().unwrap().success());
        std::fs::write(sticky.join("m.json"), "theirs").unwrap();
        assert!(Command::new("chown").arg("12345").arg(sticky.join("m.json")).status().unwrap().success());
        assert!(Command::new("chmod").args(["-R", "a+rX"]).arg(&d).status().unwrap().success());
        let before = listing(&sticky);
        let o = Command::new("setpriv")
            .args(["--reuid", "12346", "--regid", "12346", "--clear-groups", env!("CARGO_BIN_EXE_attt2m"), "generate", "--text", "a person walks", "--out", "m.json", "--weights"])
            .arg(&st)
            .env("ATTT2M_TUNE", "0")
            .env("HOME", &sticky)
            .current_dir(&sticky)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{err}");
        assert!(err.contains("m.json") && err.contains("another user (uid 12345)") && err.contains("sticky"), "{err}");
        assert_eq!(std::fs::read(sticky.join("m.json")).unwrap(), b"theirs");
        assert_eq!(listing(&sticky), before);
    } else {
        eprintln!("not tested here (needs root): another user's file in a sticky directory");
    }
}

/// A weights file truncated while it is mapped (another process rewriting it): no SIGBUS, the
/// bytes past the cut read as zeros, the store's check names the file, and no output is
/// committed in this process after it. In a child process of this test binary (the fault is
/// the process's for good, and other tests here write files in-process).
#[cfg(target_os = "linux")]
#[test]
fn a_bundle_truncated_while_mapped_fails_its_load_and_commits_nothing() {
    const CHILD: &str = "ATTT2M_TEST_TRUNCATED_CHILD";
    if std::env::var_os(CHILD).is_none() {
        let o = Command::new(std::env::current_exe().unwrap())
            .args(["a_bundle_truncated_while_mapped_fails_its_load_and_commits_nothing", "--exact", "--nocapture", "--test-threads", "1"])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success() && out.contains("1 passed"), "{out}{}", String::from_utf8_lossy(&o.stderr));
        return;
    }
    use attt2m::io::weights::WeightStore;
    let d = scratch("truncated");
    let st = bundle(&d);
    let store = WeightStore::open(&st).unwrap();
    assert!(store.check_intact().is_ok());
    let len = std::fs::metadata(&st).unwrap().len();
    std::fs::OpenOptions::new().write(true).open(&st).unwrap().set_len(len / 3).unwrap();
    // Reading every tensor, as a load does, touches pages past the cut.
    let zeros: usize = store.tensors.values().map(|t| t.to_f32().iter().filter(|v| **v == 0.0).count()).sum();
    assert!(zeros > 0);
    let e = store.check_intact().unwrap_err().to_string();
    assert!(e.contains("small.st") && e.contains("truncated while it was being read"), "{e}");
    drop(store);
    let out = d.join("after.json");
    let e = attt2m::io::write_atomic(&out, b"{}").unwrap_err().to_string();
    assert!(e.contains("small.st") && e.contains("truncated"), "{e}");
    assert_eq!(listing(&d), ["small.st"]);
}

/// Options one run cannot honour together are refused naming both (clap's exit 2), a bundle's
/// metadata that contradicts its tensors is refused naming the tensor, and an attention
/// picture past its bound is refused before any sampling.
#[test]
fn contradictions_and_unbounded_pictures_are_refused() {
    let d = scratch("contradictions");
    let st = bundle(&d);
    for (args, needles) in [
        (vec!["plan", "--weights", "small.st", "--small"], vec!["--small", "--weights"]),
        (vec!["synth", "--evaluator", "--dtype", "f16", "--out", "e.safetensors"], vec!["--evaluator", "--dtype"]),
        (vec!["convert", "--vqvae", "small.st", "--n-head", "4", "--out", "x.safetensors"], vec!["--transformer"]),
        (vec!["convert", "--vqvae", "small.st", "--transformer-heads", "4", "--out", "x.safetensors"], vec!["--clip"]),
        (vec!["generate", "--weights", "small.st", "--text", "walk", "--greedy", "--temperature", "0.5", "--out", "o.bvh"], vec!["--greedy", "--temperature"]),
    ] {
        let before = listing(&d);
        let o = bin().args(&args).current_dir(&d).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(needles.iter().all(|n| err.contains(n)), "{args:?}: {err}");
        assert_eq!(listing(&d), before);
    }
    // The same bundle with a metadata `dtype` its tensors contradict, or another file's format.
    let store = attt2m::io::weights::WeightStore::open(&st).unwrap();
    for (key, value, needles) in [
        ("dtype", "f16", vec!["metadata `dtype` = \"f16\"", "is F32"]),
        ("dtype", "int8", vec!["neither f32 nor f16"]),
        ("format", "attt2m-weights/1", vec!["metadata `format`", "holds a bundle"]),
        ("format", "attt2m-bundle/9", vec!["not a format this attt2m reads"]),
        ("format", "t2m-evaluator", vec!["T2M evaluator"]),
    ] {
        let mut meta = store.metadata.clone();
        meta.insert(key.into(), value.into());
        let p = d.join(format!("meta-{key}-{value}.st").replace('/', "_"));
        attt2m::io::weights::write_safetensors(&p, &store.tensors, &meta).unwrap();
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        for args in [vec!["inspect", name.as_str()], vec!["generate", "--weights", name.as_str(), "--text", "walk", "--out", "o.bvh"]] {
            let mut n = needles.clone();
            n.push(name.as_str());
            refused(&d, &args, &n, &[&p]);
        }
    }
    // Twenty 60-second segments (7416×16680 px) and one of 25 minutes (180216 px wide): past
    // 2^26 pixels and 32767 px a side, refused before sampling.
    let mut a = vec!["generate", "--weights", "small.st", "--attention-png", "a.png", "--out", "o.bvh"];
    for _ in 0..20 {
        a.extend(["--compose", "a person walks#60"]);
    }
    refused(&d, &a, &["--attention-png", "7416×16680 px", "67108864 pixels"], &[&st]);
    let a = ["generate", "--weights", "small.st", "--attention-png", "a.png", "--out", "o.bvh", "--compose", "a person walks#1500"];
    let t = std::time::Instant::now();
    refused(&d, &a, &["--attention-png", "px", "at most 32767"], &[&st]);
    assert!(t.elapsed().as_secs() < 20, "refused only after {:?}", t.elapsed());
}
