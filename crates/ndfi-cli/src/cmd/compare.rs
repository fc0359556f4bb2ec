use std::path::PathBuf;

use anyhow::Result;
use ndfi::image::{read_image, write_image, BitDepth};
use ndfi::metrics::{compare, diff_image, Comparison, DiffKind};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiffName {
    /// FLIP error heat map (magma).
    Flip,
    /// |A − B| in linear RGB, scaled so the largest difference is white.
    Abs,
}

#[derive(clap::Args)]
pub struct Args {
    /// Reference image (.png or .exr).
    pub a: PathBuf,
    /// Test image of the same size.
    pub b: PathBuf,
    /// Write a difference image.
    #[arg(long, value_name = "OUT.png")]
    pub diff: Option<PathBuf>,
    /// Kind of difference image.
    #[arg(long, value_enum, default_value_t = DiffName::Flip)]
    pub diff_kind: DiffName,
    /// Print the numbers as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> Result<()> {
    let a = read_image(&args.a)?;
    let b = read_image(&args.b)?;
    let c = compare(&a, &b)
        .map_err(|e| anyhow::anyhow!("{} vs {}: {e}", args.a.display(), args.b.display()))?;
    if args.json {
        println!("{}", to_json(&c));
    } else {
        print!("{}", format_comparison(&c));
    }
    if let Some(out) = &args.diff {
        let kind = match args.diff_kind {
            DiffName::Flip => DiffKind::FlipMagma,
            DiffName::Abs => DiffKind::AbsLinear { scale: None },
        };
        write_image(out, &diff_image(&a, &b, kind)?, BitDepth::Eight)?;
        eprintln!("{}: difference image", out.display());
    }
    Ok(())
}

/// PSNR as text: identical images have no finite PSNR, and we say so.
pub fn psnr_text(psnr: f64) -> String {
    if psnr.is_infinite() {
        "inf (identical)".into()
    } else {
        format!("{psnr:.2} dB")
    }
}

pub fn format_comparison(c: &Comparison) -> String {
    format!(
        "RMSE (linear)   {:.6}\nmax |Δ| (lin.)  {:.6}\nPSNR (sRGB)     {}\nSSIM (sRGB)     {:.5}\nFLIP (mean)     {:.5}\n",
        c.rmse_linear,
        c.max_abs_linear,
        psnr_text(c.psnr_srgb),
        c.ssim_srgb,
        c.flip_mean
    )
}

pub fn to_json(c: &Comparison) -> String {
    let psnr = if c.psnr_srgb.is_finite() {
        format!("{}", c.psnr_srgb)
    } else {
        "null".into()
    };
    format!(
        "{{\"rmse_linear\":{},\"max_abs_linear\":{},\"psnr_srgb\":{psnr},\"ssim_srgb\":{},\"flip_mean\":{}}}",
        c.rmse_linear, c.max_abs_linear, c.ssim_srgb, c.flip_mean
    )
}
