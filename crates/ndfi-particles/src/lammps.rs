//! LAMMPS dump text (`dump atom`, `dump custom`), one or many timesteps.
//!
//! A timestep is `ITEM: TIMESTEP`, `ITEM: NUMBER OF ATOMS`, `ITEM: BOX BOUNDS`
//! and `ITEM: ATOMS <columns>` followed by one line per atom. Other items
//! (`ITEM: UNITS`, `ITEM: TIME`) are skipped with their value lines.
//!
//! Positions come from the first complete column triple of `x y z`
//! (as written), `xu yu zu` (unwrapped), `xs ys zs` or `xsu ysu zsu`
//! (scaled by the box, triclinic tilt included). Wrapped `x` wins when several
//! are present because it keeps a periodic system inside its box. `radius`
//! wins over `diameter`; `type` becomes [`ParticleSet::kind`] (an `element`
//! column is mapped to 1-based types when `type` is absent, and names the
//! types beside it; where one type holds several elements each atom keeps
//! its own, [`ParticleSet::elements`]). Of the other columns (`c_pe`, `vx`,
//! `q`, …) only the one named by [`ReadOptions::column`] is read, into
//! [`ParticleSet::column`]; a note lists them all for `ndfi info`.
//!
//! Order: with an `id` column the atoms are stably sorted by id, so the set
//! does not depend on the MPI rank order a parallel run wrote them in (equal
//! ids keep file order); without one, file order is kept.
//!
//! Only the chosen timestep is parsed. The others are found by searching for
//! `ITEM: TIMESTEP` at line starts, so a trajectory cut off mid-write still
//! reads at every complete timestep before the cut.

use std::path::Path;

use crate::error::{Location, ParticleError, Result};
use crate::options::{ReadOptions, DEFAULT_RADIUS};
use crate::set::{Elements, ListInfo, ParticleSet, SourceInfo};
use crate::text::{self, clip, line_err, Cell, Column, Lines};

const TIMESTEP: &[u8] = b"ITEM: TIMESTEP";

/// Parses a whole file already in memory. `path` names the file in errors.
pub fn parse(path: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<ParticleSet> {
    let frames = find_timesteps(path, bytes)?;
    let Some(&(start, lines_before)) = frames.get(opts.frame) else {
        return Err(ParticleError::format(
            path,
            Location::File,
            format!(
                "timestep {} (0-based) requested, but the file has {} timestep{}",
                opts.frame,
                frames.len(),
                if frames.len() == 1 { "" } else { "s" }
            ),
        ));
    };
    let end = frames.get(opts.frame + 1).map_or(bytes.len(), |f| f.0);
    let mut lines = Lines::new(&bytes[..end]);
    lines.seek(start, lines_before);
    let mut set = parse_timestep(path, &mut lines, opts)?;
    set.source.frames = frames.len();
    set.source.frame = opts.frame;
    Ok(set)
}

/// Byte offset and preceding line count of every `ITEM: TIMESTEP` line.
/// Anything before the first one must be blank or other `ITEM:` sections.
fn find_timesteps(path: &Path, bytes: &[u8]) -> Result<Vec<(usize, u64)>> {
    let mut frames = Vec::new();
    let (mut counted_to, mut newlines) = (0usize, 0u64);
    for pos in memchr::memmem::find_iter(bytes, TIMESTEP) {
        if pos > 0 && bytes[pos - 1] != b'\n' {
            continue;
        }
        newlines += memchr::memchr_iter(b'\n', &bytes[counted_to..pos]).count() as u64;
        counted_to = pos;
        frames.push((pos, newlines));
    }
    let head_end = frames.first().map_or(bytes.len(), |f| f.0);
    let mut head = Lines::new(&bytes[..head_end]);
    match head.next_nonblank(path)? {
        Some(l) if !l.starts_with("ITEM:") => Err(line_err(
            path,
            head.line_no(),
            format!("expected `ITEM: TIMESTEP`, found `{}`", clip(l)),
        )),
        _ if frames.is_empty() => Err(line_err(
            path,
            head.line_no().max(1),
            "no `ITEM: TIMESTEP` section: not a LAMMPS dump",
        )),
        _ => Ok(frames),
    }
}

/// Reads the three lines after `ITEM: BOX BOUNDS <flags>`. Returns the cell,
/// the bounding box as written (min xyz, max xyz) and notes.
fn parse_box(
    path: &Path,
    lines: &mut Lines,
    flags: &str,
    notes: &mut Vec<(String, String)>,
) -> Result<(Cell, [f32; 6])> {
    let flags: Vec<&str> = flags.split_ascii_whitespace().collect();
    let general = flags.contains(&"abc") && flags.contains(&"origin");
    let tilted = !general && flags.contains(&"xy");
    let width = if general {
        4
    } else if tilted {
        3
    } else {
        2
    };
    let names: [[&str; 4]; 3] = if general {
        [
            ["ax", "ay", "az", "origin x"],
            ["bx", "by", "bz", "origin y"],
            ["cx", "cy", "cz", "origin z"],
        ]
    } else {
        [
            ["xlo", "xhi", "xy", ""],
            ["ylo", "yhi", "xz", ""],
            ["zlo", "zhi", "yz", ""],
        ]
    };
    let mut v = [[0.0f64; 4]; 3];
    for (row, names) in v.iter_mut().zip(names) {
        let Some(l) = lines.next_line() else {
            return Err(line_err(
                path,
                lines.line_no() + 1,
                "file ends inside ITEM: BOX BOUNDS",
            ));
        };
        let ln = lines.line_no();
        let l = text::as_text(path, ln, l)?;
        let mut toks = l.split_ascii_whitespace();
        for (k, name) in names.iter().take(width).enumerate() {
            let t = toks.next().ok_or_else(|| {
                line_err(
                    path,
                    ln,
                    format!("box bounds line lacks `{name}` ({width} values expected)"),
                )
            })?;
            row[k] = text::finite_f64(t, name).map_err(|m| line_err(path, ln, m))?;
        }
        if toks.next().is_some() {
            return Err(line_err(
                path,
                ln,
                format!("box bounds line has more than {width} values"),
            ));
        }
    }
    let boundary: Vec<&str> = flags
        .iter()
        .copied()
        .filter(|f| !["xy", "xz", "yz", "abc", "origin"].contains(f))
        .collect();
    if !boundary.is_empty() {
        notes.push(("boundary".into(), boundary.join(" ")));
    }
    if general {
        let origin = [v[0][3], v[1][3], v[2][3]];
        let edges = [0, 1, 2].map(|r| [v[r][0], v[r][1], v[r][2]]);
        let cell = Cell { origin, edges };
        notes.push(("box".into(), "general triclinic (abc origin)".into()));
        let bbox = cell.bounding_box();
        return Ok((cell, bbox));
    }
    let bound = [v[0][0], v[1][0], v[2][0], v[0][1], v[1][1], v[2][1]];
    let [xy, xz, yz] = if tilted {
        [v[0][2], v[1][2], v[2][2]]
    } else {
        [0.0; 3]
    };
    // A tilted dump states the bounding box of the cell; LAMMPS (Howto
    // triclinic) recovers the cell from it by removing the tilt extents.
    let xlo = bound[0] - 0f64.min(xy).min(xz).min(xy + xz);
    let xhi = bound[3] - 0f64.max(xy).max(xz).max(xy + xz);
    let ylo = bound[1] - 0f64.min(yz);
    let yhi = bound[4] - 0f64.max(yz);
    let (zlo, zhi) = (bound[2], bound[5]);
    notes.push((
        "box".into(),
        if tilted {
            format!("triclinic, tilt xy={xy} xz={xz} yz={yz}")
        } else {
            "orthogonal".into()
        },
    ));
    let cell = Cell {
        origin: [xlo, ylo, zlo],
        edges: [
            [xhi - xlo, 0.0, 0.0],
            [xy, yhi - ylo, 0.0],
            [xz, yz, zhi - zlo],
        ],
    };
    Ok((cell, bound.map(|c| c as f32)))
}

/// Position column conventions in order of preference, and whether they are scaled.
const POSITION_SETS: [([&str; 3], bool); 4] = [
    (["x", "y", "z"], false),
    (["xu", "yu", "zu"], false),
    (["xs", "ys", "zs"], true),
    (["xsu", "ysu", "zsu"], true),
];

fn parse_timestep(path: &Path, lines: &mut Lines, opts: &ReadOptions) -> Result<ParticleSet> {
    lines.next_line(); // the ITEM: TIMESTEP line, found by the scan
    let header = lines.line_no();
    let Some(l) = lines.next_line() else {
        return Err(line_err(
            path,
            header + 1,
            "file ends before the TIMESTEP value",
        ));
    };
    let l = text::as_text(path, lines.line_no(), l)?.trim();
    let timestep: u64 = l.parse().map_err(|_| {
        line_err(
            path,
            lines.line_no(),
            format!("TIMESTEP value `{}` is not a non-negative integer", clip(l)),
        )
    })?;
    let mut notes = vec![("timestep".to_string(), timestep.to_string())];
    let mut count: Option<(u64, u64)> = None;
    let mut cell: Option<(Cell, [f32; 6])> = None;
    loop {
        let Some(l) = lines.next_nonblank(path)? else {
            return Err(line_err(
                path,
                header,
                format!("timestep {timestep} starting here has no `ITEM: ATOMS` section"),
            ));
        };
        let ln = lines.line_no();
        let Some(item) = l.strip_prefix("ITEM:") else {
            return Err(line_err(
                path,
                ln,
                format!("expected an `ITEM:` header, found `{}`", clip(l)),
            ));
        };
        let item = item.trim();
        if item == "NUMBER OF ATOMS" {
            let Some(v) = lines.next_line() else {
                return Err(line_err(
                    path,
                    ln + 1,
                    "file ends before the NUMBER OF ATOMS value",
                ));
            };
            let v = text::as_text(path, ln + 1, v)?;
            let n = text::count(v, "NUMBER OF ATOMS").map_err(|m| line_err(path, ln + 1, m))?;
            count = Some((n, ln + 1));
        } else if let Some(flags) = item.strip_prefix("BOX BOUNDS") {
            cell = Some(parse_box(path, lines, flags, &mut notes)?);
        } else if let Some(columns) = item.strip_prefix("ATOMS") {
            let Some((n, count_line)) = count else {
                return Err(line_err(
                    path,
                    ln,
                    "`ITEM: ATOMS` comes before `ITEM: NUMBER OF ATOMS`",
                ));
            };
            let stated_bbox = cell.as_ref().map(|c| c.1);
            let mut set = parse_atoms(
                path,
                lines,
                opts,
                (n, count_line),
                columns,
                cell.as_ref().map(|c| &c.0),
                &mut notes,
            )?;
            // Lines beyond the stated count would silently be lost: refuse them.
            if let Some(extra) = lines.next_nonblank(path)? {
                if !extra.starts_with("ITEM:") {
                    return Err(line_err(
                        path,
                        lines.line_no(),
                        format!("more atom lines than NUMBER OF ATOMS ({n})"),
                    ));
                }
            }
            set.source = SourceInfo {
                format: "LAMMPS dump".into(),
                version: None,
                frames: 0,
                frame: 0,
                stated_bbox,
                notes,
                // Set by `parse_atoms`.
                value_columns: std::mem::take(&mut set.source.value_columns),
            };
            return Ok(set);
        } else {
            // An item this reader has no use for: skip its value lines.
            notes.push(("skipped item".into(), item.to_string()));
            loop {
                let (off, before) = (lines.offset(), lines.line_no());
                match lines.next_line() {
                    Some(l) if l.starts_with(b"ITEM:") => {
                        lines.seek(off, before);
                        break;
                    }
                    Some(_) => {}
                    None => break,
                }
            }
        }
    }
}

fn parse_atoms(
    path: &Path,
    lines: &mut Lines,
    opts: &ReadOptions,
    count: (u64, u64),
    columns: &str,
    cell: Option<&Cell>,
    notes: &mut Vec<(String, String)>,
) -> Result<ParticleSet> {
    let header = lines.line_no();
    let names: Vec<String> = columns.split_ascii_whitespace().map(String::from).collect();
    let find = |name: &str| names.iter().position(|c| c == name);
    let Some((pos_names, scaled)) = POSITION_SETS
        .iter()
        .find(|(set, _)| set.iter().all(|c| find(c).is_some()))
        .copied()
    else {
        return Err(line_err(
            path,
            header,
            "ITEM: ATOMS has no position columns (x y z, xu yu zu, xs ys zs or xsu ysu zsu)",
        ));
    };
    if scaled && cell.is_none() {
        return Err(line_err(
            path,
            header,
            format!(
                "scaled columns {} need an ITEM: BOX BOUNDS section before ITEM: ATOMS",
                pos_names.join(" ")
            ),
        ));
    }
    let mut roles = vec![Column::Ignore; names.len()];
    for (axis, c) in pos_names.iter().enumerate() {
        roles[find(c).expect("checked above")] = Column::Pos(axis);
    }
    let has_type = find("type").is_some();
    let radius_col = match (find("radius"), find("diameter")) {
        (Some(i), _) => Some((i, Column::Radius)),
        (None, Some(i)) => Some((i, Column::Diameter)),
        (None, None) => None,
    };
    for (i, (name, role)) in names.iter().zip(roles.iter_mut()).enumerate() {
        // The first of repeated names counts; position columns are already set.
        if *role != Column::Ignore || names[..i].contains(name) {
            continue;
        }
        *role = match name.as_str() {
            "id" => Column::Id,
            "type" => Column::Type,
            "element" if !has_type => Column::Label,
            "element" => Column::TypeLabel,
            _ => match radius_col {
                Some((r, role)) if r == i => role,
                _ => Column::Ignore,
            },
        };
    }
    // Columns no role reads (first of repeated names): what `--color-by
    // NAME` may colour by. Only the one asked for is parsed and kept.
    let candidates: Vec<usize> = (0..names.len())
        .filter(|&i| roles[i] == Column::Ignore && !names[..i].contains(&names[i]))
        .collect();
    let listed: Vec<&str> = candidates.iter().map(|&i| names[i].as_str()).collect();
    notes.push(text::value_columns_note(&listed));
    let value_columns = listed.iter().map(|c| c.to_string()).collect();
    if let Some(want) = &opts.column {
        text::choose_value_column(&names, &mut roles, &candidates, want)
            .map_err(|m| line_err(path, header, m))?;
    }
    notes.push((
        "positions".into(),
        format!(
            "{}{}",
            pos_names.join(" "),
            if scaled {
                " (scaled, mapped through the box)"
            } else {
                ""
            }
        ),
    ));
    let table = text::Table {
        names: &names,
        columns: &roles,
        cell: if scaled { cell } else { None },
        extra_ok: false,
    };
    let mut rows = text::read_rows(path, lines, &opts.limits, count, &table)?;
    let mut set = std::mem::take(&mut rows.set);
    set.source.value_columns = value_columns;
    if roles.contains(&Column::Label) {
        notes.push(("types".into(), rows.labels.describe()));
        set.kind_labels = Some(rows.labels.labels().to_vec());
    }
    if !rows.type_symbols.is_empty() {
        name_types(&mut set, &mut rows, radius_col.is_none(), notes);
    }
    let element_radii = radius_col.is_none() && crate::elements::radii_from_labels(&mut set);
    if element_radii {
        notes.push((
            "radius".into(),
            "no radius column: van der Waals radii of the elements (Å; Alvarez 2013), 0.5 where the label is no element".into(),
        ));
    } else if radius_col.is_none() {
        notes.push((
            "radius".into(),
            format!("no radius column: default {DEFAULT_RADIUS}, use --radius or --radius-by-type"),
        ));
    }
    let order = if !roles.contains(&Column::Id) {
        "file order (no id column)"
    } else if rows.ids.windows(2).all(|w| w[0] <= w[1]) {
        "by id (as written)"
    } else {
        sort_by_id(&mut set, &rows.ids);
        "by id (sorted on reading)"
    };
    notes.push(("order".into(), order.into()));
    let n = set.len();
    set.lists.push(ListInfo {
        range: 0..n,
        radius: DEFAULT_RADIUS,
        color: None,
        description: format!("ITEM: ATOMS {}", names.join(" ")),
        stated_bbox: None,
    });
    Ok(set)
}

/// Stable sort of every attribute by atom id (ties keep file order).
fn sort_by_id(set: &mut ParticleSet, ids: &[u64]) {
    let mut order: Vec<usize> = (0..ids.len()).collect();
    order.sort_by_key(|&i| ids[i]);
    fn permute<T: Copy>(v: &mut Vec<T>, order: &[usize]) {
        *v = order.iter().map(|&i| v[i]).collect();
    }
    permute(&mut set.x, &order);
    permute(&mut set.y, &order);
    permute(&mut set.z, &order);
    if let Some(r) = set.radius.as_mut() {
        permute(r, &order);
    }
    if let Some(k) = set.kind.as_mut() {
        permute(k, &order);
    }
    if let Some(c) = set.column.as_mut() {
        permute(&mut c.values, &order);
    }
    if let Some(e) = set.elements.as_mut() {
        permute(&mut e.of, &order);
    }
}

/// Names the types from an `element` column beside `type` (their numbers
/// are kept). A type whose atoms all name one symbol is labelled with it.
/// Real dumps also put atoms of several elements in one type (a dummy `X`
/// beside `H`): such a type is labelled with its symbols sorted and joined
/// by `/` (`H/X`; sorted, so not the MPI rank order the file was written
/// in), and every atom keeps its own symbol in [`ParticleSet::elements`]
/// for its radius and colour; one note says so, another names the symbols
/// that are no element.
fn name_types(
    set: &mut ParticleSet,
    rows: &mut text::Rows,
    no_radius_column: bool,
    notes: &mut Vec<(String, String)>,
) {
    let symbols = rows.symbols.labels();
    let label = |of_type: &[u32]| {
        let mut names: Vec<&str> = of_type
            .iter()
            .map(|&e| symbols[e as usize].as_str())
            .collect();
        names.sort_unstable();
        names
    };
    let max = rows.type_symbols.keys().max().copied().unwrap_or(0);
    set.kind_labels = Some(
        (1..=max)
            .map(|t| match rows.type_symbols.get(&t) {
                Some(of_type) => label(of_type).join("/"),
                None => t.to_string(),
            })
            .collect(),
    );
    let described: Vec<String> = rows
        .type_symbols
        .iter()
        .map(|(t, of_type)| format!("{t}={}", label(of_type).join("/")))
        .collect();
    notes.push(("types".into(), described.join(", ")));
    let mixed: Vec<String> = rows
        .type_symbols
        .iter()
        .filter(|(_, of_type)| of_type.len() > 1)
        .map(|(t, of_type)| {
            let names: Vec<&str> = label(of_type).into_iter().map(clip).collect();
            let (last, rest) = names.split_last().expect("several");
            format!("type {t} holds {} and {last}", rest.join(", "))
        })
        .collect();
    if mixed.is_empty() {
        return;
    }
    notes.push((
        "elements".into(),
        format!(
            "{}; each atom keeps its own element",
            listed(&mixed, "types")
        ),
    ));
    let mut unknown: Vec<&str> = symbols
        .iter()
        .filter(|s| crate::elements::element(s).is_none())
        .map(|s| clip(s))
        .collect();
    unknown.sort_unstable();
    if !unknown.is_empty() {
        let radius = if no_radius_column {
            format!("radius {DEFAULT_RADIUS}, ")
        } else {
            String::new()
        };
        notes.push((
            "unknown elements".into(),
            format!(
                "{} ({radius}grey under --color-by element)",
                listed(&unknown, "symbols")
            ),
        ));
    }
    set.elements = Some(Elements {
        symbols: symbols.to_vec(),
        of: std::mem::take(&mut rows.element_of),
    });
}

/// `items` joined by `, `, the first few only: a file may hold thousands.
fn listed(items: &[impl AsRef<str>], what: &str) -> String {
    const SHOWN: usize = 8;
    let mut s: Vec<&str> = items.iter().take(SHOWN).map(AsRef::as_ref).collect();
    let more = format!("… {} more {what}", items.len().saturating_sub(SHOWN));
    if items.len() > SHOWN {
        s.push(&more);
    }
    s.join(", ")
}
