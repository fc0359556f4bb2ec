//! Helpers shared by the text readers (LAMMPS dump, XYZ and extended XYZ,
//! GROMACS `.gro`, PDB and mmCIF): a line cursor that knows its 1-based line
//! number, line errors and number parsing that name the line and column at
//! fault, count checks against `Limits` and the bytes present, and the
//! label → type table. For the column-table formats (LAMMPS, XYZ) also the
//! simulation [`Cell`] that maps scaled coordinates, the [`Column`] roles of
//! a [`Table`] of atom lines and [`read_rows`], which reads one in a pass,
//! the choice of the `--color-by` value column and the `value columns` note.

use std::path::Path;

use crate::error::{Location, ParticleError, Result};
use crate::limits::Limits;
use crate::set::ParticleSet;

/// Walks a byte buffer line by line. Lines are returned without their `\n`
/// (and without a trailing `\r`, for files written on Windows); they are only
/// checked for UTF-8 when a reader looks inside them, so skipping frames costs
/// no more than finding newlines.
pub(crate) struct Lines<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// 1-based number of the line last returned (0 before the first).
    line: u64,
}

impl<'a> Lines<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Lines {
            bytes,
            pos: 0,
            line: 0,
        }
    }

    /// Number of the line last returned by [`Self::next_line`].
    pub fn line_no(&self) -> u64 {
        self.line
    }

    /// Byte offset of the next unread line.
    pub fn offset(&self) -> usize {
        self.pos
    }

    /// Bytes not yet read.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    /// Moves to the start of a line found earlier with [`Self::offset`] and
    /// [`Self::line_no`] (the number of lines before it).
    pub fn seek(&mut self, offset: usize, lines_before: u64) {
        self.pos = offset.min(self.bytes.len());
        self.line = lines_before;
    }

    pub fn next_line(&mut self) -> Option<&'a [u8]> {
        if self.pos >= self.bytes.len() {
            return None;
        }
        let rest = &self.bytes[self.pos..];
        let (line, used) = match memchr::memchr(b'\n', rest) {
            Some(i) => (&rest[..i], i + 1),
            None => (rest, rest.len()),
        };
        self.pos += used;
        self.line += 1;
        Some(line.strip_suffix(b"\r").unwrap_or(line))
    }

    /// The next line that is not blank, as text.
    pub fn next_nonblank(&mut self, path: &Path) -> Result<Option<&'a str>> {
        while let Some(l) = self.next_line() {
            let s = as_text(path, self.line, l)?;
            if !s.trim().is_empty() {
                return Ok(Some(s));
            }
        }
        Ok(None)
    }

    /// Skips up to `n` lines; returns how many were there.
    pub fn skip(&mut self, n: u64) -> u64 {
        let mut done = 0;
        while done < n && self.next_line().is_some() {
            done += 1;
        }
        done
    }
}

/// Atom line `done` of `n` as text, with its line number; a file that ends
/// first is an error naming where.
pub(crate) fn atom_line<'a>(
    path: &Path,
    lines: &mut Lines<'a>,
    done: u64,
    n: u64,
) -> Result<(&'a str, u64)> {
    let Some(l) = lines.next_line() else {
        return Err(line_err(
            path,
            lines.line_no() + 1,
            format!("file ends after {done} of {n} atom lines"),
        ));
    };
    let ln = lines.line_no();
    Ok((as_text(path, ln, l)?, ln))
}

/// The `value columns` note of `ndfi info`: the columns `--color-by NAME`
/// may colour by, as the LAMMPS and extended-XYZ readers list them.
pub(crate) fn value_columns_note(listed: &[&str]) -> (String, String) {
    let text = if listed.is_empty() {
        "none".into()
    } else {
        format!("{} (--color-by NAME)", listed.join(" "))
    };
    ("value columns".into(), text)
}

/// A `Format` error at a 1-based line.
pub(crate) fn line_err(path: &Path, line: u64, message: impl Into<String>) -> ParticleError {
    ParticleError::format(path, Location::Line(line), message)
}

/// A line as text, or an error naming the line.
pub(crate) fn as_text<'a>(path: &Path, line: u64, bytes: &'a [u8]) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| {
        line_err(
            path,
            line,
            format!(
                "line is not UTF-8 text (bad byte at column {})",
                e.valid_up_to() + 1
            ),
        )
    })
}

/// A line shortened for an error message.
pub(crate) fn clip(s: &str) -> &str {
    let end = s.char_indices().nth(40).map_or(s.len(), |(i, _)| i);
    &s[..end]
}

/// Parses a finite f32; the message names the column.
#[inline]
pub(crate) fn finite_f32(token: &str, column: &str) -> std::result::Result<f32, String> {
    match token.parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!(
            "column `{column}` is `{token}`, which is not a finite number"
        )),
        Err(_) => Err(format!("column `{column}` is `{token}`, not a number")),
    }
}

/// Parses a finite f64 (box geometry, scaled coordinates); the message names the column.
#[inline]
pub(crate) fn finite_f64(token: &str, column: &str) -> std::result::Result<f64, String> {
    match token.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(_) => Err(format!(
            "column `{column}` is `{token}`, which is not a finite number"
        )),
        Err(_) => Err(format!("column `{column}` is `{token}`, not a number")),
    }
}

/// Parses a radius (or diameter) that must be positive and finite.
#[inline]
pub(crate) fn positive_f32(token: &str, column: &str) -> std::result::Result<f32, String> {
    let v = finite_f32(token, column)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!(
            "column `{column}` is `{token}`, but must be positive"
        ))
    }
}

/// Parses the particle count of a header line.
pub(crate) fn count(token: &str, what: &str) -> std::result::Result<u64, String> {
    token
        .trim()
        .parse::<u64>()
        .map_err(|_| format!("{what} `{}` is not a particle count", token.trim()))
}

/// Checks a count read from a header before anything is reserved for it: it
/// must fit `limits` at `bytes_each` bytes per particle, and the `remaining`
/// bytes must be able to hold that many lines (each at least one character
/// and a newline). Returns how many particles to reserve room for: no more
/// than lines of `columns` values (each one character and a separator) fit.
pub(crate) fn check_count(
    limits: &Limits,
    n: u64,
    bytes_each: u64,
    remaining: usize,
    columns: usize,
) -> std::result::Result<usize, String> {
    limits.check(n, bytes_each)?;
    // The last line may lack its newline, hence rounding up.
    let room = (remaining as u64).div_ceil(2);
    if n > room {
        return Err(format!(
            "{n} particles cannot fit in the {remaining} bytes that follow (at most {room} lines)"
        ));
    }
    let full_lines = (remaining as u64 + 1) / (2 * columns.max(1) as u64);
    Ok(n.min(full_lines) as usize)
}

/// Maps text labels (element symbols, LAMMPS `element` values) to 1-based
/// type numbers in order of first appearance, so types match LAMMPS's
/// 1-based convention and the mapping is deterministic for a given file.
#[derive(Default)]
pub(crate) struct LabelTable {
    labels: Vec<String>,
    last: usize,
}

impl LabelTable {
    /// Type number of `label`, adding it if new. Files have few distinct
    /// labels, so a linear scan with a last-hit cache beats hashing.
    #[inline]
    pub fn kind(&mut self, label: &str) -> u32 {
        if self.labels.get(self.last).is_some_and(|l| l == label) {
            return self.last as u32 + 1;
        }
        let i = match self.labels.iter().position(|l| l == label) {
            Some(i) => i,
            None => {
                self.labels.push(label.to_owned());
                self.labels.len() - 1
            }
        };
        self.last = i;
        i as u32 + 1
    }

    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// `1=Al, 2=O`, for `SourceInfo` notes.
    pub fn describe(&self) -> String {
        self.labels
            .iter()
            .enumerate()
            .map(|(i, l)| format!("{}={l}", i + 1))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The simulation cell as origin plus edge vectors, so scaled coordinates map
/// the same way for every box shape: `r = origin + s0·a + s1·b + s2·c`.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Cell {
    pub origin: [f64; 3],
    pub edges: [[f64; 3]; 3],
}

impl Cell {
    #[inline]
    pub fn map(&self, s: [f64; 3]) -> [f64; 3] {
        let [a, b, c] = &self.edges;
        std::array::from_fn(|k| self.origin[k] + s[0] * a[k] + s[1] * b[k] + s[2] * c[k])
    }

    /// Axis-aligned box around the cell's eight corners (min xyz, max xyz).
    pub fn bounding_box(&self) -> [f32; 6] {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for corner in 0..8u32 {
            let p = self.map([0, 1, 2].map(|b| ((corner >> b) & 1) as f64));
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        [lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]].map(|c| c as f32)
    }
}

/// What the row parser does with one column of a table of atoms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Column {
    /// Integer atom id (LAMMPS `id`).
    Id,
    /// Integer atom type (LAMMPS `type`).
    Type,
    /// Text label mapped to a 1-based type (element symbol).
    Label,
    /// The element symbol of the line's atom beside its numeric
    /// [`Column::Type`] (a LAMMPS `element` column beside `type`): names
    /// the types, and the atom where its type holds several elements.
    TypeLabel,
    /// Position along an axis; scaled when the table has a cell.
    Pos(usize),
    Radius,
    Diameter,
    /// The per-particle value column asked for ([`crate::ReadOptions::column`]).
    Value,
    Ignore,
}

/// Marks the column named `want` among `candidates` (indices of the columns
/// no other role reads) as [`Column::Value`]. The message of a name that is
/// not there lists the candidates, so the user sees what to ask for.
pub(crate) fn choose_value_column(
    names: &[String],
    columns: &mut [Column],
    candidates: &[usize],
    want: &str,
) -> std::result::Result<(), String> {
    if let Some(&i) = candidates.iter().find(|&&i| names[i] == want) {
        columns[i] = Column::Value;
        return Ok(());
    }
    let why = if names.iter().any(|n| n == want) {
        "is read as a position, id, type, species or radius, not as a value"
    } else {
        "is not a column of this file"
    };
    let list = if candidates.is_empty() {
        "the file has no value columns".to_string()
    } else {
        let names: Vec<&str> = candidates.iter().map(|&i| names[i].as_str()).collect();
        format!("its value columns are: {}", names.join(" "))
    };
    Err(format!("--color-by `{}` {why}; {list}", clip(want)))
}

/// One table of atom lines to read: column names (for messages), what each
/// column means, the cell that maps scaled positions (if they are scaled)
/// and whether lines may carry values beyond the named columns.
pub(crate) struct Table<'a> {
    pub names: &'a [String],
    pub columns: &'a [Column],
    pub cell: Option<&'a Cell>,
    pub extra_ok: bool,
}

/// Atom lines read into a set, plus what needs a format-specific decision.
pub(crate) struct Rows {
    /// Positions, and radius/kind/value column if the table had such columns.
    pub set: ParticleSet,
    /// Ids, if the table had an id column.
    pub ids: Vec<u64>,
    pub labels: LabelTable,
    /// With [`Column::TypeLabel`]: each atom's symbol (0-based, into
    /// `symbols`), so that a type of several elements loses none.
    pub element_of: Vec<u32>,
    pub symbols: LabelTable,
    /// With [`Column::TypeLabel`]: the symbols (into `symbols`) of each
    /// type's atoms, by type number, in order of first appearance.
    pub type_symbols: std::collections::BTreeMap<u32, Vec<u32>>,
}

/// Reads `n` atom lines of `table` in one pass, validating every value as it
/// goes. `count_line` is where `n` was stated: a count the limits or the
/// remaining bytes cannot hold is reported there before anything is reserved.
pub(crate) fn read_rows(
    path: &Path,
    lines: &mut Lines,
    limits: &Limits,
    (n, count_line): (u64, u64),
    table: &Table,
) -> Result<Rows> {
    let cols = table.columns;
    let has = |c: Column| cols.contains(&c);
    let has_id = has(Column::Id);
    let has_kind = has(Column::Type) || has(Column::Label);
    let has_radius = has(Column::Radius) || has(Column::Diameter);
    let has_element = has(Column::TypeLabel);
    let value_col = cols.iter().position(|c| *c == Column::Value);
    // x, y, z, plus type, element, radius, value, and id with a sort index
    // when present.
    let bytes_each = 12
        + 4 * has_kind as u64
        + 4 * has_element as u64
        + 4 * has_radius as u64
        + 4 * value_col.is_some() as u64
        + 16 * has_id as u64;
    let cap = check_count(limits, n, bytes_each, lines.remaining(), cols.len())
        .map_err(|m| line_err(path, count_line, m))?;
    let n = n as usize;
    let mut set = ParticleSet::new();
    set.reserve(cap);
    let mut radius = has_radius.then(|| Vec::with_capacity(cap));
    let mut kind = has_kind.then(|| Vec::with_capacity(cap));
    let mut values: Vec<f32> = Vec::with_capacity(if value_col.is_some() { cap } else { 0 });
    let mut ids: Vec<u64> = Vec::with_capacity(if has_id { cap } else { 0 });
    let mut labels = LabelTable::default();
    let mut element_of: Vec<u32> = Vec::with_capacity(if has_element { cap } else { 0 });
    let mut symbols = LabelTable::default();
    let mut type_symbols: std::collections::BTreeMap<u32, Vec<u32>> = Default::default();
    // The last (type, symbol) pair seen: neighbouring atoms often repeat it.
    let mut last_pair = None;
    let pos_name = |axis: usize| {
        let c = cols.iter().position(|c| *c == Column::Pos(axis));
        table.names[c.expect("a position column per axis")].as_str()
    };

    for done in 0..n {
        let (l, ln) = atom_line(path, lines, done as u64, n as u64)?;
        let mut toks = l.split_ascii_whitespace();
        let (mut p, mut s) = ([0f32; 3], [0f64; 3]);
        let mut type_label = None;
        for (c, column) in cols.iter().enumerate() {
            let name = table.names[c].as_str();
            let Some(t) = toks.next() else {
                return Err(line_err(
                    path,
                    ln,
                    format!(
                        "missing column `{name}` (line has {c} of {} values)",
                        cols.len()
                    ),
                ));
            };
            let bad = |m: String| line_err(path, ln, m);
            match *column {
                Column::Pos(a) if table.cell.is_some() => {
                    s[a] = finite_f64(t, name).map_err(bad)?
                }
                Column::Pos(a) => p[a] = finite_f32(t, name).map_err(bad)?,
                Column::Id => ids.push(t.parse().map_err(|_| {
                    bad(format!("column `{name}` is `{}`, not an atom id", clip(t)))
                })?),
                Column::Type => kind
                    .as_mut()
                    .expect("has kind")
                    .push(t.parse().map_err(|_| {
                        bad(format!(
                            "column `{name}` is `{}`, not an atom type number",
                            clip(t)
                        ))
                    })?),
                Column::Label => kind.as_mut().expect("has kind").push(labels.kind(t)),
                Column::TypeLabel => type_label = Some(t),
                Column::Radius => radius
                    .as_mut()
                    .expect("has radius")
                    .push(positive_f32(t, name).map_err(bad)?),
                Column::Diameter => radius
                    .as_mut()
                    .expect("has radius")
                    .push(0.5 * positive_f32(t, name).map_err(bad)?),
                // Non-finite values are refused like any other column's:
                // a colour map has no place for them (docs/design.md §3.9).
                Column::Value => values.push(finite_f32(t, name).map_err(bad)?),
                Column::Ignore => {}
            }
        }
        if !table.extra_ok && toks.next().is_some() {
            return Err(line_err(
                path,
                ln,
                format!(
                    "line has more than the {} values of its columns",
                    cols.len()
                ),
            ));
        }
        if let (Some(label), Some(&t)) = (type_label, kind.as_ref().and_then(|k| k.last())) {
            let e = symbols.kind(label) - 1;
            element_of.push(e);
            if last_pair != Some((t, e)) {
                let of_type = type_symbols.entry(t).or_default();
                if !of_type.contains(&e) {
                    of_type.push(e);
                }
                last_pair = Some((t, e));
            }
        }
        if let Some(cell) = table.cell {
            let r = cell.map(s);
            p = r.map(|c| c as f32);
            if let Some(a) = p.iter().position(|c| !c.is_finite()) {
                return Err(line_err(
                    path,
                    ln,
                    format!(
                        "column `{}` maps to {} outside the f32 range",
                        pos_name(a),
                        r[a]
                    ),
                ));
            }
        }
        set.x.push(p[0]);
        set.y.push(p[1]);
        set.z.push(p[2]);
    }
    set.radius = radius;
    set.kind = kind;
    set.column = value_col.map(|c| crate::set::ValueColumn {
        name: table.names[c].clone(),
        values,
    });
    Ok(Rows {
        set,
        ids,
        labels,
        element_of,
        symbols,
        type_symbols,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_count_and_strip_crlf() {
        let mut l = Lines::new(b"a\r\n\nb");
        assert_eq!(l.next_line(), Some(&b"a"[..]));
        assert_eq!(l.line_no(), 1);
        assert_eq!(l.next_nonblank(Path::new("t")).unwrap(), Some("b"));
        assert_eq!(l.line_no(), 3);
        assert_eq!(l.next_line(), None);
    }

    #[test]
    fn count_check_uses_bytes_present() {
        let lim = Limits::default();
        // "1 2\n3 4" = 7 bytes holds 2 lines of 2 values, and 4 lines at most.
        assert_eq!(check_count(&lim, 2, 12, 7, 2), Ok(2));
        assert_eq!(check_count(&lim, 4, 12, 7, 2), Ok(2));
        assert!(check_count(&lim, 5, 12, 7, 2).is_err());
        assert!(check_count(&lim, u64::MAX, 12, usize::MAX, 1).is_err());
    }

    #[test]
    fn labels_are_one_based_in_order_of_appearance() {
        let mut t = LabelTable::default();
        assert_eq!(t.kind("O"), 1);
        assert_eq!(t.kind("H"), 2);
        assert_eq!(t.kind("O"), 1);
        assert_eq!(t.kind("H"), 2);
        assert_eq!(t.describe(), "1=O, 2=H");
    }
}
