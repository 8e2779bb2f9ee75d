//! `attt2m generate --compose / --compose-file / --continue-from`: long motions. A script of
//! `TEXT#SECONDS` segments becomes one continuous motion ([`Engine::compose`]); a clip of
//! dataset features can start it (or, with `--text`, be continued by each prompt).

use super::generate::{numbered, open_engine, sampling, GenerateArgs};
use crate::engine::{ComposeOptions, Composed, Engine, Hooks, Prefix, Segment, DEFAULT_DECODE_CHUNK};
use crate::io::motion::export;
use anyhow::{bail, Context};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;

/// Whether `generate` was asked for a long motion.
pub fn is_long(args: &GenerateArgs) -> bool {
    !args.compose.is_empty() || args.compose_file.is_some() || args.continue_from.is_some()
}

/// The scripts to run: one from --compose/--compose-file, else one single free-length segment
/// per prompt (a continuation of --continue-from each).
fn scripts(args: &GenerateArgs) -> anyhow::Result<Vec<Vec<Segment>>> {
    let script = script(&args.compose, args.compose_file.as_deref())?;
    if !script.is_empty() {
        return Ok(vec![script]);
    }
    let texts = super::generate::prompts(args).context("--continue-from continues a prompt: give --text \"...\", --prompts FILE, or --compose TEXT#SECONDS")?;
    Ok(texts.into_iter().map(|t| vec![Segment::new(t, None)]).collect())
}

/// The segments of `--compose` specs, then of a `--compose-file` (empty when neither is given).
pub fn script(compose: &[String], file: Option<&Path>) -> anyhow::Result<Vec<Segment>> {
    let mut script = Vec::new();
    for spec in compose {
        script.push(Segment::parse(spec).with_context(|| "--compose".to_string())?);
    }
    if let Some(f) = file {
        let lines = crate::io::text_lines(f).context("cannot read the --compose-file")?;
        let before = script.len();
        for (n, line) in lines.iter().filter(|(_, l)| !l.starts_with("//")) {
            script.push(Segment::parse(line).with_context(|| format!("{}:{n}: --compose-file", f.display()))?);
        }
        if script.len() == before {
            bail!("{}: the --compose-file has no segments (one TEXT#SECONDS a line)", f.display());
        }
    }
    Ok(script)
}

fn bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(1);
    pb.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} codes, {msg} {elapsed} (eta {eta})").unwrap());
    pb
}

/// The segments of a composed motion as `--segments-out` writes them.
pub(crate) fn segments_json(c: &Composed, fps: f32, keep: usize, asked: &[Segment]) -> serde_json::Value {
    let secs = |f: usize| f as f64 / fps as f64;
    let fpc = c.motion.num_frames() / c.codes.len().max(1);
    serde_json::json!({
        "sample": c.sample,
        "fps": fps,
        "codes": c.codes.len(),
        "frames": c.motion.num_frames(),
        "keep": keep,
        "prefix": { "codes": [c.prefix.start, c.prefix.end], "frames": [c.prefix.start * fpc, c.prefix.end * fpc] },
        "segments": c.segments.iter().zip(asked).map(|(s, a)| serde_json::json!({
            "text": s.text,
            "asked_seconds": match a.length { Some(crate::engine::Length::Seconds(x)) => Some(x as f64), _ => None },
            "codes": [s.codes.start, s.codes.end],
            "frames": [s.frames.start, s.frames.end],
            "seconds": [secs(s.frames.start), secs(s.frames.end)],
            "windows": s.windows.len(),
        })).collect::<Vec<_>>(),
    })
}

/// Runs a long-motion `generate`.
pub fn run(args: &GenerateArgs) -> anyhow::Result<()> {
    let scripts = scripts(args)?;
    super::generate::check_outputs(args, scripts.len())?;
    let clip = match &args.continue_from {
        Some(p) => Some(crate::io::npy::read_npy_f32(p)?),
        None => None,
    };
    let mut engine = open_engine(args)?;
    if args.attention_png.is_some() {
        for script in &scripts {
            engine.check_attention_picture(script).context("--attention-png")?;
        }
    }
    let prefix = match (&clip, &args.continue_from) {
        (Some(c), Some(p)) => Prefix::Codes(engine.encode_clip(c).with_context(|| format!("{}: --continue-from", p.display()))?),
        _ => Prefix::None,
    };
    let opts = ComposeOptions { sampling: sampling(args), samples: args.samples, keep: args.keep, prefix, decode_chunk: DEFAULT_DECODE_CHUNK, batch_size: args.batch_size };
    let many = scripts.len() * args.samples > 1;
    let pb = bar(args.quiet);
    let mut summary = Vec::new();
    let mut all_codes = Vec::new();
    let mut all_segments = Vec::new();
    let mut times = crate::engine::PhaseTimes::default();
    crate::io::staged(|| {
        for (p, script) in scripts.iter().enumerate() {
            let count = script.len();
            let mut hooks = Hooks::progress(|pr| {
                if pr.phase != crate::engine::Phase::Sampling {
                    return true;
                }
                pb.set_length(pr.max_steps as u64);
                pb.set_position(pr.step as u64 + 1);
                if let Some(s) = pr.segment {
                    pb.set_message(format!("motion {}/{}, segment {}/{count}", p * pr.total_rows + pr.rows.start + 1, scripts.len() * pr.total_rows, s.index + 1));
                }
                true
            });
            let comp = engine.compose_with(script, &opts, &mut hooks).map_err(|e| match &e {
                crate::Error::BadOption { option, .. } if *option == "length" => anyhow::Error::new(e).context(if args.continue_from.is_some() && args.compose.is_empty() && args.compose_file.is_none() { "--continue-from" } else { "--compose / --compose-file" }),
                _ => e.into(),
            })?;
            drop(hooks);
            times.add(&comp.times);
            for c in &comp.motions {
                for s in c.segments.iter().filter(|s| s.truncated) {
                    pb.suspend(|| note!("warning: segment `{}` was longer than CLIP's 77 tokens and was truncated", crate::io::tokenizer::preview(&s.text)));
                }
                let caption: Vec<&str> = c.segments.iter().map(|s| s.text.as_str()).collect();
                let caption = caption.join(" | ");
                for o in &args.out {
                    export(&c.motion, &numbered(o, many, p, c.sample), &caption)?;
                }
                if let Some(a) = &args.attention_png {
                    crate::io::write_atomic(&numbered(a, many, p, c.sample), &attention_png(&mut engine, c)?)?;
                }
                if let Some(f) = &args.features_out {
                    let feats = c.motion.features.as_ref().expect("generated motions carry features");
                    crate::io::npy::write_npy_f32(numbered(f, many, p, c.sample), feats)?;
                }
                all_codes.push(c.codes.clone());
                all_segments.push(segments_json(c, c.motion.fps, args.keep, script));
                summary.push((p, c.sample, c.codes.len(), c.prefix.len(), c.motion.num_frames(), c.segments.len()));
            }
        }
        if let Some(path) = &args.codes_out {
            let json = if many { serde_json::to_string(&all_codes)? } else { serde_json::to_string(&all_codes[0])? };
            crate::io::write_atomic(path, json.as_bytes())?;
        }
        if let Some(path) = &args.segments_out {
            let v = if many { serde_json::Value::Array(all_segments.clone()) } else { all_segments[0].clone() };
            crate::io::write_atomic(path, serde_json::to_string_pretty(&v)?.as_bytes())?;
        }
        anyhow::Ok(())
    })?;
    pb.finish_and_clear();
    if !args.quiet {
        let t = &times;
        note!(
            "{} long motion(s) on {}: load {:.2}s, CLIP {:.1}ms, sampling {:.2}s ({} codes, {:.1} ms/code), decode {:.1}ms, joints {:.1}ms",
            summary.len(),
            engine.backend.gpu.info.name,
            engine.model().load_time.as_secs_f64(),
            t.clip.as_secs_f64() * 1e3,
            t.sample.as_secs_f64(),
            t.steps,
            t.sample.as_secs_f64() * 1e3 / t.steps.max(1) as f64,
            t.decode.as_secs_f64() * 1e3,
            t.joints.as_secs_f64() * 1e3
        );
        for (p, sample, codes, prefix, frames, segs) in summary.iter().take(20) {
            note!("  motion {p} sample {sample}: {codes} codes ({prefix} from the clip), {segs} segment(s), {frames} frames");
        }
    }
    Ok(())
}

/// One PNG for a composed motion: a row of cross-attention panels per segment.
pub(crate) fn attention_png(engine: &mut Engine<crate::backend::GpuBackend>, c: &Composed) -> anyhow::Result<Vec<u8>> {
    let mut parts = Vec::with_capacity(c.segments.len());
    for k in 0..c.segments.len() {
        parts.push(engine.segment_attention(c, k)?);
    }
    let panels: Vec<crate::io::attention_map::SegmentMaps> = parts
        .iter()
        .zip(&c.segments)
        .enumerate()
        .map(|(k, ((maps, tokens), s))| crate::io::attention_map::SegmentMaps {
            maps,
            tokens,
            caption: format!("segment {k}: {} (codes {}..{})", s.text, s.codes.start, s.codes.end),
            first_code: s.codes.start,
        })
        .collect();
    Ok(crate::io::attention_map::render_segments_png(&panels)?)
}
