//! Reading and writing [`Image`]s. Rendering happens in linear RGB; PNG files
//! hold sRGB-encoded values (what a person sees), EXR files hold linear floats.

#![forbid(unsafe_code)]

mod montage;

use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageBuffer, Rgba, Rgba32FImage};
pub use montage::montage;
pub use ndfi_math::Image;

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The inner error's message is part of this one's, so it is not also
    /// its `source()`: an error chain would print it twice.
    #[error("{}: {error}", path.display())]
    Codec {
        path: PathBuf,
        error: image::ImageError,
    },
    /// The inner error's message is part of this one's, so it is not also
    /// its `source()`: an error chain would print it twice.
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    #[error("{}: unsupported image type (use .png or .exr)", path.display())]
    UnsupportedExtension { path: PathBuf },
}

/// PNG sample depth.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BitDepth {
    #[default]
    Eight,
    Sixteen,
}

// The sRGB curve lives in ndfi-math (shared with ndfi-metrics and
// ndfi-color); the PNG codec here applies it.
use ndfi_math::{linear_to_srgb, srgb_to_linear};

/// The sRGB-encoded image a person sees (alpha stays linear), as f32 in [0,1].
pub fn to_srgb(img: &Image) -> Image {
    Image {
        width: img.width,
        height: img.height,
        pixels: img
            .pixels
            .iter()
            .map(|p| {
                [
                    linear_to_srgb(p[0]),
                    linear_to_srgb(p[1]),
                    linear_to_srgb(p[2]),
                    p[3].clamp(0.0, 1.0),
                ]
            })
            .collect(),
    }
}

/// Writes `img` to `path`, by extension: `.png` (sRGB, `depth`) or `.exr`
/// (linear f32). Written to a temporary name and renamed, so a partial file
/// never carries the final name.
pub fn write_image(path: &Path, img: &Image, depth: BitDepth) -> Result<(), ImageError> {
    let ext = extension(path);
    let dynimg = match ext.as_str() {
        "png" => {
            let s = to_srgb(img);
            match depth {
                BitDepth::Eight => DynamicImage::ImageRgba8(ImageBuffer::<Rgba<u8>, _>::from_fn(
                    img.width,
                    img.height,
                    |x, y| Rgba(s.get(x, y).map(|v| (v * 255.0 + 0.5) as u8)),
                )),
                BitDepth::Sixteen => DynamicImage::ImageRgba16(
                    ImageBuffer::<Rgba<u16>, _>::from_fn(img.width, img.height, |x, y| {
                        Rgba(s.get(x, y).map(|v| (v * 65535.0 + 0.5) as u16))
                    }),
                ),
            }
        }
        "exr" => {
            DynamicImage::ImageRgba32F(Rgba32FImage::from_fn(img.width, img.height, |x, y| {
                Rgba(img.get(x, y))
            }))
        }
        _ => {
            return Err(ImageError::UnsupportedExtension { path: path.into() });
        }
    };
    let format = if ext == "png" {
        image::ImageFormat::Png
    } else {
        image::ImageFormat::OpenExr
    };
    ndfi_atomic::write_atomic(path, |w| dynimg.write_to(w, format)).map_err(|e| match e {
        ndfi_atomic::WriteError::Io(error) => ImageError::Io {
            path: path.into(),
            error,
        },
        ndfi_atomic::WriteError::Write(error) => ImageError::Codec {
            path: path.into(),
            error,
        },
    })
}

/// Reads a PNG (sRGB → linear), EXR or HDR (linear) file as a linear image.
pub fn read_image(path: &Path) -> Result<Image, ImageError> {
    let ext = extension(path);
    let dynimg = image::open(path).map_err(|source| ImageError::Codec {
        path: path.into(),
        error: source,
    })?;
    let linear_file = ext == "exr" || ext == "hdr";
    let f = dynimg.to_rgba32f();
    let (width, height) = f.dimensions();
    let pixels = f
        .pixels()
        .map(|p| {
            let [r, g, b, a] = p.0;
            if linear_file {
                [r, g, b, a]
            } else {
                [srgb_to_linear(r), srgb_to_linear(g), srgb_to_linear(b), a]
            }
        })
        .collect();
    Ok(Image {
        width,
        height,
        pixels,
    })
}

fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> Image {
        let mut im = Image::new(16, 4, [0.0; 4]);
        for y in 0..4 {
            for x in 0..16 {
                let v = x as f32 / 15.0;
                im.set(x, y, [v, v * v, 1.0 - v, if y == 0 { 0.5 } else { 1.0 }]);
            }
        }
        im
    }

    #[test]
    fn srgb_curve_round_trips_and_hits_known_points() {
        assert_eq!(linear_to_srgb(0.0), 0.0);
        assert!((linear_to_srgb(1.0) - 1.0).abs() < 1e-6);
        // 18% grey encodes to ~0.4614 in sRGB.
        assert!((linear_to_srgb(0.18) - 0.4614).abs() < 1e-3);
        for i in 0..=100 {
            let v = i as f32 / 100.0;
            assert!((srgb_to_linear(linear_to_srgb(v)) - v).abs() < 1e-5);
        }
    }

    #[test]
    fn exr_round_trip_is_exact_and_png16_is_close() {
        let dir = std::env::temp_dir().join(format!("ndfi-image-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let im = ramp();
        let exr = dir.join("a.exr");
        write_image(&exr, &im, BitDepth::Eight).unwrap();
        assert_eq!(read_image(&exr).unwrap(), im);
        let png = dir.join("a.png");
        write_image(&png, &im, BitDepth::Sixteen).unwrap();
        let back = read_image(&png).unwrap();
        for (a, b) in im.pixels.iter().zip(&back.pixels) {
            for c in 0..4 {
                assert!((a[c] - b[c]).abs() < 1e-4, "{a:?} vs {b:?}");
            }
        }
        assert!(!ndfi_atomic::partial_path(&dir.join("a.png")).exists());
        let bad = dir.join("a.jpg");
        assert!(matches!(
            write_image(&bad, &im, BitDepth::Eight),
            Err(ImageError::UnsupportedExtension { .. })
        ));
        std::fs::remove_dir_all(&dir).ok();
    }
}
