//! `GET /metrics`: counters and histograms in Prometheus' text format (version 0.0.4).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// A cumulative histogram.
struct Histogram {
    bounds: &'static [f64],
    counts: Vec<u64>,
    sum: f64,
    count: u64,
}

impl Histogram {
    fn new(bounds: &'static [f64]) -> Self {
        Histogram { bounds, counts: vec![0; bounds.len()], sum: 0.0, count: 0 }
    }
    fn observe(&mut self, v: f64) {
        for (c, &b) in self.counts.iter_mut().zip(self.bounds) {
            if v <= b {
                *c += 1;
            }
        }
        self.sum += v;
        self.count += 1;
    }
    fn write(&self, out: &mut String, name: &str, help: &str) {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
        for (c, b) in self.counts.iter().zip(self.bounds) {
            let _ = writeln!(out, "{name}_bucket{{le=\"{b}\"}} {c}");
        }
        let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {}\n{name}_sum {}\n{name}_count {}", self.count, self.sum, self.count);
    }
}

/// Everything `/metrics` reports.
pub struct Metrics {
    requests: Mutex<BTreeMap<(String, u16), u64>>,
    batch_rows: Mutex<Histogram>,
    step_seconds: Mutex<Histogram>,
    /// Requests waiting for the model.
    pub queued: AtomicUsize,
    /// Rows of the batch running now.
    pub running: AtomicUsize,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            requests: Mutex::default(),
            batch_rows: Mutex::new(Histogram::new(&[1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0])),
            step_seconds: Mutex::new(Histogram::new(&[0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0])),
            queued: AtomicUsize::new(0),
            running: AtomicUsize::new(0),
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Metrics {
    pub fn request(&self, route: &str, status: u16) {
        *lock(&self.requests).entry((route.to_string(), status)).or_default() += 1;
    }
    /// One batch of `rows` rows whose sampling steps took `step_seconds` each on average.
    pub fn batch(&self, rows: usize, step_seconds: f64) {
        lock(&self.batch_rows).observe(rows as f64);
        if step_seconds.is_finite() && step_seconds > 0.0 {
            lock(&self.step_seconds).observe(step_seconds);
        }
    }
    pub fn render(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "# HELP attt2m_requests_total Requests answered, by route and status.\n# TYPE attt2m_requests_total counter");
        for ((route, status), n) in lock(&self.requests).iter() {
            let _ = writeln!(out, "attt2m_requests_total{{route=\"{route}\",status=\"{status}\"}} {n}");
        }
        let _ = writeln!(out, "# HELP attt2m_queue_depth Requests waiting for the model.\n# TYPE attt2m_queue_depth gauge\nattt2m_queue_depth {}", self.queued.load(Ordering::Relaxed));
        let _ = writeln!(out, "# HELP attt2m_rows_running Rows of the batch on the device now.\n# TYPE attt2m_rows_running gauge\nattt2m_rows_running {}", self.running.load(Ordering::Relaxed));
        lock(&self.batch_rows).write(&mut out, "attt2m_batch_rows", "Rows (requests) per device batch.");
        lock(&self.step_seconds).write(&mut out, "attt2m_step_seconds", "Seconds per sampling step of a batch.");
        out
    }
}
