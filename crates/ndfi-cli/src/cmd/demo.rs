//! `ndfi demo`: the main job end to end on an embedded default dataset —
//! generate, write and re-read it, describe it, bake an imposter, and show
//! direct rendering, the NDF imposter and the ground truth side by side with
//! their error figures.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use ndfi::image::{montage, write_image, BitDepth};
use ndfi::metrics::compare;
use ndfi::ndf::{
    bake, render_imposter, view_camera, BakeParams, Imposter, LiveNdf, LiveParams, MipChoice, Repr,
    ViewInterp,
};
use ndfi::particles::mmpld::{self, WriteOptions};
use ndfi::particles::synth::{SynthKind, NAMES};
use ndfi::particles::{read_path, ParticleSet, ReadOptions};
use ndfi::raycast::{render, ColorSource, Scene};
use ndfi::shade::az_el_direction;
use ndfi_eval::{glossy, key_lighting, macro_comparison, MacroSetup};

use crate::cmd::compare::psnr_text;
use crate::cmd::info::{describe, describe_imposter, scale_name};
use crate::progress;

#[derive(clap::Args)]
pub struct Args {
    /// Directory for the demo's outputs.
    #[arg(short, long, default_value = "ndfi-demo")]
    pub out: PathBuf,
    /// Synthetic dataset (see `ndfi gen --help`).
    #[arg(long, default_value = "sphere-vgroove")]
    pub kind: String,
    /// Approximate number of particles.
    #[arg(long, default_value_t = 400_000)]
    pub n: usize,
    /// Output side of the comparison images, in pixels.
    #[arg(long, default_value_t = 128, value_parser = clap::value_parser!(u32).range(16..=1024))]
    pub res: u32,
    /// Seed of the generator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(args: Args) -> Result<()> {
    if !NAMES.iter().any(|(n, _)| *n == args.kind) {
        bail!(
            "unknown dataset `{}`; choose one of: {}",
            args.kind,
            NAMES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
        );
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let t_all = Instant::now();
    let mut report = String::new();
    let step = |s: &str| eprintln!("[demo] {s}");

    // 1. Generate, write, read back: the file is what every later step uses.
    step(&format!(
        "generating `{}` with about {} particles",
        args.kind, args.n
    ));
    let generated = SynthKind::parse(&args.kind, args.n)?.generate(args.seed);
    let data = args.out.join("dataset.mmpld");
    mmpld::write(&data, &generated, &WriteOptions::default())?;
    let set = read_path(&data, &ReadOptions::default())?;
    let exact = set.x == generated.x
        && set.y == generated.y
        && set.z == generated.z
        && set.radii() == generated.radii();
    if !exact {
        bail!(
            "{}: the MMPLD round trip changed the particles",
            data.display()
        );
    }
    let description = describe(&data.display().to_string(), &set, args.res);
    print!("{description}");
    std::fs::write(args.out.join("info.txt"), &description)?;
    let _ = writeln!(
        report,
        "dataset: {} `{}` particles (seed {}), MMPLD round trip bit-exact",
        set.len(),
        args.kind,
        args.seed
    );

    // 2. An imposter of the dataset: 4×4 views over the sphere, in the
    // sparse form `ndfi bake` writes by default.
    let params = BakeParams {
        res: args.res,
        views: 4,
        repr: Repr::Sparse,
        source: "dataset.mmpld".into(),
        ..BakeParams::default()
    };
    let imp_path = args.out.join("dataset.ndf");
    step(&format!(
        "baking {} (W {}, V {}, B {}, S {})",
        imp_path.display(),
        params.res,
        params.views,
        params.bins,
        params.spp
    ));
    let pb = progress::bar((params.views as u64).pow(2), "bake");
    let summary = bake(&set, &params, &imp_path, &|d, _| pb.set_position(d as u64))?;
    pb.finish_and_clear();
    let imp_description = describe_imposter(&Imposter::open(&imp_path)?);
    std::fs::write(args.out.join("imposter.txt"), &imp_description)?;
    let _ = writeln!(
        report,
        "imposter: {} views × {}² px × {}² bins, {:.1} MiB sparse ({:.0}× smaller than the \
         {:.1} MiB of dense f32), baked in {:.2} s",
        summary.views,
        params.res,
        params.bins,
        summary.file_bytes as f64 / 1048576.0,
        params.file_data_bytes().unwrap_or(0) as f64 / summary.file_bytes.max(1) as f64,
        params.file_data_bytes().unwrap_or(0) as f64 / 1048576.0,
        summary.seconds
    );

    // 3. The side-by-side at macro scale: same samples, same framing.
    step("rendering direct 1-spp, NDF imposter and ground truth");
    let cmp = macro_comparison(
        &set,
        &MacroSetup {
            res: args.res,
            levels: 2,
            spp: 2,
            bins: 8,
            work_dir: args.out.clone(),
        },
    )?;
    let names = [
        ("direct.png", &cmp.direct),
        ("ndf.png", &cmp.ndf),
        ("ground_truth.png", &cmp.ground_truth),
    ];
    for (name, img) in names {
        write_image(&args.out.join(name), img, BitDepth::Eight)?;
    }
    let side = montage(
        &[vec![&cmp.direct, &cmp.ndf, &cmp.ground_truth]],
        4,
        [1.0, 1.0, 1.0, 1.0],
    );
    let montage_path = args.out.join("montage.png");
    write_image(&montage_path, &side, BitDepth::Eight)?;
    let ppp = cmp.particles_per_pixel;
    let _ = writeln!(
        report,
        "view ω = ({:.3}, {:.3}, {:.3}) at {}², {:.1} particles per pixel ({} scale); ground truth {} samples per pixel",
        cmp.omega.x,
        cmp.omega.y,
        cmp.omega.z,
        args.res,
        ppp,
        scale_name(ppp),
        cmp.truth_spp
    );
    let _ = writeln!(
        report,
        "montage.png, left to right: direct 1-spp | NDF imposter | ground truth"
    );
    let _ = writeln!(
        report,
        "{:<22} {:>10} {:>8} {:>8} {:>10}",
        "vs ground truth", "PSNR", "SSIM", "FLIP", "RMSE lin"
    );
    for (name, c) in [
        ("direct 1-spp", &cmp.direct_vs_truth),
        ("NDF imposter", &cmp.ndf_vs_truth),
    ] {
        metrics_line(&mut report, name, c);
    }
    off_grid(&args, &set, &imp_path, &mut report)?;
    let _ = writeln!(
        report,
        "total {:.1} s; outputs in {}",
        t_all.elapsed().as_secs_f64(),
        args.out.display()
    );
    print!("\n{report}");
    std::fs::write(args.out.join("results.txt"), &report)?;
    Ok(())
}

/// Between baked views: the viewer's opening direction (30°, 20°), which no
/// view of the demo's 4×4 grid holds. The baked imposter shows its nearest
/// view's geometry there; the live NDF of exactly that camera is compared
/// with the ground truth of its own samples (`off_grid.png`).
fn off_grid(args: &Args, set: &ParticleSet, imp_path: &Path, report: &mut String) -> Result<()> {
    let eprint_step = |s: &str| eprintln!("[demo] {s}");
    eprint_step("off the view grid: baked nearest, live NDF and ground truth at 30°, 20°");
    let imp = Imposter::open(imp_path)?;
    let p = &imp.info().params;
    let scene = Scene::new(set);
    let omega = az_el_direction(30.0, 20.0);
    let nearest_deg = imp
        .info()
        .view_grid()
        .directions()
        .iter()
        .map(|d| d.dot(omega).clamp(-1.0, 1.0).acos().to_degrees())
        .fold(f64::INFINITY, f64::min);
    let cam = view_camera(scene.frame(), omega, p.res);
    let (brdf, lighting) = (glossy(), key_lighting(omega, 50.0));
    let baked = render_imposter(
        &imp,
        omega,
        p.res,
        &brdf,
        &lighting,
        MipChoice::Auto,
        ViewInterp::Nearest,
    );
    let t0 = Instant::now();
    let live = LiveNdf::sample(
        &scene,
        &cam,
        &LiveParams {
            bins: p.bins,
            spp: p.spp,
            mapping: p.mapping,
        },
    );
    let t_sample = t0.elapsed();
    let live_img = live.shade(p.res, p.res, &brdf, &lighting, MipChoice::Auto);
    let truth = render(&scene, &cam, p.spp, &brdf, &lighting, ColorSource::White);
    for (name, img) in [
        ("off_grid_baked.png", &baked),
        ("off_grid_live.png", &live_img),
        ("off_grid_truth.png", &truth),
    ] {
        write_image(&args.out.join(name), img, BitDepth::Eight)?;
    }
    let side = montage(&[vec![&baked, &live_img, &truth]], 4, [1.0; 4]);
    write_image(&args.out.join("off_grid.png"), &side, BitDepth::Eight)?;
    let _ = writeln!(
        report,
        "off the view grid (30°, 20°: {nearest_deg:.1}° from the nearest baked view), {}², \
         against the ground truth of the same {}×{} samples; live NDF sampled in {:.3} s",
        p.res,
        p.spp,
        p.spp,
        t_sample.as_secs_f64()
    );
    let _ = writeln!(
        report,
        "off_grid.png, left to right: baked imposter (nearest view) | live NDF | ground truth"
    );
    for (name, img) in [("baked nearest", &baked), ("live NDF", &live_img)] {
        let c = compare(&truth, img)?;
        metrics_line(report, name, &c);
    }
    Ok(())
}

/// One row of the demo's metrics table.
fn metrics_line(report: &mut String, name: &str, c: &ndfi::metrics::Comparison) {
    let _ = writeln!(
        report,
        "{:<22} {:>10} {:>8.4} {:>8.4} {:>10.5}",
        name,
        psnr_text(c.psnr_srgb),
        c.ssim_srgb,
        c.flip_mean,
        c.rmse_linear
    );
}
