use std::path::PathBuf;

use anyhow::Result;

#[derive(clap::Args)]
pub struct Args {
    /// Dataset kind.
    pub kind: String,
    /// Output file (.mmpld).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Approximate number of particles.
    #[arg(long)]
    pub n: Option<u64>,
    /// Seed of the generator: the same seed gives a bit-identical file.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(_args: Args) -> Result<()> {
    anyhow::bail!("gen: generators are being written")
}
