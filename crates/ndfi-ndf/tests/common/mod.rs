//! Shared fixtures for the ndfi-ndf integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

use ndfi_math::{Image, SplitMix64};
use ndfi_ndf::{bake, BakeParams, Imposter};
use ndfi_particles::ParticleSet;

/// One unit sphere at the origin: its framing sphere is itself.
pub fn unit_sphere() -> ParticleSet {
    ParticleSet::from_positions(&[[0.0, 0.0, 0.0]], 1.0)
}

/// `n` spheres of radius 0.3 at seeded random positions in a 4-unit box,
/// translated far from the origin so that precision matters.
pub fn random_spheres(n: usize, seed: u64) -> ParticleSet {
    let mut r = SplitMix64::new(seed);
    let p: Vec<[f32; 3]> = (0..n)
        .map(|_| [0, 1, 2].map(|_| (r.next_f64() * 4.0) as f32 + 1000.0))
        .collect();
    ParticleSet::from_positions(&p, 0.3)
}

/// A fresh path in the test target's scratch directory.
pub fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-ndf-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

/// Bakes to `name` in the scratch directory and opens the result.
pub fn bake_open(set: &ParticleSet, params: &BakeParams, name: &str) -> Imposter {
    let out = scratch(name);
    bake(set, params, &out, &|_, _| {}).unwrap();
    Imposter::open(&out).unwrap()
}

/// RMSE over RGB of linear floats.
pub fn rmse(a: &Image, b: &Image) -> f64 {
    let s: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum();
    (s / (3 * a.pixels.len()) as f64).sqrt()
}
