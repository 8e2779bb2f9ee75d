//! Output files, all or nothing. Every output is written to a temporary file beside it and
//! renamed into place; inside [`staged`] the renames wait until every output of the run has been
//! written, so a failure (or a signal) leaves none of them. Every temporary alive is registered,
//! so error paths and [`stop_removing_temporaries`] (the CLI's SIGINT/SIGTERM handler) can delete them.

use crate::error::{Error, Result};
use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;

/// Temporaries that exist now. Renames happen under this lock, so a signal handler that takes it
/// sees either every output of a commit in place or none.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Set by [`stop_removing_temporaries`]: no writer starts or commits after it.
static INTERRUPTED: AtomicBool = AtomicBool::new(false);
/// Makes temporaries of one process distinct (two outputs in one directory, or one path twice).
static SERIAL: AtomicU64 = AtomicU64::new(0);
/// Set once a run's staged set of outputs is all in place: a signal after it ends the run as
/// done (exit 0), since its outputs are complete; before it, with none of them.
static COMMITTED: AtomicBool = AtomicBool::new(false);
/// Directories whose stale temporaries this process has already removed.
static CLEANED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Directories a probe file was created in by this process (one probe per directory serves every
/// output of a run there: 10^5 numbered names need not create 10^5 probes).
static PROBED: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Temporaries of this program older than this are left by a killed run: removed.
const STALE_SECS: u64 = 24 * 3600;

thread_local! {
    /// Open [`staged`] scopes on this thread, innermost last: (temporary, destination) pairs.
    static STAGED: RefCell<Vec<Vec<(PathBuf, PathBuf)>>> = const { RefCell::new(Vec::new()) };
}

/// Longest file name most file systems take (NAME_MAX on Linux, 255 UTF-16 units on NTFS).
const NAME_MAX: usize = 255;

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn forget(tmp: &Path) {
    live().retain(|p| p != tmp);
}

fn discard(tmp: &Path) {
    let _ = std::fs::remove_file(tmp);
    forget(tmp);
}

/// The directory `path` goes into (`.` for a bare name).
fn dir_of(path: &Path) -> &Path {
    path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// A fresh temporary name beside `path` (hidden, short enough for the file system even where the
/// destination's own name is at the limit).
fn temp_path(path: &Path) -> Result<PathBuf> {
    let name = path.file_name().ok_or_else(|| Error::invalid(format!("{}: not a file path", path.display())))?;
    let mut stem: String = name.to_string_lossy().into_owned();
    if stem.len() > 200 {
        let mut cut = 200;
        while !stem.is_char_boundary(cut) {
            cut -= 1;
        }
        stem.truncate(cut);
    }
    let n = SERIAL.fetch_add(1, Ordering::Relaxed);
    Ok(dir_of(path).join(format!(".{stem}.{}-{n}.tmp", std::process::id())))
}

/// Whether `name` is one of this program's temporaries (`.NAME.PID-N.tmp`, [`temp_path`]).
fn is_our_temporary(name: &str) -> bool {
    let Some(rest) = name.strip_prefix('.').and_then(|n| n.strip_suffix(".tmp")) else { return false };
    let Some((_, tail)) = rest.rsplit_once('.') else { return false };
    let Some((pid, n)) = tail.split_once('-') else { return false };
    !pid.is_empty() && !n.is_empty() && pid.bytes().all(|b| b.is_ascii_digit()) && n.bytes().all(|b| b.is_ascii_digit())
}

/// Removes this program's temporaries in `dir` older than a day (a run killed by a signal it
/// could not catch leaves them), once per directory per process.
fn remove_stale_temporaries(dir: &Path) {
    let key = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    {
        let mut cleaned = CLEANED.lock().unwrap_or_else(|e| e.into_inner());
        if cleaned.contains(&key) {
            return;
        }
        cleaned.push(key);
    }
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    let now = std::time::SystemTime::now();
    for e in entries.flatten().take(100_000) {
        let name = e.file_name();
        if !name.to_str().is_some_and(is_our_temporary) {
            continue;
        }
        let old = e.metadata().ok().filter(|m| m.is_file()).and_then(|m| m.modified().ok()).and_then(|t| now.duration_since(t).ok()).is_some_and(|age| age.as_secs() > STALE_SECS);
        if old {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Where a write to `path` lands: a symlink's target (written through, the link kept), else
/// `path` itself.
fn landing(path: &Path) -> PathBuf {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => path.canonicalize().unwrap_or_else(|_| match std::fs::read_link(path) {
            // A dangling link: its target, relative to the link's directory.
            Ok(t) => dir_of(path).join(t),
            Err(_) => path.to_path_buf(),
        }),
        _ => path.to_path_buf(),
    }
}

/// Fails unless `path` can be written: not a directory, a name the file system takes, in an
/// existing directory where a file can be created (probed with a temporary). Run before any work,
/// for every output of a command.
pub fn check_destination(path: &Path) -> Result<()> {
    if path.as_os_str().as_encoded_bytes().last() == Some(&b'/') {
        return Err(Error::format(path, "ends with `/`: give a file name, not a directory"));
    }
    let landing = landing(path);
    let path = landing.as_path();
    if path.is_dir() {
        return Err(Error::format(path, "is a directory; give a file name inside it (e.g. DIR/motion.bvh)"));
    }
    let Some(name) = path.file_name() else {
        return Err(Error::format(path, "is not a file path; give a file name"));
    };
    if name.len() > NAME_MAX {
        return Err(Error::format(path, format!("file name is {} bytes; file systems take at most {NAME_MAX}", name.len())));
    }
    let dir = dir_of(path);
    match std::fs::metadata(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Error::format(path, format!("cannot write here: directory {} does not exist", dir.display())))
        }
        Err(e) => return Err(Error::format(path, format!("cannot write here: directory {}: {e}", dir.display()))),
        Ok(m) if !m.is_dir() => {
            return Err(Error::format(path, format!("cannot write here: {} is not a directory", dir.display())))
        }
        Ok(_) => {}
    }
    check_replaceable(path, dir)?;
    remove_stale_temporaries(dir);
    let key = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    if PROBED.lock().unwrap_or_else(|e| e.into_inner()).contains(&key) {
        return Ok(());
    }
    let probe = temp_path(path)?;
    // Created and removed under the lock the signal handler takes before it exits, so a signal
    // meanwhile never leaves it behind.
    let _live = live();
    if INTERRUPTED.load(Ordering::SeqCst) {
        return Err(Error::Interrupted);
    }
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            PROBED.lock().unwrap_or_else(|e| e.into_inner()).push(key);
            Ok(())
        }
        Err(e) => Err(Error::format(path, format!("cannot write in {}: {e}", dir.display()))),
    }
}

/// Fails when the rename that puts `path` in place would: an existing destination that is no
/// regular file, another user's file in a sticky directory, an immutable or append-only file or
/// directory. Found here, before any work, not after other outputs are already in place.
fn check_replaceable(path: &Path, dir: &Path) -> Result<()> {
    let existing = std::fs::metadata(path).ok();
    if let Some(m) = &existing {
        if !m.is_file() {
            return Err(Error::format(path, "exists and is not a regular file (a FIFO, socket or device); an output replaces a file, so name a file"));
        }
    }
    #[cfg(unix)]
    if let (Some(m), Ok(d)) = (&existing, std::fs::metadata(dir)) {
        use std::os::unix::fs::MetadataExt;
        // SAFETY: geteuid has no preconditions. (0o1000: the sticky bit, S_ISVTX.)
        let me = unsafe { libc::geteuid() };
        if d.mode() & 0o1000 != 0 && me != 0 && m.uid() != me && d.uid() != me {
            return Err(Error::format(path, format!("belongs to another user (uid {}) in the sticky directory {}, so it cannot be replaced; choose another name", m.uid(), dir.display())));
        }
    }
    #[cfg(target_os = "linux")]
    for (what, p) in [("the file", path), ("its directory", dir)] {
        if p == path && existing.is_none() {
            continue;
        }
        if let Some(flags) = inode_flags(p) {
            if flags & (FS_IMMUTABLE_FL | FS_APPEND_FL) != 0 {
                let how = if flags & FS_IMMUTABLE_FL != 0 { "immutable" } else { "append-only" };
                let verb = if existing.is_some() { "cannot be replaced" } else { "cannot be written" };
                return Err(Error::format(path, format!("{verb}: {what} is {how} (chattr +{}); choose another place", if how == "immutable" { 'i' } else { 'a' })));
            }
        }
    }
    Ok(())
}

#[cfg(target_os = "linux")]
const FS_IMMUTABLE_FL: libc::c_long = 0x10;
#[cfg(target_os = "linux")]
const FS_APPEND_FL: libc::c_long = 0x20;

/// The file's inode flags (`lsattr`), where it can be opened and the file system has them.
#[cfg(target_os = "linux")]
fn inode_flags(p: &Path) -> Option<libc::c_long> {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    let f = std::fs::OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY).open(p).ok()?;
    let mut flags: libc::c_long = 0;
    // SAFETY: FS_IOC_GETFLAGS writes one long through the pointer, which outlives the call.
    let rc = unsafe { libc::ioctl(f.as_raw_fd(), libc::FS_IOC_GETFLAGS, &mut flags as *mut libc::c_long) };
    (rc == 0).then_some(flags)
}

/// Writes `bytes` to `path` atomically: a temporary beside it, then a rename, so a failure never
/// leaves a half-written output (nor the temporary). Inside [`staged`] the rename waits for the
/// scope to succeed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if INTERRUPTED.load(Ordering::SeqCst) {
        return Err(Error::Interrupted);
    }
    let landing = landing(path);
    let path = landing.as_path();
    let tmp = temp_path(path)?;
    // Created and registered under the lock: a signal handler holding it sees the file or
    // knows it will never be created.
    let file = {
        let mut live = live();
        let file = std::fs::File::create(&tmp).map_err(|e| Error::io(path, e))?;
        live.push(tmp.clone());
        file
    };
    if let Err(e) = std::io::Write::write_all(&mut &file, bytes) {
        drop(file);
        discard(&tmp);
        return Err(Error::io(path, e));
    }
    drop(file);
    let deferred = STAGED.with(|s| match s.borrow_mut().last_mut() {
        Some(scope) => {
            scope.push((tmp.clone(), path.to_path_buf()));
            true
        }
        None => false,
    });
    if deferred {
        return Ok(());
    }
    commit(vec![(tmp, path.to_path_buf())])
}

/// Renames every pending temporary into place, under the lock (a signal waits for all or none).
fn commit(pending: Vec<(PathBuf, PathBuf)>) -> Result<()> {
    let mut live = live();
    if INTERRUPTED.load(Ordering::SeqCst) {
        drop(live);
        pending.iter().for_each(|(t, _)| discard(t));
        return Err(Error::Interrupted);
    }
    // Outputs computed from a file cut short under us are not results.
    if let Some(e) = crate::io::mapping::faulted_files() {
        drop(live);
        pending.iter().for_each(|(t, _)| discard(t));
        return Err(e);
    }
    for (n, (tmp, dest)) in pending.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, dest) {
            for (t, _) in &pending[n..] {
                let _ = std::fs::remove_file(t);
                live.retain(|p| p != t);
            }
            let msg = if n == 0 { String::new() } else { format!(" ({n} other output(s) of this run were already in place)") };
            return Err(Error::Format { path: dest.clone(), msg: format!("cannot move the finished file into place: {e}{msg}") });
        }
        live.retain(|p| p != tmp);
    }
    Ok(())
}

/// Drops the scope on every exit of [`staged`] (an error or a panic discards its temporaries).
struct Scope;

impl Drop for Scope {
    fn drop(&mut self) {
        if let Some(pending) = STAGED.with(|s| s.borrow_mut().pop()) {
            pending.iter().for_each(|(t, _)| discard(t));
        }
    }
}

/// Runs `f` with every [`write_atomic`] in it deferred: when `f` succeeds all outputs are moved
/// into place together; when it fails (or panics) none is, and the temporaries are removed.
/// Nested scopes join the outer one.
pub fn staged<T, E: From<Error>>(f: impl FnOnce() -> std::result::Result<T, E>) -> std::result::Result<T, E> {
    STAGED.with(|s| s.borrow_mut().push(Vec::new()));
    let scope = Scope;
    let result = f();
    let pending = STAGED.with(|s| s.borrow_mut().pop()).unwrap_or_default();
    std::mem::forget(scope);
    match result {
        Ok(v) => {
            let outer = STAGED.with(|s| match s.borrow_mut().last_mut() {
                Some(o) => {
                    o.extend(pending.iter().cloned());
                    true
                }
                None => false,
            });
            if !outer {
                commit(pending)?;
                COMMITTED.store(true, Ordering::SeqCst);
            }
            Ok(v)
        }
        Err(e) => {
            pending.iter().for_each(|(t, _)| discard(t));
            Err(e)
        }
    }
}

/// What [`stop_removing_temporaries`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stopped {
    /// Every output was already in place: the run is done.
    AllCommitted,
    /// This many unfinished output files were removed.
    Removed(usize),
}

/// Deletes every temporary alive, then calls `then(what, code)` (which ends the process: the command
/// line's signal handler exits there) while still holding the lock, so no writer creates or
/// renames a file after it. Outputs of a commit already under way are all in place or all
/// removed. The library never exits the process itself.
pub fn stop_removing_temporaries(code: i32, then: fn(Stopped, i32) -> !) -> ! {
    INTERRUPTED.store(true, Ordering::SeqCst);
    let mut live = live();
    if COMMITTED.load(Ordering::SeqCst) && live.is_empty() {
        then(Stopped::AllCommitted, code)
    }
    let n = live.len();
    for t in live.drain(..) {
        let _ = std::fs::remove_file(t);
    }
    then(Stopped::Removed(n), code)
}

/// Whether [`stop_removing_temporaries`] has begun (long loops stop early).
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}
