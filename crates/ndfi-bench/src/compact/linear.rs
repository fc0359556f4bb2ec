//! Linear bases over the bins: PCA (fitted from the second moments of the
//! bake) and hemispherical harmonics (fixed).

use ndfi::math::NormalBins;
use rayon::prelude::*;

use super::geom::area_distribution;

/// `K` orthonormal vectors over the `B²` bins, each summing to zero, plus
/// the distribution `u` (summing to 1) that carries the coverage:
/// `NDF ≈ cov·u + Σ_k c_k·e_k` with `c_k = e_k·(NDF − cov·u)`, so the
/// reconstruction's coverage is exactly `cov` and the map is linear.
#[derive(Clone, Debug)]
pub(super) struct Basis {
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
    pub(super) fn project(&self, slice: &[f32]) -> Vec<f32> {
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
    pub(super) fn reconstruct(&self, coefs: &[f32], cov: &[f32]) -> Vec<f32> {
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
pub(super) fn hsh_basis(bins: &NormalBins, order: usize) -> Basis {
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
pub(super) fn sym_eigen(mut a: Vec<f64>, n: usize) -> Vec<(f64, Vec<f64>)> {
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
pub(super) struct Moments {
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
