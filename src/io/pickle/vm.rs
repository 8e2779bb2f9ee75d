//! The opcode interpreter behind [`super::unpickle`]. Calls to allow-listed globals are
//! modelled as data; nothing is imported or executed.

use super::{describe, Global, Obj, StorageRef, TensorRef, Value, MAX_MARK_DEPTH};
use crate::error::Error;
use std::collections::HashMap;
use std::path::PathBuf;
use std::rc::Rc;

pub(super) struct Vm<'a> {
    pub(super) path: PathBuf,
    pub(super) data: &'a [u8],
    pub(super) pos: usize,
    pub(super) stack: Vec<Value>,
    /// Stack lengths at each MARK.
    pub(super) marks: Vec<usize>,
    pub(super) memo: HashMap<u32, Value>,
    pub(super) objs: Vec<Obj>,
    pub(super) tensors: Vec<TensorRef>,
}

type R<T> = std::result::Result<T, String>;

impl<'a> Vm<'a> {
    pub(super) fn run(&mut self) -> crate::error::Result<Value> {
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
        let nl =
            rest.iter().position(|&b| b == b'\n').ok_or("truncated pickle: unterminated line")?;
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
            0x85..=0x87 => {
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
        let v =
            self.memo.get(&i).cloned().ok_or_else(|| format!("memo key {i} was never stored"))?;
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
                let numel = usize::try_from(*numel)
                    .map_err(|_| format!("storage `{key}` has negative size"))?;
                Ok(StorageRef { key, dtype: *dtype, numel })
            }
            _ => {
                Err("persistent id is not ('storage', torch.<T>Storage, key, location, numel)"
                    .into())
            }
        }
    }

    /// Models the allow-listed callables as data.
    fn call(&mut self, func: &Value, args: Vec<Value>) -> R<Value> {
        let g = match func {
            Value::Global(g) => *g,
            other => {
                return Err(format!(
                    "REDUCE on {} (only allow-listed globals are callable)",
                    describe(other)
                ))
            }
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
                let offset =
                    as_usize(&args[1]).ok_or("storage offset is not a non-negative int")?;
                let size = self.usize_tuple(&args[2]).map_err(|e| format!("tensor size: {e}"))?;
                let stride =
                    self.usize_tuple(&args[3]).map_err(|e| format!("tensor stride: {e}"))?;
                if size.len() != stride.len() {
                    return Err(format!(
                        "tensor size {size:?} and stride {stride:?} differ in rank"
                    ));
                }
                self.tensors.push(TensorRef { storage, offset, size, stride });
                Ok(Value::Tensor(self.tensors.len() - 1))
            }
            Global::RebuildParameter | Global::RebuildParameterWithState => match args.first() {
                Some(v @ Value::Tensor(_)) => Ok(v.clone()),
                _ => Err("_rebuild_parameter without a tensor".into()),
            },
            Global::Storage(_) => {
                Err("a torch storage class may only appear in a persistent id".into())
            }
        }
    }

    fn usize_tuple(&self, v: &Value) -> R<Vec<usize>> {
        let items = self.tuple_items(v)?;
        if items.len() > 16 {
            return Err(format!("rank {} is too large", items.len()));
        }
        items
            .iter()
            .map(|x| as_usize(x).ok_or_else(|| "not a non-negative int".to_string()))
            .collect()
    }
}

fn as_usize(v: &Value) -> Option<usize> {
    match v {
        Value::Int(i) => usize::try_from(*i).ok(),
        _ => None,
    }
}

fn pairs(items: Vec<Value>) -> R<Vec<(Value, Value)>> {
    if !items.len().is_multiple_of(2) {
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
pub(super) fn long_le(b: &[u8]) -> R<i64> {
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
