use ndfi_math::Vec3;

use crate::{flat_env_weights, power_lobes, reflect, Brdf, EnvWeights, Lobes, SpecularNorm};

/// Phong: a Lambert lobe `kd/π` plus a highlight around the mirror direction
/// `r = 2(n·v)n − v` of the viewer, with `cos α = max(0, r·l)`:
///
/// * [`SpecularNorm::Povray`] (`Phong::povray`): the radiance gains
///   `ks · cos^s α · E` per light (POV-Ray 3.7 `phong ks phong_size s`), so
///   `f_spec = ks · cos^s α / (n·l)`. A POV-Ray export uses `diffuse kd/π`,
///   `phong ks`, `phong_size s` and light colour `E`.
/// * [`SpecularNorm::Energy`] (`Phong::normalized`): modified Phong of
///   Lafortune & Willems (1994), `f_spec = ks · (s+2)/(2π) · cos^s α`,
///   reciprocal, and with `kd + ks ≤ 1` it never reflects more than it gets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    pub kd: [f32; 3],
    pub ks: [f32; 3],
    pub shininess: f32,
    pub norm: SpecularNorm,
}

impl Phong {
    pub fn povray(kd: [f32; 3], ks: [f32; 3], shininess: f32) -> Self {
        Phong {
            kd,
            ks,
            shininess,
            norm: SpecularNorm::Povray,
        }
    }
    pub fn normalized(kd: [f32; 3], ks: [f32; 3], shininess: f32) -> Self {
        Phong {
            kd,
            ks,
            shininess,
            norm: SpecularNorm::Energy,
        }
    }
}

impl Brdf for Phong {
    fn lobes(&self, n: Vec3, l: Vec3, v: Vec3) -> Lobes {
        let s = self.shininess as f64;
        let energy = (s + 2.0) / (2.0 * std::f64::consts::PI);
        power_lobes(
            self.kd,
            self.ks,
            s,
            self.norm,
            energy,
            n.dot(l),
            reflect(v, n).dot(l),
        )
    }

    fn env_weights(&self, _n: Vec3, _v: Vec3) -> EnvWeights {
        flat_env_weights(self.kd, self.ks)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;

    #[test]
    fn normalized_phong_conserves_energy() {
        for s in [1.0, 10.0, 100.0] {
            let b = Phong::normalized([0.3; 3], [0.7; 3], s);
            for v in views() {
                let a = albedo(&b, v, 400_000, 2);
                // ≤ 1 up to MC error; at normal incidence the lobe is complete (= 1).
                assert!(a[0] < 1.0 + 0.01, "s={s} v={v:?} albedo {a:?}");
                if v.z == 1.0 && s <= 10.0 {
                    assert!((a[0] - 1.0).abs() < 0.02, "s={s} albedo {a:?}");
                }
            }
        }
    }

    #[test]
    fn normalized_phong_is_reciprocal() {
        assert_reciprocal(&Phong::normalized([0.2; 3], [0.5; 3], 20.0));
    }

    #[test]
    fn highlight_peaks_at_the_mirror_direction() {
        let v = Vec3::new(0.6, 0.0, 0.8);
        let mirror = Vec3::new(-0.6, 0.0, 0.8);
        for b in [
            Phong::povray([0.0; 3], [1.0; 3], 30.0),
            Phong::normalized([0.0; 3], [1.0; 3], 30.0),
        ] {
            let peak = b.eval(Vec3::Z, mirror, v)[0];
            for t in [-0.2f64, -0.05, 0.05, 0.2] {
                let l = Vec3::new(-0.6 + t, 0.03, 0.8).normalize();
                // Povray's 1/(n·l) could shift a peak; keep the comparison at the radiance level.
                assert!(peak * mirror.z as f32 > b.eval(Vec3::Z, l, v)[0] * l.z as f32);
            }
        }
        // POV-Ray form: radiance at the peak is exactly ks·E.
        let b = Phong::povray([0.0; 3], [0.7; 3], 30.0);
        assert!((b.eval(Vec3::Z, mirror, v)[0] * 0.8 - 0.7).abs() < 1e-6);
    }
}
