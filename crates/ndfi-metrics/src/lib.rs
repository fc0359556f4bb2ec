//! Image comparison: the backend of `ndfi compare`.
//!
//! Inputs are linear-light [`Image`]s. Following docs/design.md §4 ("Colour
//! pipeline"), RMSE and the maximum difference are measured on the linear
//! floats, while PSNR, SSIM and FLIP are measured on the sRGB-encoded image a
//! person sees (linear values clamped to [0,1], then encoded).
//!
//! **Alpha is ignored**: only R, G and B are compared. Renders are compared as
//! stored, not composited over a background first.
//!
//! **Roles:** `a` is the reference and `b` the test image. Only FLIP is
//! asymmetric (its colour pipeline is not exactly symmetric); every other
//! metric is symmetric.

#![forbid(unsafe_code)]

use ndfi_math::{linear_to_srgb, srgb_to_linear, Image};

mod ssim;

/// FLIP's viewing condition: 67 pixels per degree of visual angle (a 0.7 m
/// wide 4K monitor seen from 0.7 m), the FLIP paper's default.
pub const FLIP_PIXELS_PER_DEGREE: f32 = nv_flip::DEFAULT_PIXELS_PER_DEGREE;

/// Side length of the SSIM window; images must be at least this large.
pub const SSIM_WINDOW: u32 = ssim::WINDOW as u32;

/// Which operand of a comparison an error is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Which {
    A,
    B,
}

impl std::fmt::Display for Which {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Which::A => "A",
            Which::B => "B",
        })
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("image sizes differ: A is {}x{}, B is {}x{}", a.0, a.1, b.0, b.1)]
    SizeMismatch { a: (u32, u32), b: (u32, u32) },
    #[error("image {image} is {width}x{height} but holds {pixels} pixels")]
    PixelCount {
        image: Which,
        width: u32,
        height: u32,
        pixels: usize,
    },
    #[error("image {image} has a non-finite RGB value at pixel ({x}, {y})")]
    NonFinite { image: Which, x: u32, y: u32 },
    #[error("images are {width}x{height}: SSIM's {min}x{min} window needs at least {min}x{min}")]
    TooSmall { width: u32, height: u32, min: u32 },
    #[error("images are {width}x{height}: too large for FLIP (at most {max} RGB samples)")]
    TooLarge { width: u32, height: u32, max: u64 },
    #[error("diff scale {0} is not a finite positive number")]
    InvalidScale(f32),
}

/// All metrics of one image pair (`a` = reference, `b` = test).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    /// Root mean square difference of linear R, G, B over all pixels
    /// (unclamped, so HDR values count in full).
    pub rmse_linear: f64,
    /// PSNR in dB of the sRGB-encoded values in [0,1], peak 1.0, over R, G, B;
    /// `f64::INFINITY` when the encoded images are identical.
    pub psnr_srgb: f64,
    /// Mean SSIM (Wang et al. 2004: 11×11 Gaussian window, σ = 1.5, K1 = 0.01,
    /// K2 = 0.03, L = 1) on the sRGB luma Y' = 0.2126 R' + 0.7152 G' + 0.0722 B'
    /// (one channel, not a per-channel average). Averaged over the window
    /// positions that lie fully inside the image, as in Wang's `ssim.m`.
    pub ssim_srgb: f64,
    /// Mean of NVIDIA's LDR-FLIP error map (0 = identical, 1 = maximal), on the
    /// 8-bit sRGB image (the bytes an 8-bit PNG would hold), at
    /// [`FLIP_PIXELS_PER_DEGREE`]. Averaged in f64.
    pub flip_mean: f64,
    /// Largest |a − b| over the linear R, G, B samples.
    pub max_abs_linear: f64,
}

/// Compares `a` (reference) with `b` (test). Both must have the same size,
/// at least [`SSIM_WINDOW`] pixels on each side, and finite RGB values.
pub fn compare(a: &Image, b: &Image) -> Result<Comparison, MetricsError> {
    check_pair(a, b, SSIM_WINDOW)?;
    let (sa, sb) = (encode_srgb(a), encode_srgb(b));
    let (w, h) = (a.width as usize, a.height as usize);
    // FLIP (single-threaded C++) is the slowest part; run it beside the rest.
    let (flip, (rmse, max_abs, psnr, ssim)) = std::thread::scope(|s| {
        let flip = s.spawn(|| flip_error_map(&sa, &sb, w, h));
        let (rmse, max_abs) = linear_stats(a, b);
        let psnr = psnr(&sa, &sb);
        let ssim = ssim::mean_ssim(&luma(&sa), &luma(&sb), w, h);
        let flip = flip.join().expect("FLIP worker panicked");
        (flip, (rmse, max_abs, psnr, ssim))
    });
    let flip_mean = flip.iter().map(|&e| e as f64).sum::<f64>() / flip.len() as f64;
    Ok(Comparison {
        rmse_linear: rmse,
        psnr_srgb: psnr,
        ssim_srgb: ssim,
        flip_mean,
        max_abs_linear: max_abs,
    })
}

/// What [`diff_image`] draws.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DiffKind {
    /// |a − b| per linear R, G, B channel times `scale`; `None` scales so the
    /// largest difference becomes 1.0 (all black if the images are equal).
    /// Values above 1 are left for the encoder to clamp.
    AbsLinear { scale: Option<f32> },
    /// FLIP error map through the magma colour map (black = no visible
    /// difference), at [`FLIP_PIXELS_PER_DEGREE`].
    FlipMagma,
}

/// A diff image for `ndfi compare --diff OUT.png`: linear RGBA with alpha 1,
/// so an sRGB PNG writer reproduces the intended colours (the magma colours
/// come back as their exact 8-bit values).
pub fn diff_image(a: &Image, b: &Image, kind: DiffKind) -> Result<Image, MetricsError> {
    let pixels = match kind {
        DiffKind::AbsLinear { scale } => {
            check_pair(a, b, 1)?;
            let scale = match scale {
                Some(s) if s.is_finite() && s > 0.0 => s,
                Some(s) => return Err(MetricsError::InvalidScale(s)),
                None => {
                    let max = linear_stats(a, b).1 as f32;
                    if max > 0.0 {
                        1.0 / max
                    } else {
                        1.0
                    }
                }
            };
            a.pixels
                .iter()
                .zip(&b.pixels)
                .map(|(p, q)| {
                    let d = |c: usize| (p[c] - q[c]).abs() * scale;
                    [d(0), d(1), d(2), 1.0]
                })
                .collect()
        }
        DiffKind::FlipMagma => {
            check_pair(a, b, 1)?;
            let (w, h) = (a.width as usize, a.height as usize);
            let errors = flip_error_map(&encode_srgb(a), &encode_srgb(b), w, h);
            let map = nv_flip::FlipImageFloat::with_data(a.width, a.height, &errors);
            let rgb = map.apply_color_lut(&nv_flip::magma_lut()).to_vec();
            rgb.chunks_exact(3)
                .map(|c| {
                    let lin = |v: u8| srgb_to_linear(v as f32 / 255.0);
                    [lin(c[0]), lin(c[1]), lin(c[2]), 1.0]
                })
                .collect()
        }
    };
    Ok(Image {
        width: a.width,
        height: a.height,
        pixels,
    })
}

/// Validates what every metric relies on, so nothing below can panic.
fn check_pair(a: &Image, b: &Image, min_side: u32) -> Result<(), MetricsError> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(MetricsError::SizeMismatch {
            a: (a.width, a.height),
            b: (b.width, b.height),
        });
    }
    let (width, height) = (a.width, a.height);
    // nv-flip sizes its buffers as width·height·3 in u32.
    let max = u32::MAX as u64;
    if width as u64 * height as u64 * 3 > max {
        return Err(MetricsError::TooLarge { width, height, max });
    }
    for (image, img) in [(Which::A, a), (Which::B, b)] {
        if img.pixels.len() != width as usize * height as usize {
            return Err(MetricsError::PixelCount {
                image,
                width,
                height,
                pixels: img.pixels.len(),
            });
        }
    }
    if width < min_side || height < min_side {
        return Err(MetricsError::TooSmall {
            width,
            height,
            min: min_side,
        });
    }
    for (image, img) in [(Which::A, a), (Which::B, b)] {
        if let Some(i) = img
            .pixels
            .iter()
            .position(|p| !p[..3].iter().all(|v| v.is_finite()))
        {
            return Err(MetricsError::NonFinite {
                image,
                x: (i % width as usize) as u32,
                y: (i / width as usize) as u32,
            });
        }
    }
    Ok(())
}

fn encode_srgb(img: &Image) -> Vec<[f32; 3]> {
    img.pixels
        .iter()
        .map(|p| [0, 1, 2].map(|c| linear_to_srgb(p[c])))
        .collect()
}

/// (RMSE, max |a − b|) over linear R, G, B.
fn linear_stats(a: &Image, b: &Image) -> (f64, f64) {
    let (mut sum_sq, mut max) = (0.0f64, 0.0f64);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let d = (p[c] as f64 - q[c] as f64).abs();
            sum_sq += d * d;
            max = max.max(d);
        }
    }
    ((sum_sq / (3 * a.pixels.len()) as f64).sqrt(), max)
}

fn psnr(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    let sum_sq: f64 = a
        .iter()
        .zip(b)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum();
    let mse = sum_sq / (3 * a.len()) as f64;
    if mse == 0.0 {
        f64::INFINITY
    } else {
        // Peak 1.0: 10·log10(1/MSE).
        -10.0 * mse.log10()
    }
}

/// Rec. 709 luma of sRGB-encoded values (coefficients sum to 1, so a grey
/// pixel's luma is its encoded value).
fn luma(srgb: &[[f32; 3]]) -> Vec<f64> {
    srgb.iter()
        .map(|p| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64)
        .collect()
}

/// FLIP error per pixel in [0,1], on the 8-bit sRGB bytes (rounded as the
/// PNG writer rounds), `a` as reference.
fn flip_error_map(a: &[[f32; 3]], b: &[[f32; 3]], w: usize, h: usize) -> Vec<f32> {
    let bytes = |img: &[[f32; 3]]| -> Vec<u8> {
        img.iter()
            .flat_map(|p| p.map(|v| (v * 255.0 + 0.5) as u8))
            .collect()
    };
    let (w32, h32) = (w as u32, h as u32);
    let reference = nv_flip::FlipImageRgb8::with_data(w32, h32, &bytes(a));
    let test = nv_flip::FlipImageRgb8::with_data(w32, h32, &bytes(b));
    nv_flip::flip(reference, test, FLIP_PIXELS_PER_DEGREE).to_vec()
}
