//! A flat disc with radial V-grooves, "radially brushed metal" (thesis Fig. 4.3).

use std::f64::consts::{PI, TAU};

use super::rings::Rings;
use super::{assemble, note, triangle, Part};
use crate::ParticleSet;

/// A disc of radius `radius` in the x/y plane, facing +z, made of two layers
/// of particles on concentric rings, with `K` radial V-grooves.
///
/// Layout: spacing `d = radius·sqrt(2π/n)` (two layers of `πR²/d²`), snapped so
/// `N = round(R/d)` surface rings sit at `ρ = (k + ½)·d`, each with
/// `round(2πρ/d)` particles, every other ring staggered by half a spacing; the
/// backing layer has rings at `ρ = k·d` (`k = 0..N`), `d/2` below the surface.
///
/// Height: `z = tan α · ρ · (2π/K) · (tri(Kφ/2π) − ½) / 2`, with `tri` the unit
/// triangle wave (0 at `φ = 0`, 1 half a groove further). Along a ring the
/// surface therefore rises and falls with slope exactly `±tan α`: facet normals
/// tilt by `±α` in the azimuthal direction, and only by
/// `≤ tan α · π/2K` radially. List 0 is the surface layer, list 1 the backing;
/// storage is ring by ring outward, angle increasing within a ring.
#[derive(Clone, Debug, PartialEq)]
pub struct GrooveDisc {
    /// Target particle count (within 1% for `n ≥ 10 000`).
    pub n: usize,
    pub radius: f32,
    /// Groove count `K`; `None` makes a groove 8 spacings wide at half radius
    /// (`K = max(4, round(πR/8d))`), so the pattern is a few particles wide.
    pub grooves: Option<u32>,
    /// Facet tilt `α` in degrees.
    pub tilt_deg: f32,
    /// Particle radius; `None` gives `d/2`.
    pub particle_radius: Option<f32>,
}

impl GrooveDisc {
    /// A unit disc of about `n` particles, 30° facets.
    pub fn new(n: usize) -> GrooveDisc {
        GrooveDisc {
            n,
            radius: 1.0,
            grooves: None,
            tilt_deg: 30.0,
            particle_radius: None,
        }
    }

    fn ring_count(&self) -> usize {
        let d = self.radius as f64 * (2.0 * PI / self.n.max(1) as f64).sqrt();
        ((self.radius as f64 / d).round() as usize).max(1)
    }

    /// The layout spacing `d` (after snapping to whole rings).
    pub fn spacing(&self) -> f64 {
        self.radius as f64 / self.ring_count() as f64
    }

    /// The groove count `K` in use.
    pub fn groove_count(&self) -> u32 {
        self.grooves.unwrap_or_else(|| {
            ((PI * self.radius as f64 / (8.0 * self.spacing())).round() as u32).max(4)
        })
    }

    /// The particle radius in use.
    pub fn particle_radius(&self) -> f32 {
        self.particle_radius
            .unwrap_or((self.spacing() / 2.0) as f32)
    }

    /// Surface height at polar coordinates (`rho`, `phi`).
    pub fn height(&self, rho: f64, phi: f64) -> f64 {
        let k = self.groove_count() as f64;
        let tan = (self.tilt_deg as f64).to_radians().tan();
        tan * rho * (TAU / k) * (triangle(phi / TAU * k) - 0.5) / 2.0
    }

    pub(super) fn build(&self) -> ParticleSet {
        let d = self.spacing();
        let n_rings = self.ring_count();
        let per_ring = |v: f64| (TAU * v).round() as usize;
        let surface = Rings::new(0.5, n_rings, per_ring);
        let backing = Rings::new(0.0, n_rings, per_ring);
        let ns = surface.len();
        let pr = self.particle_radius();
        let parts = Part::layers(ns, backing.len(), pr);
        let notes = vec![
            note("spacing", d),
            note("rings", n_rings),
            note("grooves", self.groove_count()),
        ];
        assemble(&parts, false, notes, |i| {
            let (layer, i, dz) = if i < ns {
                (&surface, i, 0.0)
            } else {
                (&backing, i - ns, -d / 2.0)
            };
            let (v, phi) = layer.locate(i);
            let rho = v * d;
            let (sp, cp) = phi.sin_cos();
            let z = self.height(rho, phi) + dz;
            [(rho * cp) as f32, (rho * sp) as f32, z as f32]
        })
    }
}
