use ndfi_math::Vec3;

use crate::{Brdf, Lobes};

/// Lambertian diffuse reflector: `f_r = albedo / π`. With albedo ≤ 1 it never
/// reflects more than it receives. POV-Ray's `diffuse d` under a light of
/// colour `C` equals `Lambert { albedo: d·π }` under `E = C` (POV omits the 1/π).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lambert {
    pub albedo: [f32; 3],
}

impl Brdf for Lambert {
    fn lobes(&self, _n: Vec3, _l: Vec3, _v: Vec3) -> Lobes {
        Lobes {
            diffuse: self.albedo.map(|a| a * std::f32::consts::FRAC_1_PI),
            specular: [0.0; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testutil::*;

    #[test]
    fn white_furnace_reflects_exactly_one() {
        let b = Lambert {
            albedo: [1.0, 0.5, 0.25],
        };
        for v in views() {
            let a = albedo(&b, v, 200_000, 1);
            // MC standard error with uniform hemisphere sampling is ~0.0013 here.
            for (c, want) in [1.0, 0.5, 0.25].into_iter().enumerate() {
                assert!((a[c] - want).abs() < 0.006, "{a:?}");
            }
        }
    }

    #[test]
    fn reciprocal() {
        assert_reciprocal(&Lambert { albedo: [0.8; 3] });
    }
}
