//! The orthographic splatter's depth test and z-buffer, and with them every
//! `unsafe` of the splatter, behind a safe interface: SSE2 quads (x86_64's
//! baseline), 8-lane AVX2 windows where an [`Avx2`] token says the CPU has
//! them, a portable loop elsewhere; the same IEEE operations lane for lane
//! (no fused multiply-add), so the same keys and slots on every path. The
//! token and the prefetch hint are [`ndfi_math::cpu`]'s.

use ndfi_math::cpu::Avx2;

use crate::bvh::Prim;
use crate::geom::V3;

/// Samples in one aligned window of the depth test, and the widest column
/// range tested whole (no per-row chord); z-buffer rows and `xs` carry at
/// least this many padding columns past the view's, for the overhang of a
/// row's last aligned window.
pub(super) const LANES: usize = 8;

/// One sphere as the depth test sees it: view-space centre, squared radius,
/// particle id (for ties) and slot in `prims`.
#[derive(Clone, Copy)]
pub(super) struct Disc {
    pub(super) at: V3,
    pub(super) r2: f32,
    pub(super) pid: u32,
    pub(super) me: u32,
}

/// A buffer of 4-byte values whose start is 32-byte aligned, so that with a
/// row stride of a multiple of [`LANES`] every aligned 8-lane (or 4-lane)
/// window of the z-buffer is one naturally aligned access. Successive discs
/// of a cluster then load exactly what the previous one stored (store
/// forwarding works), where unaligned overlapping windows stalled.
#[derive(Default)]
struct Aligned<T: Copy + Default> {
    lanes: Vec<Lane8<T>>,
}

#[derive(Clone, Copy, Default)]
#[repr(C, align(32))]
struct Lane8<T>([T; 8]);

impl<T: Copy + Default> Aligned<T> {
    /// `Lane8<T>` has no padding, so the lanes are `8·len` contiguous `T`s
    /// (a compile error for any `T` where it would not hold).
    const DENSE: () = assert!(size_of::<Lane8<T>>() == 8 * size_of::<T>());

    /// `n` copies of `fill` (rounded up to whole lanes).
    fn fill(&mut self, n: usize, fill: T) {
        self.lanes.clear();
        self.lanes.resize(n.div_ceil(8), Lane8([fill; 8]));
    }

    /// At least `n` values (rounded up to whole lanes), those already there kept.
    fn grow(&mut self, n: usize) {
        self.lanes
            .resize(self.lanes.len().max(n.div_ceil(8)), Lane8::default());
    }
}

impl<T: Copy + Default> std::ops::Deref for Aligned<T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        let () = Self::DENSE;
        // SAFETY: the lanes are `8·len` contiguous, initialised `T`s
        // (`DENSE`), aligned for `T` (32 bytes at least).
        unsafe { std::slice::from_raw_parts(self.lanes.as_ptr().cast(), self.lanes.len() * 8) }
    }
}

impl<T: Copy + Default> std::ops::DerefMut for Aligned<T> {
    fn deref_mut(&mut self) -> &mut [T] {
        let () = Self::DENSE;
        // SAFETY: as in `deref`, through the unique borrow of the lanes.
        unsafe {
            std::slice::from_raw_parts_mut(self.lanes.as_mut_ptr().cast(), self.lanes.len() * 8)
        }
    }
}

/// One band's z-buffer: per sample the nearest key (`INFINITY`: none yet)
/// and its winner's slot in `prims` (meaningless while the key is
/// infinite), `rows` rows of `stride` samples. 8 bytes a sample keep a band
/// in L2; the tie rule's ids come from `prims`.
#[derive(Default)]
pub(super) struct ZBuffer {
    key: Aligned<f32>,
    slot: Aligned<u32>,
    /// `key` and `slot` hold at least `rows · stride` values; `stride` is a
    /// multiple of [`LANES`]. The unchecked accesses rely on both.
    rows: usize,
    stride: usize,
}

impl ZBuffer {
    /// Empties the buffer to `rows × stride` samples, of which the first
    /// `cols` a row are the view's: the padding ones get `-INFINITY` keys,
    /// which no disc beats and every far key ignores. Slots are left as
    /// they are: an empty sample's is never read.
    pub(super) fn clear(&mut self, rows: usize, stride: usize, cols: usize) {
        assert!(stride.is_multiple_of(LANES) && cols + LANES <= stride);
        let n = rows.checked_mul(stride).expect("z-buffer size");
        self.slot.grow(n);
        self.key.fill(n, f32::INFINITY);
        for row in self.key.chunks_exact_mut(stride) {
            row[cols..].fill(f32::NEG_INFINITY);
        }
        (self.rows, self.stride) = (rows, stride);
    }

    /// Keys, row-major (possibly followed by stale ones).
    pub(super) fn key(&self) -> &[f32] {
        &self.key
    }

    /// Slots, row-major (possibly followed by stale ones).
    pub(super) fn slot(&self) -> &[u32] {
        &self.slot
    }
}

/// A band's [`ZBuffer`] under test, with what the depth tests read besides:
/// the plane `u` of every sample column, `v` of every row of the band, and
/// the spheres (for the ids of ties).
pub(super) struct Band<'a> {
    zbuf: &'a mut ZBuffer,
    xs: &'a [f32],
    ys: &'a [f32],
    prims: &'a [Prim],
}

impl<'a> Band<'a> {
    pub(super) fn new(
        zbuf: &'a mut ZBuffer,
        xs: &'a [f32],
        ys: &'a [f32],
        prims: &'a [Prim],
    ) -> Self {
        assert!(xs.len() >= zbuf.stride && ys.len() >= zbuf.rows);
        Band {
            zbuf,
            xs,
            ys,
            prims,
        }
    }

    pub(super) fn key(&self) -> &[f32] {
        self.zbuf.key()
    }

    /// Depth-tests `d` on the samples `c0..=c1` of band row `row`, which lies
    /// `dy` below the disc centre, in whole aligned quads (the padding
    /// takes the overhang).
    #[inline(always)]
    pub(super) fn test_span(&mut self, d: Disc, dy: f32, row: usize, (c0, c1): (usize, usize)) {
        let c0 = c0 & !3;
        let o = row * self.zbuf.stride + c0;
        depth_test(
            d,
            dy,
            (c1 - c0) / 4 + 1,
            &self.xs[c0..],
            &mut self.zbuf.key[o..],
            &mut self.zbuf.slot[o..],
            self.prims,
        );
    }

    /// Depth-tests a disc whose columns `c0..=c1` span less than [`LANES`]
    /// (the common case of a dense view) on band rows `ra..=rz`: the one or
    /// two aligned windows that hold the columns, whole, no per-row chord
    /// (samples outside the disc get infinite keys). The span is checked
    /// once here, not window by window; with `avx2` a window is one 8-lane
    /// test, else two quads.
    #[inline(always)]
    pub(super) fn test_small(
        &mut self,
        avx2: Option<Avx2>,
        d: Disc,
        (ra, rz): (usize, usize),
        (c0, c1): (usize, usize),
    ) {
        debug_assert!(c0 <= c1 && c1 - c0 < LANES);
        let stride = self.zbuf.stride;
        // `c0, c1 < stride` and the second window only where `c1` reaches
        // it: with `stride` a multiple of `LANES`, every window ends by the
        // end of its row.
        assert!(c0.max(c1) < stride && rz < self.zbuf.rows);
        let w0 = c0 & !(LANES - 1);
        let windows = if c1 >= w0 + LANES { 2 } else { 1 };
        let (key, slot) = (&mut *self.zbuf.key, &mut *self.zbuf.slot);
        let (xs, prims) = (self.xs, self.prims);
        // The span's first and last rows (its slack) are often wholly
        // outside the disc: dropped by selects, not by a branch per row,
        // which was mispredicted. A row with `dy² ≥ r²` has no sample inside
        // (`dx² + dy² ≥ dy²` in f32 too), so skipping it changes nothing.
        let outside = |row: usize| {
            let dy = self.ys[row] - d.at[1];
            dy * dy >= d.r2
        };
        let (ra, rz) = (
            ra + outside(ra) as usize,
            rz as isize - outside(rz) as isize,
        );
        for row in ra..(rz + 1).max(ra as isize) as usize {
            let dy = self.ys[row] - d.at[1];
            for w in 0..windows {
                let c = w0 + w * LANES;
                let o = row * stride + c;
                #[cfg(target_arch = "x86_64")]
                if avx2.is_some() {
                    // SAFETY: `avx2` says the CPU has AVX2. `c + 8 ≤ stride`
                    // (`w0 ≤ c0 < stride`, the second window only if
                    // `w0 + 8 ≤ c1 < stride`, all multiples of 8) and
                    // `row ≤ rz < rows`, so the 8 values at `xs[c]`
                    // (`xs.len() ≥ stride`) and at `key[o]`, `slot[o]`
                    // (`rows · stride` long) are in bounds, and `key`,
                    // `slot` are borrowed only here.
                    unsafe {
                        depth_test8(
                            d,
                            dy,
                            xs.as_ptr().add(c),
                            key.as_mut_ptr().add(o),
                            slot.as_mut_ptr().add(o),
                            prims,
                        )
                    };
                    continue;
                }
                let (kk, ss) = (&mut key[o..o + LANES], &mut slot[o..o + LANES]);
                depth_test(d, dy, LANES / 4, &xs[c..c + LANES], kk, ss, prims);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = avx2;
    }
}

/// Of the lanes in `tie` (bit `l`: lane `l`'s key equals the disc's, inside
/// the disc), those whose current winner has a higher particle id than the
/// disc's, as a bit mask. Exact ties are rare, so the z-buffer holds slots
/// only and the ids are looked up here.
#[cold]
#[inline(never)]
fn lower_id_lanes(tie: u32, pid: u32, slots: &[u32], prims: &[Prim]) -> u32 {
    let mut wins = 0;
    for (l, &sl) in slots.iter().enumerate() {
        if tie >> l & 1 == 1 && pid < prims[sl as usize].id {
            wins |= 1 << l;
        }
    }
    wins
}

/// Depth-tests `d` on the first `4·quads` samples of `xs` (plane `u`s of one
/// row, `dy` below the disc centre), keeping each sample's nearest in
/// `key`/`slot` (slices from the same first column; the ids of a tie come
/// from `prims`). Testing samples outside the disc is harmless: the exact
/// test decides.
#[inline(always)]
fn depth_test(
    d: Disc,
    dy: f32,
    quads: usize,
    xs: &[f32],
    key: &mut [f32],
    slot: &mut [u32],
    prims: &[Prim],
) {
    let n = 4 * quads;
    let (xs, key, slot) = (&xs[..n], &mut key[..n], &mut slot[..n]);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86_64; every access is an unaligned 4-lane
    // load or store within the first `n` elements of a slice of length `n`,
    // or the load of the 4 `i32`s of `lanes`.
    unsafe {
        use std::arch::x86_64::*;
        let ax = _mm_set1_ps(d.at[0]);
        let az = _mm_set1_ps(d.at[2]);
        let dy2 = _mm_set1_ps(dy * dy);
        let r2 = _mm_set1_ps(d.r2);
        let neg = _mm_set1_ps(-0.0);
        let inf = _mm_set1_ps(f32::INFINITY);
        let me = _mm_set1_epi32(d.me as i32);
        for q in 0..quads {
            let o = 4 * q;
            let dx = _mm_sub_ps(_mm_loadu_ps(xs.as_ptr().add(o)), ax);
            let d2 = _mm_add_ps(_mm_mul_ps(dx, dx), dy2);
            // Key: −(ω-depth of the surface point), the sign flipped as `-x` does.
            let z = _mm_xor_ps(_mm_add_ps(az, _mm_sqrt_ps(_mm_sub_ps(r2, d2))), neg);
            let inside = _mm_cmplt_ps(d2, r2);
            let z = _mm_or_ps(_mm_and_ps(inside, z), _mm_andnot_ps(inside, inf));
            let kp = key.as_mut_ptr().add(o);
            let sp = slot.as_mut_ptr().add(o) as *mut __m128i;
            let (k, sl) = (_mm_loadu_ps(kp), _mm_loadu_si128(sp));
            let mut wf = _mm_cmplt_ps(z, k);
            let tie = _mm_movemask_ps(_mm_and_ps(_mm_cmpeq_ps(z, k), inside)) as u32;
            if tie != 0 {
                let won = lower_id_lanes(tie, d.pid, &slot[o..o + 4], prims);
                let lanes = [0, 1, 2, 3].map(|l| -((won >> l & 1) as i32));
                wf = _mm_or_ps(wf, _mm_castsi128_ps(_mm_loadu_si128(lanes.as_ptr().cast())));
            }
            let wins = _mm_castps_si128(wf);
            _mm_storeu_ps(kp, _mm_or_ps(_mm_and_ps(wf, z), _mm_andnot_ps(wf, k)));
            _mm_storeu_si128(
                sp,
                _mm_or_si128(_mm_and_si128(wins, me), _mm_andnot_si128(wins, sl)),
            );
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for ((k, sl), &x) in key.iter_mut().zip(slot).zip(xs) {
        let dx = x - d.at[0];
        let d2 = dx * dx + dy * dy;
        let z = -(d.at[2] + (d.r2 - d2).sqrt());
        // The select drops the NaN of a sample outside the disc.
        let z = if d2 < d.r2 { z } else { f32::INFINITY };
        let wins = z < *k || z == *k && d2 < d.r2 && d.pid < prims[*sl as usize].id;
        *k = if wins { z } else { *k };
        *sl = if wins { d.me } else { *sl };
    }
}

/// [`depth_test`] on the 8 samples at `xs`, `key` and `slot` at once with
/// AVX2: the same operations lane for lane, so the same keys and slots.
/// Pointers, not slices: [`Band::test_small`] checks a disc's whole span
/// once instead of every window.
///
/// # Safety
/// The CPU has AVX2; 8 values are readable at `xs` and writable at `key`
/// and `slot`, which no other reference covers.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn depth_test8(
    d: Disc,
    dy: f32,
    xs: *const f32,
    key: *mut f32,
    slot: *mut u32,
    prims: &[Prim],
) {
    use std::arch::x86_64::*;
    let ax = _mm256_set1_ps(d.at[0]);
    let az = _mm256_set1_ps(d.at[2]);
    let dy2 = _mm256_set1_ps(dy * dy);
    let r2 = _mm256_set1_ps(d.r2);
    let neg = _mm256_set1_ps(-0.0);
    let inf = _mm256_set1_ps(f32::INFINITY);
    let me = _mm256_set1_epi32(d.me as i32);
    // SAFETY: 8 readable values at `xs` (the caller's promise).
    let dx = _mm256_sub_ps(unsafe { _mm256_loadu_ps(xs) }, ax);
    let d2 = _mm256_add_ps(_mm256_mul_ps(dx, dx), dy2);
    let z = _mm256_xor_ps(
        _mm256_add_ps(az, _mm256_sqrt_ps(_mm256_sub_ps(r2, d2))),
        neg,
    );
    let inside = _mm256_cmp_ps::<_CMP_LT_OQ>(d2, r2);
    let z = _mm256_blendv_ps(inf, z, inside);
    let (kp, sp) = (key, slot as *mut __m256i);
    // SAFETY: 8 values at `key` and at `slot` (the caller's promise).
    let (k, sl) = unsafe { (_mm256_loadu_ps(kp), _mm256_loadu_si256(sp)) };
    let mut wf = _mm256_cmp_ps::<_CMP_LT_OQ>(z, k);
    let tie = _mm256_movemask_ps(_mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(z, k), inside)) as u32;
    if tie != 0 {
        // SAFETY: 8 initialised values at `slot`, not written while this
        // borrow lives (the caller's promise).
        let slots = unsafe { std::slice::from_raw_parts(slot, 8) };
        let won = lower_id_lanes(tie, d.pid, slots, prims);
        let lanes: [i32; 8] = std::array::from_fn(|l| -((won >> l & 1) as i32));
        // SAFETY: `lanes` is 8 `i32`s, 32 bytes.
        let lanes = unsafe { _mm256_loadu_si256(lanes.as_ptr().cast()) };
        wf = _mm256_or_ps(wf, _mm256_castsi256_ps(lanes));
    }
    let wins = _mm256_castps_si256(wf);
    // And/or selects rather than blends: LLVM turns a blend-then-store of
    // the loaded value into a masked store, which cannot forward to the
    // next disc's load of the same window.
    // SAFETY: 8 writable values at `key` and at `slot` (the caller's promise).
    unsafe {
        _mm256_storeu_ps(
            kp,
            _mm256_or_ps(_mm256_and_ps(wf, z), _mm256_andnot_ps(wf, k)),
        );
        _mm256_storeu_si256(
            sp,
            _mm256_or_si256(_mm256_and_si256(wins, me), _mm256_andnot_si256(wins, sl)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi_math::SplitMix64;

    /// The scalar statement of the depth test's rule (docs/design.md §3 key, ties to
    /// the lower particle id), which the vector kernel must match bit for bit.
    fn depth_test_scalar(d: Disc, dy: f32, xs: &[f32], key: &mut [f32], id: &mut [u32]) {
        for ((k, i), &x) in key.iter_mut().zip(id).zip(xs) {
            let dx = x - d.at[0];
            let d2 = dx * dx + dy * dy;
            if d2 < d.r2 {
                let z = -(d.at[2] + (d.r2 - d2).sqrt());
                if z < *k || (z == *k && d.pid < *i) {
                    (*k, *i) = (z, d.pid);
                }
            }
        }
    }

    /// Random discs over a row of samples whose keys are partly those discs'
    /// own keys (exact ties), with winners' ids on both sides of the disc's
    /// (some above `i32::MAX`): the kernels keep the
    /// same key bits as the scalar rule, and their slots name the same ids.
    #[test]
    fn depth_test_kernel_is_the_scalar_rule() {
        let mut rng = SplitMix64::new(5);
        let n = 4 * 3;
        let xs: Vec<f32> = (0..n).map(|c| c as f32 * 0.25 - 1.5).collect();
        let (mut changed, mut ties) = (0, 0);
        let mut avx2_checked = false;
        for round in 0..2000 {
            let d = Disc {
                at: [rng.next_f32() - 0.5, 0.0, rng.next_f32() - 0.5],
                r2: rng.next_f32() * 2.0,
                pid: rng.next_u64() as u32 >> (round % 2),
                me: (n + round) as u32,
            };
            let dy = rng.next_f32() - 0.5;
            let key: Vec<f32> = (0..n)
                .map(|c| match rng.next_u64() % 4 {
                    0 => f32::INFINITY,
                    // The disc's own key there: a tie if inside.
                    1 => {
                        let dx = xs[c] - d.at[0];
                        -(d.at[2] + (d.r2 - (dx * dx + dy * dy)).sqrt())
                    }
                    _ => rng.next_f32() * 2.0 - 1.0,
                })
                .map(|k| if k.is_nan() { f32::INFINITY } else { k })
                .collect();
            let id: Vec<u32> = (0..n)
                .map(|_| {
                    d.pid
                        .wrapping_add(rng.next_u64() as u32 % 3)
                        .wrapping_sub(1)
                })
                .collect();
            // Sample `c`'s winner is in slot `c`, with id `id[c]`.
            let prims: Vec<Prim> = id
                .iter()
                .map(|&id| Prim {
                    c: [0.0; 3],
                    r: 0.0,
                    id,
                })
                .collect();
            let slot: Vec<u32> = (0..n as u32).collect();
            let (mut want_key, mut want_id) = (key.clone(), id.clone());
            depth_test_scalar(d, dy, &xs, &mut want_key, &mut want_id);
            // The 4-lane kernel on all samples; where the CPU has AVX2, the
            // 8-lane one on the first 8 and the 4-lane one on the rest.
            let mut results = Vec::new();
            let (mut k4, mut s4) = (key.clone(), slot.clone());
            depth_test(d, dy, n / 4, &xs, &mut k4, &mut s4, &prims);
            results.push(("sse", k4, s4));
            #[cfg(target_arch = "x86_64")]
            if Avx2::detect().is_some() {
                let (mut k8, mut s8) = (key.clone(), slot.clone());
                assert!(xs.len() >= 8 && k8.len() >= 8 && s8.len() >= 8);
                // SAFETY: the CPU has AVX2 (`detect`); 8 values at each
                // pointer (asserted), from distinct vectors.
                unsafe {
                    depth_test8(d, dy, xs.as_ptr(), k8.as_mut_ptr(), s8.as_mut_ptr(), &prims)
                };
                depth_test(d, dy, 1, &xs[8..], &mut k8[8..], &mut s8[8..], &prims);
                results.push(("avx2", k8, s8));
                avx2_checked = true;
            }
            for (name, got_key, got_slot) in results {
                for c in 0..n {
                    let at = format!("{name} round {round} col {c}");
                    assert_eq!(got_key[c].to_bits(), want_key[c].to_bits(), "{at}");
                    let took = got_slot[c] == d.me;
                    assert!(took || got_slot[c] == c as u32, "{at}: foreign slot");
                    if got_key[c] != f32::INFINITY {
                        let got_id = if took { d.pid } else { id[c] };
                        assert_eq!(got_id, want_id[c], "{at}");
                    }
                    changed += took as usize;
                    ties += (took && got_key[c] == key[c]) as usize;
                }
            }
        }
        assert!(
            changed > 1000 && ties > 100,
            "too few samples taken to mean anything: {changed}, ties {ties}"
        );
        // Say so when this CPU could not check the AVX2 kernel.
        if !avx2_checked {
            eprintln!("SKIPPED: no AVX2 on this CPU; the 8-lane depth test is unchecked here");
        }
    }
}
