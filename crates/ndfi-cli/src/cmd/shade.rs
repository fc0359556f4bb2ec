use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndfi::image::{read_image, write_image, BitDepth};
use ndfi::ndf::{shade_effective, EffectiveBrdf, Imposter};
use ndfi::spec::{ImposterSpec, Toggle};

use ndfi::color::{legend, Legend};

use crate::common::{legend_to_draw, Opts, ShadingArgs, ViewArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Imposter (.ndf) or effective-BRDF table (from `ndfi effective-brdf`).
    pub imposter: PathBuf,
    /// Output image: .png (sRGB) or .exr (linear float).
    #[arg(short, long, value_name = "OUT.png|OUT.exr")]
    pub output: PathBuf,
    #[command(flatten)]
    pub imposter_opts: Opts<ImposterSpec>,
    /// 16-bit PNG instead of 8-bit.
    #[arg(long)]
    pub png16: bool,
    /// Draw the colour legend the bake recorded (`ndfi bake --color-by
    /// type|element|intensity|COLUMN`) in the bottom-right corner. An
    /// imposter without one (no colour, or the file's own colours) gets a
    /// note and no legend.
    #[arg(long)]
    pub legend: bool,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

pub fn run(args: Args) -> Result<()> {
    args.view.whole_frame()?;
    let basis = args.view.basis();
    let spec = args.shading.spec();
    let lighting = spec.lighting(&basis, read_image)?;
    let t0 = Instant::now();
    // The baked occlusion shaded, for the legend's note.
    let mut occluded = None;
    let (mut img, legend) = if let Some(eff) = EffectiveBrdf::try_open(&args.imposter)? {
        if lighting.env.is_some() {
            bail!("effective-BRDF tables hold directional lighting only: --env does not apply");
        }
        if args.imposter_opts.ao == Toggle::On {
            bail!("effective-BRDF tables hold no ambient occlusion: --ao on does not apply");
        }
        // Tables hold no colour, so no legend either.
        let mut img = shade_effective(&eff, basis.omega, &lighting);
        spec.expose(&mut img);
        (img, None)
    } else {
        let mut imp = Imposter::open(&args.imposter)?;
        args.imposter_opts.apply(&mut imp)?;
        if let (true, Some(ao)) = (imp.shades_occlusion(), imp.info().params.ao) {
            eprintln!("ambient occlusion: {} (baked)", ao.describe());
            occluded = Some(ao);
        }
        let img = args.imposter_opts.draw(&imp, basis.omega, &spec, &lighting);
        let params = &imp.info().params;
        let legend = match &params.color_legend {
            Some(m) if (params.color || params.tint != [1.0; 3]) && args.legend => {
                Some(Legend::from_metadata(m).map_err(|e| {
                    anyhow::anyhow!("{}: color_legend metadata: {e}", args.imposter.display())
                })?)
            }
            _ => None,
        };
        (img, legend)
    };
    let took = t0.elapsed();
    if let Some(l) = legend_to_draw(args.legend, legend, true) {
        let l = match occluded {
            Some(ao) => l.with_note(&format!("AO {}", ao.describe())),
            None => l,
        };
        legend::draw(&mut img, &l);
    }
    let depth = if args.png16 {
        BitDepth::Sixteen
    } else {
        BitDepth::Eight
    };
    write_image(&args.output, &img, depth)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: {}×{} shaded in {:.1} ms",
        args.output.display(),
        img.width,
        img.height,
        took.as_secs_f64() * 1e3
    );
    Ok(())
}
