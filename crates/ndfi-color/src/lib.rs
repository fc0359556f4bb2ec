//! Colour sources: the one definition of what colour each particle gets,
//! applied to the [`ParticleSet`] once after reading, so that every
//! consumer (ground truth, bake, live NDF, viewer, POV-Ray export) draws
//! the same colours from `ParticleSet::color` (docs/design.md §3.9).
//!
//! * `file`: the file's own colours (every MMPLD RGB colour type and list
//!   colour) — the reader already stored them. An MMPLD intensity
//!   (FLOAT_I, DOUBLE_I) is no colour: such a file reads white unless
//!   coloured by `intensity`.
//! * `type`: a palette per particle type, d3's Tableau10 (colorous), type
//!   `t` taking entry `(t − 1) mod 10`.
//! * `element`: Jmol's CPK colours of the element each type is labelled
//!   with (XYZ species, a LAMMPS `element` column); a label Jmol lacks gets
//!   its type's palette colour. Where a type holds several elements the
//!   particles carry their own (`ParticleSet::elements`): each takes its
//!   element's colour, and a symbol Jmol lacks (a dummy `X`) [`UNKNOWN_ELEMENT`].
//! * `intensity`, or the name of a per-particle column (`c_pe`, `vx`, an
//!   extended-XYZ property): the value through a perceptually uniform
//!   colour map (colorous: viridis, magma, inferno, plasma, cividis, turbo,
//!   or the diverging red-blue), over `--range LO,HI` or the data's own
//!   minimum and maximum ([`map_values`], the one mapping of both).
//!
//! Each colouring but `file` also describes itself as a [`Legend`], which
//! [`legend::draw`] draws onto an image.
//!
//! Colour maps give sRGB; particle colours are linear albedos, so they are
//! decoded with the sRGB curve.

#![forbid(unsafe_code)]

pub mod legend;

use std::collections::BTreeSet;

use ndfi_math::srgb_to_linear;
use ndfi_particles::elements::{element, ELEMENTS};
use ndfi_particles::ParticleSet;

/// What colours the particles.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum ColorBy {
    /// The file's colours (white where it has none).
    #[default]
    File,
    /// A palette entry per particle type.
    Type,
    /// The per-particle value (MMPLD intensity) through a colour map.
    Intensity,
    /// Jmol's colour of each type's element label, or of each particle's
    /// own element where a type holds several (`ParticleSet::elements`).
    Element,
    /// A per-particle column of a text file (LAMMPS dump, extended XYZ),
    /// by its name, through a colour map. The reader keeps only this
    /// column ([`ColorSpec::column`]).
    Column(String),
}

impl ColorBy {
    /// The keywords; any other name is a [`ColorBy::Column`].
    pub const KEYWORDS: [ColorBy; 4] = [
        ColorBy::File,
        ColorBy::Type,
        ColorBy::Element,
        ColorBy::Intensity,
    ];

    /// The name on the command line (`--color-by`).
    pub fn name(&self) -> &str {
        match self {
            ColorBy::File => "file",
            ColorBy::Type => "type",
            ColorBy::Intensity => "intensity",
            ColorBy::Element => "element",
            ColorBy::Column(c) => c,
        }
    }

    /// A keyword, or else the name of a column (a keyword wins over a
    /// column of the same name).
    pub fn parse(s: &str) -> Result<ColorBy, String> {
        if let Some(k) = ColorBy::KEYWORDS.into_iter().find(|k| k.name() == s) {
            return Ok(k);
        }
        if s.is_empty() || s.chars().any(char::is_whitespace) {
            return Err(format!(
                "`{s}` is none of file, type, element, intensity, nor a column name"
            ));
        }
        Ok(ColorBy::Column(s.to_string()))
    }

    /// Whether the colours come from values through a colour map (so
    /// `--colormap` and `--range` apply).
    pub fn is_mapped(&self) -> bool {
        matches!(self, ColorBy::Intensity | ColorBy::Column(_))
    }

    /// A line for `--help`.
    pub fn help(&self) -> &'static str {
        match self {
            ColorBy::File => {
                "the file's own colours (MMPLD RGB colour types and list colours; an intensity file is white, --color-by intensity maps it)"
            }
            ColorBy::Type => "a palette entry per particle type (Tableau10)",
            ColorBy::Intensity => "the MMPLD per-particle value through --colormap over --range",
            ColorBy::Element => {
                "Jmol's colour of each type's element (XYZ species, LAMMPS element)"
            }
            ColorBy::Column(_) => {
                "a per-particle column (LAMMPS c_pe, vx, …; extended-XYZ properties) through --colormap over --range"
            }
        }
    }

    /// `--color-by`'s help: every keyword and the column form.
    pub fn help_text() -> String {
        let mut h = String::from("What colours the particles (every command draws these colours):");
        for k in ColorBy::KEYWORDS {
            h += &format!("\n  {}: {}", k.name(), k.help());
        }
        h += &format!(
            "\n  COLUMN: {}; `ndfi info` lists a file's columns",
            ColorBy::Column(String::new()).help()
        );
        h
    }
}

/// A colour map for per-particle values ([`ColorBy::Intensity`], [`ColorBy::Column`]).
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
    /// The map called `name` (as [`Colormap::name`] spells it).
    pub fn from_name(name: &str) -> Option<Colormap> {
        Colormap::ALL.into_iter().find(|m| m.name() == name)
    }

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

/// The colours of `values` through `map` over `range` (the values' own
/// minimum and maximum when `None`), clamped; a constant maps to the middle
/// of the map. The one mapping of intensities and columns, so a legend's
/// ramp is exactly what the particles show. Returns the range used.
/// Non-finite values are an error naming the particle (text readers refuse
/// them earlier, at their line).
pub fn map_values(
    values: &[f32],
    map: Colormap,
    range: Option<(f64, f64)>,
) -> Result<(Vec<Rgba>, (f64, f64)), ColorError> {
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(ColorError::NonFinite {
            index: i,
            value: values[i],
        });
    }
    let (lo, hi) = match range {
        Some((lo, hi)) if lo.is_finite() && hi.is_finite() && lo < hi => (lo, hi),
        Some((lo, hi)) => return Err(ColorError::BadRange(lo, hi)),
        None if values.is_empty() => (0.0, 1.0),
        None => values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v as f64), b.max(v as f64))
            }),
    };
    let span = hi - lo;
    let colors = values
        .iter()
        .map(|&v| {
            let t = if span > 0.0 {
                (v as f64 - lo) / span
            } else {
                0.5
            };
            let c = map.eval(t);
            [c[0], c[1], c[2], 1.0]
        })
        .collect();
    Ok((colors, (lo, hi)))
}

/// The palette colour of particle type `t` (1-based; 0 and below wrap too).
pub fn type_color(t: u32) -> [f32; 3] {
    let i = (t as usize + colorous::TABLEAU10.len() - 1) % colorous::TABLEAU10.len();
    srgb8(colorous::TABLEAU10[i])
}

/// Jmol's colour of element `symbol` (any letter case) as linear RGB, or
/// `None` for a label the element table lacks.
pub fn element_color(symbol: &str) -> Option<[f32; 3]> {
    Some(srgb_hex(element(symbol)?.jmol))
}

/// The colour of a particle's own element symbol that the element table
/// lacks (a dummy `X`), sRGB: a neutral grey, darker than Jmol's carbon
/// (#909090) so that it is not taken for carbon. Types keep their palette
/// colour for such a label, as before per-particle elements.
pub const UNKNOWN_ELEMENT: u32 = 0x606060;

/// [`element_color`], or [`UNKNOWN_ELEMENT`] for a symbol the table lacks.
fn element_color_or_grey(symbol: &str) -> [f32; 3] {
    element_color(symbol).unwrap_or_else(|| srgb_hex(UNKNOWN_ELEMENT))
}

fn srgb_hex(hex: u32) -> [f32; 3] {
    [hex >> 16, (hex >> 8) & 0xFF, hex & 0xFF].map(|v| srgb_to_linear(v as f32 / 255.0))
}

/// Why colours could not be applied.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ColorError {
    #[error("--color-by type: the particles have no types (LAMMPS `type`, XYZ species)")]
    NoTypes,
    #[error(
        "--color-by intensity: the particles have no per-particle intensity (MMPLD FLOAT_I, DOUBLE_I); \
         for a column of a text file give its name (`ndfi info` lists them)"
    )]
    NoValues,
    #[error(
        "--color-by element: the types are not named by elements (XYZ species, LAMMPS `element`)"
    )]
    NoElements,
    #[error("--color-by {0}: the particles were read without that column")]
    NoColumn(String),
    #[error("--color-by: particle {index} has the value {value}, which no colour map shows")]
    NonFinite { index: usize, value: f32 },
    #[error("--range {0},{1}: need LO < HI, both finite")]
    BadRange(f64, f64),
}

/// What a colouring means, for a key beside the image: a colour map over
/// a value range, or one colour per type or element.
#[derive(Clone, Debug, PartialEq)]
pub enum Legend {
    Ramp {
        /// What the values are (`intensity`, the column's name).
        title: String,
        map: Colormap,
        lo: f64,
        hi: f64,
    },
    Swatches {
        /// `type` or `element`.
        title: String,
        /// Label and linear RGB colour, at most [`MAX_SWATCHES`].
        entries: Vec<(String, [f32; 3])>,
        /// Entries left out beyond [`MAX_SWATCHES`].
        more: usize,
    },
}

/// Most entries a swatch legend keeps (a dataset may have thousands of
/// types; a key of more than this is unreadable anyway).
pub const MAX_SWATCHES: usize = 24;

impl Legend {
    /// This legend with `note` after its title (`type; AO rays 16`): what
    /// a picture's key says about how it was drawn, such as ambient
    /// occlusion being on.
    pub fn with_note(mut self, note: &str) -> Legend {
        let (Legend::Ramp { title, .. } | Legend::Swatches { title, .. }) = &mut self;
        *title = format!("{title}; {note}");
        self
    }

    /// The legend as a one-line JSON string (the imposter's `color_legend`
    /// metadata, docs/design.md §5.1); [`Legend::from_metadata`] reads it back.
    pub fn to_metadata(&self) -> String {
        use serde_json::json;
        match self {
            Legend::Ramp { title, map, lo, hi } => json!({
                "kind": "ramp", "title": title, "colormap": map.name(), "lo": lo, "hi": hi,
            }),
            Legend::Swatches {
                title,
                entries,
                more,
            } => json!({
                "kind": "swatches", "title": title, "more": more,
                "entries": entries.iter().map(|(l, c)| json!([l, c])).collect::<Vec<_>>(),
            }),
        }
        .to_string()
    }

    /// Parses [`Legend::to_metadata`]'s string; the message says what is wrong.
    pub fn from_metadata(s: &str) -> Result<Legend, String> {
        use serde_json::Value;
        let v: Value = serde_json::from_str(s).map_err(|e| format!("not JSON: {e}"))?;
        let text = |k: &str| {
            v.get(k)
                .and_then(Value::as_str)
                .map(str::to_string)
                .ok_or_else(|| format!("no text `{k}`"))
        };
        let num = |k: &str| {
            v.get(k)
                .and_then(Value::as_f64)
                .ok_or_else(|| format!("no number `{k}`"))
        };
        match text("kind")?.as_str() {
            "ramp" => {
                let name = text("colormap")?;
                let map = Colormap::from_name(&name)
                    .ok_or_else(|| format!("unknown colour map `{name}`"))?;
                Ok(Legend::Ramp {
                    title: text("title")?,
                    map,
                    lo: num("lo")?,
                    hi: num("hi")?,
                })
            }
            "swatches" => {
                let bad = || "`entries` is not a list of [label, [r, g, b]]".to_string();
                let entries = v
                    .get("entries")
                    .and_then(Value::as_array)
                    .ok_or_else(bad)?
                    .iter()
                    .take(MAX_SWATCHES)
                    .map(|e| {
                        let label = e.get(0).and_then(Value::as_str).ok_or_else(bad)?;
                        let c = e.get(1).and_then(Value::as_array).ok_or_else(bad)?;
                        let ch = |i: usize| c.get(i).and_then(Value::as_f64).ok_or_else(bad);
                        Ok((
                            label.to_string(),
                            [ch(0)? as f32, ch(1)? as f32, ch(2)? as f32],
                        ))
                    })
                    .collect::<Result<_, String>>()?;
                Ok(Legend::Swatches {
                    title: text("title")?,
                    entries,
                    more: num("more").unwrap_or(0.0) as usize,
                })
            }
            k => Err(format!("unknown legend kind `{k}`")),
        }
    }
}

/// A linear RGBA colour, as `ParticleSet::color` holds them.
pub type Rgba = [f32; 4];

/// Every particle's colour, and the legend that explains them.
#[derive(Clone, Debug, PartialEq)]
pub struct Coloring {
    pub colors: Vec<Rgba>,
    pub legend: Legend,
}

/// The whole colour choice of a command.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ColorSpec {
    pub by: ColorBy,
    pub map: Colormap,
    /// `[LO, HI]` of a mapped colouring; the data's own when `None`.
    pub range: Option<(f64, f64)>,
}

impl ColorSpec {
    /// The column the reader must keep (`ReadOptions::column`), if any.
    pub fn column(&self) -> Option<&str> {
        match &self.by {
            ColorBy::Column(c) => Some(c),
            _ => None,
        }
    }

    /// Every particle's colour per this spec, and its legend; `None` for
    /// [`ColorBy::File`] (the set's own colours). The set is not changed,
    /// so a viewer can re-colour from the colours as read.
    pub fn colors(&self, set: &ParticleSet) -> Result<Option<Coloring>, ColorError> {
        if let Some((lo, hi)) = self.range {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(ColorError::BadRange(lo, hi));
            }
        }
        let rgba = |c: [f32; 3]| [c[0], c[1], c[2], 1.0];
        let ramp = |values: &[f32], title: &str| {
            let (colors, (lo, hi)) = map_values(values, self.map, self.range)?;
            let legend = Legend::Ramp {
                title: title.to_string(),
                map: self.map,
                lo,
                hi,
            };
            Ok(Some(Coloring { colors, legend }))
        };
        match &self.by {
            ColorBy::File => Ok(None),
            ColorBy::Type => {
                let kinds = set.kind.as_ref().ok_or(ColorError::NoTypes)?;
                let label = |t: u32| {
                    let name = set
                        .kind_labels
                        .as_ref()
                        .and_then(|l| l.get((t as usize).wrapping_sub(1)));
                    match name {
                        Some(n) => format!("{t} {n}"),
                        None => t.to_string(),
                    }
                };
                let colors = kinds.iter().map(|&t| rgba(type_color(t))).collect();
                let legend = swatches("type", &present(kinds), |t| (label(t), type_color(t)));
                Ok(Some(Coloring { colors, legend }))
            }
            ColorBy::Element if set.elements.is_some() => {
                let e = set.elements.as_ref().expect("matched");
                let per_symbol: Vec<[f32; 3]> =
                    e.symbols.iter().map(|s| element_color_or_grey(s)).collect();
                let colors = e.of.iter().map(|&s| rgba(per_symbol[s as usize])).collect();
                // By atomic number, then the unknown symbols by name: the
                // order the file first names them in is no order.
                let mut present = present(&e.of);
                present.sort_by_key(|&s| {
                    let symbol = e.symbols[s as usize].as_str();
                    let z = element(symbol)
                        .and_then(|el| ELEMENTS.iter().position(|o| o.symbol == el.symbol));
                    (z.unwrap_or(usize::MAX), symbol)
                });
                let legend = swatches("element", &present, |s| {
                    (e.symbols[s as usize].clone(), per_symbol[s as usize])
                });
                Ok(Some(Coloring { colors, legend }))
            }
            ColorBy::Element => {
                let (kinds, labels) = match (&set.kind, &set.kind_labels) {
                    (Some(k), Some(l)) => (k, l),
                    _ => return Err(ColorError::NoElements),
                };
                // One colour per type, then per particle.
                let per_type: Vec<[f32; 3]> = labels
                    .iter()
                    .enumerate()
                    .map(|(i, l)| element_color(l).unwrap_or_else(|| type_color(i as u32 + 1)))
                    .collect();
                let of = |t: u32| {
                    per_type
                        .get((t as usize).wrapping_sub(1))
                        .copied()
                        .unwrap_or_else(|| type_color(t))
                };
                let name = |t: u32| {
                    labels
                        .get((t as usize).wrapping_sub(1))
                        .cloned()
                        .unwrap_or_else(|| t.to_string())
                };
                let colors = kinds.iter().map(|&t| rgba(of(t))).collect();
                let legend = swatches("element", &present(kinds), |t| (name(t), of(t)));
                Ok(Some(Coloring { colors, legend }))
            }
            ColorBy::Intensity => ramp(
                set.intensity.as_ref().ok_or(ColorError::NoValues)?,
                "intensity",
            ),
            ColorBy::Column(name) => match &set.column {
                Some(c) if &c.name == name => ramp(&c.values, name),
                _ => Err(ColorError::NoColumn(name.clone())),
            },
        }
    }

    /// Sets every particle's colour per this spec (`File` leaves the set as
    /// read). Returns the legend of the colouring (none for `File`).
    pub fn apply(&self, set: &mut ParticleSet) -> Result<Option<Legend>, ColorError> {
        Ok(self.colors(set)?.map(|c| {
            set.color = Some(c.colors);
            c.legend
        }))
    }
}

/// The types present in `kinds` (or symbol indices), ascending.
fn present(kinds: &[u32]) -> Vec<u32> {
    // A set of the types present keeps them ordered without sorting the
    // particles; there are few, so it stays small.
    let (mut present, mut last) = (BTreeSet::new(), None);
    for &t in kinds {
        if last != Some(t) {
            present.insert(t);
            last = Some(t);
        }
    }
    present.into_iter().collect()
}

/// A swatch legend of `keys` in their order, each entry from `entry(key)`.
fn swatches(title: &str, keys: &[u32], entry: impl Fn(u32) -> (String, [f32; 3])) -> Legend {
    let more = keys.len().saturating_sub(MAX_SWATCHES);
    let entries = keys.iter().take(MAX_SWATCHES).map(|&t| entry(t)).collect();
    Legend::Swatches {
        title: title.to_string(),
        entries,
        more,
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
        let legend = spec.apply(&mut s).unwrap();
        assert_eq!(
            legend,
            Some(Legend::Ramp {
                title: "intensity".into(),
                map: Colormap::Viridis,
                lo: 0.0,
                hi: 10.0
            })
        );
        let c = s.color.clone().unwrap();
        assert_eq!(c[0][..3], Colormap::Viridis.eval(0.0)[..]);
        assert_eq!(c[2][..3], Colormap::Viridis.eval(1.0)[..]);
        // Viridis brightens monotonically (its luminance rises).
        let lum = |c: [f32; 4]| 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
        assert!(lum(c[0]) < lum(c[1]) && lum(c[1]) < lum(c[2]));
        // An explicit range clamps.
        let spec = ColorSpec {
            range: Some((5.0, 10.0)),
            ..spec.clone()
        };
        spec.apply(&mut s).unwrap();
        let c = s.color.unwrap();
        assert_eq!(c[0], c[1], "values below LO take the low end");
    }

    #[test]
    fn elements_take_jmols_colours_and_unknown_labels_their_types() {
        let mut s = set(3);
        s.kind = Some(vec![1, 2, 3]);
        s.kind_labels = Some(vec!["O".into(), "al".into(), "Xx".into()]);
        ColorSpec {
            by: ColorBy::Element,
            ..Default::default()
        }
        .apply(&mut s)
        .unwrap();
        let c = s.color.unwrap();
        // Jmol O is #FF0D0D, Al #BFA6A6 (letter case ignored).
        let lin = |v: u32| srgb_to_linear(v as f32 / 255.0);
        assert_eq!(c[0][..3], [lin(0xFF), lin(0x0D), lin(0x0D)]);
        assert_eq!(c[1][..3], [lin(0xBF), lin(0xA6), lin(0xA6)]);
        assert_eq!(c[2][..3], type_color(3)[..]);
        let mut bare = set(1);
        bare.kind = Some(vec![1]);
        let e = ColorSpec {
            by: ColorBy::Element,
            ..Default::default()
        }
        .apply(&mut bare);
        assert_eq!(e, Err(ColorError::NoElements));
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
