mod camera_path;
mod sequence;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use ndfi::color::{legend, Legend};
use ndfi::image::{write_image, BitDepth};
use ndfi::math::Image;
use ndfi::particles::BoundingSphere;
use ndfi::raycast::{AoMethod, ColorSource};
use ndfi::spec::{InputSpec, RenderRequest, RenderSpec, RenderStats, VolumeSpec};

use crate::common::{legend_to_draw, AoArgs, InputArgs, Opts, ReadInput, ShadingArgs, ViewArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed).
    pub data: PathBuf,
    /// Output image: .png (sRGB) or .exr (linear float). With --frames or
    /// --orbit: numbered images OUT.NNNNN.png, or a movie: .gif (no other
    /// tool needed), .mp4 (H.264) or .webm (VP9) through ffmpeg on PATH.
    #[arg(short, long, value_name = "OUT.png|OUT.exr|OUT.gif|OUT.mp4|OUT.webm")]
    pub output: PathBuf,
    /// Render 2^L times larger and halve by 2×2 boxes L times (thesis §3.2.2),
    /// writing every level as OUT-<width>.png beside OUT.
    #[arg(long, value_name = "L", default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=8))]
    pub pyramid: u32,
    /// 16-bit PNG instead of 8-bit.
    #[arg(long)]
    pub png16: bool,
    /// Draw the colour legend in the bottom-right corner: the colour bar of
    /// --color-by intensity|COLUMN with its range, or a swatch per type or
    /// element. Without one (--color-by file, --no-colors, --method
    /// volume|blend) a note says so and the image is written without it.
    #[arg(long)]
    pub legend: bool,
    /// A sequence of frames A, A+STEP, … through B (inclusive, 0-based) of
    /// a trajectory: numbered images OUT.NNNNN.png (the frame number) or a
    /// movie (see -o), all framed as frame A is, so that the camera holds
    /// still (unless --reframe).
    #[arg(long, value_name = "A..B[:STEP]", value_parser = sequence::parse_frames, conflicts_with = "frame")]
    pub frames: Option<sequence::Frames>,
    /// A turntable: the camera turns by DEGREES about +z from --view, in N
    /// images of one frame (OUT.NNNNN.png numbered from 0, or a movie), or
    /// spread over --frames (then without N).
    #[arg(long, value_name = "DEGREES[:N]", allow_hyphen_values = true, value_parser = sequence::parse_orbit)]
    pub orbit: Option<sequence::Orbit>,
    /// Keyframes of the camera (view, zoom, pan) and of the frame, in a
    /// JSON file, interpolated smoothly into one image a 1/--fps second
    /// (docs/design.md §10 gives the format).
    #[arg(long, value_name = "FILE.json", conflicts_with_all = ["frames", "orbit"])]
    pub camera_path: Option<PathBuf>,
    /// With --frames: frame every image by its own data's bounding sphere
    /// (as `ndfi render --frame K` does) instead of frame A's.
    #[arg(long, requires = "frames")]
    pub reframe: bool,
    /// Frames a second of a movie.
    #[arg(long, default_value_t = 24.0, value_parser = fps)]
    pub fps: f64,
    /// Quality of an MP4 or WebM: ffmpeg's constant rate factor (lower is
    /// better and larger; default 20 for H.264, 32 for VP9).
    #[arg(long, value_name = "CRF", value_parser = clap::value_parser!(u32).range(0..=63))]
    pub crf: Option<u32>,
    #[command(flatten)]
    pub render: Opts<RenderSpec>,
    #[command(flatten)]
    pub volume: Opts<VolumeSpec>,
    #[command(flatten)]
    pub ao: AoArgs,
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

impl Args {
    /// The options as the library's one render request.
    fn request(&self) -> RenderRequest {
        RenderRequest {
            render: self.render.spec(),
            view: self.view.spec(),
            shade: self.shading.spec(),
            ao: self.ao.spec(),
            volume: self.volume.spec(),
        }
    }
}

/// `--fps`: a positive number up to 240.
fn fps(s: &str) -> Result<f64, String> {
    s.parse::<f64>()
        .ok()
        .filter(|v| *v > 0.0 && *v <= 240.0)
        .ok_or_else(|| format!("`{s}` is not a frame rate in (0, 240]"))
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
    if args.frames.is_some() || args.orbit.is_some() || args.camera_path.is_some() {
        return sequence::run(&mut args);
    }
    if sequence::Format::of(&args.output).is_movie() {
        anyhow::bail!(
            "{} is a movie: give --frames A..B or --orbit DEGREES:N (one image is .png or .exr)",
            args.output.display()
        );
    }
    let req = args.request();
    let input = args.input.spec();
    let drawn = draw(&args, &req, &input, &mut None, None, true)?;
    let out = Output {
        depth: if args.png16 {
            BitDepth::Sixteen
        } else {
            BitDepth::Eight
        },
        legend: drawn.legend.as_ref(),
    };
    let mut images = drawn.images;
    let (last, levels) = images.split_last_mut().expect("at least one level");
    for img in levels {
        let p = level_path(&args.output, img.width);
        out.write(&p, img)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    out.write(&args.output, last)?;
    eprintln!("{}: {}", args.output.display(), drawn.summary);
    Ok(())
}

/// One drawing of a render request: its images (the pyramid's levels, the
/// last the output), the legend to draw on them, the framing used, where
/// the time went, and the line that says so.
pub(super) struct Drawn {
    pub images: Vec<Image>,
    pub legend: Option<Legend>,
    pub frame: BoundingSphere,
    pub times: DrawTimes,
    pub summary: String,
}

/// Where one drawing's time went.
#[derive(Default)]
pub(super) struct DrawTimes {
    pub read: Duration,
    pub build: Duration,
    pub sample: Duration,
    pub shade: Duration,
}

/// Particles as read with `input`, kept for the next image of a sequence.
pub(super) struct Read {
    input: InputSpec,
    set: ndfi::particles::ParticleSet,
    legend: Option<Legend>,
}

/// `req` drawn over `input`'s particles (those `kept` when read with the
/// same options, else read and kept there), framed by `framing` (else their
/// own bounding sphere); `verbose` prints what the occlusion does.
pub(super) fn draw(
    args: &Args,
    req: &RenderRequest,
    input: &InputSpec,
    kept: &mut Option<Read>,
    framing: Option<BoundingSphere>,
    verbose: bool,
) -> Result<Drawn> {
    let r = &req.render;
    // Before reading: a mistake in the options costs no read of the file.
    let ao_params = req.check(args.pyramid)?;
    let t_read = Instant::now();
    let (set, legend) = match kept {
        // The same frame as the last image's (a turntable): not read again.
        Some(Read {
            input: i,
            set,
            legend,
        }) if i == input => (&*set, legend.clone()),
        _ => {
            let (set, legend) = input.read_nonempty_with_legend(&args.data)?;
            let r = kept.insert(Read {
                input: input.clone(),
                set,
                legend,
            });
            (&r.set, r.legend.clone())
        }
    };
    let read = t_read.elapsed();
    // The volume and its blend are tinted by --tf-color, not the particles.
    let drawn = r.method.draws_glyphs() && !matches!(r.colors(set), ColorSource::White);
    // The key says how the picture was drawn: with occlusion, which one.
    let legend = legend_to_draw(args.legend, legend, drawn).map(|l| match &ao_params {
        Some(p) => l.with_note(&format!("AO {}", p.describe())),
        None => l,
    });
    let mut prepared = req.prepare(set, framing, args.pyramid)?;
    if verbose && ao_params.is_some_and(|p| p.method == AoMethod::Fast) {
        // Seconds a million particles: say so before the wait.
        eprintln!(
            "ambient occlusion: precomputing the fast estimate for {} particles…",
            set.len()
        );
    }
    let t_ao = prepared.occlude();
    if let Some(a) = prepared.ao.as_ref().filter(|_| verbose) {
        eprintln!(
            "ambient occlusion: {}{}",
            a.params().describe(),
            match a.fast() {
                Some(f) => format!(
                    "; precomputed for {} particles in {:.2} s ({:.1} MiB)",
                    f.len(),
                    t_ao.as_secs_f64(),
                    f.memory_bytes() as f64 / 1048576.0
                ),
                None => String::new(),
            }
        );
    }
    let rendered = prepared
        .draw(req, set, args.pyramid)
        .with_context(|| format!("rendering {}", args.data.display()))?;
    let last = rendered.images.last().expect("at least one level");
    let (w, h) = (r.width() as f64, r.height() as f64);
    let n = set.len();
    let t_build = prepared.scene_build.as_secs_f64();
    let mut times = DrawTimes {
        read,
        build: prepared.scene_build,
        ..DrawTimes::default()
    };
    let summary = match rendered.stats {
        RenderStats::Direct { spp, render } => {
            times.sample = render;
            let scale = (1u64 << args.pyramid) as f64;
            let samples = (w * scale) * (h * scale) * (spp * spp) as f64;
            format!(
                "{}×{} from {n} particles, {spp}×{spp} spp{}; scene built in {t_build:.2} s, rendered in {:.2} s ({:.1} M samples/s)",
                last.width,
                last.height,
                if args.pyramid > 0 {
                    format!(", pyramid from {}×{}", w * scale, h * scale)
                } else {
                    String::new()
                },
                render.as_secs_f64(),
                samples / render.as_secs_f64() / 1e6
            )
        }
        RenderStats::Ndf {
            params,
            levels,
            memory_bytes,
            sample,
            shade,
        } => {
            (times.sample, times.shade) = (sample, shade);
            let samples = w * h * (params.spp * params.spp) as f64;
            format!(
                "{}×{} live NDF from {n} particles, {}×{} spp, {}×{} {} bins, {levels} levels ({:.1} MiB); \
                 sampled in {:.3} s ({:.1} M samples/s), shaded in {:.3} s",
                last.width,
                last.height,
                params.spp,
                params.spp,
                params.bins,
                params.bins,
                params.mapping.name(),
                memory_bytes as f64 / 1048576.0,
                sample.as_secs_f64(),
                samples / sample.as_secs_f64() / 1e6,
                shade.as_secs_f64(),
            )
        }
        RenderStats::Volume {
            dims,
            levels,
            memory_bytes,
            build,
            render,
        } => {
            times.sample = build + render;
            format!(
                "{}×{} {} render; volume {}×{}×{} ({:.0} MiB, {levels} levels) built in {:.2} s, rendered in {:.2} s",
                last.width,
                last.height,
                r.method.name(),
                dims[0],
                dims[1],
                dims[2],
                memory_bytes as f64 / 1048576.0,
                build.as_secs_f64(),
                render.as_secs_f64()
            )
        }
    };
    Ok(Drawn {
        frame: prepared.scene.frame(),
        images: rendered.images,
        legend,
        times,
        summary,
    })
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
