//! The one render path of particle data: `ndfi render`, Python's
//! `ndfi.render`, the viewer's direct image and any later front end draw
//! through [`draw`] (with the scene and lights they hold) or
//! [`RenderRequest::draw`] (from the options alone), so a method means the
//! same pixels wherever it is chosen.

use std::fmt;
use std::time::{Duration, Instant};

use super::bake::AoSpec;
use super::options::{field, Choice, OptionDef, Options, SpecError};
use super::parse::one_of;
use super::shade::{EnvSourceError, ShadeSpec};
use super::view::ViewSpec;
use super::volume::VolumeSpec;
use crate::image::ImageError;
use crate::math::{Image, NormalMapping};
use crate::ndf::{LiveNdf, LiveParams, MipChoice, NdfError};
use crate::particles::{BoundingSphere, ParticleSet};
use crate::raycast::{render_pyramid, AoParams, Camera, ColorSource, Scene, SceneAo};
use crate::shade::Lighting;
use crate::volume::{Volume, VolumeError};

/// What draws the image (`--method`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    Direct,
    Ndf,
    Volume,
    Blend,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::Direct, Method::Volume, Method::Blend, Method::Ndf];

    pub fn name(self) -> &'static str {
        match self {
            Method::Direct => "direct",
            Method::Ndf => "ndf",
            Method::Volume => "volume",
            Method::Blend => "blend",
        }
    }

    pub fn help(self) -> &'static str {
        match self {
            Method::Direct => {
                "Sphere glyphs, ray cast (1 spp: direct particle rendering; S×S: ground truth)."
            }
            Method::Volume => {
                "Gaussian-splatted density volume, ray marched with gradient shading (thesis §3.1)."
            }
            Method::Blend => {
                "Volume for small particles, crisp glyphs where particles cover enough pixels (§3.1.2)."
            }
            Method::Ndf => {
                "The live NDF of exactly this camera (the bake's samples, bins and mips), then \
                 shaded: --spp S×S samples binned into --bins B×B normal bins per pixel."
            }
        }
    }

    /// Whether it draws sphere glyphs (so particle colours and occlusion apply).
    pub fn draws_glyphs(self) -> bool {
        matches!(self, Method::Direct | Method::Ndf)
    }
}

fn method_choices() -> Vec<Choice> {
    Method::ALL.map(|m| (m.name(), Some(m.help()))).to_vec()
}

/// The options of a render that are not the view's, the shading's, the
/// input's, occlusion's or the volume's.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSpec {
    pub method: Method,
    /// Output width (and height unless `height`).
    pub res: u32,
    pub height: Option<u32>,
    /// `S×S` samples a pixel; `None`: 1, or the live NDF's default for `ndf`.
    pub spp: Option<u32>,
    /// The live NDF's `B×B` bins and their mapping (`--method ndf`).
    pub bins: u32,
    pub mapping: NormalMapping,
    /// Draw every particle white, whatever the file's colours.
    pub no_colors: bool,
}

impl Default for RenderSpec {
    fn default() -> Self {
        let live = LiveParams::default();
        RenderSpec {
            method: Method::Direct,
            res: 512,
            height: None,
            spp: None,
            bins: live.bins,
            mapping: live.mapping,
            no_colors: false,
        }
    }
}

/// Largest output side.
pub const MAX_RENDER_SIDE: u32 = 65536;
/// Largest `--spp` and `--bins`.
pub const MAX_SPP: u32 = 64;

/// A whole number in `1..=hi`.
fn count_in(hi: u32) -> impl Fn(&str) -> Result<u32, String> {
    move |v| match v.parse::<u32>() {
        Ok(n) if (1..=hi).contains(&n) => Ok(n),
        _ => Err(format!("not a whole number in 1..={hi}")),
    }
}

impl Options for RenderSpec {
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value("--method", "METHOD", "Rendering method.")
            .default("direct")
            .choices(method_choices),
        OptionDef::value(
            "--res",
            "W",
            "Output width (and height unless --height is given), in pixels.",
        )
        .default("512"),
        OptionDef::value("--height", "H", "Output height in pixels (default: --res)."),
        OptionDef::value(
            "--spp",
            "S",
            "S: S×S stratified samples per pixel, box filtered. 1 is direct particle rendering \
             (one sample at the pixel centre). Default 1, and 4 for --method ndf.",
        ),
        OptionDef::value("--bins", "B", "Live NDF: B×B normal bins per pixel.").default("8"),
        OptionDef::value("--mapping", "MAPPING", "Live NDF: normal-bin mapping.")
            .default("equal-area")
            .choices(|| {
                NormalMapping::ALL
                    .map(|m| (m.name(), Some(m.help())))
                    .to_vec()
            }),
        OptionDef::flag("--no-colors", "Ignore per-particle colours from the file."),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        let v = value;
        match name {
            "--method" => self.method = field(name, v, |s| one_of(&Method::ALL, Method::name, s))?,
            "--res" => self.res = field(name, v, count_in(MAX_RENDER_SIDE))?,
            "--height" => self.height = Some(field(name, v, count_in(MAX_RENDER_SIDE))?),
            "--spp" => self.spp = Some(field(name, v, count_in(MAX_SPP))?),
            "--bins" => self.bins = field(name, v, count_in(MAX_SPP))?,
            "--mapping" => self.mapping = field(name, v, super::bake::parse_mapping)?,
            _ => return Ok(false),
        }
        Ok(true)
    }

    fn set_flag(&mut self, name: &str) -> bool {
        if name == "--no-colors" {
            self.no_colors = true;
        }
        name == "--no-colors"
    }
}

impl RenderSpec {
    pub fn width(&self) -> u32 {
        self.res
    }

    pub fn height(&self) -> u32 {
        self.height.unwrap_or(self.res)
    }

    /// How the particles' colours reach the glyphs.
    pub fn colors<'a>(&self, set: &'a ParticleSet) -> ColorSource<'a> {
        ColorSource::of(set, !self.no_colors)
    }

    /// The live NDF's parameters of `--method ndf`.
    pub fn live_params(&self) -> LiveParams {
        LiveParams {
            bins: self.bins,
            spp: self.spp.unwrap_or(LiveParams::default().spp),
            mapping: self.mapping,
        }
    }

    /// Checks the options against each other: `pyramid` levels (2^L
    /// larger, halved L times) and occlusion apply to some methods only.
    pub fn check(&self, pyramid: u32, ao: &AoSpec) -> Result<(), SpecError> {
        let bad = |m: &str| Err(SpecError::Invalid(m.into()));
        let scale = 1u64 << pyramid.min(32);
        if pyramid > 8 || (self.width() as u64 * scale).max(self.height() as u64 * scale) > 1 << 20
        {
            return bad(&format!(
                "--pyramid {pyramid} makes the finest level too large"
            ));
        }
        match self.method {
            Method::Direct => {}
            Method::Ndf if pyramid > 0 => {
                return bad(
                    "--pyramid applies to --method direct only (the live NDF has its own mips)",
                )
            }
            Method::Ndf => {}
            Method::Volume | Method::Blend => {
                if pyramid > 0 || self.spp.is_some_and(|s| s > 1) {
                    return bad("--pyramid and --spp apply to --method direct and ndf only");
                }
                if ao.method.is_some() {
                    return bad("--ao applies to --method direct and ndf (sphere glyphs)");
                }
            }
        }
        Ok(())
    }
}

/// What a render measured, for the front ends that report it.
#[derive(Clone, Debug)]
pub enum RenderStats {
    Direct {
        spp: u32,
        render: Duration,
    },
    Ndf {
        params: LiveParams,
        levels: usize,
        memory_bytes: usize,
        sample: Duration,
        shade: Duration,
    },
    Volume {
        dims: [usize; 3],
        levels: usize,
        memory_bytes: u64,
        build: Duration,
        render: Duration,
    },
}

/// A render's images, exposed: one, or a pyramid's levels finest first.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub images: Vec<Image>,
    pub stats: RenderStats,
}

/// Why a render drew nothing.
#[derive(Debug)]
pub enum RenderError {
    /// Options that do not go together (the caller's).
    Spec(SpecError),
    /// The environment image.
    Env(EnvSourceError<ImageError>),
    /// The live NDF (its size, or its memory).
    Ndf(NdfError),
    /// The density volume.
    Volume(VolumeError),
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::Spec(e) => e.fmt(f),
            RenderError::Env(e) => write!(f, "--env {e}"),
            RenderError::Ndf(e) => e.fmt(f),
            RenderError::Volume(e) => write!(f, "volume: {e}"),
        }
    }
}

impl std::error::Error for RenderError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RenderError::Spec(_) => None,
            RenderError::Env(e) => e.source(),
            RenderError::Ndf(e) => e.source(),
            RenderError::Volume(e) => e.source(),
        }
    }
}

impl From<SpecError> for RenderError {
    fn from(e: SpecError) -> Self {
        RenderError::Spec(e)
    }
}

/// Draws `set` (in `scene`) through `cam` as `r` says, lit by `lighting`,
/// occluded by `ao` where given, exposed per `shade`: the one render path.
/// `pyramid` levels: render 2^L larger and halve by 2×2 boxes L times.
#[allow(clippy::too_many_arguments)]
pub fn draw(
    r: &RenderSpec,
    set: &ParticleSet,
    scene: &Scene,
    cam: &Camera,
    shade: &ShadeSpec,
    lighting: &Lighting,
    ao: Option<&SceneAo>,
    volume: &VolumeSpec,
    pyramid: u32,
) -> Result<Rendered, RenderError> {
    let glyph = shade.glyph();
    let brdf = glyph.brdf();
    let colors = r.colors(set);
    let t0 = Instant::now();
    let (mut images, stats) = match r.method {
        Method::Direct => {
            let spp = r.spp.unwrap_or(1);
            let occlusion = ao.map(|a| a.occlusion(scene));
            let occlusion = occlusion.as_ref();
            // Level 0 alone is the plain render.
            let images =
                render_pyramid(scene, cam, spp, brdf, lighting, colors, occlusion, pyramid);
            let render = t0.elapsed();
            (images, RenderStats::Direct { spp, render })
        }
        Method::Ndf => {
            let params = r.live_params();
            let live =
                LiveNdf::of_scene(scene, cam, &params, &colors, ao).map_err(RenderError::Ndf)?;
            let sample = t0.elapsed();
            let t1 = Instant::now();
            let img = live.shade(cam.width(), cam.height(), brdf, lighting, MipChoice::Auto);
            let stats = RenderStats::Ndf {
                params,
                levels: live.level_sizes().len(),
                memory_bytes: live.memory_bytes(),
                sample,
                shade: t1.elapsed(),
            };
            (vec![img], stats)
        }
        Method::Volume | Method::Blend => {
            let vol = Volume::build(set, &volume.params()).map_err(RenderError::Volume)?;
            let build = t0.elapsed();
            let t1 = Instant::now();
            let blend = r.method == Method::Blend;
            let img = volume.draw(&vol, scene, set, cam, brdf, lighting, blend);
            let stats = RenderStats::Volume {
                dims: vol.level(0).dims(),
                levels: vol.levels().len(),
                memory_bytes: vol.memory_bytes(),
                build,
                render: t1.elapsed(),
            };
            (vec![img], stats)
        }
    };
    for img in &mut images {
        shade.expose(img);
    }
    Ok(Rendered { images, stats })
}

/// Everything a render of particle data is asked for, as options.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderRequest {
    pub render: RenderSpec,
    pub view: ViewSpec,
    pub shade: ShadeSpec,
    pub ao: AoSpec,
    pub volume: VolumeSpec,
}

/// A render's scene, camera, lights and occlusion, built from a
/// [`RenderRequest`] (apart, so a front end can time and report each).
pub struct Prepared {
    pub scene: Scene,
    pub cam: Camera,
    pub lighting: Lighting,
    /// The occlusion asked for, checked; precomputed by [`Prepared::occlude`].
    pub ao_params: Option<AoParams>,
    pub ao: Option<SceneAo>,
    pub scene_build: Duration,
}

impl RenderRequest {
    /// Checks the options against each other ([`RenderSpec::check`]) and
    /// returns the occlusion's parameters: what a front end calls before it
    /// reads a large file, and [`Self::prepare`] calls again (microseconds)
    /// so that a request drawn alone is checked too.
    pub fn check(&self, pyramid: u32) -> Result<Option<AoParams>, SpecError> {
        self.render.check(pyramid, &self.ao)?;
        self.ao.params()
    }

    /// The scene of `set`, framed by `frame` (else its own bounding sphere),
    /// its camera and its lights (the environment image read with
    /// [`crate::image::read_image`]), after checking the options; no
    /// occlusion yet ([`Prepared::occlude`]).
    pub fn prepare(
        &self,
        set: &ParticleSet,
        frame: Option<BoundingSphere>,
        pyramid: u32,
    ) -> Result<Prepared, RenderError> {
        let ao_params = self.check(pyramid)?;
        let t0 = Instant::now();
        let scene = Scene::with_frame(set, frame.unwrap_or_else(|| set.bounding_sphere()));
        let scene_build = t0.elapsed();
        let cam = self
            .view
            .camera(scene.frame(), self.render.width(), self.render.height());
        let lighting = self
            .shade
            .lighting(cam.basis(), crate::image::read_image)
            .map_err(RenderError::Env)?;
        Ok(Prepared {
            scene,
            cam,
            lighting,
            ao_params,
            ao: None,
            scene_build,
        })
    }

    /// [`Self::prepare`], [`Prepared::occlude`] and [`Prepared::draw`].
    pub fn draw(
        &self,
        set: &ParticleSet,
        frame: Option<BoundingSphere>,
        pyramid: u32,
    ) -> Result<Rendered, RenderError> {
        let mut p = self.prepare(set, frame, pyramid)?;
        p.occlude();
        p.draw(self, set, pyramid)
    }
}

impl Prepared {
    /// Precomputes the occlusion asked for (seconds at millions of
    /// particles for the fast estimate); returns how long it took.
    pub fn occlude(&mut self) -> Duration {
        let t0 = Instant::now();
        self.ao = self.ao_params.map(|p| SceneAo::new(&self.scene, p));
        t0.elapsed()
    }

    /// Draws `set` as `req` says ([`draw`]).
    pub fn draw(
        &self,
        req: &RenderRequest,
        set: &ParticleSet,
        pyramid: u32,
    ) -> Result<Rendered, RenderError> {
        draw(
            &req.render,
            set,
            &self.scene,
            &self.cam,
            &req.shade,
            &self.lighting,
            self.ao.as_ref(),
            &req.volume,
            pyramid,
        )
    }
}
