//! Distant environment lighting (thesis §4.3.2): a radiance per direction,
//! looked up in the mirror direction for specular lobes, and its
//! cosine-convolved irradiance for diffuse lobes.
//!
//! The irradiance `E(n) = ∫ L(l) max(0, n·l) dω_l` is precomputed as 9
//! spherical-harmonic coefficients (Ramamoorthi & Hanrahan 2001, bands 0–2).
//! For smooth maps that is within about 1% of the exact convolution; for the
//! hard-edged test cube the measured worst case over the sphere is in the
//! `sh_irradiance_matches_brute_force_on_the_cube` test (below 6%). The
//! uniform map is exact: `E = π·c·intensity`.

use std::f64::consts::PI;
use std::sync::Arc;

use ndfi_math::{Image, Vec3};

/// Radiance arriving from direction `dir` (unit, world axes, pointing away
/// from the scene), linear RGB.
pub trait Environment: Send + Sync {
    fn radiance(&self, dir: Vec3) -> [f32; 3];
}

/// The test cube's face colours, in the order `+x, −x, +y, −y, +z, −z`:
/// red, cyan, green, magenta, blue (sky, `+z` up) and yellow (ground). Opposite
/// faces are complementary, so every face is told apart in every channel sum.
pub const CUBE_FACES: [[f32; 3]; 6] = [
    [1.0, 0.15, 0.15],
    [0.15, 1.0, 1.0],
    [0.15, 1.0, 0.15],
    [1.0, 0.15, 1.0],
    [0.15, 0.15, 1.0],
    [1.0, 1.0, 0.15],
];

/// Why an environment image cannot be used.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("environment image is empty ({width}x{height})")]
    Empty { width: u32, height: u32 },
    #[error("environment image has {got} pixels, {width}x{height} needs {want}")]
    Size {
        width: u32,
        height: u32,
        got: usize,
        want: usize,
    },
    #[error("environment pixel ({x}, {y}) is negative or not finite: {value:?}")]
    BadPixel { x: u32, y: u32, value: [f32; 4] },
}

/// The built-in and image environments.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvMap {
    /// The same radiance from every direction (the white furnace with `[1; 3]`).
    Uniform([f32; 3]),
    /// Six single-coloured faces, [`CUBE_FACES`]; the face is the axis of the
    /// largest `|component|` (ties go to x, then y).
    Cube,
    /// An equirectangular (latitude–longitude) map, `+z` up: column `u` of
    /// `W` has azimuth `φ = 2π(u + 0.5)/W` measured from `+x` towards `+y`,
    /// row `v` of `H` (row 0 at the top) has polar angle `θ = π(v + 0.5)/H`
    /// from `+z`. Sampled bilinearly, wrapping in `φ`, clamped at the poles.
    Equirect(Arc<Image>),
}

impl EnvMap {
    /// Checks an equirectangular image (as `ndfi_image::read_image` returns it).
    pub fn equirect(image: Image) -> Result<EnvMap, EnvError> {
        let (width, height) = (image.width, image.height);
        if width == 0 || height == 0 {
            return Err(EnvError::Empty { width, height });
        }
        let want = width as usize * height as usize;
        if image.pixels.len() != want {
            return Err(EnvError::Size {
                width,
                height,
                got: image.pixels.len(),
                want,
            });
        }
        for (i, p) in image.pixels.iter().enumerate() {
            if p[..3].iter().any(|v| !v.is_finite() || *v < 0.0) {
                let i = i as u32;
                return Err(EnvError::BadPixel {
                    x: i % width,
                    y: i / width,
                    value: *p,
                });
            }
        }
        Ok(EnvMap::Equirect(Arc::new(image)))
    }
}

impl Environment for EnvMap {
    fn radiance(&self, d: Vec3) -> [f32; 3] {
        match self {
            EnvMap::Uniform(c) => *c,
            EnvMap::Cube => {
                let (ax, ay, az) = (d.x.abs(), d.y.abs(), d.z.abs());
                let face = if ax >= ay && ax >= az {
                    usize::from(d.x < 0.0)
                } else if ay >= az {
                    2 + usize::from(d.y < 0.0)
                } else {
                    4 + usize::from(d.z < 0.0)
                };
                CUBE_FACES[face]
            }
            EnvMap::Equirect(img) => equirect_lookup(img, d),
        }
    }
}

fn equirect_lookup(img: &Image, d: Vec3) -> [f32; 3] {
    let (w, h) = (img.width as i64, img.height as i64);
    let phi = d.y.atan2(d.x).rem_euclid(2.0 * PI);
    let theta = d.z.clamp(-1.0, 1.0).acos();
    let fx = phi / (2.0 * PI) * w as f64 - 0.5;
    let fy = (theta / PI * h as f64 - 0.5).clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (fx.floor(), fy.floor());
    let (tx, ty) = ((fx - x0) as f32, (fy - y0) as f32);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let at = |x: i64, y: i64| img.get(x.rem_euclid(w) as u32, y.clamp(0, h - 1) as u32);
    let (a, b) = (at(x0, y0), at(x0 + 1, y0));
    let (c, e) = (at(x0, y0 + 1), at(x0 + 1, y0 + 1));
    [0, 1, 2].map(|k| {
        let top = a[k] + (b[k] - a[k]) * tx;
        let bot = c[k] + (e[k] - c[k]) * tx;
        top + (bot - top) * ty
    })
}

/// An environment as it lights a frame: a map, a scale, a rotation about
/// `+z`, and its precomputed diffuse irradiance.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvLight {
    map: EnvMap,
    intensity: f32,
    rotate_z_deg: f64,
    /// `(cos, sin)` of the rotation, applied inversely to lookups.
    rot: (f64, f64),
    /// Irradiance SH coefficients, already multiplied by the cosine kernel's
    /// band factors (`π, 2π/3, π/4`); `None` for the exact uniform case.
    sh: Option<[[f32; 3]; 9]>,
}

impl EnvLight {
    /// `map` scaled by `intensity` and rotated by `rotate_z_deg` about `+z`
    /// (a feature at azimuth `a` appears at `a + rotate_z_deg`).
    pub fn new(map: EnvMap, intensity: f32, rotate_z_deg: f64) -> Self {
        let r = rotate_z_deg.to_radians();
        let mut env = EnvLight {
            map,
            intensity,
            rotate_z_deg,
            rot: (r.cos(), r.sin()),
            sh: None,
        };
        if !matches!(env.map, EnvMap::Uniform(_)) {
            env.sh = Some(env.project_irradiance());
        }
        env
    }

    /// Uniform unit white radiance: the white furnace.
    pub fn white() -> Self {
        EnvLight::new(EnvMap::Uniform([1.0; 3]), 1.0, 0.0)
    }

    pub fn map(&self) -> &EnvMap {
        &self.map
    }
    pub fn intensity(&self) -> f32 {
        self.intensity
    }
    pub fn rotate_z_deg(&self) -> f64 {
        self.rotate_z_deg
    }

    /// Irradiance `E(n) = ∫ L(l) max(0, n·l) dω_l` on a surface facing `n`.
    pub fn irradiance(&self, n: Vec3) -> [f32; 3] {
        match (&self.map, &self.sh) {
            (EnvMap::Uniform(c), _) => c.map(|v| v * self.intensity * std::f32::consts::PI),
            (_, Some(sh)) => {
                let y = sh_basis(n);
                let mut out = [0.0f32; 3];
                for (yk, ck) in y.iter().zip(sh) {
                    for c in 0..3 {
                        out[c] += *yk as f32 * ck[c];
                    }
                }
                // Ringing of the truncated series can dip below zero.
                out.map(|v| v.max(0.0))
            }
            (_, None) => unreachable!("non-uniform maps are projected in new()"),
        }
    }

    /// Projects the (rotated, scaled) radiance onto SH bands 0–2 with a
    /// midpoint rule on cells of equal solid angle (uniform in `z` and `φ`),
    /// fine enough to resolve an image map's rows.
    fn project_irradiance(&self) -> [[f32; 3]; 9] {
        let nz = match &self.map {
            EnvMap::Equirect(img) => (img.height as usize).clamp(256, 1024),
            _ => 256,
        };
        let nphi = 2 * nz;
        let mut acc = [[0.0f64; 3]; 9];
        for iz in 0..nz {
            let z = 1.0 - 2.0 * (iz as f64 + 0.5) / nz as f64;
            let s = (1.0 - z * z).max(0.0).sqrt();
            for ip in 0..nphi {
                let phi = 2.0 * PI * (ip as f64 + 0.5) / nphi as f64;
                let d = Vec3::new(s * phi.cos(), s * phi.sin(), z);
                let l = Environment::radiance(self, d);
                for (a, y) in acc.iter_mut().zip(sh_basis(d)) {
                    for c in 0..3 {
                        a[c] += y * l[c] as f64;
                    }
                }
            }
        }
        let dw = 4.0 * PI / (nz * nphi) as f64;
        let band = [
            PI,
            2.0 * PI / 3.0,
            2.0 * PI / 3.0,
            2.0 * PI / 3.0,
            PI / 4.0,
            PI / 4.0,
            PI / 4.0,
            PI / 4.0,
            PI / 4.0,
        ];
        let mut out = [[0.0f32; 3]; 9];
        for k in 0..9 {
            out[k] = acc[k].map(|v| (v * dw * band[k]) as f32);
        }
        out
    }
}

impl Environment for EnvLight {
    fn radiance(&self, d: Vec3) -> [f32; 3] {
        let (c, s) = self.rot;
        // Rotating the map by +θ means looking up the direction rotated by −θ.
        let local = Vec3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
        self.map.radiance(local).map(|v| v * self.intensity)
    }
}

/// Real SH basis, bands 0–2, in the order `Y00, Y1−1, Y10, Y11, Y2−2, Y2−1,
/// Y20, Y21, Y22`.
fn sh_basis(d: Vec3) -> [f64; 9] {
    let (x, y, z) = (d.x, d.y, d.z);
    [
        0.282_094_791_773_878_1,
        0.488_602_511_902_919_9 * y,
        0.488_602_511_902_919_9 * z,
        0.488_602_511_902_919_9 * x,
        1.092_548_430_592_079 * x * y,
        1.092_548_430_592_079 * y * z,
        0.315_391_565_252_52 * (3.0 * z * z - 1.0),
        1.092_548_430_592_079 * x * z,
        0.546_274_215_296_039_5 * (x * x - y * y),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi_math::SplitMix64;

    fn random_dir(r: &mut SplitMix64) -> Vec3 {
        let z = r.next_f64() * 2.0 - 1.0;
        let phi = r.next_f64() * 2.0 * PI;
        let s = (1.0 - z * z).sqrt();
        Vec3::new(s * phi.cos(), s * phi.sin(), z)
    }

    /// `∫ L max(0, n·l)` by a fine midpoint rule (the reference).
    fn brute_irradiance(env: &EnvLight, n: Vec3) -> [f64; 3] {
        let (nz, nphi) = (400, 800);
        let mut acc = [0.0; 3];
        for iz in 0..nz {
            let z = 1.0 - 2.0 * (iz as f64 + 0.5) / nz as f64;
            let s = (1.0 - z * z).sqrt();
            for ip in 0..nphi {
                let phi = 2.0 * PI * (ip as f64 + 0.5) / nphi as f64;
                let d = Vec3::new(s * phi.cos(), s * phi.sin(), z);
                let cos = n.dot(d);
                if cos > 0.0 {
                    let l = env.radiance(d);
                    for c in 0..3 {
                        acc[c] += l[c] as f64 * cos;
                    }
                }
            }
        }
        acc.map(|v| v * 4.0 * PI / (nz * nphi) as f64)
    }

    #[test]
    fn uniform_irradiance_is_exactly_pi() {
        let env = EnvLight::new(EnvMap::Uniform([1.0, 0.5, 2.0]), 2.0, 33.0);
        let mut r = SplitMix64::new(3);
        for _ in 0..100 {
            let n = random_dir(&mut r);
            let e = env.irradiance(n);
            assert_eq!(
                e,
                [0.5f32, 0.25, 1.0].map(|v| v * 4.0 * std::f32::consts::PI)
            );
            assert_eq!(env.radiance(n), [2.0, 1.0, 4.0]);
        }
    }

    #[test]
    fn cube_faces_and_rotation() {
        let env = EnvLight::new(EnvMap::Cube, 1.0, 0.0);
        let axes = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        for (a, want) in axes.iter().zip(CUBE_FACES) {
            assert_eq!(env.radiance(*a), want);
        }
        // Rotated by 90° about +z, the +x face (red) now shows towards +y.
        let rot = EnvLight::new(EnvMap::Cube, 0.5, 90.0);
        assert_eq!(rot.radiance(Vec3::Y), CUBE_FACES[0].map(|v| v * 0.5));
        assert_eq!(rot.radiance(Vec3::Z), CUBE_FACES[4].map(|v| v * 0.5));
    }

    #[test]
    fn sh_irradiance_matches_brute_force_on_the_cube() {
        let env = EnvLight::new(EnvMap::Cube, 1.0, 20.0);
        let mut r = SplitMix64::new(9);
        let mut worst = 0.0f64;
        for _ in 0..40 {
            let n = random_dir(&mut r);
            let (got, want) = (env.irradiance(n), brute_irradiance(&env, n));
            for c in 0..3 {
                worst = worst.max((got[c] as f64 - want[c]).abs() / want[c]);
            }
        }
        assert!(worst < 0.06, "worst relative SH irradiance error {worst}");
    }

    #[test]
    fn equirect_lookup_wraps_and_checks_pixels() {
        // 4×2: column u has azimuth (u + 0.5)·90°; top row is the upper hemisphere.
        let mut img = Image::new(4, 2, [0.0; 4]);
        for u in 0..4 {
            img.set(u, 0, [u as f32, 0.0, 0.0, 1.0]);
            img.set(u, 1, [u as f32, 1.0, 0.0, 1.0]);
        }
        let env = EnvLight::new(EnvMap::equirect(img.clone()).unwrap(), 1.0, 0.0);
        let dir = |az: f64, el: f64| {
            let (a, e) = (az.to_radians(), el.to_radians());
            Vec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin())
        };
        // Texel centre of column 1 at 135°, row 0 at θ = 45°.
        let l = env.radiance(dir(135.0, 45.0));
        assert!((l[0] - 1.0).abs() < 1e-5 && l[1].abs() < 1e-5, "{l:?}");
        // Between column 3 (315°) and column 0 (45°, wrapped) at azimuth 0.
        let l = env.radiance(dir(0.0, 45.0));
        assert!((l[0] - 1.5).abs() < 1e-5, "{l:?}");
        img.set(2, 1, [f32::NAN, 0.0, 0.0, 1.0]);
        assert!(matches!(
            EnvMap::equirect(img),
            Err(EnvError::BadPixel { x: 2, y: 1, .. })
        ));
        let empty = Image::new(0, 3, [0.0; 4]);
        assert!(matches!(
            EnvMap::equirect(empty),
            Err(EnvError::Empty { .. })
        ));
    }
}
