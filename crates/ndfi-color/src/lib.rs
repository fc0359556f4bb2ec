//! Colour sources: the one definition of what colour each particle gets,
//! applied to the [`ParticleSet`] once after reading, so that every
//! consumer (ground truth, bake, live NDF, viewer, POV-Ray export) draws
//! the same colours from `ParticleSet::color` (docs/design.md §3.9).
//!
//! * `file`: the file's own colours (every MMPLD colour type, intensity
//!   through its range) — the reader already stored them.
//! * `type`: a palette per particle type, d3's Tableau10 (colorous), type
//!   `t` taking entry `(t − 1) mod 10`.
//! * `intensity`: the per-particle value (MMPLD intensity) through a
//!   perceptually uniform colour map (colorous: viridis, magma, inferno,
//!   plasma, cividis, turbo, or the diverging red-blue), over `--range LO,HI`
//!   or the data's own minimum and maximum.
//!
//! Colour maps give sRGB; particle colours are linear albedos, so they are
//! decoded with the sRGB curve.

use ndfi_math::srgb_to_linear;
use ndfi_particles::ParticleSet;

/// What colours the particles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ColorBy {
    /// The file's colours (white where it has none).
    #[default]
    File,
    /// A palette entry per particle type.
    Type,
    /// The per-particle value through a colour map.
    Intensity,
}

impl ColorBy {
    pub const ALL: [ColorBy; 3] = [ColorBy::File, ColorBy::Type, ColorBy::Intensity];

    /// The name on the command line (`--color-by`).
    pub fn name(self) -> &'static str {
        match self {
            ColorBy::File => "file",
            ColorBy::Type => "type",
            ColorBy::Intensity => "intensity",
        }
    }

    /// A line for `--help`.
    pub fn help(self) -> &'static str {
        match self {
            ColorBy::File => {
                "the file's own colours (MMPLD colour types, intensity through its range)"
            }
            ColorBy::Type => "a palette entry per particle type (Tableau10)",
            ColorBy::Intensity => "the per-particle value through --colormap over --range",
        }
    }
}

/// A colour map for [`ColorBy::Intensity`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Colormap {
    #[default]
    Viridis,
    Magma,
    Inferno,
    Plasma,
    Cividis,
    Turbo,
    /// Diverging, blue (low) to red (high): d3's RdBu reversed.
    Coolwarm,
}

impl Colormap {
    pub const ALL: [Colormap; 7] = [
        Colormap::Viridis,
        Colormap::Magma,
        Colormap::Inferno,
        Colormap::Plasma,
        Colormap::Cividis,
        Colormap::Turbo,
        Colormap::Coolwarm,
    ];

    /// The name on the command line (`--colormap`).
    pub fn name(self) -> &'static str {
        match self {
            Colormap::Viridis => "viridis",
            Colormap::Magma => "magma",
            Colormap::Inferno => "inferno",
            Colormap::Plasma => "plasma",
            Colormap::Cividis => "cividis",
            Colormap::Turbo => "turbo",
            Colormap::Coolwarm => "coolwarm",
        }
    }

    /// The map at `t` in `[0, 1]` (clamped) as linear RGB.
    pub fn eval(self, t: f64) -> [f32; 3] {
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
        let c = match self {
            Colormap::Viridis => colorous::VIRIDIS.eval_continuous(t),
            Colormap::Magma => colorous::MAGMA.eval_continuous(t),
            Colormap::Inferno => colorous::INFERNO.eval_continuous(t),
            Colormap::Plasma => colorous::PLASMA.eval_continuous(t),
            Colormap::Cividis => colorous::CIVIDIS.eval_continuous(t),
            Colormap::Turbo => colorous::TURBO.eval_continuous(t),
            Colormap::Coolwarm => colorous::RED_BLUE.eval_continuous(1.0 - t),
        };
        srgb8(c)
    }
}

fn srgb8(c: colorous::Color) -> [f32; 3] {
    [c.r, c.g, c.b].map(|v| srgb_to_linear(v as f32 / 255.0))
}

/// The palette colour of particle type `t` (1-based; 0 and below wrap too).
pub fn type_color(t: u32) -> [f32; 3] {
    let i = (t as usize + colorous::TABLEAU10.len() - 1) % colorous::TABLEAU10.len();
    srgb8(colorous::TABLEAU10[i])
}

/// Why colours could not be applied.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ColorError {
    #[error("--color-by type: the particles have no types (LAMMPS `type`, XYZ species)")]
    NoTypes,
    #[error("--color-by intensity: the particles have no per-particle value (MMPLD intensity)")]
    NoValues,
    #[error("--range {0},{1}: need LO < HI, both finite")]
    BadRange(f64, f64),
}

/// The whole colour choice of a command.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ColorSpec {
    pub by: ColorBy,
    pub map: Colormap,
    /// `[LO, HI]` of [`ColorBy::Intensity`]; the data's own when `None`.
    pub range: Option<(f64, f64)>,
}

impl ColorSpec {
    /// Sets every particle's colour per this spec (`File` leaves the set as
    /// read). Returns the value range used for [`ColorBy::Intensity`].
    pub fn apply(&self, set: &mut ParticleSet) -> Result<Option<(f64, f64)>, ColorError> {
        if let Some((lo, hi)) = self.range {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ColorError::BadRange(lo, hi));
            }
        }
        let rgba = |c: [f32; 3]| [c[0], c[1], c[2], 1.0];
        match self.by {
            ColorBy::File => Ok(None),
            ColorBy::Type => {
                let kinds = set.kind.as_ref().ok_or(ColorError::NoTypes)?;
                set.color = Some(kinds.iter().map(|&t| rgba(type_color(t))).collect());
                Ok(None)
            }
            ColorBy::Intensity => {
                let values = set.intensity.as_ref().ok_or(ColorError::NoValues)?;
                let (lo, hi) = self.range.unwrap_or_else(|| {
                    values
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                            (a.min(v as f64), b.max(v as f64))
                        })
                });
                // A constant value maps to the middle of the map.
                let span = hi - lo;
                let colors = values
                    .iter()
                    .map(|&v| {
                        let t = if span > 0.0 {
                            (v as f64 - lo) / span
                        } else {
                            0.5
                        };
                        rgba(self.map.eval(t))
                    })
                    .collect();
                set.color = Some(colors);
                Ok(Some((lo, hi)))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(n: usize) -> ParticleSet {
        let pos: Vec<[f32; 3]> = (0..n).map(|i| [i as f32, 0.0, 0.0]).collect();
        ParticleSet::from_positions(&pos, 0.5)
    }

    #[test]
    fn types_take_the_palette_in_order_and_wrap() {
        let mut s = set(12);
        s.kind = Some((1..=12).collect());
        ColorSpec {
            by: ColorBy::Type,
            ..Default::default()
        }
        .apply(&mut s)
        .unwrap();
        let c = s.color.unwrap();
        assert_eq!(c[0][..3], type_color(1)[..]);
        assert_ne!(c[0], c[1]);
        assert_eq!(c[10], c[0], "type 11 wraps to type 1");
        // Tableau10's first entry is #4e79a7, decoded to linear.
        let e = [0x4e, 0x79, 0xa7].map(|v| srgb_to_linear(v as f32 / 255.0));
        assert_eq!(type_color(1), e);
    }

    #[test]
    fn values_run_through_the_map_over_the_range() {
        let mut s = set(3);
        s.intensity = Some(vec![0.0, 5.0, 10.0]);
        let spec = ColorSpec {
            by: ColorBy::Intensity,
            map: Colormap::Viridis,
            range: None,
        };
        assert_eq!(spec.apply(&mut s).unwrap(), Some((0.0, 10.0)));
        let c = s.color.clone().unwrap();
        assert_eq!(c[0][..3], Colormap::Viridis.eval(0.0)[..]);
        assert_eq!(c[2][..3], Colormap::Viridis.eval(1.0)[..]);
        // Viridis brightens monotonically (its luminance rises).
        let lum = |c: [f32; 4]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        assert!(lum(c[0]) < lum(c[1]) && lum(c[1]) < lum(c[2]));
        // An explicit range clamps.
        let spec = ColorSpec {
            range: Some((5.0, 10.0)),
            ..spec
        };
        spec.apply(&mut s).unwrap();
        let c = s.color.unwrap();
        assert_eq!(c[0], c[1], "values below LO take the low end");
    }

    #[test]
    fn missing_data_and_bad_ranges_are_errors() {
        let mut s = set(2);
        let by = |by| ColorSpec {
            by,
            ..Default::default()
        };
        assert_eq!(by(ColorBy::Type).apply(&mut s), Err(ColorError::NoTypes));
        assert_eq!(
            by(ColorBy::Intensity).apply(&mut s),
            Err(ColorError::NoValues)
        );
        let bad = ColorSpec {
            range: Some((2.0, 1.0)),
            ..by(ColorBy::File)
        };
        assert!(matches!(bad.apply(&mut s), Err(ColorError::BadRange(..))));
        assert_eq!(by(ColorBy::File).apply(&mut s), Ok(None));
        assert!(s.color.is_none(), "file colours leave the set as read");
    }
}
