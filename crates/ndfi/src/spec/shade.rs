//! The shading options (`--brdf … --ao-strength`): BRDF, lights,
//! environment, background and exposure, and what they build.

use std::fmt;
use std::path::{Path, PathBuf};

use super::options::{field, parse_words, Choice, OptionDef, Options, SpecError};
use super::parse::{finite, parse_list, parse_rgb, parse_rgba, positive_f32, shell_quote};
use crate::math::{Image, Vec3};
use crate::pov::Material;
use crate::raycast::ViewBasis;
use crate::shade::{
    az_el_direction, BlinnPhong, Brdf, DirectionalLight, EnvError, EnvLight, EnvMap, Ggx, Lambert,
    Lighting, Phong,
};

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

/// The BRDF names for help, from [`BrdfKind`].
fn brdf_choices() -> Vec<Choice> {
    BrdfKind::ALL.map(|b| (b.name(), b.help())).to_vec()
}

fn light_frame_choices() -> Vec<Choice> {
    LightFrame::ALL.map(|f| (f.name(), None)).to_vec()
}

impl Options for ShadeSpec {
    /// In [`ShadeSpec::to_args`] order.
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value("--brdf", "BRDF", "Glyph BRDF.")
            .default("lambert")
            .choices(brdf_choices),
        OptionDef::value("--albedo", "RGB", "Diffuse albedo (R,G,B or one grey value).")
            .default("0.8"),
        OptionDef::value(
            "--specular",
            "KS",
            "Specular strength: POV-Ray `phong` / `specular` for phong / blinn-phong, F0 for ggx.",
        )
        .default("0.5")
        .signed(),
        OptionDef::value("--shininess", "N", "Specular exponent of phong / blinn-phong.")
            .default("40"),
        OptionDef::value("--roughness", "R", "GGX roughness (α = roughness²).").default("0.4"),
        OptionDef::value(
            "--light",
            "AZ,EL[,I]",
            "Directional light AZ,EL[,I] in degrees; repeatable. I (default 1) is the radiance of \
             a white Lambert surface facing it (E = π·I). Default: one light above-left of the camera.",
        )
        .repeated()
        .signed(),
        OptionDef::value(
            "--light-frame",
            "FRAME",
            "Whether --light directions are in world axes or relative to the camera \
             (camera: azimuth from the view direction towards the right, elevation towards up).",
        )
        .default("world")
        .choices(light_frame_choices),
        OptionDef::value(
            "--ambient",
            "RGB",
            "Ambient radiance (R,G,B or grey), multiplied by the surface colour.",
        )
        .default("0.03"),
        OptionDef::value(
            "--env",
            "none|cube|white|FILE",
            "Distant environment lighting the glyphs: none, cube (the thesis's six-coloured \
             test cube), white (uniform), or an equirectangular .hdr/.exr file.",
        )
        .default("none"),
        OptionDef::value("--env-intensity", "K", "Scale of the environment's radiance.")
            .default("1")
            .signed(),
        OptionDef::value(
            "--env-rotate",
            "DEG",
            "Rotation of the environment about +z, in degrees.",
        )
        .default("0")
        .signed(),
        OptionDef::value(
            "--background",
            "RGBA",
            "Background behind uncovered pixel fractions, linear R,G,B[,A].",
        )
        .default("0,0,0,1"),
        OptionDef::value(
            "--exposure",
            "STOPS",
            "Exposure in stops: the image's RGB is scaled by 2^X before writing.",
        )
        .default("0")
        .signed(),
        OptionDef::value(
            "--ao-strength",
            "S",
            "How much ambient occlusion darkens, 0…1 (1: fully; 0: as without \
             occlusion). A relight: the NDF's occlusion sums are shaded with it.",
        )
        .default("1"),
        OptionDef::flag(
            "--normalized",
            "Energy-normalised specular lobes instead of POV-Ray's classic ones.",
        ),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        let v = value;
        match name {
            "--brdf" => self.brdf = field(name, v, parse_brdf)?,
            "--albedo" => self.albedo = field(name, v, parse_rgb)?,
            "--specular" => self.specular = field(name, v, finite)?,
            "--shininess" => self.shininess = field(name, v, positive_f32)?,
            "--roughness" => self.roughness = field(name, v, positive_f32)?,
            "--light" => self.lights.push(field(name, v, parse_light)?),
            "--light-frame" => self.light_frame = field(name, v, parse_light_frame)?,
            "--ambient" => self.ambient = field(name, v, parse_rgb)?,
            "--env" => self.env = field(name, v, parse_env)?,
            "--env-intensity" => self.env_intensity = field(name, v, finite)?,
            "--env-rotate" => self.env_rotate = field(name, v, finite)?,
            "--background" => self.background = field(name, v, parse_rgba)?,
            "--exposure" => self.exposure = field(name, v, finite)?,
            "--ao-strength" => self.ao_strength = field(name, v, parse_ao_strength)?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    fn set_flag(&mut self, name: &str) -> bool {
        if name == "--normalized" {
            self.normalized = true;
        }
        name == "--normalized"
    }
}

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
            a.push("--normalized".into());
        }
        a
    }

    /// [`ShadeSpec::to_args`] as shell words.
    pub fn to_command_line(&self) -> String {
        let words: Vec<String> = self.to_args().iter().map(|w| shell_quote(w)).collect();
        words.join(" ")
    }

    /// Reads the shading options out of `args` ([`parse_words`]); returns
    /// the spec and the other words in order.
    pub fn parse_args<S: AsRef<str>>(args: &[S]) -> Result<(ShadeSpec, Vec<String>), SpecError> {
        parse_words(args)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ndf::MipChoice;
    use crate::spec::{mip_arg, parse_az_el, parse_mip, parse_vec3};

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
