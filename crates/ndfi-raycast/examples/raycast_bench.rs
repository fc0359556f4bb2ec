//! Throughput of the first-hit queries at 1M particles (not a test).
//! `cargo run --release -p ndfi-raycast --example raycast_bench [N] [RUNS]`
//! (`BENCH_CASE="gas ortho"` runs only the matching cases).

use std::time::Instant;

use ndfi_math::SplitMix64;
use ndfi_particles::ParticleSet;
use ndfi_raycast::{render, Camera, ColorSource, Scene, ViewBasis};
use ndfi_shade::{DirectionalLight, Lighting, Phong};
use rayon::prelude::*;

/// Uniform gas in a cube of side 100.
fn gas(n: usize) -> ParticleSet {
    let mut rng = SplitMix64::new(1);
    let p: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| (rng.next_f64() * 100.0) as f32))
        .collect();
    ParticleSet::from_positions(&p, 0.3)
}

/// Shell of radius 100 and thickness 2, dense enough to be opaque.
fn shell(n: usize) -> ParticleSet {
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

/// CPU seconds (user + system) this process has used, from /proc (Linux):
/// on a shared machine, rays per CPU-second are steadier than wall time.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<f64> = after
        .split_whitespace()
        .filter_map(|v| v.parse().ok())
        .collect();
    // Fields 14 and 15 of stat (utime, stime) are 11 and 12 after the name; 100 Hz ticks.
    f.get(10)
        .zip(f.get(11))
        .map_or(0.0, |(u, s)| (u + s) / 100.0)
}

/// Rays per wall second and per CPU second of one whole view: the view
/// prepared once (`Scene::sampler`, included in the time), then its row
/// blocks traced in parallel; and the coverage.
fn rays_per_s(scene: &Scene, cam: &Camera, s: u32, runs: usize) -> (f64, f64, f64) {
    let mut times = Vec::new();
    let mut cover = 0.0;
    let cpu0 = cpu_seconds();
    for _ in 0..runs {
        let t = Instant::now();
        let sampler = scene.sampler(cam, s);
        let bp = sampler.band_pixels();
        let block = bp * 16u32.div_ceil(bp);
        let hits: u64 = (0..cam.height().div_ceil(block))
            .into_par_iter()
            .map(|b| {
                let rows = b * block..((b + 1) * block).min(cam.height());
                let mut n = 0u64;
                sampler.trace_rows(rows, &mut |_, _, hs| {
                    n += hs.iter().filter(|h| h.is_some()).count() as u64
                });
                n
            })
            .sum();
        times.push(t.elapsed().as_secs_f64());
        cover = hits as f64 / (cam.width() as f64 * cam.height() as f64 * (s * s) as f64);
    }
    let cpu = cpu_seconds() - cpu0;
    times.sort_by(f64::total_cmp);
    let rays = cam.width() as f64 * cam.height() as f64 * (s * s) as f64;
    (
        rays / times[times.len() / 2],
        rays * runs as f64 / cpu,
        cover,
    )
}

fn main() {
    // Optional case filter, e.g. `gas ortho 1024`.
    let filter = std::env::var("BENCH_CASE").ok();
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(1_000_000, |a| a.parse().expect("N"));
    let runs: usize = args.get(2).map_or(5, |a| a.parse().expect("RUNS"));
    println!(
        "threads {}, N {n}, median of {runs}",
        rayon::current_num_threads()
    );
    for (name, set) in [("gas", gas(n)), ("shell", shell(n))] {
        let mut builds = Vec::new();
        let mut scene = None;
        let build_runs = runs.min(3);
        for _ in 0..build_runs {
            let t = Instant::now();
            scene = Some(Scene::new(&set));
            builds.push(t.elapsed().as_secs_f64());
        }
        builds.sort_by(f64::total_cmp);
        let scene = scene.expect("built");
        let data = set.len() * 16; // xyz + radius as f32
        println!(
            "{name}: build {:.1} ms, structure {:.1} MiB = {:.2}x particle data (xyz+r f32)",
            builds[build_runs / 2] * 1e3,
            scene.memory_bytes() as f64 / (1 << 20) as f64,
            scene.memory_bytes() as f64 / data as f64
        );
        let frame = scene.frame();
        if filter
            .as_ref()
            .is_none_or(|f| format!("{name} render").contains(f.as_str()))
        {
            // Whole shaded render (trace + Phong per hit sample + box filter).
            let cam = Camera::ortho(frame, ViewBasis::from_az_el(30.0, 20.0), 256, 256);
            let brdf = Phong::povray([0.7; 3], [0.3; 3], 20.0);
            let light = Lighting::new(
                vec![DirectionalLight::from_az_el(40.0, 50.0, [3.0; 3])],
                [0.05; 3],
                [0.0; 4],
            );
            let mut t: Vec<f64> = (0..runs)
                .map(|_| {
                    let t0 = Instant::now();
                    std::hint::black_box(render(
                        &scene,
                        &cam,
                        16,
                        &brdf,
                        &light,
                        ColorSource::White,
                    ));
                    t0.elapsed().as_secs_f64()
                })
                .collect();
            t.sort_by(f64::total_cmp);
            println!(
                "  render ortho 256^2 16x16spp Phong: {:.0} ms ({:.2} M samples/s)",
                t[runs / 2] * 1e3,
                256.0 * 256.0 * 256.0 / t[runs / 2] / 1e6
            );
        }

        let b = ViewBasis::from_az_el(30.0, 20.0);
        for (label, cam, s) in [
            ("ortho 1024^2 1spp", Camera::ortho(frame, b, 1024, 1024), 1),
            (
                "ortho 256^2 16x16spp",
                Camera::ortho(frame, b, 256, 256),
                16,
            ),
            (
                "persp 1024^2 1spp",
                Camera::perspective(frame, b, 3.0 * frame.radius, 45.0, 1024, 1024),
                1,
            ),
            (
                "persp 128^2 16x16spp",
                Camera::perspective(frame, b, 3.0 * frame.radius, 45.0, 128, 128),
                16,
            ),
        ] {
            if !filter
                .as_ref()
                .is_none_or(|f| format!("{name} {label}").contains(f.as_str()))
            {
                continue;
            }
            let (r, rc, cover) = rays_per_s(&scene, &cam, s, runs);
            println!(
                "  {label:22} {:8.2} M rays/s wall, {:8.2} M rays per CPU-s  (coverage {cover:.3})",
                r / 1e6,
                rc / 1e6
            );
        }
    }
}
