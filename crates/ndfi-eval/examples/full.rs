//! The full evaluation into `docs/eval/` (or the folder given), as committed:
//! `cargo run --release -p ndfi-eval --example full [-- OUT_DIR [--quick]]`.

use std::path::PathBuf;
use std::time::Instant;

use ndfi_eval::{run_eval, EvalOptions};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let quick = args.iter().any(|a| a == "--quick");
    let out = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .map_or_else(|| PathBuf::from("docs/eval"), PathBuf::from);
    let start = Instant::now();
    let report = run_eval(
        &out,
        &EvalOptions {
            quick,
            seed: 1,
            progress: &|line| eprintln!("[{:7.1} s] {line}", start.elapsed().as_secs_f64()),
        },
    )?;
    for c in &report.claims {
        println!(
            "{:5} {:28} measured {:.4e} threshold {:.4e}  {}",
            if c.holds { "ok" } else { "FAIL" },
            c.id,
            c.measured,
            c.threshold,
            c.detail
        );
    }
    println!("total {:.1} s, wrote {}", report.seconds, out.display());
    if !report.all_hold() {
        std::process::exit(1);
    }
    Ok(())
}
