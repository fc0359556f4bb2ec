//! The imposter file (docs/design.md §5): a safetensors file, so that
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
//! The file is written under [`partial_path`] of `OUT` (`out.partial.ndf`)
//! with metadata `state = "partial"`; only after every slice is written is
//! the header rewritten with `state = "complete"` (same length: the JSON is
//! padded), the file synced and renamed to `OUT`. The reader refuses
//! anything not `complete`.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use half::slice::HalfBitsSliceExt;
use ndfi_atomic::AtomicFile;
use ndfi_particles::mmap::{map_file, Mmap};

use crate::container::header_json;
use crate::error::{NdfError, Result};
use crate::header::{keys, parse, ImposterInfo, LevelInfo, Storage, STATE_COMPLETE, STATE_PARTIAL};
use crate::layout::{
    writes_in_place, Channel, Dtype, Layout, SYNC_EVERY_BYTES, WRITE_BUFFER_BYTES,
};
use crate::params::{BakeParams, Repr};
use crate::sparse::layout::check_contents;
use crate::sparse::read::SliceRef;
use crate::sparse::write::SparseWriter;

/// The temporary name a bake writes to before the rename (the one scheme of
/// `ndfi_atomic`).
pub use ndfi_atomic::partial_path;

/// Streams one imposter to [`partial_path`] of `OUT`, then commits it to `OUT`.
pub(crate) struct ImposterWriter {
    file: AtomicFile,
    layout: Layout,
    offsets: Vec<(u64, u64)>,
    data_start: u64,
    final_header: Vec<u8>,
    buf: Vec<u8>,
    /// Bytes written since the last sync.
    unsynced: u64,
}

impl ImposterWriter {
    /// `meta` must not contain `state`; the writer owns that key.
    pub fn create(path: &Path, mut meta: BTreeMap<String, String>, layout: Layout) -> Result<Self> {
        let overflow = || NdfError::Params("imposter size overflows 64 bits".into());
        let offsets = layout.offsets().ok_or_else(overflow)?;
        let tensors = layout.tensors().ok_or_else(overflow)?;
        meta.insert(keys::STATE.into(), STATE_COMPLETE.into());
        let final_header = header_json(&meta, &tensors, 0);
        meta.insert(keys::STATE.into(), STATE_PARTIAL.into());
        let partial_header = header_json(&meta, &tensors, final_header.len());
        // Both lengths are padded to the same multiple of 8, so the final
        // header can overwrite the partial one in place.
        assert_eq!(partial_header.len(), final_header.len());
        let mut file =
            AtomicFile::create(path).map_err(|e| NdfError::io(&partial_path(path), e))?;
        let data_start = 8 + final_header.len() as u64;
        let total = data_start + offsets.last().map_or(0, |o| o.1);
        let f = file.file();
        f.write_all(&(final_header.len() as u64).to_le_bytes())
            .and_then(|_| f.write_all(&partial_header))
            .and_then(|_| f.set_len(total))
            .map_err(|e| NdfError::io(file.tmp_path(), e))?;
        Ok(ImposterWriter {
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

    fn io(&self) -> impl Fn(std::io::Error) -> NdfError + '_ {
        |e| NdfError::io(self.file.tmp_path(), e)
    }

    /// Writes view `view`'s slice of level `level` at its offset: F32 on a
    /// little-endian host as the slice's own bytes in one write, else
    /// converted through a bounded buffer.
    pub fn write_view(&mut self, level: usize, view: usize, data: &[f32]) -> Result<()> {
        let n = self.layout.view_len(level).expect("checked in create");
        assert_eq!(data.len() as u64, n, "slice length of level {level}");
        let size = self.layout.dtype.size();
        let at = self.data_start + self.offsets[level].0 + view as u64 * n * size;
        let tmp = self.file.tmp_path().to_path_buf();
        let io = |e| NdfError::io(&tmp, e);
        let file = self.file.file();
        file.seek(SeekFrom::Start(at)).map_err(io)?;
        if writes_in_place(self.layout.dtype) {
            file.write_all(bytemuck::cast_slice(data)).map_err(io)?;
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
                file.write_all(&self.buf).map_err(io)?;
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
            let r = self.file.file().sync_data();
            r.map_err(self.io())?;
        }
        Ok(())
    }

    /// Marks the file complete and commits it (sync, rename); on a failure
    /// the partial file is removed.
    pub fn finish(mut self) -> Result<()> {
        let header = std::mem::take(&mut self.final_header);
        let f = self.file.file();
        let r = f
            .seek(SeekFrom::Start(8))
            .and_then(|_| f.write_all(&header));
        r.map_err(self.io())?;
        let path = self.file.path().to_path_buf();
        self.file.commit().map_err(|e| NdfError::io(&path, e))
    }

    /// Removes the partial file after a failure.
    pub fn abandon(self) {
        drop(self.file);
    }
}

/// The writer of either representation, as the bake and `convert` use it:
/// the dense slices of each view in file order (counts of every level,
/// then each channel's; a sparse writer takes level 0's only), in view
/// order.
pub(crate) enum ImposterSink {
    Dense(ImposterWriter),
    Sparse(SparseWriter),
}

impl ImposterSink {
    /// `meta` must not contain `state`; the writer owns that key.
    pub fn create(
        path: &Path,
        meta: BTreeMap<String, String>,
        params: &BakeParams,
    ) -> Result<Self> {
        Ok(match params.repr {
            Repr::Dense => {
                ImposterSink::Dense(ImposterWriter::create(path, meta, params.layout())?)
            }
            Repr::Sparse => ImposterSink::Sparse(SparseWriter::create(path, meta, params)?),
        })
    }
    pub fn write_view(&mut self, view: usize, tensors: &[&[f32]]) -> Result<()> {
        match self {
            ImposterSink::Dense(w) => tensors
                .iter()
                .enumerate()
                .try_for_each(|(t, data)| w.write_view(t, view, data)),
            // Level 0 only, then each channel's (see `ViewConsumer`).
            ImposterSink::Sparse(w) => w.write_view(view, tensors[0], &tensors[1..]),
        }
    }
    pub fn finish(self) -> Result<()> {
        match self {
            ImposterSink::Dense(w) => w.finish(),
            ImposterSink::Sparse(w) => w.finish(),
        }
    }
    /// Removes the partial file after a failure.
    pub fn abandon(self) {
        match self {
            ImposterSink::Dense(w) => w.abandon(),
            ImposterSink::Sparse(w) => w.abandon(),
        }
    }
}

/// A validated, memory-mapped imposter file.
pub struct Imposter {
    path: PathBuf,
    map: Mmap,
    info: ImposterInfo,
    metadata: BTreeMap<String, String>,
    storage: Storage,
    /// A sparse file's recently decoded coarse slices (see
    /// [`Imposter::decoded_slice`]).
    decoded: std::sync::Mutex<Vec<Decoded>>,
    /// Whether shading weighs the ambient and environment light by the
    /// file's occlusion sums (where it has them).
    occlusion_on: bool,
}

/// One decoded slice of the cache: `(level, view, channel or counts)` and
/// its values.
type Decoded = ((usize, usize, Option<Channel>), std::sync::Arc<Vec<f32>>);

/// Most bytes of decoded coarse slices a sparse [`Imposter`] keeps, so that
/// shading the same view again (relighting) reads f32 at the dense file's
/// speed instead of summing level 0 again: 256 MiB, a level-1 slice of a
/// W 1024, B 8 bake four times over.
pub const DECODED_CACHE_BYTES: usize = 256 << 20;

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
    /// parameters and against the bytes actually present; for a sparse file
    /// also every row start, bin and count (one pass over the file), so that
    /// no later read can go out of bounds.
    pub fn open(path: impl AsRef<Path>) -> Result<Imposter> {
        let path = path.as_ref();
        let map = map_file(path).map_err(|e| NdfError::io(path, e))?;
        let (info, metadata, storage) = parse(path, &map)?;
        if let Storage::Sparse(d) = &storage {
            check_contents(path, &map, d, &info.params)?;
        }
        Ok(Imposter {
            path: path.to_path_buf(),
            map,
            info,
            metadata,
            storage,
            decoded: Default::default(),
            occlusion_on: true,
        })
    }

    /// Shades with the file's ambient occlusion (the default where it has
    /// it), or without (`false`: the counts and colour alone, as a bake
    /// without `--ao` would shade).
    pub fn set_occlusion(&mut self, on: bool) {
        self.occlusion_on = on;
    }

    /// Whether shading applies ambient occlusion: the file has the sums and
    /// they are not switched off.
    pub fn shades_occlusion(&self) -> bool {
        self.occlusion_on && self.has(Channel::Occlusion)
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

    /// The raw little-endian bytes of level `level` of a dense file (`None`
    /// for a sparse one, whose level is several tensors).
    pub fn level_bytes(&self, level: usize) -> Option<&[u8]> {
        let Storage::Dense(_) = self.storage else {
            return None;
        };
        let l = self.info.levels.get(level)?;
        Some(&self.map[l.offset as usize..(l.offset + l.bytes) as usize])
    }

    /// View `view`'s slice of level `level` (`[W_l, W_l, B, B]`, row-major):
    /// borrowed from the map for F32 on little-endian hosts, else converted;
    /// decoded from a sparse file (the same bits its dense twin holds).
    /// `None` if either index is out of range.
    pub fn view_slice(&self, level: usize, view: usize) -> Option<Cow<'_, [f32]>> {
        if let Some(s) = self.sparse_slice(level, view) {
            return Some(Cow::Owned(s.dense(level)));
        }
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
        if self.info.params.dtype != Dtype::F16 || self.is_sparse() {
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

    /// View `view`'s sums of `channel` at level `level` (`[W_l, W_l, width,
    /// B, B]`, value-major within a pixel), as [`Self::view_slice`]. `None`
    /// if an index is out of range or the file does not carry the channel.
    pub fn channel_slice(
        &self,
        channel: Channel,
        level: usize,
        view: usize,
    ) -> Option<Cow<'_, [f32]>> {
        if let Some(s) = self.sparse_slice(level, view) {
            self.has(channel).then_some(())?;
            return Some(Cow::Owned(s.dense_channel(channel, level)));
        }
        let l = self.info.levels_of(channel).get(level)?;
        let t = self.tensor_index(channel)? + level;
        let bytes = self.tensor_view_bytes(t, l, view)?;
        Some(decode(bytes, self.info.params.dtype))
    }

    /// View `view`'s colour sums of level `level` (`[W_l, W_l, 3, B, B]`,
    /// channel-major within a pixel), as [`Self::view_slice`]. `None` if an
    /// index is out of range or the file has no colour.
    pub fn color_slice(&self, level: usize, view: usize) -> Option<Cow<'_, [f32]>> {
        self.channel_slice(Channel::Albedo, level, view)
    }

    /// Whether the file carries `channel`'s sums.
    pub fn has(&self, channel: Channel) -> bool {
        !self.info.levels_of(channel).is_empty()
    }

    /// The index of `channel`'s first tensor (its level 0) in a dense file.
    fn tensor_index(&self, channel: Channel) -> Option<usize> {
        let n = self.info.levels.len();
        let k = self
            .info
            .channel_levels
            .iter()
            .position(|(c, _)| *c == channel)?;
        Some(n * (1 + k))
    }

    /// A sparse file's level `level` (≥ 1) of view `view` decoded to dense
    /// f32, from a small most-recently-used cache of at most
    /// [`DECODED_CACHE_BYTES`] (a slice larger than that is decoded every
    /// time). `None` for a dense file, level 0, or an index out of range.
    pub(crate) fn decoded_slice(
        &self,
        level: usize,
        view: usize,
    ) -> Option<std::sync::Arc<Vec<f32>>> {
        let s = self.sparse_slice(level, view).filter(|_| level > 0)?;
        self.cached((level, view, None), || s.dense(level))
    }

    /// [`Self::decoded_slice`] of `channel`'s sums (`None` without it).
    pub(crate) fn decoded_channel_slice(
        &self,
        channel: Channel,
        level: usize,
        view: usize,
    ) -> Option<std::sync::Arc<Vec<f32>>> {
        let s = self.sparse_slice(level, view).filter(|_| level > 0)?;
        self.has(channel).then_some(())?;
        self.cached((level, view, Some(channel)), || {
            s.dense_channel(channel, level)
        })
    }

    /// The cache entry `key`, made by `decode` if missing.
    fn cached(
        &self,
        key: (usize, usize, Option<Channel>),
        decode: impl FnOnce() -> Vec<f32>,
    ) -> Option<std::sync::Arc<Vec<f32>>> {
        let mut cache = self.decoded.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(at) = cache.iter().position(|(k, _)| *k == key) {
            let hit = cache.remove(at);
            let slice = hit.1.clone();
            cache.push(hit);
            return Some(slice);
        }
        drop(cache);
        let slice = std::sync::Arc::new(decode());
        let bytes = |c: &[Decoded]| -> usize { c.iter().map(|(_, v)| v.len() * 4).sum() };
        let mut cache = self.decoded.lock().unwrap_or_else(|e| e.into_inner());
        if slice.len() * 4 <= DECODED_CACHE_BYTES {
            while bytes(&cache) + slice.len() * 4 > DECODED_CACHE_BYTES {
                cache.remove(0);
            }
            cache.push((key, slice.clone()));
        }
        Some(slice)
    }

    /// Whether the file is sparse (docs/design.md §5.1.1).
    pub fn is_sparse(&self) -> bool {
        matches!(self.storage, Storage::Sparse(_))
    }

    fn b2(&self) -> usize {
        (self.info.params.bins as usize).pow(2)
    }

    /// A sparse file's view (`None` for dense, or either index out of
    /// range).
    pub(crate) fn sparse_slice(&self, level: usize, view: usize) -> Option<SliceRef<'_>> {
        let Storage::Sparse(d) = &self.storage else {
            return None;
        };
        if view >= (self.info.params.views as usize).pow(2) || level >= self.info.levels.len() {
            return None;
        }
        Some(SliceRef::new(&self.map, d, &self.info.params, view))
    }

    /// The stored bytes of one view's slice of one level.
    fn view_bytes(&self, level: usize, view: usize) -> Option<&[u8]> {
        self.tensor_view_bytes(level, self.info.levels.get(level)?, view)
    }

    /// The stored bytes of one view's slice of tensor `t` (found at `l`).
    fn tensor_view_bytes(&self, t: usize, l: &LevelInfo, view: usize) -> Option<&[u8]> {
        let Storage::Dense(layout) = &self.storage else {
            return None;
        };
        if view >= (self.info.params.views as usize).pow(2) {
            return None;
        }
        let n = layout.view_len(t)? as usize;
        let size = self.info.params.dtype.size() as usize;
        let tensor = &self.map[l.offset as usize..(l.offset + l.bytes) as usize];
        Some(&tensor[view * n * size..(view + 1) * n * size])
    }

    /// The `B²` bin values of pixel `(x, y)` (row 0 at the top) of one view.
    pub fn pixel(&self, level: usize, view: usize, x: u32, y: u32) -> Option<Vec<f32>> {
        let w = self.info.levels.get(level)?.res;
        if x >= w || y >= w {
            return None;
        }
        let b2 = self.b2();
        if let Some(s) = self.sparse_slice(level, view) {
            let mut out = vec![0.0; b2];
            s.pixel_into(level, x as usize, y as usize, &mut out);
            return Some(out);
        }
        let slice = self.view_slice(level, view)?;
        let at = (y as usize * w as usize + x as usize) * b2;
        Some(slice[at..at + b2].to_vec())
    }

    /// [`Self::pixel`] of view cell `(i, j)` of the octahedral grid, with an
    /// error that says which index is outside the file (for `ndfi ndf-dump`
    /// and the Python package).
    pub fn histogram(
        &self,
        level: usize,
        (i, j): (u32, u32),
        (x, y): (u32, u32),
    ) -> Result<Vec<f32>> {
        let info = &self.info;
        let v = info.params.views;
        let bad = |m: String| Err(NdfError::OutOfRange(m));
        if i >= v || j >= v {
            return bad(format!("view {i},{j} is outside the {v}×{v} view grid"));
        }
        let Some(l) = info.levels.get(level) else {
            return bad(format!(
                "level {level} does not exist (the file has levels 0..={})",
                info.levels.len() - 1
            ));
        };
        if x >= l.res || y >= l.res {
            return bad(format!(
                "pixel {x},{y} is outside level {level} ({0}×{0})",
                l.res
            ));
        }
        // Views are stored row-major over (i, j) as the bake wrote them.
        let view = (j * v + i) as usize;
        self.pixel(level, view, x, y)
            .ok_or_else(|| NdfError::OutOfRange(format!("view {i},{j} is missing from the file")))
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
