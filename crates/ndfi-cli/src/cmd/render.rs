use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndfi::image::{write_image, BitDepth};
use ndfi::raycast::{render, render_pyramid, Scene};

use crate::common::{InputArgs, ShadingArgs, ViewArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz; .gz allowed).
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
    /// rendering (one sample at the pixel centre).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    pub spp: u32,
    /// Render 2^L times larger and halve by 2×2 boxes L times (thesis §3.2.2),
    /// writing every level as OUT-<width>.png beside OUT.
    #[arg(long, value_name = "L", default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=8))]
    pub pyramid: u32,
    /// 16-bit PNG instead of 8-bit.
    #[arg(long)]
    pub png16: bool,
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

pub fn run(args: Args) -> Result<()> {
    let height = args.height.unwrap_or(args.res);
    let scale = 1u64 << args.pyramid;
    if (args.res as u64 * scale).max(height as u64 * scale) > 1 << 20 {
        bail!(
            "--pyramid {} makes the finest level too large",
            args.pyramid
        );
    }
    let set = args.input.read(&args.data)?;
    if set.is_empty() {
        bail!("{}: the file holds no particles", args.data.display());
    }
    let t0 = Instant::now();
    let scene = Scene::new(&set);
    let t_build = t0.elapsed();
    let cam = args.view.camera(scene.frame(), args.res, height);
    let brdf = args.shading.brdf();
    let lighting = args.shading.lighting(cam.basis());
    let colors = args.shading.colors(&set);
    let depth = if args.png16 {
        BitDepth::Sixteen
    } else {
        BitDepth::Eight
    };
    let t1 = Instant::now();
    let images = if args.pyramid == 0 {
        vec![render(
            &scene,
            &cam,
            args.spp,
            brdf.as_ref(),
            &lighting,
            colors,
        )]
    } else {
        render_pyramid(
            &scene,
            &cam,
            args.spp,
            brdf.as_ref(),
            &lighting,
            colors,
            args.pyramid,
        )
    };
    let t_render = t1.elapsed();
    let (last, levels) = images.split_last().expect("at least one level");
    for img in levels {
        let p = level_path(&args.output, img.width);
        write_image(&p, img, depth).with_context(|| format!("writing {}", p.display()))?;
    }
    write_image(&args.output, last, depth)?;
    let samples = (args.res as f64 * scale as f64)
        * (height as f64 * scale as f64)
        * (args.spp * args.spp) as f64;
    eprintln!(
        "{}: {}×{} from {} particles, {}×{} spp{}; scene built in {:.2} s, rendered in {:.2} s ({:.1} M samples/s)",
        args.output.display(),
        last.width,
        last.height,
        set.len(),
        args.spp,
        args.spp,
        if args.pyramid > 0 {
            format!(", pyramid from {}×{}", args.res as u64 * scale, height as u64 * scale)
        } else {
            String::new()
        },
        t_build.as_secs_f64(),
        t_render.as_secs_f64(),
        samples / t_render.as_secs_f64() / 1e6
    );
    Ok(())
}

/// `out.png` → `out-1024.png` for a pyramid level of that width.
fn level_path(out: &Path, width: u32) -> PathBuf {
    let stem = out.file_stem().unwrap_or_default().to_string_lossy();
    let ext = out.extension().unwrap_or_default().to_string_lossy();
    out.with_file_name(format!("{stem}-{width}.{ext}"))
}
