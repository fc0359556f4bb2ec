//! Options shared by the subcommands: the specs' own option tables
//! (through `ndfi-args`), and reading particles with the input options.

use std::path::Path;

use anyhow::Result;
use ndfi::color::Legend;
use ndfi::particles::ParticleSet;
use ndfi::spec::{AoSpec, InputSpec, ShadeSpec, ViewSpec};
pub use ndfi_args::Opts;

/// The input options (`--frame … --range`), as [`InputSpec`] declares them.
pub type InputArgs = Opts<InputSpec>;
/// The view options (`--view … --distance`), as [`ndfi::spec::ViewSpec`] declares them.
pub type ViewArgs = Opts<ViewSpec>;
/// Ambient occlusion (`--ao`, `--ao-rays`, `--ao-distance`; docs/design.md §4.10).
pub type AoArgs = Opts<AoSpec>;
/// BRDF, lights, environment, background and exposure.
pub type ShadingArgs = Opts<ShadeSpec>;

/// Reading particles with the input options, for the commands that do.
pub trait ReadInput {
    /// Reads `path` with these options and colours it per `--color-by`;
    /// errors name the file and location. A colour map's range is printed
    /// (to stderr), so the user knows what the colours mean.
    fn read_with_legend(&self, path: &Path) -> Result<(ParticleSet, Option<Legend>)> {
        self.read_share_with_legend(path, None)
    }

    /// [`Self::read_with_legend`] of one process's share of the particles.
    fn read_share_with_legend(
        &self,
        path: &Path,
        share: Option<ndfi::particles::Share>,
    ) -> Result<(ParticleSet, Option<Legend>)>;

    /// [`Self::read_with_legend`] without the legend.
    fn read_set(&self, path: &Path) -> Result<ParticleSet> {
        Ok(self.read_with_legend(path)?.0)
    }

    /// [`Self::read_with_legend`] for commands that draw: an empty file is
    /// an error.
    fn read_nonempty_with_legend(&self, path: &Path) -> Result<(ParticleSet, Option<Legend>)> {
        let read = self.read_with_legend(path)?;
        if read.0.is_empty() {
            anyhow::bail!("{}: the file holds no particles", path.display());
        }
        Ok(read)
    }

    /// [`Self::read_nonempty_with_legend`] without the legend.
    fn read_nonempty(&self, path: &Path) -> Result<ParticleSet> {
        Ok(self.read_nonempty_with_legend(path)?.0)
    }
}

impl ReadInput for InputSpec {
    fn read_share_with_legend(
        &self,
        path: &Path,
        share: Option<ndfi::particles::Share>,
    ) -> Result<(ParticleSet, Option<Legend>)> {
        let (set, legend) = self.read_share(path, share)?;
        if let Some(Legend::Ramp { title, map, lo, hi }) = &legend {
            // An automatic range is the values' own f32 extremes: print them
            // as f32, without the digits their widening to f64 shows.
            let (range, whose) = match self.color.range {
                Some(_) => (format!("{lo} .. {hi}"), "--range"),
                None => (
                    format!("{} .. {}", *lo as f32, *hi as f32),
                    "the data's range",
                ),
            };
            eprintln!(
                "{}: colour by {title}: {} over {range} ({whose})",
                path.display(),
                map.name(),
            );
        }
        Ok((set, legend))
    }
}

/// What `--legend` draws: `legend` when it was asked for and the colours it
/// describes are drawn; otherwise `None`, with a note on stderr saying why
/// (a missing legend is not an error: the image is still written).
pub fn legend_to_draw(asked: bool, legend: Option<Legend>, colors_drawn: bool) -> Option<Legend> {
    if !asked {
        return None;
    }
    match legend {
        Some(_) if !colors_drawn => {
            eprintln!("note: --legend: these colours are not drawn (--no-colors, or a method without particle colours), so there is no legend");
            None
        }
        None => {
            eprintln!("note: --legend: no legend for the file's own colours; --color-by type, element, intensity or a column gives one");
            None
        }
        l => l,
    }
}

pub use ndfi_args::choice_parser;
