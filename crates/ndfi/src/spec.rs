//! The meaning of the shading options (`--brdf … --exposure`) and of their
//! values, in one place: the CLI's clap wrappers, the viewer and its tests
//! parse with these functions and build BRDF, lighting and exposure from a
//! [`ShadeSpec`]. Parsers return `Result<_, String>` so clap can use them
//! as value parsers.
//!
//! [`ShadeSpec::to_args`] prints every field with Rust's shortest
//! round-trip float form, and [`ShadeSpec::parse_args`] reads those options
//! back, so a printed command line reproduces the spec bit for bit.

use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

pub use crate::bake_spec::{
    parse_ao, parse_ao_distance, parse_ao_rays, parse_dtype, parse_mapping, parse_repr, AoSpec,
    BakeSpec,
};
use crate::math::{Image, Vec3};
use crate::ndf::{MipChoice, ViewInterp};
use crate::particles::BoundingSphere;
use crate::pov::Material;
use crate::raycast::{Camera, ViewBasis};
use crate::shade::{
    az_el_direction, BlinnPhong, Brdf, DirectionalLight, EnvError, EnvLight, EnvMap, Ggx, Lambert,
    Lighting, Phong,
};

/// Parses `a,b[,c…]` into between `min` and `max` finite numbers (parsed
/// as `T` directly, so an `f32` round-trips without passing through `f64`).
pub fn parse_list<T: FromStr + Into<f64> + Copy>(
    s: &str,
    min: usize,
    max: usize,
) -> Result<Vec<T>, String> {
    let v: Vec<T> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<T>()
                .ok()
                .filter(|x| (*x).into().is_finite())
                .ok_or_else(|| format!("`{p}` is not a finite number"))
        })
        .collect::<Result<_, _>>()?;
    if v.len() < min || v.len() > max {
        return Err(if min == max {
            format!("expected {min} comma-separated numbers, got {}", v.len())
        } else {
            format!(
                "expected {min} to {max} comma-separated numbers, got {}",
                v.len()
            )
        });
    }
    Ok(v)
}

/// One finite number.
pub fn finite<T: FromStr + Into<f64> + Copy>(s: &str) -> Result<T, String> {
    Ok(parse_list(s, 1, 1)?[0])
}

pub fn positive_f32(s: &str) -> Result<f32, String> {
    positive(s)
}

pub fn positive_f64(s: &str) -> Result<f64, String> {
    positive(s)
}

fn positive<T: FromStr + Into<f64> + Copy + fmt::Display>(s: &str) -> Result<T, String> {
    let v: T = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    let x: f64 = v.into();
    if x.is_finite() && x > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

/// Azimuth and elevation in degrees (+z up; `0,0` is +x, `90,0` is +y).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AzEl {
    pub az: f64,
    pub el: f64,
}

impl AzEl {
    pub fn direction(self) -> Vec3 {
        az_el_direction(self.az, self.el)
    }
}

impl fmt::Display for AzEl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{}", self.az, self.el)
    }
}

pub fn parse_az_el(s: &str) -> Result<AzEl, String> {
    let v = parse_list::<f64>(s, 2, 2)?;
    Ok(AzEl { az: v[0], el: v[1] })
}

/// `X,Y,Z`, not the zero vector (it is used as a direction).
pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v = parse_list::<f64>(s, 3, 3)?;
    let d = Vec3::new(v[0], v[1], v[2]);
    if d.length() == 0.0 {
        return Err("the zero vector has no direction".into());
    }
    Ok(d)
}

/// `AZ,EL[,I]`: a directional light; `I` (default 1) is the radiance a
/// white Lambert surface facing the light reflects (so `E = π·I`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    pub az: f64,
    pub el: f64,
    pub intensity: f64,
}

impl fmt::Display for Light {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{},{},{}", self.az, self.el, self.intensity)
    }
}

pub fn parse_light(s: &str) -> Result<Light, String> {
    let v = parse_list::<f64>(s, 2, 3)?;
    let intensity = v.get(2).copied().unwrap_or(1.0);
    if intensity < 0.0 {
        return Err("light intensity must not be negative".into());
    }
    Ok(Light {
        az: v[0],
        el: v[1],
        intensity,
    })
}

/// `R,G,B[,A]` in linear [0,1] (a single value means grey, alpha 1).
pub fn parse_rgba(s: &str) -> Result<[f32; 4], String> {
    let v = parse_list::<f32>(s, 1, 4)?;
    let c = match v.len() {
        1 => [v[0], v[0], v[0], 1.0],
        3 => [v[0], v[1], v[2], 1.0],
        4 => [v[0], v[1], v[2], v[3]],
        _ => return Err("expected 1, 3 or 4 components".into()),
    };
    if c.iter().any(|x| *x < 0.0) || c[3] > 1.0 {
        return Err("components must be ≥ 0 (alpha ≤ 1)".into());
    }
    Ok(c)
}

/// `R,G,B` or one grey value.
pub fn parse_rgb(s: &str) -> Result<[f32; 3], String> {
    if s.split(',').count() == 4 {
        return Err("expected 1 or 3 components".into());
    }
    let c = parse_rgba(s)?;
    Ok([c[0], c[1], c[2]])
}

/// `--mip auto|LEVEL`.
pub fn parse_mip(s: &str) -> Result<MipChoice, String> {
    if s == "auto" {
        return Ok(MipChoice::Auto);
    }
    s.parse::<usize>()
        .map(MipChoice::Level)
        .map_err(|_| format!("`{s}` is neither `auto` nor a level number"))
}

/// The `--mip` value that parses back to `m`.
pub fn mip_arg(m: MipChoice) -> String {
    match m {
        MipChoice::Auto => "auto".into(),
        MipChoice::Level(k) => k.to_string(),
    }
}

/// `--interp nearest|blend`.
pub fn parse_interp(s: &str) -> Result<ViewInterp, String> {
    ViewInterp::from_name(s).ok_or_else(|| format!("`{s}` is neither `nearest` nor `blend`"))
}

pub fn interp_arg(i: ViewInterp) -> &'static str {
    i.name()
}

/// The glyph BRDF families.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BrdfKind {
    Lambert,
    Phong,
    BlinnPhong,
    /// Trowbridge–Reitz microfacets (Smith G, Schlick F).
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

    /// A line for `--help`, where the name alone does not say it.
    pub fn help(self) -> Option<&'static str> {
        match self {
            BrdfKind::Ggx => Some(
                "Trowbridge–Reitz microfacets (Smith G, Schlick F): --roughness, F0 = --specular",
            ),
            _ => None,
        }
    }
}

pub fn parse_brdf(s: &str) -> Result<BrdfKind, String> {
    BrdfKind::ALL
        .into_iter()
        .find(|b| b.name() == s)
        .ok_or_else(|| format!("`{s}`: expected lambert, phong, blinn-phong or ggx"))
}

/// Which axes `--light` azimuth/elevation are measured in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightFrame {
    World,
    /// Azimuth from the view direction towards the right, elevation towards up.
    Camera,
}

impl LightFrame {
    pub const ALL: [LightFrame; 2] = [LightFrame::World, LightFrame::Camera];

    pub fn name(self) -> &'static str {
        match self {
            LightFrame::World => "world",
            LightFrame::Camera => "camera",
        }
    }

    /// The world direction towards a light at `az,el` in this frame.
    pub fn direction(self, basis: &ViewBasis, az: f64, el: f64) -> Vec3 {
        let d = az_el_direction(az, el);
        match self {
            LightFrame::World => d,
            // Camera frame: x towards the viewer, y right, z up.
            LightFrame::Camera => {
                (basis.omega * d.x + basis.right * d.y + basis.up * d.z).normalize()
            }
        }
    }

    /// Inverse of [`LightFrame::direction`]: `(az, el)` of the unit world `dir`.
    pub fn az_el(self, basis: &ViewBasis, dir: Vec3) -> (f64, f64) {
        let d = match self {
            LightFrame::World => dir,
            LightFrame::Camera => Vec3::new(
                dir.dot(basis.omega),
                dir.dot(basis.right),
                dir.dot(basis.up),
            ),
        };
        (
            d.y.atan2(d.x).to_degrees(),
            d.z.clamp(-1.0, 1.0).asin().to_degrees(),
        )
    }
}

pub fn parse_light_frame(s: &str) -> Result<LightFrame, String> {
    LightFrame::ALL
        .into_iter()
        .find(|f| f.name() == s)
        .ok_or_else(|| format!("`{s}`: expected world or camera"))
}

/// The distant environment lighting the glyphs.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum Env {
    None,
    /// The shade crate's six-coloured test cube.
    Cube,
    /// Uniform white radiance (the furnace).
    White,
    /// An equirectangular .hdr/.exr image. (A file named like a keyword
    /// must be given with a directory, e.g. `./cube`.)
    File(PathBuf),
}

impl Env {
    pub const BUILT_IN: [Env; 3] = [Env::None, Env::Cube, Env::White];

    /// The `--env` value.
    pub fn arg(&self) -> String {
        match self {
            Env::None => "none".into(),
            Env::Cube => "cube".into(),
            Env::White => "white".into(),
            Env::File(p) => p.display().to_string(),
        }
    }
}

pub fn parse_env(s: &str) -> Result<Env, String> {
    Ok(match s {
        "none" => Env::None,
        "cube" => Env::Cube,
        "white" => Env::White,
        "" => return Err("expected none, cube, white or an image file".into()),
        file => Env::File(PathBuf::from(file)),
    })
}

/// A glyph BRDF: a POV-Ray-expressible material (what `export-pov` can
/// write), or GGX.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Glyph {
    Material(Material),
    Ggx(Ggx),
}

impl Glyph {
    pub fn brdf(&self) -> &dyn Brdf {
        match self {
            Glyph::Material(m) => m.brdf(),
            Glyph::Ggx(g) => g,
        }
    }
}

/// Why the environment of a spec cannot be built.
#[derive(Debug)]
pub enum EnvSourceError<E> {
    /// The image loader failed.
    Read(E),
    /// The image loaded but is no usable environment.
    Map { path: PathBuf, source: EnvError },
}

impl<E: fmt::Display> fmt::Display for EnvSourceError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EnvSourceError::Read(e) => e.fmt(f),
            EnvSourceError::Map { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl<E: std::error::Error + 'static> std::error::Error for EnvSourceError<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        // Display already shows the inner message: pass on only what lies
        // below it, so an error chain does not repeat it.
        match self {
            EnvSourceError::Read(e) => e.source(),
            EnvSourceError::Map { .. } => None,
        }
    }
}

/// Everything that decides how a view is shaded: glyph BRDF, lights,
/// ambient, environment, background and exposure.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadeSpec {
    pub brdf: BrdfKind,
    /// Diffuse albedo (linear RGB).
    pub albedo: [f32; 3],
    /// POV-Ray `phong` / `specular` for phong / blinn-phong, F0 for ggx.
    pub specular: f32,
    /// Specular exponent of phong / blinn-phong.
    pub shininess: f32,
    /// GGX roughness (α = roughness²).
    pub roughness: f32,
    /// Energy-normalised specular lobes instead of POV-Ray's classic ones.
    pub normalized: bool,
    /// Empty: one key light above-left of the camera.
    pub lights: Vec<Light>,
    pub light_frame: LightFrame,
    /// Ambient radiance, multiplied by the surface colour.
    pub ambient: [f32; 3],
    pub env: Env,
    /// Scale of the environment's radiance.
    pub env_intensity: f32,
    /// Rotation of the environment about +z, degrees.
    pub env_rotate: f64,
    /// Linear RGBA behind uncovered pixel fractions.
    pub background: [f32; 4],
    /// Stops: the image's RGB is scaled by `2^exposure`.
    pub exposure: f32,
    /// How much ambient occlusion darkens, in `[0, 1]`
    /// ([`Lighting::ao_strength`]; a relight, not a resample).
    pub ao_strength: f32,
}

impl Default for ShadeSpec {
    fn default() -> Self {
        ShadeSpec {
            brdf: BrdfKind::Lambert,
            albedo: [0.8; 3],
            specular: 0.5,
            shininess: 40.0,
            roughness: 0.4,
            normalized: false,
            lights: Vec::new(),
            light_frame: LightFrame::World,
            ambient: [0.03; 3],
            env: Env::None,
            env_intensity: 1.0,
            env_rotate: 0.0,
            background: [0.0, 0.0, 0.0, 1.0],
            exposure: 0.0,
            ao_strength: 1.0,
        }
    }
}

/// Options that take a value, in [`ShadeSpec::to_args`] order.
pub const VALUE_OPTIONS: [&str; 14] = [
    "--brdf",
    "--albedo",
    "--specular",
    "--shininess",
    "--roughness",
    "--light",
    "--light-frame",
    "--ambient",
    "--env",
    "--env-intensity",
    "--env-rotate",
    "--background",
    "--exposure",
    "--ao-strength",
];
/// The one flag.
pub const NORMALIZED: &str = "--normalized";

/// `--ao-strength`'s value: a number in `[0, 1]`.
pub fn parse_ao_strength(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(v) if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err("not a strength in 0…1".into()),
    }
}

impl ShadeSpec {
    /// The glyph BRDF every renderer shades with.
    pub fn glyph(&self) -> Glyph {
        let ks = [self.specular; 3];
        let (kd, s) = (self.albedo, self.shininess);
        let m: Material = match (self.brdf, self.normalized) {
            (BrdfKind::Ggx, _) => return Glyph::Ggx(Ggx::new(kd, ks, self.roughness)),
            (BrdfKind::Lambert, _) => Lambert { albedo: kd }.into(),
            (BrdfKind::Phong, false) => Phong::povray(kd, ks, s).into(),
            (BrdfKind::Phong, true) => Phong::normalized(kd, ks, s).into(),
            (BrdfKind::BlinnPhong, false) => BlinnPhong::povray(kd, ks, s).into(),
            (BrdfKind::BlinnPhong, true) => BlinnPhong::normalized(kd, ks, s).into(),
        };
        Glyph::Material(m)
    }

    /// World-space directional lights for a view with `basis`; without
    /// `lights`, one key light above-left of the camera.
    pub fn directional_lights(&self, basis: &ViewBasis) -> Vec<DirectionalLight> {
        let e = |i: f64| [(std::f64::consts::PI * i) as f32; 3];
        if self.lights.is_empty() {
            let dir = (basis.omega + basis.up * 0.6 - basis.right * 0.4).normalize();
            return vec![DirectionalLight {
                dir,
                intensity: e(1.0),
            }];
        }
        self.lights
            .iter()
            .map(|l| DirectionalLight {
                dir: self.light_frame.direction(basis, l.az, l.el),
                intensity: e(l.intensity),
            })
            .collect()
    }

    /// The environment light, if any; `load_env` reads an image file. Its
    /// irradiance costs a few ms, so interactive callers keep it while only
    /// the view or the lights change ([`ShadeSpec::lighting_with_env`]).
    pub fn env_light<E>(
        &self,
        load_env: impl Fn(&Path) -> Result<Image, E>,
    ) -> Result<Option<EnvLight>, EnvSourceError<E>> {
        let map = match &self.env {
            Env::None => return Ok(None),
            Env::Cube => EnvMap::Cube,
            Env::White => EnvMap::Uniform([1.0; 3]),
            Env::File(path) => {
                let img = load_env(path).map_err(EnvSourceError::Read)?;
                EnvMap::equirect(img).map_err(|source| EnvSourceError::Map {
                    path: path.clone(),
                    source,
                })?
            }
        };
        Ok(Some(EnvLight::new(
            map,
            self.env_intensity,
            self.env_rotate,
        )))
    }

    /// Lights, ambient and background for `basis`, with an environment
    /// built earlier by [`ShadeSpec::env_light`].
    pub fn lighting_with_env(&self, basis: &ViewBasis, env: Option<EnvLight>) -> Lighting {
        let l = Lighting {
            ao_strength: self.ao_strength,
            ..Lighting::new(
                self.directional_lights(basis),
                self.ambient,
                self.background,
            )
        };
        match env {
            Some(env) => l.with_env(env),
            None => l,
        }
    }

    /// Lights (world space), ambient, environment and background.
    pub fn lighting<E>(
        &self,
        basis: &ViewBasis,
        load_env: impl Fn(&Path) -> Result<Image, E>,
    ) -> Result<Lighting, EnvSourceError<E>> {
        Ok(self.lighting_with_env(basis, self.env_light(load_env)?))
    }

    /// Scales RGB by `2^exposure` (alpha is coverage, not light).
    pub fn expose(&self, img: &mut Image) {
        if self.exposure != 0.0 {
            let k = self.exposure.exp2();
            for p in &mut img.pixels {
                for c in &mut p[..3] {
                    *c *= k;
                }
            }
        }
    }

    /// Every option, explicitly (so later default changes keep its meaning),
    /// in the shortest form that parses back to this spec bit for bit.
    pub fn to_args(&self) -> Vec<String> {
        let list = |v: &[f32]| v.iter().map(f32::to_string).collect::<Vec<_>>().join(",");
        let mut a: Vec<String> = Vec::new();
        let mut opt = |name: &str, value: String| {
            a.push(name.into());
            a.push(value);
        };
        opt("--brdf", self.brdf.name().into());
        opt("--albedo", list(&self.albedo));
        opt("--specular", self.specular.to_string());
        opt("--shininess", self.shininess.to_string());
        opt("--roughness", self.roughness.to_string());
        for l in &self.lights {
            opt("--light", l.to_string());
        }
        opt("--light-frame", self.light_frame.name().into());
        opt("--ambient", list(&self.ambient));
        opt("--env", self.env.arg());
        opt("--env-intensity", self.env_intensity.to_string());
        opt("--env-rotate", self.env_rotate.to_string());
        opt("--background", list(&self.background));
        opt("--exposure", self.exposure.to_string());
        opt("--ao-strength", self.ao_strength.to_string());
        if self.normalized {
            a.push(NORMALIZED.into());
        }
        a
    }

    /// [`ShadeSpec::to_args`] as shell words.
    pub fn to_command_line(&self) -> String {
        let words: Vec<String> = self.to_args().iter().map(|w| shell_quote(w)).collect();
        words.join(" ")
    }

    /// Sets the option `name` (e.g. `--albedo`) from `value`; `Ok(false)`
    /// when `name` is not a shading option.
    pub fn set(&mut self, name: &str, value: &str) -> Result<bool, String> {
        let err = |e: String| format!("{name} {value}: {e}");
        match name {
            "--brdf" => self.brdf = parse_brdf(value).map_err(err)?,
            "--albedo" => self.albedo = parse_rgb(value).map_err(err)?,
            "--specular" => self.specular = finite(value).map_err(err)?,
            "--shininess" => self.shininess = positive_f32(value).map_err(err)?,
            "--roughness" => self.roughness = positive_f32(value).map_err(err)?,
            "--light" => self.lights.push(parse_light(value).map_err(err)?),
            "--light-frame" => self.light_frame = parse_light_frame(value).map_err(err)?,
            "--ambient" => self.ambient = parse_rgb(value).map_err(err)?,
            "--env" => self.env = parse_env(value).map_err(err)?,
            "--env-intensity" => self.env_intensity = finite(value).map_err(err)?,
            "--env-rotate" => self.env_rotate = finite(value).map_err(err)?,
            "--background" => self.background = parse_rgba(value).map_err(err)?,
            "--exposure" => self.exposure = finite(value).map_err(err)?,
            "--ao-strength" => self.ao_strength = parse_ao_strength(value).map_err(err)?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Reads the shading options out of `args` (`--name value` or
    /// `--name=value`), starting from the defaults; returns the spec and the
    /// other words in order.
    pub fn parse_args<S: AsRef<str>>(args: &[S]) -> Result<(ShadeSpec, Vec<String>), String> {
        let mut spec = ShadeSpec::default();
        let mut rest = Vec::new();
        let mut it = args.iter().map(AsRef::as_ref);
        while let Some(word) = it.next() {
            if word == NORMALIZED {
                spec.normalized = true;
                continue;
            }
            let (name, inline) = match word.split_once('=') {
                Some((n, v)) if n.starts_with("--") => (n, Some(v)),
                _ => (word, None),
            };
            if !VALUE_OPTIONS.contains(&name) {
                rest.push(word.to_string());
                continue;
            }
            let value = match inline {
                Some(v) => v,
                None => it.next().ok_or_else(|| format!("{name} needs a value"))?,
            };
            spec.set(name, value)?;
        }
        Ok((spec, rest))
    }
}

/// A word as a POSIX shell reads it back: single quotes when it holds
/// anything a shell would split or expand.
pub fn shell_quote(s: &str) -> String {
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

    /// Floats whose shortest decimal form is long, tiny, huge or signed zero.
    fn awkward() -> ShadeSpec {
        ShadeSpec {
            brdf: BrdfKind::Ggx,
            albedo: [0.1 + 0.2, 1.0 / 3.0, f32::MIN_POSITIVE],
            specular: -0.0,
            shininess: f32::MAX,
            roughness: 0.3f32.next_up(),
            normalized: true,
            lights: vec![
                Light {
                    az: 0.1 + 0.2,
                    el: -89.999_999_999_999_99,
                    intensity: 1e-300,
                },
                Light {
                    az: -180.0,
                    el: 5e-324,
                    intensity: 2.5,
                },
            ],
            light_frame: LightFrame::Camera,
            ambient: [1e-45, 0.0, 7.0e-3],
            env: Env::File(PathBuf::from("sky maps/it's.hdr")),
            env_intensity: 16_777_217.0,
            env_rotate: -1.0 / 7.0,
            background: [0.25, 0.5, 0.75, 0.999_999_94],
            exposure: -2.5e-8,
            ao_strength: 1.0f32.next_down(),
        }
    }

    #[test]
    fn args_parse_back_to_the_bit_identical_spec() {
        for spec in [ShadeSpec::default(), awkward()] {
            let args = spec.to_args();
            let (back, rest) = ShadeSpec::parse_args(&args).unwrap();
            assert!(rest.is_empty(), "{rest:?}");
            // Debug shows -0.0 and every bit PartialEq could hide.
            assert_eq!(format!("{back:?}"), format!("{spec:?}"));
            assert_eq!(back, spec);
            assert_eq!(back.to_args(), args);
        }
    }

    #[test]
    fn parse_args_keeps_other_words_and_reads_inline_values() {
        let words = [
            "shade",
            "a.ndf",
            "--view",
            "10,-5",
            "--exposure=-1",
            "--light",
            "-30,20",
            "--res",
            "8",
        ];
        let (spec, rest) = ShadeSpec::parse_args(&words).unwrap();
        assert_eq!(rest, ["shade", "a.ndf", "--view", "10,-5", "--res", "8"]);
        assert_eq!(spec.exposure, -1.0);
        assert_eq!(
            spec.lights,
            [Light {
                az: -30.0,
                el: 20.0,
                intensity: 1.0
            }]
        );
        assert!(ShadeSpec::parse_args(&["--albedo", "1,2"]).is_err());
        assert!(ShadeSpec::parse_args(&["--roughness", "0"]).is_err());
        assert!(ShadeSpec::parse_args(&["--exposure", "NaN"]).is_err());
        assert!(ShadeSpec::parse_args(&["--exposure"]).is_err());
    }

    #[test]
    fn value_parsers_check_counts_and_ranges() {
        assert_eq!(parse_rgb("0.5").unwrap(), [0.5; 3]);
        assert!(parse_rgb("0,0,0,1").is_err());
        assert_eq!(parse_rgba("1,0,0").unwrap(), [1.0, 0.0, 0.0, 1.0]);
        assert!(parse_rgba("0,0,0,2").is_err());
        assert!(parse_rgba("-1").is_err());
        assert!(parse_light("1,2,-1").is_err());
        assert!(parse_vec3("0,0,0").is_err());
        assert!(parse_az_el("1,inf").is_err());
        assert_eq!(parse_mip("3").unwrap(), MipChoice::Level(3));
        assert_eq!(
            parse_mip(&mip_arg(MipChoice::Auto)).unwrap(),
            MipChoice::Auto
        );
        assert_eq!(parse_env("cube").unwrap(), Env::Cube);
        assert_eq!(parse_env("x.hdr").unwrap(), Env::File("x.hdr".into()));
    }

    #[test]
    fn exposure_is_in_stops_and_leaves_alpha() {
        let spec = ShadeSpec {
            exposure: 2.0,
            ..ShadeSpec::default()
        };
        let mut img = Image::new(1, 1, [0.25, 0.5, 1.0, 0.5]);
        spec.expose(&mut img);
        assert_eq!(img.pixels[0], [1.0, 2.0, 4.0, 0.5]);
    }

    #[test]
    fn camera_frame_lights_follow_the_view_and_invert() {
        let basis = ViewBasis::from_direction(az_el_direction(30.0, 20.0), Vec3::Z);
        // 0,0 in the camera frame is the view direction itself.
        let d = LightFrame::Camera.direction(&basis, 0.0, 0.0);
        assert!((d - basis.omega).length() < 1e-12);
        for frame in LightFrame::ALL {
            let dir = frame.direction(&basis, 40.0, -25.0);
            let (az, el) = frame.az_el(&basis, dir);
            assert!(
                (az - 40.0).abs() < 1e-9 && (el + 25.0).abs() < 1e-9,
                "{az},{el}"
            );
        }
        let spec = ShadeSpec {
            lights: vec![Light {
                az: 10.0,
                el: 20.0,
                intensity: 2.0,
            }],
            ..ShadeSpec::default()
        };
        let l = &spec.directional_lights(&basis)[0];
        assert_eq!(l.intensity, [(2.0 * std::f64::consts::PI) as f32; 3]);
        assert_eq!(l.dir, az_el_direction(10.0, 20.0));
    }

    #[test]
    fn command_line_quotes_words_a_shell_would_split() {
        let cl = awkward().to_command_line();
        assert!(cl.contains(r"--env 'sky maps/it'\''s.hdr'"), "{cl}");
        assert!(cl.ends_with("--normalized"));
    }
}

/// Where the camera looks from and how it projects (`--view … --distance`),
/// for the CLI and the Python package alike (the viewer orbits its own).
#[derive(Clone, Debug, PartialEq)]
pub struct ViewSpec {
    /// View direction as azimuth, elevation in degrees; `dir` overrides it.
    pub view: AzEl,
    /// View direction as a vector from the scene towards the camera.
    pub dir: Option<Vec3>,
    /// Up hint; near the poles a stable fallback is used.
    pub up: Vec3,
    /// Magnification of the framed square (orthographic only).
    pub zoom: f64,
    /// Window centre offset in frame radii along right, up (orthographic only).
    pub pan: Option<[f64; 2]>,
    /// Vertical field of view in degrees of a perspective camera.
    pub perspective: Option<f64>,
    /// Perspective eye distance from the frame centre, in frame radii.
    pub distance: f64,
}

impl Default for ViewSpec {
    fn default() -> Self {
        ViewSpec {
            view: AzEl { az: 30.0, el: 20.0 },
            dir: None,
            up: Vec3::new(0.0, 0.0, 1.0),
            zoom: 1.0,
            pan: None,
            perspective: None,
            distance: 3.0,
        }
    }
}

/// The view options that take a value, as [`ViewSpec::set`] names them.
pub const VIEW_OPTIONS: [&str; 7] = [
    "--view",
    "--dir",
    "--up",
    "--zoom",
    "--pan",
    "--perspective",
    "--distance",
];

impl ViewSpec {
    pub fn basis(&self) -> ViewBasis {
        let omega = self.dir.unwrap_or_else(|| self.view.direction());
        ViewBasis::from_direction(omega, self.up)
    }

    /// The camera for `frame` at `width`×`height`.
    pub fn camera(&self, frame: BoundingSphere, width: u32, height: u32) -> Camera {
        let basis = self.basis();
        match self.perspective {
            Some(fov) => Camera::perspective(
                frame,
                basis,
                self.distance * frame.radius,
                fov,
                width,
                height,
            ),
            None => {
                let mut cam = Camera::ortho(frame, basis, width, height);
                if let Camera::Ortho(c) = &mut cam {
                    c.zoom = self.zoom;
                    if let Some([u, v]) = self.pan {
                        c.pan = [u * frame.radius, v * frame.radius];
                    }
                }
                cam
            }
        }
    }

    /// Whether this is the orthographic view of the whole framed dataset
    /// that imposters hold (no perspective, zoom or pan); else why not.
    pub fn whole_frame(&self) -> Result<(), String> {
        if self.perspective.is_some() || self.zoom != 1.0 || self.pan.is_some() {
            return Err(
                "imposters are orthographic views of the whole framed dataset: \
                        perspective, zoom and pan do not apply (change the resolution to \
                        change the scale)"
                    .into(),
            );
        }
        Ok(())
    }

    /// Sets the option `name` (e.g. `--view`) from `value`; `Ok(false)`
    /// when `name` is not a view option.
    pub fn set(&mut self, name: &str, value: &str) -> Result<bool, String> {
        let err = |e: String| format!("{name} {value}: {e}");
        match name {
            "--view" => self.view = parse_az_el(value).map_err(err)?,
            "--dir" => self.dir = Some(parse_vec3(value).map_err(err)?),
            "--up" => self.up = parse_vec3(value).map_err(err)?,
            "--zoom" => self.zoom = positive_f64(value).map_err(err)?,
            "--pan" => self.pan = Some(parse_pan(value).map_err(err)?),
            "--perspective" => self.perspective = Some(parse_fov(value).map_err(err)?),
            "--distance" => self.distance = positive_f64(value).map_err(err)?,
            _ => return Ok(false),
        }
        Ok(true)
    }
}

/// `--pan U,V`.
pub fn parse_pan(s: &str) -> Result<[f64; 2], String> {
    let v = parse_list(s, 2, 2)?;
    Ok([v[0], v[1]])
}

/// `--perspective DEG`: a field of view in (0, 180).
pub fn parse_fov(s: &str) -> Result<f64, String> {
    let v = positive_f64(s)?;
    if v >= 180.0 {
        return Err("field of view must be below 180 degrees".into());
    }
    Ok(v)
}

/// The volume and blend options of `render --method volume|blend`
/// (`--volume-grid … --blend-px`), for the CLI and the Python package.
#[derive(Clone, Debug, PartialEq)]
pub struct VolumeSpec {
    /// Voxels along the longest box side; `None`: a voxel ≈ the mean radius.
    pub grid: Option<u32>,
    /// Budget of the volume and its mip levels, in MiB.
    pub max_mib: u64,
    pub tf: crate::volume::TransferFunction,
    pub blend: crate::volume::BlendParams,
}

impl Default for VolumeSpec {
    fn default() -> Self {
        VolumeSpec {
            grid: None,
            max_mib: crate::volume::VolumeParams::default().max_bytes >> 20,
            tf: Default::default(),
            blend: Default::default(),
        }
    }
}

impl VolumeSpec {
    /// The options [`VolumeSpec::set`] takes.
    pub const OPTIONS: [&'static str; 6] = [
        "--volume-grid",
        "--volume-max-mib",
        "--tf-density-scale",
        "--tf-opacity-scale",
        "--tf-color",
        "--blend-px",
    ];

    /// Sets the option `name` from `value`; `Ok(false)` when `name` is not
    /// a volume option.
    pub fn set(&mut self, name: &str, value: &str) -> Result<bool, String> {
        let err = |e: String| format!("{name} {value}: {e}");
        let count = |what: &str| format!("`{value}` is not {what}");
        match name {
            "--volume-grid" => {
                self.grid = Some(value.parse().map_err(|_| err(count("a voxel count")))?)
            }
            "--volume-max-mib" => {
                self.max_mib = value.parse().map_err(|_| err(count("a size in MiB")))?
            }
            "--tf-density-scale" => self.tf.density_scale = positive_f32(value).map_err(err)?,
            "--tf-opacity-scale" => self.tf.opacity_scale = positive_f32(value).map_err(err)?,
            "--tf-color" => self.tf.color = parse_rgb(value).map_err(err)?,
            "--blend-px" => {
                let (v, p) = parse_blend(value).map_err(err)?;
                self.blend = crate::volume::BlendParams {
                    volume_px: v,
                    particle_px: p,
                };
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The volume's build parameters.
    pub fn params(&self) -> crate::volume::VolumeParams {
        crate::volume::VolumeParams {
            grid: self.grid,
            max_bytes: self.max_mib.saturating_mul(1 << 20),
            ..Default::default()
        }
    }

    /// The volume `vol` of `set` ray marched (`blend`: crisp glyphs of
    /// `scene` where particles are large enough), unexposed.
    #[allow(clippy::too_many_arguments)]
    pub fn draw(
        &self,
        vol: &crate::volume::Volume,
        scene: &crate::raycast::Scene,
        set: &crate::particles::ParticleSet,
        cam: &Camera,
        brdf: &dyn Brdf,
        lighting: &Lighting,
        blend: bool,
    ) -> Image {
        if blend {
            crate::volume::render_blend(vol, scene, set, cam, brdf, lighting, &self.tf, self.blend)
        } else {
            crate::volume::render_volume(vol, cam, brdf, lighting, &self.tf)
        }
    }
}

/// `--blend-px V,P`: `0 ≤ V < P`.
pub fn parse_blend(s: &str) -> Result<(f32, f32), String> {
    let v = parse_list::<f64>(s, 2, 2)?;
    if !(v[0] >= 0.0 && v[1] > v[0]) {
        return Err("need 0 ≤ VOLUME_PX < PARTICLE_PX".into());
    }
    Ok((v[0] as f32, v[1] as f32))
}

/// The options of every command that reads particles, in one place for the
/// CLI and the viewer: the frame, radii, and the colour source
/// ([`crate::color::ColorSpec`], applied right after reading).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InputSpec {
    /// `--frame N`, when given (0 otherwise).
    pub frame: Option<usize>,
    pub radius: Option<f32>,
    pub radius_by_type: Vec<(crate::particles::TypeKey, f32)>,
    pub color: crate::color::ColorSpec,
    /// `--topology FILE`: the atoms of an XTC or DCD trajectory.
    pub topology: Option<std::path::PathBuf>,
}

impl InputSpec {
    /// What the readers take: the frame, the radius rule, and the one
    /// column `--color-by NAME` needs (readers keep no other).
    pub fn read_options(&self) -> crate::particles::ReadOptions {
        crate::particles::ReadOptions {
            frame: self.frame.unwrap_or(0),
            radius: crate::particles::RadiusRule {
                global: self.radius,
                by_type: self.radius_by_type.clone(),
            },
            column: self.color.column().map(str::to_string),
            topology: self.topology.clone(),
            ..Default::default()
        }
    }

    /// Reads `path` without colouring it (the file's colours, and the
    /// column the colour choice needs); the message names the file.
    pub fn read_uncolored(&self, path: &Path) -> Result<crate::particles::ParticleSet, String> {
        crate::particles::read_path(path, &self.read_options()).map_err(|e| e.to_string())
    }

    /// Reads `path` and colours it; the message names the file. Returns
    /// the colouring's legend (none for `--color-by file`).
    pub fn read(
        &self,
        path: &Path,
    ) -> Result<(crate::particles::ParticleSet, Option<crate::color::Legend>), String> {
        self.read_share(path, None)
    }

    /// [`Self::read`] of one process's share of the particles (all of them
    /// without one); colours are applied to the share alone.
    pub fn read_share(
        &self,
        path: &Path,
        share: Option<crate::particles::Share>,
    ) -> Result<(crate::particles::ParticleSet, Option<crate::color::Legend>), String> {
        let opts = crate::particles::ReadOptions {
            share,
            ..self.read_options()
        };
        let mut set = crate::particles::read_path(path, &opts).map_err(|e| e.to_string())?;
        let legend = self
            .color
            .apply(&mut set)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok((set, legend))
    }

    /// The options [`InputSpec::set`] takes.
    pub const OPTIONS: [&'static str; 7] = [
        "--frame",
        "--topology",
        "--radius",
        "--radius-by-type",
        "--color-by",
        "--colormap",
        "--range",
    ];

    /// Sets the option `name` (e.g. `--radius`) from `value`, as the CLI
    /// parses it; `Ok(false)` when `name` is not an input option.
    pub fn set(&mut self, name: &str, value: &str) -> Result<bool, String> {
        let err = |e: String| format!("{name} {value}: {e}");
        match name {
            "--frame" => {
                self.frame = Some(
                    value
                        .parse()
                        .map_err(|_| err("not a frame number".into()))?,
                )
            }
            "--topology" => self.topology = Some(PathBuf::from(value)),
            "--radius" => self.radius = Some(positive_f32(value).map_err(err)?),
            "--radius-by-type" => {
                self.radius_by_type =
                    crate::particles::RadiusRule::parse_by_type(value).map_err(err)?
            }
            "--color-by" => self.color.by = crate::color::ColorBy::parse(value).map_err(err)?,
            "--colormap" => {
                self.color.map = crate::color::Colormap::from_name(value)
                    .ok_or_else(|| err("not a known colour map".into()))?
            }
            "--range" => self.color.range = Some(parse_range(value).map_err(err)?),
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// The options that differ from the defaults, as command-line words.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(r) = self.radius {
            a.extend(["--radius".to_string(), r.to_string()]);
        }
        if !self.radius_by_type.is_empty() {
            let pairs: Vec<String> = self
                .radius_by_type
                .iter()
                .map(|(t, r)| format!("{t}:{r}"))
                .collect();
            a.extend(["--radius-by-type".to_string(), pairs.join(",")]);
        }
        if let Some(f) = self.frame {
            a.extend(["--frame".to_string(), f.to_string()]);
        }
        if let Some(t) = &self.topology {
            a.extend(["--topology".to_string(), t.display().to_string()]);
        }
        let c = &self.color;
        if c.by != crate::color::ColorBy::File {
            a.extend(["--color-by".to_string(), c.by.name().to_string()]);
        }
        if c.by.is_mapped() {
            a.extend(["--colormap".to_string(), c.map.name().to_string()]);
            if let Some((lo, hi)) = c.range {
                a.extend(["--range".to_string(), format!("{lo},{hi}")]);
            }
        }
        a
    }
}

/// `--range LO,HI` of a colour map: finite, `LO < HI`.
pub fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let v = parse_list::<f64>(s, 2, 2)?;
    if v.iter().any(|x| !x.is_finite()) || v[0] >= v[1] {
        return Err("need finite LO < HI".into());
    }
    Ok((v[0], v[1]))
}

#[cfg(test)]
mod input_tests {
    use super::*;
    use crate::color::{ColorBy, ColorSpec, Colormap};

    #[test]
    fn input_options_print_only_what_differs_and_parse_back() {
        assert!(InputSpec::default().to_args().is_empty());
        let spec = InputSpec {
            frame: Some(3),
            color: ColorSpec {
                by: ColorBy::Intensity,
                map: Colormap::Magma,
                range: Some((-1.5, 2.0)),
            },
            ..InputSpec::default()
        };
        let args = spec.to_args().join(" ");
        assert_eq!(
            args,
            "--frame 3 --color-by intensity --colormap magma --range -1.5,2"
        );
        assert_eq!(parse_range("-1.5,2"), Ok((-1.5, 2.0)));
        let column = InputSpec {
            color: ColorSpec {
                by: ColorBy::Column("c_pe".into()),
                ..ColorSpec::default()
            },
            ..InputSpec::default()
        };
        assert_eq!(
            column.to_args().join(" "),
            "--color-by c_pe --colormap viridis"
        );
        assert_eq!(column.read_options().column.as_deref(), Some("c_pe"));
        assert!(parse_range("2,1").is_err() && parse_range("0,inf").is_err());
    }
}
