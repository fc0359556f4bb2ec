//! The `ndfi` command-line tool: a thin layer over the `ndfi` facade. Every
//! failure passes through anyhow, prints one clear message and exits non-zero.

mod cmd;
mod common;
mod progress;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "ndfi",
    version,
    about = "Scale-consistent rendering of particle datasets with NDF imposters",
    long_about = "ndfi reads molecular-dynamics particle data (MMPLD, LAMMPS dump, XYZ, PDB, \
                  mmCIF, GRO, and XTC or DCD trajectories; gzip, bzip2, xz or zstd compressed), \
                  generates synthetic test datasets, and renders them consistently at every scale."
)]
struct Cli {
    /// Worker threads (default: all cores). Output is identical for any count.
    #[arg(long, global = true, value_name = "N")]
    threads: Option<usize>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Bake an NDF imposter: per-pixel, per-view normal distributions with a mip chain.
    Bake(cmd::bake::Args),
    /// Measure ndfi's performance figures: medians, spread, and the ratio to each target.
    Bench(ndfi_bench::Args),
    /// Compare two images: RMSE, PSNR, SSIM, FLIP, and a difference image.
    Compare(cmd::compare::Args),
    /// Rewrite an imposter in another representation (dense ↔ sparse) or value type.
    Convert(cmd::convert::Args),
    /// Run the main job on an embedded default dataset: generate, describe, write results.
    Demo(cmd::demo::Args),
    /// Tabulate an imposter's effective BRDF over light directions (one lookup per light).
    EffectiveBrdf(cmd::effective_brdf::Args),
    /// Run the thesis's experiments (E1–E7), the live NDF off the view grid (E8) and ambient occlusion (E9), and write a report with tables and montages.
    Eval(cmd::eval::Args),
    /// Write a POV-Ray 3.7 scene equivalent to `ndfi render` with the same options.
    ExportPov(cmd::export_pov::Args),
    /// Generate a synthetic dataset and write it as MMPLD.
    Gen(cmd::gen::Args),
    /// Describe a particle file: format, frames, lists, counts, bounds, radii, scale.
    Info(cmd::info::Args),
    /// Print (and draw) one pixel's normal histogram from an imposter.
    NdfDump(cmd::ndf_dump::Args),
    /// Serve the live view to a browser (locally or through an SSH tunnel), with a token.
    Serve(cmd::serve::Args),
    /// Shade an imposter (or effective-BRDF table) from any direction, at any size.
    Shade(cmd::shade::Args),
    /// Open the interactive viewer (the `ndfi-viewer` binary) on an imposter or a dataset.
    #[command(disable_help_flag = true)]
    View(cmd::view::Args),
    /// Ray-cast sphere glyphs: direct (1 spp) or supersampled ground truth.
    Render(Box<cmd::render::Args>),
}

fn main() -> std::process::ExitCode {
    // Rust ignores SIGPIPE, so printing to a closed pipe (`ndfi bench | head`)
    // would panic; the default action ends the process quietly, as any Unix
    // filter does. Files are written through their own handles, not stdout.
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread exists; setting a
    // signal's disposition to SIG_DFL has no other precondition.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if let Err(e) = rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
        {
            eprintln!("error: cannot start {n} threads: {e}");
            return std::process::ExitCode::from(2);
        }
    }
    let result = match cli.command {
        Command::Bake(a) => cmd::bake::run(a),
        Command::Bench(a) => ndfi_bench::run(a),
        Command::NdfDump(a) => cmd::ndf_dump::run(a),
        Command::Compare(a) => cmd::compare::run(a),
        Command::Convert(a) => cmd::convert::run(a),
        Command::Demo(a) => cmd::demo::run(a),
        Command::EffectiveBrdf(a) => cmd::effective_brdf::run(a),
        Command::Eval(a) => cmd::eval::run(a),
        Command::ExportPov(a) => cmd::export_pov::run(a),
        Command::Gen(a) => cmd::gen::run(a),
        Command::Info(a) => cmd::info::run(a),
        Command::Render(a) => cmd::render::run(*a),
        Command::Serve(a) => cmd::serve::run(a),
        Command::Shade(a) => cmd::shade::run(a),
        Command::View(a) => cmd::view::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.downcast_ref::<cmd::bake::Quiet>().is_some() => std::process::ExitCode::FAILURE,
        Err(e) => {
            eprintln!("error: {e:#}");
            let interrupted = matches!(
                e.downcast_ref::<ndfi::ndf::NdfError>(),
                Some(ndfi::ndf::NdfError::Interrupted)
            ) || e.downcast_ref::<progress::Interrupted>().is_some();
            if interrupted {
                std::process::ExitCode::from(progress::INTERRUPTED_EXIT)
            } else {
                std::process::ExitCode::FAILURE
            }
        }
    }
}
