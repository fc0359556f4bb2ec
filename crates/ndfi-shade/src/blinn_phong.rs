use ndfi_math::Vec3;

use crate::{flat_env_weights, power_lobes, Brdf, EnvWeights, Lobes, SpecularNorm};

/// Blinn-Phong: a Lambert lobe `kd/π` plus a highlight in `cos β = max(0, n·h)`
/// with the half vector `h = normalize(l + v)`:
///
/// * [`SpecularNorm::Povray`] (`BlinnPhong::povray`): the radiance gains
///   `ks · cos^s β · E` per light, POV-Ray 3.7 `specular ks roughness 1/s`
///   (no `n·l` factor, so `f_spec = ks · cos^s β / (n·l)`).
/// * [`SpecularNorm::Energy`] (`BlinnPhong::normalized`):
///   `f_spec = ks · (s+2)/(4π(2 − 2^(−s/2))) · cos^s β` (the normalisation that
///   makes the lobe reflect exactly `ks` at normal incidence; it reflects less
///   towards grazing), reciprocal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlinnPhong {
    pub kd: [f32; 3],
    pub ks: [f32; 3],
    pub shininess: f32,
    pub norm: SpecularNorm,
}

impl BlinnPhong {
    pub fn povray(kd: [f32; 3], ks: [f32; 3], shininess: f32) -> Self {
        BlinnPhong {
            kd,
            ks,
            shininess,
            norm: SpecularNorm::Povray,
        }
    }
    pub fn normalized(kd: [f32; 3], ks: [f32; 3], shininess: f32) -> Self {
        BlinnPhong {
            kd,
            ks,
            shininess,
            norm: SpecularNorm::Energy,
        }
    }
}

impl Brdf for BlinnPhong {
    fn lobes(&self, n: Vec3, l: Vec3, v: Vec3) -> Lobes {
        let s = self.shininess as f64;
        let energy = (s + 2.0) / (4.0 * std::f64::consts::PI * (2.0 - (-s / 2.0).exp2()));
        power_lobes(
            self.kd,
            self.ks,
            s,
            self.norm,
            energy,
            n.dot(l),
            n.dot((l + v).normalize()),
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
    fn normalized_blinn_phong_conserves_energy() {
        for s in [1.0, 10.0, 100.0] {
            let b = BlinnPhong::normalized([0.3; 3], [0.7; 3], s);
            for v in views() {
                let a = albedo(&b, v, 400_000, 3);
                assert!(a[0] < 1.0 + 0.01, "s={s} v={v:?} albedo {a:?}");
            }
        }
    }

    #[test]
    fn normalized_blinn_phong_is_reciprocal() {
        assert_reciprocal(&BlinnPhong::normalized([0.2; 3], [0.5; 3], 20.0));
    }

    #[test]
    fn povray_highlight_is_ks_at_the_half_vector_peak() {
        let b = BlinnPhong::povray([0.0; 3], [0.4; 3], 20.0);
        let v = Vec3::new(0.6, 0.0, 0.8);
        let l = Vec3::new(-0.6, 0.0, 0.8);
        // h = +z = n: radiance per unit E is ks exactly.
        assert!((b.eval(Vec3::Z, l, v)[0] * 0.8 - 0.4).abs() < 1e-6);
        let off = Vec3::new(-0.3, 0.2, 0.9).normalize();
        assert!(b.eval(Vec3::Z, off, v)[0] * (off.z as f32) < 0.4);
    }
}
