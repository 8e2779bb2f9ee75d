//! The JSON requests of `attt2m serve`, their checks (each error names its field), and the error
//! answer `{"error": {"kind", "message", "field"}}` with its status.

use crate::engine::{Length, PromptOptions, Segment};
use crate::model::sampler::SampleOptions;
use axum::http::{HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

/// The most segments of one compose request.
pub const MAX_SEGMENTS: usize = 64;

/// An answer other than success.
#[derive(Debug, Clone)]
pub struct ApiError {
    pub status: StatusCode,
    /// A stable word: `invalid_json`, `invalid_request`, `body_too_large`, `queue_full`, …
    pub kind: &'static str,
    pub message: String,
    /// The request field at fault, where one is.
    pub field: Option<String>,
    /// Seconds for `Retry-After` (503).
    pub retry_after: Option<u64>,
}

impl ApiError {
    pub fn new(status: StatusCode, kind: &'static str, message: impl Into<String>) -> Self {
        ApiError { status, kind, message: message.into(), field: None, retry_after: None }
    }
    /// 400 naming `field`.
    pub fn field(field: &str, message: impl Into<String>) -> Self {
        ApiError { field: Some(field.to_string()), ..Self::new(StatusCode::BAD_REQUEST, "invalid_request", message) }
    }
    pub fn body(&self) -> serde_json::Value {
        serde_json::json!({ "error": { "kind": self.kind, "message": self.message, "field": self.field } })
    }
    /// A library error of a request as an answer: options and texts are the client's (400),
    /// anything else is ours (500).
    pub fn from_engine(e: &crate::Error, length_field: &str) -> Self {
        match e {
            crate::Error::BadOption { option, msg } => {
                let field = match *option {
                    "length" => length_field,
                    "per_prompt" => "text",
                    o => o,
                };
                Self::field(field, msg.clone())
            }
            crate::Error::Cancelled => Self::new(StatusCode::SERVICE_UNAVAILABLE, "cancelled", "the request was cancelled"),
            crate::Error::OutOfMemory { .. } => {
                let mut a = Self::new(StatusCode::SERVICE_UNAVAILABLE, "out_of_memory", e.to_string());
                a.retry_after = Some(1);
                a
            }
            e => Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", e.to_string()),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut r = (self.status, axum::Json(self.body())).into_response();
        if let Some(s) = self.retry_after {
            r.headers_mut().insert("retry-after", HeaderValue::from(s));
        }
        r
    }
}

/// What a motion answer is written as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Json,
    Npy,
    Bvh,
    Gif,
}

impl Format {
    fn parse(s: Option<&str>) -> Result<Self, ApiError> {
        match s.unwrap_or("json") {
            "json" => Ok(Format::Json),
            "npy" => Ok(Format::Npy),
            "bvh" => Ok(Format::Bvh),
            "gif" => Ok(Format::Gif),
            other => Err(ApiError::field("format", format!("unknown format {other:?}: give \"json\", \"npy\", \"bvh\" or \"gif\""))),
        }
    }
    /// The file extension `attt2m generate --out` takes for it.
    pub fn ext(self) -> &'static str {
        match self {
            Format::Json => "json",
            Format::Npy => "npy",
            Format::Bvh => "bvh",
            Format::Gif => "gif",
        }
    }
    pub fn from_ext(ext: &str) -> Option<Self> {
        Self::parse(Some(ext)).ok()
    }
    pub fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Npy => "application/octet-stream",
            Format::Bvh => "text/plain; charset=utf-8",
            Format::Gif => "image/gif",
        }
    }
    /// Whether the body is text (an event carries it as a string, else in base64).
    pub fn is_text(self) -> bool {
        matches!(self, Format::Json | Format::Bvh)
    }
}

/// `POST /v1/generate`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GenerateRequest {
    pub text: String,
    pub seed: Option<u64>,
    pub seconds: Option<f64>,
    pub codes: Option<u64>,
    pub temperature: Option<f64>,
    pub top_k: Option<u64>,
    pub greedy: Option<bool>,
    pub min_tokens: Option<u64>,
    pub max_tokens: Option<u64>,
    pub format: Option<String>,
    pub stream: Option<bool>,
    pub attention: Option<bool>,
}

/// One segment of `POST /v1/compose`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentRequest {
    pub text: String,
    /// None (or absent): END decides.
    pub seconds: Option<f64>,
    pub codes: Option<u64>,
}

/// `POST /v1/compose`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComposeRequest {
    pub segments: Vec<SegmentRequest>,
    pub keep: Option<u64>,
    pub seed: Option<u64>,
    pub temperature: Option<f64>,
    pub top_k: Option<u64>,
    pub greedy: Option<bool>,
    pub format: Option<String>,
    pub stream: Option<bool>,
    pub attention: Option<bool>,
}

/// What every motion request shares once checked.
#[derive(Clone, Copy, Debug)]
pub struct Delivery {
    pub format: Format,
    pub stream: bool,
    pub attention: bool,
}

impl Delivery {
    /// The `format`, `stream` and `attention` fields (json, no stream, no picture by default).
    fn of(format: Option<&str>, stream: Option<bool>, attention: Option<bool>) -> Result<Self, ApiError> {
        Ok(Delivery { format: Format::parse(format)?, stream: stream.unwrap_or(false), attention: attention.unwrap_or(false) })
    }
}

/// The model's bounds a request is checked against.
#[derive(Clone, Copy, Debug)]
pub struct Bounds {
    pub max_codes: usize,
    pub max_seconds: f64,
}

fn text(field: &str, t: &str) -> Result<(), ApiError> {
    crate::io::tokenizer::check_text(t).map_err(|why| ApiError::field(field, format!("the text {why}")))
}

/// `seconds` or `codes` (not both) as a length within the model's bounds.
fn length(prefix: &str, seconds: Option<f64>, codes: Option<u64>, b: &Bounds) -> Result<Option<Length>, ApiError> {
    let f = |name: &str| format!("{prefix}{name}");
    match (seconds, codes) {
        (Some(_), Some(_)) => Err(ApiError::field(&f("codes"), "give seconds or codes, not both")),
        (Some(s), None) if !(s.is_finite() && s > 0.0 && s <= b.max_seconds) => {
            Err(ApiError::field(&f("seconds"), format!("seconds must be more than 0 and at most {} (the model's {} codes), got {s}", b.max_seconds, b.max_codes)))
        }
        (Some(s), None) => Ok(Some(Length::Seconds(s as f32))),
        (None, Some(c)) if c == 0 || c > b.max_codes as u64 => Err(ApiError::field(&f("codes"), format!("codes must be 1 to {}, got {c}", b.max_codes))),
        (None, Some(c)) => Ok(Some(Length::Codes(c as usize))),
        (None, None) => Ok(None),
    }
}

/// Sampling fields over the command line's defaults (`attt2m generate` without flags).
fn sampling(seed: Option<u64>, temperature: Option<f64>, top_k: Option<u64>, greedy: Option<bool>) -> Result<SampleOptions, ApiError> {
    let mut s = SampleOptions::default();
    let greedy = greedy.unwrap_or(false);
    if greedy && (temperature.is_some() || top_k.is_some()) {
        let field = if temperature.is_some() { "temperature" } else { "top_k" };
        return Err(ApiError::field(field, "greedy decoding takes the most likely code: leave temperature and top_k out, or sample (greedy false)"));
    }
    s.greedy = greedy;
    s.seed = seed.unwrap_or(0);
    if let Some(t) = temperature {
        if !(t.is_finite() && t > 0.0 && (t as f32) > 0.0 && (1.0 / t as f32).is_finite() && t <= f32::MAX as f64) {
            return Err(ApiError::field("temperature", format!("temperature must be positive and finite, got {t}")));
        }
        s.temperature = t as f32;
    }
    if let Some(k) = top_k {
        s.top_k = usize::try_from(k).map_err(|_| ApiError::field("top_k", "top_k is too large"))?;
    }
    Ok(s)
}

impl GenerateRequest {
    /// The options of this request's one prompt (its `sampling` carries everything; the
    /// engine batches it beside others with per-prompt options).
    pub fn check(&self, b: &Bounds) -> Result<(SampleOptions, PromptOptions, Delivery), ApiError> {
        text("text", &self.text)?;
        let mut s = sampling(self.seed, self.temperature, self.top_k, self.greedy)?;
        let len = length("", self.seconds, self.codes, b)?;
        if len.is_some() && (self.min_tokens.is_some() || self.max_tokens.is_some()) {
            let f = if self.min_tokens.is_some() { "min_tokens" } else { "max_tokens" };
            return Err(ApiError::field(f, "an exact length (seconds or codes) sets min and max tokens: give one or the other"));
        }
        let bound = |name: &str, v: u64| -> Result<usize, ApiError> {
            if v == 0 || v > b.max_codes as u64 {
                return Err(ApiError::field(name, format!("{name} must be 1 to {}, got {v}", b.max_codes)));
            }
            Ok(v as usize)
        };
        if let Some(m) = self.min_tokens {
            s.min_tokens = bound("min_tokens", m)?;
        }
        if let Some(m) = self.max_tokens {
            s.max_tokens = Some(bound("max_tokens", m)?);
        }
        let prompt = PromptOptions {
            seed: Some(s.seed),
            greedy: Some(s.greedy),
            temperature: Some(s.temperature),
            top_k: Some(s.top_k),
            length: len,
            min_tokens: Some(s.min_tokens),
            max_tokens: s.max_tokens,
        };
        Ok((s, prompt, Delivery::of(self.format.as_deref(), self.stream, self.attention)?))
    }
    /// The field a length error names.
    pub fn length_field(&self) -> &'static str {
        if self.codes.is_some() {
            "codes"
        } else {
            "seconds"
        }
    }
}

impl ComposeRequest {
    pub fn check(&self, b: &Bounds) -> Result<(SampleOptions, Vec<Segment>, Option<usize>, Delivery), ApiError> {
        if self.segments.is_empty() || self.segments.len() > MAX_SEGMENTS {
            return Err(ApiError::field("segments", format!("give 1 to {MAX_SEGMENTS} segments, got {}", self.segments.len())));
        }
        let mut script = Vec::with_capacity(self.segments.len());
        for (i, s) in self.segments.iter().enumerate() {
            text(&format!("segments[{i}].text"), &s.text)?;
            let len = length(&format!("segments[{i}]."), s.seconds, s.codes, b)?;
            script.push(Segment::new(s.text.clone(), len));
        }
        let keep = match self.keep {
            Some(k) if k >= b.max_codes as u64 => return Err(ApiError::field("keep", format!("keep must be below the model's window of {} codes, got {k}", b.max_codes))),
            k => k.map(|k| k as usize),
        };
        let s = sampling(self.seed, self.temperature, self.top_k, self.greedy)?;
        Ok((s, script, keep, Delivery::of(self.format.as_deref(), self.stream, self.attention)?))
    }
}

/// Parses a JSON body into `T`; the error names the field (unknown, missing or of a wrong type)
/// or says where the JSON is malformed.
pub fn parse<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, ApiError> {
    // serde reads a struct from an array too (by position): only an object is a request.
    match bytes.iter().find(|b| !b.is_ascii_whitespace()) {
        Some(b'{') => {}
        None => return Err(ApiError::new(StatusCode::BAD_REQUEST, "invalid_json", "the body is empty; send a JSON object")),
        Some(_) if serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_err() => {
            return Err(ApiError::new(StatusCode::BAD_REQUEST, "invalid_json", "the body is not valid JSON"));
        }
        Some(_) => return Err(ApiError::new(StatusCode::BAD_REQUEST, "invalid_request", "the body must be a JSON object")),
    }
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let v: T = match serde_path_to_error::deserialize(&mut de) {
        Ok(v) => v,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            if inner.is_syntax() || inner.is_eof() {
                return Err(ApiError::new(StatusCode::BAD_REQUEST, "invalid_json", format!("the body is not valid JSON: {inner}")));
            }
            let msg = inner.to_string();
            let quoted = |prefix: &str| msg.strip_prefix(prefix).and_then(|r| r.split('`').next()).map(str::to_string);
            // serde_path_to_error's path ends at an unknown field, and before a missing one.
            let field = match quoted("missing field `") {
                Some(f) if path != "." => format!("{path}.{f}"),
                Some(f) => f,
                None => path,
            };
            return Err(ApiError::field(&field, msg));
        }
    };
    // Data after the document is malformed JSON too.
    de.end().map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, "invalid_json", format!("the body is not valid JSON: {e}")))?;
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_name_the_field() {
        let e = parse::<GenerateRequest>(br#"{"text": "a", "sede": 1}"#).unwrap_err();
        assert_eq!((e.kind, e.field.as_deref()), ("invalid_request", Some("sede")));
        let e = parse::<GenerateRequest>(br#"{"seed": 1}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("text"));
        let e = parse::<GenerateRequest>(br#"{"text": "a", "seed": "one"}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("seed"));
        let e = parse::<ComposeRequest>(br#"{"segments": [{"text": "a", "secs": 2}]}"#).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("segments[0].secs"), "{}", e.message);
        let e = parse::<GenerateRequest>(br#"{"text": "a""#).unwrap_err();
        assert_eq!(e.kind, "invalid_json");
        let e = parse::<GenerateRequest>(br#"{"text": "a"} {}"#).unwrap_err();
        assert_eq!(e.kind, "invalid_json");
        let e = parse::<GenerateRequest>(br#"["a"]"#).unwrap_err();
        assert_eq!(e.kind, "invalid_request");
        let e = parse::<GenerateRequest>(b"").unwrap_err();
        assert_eq!(e.kind, "invalid_json");
        let b = Bounds { max_codes: 50, max_seconds: 10.0 };
        let r: GenerateRequest = parse(br#"{"text": "a", "seconds": 11}"#).unwrap();
        assert_eq!(r.check(&b).unwrap_err().field.as_deref(), Some("seconds"));
        let r: GenerateRequest = parse(br#"{"text": "a", "greedy": true, "top_k": 3}"#).unwrap();
        assert_eq!(r.check(&b).unwrap_err().field.as_deref(), Some("top_k"));
        let r: GenerateRequest = parse(br#"{"text": "  "}"#).unwrap();
        assert_eq!(r.check(&b).unwrap_err().field.as_deref(), Some("text"));
        let r: GenerateRequest = parse(br#"{"text": "a", "format": "mp4"}"#).unwrap();
        assert_eq!(r.check(&b).unwrap_err().field.as_deref(), Some("format"));
        let r: ComposeRequest = parse(br#"{"segments": [{"text": "a", "seconds": 2}, {"text": "b", "codes": 0}]}"#).unwrap();
        assert_eq!(r.check(&b).unwrap_err().field.as_deref(), Some("segments[1].codes"));
    }
}
