//! Options shared by every subcommand that reads particle data.

use std::path::Path;

use anyhow::Result;
use clap::Args;
use ndfi::image::read_image;
use ndfi::math::{Image, Vec3};
use ndfi::particles::{self, BoundingSphere, ParticleSet, RadiusRule, ReadOptions};
use ndfi::pov::Material;
use ndfi::raycast::{Camera, ColorSource, ViewBasis};
use ndfi::shade::{
    az_el_direction, BlinnPhong, Brdf, DirectionalLight, EnvLight, EnvMap, Ggx, Lambert, Lighting,
    Phong,
};

#[derive(Args, Clone, Debug, Default)]
pub struct InputArgs {
    /// Frame (MMPLD) or timestep (LAMMPS, XYZ) to read, 0-based.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub frame: usize,
    /// Give every particle this radius (overrides the file).
    #[arg(long, value_name = "R", value_parser = positive_f32)]
    pub radius: Option<f32>,
    /// Radii by atom type, e.g. `1:1.43,2:0.7` (needs a file with types).
    #[arg(long, value_name = "T:R,...", value_parser = parse_type_radii)]
    pub radius_by_type: Option<TypeRadii>,
}

impl InputArgs {
    pub fn read_options(&self) -> ReadOptions {
        ReadOptions {
            frame: self.frame,
            radius: RadiusRule {
                global: self.radius,
                by_type: self.radius_by_type.clone().unwrap_or_default().0,
            },
            ..Default::default()
        }
    }

    /// Reads `path` with these options; errors name the file and location.
    pub fn read(&self, path: &Path) -> Result<ParticleSet> {
        Ok(particles::read_path(path, &self.read_options())?)
    }
}

pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

/// `--radius-by-type` pairs (a newtype so clap takes the list as one value).
#[derive(Clone, Debug, Default)]
pub struct TypeRadii(pub Vec<(u32, f32)>);

fn parse_type_radii(s: &str) -> Result<TypeRadii, String> {
    RadiusRule::parse_by_type(s).map(TypeRadii)
}

/// Parses `a,b[,c…]` into between `min` and `max` finite numbers.
pub fn parse_list(s: &str, min: usize, max: usize) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| {
            p.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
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

/// A `--view AZ,EL` pair in degrees.
#[derive(Clone, Copy, Debug)]
pub struct AzEl(pub f64, pub f64);

pub fn parse_az_el(s: &str) -> Result<AzEl, String> {
    let v = parse_list(s, 2, 2)?;
    Ok(AzEl(v[0], v[1]))
}

pub fn parse_vec3(s: &str) -> Result<Vec3, String> {
    let v = parse_list(s, 3, 3)?;
    let d = Vec3::new(v[0], v[1], v[2]);
    if d.length() == 0.0 {
        return Err("the zero vector has no direction".into());
    }
    Ok(d)
}

/// `AZ,EL[,I]`: a directional light; `I` is the radiance a white Lambert
/// surface facing the light reflects (so `E = π·I`).
#[derive(Clone, Copy, Debug)]
pub struct LightSpec {
    pub az: f64,
    pub el: f64,
    pub intensity: f64,
}

pub fn parse_light(s: &str) -> Result<LightSpec, String> {
    let v = parse_list(s, 2, 3)?;
    let intensity = v.get(2).copied().unwrap_or(1.0);
    if intensity < 0.0 {
        return Err("light intensity must not be negative".into());
    }
    Ok(LightSpec {
        az: v[0],
        el: v[1],
        intensity,
    })
}

/// `R,G,B[,A]` in linear [0,1] (a single value means grey).
pub fn parse_rgba(s: &str) -> Result<[f32; 4], String> {
    let v = parse_list(s, 1, 4)?;
    let c = match v.len() {
        1 => [v[0], v[0], v[0], 1.0],
        3 => [v[0], v[1], v[2], 1.0],
        4 => [v[0], v[1], v[2], v[3]],
        _ => return Err("expected 1, 3 or 4 components".into()),
    };
    if c.iter().any(|x| *x < 0.0) || c[3] > 1.0 {
        return Err("components must be ≥ 0 (alpha ≤ 1)".into());
    }
    Ok(c.map(|x| x as f32))
}

pub fn parse_rgb(s: &str) -> Result<[f32; 3], String> {
    let c = parse_rgba(s)?;
    if s.split(',').count() == 4 {
        return Err("expected 1 or 3 components".into());
    }
    Ok([c[0], c[1], c[2]])
}

/// Where the camera looks from, and how it projects.
#[derive(Args, Clone, Debug)]
pub struct ViewArgs {
    /// View direction as azimuth,elevation in degrees (+z up; 0,0 looks from +x).
    #[arg(long, value_name = "AZ,EL", value_parser = parse_az_el, allow_hyphen_values = true, default_value = "30,20", conflicts_with = "dir")]
    pub view: AzEl,
    /// View direction as a vector from the scene towards the camera.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true)]
    pub dir: Option<Vec3>,
    /// Up hint; near the poles a stable fallback is used (+y, or +z when looking along y).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_vec3, allow_hyphen_values = true, default_value = "0,0,1")]
    pub up: Vec3,
    /// Magnification of the framed square (2 shows the central half).
    #[arg(long, default_value_t = 1.0, value_parser = positive_f64)]
    pub zoom: f64,
    /// Window centre offset in units of the frame radius, along right,up.
    #[arg(long, value_name = "U,V", value_parser = parse_pan, allow_hyphen_values = true)]
    pub pan: Option<[f64; 2]>,
    /// Perspective camera with this vertical field of view in degrees (default: orthographic).
    #[arg(long, value_name = "DEG", value_parser = fov)]
    pub perspective: Option<f64>,
    /// Perspective eye distance from the frame centre, in frame radii.
    #[arg(long, default_value_t = 3.0, value_parser = positive_f64)]
    pub distance: f64,
}

fn parse_pan(s: &str) -> Result<[f64; 2], String> {
    let v = parse_list(s, 2, 2)?;
    Ok([v[0], v[1]])
}

fn fov(s: &str) -> Result<f64, String> {
    let v = positive_f64(s)?;
    if v >= 180.0 {
        return Err("field of view must be below 180 degrees".into());
    }
    Ok(v)
}

pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

impl ViewArgs {
    pub fn basis(&self) -> ViewBasis {
        let omega = self
            .dir
            .unwrap_or_else(|| az_el_direction(self.view.0, self.view.1));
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
}

/// The glyph BRDF names.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum BrdfName {
    Lambert,
    Phong,
    BlinnPhong,
    /// Trowbridge–Reitz microfacets (Smith G, Schlick F): --roughness, F0 = --specular.
    Ggx,
}

/// A glyph BRDF: a POV-Ray-expressible material, or GGX.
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

/// BRDF, lights, environment, background and exposure.
#[derive(Args, Clone, Debug)]
pub struct ShadingArgs {
    /// Glyph BRDF.
    #[arg(long, value_enum, default_value_t = BrdfName::Lambert)]
    pub brdf: BrdfName,
    /// Diffuse albedo (R,G,B or one grey value).
    #[arg(long, value_name = "RGB", value_parser = parse_rgb, default_value = "0.8")]
    pub albedo: [f32; 3],
    /// Specular strength: POV-Ray `phong` / `specular` for phong / blinn-phong, F0 for ggx.
    #[arg(long, value_name = "KS", default_value_t = 0.5)]
    pub specular: f32,
    /// Specular exponent of phong / blinn-phong.
    #[arg(long, default_value_t = 40.0, value_parser = positive_f32)]
    pub shininess: f32,
    /// GGX roughness (α = roughness²).
    #[arg(long, default_value_t = 0.4, value_parser = positive_f32)]
    pub roughness: f32,
    /// Energy-normalised specular lobes instead of POV-Ray's classic ones.
    #[arg(long)]
    pub normalized: bool,
    /// Directional light AZ,EL[,I] in degrees; repeatable. I (default 1) is the radiance of
    /// a white Lambert surface facing it (E = π·I). Default: one light above-left of the camera.
    #[arg(long = "light", value_name = "AZ,EL[,I]", value_parser = parse_light, allow_hyphen_values = true)]
    pub lights: Vec<LightSpec>,
    /// Whether --light directions are in world axes or relative to the camera
    /// (camera: azimuth from the view direction towards the right, elevation towards up).
    #[arg(long, value_enum, default_value_t = LightFrame::World)]
    pub light_frame: LightFrame,
    /// Ambient radiance (R,G,B or grey), multiplied by the surface colour.
    #[arg(long, value_name = "RGB", value_parser = parse_rgb, default_value = "0.03")]
    pub ambient: [f32; 3],
    /// Distant environment lighting the glyphs: none, cube (the thesis's six-coloured
    /// test cube), white (uniform), or an equirectangular .hdr/.exr file.
    #[arg(long, value_name = "none|cube|white|FILE", default_value = "none")]
    pub env: String,
    /// Scale of the environment's radiance.
    #[arg(long, default_value_t = 1.0)]
    pub env_intensity: f32,
    /// Rotation of the environment about +z, in degrees.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub env_rotate: f64,
    /// Background behind uncovered pixel fractions, linear R,G,B[,A].
    #[arg(long, value_name = "RGBA", value_parser = parse_rgba, default_value = "0,0,0,1")]
    pub background: [f32; 4],
    /// Exposure in stops: the image's RGB is scaled by 2^X before writing.
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f32,
    /// Ignore per-particle colours from the file.
    #[arg(long)]
    pub no_colors: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum LightFrame {
    World,
    Camera,
}

impl ShadingArgs {
    /// The glyph BRDF every renderer shades with.
    pub fn glyph(&self) -> Glyph {
        let ks = [self.specular; 3];
        let (kd, s) = (self.albedo, self.shininess);
        let m: Material = match (self.brdf, self.normalized) {
            (BrdfName::Ggx, _) => return Glyph::Ggx(Ggx::new(kd, ks, self.roughness)),
            (BrdfName::Lambert, _) => Lambert { albedo: kd }.into(),
            (BrdfName::Phong, false) => Phong::povray(kd, ks, s).into(),
            (BrdfName::Phong, true) => Phong::normalized(kd, ks, s).into(),
            (BrdfName::BlinnPhong, false) => BlinnPhong::povray(kd, ks, s).into(),
            (BrdfName::BlinnPhong, true) => BlinnPhong::normalized(kd, ks, s).into(),
        };
        Glyph::Material(m)
    }

    /// Lights (world space), ambient, environment and background for a view
    /// with `basis`. Without `--light`, one key light above-left of the camera.
    pub fn lighting(&self, basis: &ViewBasis) -> anyhow::Result<Lighting> {
        let e = |i: f64| [(std::f64::consts::PI * i) as f32; 3];
        let lights = if self.lights.is_empty() {
            let dir = (basis.omega + basis.up * 0.6 - basis.right * 0.4).normalize();
            vec![DirectionalLight {
                dir,
                intensity: e(1.0),
            }]
        } else {
            self.lights
                .iter()
                .map(|l| match self.light_frame {
                    LightFrame::World => DirectionalLight::from_az_el(l.az, l.el, e(l.intensity)),
                    LightFrame::Camera => {
                        let d = az_el_direction(l.az, l.el);
                        // Camera frame: x towards the viewer, y right, z up.
                        let dir =
                            (basis.omega * d.x + basis.right * d.y + basis.up * d.z).normalize();
                        DirectionalLight {
                            dir,
                            intensity: e(l.intensity),
                        }
                    }
                })
                .collect()
        };
        let lighting = Lighting::new(lights, self.ambient, self.background);
        Ok(match self.env_light()? {
            Some(env) => lighting.with_env(env),
            None => lighting,
        })
    }

    fn env_light(&self) -> anyhow::Result<Option<EnvLight>> {
        let map = match self.env.as_str() {
            "none" => return Ok(None),
            "cube" => EnvMap::Cube,
            "white" => EnvMap::Uniform([1.0; 3]),
            file => {
                let path = Path::new(file);
                let img = read_image(path)?;
                EnvMap::equirect(img).map_err(|e| anyhow::anyhow!("{file}: {e}"))?
            }
        };
        Ok(Some(EnvLight::new(
            map,
            self.env_intensity,
            self.env_rotate,
        )))
    }

    /// Applies `--exposure` to an image about to be written.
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

    pub fn colors<'a>(&self, set: &'a ParticleSet) -> ColorSource<'a> {
        if self.no_colors || (set.color.is_none() && set.lists.iter().all(|l| l.color.is_none())) {
            ColorSource::White
        } else {
            ColorSource::Particles(set)
        }
    }
}
