//! Load for `attt2m serve`: N clients, each sending its requests one after another (a new seed
//! each), then throughput (motions per second) and latency percentiles.
//!
//! ```text
//! cargo run --release --example serve_load -- http://127.0.0.1:8080 CLIENTS REQUESTS_PER_CLIENT [SECONDS]
//! ```

use std::time::{Duration, Instant};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.len() < 3 {
        eprintln!("usage: serve_load URL CLIENTS REQUESTS_PER_CLIENT [SECONDS]");
        std::process::exit(2);
    }
    let base = args[0].trim_end_matches('/').to_string();
    let clients: usize = args[1].parse().expect("CLIENTS: a number");
    let per: usize = args[2].parse().expect("REQUESTS_PER_CLIENT: a number");
    let seconds: f64 = args.get(3).map_or(4.0, |s| s.parse().expect("SECONDS: a number"));
    let agent: ureq::Agent = ureq::Agent::config_builder().timeout_global(Some(Duration::from_secs(3600))).build().into();
    let start = Instant::now();
    let mut latencies: Vec<f64> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..clients)
            .map(|c| {
                let (agent, base) = (agent.clone(), base.clone());
                s.spawn(move || {
                    (0..per)
                        .map(|r| {
                            let body = format!(r#"{{"text": "a person walks forward and turns around", "seed": {}, "seconds": {seconds}, "format": "npy"}}"#, c * per + r);
                            let t = Instant::now();
                            let mut resp = agent.post(format!("{base}/v1/generate")).header("content-type", "application/json").send(body).expect("request");
                            resp.body_mut().with_config().limit(64 << 20).read_to_vec().expect("body");
                            t.elapsed().as_secs_f64()
                        })
                        .collect::<Vec<f64>>()
                })
            })
            .collect();
        handles.into_iter().flat_map(|h| h.join().expect("client")).collect()
    });
    let wall = start.elapsed().as_secs_f64();
    latencies.sort_by(f64::total_cmp);
    let pct = |p: f64| latencies[((latencies.len() as f64 * p).ceil() as usize).clamp(1, latencies.len()) - 1];
    println!(
        "{clients} client(s) x {per} request(s) of {seconds} s: {} motions in {wall:.2} s = {:.3} motions/s; latency p50 {:.2} s, p99 {:.2} s, max {:.2} s",
        latencies.len(),
        latencies.len() as f64 / wall,
        pct(0.5),
        pct(0.99),
        latencies[latencies.len() - 1]
    );
}
