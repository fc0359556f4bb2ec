//! GROMACS `.gro` coordinate files (several frames may follow one another):
//! a title line, the atom count, one fixed-column line per atom
//! (`%5d%-5s%5s%5d` residue number, residue name, atom name, atom number,
//! then x, y, z in nm, each as wide as the first atom line's decimals say,
//! `%8.3f` by default; velocities after them are ignored), and the box.
//!
//! Lengths are converted from the file's nm to Å (× 10), the unit of PDB,
//! mmCIF and LAMMPS's real and metal units (OVITO converts them so too), so
//! that radii and `--radius` mean the same in every format. Each atom's
//! element is told from its name ([`crate::elements::element_of_atom_name`]);
//! types are the elements in order of first appearance, and radii their van
//! der Waals radii, or [`crate::pdb::UNKNOWN_RADIUS`] for a name no element
//! matches.

use std::path::Path;

use crate::elements::element_of_atom_name;
use crate::error::{missing_frame, Result};
use crate::options::ReadOptions;
use crate::pdb::UNKNOWN_RADIUS;
use crate::set::{ListInfo, ParticleSet, SourceInfo};
use crate::text::{self, as_text, line_err, Lines};

/// Å in a nm.
pub const ANGSTROM_PER_NM: f32 = 10.0;

/// Whether `bytes` look like a `.gro` file: a title, a count alone on the
/// second line, and a third line with a coordinate field at column 21.
pub(crate) fn sniff(bytes: &[u8]) -> bool {
    let mut lines = bytes.split(|&b| b == b'\n');
    let (Some(_), Some(count), Some(atom)) = (lines.next(), lines.next(), lines.next()) else {
        return false;
    };
    let count_ok = std::str::from_utf8(count).is_ok_and(|c| c.trim().parse::<u64>().is_ok());
    count_ok && atom.len() >= 44 && atom.get(20..44).is_some_and(|f| f.contains(&b'.'))
}

pub fn parse(path: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<ParticleSet> {
    let mut lines = Lines::new(bytes);
    let mut frames = 0usize;
    let mut found = None;
    while let Some(title) = lines.next_line() {
        let title_line = lines.line_no();
        if title.iter().all(u8::is_ascii_whitespace) && lines.remaining() == 0 {
            break;
        }
        let title = String::from_utf8_lossy(title).trim().to_string();
        let Some(count) = lines.next_line() else {
            return Err(line_err(
                path,
                title_line + 1,
                "file ends before the atom count",
            ));
        };
        let count_line = lines.line_no();
        let n = as_text(path, count_line, count).and_then(|c| {
            text::count(c.trim(), "atom count").map_err(|m| line_err(path, count_line, m))
        })?;
        if frames == opts.frame {
            found = Some(parse_frame(path, &mut lines, opts, (n, count_line), title)?);
        } else if lines.skip(n.saturating_add(1)) < n.saturating_add(1) {
            break;
        }
        frames += 1;
    }
    let Some(mut set) = found else {
        if frames == 0 {
            return Err(line_err(
                path,
                1,
                "empty file: no .gro title and atom count",
            ));
        }
        return Err(missing_frame(path, opts.frame, frames));
    };
    set.source.frames = frames;
    Ok(set)
}

fn parse_frame<'a>(
    path: &Path,
    lines: &mut Lines<'a>,
    opts: &ReadOptions,
    (n, count_line): (u64, u64),
    title: String,
) -> Result<ParticleSet> {
    // 12 B of position, 4 of type, 4 of radius a particle; a line is at
    // least the 44 columns up to z.
    let cap = text::check_count(&opts.limits, n, 20, lines.remaining(), 22)
        .map_err(|m| line_err(path, count_line, m))?;
    let mut set = ParticleSet::new();
    set.reserve(cap);
    let mut kinds = Vec::with_capacity(cap);
    let mut radii = Vec::with_capacity(cap);
    let mut labels = text::LabelTable::default();
    let mut seen = std::collections::HashMap::new();
    let mut width = None;
    for done in 0..n {
        let (l, ln) = text::atom_line(path, lines, done, n)?;
        // The field width: the distance between the first two decimal points.
        let w = match width {
            Some(w) => w,
            None => {
                let w = field_width(l).ok_or_else(|| {
                    line_err(
                        path,
                        ln,
                        "no x, y, z fields from column 21 (expected %8.3f each)",
                    )
                })?;
                width = Some(w);
                w
            }
        };
        let field = |i: usize, what: &str| -> Result<f32> {
            let t = l.get(20 + i * w..20 + (i + 1) * w).ok_or_else(|| {
                line_err(
                    path,
                    ln,
                    format!(
                        "atom line ends before its {what} coordinate (columns {}–{})",
                        21 + i * w,
                        20 + (i + 1) * w
                    ),
                )
            })?;
            let nm = text::finite_f32(t.trim(), what).map_err(|m| line_err(path, ln, m))?;
            Ok(nm * ANGSTROM_PER_NM)
        };
        let p = [field(0, "x")?, field(1, "y")?, field(2, "z")?];
        let residue = l.get(5..10).unwrap_or_default();
        let name = l.get(10..15).unwrap_or_default().trim();
        // Names repeat (water, residues): each (name, residue) is looked up once.
        let &mut (kind, radius) = seen.entry((name, residue)).or_insert_with(|| {
            let element = element_of_atom_name(name, residue);
            (
                labels.kind(element.map_or(name, |e| e.symbol)),
                element.map_or(UNKNOWN_RADIUS, |e| e.vdw),
            )
        });
        kinds.push(kind);
        radii.push(radius);
        set.x.push(p[0]);
        set.y.push(p[1]);
        set.z.push(p[2]);
    }
    let Some(box_line) = lines.next_line() else {
        return Err(line_err(
            path,
            lines.line_no() + 1,
            "file ends before the box line",
        ));
    };
    let box_text = String::from_utf8_lossy(box_line).trim().to_string();
    set.kind = Some(kinds);
    set.radius = Some(radii);
    set.kind_labels = Some(labels.labels().to_vec());
    let len = set.len();
    set.lists = vec![ListInfo {
        range: 0..len,
        radius: UNKNOWN_RADIUS,
        color: None,
        description: "GROMACS atoms".into(),
        stated_bbox: None,
    }];
    set.source = SourceInfo {
        format: "GROMACS gro".into(),
        version: None,
        frames: 0,
        frame: opts.frame,
        stated_bbox: None,
        notes: vec![
            ("title".into(), text::clip(&title).to_string()),
            (
                "units".into(),
                "nm (as in the file); radii are van der Waals radii in nm".into(),
            ),
            ("types".into(), labels.describe()),
            ("box".into(), format!("{} nm", text::clip(&box_text))),
        ],
        value_columns: Vec::new(),
    };
    Ok(set)
}

/// Width of a coordinate field of an atom line: the distance between the
/// decimal points of x and y (GROMACS writes `%8.3f`, or wider with more
/// decimals); `None` if there are no two.
fn field_width(l: &str) -> Option<usize> {
    let tail = l.get(20..)?;
    let first = tail.find('.')?;
    let second = tail[first + 1..].find('.')? + first + 1;
    let w = second - first;
    (w >= 4).then_some(w)
}
