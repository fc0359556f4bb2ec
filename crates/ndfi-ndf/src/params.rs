//! [`BakeParams`]: everything that decides an imposter's contents, with
//! their limits and the memory a bake of them needs.

use ndfi_math::{NormalBins, NormalMapping, Vec3};
pub use ndfi_raycast::AoParams;

use crate::error::{NdfError, Result};
use crate::layout::{
    level_resolutions, writes_in_place, Channel, Dtype, Layout, MAX_RES, MAX_VIEWS,
    WRITE_BUFFER_BYTES,
};

/// The world's up hint for every view basis (docs/design.md §2: `+z` up).
pub const UP: Vec3 = Vec3::Z;
/// Most memory one view's slices may take (see [`BakeParams::peak_slice_bytes`]).
pub const MAX_SLICE_BYTES: u64 = 16 << 30;
/// Most samples per pixel side accepted (`S² ≤ 65 536` samples a pixel).
pub const MAX_SPP: u32 = 256;

/// How an imposter file stores its histograms (docs/design.md §5).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Repr {
    /// Every bin of every pixel, in `dtype` (format version 1).
    #[default]
    Dense,
    /// Exact integer counts of the non-zero bins only, CSR per level
    /// (format version 2): lossless, and it shades to the same bits.
    Sparse,
}

impl Repr {
    pub const ALL: [Repr; 2] = [Repr::Dense, Repr::Sparse];

    /// The name on the command line (`--repr`) and in the metadata.
    pub fn name(self) -> &'static str {
        match self {
            Repr::Dense => "dense",
            Repr::Sparse => "sparse",
        }
    }
    pub fn from_name(s: &str) -> Option<Repr> {
        Repr::ALL.into_iter().find(|r| r.name() == s)
    }
}

/// Everything that decides an imposter's contents.
#[derive(Clone, Debug, PartialEq)]
pub struct BakeParams {
    /// Imposter side `W` in pixels at level 0. Any `W ≥ 1`; levels halve it
    /// rounding down (an odd side drops its last row and column), to 1×1.
    pub res: u32,
    /// View cells per side `V` of the octahedral grid (`V²` views).
    pub views: u32,
    /// Views over the upper hemisphere only, instead of the full sphere.
    pub hemisphere: bool,
    /// Normal bins per side `B` (`B²` bins a pixel).
    pub bins: u32,
    /// Samples per pixel side `S` (`S²` stratified samples a pixel).
    pub spp: u32,
    pub mapping: NormalMapping,
    pub dtype: Dtype,
    /// Colour sums beside the counts (docs/design.md §3.9): per bin the
    /// summed linear albedo of its samples over `S²`.
    pub color: bool,
    /// How the file stores the histograms (docs/design.md §5.1.1).
    pub repr: Repr,
    /// Name of the dataset's file, recorded in the metadata (may be empty).
    pub source: String,
    /// The colouring's legend (`ndfi_color::Legend::to_metadata`), kept as
    /// the `color_legend` metadata for `ndfi shade --legend`.
    pub color_legend: Option<String>,
    /// The linear RGB colour every particle shares, multiplied into each
    /// bin's diffuse part when shading (docs/design.md §3.9): one colour is
    /// a tint, not per-bin sums. White with `color`, whose sums hold the
    /// colours.
    pub tint: [f32; 3],
    /// Ambient occlusion sums beside the counts (docs/design.md §4.10):
    /// per bin the summed occlusion of its samples (and occlusion × albedo
    /// with `color`), estimated as these parameters say.
    pub ao: Option<AoParams>,
}

impl Default for BakeParams {
    fn default() -> Self {
        BakeParams {
            res: 256,
            views: 8,
            hemisphere: false,
            bins: 8,
            spp: 4,
            // E2 of `docs/eval/REPORT.md`: at equal B ≥ 8 the equal-area map
            // shades closer to the ground truth (RMSE) and wastes no bins.
            mapping: NormalMapping::EqualArea,
            dtype: Dtype::F32,
            color: false,
            repr: Repr::Dense,
            source: String::new(),
            color_legend: None,
            tint: [1.0; 3],
            ao: None,
        }
    }
}

impl BakeParams {
    /// Checks every field's range and that the file's size fits in 64 bits.
    pub fn validate(&self) -> Result<()> {
        let check = |name: &str, v: u32, hi: u32| {
            if (1..=hi).contains(&v) {
                Ok(())
            } else {
                Err(NdfError::Params(format!(
                    "{name} = {v} is outside 1..={hi}"
                )))
            }
        };
        check("res", self.res, MAX_RES)?;
        check("views", self.views, MAX_VIEWS)?;
        check("bins", self.bins, NormalBins::MAX_BINS)?;
        check("spp", self.spp, MAX_SPP)?;
        if self.repr == Repr::Sparse && self.dtype != Dtype::F32 {
            return Err(NdfError::Params(format!(
                "a sparse file stores exact integer counts and f32 colour sums; dtype {} \
                 applies to dense files only",
                self.dtype.arg()
            )));
        }
        // Any finite colour the ground truth would tint with (float colours
        // are not clamped there either).
        if !self.tint.iter().all(|c| c.is_finite()) {
            return Err(NdfError::Params(format!(
                "tint {:?} is not three finite numbers",
                self.tint
            )));
        }
        if let Some(ao) = &self.ao {
            ao.validate().map_err(NdfError::Params)?;
        }
        if self.color && self.tint != [1.0; 3] {
            return Err(NdfError::Params(
                "a coloured bake holds its colours per bin; its tint is white".into(),
            ));
        }
        if self.file_data_bytes().is_none() {
            return Err(NdfError::Params("imposter size overflows 64 bits".into()));
        }
        if self.peak_slice_bytes() > MAX_SLICE_BYTES {
            return Err(NdfError::Params(format!(
                "one view slice of every level needs {} bytes, above the limit of {MAX_SLICE_BYTES}",
                self.peak_slice_bytes()
            )));
        }
        Ok(())
    }

    pub(crate) fn layout(&self) -> Layout {
        Layout {
            dtype: self.dtype,
            views: self.views,
            bins: self.bins,
            level_res: level_resolutions(self.res),
            channels: self.channels(),
        }
    }

    /// The channels the bake carries beside the counts, in file order.
    pub fn channels(&self) -> Vec<Channel> {
        Channel::carried(self.color, self.ao.is_some())
    }

    /// Bytes the sparse writer holds besides the slices: one view's encoded
    /// bytes in both forms (at most about `17·W²·B²`, in practice a few per
    /// cent), 2 a bin and 2 more a bin for the channels.
    pub(crate) fn sparse_writer_bytes(&self) -> u64 {
        let channels = !self.channels().is_empty() as u64;
        (self.res as u64).pow(2) * (self.bins as u64).pow(2) * (2 + 2 * channels)
    }

    /// Bytes of tensor data of the dense form (excluding the header): a
    /// dense file's size, a sparse file's upper reference (its size depends
    /// on the data).
    pub fn file_data_bytes(&self) -> Option<u64> {
        self.layout().offsets()?.last().map(|o| o.1)
    }

    /// Peak bytes the bake holds besides the scene: two views' f32 slices of
    /// every level (one sampled while the other is written, [`bake_views`])
    /// with their maps of known-zero pixels at levels 0 and 1 (a byte a
    /// pixel), `2·(Σ_l W_l²·B²·4 + W² + ⌊W/2⌋²) ≈ 2·((4/3)·W²·B²·4 + 1.25·W²)`,
    /// plus a 1 MiB conversion buffer for F16 (F32 is written from the slices
    /// themselves). At the defaults (W 256, B 8) that is about 43 MiB; colour
    /// adds three sums to every count (about 4× the slices). A sparse bake
    /// keeps level 0 only (3/4 of that) and adds one encoded view
    /// (`sparse_writer_bytes`, 8 MiB at the defaults).
    pub fn peak_slice_bytes(&self) -> u64 {
        let layout = self.layout();
        let buffer = if writes_in_place(self.dtype) {
            0
        } else {
            WRITE_BUFFER_BYTES as u64
        };
        let w = self.res as u64;
        let zero_maps = (w * w).saturating_add((w / 2) * (w / 2));
        // A sparse bake keeps level 0 only (its counts and colour sums).
        let levels = layout.level_res.len();
        let kept = |t: &usize| self.repr == Repr::Dense || t.is_multiple_of(levels);
        (0..layout.tensor_count())
            .filter(kept)
            .map(|t| layout.view_len(t).unwrap_or(u64::MAX).saturating_mul(4))
            .fold(zero_maps, u64::saturating_add)
            .saturating_mul(BUFFER_SETS as u64)
            .saturating_add(buffer)
            .saturating_add(match self.repr {
                Repr::Dense => 0,
                Repr::Sparse => self.sparse_writer_bytes(),
            })
    }
}

/// Level buffers in use at once: one view is sampled into one set while
/// the consumer still holds the previous view's.
pub(crate) const BUFFER_SETS: usize = 2;
