//! `attt2m serve`: the model loaded once behind HTTP/1.1 (tokio + hyper + axum). Requests queue
//! for the one thread that owns the model's context (`worker`), which batches the generate
//! requests that wait together; answers are the bytes `attt2m generate` writes for the same
//! options (`routes`); requests and their errors are in `api`. Nothing a request says names
//! a file on the server, and results live in memory only (`results`).

mod api;
mod metrics;
mod results;
mod routes;
mod worker;

use anyhow::{bail, Context as _};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Options of `attt2m serve`.
#[derive(clap::Args, Debug)]
pub struct ServeArgs {
    /// Bundle written by `attt2m convert` (default: `$ATTT2M_WEIGHTS`).
    #[arg(long)]
    pub weights: Option<PathBuf>,
    /// Address to listen on; port 0 lets the system pick (the first line printed says which).
    /// Anything but a loopback address warns unless --api-key is set.
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Require `Authorization: Bearer KEY` on /v1/* and /metrics (default: `$ATTT2M_API_KEY`).
    #[arg(long, value_name = "KEY")]
    pub api_key: Option<String>,
    /// Allow this origin's pages to call the API (CORS; repeatable). Off by default.
    #[arg(long, value_name = "ORIGIN")]
    pub cors: Vec<String>,
    /// Most requests (rows) in one device batch.
    #[arg(long, default_value_t = 16, value_parser = super::batch_size)]
    pub max_batch: usize,
    /// Most milliseconds the model waits for a burst of requests to finish arriving (each within
    /// 3 ms of the one before) before it starts their batch; 0: start at once.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(0..=10_000))]
    pub batch_wait_ms: u64,
    /// Most requests waiting for the model; more are answered 503 with Retry-After.
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_queue: u32,
    /// Largest request body in bytes; larger ones are answered 413.
    #[arg(long, default_value_t = 65536, value_parser = clap::value_parser!(u64).range(64..=16 << 20))]
    pub max_body: u64,
    /// Seconds a request may take from arrival to answer; past it, it is cancelled (504).
    #[arg(long, default_value_t = 300.0, value_parser = seconds)]
    pub timeout: f64,
    /// Seconds a client has to send a request's headers, and its body.
    #[arg(long, default_value_t = 10.0, value_parser = seconds)]
    pub read_timeout: f64,
    /// Most open connections; more are closed at once.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub max_connections: u32,
    /// Finished motions kept in memory for their downloads (`/v1/results/ID/FILE`).
    #[arg(long, default_value_t = 64, value_parser = clap::value_parser!(u32).range(0..=100_000))]
    pub keep_results: u32,
    /// Stop after this many seconds with no request (for a tool that starts the server when
    /// it needs it).
    #[arg(long, value_name = "SECONDS", value_parser = seconds)]
    pub idle_exit: Option<f64>,
    /// How weights are stored on the device: f16 or f32 (default: as the bundle stores them).
    #[arg(long, value_name = "f16|f32")]
    pub dtype: Option<super::DeviceDtype>,
    /// Adapter name substring.
    #[arg(long)]
    pub adapter: Option<String>,
    /// A HuggingFace tokenizer.json instead of the embedded CLIP tokenizer.
    #[arg(long)]
    pub tokenizer: Option<PathBuf>,
}

fn seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 && v <= 86_400.0 => Ok(v),
        _ => Err(format!("{s:?} is not a number of seconds in (0, 86400]")),
    }
}

/// Runs `attt2m serve` until the process is stopped (or `--idle-exit`).
pub fn run(args: &ServeArgs) -> anyhow::Result<()> {
    let api_key = args.api_key.clone().or_else(|| std::env::var("ATTT2M_API_KEY").ok()).filter(|k| !k.is_empty());
    if let Some(k) = &api_key {
        if k.len() < 16 || k.chars().any(|c| !c.is_ascii_graphic()) {
            bail!("--api-key: give at least 16 printable ASCII characters without spaces");
        }
    }
    for o in &args.cors {
        if o != "*" && !(o.starts_with("http://") || o.starts_with("https://")) || axum::http::HeaderValue::from_str(o).is_err() {
            bail!("--cors {o:?}: give an origin such as https://tool.example:8443 (or *)");
        }
    }
    let weights = super::generate::weights_path(&args.weights)?;
    if !weights.exists() {
        bail!("{}: no such file.\n{}", weights.display(), super::generate::NO_WEIGHTS_HELP);
    }
    let opts = crate::engine::EngineOptions {
        adapter: args.adapter.clone(),
        dtype: super::dtype_flag(args.dtype, false),
        tokenizer: args.tokenizer.clone(),
        runtime: Some(crate::gpu::RuntimeOptions::from_env()?),
    };
    let model = crate::engine::Model::open(&weights, &opts)?;
    let info = model.info();
    let mut engine = model.context();
    // Kernels are chosen by row count (the GEMV's passes of 1, 2 and 4 rows, 8- and 16-row
    // tiles): each compiled before the first client.
    let warm = engine.warm_up_rows(&[1, 2, 4, 8, args.max_batch].map(|r| r.min(args.max_batch)))?;
    note!("loaded {} in {:.2} s on {}, warmed up in {:.2} s", weights.display(), model.load_time.as_secs_f64(), engine.backend.gpu.info.name, warm.as_secs_f64());

    let max_seconds = (info.max_codes * info.frames_per_code) as f64 / info.fps as f64;
    let metrics = Arc::new(metrics::Metrics::default());
    let queue = Arc::new(worker::Queue::new(args.max_queue as usize, metrics.clone()));
    worker::spawn(engine, queue.clone(), args.max_batch, Duration::from_millis(args.batch_wait_ms), metrics.clone())?;
    let app = Arc::new(routes::App {
        queue,
        results: results::Results::new(args.keep_results as usize),
        metrics,
        info: serde_json::json!({
            "dataset": info.dataset.name(),
            "fps": info.fps,
            "joints": info.joints,
            "frames_per_code": info.frames_per_code,
            "max_codes": info.max_codes,
            "max_seconds": max_seconds,
            "units_per_meter": info.units_per_meter,
            "dtype": match info.dtype { crate::gpu::WeightDType::F16 => "f16", crate::gpu::WeightDType::F32 => "f32" },
            "max_batch": args.max_batch,
        }),
        bounds: api::Bounds { max_codes: info.max_codes, max_seconds },
        timeout: Duration::from_secs_f64(args.timeout),
        read_timeout: Duration::from_secs_f64(args.read_timeout),
        max_body: args.max_body as usize,
        api_key: api_key.clone(),
        in_flight: Default::default(),
        last_seen: Mutex::new(Instant::now()),
    });
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().context("starting the server's threads")?;
    runtime.block_on(listen(args, app, api_key.is_some()))
}

async fn listen(args: &ServeArgs, app: Arc<routes::App>, keyed: bool) -> anyhow::Result<()> {
    let listener = tokio::net::TcpListener::bind(args.addr).await.with_context(|| format!("--addr {}: cannot listen there", args.addr))?;
    let addr = listener.local_addr()?;
    if !addr.ip().is_loopback() && !keyed {
        note!("warning: listening on {addr}, reachable from other machines, with no --api-key: anyone who can reach it can use the model");
    }
    {
        use std::io::Write as _;
        let mut out = std::io::stdout().lock();
        writeln!(out, "listening on http://{addr}")?;
        out.flush()?;
    }
    let router = routes::router(app.clone(), &args.cors);
    let connections = Arc::new(tokio::sync::Semaphore::new(args.max_connections as usize));
    let read_timeout = Duration::from_secs_f64(args.read_timeout);
    let idle = args.idle_exit.map(Duration::from_secs_f64);
    loop {
        let accepted = tokio::select! {
            a = listener.accept() => a,
            _ = tokio::time::sleep(Duration::from_millis(250)), if idle.is_some() => {
                if idle_for(&app).is_some_and(|t| Some(t) >= idle) {
                    note!("no request for {:.0} s (--idle-exit): stopping", idle.unwrap_or_default().as_secs_f64());
                    return Ok(());
                }
                continue;
            }
        };
        let (stream, _) = match accepted {
            Ok(s) => s,
            // Out of descriptors and the like: wait, do not spin.
            Err(_) => {
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let Ok(permit) = connections.clone().try_acquire_owned() else {
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let svc = hyper_util::service::TowerToHyperService::new(router.clone());
        tokio::spawn(async move {
            let _permit = permit;
            let conn = hyper::server::conn::http1::Builder::new()
                .timer(hyper_util::rt::TokioTimer::new())
                .header_read_timeout(read_timeout)
                .serve_connection(hyper_util::rt::TokioIo::new(stream), svc);
            let _ = conn.await;
        });
    }
}

/// How long nothing has been asked or running (None while something is).
fn idle_for(app: &routes::App) -> Option<Duration> {
    let busy = app.in_flight.load(Ordering::SeqCst) > 0 || app.metrics.queued.load(Ordering::Relaxed) > 0 || app.metrics.running.load(Ordering::Relaxed) > 0;
    (!busy).then(|| app.last_seen.lock().unwrap_or_else(|p| p.into_inner()).elapsed())
}
