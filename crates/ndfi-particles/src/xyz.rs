//! XYZ and extended XYZ, one or many frames concatenated.
//!
//! A frame is a line with the atom count, a comment line, and one line per
//! atom. Plain XYZ lines are `label x y z [anything]`. In extended XYZ the
//! comment holds `key=value` pairs (values may be `"quoted"` or `{braced}`):
//! `Properties=name:type:count:...` lays out the columns (`species:S:1`,
//! `pos:R:3`, optionally `radius:R:1`), `Lattice="ax ay az bx by bz cx cy cz"`
//! gives the cell. A comment with `Lattice` but no `Properties` uses the
//! extended XYZ default `species:S:1:pos:R:3`.
//!
//! Other numeric properties (`R`, `I`; `forces:R:3` gives `forces[0]`…
//! `forces[2]`) are skipped, except the one [`ReadOptions::column`] names,
//! which is kept as [`crate::ParticleSet::column`]; plain XYZ names none.
//!
//! Labels become 1-based types in order of first appearance. Without a radius
//! column, known elements get their van der Waals radius (Å, table below)
//! and anything else [`DEFAULT_RADIUS`]; a note says which.

use std::path::Path;

use crate::error::{Location, ParticleError, Result};
use crate::options::{ReadOptions, DEFAULT_RADIUS};
use crate::set::{ListInfo, ParticleSet, SourceInfo};
use crate::text::{self, clip, line_err, Cell, Column, Lines};

/// Most columns a Properties spec may declare (guards the per-column tables).
const MAX_COLUMNS: usize = 4096;

/// Parses a whole file already in memory. `path` names the file in errors.
pub fn parse(path: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<ParticleSet> {
    let mut lines = Lines::new(bytes);
    let mut frames = 0usize;
    let mut set = None;
    let mut cut_off = None;
    while let Some(l) = lines.next_nonblank(path)? {
        let ln = lines.line_no();
        let n = text::count(l, "atom count").map_err(|m| {
            let what = if frames == 0 {
                "the first line of an XYZ file must be the atom count"
            } else {
                "expected the atom count of the next frame (or the previous frame has more atom lines than its count)"
            };
            line_err(path, ln, format!("{what}: {m}"))
        })?;
        if frames == opts.frame {
            set = Some(parse_frame(path, &mut lines, opts, n, ln)?);
        } else {
            let want = n.saturating_add(1);
            if lines.skip(want) < want {
                // A trajectory cut off mid-write: the frames before the cut still count.
                cut_off = Some(ln);
                break;
            }
        }
        frames += 1;
    }
    let Some(mut set) = set else {
        let cut = cut_off.map_or(String::new(), |l| {
            format!(" (and an incomplete one starting at line {l})")
        });
        if frames == 0 && cut_off.is_none() {
            return Err(line_err(path, 1, "empty file: no XYZ atom count"));
        }
        return Err(ParticleError::format(
            path,
            Location::File,
            format!(
                "frame {} (0-based) requested, but the file has {frames} complete frame{}{cut}",
                opts.frame,
                if frames == 1 { "" } else { "s" }
            ),
        ));
    };
    if let Some(l) = cut_off {
        set.source.notes.push((
            "incomplete frame".into(),
            format!("frame starting at line {l} is cut off and was not counted"),
        ));
    }
    set.source.frames = frames;
    set.source.frame = opts.frame;
    Ok(set)
}

/// Column layout of a frame, from its comment line.
struct Layout {
    names: Vec<String>,
    columns: Vec<Column>,
    extended: bool,
    cell: Option<Cell>,
    notes: Vec<(String, String)>,
    /// Indices of the numeric (`R`, `I`) columns no role reads: what
    /// `--color-by NAME` may colour by.
    values: Vec<usize>,
}

fn parse_frame(
    path: &Path,
    lines: &mut Lines,
    opts: &ReadOptions,
    n: u64,
    count_line: u64,
) -> Result<ParticleSet> {
    let Some(comment) = lines.next_line() else {
        return Err(line_err(
            path,
            count_line + 1,
            "file ends before the comment line",
        ));
    };
    let comment_line = lines.line_no();
    // A plain comment is free text and may be in any encoding.
    let comment = String::from_utf8_lossy(comment);
    let mut layout = layout(&comment).map_err(|m| line_err(path, comment_line, m))?;
    if let Some(want) = &opts.column {
        text::choose_value_column(&layout.names, &mut layout.columns, &layout.values, want)
            .map_err(|m| line_err(path, comment_line, m))?;
    }
    let table = text::Table {
        names: &layout.names,
        columns: &layout.columns,
        cell: None,
        extra_ok: !layout.extended,
    };
    let rows = text::read_rows(path, lines, &opts.limits, (n, count_line), &table)?;
    let mut set = rows.set;
    let mut notes = layout.notes;
    let has_labels = layout.columns.contains(&Column::Label);
    if has_labels {
        notes.push(("types".into(), rows.labels.describe()));
        set.kind_labels = Some(rows.labels.labels().to_vec());
    }
    if set.radius.is_some() {
        notes.push(("radius".into(), "from the radius column".into()));
    } else if has_labels {
        radii_from_elements(&mut set, rows.labels.labels(), &mut notes);
    } else {
        notes.push((
            "radius".into(),
            format!("no radius column or species: default {DEFAULT_RADIUS}, use --radius"),
        ));
    }
    let count = set.len();
    set.lists.push(ListInfo {
        range: 0..count,
        radius: DEFAULT_RADIUS,
        color: None,
        description: if layout.extended {
            format!("extended XYZ {}", layout.names.join(" "))
        } else {
            "XYZ label x y z".into()
        },
        stated_bbox: None,
    });
    set.source = SourceInfo {
        format: if layout.extended {
            "extended XYZ".into()
        } else {
            "XYZ".into()
        },
        version: None,
        frames: 0,
        frame: 0,
        stated_bbox: layout.cell.as_ref().map(Cell::bounding_box),
        notes,
        value_columns: layout
            .values
            .iter()
            .map(|&i| layout.names[i].clone())
            .collect(),
    };
    Ok(set)
}

/// Per-particle radii from the element table; labels it lacks get
/// [`DEFAULT_RADIUS`]. `labels[k - 1]` is the label of type `k`.
fn radii_from_elements(
    set: &mut ParticleSet,
    labels: &[String],
    notes: &mut Vec<(String, String)>,
) {
    // The one element table (radii and colours alike).
    let table: Vec<Option<f32>> = labels
        .iter()
        .map(|l| crate::elements::element(l).map(|e| e.vdw))
        .collect();
    let unknown: Vec<&str> = labels
        .iter()
        .zip(&table)
        .filter(|(_, r)| r.is_none())
        .map(|(l, _)| l.as_str())
        .collect();
    if unknown.len() == labels.len() {
        notes.push((
            "radius".into(),
            format!(
                "no radius column and no known element: default {DEFAULT_RADIUS}, use --radius or --radius-by-type"
            ),
        ));
        return;
    }
    let kinds = set.kind.as_ref().expect("labels give kinds");
    set.radius = Some(
        kinds
            .iter()
            .map(|&k| table[k as usize - 1].unwrap_or(DEFAULT_RADIUS))
            .collect(),
    );
    let mut note = "van der Waals radii in Å (Alvarez 2013)".to_string();
    if !unknown.is_empty() {
        note += &format!(
            "; default {DEFAULT_RADIUS} for {} (not in the table), use --radius-by-type",
            unknown.join(" ")
        );
    }
    notes.push(("radius".into(), note));
}

fn layout(comment: &str) -> std::result::Result<Layout, String> {
    let plain = || Layout {
        names: ["label", "x", "y", "z"].map(String::from).to_vec(),
        columns: vec![
            Column::Label,
            Column::Pos(0),
            Column::Pos(1),
            Column::Pos(2),
        ],
        extended: false,
        cell: None,
        notes: Vec::new(),
        values: Vec::new(),
    };
    let key = |k: &str| {
        let lower = comment.to_ascii_lowercase();
        lower.contains(&format!("{k}="))
    };
    let pairs = match key_values(comment) {
        Ok(p) => p,
        // Free-text comments need not parse; a broken extended header must not pass silently.
        Err(e) if key("properties") || key("lattice") => return Err(e),
        Err(_) => return Ok(plain()),
    };
    let get = |k: &str| {
        pairs
            .iter()
            .find(|(key, _)| key.eq_ignore_ascii_case(k))
            .map(|(_, v)| v.as_str())
    };
    let (properties, lattice) = (get("Properties"), get("Lattice"));
    if properties.is_none() && lattice.is_none() {
        return Ok(plain());
    }
    let mut layout = properties_layout(properties.unwrap_or("species:S:1:pos:R:3"))?;
    if let Some(lat) = lattice {
        let v = numbers::<9>(lat, "Lattice")?;
        let origin = match get("Origin") {
            Some(o) => numbers::<3>(o, "Origin")?,
            None => [0.0; 3],
        };
        layout.cell = Some(Cell {
            origin,
            edges: [0, 1, 2].map(|r| [v[3 * r], v[3 * r + 1], v[3 * r + 2]]),
        });
        layout
            .notes
            .push(("lattice".into(), lat.trim().to_string()));
    }
    if let Some(pbc) = get("pbc") {
        layout.notes.push(("pbc".into(), pbc.trim().to_string()));
    }
    Ok(layout)
}

/// `N` finite numbers separated by whitespace.
fn numbers<const N: usize>(s: &str, key: &str) -> std::result::Result<[f64; N], String> {
    let toks: Vec<&str> = s.split_ascii_whitespace().collect();
    if toks.len() != N {
        return Err(format!("{key} has {} numbers, expected {N}", toks.len()));
    }
    let mut out = [0.0; N];
    for (o, t) in out.iter_mut().zip(toks) {
        *o = text::finite_f64(t, key)?;
    }
    Ok(out)
}

/// Columns of a `Properties=name:type:count:...` spec.
fn properties_layout(spec: &str) -> std::result::Result<Layout, String> {
    let parts: Vec<&str> = spec.split(':').collect();
    if !parts.len().is_multiple_of(3) {
        return Err(format!(
            "Properties `{}` is not a list of name:type:count triples",
            clip(spec)
        ));
    }
    let (mut names, mut columns, mut ignored) = (Vec::new(), Vec::new(), Vec::new());
    let mut values = Vec::new();
    for p in parts.chunks_exact(3) {
        let (name, ty) = (p[0], p[1]);
        let count: usize = match p[2].parse() {
            Ok(c) if c > 0 && names.len() + c <= MAX_COLUMNS => c,
            _ => {
                return Err(format!(
                    "Properties count `{}` of `{name}` is not a column count from 1 to {MAX_COLUMNS} in all",
                    clip(p[2])
                ))
            }
        };
        if !["S", "R", "I", "L"].contains(&ty) {
            return Err(format!(
                "Properties type `{}` of `{name}` is not S, R, I or L",
                clip(ty)
            ));
        }
        let lower = name.to_ascii_lowercase();
        let role: fn(usize) -> Column = match (lower.as_str(), ty, count) {
            ("pos", "R", 3) => |k| Column::Pos(k),
            ("pos", ..) => return Err(format!("Properties `pos` is {ty}:{count}, expected R:3")),
            ("species", "S", 1) if !columns.contains(&Column::Label) => |_| Column::Label,
            ("radius" | "radii", "R", 1) if !columns.contains(&Column::Radius) => {
                |_| Column::Radius
            }
            _ => {
                ignored.push(name.to_string());
                |_| Column::Ignore
            }
        };
        for k in 0..count {
            if role(k) == Column::Ignore && ["R", "I"].contains(&ty) {
                values.push(columns.len());
            }
            columns.push(role(k));
            names.push(if count == 1 {
                name.to_string()
            } else {
                format!("{name}[{k}]")
            });
        }
    }
    if !columns.contains(&Column::Pos(0)) {
        return Err("Properties has no `pos:R:3` column".into());
    }
    let mut notes = vec![("properties".into(), spec.to_string())];
    if !ignored.is_empty() {
        notes.push(("ignored columns".into(), ignored.join(" ")));
    }
    let listed: Vec<&str> = values.iter().map(|&i: &usize| names[i].as_str()).collect();
    notes.push(text::value_columns_note(&listed));
    Ok(Layout {
        names,
        columns,
        extended: true,
        cell: None,
        notes,
        values,
    })
}

/// Splits an extended XYZ comment into `key=value` pairs. Values are bare
/// words, `"double quoted"` (with `\"` and `\\` escapes) or `{braced}`; a key
/// without `=` is a flag with an empty value.
fn key_values(s: &str) -> std::result::Result<Vec<(String, String)>, String> {
    let mut out = Vec::new();
    let mut it = s.char_indices().peekable();
    let skip_ws = |it: &mut std::iter::Peekable<std::str::CharIndices>| {
        while it.next_if(|(_, c)| c.is_whitespace()).is_some() {}
    };
    loop {
        skip_ws(&mut it);
        let Some(&(start, _)) = it.peek() else {
            return Ok(out);
        };
        while it
            .next_if(|(_, c)| !c.is_whitespace() && *c != '=')
            .is_some()
        {}
        let end = it.peek().map_or(s.len(), |(i, _)| *i);
        let key = &s[start..end];
        skip_ws(&mut it);
        if it.next_if(|(_, c)| *c == '=').is_none() {
            if key.is_empty() {
                return Err("`=` without a key".into());
            }
            out.push((key.to_string(), String::new()));
            continue;
        }
        if key.is_empty() {
            return Err("`=` without a key".into());
        }
        skip_ws(&mut it);
        let mut value = String::new();
        match it.peek().map(|(_, c)| *c) {
            Some('"') => {
                it.next();
                loop {
                    match it.next() {
                        Some((_, '"')) => break,
                        Some((_, '\\')) => match it.next() {
                            Some((_, c)) => value.push(c),
                            None => return Err(format!("unterminated quote in `{key}`")),
                        },
                        Some((_, c)) => value.push(c),
                        None => return Err(format!("unterminated quote in `{key}`")),
                    }
                }
            }
            Some('{') => {
                it.next();
                loop {
                    match it.next() {
                        Some((_, '}')) => break,
                        Some((_, c)) => value.push(c),
                        None => return Err(format!("unterminated `{{` in `{key}`")),
                    }
                }
            }
            _ => {
                while let Some((_, c)) = it.next_if(|(_, c)| !c.is_whitespace()) {
                    value.push(c);
                }
            }
        }
        out.push((key.to_string(), value));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_values_handle_quotes_braces_and_flags() {
        let kv = key_values(r#"Lattice="1 0 0" pbc = {T T F} name="a \"b\"" flag e=-1.5"#).unwrap();
        let want = [
            ("Lattice", "1 0 0"),
            ("pbc", "T T F"),
            ("name", "a \"b\""),
            ("flag", ""),
            ("e", "-1.5"),
        ];
        assert_eq!(kv.len(), want.len());
        for ((k, v), (wk, wv)) in kv.iter().zip(want) {
            assert_eq!((k.as_str(), v.as_str()), (wk, wv));
        }
        assert!(key_values(r#"Lattice="1 2"#).is_err());
        assert!(key_values("=3").is_err());
    }

    #[test]
    fn properties_spec_maps_columns() {
        let l = properties_layout("species:S:1:pos:R:3:forces:R:3:radius:R:1").unwrap();
        assert_eq!(l.columns.len(), 8);
        assert_eq!(l.columns[0], Column::Label);
        assert_eq!(
            l.columns[1..4],
            [Column::Pos(0), Column::Pos(1), Column::Pos(2)]
        );
        assert_eq!(l.columns[4..7], [Column::Ignore; 3]);
        assert_eq!(l.columns[7], Column::Radius);
        assert_eq!(l.names[5], "forces[1]");
        assert!(properties_layout("species:S:1").is_err());
        assert!(properties_layout("pos:R:2").is_err());
        assert!(properties_layout("pos:R:3:x:Q:1").is_err());
        assert!(properties_layout("pos:R:3:x:R:99999999999").is_err());
        assert!(properties_layout("pos:R").is_err());
    }
}
