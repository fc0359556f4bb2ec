//! Read speed of the MMPLD parser from memory: 10M FLOAT_XYZ particles,
//! median of 5 parses. Run with
//! `cargo run --release -p ndfi-particles --example mmpld_read_bench [N]`.

use std::path::Path;
use std::time::Instant;

use ndfi_math::SplitMix64;
use ndfi_particles::mmpld::{self, WriteOptions};
use ndfi_particles::{ParticleSet, ReadOptions};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(10_000_000);
    let mut rng = SplitMix64::new(1);
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * 100.0))
        .collect();
    let set = ParticleSet::from_positions(&pos, 0.5);
    drop(pos);
    let mut bytes = Vec::with_capacity(n * 12 + 1024);
    mmpld::write_to(&mut bytes, &set, &WriteOptions::default()).expect("in-memory write");
    drop(set);

    let opts = ReadOptions::default();
    let mut secs = Vec::new();
    for _ in 0..5 {
        let t = Instant::now();
        let s = mmpld::parse(Path::new("bench.mmpld"), &bytes, &opts).expect("parse");
        secs.push(t.elapsed().as_secs_f64());
        assert_eq!(s.len(), n);
    }
    secs.sort_by(f64::total_cmp);
    let med = secs[2];
    println!(
        "{n} FLOAT_XYZ particles, {} bytes: median {:.1} ms, {:.0} MB/s, {:.1} M particles/s (runs: {:?} ms)",
        bytes.len(),
        med * 1e3,
        bytes.len() as f64 / med / 1e6,
        n as f64 / med / 1e6,
        secs.iter().map(|s| (s * 1e4).round() / 10.0).collect::<Vec<_>>()
    );
}
