//! PyTorch `.pth` checkpoints (`torch.save`, zip format of torch ≥ 1.6) read without Python.
//!
//! Layout of such an archive: `<archive>/data.pkl` (the pickled object, see [`crate::io::pickle`]),
//! `<archive>/data/<key>` (one raw little-endian storage per key), `<archive>/version`,
//! `<archive>/byteorder`. A tensor is a view (offset, size, stride) of one storage; we copy each
//! into a contiguous [`StoredTensor`], exactly as `tensor.contiguous()` would.

use crate::error::{Error, Result};
use crate::io::pickle::{
    describe, unpickle, StorageDType, StorageRef, TensorRef, Unpickled, Value,
};
use crate::io::weights::{DType, StoredTensor};
use std::collections::{BTreeMap, HashMap};
use std::io::{Cursor, Read};
use std::path::Path;
use std::rc::Rc;

/// Deflate cannot expand more than ~1032×; a larger ratio means a forged size.
const MAX_DEFLATE_RATIO: u64 = 1100;

/// Reads the state_dict stored under `key` (e.g. `net` for the VQ-VAE, `trans` for the
/// transformer). With `None`, the root itself is used if it is a state_dict, else its only
/// entry holding one. A missing key gives an error listing the keys present.
pub fn load_checkpoint(path: &Path, key: Option<&str>) -> Result<BTreeMap<String, StoredTensor>> {
    let bytes = crate::io::read_file(path)?;
    load_checkpoint_bytes(path, &bytes, key)
}

/// [`load_checkpoint`] on bytes in memory; `path` is only used in messages.
pub fn load_checkpoint_bytes(
    path: &Path,
    bytes: &[u8],
    key: Option<&str>,
) -> Result<BTreeMap<String, StoredTensor>> {
    load_inner(path, bytes, key, false)
}

/// Like [`load_checkpoint`] with `Some(key)`, but falls back to the automatic choice when the
/// checkpoint has no such key (e.g. a bare `torch.save(state_dict)`).
pub fn load_checkpoint_preferring(
    path: &Path,
    key: &str,
) -> Result<BTreeMap<String, StoredTensor>> {
    let bytes = crate::io::read_file(path)?;
    load_checkpoint_bytes_preferring(path, &bytes, key)
}

/// [`load_checkpoint_preferring`] on bytes in memory.
pub fn load_checkpoint_bytes_preferring(
    path: &Path,
    bytes: &[u8],
    key: &str,
) -> Result<BTreeMap<String, StoredTensor>> {
    load_inner(path, bytes, Some(key), true)
}

fn load_inner(
    path: &Path,
    bytes: &[u8],
    key: Option<&str>,
    fallback: bool,
) -> Result<BTreeMap<String, StoredTensor>> {
    let fmt = |m: String| Error::format(path, m);
    if !bytes.starts_with(b"PK\x03\x04") {
        return Err(fmt(if bytes.first() == Some(&0x80) {
            "legacy (pre-1.6, non-zip) PyTorch serialization is not supported; re-save it with torch>=1.6".into()
        } else {
            "not a PyTorch zip checkpoint (no zip signature)".into()
        }));
    }
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| fmt(format!("not a valid zip archive (truncated or corrupt?): {e}")))?;
    let pkl_name = zip
        .file_names()
        .filter(|n| *n == "data.pkl" || (n.ends_with("/data.pkl") && n.matches('/').count() == 1))
        .min()
        .map(str::to_string)
        .ok_or_else(|| {
            fmt("zip archive has no `<archive>/data.pkl`: not a torch.save checkpoint".into())
        })?;
    let prefix = pkl_name.strip_suffix("data.pkl").expect("suffix").to_string();
    if zip
        .file_names()
        .any(|n| n == format!("{prefix}constants.pkl") || n.starts_with(&format!("{prefix}code/")))
    {
        return Err(fmt("this is a TorchScript archive (torch.jit.save), not a state_dict; load it in Python with jit=False and save its state_dict".into()));
    }
    if let Ok(order) = read_entry(&mut zip, &format!("{prefix}byteorder"), 16) {
        if order.trim_ascii() != b"little" {
            return Err(fmt(format!(
                "byteorder `{}` is not supported",
                String::from_utf8_lossy(&order)
            )));
        }
    }
    let pkl =
        read_entry(&mut zip, &pkl_name, crate::io::pickle::MAX_PICKLE_BYTES as u64).map_err(fmt)?;
    let u = unpickle(path, &pkl)?;
    let entries = select_state_dict(&u, key, fallback).map_err(fmt)?;

    // Bounded before allocation: the storages the state_dict names, as the pickle sizes them, must
    // fit the memory free (they are read, then copied out), before any is inflated (a few MB of
    // deflated zeros can claim gigabytes).
    let mut claimed: HashMap<&str, u64> = HashMap::new();
    for (_, ti) in &entries {
        let st = &u.tensors[*ti].storage;
        let bytes = (st.numel as u64).checked_mul(st.dtype.size() as u64).ok_or_else(|| fmt(format!("storage `{}`: size overflows", st.key)))?;
        claimed.insert(st.key.as_str(), bytes);
    }
    let total: u64 = claimed.values().fold(0u64, |a, &b| a.saturating_add(b));
    if let Some(free) = crate::gpu::host_available() {
        if total.saturating_mul(2) > free {
            let (key, largest) = claimed.iter().max_by_key(|(_, b)| **b).map(|(k, b)| (*k, *b)).unwrap_or(("?", 0));
            return Err(fmt(format!(
                "its storages claim {} MB (the largest, `{key}`, {} MB); reading and converting them needs twice that and {} MB of memory are free",
                total >> 20,
                largest >> 20,
                free >> 20
            )));
        }
    }
    let mut storages: HashMap<String, Rc<Vec<u8>>> = HashMap::new();
    let mut storage_bytes = 0usize;
    let mut out_bytes = 0usize;
    let mut out = BTreeMap::new();
    for (name, ti) in entries {
        let t = &u.tensors[ti];
        let data = match storages.get(&t.storage.key) {
            Some(d) => d.clone(),
            None => {
                let d = Rc::new(load_storage(&mut zip, &prefix, &t.storage).map_err(fmt)?);
                storage_bytes += d.len();
                storages.insert(t.storage.key.clone(), d.clone());
                d
            }
        };
        let st = contiguous(t, &data).map_err(|m| fmt(format!("tensor `{name}`: {m}")))?;
        out_bytes += st.bytes.len();
        // Views never exceed their storage, but many tensors may share one; bound the total so a
        // forged pickle cannot make us allocate far more than the archive holds.
        if out_bytes > storage_bytes.saturating_mul(4).saturating_add(1 << 20) {
            return Err(fmt("tensors reference far more data than the archive holds".into()));
        }
        out.insert(name, st);
    }
    Ok(out)
}

/// Picks the `(name, tensor index)` pairs of the requested state_dict.
fn select_state_dict(
    u: &Unpickled,
    key: Option<&str>,
    fallback: bool,
) -> std::result::Result<Vec<(String, usize)>, String> {
    let root = u
        .dict(&u.root)
        .ok_or_else(|| format!("checkpoint root is {}, not a dict", describe(&u.root)))?;
    let has = |k: &str| root.iter().any(|(kk, _)| matches!(kk, Value::Str(s) if &**s == k));
    let key = key.filter(|k| !fallback || has(k));
    let keys = || root.iter().map(|(k, _)| key_name(k)).collect::<Vec<_>>().join(", ");
    let value = match key {
        Some(k) => {
            let v = root
                .iter()
                .rev()
                .find(|(kk, _)| matches!(kk, Value::Str(s) if &**s == k))
                .map(|(_, v)| v)
                .ok_or_else(|| format!("checkpoint has no key `{k}`; keys present: {}", keys()))?;
            v.clone()
        }
        None if !root.is_empty() && root.iter().all(|(_, v)| matches!(v, Value::Tensor(_))) => {
            u.root.clone()
        }
        None => {
            let cands: Vec<&Value> = root
                .iter()
                .filter(|(_, v)| {
                    u.dict(v).is_some_and(|d| d.iter().any(|(_, x)| matches!(x, Value::Tensor(_))))
                })
                .map(|(_, v)| v)
                .collect();
            match cands.as_slice() {
                [one] => (*one).clone(),
                _ => {
                    return Err(format!(
                        "cannot tell which of its entries ({}) holds the state_dict: the official checkpoints keep it under `net` (VQ-VAE), `trans` (transformer), or are one",
                        keys()
                    ))
                }
            }
        }
    };
    let dict = u.dict(&value).ok_or_else(|| {
        format!("entry `{}` is {}, not a state_dict", key.unwrap_or("<root>"), describe(&value))
    })?;
    dict.iter()
        .map(|(k, v)| match (k, v) {
            (Value::Str(name), Value::Tensor(i)) => Ok((name.to_string(), *i)),
            (Value::Str(name), other) => {
                Err(format!("state_dict entry `{name}` is {}, not a tensor", describe(other)))
            }
            (other, _) => Err(format!("state_dict key is {}, not a string", describe(other))),
        })
        .collect()
}

fn key_name(v: &Value) -> String {
    match v {
        Value::Str(s) => format!("`{s}`"),
        other => describe(other),
    }
}

/// Reads a zip entry, refusing entries larger than `limit` or with a forged size.
fn read_entry<R: Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
    name: &str,
    limit: u64,
) -> std::result::Result<Vec<u8>, String> {
    let f = zip.by_name(name).map_err(|e| format!("archive entry `{name}`: {e}"))?;
    let size = f.size();
    if size > limit {
        return Err(format!("archive entry `{name}` claims {size} bytes (limit {limit})"));
    }
    if f.compression() != zip::CompressionMethod::Stored
        && size > f.compressed_size().saturating_mul(MAX_DEFLATE_RATIO)
    {
        return Err(format!("archive entry `{name}` claims an impossible compression ratio"));
    }
    let mut buf = Vec::new();
    // `take` bounds the read even if the entry holds more than its header says.
    f.take(size).read_to_end(&mut buf).map_err(|e| format!("archive entry `{name}`: {e}"))?;
    if buf.len() as u64 != size {
        return Err(format!("archive entry `{name}` is truncated ({} of {size} bytes)", buf.len()));
    }
    Ok(buf)
}

fn load_storage<R: Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
    prefix: &str,
    s: &StorageRef,
) -> std::result::Result<Vec<u8>, String> {
    let want = s
        .numel
        .checked_mul(s.dtype.size())
        .ok_or_else(|| format!("storage `{}`: size overflows", s.key))?;
    let name = format!("{prefix}data/{}", s.key);
    let actual = zip
        .by_name(&name)
        .map_err(|e| format!("storage `{}` (entry `{name}`): {e}", s.key))?
        .size();
    if actual != want as u64 {
        return Err(format!(
            "storage `{}`: pickle says {want} bytes ({} elements), archive entry has {actual}",
            s.key, s.numel
        ));
    }
    read_entry(zip, &name, want as u64)
}

/// Copies the strided view `t` of `storage` into a contiguous tensor, converting f64 → f32
/// and byte/bool masks → f32 (the engine's dtypes).
fn contiguous(t: &TensorRef, storage: &[u8]) -> std::result::Result<StoredTensor, String> {
    let es = t.storage.dtype.size();
    let numel = t.size.iter().try_fold(1usize, |a, &b| a.checked_mul(b)).ok_or("size overflows")?;
    if numel > t.storage.numel {
        return Err(format!("{numel} elements do not fit its storage of {}", t.storage.numel));
    }
    if numel > 0 {
        // Highest element the view touches must lie inside the storage.
        let mut last = t.offset;
        for (&n, &s) in t.size.iter().zip(&t.stride) {
            last = (n - 1)
                .checked_mul(s)
                .and_then(|x| x.checked_add(last))
                .ok_or("stride overflows")?;
        }
        if last >= t.storage.numel {
            return Err(format!(
                "view (offset {}, size {:?}, stride {:?}) reaches past its storage of {} elements",
                t.offset, t.size, t.stride, t.storage.numel
            ));
        }
    }
    let mut bytes = Vec::with_capacity(numel * es);
    if numel > 0 {
        if is_row_major(&t.size, &t.stride) {
            bytes.extend_from_slice(&storage[t.offset * es..(t.offset + numel) * es]);
        } else {
            // Odometer over the multi-index, innermost dimension fastest.
            let rank = t.size.len();
            let mut idx = vec![0usize; rank];
            let mut src = t.offset;
            for _ in 0..numel {
                bytes.extend_from_slice(&storage[src * es..(src + 1) * es]);
                for d in (0..rank).rev() {
                    idx[d] += 1;
                    src += t.stride[d];
                    if idx[d] < t.size[d] {
                        break;
                    }
                    src -= t.stride[d] * t.size[d];
                    idx[d] = 0;
                }
            }
        }
    }
    let shape = t.size.clone();
    Ok(match t.storage.dtype {
        StorageDType::F32 => StoredTensor { dtype: DType::F32, shape, bytes: bytes.into() },
        StorageDType::F16 => StoredTensor { dtype: DType::F16, shape, bytes: bytes.into() },
        StorageDType::BF16 => StoredTensor { dtype: DType::BF16, shape, bytes: bytes.into() },
        StorageDType::I32 => StoredTensor { dtype: DType::I32, shape, bytes: bytes.into() },
        StorageDType::I64 => StoredTensor { dtype: DType::I64, shape, bytes: bytes.into() },
        StorageDType::F64 => {
            let v: Vec<f32> = bytes
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8")) as f32)
                .collect();
            StoredTensor::from_f32(&shape, &v)
        }
        StorageDType::U8 => {
            let v: Vec<f32> = bytes.iter().map(|&b| b as f32).collect();
            StoredTensor::from_f32(&shape, &v)
        }
    })
}

/// True when `stride` is the row-major stride of `size` (size-1 dims may have any stride).
fn is_row_major(size: &[usize], stride: &[usize]) -> bool {
    let mut expect = 1usize;
    for (&n, &s) in size.iter().zip(stride).rev() {
        if n != 1 && s != expect {
            return false;
        }
        expect = expect.saturating_mul(n);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tref(size: Vec<usize>, stride: Vec<usize>, offset: usize, numel: usize) -> TensorRef {
        TensorRef {
            storage: StorageRef { key: "0".into(), dtype: StorageDType::I32, numel },
            offset,
            size,
            stride,
        }
    }

    #[test]
    fn transposed_view_is_made_contiguous() {
        let storage: Vec<u8> = (0..6i32).flat_map(|v| v.to_le_bytes()).collect();
        // storage [[0,1,2],[3,4,5]] viewed transposed as (3,2)
        let t = contiguous(&tref(vec![3, 2], vec![1, 3], 0, 6), &storage).unwrap();
        assert_eq!(t.to_i32().unwrap(), vec![0, 3, 1, 4, 2, 5]);
        let t = contiguous(&tref(vec![2], vec![1], 4, 6), &storage).unwrap();
        assert_eq!(t.to_i32().unwrap(), vec![4, 5]);
        assert!(contiguous(&tref(vec![2], vec![1], 5, 6), &storage).is_err());
        assert!(contiguous(&tref(vec![2, 2], vec![usize::MAX, 1], 0, 6), &storage).is_err());
    }
}
