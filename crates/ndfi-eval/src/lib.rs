//! `ndfi eval`: the thesis's experiments (E1–E7), the live NDF off the
//! view grid (E8) and ambient occlusion (E9) as measured tables, CSV files
//! and PNG montages, with the headline claims checked as booleans.
//!
//! Everything goes through the `ndfi` facade only. Every comparison pairs
//! images rendered with the same framing (docs/design.md §2) and, where the
//! experiment isolates the imposter, the *same* sample positions: the NDF bake
//! and the ground truth both take `S×S` stratified samples of the level-0
//! pixels, and the ground truth of level `l` is `render_pyramid` (the same
//! samples box-filtered `l` times), so NDF-vs-ground-truth differences are
//! binning alone.
//!
//! Output of [`run_eval`] in `out_dir`: `REPORT.md`, `report.json` (the
//! returned [`EvalReport`]), one `eN_*.csv` per experiment and the montages
//! `eN_*.png`. Imposter files are baked into `out_dir/.work/` and removed at
//! the end.

#![forbid(unsafe_code)]

mod bench;
mod bins;
mod config;
mod error;
mod micro;
mod occlusion;
mod offgrid;
mod output;
mod radius;
mod scale;
mod temporal;

use std::path::Path;
use std::time::Instant;

use serde::Serialize;

pub use bench::{glossy, key_lighting, macro_comparison, MacroComparison, MacroSetup};
pub use error::{EvalError, Result};

use config::Config;
use output::Output;

/// How [`run_eval`] runs.
pub struct EvalOptions<'a> {
    /// The small configuration for CI (seconds instead of minutes).
    pub quick: bool,
    /// Seed of the randomly generated datasets (the slab); the spheres and the
    /// disc are regular layouts.
    pub seed: u64,
    /// Called with one line per step (experiment started, finished).
    pub progress: &'a dyn Fn(&str),
}

/// One headline claim: `measured` compared with `threshold` as the
/// statement says; `holds` is the verdict.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Claim {
    pub id: String,
    pub statement: String,
    pub measured: f64,
    pub threshold: f64,
    pub holds: bool,
    /// The numbers behind the verdict.
    pub detail: String,
}

/// Wall time of one experiment.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Timing {
    pub experiment: String,
    pub seconds: f64,
}

/// What [`run_eval`] measured: the claims and the timings. The full tables
/// are in the CSV files and `REPORT.md`.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EvalReport {
    pub quick: bool,
    pub seed: u64,
    pub claims: Vec<Claim>,
    pub timings: Vec<Timing>,
    pub seconds: f64,
    /// Files written, relative to the output folder.
    pub files: Vec<String>,
}

impl EvalReport {
    /// Whether every headline claim holds.
    pub fn all_hold(&self) -> bool {
        self.claims.iter().all(|c| c.holds)
    }

    pub fn claim(&self, id: &str) -> Option<&Claim> {
        self.claims.iter().find(|c| c.id == id)
    }
}

/// Claim identifiers, for callers that check one.
pub mod claims {
    pub const MACRO_NDF_BEATS_DIRECT: &str = "macro-ndf-beats-direct";
    pub const MIP_CONSISTENCY: &str = "mip-consistency";
    pub const BINS_MONOTONE: &str = "bins-monotone";
    pub const DIRECT_FLICKERS: &str = "direct-flickers";
    pub const NDF_STABLE: &str = "ndf-stable";
    pub const MICRO_GEOMETRY_REPRODUCED: &str = "micro-geometry-reproduced";
    pub const LIVE_BEATS_BAKED_OFF_GRID: &str = "live-beats-baked-off-grid";
    pub const LIVE_WITHIN_BINNING: &str = "live-within-binning";
    pub const AO_WITHIN_BINNING: &str = "ao-within-binning";
    pub const AO_FAST_CAPTURES_OCCLUSION: &str = "ao-fast-captures-occlusion";
}

/// Runs E1–E9 into `out_dir` (created if missing) and returns the claims.
/// Fails only on I/O (or if a building block refuses a parameter); a claim
/// that does not hold is reported, not an error.
pub fn run_eval(out_dir: &Path, opts: &EvalOptions) -> Result<EvalReport> {
    let start = Instant::now();
    let cfg = Config::new(opts.quick, opts.seed);
    let mut out = Output::create(out_dir)?;
    let mut claims = Vec::new();
    let mut timings = Vec::new();
    let mut sections = Vec::new();
    let mut timed = |name: &str, f: &mut dyn FnMut() -> Result<()>| -> Result<()> {
        (opts.progress)(&format!("{name} ..."));
        let t = Instant::now();
        f()?;
        let seconds = t.elapsed().as_secs_f64();
        (opts.progress)(&format!("{name} done in {seconds:.1} s"));
        timings.push(Timing {
            experiment: name.to_string(),
            seconds,
        });
        Ok(())
    };
    timed(
        "E1/E4/E7 scale sweep, mip consistency, lighting",
        &mut || {
            let r = scale::run(&cfg, &mut out)?;
            sections.extend(r.sections);
            claims.extend(r.claims);
            Ok(())
        },
    )?;
    timed("E2 bins", &mut || {
        let r = bins::run(&cfg, &mut out)?;
        sections.push(r.section);
        claims.push(r.claim);
        Ok(())
    })?;
    timed("E3 micro-geometry", &mut || {
        let r = micro::run(&cfg, &mut out)?;
        sections.push(r.section);
        claims.push(r.claim);
        Ok(())
    })?;
    timed("E5 temporal stability", &mut || {
        let r = temporal::run(&cfg, &mut out)?;
        sections.push(r.section);
        claims.extend(r.claims);
        Ok(())
    })?;
    timed("E6 radius sweep", &mut || {
        sections.push(radius::run(&cfg, &mut out)?);
        Ok(())
    })?;
    timed("E8 off the view grid", &mut || {
        let r = offgrid::run(&cfg, &mut out)?;
        sections.push(r.section);
        claims.extend(r.claims);
        Ok(())
    })?;
    timed("E9 ambient occlusion", &mut || {
        let r = occlusion::run(&cfg, &mut out)?;
        sections.push(r.section);
        claims.extend(r.claims);
        Ok(())
    })?;
    sections.sort_by(|a, b| a.0.cmp(&b.0));
    let seconds = start.elapsed().as_secs_f64();
    let report = EvalReport {
        quick: opts.quick,
        seed: opts.seed,
        claims,
        timings,
        seconds,
        files: Vec::new(),
    };
    let md = output::report_markdown(&cfg, &report, &sections);
    out.text("REPORT.md", &md)?;
    let mut report = report;
    out.finish()?;
    report.files = out.files().to_vec();
    report.files.push("report.json".into());
    let json = serde_json::to_string_pretty(&report).expect("plain numbers and strings");
    out.text("report.json", &json)?;
    Ok(report)
}
