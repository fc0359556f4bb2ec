use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use ndfi::math::NormalMapping;
use ndfi::ndf::{bake_interruptible, BakeParams, BakeSummary, Dtype, Repr};
use ndfi::spec::BakeSpec;
use ndfi_mpi::Split;

use clap::builder::TypedValueParser;

use crate::common::{choice_parser, AoArgs, InputArgs};
use crate::progress;

/// `--mapping`'s names and help, from [`NormalMapping`].
pub(crate) fn mapping_parser() -> impl TypedValueParser<Value = NormalMapping> {
    choice_parser(&NormalMapping::ALL, NormalMapping::name, |m| Some(m.help()))
}

/// `--dtype`'s names, from [`Dtype`].
pub(crate) fn dtype_parser() -> impl TypedValueParser<Value = Dtype> {
    choice_parser(&Dtype::ALL, Dtype::arg, |_| None)
}

/// `--repr`'s names and help, from [`Repr`].
pub(crate) fn repr_parser() -> impl TypedValueParser<Value = Repr> {
    choice_parser(&Repr::ALL, Repr::name, |r| {
        Some(match r {
            Repr::Dense => {
                "every bin of every pixel in --dtype (numpy loads each level as one array)"
            }
            Repr::Sparse => {
                "only the non-zero bins, as exact integer counts in CSR form: lossless, \
                 shades to the same bits, typically 20-60× smaller than dense f32"
            }
        })
    })
}

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed).
    pub data: PathBuf,
    /// Imposter file to write (safetensors-compatible).
    #[arg(short, long, value_name = "OUT.ndf")]
    pub output: PathBuf,
    /// Imposter side W in pixels at mip level 0.
    #[arg(long, default_value_t = BakeSpec::default().res)]
    pub res: u32,
    /// V: V×V octahedral view directions over the sphere.
    #[arg(long, default_value_t = BakeSpec::default().views)]
    pub views: u32,
    /// B: B×B normal bins per pixel.
    #[arg(long, default_value_t = BakeSpec::default().bins)]
    pub bins: u32,
    /// S: S×S stratified samples per pixel.
    #[arg(long, default_value_t = BakeSpec::default().spp)]
    pub spp: u32,
    /// Normal-bin mapping (equal-area shades closer to the ground truth at B ≥ 8: docs/eval, E2).
    #[arg(long, default_value = BakeSpec::default().mapping.name(), value_parser = mapping_parser())]
    pub mapping: NormalMapping,
    /// Bake only the upper hemisphere of view directions (z ≥ 0).
    #[arg(long)]
    pub hemisphere: bool,
    /// How the file stores the histograms (docs/design.md §5).
    #[arg(long, default_value = BakeSpec::default().repr.name(), value_parser = repr_parser())]
    pub repr: Repr,
    /// Value type of a dense file's histograms, and of a sparse file's
    /// colour sums (sparse counts are exact integers).
    #[arg(long, default_value = BakeSpec::default().dtype.arg(), value_parser = dtype_parser())]
    pub dtype: Dtype,
    /// Bake no colour even if the particles differ in colour (by default such
    /// data gets per-bin albedo sums beside the counts, 4× the size; one
    /// colour for every particle is recorded as a tint, not baked per bin).
    #[arg(long)]
    pub no_colors: bool,
    /// Under mpirun or srun: how the processes divide the bake (needs an
    /// ndfi built with the `mpi` feature; README "Baking on a cluster").
    /// The file is byte-identical to a one-process bake either way.
    #[arg(long, value_parser = split_parser())]
    pub split: Option<Split>,
    #[command(flatten)]
    pub ao: AoArgs,
    #[command(flatten)]
    pub input: InputArgs,
}

/// `--split`'s names and help, from [`Split`].
fn split_parser() -> impl TypedValueParser<Value = Split> {
    choice_parser(&Split::ALL, Split::name, |s| Some(s.help()))
}

/// Whether this process was started by an MPI launcher (Open MPI, MPICH,
/// Intel MPI, or Slurm's PMI/PMIx): then a bake runs as one job of many
/// processes even without `--split`.
#[cfg(feature = "mpi")]
fn launched_by_mpi() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "PMI_RANK"]
        .iter()
        .any(|v| std::env::var_os(v).is_some())
}

/// Installs the handler whose first Ctrl-C (SIGINT, SIGTERM or SIGHUP) sets
/// the returned flag: the bake then stops before its next view and removes
/// its partial file. A second one ends the process at once (the partial
/// file, left then, reads as incomplete).
pub(crate) fn stop_on_interrupt() -> &'static AtomicBool {
    static STOP: AtomicBool = AtomicBool::new(false);
    let installed = ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::Relaxed) {
            std::process::exit(INTERRUPTED_EXIT.into());
        }
        eprintln!("\ninterrupted: stopping after the current view");
    });
    // Without a handler the default applies (the process ends, and the
    // partial file reads as incomplete): nothing is lost but tidiness.
    if let Err(e) = installed {
        eprintln!("warning: no Ctrl-C handler ({e}); an interrupted bake leaves its .partial file");
    }
    &STOP
}

/// An error another process of the same job has already reported: the
/// process fails without repeating it.
#[derive(Debug)]
pub struct Quiet;

impl std::fmt::Display for Quiet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("failed (reported by another process of the job)")
    }
}

impl std::error::Error for Quiet {}

/// The shell's convention for a process ended by SIGINT.
pub const INTERRUPTED_EXIT: u8 = 130;

pub fn run(args: Args) -> Result<()> {
    // Installed before any work, so that an early Ctrl-C is caught too.
    let stop = stop_on_interrupt();
    #[cfg(feature = "mpi")]
    if args.split.is_some() || launched_by_mpi() {
        return super::bake_mpi::run(args, stop);
    }
    if args.split.is_some() {
        anyhow::bail!(
            "--split needs an ndfi built with the `mpi` feature \
             (cargo install --path crates/ndfi-cli --features mpi; README \"Baking on a cluster\")"
        );
    }
    let (set, legend) = args.input.read_nonempty_with_legend(&args.data)?;
    let spec = args.spec();
    let params = spec
        .params(&spec.colors(&set), &args.data, legend.as_ref())
        .map_err(anyhow::Error::msg)?;
    announce(&params, set.len() as u64);
    let pb = progress::bar((params.views as u64).pow(2), "bake");
    pb.set_message("views");
    let summary = bake_interruptible(
        &set,
        &params,
        &args.output,
        &|done, _| pb.set_position(done as u64),
        stop,
    )
    .with_context(|| format!("baking {}", args.output.display()))?;
    pb.finish_and_clear();
    report(&summary);
    Ok(())
}

impl Args {
    /// The options as the one definition every front end bakes with.
    pub(crate) fn spec(&self) -> BakeSpec {
        BakeSpec {
            res: self.res,
            views: self.views,
            bins: self.bins,
            spp: self.spp,
            mapping: self.mapping,
            hemisphere: self.hemisphere,
            repr: self.repr,
            dtype: self.dtype,
            no_colors: self.no_colors,
            ao: self.ao.spec(),
        }
    }
}

/// The line a bake starts with.
pub(crate) fn announce(params: &BakeParams, particles: u64) {
    let views = (params.views as u64).pow(2);
    eprintln!(
        "baking {} particles: {views} views, {}² pixels, {}² bins, {}² samples/pixel; {} file (dense: {:.1} MiB), peak slice memory {:.1} MiB",
        particles,
        params.res,
        params.bins,
        params.spp,
        params.repr.name(),
        params.file_data_bytes().unwrap_or(0) as f64 / 1048576.0,
        params.peak_slice_bytes() as f64 / 1048576.0,
    );
    if let Some(ao) = &params.ao {
        eprintln!("ambient occlusion: {}", ao.describe());
    }
}

/// The line a finished bake ends with.
pub(crate) fn report(summary: &BakeSummary) {
    eprintln!(
        "{}: {} levels ({}…1), {:.1} MiB, {:.2} s, {:.1} M samples/s, {:.1}% of samples hit",
        summary.path.display(),
        summary.level_res.len(),
        summary.level_res[0],
        summary.file_bytes as f64 / 1048576.0,
        summary.seconds,
        summary.samples as f64 / summary.seconds / 1e6,
        100.0 * summary.hits as f64 / summary.samples.max(1) as f64
    );
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Parser)]
    struct Bake {
        #[command(flatten)]
        bake: Args,
    }

    /// clap's bake defaults and parses are `BakeSpec`'s, the one definition
    /// the viewer and the Python package bake with too.
    #[test]
    fn clap_bake_options_mean_what_the_spec_says() {
        let parse = |w: &[&str]| {
            let words = ["b", "data.mmpld", "-o", "x.ndf"];
            Bake::try_parse_from(words.iter().chain(w)).map(|b| b.bake.spec())
        };
        assert_eq!(parse(&[]).unwrap(), BakeSpec::default());
        let words = [
            ("--res", "64"),
            ("--views", "3"),
            ("--bins", "6"),
            ("--spp", "2"),
            ("--mapping", "disc"),
            ("--repr", "dense"),
            ("--dtype", "f16"),
        ];
        let mut want = BakeSpec::default();
        let mut argv = Vec::new();
        for (name, value) in words {
            assert_eq!(want.set(name, value), Ok(true));
            argv.extend([name, value]);
        }
        for flag in BakeSpec::FLAGS {
            assert!(want.set_flag(flag));
            argv.push(flag);
        }
        assert_eq!(parse(&argv).unwrap(), want);
        assert_ne!(want, BakeSpec::default());
    }
}
