//! Read-only file mappings that survive the file being truncated under them.
//!
//! A weights file is mapped, not read (see [`crate::io::weights::WeightStore::open`]). When
//! another process truncates it meanwhile, touching a page past the new end raises SIGBUS,
//! which would end the process. On Linux a SIGBUS handler, installed with the first mapping and
//! chained to whatever handler was there before, sees whether the faulting address lies in one
//! of our mappings: if so it maps zero pages over the rest of it, marks it faulted and lets the
//! read go on; the load then fails with [`Mapping::check`], and no output of the run is
//! committed ([`faulted_files`]). A fault anywhere else goes to the previous handler.

use crate::error::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

/// Mappings watched at once (a run maps a handful of files).
const SLOTS: usize = 64;

struct Slot {
    claimed: AtomicBool,
    start: AtomicUsize,
    end: AtomicUsize,
    faulted: AtomicBool,
}

#[allow(clippy::declare_interior_mutable_const)]
const FREE: Slot = Slot { claimed: AtomicBool::new(false), start: AtomicUsize::new(0), end: AtomicUsize::new(0), faulted: AtomicBool::new(false) };
static WATCHED: [Slot; SLOTS] = [FREE; SLOTS];
/// Files whose mapping faulted and has since been dropped.
static FAULTED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// A read-only mapping of a whole file, watched for truncation.
pub struct Mapping {
    map: memmap2::Mmap,
    slot: Option<usize>,
    path: PathBuf,
}

impl Mapping {
    /// Maps `file` (read from `path`), read ahead into the page cache (every byte is read
    /// anyway) but not into this process's memory: pages come in as tensors are read, and
    /// [`Mapping::release`] lets them go, so a load holds a tensor's pages at a time, not the
    /// file's.
    pub fn open(file: &std::fs::File, path: &Path) -> Result<Self> {
        // SAFETY: read-only. A concurrent truncation is caught by the SIGBUS guard (Linux);
        // a concurrent rewrite changes what is read, as for any reader of the file.
        let map = unsafe { memmap2::MmapOptions::new().map(file) }.map_err(|e| Error::io(path, e))?;
        let _ = map.advise(memmap2::Advice::WillNeed);
        let slot = watch(map.as_ptr() as usize, map.len());
        if let Some(s) = slot {
            LIVE.lock().unwrap_or_else(|e| e.into_inner()).push((s, path.to_path_buf()));
        }
        Ok(Mapping { map, slot, path: path.to_path_buf() })
    }

    /// The file's bytes (zeros past a truncation).
    pub fn bytes(&self) -> &[u8] {
        &self.map
    }

    /// Drops this process's copy of the pages around `start..start + len` (they are read again
    /// from the page cache if touched again): for a range read once. The range is widened to
    /// whole 2 MiB blocks: a fault maps a file's large folio whole, so reading one tensor maps
    /// its neighbours' pages too, and those must go with it (a neighbour not yet read simply
    /// faults them back).
    pub fn release(&self, start: usize, len: usize) {
        const BLOCK: usize = 2 << 20;
        let page = page_size();
        let lo = start / BLOCK * BLOCK;
        let hi = (start + len).next_multiple_of(BLOCK).min(self.map.len()) / page * page;
        if hi > lo {
            // SAFETY: a private read-only file mapping: dropped pages read back the same bytes
            // (or zeros past a truncation, as the guard maps there), and nothing here writes.
            let _ = unsafe { self.map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, lo, hi - lo) };
        }
    }

    /// Fails if the file was truncated while mapped (its bytes from there on read as zeros).
    pub fn check(&self) -> Result<()> {
        match self.slot {
            Some(s) if WATCHED[s].faulted.load(Ordering::SeqCst) => Err(truncated(&self.path)),
            _ => Ok(()),
        }
    }
}

fn page_size() -> usize {
    // SAFETY: sysconf has no preconditions.
    let p = unsafe { libc::sysconf(libc::_SC_PAGESIZE) };
    if p > 0 { p as usize } else { 4096 }
}

fn truncated(path: &Path) -> Error {
    Error::format(path, "was truncated while it was being read (another process changed it); nothing was written from it: run again once the file is complete")
}

impl Drop for Mapping {
    fn drop(&mut self) {
        if let Some(s) = self.slot {
            let w = &WATCHED[s];
            if w.faulted.load(Ordering::SeqCst) {
                FAULTED.lock().unwrap_or_else(|e| e.into_inner()).push(self.path.clone());
            }
            LIVE.lock().unwrap_or_else(|e| e.into_inner()).retain(|(l, _)| *l != s);
            w.start.store(0, Ordering::SeqCst);
            w.end.store(0, Ordering::SeqCst);
            w.faulted.store(false, Ordering::SeqCst);
            w.claimed.store(false, Ordering::SeqCst);
        }
    }
}

/// The error for the first file truncated while mapped during this process, if any (outputs are
/// not committed after one).
pub fn faulted_files() -> Option<Error> {
    if let Some(p) = FAULTED.lock().unwrap_or_else(|e| e.into_inner()).first() {
        return Some(truncated(p));
    }
    let live = LIVE.lock().unwrap_or_else(|e| e.into_inner());
    live.iter().find(|(s, _)| WATCHED[*s].faulted.load(Ordering::SeqCst)).map(|(_, p)| truncated(p))
}

/// The files of the slots in use.
static LIVE: Mutex<Vec<(usize, PathBuf)>> = Mutex::new(Vec::new());

#[cfg(not(target_os = "linux"))]
fn watch(_start: usize, _len: usize) -> Option<usize> {
    None
}

#[cfg(target_os = "linux")]
fn watch(start: usize, len: usize) -> Option<usize> {
    if len == 0 {
        return None;
    }
    guard::install();
    let s = WATCHED.iter().position(|w| w.claimed.compare_exchange(false, true, Ordering::SeqCst, Ordering::SeqCst).is_ok())?;
    WATCHED[s].end.store(start + len, Ordering::SeqCst);
    WATCHED[s].start.store(start, Ordering::SeqCst);
    Some(s)
}

#[cfg(target_os = "linux")]
mod guard {
    use super::{Ordering, WATCHED};
    use std::sync::atomic::AtomicUsize;

    static PAGE: AtomicUsize = AtomicUsize::new(4096);
    static mut PREVIOUS: std::mem::MaybeUninit<libc::sigaction> = std::mem::MaybeUninit::zeroed();

    pub fn install() {
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            // SAFETY: sysconf and sigaction with valid pointers; PREVIOUS is written here once,
            // before the handler that reads it is installed.
            unsafe {
                let page = libc::sysconf(libc::_SC_PAGESIZE);
                if page > 0 {
                    PAGE.store(page as usize, Ordering::SeqCst);
                }
                let mut act: libc::sigaction = std::mem::zeroed();
                act.sa_sigaction = on_sigbus as extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void) as libc::sighandler_t;
                act.sa_flags = libc::SA_SIGINFO | libc::SA_ONSTACK;
                libc::sigemptyset(&mut act.sa_mask);
                libc::sigaction(libc::SIGBUS, &act, (&raw mut PREVIOUS).cast());
            }
        });
    }

    extern "C" fn on_sigbus(sig: libc::c_int, info: *mut libc::siginfo_t, ctx: *mut libc::c_void) {
        // SAFETY: the kernel passes a valid siginfo; mmap over pages of our own mapping.
        unsafe {
            let addr = (*info).si_addr() as usize;
            let page = PAGE.load(Ordering::Relaxed);
            for w in &WATCHED {
                let start = w.start.load(Ordering::SeqCst);
                let end = w.end.load(Ordering::SeqCst);
                if start == 0 || addr < start || addr >= end {
                    continue;
                }
                let from = addr & !(page - 1);
                let to = (end + page - 1) & !(page - 1);
                let p = libc::mmap(from as *mut libc::c_void, to - from, libc::PROT_READ, libc::MAP_PRIVATE | libc::MAP_ANONYMOUS | libc::MAP_FIXED, -1, 0);
                if p != libc::MAP_FAILED {
                    w.faulted.store(true, Ordering::SeqCst);
                    // The read is retried and now sees zeros.
                    return;
                }
            }
            // Not ours: whoever handled SIGBUS before us, else the default (the fault recurs).
            let prev = &*(&raw const PREVIOUS).cast::<libc::sigaction>();
            if prev.sa_flags & libc::SA_SIGINFO != 0 && prev.sa_sigaction > libc::SIG_IGN {
                let f: extern "C" fn(libc::c_int, *mut libc::siginfo_t, *mut libc::c_void) = std::mem::transmute(prev.sa_sigaction);
                f(sig, info, ctx);
            } else if prev.sa_sigaction > libc::SIG_IGN {
                let f: extern "C" fn(libc::c_int) = std::mem::transmute(prev.sa_sigaction);
                f(sig);
            } else {
                libc::signal(libc::SIGBUS, libc::SIG_DFL);
            }
        }
    }
}
