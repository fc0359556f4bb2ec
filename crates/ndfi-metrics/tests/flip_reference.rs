//! FLIP against NVIDIA's own implementation. The reference means below were
//! computed with NVIDIA's `flip-evaluator` package (PyPI, version 1.7, LDR
//! mode, its default 67.02 pixels per degree) on exactly these image pairs;
//! regenerate them with `python tests/data/flip_reference.py` after
//! `pip install flip-evaluator numpy`.

use ndfi_math::{srgb_to_linear, Image};
use ndfi_metrics::compare;

const W: u32 = 64;
const H: u32 = 48;

/// The base image as 8-bit sRGB values, the same formula as the script.
fn base(x: i32, y: i32) -> [i32; 3] {
    [
        (x * 4 + y * 2) % 256,
        (x * 3 + 40) % 256,
        ((x / 8 + y / 8) % 2) * 160 + 40,
    ]
}

/// `base` plus a fixed ±5k pattern, clipped to 8 bits.
fn image(k: i32) -> Image {
    let mut img = Image::new(W, H, [0.0, 0.0, 0.0, 1.0]);
    for y in 0..H as i32 {
        for x in 0..W as i32 {
            let d = ((x * 13 + y * 7) % 11 - 5) * k;
            let c = base(x, y).map(|v| srgb_to_linear((v + d).clamp(0, 255) as f32 / 255.0));
            img.set(x as u32, y as u32, [c[0], c[1], c[2], 1.0]);
        }
    }
    img
}

#[test]
fn mean_flip_matches_nvidia_reference_implementation() {
    let reference = image(0);
    for (k, nvidia) in [
        (1, 0.016683733090758324),
        (4, 0.04982680082321167),
        (12, 0.16424044966697693),
    ] {
        let ours = compare(&reference, &image(k)).unwrap().flip_mean;
        // Measured agreement: within 3e-4 relative (f32 arithmetic in both,
        // in different order); 1e-3 relative is far below the spacing of the
        // three cases.
        assert!(
            (ours - nvidia).abs() < 1e-3 * nvidia,
            "k = {k}: ndfi FLIP {ours}, NVIDIA flip-evaluator {nvidia}"
        );
    }
}
