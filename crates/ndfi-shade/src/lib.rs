//! Local shading for ndfi (docs/design.md §4): BRDFs, directional lights, and
//! [`radiance`], the one function that both the supersampled ground truth and
//! the NDF shader call, so the two can differ only by the normals they pass.
//!
//! # Conventions
//! * All directions are unit world vectors pointing *away* from the surface:
//!   `n` the normal, `l` towards the light, `v` towards the viewer (`v = ω`
//!   for an orthographic view).
//! * [`Brdf::eval`] returns the BRDF value `f_r(n, l, v)` in 1/sr, **without**
//!   the cosine factor. The outgoing radiance is
//!   `L = Σ_j f_r(n, l_j, v) · E_j · max(0, n·l_j) + ambient`, with `E_j` the
//!   irradiance of light `j` on a surface facing it (see [`radiance`]).
//! * Lambert is `albedo/π`, so albedo 1 under uniform unit incident radiance
//!   reflects exactly 1 (the furnace property).

mod blinn_phong;
mod env;
mod ggx;
mod lambert;
mod light;
mod phong;
mod slice;

pub use blinn_phong::BlinnPhong;
pub use env::{EnvError, EnvLight, EnvMap, Environment, CUBE_FACES};
pub use ggx::Ggx;
pub use lambert::Lambert;
pub use light::{az_el_direction, DirectionalLight, Lighting};
pub use phong::Phong;
pub use slice::{
    bin_occlusion_parts, bin_radiance, bin_radiance_parts, shade_blocks_into,
    shade_colored_blocks_into, shade_pixel, shade_pixels_from, shade_slice, shade_slice_f16_into,
    shade_slice_into, BinRadiance, SparseColorDot, SparseDot,
};
pub use slice::{shade_terms_blocks_into, ShadeTerm};

use ndfi_math::Vec3;

/// A BRDF split into the part the surface colour tints (`diffuse`) and the
/// part that keeps the light's colour (`specular`, as in POV-Ray's non-metallic
/// highlights). Both are `f_r` values in 1/sr.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Lobes {
    pub diffuse: [f32; 3],
    pub specular: [f32; 3],
}

/// A reflectance model. See the crate docs for the direction and cosine
/// conventions.
pub trait Brdf: Send + Sync {
    /// `f_r(n, l, v)` split into tinted and untinted lobes.
    fn lobes(&self, n: Vec3, l: Vec3, v: Vec3) -> Lobes;

    /// `f_r(n, l, v)` in 1/sr (cosine-free), untinted.
    fn eval(&self, n: Vec3, l: Vec3, v: Vec3) -> [f32; 3] {
        let b = self.lobes(n, l, v);
        [0, 1, 2].map(|c| b.diffuse[c] + b.specular[c])
    }

    /// How the BRDF answers a distant environment (thesis §4.3.2), per normal:
    /// see [`EnvWeights`]. The default takes the diffuse lobe as constant
    /// (its value at `l = n`) and has no mirror term.
    fn env_weights(&self, n: Vec3, v: Vec3) -> EnvWeights {
        EnvWeights {
            diffuse: self.lobes(n, n, v).diffuse,
            specular: [0.0; 3],
        }
    }
}

/// The environment response of one normal: outgoing radiance is
/// `tint ⊙ diffuse ⊙ E(n) + specular ⊙ L_env(r)`, with `E(n)` the
/// environment's irradiance and `r = 2(n·v)n − v` the mirror direction.
/// `diffuse` is a BRDF value (1/sr, Lambert's `albedo/π`), `specular` a
/// dimensionless reflectance. A single normal is a perfect mirror here: the
/// blur of glossy reflections comes from the spread of the NDF's normals,
/// not from prefiltering the map.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnvWeights {
    pub diffuse: [f32; 3],
    pub specular: [f32; 3],
}

/// How a specular lobe is scaled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpecularNorm {
    /// POV-Ray 3.7 finish semantics: the highlight term is added to the
    /// outgoing radiance *without* the `n·l` factor, i.e. `f_r` carries a
    /// `1/(n·l)`. Not reciprocal and not energy bounded; use it to reproduce
    /// POV-Ray's `phong` / `specular` exactly.
    Povray,
    /// Energy-normalised, reciprocal lobe (see each model for the factor).
    Energy,
}

/// Outgoing radiance (linear RGB) of a patch with normal `n` seen from `v`:
///
/// `L = Σ_j (tint ⊙ diffuse_j + specular_j) ⊙ E_j · max(0, n·l_j) + tint ⊙ ambient`
///
/// where `(diffuse_j, specular_j) = brdf.lobes(n, l_j, v)`. The tint (per-particle
/// colour times 1, or white) multiplies the diffuse lobe and the ambient term,
/// never the highlight. Lights with `n·l ≤ 0` contribute nothing (no shadows,
/// docs/design.md §1). With `lighting.env`, the environment adds
/// `tint ⊙ w.diffuse ⊙ E(n) + w.specular ⊙ L_env(2(n·v)n − v)` with
/// `w = brdf.env_weights(n, v)` (see [`EnvWeights`]). The background is not
/// part of this: renderers composite it.
pub fn radiance(
    brdf: &dyn Brdf,
    lighting: &Lighting,
    n: Vec3,
    v: Vec3,
    albedo_tint: [f32; 3],
) -> [f32; 3] {
    radiance_occluded(brdf, lighting, n, v, albedo_tint, 1.0)
}

/// [`radiance`] of a point whose ambient occlusion is `a` (docs/design.md
/// §4.10): `a` multiplies the ambient term and the environment (diffuse and
/// mirror), never the direct lights. `a = 1` gives [`radiance`]'s bits.
pub fn radiance_occluded(
    brdf: &dyn Brdf,
    lighting: &Lighting,
    n: Vec3,
    v: Vec3,
    albedo_tint: [f32; 3],
    a: f32,
) -> [f32; 3] {
    // The strength's blend, `a` itself at the default 1 (bit for bit).
    let a = a + (1.0 - lighting.ao_strength) * (1.0 - a);
    let p = weighted_parts(brdf, lighting, n, v, a, 1.0);
    [0, 1, 2].map(|c| albedo_tint[c] * p.diffuse[c] + p.specular[c])
}

/// [`radiance`] split by what the tint multiplies: `L = tint ⊙ diffuse +
/// specular`. Colour through an NDF needs the parts apart: the diffuse part
/// is weighted by each bin's summed albedo, the specular part by its count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RadianceParts {
    /// Per unit tint: ambient, the diffuse lobes and the environment's
    /// diffuse term.
    pub diffuse: [f32; 3],
    /// Untinted: the highlights and the environment's mirror term.
    pub specular: [f32; 3],
}

/// The parts of [`radiance`] for normal `n` seen from `v`.
pub fn radiance_parts(brdf: &dyn Brdf, lighting: &Lighting, n: Vec3, v: Vec3) -> RadianceParts {
    weighted_parts(brdf, lighting, n, v, 1.0, 1.0)
}

/// [`radiance_parts`] apart by what occlusion multiplies
/// (docs/design.md §4.10): `(direct, ambient)`, the direct lights, and the
/// ambient term with the environment. Occlusion through an NDF weighs the
/// first by each bin's count (or albedo sums) and the second by its
/// occlusion sums.
pub fn occlusion_parts(
    brdf: &dyn Brdf,
    lighting: &Lighting,
    n: Vec3,
    v: Vec3,
) -> (RadianceParts, RadianceParts) {
    (
        weighted_parts(brdf, lighting, n, v, 0.0, 1.0),
        weighted_parts(brdf, lighting, n, v, 1.0, 0.0),
    )
}

/// The parts with the ambient and environment terms scaled by `open` and
/// the direct lights by `direct`, summed in one fixed order (ambient,
/// lights in order, environment) so that weights of 1 give the unweighted
/// bits: every caller of [`radiance`] shades through here.
fn weighted_parts(
    brdf: &dyn Brdf,
    lighting: &Lighting,
    n: Vec3,
    v: Vec3,
    open: f32,
    direct: f32,
) -> RadianceParts {
    let mut d = lighting.ambient.map(|a| a * open);
    let mut s = [0.0f32; 3];
    if direct != 0.0 {
        for light in &lighting.lights {
            let cos = n.dot(light.dir);
            if cos <= 0.0 {
                continue;
            }
            let b = brdf.lobes(n, light.dir, v);
            for c in 0..3 {
                let e = light.intensity[c] * cos as f32 * direct;
                d[c] += b.diffuse[c] * e;
                s[c] += b.specular[c] * e;
            }
        }
    }
    if let Some(env) = lighting.env.as_ref().filter(|_| open != 0.0) {
        let w = brdf.env_weights(n, v);
        let e = env.irradiance(n);
        let mirror = if w.specular == [0.0; 3] {
            [0.0; 3]
        } else {
            env.radiance(reflect(v, n))
        };
        for c in 0..3 {
            d[c] += w.diffuse[c] * e[c] * open;
            s[c] += w.specular[c] * mirror[c] * open;
        }
    }
    RadianceParts {
        diffuse: d,
        specular: s,
    }
}

/// The lobes of a Lambert term `kd/π` plus a power-cosine highlight
/// `ks·cos^s`: `cos_l = n·l`, `cos_x` the highlight's cosine (`r·l` for
/// Phong, `n·h` for Blinn-Phong), `energy` the lobe's normalisation for
/// [`SpecularNorm::Energy`]; the POV form divides by `n·l` instead.
pub(crate) fn power_lobes(
    kd: [f32; 3],
    ks: [f32; 3],
    s: f64,
    norm: SpecularNorm,
    energy: f64,
    cos_l: f64,
    cos_x: f64,
) -> Lobes {
    let diffuse = kd.map(|k| k * std::f32::consts::FRAC_1_PI);
    if cos_l <= 0.0 || cos_x <= 0.0 {
        return Lobes {
            diffuse,
            specular: [0.0; 3],
        };
    }
    let scale = match norm {
        SpecularNorm::Povray => 1.0 / cos_l,
        SpecularNorm::Energy => energy,
    };
    let lobe = cos_x.powf(s) * scale;
    Lobes {
        diffuse,
        specular: ks.map(|k| k * lobe as f32),
    }
}

/// Environment weights of the power-cosine models: the Lambert part, and
/// mirror weight `ks` (the highlight's peak reflectance in the POV form and
/// the energy-normalised lobe's total at normal incidence).
pub(crate) fn flat_env_weights(kd: [f32; 3], ks: [f32; 3]) -> EnvWeights {
    EnvWeights {
        diffuse: kd.map(|k| k * std::f32::consts::FRAC_1_PI),
        specular: ks,
    }
}

/// Mirror of `v` about `n`: `2(n·v)n − v`.
#[inline]
pub(crate) fn reflect(v: Vec3, n: Vec3) -> Vec3 {
    n * (2.0 * n.dot(v)) - v
}

#[cfg(test)]
pub(crate) mod testutil {
    //! Seeded Monte-Carlo checks shared by the BRDF tests.
    use super::*;
    use ndfi_math::SplitMix64;

    /// Uniform direction on the hemisphere around +z.
    pub fn hemisphere(rng: &mut SplitMix64) -> Vec3 {
        let z = rng.next_f64();
        let phi = 2.0 * std::f64::consts::PI * rng.next_f64();
        let s = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(s * phi.cos(), s * phi.sin(), z)
    }

    /// Directional albedo `∫ f_r(n,l,v) (n·l) dl` for n = +z, per channel,
    /// estimated with `samples` uniform hemisphere samples (pdf 1/2π).
    pub fn albedo(brdf: &dyn Brdf, v: Vec3, samples: usize, seed: u64) -> [f64; 3] {
        let mut rng = SplitMix64::new(seed);
        let mut acc = [0.0f64; 3];
        for _ in 0..samples {
            let l = hemisphere(&mut rng);
            let f = brdf.eval(Vec3::Z, l, v);
            for c in 0..3 {
                acc[c] += f[c] as f64 * l.z;
            }
        }
        acc.map(|a| a * 2.0 * std::f64::consts::PI / samples as f64)
    }

    /// View directions from normal incidence to 85°.
    pub fn views() -> Vec<Vec3> {
        [0.0f64, 30.0, 60.0, 75.0, 85.0]
            .iter()
            .map(|d| {
                let t = d.to_radians();
                Vec3::new(t.sin(), 0.0, t.cos())
            })
            .collect()
    }

    /// `f(n,l,v) == f(n,v,l)` on seeded random pairs.
    pub fn assert_reciprocal(brdf: &dyn Brdf) {
        let mut rng = SplitMix64::new(7);
        for _ in 0..1000 {
            let (l, v) = (hemisphere(&mut rng), hemisphere(&mut rng));
            let (a, b) = (brdf.eval(Vec3::Z, l, v), brdf.eval(Vec3::Z, v, l));
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-5 * a[c].abs().max(1.0),
                    "{a:?} vs {b:?}"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radiance_sums_lights_tints_diffuse_only_and_adds_ambient() {
        let brdf = Phong::povray([0.6; 3], [0.5; 3], 10.0);
        let n = Vec3::Z;
        let l = Vec3::new(0.6, 0.0, 0.8);
        let v = Vec3::Z;
        let lighting = Lighting {
            lights: vec![
                DirectionalLight {
                    dir: l,
                    intensity: [2.0, 1.0, 0.5],
                },
                // Behind the surface: ignored.
                DirectionalLight {
                    dir: -Vec3::Z,
                    intensity: [9.0; 3],
                },
            ],
            ambient: [0.1, 0.2, 0.3],
            background: [0.0; 4],
            env: None,
            ao_strength: 1.0,
        };
        let tint = [1.0, 0.5, 0.0];
        let got = radiance(&brdf, &lighting, n, v, tint);
        // Mirror of v=+z is +z; r·l = 0.8.
        let spec = 0.5 * 0.8f64.powf(10.0);
        for c in 0..3 {
            let e = lighting.lights[0].intensity[c] as f64;
            let want = tint[c] as f64
                * (0.6 / std::f64::consts::PI * e * 0.8 + lighting.ambient[c] as f64)
                + spec * e;
            assert!(
                (got[c] as f64 - want).abs() < 1e-5,
                "c{c}: {} vs {want}",
                got[c]
            );
        }
    }
}
