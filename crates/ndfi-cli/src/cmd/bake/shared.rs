//! What every bake shares: its arguments, its interrupt handling, and the
//! lines it starts and ends with.

use std::path::PathBuf;

use clap::builder::TypedValueParser;
use ndfi::ndf::{BakeParams, BakeSummary};
use ndfi::spec::BakeSpec;
use ndfi_mpi::Split;

use crate::common::{choice_parser, AoArgs, InputArgs, Opts};

#[derive(clap::Args)]
pub struct Args {
    /// Particle file (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or .dcd with --topology; gzip, bzip2, xz or zstd compressed).
    pub data: PathBuf,
    /// Imposter file to write (safetensors-compatible).
    #[arg(short, long, value_name = "OUT.ndf")]
    pub output: PathBuf,
    #[command(flatten)]
    pub bake: Opts<BakeSpec>,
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
pub fn launched_by_mpi() -> bool {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK", "PMI_RANK"]
        .iter()
        .any(|v| std::env::var_os(v).is_some())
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

impl Args {
    /// The options as the one definition every front end bakes with.
    pub fn spec(&self) -> BakeSpec {
        BakeSpec {
            ao: self.ao.spec(),
            ..self.bake.spec()
        }
    }
}

/// The line a bake starts with.
pub fn announce(params: &BakeParams, particles: u64) {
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
pub fn report(summary: &BakeSummary) {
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
