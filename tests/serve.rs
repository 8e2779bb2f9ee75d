//! `attt2m serve` on an ephemeral loopback port through a real HTTP client (ureq), on a small
//! synthetic bundle: answers byte-identical to `attt2m generate`, every error status, many
//! concurrent requests with none lost (and batched), a client that disconnects or times out
//! cancelling its request, the API key and CORS defaults, and the page in headless Chromium.
#![cfg(feature = "serve")]

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_attt2m"));
    c.env_remove("ATTT2M_WEIGHTS").env_remove("ATTT2M_API_KEY");
    c
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("serve-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bundle() -> &'static Path {
    static B: OnceLock<PathBuf> = OnceLock::new();
    B.get_or_init(|| {
        let p = tmp("bundle").join("small.safetensors");
        let o = bin().args(["synth", "--dataset", "t2m", "--seed", "5", "--small", "--out"]).arg(&p).output().unwrap();
        assert!(o.status.success(), "synth failed: {}", String::from_utf8_lossy(&o.stderr));
        p
    })
}

/// A server process, killed when dropped (and stopping by itself after a minute idle).
struct Server {
    child: Child,
    base: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(extra: &[&str]) -> Server {
    let mut child = bin()
        .args(["serve", "--addr", "127.0.0.1:0", "--idle-exit", "60", "--weights"])
        .arg(bundle())
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
    let base = line.trim().strip_prefix("listening on ").unwrap_or_else(|| panic!("first line {line:?}")).to_string();
    assert!(base.starts_with("http://127.0.0.1:") && !base.ends_with(":0"), "{base}");
    Server { child, base }
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder().http_status_as_error(false).timeout_global(Some(Duration::from_secs(120))).build().into()
}

/// Status, headers and body of a POST of `json`.
fn post(base: &str, route: &str, json: &str) -> (u16, ureq::http::HeaderMap, Vec<u8>) {
    let mut r = agent().post(format!("{base}{route}")).header("content-type", "application/json").send(json).unwrap();
    let body = r.body_mut().with_config().limit(64 << 20).read_to_vec().unwrap();
    (r.status().as_u16(), r.headers().clone(), body)
}

fn get(base: &str, route: &str) -> (u16, Vec<u8>) {
    let mut r = agent().get(format!("{base}{route}")).call().unwrap();
    let body = r.body_mut().with_config().limit(64 << 20).read_to_vec().unwrap();
    (r.status().as_u16(), body)
}

fn error_of(body: &[u8]) -> (String, Option<String>, String) {
    let v: serde_json::Value = serde_json::from_slice(body).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(body)));
    let e = &v["error"];
    (e["kind"].as_str().unwrap().to_string(), e["field"].as_str().map(str::to_string), e["message"].as_str().unwrap().to_string())
}

/// What `attt2m generate ARGS --out out.EXT` writes.
fn cli(args: &[&str], ext: &str) -> Vec<u8> {
    let d = tmp(&format!("cli-{}", args.join("-").replace(['/', ' ', '#'], "_")));
    let out = d.join(format!("out.{ext}"));
    let o = bin().args(["generate", "--quiet", "--weights"]).arg(bundle()).args(args).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out).unwrap()
}

#[test]
fn answers_are_the_command_line_s_files() {
    let s = serve(&[]);
    let (st, model) = get(&s.base, "/v1/model");
    assert_eq!(st, 200);
    let m: serde_json::Value = serde_json::from_slice(&model).unwrap();
    assert_eq!((m["dataset"].as_str(), m["joints"].as_u64(), m["max_codes"].as_u64()), (Some("t2m"), Some(22), Some(50)), "{m}");
    assert_eq!(get(&s.base, "/health"), (200, br#"{"status":"ok"}"#.to_vec()));
    let cases: [(&str, &[&str]); 4] = [
        (r#"{"text": "a person walks forward", "seed": 3, "seconds": 2}"#, &["--text", "a person walks forward", "--seed", "3", "--seconds", "2"]),
        (r#"{"text": "a person jumps", "seed": 8, "codes": 5, "temperature": 0.7, "top_k": 20}"#, &["--text", "a person jumps", "--seed", "8", "--codes", "5", "--temperature", "0.7", "--top-k", "20"]),
        (r#"{"text": "a person waves", "greedy": true, "max_tokens": 9}"#, &["--text", "a person waves", "--greedy", "--max-tokens", "9"]),
        (r#"{"text": "someone sits down"}"#, &["--text", "someone sits down"]),
    ];
    for (json, args) in cases {
        for format in ["json", "npy", "bvh"] {
            let body = format!("{}, \"format\": \"{format}\"}}", json.trim_end_matches('}'));
            let (st, h, got) = post(&s.base, "/v1/generate", &body);
            assert_eq!(st, 200, "{body}: {}", String::from_utf8_lossy(&got));
            assert_eq!(got, cli(args, format), "{body} differs from generate {args:?}");
            // The same file again from the kept result.
            let id = h["x-attt2m-result"].to_str().unwrap();
            assert_eq!(get(&s.base, &format!("/v1/results/{id}/motion.{format}")), (200, got));
        }
    }
    // A long motion, and its attention picture as `--attention-png` draws it.
    let (st, h, got) = post(&s.base, "/v1/compose", r#"{"segments": [{"text": "walk forward", "seconds": 1.5}, {"text": "turn around", "seconds": 1}, {"text": "sit down"}], "seed": 4, "keep": 3, "format": "bvh"}"#);
    assert_eq!(st, 200, "{}", String::from_utf8_lossy(&got));
    let args = ["--compose", "walk forward#1.5", "--compose", "turn around#1", "--compose", "sit down#", "--seed", "4", "--keep", "3"];
    assert_eq!(got, cli(&args, "bvh"));
    let id = h["x-attt2m-result"].to_str().unwrap();
    let d = tmp("compose-png");
    let o = bin().args(["generate", "--quiet", "--weights"]).arg(bundle()).args(args).args(["--out", "m.json", "--attention-png", "a.png", "--segments-out", "s.json"]).current_dir(&d).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(get(&s.base, &format!("/v1/results/{id}/attention.png")), (200, std::fs::read(d.join("a.png")).unwrap()));
    let (st, seg) = get(&s.base, &format!("/v1/results/{id}/segments.json"));
    assert_eq!(st, 200);
    let want: serde_json::Value = serde_json::from_slice(&std::fs::read(d.join("s.json")).unwrap()).unwrap();
    assert_eq!(serde_json::from_slice::<serde_json::Value>(&seg).unwrap(), want);
}

#[test]
fn streams_progress_then_the_result() {
    let s = serve(&[]);
    let mut r = agent().post(format!("{}/v1/generate", s.base)).header("content-type", "application/json").send(r#"{"text": "a person runs", "seed": 2, "codes": 6, "stream": true, "attention": true}"#).unwrap();
    assert_eq!(r.status(), 200);
    assert!(r.headers()["content-type"].to_str().unwrap().starts_with("text/event-stream"));
    let text = r.body_mut().read_to_string().unwrap();
    let events: Vec<(&str, serde_json::Value)> = text
        .split("\n\n")
        .filter_map(|e| {
            let name = e.lines().find_map(|l| l.strip_prefix("event: "))?;
            let data = e.lines().find_map(|l| l.strip_prefix("data: "))?;
            Some((name, serde_json::from_str(data).unwrap()))
        })
        .collect();
    let sampling: Vec<u64> = events.iter().filter(|(n, d)| *n == "progress" && d["phase"] == "sampling").map(|(_, d)| d["codes"].as_u64().unwrap()).collect();
    assert_eq!(sampling, [1, 2, 3, 4, 5, 6], "{text}");
    let (last, result) = events.last().unwrap();
    assert_eq!(*last, "result", "{text}");
    assert_eq!(result["codes"], 6);
    let body = result["body"].as_str().unwrap().as_bytes().to_vec();
    assert_eq!(body, cli(&["--text", "a person runs", "--seed", "2", "--codes", "6"], "json"));
    let (st, png) = get(&s.base, result["attention"].as_str().unwrap());
    assert_eq!((st, &png[1..4]), (200, &b"PNG"[..]));
}

#[test]
fn every_error_has_its_status_and_names_its_field() {
    let s = serve(&["--max-body", "4096"]);
    let bad: [(&str, &str, u16, &str, Option<&str>); 14] = [
        ("/v1/generate", r#"{"text": "a""#, 400, "invalid_json", None),
        ("/v1/generate", r#"["a person walks"]"#, 400, "invalid_request", None),
        ("/v1/generate", r#"{"text": 5}"#, 400, "invalid_request", Some("text")),
        ("/v1/generate", r#"{"text": "a", "sed": 1}"#, 400, "invalid_request", Some("sed")),
        ("/v1/generate", r#"{"seed": 1}"#, 400, "invalid_request", Some("text")),
        ("/v1/generate", r#"{"text": "   "}"#, 400, "invalid_request", Some("text")),
        ("/v1/generate", r#"{"text": "a", "seed": -1}"#, 400, "invalid_request", Some("seed")),
        ("/v1/generate", r#"{"text": "a", "seconds": 1e9}"#, 400, "invalid_request", Some("seconds")),
        ("/v1/generate", r#"{"text": "a", "codes": 0}"#, 400, "invalid_request", Some("codes")),
        ("/v1/generate", r#"{"text": "a", "top_k": 1000}"#, 400, "invalid_request", Some("top_k")),
        ("/v1/generate", r#"{"text": "a", "temperature": 0}"#, 400, "invalid_request", Some("temperature")),
        ("/v1/generate", r#"{"text": "a", "format": "../../etc/passwd"}"#, 400, "invalid_request", Some("format")),
        ("/v1/compose", r#"{"segments": []}"#, 400, "invalid_request", Some("segments")),
        ("/v1/compose", r#"{"segments": [{"text": "a", "seconds": 1}, {"text": "b", "seconds": "x"}]}"#, 400, "invalid_request", Some("segments[1].seconds")),
    ];
    for (route, json, status, kind, field) in bad {
        let (st, _, body) = post(&s.base, route, json);
        let (k, f, msg) = error_of(&body);
        assert_eq!((st, k.as_str(), f.as_deref()), (status, kind, field), "{json}: {msg}");
    }
    let big = format!(r#"{{"text": "{}"}}"#, "a".repeat(5000));
    let (st, _, body) = post(&s.base, "/v1/generate", &big);
    assert_eq!((st, error_of(&body).0.as_str()), (413, "body_too_large"));
    let mut r = agent().post(format!("{}/v1/generate", s.base)).header("content-type", "text/plain").send("{}").unwrap();
    assert_eq!(r.status(), 415, "{}", r.body_mut().read_to_string().unwrap());
    assert_eq!(get(&s.base, "/nowhere").0, 404);
    assert_eq!(get(&s.base, "/v1/results/0123456789abcdef0000/motion.json").0, 404);
    assert_eq!(get(&s.base, "/v1/results/..%2F..%2Fetc/passwd").0, 404);
    assert_eq!(agent().delete(format!("{}/v1/generate", s.base)).call().unwrap().status(), 405);
    // Nothing above reached the model: it still answers.
    assert_eq!(post(&s.base, "/v1/generate", r#"{"text": "a person walks", "codes": 2}"#).0, 200);
}

/// A compose script that takes the small model several seconds.
fn long_script(segments: usize) -> String {
    let segs: Vec<String> = (0..segments).map(|i| format!(r#"{{"text": "a person walks step {i}", "seconds": 10}}"#)).collect();
    format!(r#"{{"segments": [{}], "seed": 1, "format": "npy"}}"#, segs.join(", "))
}

#[test]
fn timeouts_and_disconnects_cancel_and_free_the_model() {
    let s = serve(&["--timeout", "1"]);
    // Past --timeout: 504, and the model is free at once after it.
    let t = Instant::now();
    let (st, _, body) = post(&s.base, "/v1/compose", &long_script(60));
    assert_eq!((st, error_of(&body).0.as_str()), (504, "timeout"), "{}", String::from_utf8_lossy(&body));
    assert!(t.elapsed() < Duration::from_secs(5), "{:?}", t.elapsed());
    let t = Instant::now();
    assert_eq!(post(&s.base, "/v1/generate", r#"{"text": "a person walks", "codes": 2}"#).0, 200);
    assert!(t.elapsed() < Duration::from_millis(1500), "the cancelled request still held the model: {:?}", t.elapsed());
    drop(s);

    // A streaming client that goes away after its first step.
    let s = serve(&[]);
    let addr = s.base.strip_prefix("http://").unwrap();
    let body = long_script(60).replace(r#""format": "npy""#, r#""stream": true"#);
    let mut c = TcpStream::connect(addr).unwrap();
    write!(c, "POST /v1/compose HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}", body.len()).unwrap();
    c.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    let mut seen = Vec::new();
    let mut buf = [0u8; 4096];
    while !String::from_utf8_lossy(&seen).contains("\"phase\":\"sampling\"") {
        let n = c.read(&mut buf).unwrap();
        assert!(n > 0, "closed before sampling: {}", String::from_utf8_lossy(&seen));
        seen.extend_from_slice(&buf[..n]);
    }
    drop(c);
    let t = Instant::now();
    assert_eq!(post(&s.base, "/v1/generate", r#"{"text": "a person walks", "codes": 2}"#).0, 200);
    assert!(t.elapsed() < Duration::from_millis(1500), "the gone client's request still held the model: {:?}", t.elapsed());
    // A plain (not streaming) client that goes away.
    let mut c = TcpStream::connect(addr).unwrap();
    let body = long_script(60);
    write!(c, "POST /v1/compose HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}", body.len()).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    drop(c);
    let t = Instant::now();
    assert_eq!(post(&s.base, "/v1/generate", r#"{"text": "a person walks", "codes": 2}"#).0, 200);
    assert!(t.elapsed() < Duration::from_millis(1500), "the gone client's request still held the model: {:?}", t.elapsed());
    // A client that sends half a body and stalls is cut off by --read-timeout, not waited for.
    let s2 = serve(&["--read-timeout", "0.5"]);
    let addr2 = s2.base.strip_prefix("http://").unwrap();
    let mut c = TcpStream::connect(addr2).unwrap();
    write!(c, "POST /v1/generate HTTP/1.1\r\nHost: {addr2}\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{{\"text\"").unwrap();
    c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut answer = String::new();
    let _ = c.read_to_string(&mut answer);
    assert!(answer.starts_with("HTTP/1.1 408"), "{answer}");
}

#[test]
fn concurrent_requests_are_batched_and_none_is_lost() {
    let s = serve(&["--max-batch", "16"]);
    let n = 64;
    let results: Vec<(u64, Vec<u8>)> = std::thread::scope(|sc| {
        let handles: Vec<_> = (0..n)
            .map(|i| {
                let base = s.base.clone();
                sc.spawn(move || {
                    let (st, _, body) = post(&base, "/v1/generate", &format!(r#"{{"text": "a person walks {}", "seed": {i}, "format": "npy"}}"#, i % 5));
                    assert_eq!(st, 200, "request {i}: {}", String::from_utf8_lossy(&body));
                    (i, body)
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(results.len(), n as usize);
    // Each equals the same request alone.
    for (i, body) in results.iter().step_by(7) {
        let (st, _, alone) = post(&s.base, "/v1/generate", &format!(r#"{{"text": "a person walks {}", "seed": {i}, "format": "npy"}}"#, i % 5));
        assert_eq!((st, &alone), (200, body), "request {i} batched differs from alone");
    }
    let (_, m) = get(&s.base, "/metrics");
    let m = String::from_utf8(m).unwrap();
    let value = |name: &str| m.lines().find_map(|l| l.strip_prefix(name)).map(|v| v.trim().parse::<f64>().unwrap()).unwrap_or_else(|| panic!("{name} not in {m}"));
    let (rows, batches) = (value("attt2m_batch_rows_sum "), value("attt2m_batch_rows_count "));
    assert!(rows >= n as f64 && batches < rows, "{n} concurrent requests in {batches} batches of {rows} rows: none batched\n{m}");
    assert!(m.contains("attt2m_requests_total{route=\"/v1/generate\",status=\"200\"}"), "{m}");
}

#[test]
fn a_full_queue_answers_503_with_retry_after() {
    let s = serve(&["--max-queue", "1", "--max-batch", "1"]);
    std::thread::scope(|sc| {
        // One long request on the model, then a burst: the queue holds one of them.
        let base = s.base.clone();
        let long = sc.spawn(move || post(&base, "/v1/compose", &long_script(20)).0);
        std::thread::sleep(Duration::from_millis(400));
        let burst: Vec<_> = (0..6)
            .map(|i| {
                let base = s.base.clone();
                sc.spawn(move || post(&base, "/v1/generate", &format!(r#"{{"text": "a person walks", "seed": {i}, "codes": 2}}"#)))
            })
            .collect();
        let answers: Vec<_> = burst.into_iter().map(|h| h.join().unwrap()).collect();
        let full: Vec<_> = answers.iter().filter(|(st, _, _)| *st == 503).collect();
        assert!(!full.is_empty(), "no 503 among {:?}", answers.iter().map(|a| a.0).collect::<Vec<_>>());
        for (_, h, body) in full {
            assert_eq!(h["retry-after"].to_str().unwrap(), "1");
            assert_eq!(error_of(body).0, "queue_full");
        }
        assert!(answers.iter().all(|(st, _, _)| *st == 200 || *st == 503));
        assert_eq!(long.join().unwrap(), 200);
    });
}

#[test]
fn api_key_and_cors_are_off_unless_asked() {
    let key = "k3y-0123456789abcdef";
    let s = serve(&["--api-key", key]);
    let (st, _, body) = post(&s.base, "/v1/generate", r#"{"text": "a person walks", "codes": 2}"#);
    assert_eq!((st, error_of(&body).0.as_str()), (401, "unauthorized"));
    assert_eq!(get(&s.base, "/metrics").0, 401);
    let wrong = agent().get(format!("{}/v1/model", s.base)).header("authorization", "Bearer k3y-0123456789abcdeX").call().unwrap();
    assert_eq!(wrong.status(), 401);
    let ok = agent().post(format!("{}/v1/generate", s.base)).header("authorization", format!("Bearer {key}")).header("content-type", "application/json").send(r#"{"text": "a person walks", "codes": 2}"#).unwrap();
    assert_eq!(ok.status(), 200);
    // The page and the readiness probe need no key.
    assert_eq!(get(&s.base, "/health").0, 200);
    assert_eq!(get(&s.base, "/").0, 200);
    // No CORS headers unless --cors.
    let r = agent().get(format!("{}/v1/model", s.base)).header("origin", "https://evil.example").header("authorization", format!("Bearer {key}")).call().unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
    drop(s);
    let s = serve(&["--cors", "https://tool.example"]);
    let r = agent().get(format!("{}/v1/model", s.base)).header("origin", "https://tool.example").call().unwrap();
    assert_eq!(r.headers()["access-control-allow-origin"], "https://tool.example");
    let r = agent().get(format!("{}/v1/model", s.base)).header("origin", "https://other.example").call().unwrap();
    assert!(r.headers().get("access-control-allow-origin").is_none());
    drop(s);
    let s = serve(&["--cors", "*"]);
    let r = agent().get(format!("{}/v1/model", s.base)).header("origin", "https://any.example").call().unwrap();
    assert_eq!(r.headers()["access-control-allow-origin"], "*");
    // A short key, and a public address without one (warned about), are told apart.
    let o = bin().args(["serve", "--api-key", "short", "--weights"]).arg(bundle()).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--api-key"), "{}", String::from_utf8_lossy(&o.stderr));
    let mut c = bin().args(["serve", "--addr", "0.0.0.0:0", "--idle-exit", "0.5", "--weights"]).arg(bundle()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    let status = c.wait().unwrap();
    let mut err = String::new();
    c.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success() && err.contains("warning: listening on 0.0.0.0:") && err.contains("no --api-key"), "{err}");
}

/// Chromium (Debian's `chromium`; `.ci/run` installs it), or `$ATTT2M_CHROMIUM`.
fn chromium() -> Option<String> {
    let name = std::env::var("ATTT2M_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    let found = Command::new(&name).arg("--version").output().is_ok_and(|o| o.status.success());
    if found {
        return Some(name);
    }
    if std::env::var_os("ATTT2M_SKIP_BROWSER").is_some() {
        eprintln!("SKIPPED: the page in a browser (ATTT2M_SKIP_BROWSER is set and {name} is not there)");
        return None;
    }
    panic!("{name} not found: the page's test needs headless Chromium (Debian: apt-get install chromium; or set ATTT2M_CHROMIUM=PATH). Set ATTT2M_SKIP_BROWSER=1 to skip this one test knowingly.");
}

/// Headless Chromium on `url`, software WebGL, in virtual time (the page's requests finish
/// before the clock runs): `what` is `--dump-dom` or `--screenshot=PATH`.
fn browse(browser: &str, url: &str, what: &str, profile: &Path) -> String {
    let o = Command::new(browser)
        .args(["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--window-size=1200,900", "--virtual-time-budget=8000", "--no-first-run", "--disable-extensions"])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(what)
        .arg(url)
        .stderr(Stdio::null())
        .output()
        .unwrap();
    assert!(o.status.success(), "{browser} failed on {url}");
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Pixels of the 3D view (the page's layout at 1200×900) that are strongly coloured: the
/// skeleton's limbs; the ground grid and the background are grey-blue.
fn coloured_view_pixels(png_path: &Path) -> usize {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(png_path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    let mut n = 0;
    for y in 110..610.min(info.height as usize) {
        for x in 360..1160.min(info.width as usize) {
            let p = &buf[(y * info.width as usize + x) * ch..][..3];
            let (hi, lo) = (*p.iter().max().unwrap() as i32, *p.iter().min().unwrap() as i32);
            n += usize::from(hi - lo > 90);
        }
    }
    n
}

#[test]
fn the_page_plays_the_motion_in_a_browser() {
    let Some(browser) = chromium() else { return };
    let s = serve(&[]);
    let (st, page) = get(&s.base, "/");
    let page = String::from_utf8(page).unwrap();
    assert_eq!(st, 200);
    // Everything is in the page: nothing to fetch from another host.
    for outside in ["src=\"http", "href=\"http", "//cdn", "@import"] {
        assert!(!page.contains(outside), "the page refers outside: {outside}");
    }
    let d = tmp("browser");
    let url = format!("{}/?text=a%20person%20walks%20forward&seed=3&seconds=2&autoplay=1&stream=0", s.base);
    let dom = browse(&browser, &url, "--dump-dom", &d.join("profile-a"));
    let status = dom.split("<div id=\"status\"").nth(1).and_then(|r| r.split('>').next()).unwrap_or_else(|| panic!("no status in the page:\n{dom}"));
    assert!(status.contains("data-state=\"playing\""), "{status}");
    // 2 s at 20 fps: 10 codes of 4 frames.
    assert!(status.contains("data-frames=\"40\""), "{status}");
    let (empty, shot) = (d.join("empty.png"), d.join("motion.png"));
    browse(&browser, &format!("{}/", s.base), &format!("--screenshot={}", empty.display()), &d.join("profile-b"));
    browse(&browser, &url, &format!("--screenshot={}", shot.display()), &d.join("profile-c"));
    let (before, after) = (coloured_view_pixels(&empty), coloured_view_pixels(&shot));
    assert!(after > before + 100, "the view shows no skeleton: {after} coloured pixels with the motion, {before} without (see {})", shot.display());
    // A compose script plays with its segments on the timeline.
    let url = format!("{}/?compose=a%20person%20walks%231.5|then%20sits%20down%231&seed=1&autoplay=1&stream=0", s.base);
    let dom = browse(&browser, &url, "--dump-dom", &d.join("profile-d"));
    let status = dom.split("<div id=\"status\"").nth(1).and_then(|r| r.split('>').next()).unwrap();
    assert!(status.contains("data-state=\"playing\"") && status.contains("data-segments=\"2\"") && status.contains("data-frames=\"52\""), "{status}");
}
