//! The candidates: every compact form, its size and its encode/decode of
//! one view's levels.

use std::time::Instant;

use half::f16;
use half::slice::HalfFloatSliceExt;
use ndfi::math::NormalBins;
use ndfi::ndf::downsample_ndf;
use rayon::prelude::*;

use super::gauss::{gauss_fit, gauss_quantize, gauss_render, Lobe, LOBES};
use super::geom::{coverage_counts, index_bytes, uint_bytes, Geom};
use super::lean::{lean_lobe, lean_moments, Plane};
use super::linear::Basis;
use super::quant::{quantize, Quant, TILE};
use super::sparse::Csr;

pub(super) enum Codec {
    DenseF32,
    DenseF16,
    Sparse,
    /// Level 0 only, mips summed when read (ndfi-ndf's sparse file):
    /// `samples` stores the bin of every hit sample, else each non-empty
    /// bin once with its count.
    SparseLevel0 {
        samples: bool,
    },
    Linear {
        name: String,
        basis: Basis,
        quant: Quant,
    },
    Lean,
    Gauss,
}

impl Codec {
    pub fn name(&self) -> String {
        match self {
            Codec::DenseF32 => "dense f32".into(),
            Codec::DenseF16 => "dense f16".into(),
            Codec::Sparse => "sparse counts, every level (CSR per level)".into(),
            Codec::SparseLevel0 { samples: false } => {
                "sparse level 0 only, counts form (mips summed on read)".into()
            }
            Codec::SparseLevel0 { samples: true } => {
                "sparse level 0 only, samples form (mips summed on read)".into()
            }
            Codec::Linear { name, basis, quant } => {
                format!("{name} K {} {} + cov", basis.k, quant.label())
            }
            Codec::Lean => "LEAN moments f16 + cov".into(),
            Codec::Gauss => format!("Gaussian {LOBES} lobes + const (32 bit each)"),
        }
    }

    /// Bytes one pixel of level `l` takes in a fixed-size form (`None` for
    /// the sparse one); the 8-bit forms' tile scales are spread over the
    /// tile's 64 pixels.
    pub(super) fn pixel_bytes(&self, g: &Geom, l: usize) -> Option<f64> {
        let cov = uint_bytes(g.scale(l)) as f64;
        let b2 = g.b2() as f64;
        match self {
            Codec::DenseF32 => Some(4.0 * b2),
            Codec::DenseF16 => Some(2.0 * b2),
            Codec::Sparse | Codec::SparseLevel0 { .. } => None,
            Codec::Linear { basis, quant, .. } => {
                let k = basis.k as f64;
                Some(
                    cov + match quant {
                        Quant::F32 => 4.0 * k,
                        Quant::F16 => 2.0 * k,
                        Quant::Q8Tile => k + 2.0 * k / (TILE * TILE) as f64,
                    },
                )
            }
            Codec::Lean => Some(10.0 + cov),
            Codec::Gauss => Some(LOBES as f64 * 4.0 + 1.0 + cov),
        }
    }

    /// Whether the stored form's mips are means of the level above (so the
    /// decoded levels should be too).
    pub(super) fn linear(&self) -> bool {
        !matches!(self, Codec::Lean | Codec::Gauss)
    }
}

/// One view's candidate: its bytes, encode seconds, and the decoded dense
/// f32 slices of the levels asked for.
pub(super) struct Encoded {
    pub bytes: u64,
    pub secs: f64,
    pub decoded: Vec<Option<Vec<f32>>>,
    /// Linear forms: largest |mean of level l's coefficients − projection of
    /// the dense level l+1| (the stored mips are exact means).
    pub lin_err: f64,
}

/// Encodes one view's `levels` with `codec` and decodes the levels `need`.
pub(super) fn encode(
    codec: &Codec,
    g: &Geom,
    bins: &NormalBins,
    levels: &[&[f32]],
    need: &[bool],
) -> Encoded {
    let b2 = g.b2();
    let nl = g.levels();
    let t = Instant::now();
    let mut lin_err = 0.0f64;
    let cov_f = |l: usize, counts: &[u64]| -> Vec<f32> {
        let s = g.scale(l) as f32;
        counts.iter().map(|&c| c as f32 / s).collect()
    };
    let cov_bytes = |l: usize| g.pixels(l) as u64 * uint_bytes(g.scale(l));
    match codec {
        Codec::DenseF32 => Encoded {
            bytes: g.dense_bytes(4),
            secs: 0.0,
            decoded: (0..nl)
                .map(|l| need[l].then(|| levels[l].to_vec()))
                .collect(),
            lin_err: 0.0,
        },
        Codec::DenseF16 => {
            let stored: Vec<Vec<f16>> = levels
                .iter()
                .map(|s| {
                    let mut v = vec![f16::ZERO; s.len()];
                    v.par_chunks_mut(1 << 16)
                        .zip(s.par_chunks(1 << 16))
                        .for_each(|(d, s)| d.convert_from_f32_slice(s));
                    v
                })
                .collect();
            let secs = t.elapsed().as_secs_f64();
            let decoded = (0..nl)
                .map(|l| {
                    need[l].then(|| {
                        let mut v = vec![0.0f32; stored[l].len()];
                        stored[l].convert_to_f32_slice(&mut v);
                        v
                    })
                })
                .collect();
            Encoded {
                bytes: g.dense_bytes(2),
                secs,
                decoded,
                lin_err: 0.0,
            }
        }
        Codec::Sparse => {
            let csr: Vec<Csr> = (0..nl)
                .map(|l| Csr::encode(levels[l], b2, g.scale(l)))
                .collect();
            let secs = t.elapsed().as_secs_f64();
            let bytes = (0..nl).map(|l| csr[l].bytes(b2, g.scale(l))).sum();
            let decoded = (0..nl)
                .map(|l| need[l].then(|| csr[l].decode(b2, g.scale(l))))
                .collect();
            Encoded {
                bytes,
                secs,
                decoded,
                lin_err: 0.0,
            }
        }
        Codec::SparseLevel0 { samples } => {
            let csr = Csr::encode(levels[0], b2, g.scale(0));
            let secs = t.elapsed().as_secs_f64();
            // One CSR matrix over every view's pixels: indptr u32 per pixel
            // (the file's one extra entry is left out), then per non-empty
            // bin its index and count, or per hit sample its bin.
            let hits: u64 = csr.counts.iter().sum();
            let data = if *samples {
                hits * index_bytes(b2)
            } else {
                csr.indices.len() as u64 * (index_bytes(b2) + uint_bytes(g.scale(0)))
            };
            let bytes = 4 * g.pixels(0) as u64 + data;
            // Read back: level 0's counts, each coarser level's count the
            // sum of its 2×2 block, every value `count / (S²·4^l)`.
            let mut counts: Vec<Vec<u64>> = vec![vec![0; g.pixels(0) * b2]];
            for p in 0..g.pixels(0) {
                for i in csr.indptr[p] as usize..csr.indptr[p + 1] as usize {
                    counts[0][p * b2 + csr.indices[i] as usize] = csr.counts[i];
                }
            }
            for l in 1..nl {
                let (w, wl) = (g.sides[l - 1], g.sides[l]);
                let prev = &counts[l - 1];
                let mut c = vec![0u64; wl * wl * b2];
                for y in 0..wl {
                    for x in 0..wl {
                        for dy in 0..2 {
                            for dx in 0..2 {
                                let src = ((2 * y + dy) * w + 2 * x + dx) * b2;
                                let dst = (y * wl + x) * b2;
                                for b in 0..b2 {
                                    c[dst + b] += prev[src + b];
                                }
                            }
                        }
                    }
                }
                counts.push(c);
            }
            let decoded = (0..nl)
                .map(|l| {
                    need[l].then(|| {
                        let s = g.scale(l) as f32;
                        counts[l].iter().map(|&c| c as f32 / s).collect()
                    })
                })
                .collect();
            Encoded {
                bytes,
                secs,
                decoded,
                lin_err: 0.0,
            }
        }
        Codec::Linear { basis, quant, .. } => {
            let k = basis.k;
            let mut coefs = vec![basis.project(levels[0])];
            for l in 1..nl {
                let c = downsample_ndf(&coefs[l - 1], g.sides[l - 1], k);
                coefs.push(c);
            }
            let counts: Vec<Vec<u64>> = (0..nl)
                .map(|l| coverage_counts(levels[l], b2, g.scale(l)))
                .collect();
            let stored: Vec<(Vec<f32>, u64)> = (0..nl)
                .map(|l| quantize(&coefs[l], g.sides[l], k, *quant))
                .collect();
            let secs = t.elapsed().as_secs_f64();
            let bytes = (0..nl).map(|l| stored[l].1 + cov_bytes(l)).sum();
            for l in 1..nl {
                let direct = basis.project(levels[l]);
                let e = direct
                    .iter()
                    .zip(&coefs[l])
                    .map(|(a, b)| (a - b).abs() as f64)
                    .fold(0.0, f64::max);
                lin_err = lin_err.max(e);
            }
            let decoded = (0..nl)
                .map(|l| need[l].then(|| basis.reconstruct(&stored[l].0, &cov_f(l, &counts[l]))))
                .collect();
            Encoded {
                bytes,
                secs,
                decoded,
                lin_err,
            }
        }
        Codec::Lean => {
            let plane = Plane::new(bins);
            let mut moments = vec![lean_moments(levels[0], &plane)];
            for l in 1..nl {
                let m = downsample_ndf(&moments[l - 1], g.sides[l - 1], 5);
                moments.push(m);
            }
            let counts: Vec<Vec<u64>> = (0..nl)
                .map(|l| coverage_counts(levels[l], b2, g.scale(l)))
                .collect();
            let stored: Vec<(Vec<f32>, u64)> = (0..nl)
                .map(|l| quantize(&moments[l], g.sides[l], 5, Quant::F16))
                .collect();
            let secs = t.elapsed().as_secs_f64();
            let bytes = (0..nl).map(|l| stored[l].1 + cov_bytes(l)).sum();
            let decoded = (0..nl)
                .map(|l| {
                    need[l].then(|| {
                        let cov = cov_f(l, &counts[l]);
                        let mut out = vec![0.0f32; g.pixels(l) * b2];
                        out.par_chunks_mut(b2)
                            .zip(stored[l].0.par_chunks(5))
                            .zip(&cov)
                            .for_each(|((o, m), &c)| lean_lobe(m, c, &plane, o));
                        out
                    })
                })
                .collect();
            Encoded {
                bytes,
                secs,
                decoded,
                lin_err: 0.0,
            }
        }
        Codec::Gauss => {
            let b = g.b;
            // Fitted per level (not mip-linear); every level, for the time.
            let fits: Vec<Vec<(Vec<Lobe>, f64)>> = (0..nl)
                .map(|l| {
                    levels[l]
                        .par_chunks(b2)
                        .map(|h| {
                            let (mut lobes, mut w0) = gauss_fit(h, b);
                            gauss_quantize(&mut lobes, &mut w0, b);
                            (lobes, w0)
                        })
                        .collect()
                })
                .collect();
            let counts: Vec<Vec<u64>> = (0..nl)
                .map(|l| coverage_counts(levels[l], b2, g.scale(l)))
                .collect();
            let secs = t.elapsed().as_secs_f64();
            let bytes = (0..nl)
                .map(|l| g.pixels(l) as u64 * (LOBES as u64 * 4 + 1) + cov_bytes(l))
                .sum();
            let decoded = (0..nl)
                .map(|l| {
                    need[l].then(|| {
                        let cov = cov_f(l, &counts[l]);
                        let mut out = vec![0.0f32; g.pixels(l) * b2];
                        out.par_chunks_mut(b2)
                            .zip(&fits[l])
                            .zip(&cov)
                            .for_each(|((o, (lobes, w0)), &c)| gauss_render(lobes, *w0, b, c, o));
                        out
                    })
                })
                .collect();
            Encoded {
                bytes,
                secs,
                decoded,
                lin_err: 0.0,
            }
        }
    }
}
