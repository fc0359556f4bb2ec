use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use ndfi::color::{legend, Legend};
use ndfi::image::{write_image, BitDepth};
use ndfi::particles::BoundingSphere;
use ndfi::raycast::{AoMethod, ColorSource};
use ndfi::spec::{RenderRequest, RenderSpec, RenderStats, VolumeSpec};

use crate::common::{legend_to_draw, AoArgs, InputArgs, Opts, ReadInput, ShadingArgs, ViewArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed).
    pub data: PathBuf,
    /// Output image: .png (sRGB) or .exr (linear float).
    #[arg(short, long, value_name = "OUT.png|OUT.exr")]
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
    /// An image sequence: frames A through B (inclusive, 0-based) of a
    /// trajectory, each written as OUT.NNNNN.png (the frame number), all
    /// framed as frame A is, so that the camera holds still.
    #[arg(long, value_name = "A..B", value_parser = parse_frames, conflicts_with = "frame")]
    pub frames: Option<(usize, usize)>,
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
        args.input.frame = Some(f);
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
    let req = args.request();
    let r = &req.render;
    // Before reading: a mistake in the options costs no read of the file.
    let ao_params = req.check(args.pyramid)?;
    let (set, legend) = args.input.read_nonempty_with_legend(&args.data)?;
    // The volume and its blend are tinted by --tf-color, not the particles.
    let drawn = r.method.draws_glyphs() && !matches!(r.colors(&set), ColorSource::White);
    // The key says how the picture was drawn: with occlusion, which one.
    let legend = legend_to_draw(args.legend, legend, drawn).map(|l| match &ao_params {
        Some(p) => l.with_note(&format!("AO {}", p.describe())),
        None => l,
    });
    let mut prepared = req.prepare(&set, framing, args.pyramid)?;
    if ao_params.is_some_and(|p| p.method == AoMethod::Fast) {
        // Seconds a million particles: say so before the wait.
        eprintln!(
            "ambient occlusion: precomputing the fast estimate for {} particles…",
            set.len()
        );
    }
    let t_ao = prepared.occlude();
    if let Some(a) = &prepared.ao {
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
        .draw(&req, &set, args.pyramid)
        .with_context(|| format!("rendering {}", args.data.display()))?;
    let out = Output {
        depth: if args.png16 {
            BitDepth::Sixteen
        } else {
            BitDepth::Eight
        },
        legend: legend.as_ref(),
    };
    let mut images = rendered.images;
    let (last, levels) = images.split_last_mut().expect("at least one level");
    for img in levels {
        let p = level_path(&args.output, img.width);
        out.write(&p, img)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    out.write(&args.output, last)?;
    let (w, h) = (r.width() as f64, r.height() as f64);
    let out_name = args.output.display();
    let n = set.len();
    let t_build = prepared.scene_build.as_secs_f64();
    match rendered.stats {
        RenderStats::Direct { spp, render } => {
            let scale = (1u64 << args.pyramid) as f64;
            let samples = (w * scale) * (h * scale) * (spp * spp) as f64;
            eprintln!(
                "{out_name}: {}×{} from {n} particles, {spp}×{spp} spp{}; scene built in {t_build:.2} s, rendered in {:.2} s ({:.1} M samples/s)",
                last.width,
                last.height,
                if args.pyramid > 0 {
                    format!(", pyramid from {}×{}", w * scale, h * scale)
                } else {
                    String::new()
                },
                render.as_secs_f64(),
                samples / render.as_secs_f64() / 1e6
            );
        }
        RenderStats::Ndf {
            params,
            levels,
            memory_bytes,
            sample,
            shade,
        } => {
            let samples = w * h * (params.spp * params.spp) as f64;
            eprintln!(
                "{out_name}: {}×{} live NDF from {n} particles, {}×{} spp, {}×{} {} bins, {levels} levels ({:.1} MiB); \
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
            );
        }
        RenderStats::Volume {
            dims,
            levels,
            memory_bytes,
            build,
            render,
        } => {
            eprintln!(
                "{out_name}: {}×{} {} render; volume {}×{}×{} ({:.0} MiB, {levels} levels) built in {:.2} s, rendered in {:.2} s",
                last.width,
                last.height,
                r.method.name(),
                dims[0],
                dims[1],
                dims[2],
                memory_bytes as f64 / 1048576.0,
                build.as_secs_f64(),
                render.as_secs_f64()
            );
        }
    }
    Ok(prepared.scene.frame())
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
