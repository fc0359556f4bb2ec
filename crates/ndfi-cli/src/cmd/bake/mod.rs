//! `ndfi bake`: in one process ([`local`]) or as one job of many
//! ([`mpi`]), on the same arguments and reports ([`shared`]).

mod local;
#[cfg(feature = "mpi")]
mod mpi;
mod shared;

use anyhow::Result;

pub use shared::{Args, Quiet};

pub fn run(args: Args) -> Result<()> {
    // Installed before any work, so that an early Ctrl-C is caught too.
    let stop = crate::progress::stop_on_interrupt("view");
    #[cfg(feature = "mpi")]
    if args.split.is_some() || shared::launched_by_mpi() {
        return mpi::run(args, stop);
    }
    if args.split.is_some() {
        anyhow::bail!(
            "--split needs an ndfi built with the `mpi` feature \
             (cargo install --path crates/ndfi-cli --features mpi; README \"Baking on a cluster\")"
        );
    }
    local::run(args, stop)
}
