//! A stand-in for the thesis's laser-ablation dataset (§1.3): an aluminium FCC
//! slab with a planar shock band and an ablation crown above it.

use std::f64::consts::TAU;

use ndfi_math::SplitMix64;

use super::{assemble, note, Part};
use crate::ParticleSet;

/// An FCC slab in x/y, thickness along +z (up), in Ångström, with types
/// 1 = lattice, 2 = shocked band, 3 = crown (also lists 0, 1, 2).
///
/// Lattice: `nx × ny × nz` cubic cells of side `a`, `nx = ny ≈ 2 nz`, four atoms
/// per cell, centred on x = y = 0 with the bottom atom plane at z = 0. The
/// atoms lie on `P = 2 nz` planes `a/2` apart. Every atom gets uniform thermal
/// jitter of standard deviation `jitter · a` per axis (half-width `√3` times
/// that), so the nearest-neighbour distance stays `a/√2` up to jitter.
///
/// Shock band: planes `[⌊0.55 P⌋, ⌊0.70 P⌋)`, compressed along z by
/// `compression` (plane spacing `(1 − compression)·a/2`) with jitter
/// `shock_jitter · a`; the lattice above the band is shifted down by the same
/// total amount and stays undisturbed.
///
/// Crown: the remaining particles (about `crown_fraction · n`) on a cone that
/// opens upward around the slab centre: height above the top atom plane (plus
/// the largest jitter and one particle radius) exponentially distributed with
/// scale `0.15 L` (`L = nx·a`), distance from the axis
/// `0.25 L + 0.6·height ± 0.03 L·(1 + height/0.15 L)`, angle uniform.
///
/// The total is exactly `n` whenever `n ≥ 4` and the lattice fits (it is
/// sized at or below `(1 − crown_fraction)·n`).
#[derive(Clone, Debug, PartialEq)]
pub struct ShockSlab {
    /// Particle count.
    pub n: usize,
    /// FCC lattice constant `a` (aluminium: 4.05 Å).
    pub lattice: f32,
    /// Particle radius (aluminium: 1.43 Å).
    pub particle_radius: f32,
    /// Share of `n` that goes into the crown.
    pub crown_fraction: f32,
    /// Uniaxial compression of the shock band (0.08 = 8%).
    pub compression: f32,
    /// Thermal jitter of the lattice, standard deviation per axis in units of `a`.
    pub jitter: f32,
    /// Jitter inside the shock band, in units of `a`.
    pub shock_jitter: f32,
}

/// Derived dimensions of a slab.
struct Dims {
    nx: usize,
    ny: usize,
    planes: usize,
    band: (usize, usize),
    per_plane: usize,
}

impl ShockSlab {
    /// An aluminium slab of `n` particles with a 10% crown.
    pub fn new(n: usize) -> ShockSlab {
        ShockSlab {
            n,
            lattice: 4.05,
            particle_radius: 1.43,
            crown_fraction: 0.1,
            compression: 0.08,
            jitter: 0.02,
            shock_jitter: 0.06,
        }
    }

    fn dims(&self) -> Dims {
        let target = (self.n as f64 * (1.0 - self.crown_fraction.clamp(0.0, 1.0) as f64)).max(4.0);
        // 4 atoms per cell, nx = ny = 2 nz: 16 nz³ atoms.
        let nz = ((target / 16.0).cbrt().round() as usize).max(1);
        let nx = (((target / (4 * nz) as f64).sqrt()) as usize).max(1);
        let ny = ((target / (4 * nz * nx) as f64) as usize).max(1);
        let planes = 2 * nz;
        let band = (
            (planes as f64 * 0.55) as usize,
            (planes as f64 * 0.70) as usize,
        );
        Dims {
            nx,
            ny,
            planes,
            band,
            per_plane: 2 * nx * ny,
        }
    }

    /// Number of lattice, shocked and crown particles.
    pub fn counts(&self) -> [usize; 3] {
        let d = self.dims();
        let shocked = (d.band.1 - d.band.0) * d.per_plane;
        let lattice = d.planes * d.per_plane - shocked;
        [lattice, shocked, self.n.saturating_sub(lattice + shocked)]
    }

    /// z of atom plane `p` before jitter, with the band's compression.
    fn plane_z(&self, dims: &Dims, p: usize) -> f64 {
        let a = self.lattice as f64;
        let squeezed = p.clamp(dims.band.0, dims.band.1) - dims.band.0;
        a / 2.0 * (p as f64 - self.compression as f64 * squeezed as f64)
    }

    pub(super) fn build(&self, seed: u64) -> ParticleSet {
        let dims = self.dims();
        let [lattice, shocked, crown] = self.counts();
        let a = self.lattice as f64;
        let below = dims.band.0 * dims.per_plane;
        let width = dims.nx as f64 * a;
        let (cx, cy) = (
            (dims.nx as f64 - 0.5) * a / 2.0,
            (dims.ny as f64 - 0.5) * a / 2.0,
        );
        let spread = |s: f32| 3f64.sqrt() * s as f64 * a;
        let top = self.plane_z(&dims, dims.planes - 1)
            + spread(self.jitter.max(self.shock_jitter))
            + self.particle_radius as f64;
        let scale = 0.15 * width;
        let parts = [
            Part {
                name: "lattice",
                len: lattice,
                radius: self.particle_radius,
            },
            Part {
                name: "shocked band",
                len: shocked,
                radius: self.particle_radius,
            },
            Part {
                name: "ablation crown",
                len: crown,
                radius: self.particle_radius,
            },
        ];
        let notes = vec![
            note(
                "cells",
                format!("{} x {} x {}", dims.nx, dims.ny, dims.planes / 2),
            ),
            note("shock planes", format!("{}..{}", dims.band.0, dims.band.1)),
        ];
        assemble(&parts, true, notes, |i| {
            let mut rng = SplitMix64::stream(seed, i as u64);
            let mut u = || rng.next_f64();
            if i >= lattice + shocked {
                let h = -(1.0 - u()).ln() * scale;
                let rho =
                    0.25 * width + 0.6 * h + 0.03 * width * (1.0 + h / scale) * (2.0 * u() - 1.0);
                let (s, c) = (TAU * u()).sin_cos();
                return [(rho * c) as f32, (rho * s) as f32, (top + h) as f32];
            }
            // Lattice list: planes below the band, then above it; then the band.
            let (plane, q, sigma) = if i < below {
                (i / dims.per_plane, i % dims.per_plane, self.jitter)
            } else if i < lattice {
                let k = i - below;
                (
                    dims.band.1 + k / dims.per_plane,
                    k % dims.per_plane,
                    self.jitter,
                )
            } else {
                let k = i - lattice;
                (
                    dims.band.0 + k / dims.per_plane,
                    k % dims.per_plane,
                    self.shock_jitter,
                )
            };
            let cell = q / 2;
            // FCC basis: (0,0,0), (½,½,0) on even planes; (½,0,½), (0,½,½) on odd.
            let (bx, by) = match (plane % 2, q % 2) {
                (0, 0) => (0.0, 0.0),
                (0, _) => (0.5, 0.5),
                (_, 0) => (0.5, 0.0),
                _ => (0.0, 0.5),
            };
            let s = spread(sigma);
            let x = ((cell % dims.nx) as f64 + bx) * a - cx + s * (2.0 * u() - 1.0);
            let y = ((cell / dims.nx) as f64 + by) * a - cy + s * (2.0 * u() - 1.0);
            let z = self.plane_z(&dims, plane) + s * (2.0 * u() - 1.0);
            [x as f32, y as f32, z as f32]
        })
    }
}
