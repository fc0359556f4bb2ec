//! NDF shading throughput, the bandwidth it implies, the ratio against the
//! supersampled ground truth, and nearest vs blended view interpolation.
//!
//! `cargo run --release -p ndfi-ndf --example shade_bench`
//!
//! Frames are `bin_radiance` (one light + the cube environment) plus
//! `shade_slice_into` over an in-memory `[W, W, B²]` slice (a baked 256²
//! slice tiled up to W, so every pixel is a real histogram).
//!
//! Measured (release, shared 2-core box under load ~3 from other builds,
//! 2 rayon threads): parallel f32 sum 7.0 GB/s; 256² B8 1.9 ms (518 fps),
//! 512² B8 10.0 ms (100 fps), 1024² B8 40.6 ms, 256² B16 7.9 ms, 512² B16
//! 39.7 ms, 1024² B16 150 ms, all ≈ 7 GB/s of NDF read (bandwidth bound);
//! ground truth 512² at 16 spp 220 ms (22× slower than NDF shading).
//! View interpolation (W 128, V 6, B 8, 8 random directions, mean PSNR vs
//! ground truth): Lambert nearest 28.3 dB, blend 30.5 dB; Phong 22.7 / 24.5.

use std::time::Instant;

use ndfi_math::{Image, SplitMix64, Vec3};
use ndfi_ndf::{bake, render_imposter, view_camera, BakeParams, Imposter, MipChoice, ViewInterp};
use ndfi_particles::synth::SynthKind;
use ndfi_raycast::{render, ColorSource, Scene, ViewBasis};
use ndfi_shade::{
    bin_radiance, shade_slice_into, DirectionalLight, EnvLight, EnvMap, Lambert, Lighting, Phong,
};
use rayon::prelude::*;

fn lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 50.0, [2.0, 1.8, 1.5])],
        [0.02; 3],
        [0.0; 4],
    )
    .with_env(EnvLight::new(EnvMap::Cube, 0.7, 15.0))
}

/// Best of `reps` wall times of `f`, in seconds.
fn best(reps: usize, mut f: impl FnMut()) -> f64 {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

fn psnr(a: &Image, b: &Image) -> f64 {
    let s: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum();
    -10.0 * (s / (3 * a.pixels.len()) as f64).log10()
}

fn main() {
    let threads = rayon::current_num_threads();
    println!("rayon threads: {threads}");

    // Memory bandwidth: a parallel sum over 512 MiB and a 256 MiB copy.
    let big = vec![1.0f32; 128 << 20];
    let mut sink = 0.0f32;
    let t_sum = best(3, || {
        sink += big
            .par_chunks(1 << 16)
            .map(|c| c.iter().sum::<f32>())
            .sum::<f32>()
    });
    let src = vec![7u8; 256 << 20];
    let mut dst = vec![1u8; 256 << 20];
    let t_cpy = best(3, || {
        dst.copy_from_slice(std::hint::black_box(&src));
        std::hint::black_box(&mut dst);
    });
    let bw_sum = (big.len() * 4) as f64 / t_sum / 1e9;
    let bw_cpy = 2.0 * src.len() as f64 / t_cpy / 1e9;
    println!(
        "memory: parallel f32 sum {bw_sum:.1} GB/s, memcpy {bw_cpy:.1} GB/s (read+write) [{sink}]"
    );
    drop(big);
    drop((src, dst));

    let set = SynthKind::parse("sphere-smooth", 200_000)
        .unwrap()
        .generate(1);
    let frame = set.bounding_sphere();
    let scene = Scene::with_frame(&set, frame);
    let dir = std::env::temp_dir();
    let light = lighting();
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);

    println!("\nshading (bin_radiance + shade_slice_into), Phong + 1 light + cube env:");
    println!("  W     B   ms/frame   fps    GB/s");
    for bins in [8u32, 16] {
        let params = BakeParams {
            res: 256,
            views: 1,
            bins,
            spp: 4,
            ..BakeParams::default()
        };
        let path = dir.join(format!("ndfi-shade-bench-{bins}.ndf"));
        bake(&set, &params, &path, &|_, _| {}).expect("bake");
        let imp = Imposter::open(&path).expect("open");
        let base = imp.view_slice(0, 0).unwrap().into_owned();
        let b2 = (bins * bins) as usize;
        let nb = imp.info().normal_bins();
        let omega = imp.info().view_grid().direction(0, 0);
        let basis = ViewBasis::from_direction(omega, imp.info().up);
        for w in [256usize, 512, 1024] {
            let k = w / 256;
            let mut slice = vec![0.0f32; w * w * b2];
            for y in 0..w {
                for x in 0..w {
                    let s = ((y / k) * 256 + x / k) * b2;
                    slice[(y * w + x) * b2..][..b2].copy_from_slice(&base[s..s + b2]);
                }
            }
            let mut out = vec![[0.0f32; 4]; w * w];
            let reps = if w >= 1024 { 5 } else { 20 };
            let t = best(reps, || {
                let rad = bin_radiance(
                    &nb,
                    [basis.right, basis.up, basis.omega],
                    &brdf,
                    &light,
                    [1.0; 3],
                );
                shade_slice_into(&slice, w, &rad, light.background, &mut out);
                std::hint::black_box(&mut out);
            });
            let gbs = (slice.len() * 4 + out.len() * 16) as f64 / t / 1e9;
            println!(
                "  {w:<5} {bins:<3} {:8.2} {:7.1} {gbs:6.1}",
                t * 1e3,
                1.0 / t
            );
            if w == 512 && bins == 8 {
                let cam = view_camera(frame, omega, 512);
                let tg = best(2, || {
                    render(&scene, &cam, 4, &brdf, &light, ColorSource::White);
                });
                println!(
                    "  ground truth render 512² at 16 spp (the bake's S=4): {:.1} ms, {:.0}x slower",
                    tg * 1e3,
                    tg / t
                );
            }
        }
        let _ = std::fs::remove_file(&path);
    }

    // Views between baked ones: nearest vs blend against the ground truth.
    let params = BakeParams {
        res: 128,
        views: 6,
        bins: 8,
        spp: 4,
        ..BakeParams::default()
    };
    let path = dir.join("ndfi-shade-bench-views.ndf");
    bake(&set, &params, &path, &|_, _| {}).expect("bake");
    let imp = Imposter::open(&path).expect("open");
    let lambert = Lambert { albedo: [0.8; 3] };
    let mut rng = SplitMix64::new(5);
    println!(
        "\nview interpolation, W 128, V 6, B 8, S 4, 8 random directions (PSNR dB, linear RGB):"
    );
    println!("  brdf     nearest   blend");
    for (name, b) in [
        ("lambert", &lambert as &dyn ndfi_shade::Brdf),
        ("phong", &brdf),
    ] {
        let (mut sn, mut sb) = (0.0, 0.0);
        let mut rng2 = SplitMix64::new(rng.next_u64());
        for _ in 0..8 {
            let z = rng2.next_f64() * 2.0 - 1.0;
            let phi = rng2.next_f64() * std::f64::consts::TAU;
            let s = (1.0 - z * z).sqrt();
            let omega = Vec3::new(s * phi.cos(), s * phi.sin(), z);
            let truth = render(
                &scene,
                &view_camera(frame, omega, 128),
                4,
                b,
                &light,
                ColorSource::White,
            );
            let n = render_imposter(
                &imp,
                omega,
                128,
                b,
                &light,
                MipChoice::Auto,
                ViewInterp::Nearest,
            );
            let bl = render_imposter(
                &imp,
                omega,
                128,
                b,
                &light,
                MipChoice::Auto,
                ViewInterp::Blend,
            );
            sn += psnr(&n, &truth) / 8.0;
            sb += psnr(&bl, &truth) / 8.0;
        }
        println!("  {name:<8} {sn:7.2} {sb:7.2}");
    }
    let t_blend = best(5, || {
        render_imposter(
            &imp,
            Vec3::new(0.3, 0.4, 0.866).normalize(),
            128,
            &brdf,
            &light,
            MipChoice::Auto,
            ViewInterp::Blend,
        );
    });
    let t_near = best(5, || {
        render_imposter(
            &imp,
            Vec3::new(0.3, 0.4, 0.866).normalize(),
            128,
            &brdf,
            &light,
            MipChoice::Auto,
            ViewInterp::Nearest,
        );
    });
    println!(
        "  render_imposter 128²: nearest {:.2} ms, blend {:.2} ms",
        t_near * 1e3,
        t_blend * 1e3
    );
    let _ = std::fs::remove_file(&path);
}
