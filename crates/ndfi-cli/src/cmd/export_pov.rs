use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use ndfi::image::read_image;
use ndfi::pov::write_scene_path;
use ndfi::spec::Glyph;

use ndfi::spec::RenderSpec;
use ndfi_args::field_parser;

use crate::common::{InputArgs, ReadInput, ShadingArgs, ViewArgs};

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed).
    pub data: PathBuf,
    /// POV-Ray 3.7 scene to write.
    #[arg(short, long, value_name = "scene.pov")]
    pub output: PathBuf,
    /// Image width the scene's camera is set up for (render with +W/+H to match).
    #[arg(long, value_name = "W", default_value = "512",
          value_parser = field_parser::<RenderSpec, u32>("--res", |r| r.res))]
    pub res: u32,
    /// Image height (default: --res).
    #[arg(long, value_name = "H",
          value_parser = field_parser::<RenderSpec, u32>("--height", |r| r.height()))]
    pub height: Option<u32>,
    /// Ignore per-particle colours from the file.
    #[arg(long)]
    pub no_colors: bool,
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub view: ViewArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

pub fn run(args: Args) -> Result<()> {
    let set = args.input.read_nonempty(&args.data)?;
    let height = args.height.unwrap_or(args.res);
    // The framing sphere of docs/design.md §2, exactly what `ndfi render` frames by.
    let frame = set.bounding_sphere();
    let cam = args.view.camera(frame, args.res, height);
    let spec = args.shading.spec();
    let lighting = spec.lighting(cam.basis(), read_image)?;
    let Glyph::Material(material) = spec.glyph() else {
        bail!("POV-Ray export supports --brdf lambert, phong and blinn-phong");
    };
    write_scene_path(
        &args.output,
        &set,
        &cam,
        &material,
        &lighting,
        ndfi::raycast::ColorSource::of(&set, !args.no_colors),
    )
    .with_context(|| format!("exporting {}", args.output.display()))?;
    eprintln!(
        "{}: {} spheres; render with `povray +I{} +W{} +H{} +FN16 File_Gamma=sRGB -D` (an sRGB PNG that `ndfi compare` reads like its own)",
        args.output.display(),
        set.len(),
        args.output.display(),
        args.res,
        height
    );
    Ok(())
}
