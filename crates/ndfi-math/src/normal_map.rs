//! Normal bins: the `B×B` histogram grid over the visible hemisphere of a view
//! (docs/design.md §3, "Normal bins").
//!
//! Normals are in the view basis (`right`, `up'`, `ω`), so a visible normal has
//! `n_z ≥ 0` and is fixed by its projection `(n_x, n_y)` onto the unit disc.
//! Bin `b = j·B + i`, with `i` growing with `n_x` and `j` with `n_y`.
//!
//! **Measure.** An NDF counts *projected* area: for an orthographic view the
//! samples of a pixel are uniform in the image plane, and a sphere's visible
//! normals are then uniform over the unit disc in `(n_x, n_y)`. Areas in that
//! disc are projected solid angles, `∫ n·ω dω`. Both mappings are described in
//! this measure, and [`NormalBins::area_fraction`] is a bin's share of the disc.
//!
//! * [`NormalMapping::Disc`] (the thesis's mapping): `i = ⌊(n_x+1)/2·B⌋`,
//!   `j = ⌊(n_y+1)/2·B⌋`. Cells outside the disc are never hit (≈21% of them).
//! * [`NormalMapping::EqualArea`]: the Shirley–Chiu concentric map from the
//!   unit disc to `[-1,1]²`, then the same `B×B` grid. The concentric map
//!   preserves area, so every bin covers exactly `1/B²` of the disc: equal
//!   *projected* solid angle, and a single sphere fills every bin equally.
//!   (Equal plain solid angle would instead be the Lambert azimuthal map; we
//!   chose the measure the histogram actually counts.)
//!
//! **Representative normal** `n_b`: the centroid of the bin's region within the
//! disc, in `(n_x, n_y)`, lifted to the hemisphere by `n_z = √(1 − x² − y²)`.
//! That is the projected-area-weighted mean of the bin's `(n_x, n_y)`. For
//! `Disc` it is computed in closed form, for `EqualArea` by a fixed midpoint
//! rule over the cell, so it is deterministic. A `Disc` bin entirely outside
//! the disc has no region; its representative is its cell centre pushed onto
//! the rim (`n_z = 0`), and it always has weight zero.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

use crate::Vec3;

/// How a visible normal is assigned to one of `B×B` bins.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum NormalMapping {
    /// The thesis mapping, `((n_x+1)/2·B, (n_y+1)/2·B)`.
    Disc,
    /// Concentric (Shirley–Chiu) disc → square: equal projected area per bin.
    EqualArea,
}

impl NormalMapping {
    pub const ALL: [NormalMapping; 2] = [NormalMapping::Disc, NormalMapping::EqualArea];

    /// The name used on the command line and in imposter files.
    pub fn name(self) -> &'static str {
        match self {
            NormalMapping::Disc => "disc",
            NormalMapping::EqualArea => "equal-area",
        }
    }

    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == s)
    }

    /// A line for `--help`.
    pub fn help(self) -> &'static str {
        match self {
            NormalMapping::Disc => {
                "The thesis mapping ((n_x+1)/2·B, (n_y+1)/2·B); bins outside the unit disc stay empty"
            }
            NormalMapping::EqualArea => {
                "Concentric (Shirley–Chiu) map of the projected-normal disc: every bin used, equal areas"
            }
        }
    }

    /// The mapping written out, for file metadata, so that other tools can
    /// re-implement it without reading this code.
    pub fn formula(self) -> &'static str {
        match self {
            NormalMapping::Disc => {
                "n in view basis (right, up', omega), n_z >= 0; i = floor((n_x+1)/2*B), \
                 j = floor((n_y+1)/2*B), each clamped to [0,B-1]; bin = j*B + i"
            }
            NormalMapping::EqualArea => {
                "n in view basis, n_z >= 0; (x,y) = (n_x,n_y), r = hypot(x,y); \
                 if |x| > |y|: a = sign(x)*r, b = a*(4/pi)*atan(y/x) \
                 else: b = sign(y)*r, a = b*(4/pi)*atan(x/y) (a = b = 0 at r = 0) \
                 [inverse Shirley-Chiu concentric map, equal area in the (n_x,n_y) disc]; \
                 i = floor((a+1)/2*B), j = floor((b+1)/2*B), clamped to [0,B-1]; bin = j*B + i"
            }
        }
    }

    /// The square coordinates `[-1,1]²` of a normal's projection `(x, y)`.
    #[inline]
    pub fn to_square(self, x: f64, y: f64) -> (f64, f64) {
        match self {
            NormalMapping::Disc => (x, y),
            NormalMapping::EqualArea => concentric_disc_to_square(x, y),
        }
    }

    /// The bin of a visible normal with projection `(x, y)` among `bins×bins`.
    #[inline]
    pub fn bin(self, x: f64, y: f64, bins: u32) -> u32 {
        let (a, b) = self.to_square(x, y);
        let cell = |t: f64| {
            // `as` saturates NaN and negatives to 0; the min catches t = 1.
            (((t + 1.0) * 0.5 * bins as f64) as u32).min(bins - 1)
        };
        cell(b) * bins + cell(a)
    }
}

/// `(4/π)·atan(q)/q` as a polynomial in `s = q²`, for `q ∈ [0, 1]`: a
/// Chebyshev interpolant (7 nodes in `s`) rounded to f32. Its error against
/// `(4/π)·atan(q)` after multiplying by `q` is below 5.6e-7 (checked on a
/// dense grid by a test).
const ATAN_POLY: [f32; 7] = [
    1.273_238_5,
    -0.424_315_72,
    0.253_018_68,
    -0.171_223_52,
    0.105_839_886,
    -0.046_295_54,
    0.009_738_186,
];

/// `(4/π)·atan(q)` for `q ∈ [0, 1]` in f32, within [`PHI_ERROR`].
#[inline]
fn quarter_angle_f32(q: f32) -> f32 {
    let s = q * q;
    let mut p = ATAN_POLY[6];
    for c in ATAN_POLY[..6].iter().rev() {
        p = p * s + c;
    }
    q * p
}

/// Bound on `|quarter_angle_f32(q) − (4/π)·atan(q)|` for every f32 `q` in
/// `[0, 1]` (q itself the rounded quotient, off by ≤ u = 2⁻²⁴): the
/// polynomial's 5.6e-7, Horner's rounding in f32 without FMA
/// (γ₁₂·Σ|cᵢ| ≤ 12u·2.29 ≤ 1.64e-6), the rounding of `s` and of the final
/// product and the quotient's error times the slope 4/π (≤ 0.2e-6): 2.4e-6,
/// rounded up.
const PHI_ERROR: f32 = 3e-6;

/// Unit roundoff of f32, 2⁻²⁴.
const U: f32 = f32::EPSILON / 2.0;

/// Bound on the error of either square coordinate `t` from f32, for
/// `|x|, |y| ≤ 1` (so `r ≤ √2`): `r` is off by ≤ 2.01u·r ≤ 2.85u; the minor
/// coordinate `r·φ` by ≤ 2.85u + √2·u (its rounding) + √2·PHI_ERROR.
const SQUARE_ERROR: f32 = (2.85 + 1.42) * U + 1.42 * PHI_ERROR;

/// Guard band, in cell widths per bin of `B`, around every cell boundary
/// inside which [`NormalBins::bin_plane`] falls back to the f64 definition:
/// `t + 1` and `·B/2` round by ≤ 2.42u each (|t| ≤ √2), so the cell
/// coordinate `(t+1)·B/2` is off by ≤ B/2·(SQUARE_ERROR + 4.84u) ≈ B·2.4e-6
/// (the f64 definition's own rounding, ~1e-15, is far inside the rounding
/// up). The guard is twice that.
const GUARD_PER_BIN: f32 = 2.0 * 0.5 * (SQUARE_ERROR + 4.84 * U);

/// The cell of square coordinate `t` among `bins` from f32 arithmetic, and
/// whether it is certain: false where `(t+1)·B/2` lies within `guard` of an
/// integer and the f32 error could put it on the other side. Branch-free,
/// so that [`NormalBins::bin_planes`] vectorises.
#[inline(always)]
fn cell_f32(t: f32, half_bins: f32, bins: u32, guard: f32) -> (u32, bool) {
    let c = (t + 1.0) * half_bins;
    // Truncation, not `floor` (a libm call without SSE4.1): equal for c ≥ 0,
    // and a c < 0 has `frac ≤ 0`, so it is never certain. Exact: `c` and
    // its integer part share their leading bits.
    let whole = c as i32;
    let frac = c - whole as f32;
    (
        (whole as u32).min(bins - 1),
        (frac > guard) & (frac < 1.0 - guard),
    )
}

/// [`NormalMapping::bin`] of `EqualArea` in f32 with a polynomial atan, and
/// whether it is certain to equal the f64 definition: not outside
/// `1e-9 ≤ max(|x|, |y|) ≤ 1` (NaN included) or within `guard` cells of a
/// boundary. Mirrors [`concentric_disc_to_square`]: the major coordinate is
/// `±r`, the minor `±r·(4/π)·atan(minor/major)`, signs from `x` and `y`.
/// Branch-free (selects only), so that it vectorises across samples.
#[inline(always)]
fn equal_area_bin_f32(x: f32, y: f32, bins: u32, guard: f32) -> (u32, bool) {
    let (ax, ay) = (x.abs(), y.abs());
    let major = ax.max(ay);
    // Comparisons are false for NaN; the lower limit keeps x² normal.
    let in_domain = (1e-9..=1.0).contains(&major);
    let r = (x * x + y * y).sqrt();
    let m = r * quarter_angle_f32(ax.min(ay) / major);
    let x_major = ax > ay;
    let a = if x_major { r } else { m }.copysign(x);
    let b = if x_major { m } else { r }.copysign(y);
    let half_bins = 0.5 * bins as f32;
    let (i, i_ok) = cell_f32(a, half_bins, bins, guard);
    let (j, j_ok) = cell_f32(b, half_bins, bins, guard);
    (j * bins + i, in_domain & i_ok & j_ok)
}

/// Normals [`NormalBins::bin_planes`] bins at once: two SSE or one AVX register.
const LANES: usize = 8;

/// Shirley–Chiu concentric map, square `[-1,1]²` → unit disc (area × π/4).
pub fn concentric_square_to_disc(a: f64, b: f64) -> (f64, f64) {
    if a == 0.0 && b == 0.0 {
        return (0.0, 0.0);
    }
    let (r, phi) = if a.abs() > b.abs() {
        (a, FRAC_PI_4 * (b / a))
    } else {
        (b, FRAC_PI_2 - FRAC_PI_4 * (a / b))
    };
    (r * phi.cos(), r * phi.sin())
}

/// Inverse of [`concentric_square_to_disc`]: unit disc → square `[-1,1]²`.
pub fn concentric_disc_to_square(x: f64, y: f64) -> (f64, f64) {
    let r = x.hypot(y);
    if r == 0.0 {
        return (0.0, 0.0);
    }
    let k = 4.0 / PI;
    if x.abs() > y.abs() {
        let a = r.copysign(x);
        (a, a * k * (y / x).atan())
    } else {
        let b = r.copysign(y);
        (b * k * (x / y).atan(), b)
    }
}

/// The `B×B` bins of one mapping with their representative normals and areas,
/// computed once per `(mapping, B)`.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalBins {
    mapping: NormalMapping,
    bins: u32,
    representatives: Vec<Vec3>,
    area_fractions: Vec<f64>,
}

/// Midpoint-rule nodes per cell side for the `EqualArea` centroids: about
/// 512² nodes over the whole square whatever `B`, at least 8 per side.
fn nodes_per_side(bins: u32) -> u32 {
    (512 / bins).max(8)
}

impl NormalBins {
    /// Largest supported `B`; 65 536 bins per pixel is already far beyond use.
    pub const MAX_BINS: u32 = 256;

    /// # Panics
    /// If `bins` is 0 or above [`Self::MAX_BINS`] (callers validate user input).
    pub fn new(mapping: NormalMapping, bins: u32) -> Self {
        assert!(
            (1..=Self::MAX_BINS).contains(&bins),
            "normal bins per side must be in 1..={}",
            Self::MAX_BINS
        );
        let n = bins as usize;
        let mut representatives = Vec::with_capacity(n * n);
        let mut area_fractions = Vec::with_capacity(n * n);
        let edge = |k: u32| -1.0 + 2.0 * k as f64 / bins as f64;
        for j in 0..bins {
            for i in 0..bins {
                let cell = [edge(i), edge(i + 1), edge(j), edge(j + 1)];
                let (area, cx, cy) = match mapping {
                    NormalMapping::Disc => rect_disc_moments(cell),
                    NormalMapping::EqualArea => concentric_cell_centroid(cell, bins),
                };
                area_fractions.push(area / PI);
                representatives.push(if area > 0.0 {
                    lift(cx, cy)
                } else {
                    let c = Vec3::new(0.5 * (cell[0] + cell[1]), 0.5 * (cell[2] + cell[3]), 0.0);
                    c.normalize()
                });
            }
        }
        NormalBins {
            mapping,
            bins,
            representatives,
            area_fractions,
        }
    }

    pub fn mapping(&self) -> NormalMapping {
        self.mapping
    }

    /// Bins per side, `B`.
    pub fn bins(&self) -> u32 {
        self.bins
    }

    /// Number of bins, `B²`.
    pub fn len(&self) -> usize {
        self.representatives.len()
    }

    pub fn is_empty(&self) -> bool {
        self.representatives.is_empty()
    }

    /// The bin of a view-basis normal (only `n.x`, `n.y` are used).
    #[inline]
    pub fn bin(&self, n: Vec3) -> u32 {
        self.mapping.bin(n.x, n.y, self.bins)
    }

    /// [`Self::bin`] of a plane normal `(n_x, n_y)` in f32, as the bake gets
    /// them: bit for bit `self.mapping().bin(nx as f64, ny as f64, B)` for
    /// every input, NaN included. `Disc` is that definition itself (a few
    /// f64 multiplies, no libm). `EqualArea` replaces libm's f64 `hypot` and
    /// `atan` by f32 arithmetic with a proven error bound and falls back to
    /// the definition only within a guard band of a cell boundary
    /// ([`GUARD_PER_BIN`]; about 4·B·5e-6 of uniform samples fall back, 0.02% at B 8).
    #[inline]
    pub fn bin_plane(&self, nx: f32, ny: f32) -> u32 {
        self.bin_plane_guarded(nx, ny, GUARD_PER_BIN * self.bins as f32)
    }

    #[inline]
    fn bin_plane_guarded(&self, nx: f32, ny: f32, guard: f32) -> u32 {
        let exact = || self.mapping.bin(nx as f64, ny as f64, self.bins);
        match self.mapping {
            NormalMapping::Disc => exact(),
            NormalMapping::EqualArea => match equal_area_bin_f32(nx, ny, self.bins, guard) {
                (bin, true) => bin,
                _ => exact(),
            },
        }
    }

    /// [`Self::bin_plane`] of every normal into `out` (as long as
    /// `normals`): the same bits, with the f32 arithmetic of `EqualArea`
    /// done for 8 normals at a time in SIMD lanes (the same IEEE
    /// operations), the fallbacks after.
    ///
    /// # Panics
    /// If the lengths differ.
    pub fn bin_planes(&self, normals: &[[f32; 2]], out: &mut [u32]) {
        self.bin_planes_guarded(normals, out, GUARD_PER_BIN * self.bins as f32)
    }

    /// Where the CPU has AVX2, the same code with 8-wide vectors: the same
    /// IEEE operations lane for lane (no fused multiply-add), so the same
    /// bins.
    fn bin_planes_guarded(&self, normals: &[[f32; 2]], out: &mut [u32], guard: f32) {
        #[cfg(target_arch = "x86_64")]
        if let Some(cpu) = crate::cpu::Avx2::detect() {
            // SAFETY: `cpu` exists, so the CPU has AVX2.
            return unsafe { self.bin_planes_avx2(cpu, normals, out, guard) };
        }
        self.bin_planes_with(normals, out, guard)
    }

    /// [`Self::bin_planes_with`] compiled with AVX2 enabled.
    ///
    /// # Safety
    /// Only callable with `cpu`, which proves the CPU has AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn bin_planes_avx2(
        &self,
        _cpu: crate::cpu::Avx2,
        normals: &[[f32; 2]],
        out: &mut [u32],
        guard: f32,
    ) {
        self.bin_planes_with(normals, out, guard)
    }

    #[inline(always)]
    fn bin_planes_with(&self, normals: &[[f32; 2]], out: &mut [u32], guard: f32) {
        assert_eq!(normals.len(), out.len(), "one bin per normal");
        let exact = |&[x, y]: &[f32; 2]| self.mapping.bin(x as f64, y as f64, self.bins);
        if self.mapping == NormalMapping::Disc {
            out.iter_mut().zip(normals).for_each(|(o, n)| *o = exact(n));
            return;
        }
        // Fixed-size lanes vectorise; a short last chunk is padded (any
        // value: its lanes are dropped), so every normal goes through them.
        let lanes = |n: &[[f32; 2]; LANES], o: &mut [u32; LANES]| {
            let mut sure = [false; LANES];
            for ((o, s), &[x, y]) in o.iter_mut().zip(&mut sure).zip(n) {
                (*o, *s) = equal_area_bin_f32(x, y, self.bins, guard);
            }
            sure
        };
        let mut ins = normals.chunks_exact(LANES);
        let mut outs = out.chunks_exact_mut(LANES);
        for (n, o) in (&mut ins).zip(&mut outs) {
            let o: &mut [u32; LANES] = o.try_into().expect("chunk of LANES");
            let sure = lanes(n.try_into().expect("chunk of LANES"), o);
            for ((o, s), n) in o.iter_mut().zip(sure).zip(n) {
                if !s {
                    *o = exact(n);
                }
            }
        }
        let (n, o) = (ins.remainder(), outs.into_remainder());
        if !n.is_empty() {
            let mut padded = [[0.5f32; 2]; LANES];
            padded[..n.len()].copy_from_slice(n);
            let mut cells = [0u32; LANES];
            let sure = lanes(&padded, &mut cells);
            for (((o, c), s), n) in o.iter_mut().zip(cells).zip(sure).zip(n) {
                *o = if s { c } else { exact(n) };
            }
        }
    }

    /// The representative normal `n_b` (unit, `n_z ≥ 0`).
    pub fn representative(&self, b: u32) -> Vec3 {
        self.representatives[b as usize]
    }

    /// All representative normals in bin order.
    pub fn representatives(&self) -> &[Vec3] {
        &self.representatives
    }

    /// The bin's share of the unit disc's area in `(n_x, n_y)`: its projected
    /// solid angle over π. Sums to 1 over all bins. For an orthographic
    /// sphere this is the expected fraction of its samples in the bin.
    pub fn area_fraction(&self, b: u32) -> f64 {
        self.area_fractions[b as usize]
    }
}

fn lift(x: f64, y: f64) -> Vec3 {
    Vec3::new(x, y, (1.0 - x * x - y * y).max(0.0).sqrt())
}

/// Area and centroid of the rectangle `[x0,x1]×[y0,y1]` ∩ unit disc, in closed
/// form. Splits `x` where the circle crosses `y = y0` or `y = y1`; on each piece
/// the upper bound is `y1` or `h = √(1−x²)` and the lower `y0` or `−h`.
fn rect_disc_moments([x0, x1, y0, y1]: [f64; 4]) -> (f64, f64, f64) {
    let h = |x: f64| (1.0 - x * x).max(0.0).sqrt();
    // Antiderivatives: ∫h, ∫x·h, ∫h² (= ∫(1−x²)).
    let int_h = |x: f64| 0.5 * (x * h(x) + x.clamp(-1.0, 1.0).asin());
    let int_xh = |x: f64| -(1.0 - x * x).max(0.0).powf(1.5) / 3.0;
    let int_h2 = |x: f64| x - x * x * x / 3.0;
    let (lo_x, hi_x) = (x0.max(-1.0), x1.min(1.0));
    let mut cuts = vec![lo_x, hi_x];
    for y in [y0, y1] {
        if y.abs() < 1.0 {
            let c = h(y);
            cuts.extend([c, -c].into_iter().filter(|c| *c > lo_x && *c < hi_x));
        }
    }
    cuts.sort_by(f64::total_cmp);
    let (mut area, mut mx, mut my) = (0.0, 0.0, 0.0);
    for w in cuts.windows(2) {
        let (a, b) = (w[0], w[1]);
        if b <= a {
            continue;
        }
        let hm = h(0.5 * (a + b));
        // Between cuts h − y1 keeps its sign (ties only where the circle is
        // tangent to the line, and then it is the tighter bound).
        let (top_is_circle, bottom_is_circle) = (hm <= y1, -hm >= y0);
        let (top, bottom) = (y1.min(hm), y0.max(-hm));
        if top <= bottom {
            continue;
        }
        let d = |f: &dyn Fn(f64) -> f64| f(b) - f(a);
        let dx = b - a;
        let dx2 = 0.5 * (b * b - a * a);
        // ∫top, ∫x·top, ∫top²; the bottom side mirrors with −h.
        let (t0, t1, t2) = if top_is_circle {
            (d(&int_h), d(&int_xh), d(&int_h2))
        } else {
            (y1 * dx, y1 * dx2, y1 * y1 * dx)
        };
        let (b0, b1, b2) = if bottom_is_circle {
            (-d(&int_h), -d(&int_xh), d(&int_h2))
        } else {
            (y0 * dx, y0 * dx2, y0 * y0 * dx)
        };
        area += t0 - b0;
        mx += t1 - b1;
        my += 0.5 * (t2 - b2);
    }
    if area > 0.0 {
        (area, mx / area, my / area)
    } else {
        (0.0, 0.0, 0.0)
    }
}

/// Area (exactly π/B²) and centroid of a concentric-map cell's image, the
/// centroid by a midpoint rule over the cell (the map's Jacobian is constant).
fn concentric_cell_centroid([a0, a1, b0, b1]: [f64; 4], bins: u32) -> (f64, f64, f64) {
    let k = nodes_per_side(bins);
    let (mut sx, mut sy) = (0.0, 0.0);
    for q in 0..k {
        let b = b0 + (b1 - b0) * (q as f64 + 0.5) / k as f64;
        for p in 0..k {
            let a = a0 + (a1 - a0) * (p as f64 + 0.5) / k as f64;
            let (x, y) = concentric_square_to_disc(a, b);
            sx += x;
            sy += y;
        }
    }
    let n = (k * k) as f64;
    let b = bins as f64;
    (PI / (b * b), sx / n, sy / n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SplitMix64;

    /// Bin counts of an `n×n` midpoint grid over `[-1,1]²`, keeping points in
    /// the disc: an estimate of area fractions independent of the closed forms.
    fn grid_counts(mapping: NormalMapping, bins: u32, n: u32) -> (Vec<u64>, u64) {
        let mut counts = vec![0u64; (bins * bins) as usize];
        let mut inside = 0;
        for q in 0..n {
            let y = -1.0 + 2.0 * (q as f64 + 0.5) / n as f64;
            for p in 0..n {
                let x = -1.0 + 2.0 * (p as f64 + 0.5) / n as f64;
                if x * x + y * y < 1.0 {
                    counts[mapping.bin(x, y, bins) as usize] += 1;
                    inside += 1;
                }
            }
        }
        (counts, inside)
    }

    #[test]
    fn concentric_map_round_trips() {
        let mut r = SplitMix64::new(7);
        for _ in 0..10_000 {
            let (a, b) = (r.next_f64() * 2.0 - 1.0, r.next_f64() * 2.0 - 1.0);
            let (x, y) = concentric_square_to_disc(a, b);
            assert!(x * x + y * y <= 1.0 + 1e-12);
            let (a2, b2) = concentric_disc_to_square(x, y);
            assert!((a - a2).abs() < 1e-12 && (b - b2).abs() < 1e-12, "{a} {b}");
        }
        assert_eq!(concentric_square_to_disc(1.0, 0.0), (1.0, 0.0));
        let (x, y) = concentric_square_to_disc(1.0, 1.0);
        assert!((x - 0.5f64.sqrt()).abs() < 1e-15 && (y - 0.5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn equal_area_reaches_every_bin_equally() {
        for bins in [1, 2, 3, 8, 16] {
            let (counts, inside) = grid_counts(NormalMapping::EqualArea, bins, 1600);
            let expect = inside as f64 / (bins * bins) as f64;
            for (b, &c) in counts.iter().enumerate() {
                // Boundary cells of a 1600² grid: relative error well below 2%.
                assert!(
                    (c as f64 - expect).abs() < 0.02 * expect,
                    "B={bins} bin {b}: {c} vs {expect}"
                );
            }
            let nb = NormalBins::new(NormalMapping::EqualArea, bins);
            assert!((0..nb.len() as u32).all(|b| nb.area_fraction(b) == 1.0 / (bins * bins) as f64));
        }
    }

    #[test]
    fn disc_area_fractions_match_closed_form_and_counts() {
        // Hand-checked cases first.
        let one = NormalBins::new(NormalMapping::Disc, 1);
        assert!((one.area_fraction(0) - 1.0).abs() < 1e-14);
        let four = NormalBins::new(NormalMapping::Disc, 4);
        // Cell [0,0.5]² lies inside the disc: area 0.25.
        assert!((four.area_fraction(2 * 4 + 2) - 0.25 / PI).abs() < 1e-14);
        // Corner cell [0.5,1]²: ∫_{0.5}^{√0.75} (√(1−x²) − 0.5) dx.
        let h = |x: f64| (1.0 - x * x).sqrt();
        let f = |x: f64| 0.5 * (x * h(x) + x.asin());
        let c = 0.75f64.sqrt();
        let corner = f(c) - f(0.5) - 0.5 * (c - 0.5);
        assert!((four.area_fraction(15) - corner / PI).abs() < 1e-14);
        for bins in [2, 3, 5, 8, 13] {
            let nb = NormalBins::new(NormalMapping::Disc, bins);
            let total: f64 = (0..nb.len() as u32).map(|b| nb.area_fraction(b)).sum();
            assert!((total - 1.0).abs() < 1e-12, "B={bins}: {total}");
            // A multiple of every B here, so grid cells never straddle bin edges.
            let n = 1560;
            let (counts, _) = grid_counts(NormalMapping::Disc, bins, n);
            let cell_area = 4.0 / (n as f64 * n as f64);
            for (b, &c) in counts.iter().enumerate() {
                let est = c as f64 * cell_area / PI;
                assert!(
                    (est - nb.area_fraction(b as u32)).abs() < 2e-4,
                    "B={bins} bin {b}: grid {est} vs closed form {}",
                    nb.area_fraction(b as u32)
                );
            }
        }
    }

    #[test]
    fn disc_cells_outside_the_disc_are_never_hit() {
        let bins = 8;
        let nb = NormalBins::new(NormalMapping::Disc, bins);
        let (counts, _) = grid_counts(NormalMapping::Disc, bins, 1000);
        let mut empty = 0;
        for j in 0..bins {
            for i in 0..bins {
                let b = j * bins + i;
                // The cell's point nearest the origin.
                let near = |k: u32| {
                    let (lo, hi) = (-1.0 + k as f64 * 0.25, -1.0 + (k + 1) as f64 * 0.25);
                    if lo > 0.0 {
                        lo
                    } else if hi < 0.0 {
                        -hi
                    } else {
                        0.0
                    }
                };
                if near(i).hypot(near(j)) >= 1.0 {
                    empty += 1;
                    assert_eq!(counts[b as usize], 0);
                    assert_eq!(nb.area_fraction(b), 0.0);
                    assert_eq!(nb.representative(b).z, 0.0);
                } else {
                    assert!(counts[b as usize] > 0);
                }
            }
        }
        // B = 8: only the corner cell itself ((0.75, 0.75) is 1.06 from the
        // origin); its neighbours reach to 0.90.
        assert_eq!(empty, 4);
    }

    #[test]
    fn representatives_are_unit_and_fall_in_their_own_bin() {
        for mapping in NormalMapping::ALL {
            for bins in [1, 2, 3, 4, 5, 8, 16, 32] {
                let nb = NormalBins::new(mapping, bins);
                for b in 0..nb.len() as u32 {
                    let n = nb.representative(b);
                    assert!((n.length() - 1.0).abs() < 1e-12 && n.z >= 0.0);
                    if nb.area_fraction(b) > 0.0 {
                        assert_eq!(nb.bin(n), b, "{mapping:?} B={bins} {n:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn disc_centroid_of_a_full_cell_is_its_centre() {
        let nb = NormalBins::new(NormalMapping::Disc, 4);
        let n = nb.representative(2 * 4 + 2);
        assert!((n.x - 0.25).abs() < 1e-14 && (n.y - 0.25).abs() < 1e-14);
        // B = 1: the whole disc, centroid at the origin: the view direction.
        let n = NormalBins::new(NormalMapping::Disc, 1).representative(0);
        assert!(n.x.abs() < 1e-14 && n.y.abs() < 1e-14 && (n.z - 1.0).abs() < 1e-14);
    }

    const BIN_COUNTS: [u32; 8] = [1, 2, 3, 4, 8, 16, 32, 64];

    /// `bin_plane` with the real guard agrees with the f64 `bin` on every point.
    fn assert_no_mismatches(points: &[(f32, f32)]) {
        let bad = mismatches(points, GUARD_PER_BIN);
        assert!(
            bad.is_empty(),
            "{} mismatches, e.g. {:?}",
            bad.len(),
            &bad[..bad.len().min(5)]
        );
    }

    /// Inputs `bin_plane` disagrees with the f64 `bin` on, for the guard
    /// `guard_per_bin·B`, over every mapping and `B` of [`BIN_COUNTS`].
    fn mismatches(
        points: &[(f32, f32)],
        guard_per_bin: f32,
    ) -> Vec<(NormalMapping, u32, f32, f32)> {
        let mut bad = Vec::new();
        for mapping in NormalMapping::ALL {
            for bins in BIN_COUNTS {
                let nb = NormalBins::new(mapping, bins);
                let guard = guard_per_bin * bins as f32;
                // Batches of every length up to 19, so that lanes and
                // remainders both see every kind of point.
                let normals: Vec<[f32; 2]> = points.iter().map(|&(x, y)| [x, y]).collect();
                let mut batched = vec![0; normals.len()];
                let mut at = 0;
                for len in (0..20).cycle() {
                    let end = (at + len).min(normals.len());
                    nb.bin_planes_guarded(&normals[at..end], &mut batched[at..end], guard);
                    at = end;
                    if at == normals.len() {
                        break;
                    }
                }
                for (&(x, y), &batch) in points.iter().zip(&batched) {
                    let exact = mapping.bin(x as f64, y as f64, bins);
                    if nb.bin_plane_guarded(x, y, guard) != exact || batch != exact {
                        bad.push((mapping, bins, x, y));
                    }
                }
            }
        }
        bad
    }

    #[test]
    fn quarter_angle_stays_within_its_error_bound() {
        let k = 4.0 / PI;
        let (mut poly, mut total) = (0.0f64, 0.0f64);
        // Step 2.5e-7 in q; the error's slope is below 1e-4, so between
        // nodes it moves by under 1e-11.
        let n = 4_000_000;
        for i in 0..=n {
            let q = (i as f64 / n as f64) as f32;
            let exact = k * (q as f64).atan();
            let s = q as f64 * q as f64;
            let p = ATAN_POLY.iter().rev().fold(0.0, |p, &c| p * s + c as f64);
            poly = poly.max((q as f64 * p - exact).abs());
            total = total.max((quarter_angle_f32(q) as f64 - exact).abs());
        }
        assert!(poly < 5.6e-7, "polynomial error {poly}");
        assert!(total < PHI_ERROR as f64, "f32 evaluation error {total}");
    }

    #[test]
    fn bin_plane_is_bin_on_random_points() {
        let mut r = SplitMix64::new(11);
        let mut points = Vec::with_capacity(2_000_000);
        for k in 0..2_000_000 {
            let (u, v) = (r.next_f64() * 2.0 - 1.0, r.next_f64() * 2.0 - 1.0);
            points.push(match k % 4 {
                // The square, a little beyond the disc and beyond ±1.
                0 => ((u * 1.02) as f32, (v * 1.02) as f32),
                // Uniform over the disc, as a sphere's samples are.
                1 => {
                    let (x, y) = concentric_square_to_disc(u, v);
                    (x as f32, y as f32)
                }
                // Near the rim and near the axes and diagonals.
                2 => {
                    let (x, y) = concentric_square_to_disc(u.signum(), v);
                    ((x * (1.0 - 1e-4 * u.abs())) as f32, y as f32)
                }
                _ => {
                    let x = (u * 1e-3) as f32;
                    if v < 0.0 {
                        (x, v as f32)
                    } else {
                        (v as f32, v as f32 + x * 1e-3)
                    }
                }
            });
        }
        let special = [
            0.0,
            -0.0,
            1e-30,
            -1e-12,
            1e-9,
            1.0,
            -1.0,
            1.0 + 1e-7,
            f32::NAN,
            f32::INFINITY,
        ];
        for x in special {
            for y in special {
                points.push((x, y));
            }
        }
        assert_no_mismatches(&points);
    }

    /// Points a few f32 steps either side of every cell boundary of every
    /// `B`, mapped back from the square to the disc: where the f32 path is
    /// least sure. Without a guard band the f32 path gets some of them
    /// wrong (the negative control), with it none.
    #[test]
    fn bin_plane_is_bin_at_every_cell_boundary() {
        let step = |v: f32, k: i32| {
            let bits = v.to_bits() as i64 + if v >= 0.0 { k as i64 } else { -k as i64 };
            f32::from_bits(bits.max(0) as u32)
        };
        let mut r = SplitMix64::new(12);
        let mut points = Vec::new();
        for bins in BIN_COUNTS {
            for edge in 0..=bins {
                let t = -1.0 + 2.0 * edge as f64 / bins as f64;
                for _ in 0..100 {
                    let other = r.next_f64() * 2.0 - 1.0;
                    for (a, b) in [(t, other), (other, t)] {
                        for (x, y) in [(a, b), concentric_square_to_disc(a, b)] {
                            let (x, y) = (x as f32, y as f32);
                            for dx in -3..=3 {
                                for dy in -3..=3 {
                                    points.push((step(x, dx), step(y, dy)));
                                }
                            }
                        }
                    }
                }
            }
        }
        assert_no_mismatches(&points);
        let unguarded = mismatches(&points, 0.0);
        assert!(
            unguarded.len() > 100,
            "only {} boundary points need the guard: the test is not sharp",
            unguarded.len()
        );
    }

    #[test]
    fn names_round_trip() {
        for m in NormalMapping::ALL {
            assert_eq!(NormalMapping::from_name(m.name()), Some(m));
        }
        assert_eq!(NormalMapping::from_name("square"), None);
    }
}
