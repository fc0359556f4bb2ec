//! Throughput of the text readers on generated files of N atoms (default 1M):
//! a `dump custom` with ids in order and in shuffled (MPI rank) order, a
//! scaled triclinic dump, and an extended XYZ.
//!
//! cargo run --release -p ndfi-particles --example text_read_bench [-- N]

use std::fmt::Write;
use std::path::Path;
use std::time::Instant;

use ndfi_math::SplitMix64;
use ndfi_particles::{lammps, xyz, ParticleSet, ReadOptions};

fn dump(n: usize, shuffled: bool, scaled: bool) -> String {
    let mut rng = SplitMix64::new(42);
    let mut ids: Vec<usize> = (1..=n).collect();
    if shuffled {
        for i in (1..n).rev() {
            ids.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
        }
    }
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
        writeln!(s, "{id} {t} {:.6} {:.6} {:.6} 0.5", p[0], p[1], p[2]).unwrap();
    }
    s
}

fn ext_xyz(n: usize) -> String {
    let mut rng = SplitMix64::new(7);
    let mut s = format!(
        "{n}\nLattice=\"100 0 0 0 100 0 0 0 100\" Properties=species:S:1:pos:R:3:radius:R:1\n"
    );
    for _ in 0..n {
        let p = [0, 1, 2].map(|_| rng.next_f32() * 100.0);
        let e = ["Al", "O", "Ti"][(rng.next_u64() % 3) as usize];
        writeln!(s, "{e} {:.6} {:.6} {:.6} 1.2", p[0], p[1], p[2]).unwrap();
    }
    s
}

fn time(label: &str, bytes: &[u8], parse: impl Fn(&[u8]) -> ParticleSet) {
    let mut best = f64::INFINITY;
    let mut n = 0;
    for _ in 0..3 {
        let t = Instant::now();
        let set = parse(bytes);
        best = best.min(t.elapsed().as_secs_f64());
        n = set.len();
    }
    println!(
        "{label:<28} {n} atoms, {:.1} MB: best of 3 {:.1} ms = {:.0} MB/s, {:.1} M atoms/s",
        bytes.len() as f64 / 1e6,
        best * 1e3,
        bytes.len() as f64 / 1e6 / best,
        n as f64 / 1e6 / best
    );
}

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .map(|a| a.parse().expect("N must be a number"))
        .unwrap_or(1_000_000);
    let opts = ReadOptions::default();
    let lmp = |b: &[u8]| lammps::parse(Path::new("bench.dump"), b, &opts).unwrap();
    time(
        "LAMMPS x y z, ids in order",
        dump(n, false, false).as_bytes(),
        lmp,
    );
    time(
        "LAMMPS x y z, ids shuffled",
        dump(n, true, false).as_bytes(),
        lmp,
    );
    time(
        "LAMMPS xs ys zs triclinic",
        dump(n, false, true).as_bytes(),
        lmp,
    );
    let x = |b: &[u8]| xyz::parse(Path::new("bench.xyz"), b, &opts).unwrap();
    time("extended XYZ", ext_xyz(n).as_bytes(), x);
}
