//! Sparse Gaussian fit (thesis): axis-aligned lobes over the bin plane,
//! fitted by EM and stored in 32 bits each.

/// Lobes of the sparse Gaussian fit, and its EM iterations.
pub(super) const LOBES: usize = 8;
const EM_ITERS: usize = 6;

/// One fitted lobe in bin units over `[0, B]²`.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Lobe {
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
pub(super) fn gauss_fit(h: &[f32], b: usize) -> (Vec<Lobe>, f64) {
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
pub(super) fn gauss_quantize(lobes: &mut [Lobe], w0: &mut f64, b: usize) {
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
pub(super) fn gauss_render(lobes: &[Lobe], w0: f64, b: usize, cov: f32, out: &mut [f32]) {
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
