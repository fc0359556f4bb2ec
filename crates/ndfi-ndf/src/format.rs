//! The imposter file (DESIGN §5): a safetensors file, so that
//! `safetensors.numpy.load_file` loads it in one line and Rust can map it.
//!
//! ```text
//! u64 LE  N                      header length
//! N bytes JSON header            padded with spaces to a multiple of 8
//!         {"__metadata__": {string: string},
//!          "level0": {"dtype": "F32"|"F16", "shape": [V,V,W0,W0,B,B], "data_offsets": [a,b]},
//!          "level1": …}
//! data    level0 | level1 | …    each row-major, little-endian, no gaps
//! ```
//!
//! Axes of a level: view `j`, view `i` (the octahedral cell, [`ViewGrid`]),
//! pixel row (0 = top), pixel column, bin `j` (along `n_y`), bin `i` (along
//! `n_x`). A view's slice of a level is therefore contiguous, and the writer
//! streams one view at a time.
//!
//! The file is written as `OUT.partial` with metadata `state = "partial"`;
//! only after every slice is written is the header rewritten with
//! `state = "complete"` (same length: the JSON is padded), the file synced and
//! renamed to `OUT`. The reader refuses anything not `complete`.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use half::slice::HalfBitsSliceExt;
use ndfi_math::{NormalBins, NormalMapping, Vec3, ViewGrid};
use ndfi_particles::BoundingSphere;
use serde_json::Value;

use crate::bake::BakeParams;
use crate::error::{NdfError, Result};

/// Value of the `format` metadata key.
pub const FORMAT_NAME: &str = "ndfi-imposter";
/// Value of the `format_version` metadata key this code writes and reads.
pub const FORMAT_VERSION: &str = "1";
/// Longest header accepted (the safetensors limit).
pub const MAX_HEADER_BYTES: u64 = 100 << 20;
/// Largest imposter side accepted when reading or baking.
pub const MAX_RES: u32 = 1 << 15;
/// Most view cells per side accepted.
pub const MAX_VIEWS: u32 = 256;

/// Element type of the stored NDF values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dtype {
    F32,
    /// IEEE half precision, rounded to nearest from the f32 values (mips are
    /// computed in f32 first).
    F16,
}

impl Dtype {
    /// The safetensors name, also used on the command line (lower case).
    pub fn name(self) -> &'static str {
        match self {
            Dtype::F32 => "F32",
            Dtype::F16 => "F16",
        }
    }
    pub fn from_name(s: &str) -> Option<Dtype> {
        match s.to_ascii_uppercase().as_str() {
            "F32" => Some(Dtype::F32),
            "F16" => Some(Dtype::F16),
            _ => None,
        }
    }
    pub fn size(self) -> u64 {
        match self {
            Dtype::F32 => 4,
            Dtype::F16 => 2,
        }
    }
}

/// Side lengths of the mip chain: `W, ⌊W/2⌋, ⌊W/4⌋, …, 1`. An odd side drops
/// its last row and column when halved (as `Image::downsample2x2` does).
pub fn level_resolutions(res: u32) -> Vec<u32> {
    let mut out = vec![res.max(1)];
    while *out.last().unwrap() > 1 {
        out.push(out.last().unwrap() / 2);
    }
    out
}

/// Sizes of every tensor, from the bake parameters; shared by writer and reader.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    pub dtype: Dtype,
    pub views: u32,
    pub bins: u32,
    pub level_res: Vec<u32>,
}

impl Layout {
    /// Elements in one view's slice of level `l`, or `None` on overflow.
    pub fn view_len(&self, l: usize) -> Option<u64> {
        let w = self.level_res[l] as u64;
        let b = self.bins as u64;
        w.checked_mul(w)?.checked_mul(b.checked_mul(b)?)
    }
    pub fn shape(&self, l: usize) -> [u64; 6] {
        let (v, w, b) = (
            self.views as u64,
            self.level_res[l] as u64,
            self.bins as u64,
        );
        [v, v, w, w, b, b]
    }
    /// Bytes of level `l`, or `None` on overflow.
    pub fn level_bytes(&self, l: usize) -> Option<u64> {
        let v = self.views as u64;
        self.view_len(l)?
            .checked_mul(v * v)?
            .checked_mul(self.dtype.size())
    }
    /// `(start, end)` of each level relative to the data section.
    pub fn offsets(&self) -> Option<Vec<(u64, u64)>> {
        let mut at = 0u64;
        let mut out = Vec::with_capacity(self.level_res.len());
        for l in 0..self.level_res.len() {
            let end = at.checked_add(self.level_bytes(l)?)?;
            out.push((at, end));
            at = end;
        }
        Some(out)
    }
}

fn tensor_name(l: usize) -> String {
    format!("level{l}")
}

/// The header bytes (JSON padded with spaces to a multiple of 8), at least
/// `min_len` long.
fn header_json(meta: &BTreeMap<String, String>, layout: &Layout, min_len: usize) -> Vec<u8> {
    let offsets = layout.offsets().expect("layout checked before writing");
    let mut root = serde_json::Map::new();
    root.insert(
        "__metadata__".into(),
        Value::Object(
            meta.iter()
                .map(|(k, v)| (k.clone(), Value::String(v.clone())))
                .collect(),
        ),
    );
    for (l, (a, b)) in offsets.iter().enumerate() {
        root.insert(
            tensor_name(l),
            serde_json::json!({
                "dtype": layout.dtype.name(),
                "shape": layout.shape(l),
                "data_offsets": [a, b],
            }),
        );
    }
    let mut bytes = serde_json::to_vec(&Value::Object(root)).expect("JSON of strings");
    let len = bytes.len().max(min_len).next_multiple_of(8);
    bytes.resize(len, b' ');
    bytes
}

/// Most bytes [`ImposterWriter`] converts at a time (F16, or a big-endian host).
pub(crate) const WRITE_BUFFER_BYTES: usize = 1 << 20;

/// Data [`ImposterWriter`] lets accumulate in the page cache before it syncs.
const SYNC_EVERY_BYTES: u64 = 64 << 20;

/// Whether [`ImposterWriter`] writes a slice of `dtype` from its own bytes,
/// without [`WRITE_BUFFER_BYTES`] of conversion buffer.
pub(crate) fn writes_in_place(dtype: Dtype) -> bool {
    dtype == Dtype::F32 && cfg!(target_endian = "little")
}

/// Streams one imposter to `OUT.partial`, then commits it to `OUT`.
pub(crate) struct ImposterWriter {
    path: PathBuf,
    tmp: PathBuf,
    file: File,
    layout: Layout,
    offsets: Vec<(u64, u64)>,
    data_start: u64,
    final_header: Vec<u8>,
    buf: Vec<u8>,
    /// Bytes written since the last sync.
    unsynced: u64,
}

/// The temporary name a bake writes to before the rename.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".partial");
    PathBuf::from(s)
}

impl ImposterWriter {
    /// `meta` must not contain `state`; the writer owns that key.
    pub fn create(path: &Path, mut meta: BTreeMap<String, String>, layout: Layout) -> Result<Self> {
        let offsets = layout
            .offsets()
            .ok_or_else(|| NdfError::Params("imposter size overflows 64 bits".into()))?;
        meta.insert(keys::STATE.into(), STATE_COMPLETE.into());
        let final_header = header_json(&meta, &layout, 0);
        meta.insert(keys::STATE.into(), STATE_PARTIAL.into());
        let partial_header = header_json(&meta, &layout, final_header.len());
        // Both lengths are padded to the same multiple of 8, so the final
        // header can overwrite the partial one in place.
        assert_eq!(partial_header.len(), final_header.len());
        let tmp = partial_path(path);
        let io = |e| NdfError::io(&tmp, e);
        let mut file = File::create(&tmp).map_err(io)?;
        let data_start = 8 + final_header.len() as u64;
        let total = data_start + offsets.last().map_or(0, |o| o.1);
        file.write_all(&(final_header.len() as u64).to_le_bytes())
            .and_then(|_| file.write_all(&partial_header))
            .and_then(|_| file.set_len(total))
            .map_err(io)?;
        Ok(ImposterWriter {
            path: path.to_path_buf(),
            tmp,
            file,
            layout,
            offsets,
            data_start,
            final_header,
            // Grows to WRITE_BUFFER_BYTES on the first converted write.
            buf: Vec::new(),
            unsynced: 0,
        })
    }

    /// Writes view `view`'s slice of level `level` at its offset: F32 on a
    /// little-endian host as the slice's own bytes in one write, else
    /// converted through a bounded buffer.
    pub fn write_view(&mut self, level: usize, view: usize, data: &[f32]) -> Result<()> {
        let n = self.layout.view_len(level).expect("checked in create");
        assert_eq!(data.len() as u64, n, "slice length of level {level}");
        let size = self.layout.dtype.size();
        let at = self.data_start + self.offsets[level].0 + view as u64 * n * size;
        let io = |e| NdfError::io(&self.tmp, e);
        self.file.seek(SeekFrom::Start(at)).map_err(io)?;
        if writes_in_place(self.layout.dtype) {
            self.file
                .write_all(bytemuck::cast_slice(data))
                .map_err(io)?;
        } else {
            for chunk in data.chunks(WRITE_BUFFER_BYTES / size as usize) {
                self.buf.clear();
                match self.layout.dtype {
                    Dtype::F32 => chunk
                        .iter()
                        .for_each(|v| self.buf.extend_from_slice(&v.to_le_bytes())),
                    Dtype::F16 => chunk.iter().for_each(|v| {
                        self.buf
                            .extend_from_slice(&half::f16::from_f32(*v).to_le_bytes())
                    }),
                }
                self.file.write_all(&self.buf).map_err(io)?;
            }
        }
        self.write_back(n * size)
    }

    /// Syncs the data every [`SYNC_EVERY_BYTES`]: the page cache would
    /// otherwise hold the whole file (the kernel starts writing back only at
    /// a share of RAM, GBs) until `finish`'s fsync, so the disk would start
    /// only after the last view. The bake writes on its own thread, so these
    /// syncs overlap the sampling of the next views.
    fn write_back(&mut self, bytes: u64) -> Result<()> {
        self.unsynced += bytes;
        if self.unsynced >= SYNC_EVERY_BYTES {
            self.unsynced = 0;
            self.file
                .sync_data()
                .map_err(|e| NdfError::io(&self.tmp, e))?;
        }
        Ok(())
    }

    /// Marks the file complete, syncs it and renames it into place; on a
    /// failure removes the partial file.
    pub fn finish(mut self) -> Result<()> {
        let result = self.commit();
        if result.is_err() {
            let _ = std::fs::remove_file(&self.tmp);
        }
        result
    }

    fn commit(&mut self) -> Result<()> {
        let io = |e| NdfError::io(&self.tmp, e);
        self.file.seek(SeekFrom::Start(8)).map_err(io)?;
        self.file.write_all(&self.final_header).map_err(io)?;
        self.file.sync_all().map_err(io)?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| NdfError::io(&self.path, e))?;
        // Make the rename itself durable; not every platform can sync a directory.
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            let _ = File::open(dir).and_then(|d| d.sync_all());
        }
        Ok(())
    }

    /// Removes the partial file after a failure.
    pub fn abandon(self) {
        drop(self.file);
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Metadata keys. All values are strings (safetensors requires it).
pub mod keys {
    pub const FORMAT: &str = "format";
    pub const FORMAT_VERSION: &str = "format_version";
    pub const NDFI_VERSION: &str = "ndfi_version";
    /// `partial` while baking, `complete` once every slice is written.
    pub const STATE: &str = "state";
    pub const RES: &str = "res";
    pub const VIEWS: &str = "views";
    pub const HEMISPHERE: &str = "hemisphere";
    pub const BINS: &str = "bins";
    pub const SPP: &str = "spp";
    pub const MAPPING: &str = "mapping";
    pub const DTYPE: &str = "dtype";
    pub const SAMPLING: &str = "sampling";
    pub const LEVEL_RES: &str = "level_res";
    pub const LAYOUT: &str = "layout";
    pub const VIEW_MAP: &str = "view_map";
    pub const NORMAL_BASIS: &str = "normal_basis";
    pub const NORMAL_REPRESENTATIVES: &str = "normal_representatives";
    pub const CENTER: &str = "frame_center";
    pub const RADIUS: &str = "frame_radius";
    pub const UP: &str = "up";
    pub const CHECKSUM: &str = "dataset_checksum";
    pub const PARTICLES: &str = "particles";
    pub const SOURCE: &str = "source";
    /// Prefix of one key per mapping holding its formula, e.g. `mapping.disc`.
    pub const MAPPING_PREFIX: &str = "mapping.";
}

pub(crate) const STATE_COMPLETE: &str = "complete";
pub(crate) const STATE_PARTIAL: &str = "partial";

/// One mip level as found in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelInfo {
    /// Side length `W_l` in pixels.
    pub res: u32,
    /// Absolute byte offset of the level's data in the file.
    pub offset: u64,
    /// Bytes of the level.
    pub bytes: u64,
}

/// The validated contents of an imposter header.
#[derive(Clone, Debug, PartialEq)]
pub struct ImposterInfo {
    /// The parameters the file was baked with (`source` from its metadata).
    pub params: BakeParams,
    pub levels: Vec<LevelInfo>,
    pub frame: BoundingSphere,
    pub up: Vec3,
    pub dataset_checksum: u64,
    pub particles: u64,
    pub ndfi_version: String,
    /// Bytes of the header including its 8-byte length.
    pub header_bytes: u64,
}

impl ImposterInfo {
    pub fn view_grid(&self) -> ViewGrid {
        ViewGrid::new(self.params.views, self.params.hemisphere)
    }
    /// The bins with their representative normals (computed, not read).
    pub fn normal_bins(&self) -> NormalBins {
        NormalBins::new(self.params.mapping, self.params.bins)
    }
}

/// A validated, memory-mapped imposter file.
pub struct Imposter {
    path: PathBuf,
    map: memmap2::Mmap,
    info: ImposterInfo,
    metadata: BTreeMap<String, String>,
    layout: Layout,
}

impl std::fmt::Debug for Imposter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Imposter")
            .field("path", &self.path)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

impl Imposter {
    /// Maps and validates `path`: header length, JSON, every metadata field
    /// the reader needs, every tensor's dtype, shape and offsets against the
    /// parameters and against the bytes actually present.
    pub fn open(path: impl AsRef<Path>) -> Result<Imposter> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|e| NdfError::io(path, e))?;
        // SAFETY: the map is read-only; as with any mapped file, another
        // process truncating it while mapped is outside what we can guard.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| NdfError::io(path, e))?;
        let (info, metadata, layout) = parse(path, &map)?;
        Ok(Imposter {
            path: path.to_path_buf(),
            map,
            info,
            metadata,
            layout,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn info(&self) -> &ImposterInfo {
        &self.info
    }

    /// Every metadata entry as written.
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// The raw little-endian bytes of level `level`.
    pub fn level_bytes(&self, level: usize) -> Option<&[u8]> {
        let l = self.info.levels.get(level)?;
        Some(&self.map[l.offset as usize..(l.offset + l.bytes) as usize])
    }

    /// View `view`'s slice of level `level` (`[W_l, W_l, B, B]`, row-major):
    /// borrowed from the map for F32 on little-endian hosts, else converted.
    /// `None` if either index is out of range.
    pub fn view_slice(&self, level: usize, view: usize) -> Option<Cow<'_, [f32]>> {
        Some(decode(
            self.view_bytes(level, view)?,
            self.info.params.dtype,
        ))
    }

    /// [`Imposter::view_slice`] of an F16 file without widening it, for
    /// shading that reads half the bytes: borrowed from the map on
    /// little-endian hosts, else byte-swapped. `None` if an index is out of
    /// range or the file is not F16.
    pub fn view_slice_f16(&self, level: usize, view: usize) -> Option<Cow<'_, [half::f16]>> {
        if self.info.params.dtype != Dtype::F16 {
            return None;
        }
        let bytes = self.view_bytes(level, view)?;
        if cfg!(target_endian = "little") {
            if let Ok(bits) = bytemuck::try_cast_slice::<u8, u16>(bytes) {
                return Some(Cow::Borrowed(bits.reinterpret_cast()));
            }
        }
        Some(Cow::Owned(
            bytes
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]))
                .collect(),
        ))
    }

    /// The stored bytes of one view's slice of one level.
    fn view_bytes(&self, level: usize, view: usize) -> Option<&[u8]> {
        if level >= self.info.levels.len() || view >= (self.info.params.views as usize).pow(2) {
            return None;
        }
        let n = self.layout.view_len(level)? as usize;
        let size = self.info.params.dtype.size() as usize;
        Some(&self.level_bytes(level)?[view * n * size..(view + 1) * n * size])
    }

    /// The `B²` bin values of pixel `(x, y)` (row 0 at the top) of one view.
    pub fn pixel(&self, level: usize, view: usize, x: u32, y: u32) -> Option<Vec<f32>> {
        let w = *self.layout.level_res.get(level)?;
        if x >= w || y >= w {
            return None;
        }
        let b2 = (self.info.params.bins * self.info.params.bins) as usize;
        let slice = self.view_slice(level, view)?;
        let at = (y as usize * w as usize + x as usize) * b2;
        Some(slice[at..at + b2].to_vec())
    }
}

fn decode(bytes: &[u8], dtype: Dtype) -> Cow<'_, [f32]> {
    match dtype {
        Dtype::F32 => {
            if cfg!(target_endian = "little") {
                if let Ok(s) = bytemuck::try_cast_slice::<u8, f32>(bytes) {
                    return Cow::Borrowed(s);
                }
            }
            Cow::Owned(
                bytes
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect(),
            )
        }
        Dtype::F16 => Cow::Owned(
            bytes
                .chunks_exact(2)
                .map(|c| half::f16::from_le_bytes([c[0], c[1]]).to_f32())
                .collect(),
        ),
    }
}

type Parsed = (ImposterInfo, BTreeMap<String, String>, Layout);

fn parse(path: &Path, bytes: &[u8]) -> Result<Parsed> {
    let file_len = bytes.len() as u64;
    let err = |offset: u64, m: String| NdfError::format(path, Some(offset), m);
    if file_len < 8 {
        return Err(err(
            0,
            format!("file is {file_len} bytes, too short for the 8-byte header length"),
        ));
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap());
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
            format!("header length {n} runs past the end of the {file_len}-byte file (truncated?)"),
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
    let get = |k: &str| {
        metadata
            .get(k)
            .map(String::as_str)
            .ok_or_else(|| meta_err(format!("metadata has no `{k}`")))
    };
    if get(keys::FORMAT)? != FORMAT_NAME {
        return Err(meta_err(format!(
            "metadata `format` is `{}`, not `{FORMAT_NAME}`: not an ndfi imposter",
            get(keys::FORMAT)?
        )));
    }
    if get(keys::FORMAT_VERSION)? != FORMAT_VERSION {
        return Err(meta_err(format!(
            "unsupported format_version `{}` (this reader knows {FORMAT_VERSION})",
            get(keys::FORMAT_VERSION)?
        )));
    }
    let state = get(keys::STATE)?;
    if state != STATE_COMPLETE {
        return Err(NdfError::Incomplete {
            path: path.to_path_buf(),
            state: state.to_string(),
        });
    }
    fn num<T>(k: &str, v: &str, lo: T, hi: T, e: &dyn Fn(String) -> NdfError) -> Result<T>
    where
        T: std::str::FromStr + PartialOrd + std::fmt::Display,
    {
        match v.parse::<T>() {
            Ok(x) if x >= lo && x <= hi => Ok(x),
            _ => Err(e(format!(
                "metadata `{k}` = `{v}` is not a number in {lo}..={hi}"
            ))),
        }
    }
    let res = num(keys::RES, get(keys::RES)?, 1, MAX_RES, &meta_err)?;
    let views = num(keys::VIEWS, get(keys::VIEWS)?, 1, MAX_VIEWS, &meta_err)?;
    let bins = num(
        keys::BINS,
        get(keys::BINS)?,
        1,
        NormalBins::MAX_BINS,
        &meta_err,
    )?;
    let spp = num(keys::SPP, get(keys::SPP)?, 1, u32::MAX, &meta_err)?;
    let particles = num(
        keys::PARTICLES,
        get(keys::PARTICLES)?,
        0,
        u64::MAX,
        &meta_err,
    )?;
    let hemisphere = match get(keys::HEMISPHERE)? {
        "true" => true,
        "false" => false,
        v => {
            return Err(meta_err(format!(
                "metadata `hemisphere` = `{v}` is not true/false"
            )))
        }
    };
    let mapping_name = get(keys::MAPPING)?;
    let mapping = NormalMapping::from_name(mapping_name)
        .ok_or_else(|| meta_err(format!("unknown normal mapping `{mapping_name}`")))?;
    let dtype_name = get(keys::DTYPE)?;
    let dtype = Dtype::from_name(dtype_name)
        .ok_or_else(|| meta_err(format!("unknown dtype `{dtype_name}`")))?;
    let vec3 = |k: &str| -> Result<Vec3> {
        let v = get(k)?;
        let c: Vec<f64> = v
            .split_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        match c[..] {
            [x, y, z] if c.iter().all(|c| c.is_finite()) => Ok(Vec3::new(x, y, z)),
            _ => Err(meta_err(format!(
                "metadata `{k}` = `{v}` is not three finite numbers"
            ))),
        }
    };
    let center = vec3(keys::CENTER)?;
    let up = vec3(keys::UP)?;
    let radius: f64 = get(keys::RADIUS)?
        .parse()
        .ok()
        .filter(|r: &f64| r.is_finite() && *r >= 0.0)
        .ok_or_else(|| meta_err("metadata `frame_radius` is not a finite number ≥ 0".into()))?;
    let checksum_text = get(keys::CHECKSUM)?;
    let dataset_checksum = checksum_text
        .strip_prefix("fnv1a64:")
        .and_then(|h| u64::from_str_radix(h, 16).ok())
        .ok_or_else(|| {
            meta_err(format!(
                "metadata `dataset_checksum` = `{checksum_text}` is not fnv1a64:HEX"
            ))
        })?;

    let layout = Layout {
        dtype,
        views,
        bins,
        level_res: level_resolutions(res),
    };
    let offsets = layout
        .offsets()
        .ok_or_else(|| meta_err("tensor sizes overflow 64 bits".into()))?;
    let tensors = root.len() - 1;
    if tensors != offsets.len() {
        return Err(meta_err(format!(
            "header has {tensors} tensors, expected {} mip levels for res {res}",
            offsets.len()
        )));
    }
    let data_len = file_len - data_start;
    let mut levels = Vec::with_capacity(offsets.len());
    for (l, &(a, b)) in offsets.iter().enumerate() {
        let name = tensor_name(l);
        let t = root
            .get(&name)
            .ok_or_else(|| meta_err(format!("header has no tensor `{name}`")))?;
        let shape: Option<Vec<u64>> = t["shape"]
            .as_array()
            .and_then(|s| s.iter().map(Value::as_u64).collect());
        if t["dtype"].as_str() != Some(dtype.name()) {
            return Err(meta_err(format!(
                "tensor `{name}` has dtype {}, metadata says {}",
                t["dtype"],
                dtype.name()
            )));
        }
        if shape.as_deref() != Some(&layout.shape(l)[..]) {
            return Err(meta_err(format!(
                "tensor `{name}` has shape {}, expected {:?}",
                t["shape"],
                layout.shape(l)
            )));
        }
        let offs: Option<Vec<u64>> = t["data_offsets"]
            .as_array()
            .and_then(|s| s.iter().map(Value::as_u64).collect());
        if offs.as_deref() != Some(&[a, b][..]) {
            return Err(meta_err(format!(
                "tensor `{name}` has data_offsets {}, expected [{a}, {b}] (contiguous, in level order)",
                t["data_offsets"]
            )));
        }
        if b > data_len {
            return Err(err(
                data_start + data_len,
                format!(
                    "tensor `{name}` ends at byte offset {} but the file ends here (truncated)",
                    data_start + b
                ),
            ));
        }
        levels.push(LevelInfo {
            res: layout.level_res[l],
            offset: data_start + a,
            bytes: b - a,
        });
    }
    let end = offsets.last().map_or(0, |o| o.1);
    if end != data_len {
        return Err(err(
            data_start + end,
            format!("{} bytes after the last tensor", data_len - end),
        ));
    }
    let info = ImposterInfo {
        params: BakeParams {
            res,
            views,
            hemisphere,
            bins,
            spp,
            mapping,
            dtype,
            source: metadata.get(keys::SOURCE).cloned().unwrap_or_default(),
        },
        levels,
        frame: BoundingSphere { center, radius },
        up,
        dataset_checksum,
        particles,
        ndfi_version: metadata
            .get(keys::NDFI_VERSION)
            .cloned()
            .unwrap_or_default(),
        header_bytes: data_start,
    };
    Ok((info, metadata, layout))
}
