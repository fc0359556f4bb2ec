//! The images the viewer shows, computed without any GUI: the imposter
//! frame (exactly `render_imposter` + exposure, what `ndfi shade` writes),
//! the direct 1-spp comparison, the sRGB texture bytes, and the inspector's
//! per-pixel histograms (of an imposter or of the live NDF).

use std::path::Path;

use ndfi::math::{Image, Vec3};
use ndfi::ndf::{levels_for, Imposter, LiveNdf, MipChoice, UP};
use ndfi::particles::ParticleSet;
use ndfi::raycast::{Camera, Scene, ViewBasis};
use ndfi::shade::{Brdf, Lighting};
use ndfi::spec::render::draw;
use ndfi::spec::{Method, RenderSpec, VolumeSpec};

use crate::state::ViewState;

pub use ndfi::live::shading::{imposter_frame, output_res, rgba8, to_rgba8, EnvCache};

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
