//! The fast ambient occlusion (docs/design.md §4.10): each particle's
//! directional visibility, precomputed once per dataset and independent
//! of the view, evaluated at a sample's normal in a few operations.
//!
//! (Interface only: the estimator is being written.)

use ndfi_math::Vec3;

use crate::scene::Scene;

/// How the precompute samples visibility.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FastAoParams {
    /// `D`: a sphere farther than this along a direction does not occlude.
    pub distance: f32,
}

impl Default for FastAoParams {
    fn default() -> Self {
        FastAoParams {
            distance: f32::INFINITY,
        }
    }
}

/// Every particle's precomputed occlusion, by index in the scene's set.
#[derive(Clone, Debug, PartialEq)]
pub struct FastAo {
    len: usize,
}

impl FastAo {
    /// Precomputes the occlusion of every particle of `scene`.
    pub fn build(scene: &Scene, _params: &FastAoParams) -> FastAo {
        FastAo { len: scene.len() }
    }

    /// `A` of particle `index`'s point with unit world normal `n`.
    pub fn at(&self, index: u32, _n: Vec3) -> f32 {
        debug_assert!((index as usize) < self.len);
        1.0
    }

    /// Particles covered.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn memory_bytes(&self) -> usize {
        0
    }
}
