//! `ndfi bake` as one job of many processes (`mpirun`, `srun`): rank 0
//! reports and writes; every rank reads what its split needs.

use std::sync::atomic::AtomicBool;

use anyhow::Result;
use ndfi::color::ColorBy;
use ndfi::ndf::NdfError;
use ndfi::particles::Share;
use ndfi::raycast::ColorSource;
use ndfi_mpi::job::{Job, JobSummary};
use ndfi_mpi::Split;

use super::shared::{announce, report, Args, Quiet};
use crate::common::ReadInput;
use crate::progress;
use crate::progress::INTERRUPTED_EXIT;

pub fn run(args: Args, stop: &'static AtomicBool) -> Result<()> {
    let job = Job::init().map_err(anyhow::Error::msg)?;
    let (rank, ranks) = (job.rank(), job.size());
    let split = args.split.unwrap_or(Split::Views);
    let share = (split == Split::Data).then_some(Share { rank, ranks });
    // Every rank sees the same arguments, so all refuse alike.
    if share.is_some() && args.input.color.by != ColorBy::File {
        return Err(told_once(
            &job,
            rank == 0,
            anyhow::anyhow!(
                "--split data takes the file's colours only (--color-by file): a palette legend \
                 or a colour map's automatic range would need every rank's particles"
            ),
        ));
    }
    let read = args
        .input
        .read_share_with_legend(&args.data, share)
        .map(|(set, legend)| {
            // A share may be empty (fewer particles than ranks); the whole may not.
            if share.is_none() && set.is_empty() {
                Err(anyhow::anyhow!(
                    "{}: the file holds no particles",
                    args.data.display()
                ))
            } else {
                Ok((set, legend))
            }
        })
        .and_then(|r| r);
    // Agreed before the file exists: the first failing rank says why.
    if let Some(first) = job.first_failure(read.is_err()) {
        // Told once, by the rank that failed first.
        let e = match read {
            Err(e) => e.context(format!("rank {rank} of {ranks}")),
            Ok(_) => anyhow::anyhow!("another rank failed"),
        };
        return Err(told_once(&job, first == rank, e));
    }
    let (set, legend) = read.expect("agreed ok");
    // The colours of the whole, as one process would see them.
    let uniform = match split {
        Split::Views => set.uniform_color(),
        Split::Data => job.uniform_color(&set),
    };
    let spec = args.spec();
    let colors = ColorSource::from_uniform(&set, uniform, !spec.no_colors);
    // Every rank validates the same parameters: rank 0 tells.
    let params = match spec.params(&colors, &args.data, legend.as_ref()) {
        Ok(p) if p.ao.is_some() => Err(anyhow::anyhow!(
            "--ao needs every particle in one process: a distributed bake cannot trace \
             occlusion across ranks yet (bake without --split or mpirun)"
        )),
        Ok(p) => p.validate().map(|()| p).map_err(anyhow::Error::from),
        Err(e) => Err(anyhow::Error::msg(e)),
    };
    let params = match params {
        Ok(p) => p,
        Err(e) => return Err(told_once(&job, rank == 0, e)),
    };
    let particles = match split {
        Split::Views => set.len() as u64,
        Split::Data => job.particles(&set),
    };
    let root = rank == 0;
    let pb = progress::bar(
        if root {
            (params.views as u64).pow(2)
        } else {
            0
        },
        "bake",
    );
    if root {
        announce(&params, particles);
        eprintln!(
            "  as {ranks} MPI processes, split by {}{}",
            split.name(),
            match split {
                Split::Views => String::new(),
                Split::Data => format!(" (this rank holds {} particles)", set.len()),
            }
        );
        pb.set_message("views");
    } else {
        pb.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    let result = job.bake(
        split,
        &set,
        &params,
        &args.output,
        &|done, _| pb.set_position(done as u64),
        stop,
    );
    match result {
        Ok(Some(summary)) => {
            pb.finish_and_clear();
            report(&summary.bake);
            report_job(&summary, split);
            Ok(())
        }
        Ok(None) => Ok(()),
        Err(e) => {
            let interrupted = matches!(e, NdfError::Interrupted);
            if !root && interrupted {
                // Rank 0 stops too (the stop is agreed on, or it hears of
                // it); it removes its partial file and then ends the job.
                job.wait_for_root();
            }
            pb.abandon();
            let e = anyhow::Error::new(e).context(format!(
                "baking {} (rank {rank} of {ranks})",
                args.output.display()
            ));
            eprintln!("error: {e:#}");
            // Rank 0 has removed its partial file: end every rank now, so
            // that none waits for a message that will not come.
            job.abort(if interrupted {
                INTERRUPTED_EXIT.into()
            } else {
                1
            })
        }
    }
}

/// Reports `e` from the `teller` rank only and fails every rank quietly.
/// Every rank waits until the teller has spoken: one that exited non-zero
/// first would make the launcher end the others, the teller among them,
/// before its message was out (seen under load as a job that said nothing).
fn told_once(job: &Job, teller: bool, e: anyhow::Error) -> anyhow::Error {
    if teller {
        eprintln!("error: {e:#}");
    }
    job.barrier();
    anyhow::Error::new(Quiet)
}

fn report_job(s: &JobSummary, split: Split) {
    let mib = |b: u64| b as f64 / 1048576.0;
    let rss: Vec<String> = s
        .peak_rss
        .iter()
        .map(|&b| format!("{:.0}", mib(b)))
        .collect();
    let sent: u64 = s.sent.iter().sum();
    eprintln!(
        "  {} ranks, split by {}: peak RSS per rank {} MiB; {:.1} MiB sent, {:.2} MiB a view",
        s.ranks,
        split.name(),
        rss.join(" / "),
        mib(sent),
        mib(sent) / s.bake.views.max(1) as f64
    );
}
