use std::path::PathBuf;

use anyhow::{bail, Result};
use ndfi_eval::{run_eval, EvalOptions};

#[derive(clap::Args)]
pub struct Args {
    /// Directory for REPORT.md, report.json, the CSV tables and the montages.
    #[arg(short, long, default_value = "ndfi-eval")]
    pub out: PathBuf,
    /// The small configuration (seconds instead of minutes), as CI runs it.
    #[arg(long)]
    pub quick: bool,
    /// Seed of the randomly generated datasets.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(args: Args) -> Result<()> {
    let report = run_eval(
        &args.out,
        &EvalOptions {
            quick: args.quick,
            seed: args.seed,
            progress: &|line| eprintln!("[eval] {line}"),
        },
    )?;
    println!(
        "headline claims ({} run, {:.1} s):",
        if report.quick { "quick" } else { "full" },
        report.seconds
    );
    for c in &report.claims {
        println!(
            "  [{}] {}: measured {}, threshold {}",
            if c.holds { "ok" } else { "FAILS" },
            c.statement,
            num(c.measured),
            num(c.threshold)
        );
    }
    println!("report: {}", args.out.join("REPORT.md").display());
    if !report.all_hold() {
        bail!(
            "a headline claim does not hold (see {})",
            args.out.join("REPORT.md").display()
        );
    }
    Ok(())
}

/// Four significant digits whatever the magnitude.
fn num(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e5) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}
