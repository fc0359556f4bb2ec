//! GROMACS XTC trajectories: positions only (nm, lossy-compressed), so a
//! topology file (`.gro`, `.pdb`, `.cif`) gives the atoms their elements and
//! radii. Frames are walked here, header by header, checking every count
//! and size against the bytes present; the one frame asked for is decoded
//! by the `molly` crate from exactly its bytes.

use std::path::Path;

use crate::error::{Location, ParticleError, Result};

/// Whether `head` starts with an XTC magic number (1995, or 2023 for
/// frames over 2 GiB).
pub(crate) fn sniff(head: &[u8]) -> bool {
    head.first_chunk::<4>()
        .is_some_and(|m| matches!(i32::from_be_bytes(*m), 1995 | 2023))
}

/// One decoded frame.
pub struct XtcFrame {
    /// x, y, z of every atom in nm.
    pub positions: Vec<[f32; 3]>,
    pub step: u32,
    /// Time in ps.
    pub time: f32,
    /// The box vectors (nm), row by row.
    pub boxvec: [f32; 9],
    /// Complete frames in the file.
    pub frames: usize,
}

const HEADER: usize = 56;

fn be_u32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_be_bytes(*b.get(at..at + 4)?.first_chunk::<4>()?))
}

/// Frame `frame` of the XTC file `bytes`, which must hold `natoms` atoms
/// in every frame (the topology's count).
pub fn read(path: &Path, bytes: &[u8], frame: usize, natoms: usize) -> Result<XtcFrame> {
    let err = |at: usize, m: String| ParticleError::format(path, Location::Offset(at as u64), m);
    let (mut at, mut frames, mut target) = (0usize, 0usize, None);
    while at < bytes.len() {
        let magic = be_u32(bytes, at).map(|m| m as i32);
        let Some(magic @ (1995 | 2023)) = magic else {
            if bytes.len() - at < 4 {
                break;
            }
            return Err(err(
                at,
                format!("no XTC frame here (magic {magic:?}, expected 1995 or 2023)"),
            ));
        };
        if bytes.len() - at < HEADER {
            break; // a frame cut off mid-write: the frames before it count
        }
        let (n, n2) = (be_u32(bytes, at + 4), be_u32(bytes, at + 52));
        if n != n2 {
            return Err(err(
                at + 4,
                format!("frame {frames}: atom counts {n:?} and {n2:?} differ"),
            ));
        }
        let n = n.unwrap_or(0) as usize;
        if n != natoms {
            return Err(err(
                at + 4,
                format!("frame {frames} has {n} atoms, but the topology has {natoms}"),
            ));
        }
        let size = if n <= 9 {
            HEADER + 12 * n
        } else {
            // precision, minint[3], maxint[3], smallidx, then the byte count.
            let count_at = at + HEADER + 32;
            let (nbytes, count_len) = if magic == 2023 {
                let hi = be_u32(bytes, count_at).map(u64::from);
                let lo = be_u32(bytes, count_at + 4).map(u64::from);
                (hi.zip(lo).map(|(h, l)| h << 32 | l), 8)
            } else {
                (be_u32(bytes, count_at).map(u64::from), 4)
            };
            let Some(nbytes) = nbytes else {
                break;
            };
            // 3 coordinates of at most 32 bits an atom, and then some.
            if nbytes > 12 * n as u64 + 64 {
                return Err(err(
                    count_at,
                    format!("frame {frames}: {nbytes} compressed bytes for {n} atoms"),
                ));
            }
            HEADER + 32 + count_len + (nbytes as usize).next_multiple_of(4)
        };
        if bytes.len() - at < size {
            break;
        }
        if frames == frame {
            target = Some((at, size));
        }
        frames += 1;
        at += size;
    }
    let Some((start, size)) = target else {
        return Err(crate::error::missing_frame(path, frame, frames));
    };
    let slice = &bytes[start..start + size];
    let mut decoded = molly::Frame::default();
    let mut reader = molly::XTCReader::new(slice);
    decode_quietly(|| reader.read_frame(&mut decoded))
        .map_err(|m| err(start, format!("frame {frame} does not decode: {m}")))?;
    if decoded.positions.len() != 3 * natoms {
        return Err(err(
            start,
            format!(
                "frame {frame} decoded to {} values for {natoms} atoms",
                decoded.positions.len()
            ),
        ));
    }
    let positions: Vec<[f32; 3]> = decoded.coords().collect();
    if let Some(i) = positions
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(err(
            start,
            format!("frame {frame}: atom {i} has a non-finite position"),
        ));
    }
    Ok(XtcFrame {
        positions,
        step: decoded.step,
        time: decoded.time,
        boxvec: decoded.boxvec,
        frames,
    })
}

/// Runs the decoder, turning an I/O error or a panic of the decoder on a
/// corrupt frame (it indexes its tables without checks) into a message,
/// without the panic's report.
fn decode_quietly(f: impl FnOnce() -> std::io::Result<()>) -> std::result::Result<(), String> {
    thread_local! {
        static QUIET: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    }
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !QUIET.with(|q| q.get()) {
                previous(info)
            }
        }));
    });
    QUIET.with(|q| q.set(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(false));
    match result {
        Ok(r) => r.map_err(|e| e.to_string()),
        Err(_) => Err("the compressed coordinates are corrupt".into()),
    }
}
