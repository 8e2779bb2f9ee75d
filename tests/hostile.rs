//! Hostile and careless input over every subcommand. Each case asserts the exit code, a message
//! naming the culprit (file, tensor or flag), no panic, every input file byte-for-byte unchanged,
//! and an output directory as empty as before. Inputs are built once per run in a scratch
//! directory (fixture copies, a small synthetic bundle, and crafted bad files).

#[path = "common/files.rs"]
mod files;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const FIX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures");

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_WEIGHTS").env("ATTT2M_TUNE", "0");
    c
}

fn scratch(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("hostile-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An f32 or i64 `.npy` of `shape` (npy v1.0, little-endian, C order).
fn npy(path: &Path, descr: &str, shape: &[usize], data: &[u8]) {
    std::fs::write(path, files::npy_bytes(descr, shape, data)).unwrap();
}

fn f32s(v: &[f32]) -> Vec<u8> {
    files::f32_bytes(v)
}

/// A zip holding `archive/data.pkl` = `pickle` (the layout of `torch.save`).
fn torch_zip(path: &Path, pickle: &[u8]) {
    use std::io::Write;
    let f = std::fs::File::create(path).unwrap();
    let mut z = zip::ZipWriter::new(f);
    let o = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    z.start_file("archive/data.pkl", o).unwrap();
    z.write_all(pickle).unwrap();
    z.start_file("archive/version", o).unwrap();
    z.write_all(b"3\n").unwrap();
    z.finish().unwrap();
}

/// Builds every input file the cases name (as `@name`).
fn inputs(dir: &Path) -> BTreeMap<&'static str, PathBuf> {
    let mut m = BTreeMap::new();
    let mut put = |k: &'static str, p: PathBuf| {
        m.insert(k, p);
    };
    for (k, rel) in [
        ("clip.st", "official/clip_text.weights.safetensors"),
        ("vq.st", "official/vqvae_t2m.weights.safetensors"),
        ("vq.pth", "official/vqvae_t2m.pth"),
        ("trans.pth", "official/trans.pth"),
        ("trans.st", "official/trans.weights.safetensors"),
        ("f.npy", "humanml3d/012314_features.npy"),
        ("mean.npy", "humanml3d/Mean.npy"),
        ("std.npy", "humanml3d/Std.npy"),
    ] {
        let p = dir.join(k);
        std::fs::copy(Path::new(FIX).join(rel), &p).unwrap();
        put(k, p);
    }
    let b = dir.join("bundle.st");
    let o = bin().args(["synth", "--small", "--seed", "3", "--out"]).arg(&b).output().unwrap();
    assert!(o.status.success(), "synth: {}", String::from_utf8_lossy(&o.stderr));
    put("bundle.st", b.clone());
    let bytes = std::fs::read(&b).unwrap();
    let w = |name: &'static str, data: &[u8], put: &mut dyn FnMut(&'static str, PathBuf)| {
        let p = dir.join(name);
        std::fs::write(&p, data).unwrap();
        put(name, p);
    };
    w("truncated.st", &bytes[..bytes.len() / 3], &mut put);
    w("header-only.st", &bytes[..64], &mut put);
    w("garbage.bin", &[0x5a; 4096], &mut put);
    w("empty.bin", b"", &mut put);
    w("prompts.txt", b"a person walks\n", &mut put);
    w("blank-prompts.txt", b"\n   \n\n", &mut put);
    w("bad-tokenizer.json", b"{\"model\": 3}", &mut put);
    w("script.txt", b"a person walks#2\na person sits#\n", &mut put);
    w("bad-script.txt", b"a person walks#2\na person jumps#soon\n", &mut put);
    w("blank-script.txt", b"\n  \n// only a comment\n", &mut put);
    w("codes.json", b"[1, 2, 3]", &mut put);
    w("codes-neg.json", b"[1, -2, 3]", &mut put);
    w("codes-big.json", b"[1, 99999, 3]", &mut put);
    w("codes-float.json", b"[1, 2.5]", &mut put);
    w("codes-empty.json", b"[]", &mut put);
    w("codes-text.json", b"walk forward", &mut put);
    w("codes-object.json", b"{\"codes\": [1]}", &mut put);
    // A pickle that would run `os.system("touch pwned")` if it were executed.
    let evil = b"\x80\x02cposix\nsystem\nq\x00X\x0b\x00\x00\x00touch pwnedq\x01\x85q\x02Rq\x03.";
    let p = dir.join("evil.pth");
    torch_zip(&p, evil);
    put("evil.pth", p);
    let p = dir.join("not-a-dict.pth");
    torch_zip(&p, b"\x80\x02K\x07.");
    put("not-a-dict.pth", p);
    // Motion features: NaN, wrong channels, 1-D, int64, 0 frames, a header that lies.
    let t = 40;
    let mut nan = vec![0.1f32; t * 263];
    nan[5 * 263 + 7] = f32::NAN;
    for (k, shape, data) in [
        ("nan-features.npy", vec![t, 263], f32s(&nan)),
        ("features-100.npy", vec![t, 100], f32s(&vec![0.0; t * 100])),
        ("features-1d.npy", vec![263], f32s(&[0.0; 263])),
        ("features-0.npy", vec![0, 263], Vec::new()),
        ("features-3d.npy", vec![2, t, 263], f32s(&vec![0.0; 2 * t * 263])),
        ("features-lies.npy", vec![1_000_000_000, 263], f32s(&[0.0; 263])),
    ] {
        let p = dir.join(k);
        npy(&p, "<f4", &shape, &data);
        put(k, p);
    }
    let p = dir.join("features-i64.npy");
    npy(&p, "<i8", &[t, 263], &vec![0u8; t * 263 * 8]);
    put("features-i64.npy", p);
    let p = dir.join("codes-2d.npy");
    npy(&p, "<i8", &[2, 3], &[1i64, 2, 3, 4, 5, 6].iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>());
    put("codes-2d.npy", p);
    let p = dir.join("fifo");
    assert!(Command::new("mkfifo").arg(&p).status().unwrap().success());
    put("fifo", p);
    let p = dir.join("a-directory");
    std::fs::create_dir_all(&p).unwrap();
    put("a-directory", p);
    m
}

/// One hostile run: arguments (`@name` is an input file, `^name` a path in the output
/// directory), the exit code, and what the message must contain.
struct Case {
    args: &'static [&'static str],
    code: i32,
    needles: &'static [&'static str],
}

const fn c(args: &'static [&'static str], code: i32, needles: &'static [&'static str]) -> Case {
    Case { args, code, needles }
}

/// Cases that fail before any device work or on arguments (clap's are exit 2).
const CASES: &[Case] = &[
    // generate
    c(&["generate", "--weights", "@bundle.st", "--out", "^m.bvh"], 1, &["no prompt"]),
    c(&["generate", "--weights", "@bundle.st", "--prompts", "@blank-prompts.txt", "--out", "^m.bvh"], 1, &["blank-prompts.txt", "no prompts"]),
    c(&["generate", "--weights", "@bundle.st", "--prompts", "^missing.txt", "--out", "^m.bvh"], 1, &["missing.txt"]),
    c(&["generate", "--weights", "^missing.st", "--text", "x", "--out", "^m.bvh"], 1, &["missing.st", "no such file"]),
    c(&["generate", "--weights", "@a-directory", "--text", "x", "--out", "^m.bvh"], 1, &["a-directory", "directory"]),
    c(&["generate", "--weights", "@fifo", "--text", "x", "--out", "^m.bvh"], 1, &["fifo", "not a regular file"]),
    c(&["generate", "--weights", "@garbage.bin", "--text", "x", "--out", "^m.bvh"], 1, &["garbage.bin"]),
    c(&["generate", "--weights", "@empty.bin", "--text", "x", "--out", "^m.bvh"], 1, &["empty.bin"]),
    c(&["generate", "--weights", "@truncated.st", "--text", "x", "--out", "^m.bvh"], 1, &["truncated.st"]),
    c(&["generate", "--weights", "@header-only.st", "--text", "x", "--out", "^m.bvh"], 1, &["header-only.st"]),
    c(&["generate", "--weights", "@vq.pth", "--text", "x", "--out", "^m.bvh"], 1, &["vq.pth", "attt2m convert"]),
    c(&["generate", "--weights", "@clip.st", "--text", "x", "--out", "^m.bvh"], 1, &["clip.st", "not a bundle"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^m.txt"], 1, &["m.txt", "unknown output format"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^motion"], 1, &["motion", "no extension"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "@a-directory"], 1, &["a-directory", "is a directory"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^no/such/dir/m.bvh"], 1, &["no/such/dir", "does not exist"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "@f.npy/m.bvh"], 1, &["f.npy", "is not a directory"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^LONG.bvh"], 1, &["file name is", "at most 255"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "@bundle.st"], 1, &["--out", "--weights"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.npy", "--features-out", "^a.npy"], 1, &["--features-out", "same file"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--codes-out", "^c.npy"], 1, &["--codes-out", ".json"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--attention-png", "^a.gif"], 1, &["--attention-png", ".png"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--samples", "0"], 2, &["--samples", "outside"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--samples", "18446744073709551616"], 2, &["--samples"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--batch-size", "0"], 2, &["--batch-size", "outside"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--min-tokens", "60"], 1, &["--min-tokens"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--max-tokens", "0"], 1, &["--max-tokens"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--max-tokens", "1000"], 1, &["--max-tokens", "exceeds"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--greedy", "--temperature", "0.5"], 2, &["--greedy", "--temperature"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--temperature", "0"], 1, &["temperature"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--temperature", "NaN"], 1, &["temperature"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--tokenizer", "@bad-tokenizer.json"], 1, &["bad-tokenizer.json"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--tokenizer", "@fifo"], 1, &["fifo", "not a regular file"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--adapter", "no-such-adapter-xyz"], 1, &["no-such-adapter-xyz"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^a.bvh", "--seed", "-1"], 2, &["--seed"]),
    // generate: long motions
    c(&["generate", "--weights", "@bundle.st", "--compose", "walk#abc", "--out", "^m.bvh"], 1, &["--compose", "walk#abc", "seconds"]),
    c(&["generate", "--weights", "@bundle.st", "--compose", "walk#-3", "--out", "^m.bvh"], 1, &["--compose", "-3"]),
    c(&["generate", "--weights", "@bundle.st", "--compose", "walk#0", "--out", "^m.bvh"], 1, &["--compose", "positive"]),
    c(&["generate", "--weights", "@bundle.st", "--compose", "#4", "--out", "^m.bvh"], 1, &["--compose", "no text"]),
    c(&["generate", "--weights", "@bundle.st", "--compose", "walk#2000000", "--out", "^m.bvh"], 1, &["10000000 codes", "host memory"]),
    c(&["generate", "--weights", "@bundle.st", "--compose", "walk#4", "--text", "x", "--out", "^m.bvh"], 2, &["--compose", "--text"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "@bad-script.txt", "--out", "^m.bvh"], 1, &["bad-script.txt:2", "soon"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "@blank-script.txt", "--out", "^m.bvh"], 1, &["blank-script.txt", "no segments"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "^missing-script.txt", "--out", "^m.bvh"], 1, &["missing-script.txt"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "@script.txt", "--out", "@script.txt"], 1, &["--out", "--compose-file"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "@script.txt", "--out", "^m.bvh", "--keep", "50"], 1, &["--keep", "50"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "@script.txt", "--out", "^m.bvh", "--keep", "-1"], 2, &["--keep"]),
    c(&["generate", "--weights", "@bundle.st", "--compose-file", "@script.txt", "--out", "^m.bvh", "--segments-out", "^s.txt"], 1, &["--segments-out", ".json"]),
    c(&["generate", "--weights", "@bundle.st", "--text", "x", "--out", "^m.bvh", "--segments-out", "^s.json"], 1, &["--segments-out", "--compose"]),
    c(&["generate", "--weights", "@bundle.st", "--continue-from", "@f.npy", "--out", "^m.bvh"], 1, &["--continue-from", "--text"]),
    c(&["generate", "--weights", "@bundle.st", "--continue-from", "@features-100.npy", "--text", "x", "--out", "^m.bvh"], 1, &["features-100.npy", "263"]),
    c(&["generate", "--weights", "@bundle.st", "--continue-from", "@nan-features.npy", "--text", "x", "--out", "^m.bvh"], 1, &["nan-features.npy", "non-finite"]),
    c(&["generate", "--weights", "@bundle.st", "--continue-from", "@features-0.npy", "--text", "x", "--out", "^m.bvh"], 1, &["features-0.npy"]),
    c(&["generate", "--weights", "@bundle.st", "--continue-from", "^missing.npy", "--text", "x", "--out", "^m.bvh"], 1, &["missing.npy"]),
    c(&["generate", "--weights", "@bundle.st", "--continue-from", "@f.npy", "--text", "x", "--out", "@f.npy"], 1, &["--out", "--continue-from"]),
    c(&["seams", "--weights", "@bundle.st"], 1, &["no segments", "--compose"]),
    c(&["seams", "--weights", "@bundle.st", "--compose", "walk#x"], 1, &["--compose", "walk#x"]),
    c(&["seams", "--weights", "@bundle.st", "--compose", "walk#2", "--samples", "0"], 2, &["--samples"]),
    c(&["seams", "--weights", "@bundle.st", "--compose", "walk#2", "--json", "@bundle.st"], 1, &["--json", "--weights"]),
    // tokenize, embed-text
    c(&["tokenize", "--tokenizer", "@bad-tokenizer.json", "hello"], 1, &["bad-tokenizer.json"]),
    c(&["tokenize", "--tokenizer", "^missing.json", "hello"], 1, &["missing.json"]),
    c(&["embed-text", "--clip", "^missing.st", "--out", "^e.safetensors", "hi"], 1, &["missing.st"]),
    c(&["embed-text", "--clip", "@vq.st", "--out", "^e.safetensors", "hi"], 1, &["vq.st"]),
    c(&["embed-text", "--clip", "@garbage.bin", "--out", "^e.safetensors", "hi"], 1, &["garbage.bin"]),
    c(&["embed-text", "--clip", "@clip.st", "--out", "@clip.st", "hi"], 1, &["--out", "--clip", "destroy"]),
    c(&["embed-text", "--clip", "@clip.st", "--out", "^no/dir/e.safetensors", "hi"], 1, &["does not exist"]),
    // sample
    c(&["sample", "--greedy", "--transformer", "^missing.st", "--text", "x", "--clip", "@clip.st", "--out", "^s.json"], 1, &["missing.st"]),
    c(&["sample", "--greedy", "--transformer", "@vq.st", "--text", "x", "--clip", "@clip.st", "--out", "^s.json"], 1, &["vq.st"]),
    c(&["sample", "--greedy", "--transformer", "@trans.st", "--out", "^s.json"], 2, &["--word-features"]),
    c(&["sample", "--transformer", "@trans.st", "--word-features", "@f.npy", "--sentence-feature", "@mean.npy", "--out", "^s.json"], 2, &["--greedy"]),
    c(&["sample", "--greedy", "--seed", "3", "--transformer", "@trans.st", "--text", "x", "--clip", "@clip.st", "--out", "^s.json"], 2, &["--seed", "--greedy"]),
    c(&["sample", "--greedy", "--transformer", "@trans.st", "--word-features", "@f.npy", "--sentence-feature", "@mean.npy", "--out", "^s.json"], 1, &["f.npy"]),
    c(&["sample", "--greedy", "--transformer", "@trans.st", "--text", "x", "--clip", "@clip.st", "--out", "@trans.st"], 1, &["--out", "destroy"]),
    // encode
    c(&["encode", "--vqvae", "@vq.st", "--motion", "^missing.npy", "--out", "^c.json"], 1, &["missing.npy"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@features-1d.npy", "--out", "^c.json"], 1, &["features-1d.npy"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@features-100.npy", "--out", "^c.json"], 1, &["features-100.npy", "263"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@nan-features.npy", "--out", "^c.json"], 1, &["nan-features.npy"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@features-i64.npy", "--out", "^c.json"], 1, &["features-i64.npy"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@features-lies.npy", "--out", "^c.json"], 1, &["features-lies.npy"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@features-0.npy", "--out", "^c.json"], 1, &["features-0.npy"]),
    c(&["encode", "--vqvae", "@clip.st", "--motion", "@f.npy", "--out", "^c.json"], 1, &["clip.st"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@f.npy", "--std", "@std.npy", "--out", "^c.json"], 1, &["--mean", "--std"]),
    c(&["encode", "--vqvae", "@vq.st", "--motion", "@f.npy", "--out", "@f.npy"], 1, &["--out", "--motion"]),
    c(&["encode", "--vqvae", "@vq.st", "--features", "@f.npy", "--out", "^c.json"], 1, &["vq.st", "mean", "--features"]),
    c(&["encode", "--weights", "@bundle.st", "--features", "@features-100.npy", "--out", "^c.json"], 1, &["features-100.npy", "263"]),
    c(&["encode", "--weights", "@bundle.st", "--motion", "@f.npy", "--features", "@f.npy", "--out", "^c.json"], 2, &["--motion", "--features"]),
    c(&["encode", "--weights", "@bundle.st", "--out", "^c.json"], 2, &["--motion", "--features"]),
    c(&["encode", "--features", "@f.npy", "--out", "^c.json"], 2, &["--vqvae", "--weights"]),
    c(&["encode", "--weights", "@garbage.bin", "--features", "@f.npy", "--out", "^c.json"], 1, &["garbage.bin"]),
    // decode
    c(&["decode", "--vqvae", "@vq.st", "--codes", "^missing.json", "--out", "^f.npy"], 1, &["missing.json"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-text.json", "--out", "^f.npy"], 1, &["codes-text.json"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-object.json", "--out", "^f.npy"], 1, &["codes-object.json"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-neg.json", "--out", "^f.npy"], 1, &["codes-neg.json", "-2"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-big.json", "--out", "^f.npy"], 1, &["99999"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-float.json", "--out", "^f.npy"], 1, &["codes-float.json"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-empty.json", "--out", "^f.npy"], 1, &["codes-empty.json"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes-2d.npy", "--out", "^f.npy"], 1, &["codes-2d.npy"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes.json", "--out", "^nodir/f.npy"], 1, &["does not exist"]),
    c(&["decode", "--vqvae", "@vq.st", "--codes", "@codes.json", "--out", "@codes.json"], 1, &["--out", "--codes"]),
    // reconstruct
    c(&["reconstruct", "--vqvae", "@vq.st", "--motion", "@f.npy", "--out", "@f.npy"], 1, &["--out", "--motion"]),
    c(&["reconstruct", "--vqvae", "@vq.st", "--motion", "@f.npy", "--out", "^r.npy", "--codes-out", "^r.npy"], 1, &["same file"]),
    c(&["reconstruct", "--vqvae", "@vq.st", "--motion", "@features-0.npy"], 1, &["features-0.npy"]),
    // convert
    c(&["convert", "--out", "^x.safetensors"], 1, &["--vqvae"]),
    c(&["convert", "--vqvae", "@evil.pth", "--out", "^x.safetensors"], 1, &["evil.pth", "posix"]),
    c(&["convert", "--vqvae", "@not-a-dict.pth", "--out", "^x.safetensors"], 1, &["not-a-dict.pth"]),
    c(&["convert", "--vqvae", "@garbage.bin", "--out", "^x.safetensors"], 1, &["garbage.bin"]),
    c(&["convert", "--vqvae", "@vq.pth", "--out", "@vq.pth"], 1, &["--out", "--vqvae"]),
    c(&["convert", "--vqvae", "@vq.pth", "--out", "^nodir/x.safetensors"], 1, &["does not exist"]),
    c(&["convert", "--vqvae", "@vq.pth", "--dataset", "mars", "--out", "^x.safetensors"], 2, &["mars"]),
    c(&["convert", "--transformer", "@trans.pth", "--n-head", "0", "--out", "^x.safetensors"], 1, &["head"]),
    c(&["convert", "--vqvae", "@vq.pth", "--dtype", "f8", "--out", "^x.safetensors"], 2, &["f8"]),
    c(&["convert", "--vqvae", "@vq.pth", "--mean", "@features-100.npy", "--std", "@std.npy", "--out", "^x.safetensors"], 1, &["features-100.npy", "1-D"]),
    // inspect
    c(&["inspect", "@fifo"], 1, &["fifo", "not a regular file"]),
    c(&["inspect", "@a-directory"], 1, &["a-directory", "directory"]),
    c(&["inspect", "@garbage.bin"], 1, &["garbage.bin"]),
    c(&["inspect", "@empty.bin"], 1, &["empty.bin"]),
    c(&["inspect", "^missing.st"], 1, &["missing.st"]),
    c(&["inspect", "@evil.pth"], 1, &["evil.pth", "posix"]),
    // joints
    c(&["joints", "--features", "@f.npy", "--out", "^j.xyz"], 1, &["j.xyz"]),
    c(&["joints", "--features", "@nan-features.npy", "--out", "^j.bvh"], 1, &["nan-features.npy"]),
    c(&["joints", "--features", "@features-100.npy", "--out", "^j.bvh"], 1, &["features-100.npy"]),
    c(&["joints", "--features", "@f.npy", "--dataset", "kit", "--out", "^j.bvh"], 1, &["kit"]),
    c(&["joints", "--features", "@f.npy", "--mean", "@mean.npy", "--out", "^j.bvh"], 2, &["--std"]),
    c(&["joints", "--features", "@features-0.npy", "--out", "^j.bvh"], 1, &["frame"]),
    c(&["joints", "--features", "@f.npy", "--out", "^j.bvh", "--out", "^nodir/j.gif"], 1, &["nodir", "does not exist"]),
    // plan, bench, tune, selftest, synth
    c(&["plan", "--batch", "0"], 2, &["--batch"]),
    c(&["plan", "--batch", "18446744073709551615"], 2, &["--batch"]),
    c(&["plan", "--weights", "@garbage.bin"], 1, &["garbage.bin"]),
    c(&["bench", "--reps", "0"], 2, &["--reps"]),
    c(&["bench", "--e2e-only", "--batches", "0"], 2, &["--batches"]),
    c(&["tune", "--reps", "0"], 2, &["--reps"]),
    // A corrupt cache is replaced by `tune` (tests/tune.rs); one that is not a file is refused.
    c(&["tune", "--cache", "@fifo"], 1, &["fifo", "not a regular file"]),
    c(&["selftest", "--adapter", "no-such-adapter-xyz"], 1, &["no-such-adapter-xyz"]),
    c(&["synth", "--small", "--out", "^nodir/s.safetensors"], 1, &["does not exist"]),
    c(&["synth", "--small", "--dataset", "mars", "--out", "^s.safetensors"], 2, &["mars"]),
    c(&["synth", "--small", "--out", "@a-directory"], 1, &["is a directory"]),
];

fn listing(d: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    v.sort();
    v
}

fn snapshot(files: &BTreeMap<&'static str, PathBuf>) -> BTreeMap<&'static str, Vec<u8>> {
    files.iter().filter(|(_, p)| p.is_file()).map(|(k, p)| (*k, std::fs::read(p).unwrap())).collect()
}

#[test]
fn every_hostile_case_fails_cleanly() {
    assert!(CASES.len() >= 60, "{} cases", CASES.len());
    let root = scratch("cases");
    let dir = root.join("in");
    std::fs::create_dir_all(&dir).unwrap();
    let files = inputs(&dir);
    let before = snapshot(&files);
    let out = root.join("out");
    std::fs::create_dir_all(&out).unwrap();
    let long = "x".repeat(300);
    let mut failures = Vec::new();
    for case in CASES {
        let args: Vec<String> = case
            .args
            .iter()
            .map(|a| {
                if let Some(name) = a.strip_prefix('@') {
                    let (k, rest) = name.split_once('/').map_or((name, None), |(k, r)| (k, Some(r)));
                    let p = files.get(k).unwrap_or_else(|| panic!("no input `{k}`"));
                    rest.map_or(p.clone(), |r| p.join(r)).to_string_lossy().into_owned()
                } else if let Some(name) = a.strip_prefix('^') {
                    out.join(name.replace("LONG", &long)).to_string_lossy().into_owned()
                } else {
                    a.to_string()
                }
            })
            .collect();
        let o = bin().args(&args).current_dir(&out).stdin(Stdio::null()).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let mut why = Vec::new();
        if o.status.code() != Some(case.code) {
            why.push(format!("exit {:?}, expected {}", o.status.code(), case.code));
        }
        for n in case.needles {
            if !err.contains(n) {
                why.push(format!("message lacks `{n}`"));
            }
        }
        if err.contains("panicked") {
            why.push("panicked".into());
        }
        let left = listing(&out);
        if !left.is_empty() {
            why.push(format!("left {left:?} in the output directory"));
            for f in left {
                let _ = std::fs::remove_file(out.join(f));
            }
        }
        if !why.is_empty() {
            failures.push(format!("{:?}: {}\n    stderr: {}", case.args, why.join("; "), err.trim()));
        }
    }
    assert_eq!(snapshot(&files), before, "an input file changed");
    assert!(!dir.join("pwned").exists() && !out.join("pwned").exists(), "the pickle ran code");
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), CASES.len(), failures.join("\n"));
}

fn temporaries(d: &Path) -> Vec<String> {
    listing(d).into_iter().filter(|n| n.ends_with(".tmp")).collect()
}

/// A write that fails part-way (here: a file-size limit, as a full disk would) leaves none of the
/// run's outputs and no temporary, although the outputs before it were complete.
#[test]
fn a_failed_write_leaves_no_output_and_no_temporary() {
    let d = scratch("efbig");
    let f = d.join("f.npy");
    std::fs::copy(Path::new(FIX).join("humanml3d/012314_features.npy"), &f).unwrap();
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    // 300 blocks is 150-300 KB (the shell's block is 512 or 1024 bytes): the JSON and BVH of this
    // clip fit (130 KB, 118 KB), its GIF (400 KB) does not. SIGXFSZ ignored: write() fails instead.
    let cmd = format!(
        "trap '' XFSZ; ulimit -f 300 && exec '{}' joints --features '{}' --out a.json --out c.bvh --out b.gif",
        env!("CARGO_BIN_EXE_attt2m"),
        f.display()
    );
    let o = Command::new("sh").args(["-c", &cmd]).current_dir(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("b.gif") && err.contains("File too large"), "{err}");
    assert_eq!(listing(&out), Vec::<String>::new(), "all or nothing: {err}");
    // Without the limit all three are written.
    let o = bin().args(["joints", "--features"]).arg(&f).args(["--out", "a.json", "--out", "c.bvh", "--out", "b.gif"]).current_dir(&out).output().unwrap();
    assert!(o.status.success());
    assert_eq!(listing(&out), vec!["a.json", "b.gif", "c.bvh"]);
}

/// A signal while a run writes its outputs: exit 130 (SIGINT, SIGTERM, SIGHUP) or 128 + its
/// number (SIGUSR1, SIGUSR2, SIGALRM) with none of them and no temporary (or, where the signal
/// came after the last rename, exit 0 with all of them).
#[test]
fn a_signal_during_the_writes_leaves_all_or_nothing() {
    let d = scratch("signal");
    let b = d.join("b.safetensors");
    let o = bin().args(["synth", "--small", "--seed", "4", "--out"]).arg(&b).output().unwrap();
    assert!(o.status.success());
    for (signal, code) in [("INT", 130), ("TERM", 130), ("HUP", 130), ("USR1", 138), ("USR2", 140), ("ALRM", 142)] {
        let out = d.join(format!("out-{signal}"));
        std::fs::create_dir_all(&out).unwrap();
        let mut child = bin()
            .args(["generate", "--quiet", "--text", "a person walks", "--samples", "60", "--out", "m.gif", "--weights"])
            .arg(&b)
            .current_dir(&out)
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // The write phase has begun once a temporary exists.
        let t0 = std::time::Instant::now();
        while temporaries(&out).is_empty() && t0.elapsed().as_secs() < 120 && child.try_wait().unwrap().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(Command::new("kill").args([&format!("-{signal}"), &child.id().to_string()]).status().unwrap().success());
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        let files = listing(&out);
        assert!(temporaries(&out).is_empty(), "SIG{signal} left temporaries: {files:?}");
        match o.status.code() {
            Some(c) if c == code => assert!(files.is_empty(), "SIG{signal}: {} of 60 outputs left: {err}", files.len()),
            Some(0) => assert_eq!(files.len(), 60, "finished before SIG{signal}"),
            c => panic!("SIG{signal}: exit {c:?}, expected {code}: {err}"),
        }
        assert!(!err.contains("panicked"), "{err}");
    }
    // A file-size limit (SIGXFSZ) fails the write that passes it: exit 1 naming the output, no
    // temporary.
    let out = d.join("out-XFSZ");
    std::fs::create_dir_all(&out).unwrap();
    let o = Command::new("sh")
        .arg("-c")
        .arg(r#"ulimit -f 64 && exec "$@""#)
        .arg("sh")
        .arg(env!("CARGO_BIN_EXE_attt2m"))
        .args(["generate", "--quiet", "--text", "a person walks", "--out", "m.gif", "--out", "m.json", "--weights"])
        .arg(&b)
        .env("ATTT2M_TUNE", "0")
        .current_dir(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("m.") && err.contains("File too large"), "{err}");
    assert_eq!(listing(&out), Vec::<String>::new());
}
