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

use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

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
        return Err(Error::format(path, format!("pickle of {} bytes is larger than the {} byte limit", data.len(), MAX_PICKLE_BYTES)));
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

struct Vm<'a> {
    path: PathBuf,
    data: &'a [u8],
    pos: usize,
    stack: Vec<Value>,
    /// Stack lengths at each MARK.
    marks: Vec<usize>,
    memo: HashMap<u32, Value>,
    objs: Vec<Obj>,
    tensors: Vec<TensorRef>,
}

type R<T> = std::result::Result<T, String>;

impl<'a> Vm<'a> {
    fn run(&mut self) -> Result<Value> {
        loop {
            let at = self.pos;
            let op = match self.data.get(self.pos) {
                Some(&b) => b,
                None => return Err(self.err(at, "truncated pickle: no STOP opcode".into())),
            };
            self.pos += 1;
            match self.step(op) {
                Ok(Some(v)) => return Ok(v),
                Ok(None) => {}
                Err(msg) => return Err(self.err(at, msg)),
            }
        }
    }

    fn err(&self, at: usize, msg: String) -> Error {
        Error::format(&self.path, format!("pickle (data.pkl) at byte {at}: {msg}"))
    }

    // ---- byte readers (all bounds-checked) ----
    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len()).ok_or_else(|| {
            format!("truncated pickle: need {n} bytes, {} left", self.data.len() - self.pos)
        })?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Ok(s)
    }
    fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> R<u16> {
        let b = self.take(2)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> R<u32> {
        let b = self.take(4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> R<u64> {
        let b = self.take(8)?;
        Ok(u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }
    /// A length claim, checked against what remains so nothing huge is allocated.
    fn len_claim(&mut self, n: u64) -> R<&'a [u8]> {
        let left = (self.data.len() - self.pos) as u64;
        if n > left {
            return Err(format!("length claim of {n} bytes exceeds the {left} bytes left"));
        }
        self.take(n as usize)
    }
    fn line(&mut self) -> R<&'a str> {
        let rest = &self.data[self.pos..];
        let nl = rest.iter().position(|&b| b == b'\n').ok_or("truncated pickle: unterminated line")?;
        self.pos += nl + 1;
        std::str::from_utf8(&rest[..nl]).map_err(|_| "line is not UTF-8".to_string())
    }
    fn string(&mut self, n: u64) -> R<Value> {
        let b = self.len_claim(n)?;
        let s = std::str::from_utf8(b).map_err(|_| "string is not valid UTF-8".to_string())?;
        Ok(Value::Str(Rc::from(s)))
    }

    // ---- stack helpers ----
    fn pop(&mut self) -> R<Value> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err("stack underflow".into());
        }
        Ok(self.stack.pop().expect("checked"))
    }
    fn top(&self) -> R<&Value> {
        self.stack.last().ok_or_else(|| "stack underflow".to_string())
    }
    fn pop_mark(&mut self) -> R<Vec<Value>> {
        let m = self.marks.pop().ok_or("no MARK on the stack")?;
        Ok(self.stack.split_off(m))
    }
    fn push_obj(&mut self, o: Obj) {
        self.objs.push(o);
        self.stack.push(Value::Obj(self.objs.len() - 1));
    }
    fn tuple(&mut self, items: Vec<Value>) {
        self.push_obj(Obj::Tuple(items));
    }
    fn tuple_items(&self, v: &Value) -> R<Vec<Value>> {
        match v {
            Value::Obj(i) => match &self.objs[*i] {
                Obj::Tuple(t) => Ok(t.clone()),
                _ => Err("expected a tuple".into()),
            },
            other => Err(format!("expected a tuple, got {}", describe(other))),
        }
    }

    /// Executes one opcode; `Some(value)` at STOP.
    fn step(&mut self, op: u8) -> R<Option<Value>> {
        match op {
            0x80 => {
                let p = self.u8()?;
                if p > 5 {
                    return Err(format!("unsupported pickle protocol {p}"));
                }
            }
            0x95 => {
                self.u64()?; // FRAME: a length hint only
            }
            b'.' => {
                let v = self.pop()?;
                return Ok(Some(v));
            }
            b'(' => {
                if self.marks.len() >= MAX_MARK_DEPTH {
                    return Err(format!("nesting deeper than {MAX_MARK_DEPTH} MARKs"));
                }
                self.marks.push(self.stack.len());
            }
            b'0' => {
                self.pop()?;
            }
            b'1' => {
                self.pop_mark()?;
            }
            b'2' => {
                let v = self.top()?.clone();
                self.stack.push(v);
            }
            b'N' => self.stack.push(Value::None),
            0x88 => self.stack.push(Value::Bool(true)),
            0x89 => self.stack.push(Value::Bool(false)),
            b'J' => {
                let v = self.u32()? as i32;
                self.stack.push(Value::Int(v as i64));
            }
            b'K' => {
                let v = self.u8()?;
                self.stack.push(Value::Int(v as i64));
            }
            b'M' => {
                let v = self.u16()?;
                self.stack.push(Value::Int(v as i64));
            }
            0x8a => {
                let n = self.u8()? as u64;
                let b = self.len_claim(n)?;
                self.stack.push(Value::Int(long_le(b)?));
            }
            0x8b => {
                let n = self.u32()? as i32;
                if n < 0 {
                    return Err("negative LONG4 length".into());
                }
                let b = self.len_claim(n as u64)?;
                self.stack.push(Value::Int(long_le(b)?));
            }
            b'G' => {
                let b = self.take(8)?;
                self.stack.push(Value::Float(f64::from_be_bytes(b.try_into().expect("8"))));
            }
            b'X' => {
                let n = self.u32()? as u64;
                let v = self.string(n)?;
                self.stack.push(v);
            }
            0x8c => {
                let n = self.u8()? as u64;
                let v = self.string(n)?;
                self.stack.push(v);
            }
            0x8d => {
                let n = self.u64()?;
                let v = self.string(n)?;
                self.stack.push(v);
            }
            // Protocol 1-2 byte strings (`str` in Python 2); kept as text when UTF-8.
            b'U' | b'T' => {
                let n = if op == b'U' { self.u8()? as u64 } else { self.u32()? as u64 };
                let b = self.len_claim(n)?;
                let v = match std::str::from_utf8(b) {
                    Ok(s) => Value::Str(Rc::from(s)),
                    Err(_) => Value::Bytes(Rc::from(b)),
                };
                self.stack.push(v);
            }
            b'C' | b'B' | 0x8e => {
                let n = match op {
                    b'C' => self.u8()? as u64,
                    b'B' => self.u32()? as u64,
                    _ => self.u64()?,
                };
                let b = self.len_claim(n)?;
                self.stack.push(Value::Bytes(Rc::from(b)));
            }
            b')' => self.tuple(Vec::new()),
            0x85 | 0x86 | 0x87 => {
                let n = (op - 0x84) as usize;
                let floor = self.marks.last().copied().unwrap_or(0);
                if self.stack.len() < floor + n {
                    return Err("stack underflow".into());
                }
                let items = self.stack.split_off(self.stack.len() - n);
                self.tuple(items);
            }
            b't' => {
                let items = self.pop_mark()?;
                self.tuple(items);
            }
            b']' => self.push_obj(Obj::List(Vec::new())),
            b'l' => {
                let items = self.pop_mark()?;
                self.push_obj(Obj::List(items));
            }
            b'}' => self.push_obj(Obj::Dict(Vec::new())),
            b'd' => {
                let items = self.pop_mark()?;
                let pairs = pairs(items)?;
                self.push_obj(Obj::Dict(pairs));
            }
            b'q' => {
                let i = self.u8()? as u32;
                self.put(i)?;
            }
            b'r' => {
                let i = self.u32()?;
                self.put(i)?;
            }
            0x94 => {
                let i = u32::try_from(self.memo.len()).map_err(|_| "memo overflow".to_string())?;
                self.put(i)?;
            }
            b'h' => {
                let i = self.u8()? as u32;
                self.get(i)?;
            }
            b'j' => {
                let i = self.u32()?;
                self.get(i)?;
            }
            b's' => {
                let v = self.pop()?;
                let k = self.pop()?;
                self.dict_extend(vec![(k, v)])?;
            }
            b'u' => {
                let items = self.pop_mark()?;
                let p = pairs(items)?;
                self.dict_extend(p)?;
            }
            b'a' => {
                let v = self.pop()?;
                self.list_extend(vec![v])?;
            }
            b'e' => {
                let items = self.pop_mark()?;
                self.list_extend(items)?;
            }
            b'c' => {
                let module = self.line()?;
                let name = self.line()?;
                let g = Global::resolve(module, name)?;
                self.stack.push(Value::Global(g));
            }
            0x93 => {
                let name = self.pop()?;
                let module = self.pop()?;
                match (&module, &name) {
                    (Value::Str(m), Value::Str(n)) => {
                        let g = Global::resolve(m, n)?;
                        self.stack.push(Value::Global(g));
                    }
                    _ => return Err("STACK_GLOBAL needs two strings".into()),
                }
            }
            b'Q' => {
                let pid = self.pop()?;
                let s = self.persistent_load(&pid)?;
                self.stack.push(Value::Storage(Rc::new(s)));
            }
            b'R' => {
                let args = self.pop()?;
                let func = self.pop()?;
                let args = self.tuple_items(&args)?;
                let v = self.call(&func, args)?;
                self.stack.push(v);
            }
            0x81 => {
                let args = self.pop()?;
                let cls = self.pop()?;
                let args = self.tuple_items(&args)?;
                let v = self.call(&cls, args)?;
                self.stack.push(v);
            }
            0x92 => {
                let kwargs = self.pop()?;
                let args = self.pop()?;
                let cls = self.pop()?;
                let empty_kwargs = match &kwargs {
                    Value::Obj(i) => matches!(&self.objs[*i], Obj::Dict(d) if d.is_empty()),
                    _ => false,
                };
                if !empty_kwargs {
                    return Err("NEWOBJ_EX with keyword arguments is not supported".into());
                }
                let args = self.tuple_items(&args)?;
                let v = self.call(&cls, args)?;
                self.stack.push(v);
            }
            b'b' => {
                // BUILD sets instance state (the state_dict's `_metadata`, a tensor's
                // python attributes). We only keep data, so the state is discarded.
                self.pop()?;
                match self.top()? {
                    Value::Obj(_) | Value::Tensor(_) => {}
                    other => return Err(format!("BUILD on {}", describe(other))),
                }
            }
            other => return Err(unsupported(other)),
        }
        Ok(None)
    }

    fn put(&mut self, i: u32) -> R<()> {
        let v = self.top()?.clone();
        self.memo.insert(i, v);
        Ok(())
    }
    fn get(&mut self, i: u32) -> R<()> {
        let v = self.memo.get(&i).cloned().ok_or_else(|| format!("memo key {i} was never stored"))?;
        self.stack.push(v);
        Ok(())
    }
    fn dict_extend(&mut self, p: Vec<(Value, Value)>) -> R<()> {
        match self.top()?.clone() {
            Value::Obj(i) => match &mut self.objs[i] {
                Obj::Dict(d) => {
                    d.extend(p);
                    Ok(())
                }
                _ => Err("SETITEM on a non-dict".into()),
            },
            other => Err(format!("SETITEM on {}", describe(&other))),
        }
    }
    fn list_extend(&mut self, items: Vec<Value>) -> R<()> {
        match self.top()?.clone() {
            Value::Obj(i) => match &mut self.objs[i] {
                Obj::List(l) => {
                    l.extend(items);
                    Ok(())
                }
                _ => Err("APPEND on a non-list".into()),
            },
            other => Err(format!("APPEND on {}", describe(&other))),
        }
    }

    /// `('storage', torch.XStorage, key, location, numel)` → a storage reference.
    fn persistent_load(&self, pid: &Value) -> R<StorageRef> {
        let t = self.tuple_items(pid).map_err(|_| "persistent id is not a tuple".to_string())?;
        match t.as_slice() {
            [Value::Str(tag), Value::Global(Global::Storage(dtype)), key, Value::Str(_location), Value::Int(numel)]
                if &**tag == "storage" =>
            {
                let key = match key {
                    Value::Str(s) => s.to_string(),
                    Value::Int(i) => i.to_string(),
                    other => return Err(format!("storage key is {}", describe(other))),
                };
                let numel = usize::try_from(*numel).map_err(|_| format!("storage `{key}` has negative size"))?;
                Ok(StorageRef { key, dtype: *dtype, numel })
            }
            _ => Err("persistent id is not ('storage', torch.<T>Storage, key, location, numel)".into()),
        }
    }

    /// Models the allow-listed callables as data.
    fn call(&mut self, func: &Value, args: Vec<Value>) -> R<Value> {
        let g = match func {
            Value::Global(g) => *g,
            other => return Err(format!("REDUCE on {} (only allow-listed globals are callable)", describe(other))),
        };
        match g {
            Global::OrderedDict => {
                if !args.is_empty() {
                    return Err("collections.OrderedDict called with arguments".into());
                }
                self.objs.push(Obj::Dict(Vec::new()));
                Ok(Value::Obj(self.objs.len() - 1))
            }
            Global::RebuildTensorV2 | Global::RebuildTensor => {
                if args.len() < 4 {
                    return Err(format!("_rebuild_tensor with {} arguments", args.len()));
                }
                let storage = match &args[0] {
                    Value::Storage(s) => (**s).clone(),
                    other => return Err(format!("_rebuild_tensor storage is {}", describe(other))),
                };
                let offset = as_usize(&args[1]).ok_or("storage offset is not a non-negative int")?;
                let size = self.usize_tuple(&args[2]).map_err(|e| format!("tensor size: {e}"))?;
                let stride = self.usize_tuple(&args[3]).map_err(|e| format!("tensor stride: {e}"))?;
                if size.len() != stride.len() {
                    return Err(format!("tensor size {size:?} and stride {stride:?} differ in rank"));
                }
                self.tensors.push(TensorRef { storage, offset, size, stride });
                Ok(Value::Tensor(self.tensors.len() - 1))
            }
            Global::RebuildParameter | Global::RebuildParameterWithState => match args.first() {
                Some(v @ Value::Tensor(_)) => Ok(v.clone()),
                _ => Err("_rebuild_parameter without a tensor".into()),
            },
            Global::Storage(_) => Err("a torch storage class may only appear in a persistent id".into()),
        }
    }

    fn usize_tuple(&self, v: &Value) -> R<Vec<usize>> {
        let items = self.tuple_items(v)?;
        if items.len() > 16 {
            return Err(format!("rank {} is too large", items.len()));
        }
        items.iter().map(|x| as_usize(x).ok_or_else(|| "not a non-negative int".to_string())).collect()
    }
}

fn as_usize(v: &Value) -> Option<usize> {
    match v {
        Value::Int(i) => usize::try_from(*i).ok(),
        _ => None,
    }
}

fn pairs(items: Vec<Value>) -> R<Vec<(Value, Value)>> {
    if items.len() % 2 != 0 {
        return Err("odd number of items for a dict".into());
    }
    let mut it = items.into_iter();
    let mut out = Vec::new();
    while let (Some(k), Some(v)) = (it.next(), it.next()) {
        out.push((k, v));
    }
    Ok(out)
}

/// Little-endian two's-complement integer of up to 8 bytes (LONG1/LONG4).
fn long_le(b: &[u8]) -> R<i64> {
    if b.is_empty() {
        return Ok(0);
    }
    if b.len() > 8 {
        return Err(format!("integer of {} bytes does not fit 64 bits", b.len()));
    }
    let fill = if b[b.len() - 1] & 0x80 != 0 { 0xff } else { 0 };
    let mut a = [fill; 8];
    a[..b.len()].copy_from_slice(b);
    Ok(i64::from_le_bytes(a))
}

fn unsupported(op: u8) -> String {
    let name = match op {
        b'I' => "INT (protocol 0)",
        b'L' => "LONG (protocol 0)",
        b'F' => "FLOAT (protocol 0)",
        b'S' => "STRING (protocol 0)",
        b'V' => "UNICODE (protocol 0)",
        b'P' => "PERSID (protocol 0)",
        b'g' => "GET (protocol 0)",
        b'p' => "PUT (protocol 0)",
        b'i' => "INST",
        b'o' => "OBJ",
        0x82..=0x84 => "EXT",
        0x8f => "EMPTY_SET",
        0x90 => "ADDITEMS",
        0x91 => "FROZENSET",
        0x96..=0x98 => "out-of-band buffer",
        _ => "unknown",
    };
    format!("unsupported pickle opcode 0x{op:02x} ({name})")
}

#[cfg(test)]
mod tests {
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
