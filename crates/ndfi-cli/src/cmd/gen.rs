use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::builder::{PossibleValue, PossibleValuesParser};
use ndfi::particles::mmpld::{self, MmpldVersion, WriteOptions};
use ndfi::particles::synth::{SynthKind, NAMES};

#[derive(clap::Args)]
pub struct Args {
    /// Dataset kind.
    #[arg(value_parser = kinds())]
    pub kind: String,
    /// Output file (.mmpld).
    #[arg(short, long, value_name = "FILE.mmpld")]
    pub output: PathBuf,
    /// Approximate number of particles (the layouts round it).
    #[arg(long, default_value_t = 1_000_000)]
    pub n: usize,
    /// Seed of the generator: the same seed gives a bit-identical file.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// MMPLD version to write.
    #[arg(long = "mmpld-version", default_value = "1.3", value_parser = ["1.0", "1.3"])]
    pub version: String,
}

fn kinds() -> PossibleValuesParser {
    PossibleValuesParser::new(NAMES.iter().map(|(n, d)| PossibleValue::new(*n).help(*d)))
}

pub fn run(args: Args) -> Result<()> {
    let kind = SynthKind::parse(&args.kind, args.n)?;
    let t0 = Instant::now();
    let set = kind.generate(args.seed);
    let t_gen = t0.elapsed();
    let opts = WriteOptions {
        version: if args.version == "1.0" {
            MmpldVersion::V1_0
        } else {
            MmpldVersion::V1_3
        },
        ..Default::default()
    };
    let t1 = Instant::now();
    mmpld::write(&args.output, &set, &opts)
        .with_context(|| format!("writing {}", args.output.display()))?;
    eprintln!(
        "{}: {} particles of `{kind}` (seed {}) generated in {:.2} s, written in {:.2} s",
        args.output.display(),
        set.len(),
        args.seed,
        t_gen.as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    Ok(())
}
