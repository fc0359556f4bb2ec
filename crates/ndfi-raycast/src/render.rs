use std::ops::Range;

use ndfi_math::{Image, Vec3};
use ndfi_particles::ParticleSet;
use ndfi_shade::{radiance_occluded, Brdf, Lighting};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::occlusion::{view_plane_normal, Occlusion};
use crate::sample::sample_offset;
use crate::sampler::Sampler;
use crate::scene::Scene;

/// Where a hit's albedo tint comes from.
#[derive(Clone, Copy, Debug)]
pub enum ColorSource<'a> {
    /// Tint 1: the BRDF's own albedo.
    White,
    /// One tint for every particle.
    Uniform([f32; 3]),
    /// The set's colour of each particle (per particle, else its list's, else
    /// white), RGB only; opacity is ignored (particles are opaque, docs/design.md §1).
    Particles(&'a ParticleSet),
}

impl<'a> ColorSource<'a> {
    /// How `set`'s colours reach every renderer (docs/design.md §3.9): per
    /// particle where they vary, one tint where every particle shares a
    /// colour, white when `use_colors` is off (`--no-colors` of every
    /// drawing command) or that colour is white. The one decision the ground
    /// truth, the live NDF, the bake, the viewer and Python all take.
    pub fn of(set: &'a ParticleSet, use_colors: bool) -> Self {
        Self::from_uniform(set, set.uniform_color(), use_colors)
    }

    /// [`Self::of`] where `uniform` ([`ParticleSet::uniform_color`] of the
    /// whole dataset) is already known, as when each process of a job holds
    /// a share of it; `set` is what per-particle colours index.
    pub fn from_uniform(set: &'a ParticleSet, uniform: Option<[f32; 3]>, use_colors: bool) -> Self {
        match uniform {
            _ if !use_colors => ColorSource::White,
            Some(c) if c == [1.0; 3] => ColorSource::White,
            Some(c) => ColorSource::Uniform(c),
            None => ColorSource::Particles(set),
        }
    }

    /// The tint a shading multiplies in for every particle: the uniform
    /// colour, white otherwise (per-particle colours tint each bin).
    pub fn tint(&self) -> [f32; 3] {
        match self {
            ColorSource::Uniform(c) => *c,
            ColorSource::White | ColorSource::Particles(_) => [1.0; 3],
        }
    }

    #[inline]
    fn tint_of(&self, particle: u32) -> [f32; 3] {
        match self {
            ColorSource::White => [1.0; 3],
            ColorSource::Uniform(c) => *c,
            ColorSource::Particles(set) => {
                let c = set.color_of(particle as usize);
                [c[0], c[1], c[2]]
            }
        }
    }
}

/// Box-filtered shading of rows `rows` into `out` (row-major, `width` per
/// row): each pixel is `(1/S²) Σ_{hit samples} L(n_s)` plus
/// `(1 − coverage)·background` in RGB; alpha is
/// `coverage + (1 − coverage)·background.a`, i.e. the coverage for a
/// transparent background. Samples are summed in f64 in sample order.
#[allow(clippy::too_many_arguments)]
pub fn render_rows(
    scene: &Scene,
    cam: &Camera,
    s: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    colors: ColorSource,
    rows: Range<u32>,
    out: &mut [[f32; 4]],
) {
    let sampler = scene.sampler_for_rows(cam, s, rows.clone());
    let look = Look { colors, ao: None };
    shade_rows(&sampler, cam, s, brdf, lighting, look, rows, out);
}

/// What a hit's radiance takes besides its normal: its tint and, with
/// ambient occlusion, its `A` (docs/design.md §4.10).
#[derive(Clone, Copy)]
struct Look<'a> {
    colors: ColorSource<'a>,
    ao: Option<&'a Occlusion<'a>>,
}

/// [`render_rows`] from a prepared view.
#[allow(clippy::too_many_arguments)]
fn shade_rows(
    sampler: &Sampler,
    cam: &Camera,
    s: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    look: Look,
    rows: Range<u32>,
    out: &mut [[f32; 4]],
) {
    let w = cam.width() as usize;
    let y0 = rows.start;
    let inv = 1.0 / (s * s) as f64;
    let bg = lighting.background;
    let omega = cam.basis().omega;
    sampler.trace_rows(rows, &mut |x, y, hits| {
        let (mut acc, mut covered) = ([0.0f64; 3], 0u32);
        for (k, h) in hits.iter().enumerate() {
            let Some(h) = h else { continue };
            let v = match cam {
                Camera::Ortho(_) => omega,
                Camera::Perspective(_) => {
                    let (ox, oy) = sample_offset(s, k as u32);
                    let d = cam.ray(x as f64 + ox, y as f64 + oy).dir;
                    -Vec3::from_f32(d)
                }
            };
            // The normal the NDF evaluates the sample's occlusion at: its
            // f32 view normal for orthographic views (all an orthographic
            // sample carries), the hit's own otherwise.
            let a = look.ao.map_or(1.0, |ao| {
                let n = match cam {
                    Camera::Ortho(_) => {
                        let vn = [h.view_normal.x as f32, h.view_normal.y as f32];
                        view_plane_normal(cam.basis(), vn)
                    }
                    Camera::Perspective(_) => h.normal,
                };
                ao.at(h.particle, n)
            });
            let tint = look.colors.tint_of(h.particle);
            let l = radiance_occluded(brdf, lighting, h.normal, v, tint, a);
            for c in 0..3 {
                acc[c] += l[c] as f64;
            }
            covered += 1;
        }
        let cov = covered as f64 * inv;
        let mut px = [0.0f32; 4];
        for c in 0..3 {
            px[c] = (acc[c] * inv + (1.0 - cov) * bg[c] as f64) as f32;
        }
        px[3] = (cov + (1.0 - cov) * bg[3] as f64) as f32;
        out[(y - y0) as usize * w + x as usize] = px;
    });
}

/// Rows per parallel block: whole sampler bands, at least 8 rows.
fn row_block(sampler: &Sampler) -> u32 {
    let bp = sampler.band_pixels();
    bp * 8u32.div_ceil(bp)
}

/// Supersampled render with `s×s` samples per pixel (`s = 1`: direct
/// particle rendering at pixel centres). Parallel over row blocks; the image
/// is bit-identical for any thread count.
pub fn render(
    scene: &Scene,
    cam: &Camera,
    s: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    colors: ColorSource,
) -> Image {
    render_occluded(scene, cam, s, brdf, lighting, colors, None)
}

/// [`render`] with each hit's ambient and environment light scaled by its
/// occlusion `ao` (docs/design.md §4.10): the ground truth with AO. `None`,
/// or an occlusion of 1 at every hit, gives [`render`]'s bits.
pub fn render_occluded(
    scene: &Scene,
    cam: &Camera,
    s: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    colors: ColorSource,
    ao: Option<&Occlusion>,
) -> Image {
    let mut img = Image::new(cam.width(), cam.height(), [0.0; 4]);
    let sampler = scene.sampler(cam, s);
    let look = Look { colors, ao };
    render_into(&sampler, cam, s, brdf, lighting, look, 0, &mut img.pixels);
    img
}

/// Renders rows `y0..` into `out` (whole rows), in parallel blocks.
#[allow(clippy::too_many_arguments)]
fn render_into(
    sampler: &Sampler,
    cam: &Camera,
    s: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    look: Look,
    y0: u32,
    out: &mut [[f32; 4]],
) {
    let w = cam.width() as usize;
    if w == 0 {
        return;
    }
    let block = row_block(sampler) as usize;
    out.par_chunks_mut(block * w)
        .enumerate()
        .for_each(|(b, chunk)| {
            let start = y0 + (b * block) as u32;
            let rows = start..start + (chunk.len() / w) as u32;
            shade_rows(sampler, cam, s, brdf, lighting, look, rows, chunk);
        });
}

/// The thesis's pyramid (§3.2.2): renders `cam` at `2^levels` times its
/// resolution and halves by 2×2 boxes `levels` times. Returns levels
/// `1..=levels` (index 0 is half the finest resolution, the last is `cam`'s
/// resolution). The finest level is never held whole: it is rendered in
/// horizontal strips, each reduced at once into the level-1 image, so memory
/// is about one strip plus level 1.
#[allow(clippy::too_many_arguments)]
pub fn render_pyramid(
    scene: &Scene,
    cam: &Camera,
    s: u32,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    colors: ColorSource,
    ao: Option<&Occlusion>,
    levels: u32,
) -> Vec<Image> {
    if levels == 0 {
        return vec![render_occluded(scene, cam, s, brdf, lighting, colors, ao)];
    }
    let look = Look { colors, ao };
    let scale = 1u32 << levels;
    let fine = cam.with_resolution(cam.width() * scale, cam.height() * scale);
    let (fw, fh) = (fine.width(), fine.height());
    let mut level1 = Image::new(fw / 2, fh / 2, [0.0; 4]);
    // Strip height: even, whole row blocks, ~16 MiB of RGBA f32.
    let sampler = scene.sampler(&fine, s);
    let block = row_block(&sampler);
    let want = ((16usize << 20) / (16 * fw as usize).max(1)).max(2) as u32;
    let strip_h = (want / (2 * block)).max(1) * 2 * block;
    let mut strip = Image::new(fw, strip_h.min(fh), [0.0; 4]);
    let mut y = 0;
    while y < fh {
        let h = strip_h.min(fh - y);
        strip.height = h;
        strip.pixels.truncate((fw * h) as usize);
        render_into(
            &sampler,
            &fine,
            s,
            brdf,
            lighting,
            look,
            y,
            &mut strip.pixels,
        );
        let half = strip.downsample2x2();
        let at = (y / 2 * level1.width) as usize;
        level1.pixels[at..at + half.pixels.len()].copy_from_slice(&half.pixels);
        y += h;
    }
    let mut out = vec![level1];
    for _ in 1..levels {
        let next = out.last().expect("level").downsample2x2();
        out.push(next);
    }
    out
}
