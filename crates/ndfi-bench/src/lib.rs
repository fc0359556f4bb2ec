//! `ndfi bench`: every performance figure that has a target, as medians of
//! repeated runs with their spread and the ratio to its target,
//! printed as text or as Markdown tables for BENCHMARKS.md.
//!
//! The `ndfi` binary parses [`Args`] as its `bench` subcommand and calls
//! [`run`]. The whole-process figures (`live-process`, `povray`, `ovito`,
//! `ovito-ao`) start the running executable again as `ndfi render` and
//! `ndfi export-pov`, so [`run`] is meant to be called from the `ndfi` binary. The report's `git:` line is the
//! commit this crate was built from, recorded by its build script.

mod ao;
mod color;
mod compact;
mod data;
mod external;
mod io;
mod live;
mod render;
mod report;

use anyhow::Result;

use report::{print_machine, Section};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    /// MMPLD read from the page cache.
    Read,
    /// LAMMPS dump, extended XYZ, PDB, mmCIF and GRO parse.
    Text,
    /// Compressed input against its decompressor alone, and an XTC frame of 1M atoms.
    Formats,
    /// 48M-particle slab generation time and peak RSS.
    Gen,
    /// Ray casting: BVH build, rays/s ortho and perspective.
    Raycast,
    /// NDF bake throughput and its scaling with W, S, V.
    Bake,
    /// The 48M slab baked at W 256, V 8, B 8, S 4 (slow).
    SlabBake,
    /// NDF shading fps, bandwidth, and ratio to ground truth.
    Shade,
    /// The live NDF of one camera: first image, converged, relight, at 1M.
    Live,
    /// The live NDF of the 48M slab (slow).
    LiveSlab,
    /// `ndfi render --method ndf` against the ground truth, whole processes, by colouring.
    LiveProcess,
    /// Colour through the NDF: bake time and file size with colour, shading fps.
    Color,
    /// Volume splatting and ray marching.
    Volume,
    /// Image metrics on two 1024² images.
    Compare,
    /// Compact imposter forms side by side: bytes, shading PSNR, encode time (slow).
    Compact,
    /// ndfi ground truth vs POV-Ray, whole processes (external).
    Povray,
    /// ndfi ground truth vs OVITO's Tachyon, whole processes (external).
    Ovito,
    /// Ambient occlusion: fast precompute, its error, live NDF and bake with it.
    Ao,
    /// The occluded ground truth vs OVITO's Tachyon with AO, whole processes (external).
    OvitoAo,
    /// Every figure, the slow and external ones included.
    All,
}

impl Which {
    /// What a bare `ndfi bench` runs: `gen` first, so its peak RSS is not
    /// raised by earlier figures even where VmHWM cannot be reset.
    const DEFAULT: [Which; 11] = [
        Which::Gen,
        Which::Read,
        Which::Text,
        Which::Formats,
        Which::Raycast,
        Which::Bake,
        Which::Shade,
        Which::Live,
        Which::Color,
        Which::Volume,
        Which::Compare,
    ];

    /// Slow or external: default runs 3 instead of 5.
    fn is_slow(self) -> bool {
        matches!(
            self,
            Which::Gen
                | Which::SlabBake
                | Which::LiveSlab
                | Which::Povray
                | Which::Ovito
                | Which::OvitoAo
                | Which::Ao
        )
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// Figures to measure (default: all but slab-bake, live-slab, live-process, compact, povray, ovito, ao and ovito-ao).
    #[arg(value_enum)]
    pub which: Vec<Which>,
    /// Smaller datasets and images, to check that everything runs; ratios
    /// to targets are shown only at the target's own size.
    #[arg(long)]
    pub quick: bool,
    /// Runs per figure (default 5; 3 for the slow ones; 1 with --quick for those).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub runs: Option<u32>,
    /// Print Markdown tables ready for BENCHMARKS.md.
    #[arg(long)]
    pub markdown: bool,
}

/// What every figure needs to know about the run.
pub(crate) struct Ctx {
    pub quick: bool,
    runs: Option<u32>,
}

impl Ctx {
    /// Runs for a figure of kind `w`.
    pub fn runs(&self, w: Which) -> usize {
        let default = match (w.is_slow(), self.quick) {
            (true, true) => 1,
            (true, false) | (false, true) => 3,
            (false, false) => 5,
        };
        self.runs.map_or(default, |r| r as usize)
    }

    /// `full` normally, `quick` with --quick.
    pub fn size<T>(&self, full: T, quick: T) -> T {
        if self.quick {
            quick
        } else {
            full
        }
    }
}

/// Measures the figures `args` names and prints them to stdout.
pub fn run(args: Args) -> Result<()> {
    let mut which: Vec<Which> = if args.which.is_empty() {
        Which::DEFAULT.to_vec()
    } else if args.which.contains(&Which::All) {
        let mut all = Which::DEFAULT.to_vec();
        all.extend([
            Which::SlabBake,
            Which::LiveSlab,
            Which::LiveProcess,
            Which::Compact,
            Which::Povray,
            Which::Ovito,
            Which::Ao,
            Which::OvitoAo,
        ]);
        all
    } else {
        args.which.clone()
    };
    // Each figure once, in the order asked.
    let mut seen = Vec::new();
    which.retain(|w| {
        let new = !seen.contains(w);
        seen.push(*w);
        new
    });
    let ctx = Ctx {
        quick: args.quick,
        runs: args.runs,
    };
    print_machine(args.markdown);
    if args.quick {
        let msg = "--quick: reduced sizes; targets are compared only at their full sizes";
        if args.markdown {
            println!("\n{msg}");
        } else {
            println!("  {msg}");
        }
    }
    for w in which {
        let sections: Vec<Section> = match w {
            Which::Read => vec![io::read(&ctx)?],
            Which::Text => vec![io::text(&ctx)?],
            Which::Formats => io::formats(&ctx)?,
            Which::Gen => vec![io::gen(&ctx)?],
            Which::Raycast => render::raycast(&ctx),
            Which::Bake => vec![render::bake(&ctx)?],
            Which::SlabBake => vec![render::slab_bake(&ctx)?],
            Which::Shade => vec![render::shade(&ctx)?],
            Which::Live => live::live(&ctx)?,
            Which::LiveSlab => vec![live::live_slab(&ctx)?],
            Which::LiveProcess => vec![live::live_process(&ctx)?],
            Which::Color => vec![color::color(&ctx)?],
            Which::Volume => vec![render::volume(&ctx)?],
            Which::Compare => vec![render::compare(&ctx)?],
            Which::Compact => {
                compact::compact(&ctx, args.markdown)?;
                vec![]
            }
            Which::Povray => vec![external::povray(&ctx)?],
            Which::Ovito => vec![external::ovito(&ctx)?],
            Which::Ao => ao::ao(&ctx)?,
            Which::OvitoAo => vec![external::ovito_ao(&ctx)?],
            Which::All => unreachable!("expanded above"),
        };
        for s in sections {
            s.print(args.markdown);
        }
    }
    Ok(())
}

/// A scratch directory for one figure's files, removed when dropped.
pub(crate) struct Scratch(std::path::PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Result<Scratch> {
        let dir = std::env::temp_dir().join(format!("ndfi-bench-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir)?;
        Ok(Scratch(dir))
    }

    pub fn path(&self, file: &str) -> std::path::PathBuf {
        self.0.join(file)
    }

    pub fn dir(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
