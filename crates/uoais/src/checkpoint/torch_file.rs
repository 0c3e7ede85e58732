//! `torch.save` files: a zip archive `<dir>/data.pkl` + `<dir>/data/<key>` storages, or a bare
//! pickle (detectron2 model-zoo `.pkl`, numpy arrays inline).

use super::element::{extent, gather_strided, view_bytes};
use super::pickle::{unpickle, PickleErrorKind, TensorRef, Value};
use super::CheckpointError;
use candle_core::Tensor;
use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Where tensor storages come from: the zip records, or nowhere (bare pickles).
pub struct Storages {
    path: PathBuf,
    zip: Option<(ZipReader, String)>,
    /// Storage bytes read so far, dropped after their last tensor (see [`Storages::expect_uses`]).
    cache: HashMap<String, Vec<u8>>,
    uses: HashMap<String, usize>,
}

type ZipReader = zip::ZipArchive<std::io::BufReader<std::fs::File>>;

/// Elements a broadcast (stride-0) view may expand to beyond its storage's size.
const MAX_BROADCAST_ELEMENTS: usize = 1 << 26;

/// Parses the pickle of a torch zip archive; storages are read when tensors are materialised.
pub fn open_zip(path: &Path) -> Result<(Value, Storages), CheckpointError> {
    let truncated = |detail: String| CheckpointError::Truncated { path: path.to_path_buf(), detail };
    let file = std::fs::File::open(path).map_err(|cause| CheckpointError::Io { path: path.to_path_buf(), cause })?;
    let mut zip = zip::ZipArchive::new(std::io::BufReader::new(file)).map_err(|e| truncated(format!("zip: {e}")))?;
    // The top folder is named after the file stem at save time; find it through data.pkl.
    let pkl_name = zip
        .file_names()
        .filter(|n| *n == "data.pkl" || n.ends_with("/data.pkl"))
        .min_by_key(|n| n.matches('/').count())
        .map(str::to_string)
        .ok_or_else(|| CheckpointError::Unsupported {
            path: path.to_path_buf(),
            detail: "zip archive without a data.pkl record (not written by torch.save)".into(),
        })?;
    let prefix = pkl_name[..pkl_name.len() - "data.pkl".len()].to_string();
    if let Some(order) = read_record(&mut zip, &format!("{prefix}byteorder")) {
        let order = order.map_err(truncated)?;
        if order.trim_ascii() != b"little" {
            return Err(CheckpointError::Unsupported {
                path: path.to_path_buf(),
                detail: format!("storages are {} endian", String::from_utf8_lossy(&order)),
            });
        }
    }
    let pkl = read_record(&mut zip, &pkl_name).unwrap_or_else(|| Err("data.pkl vanished".into())).map_err(truncated)?;
    let value = parse_pickle(path, &pkl)?;
    Ok((value, Storages { path: path.to_path_buf(), zip: Some((zip, prefix)), cache: HashMap::new(), uses: HashMap::new() }))
}

/// Parses a bare pickle file (no storages; tensors must be inline numpy arrays).
pub fn open_pickle(path: &Path, bytes: &[u8]) -> Result<(Value, Storages), CheckpointError> {
    let value = parse_pickle(path, bytes)?;
    if let Value::BigInt(_) = value {
        // torch < 1.6 files start with a pickled magic number, followed by more pickles.
        return Err(CheckpointError::Unsupported {
            path: path.to_path_buf(),
            detail: "legacy (pre-1.6) torch serialization; re-save it with torch >= 1.6 or convert it to safetensors".into(),
        });
    }
    Ok((value, Storages { path: path.to_path_buf(), zip: None, cache: HashMap::new(), uses: HashMap::new() }))
}

fn read_record(zip: &mut ZipReader, name: &str) -> Option<Result<Vec<u8>, String>> {
    let mut file = match zip.by_name(name) {
        Ok(f) => f,
        Err(zip::result::ZipError::FileNotFound) => return None,
        Err(e) => return Some(Err(format!("record {name}: {e}"))),
    };
    // The size is the archive's claim; a damaged directory must not reserve terabytes.
    let mut buf = Vec::with_capacity((file.size() as usize).min(1 << 26));
    Some(file.read_to_end(&mut buf).map(|_| buf).map_err(|e| format!("record {name}: {e}")))
}

fn parse_pickle(path: &Path, bytes: &[u8]) -> Result<Value, CheckpointError> {
    unpickle(bytes).map_err(|e| match e.kind {
        PickleErrorKind::Truncated => CheckpointError::Truncated {
            path: path.to_path_buf(),
            detail: format!("the pickle ends at byte {} inside an opcode, before STOP", bytes.len()),
        },
        PickleErrorKind::Malformed(detail) => CheckpointError::BadPickle { path: path.to_path_buf(), offset: e.offset, detail },
        PickleErrorKind::Forbidden { module, name } => CheckpointError::ForbiddenGlobal { path: path.to_path_buf(), module, name },
    })
}

impl Storages {
    /// How many tensors will be read from each storage, so bytes can be freed after the last.
    pub fn expect_uses<'k>(&mut self, keys: impl Iterator<Item = &'k str>) {
        for k in keys {
            *self.uses.entry(k.to_string()).or_default() += 1;
        }
    }

    /// Materialises a tensor view, checking that the storage holds every element it touches.
    pub fn tensor(&mut self, name: &str, t: &TensorRef) -> Result<Tensor, CheckpointError> {
        let path = self.path.clone();
        let elem = t.storage.element.size();
        let record = match &self.zip {
            Some((_, prefix)) => format!("{prefix}data/{}", t.storage.key),
            None => format!("data/{}", t.storage.key),
        };
        if !self.cache.contains_key(&t.storage.key) {
            let bytes = match self.zip.as_mut().and_then(|(zip, _)| read_record(zip, &record)) {
                Some(Ok(b)) => b,
                Some(Err(detail)) => return Err(CheckpointError::Truncated { path, detail }),
                None => return Err(CheckpointError::MissingStorage { path, tensor: name.to_string(), record }),
            };
            self.cache.insert(t.storage.key.clone(), bytes);
        }
        let bytes = &self.cache[&t.storage.key];
        let available = bytes.len() / elem;
        // Views with zero strides touch few storage elements but may claim any size; beyond the
        // storage itself only a modest broadcast is believed (a real checkpoint has none).
        let plausible = view_bytes(elem, &t.size).is_some_and(|b| b / elem <= available.max(MAX_BROADCAST_ELEMENTS));
        if !plausible {
            return Err(CheckpointError::Truncated {
                path,
                detail: format!("tensor `{name}` claims size {:?} from a storage of {available} elements", t.size),
            });
        }
        let needed = extent(t.offset, &t.size, &t.stride);
        match needed {
            Some(n) if n <= available => {}
            _ => {
                return Err(CheckpointError::StorageTooSmall {
                    path,
                    tensor: name.to_string(),
                    key: t.storage.key.clone(),
                    available,
                    needed: needed.unwrap_or(usize::MAX),
                    view: format!("size {:?} with stride {:?} at offset {}", t.size, t.stride, t.offset),
                })
            }
        }
        let data = gather_strided(bytes, elem, t.offset, &t.size, &t.stride);
        let tensor = t.storage.element.tensor(&data, &t.size);
        if let Some(n) = self.uses.get_mut(&t.storage.key) {
            *n = n.saturating_sub(1);
            if *n == 0 {
                self.cache.remove(&t.storage.key);
            }
        }
        tensor.map_err(|source| CheckpointError::Tensor { path, tensor: name.to_string(), cause: Box::new(source) })
    }
}
