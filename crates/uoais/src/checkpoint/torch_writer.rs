//! Writing `torch.save` zip archives in the layout detectron2's checkpointer writes
//! (`model_final.pth`), so exported weights load with `torch.load` and
//! `DetectionCheckpointer`:
//!
//! ```text
//! archive/data.pkl     pickle protocol 2: {"model": OrderedDict(name -> tensor), "iteration": N}
//! archive/byteorder    "little"
//! archive/data/<k>     raw little-endian storage k (one per tensor, contiguous)
//! archive/version      "3\n"
//! ```
//!
//! Tensors are pickled as torch pickles them: `torch._utils._rebuild_tensor_v2(<persistent id
//! ('storage', torch.FloatStorage, key, 'cpu', numel)>, offset, size, stride, False,
//! OrderedDict())`; the only globals are `collections.OrderedDict`,
//! `torch._utils._rebuild_tensor_v2` and the storage types, all on `torch.load`'s
//! `weights_only` allow-list. As `torch.save` does, records are stored uncompressed with their
//! data 64-byte aligned (what torch needs to memory-map a checkpoint).

use super::{CheckpointError, StateDict};
use candle_core::{DType, Tensor};
use std::io::Write;
use std::path::Path;

/// Top folder of the records (`torch.save` ≥ 2.0 writes `archive`).
const ARCHIVE: &str = "archive";
/// Alignment of every record's data (torch's `kFieldAlignment`).
pub const RECORD_ALIGNMENT: u16 = 64;

/// Writes `state` as a detectron2 checkpoint `{"model": state, "iteration": iteration}`
/// (`iteration` = 0-based index of the last iteration, left out when `None`), atomically.
/// Floats other than f32/f64 are written as f32; integer tensors keep their type.
pub fn save_torch(path: &Path, state: &StateDict, iteration: Option<i64>) -> Result<(), CheckpointError> {
    let write_err = |detail: String| CheckpointError::Write { path: path.to_path_buf(), detail };
    let mut storages = Vec::with_capacity(state.len());
    let mut pickle = Pickler::new();
    pickle.empty_dict().mark().str("model").ordered_dict().mark();
    for (i, (name, t)) in state.iter().enumerate() {
        let (storage, bytes) = storage_bytes(t).map_err(|source| CheckpointError::Tensor { path: path.to_path_buf(), tensor: name.clone(), cause: Box::new(source) })?;
        let Some(storage) = storage else {
            return Err(CheckpointError::UnsupportedDtype { path: path.to_path_buf(), tensor: name.clone(), dtype: format!("{:?} (torch has no such storage)", t.dtype()) });
        };
        let key = i.to_string();
        pickle.str(name).tensor(storage, &key, t.dims());
        storages.push((key, bytes));
    }
    pickle.set_items();
    if let Some(it) = iteration {
        pickle.str("iteration").int(it);
    }
    pickle.set_items().stop();
    let pkl = pickle.finish();
    let total: usize = pkl.len() + storages.iter().map(|(_, b)| b.len()).sum::<usize>();
    crate::util::atomic::write_atomic_with(path, |file| {
        let mut zip = zip::ZipWriter::new(file);
        let opts = zip::write::SimpleFileOptions::default()
            .compression_method(zip::CompressionMethod::Stored)
            .with_alignment(RECORD_ALIGNMENT)
            .large_file(total as u64 >= u32::MAX as u64 / 2);
        let mut record = |name: &str, bytes: &[u8]| -> anyhow::Result<()> {
            zip.start_file(format!("{ARCHIVE}/{name}"), opts)?;
            zip.write_all(bytes)?;
            Ok(())
        };
        record("data.pkl", &pkl)?;
        record("byteorder", b"little")?;
        for (key, bytes) in &storages {
            record(&format!("data/{key}"), bytes)?;
        }
        record("version", b"3\n")?;
        zip.finish()?;
        Ok(())
    })
    .map_err(|e| write_err(format!("{e:#}")))
}

/// The torch storage class and little-endian bytes of `t` (row-major); `None`: no storage type.
fn storage_bytes(t: &Tensor) -> candle_core::Result<(Option<&'static str>, Vec<u8>)> {
    let t = t.to_device(&candle_core::Device::Cpu)?.flatten_all()?;
    fn le<T: candle_core::WithDType, const N: usize>(t: &Tensor, f: fn(T) -> [u8; N]) -> candle_core::Result<Vec<u8>> {
        Ok(t.to_vec1::<T>()?.into_iter().flat_map(f).collect())
    }
    Ok(match t.dtype() {
        DType::F64 => (Some("DoubleStorage"), le(&t, f64::to_le_bytes)?),
        DType::I64 => (Some("LongStorage"), le(&t, i64::to_le_bytes)?),
        DType::I32 => (Some("IntStorage"), le(&t, i32::to_le_bytes)?),
        DType::I16 => (Some("ShortStorage"), le(&t, i16::to_le_bytes)?),
        DType::U8 => (Some("ByteStorage"), t.to_vec1::<u8>()?),
        DType::U32 => (None, Vec::new()),
        d if d.is_float() => (Some("FloatStorage"), le(&t.to_dtype(DType::F32)?, f32::to_le_bytes)?),
        _ => (None, Vec::new()),
    })
}

/// A minimal protocol-2 pickle emitter for the checkpoint's data.pkl (no memo: every object
/// is written once).
struct Pickler(Vec<u8>);

impl Pickler {
    fn new() -> Self {
        Pickler(vec![0x80, 2])
    }
    fn op(&mut self, bytes: &[u8]) -> &mut Self {
        self.0.extend_from_slice(bytes);
        self
    }
    fn mark(&mut self) -> &mut Self {
        self.op(b"(")
    }
    fn empty_dict(&mut self) -> &mut Self {
        self.op(b"}")
    }
    fn set_items(&mut self) -> &mut Self {
        self.op(b"u")
    }
    fn global(&mut self, module: &str, name: &str) -> &mut Self {
        self.op(format!("c{module}\n{name}\n").as_bytes())
    }
    /// BINUNICODE.
    fn str(&mut self, s: &str) -> &mut Self {
        self.0.push(b'X');
        self.0.extend_from_slice(&(s.len() as u32).to_le_bytes());
        self.op(s.as_bytes())
    }
    /// BININT for 32-bit values, LONG1 (8 bytes, two's complement) beyond.
    fn int(&mut self, v: i64) -> &mut Self {
        match i32::try_from(v) {
            Ok(small) => {
                self.0.push(b'J');
                self.op(&small.to_le_bytes())
            }
            Err(_) => {
                self.op(&[0x8a, 8]);
                self.op(&v.to_le_bytes())
            }
        }
    }
    fn int_tuple(&mut self, v: &[usize]) -> &mut Self {
        self.mark();
        for &x in v {
            self.int(x as i64);
        }
        self.op(b"t")
    }
    /// `collections.OrderedDict()`.
    fn ordered_dict(&mut self) -> &mut Self {
        self.global("collections", "OrderedDict").op(b")R")
    }
    /// A contiguous tensor of shape `size` over the whole storage `key`.
    fn tensor(&mut self, storage: &str, key: &str, size: &[usize]) -> &mut Self {
        let numel: usize = size.iter().product();
        let mut stride = vec![1usize; size.len()];
        for d in (0..size.len().saturating_sub(1)).rev() {
            stride[d] = stride[d + 1] * size[d + 1].max(1);
        }
        self.global("torch._utils", "_rebuild_tensor_v2").mark();
        self.mark().str("storage").global("torch", storage).str(key).str("cpu").int(numel as i64).op(b"tQ");
        self.int(0).int_tuple(size).int_tuple(&stride).op(&[0x89]).ordered_dict();
        self.op(b"tR")
    }
    fn stop(&mut self) -> &mut Self {
        self.op(b".")
    }
    fn finish(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.0)
    }
}
