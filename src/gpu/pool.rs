//! Reusable device memory of passes: a pool of intermediate buffers, readback staging buffers,
//! and the recent passes' device objects for the next pass of the same structure.

use super::pass::{PassCacheStats, Prepared, Structure};
use super::textures::TextureUploads;
use super::Gpu;
use crate::error::{Error, Result};
use std::sync::{Arc, Mutex};

/// Passes whose device objects the cache keeps.
pub const PASS_CACHE_ENTRIES: usize = 4;

/// Intermediate bytes the cached passes may hold beyond the newest one.
pub const PASS_CACHE_BYTES: u64 = 64 << 20;

impl Gpu {
    /// A pooled buffer of at least `size` bytes for intermediates (returned by [`Gpu::recycle`]).
    pub(crate) fn take_buffer(&self, size: u64) -> Result<Arc<wgpu::Buffer>> {
        let size = size.max(16).next_multiple_of(256);
        if size > self.max_binding() {
            return Err(Error::Gpu(format!(
                "an intermediate of {size} bytes exceeds this adapter's max storage binding ({} bytes); run fewer sequences at once (generate --batch-size)",
                self.max_binding()
            )));
        }
        if let Some(b) = take_pooled(&self.pool, size) {
            return Ok(b);
        }
        let buf = self.allocate("an intermediate buffer", size, || {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("intermediate"),
                size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            })
        })?;
        Ok(Arc::new(buf))
    }

    /// A mappable readback buffer of at least `size` bytes, from the staging pool.
    pub(crate) fn take_staging(&self, size: u64) -> Result<Arc<wgpu::Buffer>> {
        let size = size.max(4).next_multiple_of(4);
        if let Some(b) = take_pooled(&self.staging, size) {
            return Ok(b);
        }
        let buf = self.allocate("a readback buffer", size, || {
            self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?;
        Ok(Arc::new(buf))
    }

    /// Gives an unmapped readback buffer back to the staging pool (a few are kept).
    pub(crate) fn give_staging(&self, buf: Arc<wgpu::Buffer>) {
        give_pooled(&self.staging, [buf], 4);
    }

    /// Gives intermediate buffers back to the pool.
    pub(crate) fn recycle(&self, bufs: impl IntoIterator<Item = Arc<wgpu::Buffer>>) {
        give_pooled(&self.pool, bufs, 64);
    }

    /// Drops every pooled intermediate buffer and the cached device objects of the last pass
    /// (which also hold on to the persistent buffers that pass bound).
    pub fn trim(&self) {
        self.forget_cached_pass();
        self.pool.lock().unwrap().clear();
        self.staging.lock().unwrap().clear();
    }

    /// Takes the cached device objects of a pass of `structure` out of the cache, if any
    /// (another thread's pass meanwhile prepares its own).
    pub(crate) fn take_prepared(&self, structure: &Structure) -> Option<Prepared> {
        // Uploads are over once passes run.
        *self.texture_upload.lock().unwrap() = TextureUploads::default();
        let mut cache = self.prepared.lock().unwrap();
        let i = cache.iter().position(|p| p.structure() == structure)?;
        Some(cache.remove(i))
    }

    /// Caches a pass's device objects for the next pass of its structure. The cache keeps the
    /// most recent passes (a decode step and a prefill, or several contexts' steps, alternate
    /// without preparing again), at most [`PASS_CACHE_ENTRIES`] and, beyond the newest,
    /// [`PASS_CACHE_BYTES`] of intermediates; older passes give their intermediates back to the pool.
    pub(crate) fn keep_prepared(&self, p: Prepared) {
        let mut evicted = Vec::new();
        {
            let mut cache = self.prepared.lock().unwrap();
            cache.push(p);
            while cache.len() > 1 && (cache.len() > PASS_CACHE_ENTRIES || cache.iter().map(Prepared::slot_bytes).sum::<u64>() > PASS_CACHE_BYTES) {
                evicted.push(cache.remove(0));
            }
        }
        for old in evicted {
            self.retire(Some(old));
        }
    }

    /// Gives a no longer cached pass's intermediates back to the pool; the rest is dropped.
    pub(crate) fn retire(&self, old: Option<Prepared>) {
        if let Some(old) = old {
            self.recycle(old.slots);
        }
    }

    /// Drops every cached pass's device objects (their intermediates go back to the pool, and
    /// the persistent buffers they bound are let go).
    pub fn forget_cached_pass(&self) {
        let all: Vec<Prepared> = std::mem::take(&mut *self.prepared.lock().unwrap());
        for p in all {
            self.retire(Some(p));
        }
    }

    /// Whether any pass's device objects are cached (and with them the buffers it bound).
    pub fn has_cached_pass(&self) -> bool {
        !self.prepared.lock().unwrap().is_empty()
    }

    pub(crate) fn count_pass(&self, reused: bool) {
        let mut s = self.pass_stats.lock().unwrap();
        if reused {
            s.reused += 1;
        } else {
            s.prepared += 1;
        }
    }

    /// How many passes reused the previous pass's device objects, and how many prepared their own.
    pub fn pass_cache_stats(&self) -> PassCacheStats {
        *self.pass_stats.lock().unwrap()
    }
}

/// The smallest pooled buffer of `size` to `2 * size` bytes, taken out of `pool`.
fn take_pooled(pool: &Mutex<Vec<Arc<wgpu::Buffer>>>, size: u64) -> Option<Arc<wgpu::Buffer>> {
    let mut pool = pool.lock().unwrap();
    let best = pool
        .iter()
        .enumerate()
        .filter(|(_, b)| b.size() >= size && b.size() <= size * 2)
        .min_by_key(|(_, b)| b.size())
        .map(|(i, _)| i)?;
    Some(pool.swap_remove(best))
}

/// Puts buffers back into `pool`, keeping at most `cap` (the oldest go first) so that a one-off
/// large pass does not pin memory forever.
fn give_pooled(pool: &Mutex<Vec<Arc<wgpu::Buffer>>>, bufs: impl IntoIterator<Item = Arc<wgpu::Buffer>>, cap: usize) {
    let mut pool = pool.lock().unwrap();
    pool.extend(bufs);
    let excess = pool.len().saturating_sub(cap);
    pool.drain(..excess);
}
