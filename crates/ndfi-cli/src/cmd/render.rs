use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndfi::color::{legend, Legend};
use ndfi::image::{read_image, write_image, BitDepth};
use ndfi::ndf::{LiveNdf, LiveParams, MipChoice};
use ndfi::particles::BoundingSphere;
use ndfi::raycast::{render_occluded, render_pyramid, ColorSource, Scene, SceneAo};
use ndfi::spec::{parse_blend, VolumeSpec};
use ndfi::volume::{BlendParams, TransferFunction, Volume};

use crate::common::{
    legend_to_draw, parse_rgb, positive_f32, AoArgs, InputArgs, ShadingArgs, ViewArgs,
};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Sphere glyphs, ray cast (1 spp: direct particle rendering; S×S: ground truth).
    Direct,
    /// Gaussian-splatted density volume, ray marched with gradient shading (thesis §3.1).
    Volume,
    /// Volume for small particles, crisp glyphs where particles cover enough pixels (§3.1.2).
    Blend,
    /// The live NDF of exactly this camera (the bake's samples, bins and mips), then shaded:
    /// --spp S×S samples binned into --bins B×B normal bins per pixel.
    Ndf,
}

/// The live NDF's binning (`--method ndf`).
#[derive(clap::Args, Clone, Debug)]
pub struct NdfArgs {
    /// B: B×B normal bins per pixel (--method ndf).
    #[arg(long, default_value_t = 8, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub bins: u32,
    /// Normal-bin mapping (--method ndf).
    #[arg(long, default_value = "equal-area", value_parser = super::bake::mapping_parser())]
    pub mapping: ndfi::math::NormalMapping,
}

/// Volume and blend parameters.
#[derive(clap::Args, Clone, Debug)]
pub struct VolumeArgs {
    /// Volume grid resolution along the longest box side (default: voxel ≈ mean particle radius, within --volume-max-mib).
    #[arg(long, value_name = "N")]
    pub volume_grid: Option<u32>,
    /// Memory budget of the volume and its mip levels, in MiB.
    #[arg(long, value_name = "MIB", default_value_t = 1024)]
    pub volume_max_mib: u64,
    /// Transfer function: density scale of the linear opacity ramp.
    #[arg(long, default_value_t = 1.0, value_parser = positive_f32)]
    pub tf_density_scale: f32,
    /// Transfer function: opacity scale (1 = the extinction of opaque spheres at that volume fraction).
    #[arg(long, default_value_t = 1.0, value_parser = positive_f32)]
    pub tf_opacity_scale: f32,
    /// Transfer function: albedo colour of the volume, linear R,G,B or grey.
    #[arg(long, value_name = "RGB", value_parser = parse_rgb, default_value = "1")]
    pub tf_color: [f32; 3],
    /// Blend thresholds VOLUME_PX,PARTICLE_PX: particle radius in pixels below which only
    /// the volume shows, and above which only the glyph shows.
    #[arg(long, value_name = "V,P", value_parser = parse_blend, default_value = "1,4")]
    pub blend_px: (f32, f32),
}

impl VolumeArgs {
    /// The options as the library's one definition.
    pub fn spec(&self) -> VolumeSpec {
        VolumeSpec {
            grid: self.volume_grid,
            max_mib: self.volume_max_mib,
            tf: TransferFunction {
                density_scale: self.tf_density_scale,
                opacity_scale: self.tf_opacity_scale,
                color: self.tf_color,
            },
            blend: BlendParams {
                volume_px: self.blend_px.0,
                particle_px: self.blend_px.1,
            },
        }
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed).
    pub data: PathBuf,
    /// Output image: .png (sRGB) or .exr (linear float).
    #[arg(short, long, value_name = "OUT.png|OUT.exr")]
    pub output: PathBuf,
    /// Output width (and height unless --height is given), in pixels.
    #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub res: u32,
    /// Output height in pixels (default: --res).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=65536))]
    pub height: Option<u32>,
    /// S: S×S stratified samples per pixel, box filtered. 1 is direct particle
    /// rendering (one sample at the pixel centre). Default 1, and 4 for --method ndf.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub spp: Option<u32>,
    /// Render 2^L times larger and halve by 2×2 boxes L times (thesis §3.2.2),
    /// writing every level as OUT-<width>.png beside OUT.
    #[arg(long, value_name = "L", default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=8))]
    pub pyramid: u32,
    /// 16-bit PNG instead of 8-bit.
    #[arg(long)]
    pub png16: bool,
    /// Rendering method.
    #[arg(long, value_enum, default_value_t = Method::Direct)]
    pub method: Method,
    /// Draw the colour legend in the bottom-right corner: the colour bar of
    /// --color-by intensity|COLUMN with its range, or a swatch per type or
    /// element. Without one (--color-by file, --no-colors, --method
    /// volume|blend) a note says so and the image is written without it.
    #[arg(long)]
    pub legend: bool,
    /// An image sequence: frames A through B (inclusive, 0-based) of a
    /// trajectory, each written as OUT.NNNNN.png (the frame number), all
    /// framed as frame A is, so that the camera holds still.
    #[arg(long, value_name = "A..B", value_parser = parse_frames, conflicts_with = "frame")]
    pub frames: Option<(usize, usize)>,
    #[command(flatten)]
    pub volume: VolumeArgs,
    #[command(flatten)]
    pub ndf: NdfArgs,
    #[command(flatten)]
    pub ao: AoArgs,
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

/// `A..B` with `A ≤ B`.
fn parse_frames(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once("..").ok_or("expected A..B, e.g. 0..99")?;
    let n = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{t}` is not a frame number"))
    };
    let (a, b) = (n(a)?, n(b)?);
    if a > b {
        return Err(format!("the first frame {a} is after the last {b}"));
    }
    Ok((a, b))
}

/// `out` with the frame number before its extension: `run.png` → `run.00042.png`.
fn frame_path(out: &std::path::Path, frame: usize) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = out
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    out.with_file_name(format!("{stem}.{frame:05}{ext}"))
}

pub fn run(mut args: Args) -> Result<()> {
    let Some((first, last)) = args.frames else {
        return render_frame(&args, None).map(|_| ());
    };
    let base = args.output.clone();
    let mut framing = None;
    for f in first..=last {
        args.input.frame = f;
        args.output = frame_path(&base, f);
        framing = Some(
            render_frame(&args, framing)
                .with_context(|| format!("frame {f} of {first}..{last}"))?,
        );
    }
    eprintln!(
        "{} frames written: {} … {}",
        last - first + 1,
        frame_path(&base, first).display(),
        frame_path(&base, last).display()
    );
    Ok(())
}

/// One image of `args`, framed by `framing` (else its own data's sphere);
/// returns the framing used.
fn render_frame(args: &Args, framing: Option<BoundingSphere>) -> Result<BoundingSphere> {
    let height = args.height.unwrap_or(args.res);
    let scale = 1u64 << args.pyramid;
    if (args.res as u64 * scale).max(height as u64 * scale) > 1 << 20 {
        bail!(
            "--pyramid {} makes the finest level too large",
            args.pyramid
        );
    }
    let (set, legend) = args.input.read_nonempty_with_legend(&args.data)?;
    // The volume and its blend are tinted by --tf-color, not the particles.
    let drawn = matches!(args.method, Method::Direct | Method::Ndf)
        && !matches!(args.shading.colors(&set), ColorSource::White);
    let ao_params = args.ao.params()?;
    // The key says how the picture was drawn: with occlusion, which one.
    let legend = legend_to_draw(args.legend, legend, drawn).map(|l| match &ao_params {
        Some(p) => l.with_note(&format!("AO {}", p.describe())),
        None => l,
    });
    let legend = legend.as_ref();
    let t0 = Instant::now();
    let scene = Scene::with_frame(&set, framing.unwrap_or_else(|| set.bounding_sphere()));
    let t_build = t0.elapsed();
    let cam = args.view.camera(scene.frame(), args.res, height);
    let spec = args.shading.spec();
    let glyph = spec.glyph();
    let brdf = glyph.brdf();
    let lighting = spec.lighting(cam.basis(), read_image)?;
    let colors = args.shading.colors(&set);
    if ao_params.is_some() && matches!(args.method, Method::Volume | Method::Blend) {
        bail!("--ao applies to --method direct and ndf (sphere glyphs)");
    }
    if ao_params.is_some_and(|p| p.method == ndfi::raycast::AoMethod::Fast) {
        // Seconds a million particles: say so before the wait.
        eprintln!(
            "ambient occlusion: precomputing the fast estimate for {} particles…",
            set.len()
        );
    }
    let t_ao = Instant::now();
    let ao = ao_params.map(|p| SceneAo::new(&scene, p));
    if let Some(a) = &ao {
        eprintln!(
            "ambient occlusion: {}{}",
            a.params().describe(),
            match a.fast() {
                Some(f) => format!(
                    "; precomputed for {} particles in {:.2} s ({:.1} MiB)",
                    f.len(),
                    t_ao.elapsed().as_secs_f64(),
                    f.memory_bytes() as f64 / 1048576.0
                ),
                None => String::new(),
            }
        );
    }
    let out = Output {
        depth: if args.png16 {
            BitDepth::Sixteen
        } else {
            BitDepth::Eight
        },
        legend,
    };
    match args.method {
        Method::Direct => {}
        Method::Ndf => {
            return run_ndf(args, &set, &scene, &cam, &spec, &lighting, ao.as_ref(), out)
                .map(|()| scene.frame())
        }
        Method::Volume | Method::Blend => {
            return run_volume(args, &set, &scene, &cam, brdf, &lighting, out)
                .map(|()| scene.frame())
        }
    }
    let spp = args.spp.unwrap_or(1);
    let t1 = Instant::now();
    let occlusion = ao.as_ref().map(|a| a.occlusion(&scene));
    let occlusion = occlusion.as_ref();
    let mut images = if args.pyramid == 0 {
        vec![render_occluded(
            &scene, &cam, spp, brdf, &lighting, colors, occlusion,
        )]
    } else {
        render_pyramid(
            &scene,
            &cam,
            spp,
            brdf,
            &lighting,
            colors,
            occlusion,
            args.pyramid,
        )
    };
    let t_render = t1.elapsed();
    for img in &mut images {
        spec.expose(img);
    }
    let (last, levels) = images.split_last_mut().expect("at least one level");
    for img in levels {
        let p = level_path(&args.output, img.width);
        out.write(&p, img)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    out.write(&args.output, last)?;
    let samples =
        (args.res as f64 * scale as f64) * (height as f64 * scale as f64) * (spp * spp) as f64;
    eprintln!(
        "{}: {}×{} from {} particles, {}×{} spp{}; scene built in {:.2} s, rendered in {:.2} s ({:.1} M samples/s)",
        args.output.display(),
        last.width,
        last.height,
        set.len(),
        spp,
        spp,
        if args.pyramid > 0 {
            format!(", pyramid from {}×{}", args.res as u64 * scale, height as u64 * scale)
        } else {
            String::new()
        },
        t_build.as_secs_f64(),
        t_render.as_secs_f64(),
        samples / t_render.as_secs_f64() / 1e6
    );
    Ok(scene.frame())
}

/// How images are written: the depth, and the legend drawn onto them.
#[derive(Clone, Copy)]
struct Output<'a> {
    depth: BitDepth,
    legend: Option<&'a Legend>,
}

impl Output<'_> {
    /// Draws the legend (after exposure, so its bar shows the map's own
    /// colours) and writes `img` to `path`.
    fn write(&self, path: &Path, img: &mut ndfi::math::Image) -> Result<()> {
        if let Some(l) = self.legend {
            legend::draw(img, l);
        }
        write_image(path, img, self.depth)?;
        Ok(())
    }
}

/// `out.png` → `out-1024.png` for a pyramid level of that width.
fn level_path(out: &Path, width: u32) -> PathBuf {
    let stem = out.file_stem().unwrap_or_default().to_string_lossy();
    let ext = out.extension().unwrap_or_default().to_string_lossy();
    out.with_file_name(format!("{stem}-{width}.{ext}"))
}

fn run_volume(
    args: &Args,
    set: &ndfi::particles::ParticleSet,
    scene: &Scene,
    cam: &ndfi::raycast::Camera,
    brdf: &dyn ndfi::shade::Brdf,
    lighting: &ndfi::shade::Lighting,
    out: Output,
) -> Result<()> {
    if args.pyramid > 0 || args.spp.is_some_and(|s| s > 1) {
        bail!("--pyramid and --spp apply to --method direct and ndf only");
    }
    let v = args.volume.spec();
    let t0 = Instant::now();
    let vol = Volume::build(set, &v.params())
        .with_context(|| format!("volume of {}", args.data.display()))?;
    let t_build = t0.elapsed();
    let t1 = Instant::now();
    let mut img = v.draw(
        &vol,
        scene,
        set,
        cam,
        brdf,
        lighting,
        args.method == Method::Blend,
    );
    args.shading.spec().expose(&mut img);
    out.write(&args.output, &mut img)?;
    let dims = vol.level(0).dims();
    eprintln!(
        "{}: {}×{} {:?} render; volume {}×{}×{} ({:.0} MiB, {} levels) built in {:.2} s, rendered in {:.2} s",
        args.output.display(),
        img.width,
        img.height,
        args.method,
        dims[0],
        dims[1],
        dims[2],
        vol.memory_bytes() as f64 / 1048576.0,
        vol.levels().len(),
        t_build.as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `--method ndf`: the live NDF of exactly `cam`, sampled once (every
/// stratum), then shaded at its own size. Sampling and shading are timed
/// apart: a relight would cost the shading alone.
#[allow(clippy::too_many_arguments)]
fn run_ndf(
    args: &Args,
    set: &ndfi::particles::ParticleSet,
    scene: &Scene,
    cam: &ndfi::raycast::Camera,
    spec: &ndfi::spec::ShadeSpec,
    lighting: &ndfi::shade::Lighting,
    ao: Option<&SceneAo>,
    out: Output,
) -> Result<()> {
    if args.pyramid > 0 {
        bail!("--pyramid applies to --method direct only (the live NDF has its own mips)");
    }
    let params = LiveParams {
        bins: args.ndf.bins,
        spp: args.spp.unwrap_or(LiveParams::default().spp),
        mapping: args.ndf.mapping,
    };
    // The particles' colours, as `--method direct` draws them, unless
    // --no-colors: per bin the summed albedo beside the count where they
    // vary, a tint where every particle has one colour.
    let t0 = Instant::now();
    let live = LiveNdf::of_scene(scene, cam, &params, &args.shading.colors(set), ao)?;
    let t_sample = t0.elapsed();
    let t1 = Instant::now();
    let glyph = spec.glyph();
    let mut img = live.shade(
        cam.width(),
        cam.height(),
        glyph.brdf(),
        lighting,
        MipChoice::Auto,
    );
    let t_shade = t1.elapsed();
    spec.expose(&mut img);
    out.write(&args.output, &mut img)?;
    let samples = cam.width() as f64 * cam.height() as f64 * (params.spp * params.spp) as f64;
    eprintln!(
        "{}: {}×{} live NDF from {} particles, {}×{} spp, {}×{} {} bins, {} levels ({:.1} MiB); \
         sampled in {:.3} s ({:.1} M samples/s), shaded in {:.3} s",
        args.output.display(),
        img.width,
        img.height,
        set.len(),
        params.spp,
        params.spp,
        params.bins,
        params.bins,
        params.mapping.name(),
        live.level_sizes().len(),
        live.memory_bytes() as f64 / 1048576.0,
        t_sample.as_secs_f64(),
        samples / t_sample.as_secs_f64() / 1e6,
        t_shade.as_secs_f64(),
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Vol {
        #[command(flatten)]
        volume: VolumeArgs,
    }

    /// clap's volume defaults and parses are the library's (the Python
    /// package takes them from there).
    #[test]
    fn clap_volume_options_mean_what_the_spec_says() {
        let parse = |w: &[&str]| Vol::try_parse_from(std::iter::once("v").chain(w.iter().copied()));
        assert_eq!(parse(&[]).unwrap().volume.spec(), VolumeSpec::default());
        let words = [
            ("--volume-grid", "96"),
            ("--volume-max-mib", "64"),
            ("--tf-density-scale", "2.5"),
            ("--tf-opacity-scale", "0.3"),
            ("--tf-color", "0.2,0.4,0.9"),
            ("--blend-px", "0.5,6"),
        ];
        let flat: Vec<&str> = words.iter().flat_map(|(n, v)| [*n, *v]).collect();
        let mut spec = VolumeSpec::default();
        for (n, v) in words {
            assert!(spec.set(n, v).unwrap(), "{n}");
        }
        assert_eq!(parse(&flat).unwrap().volume.spec(), spec);
        assert!(parse(&["--blend-px", "4,1"]).is_err());
        assert!(VolumeSpec::default().set("--blend-px", "4,1").is_err());
    }
}
