//! One entry point for every particle file: format detection, frame choice,
//! radius rules, and validation of what the format readers return.

use std::io::Read;
use std::path::Path;

use crate::error::{Location, ParticleError, Result};
use crate::limits::Limits;
use crate::options::ReadOptions;
use crate::set::ParticleSet;
use crate::{lammps, mmpld, xyz};

/// Particle file formats ndfi reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Mmpld,
    LammpsDump,
    Xyz,
    Gro,
    Pdb,
    Cif,
    Xtc,
    Dcd,
}

impl Format {
    /// Detects the format from the first bytes (after decompression for
    /// text formats) and the file name.
    pub fn detect(path: &Path, head: &[u8]) -> Option<Format> {
        if head.starts_with(b"MMPLD") {
            return Some(Format::Mmpld);
        }
        if crate::xtc::sniff(head) {
            return Some(Format::Xtc);
        }
        if crate::dcd::sniff(head) {
            return Some(Format::Dcd);
        }
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let name = Compression::SUFFIXES
            .iter()
            .find_map(|s| name.strip_suffix(s))
            .unwrap_or(&name);
        if name.ends_with(".mmpld") {
            return Some(Format::Mmpld);
        }
        if head.starts_with(b"ITEM:") {
            return Some(Format::LammpsDump);
        }
        if name.ends_with(".xyz") || name.ends_with(".extxyz") {
            return Some(Format::Xyz);
        }
        if name.ends_with(".gro") {
            return Some(Format::Gro);
        }
        if name.ends_with(".pdb") || name.ends_with(".ent") {
            return Some(Format::Pdb);
        }
        if name.ends_with(".cif") || name.ends_with(".mmcif") {
            return Some(Format::Cif);
        }
        if crate::pdb::sniff_cif(head) {
            return Some(Format::Cif);
        }
        if crate::pdb::sniff_pdb(head) {
            return Some(Format::Pdb);
        }
        if name.contains("dump") || name.ends_with(".lammpstrj") || name.ends_with(".lammps") {
            return Some(Format::LammpsDump);
        }
        if crate::gro::sniff(head) {
            return Some(Format::Gro);
        }
        // An XYZ file starts with a particle count on its own line.
        let first = head.split(|b| *b == b'\n').next().unwrap_or(&[]);
        if std::str::from_utf8(first)
            .ok()
            .is_some_and(|l| l.trim().parse::<u64>().is_ok())
        {
            return Some(Format::Xyz);
        }
        None
    }
}

/// How a particle file is compressed, told by its first bytes (not its
/// name), so that `dump.lammpstrj` compressed without renaming reads too.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Gzip,
    Bzip2,
    Xz,
    Zstd,
}

impl Compression {
    /// Detects the compression from a file's first bytes (6 suffice).
    pub fn detect(head: &[u8]) -> Compression {
        match head {
            [0x1f, 0x8b, ..] => Compression::Gzip,
            [b'B', b'Z', b'h', b'1'..=b'9', ..] => Compression::Bzip2,
            [0xfd, b'7', b'z', b'X', b'Z', 0x00, ..] => Compression::Xz,
            [0x28, 0xb5, 0x2f, 0xfd, ..] => Compression::Zstd,
            _ => Compression::None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Gzip => "gzip",
            Compression::Bzip2 => "bzip2",
            Compression::Xz => "xz",
            Compression::Zstd => "zstd",
        }
    }

    /// The file name suffixes these streams carry, stripped before the
    /// particle format is told by name.
    const SUFFIXES: [&'static str; 5] = [".gz", ".bz2", ".xz", ".zst", ".zstd"];
}

/// Counts the bytes read through it: where a broken compressed stream was
/// found.
struct Counted<R> {
    inner: R,
    read: std::rc::Rc<std::cell::Cell<u64>>,
}

impl<R: Read> Read for Counted<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read.set(self.read.get() + n as u64);
        Ok(n)
    }
}

/// The compression of the file at `path`, from its first bytes.
pub fn compression_of(path: &Path) -> Result<Compression> {
    let mut head = [0u8; 6];
    let mut file = std::fs::File::open(path).map_err(|e| ParticleError::io(path, e))?;
    let mut n = 0;
    while n < head.len() {
        match file.read(&mut head[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(ParticleError::io(path, e)),
        }
    }
    Ok(Compression::detect(&head[..n]))
}

/// Reads the whole file, decompressing gzip, bzip2, xz and zstd streams
/// (told by content; concatenated members too). The decompressed size is
/// bounded by `limits.max_alloc_bytes`; a broken stream is an error naming
/// the compressed byte offset where it was found.
pub fn read_bytes(path: &Path, limits: &Limits) -> Result<Vec<u8>> {
    read_stream(path, limits, compression_of(path)?)
}

/// [`read_bytes`] of a file whose compression is known.
fn read_stream(path: &Path, limits: &Limits, compression: Compression) -> Result<Vec<u8>> {
    let file = std::fs::File::open(path).map_err(|e| ParticleError::io(path, e))?;
    let mut out = Vec::new();
    if compression == Compression::None {
        let len = file.metadata().map(|m| m.len()).unwrap_or(0);
        if len > limits.max_alloc_bytes {
            return Err(ParticleError::format(
                path,
                Location::File,
                format!(
                    "file of {len} bytes exceeds the allocation limit of {} bytes",
                    limits.max_alloc_bytes
                ),
            ));
        }
        out.reserve_exact(len as usize);
        let mut file = file;
        file.read_to_end(&mut out)
            .map_err(|e| ParticleError::io(path, e))?;
        return Ok(out);
    }
    let read = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let counted = std::io::BufReader::with_capacity(
        1 << 16,
        Counted {
            inner: file,
            read: read.clone(),
        },
    );
    let mut stream: Box<dyn Read> = match compression {
        Compression::Gzip => Box::new(flate2::bufread::MultiGzDecoder::new(counted)),
        Compression::Bzip2 => Box::new(bzip2::bufread::MultiBzDecoder::new(counted)),
        Compression::Xz => Box::new(liblzma::bufread::XzDecoder::new_multi_decoder(counted)),
        Compression::Zstd => Box::new(ruzstd::decoding::StreamingDecoder::new(counted).map_err(
            |e| {
                ParticleError::format(
                    path,
                    Location::Offset(0),
                    format!("broken zstd stream: {e}"),
                )
            },
        )?),
        Compression::None => unreachable!("handled above"),
    };
    stream
        .by_ref()
        .take(limits.max_alloc_bytes.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| {
            ParticleError::format(
                path,
                Location::Offset(read.get()),
                format!(
                    "broken {} stream (at or before this compressed byte, after {} decompressed bytes): {e}",
                    compression.name(),
                    out.len()
                ),
            )
        })?;
    if out.len() as u64 > limits.max_alloc_bytes {
        return Err(ParticleError::format(
            path,
            Location::File,
            format!(
                "decompressed data exceeds the allocation limit of {} bytes",
                limits.max_alloc_bytes
            ),
        ));
    }
    Ok(out)
}

/// Files at least this large are memory-mapped instead of copied: a read
/// from the page cache is then bound by decoding alone.
const MAP_FROM_BYTES: u64 = 1 << 20;

/// A file's bytes, copied or mapped.
enum FileBytes {
    Owned(Vec<u8>),
    Mapped(crate::mmap::Mmap),
}

impl std::ops::Deref for FileBytes {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        match self {
            FileBytes::Owned(v) => v,
            FileBytes::Mapped(m) => m,
        }
    }
}

/// Large uncompressed files are mapped (checked against the same limit as
/// a copy); everything else goes through [`read_bytes`]. Returns the
/// (decompressed) bytes and how the file was compressed.
fn load(path: &Path, limits: &Limits) -> Result<(FileBytes, Compression)> {
    let compression = compression_of(path)?;
    let len = std::fs::metadata(path)
        .map_err(|e| ParticleError::io(path, e))?
        .len();
    if compression != Compression::None || len < MAP_FROM_BYTES || len > limits.max_alloc_bytes {
        return read_stream(path, limits, compression).map(|b| (FileBytes::Owned(b), compression));
    }
    // Files being rewritten in place should go through `read_bytes` (see
    // `map_file`).
    let map = crate::mmap::map_file(path).map_err(|e| ParticleError::io(path, e))?;
    Ok((FileBytes::Mapped(map), compression))
}

/// Reads any supported particle file, applies the radius rule and validates
/// the result.
pub fn read_path(path: &Path, opts: &ReadOptions) -> Result<ParticleSet> {
    let (bytes, compression) = load(path, &opts.limits)?;
    let format = Format::detect(path, &bytes[..bytes.len().min(4096)]);
    let mut set = match format {
        Some(Format::Mmpld) if opts.column.is_some() => {
            return Err(ParticleError::Unsupported {
                path: path.into(),
                message: format!(
                    "MMPLD has no named per-particle columns (asked for `{}`); its per-particle value is `intensity`",
                    opts.column.as_deref().unwrap_or_default()
                ),
            })
        }
        Some(Format::Gro | Format::Pdb | Format::Cif | Format::Xtc | Format::Dcd)
            if opts.column.is_some() =>
        {
            return Err(ParticleError::Unsupported {
                path: path.into(),
                message: format!(
                    "this file has no per-particle value columns (asked for `{}`); colour by `element` or `type`",
                    opts.column.as_deref().unwrap_or_default()
                ),
            })
        }
        Some(Format::Mmpld) => mmpld::parse(path, &bytes, opts)?,
        Some(Format::LammpsDump) => lammps::parse(path, &bytes, opts)?,
        Some(Format::Xyz) => xyz::parse(path, &bytes, opts)?,
        Some(Format::Gro) => crate::gro::parse(path, &bytes, opts)?,
        Some(Format::Pdb) => crate::pdb::parse(path, &bytes, opts)?,
        Some(Format::Cif) => crate::pdb::parse_cif(path, &bytes, opts)?,
        Some(Format::Xtc) => read_trajectory(path, &bytes, opts, Trajectory::Xtc)?,
        Some(Format::Dcd) => read_trajectory(path, &bytes, opts, Trajectory::Dcd)?,
        None => {
            return Err(ParticleError::Unsupported {
                path: path.into(),
                message: "unknown particle format (expected .mmpld, a LAMMPS dump, .xyz, .gro, .pdb, .cif, or an .xtc or .dcd trajectory; gzip, bzip2, xz or zstd compressed allowed)".into(),
            })
        }
    };
    // MMPLD decodes only its share; the others are cut here.
    if format != Some(Format::Mmpld) {
        set = cut_to_share(set, opts);
    }
    if compression != Compression::None {
        set.source.notes.insert(
            0,
            (
                "compression".into(),
                format!(
                    "{} ({} bytes decompressed)",
                    compression.name(),
                    bytes.len()
                ),
            ),
        );
    }
    opts.radius.apply(&mut set, path)?;
    set.validate(path)?;
    Ok(set)
}

/// The positions-only trajectories, read with a topology.
#[derive(Clone, Copy)]
enum Trajectory {
    Xtc,
    Dcd,
}

/// Frame `opts.frame` of an XTC or DCD trajectory, with the atoms of its
/// topology (read whole, frame 0) and their positions replaced, in Å as
/// every reader gives lengths (an XTC's nm × 10).
fn read_trajectory(
    path: &Path,
    bytes: &[u8],
    opts: &ReadOptions,
    kind: Trajectory,
) -> Result<ParticleSet> {
    let name = match kind {
        Trajectory::Xtc => "XTC",
        Trajectory::Dcd => "DCD",
    };
    let Some(topology) = &opts.topology else {
        return Err(ParticleError::Unsupported {
            path: path.into(),
            message: format!("a {name} trajectory holds positions only: give its atoms with --topology FILE (.gro, .pdb or .cif)"),
        });
    };
    let topo_opts = ReadOptions {
        frame: 0,
        share: None,
        topology: None,
        ..opts.clone()
    };
    let mut set = read_path(topology, &topo_opts)?;
    match set.source.format.as_str() {
        "GROMACS gro" | "PDB" | "mmCIF" => {}
        other => {
            return Err(ParticleError::Unsupported {
                path: topology.clone(),
                message: format!("a {other} file is no {name} topology (use .gro, .pdb or .cif)"),
            })
        }
    }
    let mut notes = vec![(
        "topology".to_string(),
        format!("{} ({})", topology.display(), set.source.format),
    )];
    let (positions, frames, scale) = match kind {
        Trajectory::Xtc => {
            let f = crate::xtc::read(path, bytes, opts.frame, set.len())?;
            notes.push(("step, time".into(), format!("{}, {} ps", f.step, f.time)));
            notes.push(("box".into(), format!("{:?} nm", f.boxvec)));
            notes.push(("units".into(), "Å (the trajectory's nm × 10)".into()));
            (f.positions, f.frames, crate::gro::ANGSTROM_PER_NM)
        }
        Trajectory::Dcd => {
            let f = crate::dcd::read(path, bytes, opts.frame, set.len())?;
            notes.push(("units".into(), "Å".into()));
            (f.positions, f.frames, 1.0)
        }
    };
    for (i, p) in positions.iter().enumerate() {
        (set.x[i], set.y[i], set.z[i]) = (p[0] * scale, p[1] * scale, p[2] * scale);
    }
    notes.extend(set.source.notes.drain(..).filter(|(k, _)| k == "types"));
    set.source = crate::set::SourceInfo {
        format: name.into(),
        version: None,
        frames,
        frame: opts.frame,
        stated_bbox: None,
        notes,
        value_columns: Vec::new(),
    };
    Ok(set)
}

/// A whole set cut to `opts.share`, if any.
fn cut_to_share(mut set: ParticleSet, opts: &ReadOptions) -> ParticleSet {
    if let Some(share) = opts.share {
        set.keep_range(share.range(set.len() as u64));
    }
    set
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapped_and_copied_reads_agree() {
        // 120k particles: 1.4 MB, above MAP_FROM_BYTES, so read_path maps it.
        let pts: Vec<[f32; 3]> = (0..120_000)
            .map(|i| [i as f32, (i % 7) as f32 * 0.5, -(i as f32) * 0.25])
            .collect();
        let set = ParticleSet::from_positions(&pts, 0.5);
        let path = std::env::temp_dir().join(format!("ndfi-map-{}.mmpld", std::process::id()));
        mmpld::write(&path, &set, &Default::default()).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() >= MAP_FROM_BYTES);
        let mapped = read_path(&path, &ReadOptions::default()).unwrap();
        let bytes = read_bytes(&path, &Limits::default()).unwrap();
        let copied = mmpld::parse(&path, &bytes, &ReadOptions::default()).unwrap();
        std::fs::remove_file(&path).ok();
        assert_eq!(mapped, copied);
        assert_eq!(mapped.x, set.x);
        assert_eq!(mapped.z, set.z);
    }

    #[test]
    fn detect_by_magic_and_name() {
        assert_eq!(
            Format::detect(Path::new("a.bin"), b"MMPLD\0"),
            Some(Format::Mmpld)
        );
        assert_eq!(
            Format::detect(Path::new("a.txt"), b"ITEM: TIMESTEP\n"),
            Some(Format::LammpsDump)
        );
        assert_eq!(
            Format::detect(Path::new("a.xyz.gz"), b"\x1f\x8b"),
            Some(Format::Xyz)
        );
        assert_eq!(
            Format::detect(Path::new("a.txt"), b"3\ncomment\n"),
            Some(Format::Xyz)
        );
        assert_eq!(Format::detect(Path::new("a.txt"), b"hello"), None);
    }
}
