use std::path::PathBuf;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndfi::image::{read_image, write_image, BitDepth};
use ndfi::ndf::{
    render_imposter, shade_effective, Channel, EffectiveBrdf, Imposter, MipChoice, ViewInterp,
};
use ndfi::spec::parse_mip;

use ndfi::color::{legend, Legend};

use crate::common::{choice_parser, legend_to_draw, ShadingArgs, ViewArgs};

/// `--interp`'s names and help, from [`ViewInterp`].
fn interp_parser() -> impl clap::builder::TypedValueParser<Value = ViewInterp> {
    choice_parser(&ViewInterp::ALL, ViewInterp::name, |i| Some(i.help()))
}

#[derive(clap::Args)]
pub struct Args {
    /// Imposter (.ndf) or effective-BRDF table (from `ndfi effective-brdf`).
    pub imposter: PathBuf,
    /// Output image: .png (sRGB) or .exr (linear float).
    #[arg(short, long, value_name = "OUT.png|OUT.exr")]
    pub output: PathBuf,
    /// Output size in pixels (any size: the mip level follows the footprint).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u32).range(1..=16384))]
    pub res: u32,
    /// Mip level: `auto` (from the footprint, blending two levels) or a level number.
    #[arg(long, default_value = "auto", value_parser = parse_mip)]
    pub mip: MipChoice,
    /// Directions between baked views.
    #[arg(long, default_value = "nearest", value_parser = interp_parser())]
    pub interp: ViewInterp,
    /// 16-bit PNG instead of 8-bit.
    #[arg(long)]
    pub png16: bool,
    /// Draw the colour legend the bake recorded (`ndfi bake --color-by
    /// type|element|intensity|COLUMN`) in the bottom-right corner. An
    /// imposter without one (no colour, or the file's own colours) gets a
    /// note and no legend.
    #[arg(long)]
    pub legend: bool,
    /// Ambient occlusion: auto (the file's, where it was baked with --ao),
    /// on (an error for a file without occlusion sums) or off (shade
    /// without them).
    #[arg(long, value_name = "auto|on|off", default_value = "auto", value_parser = ["auto", "on", "off"])]
    pub ao: String,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

pub fn run(args: Args) -> Result<()> {
    args.view.spec().whole_frame().map_err(anyhow::Error::msg)?;
    let basis = args.view.basis();
    let spec = args.shading.spec();
    let lighting = spec.lighting(&basis, read_image)?;
    let glyph = spec.glyph();
    let t0 = Instant::now();
    // The baked occlusion shaded, for the legend's note.
    let mut occluded = None;
    let (mut img, legend) = if let Some(eff) = EffectiveBrdf::try_open(&args.imposter)? {
        if lighting.env.is_some() {
            bail!("effective-BRDF tables hold directional lighting only: --env does not apply");
        }
        if args.ao == "on" {
            bail!("effective-BRDF tables hold no ambient occlusion: --ao on does not apply");
        }
        // Tables hold no colour, so no legend either.
        (shade_effective(&eff, basis.omega, &lighting), None)
    } else {
        let mut imp = Imposter::open(&args.imposter)?;
        match args.ao.as_str() {
            "on" if !imp.has(Channel::Occlusion) => bail!(
                "{}: --ao on, but the file holds no ambient occlusion (bake it with --ao rays|fast)",
                args.imposter.display()
            ),
            "off" => imp.set_occlusion(false),
            _ => {}
        }
        if let (true, Some(ao)) = (imp.shades_occlusion(), imp.info().params.ao) {
            eprintln!("ambient occlusion: {} (baked)", ao.describe());
            occluded = Some(ao);
        }
        let interp = args.interp;
        let img = render_imposter(
            &imp,
            basis.omega,
            args.res,
            glyph.brdf(),
            &lighting,
            args.mip,
            interp,
        );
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
    spec.expose(&mut img);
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
