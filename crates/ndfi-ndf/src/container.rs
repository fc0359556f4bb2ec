//! The safetensors container every ndfi file is (imposters and effective-BRDF
//! tables alike): the 8-byte header length, the JSON header with its
//! `__metadata__` strings and tensor table, and the tensors stored after it
//! in table order. The one reader and writer of that frame; what the
//! metadata means is the business of the layers above.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::Path;

use serde_json::Value;

use crate::error::{NdfError, Result};

/// Longest header accepted (the safetensors limit).
pub const MAX_HEADER_BYTES: u64 = 100 << 20;

/// One tensor of a safetensors header, stored after the previous one.
pub(crate) struct TensorEntry {
    pub name: String,
    pub dtype: &'static str,
    pub shape: Vec<u64>,
    pub bytes: u64,
}

/// A safetensors header (JSON padded with spaces to a multiple of 8, at
/// least `min_len` long) for `tensors` stored contiguously in the given
/// order.
pub(crate) fn header_json(
    meta: &BTreeMap<String, String>,
    tensors: &[TensorEntry],
    min_len: usize,
) -> Vec<u8> {
    let mut root = serde_json::Map::new();
    root.insert(
        "__metadata__".into(),
        Value::Object(
            meta.iter()
                .map(|(k, v)| (k.clone(), Value::String(v.clone())))
                .collect(),
        ),
    );
    let mut at = 0u64;
    for t in tensors {
        let end = at + t.bytes;
        root.insert(
            t.name.clone(),
            serde_json::json!({
                "dtype": t.dtype,
                "shape": t.shape,
                "data_offsets": [at, end],
            }),
        );
        at = end;
    }
    let mut bytes = serde_json::to_vec(&Value::Object(root)).expect("JSON of strings");
    let len = bytes.len().max(min_len).next_multiple_of(8);
    bytes.resize(len, b' ');
    bytes
}

/// A parsed header: the JSON root (the tensor table and `__metadata__`),
/// the metadata strings, and where the data starts.
pub(crate) struct Container {
    pub root: BTreeMap<String, Value>,
    pub metadata: BTreeMap<String, String>,
    /// Byte offset of the first tensor: `8 + header length`.
    pub data_start: u64,
}

impl Container {
    /// Reads the frame of the file `bytes` (named `path` in errors): the
    /// length checked against the limit and the file, the JSON, and every
    /// metadata value a string.
    pub fn read(path: &Path, bytes: &[u8]) -> Result<Container> {
        let file_len = bytes.len() as u64;
        let err = |offset: u64, m: String| NdfError::format(path, Some(offset), m);
        if file_len < 8 {
            return Err(err(
                0,
                format!("file is {file_len} bytes, too short for the 8-byte header length"),
            ));
        }
        let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes"));
        if n > MAX_HEADER_BYTES {
            return Err(err(
                0,
                format!("header length {n} exceeds the limit of {MAX_HEADER_BYTES} bytes"),
            ));
        }
        let data_start = 8 + n;
        if data_start > file_len {
            return Err(err(
                0,
                format!(
                    "header length {n} runs past the end of the {file_len}-byte file (truncated?)"
                ),
            ));
        }
        let header = &bytes[8..data_start as usize];
        let root: BTreeMap<String, Value> = serde_json::from_slice(header).map_err(|e| {
            // Our headers are one line, so the column is the byte position.
            let at = if e.line() == 1 {
                8 + e.column().saturating_sub(1) as u64
            } else {
                8
            };
            err(at, format!("header is not valid JSON: {e}"))
        })?;
        let meta_err = |m: String| err(8, m);
        let metadata: BTreeMap<String, String> = match root.get("__metadata__") {
            Some(Value::Object(m)) => m
                .iter()
                .map(|(k, v)| match v {
                    Value::String(s) => Ok((k.clone(), s.clone())),
                    _ => Err(meta_err(format!("metadata `{k}` is not a string"))),
                })
                .collect::<Result<_>>()?,
            _ => return Err(meta_err("header has no `__metadata__` object".into())),
        };
        Ok(Container {
            root,
            metadata,
            data_start,
        })
    }

    /// Metadata `key`, or an error naming it (at the header's offset).
    pub fn get(&self, path: &Path, key: &str) -> Result<&str> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| NdfError::format(path, Some(8), format!("metadata has no `{key}`")))
    }

    /// Metadata `key` as a number in `lo..=hi`, or an error naming it.
    pub fn number<T>(&self, path: &Path, key: &str, lo: T, hi: T) -> Result<T>
    where
        T: std::str::FromStr + PartialOrd + std::fmt::Display,
    {
        let v = self.get(path, key)?;
        match v.parse::<T>() {
            Ok(x) if x >= lo && x <= hi => Ok(x),
            _ => Err(NdfError::format(
                path,
                Some(8),
                format!("metadata `{key}` = `{v}` is not a number in {lo}..={hi}"),
            )),
        }
    }
}

/// The `format` metadata of the file at `path` if it is a safetensors file
/// that states one (`ndfi-imposter`, `ndfi-effective-brdf`): `ndfi info`
/// tells its readers apart by it. Reads only the header.
pub fn format_of(path: &Path) -> Option<String> {
    let mut f = std::fs::File::open(path).ok()?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len).ok()?;
    let n = u64::from_le_bytes(len);
    if n > MAX_HEADER_BYTES || n > f.metadata().ok()?.len() {
        return None;
    }
    let mut bytes = len.to_vec();
    f.take(n).read_to_end(&mut bytes).ok()?;
    let c = Container::read(path, &bytes).ok()?;
    c.metadata.get("format").cloned()
}

/// Checks a header's tensor table against the one expected (`what` names
/// it in the message): as many tensors, each with exactly its dtype, shape
/// and contiguous data offsets in the given order, inside the file, and no
/// bytes after the last. Returns each tensor's absolute offset. Dense and
/// sparse files both go through here.
pub(crate) fn check_table(
    path: &Path,
    root: &BTreeMap<String, Value>,
    expected: &[TensorEntry],
    what: &str,
    data_start: u64,
    file_len: u64,
) -> Result<Vec<u64>> {
    let err = |offset: u64, m: String| NdfError::format(path, Some(offset), m);
    let stated = root.len() - 1;
    if stated != expected.len() {
        return Err(err(
            8,
            format!(
                "header has {stated} tensors, expected {} for {what}",
                expected.len()
            ),
        ));
    }
    let data_len = file_len - data_start;
    let mut at = 0u64;
    let mut offsets = Vec::with_capacity(expected.len());
    let numbers = |v: &Value| -> Option<Vec<u64>> {
        v.as_array()
            .and_then(|s| s.iter().map(Value::as_u64).collect())
    };
    for e in expected {
        let name = &e.name;
        let t = root
            .get(name)
            .ok_or_else(|| err(8, format!("header has no tensor `{name}`")))?;
        if t["dtype"].as_str() != Some(e.dtype) {
            return Err(err(
                8,
                format!(
                    "tensor `{name}` has dtype {}, expected {}",
                    t["dtype"], e.dtype
                ),
            ));
        }
        if numbers(&t["shape"]).as_deref() != Some(&e.shape[..]) {
            return Err(err(
                8,
                format!(
                    "tensor `{name}` has shape {}, expected {:?}",
                    t["shape"], e.shape
                ),
            ));
        }
        let end = at + e.bytes;
        if numbers(&t["data_offsets"]).as_deref() != Some(&[at, end][..]) {
            return Err(err(
                8,
                format!(
                    "tensor `{name}` has data_offsets {}, expected [{at}, {end}] (contiguous, in file order)",
                    t["data_offsets"]
                ),
            ));
        }
        if end > data_len {
            return Err(err(
                file_len,
                format!(
                    "tensor `{name}` ends at byte offset {} but the file ends here (truncated)",
                    data_start + end
                ),
            ));
        }
        offsets.push(data_start + at);
        at = end;
    }
    if at != data_len {
        return Err(err(
            data_start + at,
            format!("{} bytes after the last tensor", data_len - at),
        ));
    }
    Ok(offsets)
}
