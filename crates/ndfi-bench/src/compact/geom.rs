//! The imposter being compressed: its level sides, bins and samples, and
//! the integer widths its exact counts need.

use ndfi::math::NormalBins;
use ndfi::ndf::level_resolutions;
use rayon::prelude::*;

/// Sides, bins and samples of the imposter being compressed.
#[derive(Clone, Debug)]
pub(super) struct Geom {
    /// `W_l` of every level, finest first.
    pub sides: Vec<usize>,
    /// `B` (bins per side).
    pub b: usize,
    /// `S²`.
    pub spp2: u64,
}

impl Geom {
    pub fn new(res: u32, bins: u32, spp: u32) -> Geom {
        Geom {
            sides: level_resolutions(res)
                .into_iter()
                .map(|s| s as usize)
                .collect(),
            b: bins as usize,
            spp2: (spp as u64).pow(2),
        }
    }
    pub(super) fn b2(&self) -> usize {
        self.b * self.b
    }
    pub(super) fn levels(&self) -> usize {
        self.sides.len()
    }
    pub(super) fn pixels(&self, l: usize) -> usize {
        self.sides[l] * self.sides[l]
    }
    /// `S²·4^l`: samples in one pixel of level `l`, so a bin's value there
    /// is `count/scale` exactly.
    pub(super) fn scale(&self, l: usize) -> u64 {
        self.spp2 << (2 * l)
    }
    /// Dense f32 bytes of one view, every level.
    pub(super) fn dense_bytes(&self, dtype_bytes: u64) -> u64 {
        (0..self.levels())
            .map(|l| (self.pixels(l) * self.b2()) as u64 * dtype_bytes)
            .sum()
    }
}

/// Bytes of the smallest of u8/u16/u32/u64 that holds `max`.
pub(super) fn uint_bytes(max: u64) -> u64 {
    if max <= u8::MAX as u64 {
        1
    } else if max <= u16::MAX as u64 {
        2
    } else if max <= u32::MAX as u64 {
        4
    } else {
        8
    }
}

/// Bytes of a bin index: u8 for up to 256 bins, else u16.
pub(super) fn index_bytes(b2: usize) -> u64 {
    if b2 <= 256 {
        1
    } else {
        2
    }
}

/// Hits per pixel of a level (`round(Σ_b NDF·scale)`), exact.
pub(super) fn coverage_counts(slice: &[f32], b2: usize, scale: u64) -> Vec<u64> {
    slice
        .par_chunks(b2)
        .map(|px| (px.iter().map(|&v| v as f64).sum::<f64>() * scale as f64).round() as u64)
        .collect()
}

/// The distribution of a constant density over the disc: each bin's area.
pub(super) fn area_distribution(bins: &NormalBins) -> Vec<f64> {
    (0..bins.len() as u32)
        .map(|b| bins.area_fraction(b))
        .collect()
}
