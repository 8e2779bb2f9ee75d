//! The weights loader every model uses: a safetensors file read into owned, named tensors.
//!
//! Tensors are kept as raw little-endian bytes with their stored dtype ([`StoredTensor`]), so a
//! file can be inspected, validated and re-written without losing precision, and converted to
//! f32 [`Tensor`]s only when a model asks for one.

use crate::error::{Error, Result};
use crate::io::mapping::Mapping;
use crate::io::write_atomic;
use crate::tensor::Tensor;
use safetensors::tensor::{Dtype as StDtype, SafeTensors, View};
use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

/// Element types the engine stores. Other safetensors dtypes are converted on load where that
/// is lossless for our use (bool/u8 masks → f32, f64 → f32) or refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DType {
    F32,
    F16,
    BF16,
    I32,
    I64,
}

impl DType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F16 | DType::BF16 => 2,
            DType::F32 | DType::I32 => 4,
            DType::I64 => 8,
        }
    }
    /// True for the floating-point types (weights).
    pub fn is_float(self) -> bool {
        matches!(self, DType::F32 | DType::F16 | DType::BF16)
    }
    /// The safetensors spelling ("F32", "F16", ...).
    pub fn name(self) -> &'static str {
        match self {
            DType::F32 => "F32",
            DType::F16 => "F16",
            DType::BF16 => "BF16",
            DType::I32 => "I32",
            DType::I64 => "I64",
        }
    }
    fn to_st(self) -> StDtype {
        match self {
            DType::F32 => StDtype::F32,
            DType::F16 => StDtype::F16,
            DType::BF16 => StDtype::BF16,
            DType::I32 => StDtype::I32,
            DType::I64 => StDtype::I64,
        }
    }
}

impl std::fmt::Display for DType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One tensor as stored: dtype, shape and row-major little-endian bytes.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredTensor {
    pub dtype: DType,
    pub shape: Vec<usize>,
    pub bytes: TensorBytes,
}

/// A tensor's bytes: its own, or a range of a mapped weights file (no copy at load).
#[derive(Clone)]
pub enum TensorBytes {
    /// Bytes in memory.
    Owned(Vec<u8>),
    /// `len` bytes at `start` of a read-only file mapping shared by the file's tensors.
    Mapped { map: std::sync::Arc<Mapping>, start: usize, len: usize },
}

impl TensorBytes {
    /// Lets this process's copy of mapped bytes go once they have been read (see
    /// [`Mapping::release`]); owned bytes stay.
    pub fn release(&self) {
        if let TensorBytes::Mapped { map, start, len } = self {
            map.release(*start, *len);
        }
    }
}

impl std::ops::Deref for TensorBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            TensorBytes::Owned(v) => v,
            TensorBytes::Mapped { map, start, len } => &map.bytes()[*start..*start + *len],
        }
    }
}

impl From<Vec<u8>> for TensorBytes {
    fn from(v: Vec<u8>) -> Self {
        TensorBytes::Owned(v)
    }
}

impl PartialEq for TensorBytes {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl PartialEq<Vec<u8>> for TensorBytes {
    fn eq(&self, other: &Vec<u8>) -> bool {
        **self == other[..]
    }
}

impl std::fmt::Debug for TensorBytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let how = if matches!(self, TensorBytes::Mapped { .. }) { "mapped" } else { "owned" };
        write!(f, "{} bytes ({how})", self.len())
    }
}

impl StoredTensor {
    /// Number of elements (product of the shape; 1 for a scalar).
    pub fn numel(&self) -> usize {
        self.shape.iter().product()
    }

    /// The values as f32. Float types convert exactly (f16/bf16 widen); integers are cast.
    pub fn to_f32(&self) -> Vec<f32> {
        let b = &self.bytes;
        match self.dtype {
            DType::F32 => {
                #[cfg(target_endian = "little")]
                if let Ok(v) = bytemuck::try_cast_slice::<u8, f32>(b) {
                    return v.to_vec();
                }
                b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
            }
            DType::F16 => {
                #[cfg(target_endian = "little")]
                if let Ok(v) = bytemuck::try_cast_slice::<u8, half::f16>(b) {
                    // Vectorised (F16C) where the CPU has it: weights are most of a model load.
                    use half::slice::HalfFloatSliceExt;
                    let mut out = vec![0f32; v.len()];
                    v.convert_to_f32_slice(&mut out);
                    return out;
                }
                b.chunks_exact(2).map(|c| half::f16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f32()).collect()
            }
            DType::BF16 => b
                .chunks_exact(2)
                .map(|c| half::bf16::from_bits(u16::from_le_bytes([c[0], c[1]])).to_f32())
                .collect(),
            DType::I32 => b
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]) as f32)
                .collect(),
            DType::I64 => b
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().expect("chunk of 8")) as f32)
                .collect(),
        }
    }

    /// An f32 tensor from values. Panics if `values` does not fit `shape` (a programming error).
    pub fn from_f32(shape: &[usize], values: &[f32]) -> Self {
        assert_eq!(
            shape.iter().product::<usize>(),
            values.len(),
            "values do not fit shape {shape:?}"
        );
        #[cfg(target_endian = "little")]
        let bytes = bytemuck::cast_slice(values).to_vec();
        #[cfg(not(target_endian = "little"))]
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        StoredTensor { dtype: DType::F32, shape: shape.to_vec(), bytes: bytes.into() }
    }

    /// An f16 tensor from f32 values, rounded to nearest-even f16.
    pub fn from_f16(shape: &[usize], values: &[f32]) -> Self {
        assert_eq!(
            shape.iter().product::<usize>(),
            values.len(),
            "values do not fit shape {shape:?}"
        );
        #[cfg(target_endian = "little")]
        let bytes = {
            use half::slice::HalfFloatSliceExt;
            let mut h = vec![half::f16::ZERO; values.len()];
            h.convert_from_f32_slice(values);
            bytemuck::cast_slice(&h).to_vec()
        };
        #[cfg(not(target_endian = "little"))]
        let bytes: Vec<u8> = values.iter().flat_map(|v| half::f16::from_f32(*v).to_bits().to_le_bytes()).collect();
        StoredTensor { dtype: DType::F16, shape: shape.to_vec(), bytes: bytes.into() }
    }

    /// An i32 tensor from values.
    pub fn from_i32(shape: &[usize], values: &[i32]) -> Self {
        assert_eq!(
            shape.iter().product::<usize>(),
            values.len(),
            "values do not fit shape {shape:?}"
        );
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        StoredTensor { dtype: DType::I32, shape: shape.to_vec(), bytes: bytes.into() }
    }

    /// The values as i32 (from i32, or from i64 when every value fits), else `None`.
    pub fn to_i32(&self) -> Option<Vec<i32>> {
        match self.dtype {
            DType::I32 => Some(
                self.bytes
                    .chunks_exact(4)
                    .map(|c| i32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            ),
            DType::I64 => self
                .bytes
                .chunks_exact(8)
                .map(|c| i32::try_from(i64::from_le_bytes(c.try_into().expect("chunk of 8"))).ok())
                .collect(),
            _ => None,
        }
    }
}

// Lets the safetensors crate serialise our tensors without copying them.
impl View for &StoredTensor {
    fn dtype(&self) -> StDtype {
        self.dtype.to_st()
    }
    fn shape(&self) -> &[usize] {
        &self.shape
    }
    fn data(&self) -> Cow<'_, [u8]> {
        Cow::Borrowed(&self.bytes[..])
    }
    fn data_len(&self) -> usize {
        self.bytes.len()
    }
}

/// All tensors and the string metadata of one weights file.
#[derive(Clone, Debug, Default)]
pub struct WeightStore {
    /// The file the tensors came from (used in error messages).
    pub path: PathBuf,
    pub tensors: BTreeMap<String, StoredTensor>,
    pub metadata: BTreeMap<String, String>,
}

/// Why `bytes` did not parse as safetensors, recognising the files people give by mistake (a
/// checkpoint is not a bundle; anything else is a damaged file).
fn not_safetensors(path: &Path, bytes: &[u8], e: impl std::fmt::Display) -> Error {
    // torch.save's zip archive, or a legacy pickle (protocol 2+).
    if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(&[0x80, 0x02]) {
        return Error::NotABundle {
            path: path.into(),
            msg: "it is a PyTorch checkpoint (.pth), not safetensors: convert it with `attt2m convert` (see README, \"With the released weights\")".into(),
        };
    }
    let kind = if bytes.starts_with(b"\x93NUMPY") {
        Some("a NumPy `.npy` array")
    } else if bytes.starts_with(&[0x1f, 0x8b]) {
        Some("a gzip archive")
    } else if bytes.get(257..262) == Some(b"ustar") {
        Some("a tar archive")
    } else if bytes.len() >= 8 && std::str::from_utf8(&bytes[..bytes.len().min(512)]).is_ok_and(|t| t.chars().all(|c| !c.is_control() || c.is_whitespace())) {
        Some("a text file")
    } else {
        None
    };
    match kind {
        // The crate's own words ("header too large") describe bytes read as a length.
        Some(k) => Error::format(path, format!("not a safetensors file: it looks like {k} (starts with {:?})", String::from_utf8_lossy(&bytes[..bytes.len().min(16)]))),
        None if bytes.len() < 8 => Error::format(path, format!("not a safetensors file: {} bytes, shorter than the 8-byte header length", bytes.len())),
        None => Error::format(path, format!("not a valid safetensors file: {e}")),
    }
}

impl WeightStore {
    /// Reads a safetensors file. A bad header or offsets that do not match the data give
    /// [`Error::Format`] naming the file. The file is memory-mapped: its tensors are views of the
    /// mapping, so a file rewritten meanwhile changes what is read, and one truncated meanwhile
    /// reads zeros past the cut and fails [`WeightStore::check_intact`] (on Linux; elsewhere the
    /// process ends with SIGBUS).
    pub fn open(path: &Path) -> Result<Self> {
        let file = crate::io::open_file(path)?;
        let len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        if len == 0 {
            return Self::from_bytes(path, &[]);
        }
        // Mapped rather than read: the tensors are ranges of the mapping, and a weight is read
        // straight from the page cache when it is packed for the device (a read would first
        // copy the whole file into fresh memory). A truncation meanwhile is caught (see
        // `io::mapping`) and fails [`WeightStore::check_intact`].
        let map = std::sync::Arc::new(Mapping::open(&file, path)?);
        Self::parse(path, map.bytes(), Some(&map))
    }

    /// Parses safetensors bytes; `path_for_errors` is only used in messages.
    pub fn from_bytes(path_for_errors: &Path, bytes: &[u8]) -> Result<Self> {
        Self::parse(path_for_errors, bytes, None)
    }

    /// Parses `bytes`; with `map` (the mapping `bytes` is), tensors refer to it instead of
    /// copying their data.
    fn parse(path_for_errors: &Path, bytes: &[u8], map: Option<&std::sync::Arc<Mapping>>) -> Result<Self> {
        let path = path_for_errors.to_path_buf();
        // The crate checks the header length, JSON, contiguous offsets, shape×dtype sizes
        // (with overflow checks) and that the data ends exactly where the header says.
        let st = SafeTensors::deserialize(bytes).map_err(|e| not_safetensors(&path, bytes, e))?;
        let (_, meta) = SafeTensors::read_metadata(bytes)
            .map_err(|e| Error::format(&path, format!("not a valid safetensors file: {e}")))?;
        let metadata: BTreeMap<String, String> =
            meta.metadata().clone().unwrap_or_default().into_iter().collect();
        let mut tensors = BTreeMap::new();
        for (name, view) in st.iter() {
            let data = view.data();
            let keep = || match map {
                Some(m) => TensorBytes::Mapped { map: m.clone(), start: data.as_ptr() as usize - m.bytes().as_ptr() as usize, len: data.len() },
                None => data.to_vec().into(),
            };
            let t = stored_from_view(view.dtype(), view.shape(), data, keep)
                .map_err(|msg| Error::format(&path, format!("tensor `{name}`: {msg}")))?;
            tensors.insert(name.to_string(), t);
        }
        Ok(WeightStore { path, tensors, metadata })
    }

    /// A store built in memory (synthetic weights, conversions).
    pub fn from_parts(
        path: impl Into<PathBuf>,
        tensors: BTreeMap<String, StoredTensor>,
        metadata: BTreeMap<String, String>,
    ) -> Self {
        WeightStore { path: path.into(), tensors, metadata }
    }

    /// True if the store holds a tensor called `name`.
    pub fn contains(&self, name: &str) -> bool {
        self.tensors.contains_key(name)
    }

    /// The shape of `name`, if present.
    pub fn shape(&self, name: &str) -> Option<&[usize]> {
        self.tensors.get(name).map(|t| t.shape.as_slice())
    }

    /// The stored tensor `name`, or a format error naming it and the file.
    pub fn get(&self, name: &str) -> Result<&StoredTensor> {
        self.tensors
            .get(name)
            .ok_or_else(|| Error::format(&self.path, format!("missing tensor `{name}`")))
    }

    /// Tensor `name` as f32 (f16/bf16 widen exactly). Integer tensors are refused: they are
    /// ids or counts, never weights.
    pub fn f32(&self, name: &str) -> Result<Tensor> {
        let t = self.get(name)?;
        if !t.dtype.is_float() {
            return Err(Error::Shape {
                name: name.into(),
                expected: "a float tensor (F32/F16/BF16)".into(),
                got: t.dtype.to_string(),
            });
        }
        let values = t.to_f32();
        // Loaded once: the mapped pages need not stay (the load's peak memory is then the
        // device's copy and one tensor, not the file too).
        t.bytes.release();
        if !report_read(t.bytes.len() as u64) {
            return Err(Error::Cancelled);
        }
        Tensor::new(t.shape.clone(), values)
    }

    /// Tensor `name` as f32, checking its shape; the error names the tensor and both shapes.
    pub fn f32_shaped(&self, name: &str, expected: &[usize]) -> Result<Tensor> {
        let t = self.get(name)?;
        if t.shape != expected {
            return Err(Error::Shape {
                name: name.into(),
                expected: format!("shape {expected:?}"),
                got: format!("shape {:?} (in {})", t.shape, self.path.display()),
            });
        }
        self.f32(name)
    }

    /// Integer tensor `name` (stored as i32, or i64 with every value in i32 range).
    pub fn i32s(&self, name: &str) -> Result<(Vec<usize>, Vec<i32>)> {
        let t = self.get(name)?;
        let v = t.to_i32().ok_or_else(|| Error::Shape {
            name: name.into(),
            expected: "an I32 tensor (or I64 within i32 range)".into(),
            got: t.dtype.to_string(),
        })?;
        Ok((t.shape.clone(), v))
    }

    /// Metadata value `key` as an integer. Values are strings such as `"16"`; a JSON-quoted
    /// `"\"16\""` is accepted too.
    pub fn meta_usize(&self, key: &str) -> Option<usize> {
        let v = self.metadata.get(key)?.trim();
        v.trim_matches('"').trim().parse().ok()
    }

    /// The tensors whose names start with `prefix`, with the prefix stripped (one component of
    /// a bundle). Metadata is copied whole; the path stays the same for error messages.
    pub fn sub(&self, prefix: &str) -> WeightStore {
        let tensors = self
            .tensors
            .iter()
            .filter_map(|(k, v)| k.strip_prefix(prefix).map(|s| (s.to_string(), v.clone())))
            .collect();
        WeightStore { path: self.path.clone(), tensors, metadata: self.metadata.clone() }
    }

    /// Fails if the file these tensors are mapped from was truncated since it was opened (the
    /// bytes past the cut read as zeros).
    pub fn check_intact(&self) -> Result<()> {
        let mut seen: Vec<*const Mapping> = Vec::new();
        for t in self.tensors.values() {
            if let TensorBytes::Mapped { map, .. } = &t.bytes {
                if !seen.contains(&std::sync::Arc::as_ptr(map)) {
                    map.check()?;
                    seen.push(std::sync::Arc::as_ptr(map));
                }
            }
        }
        Ok(())
    }

    /// Total bytes of tensor data.
    pub fn nbytes(&self) -> usize {
        self.tensors.values().map(|t| t.bytes.len()).sum()
    }
}

/// Converts one safetensors view into an owned tensor, mapping the dtypes we do not keep.
fn stored_from_view(
    dtype: StDtype,
    shape: &[usize],
    data: &[u8],
    bytes: impl FnOnce() -> TensorBytes,
) -> std::result::Result<StoredTensor, String> {
    let shape = shape.to_vec();
    let keep = |d: DType| StoredTensor { dtype: d, shape: shape.clone(), bytes: bytes() };
    Ok(match dtype {
        StDtype::F32 => keep(DType::F32),
        StDtype::F16 => keep(DType::F16),
        StDtype::BF16 => keep(DType::BF16),
        StDtype::I32 => keep(DType::I32),
        StDtype::I64 => keep(DType::I64),
        // Masks saved as bool/u8: the engine only ever uses them as 0/1 floats.
        StDtype::BOOL | StDtype::U8 => {
            let v: Vec<f32> = data.iter().map(|&b| if b != 0 { 1.0 } else { 0.0 }).collect();
            StoredTensor::from_f32(&shape, &v)
        }
        // f64 weights narrow to f32 (the engine computes in f32 anyway).
        StDtype::F64 => {
            let v: Vec<f32> = data
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8")) as f32)
                .collect();
            StoredTensor::from_f32(&shape, &v)
        }
        other => {
            return Err(format!(
                "unsupported dtype {other:?} (supported: F32, F16, BF16, I32, I64, F64, BOOL, U8)"
            ))
        }
    })
}

/// Serialises tensors and metadata to safetensors bytes (names sorted, 8-byte aligned header).
pub fn safetensors_bytes(
    path_for_errors: &Path,
    tensors: &BTreeMap<String, StoredTensor>,
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    for (name, t) in tensors {
        if t.bytes.len() != t.numel() * t.dtype.size() {
            return Err(Error::Shape {
                name: name.clone(),
                expected: format!(
                    "{} bytes for {:?} {}",
                    t.numel() * t.dtype.size(),
                    t.shape,
                    t.dtype
                ),
                got: format!("{} bytes", t.bytes.len()),
            });
        }
    }
    let meta: Option<HashMap<String, String>> =
        if metadata.is_empty() { None } else { Some(metadata.clone().into_iter().collect()) };
    safetensors::tensor::serialize(tensors.iter().map(|(k, v)| (k.as_str(), v)), meta)
        .map_err(|e| Error::format(path_for_errors, format!("cannot serialise safetensors: {e}")))
}

/// What [`watching_reads`] calls with the bytes of each tensor read; `false` cancels.
pub type ReadWatch<'a> = dyn FnMut(u64) -> bool + 'a;

thread_local! {
    /// The watch of the [`watching_reads`] running on this thread, if any.
    static READ_WATCH: std::cell::Cell<Option<*mut ReadWatch<'static>>> = const { std::cell::Cell::new(None) };
}

/// Runs `body` with `watch` told the bytes of every tensor this thread reads as f32
/// ([`WeightStore::f32`]: what a model load reads); when it returns `false`, that read and every
/// later one fails with [`Error::Cancelled`]. For progress and cancel of a load.
pub fn watching_reads<R>(watch: &mut ReadWatch<'_>, body: impl FnOnce() -> R) -> R {
    struct Clear(Option<*mut ReadWatch<'static>>);
    impl Drop for Clear {
        fn drop(&mut self) {
            READ_WATCH.with(|w| w.set(self.0));
        }
    }
    // SAFETY: the pointer is only dereferenced on this thread while `body` runs (the guard
    // restores the previous one on return or unwind), and `watch` outlives `body`.
    let erased: *mut ReadWatch<'static> = unsafe { std::mem::transmute::<*mut ReadWatch<'_>, *mut ReadWatch<'static>>(watch as *mut ReadWatch<'_>) };
    let _clear = Clear(READ_WATCH.with(|w| w.replace(Some(erased))));
    body()
}

/// Tells this thread's read watch, if any, of `bytes` read; whether to go on.
fn report_read(bytes: u64) -> bool {
    match READ_WATCH.with(|w| w.get()) {
        // SAFETY: set by `watching_reads`, whose `watch` is alive while its body runs.
        Some(p) => unsafe { (*p)(bytes) },
        None => true,
    }
}

/// Writes a safetensors file atomically (temporary file, then rename).
pub fn write_safetensors(
    path: &Path,
    tensors: &BTreeMap<String, StoredTensor>,
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let bytes = safetensors_bytes(path, tensors, metadata)?;
    write_atomic(path, &bytes)
}

/// Writes f32 tensors (e.g. `embed-text` outputs) as an f32 safetensors file.
pub fn save_f32_tensors(
    path: &Path,
    tensors: &[(&str, &Tensor)],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let map = tensors
        .iter()
        .map(|(name, t)| Ok((name.to_string(), checked_f32(name, &t.shape, &t.data)?)))
        .collect::<Result<BTreeMap<_, _>>>()?;
    write_safetensors(path, &map, metadata)
}

/// Writes i32 tensors (e.g. token ids), each given as `(name, shape, values)`.
pub fn save_i32_tensors(
    path: &Path,
    tensors: &[(&str, &[usize], &[i32])],
    metadata: &BTreeMap<String, String>,
) -> Result<()> {
    let mut map = BTreeMap::new();
    for (name, shape, values) in tensors {
        if shape.iter().product::<usize>() != values.len() {
            return Err(Error::Shape {
                name: name.to_string(),
                expected: format!("{} values for shape {shape:?}", shape.iter().product::<usize>()),
                got: format!("{} values", values.len()),
            });
        }
        map.insert(name.to_string(), StoredTensor::from_i32(shape, values));
    }
    write_safetensors(path, &map, metadata)
}

fn checked_f32(name: &str, shape: &[usize], data: &[f32]) -> Result<StoredTensor> {
    if shape.iter().product::<usize>() != data.len() {
        return Err(Error::Shape {
            name: name.into(),
            expected: format!("{} values for shape {shape:?}", shape.iter().product::<usize>()),
            got: format!("{} values", data.len()),
        });
    }
    Ok(StoredTensor::from_f32(shape, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Resident kB of this process's mappings of `path` (`/proc/self/smaps`).
    fn mapped_kb(path: &Path) -> u64 {
        let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
        let (mut inside, mut kb) = (false, 0);
        for l in smaps.lines() {
            if l.contains(" r") && l.contains('-') && l.split_whitespace().count() >= 5 {
                inside = l.ends_with(path.to_str().unwrap());
            } else if inside && l.starts_with("Rss:") {
                kb += l.split_whitespace().nth(1).unwrap().parse::<u64>().unwrap();
            }
        }
        kb
    }

    /// A load holds the pages of the tensor it reads, not the file's: reading every tensor of a
    /// 96 MB file (odd sizes, out of file order) leaves a few MB mapped, not 96 (what made an open
    /// peak at 1.8x its steady memory).
    #[test]
    fn reading_every_tensor_leaves_the_file_unmapped() {
        let dir = std::env::temp_dir().join(format!("attt2m-release-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("big.safetensors");
        let mut tensors = BTreeMap::new();
        for i in 0..24 {
            let n = (1 << 20) + 4099 * i;
            tensors.insert(format!("t{i:02}"), StoredTensor::from_f32(&[n], &vec![i as f32; n]));
        }
        write_safetensors(&path, &tensors, &BTreeMap::new()).unwrap();
        let store = WeightStore::open(&path).unwrap();
        for i in (0..24).rev().step_by(2).chain((0..24).step_by(2)) {
            assert_eq!(store.f32(&format!("t{i:02}")).unwrap().data[7], i as f32);
        }
        let kb = mapped_kb(&path);
        assert!(kb < 8 << 10, "{kb} kB of the 96 MB file still mapped after the load");
        drop(store);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn f16_and_f32_conversions_match_the_scalar_ones() {
        let values: Vec<f32> = vec![0.0, -0.0, 1.0, -2.5, 65504.0, 1e-7, 3.0e-5, -1e9, 0.1, 1.0 / 3.0];
        let h = StoredTensor::from_f16(&[values.len()], &values);
        let scalar: Vec<u8> = values.iter().flat_map(|v| half::f16::from_f32(*v).to_bits().to_le_bytes()).collect();
        assert_eq!(h.bytes, scalar);
        let back: Vec<f32> = values.iter().map(|v| half::f16::from_f32(*v).to_f32()).collect();
        assert_eq!(h.to_f32(), back);
        let f = StoredTensor::from_f32(&[values.len()], &values);
        assert_eq!(f.bytes, values.iter().flat_map(|v| v.to_le_bytes()).collect::<Vec<u8>>());
        assert_eq!(f.to_f32(), values);
    }

    #[test]
    fn round_trip_in_memory() {
        let mut t = BTreeMap::new();
        t.insert("a".to_string(), StoredTensor::from_f32(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
        t.insert("b".to_string(), StoredTensor::from_f16(&[2], &[0.5, 1.0 / 3.0]));
        t.insert("c".to_string(), StoredTensor::from_i32(&[1], &[7]));
        let mut m = BTreeMap::new();
        m.insert("n_head".to_string(), "16".to_string());
        let bytes = safetensors_bytes(Path::new("mem"), &t, &m).unwrap();
        let s = WeightStore::from_bytes(Path::new("mem"), &bytes).unwrap();
        assert_eq!(s.tensors, t);
        assert_eq!(s.meta_usize("n_head"), Some(16));
        assert_eq!(s.f32("b").unwrap().data[0], 0.5);
        assert_eq!(s.i32s("c").unwrap(), (vec![1], vec![7]));
        assert!(s.f32("c").is_err());
        let e = s.f32_shaped("a", &[3, 2]).unwrap_err().to_string();
        assert!(e.contains("`a`") && e.contains("[3, 2]") && e.contains("[2, 3]"), "{e}");
    }

    #[test]
    fn opened_files_are_mapped_not_copied() {
        let mut t = BTreeMap::new();
        t.insert("a".to_string(), StoredTensor::from_f32(&[2, 3], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]));
        t.insert("b".to_string(), StoredTensor::from_f16(&[3], &[0.5, 1.0 / 3.0, -2.0]));
        let path = std::env::temp_dir().join(format!("attt2m-mapped-{}.safetensors", std::process::id()));
        write_safetensors(&path, &t, &BTreeMap::new()).unwrap();
        let s = WeightStore::open(&path).unwrap();
        assert_eq!(s.tensors, t);
        assert!(s.tensors.values().all(|v| matches!(v.bytes, TensorBytes::Mapped { .. })));
        assert_eq!(s.f32("b").unwrap().data, vec![0.5, half::f16::from_f32(1.0 / 3.0).to_f32(), -2.0]);
        drop(s);
        // A tensor outlives its store: it holds the mapping.
        let a = WeightStore::open(&path).unwrap().tensors.remove("a").unwrap();
        assert_eq!(a.to_f32(), vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        std::fs::remove_file(&path).unwrap();
    }
}
