//! Seeded inputs of the benchmarks: particle sets the synthetic kinds lack,
//! text files for the parsers, and images for the metrics.

use std::fmt::Write;

use ndfi::math::{Image, SplitMix64};
use ndfi::particles::ParticleSet;

/// Uniform gas of radius-0.3 spheres in a cube of side 100.
pub fn gas(n: usize) -> ParticleSet {
    let mut rng = SplitMix64::new(1);
    let p: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| (rng.next_f64() * 100.0) as f32))
        .collect();
    ParticleSet::from_positions(&p, 0.3)
}

/// Spherical shell of radius 100 and thickness 2: opaque at 1M particles,
/// so most rays stop at the first layer.
pub fn shell(n: usize) -> ParticleSet {
    let mut rng = SplitMix64::new(2);
    let p: Vec<[f32; 3]> = (0..n)
        .map(|_| {
            let z = 2.0 * rng.next_f64() - 1.0;
            let phi = std::f64::consts::TAU * rng.next_f64();
            let s = (1.0 - z * z).sqrt();
            let r = 99.0 + 2.0 * rng.next_f64();
            [
                (r * s * phi.cos()) as f32,
                (r * s * phi.sin()) as f32,
                (r * z) as f32,
            ]
        })
        .collect();
    ParticleSet::from_positions(&p, 0.3)
}

/// How a generated LAMMPS dump lays out its atoms.
#[derive(Clone, Copy)]
pub enum DumpLayout {
    /// `x y z`, ids 1..N in order.
    Ordered,
    /// `x y z`, ids shuffled as MPI ranks write them.
    Shuffled,
    /// `xs ys zs` in a triclinic box.
    ScaledTriclinic,
}

/// A `dump custom` of `n` atoms: `id type <coords> radius`.
pub fn lammps_dump(n: usize, layout: DumpLayout) -> String {
    let mut rng = SplitMix64::new(42);
    let mut ids: Vec<usize> = (1..=n).collect();
    if matches!(layout, DumpLayout::Shuffled) {
        for i in (1..n).rev() {
            ids.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
    }
    let scaled = matches!(layout, DumpLayout::ScaledTriclinic);
    let (cols, bounds) = if scaled {
        (
            "xs ys zs",
            "BOX BOUNDS xy xz yz pp pp pp\n-1 101 2\n0 100.5 -1\n0 100 0.5",
        )
    } else {
        ("x y z", "BOX BOUNDS pp pp pp\n0 100\n0 100\n0 100")
    };
    let mut s = format!(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{n}\nITEM: {bounds}\nITEM: ATOMS id type {cols} radius\n"
    );
    let scale = if scaled { 1.0 } else { 100.0 };
    for id in ids {
        let p = [0, 1, 2].map(|_| rng.next_f32() * scale);
        let t = 1 + rng.next_u64() % 3;
        writeln!(s, "{id} {t} {:.6} {:.6} {:.6} 0.5", p[0], p[1], p[2]).expect("String");
    }
    s
}

/// An extended XYZ of `n` atoms of three species with per-atom radii.
pub fn ext_xyz(n: usize) -> String {
    let mut rng = SplitMix64::new(7);
    let mut s = format!(
        "{n}\nLattice=\"100 0 0 0 100 0 0 0 100\" Properties=species:S:1:pos:R:3:radius:R:1\n"
    );
    for _ in 0..n {
        let p = [0, 1, 2].map(|_| rng.next_f32() * 100.0);
        let e = ["Al", "O", "Ti"][(rng.next_u64() % 3) as usize];
        writeln!(s, "{e} {:.6} {:.6} {:.6} 1.2", p[0], p[1], p[2]).expect("String");
    }
    s
}

/// A set as a LAMMPS `dump custom` (for tools that read no MMPLD).
pub fn set_as_dump(set: &ParticleSet) -> String {
    let (lo, hi) = set.bounding_box();
    let mut s = format!(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff ff ff\n{} {}\n{} {}\n{} {}\nITEM: ATOMS id type x y z radius\n",
        set.len(),
        lo.x,
        hi.x,
        lo.y,
        hi.y,
        lo.z,
        hi.z
    );
    for i in 0..set.len() {
        let p = set.position(i);
        let t = set.kind.as_ref().map_or(1, |k| k[i]);
        writeln!(
            s,
            "{} {t} {} {} {} {}",
            i + 1,
            p[0],
            p[1],
            p[2],
            set.radius_of(i)
        )
        .expect("String");
    }
    s
}

/// A smooth test picture (gradients and rings) of side `n`.
pub fn picture(n: u32) -> Image {
    let mut im = Image::new(n, n, [0.0; 4]);
    for y in 0..n {
        for x in 0..n {
            let (u, v) = (x as f32 / n as f32, y as f32 / n as f32);
            let ring = (((u - 0.5).powi(2) + (v - 0.4).powi(2)).sqrt() * 25.0).sin() * 0.5 + 0.5;
            im.set(x, y, [0.1 + 0.6 * u, 0.2 + 0.5 * ring, 0.7 - 0.5 * v, 1.0]);
        }
    }
    im
}

/// `img` with uniform noise of `amplitude` added to RGB.
pub fn noisy(img: &Image, amplitude: f32, seed: u64) -> Image {
    let mut rng = SplitMix64::new(seed);
    let mut out = img.clone();
    for p in &mut out.pixels {
        for v in &mut p[..3] {
            *v = (*v + amplitude * (2.0 * rng.next_f32() - 1.0)).max(0.0);
        }
    }
    out
}

/// A PDB file of `n` atoms of a protein-like mix (N, C, O, S, H with their
/// columns 77–78), as PDB writers lay them out.
pub fn pdb(n: usize) -> String {
    let mut rng = SplitMix64::new(43);
    let mut s = String::from("HEADER    BENCHMARK\nCRYST1  100.000  100.000  100.000  90.00  90.00  90.00 P 1           1\n");
    const ATOMS: [(&str, &str); 5] = [
        (" N  ", "N"),
        (" CA ", "C"),
        (" C  ", "C"),
        (" O  ", "O"),
        (" HA ", "H"),
    ];
    for i in 0..n {
        let (name, el) = ATOMS[i % ATOMS.len()];
        let p = [0, 1, 2].map(|_| rng.next_f32() * 99.0);
        writeln!(
            s,
            "ATOM  {:5} {name} ALA A{:4}    {:8.3}{:8.3}{:8.3}  1.00  0.00          {el:>2}",
            i % 100_000,
            (i / 5) % 10_000,
            p[0],
            p[1],
            p[2]
        )
        .expect("String");
    }
    s.push_str("END\n");
    s
}

/// An mmCIF `_atom_site` table of `n` atoms (the columns the PDB writes).
pub fn mmcif(n: usize) -> String {
    let mut rng = SplitMix64::new(44);
    let mut s = String::from("data_BENCH\n#\nloop_\n");
    for c in [
        "group_PDB",
        "id",
        "type_symbol",
        "label_atom_id",
        "label_alt_id",
        "label_comp_id",
        "label_asym_id",
        "label_entity_id",
        "label_seq_id",
        "pdbx_PDB_ins_code",
        "Cartn_x",
        "Cartn_y",
        "Cartn_z",
        "occupancy",
        "B_iso_or_equiv",
        "pdbx_PDB_model_num",
    ] {
        writeln!(s, "_atom_site.{c}").expect("String");
    }
    const ATOMS: [(&str, &str); 5] = [("N", "N"), ("CA", "C"), ("C", "C"), ("O", "O"), ("HA", "H")];
    for i in 0..n {
        let (name, el) = ATOMS[i % ATOMS.len()];
        let p = [0, 1, 2].map(|_| rng.next_f32() * 99.0);
        writeln!(
            s,
            "ATOM {} {el} {name} . ALA A 1 {} ? {:.3} {:.3} {:.3} 1.00 0.00 1",
            i + 1,
            i / 5 + 1,
            p[0],
            p[1],
            p[2]
        )
        .expect("String");
    }
    s.push_str("#\n");
    s
}

/// A GROMACS `.gro` of `n` atoms of water (OW, HW1, HW2), nm.
pub fn gro(n: usize) -> String {
    let mut rng = SplitMix64::new(45);
    let mut s = format!("benchmark water t= 0.0\n{n:5}\n");
    const NAMES: [&str; 3] = ["OW", "HW1", "HW2"];
    for i in 0..n {
        let p = [0, 1, 2].map(|_| rng.next_f32() * 9.9);
        writeln!(
            s,
            "{:5}SOL  {:>5}{:5}{:8.3}{:8.3}{:8.3}",
            (i / 3 + 1) % 100_000,
            NAMES[i % 3],
            (i + 1) % 100_000,
            p[0],
            p[1],
            p[2]
        )
        .expect("String");
    }
    s.push_str("  10.00000  10.00000  10.00000\n");
    s
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use ndfi::particles::{lammps, xyz, ReadOptions};

    use super::*;

    #[test]
    fn generated_text_parses_to_every_atom() {
        let opts = ReadOptions::default();
        for layout in [
            DumpLayout::Ordered,
            DumpLayout::Shuffled,
            DumpLayout::ScaledTriclinic,
        ] {
            let text = lammps_dump(50, layout);
            let set = lammps::parse(Path::new("t.dump"), text.as_bytes(), &opts).unwrap();
            assert_eq!(set.len(), 50);
        }
        let set = xyz::parse(Path::new("t.xyz"), ext_xyz(40).as_bytes(), &opts).unwrap();
        assert_eq!(set.len(), 40);
    }

    #[test]
    fn dump_of_a_set_reads_back_its_positions() {
        let set = shell(30);
        let text = set_as_dump(&set);
        let back = lammps::parse(
            Path::new("t.dump"),
            text.as_bytes(),
            &ReadOptions::default(),
        )
        .unwrap();
        assert_eq!(back.len(), 30);
        for i in 0..30 {
            assert_eq!(back.position(i), set.position(i));
        }
    }
}
