//! Mean SSIM (Wang, Bovik, Sheikh, Simoncelli 2004) on one channel in [0,1].

pub(crate) const WINDOW: usize = 11;
const SIGMA: f64 = 1.5;
const C1: f64 = (0.01 * 1.0) * (0.01 * 1.0); // (K1·L)²
const C2: f64 = (0.03 * 1.0) * (0.03 * 1.0); // (K2·L)²

/// Normalised 1-D Gaussian; the 2-D window is its outer product, which makes
/// the filtering separable.
fn kernel() -> [f64; WINDOW] {
    let r = (WINDOW / 2) as f64;
    let mut k = [0.0; WINDOW];
    for (i, v) in k.iter_mut().enumerate() {
        let x = i as f64 - r;
        *v = (-x * x / (2.0 * SIGMA * SIGMA)).exp();
    }
    let sum: f64 = k.iter().sum();
    k.map(|v| v / sum)
}

/// Mean of the SSIM map over every window position fully inside the image
/// ("valid" filtering, as Wang's reference `ssim.m`). The caller guarantees
/// `w, h >= WINDOW` and `a.len() == b.len() == w·h`.
pub(crate) fn mean_ssim(a: &[f64], b: &[f64], w: usize, h: usize) -> f64 {
    let k = kernel();
    let ow = w - WINDOW + 1;
    let oh = h - WINDOW + 1;
    // Horizontal pass for the five moments: a, b, a², b², ab.
    let mut rows = vec![[0.0f64; 5]; ow * h];
    for y in 0..h {
        let (ra, rb) = (&a[y * w..(y + 1) * w], &b[y * w..(y + 1) * w]);
        for x in 0..ow {
            let mut m = [0.0; 5];
            for (i, &g) in k.iter().enumerate() {
                let (p, q) = (ra[x + i], rb[x + i]);
                m[0] += g * p;
                m[1] += g * q;
                m[2] += g * p * p;
                m[3] += g * q * q;
                m[4] += g * (p * q); // grouped so swapping a and b is exact
            }
            rows[y * ow + x] = m;
        }
    }
    let mut total = 0.0;
    let mut m = vec![[0.0f64; 5]; ow];
    for y in 0..oh {
        m.iter_mut().for_each(|v| *v = [0.0; 5]);
        for (i, &g) in k.iter().enumerate() {
            let row = &rows[(y + i) * ow..(y + i + 1) * ow];
            for (acc, r) in m.iter_mut().zip(row) {
                for c in 0..5 {
                    acc[c] += g * r[c];
                }
            }
        }
        for &[mu_a, mu_b, ea2, eb2, eab] in &m {
            let var_a = ea2 - mu_a * mu_a;
            let var_b = eb2 - mu_b * mu_b;
            let cov = eab - mu_a * mu_b;
            total += ((2.0 * mu_a * mu_b + C1) * (2.0 * cov + C2))
                / ((mu_a * mu_a + mu_b * mu_b + C1) * (var_a + var_b + C2));
        }
    }
    total / (ow * oh) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_is_normalised_symmetric_and_peaked() {
        let k = kernel();
        assert!((k.iter().sum::<f64>() - 1.0).abs() < 1e-15);
        for i in 0..WINDOW {
            assert_eq!(k[i], k[WINDOW - 1 - i]);
        }
        // Ratio of neighbouring taps at the centre is exp(-1/(2σ²)).
        assert!((k[6] / k[5] - (-1.0 / 4.5f64).exp()).abs() < 1e-14);
    }

    #[test]
    fn mean_is_over_valid_positions_only() {
        // A 12×11 image has 2×1 valid window positions. One changed pixel in
        // column 0, row 5 is seen only by the first window, with weight
        // g = k[0]·k[5]; the second window gives exactly 1.
        let (w, h) = (12, 11);
        let a = vec![0.5; w * h];
        let mut b = a.clone();
        b[5 * w] = 0.9;
        let k = kernel();
        let g = k[0] * k[5];
        // First window, by hand: μa = 0.5, σa² = 0, cov = 0,
        // μb = 0.5 + 0.4g, σb² = 0.4²·g(1 − g).
        let mu_b = 0.5 + 0.4 * g;
        let var_b = 0.16 * g * (1.0 - g);
        let first = ((2.0 * 0.5 * mu_b + C1) * C2) / ((0.25 + mu_b * mu_b + C1) * (var_b + C2));
        let expected = (first + 1.0) / 2.0;
        assert!((mean_ssim(&a, &b, w, h) - expected).abs() < 1e-12);
        // Column 11 is seen only by the second window, with the same weight.
        let mut b2 = a.clone();
        b2[5 * w + 11] = 0.9;
        assert!((mean_ssim(&a, &b2, w, h) - expected).abs() < 1e-12);
    }
}
