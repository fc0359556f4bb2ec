//! Reading and generating particles.

use std::path::Path;

use anyhow::Result;
use ndfi::math::SplitMix64;
use ndfi::particles::mmpld::{self, WriteOptions};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::{gro, lammps, pdb, read_path, xyz, ParticleSet, ReadOptions};

use crate::data::{ext_xyz, lammps_dump, DumpLayout};
use crate::report::{rates, reset_peak_rss, status_bytes, time_runs, Figure, Section, Target, MIB};
use crate::{Ctx, Scratch, Which};

/// `read_path` of a FLOAT_XYZ MMPLD file already in the page cache: the
/// file read plus the parse, i.e. what `ndfi render FILE` pays to load.
pub fn read(ctx: &Ctx) -> Result<Section> {
    let n = ctx.size(10_000_000, 1_000_000);
    let mut rng = SplitMix64::new(1);
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * 100.0))
        .collect();
    let set = ParticleSet::from_positions(&pos, 0.5);
    drop(pos);
    let dir = Scratch::new("read")?;
    let path = dir.path("float-xyz.mmpld");
    mmpld::write(&path, &set, &WriteOptions::default())?;
    drop(set);
    let bytes = std::fs::metadata(&path)?.len() as f64;
    let opts = ReadOptions::default();
    // One untimed read puts the file in the page cache.
    read_path(&path, &opts)?;
    let (secs, got) = time_runs(ctx.runs(Which::Read), || read_path(&path, &opts));
    let got = got?.len();
    anyhow::ensure!(got == n, "read {got} particles of {n}");
    let mut s = Section::new("read: MMPLD from the page cache");
    let label = format!("MMPLD read {}M FLOAT_XYZ from page cache", n / 1_000_000);
    s.push(Figure::new(label, "GB/s", rates(bytes, &secs, 1e-9)).at_least(1.0));
    s.push(Figure::new(
        "  particles",
        "M/s",
        rates(n as f64, &secs, 1e-6),
    ));
    s.note(format!(
        "{:.0} MB file (12 B a particle); time includes reading the file into memory",
        bytes / 1e6
    ));
    Ok(s)
}

/// Parse throughput of the text readers from memory (no target).
pub fn text(ctx: &Ctx) -> Result<Section> {
    let n = ctx.size(1_000_000, 100_000);
    let runs = ctx.runs(Which::Text);
    let opts = ReadOptions::default();
    let mut s = Section::new(format!("text: parse {n} atoms from memory"));
    let lmp = |b: &[u8]| lammps::parse(Path::new("bench.dump"), b, &opts);
    let xyzp = |b: &[u8]| xyz::parse(Path::new("bench.xyz"), b, &opts);
    let pdbp = |b: &[u8]| pdb::parse(Path::new("bench.pdb"), b, &opts);
    let cifp = |b: &[u8]| pdb::parse_cif(Path::new("bench.cif"), b, &opts);
    let grop = |b: &[u8]| gro::parse(Path::new("bench.gro"), b, &opts);
    type Parse<'a> = &'a dyn Fn(&[u8]) -> ndfi::particles::Result<ParticleSet>;
    let targeted: [(&str, String, Parse); 3] = [
        ("PDB ATOM records", crate::data::pdb(n), &pdbp),
        ("mmCIF _atom_site", crate::data::mmcif(n), &cifp),
        ("GROMACS .gro", crate::data::gro(n), &grop),
    ];
    for (label, text, parse) in targeted {
        let (secs, got) = time_runs(runs, || parse(text.as_bytes()));
        anyhow::ensure!(got?.len() == n, "{label}: wrong atom count");
        s.push(
            Figure::new(label, "MB/s", rates(text.len() as f64, &secs, 1e-6))
                .target_if(!ctx.quick, Target::AtLeast(150.0)),
        );
    }
    let cases: [(&str, String, Parse); 4] = [
        (
            "LAMMPS dump x y z, ids in order",
            lammps_dump(n, DumpLayout::Ordered),
            &lmp,
        ),
        (
            "LAMMPS dump x y z, ids shuffled",
            lammps_dump(n, DumpLayout::Shuffled),
            &lmp,
        ),
        (
            "LAMMPS dump xs ys zs triclinic",
            lammps_dump(n, DumpLayout::ScaledTriclinic),
            &lmp,
        ),
        ("extended XYZ", ext_xyz(n), &xyzp),
    ];
    for (label, text, parse) in cases {
        let (secs, got) = time_runs(runs, || parse(text.as_bytes()));
        anyhow::ensure!(got?.len() == n, "{label}: wrong atom count");
        s.push(Figure::new(
            label,
            "MB/s",
            rates(text.len() as f64, &secs, 1e-6),
        ));
    }
    s.note("parse only (the text is in memory); MB are 10⁶ bytes of text");
    Ok(s)
}

/// Generation of the 48M-particle shock slab: time and peak RSS.
pub fn gen(ctx: &Ctx) -> Result<Section> {
    let n = ctx.size(48_000_000, 4_800_000);
    let full = !ctx.quick;
    let kind = SynthKind::parse("slab", n)?;
    let mut secs = Vec::new();
    let mut peaks = Vec::new();
    let mut ratios = Vec::new();
    let mut got = 0;
    let mut reset = true;
    for _ in 0..ctx.runs(Which::Gen) {
        reset &= reset_peak_rss();
        let before = status_bytes("VmRSS").unwrap_or(0) as f64;
        let (t, set) = time_runs(1, || kind.generate(1));
        let peak = status_bytes("VmHWM").unwrap_or(0) as f64;
        let data = set.len() as f64 * (12.0 + if set.kind.is_some() { 4.0 } else { 0.0 });
        secs.push(t[0]);
        peaks.push(peak / MIB);
        ratios.push((peak - before) / data);
        got = set.len();
    }
    let mut s = Section::new(format!("gen: slab of {n} particles"));
    s.push(
        Figure::new(format!("generate {got} slab particles"), "s", secs)
            .target_if(full, Target::AtMost(30.0)),
    );
    s.push(Figure::new("  peak RSS (VmHWM)", "MiB", peaks));
    s.push(
        Figure::new("  peak RSS growth / particle data", "×", ratios)
            .target_if(full, Target::AtMost(2.0)),
    );
    s.note(
        "particle data = 12 B of f32 xyz (+4 B type) a particle; peak RSS grows linearly with N, \
         so this ratio (peak minus the RSS before generating) is its constant",
    );
    if !reset {
        s.note(
            "VmHWM could not be reset here: the peak includes earlier figures; run `ndfi bench gen` alone",
        );
    }
    Ok(s)
}

/// Compressed input (`read_path` of a compressed LAMMPS dump: decompress,
/// then parse) against the decompressor alone (`read_bytes`), each in MB of
/// decompressed text a second; and one frame of a 1M-atom XTC with its
/// `.gro` topology.
pub fn formats(ctx: &Ctx) -> Result<Vec<Section>> {
    use std::io::Write;
    let n = ctx.size(1_000_000, 100_000);
    let runs = ctx.runs(Which::Formats);
    let dir = Scratch::new("formats")?;
    let text = lammps_dump(n, DumpLayout::Ordered);
    let raw = text.as_bytes();
    let opts = ReadOptions::default();
    let mut s = Section::new(format!(
        "compressed: a LAMMPS dump of {n} atoms ({:.0} MB)",
        raw.len() as f64 / 1e6
    ));
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::new(6));
    gz.write_all(raw)?;
    let mut bz = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::new(6));
    bz.write_all(raw)?;
    let mut xz = liblzma::write::XzEncoder::new(Vec::new(), 3);
    xz.write_all(raw)?;
    let zst = ruzstd::encoding::compress_to_vec(raw, ruzstd::encoding::CompressionLevel::Fastest);
    let files = [
        ("gzip", gz.finish()?),
        ("bzip2", bz.finish()?),
        ("xz", xz.finish()?),
        ("zstd", zst),
    ];
    let full = !ctx.quick;
    for (codec, bytes) in files {
        let path = dir.path(&format!("dump_{codec}.lammpstrj"));
        std::fs::write(&path, &bytes)?;
        let limits = ndfi::particles::Limits::default();
        read_path(&path, &opts)?; // into the page cache
        let (dec, got) = time_runs(runs, || ndfi::particles::read_bytes(&path, &limits));
        anyhow::ensure!(got?.len() == raw.len(), "{codec}: wrong size");
        let (all, got) = time_runs(runs, || read_path(&path, &opts));
        anyhow::ensure!(got?.len() == n, "{codec}: wrong atom count");
        let mb = raw.len() as f64;
        s.push(Figure::new(
            format!("{codec}: decompressor alone"),
            "MB/s",
            rates(mb, &dec, 1e-6),
        ));
        s.push(Figure::new(
            format!("  {codec}: read (decompress + parse)"),
            "MB/s",
            rates(mb, &all, 1e-6),
        ));
        let ratio: Vec<f64> = dec.iter().zip(&all).map(|(d, a)| d / a).collect();
        s.push(
            Figure::new(format!("  {codec}: read / decompressor speed"), "×", ratio)
                .target_if(full, Target::AtLeast(0.8)),
        );
        s.note(format!(
            "{codec}: {:.1} MB compressed",
            bytes.len() as f64 / 1e6
        ));
    }
    s.note("MB are 10⁶ bytes of decompressed text; the stream is decoded into memory, then parsed (no overlap)");

    // XTC: a .gro topology and three frames of n atoms.
    let mut rng = SplitMix64::new(5);
    let base: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * 20.0))
        .collect();
    let mut topo = format!("bench\n{n:5}\n");
    for (i, p) in base.iter().enumerate() {
        use std::fmt::Write;
        let name = ["OW", "HW1", "HW2"][i % 3];
        writeln!(
            topo,
            "{:5}SOL  {name:>5}{:5}{:8.3}{:8.3}{:8.3}",
            (i / 3 + 1) % 100_000,
            (i + 1) % 100_000,
            p[0],
            p[1],
            p[2]
        )?;
    }
    topo.push_str("  20.00000  20.00000  20.00000\n");
    let top_path = dir.path("topology.gro");
    std::fs::write(&top_path, &topo)?;
    let xtc_path = dir.path("traj.xtc");
    let mut w = molly::XTCWriter::create(&xtc_path)?;
    for f in 0..3 {
        w.write_frame(&molly::Frame {
            step: f,
            time: f as f32,
            boxvec: [20.0, 0.0, 0.0, 0.0, 20.0, 0.0, 0.0, 0.0, 20.0],
            precision: 1000.0,
            positions: base.iter().flatten().map(|c| c + 0.01 * f as f32).collect(),
        })?;
    }
    drop(w);
    let xopts = ReadOptions {
        frame: 2,
        topology: Some(top_path.clone()),
        ..Default::default()
    };
    read_path(&xtc_path, &xopts)?;
    let (secs, got) = time_runs(runs, || read_path(&xtc_path, &xopts));
    anyhow::ensure!(got?.len() == n, "xtc: wrong atom count");
    let (top_secs, got) = time_runs(runs, || read_path(&top_path, &ReadOptions::default()));
    got?;
    let mut x = Section::new(format!("xtc: frame 2 of a {n}-atom trajectory"));
    x.push(
        Figure::new("read one frame with its .gro topology", "s", secs)
            .target_if(full, Target::AtMost(1.0)),
    );
    x.push(Figure::new("  of which the topology", "s", top_secs));
    x.note(format!(
        "XTC {:.1} MB (3 frames, precision 1000), topology {:.0} MB; molly decodes the frame",
        std::fs::metadata(&xtc_path)?.len() as f64 / 1e6,
        topo.len() as f64 / 1e6
    ));
    Ok(vec![s, x])
}
