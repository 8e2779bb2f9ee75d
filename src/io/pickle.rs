//! A small, non-executing pickle reader for PyTorch state_dicts.
//!
//! `torch.save` writes a pickle whose only "code" is a handful of constructor calls
//! (`collections.OrderedDict()`, `torch._utils._rebuild_tensor_v2(...)`) plus persistent ids
//! that name raw storages. This module interprets the opcodes a state_dict needs and *models*
//! those calls as data; it never imports or runs anything. Every global is checked against an
//! allow-list when it is named, so `posix.system` and friends are refused before any REDUCE.
//!
//! Robustness: all reads are bounds-checked, length claims are checked against the bytes that
//! remain before allocating, memo indices go to a map (no huge resizes), the MARK depth is
//! capped, and containers live in a flat arena (values refer to them by index), so neither deep
//! nesting nor cycles can overflow the stack when values are dropped or walked.

mod vm;

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;
use vm::Vm;

/// Deepest MARK nesting accepted (a state_dict needs about 3).
pub const MAX_MARK_DEPTH: usize = 1024;
/// Largest pickle accepted (a 354-tensor state_dict pickle is ~20 KB).
pub const MAX_PICKLE_BYTES: usize = 256 << 20;

/// Element types of the torch storages we accept.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StorageDType {
    F32,
    F16,
    BF16,
    F64,
    I32,
    I64,
    /// `torch.BoolStorage` / `torch.ByteStorage`: one byte per element (masks).
    U8,
}

impl StorageDType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            StorageDType::U8 => 1,
            StorageDType::F16 | StorageDType::BF16 => 2,
            StorageDType::F32 | StorageDType::I32 => 4,
            StorageDType::F64 | StorageDType::I64 => 8,
        }
    }
}

/// The globals a state_dict pickle may name. Anything else is refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Global {
    OrderedDict,
    RebuildTensorV2,
    RebuildTensor,
    RebuildParameter,
    RebuildParameterWithState,
    Storage(StorageDType),
}

impl Global {
    /// Resolves `module.name` against the allow-list.
    fn resolve(module: &str, name: &str) -> std::result::Result<Global, String> {
        let g = match (module, name) {
            ("collections", "OrderedDict") => Global::OrderedDict,
            ("torch._utils", "_rebuild_tensor_v2") => Global::RebuildTensorV2,
            ("torch._utils", "_rebuild_tensor") => Global::RebuildTensor,
            ("torch._utils", "_rebuild_parameter") => Global::RebuildParameter,
            ("torch._utils", "_rebuild_parameter_with_state") => Global::RebuildParameterWithState,
            ("torch", "FloatStorage") => Global::Storage(StorageDType::F32),
            ("torch", "HalfStorage") => Global::Storage(StorageDType::F16),
            ("torch", "BFloat16Storage") => Global::Storage(StorageDType::BF16),
            ("torch", "DoubleStorage") => Global::Storage(StorageDType::F64),
            ("torch", "IntStorage") => Global::Storage(StorageDType::I32),
            ("torch", "LongStorage") => Global::Storage(StorageDType::I64),
            ("torch", "BoolStorage") | ("torch", "ByteStorage") => Global::Storage(StorageDType::U8),
            ("torch", n) if n.ends_with("Storage") => {
                return Err(format!("unsupported tensor dtype: storage `torch.{n}` (supported: Float, Half, BFloat16, Double, Int, Long, Bool, Byte)"))
            }
            _ => return Err(format!("refusing pickle global `{module}.{name}` (not in the state_dict allow-list)")),
        };
        Ok(g)
    }
}

/// A raw storage named by a persistent id: `('storage', torch.XStorage, key, location, numel)`.
#[derive(Clone, Debug, PartialEq)]
pub struct StorageRef {
    /// File name of the storage under `<archive>/data/`.
    pub key: String,
    pub dtype: StorageDType,
    /// Number of elements the storage holds.
    pub numel: usize,
}

/// A tensor view of a storage, as `_rebuild_tensor_v2` describes it.
#[derive(Clone, Debug, PartialEq)]
pub struct TensorRef {
    pub storage: StorageRef,
    /// Offset into the storage, in elements.
    pub offset: usize,
    pub size: Vec<usize>,
    /// Strides in elements.
    pub stride: Vec<usize>,
}

/// A pickled value. Containers are indices into [`Unpickled::objs`].
#[derive(Clone, Debug)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(Rc<str>),
    Bytes(Rc<[u8]>),
    /// Index into `objs` (tuple, list or dict).
    Obj(usize),
    Global(Global),
    Storage(Rc<StorageRef>),
    /// Index into [`Unpickled::tensors`].
    Tensor(usize),
}

/// A container in the arena.
#[derive(Clone, Debug)]
pub enum Obj {
    Tuple(Vec<Value>),
    List(Vec<Value>),
    /// Insertion-ordered pairs (an OrderedDict or plain dict; later duplicates win on lookup).
    Dict(Vec<(Value, Value)>),
}

/// The result of unpickling: the root value, the container arena and the tensors it names.
#[derive(Debug)]
pub struct Unpickled {
    pub root: Value,
    pub objs: Vec<Obj>,
    pub tensors: Vec<TensorRef>,
}

impl Unpickled {
    /// The pairs of a dict value, or `None` if `v` is not a dict.
    pub fn dict(&self, v: &Value) -> Option<&[(Value, Value)]> {
        match v {
            Value::Obj(i) => match &self.objs[*i] {
                Obj::Dict(d) => Some(d),
                _ => None,
            },
            _ => None,
        }
    }
}

/// Short human description of a value, for error messages (never recursive).
pub fn describe(v: &Value) -> String {
    match v {
        Value::None => "None".into(),
        Value::Bool(b) => format!("bool {b}"),
        Value::Int(i) => format!("int {i}"),
        Value::Float(f) => format!("float {f}"),
        Value::Str(s) => format!("str {s:?}"),
        Value::Bytes(b) => format!("bytes of length {}", b.len()),
        Value::Obj(_) => "container".into(),
        Value::Global(g) => format!("global {g:?}"),
        Value::Storage(_) => "storage".into(),
        Value::Tensor(_) => "tensor".into(),
    }
}

/// Unpickles `data` (the contents of `data.pkl`); `path` is used in error messages.
pub fn unpickle(path: &Path, data: &[u8]) -> Result<Unpickled> {
    if data.len() > MAX_PICKLE_BYTES {
        return Err(Error::format(
            path,
            format!(
                "pickle of {} bytes is larger than the {} byte limit",
                data.len(),
                MAX_PICKLE_BYTES
            ),
        ));
    }
    let mut vm = Vm {
        path: path.to_path_buf(),
        data,
        pos: 0,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        objs: Vec::new(),
        tensors: Vec::new(),
    };
    let root = vm.run()?;
    Ok(Unpickled { root, objs: vm.objs, tensors: vm.tensors })
}

#[cfg(test)]
mod tests {
    use super::vm::long_le;
    use super::*;

    fn p(b: &[u8]) -> Result<Unpickled> {
        unpickle(Path::new("t.pkl"), b)
    }

    #[test]
    fn dict_of_ints() {
        // {'a': 1, 'b': 300} via protocol 2
        let b = b"\x80\x02}q\x00(X\x01\x00\x00\x00aK\x01X\x01\x00\x00\x00bM,\x01u.";
        let u = p(b).unwrap();
        let d = u.dict(&u.root).unwrap();
        assert_eq!(d.len(), 2);
        assert!(matches!(d[1].1, Value::Int(300)));
    }

    #[test]
    fn refuses_system() {
        let b = b"\x80\x02cposix\nsystem\nX\x02\x00\x00\x00ls\x85R.";
        let e = p(b).unwrap_err().to_string();
        assert!(e.contains("`posix.system`"), "{e}");
    }

    #[test]
    fn truncated_and_huge_claims() {
        assert!(p(b"\x80\x02X\xff\xff\xff\xff").is_err());
        assert!(p(b"\x80\x02\x8d\xff\xff\xff\xff\xff\xff\xff\xff").is_err());
        assert!(p(b"\x80\x02}").is_err());
        assert!(p(b"").is_err());
        assert!(p(&[b'('; 5000]).is_err());
        assert!(p(b"\x80\x02\xff.").unwrap_err().to_string().contains("0xff"));
    }

    #[test]
    fn long1_sign() {
        assert_eq!(long_le(&[0xff]).unwrap(), -1);
        assert_eq!(long_le(&[0x00, 0x01]).unwrap(), 256);
    }
}
