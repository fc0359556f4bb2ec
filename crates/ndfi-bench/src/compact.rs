//! `ndfi bench compact`: compact forms of an NDF imposter side by side.
//!
//! Each candidate is measured on the slices the bake hands over view by view
//! ([`bake_views`], so memory stays at about one view): its bytes with every
//! mip level, the shading loss against the dense f32 slices (PSNR) and
//! against the ground truth, for the linear forms the mip-consistency
//! error, and the time to encode it. A first bake pass accumulates the PCA
//! covariance; the second measures.
//!
//! **Shading.** For every view, 16 lights over its visible hemisphere (a
//! Fibonacci spiral in the view frame, uniform in solid angle, elevations
//! from 1.8° to 75.6°), Blinn-Phong (POV-Ray form, kd 0.7, ks 0.3) with
//! exponents 1, 16 and 64, irradiance 2, no ambient, black transparent
//! background. A candidate's slice is decoded to dense f32 and the
//! difference `decoded − dense` of the covered pixels (coverage > 0, packed
//! into rows) is shaded with `ndfi_shade::shade_blocks_into` and the view's
//! `bin_radiance`: by linearity (and the zero background) that image is
//! `shade(decoded) − shade(dense)` up to f32 rounding. PSNR is over linear
//! RGB, peak 1, over the covered pixels; empty pixels, which every form
//! keeps empty, are left out so they do not inflate it. Levels 0, 2 and 4
//! are shaded. On four views the ground truth of the same samples
//! (`ndfi_raycast::render`, coarser levels by 2×2 means of its image) is
//! rendered for every light and exponent, and dense f32 and each decoded
//! candidate are shaded with `shade_slice_into` and compared with it.
//!
//! **Sizes** are what a file of that form would hold, computed from the
//! encoded data: the sparse forms count their non-zeros (per level, or
//! level 0 only as ndfi-ndf's sparse file does); the fixed forms keep
//! every pixel of every level, empty ones included, and are also given
//! for storing only the covered pixels behind a 1-bit mask.

use std::f64::consts::PI;
use std::time::Instant;

use anyhow::Result;
use half::f16;
use half::slice::HalfFloatSliceExt;
use ndfi::math::{NormalBins, Vec3, ViewGrid};
use ndfi::ndf::{bake_views, downsample_ndf, level_resolutions, view_camera, BakeParams};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render as render_truth, ColorSource, Scene};
use ndfi::shade::{
    bin_radiance, shade_blocks_into, shade_slice_into, BinRadiance, BlinnPhong, DirectionalLight,
    Lighting,
};
use rayon::prelude::*;

use crate::report::{num, MIB};
use crate::Ctx;

/// Levels whose shading is compared (those the imposter has).
const SHADED_LEVELS: [usize; 3] = [0, 2, 4];
/// Blinn-Phong exponents of the shading metric.
const EXPONENTS: [f32; 3] = [1.0, 16.0, 64.0];
/// Lights per view of the shading metric.
const LIGHTS: usize = 16;
/// Irradiance of each light.
const IRRADIANCE: f32 = 2.0;
/// Pixels per side of a tile sharing one scale per component (8-bit forms).
const TILE: usize = 8;
/// Lobes of the sparse Gaussian fit, and its EM iterations.
const LOBES: usize = 8;
const EM_ITERS: usize = 6;

/// Sides, bins and samples of the imposter being compressed.
#[derive(Clone, Debug)]
pub(crate) struct Geom {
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
    fn b2(&self) -> usize {
        self.b * self.b
    }
    fn levels(&self) -> usize {
        self.sides.len()
    }
    fn pixels(&self, l: usize) -> usize {
        self.sides[l] * self.sides[l]
    }
    /// `S²·4^l`: samples in one pixel of level `l`, so a bin's value there
    /// is `count/scale` exactly.
    fn scale(&self, l: usize) -> u64 {
        self.spp2 << (2 * l)
    }
    /// Dense f32 bytes of one view, every level.
    fn dense_bytes(&self, dtype_bytes: u64) -> u64 {
        (0..self.levels())
            .map(|l| (self.pixels(l) * self.b2()) as u64 * dtype_bytes)
            .sum()
    }
}

/// Bytes of the smallest of u8/u16/u32/u64 that holds `max`.
pub(crate) fn uint_bytes(max: u64) -> u64 {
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
fn index_bytes(b2: usize) -> u64 {
    if b2 <= 256 {
        1
    } else {
        2
    }
}

/// Bytes of one (view, level) slice in the exact sparse form: indptr u32 ×
/// (pixels + 1), then per non-zero bin its index and its count.
pub(crate) fn csr_bytes(pixels: usize, nnz: usize, b2: usize, scale: u64) -> u64 {
    4 * (pixels as u64 + 1) + nnz as u64 * (index_bytes(b2) + uint_bytes(scale))
}

/// A slice in compressed sparse rows: pixel `p`'s bins are
/// `indices[indptr[p]..indptr[p+1]]` with their sample counts.
#[derive(Debug, PartialEq)]
pub(crate) struct Csr {
    pub indptr: Vec<u32>,
    pub indices: Vec<u16>,
    pub counts: Vec<u64>,
}

impl Csr {
    /// The exact counts of `slice` (`[pixels, B²]`, values `count/scale`).
    pub fn encode(slice: &[f32], b2: usize, scale: u64) -> Csr {
        let parts: Vec<(Vec<u32>, Vec<u16>, Vec<u64>)> = slice
            .par_chunks(1024 * b2)
            .map(|c| {
                let mut per = Vec::with_capacity(c.len() / b2);
                let (mut idx, mut cnt) = (Vec::new(), Vec::new());
                for px in c.chunks_exact(b2) {
                    let before = idx.len();
                    for (b, &v) in px.iter().enumerate() {
                        if v != 0.0 {
                            idx.push(b as u16);
                            cnt.push((v as f64 * scale as f64).round() as u64);
                        }
                    }
                    per.push((idx.len() - before) as u32);
                }
                (per, idx, cnt)
            })
            .collect();
        let mut indptr = Vec::with_capacity(slice.len() / b2 + 1);
        indptr.push(0u32);
        let (mut indices, mut counts) = (Vec::new(), Vec::new());
        for (per, idx, cnt) in parts {
            for n in per {
                let last = *indptr.last().expect("starts with 0");
                indptr.push(last + n);
            }
            indices.extend(idx);
            counts.extend(cnt);
        }
        Csr {
            indptr,
            indices,
            counts,
        }
    }

    pub fn bytes(&self, b2: usize, scale: u64) -> u64 {
        csr_bytes(self.indptr.len() - 1, self.indices.len(), b2, scale)
    }

    fn decode(&self, b2: usize, scale: u64) -> Vec<f32> {
        let pixels = self.indptr.len() - 1;
        let mut out = vec![0.0f32; pixels * b2];
        let s = scale as f32;
        out.par_chunks_mut(b2).enumerate().for_each(|(p, px)| {
            let (a, b) = (self.indptr[p] as usize, self.indptr[p + 1] as usize);
            for i in a..b {
                px[self.indices[i] as usize] = self.counts[i] as f32 / s;
            }
        });
        out
    }
}

/// Hits per pixel of a level (`round(Σ_b NDF·scale)`), exact.
fn coverage_counts(slice: &[f32], b2: usize, scale: u64) -> Vec<u64> {
    slice
        .par_chunks(b2)
        .map(|px| (px.iter().map(|&v| v as f64).sum::<f64>() * scale as f64).round() as u64)
        .collect()
}

// ---------------------------------------------------------------------------
// Linear bases (PCA, hemispherical harmonics)

/// `K` orthonormal vectors over the `B²` bins, each summing to zero, plus
/// the distribution `u` (summing to 1) that carries the coverage:
/// `NDF ≈ cov·u + Σ_k c_k·e_k` with `c_k = e_k·(NDF − cov·u)`, so the
/// reconstruction's coverage is exactly `cov` and the map is linear.
#[derive(Clone, Debug)]
pub(crate) struct Basis {
    pub k: usize,
    pub b2: usize,
    /// `k × B²`, row `k` the vector `e_k`.
    pub e: Vec<f32>,
    pub u: Vec<f32>,
    /// `e_k·u`.
    eu: Vec<f32>,
}

impl Basis {
    /// The first `k` vectors of `candidates` that stay independent after
    /// removing the constant and the earlier ones (Gram–Schmidt, twice).
    pub fn orthonormal(candidates: &[Vec<f64>], u: &[f64], k: usize) -> Basis {
        let b2 = u.len();
        let ones = vec![1.0 / (b2 as f64).sqrt(); b2];
        let mut q: Vec<Vec<f64>> = vec![ones];
        for c in candidates {
            if q.len() > k {
                break;
            }
            let norm0 = c.iter().map(|x| x * x).sum::<f64>().sqrt();
            let mut v = c.clone();
            for _ in 0..2 {
                for e in &q {
                    let d: f64 = e.iter().zip(&v).map(|(a, b)| a * b).sum();
                    v.iter_mut().zip(e).for_each(|(x, y)| *x -= d * y);
                }
            }
            let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            if n > 1e-9 * norm0.max(1e-300) {
                v.iter_mut().for_each(|x| *x /= n);
                q.push(v);
            }
        }
        let vecs = &q[1..];
        let e: Vec<f32> = vecs.iter().flatten().map(|&x| x as f32).collect();
        let u32: Vec<f32> = u.iter().map(|&x| x as f32).collect();
        let eu = vecs
            .iter()
            .map(|v| v.iter().zip(u).map(|(a, b)| a * b).sum::<f64>() as f32)
            .collect();
        Basis {
            k: vecs.len(),
            b2,
            e,
            u: u32,
            eu,
        }
    }

    /// Coefficients of every pixel of `slice` (`[pixels, B²]`).
    fn project(&self, slice: &[f32]) -> Vec<f32> {
        let (k, b2) = (self.k, self.b2);
        let mut out = vec![0.0f32; slice.len() / b2 * k];
        out.par_chunks_mut(k * 256)
            .zip(slice.par_chunks(b2 * 256))
            .for_each(|(o, s)| {
                for (c, h) in o.chunks_exact_mut(k).zip(s.chunks_exact(b2)) {
                    let cov: f32 = h.iter().sum();
                    if cov == 0.0 {
                        c.fill(0.0);
                        continue;
                    }
                    for (j, cj) in c.iter_mut().enumerate() {
                        let e = &self.e[j * b2..(j + 1) * b2];
                        let d: f32 = e.iter().zip(h).map(|(a, b)| a * b).sum();
                        *cj = d - cov * self.eu[j];
                    }
                }
            });
        out
    }

    /// `cov·u + Σ c_k e_k` for every pixel.
    fn reconstruct(&self, coefs: &[f32], cov: &[f32]) -> Vec<f32> {
        let (k, b2) = (self.k, self.b2);
        let mut out = vec![0.0f32; cov.len() * b2];
        out.par_chunks_mut(b2 * 256)
            .zip(coefs.par_chunks(k * 256))
            .zip(cov.par_chunks(256))
            .for_each(|((o, c), cv)| {
                for ((h, c), &cov) in o.chunks_exact_mut(b2).zip(c.chunks_exact(k)).zip(cv) {
                    if cov == 0.0 {
                        h.fill(0.0);
                        continue;
                    }
                    for (hb, u) in h.iter_mut().zip(&self.u) {
                        *hb = cov * u;
                    }
                    for (j, &cj) in c.iter().enumerate() {
                        let e = &self.e[j * b2..(j + 1) * b2];
                        h.iter_mut().zip(e).for_each(|(hb, e)| *hb += cj * e);
                    }
                }
            });
        out
    }
}

/// The distribution of a constant density over the disc: each bin's area.
fn area_distribution(bins: &NormalBins) -> Vec<f64> {
    (0..bins.len() as u32)
        .map(|b| bins.area_fraction(b))
        .collect()
}

/// Associated Legendre `P_l^m(x)` (Condon–Shortley phase).
fn legendre(l: usize, m: usize, x: f64) -> f64 {
    let mut pmm = 1.0;
    if m > 0 {
        let s = ((1.0 - x) * (1.0 + x)).max(0.0).sqrt();
        let mut f = 1.0;
        for _ in 0..m {
            pmm *= -f * s;
            f += 2.0;
        }
    }
    if l == m {
        return pmm;
    }
    let mut pmmp1 = x * (2 * m + 1) as f64 * pmm;
    if l == m + 1 {
        return pmmp1;
    }
    let mut pll = 0.0;
    for ll in (m + 2)..=l {
        pll = ((2 * ll - 1) as f64 * x * pmmp1 - (ll + m - 1) as f64 * pmm) / (ll - m) as f64;
        pmm = pmmp1;
        pmmp1 = pll;
    }
    pll
}

/// Hemispherical harmonics (Gautron et al. 2004) of bands 1..=order at
/// every bin's representative normal (view frame), as bin masses (times the
/// bin's area), orthonormalised over the bins: `(order+1)² − 1` vectors.
/// A fixed basis: the same for every dataset and view.
pub(crate) fn hsh_basis(bins: &NormalBins, order: usize) -> Basis {
    let u = area_distribution(bins);
    let reps = bins.representatives();
    let mut cands = Vec::new();
    for l in 1..=order {
        for m in -(l as i64)..=(l as i64) {
            let v: Vec<f64> = reps
                .iter()
                .zip(&u)
                .map(|(n, a)| {
                    let x = 2.0 * n.z.clamp(0.0, 1.0) - 1.0;
                    let phi = n.y.atan2(n.x);
                    let p = legendre(l, m.unsigned_abs() as usize, x);
                    let t = match m.cmp(&0) {
                        std::cmp::Ordering::Greater => (m as f64 * phi).cos(),
                        std::cmp::Ordering::Less => (-m as f64 * phi).sin(),
                        std::cmp::Ordering::Equal => 1.0,
                    };
                    a * p * t
                })
                .collect();
            cands.push(v);
        }
    }
    let k = cands.len();
    Basis::orthonormal(&cands, &u, k)
}

/// Eigen-decomposition of the symmetric `n × n` matrix `a` (row-major) by
/// cyclic Jacobi rotations: eigenvalues descending with their unit vectors.
pub(crate) fn sym_eigen(mut a: Vec<f64>, n: usize) -> Vec<(f64, Vec<f64>)> {
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    let total: f64 = a.iter().map(|x| x * x).sum();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j].powi(2))
            .sum();
        if off <= 1e-26 * total.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut out: Vec<(f64, Vec<f64>)> = (0..n)
        .map(|k| (a[k * n + k], (0..n).map(|i| v[i * n + k]).collect()))
        .collect();
    out.sort_by(|x, y| y.0.total_cmp(&x.0));
    out
}

/// Second moments of `r = NDF − cov·u` over pixels, accumulated from the
/// non-zero bins: `Σ r rᵀ = M − u mᵀ − m uᵀ + c2·u uᵀ` with `M = Σ h hᵀ`,
/// `m = Σ cov·h`, `c2 = Σ cov²`.
#[derive(Clone)]
pub(crate) struct Moments {
    b2: usize,
    m2: Vec<f64>,
    m1: Vec<f64>,
    c2: f64,
    pub pixels: u64,
}

impl Moments {
    pub fn new(b2: usize) -> Moments {
        Moments {
            b2,
            m2: vec![0.0; b2 * b2],
            m1: vec![0.0; b2],
            c2: 0.0,
            pixels: 0,
        }
    }

    fn merge(mut self, o: Moments) -> Moments {
        self.m2.iter_mut().zip(&o.m2).for_each(|(a, b)| *a += b);
        self.m1.iter_mut().zip(&o.m1).for_each(|(a, b)| *a += b);
        self.c2 += o.c2;
        self.pixels += o.pixels;
        self
    }

    /// Adds every covered pixel of `slice`.
    #[cfg(test)]
    pub fn add(&mut self, slice: &[f32]) {
        self.add_weighted(slice, 1.0);
    }

    /// Adds every covered pixel of `slice` with weight `weight`.
    pub fn add_weighted(&mut self, slice: &[f32], weight: f64) {
        let b2 = self.b2;
        let part = slice
            .par_chunks(b2 * 512)
            .fold(
                || Moments::new(b2),
                |mut acc, chunk| {
                    let mut nz: Vec<(usize, f64)> = Vec::with_capacity(b2);
                    for h in chunk.chunks_exact(b2) {
                        nz.clear();
                        nz.extend(
                            h.iter()
                                .enumerate()
                                .filter(|(_, &v)| v != 0.0)
                                .map(|(b, &v)| (b, v as f64)),
                        );
                        if nz.is_empty() {
                            continue;
                        }
                        let cov: f64 = nz.iter().map(|x| x.1).sum();
                        for &(i, vi) in &nz {
                            acc.m1[i] += cov * vi;
                            let row = &mut acc.m2[i * b2..(i + 1) * b2];
                            for &(j, vj) in &nz {
                                row[j] += vi * vj;
                            }
                        }
                        acc.c2 += cov * cov;
                        acc.pixels += 1;
                    }
                    acc
                },
            )
            .reduce(|| Moments::new(b2), Moments::merge);
        let mut part = part;
        part.m2.iter_mut().for_each(|x| *x *= weight);
        part.m1.iter_mut().for_each(|x| *x *= weight);
        part.c2 *= weight;
        *self = std::mem::replace(self, Moments::new(b2)).merge(part);
    }

    /// The PCA basis: the `k` leading eigenvectors of `Σ r rᵀ`, and the
    /// eigenvalues (for the share of variance kept).
    pub fn pca(&self, u: &[f64], k: usize) -> (Basis, Vec<f64>) {
        let n = self.b2;
        let mut r = self.m2.clone();
        for i in 0..n {
            for j in 0..n {
                r[i * n + j] += -u[i] * self.m1[j] - self.m1[i] * u[j] + self.c2 * u[i] * u[j];
            }
        }
        let eig = sym_eigen(r, n);
        let values: Vec<f64> = eig.iter().map(|e| e.0).collect();
        let vecs: Vec<Vec<f64>> = eig.into_iter().map(|e| e.1).collect();
        (Basis::orthonormal(&vecs, u, k), values)
    }
}

// ---------------------------------------------------------------------------
// Quantised coefficient storage

#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Quant {
    /// Unquantised (for tests).
    #[cfg_attr(not(test), allow(dead_code))]
    F32,
    F16,
    /// i8 with an f16 scale per component per 8×8 pixel tile.
    Q8Tile,
}

impl Quant {
    fn label(self) -> &'static str {
        match self {
            Quant::F32 => "f32",
            Quant::F16 => "f16",
            Quant::Q8Tile => "8-bit/tile",
        }
    }
}

/// `coefs` (`[w, w, k]`) through the storage of `q`: the values read back
/// and the bytes stored.
fn quantize(coefs: &[f32], w: usize, k: usize, q: Quant) -> (Vec<f32>, u64) {
    match q {
        Quant::F32 => (coefs.to_vec(), coefs.len() as u64 * 4),
        Quant::F16 => {
            let mut h = vec![f16::ZERO; coefs.len()];
            h.convert_from_f32_slice(coefs);
            let mut back = vec![0.0f32; coefs.len()];
            h.convert_to_f32_slice(&mut back);
            (back, coefs.len() as u64 * 2)
        }
        Quant::Q8Tile => {
            let tiles = w.div_ceil(TILE);
            let mut back = vec![0.0f32; coefs.len()];
            // Per tile row, in parallel: the scales and the rounded values.
            back.par_chunks_mut(TILE * w * k)
                .zip(coefs.par_chunks(TILE * w * k))
                .for_each(|(out, src)| {
                    let rows = src.len() / (w * k);
                    for tx in 0..tiles {
                        let (x0, x1) = (tx * TILE, ((tx + 1) * TILE).min(w));
                        for j in 0..k {
                            let mut m = 0.0f32;
                            for y in 0..rows {
                                for x in x0..x1 {
                                    m = m.max(src[(y * w + x) * k + j].abs());
                                }
                            }
                            let s = f16::from_f32(m / 127.0).to_f32();
                            for y in 0..rows {
                                for x in x0..x1 {
                                    let i = (y * w + x) * k + j;
                                    out[i] = if s > 0.0 {
                                        (src[i] / s).round().clamp(-127.0, 127.0) * s
                                    } else {
                                        0.0
                                    };
                                }
                            }
                        }
                    }
                });
            let bytes = coefs.len() as u64 + (tiles * tiles * k) as u64 * 2;
            (back, bytes)
        }
    }
}

// ---------------------------------------------------------------------------
// LEAN-style moments

/// `(n_x, n_y)` of every bin's representative, and the minimum variance of
/// a lobe (a uniform spread over one bin of area π/B²).
struct Plane {
    xy: Vec<[f64; 2]>,
    area: Vec<f64>,
    min_var: f64,
}

impl Plane {
    fn new(bins: &NormalBins) -> Plane {
        let b = bins.bins() as f64;
        Plane {
            xy: bins.representatives().iter().map(|n| [n.x, n.y]).collect(),
            area: area_distribution(bins),
            min_var: PI / (12.0 * b * b),
        }
    }
}

/// `Σ_b h_b·[x, y, x², y², xy]` of every pixel.
fn lean_moments(slice: &[f32], plane: &Plane) -> Vec<f32> {
    let b2 = plane.xy.len();
    let mut out = vec![0.0f32; slice.len() / b2 * 5];
    out.par_chunks_mut(5 * 256)
        .zip(slice.par_chunks(b2 * 256))
        .for_each(|(o, s)| {
            for (m, h) in o.chunks_exact_mut(5).zip(s.chunks_exact(b2)) {
                let mut acc = [0.0f64; 5];
                for (&v, &[x, y]) in h.iter().zip(&plane.xy) {
                    if v != 0.0 {
                        let v = v as f64;
                        acc[0] += v * x;
                        acc[1] += v * y;
                        acc[2] += v * x * x;
                        acc[3] += v * y * y;
                        acc[4] += v * x * y;
                    }
                }
                for (a, b) in m.iter_mut().zip(acc) {
                    *a = b as f32;
                }
            }
        });
    out
}

/// Moment-matching steps of the LEAN lobe.
const LEAN_STEPS: usize = 4;

/// A 2D Gaussian `(μx, μy, σxx, σyy, σxy)` evaluated at the bin
/// representatives, weighted by bin area, into `w`; returns the sum, or 0
/// where it underflows everywhere.
fn lobe_weights(p: [f64; 5], plane: &Plane, w: &mut [f64]) -> f64 {
    let [mx, my, sxx, syy, sxy] = p;
    let det = sxx * syy - sxy * sxy;
    let (ixx, iyy, ixy) = (syy / det, sxx / det, -sxy / det);
    let mut total = 0.0;
    for ((o, &[x, y]), a) in w.iter_mut().zip(&plane.xy).zip(&plane.area) {
        let (dx, dy) = (x - mx, y - my);
        let q = dx * dx * ixx + 2.0 * dx * dy * ixy + dy * dy * iyy;
        *o = a * (-0.5 * q).exp();
        total += *o;
    }
    if total.is_finite() {
        total
    } else {
        0.0
    }
}

/// The moments `(μx, μy, Σxx, Σyy, Σxy)` of bin weights `w` (sum `total`).
fn weight_moments(w: &[f64], total: f64, plane: &Plane) -> [f64; 5] {
    let mut m = [0.0; 5];
    for (&v, &[x, y]) in w.iter().zip(&plane.xy) {
        m[0] += v * x;
        m[1] += v * y;
        m[2] += v * x * x;
        m[3] += v * y * y;
        m[4] += v * x * y;
    }
    let (mx, my) = (m[0] / total, m[1] / total);
    [
        mx,
        my,
        m[2] / total - mx * mx,
        m[3] / total - my * my,
        m[4] / total - mx * my,
    ]
}

/// The parameters made a valid covariance: diagonals at least a quarter
/// bin's spread, correlation below 0.99.
fn valid(mut p: [f64; 5], plane: &Plane) -> [f64; 5] {
    p[2] = p[2].max(0.25 * plane.min_var);
    p[3] = p[3].max(0.25 * plane.min_var);
    let lim = 0.99 * (p[2] * p[3]).sqrt();
    p[4] = p[4].clamp(-lim, lim);
    p
}

/// The lobe of one pixel's moments over the bins: a 2D Gaussian in
/// `(n_x, n_y)` evaluated at the bin representatives and weighted by bin
/// area, scaled to sum to `cov`. It starts from the stored mean and
/// covariance plus one bin's spread; `LEAN_STEPS` moment-matching steps
/// then move its parameters until the binned lobe's own mean and
/// covariance are the stored ones (a Gaussian cut off at the disc's rim and
/// sampled at the bins has neither).
fn lean_lobe(m: &[f32], cov: f32, plane: &Plane, out: &mut [f32]) {
    out.fill(0.0);
    if cov <= 0.0 {
        return;
    }
    let c = cov as f64;
    let (mx, my) = (m[0] as f64 / c, m[1] as f64 / c);
    let target = [
        mx,
        my,
        (m[2] as f64 / c - mx * mx).max(0.0),
        (m[3] as f64 / c - my * my).max(0.0),
        m[4] as f64 / c - mx * my,
    ];
    let mut p = valid(
        [
            target[0],
            target[1],
            target[2] + plane.min_var,
            target[3] + plane.min_var,
            target[4],
        ],
        plane,
    );
    let mut w = vec![0.0f64; out.len()];
    let mut best = (f64::INFINITY, p);
    for step in 0..=LEAN_STEPS {
        let total = lobe_weights(p, plane, &mut w);
        if total <= 0.0 {
            break;
        }
        let got = weight_moments(&w, total, plane);
        let miss: f64 = (0..5).map(|i| (target[i] - got[i]).powi(2)).sum();
        if miss < best.0 {
            best = (miss, p);
        }
        if step == LEAN_STEPS {
            break;
        }
        let mut next = p;
        for i in 0..5 {
            next[i] += target[i] - got[i];
        }
        p = valid(next, plane);
    }
    let total = lobe_weights(best.1, plane, &mut w);
    if total > 0.0 {
        for (o, w) in out.iter_mut().zip(&w) {
            *o = (w / total * c) as f32;
        }
    } else {
        // Underflow everywhere: the whole mass in the bin nearest the mean.
        let nearest = plane
            .xy
            .iter()
            .zip(&plane.area)
            .enumerate()
            .filter(|(_, (_, &a))| a > 0.0)
            .min_by(|(_, (p, _)), (_, (q, _))| {
                let d = |v: &[f64; 2]| (v[0] - mx).powi(2) + (v[1] - my).powi(2);
                d(p).total_cmp(&d(q))
            })
            .map_or(0, |(b, _)| b);
        out[nearest] = cov;
    }
}

// ---------------------------------------------------------------------------
// Sparse Gaussian fit (thesis): axis-aligned lobes over the bin plane

/// One fitted lobe in bin units over `[0, B]²`.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Lobe {
    pub w: f64,
    pub mu: [f64; 2],
    pub sigma: [f64; 2],
}

const SIGMA_MIN: f64 = 0.25;

/// A lobe's values at the bin centres along one axis and their sum.
fn axis(mu: f64, sigma: f64, b: usize, out: &mut [f64]) -> f64 {
    let mut z = 0.0;
    for (i, o) in out.iter_mut().enumerate().take(b) {
        let d = (i as f64 + 0.5 - mu) / sigma;
        *o = (-0.5 * d * d).exp();
        z += *o;
    }
    z
}

/// Fits `LOBES` lobes and a constant to one pixel's NDF `h` (any scale):
/// initial means at the largest bins, then `EM_ITERS` EM steps on the
/// non-zero bins. Returns the lobes and the constant's share (summing to 1).
pub(crate) fn gauss_fit(h: &[f32], b: usize) -> (Vec<Lobe>, f64) {
    let total: f64 = h.iter().map(|&v| v as f64).sum();
    let mut data: Vec<(usize, usize, f64)> = h
        .iter()
        .enumerate()
        .filter(|(_, &v)| v > 0.0)
        .map(|(k, &v)| (k % b, k / b, v as f64 / total))
        .collect();
    if data.is_empty() {
        return (Vec::new(), 0.0);
    }
    let mut order: Vec<usize> = (0..data.len()).collect();
    order.sort_by(|&i, &j| data[j].2.total_cmp(&data[i].2).then(i.cmp(&j)));
    let n = data.len().min(LOBES);
    let mut lobes: Vec<Lobe> = order[..n]
        .iter()
        .map(|&d| Lobe {
            w: data[d].2,
            mu: [data[d].0 as f64 + 0.5, data[d].1 as f64 + 0.5],
            sigma: [0.5; 2],
        })
        .collect();
    let mut w0 = if data.len() > LOBES { 0.02 } else { 0.0 };
    let s: f64 = lobes.iter().map(|l| l.w).sum();
    lobes.iter_mut().for_each(|l| l.w *= (1.0 - w0) / s);
    let b2 = (b * b) as f64;
    let sigma_max = b as f64;
    let (mut gx, mut gy) = (vec![0.0; b * n], vec![0.0; b * n]);
    let mut norm = vec![0.0; n];
    let mut resp = vec![0.0; n];
    data.sort_by_key(|d| (d.1, d.0));
    for _ in 0..EM_ITERS {
        for (k, l) in lobes.iter().enumerate() {
            let zx = axis(l.mu[0], l.sigma[0], b, &mut gx[k * b..(k + 1) * b]);
            let zy = axis(l.mu[1], l.sigma[1], b, &mut gy[k * b..(k + 1) * b]);
            norm[k] = 1.0 / (zx * zy).max(1e-300);
        }
        let mut acc = vec![[0.0f64; 5]; n];
        let mut acc0 = 0.0;
        for &(i, j, v) in &data {
            let mut tot = w0 / b2;
            for k in 0..n {
                resp[k] = lobes[k].w * gx[k * b + i] * gy[k * b + j] * norm[k];
                tot += resp[k];
            }
            if tot <= 0.0 {
                continue;
            }
            let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
            for k in 0..n {
                let r = v * resp[k] / tot;
                let a = &mut acc[k];
                a[0] += r;
                a[1] += r * x;
                a[2] += r * y;
                a[3] += r * x * x;
                a[4] += r * y * y;
            }
            acc0 += v * (w0 / b2) / tot;
        }
        for (l, a) in lobes.iter_mut().zip(&acc) {
            l.w = a[0];
            if a[0] > 1e-12 {
                let (mx, my) = (a[1] / a[0], a[2] / a[0]);
                let vx = (a[3] / a[0] - mx * mx).max(0.0) + SIGMA_MIN * SIGMA_MIN;
                let vy = (a[4] / a[0] - my * my).max(0.0) + SIGMA_MIN * SIGMA_MIN;
                l.mu = [mx, my];
                l.sigma = [
                    vx.sqrt().clamp(SIGMA_MIN, sigma_max),
                    vy.sqrt().clamp(SIGMA_MIN, sigma_max),
                ];
            }
        }
        w0 = acc0;
    }
    (lobes, w0)
}

/// The lobes through their 32-bit form: means u8 over `[0, B]`, sigmas 4
/// bits log-spaced over `[SIGMA_MIN, B]`, weight u8 (share of coverage);
/// the constant's share u8.
pub(crate) fn gauss_quantize(lobes: &mut [Lobe], w0: &mut f64, b: usize) {
    let bf = b as f64;
    let ratio = (bf / SIGMA_MIN).ln();
    for l in lobes.iter_mut() {
        for a in 0..2 {
            let q = (l.mu[a] / bf * 256.0).floor().clamp(0.0, 255.0);
            l.mu[a] = (q + 0.5) * bf / 256.0;
            let qs = ((l.sigma[a] / SIGMA_MIN).ln() / ratio * 15.0)
                .round()
                .clamp(0.0, 15.0);
            l.sigma[a] = SIGMA_MIN * (qs / 15.0 * ratio).exp();
        }
        l.w = (l.w * 255.0).round().clamp(0.0, 255.0) / 255.0;
    }
    *w0 = (*w0 * 255.0).round().clamp(0.0, 255.0) / 255.0;
}

/// A pixel's bins from its lobes and constant, scaled to sum to `cov`.
pub(crate) fn gauss_render(lobes: &[Lobe], w0: f64, b: usize, cov: f32, out: &mut [f32]) {
    out.fill(0.0);
    if cov <= 0.0 {
        return;
    }
    let b2 = b * b;
    let mut acc = vec![w0 / b2 as f64; b2];
    let (mut gx, mut gy) = (vec![0.0; b], vec![0.0; b]);
    for l in lobes {
        if l.w <= 0.0 {
            continue;
        }
        let z = axis(l.mu[0], l.sigma[0], b, &mut gx) * axis(l.mu[1], l.sigma[1], b, &mut gy);
        let s = l.w / z.max(1e-300);
        for j in 0..b {
            for i in 0..b {
                acc[j * b + i] += s * gx[i] * gy[j];
            }
        }
    }
    let total: f64 = acc.iter().sum();
    if total > 0.0 {
        for (o, a) in out.iter_mut().zip(&acc) {
            *o = (a / total * cov as f64) as f32;
        }
    }
}

// ---------------------------------------------------------------------------
// Candidates

pub(crate) enum Codec {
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
    fn pixel_bytes(&self, g: &Geom, l: usize) -> Option<f64> {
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
    fn linear(&self) -> bool {
        !matches!(self, Codec::Lean | Codec::Gauss)
    }
}

/// One view's candidate: its bytes, encode seconds, and the decoded dense
/// f32 slices of the levels asked for.
pub(crate) struct Encoded {
    pub bytes: u64,
    pub secs: f64,
    pub decoded: Vec<Option<Vec<f32>>>,
    /// Linear forms: largest |mean of level l's coefficients − projection of
    /// the dense level l+1| (the stored mips are exact means).
    pub lin_err: f64,
}

/// Encodes one view's `levels` with `codec` and decodes the levels `need`.
pub(crate) fn encode(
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

// ---------------------------------------------------------------------------
// The shading metric

/// `LIGHTS` directions over the hemisphere around `+z` (view frame):
/// a Fibonacci spiral, `z = 1 − (i + 0.5)/LIGHTS`.
fn light_directions() -> Vec<[f64; 3]> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..LIGHTS)
        .map(|i| {
            let z = 1.0 - (i as f64 + 0.5) / LIGHTS as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * i as f64;
            [r * phi.cos(), r * phi.sin(), z]
        })
        .collect()
}

/// Every (light, exponent) of the metric for the view basis `frame`:
/// light-major, exponent-minor.
fn conditions(frame: [Vec3; 3]) -> Vec<(BlinnPhong, Lighting)> {
    let [right, up, omega] = frame;
    let mut out = Vec::new();
    for d in light_directions() {
        let dir = (right * d[0] + up * d[1] + omega * d[2]).normalize();
        let lighting = Lighting::new(
            vec![DirectionalLight {
                dir,
                intensity: [IRRADIANCE; 3],
            }],
            [0.0; 3],
            [0.0; 4],
        );
        for s in EXPONENTS {
            out.push((BlinnPhong::povray([0.7; 3], [0.3; 3], s), lighting.clone()));
        }
    }
    out
}

/// A `[w, w]` image halved by 2×2 means (an odd side drops its last row
/// and column), as the mips of §3.6.
fn halve(px: &[[f32; 4]], w: usize) -> Vec<[f32; 4]> {
    let h = w / 2;
    let mut out = vec![[0.0f32; 4]; h * h];
    for y in 0..h {
        for x in 0..h {
            let at = |dx: usize, dy: usize| px[(2 * y + dy) * w + 2 * x + dx];
            let (a, b, c, d) = (at(0, 0), at(1, 0), at(0, 1), at(1, 1));
            for i in 0..4 {
                out[y * h + x][i] = ((a[i] + b[i]) + (c[i] + d[i])) * 0.25;
            }
        }
    }
    out
}

/// PSNR (linear RGB, peak 1) of `a` against `b` over the `covered` pixels.
fn psnr_images(a: &[[f32; 4]], b: &[[f32; 4]], covered: &[bool]) -> f64 {
    let (mut se, mut n) = (0.0f64, 0usize);
    for ((p, q), _) in a.iter().zip(b).zip(covered).filter(|(_, &c)| c) {
        for i in 0..3 {
            se += ((p[i] - q[i]) as f64).powi(2);
        }
        n += 3;
    }
    let mse = se / n.max(1) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        -10.0 * mse.log10()
    }
}

/// Rows of a packed band shaded at once: about 256 KiB of f32 bins, so the
/// band stays in cache for all the radiances.
const PACK_W: usize = 256;

/// PSNR (linear RGB, peak 1) over the `covered` pixels of shading the
/// difference `decoded − dense` with each of `rads`; `∞` where it is
/// exactly zero. The covered pixels' differences are packed into rows of
/// `PACK_W` (zero-padded: a zero difference shades to exactly zero over the
/// black background) and shaded band by band with `shade_blocks_into`, one
/// block per band, so the cost follows the covered pixels.
fn psnr_of_delta(
    decoded: &[f32],
    dense: &[f32],
    b2: usize,
    rads: &[BinRadiance],
    covered: &[bool],
) -> Vec<f64> {
    let n = covered.iter().filter(|&&c| c).count();
    if n == 0 {
        return Vec::new();
    }
    let rows = n.div_ceil(PACK_W);
    let mut packed = vec![0.0f32; rows * PACK_W * b2];
    let mut at = 0;
    for (p, _) in covered.iter().enumerate().filter(|(_, &c)| c) {
        let (d, h) = (&decoded[p * b2..(p + 1) * b2], &dense[p * b2..(p + 1) * b2]);
        for ((o, a), b) in packed[at..at + b2].iter_mut().zip(d).zip(h) {
            *o = a - b;
        }
        at += b2;
    }
    let band = (65536 / (PACK_W * b2)).max(1);
    let se = packed
        .par_chunks(band * PACK_W * b2)
        .map(|d| {
            let h = d.len() / (PACK_W * b2);
            let mut img = vec![[0.0f32; 4]; h * PACK_W];
            let mut se = vec![0.0f64; rads.len()];
            if d.iter().all(|&v| v == 0.0) {
                return se;
            }
            for (s, rad) in se.iter_mut().zip(rads) {
                shade_blocks_into(
                    d,
                    PACK_W,
                    h,
                    PACK_W,
                    std::slice::from_ref(rad),
                    [0.0; 4],
                    &mut img,
                );
                *s = img
                    .iter()
                    .map(|p| p[..3].iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>())
                    .sum();
            }
            se
        })
        .reduce(
            || vec![0.0; rads.len()],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        );
    se.into_iter()
        .map(|se| {
            let mse = se / (3 * n) as f64;
            if mse == 0.0 {
                f64::INFINITY
            } else {
                -10.0 * mse.log10()
            }
        })
        .collect()
}

/// Largest |level l+1 − 2×2 mean of level l| over the decoded levels.
fn mip_error(g: &Geom, decoded: &[Option<Vec<f32>>]) -> f64 {
    let b2 = g.b2();
    let mut worst = 0.0f64;
    for l in 0..g.levels() - 1 {
        if let (Some(a), Some(b)) = (&decoded[l], &decoded[l + 1]) {
            let m = downsample_ndf(a, g.sides[l], b2);
            let e = m
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs() as f64)
                .fold(0.0, f64::max);
            worst = worst.max(e);
        }
    }
    worst
}

/// What one candidate measured over every view.
pub(crate) struct Row {
    pub name: String,
    pub bytes: u64,
    /// Fixed forms storing only covered pixels, with a 1-bit occupancy
    /// mask per pixel of every level.
    pub masked: Option<f64>,
    pub secs: f64,
    /// Per shaded level, every image's PSNR.
    pub psnr: Vec<Vec<f64>>,
    pub mip_err: Option<f64>,
    pub lin_err: f64,
    /// Decoded bit for bit equal to dense at every shaded level.
    pub exact: bool,
    /// Level 0's PSNRs by exponent.
    pub by_exponent: Vec<Vec<f64>>,
    /// Per shaded level, on the ground-truth views: PSNR against the ground
    /// truth, and dense f32's PSNR minus it (dB lost by the form).
    pub gt_psnr: Vec<Vec<f64>>,
    pub gt_loss: Vec<Vec<f64>>,
}

/// One dataset's results.
pub(crate) struct Table {
    pub title: String,
    pub shaded: Vec<(usize, usize)>,
    pub rows: Vec<Row>,
    pub notes: Vec<String>,
}

/// Sizes and the PCA components measured on a set.
#[derive(Clone, Debug)]
pub(crate) struct Config {
    pub res: u32,
    pub views: u32,
    pub bins: u32,
    pub spp: u32,
    pub pca_k: Vec<usize>,
    pub hsh_orders: Vec<usize>,
    /// Candidates whose encoding is slow (the Gaussian fit) included.
    pub gauss: bool,
}

/// Every candidate on `set`: a first bake pass for the PCA covariance, a
/// second for the measurements.
pub(crate) fn measure(set: &ParticleSet, label: &str, cfg: &Config) -> Result<Table> {
    let t_all = Instant::now();
    let scene = Scene::new(set);
    let params = BakeParams {
        res: cfg.res,
        views: cfg.views,
        bins: cfg.bins,
        spp: cfg.spp,
        source: label.into(),
        ..BakeParams::default()
    };
    let g = Geom::new(cfg.res, cfg.bins, cfg.spp);
    let b2 = g.b2();
    let bins = NormalBins::new(params.mapping, params.bins);
    let u = area_distribution(&bins);
    let directions = ViewGrid::new(params.views, params.hemisphere).directions();
    let frame = scene.frame();
    let nl = g.levels();

    // Pass 1: second moments over every pixel of every level of every view,
    // each weighted by the level-0 area it covers (4^l), so every level
    // counts as much as level 0 and its sampling noise does not dominate;
    // `NDFI_BENCH_COMPACT_PCA_FIT=pixels` weighs every pixel 1 instead.
    let area_weights = !matches!(
        std::env::var("NDFI_BENCH_COMPACT_PCA_FIT").as_deref(),
        Ok("pixels")
    );
    let t1 = Instant::now();
    let mut moments = Moments::new(b2);
    let mut nnz0 = (0u64, 0u64);
    bake_views(
        &scene,
        &params,
        None,
        &mut |_, slices: &[&[f32]]| {
            for (l, s) in slices[..nl].iter().enumerate() {
                moments.add_weighted(
                    s,
                    if area_weights {
                        4f64.powi(l as i32)
                    } else {
                        1.0
                    },
                );
            }
            for px in slices[0].chunks_exact(b2) {
                let nz = px.iter().filter(|&&v| v != 0.0).count() as u64;
                if nz > 0 {
                    nnz0.0 += 1;
                    nnz0.1 += nz;
                }
            }
            Ok(())
        },
        &|_, _| {},
    )?;
    let pca_secs = t1.elapsed().as_secs_f64();
    let mut codecs = vec![
        Codec::DenseF32,
        Codec::DenseF16,
        Codec::Sparse,
        Codec::SparseLevel0 { samples: false },
        Codec::SparseLevel0 { samples: true },
    ];
    let mut kept = Vec::new();
    for &k in &cfg.pca_k {
        let k = k.min(b2 - 1);
        let (basis, values) = moments.pca(&u, k);
        let all: f64 = values.iter().filter(|v| **v > 0.0).sum();
        let top: f64 = values.iter().take(basis.k).sum();
        kept.push(format!(
            "K {}: {:.1}%",
            basis.k,
            100.0 * top / all.max(1e-300)
        ));
        for quant in [Quant::F16, Quant::Q8Tile] {
            codecs.push(Codec::Linear {
                name: "PCA".into(),
                basis: basis.clone(),
                quant,
            });
        }
    }
    for &order in &cfg.hsh_orders {
        let basis = hsh_basis(&bins, order);
        let quants: &[Quant] = if Some(&order) == cfg.hsh_orders.last() {
            &[Quant::F16, Quant::Q8Tile]
        } else {
            &[Quant::F16]
        };
        for &quant in quants {
            codecs.push(Codec::Linear {
                name: format!("HSH order {order}"),
                basis: basis.clone(),
                quant,
            });
        }
    }
    codecs.push(Codec::Lean);
    if cfg.gauss {
        codecs.push(Codec::Gauss);
    }
    let shaded: Vec<usize> = SHADED_LEVELS.iter().copied().filter(|&l| l < nl).collect();
    let mut rows: Vec<Row> = codecs
        .iter()
        .map(|c| Row {
            name: c.name(),
            bytes: 0,
            masked: c.pixel_bytes(&g, 0).map(|_| 0.0),
            secs: 0.0,
            psnr: vec![Vec::new(); shaded.len()],
            mip_err: c.linear().then_some(0.0),
            lin_err: 0.0,
            exact: true,
            by_exponent: vec![Vec::new(); EXPONENTS.len()],
            gt_psnr: vec![Vec::new(); shaded.len()],
            gt_loss: vec![Vec::new(); shaded.len()],
        })
        .collect();

    // Pass 2: every candidate on every view.
    let t2 = Instant::now();
    let mut shade_secs = 0.0;
    let mut gt_secs = 0.0;
    let gt_step = (directions.len() / 4).max(1);
    let mut dense_gt: Vec<Vec<f64>> = vec![Vec::new(); SHADED_LEVELS.len()];
    bake_views(
        &scene,
        &params,
        None,
        &mut |k, slices: &[&[f32]]| {
            let levels = &slices[..nl];
            let cam = view_camera(frame, directions[k], params.res);
            let vb = cam.basis();
            let vframe = [vb.right, vb.up, vb.omega];
            let conds = conditions(vframe);
            let rads: Vec<BinRadiance> = conds
                .iter()
                .map(|(brdf, light)| bin_radiance(&bins, vframe, brdf, light, [1.0; 3]))
                .collect();
            // Ground truth of the same samples on every `gt_step`-th view,
            // each shaded level's side by 2×2 means of level 0's.
            let gt: Option<Vec<Vec<Vec<[f32; 4]>>>> = (k % gt_step == 0).then(|| {
                let t = Instant::now();
                let out = conds
                    .iter()
                    .map(|(brdf, light)| {
                        let img =
                            render_truth(&scene, &cam, params.spp, brdf, light, ColorSource::White);
                        let mut lv = vec![img.pixels];
                        for l in 1..nl {
                            let h = halve(&lv[l - 1], g.sides[l - 1]);
                            lv.push(h);
                        }
                        shaded.iter().map(|&l| lv[l].clone()).collect()
                    })
                    .collect();
                gt_secs += t.elapsed().as_secs_f64();
                out
            });
            let covered: Vec<Vec<bool>> = shaded
                .iter()
                .map(|&l| {
                    levels[l]
                        .chunks_exact(b2)
                        .map(|px| px.iter().any(|&v| v != 0.0))
                        .collect()
                })
                .collect();
            let covered_all: Vec<usize> = levels
                .iter()
                .map(|s| {
                    s.chunks_exact(b2)
                        .filter(|px| px.iter().any(|&v| v != 0.0))
                        .count()
                })
                .collect();
            for (ci, (codec, row)) in codecs.iter().zip(&mut rows).enumerate() {
                if let Some(m) = row.masked.as_mut() {
                    for (l, &c) in covered_all.iter().enumerate() {
                        let per = codec.pixel_bytes(&g, l).expect("fixed form");
                        *m += c as f64 * per + g.pixels(l).div_ceil(8) as f64;
                    }
                }
                let need: Vec<bool> = (0..nl)
                    .map(|l| codec.linear() || shaded.contains(&l))
                    .collect();
                let enc = encode(codec, &g, &bins, levels, &need);
                row.bytes += enc.bytes;
                row.secs += enc.secs;
                row.lin_err = row.lin_err.max(enc.lin_err);
                if let Some(m) = row.mip_err.as_mut() {
                    *m = m.max(mip_error(&g, &enc.decoded));
                }
                let t = Instant::now();
                for (i, &l) in shaded.iter().enumerate() {
                    let dec = enc.decoded[l].as_ref().expect("decoded");
                    let same = dec
                        .iter()
                        .zip(levels[l])
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    let p = if same {
                        let n = if covered[i].iter().any(|&c| c) {
                            rads.len()
                        } else {
                            0
                        };
                        vec![f64::INFINITY; n]
                    } else {
                        row.exact = false;
                        psnr_of_delta(dec, levels[l], b2, &rads, &covered[i])
                    };
                    if i == 0 {
                        for (r, &v) in p.iter().enumerate() {
                            row.by_exponent[r % EXPONENTS.len()].push(v);
                        }
                    }
                    row.psnr[i].extend(p);
                    if let (Some(gt), true) = (&gt, covered[i].iter().any(|&c| c)) {
                        // Against the ground truth: dense f32 (the first
                        // row, so its PSNRs are kept) and this candidate.
                        let w = g.sides[l];
                        let mut img = vec![[0.0f32; 4]; w * w];
                        let start = dense_gt[i].len() - if ci == 0 { 0 } else { rads.len() };
                        for (r, rad) in rads.iter().enumerate() {
                            shade_slice_into(dec, w, rad, [0.0; 4], &mut img);
                            let p = psnr_images(&img, &gt[r][i], &covered[i]);
                            if ci == 0 {
                                dense_gt[i].push(p);
                            }
                            let base = dense_gt[i][start + r];
                            row.gt_loss[i].push(base - p);
                            row.gt_psnr[i].push(p);
                        }
                    }
                }
                shade_secs += t.elapsed().as_secs_f64();
            }
            Ok(())
        },
        &|_, _| {},
    )?;
    let pass2 = t2.elapsed().as_secs_f64();
    let truth: Vec<String> = shaded
        .iter()
        .zip(&dense_gt)
        .map(|(l, p)| {
            let (m, w) = median_worst(p);
            format!("L{l} {} / {} dB", db(m), db(w))
        })
        .collect();
    let views = directions.len() as u64;
    let w0 = g.pixels(0) as u64 * views;
    let notes = vec![
        format!(
            "level 0: {:.1}% of pixels covered, {:.2} non-zero bins per covered pixel (of {b2}); dense f32 {:.1} MiB",
            100.0 * nnz0.0 as f64 / w0 as f64,
            nnz0.1 as f64 / nnz0.0.max(1) as f64,
            (g.dense_bytes(4) * views) as f64 / MIB
        ),
        format!(
            "PCA fitted on every pixel of every level of all {} views, {} ({} covered pixels; first bake pass {:.1} s); variance kept {}",
            views,
            if area_weights { "each weighted by the level-0 area it covers (4^l)" } else { "each weighted 1" },
            moments.pixels,
            pca_secs,
            kept.join(", ")
        ),
        format!(
            "ground truth (the bake's own samples shaded one by one, `ndfi_raycast::render`; coarser levels by 2×2 means) on views {} ({} images each level): dense f32 against it {}; \"dB lost\" is dense f32's PSNR against the truth minus the candidate's, per image",
            (0..directions.len()).step_by(gt_step).map(|k| k.to_string()).collect::<Vec<_>>().join(", "),
            dense_gt.first().map_or(0, Vec::len),
            truth.join(", ")
        ),
        format!(
            "wall: {:.0} s in all, of which pass 2 {:.0} s ({:.0} s shading the {} images per candidate, {:.0} s rendering the truth)",
            t_all.elapsed().as_secs_f64(),
            pass2,
            shade_secs,
            rows.first().map_or(0, |r| r.psnr.iter().map(Vec::len).sum::<usize>()),
            gt_secs
        ),
    ];
    Ok(Table {
        title: format!(
            "compact: {} {label} particles, W {} V {} B {} S {}",
            set.len(),
            cfg.res,
            cfg.views,
            cfg.bins,
            cfg.spp
        ),
        shaded: shaded.iter().map(|&l| (l, g.sides[l])).collect(),
        rows,
        notes,
    })
}

fn median_worst(v: &[f64]) -> (f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = s.len();
    let med = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    (med, s[0])
}

fn db(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else {
        format!("{v:.1}")
    }
}

fn bytes_cell(b: u64) -> String {
    let mib = b as f64 / MIB;
    if mib >= 1.0 {
        format!("{} MiB", num(mib))
    } else {
        format!("{} KiB", num(b as f64 / 1024.0))
    }
}

impl Table {
    fn cells(&self) -> (Vec<String>, Vec<Vec<String>>) {
        let mut head = vec![
            "candidate".to_string(),
            "bytes".into(),
            "/ dense f32".into(),
            "covered pixels only + mask".into(),
        ];
        for &(l, w) in &self.shaded {
            head.push(format!("PSNR L{l} ({w}²) med / worst"));
        }
        head.push(format!(
            "L0 med by exponent {}",
            EXPONENTS.map(|e| e.to_string()).join(" / ")
        ));
        for &(l, _) in self.shaded.iter().take(2) {
            head.push(format!("dB lost vs truth L{l} med / worst"));
        }
        head.extend(["mip err".into(), "encode".into()]);
        let dense = self.rows.first().map_or(1, |r| r.bytes.max(1)) as f64;
        let rows = self
            .rows
            .iter()
            .map(|r| {
                let mut c = vec![
                    r.name.clone(),
                    bytes_cell(r.bytes),
                    format!("{:.4}", r.bytes as f64 / dense),
                    r.masked.map_or("—".into(), |m| {
                        format!("{} ({:.4})", bytes_cell(m as u64), m / dense)
                    }),
                ];
                for p in &r.psnr {
                    let (m, w) = median_worst(p);
                    c.push(format!("{} / {} dB", db(m), db(w)));
                }
                let by: Vec<String> = r
                    .by_exponent
                    .iter()
                    .map(|p| db(median_worst(p).0))
                    .collect();
                c.push(by.join(" / "));
                for loss in r.gt_loss.iter().take(2) {
                    let (m, _) = median_worst(loss);
                    let worst = loss.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    c.push(format!("{m:.2} / {worst:.2}"));
                }
                c.push(match r.mip_err {
                    None => "—".into(),
                    Some(0.0) => "0".into(),
                    Some(e) => format!("{e:.1e}"),
                });
                c.push(if r.name == "dense f32" {
                    "—".into()
                } else {
                    format!("{:.2} s", r.secs)
                });
                c
            })
            .collect();
        (head, rows)
    }

    pub fn print(&self, markdown: bool) {
        let (head, rows) = self.cells();
        if markdown {
            println!("\n### {}\n", self.title);
            println!("| {} |", head.join(" | "));
            let align: Vec<&str> = head
                .iter()
                .enumerate()
                .map(|(i, _)| if i == 0 { "---" } else { "--:" })
                .collect();
            println!("|{}|", align.join("|"));
            for r in &rows {
                println!("| {} |", r.join(" | "));
            }
            println!();
            for n in &self.notes {
                println!("- {n}");
            }
        } else {
            println!("\n== {} ==", self.title);
            let widths: Vec<usize> = (0..head.len())
                .map(|i| {
                    rows.iter()
                        .map(|r| r[i].chars().count())
                        .chain([head[i].chars().count()])
                        .max()
                        .unwrap_or(0)
                })
                .collect();
            let line = |cells: &[String]| {
                let parts: Vec<String> = cells
                    .iter()
                    .zip(&widths)
                    .enumerate()
                    .map(|(i, (c, &w))| {
                        let pad = " ".repeat(w - c.chars().count());
                        if i == 0 {
                            format!("{c}{pad}")
                        } else {
                            format!("{pad}{c}")
                        }
                    })
                    .collect();
                println!("  {}", parts.join("  "));
            };
            line(&head);
            for r in &rows {
                line(r);
            }
            for n in &self.notes {
                println!("  note: {n}");
            }
        }
    }
}

/// `ndfi bench compact`: slab, gas and the V-groove sphere at 1M particles,
/// W 256, V 8, B 8, S 4 (`--quick`: 100k, W 128, V 4). The sets can be
/// narrowed with `NDFI_BENCH_COMPACT_SETS=slab,gas`.
pub fn compact(ctx: &Ctx, markdown: bool) -> Result<()> {
    let n = ctx.size(1_000_000, 100_000);
    let cfg = Config {
        res: ctx.size(256, 128),
        views: ctx.size(8, 4),
        bins: 8,
        spp: 4,
        pca_k: vec![4, 8, 16],
        hsh_orders: vec![1, 2, 3],
        gauss: true,
    };
    let sets = std::env::var("NDFI_BENCH_COMPACT_SETS")
        .unwrap_or_else(|_| "slab,gas,sphere-vgroove".into());
    for kind in sets.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let set = SynthKind::parse(kind, n)?.generate(1);
        let table = measure(&set, kind, &cfg)?;
        table.print(markdown);
    }
    let notes = [
        "bytes: every mip level of every view as the form would store it; the sparse forms count their non-zero bins: every level as CSR (indptr u32 × (W_l²+1), index u8, counts in the smallest of u8/u16/u32 holding S²·4^l), or level 0 only with mips summed on read (indptr u32 a pixel; counts form: index and count per non-zero bin; samples form: one index a hit sample); the fixed forms store every pixel, empty ones included (\"covered pixels only + mask\": the same forms storing only the pixels with a hit, plus a 1-bit occupancy mask per pixel of every level; 8-bit tile scales spread over the tile); `+ cov` forms keep coverage exact as a hit count of the same width",
        "PSNR: linear RGB, peak 1, over the covered pixels, of shading the difference (decoded − dense f32) of the covered pixels with shade_blocks_into (the per-pixel dot product of shade_slice_into), per view × 16 lights × Blinn-Phong exponents 1, 16, 64; median and worst image",
        "mip err: largest |decoded level l+1 − 2×2 mean of decoded level l| in bin value (linear forms; LEAN's moments are means too, but its lobe is not linear)",
        "encode: seconds over all views, measured inside the bake's consumer while the next view is sampled beside it (a noisy 2-core machine)",
    ];
    for n in notes {
        if markdown {
            println!("- {n}");
        } else {
            println!("  note: {n}");
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi::math::NormalMapping;

    /// A deterministic tiny imposter view: counts per pixel at level 0 and
    /// its mips, `[w, w, B²]`.
    fn tiny_levels(g: &Geom, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = ndfi::math::SplitMix64::new(seed);
        let b2 = g.b2();
        let s = g.spp2 as usize;
        let mut l0 = vec![0.0f32; g.pixels(0) * b2];
        for px in l0.chunks_exact_mut(b2) {
            // Some pixels empty, the others a cluster of bins plus noise.
            if rng.next_f64() < 0.2 {
                continue;
            }
            let centre = (rng.next_u64() % b2 as u64) as usize;
            for _ in 0..s {
                if rng.next_f64() < 0.1 {
                    continue;
                }
                let b = if rng.next_f64() < 0.6 {
                    centre
                } else {
                    (rng.next_u64() % b2 as u64) as usize
                };
                px[b] += 1.0;
            }
            px.iter_mut().for_each(|v| *v /= s as f32);
        }
        let mut out = vec![l0];
        for l in 1..g.levels() {
            let d = downsample_ndf(&out[l - 1], g.sides[l - 1], b2);
            out.push(d);
        }
        out
    }

    fn moments_of(levels: &[Vec<f32>], b2: usize) -> Moments {
        let mut m = Moments::new(b2);
        for l in levels {
            m.add(l);
        }
        m
    }

    #[test]
    fn pca_with_every_component_reproduces_dense() {
        let g = Geom::new(8, 4, 2);
        let bins = NormalBins::new(NormalMapping::EqualArea, 4);
        let levels = tiny_levels(&g, 3);
        let u = area_distribution(&bins);
        let (basis, _) = moments_of(&levels, g.b2()).pca(&u, g.b2() - 1);
        assert_eq!(basis.k, g.b2() - 1);
        let codec = Codec::Linear {
            name: "PCA".into(),
            basis,
            quant: Quant::F32,
        };
        let refs: Vec<&[f32]> = levels.iter().map(Vec::as_slice).collect();
        let need = vec![true; g.levels()];
        let enc = encode(&codec, &g, &bins, &refs, &need);
        for (l, dec) in enc.decoded.iter().enumerate() {
            let dec = dec.as_ref().unwrap();
            let err = dec
                .iter()
                .zip(&levels[l])
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(err < 1e-5, "level {l}: {err}");
        }
        assert!(enc.lin_err < 1e-5, "{}", enc.lin_err);
        assert!(mip_error(&g, &enc.decoded) < 1e-5);
        // Fewer components lose something on this noisy data.
        let (small, _) = moments_of(&levels, g.b2()).pca(&u, 2);
        let codec = Codec::Linear {
            name: "PCA".into(),
            basis: small,
            quant: Quant::F32,
        };
        let enc = encode(&codec, &g, &bins, &refs, &need);
        let err = enc.decoded[0]
            .as_ref()
            .unwrap()
            .iter()
            .zip(&levels[0])
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(err > 1e-3);
    }

    #[test]
    fn pca_loses_exactly_the_dropped_variance() {
        // The covariance accumulated from the non-zero bins is the one of
        // the residuals: K components lose the sum of the other eigenvalues.
        let g = Geom::new(8, 4, 4);
        let bins = NormalBins::new(NormalMapping::EqualArea, 4);
        let levels = tiny_levels(&g, 5);
        let u = area_distribution(&bins);
        let refs: Vec<&[f32]> = levels.iter().map(Vec::as_slice).collect();
        let need = vec![true; g.levels()];
        for k in [1, 3, 7] {
            let (basis, values) = moments_of(&levels, g.b2()).pca(&u, k);
            let dropped: f64 = values[k..].iter().sum();
            let codec = Codec::Linear {
                name: "PCA".into(),
                basis,
                quant: Quant::F32,
            };
            let enc = encode(&codec, &g, &bins, &refs, &need);
            let err: f64 = enc
                .decoded
                .iter()
                .zip(&levels)
                .map(|(d, h)| {
                    d.as_ref()
                        .unwrap()
                        .iter()
                        .zip(h)
                        .map(|(a, b)| ((a - b) as f64).powi(2))
                        .sum::<f64>()
                })
                .sum();
            assert!(
                (err - dropped).abs() <= 1e-4 * dropped.max(1e-6),
                "K {k}: error {err}, dropped eigenvalues {dropped}"
            );
        }
    }

    #[test]
    fn eigen_pairs_satisfy_the_equation() {
        let n = 5;
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] =
                    1.0 / (1.0 + i as f64 + j as f64) + if i == j { i as f64 } else { 0.0 };
            }
        }
        let eig = sym_eigen(a.clone(), n);
        for w in eig.windows(2) {
            assert!(w[0].0 >= w[1].0);
        }
        for (lambda, v) in &eig {
            for i in 0..n {
                let av: f64 = (0..n).map(|j| a[i * n + j] * v[j]).sum();
                assert!((av - lambda * v[i]).abs() < 1e-10);
            }
        }
    }

    #[test]
    fn hsh_basis_is_orthonormal_and_keeps_coverage() {
        let bins = NormalBins::new(NormalMapping::EqualArea, 8);
        for (order, k) in [(1, 3), (2, 8), (3, 15)] {
            let basis = hsh_basis(&bins, order);
            assert_eq!(basis.k, k);
            let b2 = basis.b2;
            for i in 0..k {
                let ei = &basis.e[i * b2..(i + 1) * b2];
                assert!(ei.iter().sum::<f32>().abs() < 1e-5);
                for j in 0..k {
                    let ej = &basis.e[j * b2..(j + 1) * b2];
                    let d: f32 = ei.iter().zip(ej).map(|(a, b)| a * b).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((d - want).abs() < 1e-5, "{order}: {i} {j} {d}");
                }
            }
        }
    }

    #[test]
    fn sparse_size_is_the_hand_count_on_two_pixels() {
        // B² = 4, S² = 4: pixel 0 all samples in bin 0, pixel 1 in 0, 1, 1, 3.
        let slice = [1.0, 0.0, 0.0, 0.0, 0.25, 0.5, 0.0, 0.25];
        let csr = Csr::encode(&slice, 4, 4);
        assert_eq!(csr.indptr, vec![0, 1, 4]);
        assert_eq!(csr.indices, vec![0, 0, 1, 3]);
        assert_eq!(csr.counts, vec![4, 1, 2, 1]);
        // indptr 3 × 4 B, indices 4 × 1 B, counts 4 × 1 B (4 fits u8).
        assert_eq!(csr.bytes(4, 4), 12 + 4 + 4);
        assert_eq!(csr.decode(4, 4), slice.to_vec());
        // At level 2 (S²·16 = 64) still u8, at level 3 (256) u16 counts.
        assert_eq!(csr_bytes(2, 4, 4, 64), 20);
        assert_eq!(csr_bytes(2, 4, 4, 256), 12 + 4 + 8);
        // More than 256 bins: u16 indices.
        assert_eq!(csr_bytes(2, 4, 17 * 17, 4), 12 + 8 + 4);
    }

    #[test]
    fn level0_sparse_forms_are_the_hand_count_and_sum_their_mips() {
        // W 2, B 2, S 2: four pixels of counts over four bins.
        let g = Geom::new(2, 2, 2);
        let bins = NormalBins::new(NormalMapping::EqualArea, 2);
        let counts = [4, 0, 0, 0, 1, 2, 0, 1, 0, 0, 0, 0, 0, 0, 4, 0];
        let l0: Vec<f32> = counts.iter().map(|&c| c as f32 / 4.0).collect();
        let l1 = downsample_ndf(&l0, 2, 4);
        let levels = [&l0[..], &l1[..]];
        let need = [true, true];
        // indptr 4 × 4 B; counts form 5 non-zeros × (u8 bin + u8 count),
        // samples form 12 hits × u8 bin.
        for (samples, bytes) in [(false, 16 + 10), (true, 16 + 12)] {
            let enc = encode(&Codec::SparseLevel0 { samples }, &g, &bins, &levels, &need);
            assert_eq!(enc.bytes, bytes);
            assert_eq!(enc.decoded[0].as_deref(), Some(&l0[..]));
            assert_eq!(enc.decoded[1].as_deref(), Some(&l1[..]));
        }
    }

    #[test]
    fn a_single_bin_comes_back_from_lean_and_gaussian() {
        let bins = NormalBins::new(NormalMapping::EqualArea, 8);
        let plane = Plane::new(&bins);
        let b2 = 64;
        for target in [0usize, 19, 36, 63] {
            let mut h = vec![0.0f32; b2];
            h[target] = 0.75;
            let m = lean_moments(&h, &plane);
            let mut out = vec![0.0f32; b2];
            lean_lobe(&m, 0.75, &plane, &mut out);
            assert!(
                out[target] > 0.9 * 0.75,
                "LEAN bin {target}: {}",
                out[target]
            );
            assert!((out.iter().sum::<f32>() - 0.75).abs() < 1e-5);
            let (mut lobes, mut w0) = gauss_fit(&h, 8);
            gauss_quantize(&mut lobes, &mut w0, 8);
            gauss_render(&lobes, w0, 8, 0.75, &mut out);
            assert!(
                out[target] > 0.95 * 0.75,
                "Gaussian bin {target}: {}",
                out[target]
            );
            assert!((out.iter().sum::<f32>() - 0.75).abs() < 1e-5);
        }
    }

    #[test]
    fn the_lean_lobe_keeps_the_stored_mean() {
        // A broad cluster at the rim: the binned lobe, cut off there, is
        // moved until its mean is the stored one.
        let bins = NormalBins::new(NormalMapping::EqualArea, 8);
        let plane = Plane::new(&bins);
        let mut h = vec![0.0f32; 64];
        for (b, v) in [
            (6, 0.2),
            (7, 0.3),
            (14, 0.1),
            (15, 0.2),
            (23, 0.1),
            (5, 0.1),
        ] {
            h[b] = v;
        }
        let m = lean_moments(&h, &plane);
        let mut out = vec![0.0f32; 64];
        lean_lobe(&m, 1.0, &plane, &mut out);
        let back = lean_moments(&out, &plane);
        for i in 0..2 {
            assert!(
                (back[i] - m[i]).abs() < 0.01,
                "{i}: {} vs {}",
                back[i],
                m[i]
            );
        }
    }

    #[test]
    fn tiny_bake_measures_every_candidate() {
        let set = SynthKind::parse("sphere-vgroove", 3000)
            .unwrap()
            .generate(1);
        let cfg = Config {
            res: 16,
            views: 2,
            bins: 8,
            spp: 4,
            pca_k: vec![4, 63],
            hsh_orders: vec![1, 3],
            gauss: true,
        };
        let t = measure(&set, "sphere-vgroove", &cfg).unwrap();
        let row = |name: &str| t.rows.iter().find(|r| r.name.starts_with(name)).unwrap();
        let dense = row("dense f32");
        assert_eq!(dense.bytes, 4 * 64 * 4 * (256 + 64 + 16 + 4 + 1));
        let sparse = row("sparse");
        assert!(sparse.exact && sparse.mip_err == Some(0.0));
        // Against the ground truth: the lossless forms lose nothing, and
        // dense f32 itself is close to it.
        for r in [dense, sparse] {
            assert!(!r.gt_loss[0].is_empty() && r.gt_loss.iter().flatten().all(|&x| x == 0.0));
        }
        assert!(median_worst(&dense.gt_psnr[0]).0 > 20.0);
        for name in [
            "sparse level 0 only, counts",
            "sparse level 0 only, samples",
        ] {
            let r = row(name);
            assert!(r.exact && r.bytes < sparse.bytes, "{name}");
        }
        assert!(dense.masked.unwrap() < dense.bytes as f64);
        assert!(sparse.bytes < dense.bytes);
        assert!(sparse.psnr[0].iter().all(|p| p.is_infinite()));
        let f16 = row("dense f16");
        assert_eq!(f16.bytes * 2, dense.bytes);
        assert!(median_worst(&f16.psnr[0]).1 > 50.0);
        let full = row("PCA K 63 f16");
        assert!(median_worst(&full.psnr[0]).1 > 45.0);
        for r in &t.rows {
            assert!(r.psnr.iter().all(|p| !p.is_empty()), "{}", r.name);
            assert_eq!(r.psnr.len(), 3, "levels 0, 2, 4");
        }
        // The fewest components lose the most.
        let k4 = median_worst(&row("PCA K 4 f16").psnr[0]).0;
        assert!(k4 < median_worst(&full.psnr[0]).0);
    }
}
