use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use ndfi::ndf::{effective_brdf, Imposter};

use crate::common::ShadingArgs;

#[derive(clap::Args)]
pub struct Args {
    /// Imposter (.ndf) to tabulate.
    pub imposter: PathBuf,
    /// Effective-BRDF table to write (shade it with `ndfi shade`).
    #[arg(short, long, value_name = "EFF.ndf")]
    pub output: PathBuf,
    /// L: light directions on an L×L octahedral grid over the sphere.
    #[arg(long, default_value_t = 16)]
    pub light_res: u32,
    /// Imposter mip level to tabulate (0 is the finest).
    #[arg(long, default_value_t = 0)]
    pub level: usize,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

pub fn run(args: Args) -> Result<()> {
    let imp = Imposter::open(&args.imposter)?;
    // A tint multiplies the diffuse part alone, which a table has mixed
    // with the highlights: it cannot be applied afterwards either.
    let p = &imp.info().params;
    if p.color || p.tint != [1.0; 3] {
        anyhow::bail!(
            "{}: effective-BRDF tables hold no colour yet (this file has {}); bake with \
             --no-colors for one",
            args.imposter.display(),
            if p.color {
                "per-bin colour sums"
            } else {
                "a tint"
            }
        );
    }
    let glyph = args.shading.spec().glyph();
    let description = format!("{:?}", args.shading.brdf);
    let t0 = Instant::now();
    let eff = effective_brdf(
        &imp,
        glyph.brdf(),
        &description,
        args.light_res,
        args.level,
        &args.output,
    )
    .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: {}×{} pixels × {} views × {}² light directions, {:.1} MiB, {:.2} s",
        args.output.display(),
        eff.res,
        eff.res,
        eff.views.len(),
        args.light_res,
        eff.memory_bytes() as f64 / 1048576.0,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
