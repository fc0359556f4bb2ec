//! The tensor layout of an imposter file (docs/design.md §5): element
//! types, the mip chain's sides, the channels beside the counts, and every
//! dense tensor's shape, size and offset. Writer, reader and the bake's
//! memory estimate all size from here.

use crate::container::TensorEntry;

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

/// A linear per-bin sum carried beside the counts (docs/design.md §3.9):
/// every sample adds its `width` values to its bin, and the sums are
/// divided, mipped, stored and shaded as the counts are (the film module).
/// A file holds the channels its bake asked for, in this order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// The hit particle's linear albedo (RGB): what colour tints the
    /// diffuse part of each bin's radiance by.
    Albedo,
    /// The sample's ambient occlusion `A` (docs/design.md §4.10): what
    /// scales the ambient and environment part of its bin's radiance.
    Occlusion,
    /// `A` times the albedo (RGB): the occluded, tinted part, summed per
    /// sample because a product of per-bin means is biased wherever colour
    /// and occlusion vary together inside a bin.
    OcclusionAlbedo,
}

impl Channel {
    pub const ALL: [Channel; 3] = [
        Channel::Albedo,
        Channel::Occlusion,
        Channel::OcclusionAlbedo,
    ];

    /// Values a sample adds.
    pub fn width(self) -> usize {
        match self {
            Channel::Albedo | Channel::OcclusionAlbedo => 3,
            Channel::Occlusion => 1,
        }
    }

    /// The channels a film with colour sums (`color`) and occlusion (`ao`)
    /// carries, in file order: the one rule of the bake and the live NDF.
    pub fn carried(color: bool, ao: bool) -> Vec<Channel> {
        Channel::ALL
            .into_iter()
            .filter(|c| match c {
                Channel::Albedo => color,
                Channel::Occlusion => ao,
                Channel::OcclusionAlbedo => color && ao,
            })
            .collect()
    }

    /// Whether each sample's values are multiplied by its occlusion.
    pub fn occluded(self) -> bool {
        matches!(self, Channel::Occlusion | Channel::OcclusionAlbedo)
    }

    /// Whether its values are (or include) the hit particle's albedo.
    pub fn colored(self) -> bool {
        matches!(self, Channel::Albedo | Channel::OcclusionAlbedo)
    }

    /// The stem of its tensors' names: `{stem}{l}` in a dense file,
    /// `level0.{stem}` in a sparse one.
    pub fn stem(self) -> &'static str {
        match self {
            Channel::Albedo => "color",
            Channel::Occlusion => "ao",
            Channel::OcclusionAlbedo => "ao_color",
        }
    }
}

/// Sizes of every tensor, from the bake parameters; shared by writer and
/// reader. Tensor `t` of `0..tensor_count()`: the counts of level `t`, then
/// each channel's sums of every level, channel after channel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct Layout {
    pub dtype: Dtype,
    pub views: u32,
    pub bins: u32,
    pub level_res: Vec<u32>,
    /// The channels beside the counts (docs/design.md §5.1).
    pub channels: Vec<Channel>,
}

impl Layout {
    /// Tensors in the file: one per level, and one per level per channel.
    pub fn tensor_count(&self) -> usize {
        self.level_res.len() * (1 + self.channels.len())
    }
    /// The level tensor `t` belongs to, and its channel (`None`: counts).
    fn level_channel(&self, t: usize) -> (usize, Option<Channel>) {
        let l = self.level_res.len();
        match t.checked_sub(l) {
            None => (t, None),
            Some(c) => (c % l, Some(self.channels[c / l])),
        }
    }
    /// Values a pixel's bin holds in tensor `t`.
    fn width(&self, t: usize) -> u64 {
        self.level_channel(t).1.map_or(1, |c| c.width() as u64)
    }
    /// Elements in one view's slice of tensor `t`, or `None` on overflow.
    pub fn view_len(&self, t: usize) -> Option<u64> {
        let (l, ch) = (self.level_channel(t).0, self.width(t));
        let w = self.level_res[l] as u64;
        let b = self.bins as u64;
        w.checked_mul(w)?
            .checked_mul(b.checked_mul(b)?)?
            .checked_mul(ch)
    }
    /// `[V, V, W, W, B, B]` for counts, `[V, V, W, W, width, B, B]` for a
    /// channel (colour: `width` 3).
    pub fn shape(&self, t: usize) -> Vec<u64> {
        let (l, channel) = self.level_channel(t);
        let (v, w, b) = (
            self.views as u64,
            self.level_res[l] as u64,
            self.bins as u64,
        );
        match channel {
            None => vec![v, v, w, w, b, b],
            Some(c) => vec![v, v, w, w, c.width() as u64, b, b],
        }
    }
    /// Bytes of tensor `t`, or `None` on overflow.
    pub fn level_bytes(&self, t: usize) -> Option<u64> {
        let v = self.views as u64;
        self.view_len(t)?
            .checked_mul(v * v)?
            .checked_mul(self.dtype.size())
    }
    /// The header's name of tensor `t`: `level{l}`, or the channel's
    /// `{stem}{l}` (`color{l}`).
    pub fn tensor_name(&self, t: usize) -> String {
        match self.level_channel(t) {
            (l, None) => format!("level{l}"),
            (l, Some(c)) => format!("{}{l}", c.stem()),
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
