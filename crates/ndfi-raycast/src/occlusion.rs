//! Ambient occlusion of a visible surface point (docs/design.md §4.10):
//!
//! `A(x) = (1/π) ∫_{n·ω>0} V(x, ω) (n·ω) dω`,
//!
//! with `V = 1` where the ray from `x` along `ω` meets no other sphere
//! within the distance `D`. A point's occlusion depends only on its
//! particle and its normal (the point is `c + r·n`), so the ground truth and
//! the NDF, which see the same samples, give it the same value.
//!
//! Two estimators: [`AoMethod::Rays`], the reference, casts `N`
//! deterministic stratified cosine-weighted rays through the tree (no seed,
//! no noise between runs: the pattern is a function of the particle id);
//! [`AoMethod::Fast`] evaluates each particle's precomputed directional
//! visibility ([`crate::FastAo`]) at the normal.

use std::f64::consts::TAU;
use std::sync::Arc;

use ndfi_math::{hash_u64, Vec3};

use crate::camera::ViewBasis;
use crate::fast_ao::{FastAo, FastAoParams};
use crate::geom::f32v;
use crate::scene::Scene;

/// Rays per sample of the reference occlusion by default.
pub const DEFAULT_AO_RAYS: u32 = 16;
/// Most rays per sample accepted (a 512² 4×4 render at this count is about
/// four billion rays).
pub const MAX_AO_RAYS: u32 = 1024;

/// How a sample's occlusion is estimated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum AoMethod {
    /// `rays` stratified cosine-weighted rays per sample: the reference.
    Rays,
    /// Each particle's precomputed visibility, evaluated at the normal.
    Fast,
}

impl AoMethod {
    pub const ALL: [AoMethod; 2] = [AoMethod::Rays, AoMethod::Fast];

    /// The name on the command line (`--ao`) and in file metadata.
    pub fn name(self) -> &'static str {
        match self {
            AoMethod::Rays => "rays",
            AoMethod::Fast => "fast",
        }
    }

    pub fn from_name(s: &str) -> Option<AoMethod> {
        AoMethod::ALL.into_iter().find(|m| m.name() == s)
    }
}

/// What an occlusion is asked for: the method, its rays (for
/// [`AoMethod::Rays`]) and the distance `D` within which a sphere occludes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AoParams {
    pub method: AoMethod,
    pub rays: u32,
    /// `D`; `f32::INFINITY` for unbounded.
    pub distance: f32,
}

impl Default for AoParams {
    fn default() -> Self {
        AoParams {
            method: AoMethod::Rays,
            rays: DEFAULT_AO_RAYS,
            distance: f32::INFINITY,
        }
    }
}

impl AoParams {
    /// Checks the parameters, naming the option at fault.
    pub fn validate(&self) -> Result<(), String> {
        if self.method == AoMethod::Rays && (self.rays == 0 || self.rays > MAX_AO_RAYS) {
            return Err(format!(
                "--ao-rays {} is outside 1..={MAX_AO_RAYS}",
                self.rays
            ));
        }
        if self.distance.is_nan() || self.distance <= 0.0 {
            return Err(format!(
                "--ao-distance {} is not a positive distance (leave it out for unbounded)",
                self.distance
            ));
        }
        Ok(())
    }

    /// One line for a legend, an info listing or a log: `rays, 16 a sample`.
    pub fn describe(&self) -> String {
        let d = if self.distance.is_finite() {
            format!(", within {}", self.distance)
        } else {
            String::new()
        };
        match self.method {
            AoMethod::Rays => format!("rays, {} a sample{d}", self.rays),
            AoMethod::Fast => format!("fast{d}"),
        }
    }
}

/// The occlusion `params` ask for over one scene, with what it
/// precomputes (the fast method's visibility, once per dataset): cheap to
/// clone, and what every renderer keeps beside its scene.
#[derive(Clone, Debug)]
pub struct SceneAo {
    params: AoParams,
    fast: Option<Arc<FastAo>>,
    /// The rays' directions around `+z` before each particle's rotation.
    pattern: Arc<[[f64; 3]]>,
}

impl SceneAo {
    /// Prepares `params` over `scene` (the fast method's precompute runs
    /// here).
    pub fn new(scene: &Scene, params: AoParams) -> SceneAo {
        let fast = (params.method == AoMethod::Fast).then(|| {
            let p = FastAoParams {
                distance: params.distance,
                ..FastAoParams::default()
            };
            Arc::new(FastAo::build(scene, &p))
        });
        SceneAo {
            params,
            fast,
            pattern: ray_pattern(params.rays).into(),
        }
    }

    pub fn params(&self) -> &AoParams {
        &self.params
    }

    /// The precomputed visibility of the fast method.
    pub fn fast(&self) -> Option<&FastAo> {
        self.fast.as_deref()
    }

    /// The occlusion to evaluate for `scene`'s samples (the scene this was
    /// prepared over).
    pub fn occlusion<'a>(&'a self, scene: &'a Scene) -> Occlusion<'a> {
        match &self.fast {
            Some(f) => Occlusion::fast(scene, f),
            None => Occlusion {
                scene,
                kind: Kind::Rays {
                    pattern: &self.pattern,
                    distance: self.params.distance,
                },
            },
        }
    }
}

/// `rays` cosine-weighted directions around `+z`: direction `k` has
/// `u = (k + ½)/N` (so `n·ω = sqrt(1 − u)` is stratified) and azimuth
/// `2π·φ₂(k)`, `φ₂` the base-2 radical inverse.
fn ray_pattern(rays: u32) -> Vec<[f64; 3]> {
    (0..rays)
        .map(|k| {
            let u = (k as f64 + 0.5) / rays as f64;
            let phi = TAU * radical_inverse2(k);
            let r = u.sqrt();
            [r * phi.cos(), r * phi.sin(), (1.0 - u).sqrt()]
        })
        .collect()
}

/// An occlusion ready to evaluate for the samples of one scene.
#[derive(Clone, Copy)]
pub struct Occlusion<'a> {
    scene: &'a Scene,
    kind: Kind<'a>,
}

#[derive(Clone, Copy)]
enum Kind<'a> {
    Rays {
        pattern: &'a [[f64; 3]],
        distance: f32,
    },
    Fast(&'a FastAo),
}

impl<'a> Occlusion<'a> {
    /// The precomputed visibility `fast` of `scene`'s particles.
    pub fn fast(scene: &'a Scene, fast: &'a FastAo) -> Self {
        Occlusion {
            scene,
            kind: Kind::Fast(fast),
        }
    }

    /// `A` of the visible point of particle `particle` (a hit's id) whose
    /// unit world normal is `n`: in `[0, 1]`, exactly 1 where nothing
    /// occludes it.
    pub fn at(&self, particle: u32, n: Vec3) -> f32 {
        match self.kind {
            Kind::Rays { pattern, distance } => self.by_rays(particle, n, pattern, distance),
            Kind::Fast(f) => f.at(particle - self.scene.first_id, n),
        }
    }

    /// The fraction of the pattern's cosine-weighted directions around `n`
    /// that escape: an unbiased estimate of `A`, since the cosine density
    /// is `(n·ω)/π`. The pattern is turned about `n` by an angle hashed from
    /// the particle id, so neighbouring particles do not share it.
    fn by_rays(&self, particle: u32, n: Vec3, pattern: &[[f64; 3]], distance: f32) -> f32 {
        let Some(p) = self.scene.sphere_of(particle) else {
            return 1.0;
        };
        let o = [0, 1, 2].map(|k| p.c[k] + p.r * [n.x, n.y, n.z][k] as f32);
        let (t, b) = tangent_frame(n);
        let rho = TAU * (hash_u64(particle as u64) >> 11) as f64 / (1u64 << 53) as f64;
        let (t, b) = (t * rho.cos() + b * rho.sin(), b * rho.cos() - t * rho.sin());
        let mut hint = u32::MAX;
        let open = pattern
            .iter()
            .filter(|[x, y, z]| {
                let d = t * *x + b * *y + n * *z;
                !self
                    .scene
                    .occluded(o, f32v(d), distance, particle, &mut hint)
            })
            .count();
        if open == pattern.len() {
            1.0
        } else {
            open as f32 / pattern.len() as f32
        }
    }
}

/// The unit world normal of a view-plane normal `(n_x, n_y)` in `basis`,
/// on the visible hemisphere (`n_z = sqrt(1 − n_x² − n_y²)`): where the
/// orthographic ground truth and the NDF both evaluate a sample's
/// occlusion, since the NDF's samples carry only these two numbers.
pub fn view_plane_normal(basis: &ViewBasis, n: [f32; 2]) -> Vec3 {
    let (x, y) = (n[0] as f64, n[1] as f64);
    let z = (1.0 - x * x - y * y).max(0.0).sqrt();
    basis.to_world(Vec3::new(x, y, z)).normalize()
}

/// Base-2 radical inverse (van der Corput) of `k`, in `[0, 1)`.
fn radical_inverse2(k: u32) -> f64 {
    k.reverse_bits() as f64 / (1u64 << 32) as f64
}

/// Two unit vectors completing `n` to a right-handed orthonormal basis, a
/// continuous function of `n` except across `n_z = 0⁻` (Duff et al. 2017).
fn tangent_frame(n: Vec3) -> (Vec3, Vec3) {
    let s = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        Vec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_tangent_frame_is_orthonormal() {
        for n in [
            Vec3::Z,
            -Vec3::Z,
            Vec3::X,
            Vec3::new(0.3, -0.5, 0.2).normalize(),
            Vec3::new(-0.1, 0.2, -0.9).normalize(),
        ] {
            let (t, b) = tangent_frame(n);
            for (x, y) in [(t, b), (t, n), (b, n)] {
                assert!(x.dot(y).abs() < 1e-12, "{n:?}");
            }
            for v in [t, b] {
                assert!((v.length() - 1.0).abs() < 1e-12);
            }
            assert!((t.cross(b) - n).length() < 1e-12, "right-handed at {n:?}");
        }
    }

    #[test]
    fn bad_parameters_name_the_option() {
        let bad = |rays, distance| AoParams {
            method: AoMethod::Rays,
            rays,
            distance,
        };
        assert!(bad(0, 1.0).validate().unwrap_err().contains("--ao-rays"));
        for d in [0.0, -1.0, f32::NAN] {
            assert!(bad(4, d).validate().unwrap_err().contains("--ao-distance"));
        }
        assert!(bad(4, f32::INFINITY).validate().is_ok());
    }
}
