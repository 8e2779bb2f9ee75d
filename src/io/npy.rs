//! NumPy `.npy` files: read float arrays (f16/f32/f64) into a [`Tensor`], read integer id arrays,
//! write f32 tensors atomically.
//!
//! Both C-order and Fortran-order files are read; the result is always row-major (C order).
//! Errors name the file and say what was expected.

use crate::error::{Error, Result};
use crate::io::write_atomic;
use crate::tensor::Tensor;
use npyz::{DType, Endianness, NpyHeader, Order, TypeChar, WriterBuilder};
use std::io::Cursor;
use std::path::Path;

/// Header of an `.npy` file plus where its data start in `bytes`.
struct Parsed {
    header: NpyHeader,
    data_start: usize,
}

fn parse(path: &Path, bytes: &[u8]) -> Result<Parsed> {
    let mut cur = Cursor::new(bytes);
    let header = NpyHeader::from_reader(&mut cur)
        .map_err(|e| Error::format(path, format!("not a valid .npy file: {e}")))?;
    Ok(Parsed {
        header,
        data_start: cur.position() as usize,
    })
}

fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    crate::io::read_file(path)
}

fn shape_usize(path: &Path, h: &NpyHeader) -> Result<Vec<usize>> {
    h.shape()
        .iter()
        .map(|&d| {
            usize::try_from(d).map_err(|_| Error::format(path, format!("dimension {d} too large")))
        })
        .collect()
}

fn dtype_str(d: &DType) -> String {
    d.descr()
}

/// Reorders Fortran-order (column-major) data to row-major.
fn fortran_to_c<T: Copy>(shape: &[usize], data: Vec<T>) -> Vec<T> {
    if shape.len() < 2 {
        return data;
    }
    let n = data.len();
    let mut out = Vec::with_capacity(n);
    // Column-major strides.
    let mut fstride = vec![1usize; shape.len()];
    for i in 1..shape.len() {
        fstride[i] = fstride[i - 1] * shape[i - 1];
    }
    let mut idx = vec![0usize; shape.len()];
    for _ in 0..n {
        let off: usize = idx.iter().zip(&fstride).map(|(i, s)| i * s).sum();
        out.push(data[off]);
        // Increment the row-major multi-index (last axis fastest).
        for ax in (0..shape.len()).rev() {
            idx[ax] += 1;
            if idx[ax] < shape[ax] {
                break;
            }
            idx[ax] = 0;
        }
    }
    out
}

fn data_slice<'a>(path: &Path, bytes: &'a [u8], p: &Parsed, item: usize) -> Result<&'a [u8]> {
    let n = p.header.len() as usize;
    let need = n
        .checked_mul(item)
        .ok_or_else(|| Error::format(path, "array too large"))?;
    let data = &bytes[p.data_start..];
    if data.len() < need {
        return Err(Error::format(
            path,
            format!(
                "truncated: shape {:?} needs {need} data bytes, file has {}",
                p.header.shape(),
                data.len()
            ),
        ));
    }
    Ok(&data[..need])
}

fn npyz_vec<T: npyz::Deserialize>(path: &Path, header: NpyHeader, data: &[u8]) -> Result<Vec<T>> {
    npyz::NpyFile::with_header(header, data)
        .into_vec::<T>()
        .map_err(|e| Error::format(path, format!("cannot read data: {e}")))
}

/// Reads a float array (`f2`, `f4` or `f8`, either byte order, C or Fortran order) as an f32
/// [`Tensor`] with the file's shape. A 0-d array becomes shape `[]` with one value.
pub fn read_npy_f32(path: impl AsRef<Path>) -> Result<Tensor> {
    let path = path.as_ref();
    let (shape, data) = read_floats(path)?;
    let data = match data {
        Floats::F32(v) => v,
        Floats::F64(v) => v.into_iter().map(|x| x as f32).collect(),
    };
    Tensor::new(shape, data).map_err(|e| Error::format(path, e.to_string()))
}

/// [`read_npy_f32`] keeping f64 precision (f16 and f32 widen exactly): the shape and the values
/// in row-major order.
pub fn read_npy_f64(path: impl AsRef<Path>) -> Result<(Vec<usize>, Vec<f64>)> {
    let (shape, data) = read_floats(path.as_ref())?;
    let data = match data {
        Floats::F32(v) => v.into_iter().map(f64::from).collect(),
        Floats::F64(v) => v,
    };
    Ok((shape, data))
}

/// Float data as stored (f16 widened to f32).
enum Floats {
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// The shape and row-major values of a float array.
fn read_floats(path: &Path) -> Result<(Vec<usize>, Floats)> {
    let bytes = read_bytes(path)?;
    let p = parse(path, &bytes)?;
    let shape = shape_usize(path, &p.header)?;
    let dtype = p.header.dtype();
    let ts = match &dtype {
        DType::Plain(ts) if ts.type_char() == TypeChar::Float => ts.clone(),
        other => {
            return Err(Error::format(
                path,
                format!(
                    "expected a float array (f2, f4 or f8), got dtype {}",
                    dtype_str(other)
                ),
            ))
        }
    };
    let data = match ts.size_field() {
        2 => {
            let raw = data_slice(path, &bytes, &p, 2)?;
            let big = ts.endianness() == Endianness::Big;
            Floats::F32(
                raw.chunks_exact(2)
                    .map(|c| {
                        let b = [c[0], c[1]];
                        let h = if big {
                            half::f16::from_be_bytes(b)
                        } else {
                            half::f16::from_le_bytes(b)
                        };
                        h.to_f32()
                    })
                    .collect(),
            )
        }
        4 => {
            let raw = data_slice(path, &bytes, &p, 4)?;
            Floats::F32(npyz_vec::<f32>(path, p.header.clone(), raw)?)
        }
        8 => {
            let raw = data_slice(path, &bytes, &p, 8)?;
            Floats::F64(npyz_vec::<f64>(path, p.header.clone(), raw)?)
        }
        s => {
            return Err(Error::format(
                path,
                format!(
                    "expected a float array (f2, f4 or f8), got {s}-byte floats ({})",
                    dtype_str(&dtype)
                ),
            ))
        }
    };
    let data = match (p.header.order() == Order::Fortran, data) {
        (false, d) => d,
        (true, Floats::F32(v)) => Floats::F32(fortran_to_c(&shape, v)),
        (true, Floats::F64(v)) => Floats::F64(fortran_to_c(&shape, v)),
    };
    Ok((shape, data))
}

/// Reads an integer array (signed or unsigned, 1 to 8 bytes; int32 and int64 are the usual ones)
/// as a flat list of `i64` in row-major order. Unsigned 64-bit values above `i64::MAX` are an error.
pub fn read_npy_ids(path: impl AsRef<Path>) -> Result<Vec<i64>> {
    Ok(read_npy_ids_shaped(path)?.1)
}

/// [`read_npy_ids`] with the array's shape.
pub fn read_npy_ids_shaped(path: impl AsRef<Path>) -> Result<(Vec<usize>, Vec<i64>)> {
    let path = path.as_ref();
    let bytes = read_bytes(path)?;
    let p = parse(path, &bytes)?;
    let shape = shape_usize(path, &p.header)?;
    let dtype = p.header.dtype();
    let bad = || {
        Error::format(
            path,
            format!(
                "expected an integer array (int32 or int64), got dtype {}",
                dtype_str(&dtype)
            ),
        )
    };
    let ts = match &dtype {
        DType::Plain(ts) => ts.clone(),
        _ => return Err(bad()),
    };
    let size = ts.size_field() as usize;
    let raw = data_slice(path, &bytes, &p, size.max(1))?;
    let h = p.header.clone();
    let data: Vec<i64> = match (ts.type_char(), size) {
        (TypeChar::Int, 1) => npyz_vec::<i8>(path, h, raw)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Int, 2) => npyz_vec::<i16>(path, h, raw)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Int, 4) => npyz_vec::<i32>(path, h, raw)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Int, 8) => npyz_vec::<i64>(path, h, raw)?,
        (TypeChar::Uint, 1) => npyz_vec::<u8>(path, h, raw)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Uint, 2) => npyz_vec::<u16>(path, h, raw)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Uint, 4) => npyz_vec::<u32>(path, h, raw)?
            .into_iter()
            .map(i64::from)
            .collect(),
        (TypeChar::Uint, 8) => npyz_vec::<u64>(path, h, raw)?
            .into_iter()
            .map(|v| {
                i64::try_from(v)
                    .map_err(|_| Error::format(path, format!("id {v} does not fit in int64")))
            })
            .collect::<Result<_>>()?,
        _ => return Err(bad()),
    };
    let data = if p.header.order() == Order::Fortran { fortran_to_c(&shape, data) } else { data };
    Ok((shape, data))
}

/// Encodes `t` as a little-endian f32 C-order `.npy` file in memory.
pub fn encode_npy_f32(t: &Tensor) -> Result<Vec<u8>> {
    let mut buf = Vec::with_capacity(128 + t.data.len() * 4);
    let shape: Vec<u64> = t.shape.iter().map(|&d| d as u64).collect();
    let err = |e: std::io::Error| Error::invalid(format!("encoding .npy: {e}"));
    {
        let mut w = npyz::WriteOptions::<f32>::new()
            .default_dtype()
            .shape(&shape)
            .writer(&mut buf)
            .begin_nd()
            .map_err(err)?;
        w.extend(t.data.iter().copied()).map_err(err)?;
        w.finish().map_err(err)?;
    }
    Ok(buf)
}

/// Writes `t` to `path` as a little-endian f32 `.npy` file, atomically (nothing half-written).
pub fn write_npy_f32(path: impl AsRef<Path>, t: &Tensor) -> Result<()> {
    let path = path.as_ref();
    let bytes = encode_npy_f32(t)?;
    write_atomic(path, &bytes)
}
