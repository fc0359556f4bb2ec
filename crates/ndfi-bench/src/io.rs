//! Reading and generating particles.

use std::path::Path;

use anyhow::Result;
use ndfi::math::SplitMix64;
use ndfi::particles::mmpld::{self, WriteOptions};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::{lammps, read_path, xyz, ParticleSet, ReadOptions};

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
    type Parse<'a> = &'a dyn Fn(&[u8]) -> ndfi::particles::Result<ParticleSet>;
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
