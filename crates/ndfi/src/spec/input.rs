//! The input options of every command that reads particles: the frame,
//! radii, topology, and the colour source.

use std::path::{Path, PathBuf};

use super::options::{field, Choice, OptionDef, Options, SpecError};
use super::parse::{parse_range, positive_f32};
use crate::color::{ColorError, Legend};
use crate::particles::{ParticleError, ParticleSet};

/// Why [`InputSpec::read`] gives no particles: the file (named in the
/// reader's message), or a colouring the data cannot take (a column it
/// lacks: the caller's choice).
#[derive(Debug)]
pub enum ReadError {
    Particles(ParticleError),
    Color { path: PathBuf, source: ColorError },
}

impl From<ParticleError> for ReadError {
    fn from(e: ParticleError) -> Self {
        ReadError::Particles(e)
    }
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Particles(e) => e.fmt(f),
            ReadError::Color { path, source } => write!(f, "{}: {source}", path.display()),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        // Display shows the inner message already.
        match self {
            ReadError::Particles(e) => e.source(),
            ReadError::Color { .. } => None,
        }
    }
}

/// CLI and the viewer: the frame, radii, and the colour source
/// ([`crate::color::ColorSpec`], applied right after reading).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InputSpec {
    /// `--frame N`, when given (0 otherwise).
    pub frame: Option<usize>,
    pub radius: Option<f32>,
    pub radius_by_type: Vec<(crate::particles::TypeKey, f32)>,
    pub color: crate::color::ColorSpec,
    /// `--topology FILE`: the atoms of an XTC or DCD trajectory.
    pub topology: Option<std::path::PathBuf>,
}

impl InputSpec {
    /// What the readers take: the frame, the radius rule, and the one
    /// column `--color-by NAME` needs (readers keep no other).
    pub fn read_options(&self) -> crate::particles::ReadOptions {
        crate::particles::ReadOptions {
            frame: self.frame.unwrap_or(0),
            radius: crate::particles::RadiusRule {
                global: self.radius,
                by_type: self.radius_by_type.clone(),
            },
            column: self.color.column().map(str::to_string),
            topology: self.topology.clone(),
            ..Default::default()
        }
    }

    /// Reads `path` without colouring it (the file's colours, and the
    /// column the colour choice needs).
    pub fn read_uncolored(&self, path: &Path) -> Result<ParticleSet, ReadError> {
        Ok(crate::particles::read_path(path, &self.read_options())?)
    }

    /// Reads `path` and colours it. Returns the colouring's legend (none
    /// for `--color-by file`).
    pub fn read(&self, path: &Path) -> Result<(ParticleSet, Option<Legend>), ReadError> {
        self.read_share(path, None)
    }

    /// [`Self::read`] of one process's share of the particles (all of them
    /// without one); colours are applied to the share alone.
    pub fn read_share(
        &self,
        path: &Path,
        share: Option<crate::particles::Share>,
    ) -> Result<(ParticleSet, Option<Legend>), ReadError> {
        let opts = crate::particles::ReadOptions {
            share,
            ..self.read_options()
        };
        let mut set = crate::particles::read_path(path, &opts)?;
        let legend = self
            .color
            .apply(&mut set)
            .map_err(|source| ReadError::Color {
                path: path.to_path_buf(),
                source,
            })?;
        Ok((set, legend))
    }

    /// The options that differ from the defaults, as command-line words.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        if let Some(r) = self.radius {
            a.extend(["--radius".to_string(), r.to_string()]);
        }
        if !self.radius_by_type.is_empty() {
            let pairs: Vec<String> = self
                .radius_by_type
                .iter()
                .map(|(t, r)| format!("{t}:{r}"))
                .collect();
            a.extend(["--radius-by-type".to_string(), pairs.join(",")]);
        }
        if let Some(f) = self.frame {
            a.extend(["--frame".to_string(), f.to_string()]);
        }
        if let Some(t) = &self.topology {
            a.extend(["--topology".to_string(), t.display().to_string()]);
        }
        let c = &self.color;
        if c.by != crate::color::ColorBy::File {
            a.extend(["--color-by".to_string(), c.by.name().to_string()]);
        }
        if c.by.is_mapped() {
            a.extend(["--colormap".to_string(), c.map.name().to_string()]);
            if let Some((lo, hi)) = c.range {
                a.extend(["--range".to_string(), format!("{lo},{hi}")]);
            }
        }
        a
    }
}

fn colormap_choices() -> Vec<Choice> {
    crate::color::Colormap::ALL
        .map(|m| (m.name(), None))
        .to_vec()
}

fn parse_colormap(s: &str) -> Result<crate::color::Colormap, String> {
    crate::color::Colormap::from_name(s).ok_or_else(|| "not a known colour map".into())
}

impl Options for InputSpec {
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value(
            "--frame",
            "N",
            "Frame (MMPLD, GRO, XTC, DCD), timestep (LAMMPS, XYZ) or model (PDB, mmCIF) to \
             read, 0-based (default 0).",
        ),
        OptionDef::value(
            "--topology",
            "FILE",
            "The atoms (elements, radii) of an XTC or DCD trajectory: a .gro, .pdb or .cif \
             file of the same atoms in the same order.",
        ),
        OptionDef::value(
            "--radius",
            "R",
            "Give every particle this radius (overrides the file).",
        ),
        OptionDef::value(
            "--radius-by-type",
            "T:R,...",
            "Radii by atom type number or label, e.g. `1:1.43,2:0.7` or `C:1.7,O:1.52` \
             (needs a file with types).",
        ),
        OptionDef::value(
            "--color-by",
            "file|type|element|intensity|COLUMN",
            "What colours the particles: file (its own colours), type, element, intensity, or \
             the name of a per-particle column (`ndfi info FILE` lists them).",
        )
        .default("file")
        .long_help(crate::color::ColorBy::help_text),
        OptionDef::value(
            "--colormap",
            "MAP",
            "Colour map of `--color-by intensity` and of a column.",
        )
        .default("viridis")
        .choices(colormap_choices),
        OptionDef::value(
            "--range",
            "LO,HI",
            "Value range LO,HI of the colour map (default: the data's own).",
        )
        .signed(),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        let v = value;
        match name {
            "--frame" => {
                self.frame = Some(field(name, v, |v| {
                    v.parse().map_err(|_| "not a frame number".to_string())
                })?)
            }
            "--topology" => self.topology = Some(PathBuf::from(value)),
            "--radius" => self.radius = Some(field(name, v, positive_f32)?),
            "--radius-by-type" => {
                self.radius_by_type = field(name, v, crate::particles::RadiusRule::parse_by_type)?
            }
            "--color-by" => self.color.by = field(name, v, crate::color::ColorBy::parse)?,
            "--colormap" => self.color.map = field(name, v, parse_colormap)?,
            "--range" => self.color.range = Some(field(name, v, parse_range)?),
            _ => return Ok(false),
        }
        Ok(true)
    }
}

#[cfg(test)]
mod input_tests {
    use super::*;
    use crate::color::{ColorBy, ColorSpec, Colormap};

    #[test]
    fn input_options_print_only_what_differs_and_parse_back() {
        assert!(InputSpec::default().to_args().is_empty());
        let spec = InputSpec {
            frame: Some(3),
            color: ColorSpec {
                by: ColorBy::Intensity,
                map: Colormap::Magma,
                range: Some((-1.5, 2.0)),
            },
            ..InputSpec::default()
        };
        let args = spec.to_args().join(" ");
        assert_eq!(
            args,
            "--frame 3 --color-by intensity --colormap magma --range -1.5,2"
        );
        assert_eq!(parse_range("-1.5,2"), Ok((-1.5, 2.0)));
        let column = InputSpec {
            color: ColorSpec {
                by: ColorBy::Column("c_pe".into()),
                ..ColorSpec::default()
            },
            ..InputSpec::default()
        };
        assert_eq!(
            column.to_args().join(" "),
            "--color-by c_pe --colormap viridis"
        );
        assert_eq!(column.read_options().column.as_deref(), Some("c_pe"));
        assert!(parse_range("2,1").is_err() && parse_range("0,inf").is_err());
    }
}
