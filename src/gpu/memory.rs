//! Device memory failures and device loss as errors. wgpu reports an allocation that fails, and
//! a lost device, through error scopes and callbacks whose default is a panic: every allocation
//! runs inside an out-of-memory scope ([`Gpu::allocate`]), anything else uncaptured is kept
//! instead of panicking, and every submission checks for both ([`Gpu::check_health`]).

use super::Gpu;
use crate::error::{Error, Result};
use std::sync::{Arc, Mutex};

/// What went wrong on the device outside an error scope: the first uncaptured error, and the
/// device-lost reason.
#[derive(Default, Debug)]
pub(crate) struct Faults {
    uncaptured: Option<String>,
    lost: Option<String>,
}

/// Installs the handlers that record into `faults` (instead of wgpu's default panic).
pub(crate) fn watch(device: &wgpu::Device) -> Arc<Mutex<Faults>> {
    let faults = Arc::new(Mutex::new(Faults::default()));
    let f = faults.clone();
    device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
        let mut f = f.lock().unwrap_or_else(|p| p.into_inner());
        f.uncaptured.get_or_insert_with(|| e.to_string());
    }));
    let f = faults.clone();
    device.set_device_lost_callback(move |reason, msg| {
        let mut f = f.lock().unwrap_or_else(|p| p.into_inner());
        f.lost.get_or_insert(if msg.is_empty() { format!("{reason:?}") } else { format!("{reason:?}: {msg}") });
    });
    faults
}

/// The number after `key` in a `/proc` file's line starting with it.
fn proc_value(file: &str, key: &str, field: usize) -> Option<u64> {
    let s = std::fs::read_to_string(file).ok()?;
    s.lines().find(|l| l.starts_with(key))?[key.len()..].split_whitespace().nth(field)?.parse().ok()
}

/// Memory this process can still allocate on the host: free memory (`MemAvailable`), less where
/// an address-space limit (`ulimit -v`) leaves less. None where the system does not say (not
/// Linux).
pub fn host_available() -> Option<u64> {
    let free = proc_value("/proc/meminfo", "MemAvailable:", 0)? * 1024;
    let limit = proc_value("/proc/self/limits", "Max address space", 0);
    let used = proc_value("/proc/self/status", "VmSize:", 0).map(|kb| kb * 1024);
    Some(match (limit, used) {
        (Some(l), Some(u)) => free.min(l.saturating_sub(u)),
        _ => free,
    })
}

impl Gpu {
    /// Memory the device can still give, where it can be known: free host memory for CPU devices
    /// (lavapipe allocates there); None for GPUs (wgpu does not report a budget).
    pub fn available_memory(&self) -> Option<u64> {
        (self.info.device_type == wgpu::DeviceType::Cpu).then(host_available).flatten()
    }

    /// Runs `create`, one allocation of `bytes` for `what`, inside an out-of-memory error scope:
    /// a failed allocation is [`Error::OutOfMemory`], not a panic nor an invalid object.
    /// CPU devices (whose drivers allocate host memory without a limit of their own, so the
    /// system's OOM killer would answer) are refused up front what the host cannot give.
    pub(crate) fn allocate<T>(&self, what: &str, bytes: u64, create: impl FnOnce() -> T) -> Result<T> {
        self.check_health()?;
        if let Some(free) = (bytes >= 1 << 20).then(|| self.available_memory()).flatten().filter(|&free| bytes > free) {
            return Err(Error::OutOfMemory { what: what.to_string(), needed: bytes, available: Some(free) });
        }
        // Both kinds in scopes of our own: on an application's device nothing of ours reaches
        // its handler, and nothing of its own is taken for ours.
        let invalid = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let made = create();
        let out_of_memory = pollster::block_on(oom.pop()).is_some();
        if let Some(e) = pollster::block_on(invalid.pop()) {
            return Err(Error::Gpu(format!("allocating {what}: {e}")));
        }
        if out_of_memory {
            return Err(Error::OutOfMemory { what: what.to_string(), needed: bytes, available: self.available_memory() });
        }
        Ok(made)
    }

    /// A failed wait as an error: a submission that did not succeed although its validation scope
    /// passed means the device is lost ([`Error::DeviceLost`]; on an application's device, where
    /// no device-lost callback of ours says so, this is how it shows).
    pub(crate) fn poll_error(&self, e: wgpu::PollError) -> Error {
        if let Err(lost) = self.explain_failure() {
            return lost;
        }
        match e {
            wgpu::PollError::WrongSubmissionIndex(..) => Error::DeviceLost(format!("a submission failed ({e})")),
            e => Error::Gpu(format!("poll: {e}")),
        }
    }

    /// Fails if the device was lost ([`Error::DeviceLost`]) or reported an error no scope caught.
    pub fn check_health(&self) -> Result<()> {
        self.faults_now()
    }

    /// [`Gpu::check_health`] after a poll, which delivers a pending device-lost callback: for
    /// explaining an error the device just returned.
    pub(crate) fn explain_failure(&self) -> Result<()> {
        let _ = self.device.poll(wgpu::PollType::Poll);
        self.faults_now()
    }

    fn faults_now(&self) -> Result<()> {
        let f = self.faults.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(m) = &f.lost {
            return Err(Error::DeviceLost(m.clone()));
        }
        if let Some(m) = &f.uncaptured {
            return Err(Error::Gpu(m.clone()));
        }
        Ok(())
    }
}
