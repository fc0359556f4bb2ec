//! Options shared by every subcommand that reads particle data.

use std::path::Path;

use anyhow::Result;
use clap::Args;
use ndfi::particles::{self, ParticleSet, RadiusRule, ReadOptions};

#[derive(Args, Clone, Debug, Default)]
pub struct InputArgs {
    /// Frame (MMPLD) or timestep (LAMMPS, XYZ) to read, 0-based.
    #[arg(long, default_value_t = 0, value_name = "N")]
    pub frame: usize,
    /// Give every particle this radius (overrides the file).
    #[arg(long, value_name = "R", value_parser = positive_f32)]
    pub radius: Option<f32>,
    /// Radii by atom type, e.g. `1:1.43,2:0.7` (needs a file with types).
    #[arg(long, value_name = "T:R,...", value_parser = parse_type_radii)]
    pub radius_by_type: Option<TypeRadii>,
}

impl InputArgs {
    pub fn read_options(&self) -> ReadOptions {
        ReadOptions {
            frame: self.frame,
            radius: RadiusRule {
                global: self.radius,
                by_type: self.radius_by_type.clone().unwrap_or_default().0,
            },
            ..Default::default()
        }
    }

    /// Reads `path` with these options; errors name the file and location.
    pub fn read(&self, path: &Path) -> Result<ParticleSet> {
        Ok(particles::read_path(path, &self.read_options())?)
    }
}

pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s.parse().map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(format!("{v} must be a positive number"))
    }
}

/// `--radius-by-type` pairs (a newtype so clap takes the list as one value).
#[derive(Clone, Debug, Default)]
pub struct TypeRadii(pub Vec<(u32, f32)>);

fn parse_type_radii(s: &str) -> Result<TypeRadii, String> {
    RadiusRule::parse_by_type(s).map(TypeRadii)
}
