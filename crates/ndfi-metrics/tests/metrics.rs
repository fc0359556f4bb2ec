//! Known answers and properties of the image metrics.

use ndfi_math::{linear_to_srgb, srgb_to_linear, Image, SplitMix64};
use ndfi_metrics::{compare, diff_image, DiffKind, MetricsError, Which, SSIM_WINDOW};

const C1: f64 = 0.01 * 0.01;

/// A smooth colour pattern with some structure, in linear light.
fn scene(w: u32, h: u32) -> Image {
    let mut im = Image::new(w, h, [0.0; 4]);
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
            let ring = (((u - 0.5).powi(2) + (v - 0.4).powi(2)).sqrt() * 25.0).sin() * 0.5 + 0.5;
            im.set(x, y, [0.1 + 0.6 * u, 0.2 + 0.5 * ring, 0.7 - 0.5 * v, 1.0]);
        }
    }
    im
}

/// `img` plus uniform noise of the given amplitude on linear R, G, B; the
/// same seed gives the same noise pattern, only scaled.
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

fn grey(w: u32, h: u32, srgb: f32) -> Image {
    let l = srgb_to_linear(srgb);
    Image::new(w, h, [l, l, l, 1.0])
}

#[test]
fn identical_images_are_perfect() {
    let a = scene(64, 48);
    let c = compare(&a, &a.clone()).unwrap();
    assert_eq!(c.rmse_linear, 0.0);
    assert_eq!(c.max_abs_linear, 0.0);
    assert_eq!(c.psnr_srgb, f64::INFINITY);
    // Exactly 1 up to the rounding of E[x²] − μ² in each window.
    assert!((c.ssim_srgb - 1.0).abs() < 1e-12, "{}", c.ssim_srgb);
    assert_eq!(c.flip_mean, 0.0);
}

#[test]
fn psnr_and_rmse_known_answers() {
    // 12×12 = 144 pixels, 432 RGB samples. A is black.
    let a = Image::new(12, 12, [0.0, 0.0, 0.0, 1.0]);
    // Case 1: four pixels with R = 1 (sRGB 1 too).
    //   sRGB MSE = 4/432 = 1/108  →  PSNR = 10·log10(108) = 20.33424 dB
    //   linear RMSE = sqrt(1/108) = 0.0962250, max |Δ| = 1.
    let mut b = a.clone();
    for i in 0..4 {
        b.set(i, 3, [1.0, 0.0, 0.0, 1.0]);
    }
    let c = compare(&a, &b).unwrap();
    // f32 encodes linear 1.0 as 1.055 − 0.055, within an ulp of 1.
    assert!(
        (c.psnr_srgb - 10.0 * 108f64.log10()).abs() < 1e-5,
        "{}",
        c.psnr_srgb
    );
    assert!((c.psnr_srgb - 20.334_24).abs() < 1e-5);
    assert!((c.rmse_linear - (1.0f64 / 108.0).sqrt()).abs() < 1e-12);
    assert_eq!(c.max_abs_linear, 1.0);
    // Case 2: one mid-grey pixel, sRGB 0.5 = linear ((0.5+0.055)/1.055)^2.4
    // = 0.214041. PSNR sees 0.5 in 3 of 432 samples: MSE = 0.75/432,
    // PSNR = 10·log10(576) = 27.60422 dB; linear RMSE = 0.214041/12 = 0.0178368.
    // The two differ, so this also proves PSNR is on encoded values.
    let mut b = a.clone();
    let l = srgb_to_linear(0.5);
    assert!((l - 0.214_041).abs() < 1e-6);
    b.set(7, 7, [l, l, l, 1.0]);
    let c = compare(&a, &b).unwrap();
    assert!((c.psnr_srgb - 27.604_22).abs() < 1e-4, "{}", c.psnr_srgb);
    assert!((c.rmse_linear - l as f64 / 12.0).abs() < 1e-9);
    assert!((c.max_abs_linear - l as f64).abs() < 1e-12);
}

#[test]
fn ssim_of_constant_images_is_the_luminance_term() {
    // σa = σb = σab = 0, so SSIM = (2μaμb + C1)/(μa² + μb² + C1) everywhere;
    // for grey pixels the luma is the encoded value itself.
    for (ma, mb) in [(0.2f64, 0.6f64), (0.9, 0.1), (0.0, 1.0), (0.5, 0.5)] {
        let a = grey(16, 13, ma as f32);
        let b = grey(16, 13, mb as f32);
        let c = compare(&a, &b).unwrap();
        let expected = (2.0 * ma * mb + C1) / (ma * ma + mb * mb + C1);
        assert!(
            (c.ssim_srgb - expected).abs() < 1e-6,
            "{ma} vs {mb}: {} != {expected}",
            c.ssim_srgb
        );
    }
    // (0.2, 0.6) by hand: 0.2401/0.4001 = 0.600100.
    let c = compare(&grey(11, 11, 0.2), &grey(11, 11, 0.6)).unwrap();
    assert!((c.ssim_srgb - 0.600_100).abs() < 1e-5);
}

#[test]
fn ssim_is_symmetric_and_falls_with_noise() {
    let a = scene(48, 40);
    let mut last = 1.0;
    for amp in [0.01, 0.05, 0.2] {
        let b = noisy(&a, amp, 7);
        let ab = compare(&a, &b).unwrap().ssim_srgb;
        let ba = compare(&b, &a).unwrap().ssim_srgb;
        // Every operation in the formula is commutative in IEEE arithmetic.
        assert_eq!(ab, ba);
        assert!(ab < last, "amplitude {amp}: {ab} !< {last}");
        last = ab;
    }
    assert!(last < 0.9);
}

#[test]
fn flip_grows_with_noise_and_is_nearly_symmetric() {
    let a = scene(96, 80);
    let mut last = 0.0;
    for amp in [0.005, 0.02, 0.05, 0.1, 0.2] {
        let b = noisy(&a, amp, 11);
        let ab = compare(&a, &b).unwrap().flip_mean;
        let ba = compare(&b, &a).unwrap().flip_mean;
        assert!(ab > last, "amplitude {amp}: {ab} !> {last}");
        // FLIP is not exactly symmetric (its feature term uses the reference);
        // swapping must still agree to within 10%.
        assert!((ab - ba).abs() <= 0.1 * ab, "{ab} vs {ba}");
        assert!(ab < 1.0);
        last = ab;
    }
}

#[test]
fn flip_mean_agrees_with_nv_flip_pool() {
    // Our mean is accumulated in f64; nv-flip's pool sums in f32. Both must agree.
    let a = scene(64, 64);
    let b = noisy(&a, 0.1, 3);
    let c = compare(&a, &b).unwrap();
    let bytes = |img: &Image| -> Vec<u8> {
        img.pixels
            .iter()
            .flat_map(|p| [0, 1, 2].map(|i| (linear_to_srgb(p[i]) * 255.0 + 0.5) as u8))
            .collect()
    };
    let map = nv_flip::flip(
        nv_flip::FlipImageRgb8::with_data(64, 64, &bytes(&a)),
        nv_flip::FlipImageRgb8::with_data(64, 64, &bytes(&b)),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    let pool = nv_flip::FlipPool::from_image(&map);
    assert!(c.flip_mean > 0.01);
    assert!((c.flip_mean - pool.mean() as f64).abs() < 1e-5);
}

#[test]
fn alpha_is_ignored() {
    let a = scene(20, 20);
    let mut b = a.clone();
    for p in &mut b.pixels {
        p[3] = 0.25;
    }
    let c = compare(&a, &b).unwrap();
    assert_eq!(
        (c.rmse_linear, c.psnr_srgb, c.flip_mean),
        (0.0, f64::INFINITY, 0.0)
    );
}

#[test]
fn bad_inputs_give_typed_errors() {
    let a = scene(32, 24);
    let err = compare(&a, &scene(24, 32)).unwrap_err();
    assert_eq!(
        err,
        MetricsError::SizeMismatch {
            a: (32, 24),
            b: (24, 32)
        }
    );
    assert_eq!(
        err.to_string(),
        "image sizes differ: A is 32x24, B is 24x32"
    );

    let mut b = a.clone();
    b.set(5, 3, [0.0, f32::NAN, 0.0, 1.0]);
    assert_eq!(
        compare(&a, &b).unwrap_err(),
        MetricsError::NonFinite {
            image: Which::B,
            x: 5,
            y: 3
        }
    );
    let mut short = a.clone();
    short.pixels.pop();
    assert!(matches!(
        compare(&short, &a).unwrap_err(),
        MetricsError::PixelCount {
            image: Which::A,
            pixels: 767,
            ..
        }
    ));
    let small = scene(SSIM_WINDOW - 1, 40);
    assert!(matches!(
        compare(&small, &small).unwrap_err(),
        MetricsError::TooSmall {
            width: 10,
            min: 11,
            ..
        }
    ));
    let empty = Image::new(0, 0, [0.0; 4]);
    assert!(matches!(
        diff_image(&empty, &empty, DiffKind::FlipMagma),
        Err(MetricsError::TooSmall { .. })
    ));
    for scale in [0.0, -1.0, f32::NAN] {
        assert!(matches!(
            diff_image(&a, &a, DiffKind::AbsLinear { scale: Some(scale) }),
            Err(MetricsError::InvalidScale(_))
        ));
    }
}

#[test]
fn abs_linear_diff_is_scaled_difference() {
    let a = Image::new(3, 2, [0.5, 0.5, 0.5, 1.0]);
    let mut b = a.clone();
    b.set(1, 0, [0.75, 0.5, 0.25, 0.0]);
    b.set(2, 1, [0.5, 0.375, 0.5, 1.0]);
    let d = diff_image(&a, &b, DiffKind::AbsLinear { scale: Some(2.0) }).unwrap();
    assert_eq!(d.get(0, 0), [0.0, 0.0, 0.0, 1.0]);
    assert_eq!(d.get(1, 0), [0.5, 0.0, 0.5, 1.0]);
    assert_eq!(d.get(2, 1), [0.0, 0.25, 0.0, 1.0]);
    // Auto scale: the largest difference (0.25) becomes 1.
    let d = diff_image(&a, &b, DiffKind::AbsLinear { scale: None }).unwrap();
    assert_eq!(d.get(1, 0), [1.0, 0.0, 1.0, 1.0]);
    assert_eq!(d.get(2, 1), [0.0, 0.5, 0.0, 1.0]);
    // Equal images: black, not NaN.
    let d = diff_image(&a, &a, DiffKind::AbsLinear { scale: None }).unwrap();
    assert!(d.pixels.iter().all(|p| *p == [0.0, 0.0, 0.0, 1.0]));
}

#[test]
fn flip_heat_map_encodes_back_to_magma_bytes() {
    let lut = nv_flip::magma_lut().to_vec();
    let encode = |p: [f32; 4]| [0, 1, 2].map(|c| (linear_to_srgb(p[c]) * 255.0 + 0.5) as u8);
    // Identical: every pixel is magma's first colour (zero error).
    let a = scene(24, 20);
    let d = diff_image(&a, &a, DiffKind::FlipMagma).unwrap();
    assert_eq!((d.width, d.height), (24, 20));
    assert!(d
        .pixels
        .iter()
        .all(|&p| encode(p) == [lut[0], lut[1], lut[2]]));
    // Different: every pixel encodes to some magma entry, and not all to the first.
    let b = noisy(&a, 0.2, 5);
    let d = diff_image(&a, &b, DiffKind::FlipMagma).unwrap();
    let entries: Vec<[u8; 3]> = lut.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    assert!(d.pixels.iter().all(|&p| entries.contains(&encode(p))));
    assert!(d.pixels.iter().any(|&p| encode(p) != entries[0]));
}
