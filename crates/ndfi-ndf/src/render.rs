//! Rendering an imposter (thesis §4.3, docs/design.md §4): pick baked views and mip
//! levels for the requested direction and size, shade each chosen slice with
//! its own view basis, and blend.
//!
//! Shading is linear in the NDF and the bin radiances are the same for every
//! pixel of a slice, so "interpolate the NDFs, then shade" equals "shade each
//! slice, then interpolate the images" up to float rounding. We do the
//! latter: each slice is read once at its own resolution (the GEMV), and the
//! resampling touches only 4-channel pixels instead of `B²` bins.

use ndfi_math::{Image, NormalBins, Vec3};
use ndfi_raycast::ViewBasis;
use ndfi_shade::{
    bin_occlusion_parts, bin_radiance, bin_radiance_parts, shade_colored_blocks_into,
    shade_pixels_from, shade_slice_f16_into, shade_slice_into, shade_terms_blocks_into,
    BinRadiance, Brdf, Lighting, ShadeTerm,
};
use rayon::prelude::*;

use crate::format::Imposter;
use crate::layout::{Channel, Dtype};

/// Which mip level(s) to shade.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MipChoice {
    /// From the footprint: the two levels with `W_l ≥ out ≥ W_{l+1}`, mixed
    /// linearly in `log2` of the side (trilinear with the in-level bilinear);
    /// exactly level `l` when `out == W_l`. Larger than level 0 magnifies it.
    Auto,
    /// Exactly this level (clamped to the coarsest), resampled to the output.
    Level(usize),
}

/// How directions between baked views are handled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewInterp {
    /// The baked view whose octahedral cell contains the direction (thesis).
    Nearest,
    /// The four views around it with `ViewGrid::bilinear` weights, each shaded
    /// with its own basis, the images blended.
    Blend,
}

impl ViewInterp {
    pub const ALL: [ViewInterp; 2] = [ViewInterp::Nearest, ViewInterp::Blend];

    /// The name on the command line (`--interp`).
    pub fn name(self) -> &'static str {
        match self {
            ViewInterp::Nearest => "nearest",
            ViewInterp::Blend => "blend",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|i| i.name() == s)
    }

    /// A line for `--help`.
    pub fn help(self) -> &'static str {
        match self {
            ViewInterp::Nearest => "The baked view whose cell contains the direction (thesis)",
            ViewInterp::Blend => "The four surrounding baked views, bilinearly weighted",
        }
    }
}

/// The baked views (file index, basis, weight) used for direction `omega`.
pub fn views_for(imp: &Imposter, omega: Vec3, interp: ViewInterp) -> Vec<(usize, ViewBasis, f64)> {
    let info = imp.info();
    let grid = info.view_grid();
    let cells: Vec<((u32, u32), f64)> = match interp {
        ViewInterp::Nearest => vec![(grid.nearest(omega), 1.0)],
        ViewInterp::Blend => grid.bilinear(omega).to_vec(),
    };
    let mut out: Vec<(usize, ViewBasis, f64)> = Vec::with_capacity(4);
    for ((i, j), w) in cells {
        if w <= 0.0 {
            continue;
        }
        let k = (j * grid.v + i) as usize;
        // The fold can name one cell twice; shade it once.
        if let Some(e) = out.iter_mut().find(|e| e.0 == k) {
            e.2 += w;
        } else {
            let basis = ViewBasis::from_direction(grid.direction(i, j), info.up);
            out.push((k, basis, w));
        }
    }
    out
}

/// The levels (index, weight) for an output of side `out_res`.
pub fn levels_for(level_res: &[u32], out_res: u32, mip: MipChoice) -> Vec<(usize, f64)> {
    let last = level_res.len() - 1;
    match mip {
        MipChoice::Level(l) => vec![(l.min(last), 1.0)],
        MipChoice::Auto => {
            let out = out_res as f64;
            if out >= level_res[0] as f64 {
                return vec![(0, 1.0)];
            }
            for l in 0..last {
                let (hi, lo) = (level_res[l] as f64, level_res[l + 1] as f64);
                if out == hi {
                    return vec![(l, 1.0)];
                }
                if out > lo {
                    let t = (hi / out).log2() / (hi / lo).log2();
                    return vec![(l, 1.0 - t), (l + 1, t)];
                }
            }
            vec![(last, 1.0)]
        }
    }
}

/// Shades view `view` (file index) of level `level` at its own resolution,
/// seen along `basis` (its baked basis), coloured by the file's colour sums
/// or tinted by its tint. `None` if an index is out of range.
pub fn shade_view(
    imp: &Imposter,
    level: usize,
    view: usize,
    basis: &ViewBasis,
    brdf: &dyn Brdf,
    lighting: &Lighting,
) -> Option<Image> {
    let w = imp.info().levels.get(level)?.res;
    let mut img = Image::new(w, w, [0.0; 4]);
    shade_view_into(imp, level, view, basis, brdf, lighting, &mut img.pixels)?;
    Some(img)
}

/// [`shade_view`] into `out` (`W_l²` pixels, overwritten). F16 files are
/// shaded from their half-precision bytes in place, which equals widening the
/// slice first bit for bit. `None` (and `out` untouched) if an index is out
/// of range.
fn shade_view_into(
    imp: &Imposter,
    level: usize,
    view: usize,
    basis: &ViewBasis,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    out: &mut [[f32; 4]],
) -> Option<()> {
    let info = imp.info();
    let w = info.levels.get(level)?.res as usize;
    let frame = [basis.right, basis.up, basis.omega];
    let bg = lighting.background;
    if imp.shades_occlusion() {
        // Dense slices of either form: the sparse decode gives the dense
        // file's bits, so both forms shade alike.
        let get = |c: Channel| imp.channel_slice(c, level, view);
        let counts = imp.view_slice(level, view)?;
        let ao = get(Channel::Occlusion)?;
        let (albedo, ao_albedo) = (get(Channel::Albedo), get(Channel::OcclusionAlbedo));
        let sums = OccludedSums {
            counts: &counts,
            ao: &ao,
            albedo: albedo.as_deref().zip(ao_albedo.as_deref()),
        };
        let rads = OccludedRadiance::new(&info.normal_bins(), &[frame], brdf, lighting);
        rads.shade_into(&sums, info.params.tint, w, w, w.max(1), bg, out);
        return Some(());
    }
    if imp.has(Channel::Albedo) {
        // Colour sums tint each bin's diffuse part (docs/design.md §3.9).
        let rads = [bin_radiance_parts(
            &info.normal_bins(),
            frame,
            brdf,
            lighting,
        )];
        if level == 0 {
            if let Some(s) = imp.sparse_slice(level, view) {
                // Straight from the entries, as for the counts below.
                let (d, sp) = &rads[0];
                shade_pixels_from(
                    w,
                    out,
                    || (),
                    |_, x, y| s.shade_color_pixel(x, y, d, sp, bg),
                );
                return Some(());
            }
        }
        if let (Some(counts), Some(color)) = (
            imp.decoded_slice(level, view),
            imp.decoded_channel_slice(Channel::Albedo, level, view),
        ) {
            shade_colored_blocks_into(&counts, &color, w, w, w.max(1), &rads, bg, out);
            return Some(());
        }
        let counts = imp.view_slice(level, view)?;
        let color = imp.color_slice(level, view)?;
        shade_colored_blocks_into(&counts, &color, w, w, w.max(1), &rads, bg, out);
        return Some(());
    }
    // One colour for every particle tints every bin (docs/design.md §3.9).
    let rad = || bin_radiance(&info.normal_bins(), frame, brdf, lighting, info.params.tint);
    if let Some(slice) = imp.decoded_slice(level, view) {
        // A sparse file's coarse level: summed from level 0 once, then
        // shaded as a dense slice.
        shade_slice_into(&slice, w, &rad(), bg, out);
        return Some(());
    }
    if let Some(s) = imp.sparse_slice(level, view) {
        // Level 0 of a sparse file, shaded from its entries pixel by pixel:
        // the dense kernel's bits, with no dense slice in memory.
        let (rad, b2) = (rad(), info.normal_bins().len());
        shade_pixels_from(
            w,
            out,
            || vec![0.0f32; b2],
            |scratch, x, y| s.shade_pixel(level, x, y, &rad, bg, scratch),
        );
        return Some(());
    }
    match info.params.dtype {
        Dtype::F16 => shade_slice_f16_into(&imp.view_slice_f16(level, view)?, w, &rad(), bg, out),
        Dtype::F32 => shade_slice_into(&imp.view_slice(level, view)?, w, &rad(), bg, out),
    }
    Some(())
}

/// A slice's sums for an occluded shading (docs/design.md §4.10): the
/// counts and occlusion sums, and with colour the albedo and occlusion ×
/// albedo sums (all `[h, w, width, B²]`).
pub(crate) struct OccludedSums<'a> {
    pub counts: &'a [f32],
    pub ao: &'a [f32],
    pub albedo: Option<(&'a [f32], &'a [f32])>,
}

/// The four per-bin radiance parts of [`bin_occlusion_parts`] of every
/// block's basis: what an occluded slice is shaded with.
pub(crate) struct OccludedRadiance {
    /// By block: `[direct diffuse, direct specular, ambient diffuse,
    /// ambient specular]`.
    blocks: Vec<[BinRadiance; 4]>,
    /// [`Lighting::ao_strength`].
    strength: f32,
}

/// Channel `c` (0 red, 1 green, 2 blue) of a radiance table.
fn rgb(t: &BinRadiance, c: usize) -> &[f32] {
    [&t.r, &t.g, &t.b][c]
}

impl OccludedRadiance {
    /// The parts of every block basis `frames` (`[right, up', ω]`).
    pub fn new(
        bins: &NormalBins,
        frames: &[[Vec3; 3]],
        brdf: &dyn Brdf,
        lighting: &Lighting,
    ) -> Self {
        OccludedRadiance {
            blocks: frames
                .par_iter()
                .map(|f| bin_occlusion_parts(bins, *f, brdf, lighting))
                .collect(),
            strength: lighting.ao_strength,
        }
    }

    /// Every block's table of `f(parts, colour, bin)`.
    fn table(&self, f: impl Fn(&[BinRadiance; 4], usize, usize) -> f32) -> Vec<BinRadiance> {
        self.blocks
            .iter()
            .map(|p| {
                let col = |c: usize| (0..p[0].len()).map(|b| f(p, c, b)).collect();
                BinRadiance {
                    r: col(0),
                    g: col(1),
                    b: col(2),
                }
            })
            .collect()
    }

    /// Shades `sums` in `block × block` blocks: the direct lights weighed
    /// by the counts (the albedo sums, with colour), the ambient and
    /// environment by the occlusion sums (occlusion × albedo), so
    /// `RGB = Σ_b C⊙D_dir + N·S_dir + OC⊙D_amb + O·S_amb`; without colour
    /// `tint` multiplies the diffuse parts, as in [`ndfi_shade::radiance`].
    #[allow(clippy::too_many_arguments)]
    pub fn shade_into(
        &self,
        sums: &OccludedSums,
        tint: [f32; 3],
        w: usize,
        h: usize,
        block: usize,
        background: [f32; 4],
        out: &mut [[f32; 4]],
    ) {
        // With strength `s` a sample weighs `s·A + (1 − s)`: per bin
        // `s·O + (1 − s)·N`, so `1 − s` of the ambient part moves onto the
        // counts' term (exactly nothing at `s = 1`).
        let s = self.strength;
        let at = |p: &[BinRadiance; 4], k: usize, c: usize, b: usize| rgb(&p[k], c)[b];
        match sums.albedo {
            Some((albedo, ao_albedo)) => {
                let t = [
                    self.table(|p, c, b| at(p, 0, c, b) + (1.0 - s) * at(p, 2, c, b)),
                    self.table(|p, c, b| at(p, 1, c, b) + (1.0 - s) * at(p, 3, c, b)),
                    self.table(|p, c, b| s * at(p, 2, c, b)),
                    self.table(|p, c, b| s * at(p, 3, c, b)),
                ];
                let terms = [
                    ShadeTerm {
                        sums: albedo,
                        width: 3,
                        rads: &t[0],
                    },
                    ShadeTerm {
                        sums: sums.counts,
                        width: 1,
                        rads: &t[1],
                    },
                    ShadeTerm {
                        sums: ao_albedo,
                        width: 3,
                        rads: &t[2],
                    },
                    ShadeTerm {
                        sums: sums.ao,
                        width: 1,
                        rads: &t[3],
                    },
                ];
                shade_terms_blocks_into(sums.counts, &terms, w, h, block, background, out);
            }
            None => {
                // One colour: `tint ⊙ diffuse + specular` of a part, as in
                // [`ndfi_shade::radiance`].
                let part = |p: &[BinRadiance; 4], k: usize, c: usize, b: usize| {
                    tint[c] * at(p, k, c, b) + at(p, k + 1, c, b)
                };
                let direct = self.table(|p, c, b| part(p, 0, c, b) + (1.0 - s) * part(p, 2, c, b));
                let ambient = self.table(|p, c, b| s * part(p, 2, c, b));
                let terms = [
                    ShadeTerm {
                        sums: sums.counts,
                        width: 1,
                        rads: &direct,
                    },
                    ShadeTerm {
                        sums: sums.ao,
                        width: 1,
                        rads: &ambient,
                    },
                ];
                shade_terms_blocks_into(sums.counts, &terms, w, h, block, background, out);
            }
        }
    }
}

/// Renders the imposter seen from `omega` (unit, scene → camera) at
/// `out_res × out_res`, framed like every other ndfi view (the bounding
/// sphere fills the square). Lights are world-space; each baked view's bin
/// normals are lifted to world with that view's basis.
#[allow(clippy::too_many_arguments)]
pub fn render_imposter(
    imp: &Imposter,
    omega: Vec3,
    out_res: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    mip: MipChoice,
    interp: ViewInterp,
) -> Image {
    let mut out = Image::new(out_res, out_res, [0.0; 4]);
    render_imposter_into(imp, omega, &mut out, brdf, lighting, mip, interp);
    out
}

/// [`render_imposter`] into `out` (square, its side is the output size; any
/// contents are overwritten), so a viewer reuses one buffer per frame. When a
/// single baked view and level has weight 1 at exactly the output's size (a
/// baked direction, or `Nearest`, at a level's side) the slice is shaded
/// straight into `out`, with no intermediate image; that is bit-identical to
/// blending it with weight 1.
///
/// Panics if `out` is not square (a programming error).
#[allow(clippy::too_many_arguments)]
pub fn render_imposter_into(
    imp: &Imposter,
    omega: Vec3,
    out: &mut Image,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    mip: MipChoice,
    interp: ViewInterp,
) {
    assert_eq!(out.width, out.height, "imposter renders are square");
    let info = imp.info();
    let res: Vec<u32> = info.levels.iter().map(|l| l.res).collect();
    let views = views_for(imp, omega, interp);
    let levels = levels_for(&res, out.width, mip);
    const INDICES: &str = "indices come from the validated header";
    if let ([(view, basis, wv)], [(level, wl)]) = (&views[..], &levels[..]) {
        if wv * wl == 1.0 && res[*level] == out.width {
            shade_view_into(imp, *level, *view, basis, brdf, lighting, &mut out.pixels)
                .expect(INDICES);
            return;
        }
    }
    out.pixels.fill([0.0; 4]);
    for (view, basis, wv) in &views {
        for &(level, wl) in &levels {
            let img = shade_view(imp, level, *view, basis, brdf, lighting).expect(INDICES);
            accumulate_resampled(&img, (wv * wl) as f32, out);
        }
    }
}

/// `out += weight · bilinear(src)` sampled at the output's pixel centres
/// (edges clamped); an equal size adds `src` itself.
pub(crate) fn accumulate_resampled(src: &Image, weight: f32, out: &mut Image) {
    let (sw, dw) = (src.width as usize, out.width as usize);
    let (sh, dh) = (src.height as usize, out.height as usize);
    if (sw, sh) == (dw, dh) {
        for (o, s) in out.pixels.iter_mut().zip(&src.pixels) {
            for c in 0..4 {
                o[c] += weight * s[c];
            }
        }
        return;
    }
    // Per output column (row): left (upper) source index and fraction.
    let taps = |sn: usize, dn: usize| -> Vec<(usize, usize, f32)> {
        let scale = sn as f64 / dn as f64;
        let last = (sn - 1) as f64;
        (0..dn)
            .map(|x| {
                let f = ((x as f64 + 0.5) * scale - 0.5).clamp(0.0, last);
                let x0 = f.floor() as usize;
                (x0, (x0 + 1).min(sn - 1), (f - x0 as f64) as f32)
            })
            .collect()
    };
    let (cols, rows) = (taps(sw, dw), taps(sh, dh));
    for (y, &(y0, y1, ty)) in rows.iter().enumerate() {
        for (x, &(x0, x1, tx)) in cols.iter().enumerate() {
            let p = |xx: usize, yy: usize| src.pixels[yy * sw + xx];
            let (a, b, c, d) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
            let o = &mut out.pixels[y * dw + x];
            for k in 0..4 {
                let top = a[k] + (b[k] - a[k]) * tx;
                let bot = c[k] + (d[k] - c[k]) * tx;
                o[k] += weight * (top + (bot - top) * ty);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_levels_follow_the_footprint() {
        let res = [64, 32, 16, 8, 4, 2, 1];
        assert_eq!(levels_for(&res, 64, MipChoice::Auto), vec![(0, 1.0)]);
        assert_eq!(levels_for(&res, 200, MipChoice::Auto), vec![(0, 1.0)]);
        assert_eq!(levels_for(&res, 16, MipChoice::Auto), vec![(2, 1.0)]);
        let mid = levels_for(&res, 24, MipChoice::Auto);
        assert_eq!((mid[0].0, mid[1].0), (1, 2));
        assert!((mid[1].1 - (32f64 / 24.0).log2()).abs() < 1e-12);
        assert_eq!(levels_for(&res, 1, MipChoice::Auto), vec![(6, 1.0)]);
        assert_eq!(levels_for(&res, 9, MipChoice::Level(99)), vec![(6, 1.0)]);
    }

    #[test]
    fn equal_size_resampling_is_the_identity_and_halving_is_a_box() {
        let mut src = Image::new(4, 4, [0.0; 4]);
        for (i, p) in src.pixels.iter_mut().enumerate() {
            *p = [i as f32, 1.0, 0.0, 1.0];
        }
        let mut same = Image::new(4, 4, [0.0; 4]);
        accumulate_resampled(&src, 1.0, &mut same);
        assert_eq!(same, src);
        // Halving samples exactly between four texels: their mean.
        let mut half = Image::new(2, 2, [0.0; 4]);
        accumulate_resampled(&src, 1.0, &mut half);
        assert_eq!(half, src.downsample2x2());
    }
}
