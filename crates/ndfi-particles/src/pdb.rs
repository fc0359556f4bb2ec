//! Protein Data Bank files: PDB (fixed columns) and PDBx/mmCIF (the
//! `_atom_site` table). Both give `ATOM` and `HETATM` records; models
//! (`MODEL`/`ENDMDL`, `pdbx_PDB_model_num`) are frames. Lengths are Å.
//! Each atom's element comes from its element field (PDB columns 77–78,
//! mmCIF `type_symbol`), else from its name; types are the elements in order
//! of first appearance, and radii their van der Waals radii
//! ([`crate::elements`]), or [`UNKNOWN_RADIUS`] where no element matches.

use std::path::Path;

use crate::elements::{element, element_of_atom_name, Element};
use crate::error::{Location, ParticleError, Result};
use crate::limits::Limits;
use crate::options::ReadOptions;
use crate::set::{ListInfo, ParticleSet, SourceInfo};
use crate::text::{self, as_text, clip, line_err, LabelTable, Lines};

/// Radius of an atom no element matches, in Å.
pub const UNKNOWN_RADIUS: f32 = 1.5;

/// Whether `head` starts like a PDB file (its first non-blank record).
pub(crate) fn sniff_pdb(head: &[u8]) -> bool {
    const RECORDS: [&[u8]; 9] = [
        b"HEADER", b"TITLE ", b"REMARK", b"CRYST1", b"MODEL ", b"ATOM  ", b"HETATM", b"COMPND",
        b"EXPDTA",
    ];
    let first = head
        .split(|&b| b == b'\n')
        .find(|l| !l.iter().all(u8::is_ascii_whitespace));
    first.is_some_and(|l| RECORDS.iter().any(|r| l.starts_with(r)))
}

/// Whether `head` starts like an mmCIF file (`data_` after comments).
pub(crate) fn sniff_cif(head: &[u8]) -> bool {
    head.split(|&b| b == b'\n')
        .map(|l| l.trim_ascii())
        .find(|l| !l.is_empty() && !l.starts_with(b"#"))
        .is_some_and(|l| l.starts_with(b"data_"))
}

/// The atoms of one model as they are read.
struct Atoms {
    set: ParticleSet,
    kinds: Vec<u32>,
    radii: Vec<f32>,
    labels: LabelTable,
    hetero: u64,
}

impl Atoms {
    fn new() -> Self {
        Atoms {
            set: ParticleSet::new(),
            kinds: Vec::new(),
            radii: Vec::new(),
            labels: LabelTable::default(),
            hetero: 0,
        }
    }

    /// Adds one atom; `element` is its element if the file or its name tells.
    fn push(
        &mut self,
        p: [f32; 3],
        element: Option<&Element>,
        name: &str,
        limits: &Limits,
    ) -> std::result::Result<(), String> {
        limits.check(self.set.len() as u64 + 1, 20)?;
        self.set.x.push(p[0]);
        self.set.y.push(p[1]);
        self.set.z.push(p[2]);
        self.kinds
            .push(self.labels.kind(element.map_or(name, |e| e.symbol)));
        self.radii.push(element.map_or(UNKNOWN_RADIUS, |e| e.vdw));
        Ok(())
    }

    fn finish(
        mut self,
        format: &str,
        frames: usize,
        frame: usize,
        mut notes: Vec<(String, String)>,
    ) -> ParticleSet {
        let len = self.set.len();
        self.set.kind = Some(self.kinds);
        self.set.radius = Some(self.radii);
        self.set.kind_labels = Some(self.labels.labels().to_vec());
        self.set.lists = vec![ListInfo {
            range: 0..len,
            radius: UNKNOWN_RADIUS,
            color: None,
            description: format!("{format} atoms"),
            stated_bbox: None,
        }];
        notes.push(("types".into(), self.labels.describe()));
        notes.push(("HETATM records".into(), self.hetero.to_string()));
        notes.push((
            "units".into(),
            "Å; radii are van der Waals radii (Alvarez 2013)".into(),
        ));
        self.set.source = SourceInfo {
            format: format.into(),
            version: None,
            frames,
            frame,
            stated_bbox: None,
            notes,
            value_columns: Vec::new(),
        };
        self.set
    }
}

/// A frame other than those the file has.
fn no_such_frame(path: &Path, frame: usize, frames: usize) -> ParticleError {
    ParticleError::format(
        path,
        Location::File,
        format!(
            "model {frame} (0-based) requested, but the file has {frames} model{}",
            if frames == 1 { "" } else { "s" }
        ),
    )
}

pub fn parse(path: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<ParticleSet> {
    let mut lines = Lines::new(bytes);
    let (mut model, mut in_model, mut saw_model) = (0usize, false, false);
    let mut atoms = Atoms::new();
    let mut notes = Vec::new();
    let mut any_atoms = false;
    while let Some(raw) = lines.next_line() {
        let ln = lines.line_no();
        let record = raw.get(..6).unwrap_or(raw);
        match record {
            b"MODEL " | b"MODEL" => {
                if in_model {
                    return Err(line_err(path, ln, "MODEL inside a model (ENDMDL missing)"));
                }
                in_model = true;
                saw_model = true;
            }
            b"ENDMDL" => {
                if !in_model {
                    return Err(line_err(path, ln, "ENDMDL without MODEL"));
                }
                in_model = false;
                model += 1;
            }
            b"CRYST1" if model == opts.frame => {
                notes.push((
                    "cell (CRYST1)".into(),
                    clip(as_text(path, ln, raw)?.get(6..).unwrap_or("").trim()).to_string(),
                ));
            }
            b"ATOM  " | b"HETATM" => {
                any_atoms = true;
                if model != opts.frame {
                    continue;
                }
                let l = as_text(path, ln, raw)?;
                let field = |a: usize, b: usize, what: &str| -> Result<f32> {
                    let t = l
                        .get(a..b.min(l.len()))
                        .filter(|t| !t.trim().is_empty())
                        .ok_or_else(|| {
                            line_err(
                                path,
                                ln,
                                format!("missing {what} coordinate (columns {}–{b})", a + 1),
                            )
                        })?;
                    text::finite_f32(t.trim(), what).map_err(|m| line_err(path, ln, m))
                };
                let p = [
                    field(30, 38, "x")?,
                    field(38, 46, "y")?,
                    field(46, 54, "z")?,
                ];
                let name = l.get(12..16).unwrap_or("").trim();
                let residue = l.get(17..20).unwrap_or("");
                let stated = l.get(76..78).map(str::trim).filter(|s| !s.is_empty());
                let e = match stated {
                    Some(s) => element(s),
                    None => element_of_atom_name(name, residue),
                };
                atoms.hetero += (record == b"HETATM") as u64;
                atoms
                    .push(p, e, stated.unwrap_or(name), &opts.limits)
                    .map_err(|m| line_err(path, ln, m))?;
            }
            _ => {}
        }
    }
    if !any_atoms {
        return Err(ParticleError::format(
            path,
            Location::File,
            "no ATOM or HETATM records",
        ));
    }
    if in_model && model == opts.frame {
        return Err(line_err(
            path,
            lines.line_no(),
            format!("model {model} has no ENDMDL: the file is cut off"),
        ));
    }
    // Without MODEL records the atoms are one model.
    let models = if saw_model { model } else { 1 };
    if opts.frame >= models {
        return Err(no_such_frame(path, opts.frame, models));
    }
    Ok(atoms.finish("PDB", models, opts.frame, notes))
}

/// The tokens of one mmCIF data line: whitespace-separated, `'…'` and
/// `"…"` quoted (a quote ends a value only before whitespace).
fn cif_tokens<'a>(line: &'a str, out: &mut Vec<&'a str>) -> std::result::Result<(), String> {
    let b = line.as_bytes();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_whitespace() {
            i += 1;
            continue;
        }
        if b[i] == b'#' {
            break;
        }
        if b[i] == b'\'' || b[i] == b'"' {
            let q = b[i];
            let start = i + 1;
            let mut j = start;
            loop {
                match b.get(j) {
                    None => return Err(format!("unterminated quoted value at column {}", start)),
                    Some(&c) if c == q && b.get(j + 1).is_none_or(|n| n.is_ascii_whitespace()) => {
                        break
                    }
                    Some(_) => j += 1,
                }
            }
            out.push(&line[start..j]);
            i = j + 1;
        } else {
            let start = i;
            while i < b.len() && !b[i].is_ascii_whitespace() {
                i += 1;
            }
            out.push(&line[start..i]);
        }
    }
    Ok(())
}

pub fn parse_cif(path: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<ParticleSet> {
    let mut lines = Lines::new(bytes);
    // Find the `_atom_site` loop: `loop_` then its `_atom_site.` names; the
    // first line after them is the first row.
    let mut names: Vec<String> = Vec::new();
    let (mut header_line, mut in_loop) = (0, false);
    let mut first_row = None;
    while let Some(raw) = lines.next_line() {
        let ln = lines.line_no();
        let l = as_text(path, ln, raw)?.trim();
        if let Some(name) = l.strip_prefix("_atom_site.").filter(|_| in_loop) {
            names.push(name.split_whitespace().next().unwrap_or("").to_string());
            header_line = ln;
        } else if !names.is_empty() {
            first_row = Some((raw, ln));
            break;
        } else {
            in_loop = l == "loop_" || (in_loop && l.is_empty());
        }
    }
    if names.is_empty() {
        return Err(ParticleError::format(
            path,
            Location::File,
            "no `_atom_site` loop (an mmCIF file's atoms)",
        ));
    }
    let col = |n: &str| names.iter().position(|c| c == n);
    let need = |n: &str| {
        col(n).ok_or_else(|| {
            line_err(
                path,
                header_line,
                format!("the `_atom_site` loop has no `{n}` column"),
            )
        })
    };
    let (cx, cy, cz) = (need("Cartn_x")?, need("Cartn_y")?, need("Cartn_z")?);
    let symbol = col("type_symbol");
    let atom_name = col("label_atom_id").or(col("auth_atom_id"));
    let residue = col("label_comp_id").or(col("auth_comp_id"));
    let group = col("group_PDB");
    let model_col = col("pdbx_PDB_model_num");
    let mut atoms = Atoms::new();
    let mut models: Vec<&str> = Vec::new();
    // Rows may wrap onto several lines: tokens are gathered until a row is whole.
    let mut row: Vec<&str> = Vec::new();
    let mut row_line = 0;
    let mut next = first_row;
    while let Some((raw, ln)) = next
        .take()
        .or_else(|| Some((lines.next_line()?, lines.line_no())))
    {
        let l = as_text(path, ln, raw)?;
        let t = l.trim_start();
        if t.starts_with("loop_")
            || t.starts_with('_')
            || t.starts_with("data_")
            || (t.starts_with('#') && row.is_empty())
        {
            break;
        }
        if t.starts_with(';') {
            return Err(line_err(
                path,
                ln,
                "multi-line (;) values in `_atom_site` are not supported",
            ));
        }
        if row.is_empty() {
            row_line = ln;
        }
        cif_tokens(l, &mut row).map_err(|m| line_err(path, ln, m))?;
        if row.len() < names.len() {
            continue;
        }
        if row.len() > names.len() {
            return Err(line_err(
                path,
                row_line,
                format!("row has {} values for {} columns", row.len(), names.len()),
            ));
        }
        let model = model_col.map_or("1", |c| row[c]);
        if models.last() != Some(&model) {
            if models.contains(&model) {
                return Err(line_err(
                    path,
                    row_line,
                    format!("model {model} appears again after another model"),
                ));
            }
            models.push(model);
        }
        if models.len() - 1 == opts.frame {
            let coord = |c: usize, what: &str| -> Result<f32> {
                let v = row[c];
                if v == "?" || v == "." {
                    return Err(line_err(
                        path,
                        row_line,
                        format!("missing {what} coordinate (`{v}`)"),
                    ));
                }
                text::finite_f32(v, what).map_err(|m| line_err(path, row_line, m))
            };
            let p = [
                coord(cx, "Cartn_x")?,
                coord(cy, "Cartn_y")?,
                coord(cz, "Cartn_z")?,
            ];
            let name = atom_name.map_or("", |c| row[c]);
            let stated = symbol.map(|c| row[c]).filter(|s| *s != "?" && *s != ".");
            let e = match stated {
                Some(s) => element(s),
                None => element_of_atom_name(name, residue.map_or("", |c| row[c])),
            };
            atoms.hetero += group.is_some_and(|g| row[g] == "HETATM") as u64;
            atoms
                .push(p, e, stated.unwrap_or(name), &opts.limits)
                .map_err(|m| line_err(path, row_line, m))?;
        }
        row.clear();
    }
    if !row.is_empty() {
        return Err(line_err(
            path,
            row_line,
            format!(
                "the last row has {} of {} values: the file is cut off",
                row.len(),
                names.len()
            ),
        ));
    }
    if opts.frame >= models.len() {
        return Err(no_such_frame(path, opts.frame, models.len()));
    }
    Ok(atoms.finish("mmCIF", models.len(), opts.frame, Vec::new()))
}
