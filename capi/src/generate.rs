//! Generation on a context: one text, a batch of texts (one device batch, each row its own
//! options), and a composed long motion. The engine forms call these on the engine's context.

use crate::handles::{attt2m_context, attt2m_engine};
use crate::motion::{attt2m_motion, motion_handle};
use crate::options::*;
use crate::{guard, invalid, text, Failure, ATTT2M_ERR_INTERNAL, ATTT2M_ERR_INVALID_INPUT};
use attt2m_rs::engine::{ComposeOptions, GenerateOptions, Hooks, Length, Phase, Prefix, Progress, Segment};
use std::ffi::{c_char, c_int, c_void};

/// Hooks calling each options' callbacks: `progress` on sampling steps, `on_progress` on
/// every step of every phase; any non-zero return cancels.
fn hooks<'a>(all: &[attt2m_generate_options]) -> Hooks<'a> {
    hooks_of(all.iter().filter(|o| o.progress.is_some() || o.on_progress.is_some()).map(|o| (o.progress, o.on_progress, o.user_data as usize)).collect())
}

/// Hooks calling `(progress, on_progress, user_data)` each.
pub(crate) fn hooks_of<'a>(calls: Vec<(Option<ProgressFn>, Option<OnProgressFn>, usize)>) -> Hooks<'a> {
    if calls.is_empty() {
        return Hooks::default();
    }
    Hooks::progress(move |p: &Progress<'_>| {
        let c = attt2m_progress {
            struct_size: size_of::<attt2m_progress>() as u32,
            phase: phase_code(p.phase),
            step: p.step as u32,
            steps: p.max_steps as u32,
            segment: p.segment.map_or(0, |s| s.index as u32),
            segment_count: p.segment.map_or(0, |s| s.count as u32),
            first_row: p.rows.start as u32,
            rows: p.rows.len() as u32,
        };
        let mut go_on = true;
        for &(progress, on_progress, user) in &calls {
            if let (Some(f), Phase::Sampling) = (progress, p.phase) {
                go_on &= f(c.step, c.steps, user as *mut c_void) == 0;
            }
            if let Some(f) = on_progress {
                go_on &= f(&c, user as *mut c_void) == 0;
            }
        }
        go_on
    })
}

/// The motions of one request, each its handle.
fn handles(gen: attt2m_rs::engine::Generation, n: usize) -> Result<Vec<attt2m_motion>, Failure> {
    if gen.motions.len() != n {
        return Err(Failure(ATTT2M_ERR_INTERNAL, format!("{} motions for {n} texts", gen.motions.len())));
    }
    gen.motions
        .into_iter()
        .map(|g| {
            let mut h = motion_handle(&g.motion, g.codes)?;
            h.segment_frames = vec![0, h.frames];
            Ok(h)
        })
        .collect()
}

unsafe fn generate_on(ctx: &attt2m_context, text_utf8: *const c_char, opts: *const attt2m_generate_options) -> Result<attt2m_motion, Failure> {
    let prompt = text(text_utf8, "text", false)?.unwrap_or_default();
    let o = generate_options(opts)?;
    let mut hooks = hooks(&[o]);
    let mut engine = ctx.enter()?;
    let gen = engine.generate_with(&[prompt], &GenerateOptions { sampling: sampling(&o), samples: 1, batch_size: Some(1), per_prompt: Vec::new() }, &mut hooks)?;
    Ok(handles(gen, 1)?.remove(0))
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_context_generate(ctx: *mut attt2m_context, text_utf8: *const c_char, opts: *const attt2m_generate_options, out: *mut *mut attt2m_motion) -> c_int {
    guard(|| {
        let out = out.as_mut().ok_or_else(|| invalid("attt2m_context_generate: out is NULL"))?;
        *out = std::ptr::null_mut();
        let c = ctx.as_ref().ok_or_else(|| invalid("ctx is NULL"))?;
        *out = Box::into_raw(Box::new(generate_on(c, text_utf8, opts)?));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_generate(engine: *mut attt2m_engine, text_utf8: *const c_char, opts: *const attt2m_generate_options, out: *mut *mut attt2m_motion) -> c_int {
    match engine.as_mut() {
        Some(e) => attt2m_context_generate(&mut e.context, text_utf8, opts, out),
        None => refuse_null_engine(out),
    }
}

/// An engine call with a NULL engine: `*out` NULL where it can be written, and the error.
unsafe fn refuse_null_engine(out: *mut *mut attt2m_motion) -> c_int {
    if let Some(o) = out.as_mut() {
        *o = std::ptr::null_mut();
    }
    guard(|| Err(invalid("engine is NULL")))
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_context_generate_batch(
    ctx: *mut attt2m_context,
    texts: *const *const c_char,
    opts: *const attt2m_generate_options,
    n: usize,
    out: *mut *mut attt2m_motion,
) -> c_int {
    guard(|| {
        if out.is_null() {
            return Err(invalid("attt2m_context_generate_batch: out is NULL"));
        }
        let c = ctx.as_ref().ok_or_else(|| invalid("ctx is NULL"))?;
        if texts.is_null() || n == 0 {
            return Err(invalid("attt2m_context_generate_batch: no texts (texts is NULL or n is 0)"));
        }
        let cap = attt2m_rs::engine::DEFAULT_MAX_ROWS;
        if n > cap {
            return Err(invalid(format!("attt2m_context_generate_batch: n is {n}; at most {cap} texts a call")));
        }
        let outs = std::slice::from_raw_parts_mut(out, n);
        outs.fill(std::ptr::null_mut());
        let prompts: Vec<&str> = std::slice::from_raw_parts(texts, n).iter().enumerate().map(|(k, &t)| Ok(text(t, &format!("texts[{k}]"), false)?.unwrap_or_default())).collect::<Result<_, Failure>>()?;
        // Each options struct by the caller's struct_size (all of one array share it).
        let all: Vec<attt2m_generate_options> = match opts.is_null() {
            true => vec![generate_defaults(); n],
            false => {
                let first = generate_options(opts)?;
                let stride = (opts as *const u32).read_unaligned() as usize;
                (0..n)
                    .map(|k| if k == 0 { Ok(first) } else { versioned((opts as *const u8).add(k * stride) as *const attt2m_generate_options, GENERATE_OPTIONS_V1, generate_defaults(), &format!("opts[{k}]")) })
                    .collect::<Result<_, Failure>>()?
            }
        };
        let request = GenerateOptions { sampling: attt2m_rs::model::sampler::SampleOptions::default(), samples: 1, batch_size: None, per_prompt: all.iter().map(prompt_options).collect() };
        let mut hooks = hooks(&all);
        let gen = c.enter()?.generate_with(&prompts, &request, &mut hooks)?;
        for (slot, h) in outs.iter_mut().zip(handles(gen, n)?) {
            *slot = Box::into_raw(Box::new(h));
        }
        Ok(())
    })
}

unsafe fn compose_on(ctx: &attt2m_context, segments: *const attt2m_segment, segment_count: u32, opts: *const attt2m_generate_options, compose: *const attt2m_compose_options) -> Result<attt2m_motion, Failure> {
    if segments.is_null() || segment_count == 0 {
        return Err(invalid("attt2m_compose: no segments (segments is NULL or segment_count is 0)"));
    }
    let stride = (segments as *const u32).read_unaligned() as usize;
    let mut script = Vec::with_capacity(segment_count as usize);
    for k in 0..segment_count as usize {
        let p = (segments as *const u8).add(k * stride.max(SEGMENT_V1)) as *const attt2m_segment;
        let s = versioned(p, SEGMENT_V1, attt2m_segment { struct_size: 0, text: std::ptr::null(), seconds: 0.0 }, &format!("segments[{k}]"))?;
        let t = text(s.text, &format!("segments[{k}].text"), false)?.unwrap_or_default();
        // seconds <= 0: END decides; NaN or infinite is refused as an option.
        let length = (s.seconds > 0.0 || !s.seconds.is_finite()).then_some(Length::Seconds(s.seconds));
        script.push(Segment::new(t, length));
    }
    let o = generate_options(opts)?;
    let c = compose_options(compose)?;
    let mut engine = ctx.enter()?;
    let prefix = match (c.prefix_code_count, c.clip_frames) {
        (0, 0) => Prefix::None,
        (n, 0) if !c.prefix_codes.is_null() => Prefix::Codes(std::slice::from_raw_parts(c.prefix_codes, n as usize).to_vec()),
        (0, f) if !c.clip_features.is_null() && c.clip_channels > 0 => {
            // Bounded before the copy: the model's channels, and half the free memory.
            let channels = engine.stats().0.numel();
            if c.clip_channels as usize != channels {
                return Err(Failure(ATTT2M_ERR_INVALID_INPUT, format!("attt2m_compose_options.clip_channels is {}, but the model's features have {channels} channels", c.clip_channels)));
            }
            let len = f as usize * channels;
            let half_free = attt2m_rs::gpu::host_available().map_or(u64::MAX, |b| b / 2);
            if len as u64 * 4 > half_free {
                return Err(Failure(ATTT2M_ERR_INVALID_INPUT, format!("attt2m_compose_options.clip_frames {f} × {channels} channels is {} bytes, more than half the free memory ({half_free} bytes)", len as u64 * 4)));
            }
            let data = std::slice::from_raw_parts(c.clip_features, len).to_vec();
            Prefix::Clip(attt2m_rs::Tensor::new(vec![f as usize, c.clip_channels as usize], data)?)
        }
        (n, f) if n > 0 && f > 0 => return Err(invalid("attt2m_compose_options: give prefix_codes or clip_features, not both")),
        _ => return Err(invalid("attt2m_compose_options: a count without its array (prefix_codes or clip_features is NULL, or clip_channels is 0)")),
    };
    let options = ComposeOptions { sampling: sampling(&o), samples: 1, keep: c.keep as usize, prefix, ..ComposeOptions::default() };
    let mut hooks = hooks(&[o]);
    let comp = engine.compose_with(&script, &options, &mut hooks)?;
    let m = comp.motions.into_iter().next().ok_or_else(|| Failure(ATTT2M_ERR_INTERNAL, "no motion composed".into()))?;
    let mut h = motion_handle(&m.motion, m.codes)?;
    h.segment_frames = m.segments.iter().map(|s| s.frames.start as u32).chain([h.frames]).collect();
    if c.new_frames_only != 0 {
        h = h.after_prefix(m.prefix.len());
    }
    Ok(h)
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_context_compose(
    ctx: *mut attt2m_context,
    segments: *const attt2m_segment,
    segment_count: u32,
    opts: *const attt2m_generate_options,
    compose: *const attt2m_compose_options,
    out: *mut *mut attt2m_motion,
) -> c_int {
    guard(|| {
        let out = out.as_mut().ok_or_else(|| invalid("attt2m_context_compose: out is NULL"))?;
        *out = std::ptr::null_mut();
        let c = ctx.as_ref().ok_or_else(|| invalid("ctx is NULL"))?;
        *out = Box::into_raw(Box::new(compose_on(c, segments, segment_count, opts, compose)?));
        Ok(())
    })
}

#[no_mangle]
pub unsafe extern "C" fn attt2m_compose(
    engine: *mut attt2m_engine,
    segments: *const attt2m_segment,
    segment_count: u32,
    opts: *const attt2m_generate_options,
    compose: *const attt2m_compose_options,
    out: *mut *mut attt2m_motion,
) -> c_int {
    match engine.as_mut() {
        Some(e) => attt2m_context_compose(&mut e.context, segments, segment_count, opts, compose, out),
        None => refuse_null_engine(out),
    }
}
