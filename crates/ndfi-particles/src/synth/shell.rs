//! Spheres built of particles with a repeating micro-geometry on the surface
//! (thesis §3.2.1, Fig. 3.5).

use std::f64::consts::{PI, TAU};

use super::rings::Rings;
use super::{assemble, note, triangle, Part};
use crate::ParticleSet;

/// The repeating surface pattern of a [`SphereShell`]. Lengths are in units of
/// the layout spacing `d` ([`SphereShell::spacing`]); `h` is the radial
/// displacement of a particle, `θ` the polar angle, `φ` the longitude.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Micro {
    /// `h = 0`.
    Smooth,
    /// Square patches [`SphereShell::CHECKER_CELL`] = 4 d on a side,
    /// alternately raised and lowered: `h = ±d/2` (a step of one spacing). The
    /// latitude bands are 4 rings tall; each band has an even number of cells
    /// around it (`2·max(1, round(2πR sinθ_band / 8d))`), so the pattern closes
    /// without a seam and the two levels hold equal shares of the particles.
    Checkerboard,
    /// Asymmetric ramps along longitude: `K = round(2πR / 8d)` teeth around the
    /// sphere (period [`SphereShell::TOOTH_PERIOD`] = 8 d at the equator). With
    /// `t = frac(Kφ/2π)`, `h` rises linearly from `−A/2` to `+A/2` over
    /// `t ∈ [0, 3/4)` and falls back over `[3/4, 1)`, with `A = 2d·sinθ`: a
    /// slope of 1/3 (18.4°) eastward and 1 (45°) westward everywhere, since the
    /// amplitude shrinks with the period towards the poles.
    SawTooth,
    /// Symmetric triangular grooves along longitude, same `K` teeth and `sinθ`
    /// scaling as [`Micro::SawTooth`]: `h` goes from `−A/2` at `t = 0` to `+A/2`
    /// at `t = 1/2` and back, `A = 3d·sinθ`, slopes ±3/4 (36.9°).
    VGroove,
}

/// A sphere of radius `radius` made of two layers of particles on latitude
/// rings, displaced radially by a [`Micro`] pattern.
///
/// Layout: with spacing `d = radius·sqrt(8π/n)` (so two layers of
/// `4πR²/d²` particles make about `n`), there are `N = round(πR/d)` surface
/// rings at polar angles `θ = (j + ½)·π/N`, each with `round(2πR sinθ / d)`
/// particles, every other ring staggered by half a spacing. The backing layer
/// has `N − 1` rings in between (`θ = (j + 1)·π/N`) at radius `R − d/2`, so it
/// shows through the gaps of the surface layer and closes it. Both layers carry
/// the same displacement `h(θ, φ)`, which keeps a column at most one spacing
/// above its neighbour and the surface closed. List 0 is the surface layer, list
/// 1 the backing layer; particles are stored ring by ring, pole to pole, with
/// longitude increasing within a ring. The count is within 1% of `n` for
/// `n ≥ 10 000`.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereShell {
    pub micro: Micro,
    /// Target particle count.
    pub n: usize,
    /// Radius of the big sphere (the undisplaced surface layer).
    pub radius: f32,
    /// Particle radius; `None` gives `d/2`, touching neighbours in a ring.
    pub particle_radius: Option<f32>,
    /// Scale of the pattern's displacement (1 = the amplitudes of [`Micro`]).
    /// Above 1 the steepest steps exceed one spacing per column and the two
    /// layers may leave slits at cliffs and checker edges.
    pub relief: f32,
}

impl SphereShell {
    /// Side of a checkerboard cell, in spacings.
    pub const CHECKER_CELL: f64 = 4.0;
    /// Period of saw teeth and V-grooves at the equator, in spacings.
    pub const TOOTH_PERIOD: f64 = 8.0;

    /// A unit sphere of about `n` particles with touching particles.
    pub fn new(micro: Micro, n: usize) -> SphereShell {
        SphereShell {
            micro,
            n,
            radius: 1.0,
            particle_radius: None,
            relief: 1.0,
        }
    }

    /// The layout spacing `d`.
    pub fn spacing(&self) -> f64 {
        self.radius as f64 * (8.0 * PI / self.n.max(1) as f64).sqrt()
    }

    /// The particle radius in use.
    pub fn particle_radius(&self) -> f32 {
        self.particle_radius
            .unwrap_or((self.spacing() / 2.0) as f32)
    }

    fn ring_count(&self) -> usize {
        ((PI * self.radius as f64 / self.spacing()).round() as usize).max(1)
    }

    /// Radial displacement `h` at polar angle `theta` and longitude `phi`.
    pub fn displacement(&self, theta: f64, phi: f64) -> f64 {
        self.displacement_at(theta * self.ring_count() as f64 / PI, phi)
    }

    /// `h` at ring coordinate `v` (`θ = v·π/N`): the checkerboard bands are
    /// whole rings, so they are decided on `v` exactly, not on a rounded `θ`.
    fn displacement_at(&self, v: f64, phi: f64) -> f64 {
        self.relief as f64 * self.unit_displacement_at(v, phi)
    }

    /// `h` at relief 1.
    fn unit_displacement_at(&self, v: f64, phi: f64) -> f64 {
        let d = self.spacing();
        let r = self.radius as f64;
        let n_rings = self.ring_count() as f64;
        let theta = v * PI / n_rings;
        let teeth = || ((TAU * r / (Self::TOOTH_PERIOD * d)).round()).max(1.0);
        match self.micro {
            Micro::Smooth => 0.0,
            Micro::Checkerboard => {
                let band = (v / Self::CHECKER_CELL).floor();
                let band_theta = ((band + 0.5) * Self::CHECKER_CELL).min(n_rings) * PI / n_rings;
                let half_cells = (TAU * r * band_theta.sin() / (2.0 * Self::CHECKER_CELL * d))
                    .round()
                    .max(1.0);
                let cell = (phi / TAU * 2.0 * half_cells).floor();
                if (band + cell) as i64 % 2 == 0 {
                    d / 2.0
                } else {
                    -d / 2.0
                }
            }
            Micro::SawTooth => {
                let t = phi / TAU * teeth();
                let t = t - t.floor();
                let g = if t < 0.75 {
                    t / 0.75 - 0.5
                } else {
                    0.5 - (t - 0.75) / 0.25
                };
                2.0 * d * theta.sin() * g
            }
            Micro::VGroove => 3.0 * d * theta.sin() * (triangle(phi / TAU * teeth()) - 0.5),
        }
    }

    pub(super) fn build(&self) -> ParticleSet {
        let d = self.spacing();
        let r = self.radius as f64;
        let n_rings = self.ring_count();
        let dtheta = PI / n_rings as f64;
        let per_ring = |v: f64| (TAU * r * (v * dtheta).sin() / d).round() as usize;
        let surface = Rings::new(0.5, n_rings, per_ring);
        let backing = Rings::new(1.0, n_rings - 1, per_ring);
        let ns = surface.len();
        let pr = self.particle_radius();
        let parts = Part::layers(ns, backing.len(), pr);
        let notes = vec![note("spacing", d), note("rings", n_rings)];
        assemble(&parts, false, notes, |i| {
            let (layer, i, base) = if i < ns {
                (&surface, i, r)
            } else {
                (&backing, i - ns, r - d / 2.0)
            };
            let (v, phi) = layer.locate(i);
            let rho = base + self.displacement_at(v, phi);
            let (st, ct) = (v * dtheta).sin_cos();
            let (sp, cp) = phi.sin_cos();
            [
                (rho * st * cp) as f32,
                (rho * st * sp) as f32,
                (rho * ct) as f32,
            ]
        })
    }
}
