//! `ndfi bake` in one process.

use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use ndfi::ndf::bake_interruptible;

use super::shared::{announce, report, Args};
use crate::common::ReadInput;
use crate::progress;

pub fn run(args: Args, stop: &'static AtomicBool) -> Result<()> {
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
