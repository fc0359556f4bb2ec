//! What the viewer shows, as plain data: every value that decides the shaded
//! image, and its exact `ndfi shade` command line.
//!
//! The meanings are those of `ndfi shade`: `--light AZ,EL,I` with `I` the
//! radiance of a white Lambert surface facing the light (`E = π·I`),
//! `--specular` the POV-Ray `phong`/`specular` strength (and GGX's `F0`),
//! `--exposure` a linear factor on the RGB of the final image (background
//! included) before sRGB encoding.

use std::f64::consts::PI;
use std::path::Path;

use ndfi::math::Image;
use ndfi::ndf::{MipChoice, ViewInterp};
use ndfi::shade::{
    BlinnPhong, Brdf, DirectionalLight, EnvLight, EnvMap, Ggx, Lambert, Lighting, Phong,
};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BrdfKind {
    Lambert,
    Phong,
    BlinnPhong,
    Ggx,
}

impl BrdfKind {
    pub const ALL: [BrdfKind; 4] = [
        BrdfKind::Lambert,
        BrdfKind::Phong,
        BrdfKind::BlinnPhong,
        BrdfKind::Ggx,
    ];
    /// The `--brdf` value.
    pub fn name(self) -> &'static str {
        match self {
            BrdfKind::Lambert => "lambert",
            BrdfKind::Phong => "phong",
            BrdfKind::BlinnPhong => "blinn-phong",
            BrdfKind::Ggx => "ggx",
        }
    }
    pub fn parse(s: &str) -> Option<BrdfKind> {
        BrdfKind::ALL.into_iter().find(|b| b.name() == s)
    }
}

/// The distant environment lighting the glyphs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EnvKind {
    None,
    /// The shade crate's six-colour test cube.
    Cube,
    /// Uniform white radiance (the furnace).
    White,
}

impl EnvKind {
    pub const ALL: [EnvKind; 3] = [EnvKind::None, EnvKind::Cube, EnvKind::White];
    /// The `--env` value.
    pub fn name(self) -> &'static str {
        match self {
            EnvKind::None => "none",
            EnvKind::Cube => "cube",
            EnvKind::White => "white",
        }
    }
    pub fn parse(s: &str) -> Option<EnvKind> {
        EnvKind::ALL.into_iter().find(|e| e.name() == s)
    }
}

/// One directional light in world azimuth/elevation degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightState {
    pub az: f64,
    pub el: f64,
    /// Radiance of a white Lambert surface facing the light.
    pub intensity: f64,
}

/// Everything that decides the image (apart from its size).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    /// View direction in world degrees (DESIGN §2).
    pub az: f64,
    pub el: f64,
    /// Billboard size on screen relative to the image area (1 = fits).
    pub zoom: f64,
    pub light: LightState,
    pub brdf: BrdfKind,
    pub albedo: [f32; 3],
    pub specular: f32,
    pub shininess: f32,
    pub roughness: f32,
    pub ambient: [f32; 3],
    pub background: [f32; 4],
    pub env: EnvKind,
    pub env_intensity: f32,
    pub exposure: f32,
    pub mip: MipChoice,
    pub interp: ViewInterp,
}

impl Default for ViewState {
    /// `ndfi shade`'s defaults (view 30,20, albedo 0.8, KS 0.5, S 40,
    /// ambient 0.03, opaque black), a light above and left of the camera.
    fn default() -> Self {
        ViewState {
            az: 30.0,
            el: 20.0,
            zoom: 1.0,
            light: LightState {
                az: 60.0,
                el: 45.0,
                intensity: 1.0,
            },
            brdf: BrdfKind::Lambert,
            albedo: [0.8; 3],
            specular: 0.5,
            shininess: 40.0,
            roughness: 0.3,
            ambient: [0.03; 3],
            background: [0.0, 0.0, 0.0, 1.0],
            env: EnvKind::None,
            env_intensity: 1.0,
            exposure: 1.0,
            mip: MipChoice::Auto,
            interp: ViewInterp::Blend,
        }
    }
}

/// Most elevation the orbit reaches: at ±90° the view basis switches to its
/// pole fallback, which would spin the image under the cursor.
pub const MAX_VIEW_EL: f64 = 89.0;

impl ViewState {
    /// Unit direction from the scene towards the camera.
    pub fn omega(&self) -> ndfi::math::Vec3 {
        ndfi::shade::az_el_direction(self.az, self.el)
    }

    /// Turns the view by degrees, azimuth wrapped to `(-180, 180]`,
    /// elevation clamped to `±MAX_VIEW_EL`.
    pub fn orbit(&mut self, daz: f64, del: f64) {
        self.az = wrap_deg(self.az + daz);
        self.el = (self.el + del).clamp(-MAX_VIEW_EL, MAX_VIEW_EL);
    }

    /// Moves the light by degrees (elevation clamped to ±90).
    pub fn move_light(&mut self, daz: f64, del: f64) {
        self.light.az = wrap_deg(self.light.az + daz);
        self.light.el = (self.light.el + del).clamp(-90.0, 90.0);
    }

    /// The glyph BRDF, built exactly as `ndfi shade` builds it.
    pub fn brdf(&self) -> Box<dyn Brdf> {
        let (kd, ks) = (self.albedo, [self.specular; 3]);
        match self.brdf {
            BrdfKind::Lambert => Box::new(Lambert { albedo: kd }),
            BrdfKind::Phong => Box::new(Phong::povray(kd, ks, self.shininess)),
            BrdfKind::BlinnPhong => Box::new(BlinnPhong::povray(kd, ks, self.shininess)),
            BrdfKind::Ggx => Box::new(Ggx::new(kd, ks, self.roughness)),
        }
    }

    /// The environment light, if any (building the cube's irradiance takes
    /// a few ms: callers cache it by `(env, env_intensity)`).
    pub fn env_light(&self) -> Option<EnvLight> {
        match self.env {
            EnvKind::None => None,
            EnvKind::Cube => Some(EnvLight::new(EnvMap::Cube, self.env_intensity, 0.0)),
            EnvKind::White => Some(EnvLight::new(
                EnvMap::Uniform([1.0; 3]),
                self.env_intensity,
                0.0,
            )),
        }
    }

    /// Light, ambient, background and the given environment.
    pub fn lighting(&self, env: Option<EnvLight>) -> Lighting {
        let e = [(PI * self.light.intensity) as f32; 3];
        let light = DirectionalLight::from_az_el(self.light.az, self.light.el, e);
        let l = Lighting::new(vec![light], self.ambient, self.background);
        match env {
            Some(env) => l.with_env(env),
            None => l,
        }
    }

    /// `img` with the exposure applied to RGB (alpha is coverage, not light).
    pub fn expose(&self, img: &mut Image) {
        if self.exposure == 1.0 {
            return;
        }
        for p in &mut img.pixels {
            for c in &mut p[..3] {
                *c *= self.exposure;
            }
        }
    }

    /// The `ndfi shade` command line that writes this view of `imposter` at
    /// `res × res` to `out`. Numbers are printed in Rust's shortest
    /// round-trip form, so parsing them gives back the same values bit for bit.
    pub fn shade_command(&self, imposter: &Path, out: &Path, res: u32) -> String {
        let l = &self.light;
        let mip = match self.mip {
            MipChoice::Auto => "auto".to_string(),
            MipChoice::Level(k) => k.to_string(),
        };
        let interp = match self.interp {
            ViewInterp::Nearest => "nearest",
            ViewInterp::Blend => "blend",
        };
        format!(
            "ndfi shade {} -o {} --res {res} --view {},{} --brdf {} --albedo {} \
             --specular {} --shininess {} --roughness {} --light {},{},{} --ambient {} \
             --background {} --env {} --env-intensity {} --exposure {} --mip {mip} --interp {interp}",
            shell_quote(&imposter.display().to_string()),
            shell_quote(&out.display().to_string()),
            self.az,
            self.el,
            self.brdf.name(),
            list(&self.albedo),
            self.specular,
            self.shininess,
            self.roughness,
            l.az,
            l.el,
            l.intensity,
            list(&self.ambient),
            list(&self.background),
            self.env.name(),
            self.env_intensity,
            self.exposure,
        )
    }
}

fn wrap_deg(a: f64) -> f64 {
    let w = a.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

fn list(v: &[f32]) -> String {
    v.iter().map(f32::to_string).collect::<Vec<_>>().join(",")
}

/// POSIX single quotes when a path holds anything a shell would split.
fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+,:=@%".contains(c));
    if plain {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbit_wraps_azimuth_and_clamps_elevation() {
        let mut s = ViewState::default();
        s.orbit(170.0, 100.0);
        assert_eq!(s.az, -160.0);
        assert_eq!(s.el, MAX_VIEW_EL);
        s.orbit(-20.0, -300.0);
        assert_eq!((s.az, s.el), (180.0, -MAX_VIEW_EL));
    }

    #[test]
    fn command_line_round_trips_numbers_and_quotes_paths() {
        let mut s = ViewState::default();
        s.orbit(0.1, 1.0 / 3.0);
        let cmd = s.shade_command(Path::new("a b.ndf"), Path::new("o.png"), 77);
        assert!(cmd.starts_with("ndfi shade 'a b.ndf' -o o.png --res 77 --view "));
        let view = cmd
            .split("--view ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap();
        let v: Vec<f64> = view.split(',').map(|x| x.parse().unwrap()).collect();
        assert_eq!(v, vec![s.az, s.el]);
        assert!(cmd.ends_with("--mip auto --interp blend"));
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }

    #[test]
    fn light_irradiance_is_pi_times_the_lambert_radiance() {
        let s = ViewState::default();
        let l = s.lighting(None);
        assert_eq!(l.lights[0].intensity, [std::f32::consts::PI; 3]);
    }
}
