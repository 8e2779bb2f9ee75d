//! The one thread that owns the model's context, and the queue in front of it. Generate requests
//! that arrive while a batch runs wait until it ends, then run together as one batch of up to
//! `--max-batch` rows, each row with its own options (the library's per-prompt options: a row's
//! motion does not depend on the others). A compose or attention request runs alone, in turn.

use super::metrics::Metrics;
use super::results::{Made, Stored};
use crate::backend::GpuBackend;
use crate::engine::{CancelToken, ComposeOptions, Composed, Engine, Generated, GenerateOptions, Hooks, Progress, PromptOptions, Segment, DEFAULT_DECODE_CHUNK};
use crate::model::sampler::SampleOptions;
use crate::{Error, Result};
use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// What a request asks of the model.
pub enum Work {
    Generate { text: String, sampling: SampleOptions, prompt: PromptOptions },
    Compose { script: Vec<Segment>, sampling: SampleOptions, keep: Option<usize> },
    /// The cross-attention picture of a kept result.
    Attention(Arc<Stored>),
}

/// What the model gave.
pub enum Done {
    Motion(Box<Generated>, Option<Vec<u8>>),
    Long(Box<Composed>, Vec<Segment>, usize, Option<Vec<u8>>),
    Picture(Vec<u8>),
}

/// One step of a request, for its event stream.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Step {
    pub phase: &'static str,
    pub step: usize,
    pub max_steps: usize,
    /// The request's codes so far.
    pub codes: usize,
}

/// A request waiting for, or on, the model.
pub struct Job {
    pub work: Work,
    /// Draw the cross-attention picture with the motion.
    pub attention: bool,
    /// Set when the client has gone (its answer was dropped) or its time is up.
    pub cancel: CancelToken,
    pub deadline: Instant,
    /// Steps, for a streaming client; never waited on (a full channel drops the step).
    pub progress: Option<tokio::sync::mpsc::Sender<Step>>,
    pub reply: tokio::sync::oneshot::Sender<Result<Done>>,
    /// When it was queued.
    pub queued: Instant,
}

impl Job {
    fn gone(&self) -> bool {
        self.cancel.is_cancelled() || Instant::now() >= self.deadline
    }
    fn report(&self, p: &Progress<'_>, codes: usize) {
        if let Some(tx) = &self.progress {
            let _ = tx.try_send(Step { phase: p.phase.name(), step: p.step, max_steps: p.max_steps, codes });
        }
    }
    fn answer(self, r: Result<Done>) {
        let _ = self.reply.send(r);
    }
}

/// How soon after the last request another must arrive to join its batch before the model starts.
pub const QUIET: Duration = Duration::from_millis(3);

/// `--max-queue` requests wait already.
#[derive(Debug)]
pub struct QueueFull;

/// The requests waiting for the model, in arrival order.
pub struct Queue {
    jobs: Mutex<VecDeque<Job>>,
    ready: Condvar,
    max: usize,
    metrics: Arc<Metrics>,
}

impl Queue {
    pub fn new(max: usize, metrics: Arc<Metrics>) -> Self {
        Queue { jobs: Mutex::default(), ready: Condvar::new(), max, metrics }
    }
    fn lock(&self) -> std::sync::MutexGuard<'_, VecDeque<Job>> {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner())
    }
    /// Queues `job`, or drops it when `--max-queue` requests already wait.
    pub fn submit(&self, job: Job) -> std::result::Result<(), QueueFull> {
        let mut q = self.lock();
        if q.len() >= self.max {
            return Err(QueueFull);
        }
        q.push_back(job);
        self.metrics.queued.store(q.len(), Ordering::Relaxed);
        self.ready.notify_one();
        Ok(())
    }
    /// Waits for work: the first live job, and with a generate job every other generate job
    /// waiting (up to `max_batch`), in order. A compose passed over is first next time. A generate
    /// job first waits while others keep arriving (each within [`QUIET`] of the one before, for
    /// at most `gather` in all): a burst of clients, or the clients of the last batch sending
    /// their next requests a moment after their answers, then run as one batch, not the first of
    /// them alone while the others wait for it. A lone client waits [`QUIET`].
    fn take(&self, max_batch: usize, gather: Duration) -> Vec<Job> {
        let mut q = self.lock();
        let generates = |q: &VecDeque<Job>| q.iter().filter(|j| matches!(j.work, Work::Generate { .. })).count();
        let started = Instant::now();
        loop {
            // Requests whose clients left while they waited are answered and dropped.
            let (gone, live): (Vec<Job>, Vec<Job>) = q.drain(..).partition(Job::gone);
            q.extend(live);
            for j in gone {
                j.answer(Err(Error::Cancelled));
            }
            self.metrics.queued.store(q.len(), Ordering::Relaxed);
            let Some(newest) = q.iter().map(|j| j.queued).max() else {
                q = self.ready.wait(q).unwrap_or_else(|p| p.into_inner());
                continue;
            };
            let (quiet_for, waited) = (newest.elapsed(), started.elapsed());
            let gathering = matches!(q.front().map(|j| &j.work), Some(Work::Generate { .. })) && generates(&q) < max_batch && quiet_for < QUIET && waited < gather;
            if !gathering {
                break;
            }
            q = self.ready.wait_timeout(q, (QUIET - quiet_for).min(gather - waited)).unwrap_or_else(|p| p.into_inner()).0;
        }
        let first = q.pop_front().expect("not empty");
        let mut batch = vec![first];
        if matches!(batch[0].work, Work::Generate { .. }) {
            let mut rest = VecDeque::with_capacity(q.len());
            for j in q.drain(..) {
                if batch.len() < max_batch && matches!(j.work, Work::Generate { .. }) {
                    batch.push(j);
                } else {
                    rest.push_back(j);
                }
            }
            *q = rest;
        }
        self.metrics.queued.store(q.len(), Ordering::Relaxed);
        batch
    }
}

/// Runs the model's context on its own thread until the process ends.
pub fn spawn(mut engine: Engine<GpuBackend>, queue: Arc<Queue>, max_batch: usize, gather: Duration, metrics: Arc<Metrics>) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new().name("model".into()).spawn(move || loop {
        let jobs = queue.take(max_batch, gather);
        metrics.running.store(jobs.len(), Ordering::Relaxed);
        match jobs[0].work {
            Work::Generate { .. } => generate_batch(&mut engine, jobs, &metrics),
            Work::Compose { .. } | Work::Attention(_) => {
                for j in jobs {
                    let r = alone(&mut engine, &j);
                    j.answer(r);
                }
            }
        }
        metrics.running.store(0, Ordering::Relaxed);
    })
}

/// The options of a batch of generate jobs, one prompt each.
fn batch_options(jobs: &[Job]) -> (Vec<&str>, GenerateOptions) {
    let mut texts = Vec::with_capacity(jobs.len());
    let mut per_prompt = Vec::with_capacity(jobs.len());
    for j in jobs {
        if let Work::Generate { text, prompt, .. } = &j.work {
            texts.push(text.as_str());
            per_prompt.push(prompt.clone());
        }
    }
    let opts = GenerateOptions { sampling: SampleOptions::default(), samples: 1, batch_size: Some(jobs.len()), per_prompt };
    (texts, opts)
}

fn generate_batch(engine: &mut Engine<GpuBackend>, jobs: Vec<Job>, metrics: &Metrics) {
    // Each request checked alone first: one bad request fails alone, not its batch.
    let mut live = Vec::with_capacity(jobs.len());
    for j in jobs {
        if let Work::Generate { sampling, prompt, .. } = &j.work {
            if let Err(e) = engine.check_prompt(sampling, prompt) {
                j.answer(Err(e));
                continue;
            }
        }
        live.push(j);
    }
    if live.is_empty() {
        return;
    }
    let (texts, opts) = batch_options(&live);
    let t = Instant::now();
    let result = {
        let jobs = &live;
        let mut hooks = Hooks {
            on_step: Some(Box::new(move |p: &Progress<'_>| {
                for (k, row) in p.rows.clone().enumerate() {
                    jobs[row].report(p, p.codes.get(k).map_or(0, Vec::len));
                }
                !jobs.iter().all(Job::gone)
            })),
            end_rows: Some(Box::new(move |row| jobs[row].gone())),
            ..Hooks::default()
        };
        engine.generate_with(&texts, &opts, &mut hooks)
    };
    match result {
        Ok(gen) => {
            metrics.batch(live.len(), gen.times.sample.as_secs_f64() / gen.times.steps.max(1) as f64);
            log::debug!("batch of {} in {:.2} s", live.len(), t.elapsed().as_secs_f64());
            let mut motions: Vec<Option<Generated>> = (0..live.len()).map(|_| None).collect();
            for g in gen.motions {
                let p = g.prompt;
                motions[p] = Some(g);
            }
            for (j, g) in live.into_iter().zip(motions) {
                let r = match g {
                    Some(g) => with_picture(engine, &j, g),
                    None => Err(Error::Cancelled),
                };
                j.answer(r);
            }
        }
        Err(Error::Cancelled) => live.into_iter().for_each(|j| j.answer(Err(Error::Cancelled))),
        // Not one request's options (those were checked): run each alone, so the one at fault
        // gets the error and the others their motions.
        Err(_) if live.len() > 1 => {
            for j in live {
                let r = alone(engine, &j);
                j.answer(r);
            }
        }
        Err(e) => {
            if let Some(j) = live.pop() {
                j.answer(Err(e));
            }
        }
    }
}

fn with_picture(engine: &mut Engine<GpuBackend>, j: &Job, g: Generated) -> Result<Done> {
    let png = if j.attention { Some(motion_picture(engine, &g)?) } else { None };
    Ok(Done::Motion(Box::new(g), png))
}

/// `generate --attention-png` of one motion.
fn motion_picture(engine: &mut Engine<GpuBackend>, g: &Generated) -> Result<Vec<u8>> {
    let (maps, tokens) = engine.attention_maps(g)?;
    crate::io::attention_map::render_png(&maps, &tokens, &g.text)
}

/// `generate --compose … --attention-png` of one composed motion.
/// The caller has checked its size (`Engine::check_attention_picture`).
fn long_picture(engine: &mut Engine<GpuBackend>, c: &Composed) -> Result<Vec<u8>> {
    crate::cli::compose::attention_png(engine, c).map_err(|e| Error::invalid(format!("{e:#}")))
}

/// One job on its own.
fn alone(engine: &mut Engine<GpuBackend>, j: &Job) -> Result<Done> {
    let mut hooks = Hooks {
        on_step: Some(Box::new(|p: &Progress<'_>| {
            j.report(p, p.codes.first().map_or(0, Vec::len));
            !j.gone()
        })),
        ..Hooks::default()
    };
    match &j.work {
        Work::Generate { text, sampling, prompt } => {
            engine.check_prompt(sampling, prompt)?;
            let opts = GenerateOptions { sampling: SampleOptions::default(), samples: 1, batch_size: Some(1), per_prompt: vec![prompt.clone()] };
            let g = engine.generate_with(&[text], &opts, &mut hooks)?.motions.pop().ok_or(Error::Cancelled)?;
            drop(hooks);
            with_picture(engine, j, g)
        }
        Work::Compose { script, sampling, keep } => {
            let keep = keep.unwrap_or(crate::model::compose::DEFAULT_KEEP);
            let opts = ComposeOptions { sampling: sampling.clone(), samples: 1, keep, decode_chunk: DEFAULT_DECODE_CHUNK, ..ComposeOptions::default() };
            let c = engine.compose_with(script, &opts, &mut hooks)?.motions.pop().ok_or(Error::Cancelled)?;
            drop(hooks);
            // A script whose picture would be too large still gets its motion; the picture's
            // download then says why there is none.
            let png = if j.attention && engine.check_attention_picture(script).is_ok() { Some(long_picture(engine, &c)?) } else { None };
            Ok(Done::Long(Box::new(c), script.clone(), keep, png))
        }
        Work::Attention(stored) => {
            drop(hooks);
            let png = match &stored.made {
                Made::Motion(g) => motion_picture(engine, g)?,
                Made::Long { composed, script, .. } => {
                    engine.check_attention_picture(script)?;
                    long_picture(engine, composed)?
                }
            };
            Ok(Done::Picture(png))
        }
    }
}
