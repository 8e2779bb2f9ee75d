//! Watching and stopping a generation: a per-step callback with the codes so far, and a
//! cancel token another thread may set. Both are checked after every sampling step; a cancelled
//! generation ends with [`crate::Error::Cancelled`] and leaves the engine ready for the next.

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

/// Where a generation stands after one sampling step.
#[derive(Debug)]
pub struct Progress<'a> {
    /// The step just done (0-based) of the current batch.
    pub step: usize,
    /// Most steps a batch can take (the code cap).
    pub max_steps: usize,
    /// The request rows (prompt × samples + sample) of the current batch.
    pub rows: Range<usize>,
    /// Rows of the whole request.
    pub total_rows: usize,
    /// Codes so far of each row of the current batch (a finished row keeps its codes).
    pub codes: &'a [Vec<u32>],
    /// In a composition ([`super::Engine::compose`]): the segment being sampled. `step` then
    /// counts the motion's sampled codes, `max_steps` its planned length (free-length segments
    /// at their cap), and `codes` holds the one motion so far.
    pub segment: Option<super::compose::SegmentProgress>,
}

/// A per-step callback: `false` cancels.
pub type StepCallback<'a> = Box<dyn FnMut(&Progress<'_>) -> bool + Send + 'a>;

/// What a generation reports to and obeys from its caller.
#[derive(Default)]
pub struct Hooks<'a> {
    /// Called after every step; returning `false` cancels.
    pub on_step: Option<StepCallback<'a>>,
    /// Cancels when set.
    pub cancel: Option<CancelToken>,
}

impl<'a> Hooks<'a> {
    /// Hooks with a progress callback.
    pub fn progress(f: impl FnMut(&Progress<'_>) -> bool + Send + 'a) -> Self {
        Hooks { on_step: Some(Box::new(f)), cancel: None }
    }
    /// Hooks with a cancel token.
    pub fn cancellable(token: &CancelToken) -> Self {
        Hooks { on_step: None, cancel: Some(token.clone()) }
    }
    pub(super) fn cancelled(&self) -> bool {
        self.cancel.as_ref().is_some_and(CancelToken::is_cancelled)
    }
    /// Reports `p`; whether to go on.
    pub(super) fn step(&mut self, p: &Progress<'_>) -> bool {
        let go_on = self.on_step.as_mut().is_none_or(|f| f(p));
        go_on && !self.cancelled()
    }
}
