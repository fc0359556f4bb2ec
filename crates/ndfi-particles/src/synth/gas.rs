//! A uniform random cloud: the sparse case, where coverage must stay low.

use ndfi_math::SplitMix64;

use super::{assemble, note, Part};
use crate::ParticleSet;

/// `n` particle centres independently uniform in the box `[min, max]`.
#[derive(Clone, Debug, PartialEq)]
pub struct Gas {
    pub n: usize,
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Particle radius; `None` gives a tenth of the mean spacing
    /// `(volume / n)^(1/3)`.
    pub particle_radius: Option<f32>,
}

impl Gas {
    /// `n` particles in the cube `[-1, 1]³`.
    pub fn new(n: usize) -> Gas {
        Gas {
            n,
            min: [-1.0; 3],
            max: [1.0; 3],
            particle_radius: None,
        }
    }

    /// The particle radius in use.
    pub fn particle_radius(&self) -> f32 {
        self.particle_radius.unwrap_or_else(|| {
            let volume: f64 = (0..3).map(|k| (self.max[k] - self.min[k]) as f64).product();
            let r = 0.1 * (volume.abs() / self.n.max(1) as f64).cbrt();
            // A degenerate (flat) box still needs a positive radius.
            if r > 0.0 {
                r as f32
            } else {
                1e-3
            }
        })
    }

    pub(super) fn build(&self, seed: u64) -> ParticleSet {
        let parts = [Part {
            name: "gas",
            len: self.n,
            radius: self.particle_radius(),
        }];
        let (lo, hi) = (self.min.map(f64::from), self.max.map(f64::from));
        let notes = vec![note("box", format!("{:?} .. {:?}", self.min, self.max))];
        assemble(&parts, false, notes, |i| {
            let mut rng = SplitMix64::stream(seed, i as u64);
            // Clamped: lo + u·(hi − lo) can round past hi in f32.
            [0, 1, 2].map(|k| {
                ((lo[k] + rng.next_f64() * (hi[k] - lo[k])) as f32)
                    .clamp(self.min[k].min(self.max[k]), self.max[k].max(self.min[k]))
            })
        })
    }
}
