//! The shaded image of a [`ViewState`], as every front end of the live
//! view shows it: the environment kept across frames, the imposter frame
//! (exactly what `ndfi shade` writes) and the sRGB bytes of a PNG.

use crate::math::linear_to_srgb;
use crate::math::Image;
use crate::ndf::Imposter;
use crate::shade::{EnvLight, Lighting};
use crate::spec::{Env, ImposterSpec, Toggle};

use super::state::ViewState;

/// Keeps the environment's irradiance (an SH projection of ~10⁵ lookups)
/// across frames that only move the view or the light.
#[derive(Default)]
pub struct EnvCache {
    key: Option<(Env, u32, u64)>,
    env: Option<EnvLight>,
}

impl EnvCache {
    /// The state's lighting; the error names an environment file that
    /// cannot be used.
    pub fn lighting(&mut self, s: &ViewState) -> Result<Lighting, String> {
        let sh = &s.shade;
        let key = (
            sh.env.clone(),
            sh.env_intensity.to_bits(),
            sh.env_rotate.to_bits(),
        );
        if self.key.as_ref() != Some(&key) {
            self.env = sh
                .env_light(crate::image::read_image)
                .map_err(|e| e.to_string())?;
            self.key = Some(key);
        }
        Ok(sh.lighting_with_env(&s.basis(), self.env.clone()))
    }
}

/// Side in pixels of the shaded image for a billboard `display_px` screen
/// pixels wide: the footprint decides the mip (scale-consistent zoom out).
/// Above the imposter's own side `level0` (or `max_res`) the shaded image
/// only gets magnified: the screen's bilinear texture does that instead of
/// shading and resampling more pixels on the CPU.
pub fn output_res(display_px: f64, level0: u32, max_res: u32) -> u32 {
    (display_px.round() as u32).clamp(1, level0.min(max_res).max(1))
}

/// The imposter seen with `s` at `res × res`, exposure applied (linear RGBA).
pub fn imposter_frame(imp: &Imposter, s: &ViewState, lighting: &Lighting, res: u32) -> Image {
    // The shading path of `ndfi shade`; occlusion is the imposter's own
    // switch (the panel's toggle), applied before.
    let spec = ImposterSpec {
        res,
        mip: s.mip,
        interp: s.interp,
        ao: Toggle::Auto,
    };
    spec.draw(imp, s.omega(), &s.shade, lighting)
}

/// One pixel as sRGB RGBA8, as `ndfi::image::write_image` quantises it
/// (`to_srgb`'s per-channel expressions, then round half up), so the
/// texture on screen and the PNG hold the same bytes.
#[inline]
pub fn rgba8(p: &[f32; 4]) -> [u8; 4] {
    let q = |v: f32| (v * 255.0 + 0.5) as u8;
    [
        q(linear_to_srgb(p[0])),
        q(linear_to_srgb(p[1])),
        q(linear_to_srgb(p[2])),
        q(p[3].clamp(0.0, 1.0)),
    ]
}

/// [`rgba8`] of every pixel, on all cores.
pub fn to_rgba8(img: &Image) -> Vec<u8> {
    use rayon::prelude::*;
    img.pixels.par_iter().flat_map_iter(rgba8).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_res_follows_the_footprint_up_to_the_cap() {
        assert_eq!(output_res(300.4, 512, 1024), 300);
        assert_eq!(output_res(0.2, 512, 1024), 1);
        assert_eq!(output_res(900.0, 512, 1024), 512);
        assert_eq!(output_res(5000.0, 2048, 1024), 1024);
    }

    #[test]
    fn rgba8_quantises_like_the_png_writer() {
        let mut img = Image::new(2, 1, [0.0, 1.0, 0.5, 1.0]);
        img.pixels[1] = [2.0, -1.0, 0.25, 0.5];
        let b = to_rgba8(&img);
        let mid = (crate::math::linear_to_srgb(0.5) * 255.0 + 0.5) as u8;
        assert_eq!(&b[..4], &[0, 255, mid, 255]);
        assert_eq!(&b[4..6], &[255, 0]);
        assert_eq!(b[7], 128);
    }
}
