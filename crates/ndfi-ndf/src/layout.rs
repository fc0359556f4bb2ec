//! The tensor layout of an imposter file (docs/design.md §5): element
//! types, the mip chain's sides and every tensor's shape, size and offset.
//! Writer, reader and the bake's memory estimate all size from here.

use crate::header::TensorEntry;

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
    pub const ALL: [Dtype; 2] = [Dtype::F32, Dtype::F16];

    /// The name on the command line (`--dtype`): the safetensors name in
    /// lower case.
    pub fn arg(self) -> &'static str {
        match self {
            Dtype::F32 => "f32",
            Dtype::F16 => "f16",
        }
    }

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

/// `(width, height)` of every level of a `w × h` view: halved, rounding
/// down, while both sides are at least 2 (a square side gives
/// [`level_resolutions`]).
pub fn level_sizes(w: u32, h: u32) -> Vec<(u32, u32)> {
    let mut out = vec![(w.max(1), h.max(1))];
    while let Some(&(a, b)) = out.last().filter(|(a, b)| *a >= 2 && *b >= 2) {
        out.push((a / 2, b / 2));
    }
    out
}

/// Sizes of every tensor, from the bake parameters; shared by writer and
/// reader. Tensor `t` of `0..tensor_count()`: the counts of level `t`, then
/// (with colour) the colour sums of level `t − L` (`L` levels).
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    pub dtype: Dtype,
    pub views: u32,
    pub bins: u32,
    pub level_res: Vec<u32>,
    /// Colour sums beside the counts (docs/design.md §5.1).
    pub color: bool,
}

impl Layout {
    /// Tensors in the file: one per level, twice that with colour.
    pub fn tensor_count(&self) -> usize {
        self.level_res.len() * (1 + self.color as usize)
    }
    /// The level tensor `t` belongs to, and its channels (1 counts, 3 colour).
    fn level_channels(&self, t: usize) -> (usize, u64) {
        let l = self.level_res.len();
        if t < l {
            (t, 1)
        } else {
            (t - l, 3)
        }
    }
    /// Elements in one view's slice of tensor `t`, or `None` on overflow.
    pub fn view_len(&self, t: usize) -> Option<u64> {
        let (l, ch) = self.level_channels(t);
        let w = self.level_res[l] as u64;
        let b = self.bins as u64;
        w.checked_mul(w)?
            .checked_mul(b.checked_mul(b)?)?
            .checked_mul(ch)
    }
    /// `[V, V, W, W, B, B]` for counts, `[V, V, W, W, 3, B, B]` for colour.
    pub fn shape(&self, t: usize) -> Vec<u64> {
        let (l, ch) = self.level_channels(t);
        let (v, w, b) = (
            self.views as u64,
            self.level_res[l] as u64,
            self.bins as u64,
        );
        if ch == 1 {
            vec![v, v, w, w, b, b]
        } else {
            vec![v, v, w, w, ch, b, b]
        }
    }
    /// Bytes of tensor `t`, or `None` on overflow.
    pub fn level_bytes(&self, t: usize) -> Option<u64> {
        let v = self.views as u64;
        self.view_len(t)?
            .checked_mul(v * v)?
            .checked_mul(self.dtype.size())
    }
    /// The header's name of tensor `t`: `level{l}`, or `color{l}`.
    pub fn tensor_name(&self, t: usize) -> String {
        match self.level_channels(t) {
            (l, 1) => format!("level{l}"),
            (l, _) => format!("color{l}"),
        }
    }
    /// The header's tensor table, in file order. `None` on overflow.
    pub(crate) fn tensors(&self) -> Option<Vec<TensorEntry>> {
        (0..self.tensor_count())
            .map(|t| {
                Some(TensorEntry {
                    name: self.tensor_name(t),
                    dtype: self.dtype.name(),
                    shape: self.shape(t),
                    bytes: self.level_bytes(t)?,
                })
            })
            .collect()
    }
    /// `(start, end)` of each tensor relative to the data section.
    pub fn offsets(&self) -> Option<Vec<(u64, u64)>> {
        let mut at = 0u64;
        let mut out = Vec::with_capacity(self.tensor_count());
        for t in 0..self.tensor_count() {
            let end = at.checked_add(self.level_bytes(t)?)?;
            out.push((at, end));
            at = end;
        }
        Some(out)
    }
}

/// Most bytes [`ImposterWriter`] converts at a time (F16, or a big-endian host).
pub(crate) const WRITE_BUFFER_BYTES: usize = 1 << 20;

/// Data [`ImposterWriter`] lets accumulate in the page cache before it syncs.
pub(crate) const SYNC_EVERY_BYTES: u64 = 64 << 20;

/// Whether [`ImposterWriter`] writes a slice of `dtype` from its own bytes,
/// without [`WRITE_BUFFER_BYTES`] of conversion buffer.
pub(crate) fn writes_in_place(dtype: Dtype) -> bool {
    dtype == Dtype::F32 && cfg!(target_endian = "little")
}
