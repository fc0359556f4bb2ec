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
    /// The header's tensor table: one tensor per level, in level order.
    /// `None` on overflow.
    pub(crate) fn tensors(&self) -> Option<Vec<TensorEntry>> {
        (0..self.level_res.len())
            .map(|l| {
                Some(TensorEntry {
                    name: tensor_name(l),
                    dtype: self.dtype.name(),
                    shape: self.shape(l).to_vec(),
                    bytes: self.level_bytes(l)?,
                })
            })
            .collect()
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

pub(crate) fn tensor_name(l: usize) -> String {
    format!("level{l}")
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
