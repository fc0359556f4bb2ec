use ndfi_math::Vec3;

use crate::{Brdf, EnvWeights, Lobes};

/// Trowbridge–Reitz (GGX) microfacet specular with the separable Smith
/// masking-shadowing `G = G1(l)·G1(v)` and Schlick's Fresnel, plus a tinted
/// Lambert lobe:
///
/// `f_r = kd/π·(1 − F(n·l))(1 − F(n·v)) + D(h)·G(l, v)·F(v·h) / (4 (n·l)(n·v))`
///
/// * `D(h) = α² / (π ((n·h)²(α² − 1) + 1)²)` with `α = roughness²`
///   (the usual perceptual remapping), normalised so `∫ D (n·h) dω_h = 1`.
/// * `G1(x) = 2(n·x) / ((n·x) + √(α² + (1 − α²)(n·x)²))`.
/// * `F(c) = F0 + (1 − F0)(1 − c)⁵`, per channel.
///
/// Energy: the specular lobe alone reflects at most 1 at every view (single
/// scattering with `G ≤ G1(v)` and `F ≤ 1`; the visible-normal integral of
/// `D·G1(v)` is exactly 1). The diffuse lobe gets what the Fresnel
/// transmits on the way in and out, `(1 − F(n·l))(1 − F(n·v))` (symmetric,
/// so the sum stays reciprocal); with `kd ≤ 1` the sum measured ≤ 1 at every
/// view and roughness tested (see the tests).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ggx {
    pub kd: [f32; 3],
    /// Reflectance at normal incidence (≈0.04 for dielectrics).
    pub f0: [f32; 3],
    /// Perceptual roughness in `(0, 1]`; `α = roughness²`. Values below
    /// `MIN_ROUGHNESS` are clamped so `D` stays finite.
    pub roughness: f32,
}

impl Ggx {
    pub const MIN_ROUGHNESS: f32 = 0.02;

    pub fn new(kd: [f32; 3], f0: [f32; 3], roughness: f32) -> Self {
        Ggx { kd, f0, roughness }
    }

    fn alpha(&self) -> f64 {
        let r = self.roughness.max(Self::MIN_ROUGHNESS) as f64;
        r * r
    }

    /// The microfacet distribution `D(cos θ_h)`.
    pub fn distribution(&self, cos_h: f64) -> f64 {
        let a2 = self.alpha() * self.alpha();
        let d = cos_h * cos_h * (a2 - 1.0) + 1.0;
        a2 / (std::f64::consts::PI * d * d)
    }

    /// Smith's `G1` for a direction at `cos θ` from the normal.
    pub fn g1(&self, cos: f64) -> f64 {
        let a2 = self.alpha() * self.alpha();
        2.0 * cos / (cos + (a2 + (1.0 - a2) * cos * cos).sqrt())
    }

    fn fresnel(&self, cos: f64) -> [f32; 3] {
        let k = (1.0 - cos.clamp(0.0, 1.0)).powi(5) as f32;
        self.f0.map(|f| f + (1.0 - f) * k)
    }

    /// `kd/π·(1 − F(cos_a))(1 − F(cos_b))`.
    fn diffuse(&self, cos_a: f64, cos_b: f64) -> [f32; 3] {
        let (fa, fb) = (self.fresnel(cos_a), self.fresnel(cos_b));
        [0, 1, 2].map(|c| self.kd[c] * std::f32::consts::FRAC_1_PI * (1.0 - fa[c]) * (1.0 - fb[c]))
    }
}

impl Brdf for Ggx {
    fn lobes(&self, n: Vec3, l: Vec3, v: Vec3) -> Lobes {
        let (cl, cv) = (n.dot(l), n.dot(v));
        let diffuse = self.diffuse(cl, cv);
        if cl <= 0.0 || cv <= 0.0 {
            return Lobes {
                diffuse,
                specular: [0.0; 3],
            };
        }
        let h = (l + v).normalize();
        let ch = n.dot(h).max(0.0);
        let s = self.distribution(ch) * self.g1(cl) * self.g1(cv) / (4.0 * cl * cv);
        let f = self.fresnel(v.dot(h));
        Lobes {
            diffuse,
            specular: f.map(|f| f * s as f32),
        }
    }

    /// The mirror-direction weight is Schlick's Fresnel at `n·v` (the
    /// roughness comes from the NDF, thesis §4.3.2, not from prefiltering).
    /// The diffuse weight averages `1 − F(n·l)` over the cosine-weighted
    /// hemisphere exactly: `∫(1 − F)(n·l)/π dω = (1 − F0)·20/21`.
    fn env_weights(&self, n: Vec3, v: Vec3) -> EnvWeights {
        let cv = n.dot(v);
        let fv = self.fresnel(cv);
        EnvWeights {
            diffuse: [0, 1, 2].map(|c| {
                self.kd[c]
                    * std::f32::consts::FRAC_1_PI
                    * (1.0 - fv[c])
                    * (1.0 - self.f0[c])
                    * (20.0 / 21.0)
            }),
            specular: fv,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;
    use ndfi_math::SplitMix64;

    /// `∫ D(h)(n·h) dω_h` over the hemisphere (uniform sampling).
    fn projected_d(g: &Ggx, samples: usize) -> f64 {
        let mut rng = SplitMix64::new(11);
        let mut acc = 0.0;
        for _ in 0..samples {
            let h = hemisphere(&mut rng);
            acc += g.distribution(h.z) * h.z;
        }
        acc * std::f64::consts::TAU / samples as f64
    }

    #[test]
    fn distribution_is_normalised() {
        // Rougher lobes are wide enough for uniform sampling; the exact value is 1.
        for r in [0.5f32, 0.7, 1.0] {
            let g = Ggx::new([0.0; 3], [1.0; 3], r);
            let i = projected_d(&g, 400_000);
            assert!((i - 1.0).abs() < 0.01, "roughness {r}: {i}");
        }
    }

    #[test]
    fn specular_lobe_reflects_at_most_one() {
        // F0 = 1: Fresnel is 1, so this is the microfacet lobe's own loss.
        for r in [0.3f32, 0.6, 1.0] {
            let g = Ggx::new([0.0; 3], [1.0; 3], r);
            for v in views() {
                let a = albedo(&g, v, 400_000, 5);
                assert!(a[0] <= 1.0 + 0.01, "r={r} v={v:?} albedo {a:?}");
            }
        }
        // Closed form at α = 1, v = n: D = 1/π, G1(v) = 1, G1(l) = 2μ/(μ+1), so
        // the albedo is ∫₀¹ μ/(μ+1) dμ = 1 − ln 2.
        let a = albedo(&Ggx::new([0.0; 3], [1.0; 3], 1.0), Vec3::Z, 400_000, 8);
        assert!((a[0] - (1.0 - 2f64.ln())).abs() < 2e-3, "{a:?}");
    }

    #[test]
    fn diffuse_plus_specular_stays_below_one_for_dielectrics() {
        // kd = 1 with a dielectric and a metal-like F0, every view to 85°.
        for (r, f0) in [(0.3f32, 0.04f32), (0.6, 0.04), (1.0, 0.04), (0.3, 0.5)] {
            let g = Ggx::new([1.0; 3], [f0; 3], r);
            for v in views() {
                let a = albedo(&g, v, 400_000, 6);
                assert!(a[0] <= 1.0 + 0.01, "r={r} f0={f0} v={v:?} albedo {a:?}");
            }
        }
    }

    #[test]
    fn env_diffuse_weight_is_the_cosine_mean_of_the_lobe() {
        // Σ over uniform hemisphere samples of diffuse(n·l, n·v)·(n·l) vs the closed form.
        let g = Ggx::new([0.8; 3], [0.2; 3], 0.5);
        let v = Vec3::new(0.6, 0.0, 0.8);
        let mut rng = SplitMix64::new(4);
        let mut acc = 0.0;
        let n = 400_000;
        for _ in 0..n {
            let l = hemisphere(&mut rng);
            acc += g.lobes(Vec3::Z, l, v).diffuse[0] as f64 * l.z;
        }
        let mc = acc * std::f64::consts::TAU / n as f64;
        let closed = g.env_weights(Vec3::Z, v).diffuse[0] as f64 * std::f64::consts::PI;
        assert!((mc - closed).abs() < 2e-3, "{mc} vs {closed}");
    }

    #[test]
    fn reciprocal() {
        assert_reciprocal(&Ggx::new([0.2; 3], [0.5; 3], 0.5));
    }
}
