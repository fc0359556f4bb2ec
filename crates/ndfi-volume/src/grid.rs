use ndfi_math::Vec3;
use ndfi_particles::ParticleSet;
use rayon::prelude::*;

use crate::error::VolumeError;

/// One voxel record: density `ρ` and its analytic gradient `∇ρ`.
pub type Voxel = [f32; 4];

/// Bytes per voxel record (density + gradient, f32).
pub const VOXEL_BYTES: u64 = std::mem::size_of::<Voxel>() as u64;

/// Kernels reach `KERNEL_CUTOFF·σ` and are zero beyond.
pub const KERNEL_CUTOFF: f32 = 3.0;

/// Particles per binning chunk; fixed so the slab bins (and the summation
/// order) never depend on the thread count.
const BIN_CHUNK: usize = 1 << 16;

/// At most this many z-slabs: enough tasks for any pool, few bins per chunk.
const MAX_SLABS: usize = 64;

/// How the density volume is built.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VolumeParams {
    /// Voxels across the longest axis of the data's bounding box (radii
    /// included); the grid adds a margin for the kernel tails. `None`: the
    /// voxel edge is `voxel_per_radius × mean radius`, enlarged until the
    /// volume fits `max_bytes`.
    pub grid: Option<u32>,
    /// Automatic voxel edge in mean particle radii.
    pub voxel_per_radius: f64,
    /// Multiplies the kernel width of [`Kernel::for_particle`].
    pub sigma_scale: f64,
    /// Budget for all mip levels together ([`state_bytes`]); an explicit
    /// `grid` beyond it is refused.
    pub max_bytes: u64,
}

impl Default for VolumeParams {
    fn default() -> Self {
        VolumeParams {
            grid: None,
            voxel_per_radius: 1.0,
            sigma_scale: 1.0,
            max_bytes: 1 << 30,
        }
    }
}

/// The Gaussian a particle splats: `ρ_i(x) = amplitude · exp(−|x−p_i|²/(2σ²))`
/// for `|x−p_i| < 3σ`, zero beyond.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kernel {
    pub sigma: f32,
    pub amplitude: f32,
}

impl Kernel {
    /// `σ² = s²·(r²/5 + (h/2)²)`: `r²/5` is the per-axis variance of a solid
    /// ball of radius `r` (the Gaussian has the sphere's second moment), and
    /// `h/2` keeps the kernel resolvable by trilinear sampling on voxels of
    /// edge `h`. The amplitude makes the untruncated mass the sphere's volume
    /// `4/3 π r³`, so `ρ` reads as a volume fraction (truncation at 3σ drops
    /// 2.9 % of it).
    pub fn for_particle(radius: f32, voxel: f32, sigma_scale: f64) -> Kernel {
        let (r, h) = (radius as f64, voxel as f64);
        let sigma = sigma_scale * (r * r / 5.0 + 0.25 * h * h).sqrt();
        let mass = 4.0 / 3.0 * std::f64::consts::PI * r.powi(3);
        let norm = (2.0 * std::f64::consts::PI).powf(1.5) * sigma.powi(3);
        Kernel {
            sigma: sigma as f32,
            amplitude: (mass / norm) as f32,
        }
    }
}

/// Voxels per side of an empty-space block.
pub const BLOCK: usize = 8;

fn block_dims(dims: [usize; 3]) -> [usize; 3] {
    dims.map(|n| n.div_ceil(BLOCK))
}

/// Dimensions of the mip chain from `dims`: each level halves (rounding up)
/// until every axis is 1.
pub fn mip_dims(dims: [u64; 3]) -> Vec<[u64; 3]> {
    let mut out = vec![dims];
    let mut d = dims;
    while d.iter().any(|&n| n > 1) {
        d = d.map(|n| n.div_ceil(2).max(1));
        out.push(d);
    }
    out
}

/// Bytes a volume of `dims` voxels holds with all its mip levels
/// (saturating): `16 · Σ_l n_x,l·n_y,l·n_z,l ≤ 16·8/7·n_x·n_y·n_z` plus
/// rounding of odd sizes, and one occupancy byte per block of `BLOCK³`.
pub fn state_bytes(dims: [u64; 3]) -> u64 {
    let b = BLOCK as u64;
    mip_dims(dims).iter().fold(0u64, |acc, d| {
        let n = d[0].saturating_mul(d[1]).saturating_mul(d[2]);
        let blocks = d.iter().fold(1u64, |m, &k| m.saturating_mul(k.div_ceil(b)));
        acc.saturating_add(n.saturating_mul(VOXEL_BYTES))
            .saturating_add(blocks)
    })
}

/// One level of the volume: cubic voxels of edge `voxel`, voxel `(i, j, k)`
/// centred at `lo + (i + ½, j + ½, k + ½)·voxel` (coordinates relative to the
/// volume's centre), x fastest.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    dims: [usize; 3],
    voxel: f32,
    lo: [f32; 3],
    data: Vec<Voxel>,
    /// [`Grid::occupancy`], blocks x fastest.
    occupied: Vec<bool>,
}

impl Grid {
    /// A grid with every voxel from `f(i, j, k)`; for synthetic fields and tests.
    pub fn from_fn(
        dims: [usize; 3],
        voxel: f32,
        lo: [f32; 3],
        f: impl Fn(usize, usize, usize) -> Voxel,
    ) -> Grid {
        let mut data = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
        for k in 0..dims[2] {
            for j in 0..dims[1] {
                for i in 0..dims[0] {
                    data.push(f(i, j, k));
                }
            }
        }
        Grid::new(dims, voxel, lo, data)
    }

    /// Wraps voxel records and computes which blocks are empty.
    fn new(dims: [usize; 3], voxel: f32, lo: [f32; 3], data: Vec<Voxel>) -> Grid {
        let mut g = Grid {
            dims,
            voxel,
            lo,
            data,
            occupied: Vec::new(),
        };
        g.occupied = g.occupancy();
        g
    }

    /// Per block of `BLOCK³` voxels: does any voxel within one voxel of the
    /// block have `ρ > 0`? Densities are never negative, so a trilinear
    /// sample anywhere inside an unoccupied block is exactly zero.
    fn occupancy(&self) -> Vec<bool> {
        let b = block_dims(self.dims);
        let [nx, ny, nz] = self.dims;
        let span =
            |bi: usize, n: usize| (bi * BLOCK).saturating_sub(1)..((bi + 1) * BLOCK + 1).min(n);
        (0..b[0] * b[1] * b[2])
            .into_par_iter()
            .map(|idx| {
                let (bx, by, bz) = (idx % b[0], idx / b[0] % b[1], idx / (b[0] * b[1]));
                span(bz, nz)
                    .any(|k| span(by, ny).any(|j| span(bx, nx).any(|i| self.get(i, j, k)[0] > 0.0)))
            })
            .collect()
    }

    /// If the block of `BLOCK³` voxels containing `p` is unoccupied, the ray
    /// distance from `p` along `d` to the block's exit.
    #[inline]
    pub fn empty_run(&self, p: [f32; 3], d: [f32; 3]) -> Option<f32> {
        let b = block_dims(self.dims);
        let edge = BLOCK as f32 * self.voxel;
        let mut bi = [0usize; 3];
        for a in 0..3 {
            let u = ((p[a] - self.lo[a]) / edge).floor();
            if !(u >= 0.0 && u < b[a] as f32) {
                return None;
            }
            bi[a] = u as usize;
        }
        if self.occupied[(bi[2] * b[1] + bi[1]) * b[0] + bi[0]] {
            return None;
        }
        let mut exit = f32::INFINITY;
        for a in 0..3 {
            if d[a] != 0.0 {
                let wall = self.lo[a] + (bi[a] + usize::from(d[a] > 0.0)) as f32 * edge;
                exit = exit.min((wall - p[a]) / d[a]);
            }
        }
        Some(exit.max(0.0))
    }

    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    pub fn voxel(&self) -> f32 {
        self.voxel
    }

    /// Lower corner of the grid relative to the volume's centre.
    pub fn lo(&self) -> [f32; 3] {
        self.lo
    }

    pub fn voxels(&self) -> &[Voxel] {
        &self.data
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize, k: usize) -> Voxel {
        self.data[(k * self.dims[1] + j) * self.dims[0] + i]
    }

    /// Centre of voxel `(i, j, k)`.
    pub fn voxel_center(&self, i: usize, j: usize, k: usize) -> [f32; 3] {
        let c = [i, j, k];
        [0, 1, 2].map(|a| self.lo[a] + (c[a] as f32 + 0.5) * self.voxel)
    }

    /// The next mip level: each voxel is the mean of its (up to) 2×2×2
    /// children; at odd sizes the last voxel averages the children that
    /// exist, so a constant grid stays constant. Gradients are averaged too,
    /// which is the gradient of the averaged density (both are linear).
    pub fn downsample(&self) -> Grid {
        let [nx, ny, nz] = self.dims;
        let d = [nx, ny, nz].map(|n| n.div_ceil(2).max(1));
        let mut data = vec![[0.0f32; 4]; d[0] * d[1] * d[2]];
        data.par_chunks_mut(d[0] * d[1])
            .enumerate()
            .for_each(|(k, layer)| {
                for j in 0..d[1] {
                    for i in 0..d[0] {
                        let (mut acc, mut count) = ([0.0f32; 4], 0u32);
                        for kk in 2 * k..(2 * k + 2).min(nz) {
                            for jj in 2 * j..(2 * j + 2).min(ny) {
                                for ii in 2 * i..(2 * i + 2).min(nx) {
                                    let v = self.get(ii, jj, kk);
                                    for c in 0..4 {
                                        acc[c] += v[c];
                                    }
                                    count += 1;
                                }
                            }
                        }
                        layer[j * d[0] + i] = acc.map(|a| a / count as f32);
                    }
                }
            });
        Grid::new(d, 2.0 * self.voxel, self.lo, data)
    }

    /// Trilinear interpolation of the voxel records at `p` (relative to the
    /// volume's centre); outside the voxel centres the edge values hold.
    #[inline]
    pub fn sample(&self, p: [f32; 3]) -> Voxel {
        let mut idx = [[0usize; 2]; 3];
        let mut frac = [0.0f32; 3];
        for a in 0..3 {
            let u = (p[a] - self.lo[a]) / self.voxel - 0.5;
            let f = u.floor();
            let last = self.dims[a] as isize - 1;
            let i0 = f as isize;
            idx[a] = [i0.clamp(0, last) as usize, (i0 + 1).clamp(0, last) as usize];
            frac[a] = u - f;
        }
        let mut out = [0.0f32; 4];
        for (dz, &k) in idx[2].iter().enumerate() {
            let wz = if dz == 0 { 1.0 - frac[2] } else { frac[2] };
            for (dy, &j) in idx[1].iter().enumerate() {
                let wy = if dy == 0 { 1.0 - frac[1] } else { frac[1] };
                let row = (k * self.dims[1] + j) * self.dims[0];
                let (a, b) = (self.data[row + idx[0][0]], self.data[row + idx[0][1]]);
                let (wa, wb) = (wz * wy * (1.0 - frac[0]), wz * wy * frac[0]);
                for c in 0..4 {
                    out[c] += wa * a[c] + wb * b[c];
                }
            }
        }
        out
    }

    pub fn memory_bytes(&self) -> u64 {
        self.data.len() as u64 * VOXEL_BYTES + self.occupied.len() as u64
    }
}

/// Splatted particle densities with their mip chain, in coordinates relative
/// to the data's frame centre `c` (the cameras' origin).
#[derive(Clone, Debug)]
pub struct Volume {
    center: Vec3,
    levels: Vec<Grid>,
    mean_radius: f32,
}

/// Placement of level 0, derived from the data before any allocation.
struct Layout {
    dims: [u64; 3],
    voxel: f64,
    lo: [f64; 3],
}

impl Volume {
    /// Splats every particle of `set` (see [`Kernel::for_particle`]) and
    /// builds the mip chain. Parallel over z-slabs, each slab owned by one
    /// task and summed in particle order, so the volume is bit-identical for
    /// any thread count.
    pub fn build(set: &ParticleSet, params: &VolumeParams) -> Result<Volume, VolumeError> {
        let (mean_radius, layout) = plan(set, params)?;
        // The frame centre of docs/design.md §2 (centre of the bounding box), without
        // the O(n) radius pass of `bounding_sphere`.
        let (blo, bhi) = set.bounding_box();
        let center = (blo + bhi) * 0.5;
        let base = splat(set, center, &layout, params.sigma_scale);
        let mut levels = vec![base];
        while levels.last().expect("level 0").dims.iter().any(|&n| n > 1) {
            let next = levels.last().expect("level").downsample();
            levels.push(next);
        }
        Ok(Volume {
            center,
            levels,
            mean_radius,
        })
    }

    /// World position that volume coordinates are relative to.
    pub fn center(&self) -> Vec3 {
        self.center
    }

    /// Level 0 first, then each 2×2×2 mean down to 1×1×1.
    pub fn levels(&self) -> &[Grid] {
        &self.levels
    }

    pub fn level(&self, l: usize) -> &Grid {
        &self.levels[l]
    }

    pub fn mean_radius(&self) -> f32 {
        self.mean_radius
    }

    /// Box of level 0, `(lo, hi)` relative to [`Self::center`].
    pub fn bounds(&self) -> ([f32; 3], [f32; 3]) {
        let g = &self.levels[0];
        let hi = [0, 1, 2].map(|a| g.lo[a] + g.dims[a] as f32 * g.voxel);
        (g.lo, hi)
    }

    /// Bytes held by all levels; equals [`state_bytes`] of level 0's dims.
    pub fn memory_bytes(&self) -> u64 {
        self.levels.iter().map(Grid::memory_bytes).sum()
    }

    /// Mip level whose voxel best matches a footprint of `world` units: the
    /// coarsest level with voxel ≤ footprint (level 0 below one voxel).
    #[inline]
    pub fn level_for(&self, world: f32) -> usize {
        let ratio = world / self.levels[0].voxel;
        if ratio.is_nan() || ratio < 2.0 {
            return 0;
        }
        (ratio.log2().floor() as usize).min(self.levels.len() - 1)
    }
}

/// Checks the data and chooses the voxel size and grid dimensions.
fn plan(set: &ParticleSet, params: &VolumeParams) -> Result<(f32, Layout), VolumeError> {
    let Some((_, mean_r, max_r)) = set.radius_stats() else {
        return Err(VolumeError::Empty);
    };
    // `f64::min` skips NaN, so the boxes below would hide a bad particle.
    let radii = set.radii();
    let bad = (0..set.len()).into_par_iter().find_first(|&i| {
        let ok = set.x[i].is_finite() && set.y[i].is_finite() && set.z[i].is_finite();
        !(ok && radii[i].is_finite() && radii[i] >= 0.0)
    });
    if let Some(index) = bad {
        return Err(VolumeError::NotFinite { index });
    }
    let (blo, bhi) = set.bounding_box();
    let (clo, chi) = set.center_box();
    let centre = ((blo + bhi) * 0.5).to_array();
    let layout_for = |voxel: f64| -> Result<Layout, VolumeError> {
        if !(voxel.is_finite() && voxel > 0.0) {
            return Err(VolumeError::BadVoxel { voxel });
        }
        let sigma = Kernel::for_particle(max_r, voxel as f32, params.sigma_scale).sigma as f64;
        // Whole voxels of margin beyond the centre box for the kernel tails.
        let pad = (KERNEL_CUTOFF as f64 * sigma / voxel + 0.5).ceil();
        let (clo, chi) = (clo.to_array(), chi.to_array());
        let mut dims = [0u64; 3];
        let mut lo = [0.0f64; 3];
        for a in 0..3 {
            let n = ((chi[a] - clo[a]) / voxel).ceil().max(1.0) + 2.0 * pad;
            // Beyond u32 the byte count is astronomical anyway.
            dims[a] = n.min(u32::MAX as f64) as u64;
            let mid = 0.5 * (clo[a] + chi[a]);
            lo[a] = mid - centre[a] - 0.5 * dims[a] as f64 * voxel;
        }
        Ok(Layout { dims, voxel, lo })
    };
    // The one budget check of both ways of choosing the grid.
    let within_budget = |layout: Layout| {
        let bytes = state_bytes(layout.dims);
        if bytes > params.max_bytes {
            return Err(VolumeError::GridTooLarge {
                dims: layout.dims,
                bytes,
                budget: params.max_bytes,
            });
        }
        Ok(layout)
    };
    let layout = match params.grid {
        Some(0) => return Err(VolumeError::ZeroGrid(0)),
        Some(g) => {
            let extent = (bhi - blo).to_array().into_iter().fold(0.0, f64::max);
            within_budget(layout_for(extent / g as f64)?)?
        }
        None => {
            let mut layout = layout_for(params.voxel_per_radius * mean_r)?;
            // Coarsen until the chain fits; the margin shrinks with the voxel,
            // so a few rounds of the cube-root estimate converge.
            for _ in 0..64 {
                let bytes = state_bytes(layout.dims);
                if bytes <= params.max_bytes {
                    break;
                }
                let grow = (bytes as f64 / params.max_bytes as f64).cbrt().max(1.0) * 1.01;
                layout = layout_for(layout.voxel * grow)?;
            }
            within_budget(layout)?
        }
    };
    Ok((mean_r as f32, layout))
}

/// Particle `i` in level-0 voxel coordinates (voxel centres at integers) and
/// its kernel.
#[inline]
fn voxel_coords(
    set: &ParticleSet,
    i: usize,
    r: f32,
    c: &[f64; 3],
    g: &Layout,
    s: f64,
) -> ([f32; 3], Kernel) {
    let p = [set.x[i], set.y[i], set.z[i]];
    let u = [0, 1, 2].map(|a| ((p[a] as f64 - c[a] - g.lo[a]) / g.voxel - 0.5) as f32);
    (u, Kernel::for_particle(r, g.voxel as f32, s))
}

/// Inclusive voxel index range within `3σ` of `u` along one axis, clipped to
/// `[lo, hi)`; `None` if empty.
#[inline]
fn reach(u: f32, radius: f32, lo: usize, hi: usize) -> Option<(usize, usize)> {
    let a = (u - radius).ceil().max(lo as f32);
    let b = (u + radius).floor().min(hi as f32 - 1.0);
    (a <= b).then_some((a as usize, b as usize))
}

fn splat(set: &ParticleSet, center: Vec3, g: &Layout, sigma_scale: f64) -> Grid {
    let dims = g.dims.map(|n| n as usize);
    let [nx, ny, nz] = dims;
    let radii = set.radii();
    let c = center.to_array();
    let layers = nz.div_ceil(MAX_SLABS).max(1);
    let n_slabs = nz.div_ceil(layers);
    let h = g.voxel as f32;

    // Bin particle indices by the slabs their kernels reach, chunk by chunk
    // in index order, so each slab later visits its particles in index order.
    let n = set.len();
    let bins: Vec<Vec<Vec<u32>>> = (0..n.div_ceil(BIN_CHUNK))
        .into_par_iter()
        .map(|chunk| {
            let mut b = vec![Vec::new(); n_slabs];
            for i in chunk * BIN_CHUNK..((chunk + 1) * BIN_CHUNK).min(n) {
                let (u, k) = voxel_coords(set, i, radii[i], &c, g, sigma_scale);
                if let Some((z0, z1)) = reach(u[2], KERNEL_CUTOFF * k.sigma / h, 0, nz) {
                    for slab in b.iter_mut().take(z1 / layers + 1).skip(z0 / layers) {
                        slab.push(i as u32);
                    }
                }
            }
            b
        })
        .collect();

    let mut data = vec![[0.0f32; 4]; nx * ny * nz];
    data.par_chunks_mut(layers * nx * ny)
        .enumerate()
        .for_each(|(s, slab)| {
            let z0 = s * layers;
            let z1 = z0 + slab.len() / (nx * ny);
            let mut axes = [Axis::default(), Axis::default(), Axis::default()];
            for chunk in &bins {
                for &i in &chunk[s] {
                    let i = i as usize;
                    let (u, k) = voxel_coords(set, i, radii[i], &c, g, sigma_scale);
                    let reach_vox = KERNEL_CUTOFF * k.sigma / h;
                    let ranges = [(0, nx), (0, ny), (z0, z1)];
                    let mut ok = true;
                    for a in 0..3 {
                        ok &= axes[a].fill(u[a], reach_vox, ranges[a], h, k.sigma);
                    }
                    if ok {
                        splat_one(slab, [nx, ny], z0, &axes, k);
                    }
                }
            }
        });
    Grid::new(dims, h, g.lo.map(|v| v as f32), data)
}

/// The separable factors of one kernel along one axis.
#[derive(Default)]
struct Axis {
    first: usize,
    /// World offset from the particle to each voxel centre.
    d: Vec<f32>,
    /// `exp(−d²/(2σ²))`.
    e: Vec<f32>,
}

impl Axis {
    fn fill(&mut self, u: f32, reach_vox: f32, range: (usize, usize), h: f32, sigma: f32) -> bool {
        self.d.clear();
        self.e.clear();
        let Some((a, b)) = reach(u, reach_vox, range.0, range.1) else {
            return false;
        };
        self.first = a;
        let inv = 0.5 / (sigma * sigma);
        for i in a..=b {
            let d = (i as f32 - u) * h;
            self.d.push(d);
            self.e.push((-d * d * inv).exp());
        }
        true
    }
}

/// Adds `ρ_i` and `∇ρ_i = −ρ_i·(x − p_i)/σ²` inside the `3σ` ball.
fn splat_one(slab: &mut [Voxel], [nx, ny]: [usize; 2], z0: usize, axes: &[Axis; 3], k: Kernel) {
    let [ax, ay, az] = axes;
    let cut2 = (KERNEL_CUTOFF * k.sigma).powi(2);
    let inv_s2 = 1.0 / (k.sigma * k.sigma);
    for (kz, (&dz, &ez)) in az.d.iter().zip(&az.e).enumerate() {
        let z = az.first + kz - z0;
        for (jy, (&dy, &ey)) in ay.d.iter().zip(&ay.e).enumerate() {
            let d2yz = dy * dy + dz * dz;
            if d2yz >= cut2 {
                continue;
            }
            let wyz = k.amplitude * ez * ey;
            let row = &mut slab[(z * ny + ay.first + jy) * nx + ax.first..][..ax.d.len()];
            for ((v, &dx), &ex) in row.iter_mut().zip(&ax.d).zip(&ax.e) {
                if dx * dx + d2yz >= cut2 {
                    continue;
                }
                let w = wyz * ex;
                let gw = -w * inv_s2;
                v[0] += w;
                v[1] += gw * dx;
                v[2] += gw * dy;
                v[3] += gw * dz;
            }
        }
    }
}
