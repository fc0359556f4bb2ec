use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use ndfi::ndf::{convert, Dtype, Imposter, Repr};

use crate::common::choice_parser;
use crate::progress;

#[derive(clap::Args)]
pub struct Args {
    /// Imposter file to read (any representation).
    pub input: PathBuf,
    /// Imposter file to write.
    #[arg(short, long, value_name = "OUT.ndf")]
    pub output: PathBuf,
    /// Representation to write.
    #[arg(long, value_parser = choice_parser(&Repr::ALL, Repr::name, ndfi::spec::repr_help))]
    pub repr: Repr,
    /// Value type of a dense output (default: the input's). Dense f16 rounds
    /// the values; a sparse file always holds exact counts and f32 colour.
    #[arg(long, value_parser = choice_parser(&Dtype::ALL, Dtype::arg, |_| None))]
    pub dtype: Option<Dtype>,
}

pub fn run(args: Args) -> Result<()> {
    let start = Instant::now();
    let src = Imposter::open(&args.input)?;
    // Sparse files hold exact counts and f32 colour whatever the source.
    let dtype = args.dtype.unwrap_or(match args.repr {
        Repr::Sparse => Dtype::F32,
        Repr::Dense => src.info().params.dtype,
    });
    let views = (src.info().params.views as u64).pow(2);
    let pb = progress::bar(views, "convert");
    pb.set_message("views");
    convert(&src, &args.output, args.repr, dtype, &|done, _| {
        pb.set_position(done as u64)
    })
    .with_context(|| {
        format!(
            "converting {} to {}",
            args.input.display(),
            args.output.display()
        )
    })?;
    pb.finish_and_clear();
    let size = |p: &std::path::Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
    let (a, b) = (size(&args.input), size(&args.output));
    eprintln!(
        "{}: {} {} → {} {}, {:.1} MiB → {:.1} MiB ({:.2}×), {:.2} s",
        args.output.display(),
        if src.is_sparse() { "sparse" } else { "dense" },
        src.info().params.dtype.arg(),
        args.repr.name(),
        dtype.arg(),
        a as f64 / 1048576.0,
        b as f64 / 1048576.0,
        a as f64 / b.max(1) as f64,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
