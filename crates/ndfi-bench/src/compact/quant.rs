//! Quantised coefficient storage: f32, f16, or 8 bits with a scale per tile.

use half::f16;
use half::slice::HalfFloatSliceExt;
use rayon::prelude::*;

/// Pixels per side of a tile sharing one scale per component (8-bit forms).
pub(super) const TILE: usize = 8;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Quant {
    /// Unquantised (for tests).
    #[cfg_attr(not(test), allow(dead_code))]
    F32,
    F16,
    /// i8 with an f16 scale per component per 8×8 pixel tile.
    Q8Tile,
}

impl Quant {
    pub(super) fn label(self) -> &'static str {
        match self {
            Quant::F32 => "f32",
            Quant::F16 => "f16",
            Quant::Q8Tile => "8-bit/tile",
        }
    }
}

/// `coefs` (`[w, w, k]`) through the storage of `q`: the values read back
/// and the bytes stored.
pub(super) fn quantize(coefs: &[f32], w: usize, k: usize, q: Quant) -> (Vec<f32>, u64) {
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
