//! CHARMM/NAMD DCD trajectories: positions only (Å, f32), so a topology
//! file gives the atoms their elements and radii, as for XTC. The file is
//! Fortran records (a 4-byte length before and after each), little- or
//! big-endian: a `CORD` header of 20 integers, a title, the atom count,
//! then per frame an optional unit-cell record (6 f64) and the x, y and z
//! records of every atom. Every marker and size is checked against the
//! bytes present; files with fixed atoms (only free atoms stored after the
//! first frame) or 64-bit markers are refused with the reason.

use std::path::Path;

use crate::error::{Location, ParticleError, Result};

/// Whether `head` starts a DCD file (an 84-byte first record, `CORD`).
pub(crate) fn sniff(head: &[u8]) -> bool {
    let le = head.first_chunk::<4>().map(|b| u32::from_le_bytes(*b));
    let be = head.first_chunk::<4>().map(|b| u32::from_be_bytes(*b));
    (le == Some(84) || be == Some(84)) && head.get(4..8) == Some(b"CORD")
}

/// One frame: positions in Å and the number of complete frames.
pub struct DcdFrame {
    pub positions: Vec<[f32; 3]>,
    pub frames: usize,
}

struct Reader<'a> {
    path: &'a Path,
    b: &'a [u8],
    big: bool,
    at: usize,
    /// The last record failed by running past the end of the file (a
    /// trajectory cut off mid-write).
    truncated: bool,
}

impl<'a> Reader<'a> {
    fn err(&self, at: usize, m: impl Into<String>) -> ParticleError {
        ParticleError::format(self.path, Location::Offset(at as u64), m)
    }

    fn u32_at(&self, at: usize) -> Option<u32> {
        let b = *self.b.get(at..at + 4)?.first_chunk::<4>()?;
        Some(if self.big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        })
    }

    /// The next record's body, its two length markers checked.
    fn record(&mut self, what: &str) -> Result<&'a [u8]> {
        let start = self.at;
        let Some(len) = self.u32_at(start) else {
            self.truncated = true;
            return Err(self.err(start, format!("file ends before the {what} record")));
        };
        let len = len as usize;
        let Some(end) = start
            .checked_add(8)
            .and_then(|e| e.checked_add(len))
            .filter(|&e| e <= self.b.len())
        else {
            self.truncated = true;
            return Err(self.err(
                start,
                format!("the {what} record of {len} bytes runs past the end of the file"),
            ));
        };
        if self.u32_at(end - 4) != Some(len as u32) {
            return Err(self.err(
                end - 4,
                format!("the {what} record's closing length is not {len}"),
            ));
        }
        self.at = end;
        Ok(&self.b[start + 4..end - 4])
    }

    fn f32s(&self, body: &[u8], out: &mut [f32]) {
        for (o, c) in out.iter_mut().zip(body.chunks_exact(4)) {
            let b = [c[0], c[1], c[2], c[3]];
            *o = if self.big {
                f32::from_be_bytes(b)
            } else {
                f32::from_le_bytes(b)
            };
        }
    }
}

/// Frame `frame` of the DCD file `bytes`, whose frames must hold `natoms`
/// atoms (the topology's count).
pub fn read(path: &Path, bytes: &[u8], frame: usize, natoms: usize) -> Result<DcdFrame> {
    let big = bytes
        .first_chunk::<4>()
        .is_some_and(|b| u32::from_be_bytes(*b) == 84);
    let mut r = Reader {
        path,
        b: bytes,
        big,
        at: 0,
        truncated: false,
    };
    let header = r.record("header")?;
    if header.len() != 84 || &header[..4] != b"CORD" {
        return Err(r.err(0, "not a DCD header (an 84-byte CORD record)"));
    }
    let icntrl = |i: usize| -> u32 {
        let c = &header[4 + 4 * i..8 + 4 * i];
        let b = [c[0], c[1], c[2], c[3]];
        if big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    };
    let charmm = icntrl(19) != 0;
    let fixed = icntrl(8);
    if fixed != 0 {
        return Err(r.err(
            4 + 4 * 8,
            format!("{fixed} fixed atoms: DCD files that store only free atoms are not supported"),
        ));
    }
    let has_cell = charmm && icntrl(10) != 0;
    let four_d = charmm && icntrl(11) != 0;
    r.record("title")?;
    let count_at = r.at;
    let count = r.record("atom count")?;
    if count.len() != 4 {
        return Err(r.err(count_at, "the atom count record is not 4 bytes"));
    }
    let n = r.u32_at(count_at + 4).unwrap_or(0) as usize;
    if n != natoms {
        return Err(r.err(
            count_at + 4,
            format!("the file has {n} atoms, but the topology has {natoms}"),
        ));
    }
    let mut frames = 0;
    let mut positions = None;
    while r.at < bytes.len() {
        let frame_at = r.at;
        let mut coords = [vec![0f32; 0], vec![0f32; 0], vec![0f32; 0]];
        let complete = (|| -> Result<()> {
            if has_cell {
                let cell = r.record("unit cell")?;
                if cell.len() != 48 {
                    return Err(r.err(frame_at, "the unit cell record is not 6 doubles"));
                }
            }
            for (axis, c) in coords.iter_mut().enumerate() {
                let at = r.at;
                let body = r.record(["x", "y", "z"][axis])?;
                if body.len() != 4 * n {
                    return Err(r.err(
                        at,
                        format!("a coordinate record of {} bytes for {n} atoms", body.len()),
                    ));
                }
                if frames == frame {
                    c.resize(n, 0.0);
                    r.f32s(body, c);
                }
            }
            if four_d {
                r.record("fourth dimension")?;
            }
            Ok(())
        })();
        if let Err(e) = complete {
            // A frame cut off mid-write ends the trajectory (the frames
            // before it count); any other damage is an error.
            if r.truncated {
                break;
            }
            return Err(e);
        }
        if frames == frame {
            let [x, y, z] = coords;
            positions = Some((0..n).map(|i| [x[i], y[i], z[i]]).collect::<Vec<_>>());
        }
        frames += 1;
    }
    let Some(positions) = positions else {
        return Err(crate::error::missing_frame(path, frame, frames));
    };
    if let Some(i) = positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(ParticleError::format(
            path,
            Location::File,
            format!("frame {frame}: atom {i} has a non-finite position"),
        ));
    }
    Ok(DcdFrame { positions, frames })
}
