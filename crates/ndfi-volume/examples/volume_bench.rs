//! Splatting time and memory, and ray-marching frame rates, on the synthetic
//! shock slab. `cargo run --release -p ndfi-volume --example volume_bench [N...]`
//! (default 1000000 10000000).

use std::time::Instant;

use ndfi_particles::synth::SynthKind;
use ndfi_raycast::{Camera, Scene, ViewBasis};
use ndfi_shade::{DirectionalLight, Lambert, Lighting};
use ndfi_volume::{
    render_blend, render_volume, BlendParams, TransferFunction, Volume, VolumeParams,
};

/// Peak resident set of this process so far (Linux), in MiB.
fn peak_rss_mib() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kib| kib / 1024.0)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let counts: Vec<usize> = std::env::args()
        .skip(1)
        .map(|a| a.parse())
        .collect::<Result<_, _>>()?;
    let counts = if counts.is_empty() {
        vec![1_000_000, 10_000_000]
    } else {
        counts
    };
    println!("threads: {}", rayon::current_num_threads());
    let lighting = Lighting::new(
        vec![DirectionalLight::from_az_el(30.0, 50.0, [1.0; 3])],
        [0.1; 3],
        [0.0; 4],
    );
    let brdf = Lambert { albedo: [0.8; 3] };
    let tf = TransferFunction::default();
    for n in counts {
        let t = Instant::now();
        let set = SynthKind::parse("slab", n)?.generate(1);
        let gen_s = t.elapsed().as_secs_f64();
        let rss0 = peak_rss_mib();
        let t = Instant::now();
        let vol = Volume::build(&set, &VolumeParams::default())?;
        let build_s = t.elapsed().as_secs_f64();
        let g = vol.level(0);
        println!(
            "slab n={} (gen {gen_s:.2} s): build {build_s:.2} s, grid {:?} voxel {:.3} (mean r {:.3}), {} levels, volume {:.1} MiB, peak RSS {:.0} MiB (before build {:.0} MiB)",
            set.len(),
            g.dims(),
            g.voxel(),
            vol.mean_radius(),
            vol.levels().len(),
            vol.memory_bytes() as f64 / (1 << 20) as f64,
            peak_rss_mib(),
            rss0,
        );
        let frame = set.bounding_sphere();
        let basis = ViewBasis::from_az_el(30.0, 25.0);
        let cams = [
            ("ortho", Camera::ortho(frame, basis, 512, 512)),
            (
                "persp",
                Camera::perspective(frame, basis, 2.5 * frame.radius, 40.0, 512, 512),
            ),
        ];
        for (name, cam) in &cams {
            let t = Instant::now();
            let frames = 3;
            let mut cover = 0.0;
            for _ in 0..frames {
                let img = render_volume(&vol, cam, &brdf, &lighting, &tf);
                cover =
                    img.pixels.iter().map(|p| p[3] as f64).sum::<f64>() / img.pixels.len() as f64;
            }
            let s = t.elapsed().as_secs_f64() / frames as f64;
            println!(
                "  volume {name} 512²: {:.1} ms/frame = {:.2} frames/s (mean alpha {cover:.3})",
                s * 1e3,
                1.0 / s
            );
        }
        let t = Instant::now();
        let scene = Scene::new(&set);
        let scene_s = t.elapsed().as_secs_f64();
        for (name, cam) in &cams {
            let t = Instant::now();
            let _ = render_blend(
                &vol,
                &scene,
                &set,
                cam,
                &brdf,
                &lighting,
                &tf,
                BlendParams::default(),
            );
            let s = t.elapsed().as_secs_f64();
            println!(
                "  blend  {name} 512²: {:.1} ms/frame (scene build {scene_s:.2} s)",
                s * 1e3
            );
        }
    }
    Ok(())
}
