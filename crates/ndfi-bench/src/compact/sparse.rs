//! The exact sparse form: compressed sparse rows of sample counts.

use rayon::prelude::*;

use super::geom::{index_bytes, uint_bytes};

/// Bytes of one (view, level) slice in the exact sparse form: indptr u32 ×
/// (pixels + 1), then per non-zero bin its index and its count.
pub(super) fn csr_bytes(pixels: usize, nnz: usize, b2: usize, scale: u64) -> u64 {
    4 * (pixels as u64 + 1) + nnz as u64 * (index_bytes(b2) + uint_bytes(scale))
}

/// A slice in compressed sparse rows: pixel `p`'s bins are
/// `indices[indptr[p]..indptr[p+1]]` with their sample counts.
#[derive(Debug, PartialEq)]
pub(super) struct Csr {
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

    pub(super) fn decode(&self, b2: usize, scale: u64) -> Vec<f32> {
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
