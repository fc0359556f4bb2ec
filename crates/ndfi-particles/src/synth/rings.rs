//! Ring layouts: particles on concentric rings (latitude circles of a sphere,
//! or circles of a disc), stored ring after ring with the angle increasing.

use std::f64::consts::TAU;

/// A layer of rings. Ring `j` has coordinate `v0 + j` (a latitude index on a
/// sphere, a radius in spacings on a disc) and `starts[j+1] - starts[j]`
/// particles at angles `φ = 2π (i + s_j) / m_j`, where the stagger `s_j` is one
/// half on every other ring so neighbouring rings interlock.
pub(super) struct Rings {
    v0: f64,
    starts: Vec<usize>,
}

impl Rings {
    /// Rings with coordinates `v0, v0 + 1, ...` (`count` of them), ring `j`
    /// holding `per_ring(v0 + j)` particles (at least one).
    pub fn new(v0: f64, count: usize, per_ring: impl Fn(f64) -> usize) -> Rings {
        let mut starts = Vec::with_capacity(count + 1);
        starts.push(0);
        let mut total = 0;
        for j in 0..count {
            total += per_ring(v0 + j as f64).max(1);
            starts.push(total);
        }
        Rings { v0, starts }
    }

    pub fn len(&self) -> usize {
        *self.starts.last().unwrap_or(&0)
    }

    /// Ring coordinate `v` and angle `φ ∈ [0, 2π)` of the layer's particle `i`.
    #[inline]
    pub fn locate(&self, i: usize) -> (f64, f64) {
        let j = self.starts.partition_point(|&s| s <= i) - 1;
        let m = self.starts[j + 1] - self.starts[j];
        let stagger = if j % 2 == 1 { 0.5 } else { 0.0 };
        let phi = TAU * ((i - self.starts[j]) as f64 + stagger) / m as f64;
        (self.v0 + j as f64, phi)
    }
}
