//! Geometry that every query shares, in f32 relative to the frame centre:
//! 3-vectors, the one ray–sphere formula with its surface normal, and the
//! rule for which points of a uniform sample grid a range may touch.

use ndfi_math::Vec3;

use crate::bvh::Prim;

pub(crate) type V3 = [f32; 3];

#[inline(always)]
pub(crate) fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn f32v(v: Vec3) -> V3 {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Entering intersection `t > 0` of a unit ray with a sphere; the one formula
/// both the ray tracer and the perspective splatter use.
#[inline]
pub(crate) fn ray_sphere(o: V3, d: V3, p: &Prim) -> Option<f32> {
    let oc = [p.c[0] - o[0], p.c[1] - o[1], p.c[2] - o[2]];
    let b = dot(oc, d);
    // Perpendicular offset first: stable when the sphere is far.
    let l = [oc[0] - b * d[0], oc[1] - b * d[1], oc[2] - b * d[2]];
    let disc = p.r * p.r - dot(l, l);
    if disc < 0.0 {
        return None;
    }
    let t = b - disc.sqrt();
    (t > 0.0).then_some(t)
}

/// Unit normal at the hit `o + t·d` of sphere `p`.
#[inline]
pub(crate) fn surface_normal(o: V3, d: V3, t: f32, p: &Prim) -> Vec3 {
    let q = [0, 1, 2].map(|k| (o[k] + t * d[k] - p.c[k]) as f64);
    Vec3::new(q[0], q[1], q[2]).normalize()
}

/// Indices `i` of a uniform grid `origin + i·step` (`n` points) whose
/// position may lie in `[lo, hi]` (`inv_step = 1/step`), with one point of slack on each side for
/// rounding (the exact per-sample test decides). Truncating casts, no libm.
#[inline(always)]
pub(crate) fn grid_span(
    lo: f32,
    hi: f32,
    origin: f32,
    inv_step: f32,
    n: usize,
) -> Option<(usize, usize)> {
    let (a, b, meets) = grid_cells(lo, hi, origin, inv_step, n);
    meets.then_some((a as usize, b as usize))
}

/// Most points of a grid [`grid_cells`] takes: `n as f32` is then at most
/// 2³⁰, so every clamped cell index fits an `i32`.
const MAX_GRID: usize = 1 << 30;

/// [`grid_span`] without a branch, for lane loops that vectorise: its first
/// and last index (as `i32`) and whether the range meets the grid at all
/// (the indices mean nothing if not). A grid of more than 2³⁰ points is
/// taken as its first 2³⁰ (a select, not a check per call).
#[inline(always)]
pub(crate) fn grid_cells(
    lo: f32,
    hi: f32,
    origin: f32,
    inv_step: f32,
    n: usize,
) -> (i32, i32, bool) {
    debug_assert!(n > 0 && n <= MAX_GRID);
    let n = n.min(MAX_GRID);
    let (a, b) = ((lo - origin) * inv_step, (hi - origin) * inv_step);
    let top = n as f32;
    // Clamped into `[0, n]` by selects (NaN becomes 0), so the plain
    // truncating conversion is exact; `as` would add a saturation sequence
    // per bound, which showed in profiles.
    let cell = |t: f32| {
        let t = if t > 0.0 { t } else { 0.0 };
        let t = if t < top { t } else { top };
        // SAFETY: `t` is in `[0, n]` with `n ≤ 2³⁰` (clamped above), so
        // finite and below `i32::MAX`.
        unsafe { t.to_int_unchecked::<i32>() }
    };
    (
        cell(a),
        (cell(b) + 1).min(n as i32 - 1),
        (b >= -1.0) & (a <= top),
    )
}
