//! Options shared by every subcommand that reads particle data.

use std::path::Path;

use anyhow::Result;
use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use clap::Args;
use ndfi::color::{ColorBy, ColorSpec, Colormap, Legend};
use ndfi::math::Vec3;
use ndfi::particles::{BoundingSphere, ParticleSet, RadiusRule};
use ndfi::raycast::{Camera, ColorSource, ViewBasis};
use ndfi::spec::{
    finite, parse_az_el, parse_env, parse_fov, parse_light, parse_light_frame, parse_pan,
    parse_range, parse_rgba, parse_vec3, positive_f64, AzEl, BrdfKind, Env, InputSpec, Light,
    LightFrame, ShadeSpec, ViewSpec,
};
pub use ndfi::spec::{parse_rgb, positive_f32};

#[derive(Args, Clone, Debug, Default)]
pub struct InputArgs {
    /// Frame (MMPLD, GRO, XTC), timestep (LAMMPS, XYZ) or model (PDB,
    /// mmCIF) to read, 0-based.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub frame: usize,
    /// The atoms (elements, radii) of an XTC or DCD trajectory: a .gro, .pdb or
    /// .cif file of the same atoms in the same order.
    #[arg(long, value_name = "FILE")]
    pub topology: Option<std::path::PathBuf>,
    /// Give every particle this radius (overrides the file).
    #[arg(long, value_name = "R", value_parser = positive_f32)]
    pub radius: Option<f32>,
    /// Radii by atom type number or label, e.g. `1:1.43,2:0.7` or
    /// `C:1.7,O:1.52` (needs a file with types).
    #[arg(long, value_name = "T:R,...", value_parser = parse_type_radii)]
    pub radius_by_type: Option<TypeRadii>,
    /// What colours the particles: file, type, element, intensity, or the
    /// name of a per-particle column (`ndfi info FILE` lists them).
    #[arg(long, default_value = "file", value_name = "file|type|element|intensity|COLUMN", value_parser = ColorBy::parse, long_help = ColorBy::help_text())]
    pub color_by: ColorBy,
    /// Colour map of `--color-by intensity` and of a column.
    #[arg(long, default_value = "viridis", value_parser = choice_parser(&Colormap::ALL, Colormap::name, |_| None))]
    pub colormap: Colormap,
    /// Value range LO,HI of the colour map (default: the data's own).
    #[arg(long, value_name = "LO,HI", value_parser = parse_range, allow_hyphen_values = true)]
    pub range: Option<(f64, f64)>,
}

impl InputArgs {
    /// The options as the library's one definition.
    pub fn spec(&self) -> InputSpec {
        InputSpec {
            frame: Some(self.frame),
            radius: self.radius,
            radius_by_type: self.radius_by_type.clone().unwrap_or_default().0,
            topology: self.topology.clone(),
            color: ColorSpec {
                by: self.color_by.clone(),
                map: self.colormap,
                range: self.range,
            },
        }
    }

    /// Reads `path` with these options and colours it per `--color-by`;
    /// errors name the file and location. A colour map's range is printed
    /// (to stderr), so the user knows what the colours mean.
    pub fn read_with_legend(&self, path: &Path) -> Result<(ParticleSet, Option<Legend>)> {
        self.read_share_with_legend(path, None)
    }

    /// [`Self::read_with_legend`] of one process's share of the particles.
    pub fn read_share_with_legend(
        &self,
        path: &Path,
        share: Option<ndfi::particles::Share>,
    ) -> Result<(ParticleSet, Option<Legend>)> {
        let (set, legend) = self
            .spec()
            .read_share(path, share)
            .map_err(anyhow::Error::msg)?;
        if let Some(Legend::Ramp { title, map, lo, hi }) = &legend {
            // An automatic range is the values' own f32 extremes: print them
            // as f32, without the digits their widening to f64 shows.
            let (range, whose) = match self.range {
                Some(_) => (format!("{lo} .. {hi}"), "--range"),
                None => (
                    format!("{} .. {}", *lo as f32, *hi as f32),
                    "the data's range",
                ),
            };
            eprintln!(
                "{}: colour by {title}: {} over {range} ({whose})",
                path.display(),
                map.name(),
            );
        }
        Ok((set, legend))
    }

    /// [`Self::read_with_legend`] without the legend.
    pub fn read(&self, path: &Path) -> Result<ParticleSet> {
        Ok(self.read_with_legend(path)?.0)
    }

    /// [`Self::read_with_legend`] for commands that draw: an empty file is
    /// an error.
    pub fn read_nonempty_with_legend(&self, path: &Path) -> Result<(ParticleSet, Option<Legend>)> {
        let read = self.read_with_legend(path)?;
        if read.0.is_empty() {
            anyhow::bail!("{}: the file holds no particles", path.display());
        }
        Ok(read)
    }

    /// [`Self::read_nonempty_with_legend`] without the legend.
    pub fn read_nonempty(&self, path: &Path) -> Result<ParticleSet> {
        Ok(self.read_nonempty_with_legend(path)?.0)
    }
}

/// What `--legend` draws: `legend` when it was asked for and the colours it
/// describes are drawn; otherwise `None`, with a note on stderr saying why
/// (a missing legend is not an error: the image is still written).
pub fn legend_to_draw(asked: bool, legend: Option<Legend>, colors_drawn: bool) -> Option<Legend> {
    if !asked {
        return None;
    }
    match legend {
        Some(_) if !colors_drawn => {
            eprintln!("note: --legend: these colours are not drawn (--no-colors, or a method without particle colours), so there is no legend");
            None
        }
        None => {
            eprintln!("note: --legend: no legend for the file's own colours; --color-by type, element, intensity or a column gives one");
            None
        }
        l => l,
    }
}

/// `--radius-by-type` pairs (a newtype so clap takes the list as one value).
#[derive(Clone, Debug, Default)]
pub struct TypeRadii(pub Vec<(ndfi::particles::TypeKey, f32)>);

fn parse_type_radii(s: &str) -> Result<TypeRadii, String> {
    RadiusRule::parse_by_type(s).map(TypeRadii)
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
    #[arg(long, value_name = "DEG", value_parser = parse_fov)]
    pub perspective: Option<f64>,
    /// Perspective eye distance from the frame centre, in frame radii.
    #[arg(long, default_value_t = 3.0, value_parser = positive_f64)]
    pub distance: f64,
}

impl ViewArgs {
    /// The options as the library's one definition.
    pub fn spec(&self) -> ViewSpec {
        ViewSpec {
            view: self.view,
            dir: self.dir,
            up: self.up,
            zoom: self.zoom,
            pan: self.pan,
            perspective: self.perspective,
            distance: self.distance,
        }
    }

    pub fn basis(&self) -> ViewBasis {
        self.spec().basis()
    }

    /// The camera for `frame` at `width`×`height`.
    pub fn camera(&self, frame: BoundingSphere, width: u32, height: u32) -> Camera {
        self.spec().camera(frame, width, height)
    }
}

/// `--ao`'s value, `None` for off (an alias, so that clap takes the
/// parser's `Option` as the value rather than as an optional argument).
pub type AoChoice = Option<ndfi::raycast::AoMethod>;

/// Ambient occlusion (docs/design.md §4.10), for the commands that sample
/// particles (`render`, `bake`).
#[derive(Args, Clone, Debug)]
pub struct AoArgs {
    /// Ambient occlusion: off; rays (the reference: --ao-rays stratified
    /// cosine rays per sample, deterministic); or fast (each particle's
    /// visibility precomputed once from orthographic splats, then looked up
    /// per sample). It darkens the ambient and environment light of what is
    /// hidden, never the direct lights. Off by default: it changes what those
    /// terms mean, and rays cost N rays a sample.
    #[arg(long, value_name = "off|rays|fast", default_value = "off", value_parser = ndfi::spec::parse_ao)]
    pub ao: AoChoice,
    /// Rays per sample of --ao rays.
    #[arg(long, value_name = "N", default_value_t = ndfi::raycast::DEFAULT_AO_RAYS, value_parser = ndfi::spec::parse_ao_rays)]
    pub ao_rays: u32,
    /// Spheres farther than D (data units) along a ray do not occlude (default: unbounded).
    #[arg(long, value_name = "D", default_value = "inf", allow_hyphen_values = true, value_parser = ndfi::spec::parse_ao_distance)]
    pub ao_distance: f32,
}

impl AoArgs {
    /// The options as the library's one definition.
    pub fn spec(&self) -> ndfi::spec::AoSpec {
        ndfi::spec::AoSpec {
            method: self.ao,
            rays: self.ao_rays,
            distance: self.ao_distance,
        }
    }

    /// The checked parameters, `None` when off.
    pub fn params(&self) -> anyhow::Result<Option<ndfi::raycast::AoParams>> {
        self.spec().params().map_err(anyhow::Error::msg)
    }
}

/// BRDF, lights, environment, background and exposure.
#[derive(Args, Clone, Debug)]
pub struct ShadingArgs {
    /// Glyph BRDF.
    #[arg(long, value_parser = brdf_parser(), default_value = "lambert")]
    pub brdf: BrdfKind,
    /// Diffuse albedo (R,G,B or one grey value).
    #[arg(long, value_name = "RGB", value_parser = parse_rgb, default_value = "0.8")]
    pub albedo: [f32; 3],
    /// Specular strength: POV-Ray `phong` / `specular` for phong / blinn-phong, F0 for ggx.
    #[arg(long, value_name = "KS", value_parser = finite::<f32>, default_value_t = 0.5)]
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
    pub lights: Vec<Light>,
    /// Whether --light directions are in world axes or relative to the camera
    /// (camera: azimuth from the view direction towards the right, elevation towards up).
    #[arg(long, value_parser = light_frame_parser(), default_value = "world")]
    pub light_frame: LightFrame,
    /// Ambient radiance (R,G,B or grey), multiplied by the surface colour.
    #[arg(long, value_name = "RGB", value_parser = parse_rgb, default_value = "0.03")]
    pub ambient: [f32; 3],
    /// Distant environment lighting the glyphs: none, cube (the thesis's six-coloured
    /// test cube), white (uniform), or an equirectangular .hdr/.exr file.
    #[arg(long, value_name = "none|cube|white|FILE", value_parser = parse_env, default_value = "none")]
    pub env: Env,
    /// Scale of the environment's radiance.
    #[arg(long, value_parser = finite::<f32>, default_value_t = 1.0)]
    pub env_intensity: f32,
    /// Rotation of the environment about +z, in degrees.
    #[arg(long, value_parser = finite::<f64>, default_value_t = 0.0, allow_hyphen_values = true)]
    pub env_rotate: f64,
    /// Background behind uncovered pixel fractions, linear R,G,B[,A].
    #[arg(long, value_name = "RGBA", value_parser = parse_rgba, default_value = "0,0,0,1")]
    pub background: [f32; 4],
    /// Exposure in stops: the image's RGB is scaled by 2^X before writing.
    #[arg(long, value_parser = finite::<f32>, default_value_t = 0.0, allow_hyphen_values = true)]
    pub exposure: f32,
    /// How much ambient occlusion darkens, 0…1 (1: fully; 0: as without
    /// occlusion). A relight: the NDF's occlusion sums are shaded with it.
    #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = ndfi::spec::parse_ao_strength)]
    pub ao_strength: f32,
    /// Ignore per-particle colours from the file.
    #[arg(long)]
    pub no_colors: bool,
}

/// A parser for one of a library enum's values, by the names and help lines
/// the library defines, so the CLI never re-spells them.
pub fn choice_parser<T: Copy + Send + Sync + 'static>(
    all: &[T],
    name: fn(T) -> &'static str,
    help: fn(T) -> Option<&'static str>,
) -> impl TypedValueParser<Value = T> {
    let all = all.to_vec();
    let values: Vec<PossibleValue> = all
        .iter()
        .map(|&v| {
            let p = PossibleValue::new(name(v));
            match help(v) {
                Some(h) => p.help(h),
                None => p,
            }
        })
        .collect();
    PossibleValuesParser::new(values).map(move |s| {
        *all.iter()
            .find(|&&v| name(v) == s)
            .expect("the parser accepts only these names")
    })
}

/// `--brdf`'s names and help, from [`BrdfKind`].
fn brdf_parser() -> impl TypedValueParser<Value = BrdfKind> {
    choice_parser(&BrdfKind::ALL, BrdfKind::name, BrdfKind::help)
}

fn light_frame_parser() -> impl TypedValueParser<Value = LightFrame> {
    PossibleValuesParser::new(LightFrame::ALL.map(LightFrame::name))
        .try_map(|s| parse_light_frame(&s))
}

impl ShadingArgs {
    /// What the options mean (everything but `--no-colors`).
    pub fn spec(&self) -> ShadeSpec {
        ShadeSpec {
            brdf: self.brdf,
            albedo: self.albedo,
            specular: self.specular,
            shininess: self.shininess,
            roughness: self.roughness,
            normalized: self.normalized,
            lights: self.lights.clone(),
            light_frame: self.light_frame,
            ambient: self.ambient,
            env: self.env.clone(),
            env_intensity: self.env_intensity,
            env_rotate: self.env_rotate,
            background: self.background,
            exposure: self.exposure,
            ao_strength: self.ao_strength,
        }
    }

    pub fn colors<'a>(&self, set: &'a ParticleSet) -> ColorSource<'a> {
        ColorSource::of(set, !self.no_colors)
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Shade {
        #[command(flatten)]
        shading: ShadingArgs,
    }

    #[derive(Parser)]
    struct View {
        #[command(flatten)]
        view: ViewArgs,
        #[command(flatten)]
        input: InputArgs,
    }

    /// The CLI's view and input defaults are the library's (the Python
    /// package takes its defaults from there), and every option it sets
    /// means the same.
    #[test]
    fn clap_view_and_input_options_mean_what_the_specs_say() {
        let parse = |w: &[&str]| {
            View::try_parse_from(std::iter::once("view").chain(w.iter().copied())).unwrap()
        };
        let d = parse(&[]);
        assert_eq!(d.view.spec(), ViewSpec::default());
        assert_eq!(
            d.input.spec(),
            InputSpec {
                frame: Some(0),
                ..InputSpec::default()
            }
        );
        let words = [
            "--view=-12.5,80",
            "--up",
            "0,1,0",
            "--zoom",
            "2.5",
            "--pan=0.25,-0.5",
            "--perspective",
            "35",
            "--distance",
            "4",
            "--frame",
            "3",
            "--radius",
            "0.7",
            "--color-by",
            "intensity",
            "--colormap",
            "magma",
            "--range=-1,2",
            "--topology",
            "top.gro",
        ];
        let clap = parse(&words);
        let (mut view, mut input) = (ViewSpec::default(), InputSpec::default());
        let mut it = words.iter();
        while let Some(w) = it.next() {
            let (n, v) = match w.split_once('=') {
                Some((n, v)) => (n, v.to_string()),
                None => (*w, it.next().unwrap().to_string()),
            };
            assert!(view.set(n, &v).unwrap() || input.set(n, &v).unwrap(), "{n}");
        }
        assert_eq!(clap.view.spec(), view);
        assert_eq!(clap.input.spec(), input);
    }

    fn clap_spec(args: &[String]) -> ShadeSpec {
        let words = std::iter::once("shade".to_string()).chain(args.iter().cloned());
        Shade::try_parse_from(words).unwrap().shading.spec()
    }

    /// clap and `ShadeSpec::parse_args` agree on every option, defaults
    /// included, so a line the viewer prints means the same to `ndfi shade`.
    #[test]
    fn clap_options_mean_what_the_spec_prints() {
        assert_eq!(clap_spec(&[]), ShadeSpec::default());
        let words = [
            "--brdf=blinn-phong",
            "--normalized",
            "--albedo",
            "0.1,0.30000001,1e-45",
            "--specular",
            "0.7",
            "--shininess",
            "3.4028235e38",
            "--light=-179.99999999999997,-0.0,0.1",
            "--light",
            "90,45",
            "--light-frame",
            "camera",
            "--env",
            "sky map.hdr",
            "--env-rotate",
            "-33.333333333333336",
            "--background",
            "0.2,0.4,0.6,0.99999994",
            "--exposure",
            "-1.5",
        ];
        let (spec, rest) = ShadeSpec::parse_args(&words).unwrap();
        assert!(rest.is_empty());
        let back = clap_spec(&spec.to_args());
        assert_eq!(format!("{back:?}"), format!("{spec:?}"));
    }
}
