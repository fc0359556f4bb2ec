//! The shading metric: the lights and exponents, the ground truth's mips,
//! the PSNR of a decoded slice against dense f32 and against the truth, and
//! the mip-consistency error.

use std::f64::consts::PI;

use ndfi::math::Vec3;
use ndfi::ndf::downsample_ndf;
use ndfi::shade::{shade_blocks_into, BinRadiance, BlinnPhong, DirectionalLight, Lighting};
use rayon::prelude::*;

use super::geom::Geom;

/// Levels whose shading is compared (those the imposter has).
pub(super) const SHADED_LEVELS: [usize; 3] = [0, 2, 4];
/// Blinn-Phong exponents of the shading metric.
pub(super) const EXPONENTS: [f32; 3] = [1.0, 16.0, 64.0];
/// Lights per view of the shading metric.
const LIGHTS: usize = 16;
/// Irradiance of each light.
const IRRADIANCE: f32 = 2.0;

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
pub(super) fn conditions(frame: [Vec3; 3]) -> Vec<(BlinnPhong, Lighting)> {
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
pub(super) fn halve(px: &[[f32; 4]], w: usize) -> Vec<[f32; 4]> {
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
pub(super) fn psnr_images(a: &[[f32; 4]], b: &[[f32; 4]], covered: &[bool]) -> f64 {
    let (mut se, mut n) = (0.0f64, 0usize);
    for ((p, q), _) in a.iter().zip(b).zip(covered).filter(|(_, &c)| c) {
        for i in 0..3 {
            se += ((p[i] - q[i]) as f64).powi(2);
        }
        n += 3;
    }
    psnr_of_mse(se / n.max(1) as f64)
}

/// PSNR at peak 1 of a mean squared error; `∞` where it is zero.
fn psnr_of_mse(mse: f64) -> f64 {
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
pub(super) fn psnr_of_delta(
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
        .map(|se| psnr_of_mse(se / (3 * n) as f64))
        .collect()
}

/// Largest |level l+1 − 2×2 mean of level l| over the decoded levels.
pub(super) fn mip_error(g: &Geom, decoded: &[Option<Vec<f32>>]) -> f64 {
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
