//! The images the viewer shows, computed without any GUI: the imposter
//! frame (exactly `render_imposter` + exposure, what `ndfi shade` writes),
//! the direct 1-spp comparison, the sRGB texture bytes, and the inspector's
//! per-pixel histograms (of an imposter or of the live NDF).

use std::path::Path;

use ndfi::math::linear_to_srgb;
use ndfi::math::{Image, Vec3};
use ndfi::ndf::{levels_for, Imposter, LiveNdf, MipChoice, UP};
use ndfi::particles::ParticleSet;
use ndfi::raycast::{Camera, Scene, ViewBasis};
use ndfi::shade::{Brdf, EnvLight, Lighting};
use ndfi::spec::render::draw;
use ndfi::spec::{Env, ImposterSpec, Method, RenderSpec, Toggle, VolumeSpec};

use crate::state::ViewState;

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
                .env_light(ndfi::image::read_image)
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

/// The particles themselves, one sample at each pixel centre, seen by
/// `cam` (the imposter's square or the live window) and lit like the NDF
/// (tint white: the NDF carries no colour).
/// Drawn by the one render path every front end shares ([`draw`]).
pub fn direct_frame(
    set: &ParticleSet,
    scene: &Scene,
    cam: &Camera,
    s: &ViewState,
    lighting: &Lighting,
) -> Image {
    let direct = RenderSpec {
        method: Method::Direct,
        spp: Some(1),
        no_colors: true,
        ..RenderSpec::default()
    };
    let volume = VolumeSpec::default();
    let drawn = draw(
        &direct, set, scene, cam, &s.shade, lighting, None, &volume, 0,
    )
    .expect("a direct render of a built scene cannot fail");
    drawn.images.into_iter().next().expect("one image")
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

/// One NDF pixel under the cursor (an imposter's or the live NDF's).
#[derive(Clone, Debug, PartialEq)]
pub struct Inspected {
    pub level: usize,
    /// The level's `(width, height)`.
    pub level_size: (u32, u32),
    /// An imposter's file view index `k = j·V + i` and its cell; `None` for
    /// the live NDF.
    pub view: Option<(usize, (u32, u32))>,
    pub x: u32,
    pub y: u32,
    /// `B×B` bin densities, row `j` = `n_y` bin.
    pub ndf: Vec<f32>,
    pub coverage: f32,
    pub bins: u32,
    /// The pixel's effective BRDF (thesis Fig. 4.6): for light directions on
    /// the view hemisphere, disc-mapped `EFFECTIVE_RES²` like the NDF,
    /// `Σ_b NDF_b · f_r(n_b, l, ω) · max(0, n_b·l)` (luminance-free: mean of RGB).
    pub effective: Vec<f32>,
}

/// Light directions per side of the effective-BRDF image.
pub const EFFECTIVE_RES: u32 = 24;

/// The pixel at fraction `(u, v)` of the billboard (`[0,1)²`, row 0 top) in
/// the finest level the current mip choice uses and the nearest baked view.
pub fn inspect(
    imp: &Imposter,
    s: &ViewState,
    out_res: u32,
    u: f64,
    v: f64,
    brdf: &dyn Brdf,
) -> Option<Inspected> {
    let info = imp.info();
    let res: Vec<u32> = info.levels.iter().map(|l| l.res).collect();
    let level = levels_for(&res, out_res, s.mip).first()?.0;
    let w = res[level];
    let (x, y) = ((u * w as f64).floor(), (v * w as f64).floor());
    if !(0.0..w as f64).contains(&x) || !(0.0..w as f64).contains(&y) {
        return None;
    }
    let grid = info.view_grid();
    let cell = grid.nearest(s.omega());
    let view = (cell.1 * grid.v + cell.0) as usize;
    let ndf = imp.pixel(level, view, x as u32, y as u32)?;
    let basis = ViewBasis::from_direction(grid.direction(cell.0, cell.1), UP);
    let effective = effective_image(&ndf, &info.normal_bins(), &basis, brdf);
    Some(Inspected {
        level,
        level_size: (w, w),
        view: Some((view, cell)),
        x: x as u32,
        y: y as u32,
        coverage: ndf.iter().sum(),
        bins: info.params.bins,
        ndf,
        effective,
    })
}

/// The live NDF's pixel at fraction `(u, v)` of the shaded window, in the
/// finest level that shading `out` pixels wide uses.
pub fn inspect_live(
    live: &LiveNdf,
    out_width: u32,
    u: f64,
    v: f64,
    brdf: &dyn Brdf,
) -> Option<Inspected> {
    let sizes = live.level_sizes();
    let widths: Vec<u32> = sizes.iter().map(|s| s.0).collect();
    let level = levels_for(&widths, out_width, MipChoice::Auto).first()?.0;
    let (w, h) = sizes[level];
    let (x, y) = ((u * w as f64).floor(), (v * h as f64).floor());
    if !(0.0..w as f64).contains(&x) || !(0.0..h as f64).contains(&y) {
        return None;
    }
    let b2 = live.normal_bins().len();
    let at = (y as usize * w as usize + x as usize) * b2;
    let ndf = live.level(level)?.get(at..at + b2)?.to_vec();
    let effective = effective_image(&ndf, live.normal_bins(), live.camera().basis(), brdf);
    Some(Inspected {
        level,
        level_size: (w, h),
        view: None,
        x: x as u32,
        y: y as u32,
        coverage: ndf.iter().sum(),
        bins: live.params().bins,
        ndf,
        effective,
    })
}

fn effective_image(
    ndf: &[f32],
    bins: &ndfi::math::NormalBins,
    basis: &ViewBasis,
    brdf: &dyn Brdf,
) -> Vec<f32> {
    let world = |n: Vec3| (basis.right * n.x + basis.up * n.y + basis.omega * n.z).normalize();
    let normals: Vec<(f32, Vec3)> = ndf
        .iter()
        .zip(bins.representatives())
        .filter(|(w, _)| **w > 0.0)
        .map(|(w, n)| (*w, world(*n)))
        .collect();
    let r = EFFECTIVE_RES;
    let mut out = vec![0.0f32; (r * r) as usize];
    for j in 0..r {
        for i in 0..r {
            // Same orientation as the NDF image: x right, y up (row 0 = top).
            let dx = -1.0 + 2.0 * (i as f64 + 0.5) / r as f64;
            let dy = 1.0 - 2.0 * (j as f64 + 0.5) / r as f64;
            let d2 = dx * dx + dy * dy;
            if d2 >= 1.0 {
                continue;
            }
            let l = world(Vec3::new(dx, dy, (1.0 - d2).sqrt()));
            let mut acc = 0.0f32;
            for (w, n) in &normals {
                let cos = n.dot(l);
                if cos > 0.0 {
                    let f = brdf.eval(*n, l, basis.omega);
                    acc += w * (f[0] + f[1] + f[2]) / 3.0 * cos as f32;
                }
            }
            out[(j * r + i) as usize] = acc;
        }
    }
    out
}

/// Opens an imposter, the error as the text the window and stderr show.
pub fn open_imposter(path: &Path) -> Result<Imposter, String> {
    Imposter::open(path).map_err(|e| format!("cannot open imposter: {e}"))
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
        let mid = (ndfi::math::linear_to_srgb(0.5) * 255.0 + 0.5) as u8;
        assert_eq!(&b[..4], &[0, 255, mid, 255]);
        assert_eq!(&b[4..6], &[255, 0]);
        assert_eq!(b[7], 128);
    }
}
