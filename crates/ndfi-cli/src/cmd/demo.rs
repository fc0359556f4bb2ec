use std::path::PathBuf;

use anyhow::Result;

#[derive(clap::Args)]
pub struct Args {
    /// Directory for the demo's outputs.
    #[arg(short, long, default_value = "ndfi-demo")]
    pub out: PathBuf,
}

pub fn run(_args: Args) -> Result<()> {
    anyhow::bail!("demo: being written")
}
