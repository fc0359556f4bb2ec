use ndfi_math::{Image, Vec3};
use ndfi_raycast::{Camera, Ray};
use ndfi_shade::{radiance, Brdf, Lighting};
use rayon::prelude::*;

use crate::grid::Volume;

/// Accumulated opacity at which a ray stops.
pub const OPAQUE: f32 = 0.99;

/// Density → colour and opacity. A linear ramp `t = clamp(density_scale·ρ,
/// 0, 1)` drives the extinction `κ = opacity_scale · t · 3/(4 r̄)` per world
/// unit: with both scales 1 and `ρ` the volume fraction of opaque spheres of
/// mean radius `r̄`, `3ρ/(4r̄)` is their projected area per volume, the
/// physical extinction of such a medium. `color` is the albedo tint given to
/// [`radiance`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransferFunction {
    pub density_scale: f32,
    pub opacity_scale: f32,
    pub color: [f32; 3],
}

impl Default for TransferFunction {
    fn default() -> Self {
        TransferFunction {
            density_scale: 1.0,
            opacity_scale: 1.0,
            color: [1.0; 3],
        }
    }
}

impl TransferFunction {
    /// The ramp value `t ∈ [0, 1]`.
    #[inline]
    pub fn ramp(&self, density: f32) -> f32 {
        (density * self.density_scale).clamp(0.0, 1.0)
    }

    /// Extinction per world unit for a volume of mean particle radius `mean_radius`.
    #[inline]
    pub fn extinction(&self, density: f32, mean_radius: f32) -> f32 {
        self.opacity_scale * self.ramp(density) * 0.75 / mean_radius
    }
}

/// Width of a pixel in world units at distance `t` along its ray:
/// `at_origin + per_t·t` (orthographic: constant; perspective: grows with t).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    pub at_origin: f32,
    pub per_t: f32,
}

impl Footprint {
    /// Measured from the camera: the distance between the rays through the
    /// pixel centre and its right neighbour, at the origin and per unit t.
    pub fn of_pixel(cam: &Camera, px: f64, py: f64) -> Footprint {
        let (a, b) = (cam.ray(px, py), cam.ray(px + 1.0, py));
        let dist =
            |p: [f32; 3], q: [f32; 3]| (Vec3::from_f32(p) - Vec3::from_f32(q)).length() as f32;
        Footprint {
            at_origin: dist(a.origin, b.origin),
            per_t: dist(a.dir, b.dir),
        }
    }

    #[inline]
    pub fn at(&self, t: f32) -> f32 {
        self.at_origin + self.per_t * t.max(0.0)
    }
}

/// One shaded ray-marching sample: straight (not premultiplied) `color` and
/// the opacity `alpha = 1 − exp(−κ·step)` of its segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Segment midpoint along the ray.
    pub t: f32,
    pub step: f32,
    pub level: u32,
    pub color: [f32; 3],
    pub alpha: f32,
}

/// Front-to-back accumulation (thesis eq. 3.1 with the sample colour
/// premultiplied by its opacity): `C += (1 − A)·α·c`, `A += (1 − A)·α`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Accum {
    pub rgb: [f32; 3],
    pub alpha: f32,
}

impl Accum {
    #[inline]
    pub fn add_behind(&mut self, s: &Sample) {
        let w = (1.0 - self.alpha) * s.alpha;
        for c in 0..3 {
            self.rgb[c] += w * s.color[c];
        }
        self.alpha += w;
    }

    /// Composited over `bg` the way `ndfi_raycast::render` does it: RGB
    /// `C + (1 − A)·bg`, alpha `A + (1 − A)·bg.a`.
    #[inline]
    pub fn over(&self, bg: [f32; 4]) -> [f32; 4] {
        let t = 1.0 - self.alpha;
        [
            self.rgb[0] + t * bg[0],
            self.rgb[1] + t * bg[1],
            self.rgb[2] + t * bg[2],
            self.alpha + t * bg[3],
        ]
    }
}

/// The same composite evaluated back to front (`C = α·c + (1 − α)·C`), the
/// reference that [`Accum`] must match.
pub fn composite_back_to_front(samples: &[Sample]) -> Accum {
    let mut acc = Accum::default();
    for s in samples.iter().rev() {
        for c in 0..3 {
            acc.rgb[c] = s.alpha * s.color[c] + (1.0 - s.alpha) * acc.rgb[c];
        }
        acc.alpha = s.alpha + (1.0 - s.alpha) * acc.alpha;
    }
    acc
}

/// Parametric interval `[t0, t1]` of `ray` inside the box, if any.
fn clip_box(o: [f32; 3], d: [f32; 3], lo: [f32; 3], hi: [f32; 3]) -> Option<(f32, f32)> {
    let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
    for a in 0..3 {
        if d[a] == 0.0 {
            if o[a] < lo[a] || o[a] > hi[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[a];
        let (p, q) = ((lo[a] - o[a]) * inv, (hi[a] - o[a]) * inv);
        t0 = t0.max(p.min(q));
        t1 = t1.min(p.max(q));
    }
    (t0 < t1).then_some((t0, t1))
}

/// What the marcher shades with.
#[derive(Clone, Copy)]
pub struct Shading<'a> {
    pub brdf: &'a dyn Brdf,
    pub lighting: &'a Lighting,
    pub tf: &'a TransferFunction,
}

impl Volume {
    /// Marches `ray` (relative to [`Volume::center`]) through the volume box
    /// from `max(t_min, entry)` to the exit, calling `visit` with every sample
    /// of non-zero opacity in order until it returns `false`. Steps are half
    /// the voxel of the level chosen from the pixel footprint at the step's
    /// start; each sample is the trilinear record at the segment midpoint,
    /// shaded by [`radiance`] with normal `−∇ρ/|∇ρ|` (the view direction
    /// where the gradient vanishes). Orthographic rays pass
    /// `t_min = −∞` (no eye), perspective ones `0` (camera inside the box).
    pub fn march(
        &self,
        ray: &Ray,
        t_min: f32,
        footprint: Footprint,
        shading: Shading,
        visit: &mut impl FnMut(&Sample) -> bool,
    ) {
        let (lo, hi) = self.bounds();
        let (o, d) = (ray.origin, ray.dir);
        let Some((t0, t1)) = clip_box(o, d, lo, hi) else {
            return;
        };
        let view = -Vec3::from_f32(d);
        let mut t = t0.max(t_min);
        while t < t1 {
            let level = self.level_for(footprint.at(t));
            let grid = self.level(level);
            let step = (0.5 * grid.voxel()).min(t1 - t);
            // Skip whole steps through empty blocks: their samples are 0.
            let p = [0, 1, 2].map(|a| o[a] + t * d[a]);
            if let Some(run) = grid.empty_run(p, d) {
                let n = (run / step).floor();
                if n >= 1.0 {
                    t += n * step;
                    continue;
                }
            }
            let tm = t + 0.5 * step;
            let v = grid.sample([0, 1, 2].map(|a| o[a] + tm * d[a]));
            t += step;
            if v[0] <= 0.0 {
                continue;
            }
            let kappa = shading.tf.extinction(v[0], self.mean_radius());
            let alpha = 1.0 - (-kappa * step).exp();
            if alpha <= 0.0 {
                continue;
            }
            let g = Vec3::new(v[1] as f64, v[2] as f64, v[3] as f64);
            let len = g.length();
            let normal = if len > 0.0 && len.is_finite() {
                -(g / len)
            } else {
                view
            };
            let color = radiance(
                shading.brdf,
                shading.lighting,
                normal,
                view,
                shading.tf.color,
            );
            let s = Sample {
                t: tm,
                step,
                level: level as u32,
                color,
                alpha,
            };
            if !visit(&s) {
                return;
            }
        }
    }

    /// Front-to-back composite of one ray, stopping at [`OPAQUE`].
    pub fn composite_ray(&self, ray: &Ray, t_min: f32, fp: Footprint, shading: Shading) -> Accum {
        let mut acc = Accum::default();
        self.march(ray, t_min, fp, shading, &mut |s| {
            acc.add_behind(s);
            acc.alpha < OPAQUE
        });
        acc
    }
}

/// Per-pixel ray set-up shared by the volume and the blended renderer.
pub(crate) struct PixelRays<'a> {
    pub cam: &'a Camera,
    /// Camera frame centre minus volume centre, added to ray origins.
    shift: [f32; 3],
    pub t_min: f32,
}

impl<'a> PixelRays<'a> {
    pub fn new(vol: &Volume, cam: &'a Camera) -> Self {
        let s = cam.frame().center - vol.center();
        PixelRays {
            cam,
            shift: [s.x as f32, s.y as f32, s.z as f32],
            t_min: match cam {
                Camera::Ortho(_) => f32::NEG_INFINITY,
                Camera::Perspective(_) => 0.0,
            },
        }
    }

    /// The camera's ray through the centre of pixel `(x, y)` (relative to the
    /// camera frame) and the same ray relative to the volume centre.
    pub fn ray(&self, x: u32, y: u32) -> (Ray, Ray, Footprint) {
        let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
        let r = self.cam.ray(px, py);
        (
            r,
            shifted(r, self.shift),
            Footprint::of_pixel(self.cam, px, py),
        )
    }
}

/// `ray` with its origin moved by `by` (from one frame centre to another).
#[inline]
pub(crate) fn shifted(mut ray: Ray, by: [f32; 3]) -> Ray {
    for (o, b) in ray.origin.iter_mut().zip(by) {
        *o += b;
    }
    ray
}

/// Renders rows in parallel; `pixel(x, y)` gives the final RGBA.
pub(crate) fn render_pixels(cam: &Camera, pixel: impl Fn(u32, u32) -> [f32; 4] + Sync) -> Image {
    let (w, h) = (cam.width(), cam.height());
    let mut img = Image::new(w, h, [0.0; 4]);
    if w == 0 {
        return img;
    }
    img.pixels
        .par_chunks_mut(w as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.iter_mut().enumerate() {
                *px = pixel(x as u32, y as u32);
            }
        });
    img
}

/// Mip-mapped volume rendering of `vol` with one ray through each pixel
/// centre; linear RGBA, alpha the accumulated opacity composited over
/// `lighting.background` like `ndfi_raycast::render`. Bit-identical for any
/// thread count.
pub fn render_volume(
    vol: &Volume,
    cam: &Camera,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    tf: &TransferFunction,
) -> Image {
    let rays = PixelRays::new(vol, cam);
    let shading = Shading { brdf, lighting, tf };
    render_pixels(cam, |x, y| {
        let (_, ray, fp) = rays.ray(x, y);
        vol.composite_ray(&ray, rays.t_min, fp, shading)
            .over(lighting.background)
    })
}
