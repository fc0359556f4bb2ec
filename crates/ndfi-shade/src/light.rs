use ndfi_math::Vec3;

use crate::EnvLight;

/// Unit direction for an azimuth/elevation pair in degrees (docs/design.md §2):
/// `ω = (cos el·cos az, cos el·sin az, sin el)`, `+z` up; az = 0, el = 0 is `+x`.
pub fn az_el_direction(az_deg: f64, el_deg: f64) -> Vec3 {
    let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
    Vec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
}

/// A light at infinity. `intensity` is the irradiance `E` it delivers to a
/// surface facing it (linear RGB).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DirectionalLight {
    /// Unit vector from the scene towards the light.
    pub dir: Vec3,
    pub intensity: [f32; 3],
}

impl DirectionalLight {
    /// A light in the direction `ω(az, el)` of [`az_el_direction`].
    pub fn from_az_el(az_deg: f64, el_deg: f64, intensity: [f32; 3]) -> Self {
        DirectionalLight {
            dir: az_el_direction(az_deg, el_deg),
            intensity,
        }
    }
}

/// Everything that lights a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Lighting {
    pub lights: Vec<DirectionalLight>,
    /// Ambient radiance, multiplied by the surface tint.
    pub ambient: [f32; 3],
    /// Linear RGBA composited behind uncovered pixel fractions.
    pub background: [f32; 4],
    /// A distant environment lighting the glyphs (not drawn as background).
    pub env: Option<EnvLight>,
    /// How much of a point's ambient occlusion `A` darkens it, `s` in
    /// `[0, 1]`: the ambient and environment terms are scaled by
    /// `A + (1 − s)(1 − A)` (docs/design.md §4.10). 1, the default, is `A`
    /// itself; 0 is no occlusion. Linear in `A`, so the NDF applies it at
    /// shading: a change is a relight.
    pub ao_strength: f32,
}

impl Lighting {
    /// Lights, ambient and background, no environment.
    pub fn new(lights: Vec<DirectionalLight>, ambient: [f32; 3], background: [f32; 4]) -> Self {
        Lighting {
            lights,
            ambient,
            background,
            env: None,
            ao_strength: 1.0,
        }
    }

    /// The same lighting with `env` added.
    pub fn with_env(mut self, env: EnvLight) -> Self {
        self.env = Some(env);
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn az_el_convention() {
        let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-12;
        assert!(close(az_el_direction(0.0, 0.0), Vec3::X));
        assert!(close(az_el_direction(90.0, 0.0), Vec3::Y));
        assert!(close(az_el_direction(123.0, 90.0), Vec3::Z));
        let l = DirectionalLight::from_az_el(30.0, 40.0, [1.0; 3]);
        assert!((l.dir.length() - 1.0).abs() < 1e-12);
    }
}
