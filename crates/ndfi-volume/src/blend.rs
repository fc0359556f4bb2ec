use ndfi_math::{Image, Vec3};
use ndfi_particles::ParticleSet;
use ndfi_raycast::{Camera, Scene};
use ndfi_shade::{radiance, Brdf, Lighting};

use crate::grid::Volume;
use crate::march::{render_pixels, shifted, PixelRays, Shading, TransferFunction};

/// Footprint thresholds of the blend (thesis §3.1.2), in pixels covered by a
/// particle's radius at its hit distance: at or above `particle_px` the
/// direct particle is taken, at or below `volume_px` the volume, smoothstep
/// in between.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlendParams {
    pub volume_px: f32,
    pub particle_px: f32,
}

impl Default for BlendParams {
    /// Particles of radius ≥ 4 px are crisp; below 1 px (a diameter under
    /// two pixels, where centre sampling aliases) the volume takes over.
    fn default() -> Self {
        BlendParams {
            volume_px: 1.0,
            particle_px: 4.0,
        }
    }
}

impl BlendParams {
    /// Weight of the direct particle for a footprint of `radius_px`.
    pub fn weight(&self, radius_px: f32) -> f32 {
        if radius_px >= self.particle_px {
            return 1.0;
        }
        if radius_px <= self.volume_px {
            return 0.0;
        }
        let t = (radius_px - self.volume_px) / (self.particle_px - self.volume_px);
        t * t * (3.0 - 2.0 * t)
    }
}

/// Volume rendering with the direct particles blended in: per pixel, the
/// first sphere hit by the centre ray (`Scene::trace_ray`) is the stencil;
/// its shaded colour (opaque, tinted by `tf.color`) replaces the volume
/// value with the weight [`BlendParams::weight`] of its footprint. Pixels
/// without a hit, or with weight 0, are exactly [`crate::render_volume`]'s.
/// `scene` must be built from `set` (particle ids index `set`).
#[allow(clippy::too_many_arguments)]
pub fn render_blend(
    vol: &Volume,
    scene: &Scene,
    set: &ParticleSet,
    cam: &Camera,
    brdf: &dyn Brdf,
    lighting: &Lighting,
    tf: &TransferFunction,
    blend: BlendParams,
) -> Image {
    let rays = PixelRays::new(vol, cam);
    let shading = Shading { brdf, lighting, tf };
    // The scene's rays are relative to its own frame centre.
    let s = cam.frame().center - scene.frame().center;
    let to_scene = [s.x as f32, s.y as f32, s.z as f32];
    render_pixels(cam, |x, y| {
        let (cam_ray, vol_ray, fp) = rays.ray(x, y);
        let direct = scene
            .trace_ray(&shifted(cam_ray, to_scene), cam)
            .and_then(|hit| {
                let r = set.radius_of(hit.particle as usize);
                let w = blend.weight(r / fp.at(hit.t));
                (w > 0.0).then(|| {
                    let view = -Vec3::from_f32(cam_ray.dir);
                    let l = radiance(brdf, lighting, hit.normal, view, tf.color);
                    (w, [l[0], l[1], l[2], 1.0])
                })
            });
        match direct {
            Some((w, p)) if w >= 1.0 => p,
            Some((w, p)) => {
                let v = vol
                    .composite_ray(&vol_ray, rays.t_min, fp, shading)
                    .over(lighting.background);
                [0, 1, 2, 3].map(|c| w * p[c] + (1.0 - w) * v[c])
            }
            None => vol
                .composite_ray(&vol_ray, rays.t_min, fp, shading)
                .over(lighting.background),
        }
    })
}
