//! Times `compare` and the FLIP diff on two noisy 1024² images and prints the
//! metrics against noise amplitude:
//! `cargo run --release -p ndfi-metrics --example compare_timing`.

use std::time::Instant;

use ndfi_math::{Image, SplitMix64};
use ndfi_metrics::{compare, diff_image, DiffKind};

fn scene(n: u32) -> Image {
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

fn noisy(img: &Image, amplitude: f32, seed: u64) -> Image {
    let mut rng = SplitMix64::new(seed);
    let mut out = img.clone();
    for p in &mut out.pixels {
        for v in &mut p[..3] {
            *v = (*v + amplitude * (2.0 * rng.next_f32() - 1.0)).max(0.0);
        }
    }
    out
}

fn main() {
    let a = scene(1024);
    let b = noisy(&a, 0.05, 1);
    let t = Instant::now();
    let c = compare(&a, &b).unwrap();
    println!(
        "compare 1024x1024: {:.3} s  {c:?}",
        t.elapsed().as_secs_f64()
    );
    let t = Instant::now();
    diff_image(&a, &b, DiffKind::FlipMagma).unwrap();
    println!(
        "FLIP diff image 1024x1024: {:.3} s",
        t.elapsed().as_secs_f64()
    );

    let small = scene(96);
    println!("amplitude  psnr_srgb  ssim_srgb  flip(a,b)  flip(b,a)");
    for amp in [0.005, 0.02, 0.05, 0.1, 0.2] {
        let n = noisy(&small, amp, 11);
        let (ab, ba) = (compare(&small, &n).unwrap(), compare(&n, &small).unwrap());
        println!(
            "{amp:9}  {:9.4}  {:9.6}  {:9.6}  {:9.6}",
            ab.psnr_srgb, ab.ssim_srgb, ab.flip_mean, ba.flip_mean
        );
    }
}
