//! Watching and stopping a generation: a callback with the phase and the codes so far, and a
//! cancel token another thread may set. Both are checked after every sampling step and, when
//! something watches, between the dispatch groups of the text tower and of the decoder; a
//! cancelled generation ends with [`crate::Error::Cancelled`] and leaves the engine ready for
//! the next.

use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A flag that cancels the generations watching it (clone it into another thread).
#[derive(Clone, Debug, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token not yet cancelled.
    pub fn new() -> Self {
        Self::default()
    }
    /// Cancels every generation watching this token (at its next step).
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    /// Whether [`CancelToken::cancel`] was called (and not [`CancelToken::reset`] since).
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
    /// Clears the flag, for reuse with the next request.
    pub fn reset(&self) {
        self.0.store(false, Ordering::SeqCst);
    }
}

/// The phases of a generation, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    /// Reading and uploading the weights ([`super::Model::open_with`]; `step` counts MB).
    Load,
    /// Texts to CLIP token ids.
    Tokenize,
    /// The CLIP text tower (`step` counts its blocks).
    Text,
    /// Drawing codes (`step` counts codes).
    Sampling,
    /// The VQ-VAE decoder (`step` counts its stages) and the joints.
    Decode,
}

impl Phase {
    /// `tokenize`, `text`, `sampling` or `decode`.
    pub fn name(self) -> &'static str {
        match self {
            Phase::Load => "load",
            Phase::Tokenize => "tokenize",
            Phase::Text => "text",
            Phase::Sampling => "sampling",
            Phase::Decode => "decode",
        }
    }
}

/// Where a generation stands: after one step of its phase.
#[derive(Debug)]
pub struct Progress<'a> {
    /// What is running.
    pub phase: Phase,
    /// The step just done (0-based) of the current batch in this phase.
    pub step: usize,
    /// Steps of the phase (for sampling: the most a batch can take, the code cap).
    pub max_steps: usize,
    /// The request rows (prompt × samples + sample) of the current batch.
    pub rows: Range<usize>,
    /// Rows of the whole request.
    pub total_rows: usize,
    /// Codes so far of each row of the current batch (a finished row keeps its codes); empty
    /// before sampling.
    pub codes: &'a [Vec<u32>],
    /// In a composition ([`super::Engine::compose`]): the segment being sampled. `step` then
    /// counts the motion's sampled codes, `max_steps` its planned length (free-length segments
    /// at their cap), and `codes` holds the one motion so far.
    pub segment: Option<super::compose::SegmentProgress>,
}

/// A per-step callback: `false` cancels.
pub type StepCallback<'a> = Box<dyn FnMut(&Progress<'_>) -> bool + Send + 'a>;

/// Which request rows to end now ([`Hooks::end_rows`]).
pub type RowFilter<'a> = Box<dyn Fn(usize) -> bool + Send + 'a>;

/// What a generation reports to and obeys from its caller.
#[derive(Default)]
pub struct Hooks<'a> {
    /// Called after every step; returning `false` cancels.
    pub on_step: Option<StepCallback<'a>>,
    /// Cancels when set.
    pub cancel: Option<CancelToken>,
    /// Request rows (prompt × samples + sample) to end before the next sampling step (a server's
    /// client gone): an ended row no longer holds its batch open and is left out of the result;
    /// [`Error::Cancelled`](crate::Error::Cancelled) when every row of a batch has ended.
    /// [`super::Engine::generate_with`] only.
    pub end_rows: Option<RowFilter<'a>>,
}

impl<'a> Hooks<'a> {
    /// Hooks with a progress callback.
    pub fn progress(f: impl FnMut(&Progress<'_>) -> bool + Send + 'a) -> Self {
        Hooks { on_step: Some(Box::new(f)), ..Hooks::default() }
    }
    /// Hooks with a cancel token.
    pub fn cancellable(token: &CancelToken) -> Self {
        Hooks { cancel: Some(token.clone()), ..Hooks::default() }
    }
    pub(super) fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(CancelToken::is_cancelled)
    }
    /// Whether anything watches: then the text tower and the decoder run in groups, reporting
    /// and checking between them.
    pub(super) fn watching(&self) -> bool {
        self.on_step.is_some() || self.cancel.is_some()
    }
    /// Reports step `step` of `steps` of a phase other than sampling; `Err(Cancelled)` to stop.
    pub(crate) fn phase(&mut self, phase: Phase, step: usize, steps: usize, rows: &Range<usize>, total_rows: usize, segment: Option<super::compose::SegmentProgress>) -> crate::Result<()> {
        let p = Progress { phase, step, max_steps: steps, rows: rows.clone(), total_rows, codes: &[], segment };
        if self.step(&p) {
            Ok(())
        } else {
            Err(crate::Error::Cancelled)
        }
    }
    /// Reports `p`; whether to go on.
    pub(super) fn step(&mut self, p: &Progress<'_>) -> bool {
        let go_on = self.on_step.as_mut().is_none_or(|f| f(p));
        go_on && !self.cancelled()
    }
}
