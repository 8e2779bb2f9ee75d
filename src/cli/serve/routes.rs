//! The HTTP routes: the page, `/health`, `/metrics`, `/v1/model`, `/v1/generate`,
//! `/v1/compose` (plain or streamed as server-sent events) and `/v1/results/ID/FILE`.

use super::api::{parse, ApiError, Bounds, ComposeRequest, Delivery, Format, GenerateRequest};
use super::metrics::Metrics;
use super::results::{Made, Results, Stored};
use super::worker::{Done, Job, Queue, Step, Work};
use crate::engine::CancelToken;
use axum::body::Body;
use axum::extract::{MatchedPath, Path, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use base64::Engine as _;
use futures_util::StreamExt as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The page at `/` (one file: its WebGL viewer is its own, nothing is fetched from elsewhere).
const PAGE: &str = include_str!("page.html");

/// What every handler shares.
pub struct App {
    pub queue: Arc<Queue>,
    pub results: Results,
    pub metrics: Arc<Metrics>,
    /// `GET /v1/model`.
    pub info: serde_json::Value,
    pub bounds: Bounds,
    /// From arrival to answer.
    pub timeout: Duration,
    /// For a request's body to arrive.
    pub read_timeout: Duration,
    pub max_body: usize,
    pub api_key: Option<String>,
    /// Requests being answered, and when the last one ended (`--idle-exit`).
    pub in_flight: AtomicUsize,
    pub last_seen: Mutex<Instant>,
}

/// Cancels its request when dropped: a client that goes away (its answer dropped mid-way)
/// frees the rows it held.
struct CancelOnDrop(CancelToken);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.cancel();
    }
}

pub fn router(app: Arc<App>, cors: &[String]) -> Router {
    let api = Router::new()
        .route("/v1/model", get(model))
        .route("/v1/generate", post(generate))
        .route("/v1/compose", post(compose))
        .route("/v1/results/{id}/{file}", get(result_file))
        .route("/metrics", get(metrics))
        .route_layer(axum::middleware::from_fn_with_state(app.clone(), authorize));
    let mut r = Router::new()
        .route("/", get(page))
        .route("/health", get(health))
        .merge(api)
        .fallback(|| async { ApiError::new(StatusCode::NOT_FOUND, "not_found", "no such route") })
        .method_not_allowed_fallback(|| async { ApiError::new(StatusCode::METHOD_NOT_ALLOWED, "method_not_allowed", "this route does not take that method") })
        .layer(axum::middleware::from_fn_with_state(app.clone(), count))
        .with_state(app);
    if !cors.is_empty() {
        // `*` is any origin (tower-http refuses it inside a list).
        let origins = if cors.iter().any(|o| o == "*") {
            tower_http::cors::AllowOrigin::any()
        } else {
            tower_http::cors::AllowOrigin::list(cors.iter().filter_map(|o| HeaderValue::from_str(o).ok()))
        };
        r = r.layer(
            tower_http::cors::CorsLayer::new()
                .allow_origin(origins)
                .allow_methods([axum::http::Method::GET, axum::http::Method::POST])
                .allow_headers([header::CONTENT_TYPE, header::AUTHORIZATION])
                .expose_headers([header::HeaderName::from_static("x-attt2m-result"), header::HeaderName::from_static("retry-after")]),
        );
    }
    r
}

/// Counts every answer by route and status, and what is in flight.
async fn count(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    let route = req.extensions().get::<MatchedPath>().map_or("other", |m| m.as_str()).to_string();
    app.in_flight.fetch_add(1, Ordering::SeqCst);
    let r = next.run(req).await;
    app.metrics.request(&route, r.status().as_u16());
    *app.last_seen.lock().unwrap_or_else(|p| p.into_inner()) = Instant::now();
    app.in_flight.fetch_sub(1, Ordering::SeqCst);
    r
}

/// `Authorization: Bearer KEY` where `--api-key` is set (compared in constant time).
async fn authorize(State(app): State<Arc<App>>, req: Request, next: Next) -> Response {
    if let Some(key) = &app.api_key {
        let given = req.headers().get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).and_then(|v| v.strip_prefix("Bearer ")).unwrap_or("");
        let same = given.len() == key.len() && given.bytes().zip(key.bytes()).fold(0u8, |d, (a, b)| d | (a ^ b)) == 0;
        if !same {
            let mut r = ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", "this server needs `Authorization: Bearer KEY` (its --api-key)").into_response();
            r.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
            return r;
        }
    }
    next.run(req).await
}

async fn page() -> Response {
    let mut r = Html(PAGE).into_response();
    // The page loads nothing from elsewhere, and says so.
    let csp = "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src 'self' blob: data:; connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";
    r.headers_mut().insert(header::CONTENT_SECURITY_POLICY, HeaderValue::from_static(csp));
    r
}

async fn health() -> impl IntoResponse {
    axum::Json(serde_json::json!({ "status": "ok" }))
}

async fn metrics(State(app): State<Arc<App>>) -> impl IntoResponse {
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], app.metrics.render())
}

async fn model(State(app): State<Arc<App>>) -> impl IntoResponse {
    axum::Json(app.info.clone())
}

/// The body, at most `--max-body` bytes, within `--read-timeout`.
async fn body(app: &App, req: Request) -> Result<Vec<u8>, ApiError> {
    let too_large = || ApiError::new(StatusCode::PAYLOAD_TOO_LARGE, "body_too_large", format!("the body is over {} bytes (--max-body)", app.max_body));
    if let Some(t) = req.headers().get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()) {
        if !t.split(';').next().unwrap_or("").trim().eq_ignore_ascii_case("application/json") {
            return Err(ApiError::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type", format!("the body is {t}; send application/json")));
        }
    }
    let declared = req.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    if declared.is_some_and(|n| n > app.max_body as u64) {
        return Err(too_large());
    }
    let mut stream = req.into_body().into_data_stream();
    let read = async {
        let mut bytes = Vec::new();
        while let Some(chunk) = stream.next().await {
            let chunk = chunk.map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, "bad_body", format!("reading the body: {e}")))?;
            if bytes.len() + chunk.len() > app.max_body {
                return Err(too_large());
            }
            bytes.extend_from_slice(&chunk);
        }
        Ok(bytes)
    };
    tokio::time::timeout(app.read_timeout, read)
        .await
        .map_err(|_| ApiError::new(StatusCode::REQUEST_TIMEOUT, "read_timeout", format!("the body did not arrive within {} s (--read-timeout)", app.read_timeout.as_secs_f64())))?
}

async fn generate(State(app): State<Arc<App>>, req: Request) -> Result<Response, ApiError> {
    let arrived = Instant::now();
    let r: GenerateRequest = parse(&body(&app, req).await?)?;
    let (sampling, prompt, d) = r.check(&app.bounds)?;
    let field = r.length_field();
    answer(app, Work::Generate { text: r.text, sampling, prompt }, d, field, arrived).await
}

async fn compose(State(app): State<Arc<App>>, req: Request) -> Result<Response, ApiError> {
    let arrived = Instant::now();
    let r: ComposeRequest = parse(&body(&app, req).await?)?;
    let (sampling, script, keep, d) = r.check(&app.bounds)?;
    answer(app, Work::Compose { script, sampling, keep }, d, "segments", arrived).await
}

/// A job waiting in the queue; its receivers, and the guard that cancels it when dropped.
struct Submitted {
    reply: tokio::sync::oneshot::Receiver<crate::Result<Done>>,
    progress: Option<tokio::sync::mpsc::Receiver<Step>>,
    deadline: Instant,
    guard: CancelOnDrop,
}

fn submit(app: &App, work: Work, attention: bool, stream: bool, arrived: Instant) -> Result<Submitted, ApiError> {
    let (reply_tx, reply) = tokio::sync::oneshot::channel();
    let (progress_tx, progress) = if stream {
        let (tx, rx) = tokio::sync::mpsc::channel(256);
        (Some(tx), Some(rx))
    } else {
        (None, None)
    };
    let cancel = CancelToken::new();
    let deadline = arrived + app.timeout;
    let job = Job { work, attention, cancel: cancel.clone(), deadline, progress: progress_tx, reply: reply_tx, queued: Instant::now() };
    if app.queue.submit(job).is_err() {
        let mut e = ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "queue_full", "the server's queue is full (--max-queue); retry later");
        e.retry_after = Some(1);
        return Err(e);
    }
    Ok(Submitted { reply, progress, deadline, guard: CancelOnDrop(cancel) })
}

fn timed_out(app: &App) -> ApiError {
    ApiError::new(StatusCode::GATEWAY_TIMEOUT, "timeout", format!("the request took longer than {} s (--timeout) and was cancelled", app.timeout.as_secs_f64()))
}

/// What the model's answer becomes: a kept result, or the error to send.
fn settle(app: &App, got: Result<crate::Result<Done>, tokio::sync::oneshot::error::RecvError>, deadline: Instant, field: &str) -> Result<Arc<Stored>, ApiError> {
    match got {
        Err(_) => Err(ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "the model's thread dropped the request")),
        Ok(Err(crate::Error::Cancelled)) if Instant::now() >= deadline => Err(timed_out(app)),
        Ok(Err(e)) => Err(ApiError::from_engine(&e, field)),
        Ok(Ok(Done::Motion(g, png))) => Ok(app.results.keep(Made::Motion(g), png)),
        Ok(Ok(Done::Long(c, script, keep, png))) => Ok(app.results.keep(Made::Long { composed: c, script, keep }, png)),
        Ok(Ok(Done::Picture(_))) => Err(ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "a picture where a motion was due")),
    }
}

/// The motion in `format`, off the async threads (a GIF takes a while to draw).
async fn encoded(stored: Arc<Stored>, format: Format) -> Result<Vec<u8>, ApiError> {
    tokio::task::spawn_blocking(move || stored.encode(format))
        .await
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()))?
        .map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()))
}

async fn answer(app: Arc<App>, work: Work, d: Delivery, field: &'static str, arrived: Instant) -> Result<Response, ApiError> {
    let s = submit(&app, work, d.attention, d.stream, arrived)?;
    if d.stream {
        return Ok(stream(app, s, d, field).into_response());
    }
    let got = tokio::time::timeout_at(s.deadline.into(), s.reply).await.map_err(|_| timed_out(&app))?;
    let stored = settle(&app, got, s.deadline, field)?;
    drop(s.guard);
    let bytes = encoded(stored.clone(), d.format).await?;
    let mut r = (StatusCode::OK, bytes).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(d.format.content_type()));
    h.insert("x-attt2m-result", HeaderValue::from_str(&stored.id).expect("hex"));
    h.insert("x-attt2m-codes", HeaderValue::from(stored.codes()));
    h.insert("x-attt2m-frames", HeaderValue::from(stored.motion().num_frames()));
    Ok(r)
}

/// The result event: the motion in its format (a string for text formats, base64 otherwise),
/// where its files and picture can be fetched, and its segments.
async fn result_event(stored: Arc<Stored>, d: Delivery) -> Result<Event, ApiError> {
    let bytes = encoded(stored.clone(), d.format).await?;
    let (body, encoding) = if d.format.is_text() {
        (String::from_utf8(bytes).map_err(|e| ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()))?, "utf-8")
    } else {
        (base64::engine::general_purpose::STANDARD.encode(bytes), "base64")
    };
    let base = format!("/v1/results/{}", stored.id);
    let data = serde_json::json!({
        "id": stored.id,
        "format": d.format.ext(),
        "encoding": encoding,
        "codes": stored.codes(),
        "frames": stored.motion().num_frames(),
        "body": body,
        "segments": stored.segments()["segments"],
        "downloads": { "json": format!("{base}/motion.json"), "bvh": format!("{base}/motion.bvh"), "npy": format!("{base}/motion.npy") },
        "attention": format!("{base}/attention.png"),
    });
    Ok(Event::default().event("result").data(data.to_string()))
}

fn error_event(e: &ApiError) -> Event {
    Event::default().event("error").data(e.body().to_string())
}

/// `"stream": true`: a `progress` event per step, then `result` (or `error`) last.
fn stream(app: Arc<App>, s: Submitted, d: Delivery, field: &'static str) -> impl IntoResponse {
    struct State {
        app: Arc<App>,
        sub: Option<Submitted>,
        d: Delivery,
        field: &'static str,
    }
    let state = State { app, sub: Some(s), d, field };
    let events = futures_util::stream::unfold(state, |mut st| async move {
        let sub = st.sub.as_mut()?;
        let progress = async {
            match sub.progress.as_mut() {
                Some(rx) => rx.recv().await,
                None => std::future::pending().await,
            }
        };
        let ev = tokio::select! {
            biased;
            got = &mut sub.reply => {
                let deadline = sub.deadline;
                let settled = settle(&st.app, Ok(got.unwrap_or(Err(crate::Error::Cancelled))), deadline, st.field);
                let ev = match settled {
                    Ok(stored) => result_event(stored, st.d).await.unwrap_or_else(|e| error_event(&e)),
                    Err(e) => error_event(&e),
                };
                st.sub = None;
                ev
            }
            Some(step) = progress => Event::default().event("progress").data(serde_json::to_string(&step).unwrap_or_default()),
            _ = tokio::time::sleep_until(sub.deadline.into()) => {
                let ev = error_event(&timed_out(&st.app));
                st.sub = None;
                ev
            }
        };
        Some((Ok::<_, std::convert::Infallible>(ev), st))
    });
    Sse::new(events).keep_alive(KeepAlive::default())
}

/// `GET /v1/results/ID/FILE`: `motion.json|npy|bvh|gif`, `segments.json`, `attention.png`.
async fn result_file(State(app): State<Arc<App>>, Path((id, file)): Path<(String, String)>) -> Result<Response, ApiError> {
    let arrived = Instant::now();
    let stored = app.results.get(&id).ok_or_else(|| ApiError::new(StatusCode::NOT_FOUND, "not_found", format!("no result {id:?} (results are kept for the newest --keep-results requests)")))?;
    let (bytes, content_type) = if let Some(format) = file.strip_prefix("motion.").and_then(Format::from_ext) {
        (encoded(stored.clone(), format).await?, format.content_type())
    } else if file == "segments.json" {
        (serde_json::to_vec(&stored.segments()).expect("JSON"), "application/json")
    } else if file == "attention.png" {
        let kept = stored.attention.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let png = match kept {
            Some(png) => png,
            None => {
                let s = submit(&app, Work::Attention(stored.clone()), false, false, arrived)?;
                let got = tokio::time::timeout_at(s.deadline.into(), s.reply).await.map_err(|_| timed_out(&app))?;
                match got {
                    Ok(Ok(Done::Picture(png))) => {
                        let png = Arc::new(png);
                        *stored.attention.lock().unwrap_or_else(|p| p.into_inner()) = Some(png.clone());
                        png
                    }
                    Ok(Err(e)) => return Err(ApiError::from_engine(&e, "attention")),
                    _ => return Err(ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", "the model's thread dropped the request")),
                }
            }
        };
        (png.to_vec(), "image/png")
    } else {
        return Err(ApiError::new(StatusCode::NOT_FOUND, "not_found", format!("no file {file:?}: give motion.json, motion.npy, motion.bvh, motion.gif, segments.json or attention.png")));
    };
    let mut r = (StatusCode::OK, Body::from(bytes)).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    let name = format!("attachment; filename=\"{file}\"");
    if let Ok(v) = HeaderValue::from_str(&name) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    Ok(r)
}
