//! The pickle virtual machine, restricted to data: protocols 0-5 minus extension registries.
//!
//! Values are held by value, so a memoized container that is later mutated is seen as it was
//! when memoized. Torch and detectron2 checkpoints never share a mutable container, so this
//! is not observable there and keeps the machine free of reference cycles.

use super::globals;
use super::value::{StorageRef, Value};
use std::collections::HashMap;

/// Containers nested deeper than this are refused (keeps recursive drops off the stack limit).
const MAX_DEPTH: u32 = 128;

/// Values copied by memo GETs and DUPs, in [`Slot::size`] units (about bytes). Each copy of a
/// value that holds copies doubles, so a few hundred bytes of pickle could otherwise ask for
/// more memory than exists; real checkpoints copy only small values (globals, storage ids).
const MAX_COPIED: u64 = 1 << 25;

#[derive(Debug, Clone, PartialEq)]
pub enum PickleErrorKind {
    /// The data ended before STOP.
    Truncated,
    Malformed(String),
    Forbidden { module: String, name: String },
}

#[derive(Debug, Clone, PartialEq)]
pub struct PickleError {
    pub offset: usize,
    pub kind: PickleErrorKind,
}

/// A value with the nesting depth of its containers and its size (values plus payload bytes).
#[derive(Clone)]
struct Slot {
    value: Value,
    depth: u32,
    size: u64,
}

impl Slot {
    fn leaf(value: Value) -> Slot {
        let payload = match &value {
            Value::Str(s) => s.len(),
            Value::Bytes(b) | Value::BigInt(b) => b.len(),
            _ => 0,
        };
        Slot { value, depth: 0, size: 1 + payload as u64 }
    }

    fn empty(value: Value) -> Slot {
        Slot { value, depth: 1, size: 1 }
    }
}

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    /// Start of the opcode being executed (for error messages).
    op_pos: usize,
    stack: Vec<Slot>,
    marks: Vec<usize>,
    memo: HashMap<u64, Slot>,
    /// Total size of the values copied so far (see [`MAX_COPIED`]).
    copied: u64,
}

/// Runs a pickle to its STOP opcode and returns the value it built. Persistent ids are
/// interpreted the way `torch.load` does for zip archives (`('storage', type, key, location, numel)`).
pub fn unpickle(data: &[u8]) -> Result<Value, PickleError> {
    let mut m = Machine { data, pos: 0, op_pos: 0, stack: Vec::new(), marks: Vec::new(), memo: HashMap::new(), copied: 0 };
    m.run()
}

type R<T> = Result<T, PickleError>;

impl<'a> Machine<'a> {
    fn err<T>(&self, detail: impl Into<String>) -> R<T> {
        Err(PickleError { offset: self.op_pos, kind: PickleErrorKind::Malformed(detail.into()) })
    }

    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        match self.pos.checked_add(n) {
            Some(end) if end <= self.data.len() => {
                let s = &self.data[self.pos..end];
                self.pos = end;
                Ok(s)
            }
            _ => Err(PickleError { offset: self.op_pos, kind: PickleErrorKind::Truncated }),
        }
    }

    fn byte(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }

    fn le<const N: usize>(&mut self) -> R<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn len_u32(&mut self) -> R<usize> {
        Ok(u32::from_le_bytes(self.le()?) as usize)
    }

    fn len_u64(&mut self) -> R<usize> {
        let n = u64::from_le_bytes(self.le()?);
        usize::try_from(n).or_else(|_| self.err("length does not fit in memory"))
    }

    fn line(&mut self) -> R<&'a str> {
        let rest = &self.data[self.pos.min(self.data.len())..];
        let Some(end) = rest.iter().position(|&b| b == b'\n') else {
            return Err(PickleError { offset: self.op_pos, kind: PickleErrorKind::Truncated });
        };
        let line = &rest[..end];
        self.pos += end + 1;
        std::str::from_utf8(line).or_else(|_| self.err("text argument is not UTF-8"))
    }

    fn push(&mut self, value: Value) {
        self.stack.push(Slot::leaf(value));
    }

    fn check_depth(&self, depth: u32) -> R<()> {
        if depth > MAX_DEPTH {
            return self.err(format!("containers nested deeper than {MAX_DEPTH}"));
        }
        Ok(())
    }

    fn push_slot(&mut self, slot: Slot) -> R<()> {
        self.check_depth(slot.depth)?;
        self.stack.push(slot);
        Ok(())
    }

    fn pop(&mut self) -> R<Slot> {
        if self.marks.last().is_some_and(|&m| m >= self.stack.len()) {
            return self.err("stack underflow (popped past a MARK)");
        }
        match self.stack.pop() {
            Some(s) => Ok(s),
            None => self.err("stack underflow"),
        }
    }

    fn top(&mut self) -> R<&mut Slot> {
        match self.stack.last_mut() {
            Some(s) => Ok(s),
            None => Err(PickleError { offset: self.op_pos, kind: PickleErrorKind::Malformed("stack underflow".into()) }),
        }
    }

    /// Pops everything above the last MARK (and the mark).
    fn pop_mark(&mut self) -> R<Vec<Slot>> {
        let Some(m) = self.marks.pop() else { return self.err("no MARK on the stack") };
        Ok(self.stack.split_off(m.min(self.stack.len())))
    }

    fn tuple(items: Vec<Slot>) -> Slot {
        let depth = items.iter().map(|s| s.depth + 1).max().unwrap_or(1);
        let size = items.iter().fold(1u64, |n, s| n.saturating_add(s.size));
        Slot { value: Value::Tuple(items.into_iter().map(|s| s.value).collect()), depth, size }
    }

    fn memo_put(&mut self, key: u64) -> R<()> {
        let slot = match self.stack.last() {
            Some(s) => s.clone(),
            None => return self.err("PUT on an empty stack"),
        };
        self.memo.insert(key, slot);
        Ok(())
    }

    /// Pushes a copy of `slot` (memo GET, DUP), counting it against [`MAX_COPIED`].
    fn push_copy(&mut self, slot: Slot) -> R<()> {
        self.copied = self.copied.saturating_add(slot.size);
        if self.copied > MAX_COPIED {
            return self.err(format!("memo references copy more than {MAX_COPIED} values and bytes (a pickle bomb?)"));
        }
        self.push_slot(slot)
    }

    fn memo_get(&mut self, key: u64) -> R<()> {
        match self.memo.get(&key) {
            Some(s) => {
                let s = s.clone();
                self.push_copy(s)
            }
            None => self.err(format!("memo key {key} was never stored")),
        }
    }

    fn append(&mut self, items: Vec<Slot>) -> R<()> {
        let top = self.top()?;
        match &mut top.value {
            Value::List(list) => {
                for it in items {
                    top.depth = top.depth.max(it.depth + 1);
                    top.size = top.size.saturating_add(it.size);
                    list.push(it.value);
                }
                let depth = top.depth;
                self.check_depth(depth)
            }
            other => {
                let kind = other.kind();
                self.err(format!("APPEND to a {kind}"))
            }
        }
    }

    fn set_items(&mut self, items: Vec<Slot>) -> R<()> {
        if !items.len().is_multiple_of(2) {
            return self.err("SETITEMS with an odd number of items");
        }
        let top = self.top()?;
        let Value::Dict(dict) = &mut top.value else {
            let kind = top.value.kind();
            return self.err(format!("SETITEM on a {kind}"));
        };
        let mut it = items.into_iter();
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            top.depth = top.depth.max(k.depth + 1).max(v.depth + 1);
            top.size = top.size.saturating_add(k.size).saturating_add(v.size);
            match dict.iter_mut().find(|(old, _)| *old == k.value) {
                Some(entry) => entry.1 = v.value,
                None => dict.push((k.value, v.value)),
            }
        }
        let depth = top.depth;
        self.check_depth(depth)
    }

    fn global(&mut self, module: &str, name: &str) -> R<()> {
        match globals::resolve(module, name) {
            Some(c) => {
                self.push(Value::Callable(c));
                Ok(())
            }
            None => Err(PickleError {
                offset: self.op_pos,
                kind: PickleErrorKind::Forbidden { module: module.to_string(), name: name.to_string() },
            }),
        }
    }

    fn call(&mut self, f: Slot, args: Slot) -> R<()> {
        let Value::Callable(c) = f.value else { return self.err(format!("REDUCE on a {} (not a global)", f.value.kind())) };
        let depth = args_depth(f.depth, args.depth);
        let size = f.size.saturating_add(args.size);
        let args = match args.value {
            Value::Tuple(a) => a,
            other => return self.err(format!("REDUCE arguments must be a tuple, got a {}", other.kind())),
        };
        match globals::call(c, args) {
            Ok(v) => self.push_slot(Slot { value: v, depth, size }),
            Err(e) => self.err(e),
        }
    }

    fn persistent_load(&mut self, pid: Value) -> R<()> {
        let Value::Tuple(items) = pid else { return self.err("persistent id is not a tuple") };
        let storage = match items.as_slice() {
            [Value::Str(tag), Value::Callable(super::value::Callable::StorageType(el)), key, _location, numel, ..]
                if tag == "storage" =>
            {
                let key = match key {
                    Value::Str(s) => s.clone(),
                    Value::Int(i) => i.to_string(),
                    _ => return self.err("storage key is neither str nor int"),
                };
                let numel = match numel.as_int() {
                    Some(n) if n >= 0 => n as usize,
                    _ => return self.err("storage size is not a non-negative int"),
                };
                StorageRef { element: *el, key, numel }
            }
            _ => return self.err("persistent id is not ('storage', <torch storage type>, key, location, numel)"),
        };
        self.push(Value::Storage(storage));
        Ok(())
    }

    fn run(&mut self) -> R<Value> {
        loop {
            self.op_pos = self.pos;
            let op = self.byte()?;
            match op {
                0x80 => {
                    let proto = self.byte()?;
                    if proto > 5 {
                        return self.err(format!("pickle protocol {proto} is not supported"));
                    }
                }
                0x95 => {
                    self.take(8)?; // FRAME: a length hint only
                }
                b'.' => {
                    let v = self.pop()?;
                    return Ok(v.value);
                }
                b'(' => self.marks.push(self.stack.len()),
                b'0' => {
                    self.pop()?;
                }
                b'1' => {
                    self.pop_mark()?;
                }
                b'2' => {
                    let s = self.top()?.clone();
                    self.push_copy(s)?;
                }
                b'N' => self.push(Value::None),
                0x88 => self.push(Value::Bool(true)),
                0x89 => self.push(Value::Bool(false)),
                b'J' => {
                    let v = i32::from_le_bytes(self.le()?);
                    self.push(Value::Int(v as i64))
                }
                b'K' => {
                    let v = self.byte()?;
                    self.push(Value::Int(v as i64))
                }
                b'M' => {
                    let v = u16::from_le_bytes(self.le()?);
                    self.push(Value::Int(v as i64))
                }
                0x8a | 0x8b => {
                    let n = if op == 0x8a { self.byte()? as usize } else { self.len_u32()? };
                    let bytes = self.take(n)?;
                    self.push(long_from_le(bytes));
                }
                b'G' => {
                    let v = f64::from_be_bytes(self.le()?);
                    self.push(Value::Float(v))
                }
                b'I' => {
                    let line = self.line()?;
                    let v = match line {
                        "01" => Value::Bool(true),
                        "00" => Value::Bool(false),
                        _ => match line.parse::<i64>() {
                            Ok(i) => Value::Int(i),
                            Err(_) => return self.err(format!("bad INT {line:?}")),
                        },
                    };
                    self.push(v)
                }
                b'L' => {
                    let line = self.line()?;
                    match line.trim_end_matches('L').parse::<i64>() {
                        Ok(i) => self.push(Value::Int(i)),
                        Err(_) => return self.err(format!("LONG {line:?} does not fit in 64 bits")),
                    }
                }
                b'F' => {
                    let line = self.line()?;
                    match line.parse::<f64>() {
                        Ok(f) => self.push(Value::Float(f)),
                        Err(_) => return self.err(format!("bad FLOAT {line:?}")),
                    }
                }
                b'S' => {
                    let line = self.line()?;
                    let inner = line
                        .strip_prefix('\'')
                        .and_then(|l| l.strip_suffix('\''))
                        .or_else(|| line.strip_prefix('"').and_then(|l| l.strip_suffix('"')));
                    match inner {
                        Some(s) if !s.contains('\\') => self.push(Value::Str(s.to_string())),
                        _ => return self.err("STRING with escapes is not supported"),
                    }
                }
                b'V' => {
                    let line = self.line()?;
                    if line.contains('\\') {
                        return self.err("UNICODE with escapes is not supported");
                    }
                    self.push(Value::Str(line.to_string()))
                }
                b'T' | b'U' => {
                    // Python 2 `str`: text when it is UTF-8, raw bytes otherwise.
                    let n = if op == b'U' { self.byte()? as usize } else { self.len_u32()? };
                    let b = self.take(n)?;
                    self.push(match std::str::from_utf8(b) {
                        Ok(s) => Value::Str(s.to_string()),
                        Err(_) => Value::Bytes(b.to_vec()),
                    })
                }
                b'X' | 0x8c | 0x8d => {
                    let n = match op {
                        b'X' => self.len_u32()?,
                        0x8c => self.byte()? as usize,
                        _ => self.len_u64()?,
                    };
                    let b = self.take(n)?;
                    match std::str::from_utf8(b) {
                        Ok(s) => self.push(Value::Str(s.to_string())),
                        Err(_) => return self.err("BINUNICODE is not valid UTF-8"),
                    }
                }
                b'B' | b'C' | 0x8e | 0x96 => {
                    let n = match op {
                        b'B' => self.len_u32()?,
                        b'C' => self.byte()? as usize,
                        _ => self.len_u64()?,
                    };
                    let b = self.take(n)?.to_vec();
                    self.push(Value::Bytes(b))
                }
                b']' => self.stack.push(Slot::empty(Value::List(Vec::new()))),
                b'l' => {
                    let items = self.pop_mark()?;
                    let mut s = Self::tuple(items);
                    if let Value::Tuple(v) = s.value {
                        s.value = Value::List(v);
                    }
                    self.push_slot(s)?;
                }
                b'a' => {
                    let item = self.pop()?;
                    self.append(vec![item])?;
                }
                b'e' | 0x90 => {
                    let items = self.pop_mark()?;
                    self.append(items)?;
                }
                0x8f => self.stack.push(Slot::empty(Value::List(Vec::new()))), // EMPTY_SET
                0x91 => {
                    let items = self.pop_mark()?; // FROZENSET
                    self.push_slot(Self::tuple(items))?;
                }
                b')' => self.stack.push(Slot::empty(Value::Tuple(Vec::new()))),
                b't' => {
                    let items = self.pop_mark()?;
                    self.push_slot(Self::tuple(items))?;
                }
                0x85..=0x87 => {
                    let n = (op - 0x84) as usize;
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop()?);
                    }
                    items.reverse();
                    self.push_slot(Self::tuple(items))?;
                }
                b'}' => self.stack.push(Slot::empty(Value::Dict(Vec::new()))),
                b'd' => {
                    let items = self.pop_mark()?;
                    self.stack.push(Slot::empty(Value::Dict(Vec::new())));
                    self.set_items(items)?;
                }
                b's' => {
                    let v = self.pop()?;
                    let k = self.pop()?;
                    self.set_items(vec![k, v])?;
                }
                b'u' => {
                    let items = self.pop_mark()?;
                    self.set_items(items)?;
                }
                b'h' => {
                    let k = self.byte()? as u64;
                    self.memo_get(k)?;
                }
                b'j' => {
                    let k = self.len_u32()? as u64;
                    self.memo_get(k)?;
                }
                b'g' => {
                    let line = self.line()?;
                    match line.parse::<u64>() {
                        Ok(k) => self.memo_get(k)?,
                        Err(_) => return self.err(format!("bad GET {line:?}")),
                    }
                }
                b'q' => {
                    let k = self.byte()? as u64;
                    self.memo_put(k)?;
                }
                b'r' => {
                    let k = self.len_u32()? as u64;
                    self.memo_put(k)?;
                }
                b'p' => {
                    let line = self.line()?;
                    match line.parse::<u64>() {
                        Ok(k) => self.memo_put(k)?,
                        Err(_) => return self.err(format!("bad PUT {line:?}")),
                    }
                }
                0x94 => {
                    let k = self.memo.len() as u64;
                    self.memo_put(k)?;
                }
                b'c' => {
                    let module = self.line()?;
                    let name = self.line()?;
                    self.global(module, name)?;
                }
                0x93 => {
                    let name = self.pop()?.value;
                    let module = self.pop()?.value;
                    match (module, name) {
                        (Value::Str(m), Value::Str(n)) => self.global(&m, &n)?,
                        _ => return self.err("STACK_GLOBAL needs two strings"),
                    }
                }
                b'R' | 0x81 => {
                    let args = self.pop()?;
                    let f = self.pop()?;
                    self.call(f, args)?;
                }
                0x92 => {
                    let _kwargs = self.pop()?;
                    let args = self.pop()?;
                    let f = self.pop()?;
                    self.call(f, args)?;
                }
                b'b' => {
                    let state = self.pop()?;
                    let obj = self.pop()?;
                    let depth = args_depth(obj.depth, state.depth);
                    let size = obj.size.saturating_add(state.size);
                    match globals::build(obj.value, state.value) {
                        Ok(v) => self.push_slot(Slot { value: v, depth, size })?,
                        Err(e) => return self.err(e),
                    }
                }
                b'Q' => {
                    let pid = self.pop()?;
                    self.persistent_load(pid.value)?;
                }
                b'P' => return self.err("text persistent ids (PERSID) are not used by torch zip checkpoints"),
                0x82..=0x84 => return self.err("extension registry opcodes (EXT1/2/4) are not supported"),
                other => return self.err(format!("unknown opcode 0x{other:02x}")),
            }
        }
    }
}

fn args_depth(a: u32, b: u32) -> u32 {
    a.max(b) + 1
}

/// LONG1/LONG4 payload: little-endian two's complement.
fn long_from_le(bytes: &[u8]) -> Value {
    if bytes.is_empty() {
        return Value::Int(0);
    }
    if bytes.len() <= 8 {
        let negative = bytes[bytes.len() - 1] & 0x80 != 0;
        let mut buf = if negative { [0xffu8; 8] } else { [0u8; 8] };
        buf[..bytes.len()].copy_from_slice(bytes);
        return Value::Int(i64::from_le_bytes(buf));
    }
    Value::BigInt(bytes.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(bytes: &[u8]) -> Result<Value, PickleError> {
        unpickle(bytes)
    }

    #[test]
    fn builds_nested_containers_and_memo() {
        // {'a': [1, 2.5, None], 'b': (True, 'x'), 'c': <memo of the list>}
        let mut p = vec![0x80, 2, b'}', b'q', 0, b'(', 0x8c, 1, b'a', b']', b'q', 1, b'(', b'K', 1, b'G'];
        p.extend_from_slice(&2.5f64.to_be_bytes());
        p.extend_from_slice(&[b'N', b'e', 0x8c, 1, b'b', 0x88, 0x8c, 1, b'x', 0x86, 0x8c, 1, b'c', b'h', 1, b'u', b'.']);
        let v = run(&p).expect("valid pickle");
        assert_eq!(v.get("a"), Some(&Value::List(vec![Value::Int(1), Value::Float(2.5), Value::None])));
        assert_eq!(v.get("b"), Some(&Value::Tuple(vec![Value::Bool(true), Value::Str("x".into())])));
        // memo holds the list as it was when memoized (empty), see the module note.
        assert_eq!(v.get("c"), Some(&Value::List(vec![])));
    }

    #[test]
    fn refuses_foreign_globals_without_running_them() {
        let p = b"\x80\x02cos\nsystem\nq\x00X\x04\x00\x00\x00echoq\x01\x85R.";
        let e = run(p).unwrap_err();
        assert_eq!(e.kind, PickleErrorKind::Forbidden { module: "os".into(), name: "system".into() });
        assert_eq!(e.offset, 2);
    }

    #[test]
    fn reports_truncation_and_garbage() {
        let e = run(b"\x80\x02X\x10\x00\x00\x00abc").unwrap_err();
        assert_eq!(e.kind, PickleErrorKind::Truncated);
        let e = run(b"\x80\x02\xff").unwrap_err();
        assert!(matches!(e.kind, PickleErrorKind::Malformed(ref m) if m.contains("0xff")), "{e:?}");
        let e = run(b"\x80\x02a.").unwrap_err();
        assert!(matches!(e.kind, PickleErrorKind::Malformed(ref m) if m.contains("underflow")), "{e:?}");
    }

    #[test]
    fn decodes_long_integers() {
        assert_eq!(long_from_le(&[0xff]), Value::Int(-1));
        assert_eq!(long_from_le(&[0x00, 0x01]), Value::Int(256));
        assert!(matches!(long_from_le(&[1; 10]), Value::BigInt(_)));
    }

    #[test]
    fn refuses_exponential_memo_copies() {
        // l = [b"x" * 1000]; then 40 times: l = [l, l] through the memo: 2^40 KB if expanded.
        let mut p = vec![0x80, 2, b']', b'B'];
        p.extend_from_slice(&1000u32.to_le_bytes());
        p.extend([b'x'; 1000]);
        p.extend([b'a', b'q', 0]);
        for _ in 0..40 {
            p.extend([b']', b'(', b'h', 0, b'h', 0, b'e', b'q', 0]);
        }
        p.push(b'.');
        let e = run(&p).unwrap_err();
        assert!(matches!(e.kind, PickleErrorKind::Malformed(ref m) if m.contains("pickle bomb")), "{e:?}");
    }

    #[test]
    fn refuses_absurd_nesting() {
        let mut p = vec![0x80, 2];
        p.extend([b']'; 200]);
        p.extend([b'a'; 199]);
        p.push(b'.');
        let e = run(&p).unwrap_err();
        assert!(matches!(e.kind, PickleErrorKind::Malformed(ref m) if m.contains("nested")), "{e:?}");
    }
}
