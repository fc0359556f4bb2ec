//! What every reader is asked for: [`ReadOptions`] (frame, limits, radius
//! rule, value column, share, topology) and the [`DEFAULT_RADIUS`] of formats
//! that store none.
//!
//! These live apart from the dispatch in `read.rs` so that the format readers
//! and the dispatch both import them from here, and no reader imports the
//! module that calls it.

use std::path::Path;

use crate::error::{ParticleError, Result};
use crate::limits::Limits;
use crate::set::{ParticleSet, Share};

/// Radius assumed for formats that store none, when the user gives none.
pub const DEFAULT_RADIUS: f32 = 0.5;

/// Options every reader understands.
#[derive(Clone, Debug, Default)]
pub struct ReadOptions {
    /// Frame (MMPLD) or timestep (LAMMPS, XYZ) to read, 0-based.
    pub frame: usize,
    pub limits: Limits,
    /// Radius overrides, applied after reading.
    pub radius: RadiusRule,
    /// A per-particle column of a text file to keep as
    /// [`ParticleSet::column`] (`--color-by NAME`): a LAMMPS dump column
    /// (`c_pe`, `vx`) or an extended-XYZ numeric property; the others are
    /// skipped, so memory grows by one value a particle. An unknown name is
    /// an error listing the file's columns.
    pub column: Option<String>,
    /// Keep only this process's share of the particles (a distributed
    /// bake). MMPLD decodes only the share's records; text formats are
    /// parsed whole and then cut.
    pub share: Option<Share>,
    /// The atoms of a positions-only trajectory (XTC, DCD): a `.gro`, `.pdb` or
    /// `.cif` file whose first frame gives their elements and radii.
    pub topology: Option<std::path::PathBuf>,
}

/// How radii are assigned after reading: `global` replaces every radius;
/// `by_type` replaces the radius of particles of the listed atom types.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RadiusRule {
    pub global: Option<f32>,
    pub by_type: Vec<(TypeKey, f32)>,
}

/// Which particles a `--radius-by-type` pair names: a type number, or a
/// type's label (an element symbol, any letter case) in files whose types
/// are labelled (PDB, mmCIF, GRO, XYZ species, a LAMMPS `element` column).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TypeKey {
    Number(u32),
    Label(String),
}

impl std::fmt::Display for TypeKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TypeKey::Number(n) => write!(f, "{n}"),
            TypeKey::Label(l) => f.write_str(l),
        }
    }
}

impl RadiusRule {
    pub fn is_empty(&self) -> bool {
        self.global.is_none() && self.by_type.is_empty()
    }

    /// Parses `1:1.43,2:0.7` or `C:1.7,O:1.52` (type:radius pairs; a type
    /// is a number or a label).
    pub fn parse_by_type(s: &str) -> std::result::Result<Vec<(TypeKey, f32)>, String> {
        s.split(',')
            .filter(|p| !p.trim().is_empty())
            .map(|pair| {
                let (t, r) = pair
                    .split_once(':')
                    .ok_or_else(|| format!("`{pair}` is not TYPE:RADIUS"))?;
                let t = t.trim();
                let key = match t.parse::<u32>() {
                    Ok(n) => TypeKey::Number(n),
                    Err(_)
                        if !t.is_empty()
                            && t.chars()
                                .all(|c| c.is_ascii_alphanumeric() || "+-_'".contains(c)) =>
                    {
                        TypeKey::Label(t.to_string())
                    }
                    Err(_) => {
                        return Err(format!("`{t}` is neither a type number nor a type label"))
                    }
                };
                let r: f32 = r
                    .trim()
                    .parse()
                    .map_err(|_| format!("`{r}` is not a radius"))?;
                if !(r.is_finite() && r > 0.0) {
                    return Err(format!("radius {r} for type {t} must be positive"));
                }
                Ok((key, r))
            })
            .collect()
    }

    /// Applies the rule to `set`. Fails if `by_type` is given but the set has
    /// no types, or names a label the set's types do not have.
    pub fn apply(&self, set: &mut ParticleSet, path: &Path) -> Result<()> {
        if let Some(r) = self.global {
            set.set_global_radius(r);
        }
        if self.by_type.is_empty() {
            return Ok(());
        }
        let Some(kinds) = set.kind.clone() else {
            return Err(ParticleError::Unsupported {
                path: path.into(),
                message: "--radius-by-type needs atom types, and this file has none".into(),
            });
        };
        // Labels to type numbers, through the set's labels.
        let labels = set.kind_labels.clone().unwrap_or_default();
        let mut numbered = Vec::with_capacity(self.by_type.len());
        for (key, r) in &self.by_type {
            match key {
                TypeKey::Number(n) => numbered.push((*n, *r)),
                TypeKey::Label(l) => {
                    let found: Vec<u32> = (1..=labels.len() as u32)
                        .filter(|&t| labels[t as usize - 1].eq_ignore_ascii_case(l))
                        .collect();
                    if found.is_empty() {
                        return Err(ParticleError::Unsupported {
                            path: path.into(),
                            message: format!(
                                "--radius-by-type: no type is labelled `{l}` (the types: {})",
                                if labels.is_empty() {
                                    "unlabelled".to_string()
                                } else {
                                    labels.join(", ")
                                }
                            ),
                        });
                    }
                    numbered.extend(found.into_iter().map(|t| (t, *r)));
                }
            }
        }
        set.materialize_radii();
        let radii = set.radius.as_mut().expect("materialized");
        for (r, k) in radii.iter_mut().zip(kinds) {
            if let Some((_, v)) = numbered.iter().find(|(t, _)| *t == k) {
                *r = *v;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_by_type_accepts_pairs_and_rejects_garbage() {
        assert_eq!(
            RadiusRule::parse_by_type("1:1.43, 2:0.7, Fe:1.26").unwrap(),
            vec![
                (TypeKey::Number(1), 1.43),
                (TypeKey::Number(2), 0.7),
                (TypeKey::Label("Fe".into()), 1.26)
            ]
        );
        assert!(RadiusRule::parse_by_type("1=1.43").is_err());
        assert!(RadiusRule::parse_by_type("x y:1").is_err());
        assert!(RadiusRule::parse_by_type("1:-2").is_err());
    }

    #[test]
    fn by_type_rule_sets_radii_per_type() {
        let mut s = ParticleSet::from_positions(&[[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], 0.5);
        s.kind = Some(vec![1, 2, 3]);
        let rule = RadiusRule {
            global: None,
            by_type: vec![(TypeKey::Number(1), 1.43), (TypeKey::Number(2), 0.7)],
        };
        rule.apply(&mut s, Path::new("m")).unwrap();
        assert_eq!(s.radii().as_ref(), &[1.43, 0.7, 0.5]);
    }
}
