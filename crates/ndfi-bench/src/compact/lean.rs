//! LEAN-style moments: the mean and covariance of the normals in the
//! `(n_x, n_y)` plane, and the binned Gaussian lobe read back from them.

use std::f64::consts::PI;

use ndfi::math::NormalBins;
use rayon::prelude::*;

use super::geom::area_distribution;

/// `(n_x, n_y)` of every bin's representative, and the minimum variance of
/// a lobe (a uniform spread over one bin of area π/B²).
pub(super) struct Plane {
    xy: Vec<[f64; 2]>,
    area: Vec<f64>,
    min_var: f64,
}

impl Plane {
    pub(super) fn new(bins: &NormalBins) -> Plane {
        let b = bins.bins() as f64;
        Plane {
            xy: bins.representatives().iter().map(|n| [n.x, n.y]).collect(),
            area: area_distribution(bins),
            min_var: PI / (12.0 * b * b),
        }
    }
}

/// `Σ_b h_b·[x, y, x², y², xy]` of every pixel.
pub(super) fn lean_moments(slice: &[f32], plane: &Plane) -> Vec<f32> {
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
pub(super) fn lean_lobe(m: &[f32], cov: f32, plane: &Plane, out: &mut [f32]) {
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
