//! The fast ambient occlusion (docs/design.md §4.10): each particle's
//! directional occlusion, precomputed once per dataset and independent of
//! the view, evaluated at a sample's normal in a few operations.
//!
//! With `O(n) = 1 − A(n) = (1/π) ∫ (1 − V(n, ω)) (n·ω)₊ dω` the occluded
//! share of particle `i`'s point `c + r·n`, the precompute estimates the
//! spherical-harmonic projection `o_lm = ∫ O(n) Y_lm(n) dn` (bands 0–2) by
//! `K` orthographic views along deterministic Fibonacci directions `ω_k`:
//!
//! `O(n) ≈ (4/K) Σ_k (1 − V(n, ω_k)) (n·ω_k)₊`, so
//! `o_lm ≈ (4/K) Σ_k ∫_{m·ω_k > 0} (1 − V(m, ω_k)) Y_lm(m) (m·ω_k) dm`.
//!
//! The pixels of sphere `i`'s disc in view `k` sample its front hemisphere
//! with density `∝ m·ω_k` (the projected area), which is exactly the
//! cosine of the integrand: with `N` pixels in the disc,
//! `∫ f(m)(m·ω) dm ≈ (π/N) Σ_p f(m_p)`, `m_p` known from the pixel's offset
//! to the centre. A pixel of the disc that `i` does not win in the z-buffer
//! is one whose ray towards the camera meets a nearer sphere: an occluded
//! sample, `1 − V = 1`. So only occluded pixels add anything; a particle
//! with none stores zeros and evaluates to exactly 1.
//!
//! Sums are moments `Σ1, Σm, Σmmᵀ` in the view frame, rotated to the world
//! once per (particle, view), which is all bands 0–2 need. What is stored is
//! the polynomial `O(n) = q₀ + q·n + …` those coefficients make (9 `i16`s a
//! particle with fixed scales), and `A = 1 − clamp(O, 0, 1)`.
//!
//! Limits (measured against 256 reference rays, `ndfi bench ao`):
//! bands 0–2 blur sharp contact shadows (26–35 dB PSNR at the defaults);
//! occluders smaller than the gaps between the `K` directions can be
//! missed; with a finite `D` only the front-most occluder of a pixel is
//! seen, so a short `D` in dense data under-occludes; and the precompute
//! costs about `K × (disc pixels)` per particle, several seconds at 1M
//! particles on two cores (above the 1 s goal).

use std::f64::consts::PI;

use ndfi_math::Vec3;
use rayon::prelude::*;

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use crate::bvh::order_bits;
use crate::camera::ViewBasis;
use crate::geom::{f32v, V3};
use crate::scene::Scene;

/// How the precompute samples visibility.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FastAoParams {
    /// `D`: a sphere farther than this along a direction does not occlude.
    pub distance: f32,
    /// `K`: views (directions on the whole sphere, each seeing one hemisphere
    /// of every particle).
    pub directions: u32,
    /// The median particle radius in pixels of the views: sets the views'
    /// resolution (a disc of radius 1.5 pixels covers about 7).
    pub pixels_per_radius: f32,
    /// Cap on the views' side in pixels (memory: 8 bytes a pixel, one view
    /// at a time; 12 with a finite `distance`).
    pub max_resolution: u32,
    /// Highest spherical-harmonic band kept, 0 to 2.
    pub order: u32,
}

impl Default for FastAoParams {
    fn default() -> Self {
        FastAoParams {
            distance: f32::INFINITY,
            directions: 32,
            pixels_per_radius: 1.5,
            max_resolution: 4096,
            order: 2,
        }
    }
}

impl FastAoParams {
    /// Checks the parameters, naming the one at fault.
    pub fn validate(&self) -> Result<(), String> {
        if self.distance.is_nan() || self.distance <= 0.0 {
            return Err(format!(
                "occlusion distance {} is not positive",
                self.distance
            ));
        }
        if !(1..=MAX_DIRECTIONS).contains(&self.directions) {
            return Err(format!(
                "{} occlusion directions is outside 1..={MAX_DIRECTIONS}",
                self.directions
            ));
        }
        if !(self.pixels_per_radius.is_finite() && self.pixels_per_radius > 0.0) {
            return Err(format!(
                "{} pixels a radius is not a positive number",
                self.pixels_per_radius
            ));
        }
        if !(MIN_RESOLUTION..=MAX_RESOLUTION).contains(&self.max_resolution) {
            return Err(format!(
                "resolution cap {} is outside {MIN_RESOLUTION}..={MAX_RESOLUTION}",
                self.max_resolution
            ));
        }
        if self.order > 2 {
            return Err(format!("SH order {} is above 2", self.order));
        }
        Ok(())
    }

    /// Stored coefficients a particle: `(order + 1)²`.
    fn coefficients(&self) -> usize {
        ((self.order + 1) * (self.order + 1)) as usize
    }
}

/// Most views accepted.
const MAX_DIRECTIONS: u32 = 4096;
/// Smallest and largest view side.
const MIN_RESOLUTION: u32 = 8;
const MAX_RESOLUTION: u32 = 16384;

/// The full scale of each stored polynomial coefficient (`q` of
/// [`FastAo::at`]): bounds from `|Σ weights| ≤ 4π`, `|m| ≤ 1`, with a
/// little room; a coefficient is `round(q / scale · 32767)`. Quantisation
/// steps are 1e-4 to 2.5e-4, far below the estimator's own error.
const SCALES: [f32; 9] = [1.0, 3.0, 3.0, 3.0, 8.0, 8.0, 8.0, 3.0, 4.0];

/// Real SH normalisations: `Y00`, band 1, `xy`-type, `3z²−1`, `x²−y²`.
const C0: f64 = 0.282_094_791_773_878_1;
const C1: f64 = 0.488_602_511_902_919_9;
const C2: f64 = 1.092_548_430_592_079_2;
const C3: f64 = 0.315_391_565_252_520_05;
const C4: f64 = 0.546_274_215_296_039_6;

/// Every particle's precomputed occlusion, by index in the scene's set.
#[derive(Clone, Debug, PartialEq)]
pub struct FastAo {
    params: FastAoParams,
    /// View side in pixels the precompute used.
    resolution: u32,
    /// `(order + 1)²` quantised coefficients a particle, by index.
    q: Vec<i16>,
    len: usize,
}

/// Moments of the occluded samples of one particle in one view (view
/// frame): count, `Σm`, `Σ m_a m_b` (xx, yy, zz, xy, xz, yz).
#[derive(Clone, Copy, Default)]
struct Moments {
    s0: f32,
    s1: [f32; 3],
    s2: [f32; 6],
}

impl Moments {
    /// `∫_{m_z > 0} (1, m, mmᵀ) m_z dm`: the whole front hemisphere.
    const HEMISPHERE: Moments = {
        use std::f32::consts::PI;
        Moments {
            s0: PI,
            s1: [0.0, 0.0, 2.0 * PI / 3.0],
            s2: [PI / 4.0, PI / 4.0, PI / 2.0, 0.0, 0.0, 0.0],
        }
    };

    #[inline(always)]
    fn addw(&mut self, x: f32, y: f32, z: f32, w: f32) {
        self.s0 += w;
        self.s1[0] += w * x;
        self.s1[1] += w * y;
        self.s1[2] += w * z;
        self.s2[0] += w * x * x;
        self.s2[1] += w * y * y;
        self.s2[2] += w * z * z;
        self.s2[3] += w * x * y;
        self.s2[4] += w * x * z;
        self.s2[5] += w * y * z;
    }

    #[inline(always)]
    fn add(&mut self, x: f32, y: f32, z: f32) {
        self.s0 += 1.0;
        self.s1[0] += x;
        self.s1[1] += y;
        self.s1[2] += z;
        self.s2[0] += x * x;
        self.s2[1] += y * y;
        self.s2[2] += z * z;
        self.s2[3] += x * y;
        self.s2[4] += x * z;
        self.s2[5] += y * z;
    }
}

/// The `K` view directions: a Fibonacci sphere (equal-area rings of
/// `z = 1 − (2k+1)/K`, golden-angle azimuths), deterministic and even.
fn directions(k: u32) -> Vec<Vec3> {
    let golden = PI * (3.0 - 5f64.sqrt());
    (0..k)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / k as f64;
            let s = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            Vec3::new(s * phi.cos(), s * phi.sin(), z)
        })
        .collect()
}

impl FastAo {
    /// Precomputes the occlusion of every particle of `scene`: `K` views,
    /// each a parallel z-buffer pass then a parallel pass over the
    /// particles, each particle summing its own views in order. The
    /// z-buffer keeps the least `(key, slot)` word of each pixel, which no
    /// order of writes changes, so the result is bit-identical for any
    /// thread count.
    ///
    /// # Panics
    /// If `params` fails [`FastAoParams::validate`].
    pub fn build(scene: &Scene, params: &FastAoParams) -> FastAo {
        if let Err(e) = params.validate() {
            panic!("fast occlusion parameters: {e}");
        }
        let n = scene.len();
        let nc = params.coefficients();
        let resolution = Self::resolution_for(scene, params);
        if n == 0 {
            return FastAo {
                params: *params,
                resolution,
                q: Vec::new(),
                len: 0,
            };
        }
        let side = resolution as usize;
        let zbuf: Vec<AtomicU64> = (0..side * side)
            .into_par_iter()
            .map(|_| AtomicU64::new(EMPTY))
            .collect();
        let mut proj = vec![[0f32; 3]; n];
        // World moments of every particle (by tree slot), summed over views.
        let mut acc = vec![[0f32; 10]; n];
        let weight = 4.0 / params.directions as f32;
        for omega in directions(params.directions) {
            let basis = ViewBasis::from_direction(omega, Vec3::Z);
            let b = [f32v(basis.right), f32v(basis.up), f32v(basis.omega)];
            proj.par_iter_mut()
                .zip(scene.prims.par_iter())
                .with_min_len(4096)
                .for_each(|(q, p)| *q = b.map(|a| dot(a, p.c)));
            zbuf.par_iter()
                .with_min_len(1 << 14)
                .for_each(|z| z.store(EMPTY, Relaxed));
            let view = View::new(scene, side, &proj, &zbuf, b, params.distance);
            (0..n)
                .into_par_iter()
                .with_min_len(1024)
                .for_each(|slot| view.rasterise(slot));
            acc.par_iter_mut()
                .enumerate()
                .with_min_len(1024)
                .for_each(|(slot, a)| view.gather(slot, weight, a));
        }
        let mut q = vec![0i16; n * nc];
        q.par_chunks_mut(nc)
            .enumerate()
            .with_min_len(1024)
            .for_each(|(i, out)| quantise(&acc[scene.slots[i] as usize], out));
        FastAo {
            params: *params,
            resolution,
            q,
            len: n,
        }
    }

    /// The view side: the median radius at `pixels_per_radius` pixels,
    /// within the cap.
    fn resolution_for(scene: &Scene, params: &FastAoParams) -> u32 {
        let mut radii: Vec<f32> = scene.prims.iter().map(|p| p.r).collect();
        if radii.is_empty() {
            return MIN_RESOLUTION;
        }
        let mid = radii.len() / 2;
        let (_, median, _) = radii.select_nth_unstable_by(mid, f32::total_cmp);
        let pixel = *median as f64 / params.pixels_per_radius as f64;
        let side = (2.0 * scene.frame().radius / pixel).ceil();
        if side.is_finite() {
            (side as u32).clamp(MIN_RESOLUTION, params.max_resolution)
        } else {
            params.max_resolution
        }
    }

    /// `A` of particle `index`'s point with unit world normal `n`:
    /// `1 − clamp(O(n), 0, 1)`, exactly 1 for a particle nothing occludes.
    #[inline]
    pub fn at(&self, index: u32, n: Vec3) -> f32 {
        debug_assert!((index as usize) < self.len);
        let (x, y, z) = (n.x as f32, n.y as f32, n.z as f32);
        let o = match self.params.order {
            0 => {
                let q = &self.q[index as usize..][..1];
                q[0] as f32 * s(0)
            }
            1 => {
                let q = &self.q[index as usize * 4..][..4];
                q[0] as f32 * s(0)
                    + q[1] as f32 * s(1) * x
                    + q[2] as f32 * s(2) * y
                    + q[3] as f32 * s(3) * z
            }
            _ => {
                let q: &[i16; 9] = self.q[index as usize * 9..][..9]
                    .try_into()
                    .expect("nine coefficients");
                q[0] as f32 * s(0)
                    + q[1] as f32 * s(1) * x
                    + q[2] as f32 * s(2) * y
                    + q[3] as f32 * s(3) * z
                    + q[4] as f32 * s(4) * (x * y)
                    + q[5] as f32 * s(5) * (y * z)
                    + q[6] as f32 * s(6) * (x * z)
                    + q[7] as f32 * s(7) * (3.0 * z * z - 1.0)
                    + q[8] as f32 * s(8) * (x * x - y * y)
            }
        };
        // A stored zero polynomial gives `o = 0` exactly, so `A = 1`.
        1.0 - o.clamp(0.0, 1.0)
    }

    /// Particles covered.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The parameters it was built with.
    pub fn params(&self) -> &FastAoParams {
        &self.params
    }

    /// The views' side in pixels that the precompute used.
    pub fn resolution(&self) -> u32 {
        self.resolution
    }

    /// Bytes held: `2·(order + 1)²` a particle (18 at order 2).
    pub fn memory_bytes(&self) -> usize {
        self.q.capacity() * 2 + std::mem::size_of::<FastAo>()
    }

    /// Little-endian: [`MAGIC`], version `u32`, the parameters (`distance
    /// f32, directions u32, pixels_per_radius f32, max_resolution u32,
    /// order u32`), the resolution used `u32`, the particle count `u64`,
    /// then `(order + 1)²` `i16`s a particle.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(HEADER + self.q.len() * 2);
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&VERSION.to_le_bytes());
        b.extend_from_slice(&self.params.distance.to_le_bytes());
        b.extend_from_slice(&self.params.directions.to_le_bytes());
        b.extend_from_slice(&self.params.pixels_per_radius.to_le_bytes());
        b.extend_from_slice(&self.params.max_resolution.to_le_bytes());
        b.extend_from_slice(&self.params.order.to_le_bytes());
        b.extend_from_slice(&self.resolution.to_le_bytes());
        b.extend_from_slice(&(self.len as u64).to_le_bytes());
        for v in &self.q {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b
    }

    /// The inverse of [`Self::to_bytes`]; rejects a wrong magic or version,
    /// invalid parameters, and a length that is not exactly the header's
    /// count of coefficients (checked before anything is allocated).
    pub fn from_bytes(bytes: &[u8]) -> Result<FastAo, String> {
        if bytes.len() < HEADER {
            return Err(format!(
                "fast occlusion data of {} bytes is shorter than its {HEADER}-byte header",
                bytes.len()
            ));
        }
        if &bytes[..8] != MAGIC {
            return Err("not fast occlusion data (wrong magic)".into());
        }
        let word = |at: usize| -> [u8; 4] {
            let mut w = [0; 4];
            w.copy_from_slice(&bytes[at..at + 4]);
            w
        };
        let version = u32::from_le_bytes(word(8));
        if version != VERSION {
            return Err(format!(
                "fast occlusion data version {version} (this build reads {VERSION})"
            ));
        }
        let params = FastAoParams {
            distance: f32::from_le_bytes(word(12)),
            directions: u32::from_le_bytes(word(16)),
            pixels_per_radius: f32::from_le_bytes(word(20)),
            max_resolution: u32::from_le_bytes(word(24)),
            order: u32::from_le_bytes(word(28)),
        };
        params
            .validate()
            .map_err(|e| format!("fast occlusion data: {e}"))?;
        let resolution = u32::from_le_bytes(word(32));
        let mut count = [0; 8];
        count.copy_from_slice(&bytes[36..44]);
        let count = u64::from_le_bytes(count);
        let body = bytes.len() - HEADER;
        let expected = usize::try_from(count)
            .ok()
            .and_then(|c| c.checked_mul(params.coefficients() * 2));
        if expected != Some(body) {
            return Err(format!(
                "fast occlusion data holds {body} bytes of coefficients, \
                 not the {count} particles × {} its header states",
                params.coefficients() * 2
            ));
        }
        let q = bytes[HEADER..]
            .chunks_exact(2)
            .map(|c| i16::from_le_bytes([c[0], c[1]]))
            .collect();
        Ok(FastAo {
            params,
            resolution,
            q,
            len: count as usize,
        })
    }
}

/// Identifies serialised fast occlusion.
const MAGIC: &[u8; 8] = b"NDFIFAO\0";
const VERSION: u32 = 1;
/// Magic, version, five parameters, resolution, count.
const HEADER: usize = 8 + 4 + 5 * 4 + 4 + 8;

/// The value of one unit of stored coefficient `k`.
#[inline(always)]
fn s(k: usize) -> f32 {
    SCALES[k] / 32767.0
}

/// The polynomial of `O(n)` from world moments `a` (`Σw, Σw·m, Σw·m_a m_b`
/// with the quadrature weights in), quantised into `out` (its length picks
/// the order): `o_lm = Σ w Y_lm(m)`, then `O = Σ o_lm Y_lm(n)` gathered by
/// monomial.
fn quantise(a: &[f32; 10], out: &mut [i16]) {
    let a = a.map(|v| v as f64);
    let (w0, [wx, wy, wz], [xx, yy, zz, xy, xz, yz]) = (
        a[0],
        [a[1], a[2], a[3]],
        [a[4], a[5], a[6], a[7], a[8], a[9]],
    );
    let q = [
        C0 * C0 * w0,
        C1 * C1 * wx,
        C1 * C1 * wy,
        C1 * C1 * wz,
        C2 * C2 * xy,
        C2 * C2 * yz,
        C2 * C2 * xz,
        C3 * C3 * (3.0 * zz - w0),
        C4 * C4 * (xx - yy),
    ];
    for (k, o) in out.iter_mut().enumerate() {
        let v = (q[k] / SCALES[k] as f64 * 32767.0).round();
        *o = v.clamp(-32767.0, 32767.0) as i16;
    }
}

/// An empty z-buffer pixel.
const EMPTY: u64 = u64::MAX;

#[inline(always)]
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// One view: the projected spheres, the z-buffer, and the maps of view
/// moments to world moments.
struct View<'a> {
    prims: &'a [crate::bvh::Prim],
    side: usize,
    /// Pixel size in world units, and the frame half-width in pixels.
    h: f32,
    inv_h: f32,
    half: f32,
    /// `(u, v, ω-depth)` of every sphere centre, by slot.
    proj: &'a [[f32; 3]],
    /// Per pixel `order_bits(key) << 32 | slot` of the nearest surface (key
    /// `−(ω-depth)`, lower nearer), [`EMPTY`] where none.
    zbuf: &'a [AtomicU64],
    distance: f32,
    /// World `Σm` from view `Σm` (`t1[i][a] = b_a[i]`), world second
    /// moments (xx, yy, zz, xy, xz, yz) from view ones.
    t1: [[f32; 3]; 3],
    t2: [[f32; 6]; 6],
    /// The whole hemisphere's moments in the world: a wholly occluded disc.
    hemisphere: [f32; 10],
}

/// View second moments `(a, c)` pairs in [`Moments::s2`] order; world pairs
/// use the same order.
const PAIRS: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

impl<'a> View<'a> {
    fn new(
        scene: &'a Scene,
        side: usize,
        proj: &'a [[f32; 3]],
        zbuf: &'a [AtomicU64],
        b: [V3; 3],
        distance: f32,
    ) -> Self {
        let h = (2.0 * scene.frame().radius / side as f64) as f32;
        let t1 = [0, 1, 2].map(|i| [0, 1, 2].map(|a| b[a][i]));
        // `Σ m_i m_j = Σ_{a,c} b_a[i] b_c[j] S_ac`, with `S` symmetric so an
        // off-diagonal view entry counts for both of its orders.
        let t2 = PAIRS.map(|(i, j)| {
            PAIRS.map(|(a, c)| {
                if a == c {
                    b[a][i] * b[a][j]
                } else {
                    b[a][i] * b[c][j] + b[c][i] * b[a][j]
                }
            })
        });
        let mut view = View {
            prims: &scene.prims,
            side,
            h,
            inv_h: 1.0 / h,
            half: side as f32 * 0.5,
            proj,
            zbuf,
            distance,
            t1,
            t2,
            hemisphere: [0.0; 10],
        };
        let mut hemi = [0.0; 10];
        view.add_world(&mut hemi, &Moments::HEMISPHERE, 1.0);
        view.hemisphere = hemi;
        view
    }

    /// Calls `f(pixel, row, col, du, dv, d²)` for every pixel centre within `slot`'s
    /// disc (`du, dv` from the centre, world units). Pixel `col` sits at
    /// `u = (col + ½ − side/2)·h`, row `row` at `v = (side/2 − row − ½)·h`,
    /// the camera's mapping; both passes take their pixels from here, so
    /// they agree on every disc to the bit.
    #[inline(always)]
    fn disc(&self, slot: usize, mut f: impl FnMut(usize, usize, usize, f32, f32, f32)) {
        let [cu, cv, _] = self.proj[slot];
        let r = self.prims[slot].r;
        let (h, inv_h, half) = (self.h, self.inv_h, self.half);
        let last = self.side as f32 - 1.0;
        // Index range by casts (no libm `ceil`/`floor` calls, which showed):
        // clamped into `[0, last]` first, so truncation is `floor`.
        let span = |lo: f32, hi: f32| {
            let (a, b) = (lo.max(0.0), hi.min(last));
            let i = a as usize;
            (i + ((i as f32) < a) as usize, b as usize, a <= b)
        };
        let (c0, c1, cols) = span((cu - r) * inv_h + half - 0.5, (cu + r) * inv_h + half - 0.5);
        let (r0, r1, rows) = span(half - 0.5 - (cv + r) * inv_h, half - 0.5 - (cv - r) * inv_h);
        if !(cols && rows) {
            return;
        }
        let r2 = r * r;
        for row in r0..=r1 {
            let dv = (half - row as f32 - 0.5) * h - cv;
            let base = row * self.side;
            for col in c0..=c1 {
                let du = (col as f32 + 0.5 - half) * h - cu;
                let d2 = du * du + dv * dv;
                if d2 <= r2 {
                    f(base + col, row, col, du, dv, d2);
                }
            }
        }
    }

    /// Writes `slot`'s disc into the z-buffer: each pixel keeps the least
    /// word, nearest key first, ties to the lower slot.
    fn rasterise(&self, slot: usize) {
        let (z, r2) = (self.proj[slot][2], self.prims[slot].r * self.prims[slot].r);
        self.disc(slot, |at, _, _, _, _, d2| {
            // `+ 0.0` folds `-0.0`, so that equal keys compare equal.
            let key = -(z + (r2 - d2).sqrt()) + 0.0;
            let word = (order_bits(key) as u64) << 32 | slot as u64;
            let cell = &self.zbuf[at];
            let mut cur = cell.load(Relaxed);
            while word < cur {
                match cell.compare_exchange_weak(cur, word, Relaxed, Relaxed) {
                    Ok(_) => break,
                    Err(now) => cur = now,
                }
            }
        });
    }

    /// Whether `slot`'s surface point over pixel `at` (`s` its height
    /// `√(r² − d²)` above the centre plane) is occluded: another sphere won
    /// the pixel (it is nearer, as `slot` covers the pixel too), and for a
    /// finite `D` the ray enters that winner within `D`. An occluder hidden
    /// behind the winner is not seen, so a finite `D` can miss occlusion.
    #[inline(always)]
    fn blocked(&self, slot: usize, at: usize, row: usize, col: usize, s: f32) -> f32 {
        let w = (self.zbuf[at].load(Relaxed) & 0xffff_ffff) as usize;
        if w == slot {
            return 0.0;
        }
        let Some(&[wu, wv, wz]) = self.proj.get(w) else {
            return 0.0;
        };
        let du = (col as f32 + 0.5 - self.half) * self.h - wu;
        let dv = (self.half - row as f32 - 0.5) * self.h - wv;
        let rw = self.prims[w].r;
        let back = wz - (rw * rw - du * du - dv * dv).max(0.0).sqrt();
        let entry = back - (self.proj[slot][2] + s);
        // Inside the winner (`entry < 0`), the reference's ray does not see
        // it either (`ray_sphere` wants `t > 0`); such points are hidden,
        // and counting them occluded darkens the band-limited fit at the
        // visible ones (chain: 20 → 26 dB).
        (0.0..=self.distance).contains(&entry) as u32 as f32
    }

    /// Adds `weight ·` particle `slot`'s occluded share of its front
    /// hemisphere, `∫ (1 − V) (1, m, mmᵀ) (m·ω) dm` in world moments, to
    /// `acc`; nothing where no pixel of its disc is occluded.
    ///
    /// The pixels are a quadrature of the hemisphere, `(π/N) Σ_p`, whose
    /// error for a disc of a few pixels is far from small (its centre
    /// pixels overweight `m_z`). That error is known: the whole disc's sum
    /// less the exact hemisphere moments. It is taken off in proportion to
    /// the occluded share, so a wholly occluded disc gives the exact
    /// hemisphere and an unoccluded one still gives nothing.
    fn gather(&self, slot: usize, weight: f32, acc: &mut [f32; 10]) {
        let r2 = self.prims[slot].r * self.prims[slot].r;
        // Most discs are wholly open or wholly hidden: count first.
        let (mut all, mut occ) = (0f32, 0f32);
        self.disc(slot, |at, row, col, _, _, d2| {
            all += 1.0;
            occ += self.blocked(slot, at, row, col, (r2 - d2).sqrt());
        });
        if occ == 0.0 {
            return;
        }
        if occ == all {
            for (a, h) in acc.iter_mut().zip(&self.hemisphere) {
                *a += weight * h;
            }
            return;
        }
        let inv_r = 1.0 / self.prims[slot].r;
        let (mut mo, mut ma) = (Moments::default(), Moments::default());
        self.disc(slot, |at, row, col, du, dv, d2| {
            let s = (r2 - d2).sqrt();
            let (x, y, z) = (du * inv_r, dv * inv_r, s * inv_r);
            ma.add(x, y, z);
            let b = self.blocked(slot, at, row, col, s);
            if b > 0.0 {
                mo.addw(x, y, z, b);
            }
        });
        let (w, f) = (std::f32::consts::PI / ma.s0, mo.s0 / ma.s0);
        let e = Moments::HEMISPHERE;
        let fix = |o: f32, a: f32, e: f32| w * o + f * (e - w * a);
        let m = Moments {
            s0: fix(mo.s0, ma.s0, e.s0),
            s1: [0, 1, 2].map(|k| fix(mo.s1[k], ma.s1[k], e.s1[k])),
            s2: [0, 1, 2, 3, 4, 5].map(|k| fix(mo.s2[k], ma.s2[k], e.s2[k])),
        };
        self.add_world(acc, &m, weight);
    }

    /// Adds `w ·` the view moments `m` turned to the world into `acc`.
    #[inline]
    fn add_world(&self, acc: &mut [f32; 10], m: &Moments, w: f32) {
        acc[0] += w * m.s0;
        for i in 0..3 {
            acc[1 + i] += w * dot(self.t1[i], m.s1);
        }
        for k in 0..6 {
            let t = &self.t2[k];
            let v = t[0] * m.s2[0]
                + t[1] * m.s2[1]
                + t[2] * m.s2[2]
                + t[3] * m.s2[3]
                + t[4] * m.s2[4]
                + t[5] * m.s2[5];
            acc[4 + k] += w * v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Camera;
    use crate::occlusion::{AoMethod, AoParams, Occlusion, SceneAo};
    use ndfi_particles::ParticleSet;

    fn scene(pos: &[[f32; 3]], r: f32) -> Scene {
        Scene::new(&ParticleSet::from_positions(pos, r))
    }

    fn unit(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3::new(x, y, z).normalize()
    }

    /// Normals spread over the sphere.
    fn normals(k: u32) -> Vec<Vec3> {
        directions(k)
            .into_iter()
            .map(|d| unit(d.x + 0.013, d.y - 0.007, d.z + 0.003))
            .collect()
    }

    #[test]
    fn a_lone_sphere_is_exactly_unoccluded() {
        let s = scene(&[[0.3, -0.2, 0.1]], 0.7);
        let ao = FastAo::build(&s, &FastAoParams::default());
        assert_eq!(ao.len(), 1);
        for n in normals(200) {
            assert_eq!(ao.at(0, n), 1.0, "{n:?}");
        }
    }

    #[test]
    fn spheres_beyond_the_distance_are_exactly_unoccluded_but_a_pair_is_not() {
        // Two far apart on x, one pair touching on y.
        let s = scene(
            &[
                [-10.0, 0.0, 0.0],
                [10.0, 0.0, 0.0],
                [0.0, 5.0, 0.0],
                [0.0, 6.9, 0.0],
            ],
            1.0,
        );
        let near = FastAoParams {
            distance: 5.0,
            ..FastAoParams::default()
        };
        let (ao, far) = (
            FastAo::build(&s, &near),
            FastAo::build(&s, &Default::default()),
        );
        for n in normals(100) {
            assert_eq!(ao.at(0, n), 1.0);
            assert_eq!(ao.at(1, n), 1.0);
        }
        // Unbounded, the far pair would see each other a little (≈ 0.0025),
        // but only a view within `r/d` of the x axis can tell: small, far
        // occluders fall between the `K` directions.
        assert!(far.at(0, Vec3::X) > 0.9, "{}", far.at(0, Vec3::X));
        // The pair's facing sides are occluded, their far sides barely.
        for ao in [&ao, &far] {
            assert!(ao.at(2, Vec3::Y) < 0.9, "{}", ao.at(2, Vec3::Y));
            assert!(ao.at(3, -Vec3::Y) < 0.9, "{}", ao.at(3, -Vec3::Y));
            assert!(ao.at(2, -Vec3::Y) > 0.95, "{}", ao.at(2, -Vec3::Y));
        }
    }

    /// Spheres tiling a closed shell of radius `big` around a centre sphere.
    fn shell_scene() -> Scene {
        let mut pos = vec![[0.0f32; 3]];
        for d in directions(400) {
            let p = d * 3.0;
            pos.push([p.x as f32, p.y as f32, p.z as f32]);
        }
        scene(&pos, 0.45)
    }

    #[test]
    fn a_sphere_inside_a_closed_shell_is_dark() {
        let s = shell_scene();
        let ao = FastAo::build(&s, &FastAoParams::default());
        for n in normals(50) {
            assert!(ao.at(0, n) < 0.1, "{} at {n:?}", ao.at(0, n));
        }
        // The shell's outward faces are open.
        let p = directions(400)[7];
        assert!(ao.at(8, p) > 0.6, "{}", ao.at(8, p));
    }

    #[test]
    fn a_short_distance_ignores_the_shell() {
        let s = shell_scene();
        let p = FastAoParams {
            distance: 1.0,
            ..FastAoParams::default()
        };
        let ao = FastAo::build(&s, &p);
        for n in normals(50) {
            assert_eq!(ao.at(0, n), 1.0);
        }
    }

    #[test]
    fn any_thread_count_gives_the_same_bits() {
        let s = shell_scene();
        let p = FastAoParams {
            directions: 8,
            ..FastAoParams::default()
        };
        let run = |t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .expect("pool")
                .install(|| FastAo::build(&s, &p))
        };
        let (a, b) = (run(1), run(2));
        assert_eq!(a.to_bytes(), b.to_bytes());
        assert!(a.q.iter().any(|&v| v != 0));
    }

    #[test]
    fn bytes_round_trip_and_bad_bytes_are_refused() {
        let s = shell_scene();
        let ao = FastAo::build(
            &s,
            &FastAoParams {
                directions: 4,
                ..FastAoParams::default()
            },
        );
        let b = ao.to_bytes();
        assert_eq!(FastAo::from_bytes(&b), Ok(ao.clone()));
        for cut in [0, 7, HEADER - 1, HEADER, b.len() - 1] {
            let e = FastAo::from_bytes(&b[..cut]).unwrap_err();
            assert!(e.contains("bytes"), "{cut}: {e}");
        }
        let mut long = b.clone();
        long.push(0);
        assert!(FastAo::from_bytes(&long).is_err());
        let mut bad = b.clone();
        bad[0] ^= 1;
        assert!(FastAo::from_bytes(&bad).unwrap_err().contains("magic"));
        let mut bad = b.clone();
        bad[8] = 9;
        assert!(FastAo::from_bytes(&bad).unwrap_err().contains("version"));
        // A count that would overflow must not allocate.
        let mut bad = b.clone();
        bad[36..44].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(FastAo::from_bytes(&bad).unwrap_err().contains("particles"));
        let mut bad = b;
        bad[28] = 7;
        assert!(FastAo::from_bytes(&bad).unwrap_err().contains("order"));
    }

    /// A dense random-walk chain confined to a ball: a protein-like blob.
    fn chain(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let ball = (n as f64 / 0.35).cbrt();
        let mut rng = ndfi_math::SplitMix64::new(seed);
        let mut p = Vec3::new(0.0, 0.0, 0.0);
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            let q = p + rng.next_unit_vector() * 1.5;
            if q.length() > ball {
                continue;
            }
            p = q;
            out.push([p.x as f32, p.y as f32, p.z as f32]);
        }
        out
    }

    /// Mean absolute difference of `A` between the fast estimate and 256
    /// reference rays, over the visible points of a small orthographic view.
    fn mean_error(s: &Scene, p: &FastAoParams, side: u32) -> f64 {
        let ao = FastAo::build(s, p);
        let fast = Occlusion::fast(s, &ao);
        let reference = SceneAo::new(
            s,
            AoParams {
                method: AoMethod::Rays,
                rays: 256,
                distance: p.distance,
            },
        );
        let rays = reference.occlusion(s);
        let cam = Camera::ortho(s.frame(), ViewBasis::from_az_el(30.0, 20.0), side, side);
        let (mut sum, mut hits) = (0.0, 0);
        s.trace_rows(&cam, 1, 0..side, &mut |_, _, h| {
            for h in h.iter().flatten() {
                let a = fast.at(h.particle, h.normal);
                let b = rays.at(h.particle, h.normal);
                sum += (a - b).abs() as f64;
                hits += 1;
            }
        });
        assert!(hits > side as usize, "the view sees the scene");
        sum / hits as f64
    }

    #[test]
    fn agrees_with_the_reference_on_a_chain() {
        let s = scene(&chain(800, 3), 1.0);
        let e = mean_error(&s, &FastAoParams::default(), 48);
        assert!(e < 0.06, "mean absolute error {e}");
    }

    #[test]
    fn agrees_with_the_reference_within_a_distance() {
        let s = scene(&chain(800, 5), 1.0);
        let p = FastAoParams {
            distance: 3.0,
            ..FastAoParams::default()
        };
        // Known weak spot: the z-buffer sees only the front-most occluder,
        // and a nearer one hidden behind it is missed when the front one is
        // beyond `D`, so a short `D` in a dense blob under-occludes
        // (measured 0.124 here, against 0.03 unbounded).
        let e = mean_error(&s, &p, 48);
        assert!(e < 0.15, "mean absolute error {e}");
    }
}
