//! Shading a view slice of an NDF imposter (docs/design.md §4): the `B²` bin radiances
//! are computed once per view and frame, then every pixel is the dot product
//! of its NDF with them, `I(p) = Σ_b NDF[p][b]·L(n_b) + (1 − coverage)·bg`.
//! The slice is read once, contiguously, so this is memory-bandwidth bound.

use half::f16;
use half::slice::HalfFloatSliceExt;
use ndfi_math::cpu::{prefetch, Avx2F16c};
use ndfi_math::{Image, NormalBins, Vec3};
use rayon::prelude::*;

use crate::{radiance, Brdf, Lighting};

/// `L(n_b)` of every bin of one view, channel-separated so the per-pixel dot
/// product runs over contiguous arrays. Each has `B²` entries in bin order.
#[derive(Clone, Debug, PartialEq)]
pub struct BinRadiance {
    pub r: Vec<f32>,
    pub g: Vec<f32>,
    pub b: Vec<f32>,
}

impl BinRadiance {
    pub fn len(&self) -> usize {
        self.r.len()
    }
    pub fn is_empty(&self) -> bool {
        self.r.is_empty()
    }
}

/// The radiance of every bin's representative normal for the baked view with
/// basis `frame = [right, up', ω]` (world vectors): `n_b` is lifted to world
/// as `right·x + up'·y + ω·z`, seen from `v = ω`, lit by `lighting` (world
/// space lights and environment) with surface tint `tint`. Exactly the
/// [`radiance`] the ground truth evaluates per sample.
pub fn bin_radiance(
    bins: &NormalBins,
    frame: [Vec3; 3],
    brdf: &dyn Brdf,
    lighting: &Lighting,
    tint: [f32; 3],
) -> BinRadiance {
    let [out] = bin_tables(bins, frame, |n, v| [radiance(brdf, lighting, n, v, tint)]);
    out
}

/// The two parts of every bin's radiance ([`crate::radiance_parts`]) for
/// the view basis `frame`, as [`bin_radiance`] lifts the bins: `diffuse`
/// per unit albedo, `specular` untinted.
pub fn bin_radiance_parts(
    bins: &NormalBins,
    frame: [Vec3; 3],
    brdf: &dyn Brdf,
    lighting: &Lighting,
) -> (BinRadiance, BinRadiance) {
    let [d, s] = bin_tables(bins, frame, |n, v| {
        let p = crate::radiance_parts(brdf, lighting, n, v);
        [p.diffuse, p.specular]
    });
    (d, s)
}

/// The four parts of every bin's radiance by what a tint and occlusion
/// multiply ([`crate::occlusion_parts`], docs/design.md §4.10), lifted as
/// [`bin_radiance`] does: `[direct diffuse, direct specular, ambient
/// diffuse, ambient specular]`, the diffuse ones per unit albedo.
pub fn bin_occlusion_parts(
    bins: &NormalBins,
    frame: [Vec3; 3],
    brdf: &dyn Brdf,
    lighting: &Lighting,
) -> [BinRadiance; 4] {
    bin_tables(bins, frame, |n, v| {
        let (d, a) = crate::occlusion_parts(brdf, lighting, n, v);
        [d.diffuse, d.specular, a.diffuse, a.specular]
    })
}

/// `K` per-bin tables of `f(n_b, ω)` over every bin's representative
/// normal lifted to world by `frame = [right, up', ω]`.
fn bin_tables<const K: usize>(
    bins: &NormalBins,
    frame: [Vec3; 3],
    mut f: impl FnMut(Vec3, Vec3) -> [[f32; 3]; K],
) -> [BinRadiance; K] {
    let [right, up, omega] = frame;
    let n = bins.len();
    let mut out: [BinRadiance; K] = std::array::from_fn(|_| BinRadiance {
        r: Vec::with_capacity(n),
        g: Vec::with_capacity(n),
        b: Vec::with_capacity(n),
    });
    for nb in bins.representatives() {
        let world = (right * nb.x + up * nb.y + omega * nb.z).normalize();
        for (t, v) in out.iter_mut().zip(f(world, omega)) {
            t.r.push(v[0]);
            t.g.push(v[1]);
            t.b.push(v[2]);
        }
    }
    out
}

/// One linear channel of a pixel's shading: its sums (`width` values a
/// bin, value-major: `[h, w, width, B²]`, or the counts with `width` 1)
/// and the per-bin radiance they weigh, one table per block
/// ([`shade_terms_blocks_into`]). A `width` 1 term weighs all three
/// colours by its one sum, a `width` 3 term colour `c` by sum `c`.
#[derive(Clone, Copy, Debug)]
pub struct ShadeTerm<'a> {
    pub sums: &'a [f32],
    pub width: usize,
    pub rads: &'a [BinRadiance],
}

/// Shades a slice as the sum of its channels' terms (docs/design.md §3.9,
/// §4.10), in `block × block` pixel blocks with their own radiances:
/// `RGB_c(p) = Σ_t Σ_b S_t[p][c or 0][b]·R_t,c[b] + (1 − cov)·bg_c`, with
/// `cov` the sum of the `[h, w, B²]` `counts`; alpha as every kernel. Terms
/// are added in order, each bin into the partial sum [`dot2`] gives it, so
/// the image is the same bits for any thread count, and identical inputs
/// give identical pixels.
///
/// # Panics
/// If a length does not match, a width is not 1 or 3, or `block` is 0.
pub fn shade_terms_blocks_into(
    counts: &[f32],
    terms: &[ShadeTerm],
    w: usize,
    h: usize,
    block: usize,
    background: [f32; 4],
    out: &mut [[f32; 4]],
) {
    assert!(!terms.is_empty(), "at least one term");
    let across = blocks_across(w, h, block, terms[0].rads.len());
    let b2 = terms[0].rads[0].len();
    assert_eq!(counts.len(), w * h * b2, "counts are not [h, w, B²]");
    for t in terms {
        assert!(t.width == 1 || t.width == 3, "a term is 1 or 3 wide");
        assert_eq!(t.sums.len(), t.width * counts.len(), "term sums size");
        assert_eq!(t.rads.len(), terms[0].rads.len(), "one radiance a block");
    }
    assert_eq!(out.len(), w * h, "output is not w·h");
    if w == 0 || h == 0 {
        return;
    }
    let whole = b2 / LANES * LANES;
    out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
        for (x, px) in row.iter_mut().enumerate() {
            let p = y * w + x;
            let blk = y / block * across + x / block;
            let n = &counts[p * b2..(p + 1) * b2];
            if n.iter().all(|&v| v == 0.0) {
                // Nothing sampled here, so every sum is zero too (a channel
                // only sums what a bin's samples carry).
                *px = composite([0.0; 4], background);
                continue;
            }
            let mut acc = [[0.0f32; LANES]; 3];
            // Term by term, colour by colour: contiguous runs of `B²` that
            // vectorise, in one fixed order.
            for t in terms {
                let r = &t.rads[blk];
                let sums = &t.sums[p * t.width * b2..(p + 1) * t.width * b2];
                for (c, (a, rad)) in acc.iter_mut().zip([&r.r, &r.g, &r.b]).enumerate() {
                    let s = &sums[if t.width == 3 { c * b2 } else { 0 }..][..b2];
                    let (s8, rad8) = (
                        s[..whole].chunks_exact(LANES),
                        rad[..whole].chunks_exact(LANES),
                    );
                    for (s, r) in s8.zip(rad8) {
                        for k in 0..LANES {
                            a[k] += s[k] * r[k];
                        }
                    }
                    for (s, r) in s[whole..].iter().zip(&rad[whole..b2]) {
                        a[0] += s * r;
                    }
                }
            }
            let cov: f32 = n.iter().sum();
            *px = composite([tree(acc[0]), tree(acc[1]), tree(acc[2]), cov], background);
        }
    });
}

/// Blocks per row of a `w × h` image cut into `block × block` blocks,
/// checking that `rads` radiances are one per block.
fn blocks_across(w: usize, h: usize, block: usize, rads: usize) -> usize {
    assert!(block > 0, "blocks of at least one pixel");
    let across = w.div_ceil(block);
    assert_eq!(rads, across * h.div_ceil(block), "one radiance per block");
    across
}

/// Shades a coloured `[h, w, B²]` slice with its `[h, w, 3, B²]` colour
/// sums (premultiplied linear albedo per bin, channel-major in a pixel), in
/// `block × block` pixel blocks with their own `(diffuse, specular)` bin
/// radiances (as [`shade_blocks_into`]):
/// `RGB = Σ_b C_c[b]·D_c[b] + NDF[b]·S_c[b] + (1 − c)·bg`, alpha as uncoloured.
/// Sums are f32 in bin order, so the image is bit-identical for any thread
/// count.
///
/// # Panics
/// If a length does not match or `block` is 0.
#[allow(clippy::too_many_arguments)]
pub fn shade_colored_blocks_into(
    ndf: &[f32],
    color: &[f32],
    w: usize,
    h: usize,
    block: usize,
    rads: &[(BinRadiance, BinRadiance)],
    background: [f32; 4],
    out: &mut [[f32; 4]],
) {
    let across = blocks_across(w, h, block, rads.len());
    let b2 = rads[0].0.len();
    assert_eq!(ndf.len(), w * h * b2, "slice is not [h, w, B²]");
    assert_eq!(color.len(), 3 * ndf.len(), "colour is not [h, w, 3, B²]");
    assert_eq!(out.len(), w * h, "output is not w·h");
    if w == 0 || h == 0 {
        return;
    }
    out.par_chunks_mut(w)
        .zip(ndf.par_chunks(w * b2))
        .zip(color.par_chunks(3 * w * b2))
        .enumerate()
        .for_each(|(y, ((row, counts), colors))| {
            let rads = &rads[y / block * across..][..across];
            for (x, px) in row.iter_mut().enumerate() {
                let (d, s) = &rads[x / block];
                let n = &counts[x * b2..(x + 1) * b2];
                let c = &colors[3 * x * b2..3 * (x + 1) * b2];
                let (cr, rest) = c.split_at(b2);
                let (cg, cb) = rest.split_at(b2);
                let cov: f32 = n.iter().sum();
                let channel = |alb: &[f32], dc: &[f32], sc: &[f32]| dot2(alb, dc, n, sc);
                let open = 1.0 - cov;
                *px = [
                    channel(cr, &d.r, &s.r) + open * background[0],
                    channel(cg, &d.g, &s.g) + open * background[1],
                    channel(cb, &d.b, &s.b) + open * background[2],
                    cov + open * background[3],
                ];
            }
        });
}

/// `Σ a·d + n·s` over four equal-length arrays, in [`LANES`] interleaved
/// partial sums (so it vectorises without reassociation) and a fixed tree:
/// the same bits on any CPU and thread count.
#[inline]
fn dot2(a: &[f32], d: &[f32], n: &[f32], s: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let whole = a.len() / LANES * LANES;
    for i in (0..whole).step_by(LANES) {
        for k in 0..LANES {
            acc[k] += a[i + k] * d[i + k] + n[i + k] * s[i + k];
        }
    }
    for i in whole..a.len() {
        acc[0] += a[i] * d[i] + n[i] * s[i];
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

/// Shades a `[w, w, B²]` slice (row 0 at the top) into a `w×w` image. RGB is
/// `Σ_b NDF·L(n_b) + (1 − c)·bg.rgb` and alpha `c + (1 − c)·bg.a`, with `c`
/// the coverage `Σ_b NDF`, as `ndfi_raycast::render` composites. Sums are f32
/// in a fixed order (8 interleaved partial sums, then a fixed tree), so the
/// image is bit-identical for any thread count.
///
/// Panics if `ndf.len() != w²·B²` (a programming error: slices come from a
/// validated imposter).
pub fn shade_slice(ndf: &[f32], w: usize, rad: &BinRadiance, background: [f32; 4]) -> Image {
    let mut img = Image::new(w as u32, w as u32, [0.0; 4]);
    shade_slice_into(ndf, w, rad, background, &mut img.pixels);
    img
}

/// [`shade_slice`] into a caller's `w²` pixels (no allocation per frame).
pub fn shade_slice_into(
    ndf: &[f32],
    w: usize,
    rad: &BinRadiance,
    background: [f32; 4],
    out: &mut [[f32; 4]],
) {
    shade_rows(ndf, w, rad, background, out);
}

/// Shades a `[h, w, B²]` slice cut into `block × block` pixel blocks, each
/// with its own bin radiances (`rads`, row-major over the blocks; one
/// block covering the whole slice is [`shade_slice_into`] of a rectangle):
/// the same per-pixel dot product, so a pixel's value depends only on its
/// bins and its block's radiances.
///
/// # Panics
/// If a length does not match or `block` is 0.
pub fn shade_blocks_into(
    ndf: &[f32],
    w: usize,
    h: usize,
    block: usize,
    rads: &[BinRadiance],
    background: [f32; 4],
    out: &mut [[f32; 4]],
) {
    let across = blocks_across(w, h, block, rads.len());
    let b2 = rads[0].len();
    assert!(
        rads.iter().all(|r| r.len() == b2),
        "every block has B² bins"
    );
    assert_eq!(ndf.len(), w * h * b2, "slice is not [h, w, B²]");
    assert_eq!(out.len(), w * h, "output is not w·h");
    if w == 0 || h == 0 {
        return;
    }
    if b2 == 0 {
        out.fill(background);
        return;
    }
    out.par_chunks_mut(w)
        .zip(ndf.par_chunks(w * b2))
        .enumerate()
        .for_each(|(y, (row, src))| {
            let rads = &rads[y / block * across..][..across];
            for ((pixels, bins), rad) in row.chunks_mut(block).zip(src.chunks(block * b2)).zip(rads)
            {
                shade_row(pixels, bins, pixels.len(), rad, background, &mut []);
            }
        });
}

/// [`shade_slice_into`] for a half-precision slice, read in place: bins are
/// widened to f32 eight at a time in registers (F16C), or a few pixels at a
/// time into a small buffer that stays in L1 without it, so the slice costs
/// half the memory traffic of f32. f16 → f32 is exact, so the image is
/// bit-identical to converting the whole slice first and shading that.
pub fn shade_slice_f16_into(
    ndf: &[f16],
    w: usize,
    rad: &BinRadiance,
    background: [f32; 4],
    out: &mut [[f32; 4]],
) {
    shade_rows(ndf, w, rad, background, out);
}

/// A storage type of NDF bins.
trait Bin: Copy + Sync {
    /// Bins widened per batch (a multiple of `B²` is used); `None`: read as is.
    const BATCH: Option<usize>;
    /// `src` as f32: itself, or converted into `buf[..src.len()]`.
    fn widen<'a>(src: &'a [Self], buf: &'a mut [f32]) -> &'a [f32];
    /// [`dot4`] of one pixel's bins read as they are stored, for the AVX2
    /// build: F16C widens eight bins in a register, with no buffer round trip.
    #[cfg(target_arch = "x86_64")]
    fn dot4_avx2(cpu: Avx2F16c, h: &[Self], rad: &BinRadiance) -> [f32; 4];
}

impl Bin for f32 {
    const BATCH: Option<usize> = None;
    fn widen<'a>(src: &'a [f32], _: &'a mut [f32]) -> &'a [f32] {
        src
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn dot4_avx2(_: Avx2F16c, h: &[f32], rad: &BinRadiance) -> [f32; 4] {
        dot4(h, rad)
    }
}

impl Bin for f16 {
    // 16 KiB of f32: stays in L1 between the conversion and the dot products.
    const BATCH: Option<usize> = Some(4096);
    fn widen<'a>(src: &'a [f16], buf: &'a mut [f32]) -> &'a [f32] {
        let dst = &mut buf[..src.len()];
        src.convert_to_f32_slice(dst);
        dst
    }
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn dot4_avx2(_: Avx2F16c, h: &[f16], rad: &BinRadiance) -> [f32; 4] {
        use std::arch::x86_64::{_mm256_cvtph_ps, _mm256_storeu_ps, _mm_loadu_si128};
        let bits: &[u16] = h.reinterpret_cast();
        let lanes = |i: usize| {
            let eight: &[u16; LANES] = bits[i..i + LANES].try_into().unwrap();
            let mut out = [0.0f32; LANES];
            // SAFETY: `eight` is 16 readable bytes, `out` 32 writable ones
            // (both intrinsics take unaligned pointers); the `Avx2F16c`
            // token proves the CPU has F16C and AVX.
            unsafe {
                _mm256_storeu_ps(
                    out.as_mut_ptr(),
                    _mm256_cvtph_ps(_mm_loadu_si128(eight.as_ptr().cast())),
                )
            };
            out
        };
        dot4_by(h.len(), lanes, |i| h[i].to_f32(), rad)
    }
}

fn shade_rows<T: Bin>(
    ndf: &[T],
    w: usize,
    rad: &BinRadiance,
    background: [f32; 4],
    out: &mut [[f32; 4]],
) {
    let b2 = rad.len();
    assert_eq!(ndf.len(), w * w * b2, "slice is not [w, w, B²]");
    assert_eq!(out.len(), w * w, "output is not w²");
    if w == 0 || b2 == 0 {
        out.fill(background);
        return;
    }
    // Pixels per widened batch (at least one), and the batch buffer's length.
    let (per, buf_len) = match T::BATCH {
        None => (w, 0),
        Some(n) => {
            let per = (n / b2).clamp(1, w);
            (per, per * b2)
        }
    };
    out.par_chunks_mut(w)
        .zip(ndf.par_chunks(w * b2))
        .for_each_init(
            || vec![0.0f32; buf_len],
            |buf, (row, src)| shade_row(row, src, per, rad, background, buf),
        );
}

/// One output row, through an AVX2 build of the same code where the CPU has
/// it (with SSE2 alone the kernel is bound by instruction count before
/// bandwidth). Rust never fuses `a * b + c`, so both builds do the same IEEE
/// operations in the same order and give the same bits.
fn shade_row<T: Bin>(
    row: &mut [[f32; 4]],
    src: &[T],
    per: usize,
    rad: &BinRadiance,
    background: [f32; 4],
    buf: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    if let Some(cpu) = Avx2F16c::detect() {
        // SAFETY: the token exists only where the CPU has AVX2 and F16C.
        return unsafe { shade_row_avx2(cpu, row, src, per, rad, background, buf) };
    }
    shade_row_portable::<T>(None, row, src, per, rad, background, buf)
}

/// [`shade_row_portable`] compiled with AVX2 and F16C enabled.
///
/// # Safety
/// Only callable with `cpu`, which proves the CPU has both; the token makes
/// a wrong call impossible to write without `unsafe` elsewhere.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,f16c")]
unsafe fn shade_row_avx2<T: Bin>(
    cpu: Avx2F16c,
    row: &mut [[f32; 4]],
    src: &[T],
    per: usize,
    rad: &BinRadiance,
    background: [f32; 4],
    buf: &mut [f32],
) {
    shade_row_portable::<T>(Some(cpu), row, src, per, rad, background, buf)
}

/// Pixels in batches of `per` (bins widened into `buf` if `T` needs it);
/// with `cpu`, through the F16C/AVX2 per-pixel kernel (inlined into
/// [`shade_row_avx2`], where the `Some` is a constant).
#[inline(always)]
fn shade_row_portable<T: Bin>(
    cpu: Option<Avx2F16c>,
    row: &mut [[f32; 4]],
    src: &[T],
    per: usize,
    rad: &BinRadiance,
    background: [f32; 4],
    buf: &mut [f32],
) {
    let b2 = rad.len();
    let stored = src.as_ptr().cast::<u8>();
    let pixel_bytes = std::mem::size_of_val(&src[..b2]);
    let mut at = 0;
    for (pixels, bins) in row.chunks_mut(per).zip(src.chunks(per * b2)) {
        let shade = |px: &mut [f32; 4], dot: [f32; 4]| *px = composite(dot, background);
        #[cfg(target_arch = "x86_64")]
        if let Some(cpu) = cpu {
            for (px, hist) in pixels.iter_mut().zip(bins.chunks_exact(b2)) {
                prefetch_ahead(stored, at, at + pixel_bytes);
                at += pixel_bytes;
                shade(px, T::dot4_avx2(cpu, hist, rad));
            }
            continue;
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = cpu;
        let bins = T::widen(bins, buf);
        for (px, hist) in pixels.iter_mut().zip(bins.chunks_exact(b2)) {
            prefetch_ahead(stored, at, at + pixel_bytes);
            at += pixel_bytes;
            shade(px, dot4(hist, rad));
        }
    }
}

/// How far ahead of the pixel being shaded its slice is requested from
/// memory. The hardware prefetcher alone left the kernel at under half the
/// probe's bandwidth: `ndfi bench shade`, 512² B 8 f32, 48 → 99 fps on the
/// shared 2-core box (4 KiB and 16 KiB within noise, 64 KiB worse).
const PREFETCH_AHEAD: usize = 4096;

/// Prefetches the cache lines of bytes `from..to` of the row at `stored`,
/// [`PREFETCH_AHEAD`] further on (past the row's end too: a prefetch never
/// faults and `wrapping_add` keeps the address arithmetic defined).
#[inline(always)]
fn prefetch_ahead(stored: *const u8, from: usize, to: usize) {
    let mut at = from;
    while at < to {
        prefetch(stored.wrapping_add(at + PREFETCH_AHEAD));
        at += 64;
    }
}

const LANES: usize = 8;

/// `(Σ h·r, Σ h·g, Σ h·b, Σ h)` with `LANES` interleaved partial sums per
/// channel, so the compiler keeps them in vector registers without
/// reassociating anything; then a fixed reduction tree.
#[inline(always)]
fn dot4(h: &[f32], rad: &BinRadiance) -> [f32; 4] {
    let lanes = |i: usize| -> [f32; LANES] { h[i..i + LANES].try_into().unwrap() };
    dot4_by(h.len(), lanes, |i| h[i], rad)
}

/// [`dot4`] of `n` bins read through `lanes(i)` (bins `i..i + LANES`) and
/// `one(i)`, so every storage type runs the same sums in the same order.
#[inline(always)]
fn dot4_by(
    n: usize,
    lanes: impl Fn(usize) -> [f32; LANES],
    one: impl Fn(usize) -> f32,
    rad: &BinRadiance,
) -> [f32; 4] {
    let mut ar = [0.0f32; LANES];
    let mut ag = [0.0f32; LANES];
    let mut ab = [0.0f32; LANES];
    let mut ac = [0.0f32; LANES];
    let full = n / LANES * LANES;
    let (r, g, b) = (&rad.r[..n], &rad.g[..n], &rad.b[..n]);
    let mut i = 0;
    while i < full {
        let hh = lanes(i);
        let rr: &[f32; LANES] = r[i..i + LANES].try_into().unwrap();
        let gg: &[f32; LANES] = g[i..i + LANES].try_into().unwrap();
        let bb: &[f32; LANES] = b[i..i + LANES].try_into().unwrap();
        for k in 0..LANES {
            ar[k] += hh[k] * rr[k];
            ag[k] += hh[k] * gg[k];
            ab[k] += hh[k] * bb[k];
            ac[k] += hh[k];
        }
        i += LANES;
    }
    for k in 0..n - full {
        let hh = one(full + k);
        ar[k] += hh * r[full + k];
        ag[k] += hh * g[full + k];
        ab[k] += hh * b[full + k];
        ac[k] += hh;
    }
    [tree(ar), tree(ag), tree(ab), tree(ac)]
}

/// The fixed reduction of [`LANES`] partial sums.
#[inline(always)]
fn tree(a: [f32; LANES]) -> f32 {
    ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]))
}

/// [`dot4`] of a histogram given by its non-zero bins, in ascending bin
/// order: bin `b` goes to partial sum `b mod LANES`, as in the dense loop
/// (its remainder bins too, since the whole part is a multiple of
/// [`LANES`]), and a zero bin adds nothing there (`x + 0·r = x` for finite
/// radiance), so the result is the dense one bit for bit at the cost of the
/// bins present.
#[derive(Clone, Copy, Debug, Default)]
pub struct SparseDot {
    ar: [f32; LANES],
    ag: [f32; LANES],
    ab: [f32; LANES],
    ac: [f32; LANES],
}

impl SparseDot {
    pub fn new() -> SparseDot {
        SparseDot::default()
    }
    /// Adds bin `bin` holding `h` (bins must come in ascending order).
    #[inline(always)]
    pub fn add(&mut self, bin: usize, h: f32, rad: &BinRadiance) {
        let k = bin % LANES;
        self.ar[k] += h * rad.r[bin];
        self.ag[k] += h * rad.g[bin];
        self.ab[k] += h * rad.b[bin];
        self.ac[k] += h;
    }
    /// The pixel as the dense kernel composites it over `background`.
    #[inline]
    pub fn shade(self, background: [f32; 4]) -> [f32; 4] {
        composite(
            [tree(self.ar), tree(self.ag), tree(self.ab), tree(self.ac)],
            background,
        )
    }
}

/// [`shade_colored_blocks_into`]'s pixel from its non-empty bins in
/// ascending order: each bin's `C_c·D_c + NDF·S_c` goes to the partial sum
/// [`dot2`] gives it and the coverage is summed in bin order, so a bin with
/// nothing adds exactly nothing and the result is the dense one bit for bit.
#[derive(Clone, Copy, Debug)]
pub struct SparseColorDot {
    acc: [[f32; LANES]; 3],
    cov: f32,
    /// Bins before the remainder that `dot2` adds to its first sum.
    whole: usize,
}

impl SparseColorDot {
    pub fn new(b2: usize) -> SparseColorDot {
        SparseColorDot {
            acc: [[0.0; LANES]; 3],
            cov: 0.0,
            whole: b2 / LANES * LANES,
        }
    }
    /// Adds bin `bin` with NDF `n` and colour sums `c` (linear RGB), shaded
    /// by the per-bin diffuse `d` and specular `s` radiances.
    #[inline(always)]
    pub fn add(&mut self, bin: usize, n: f32, c: [f32; 3], d: &BinRadiance, s: &BinRadiance) {
        let k = if bin < self.whole { bin % LANES } else { 0 };
        self.acc[0][k] += c[0] * d.r[bin] + n * s.r[bin];
        self.acc[1][k] += c[1] * d.g[bin] + n * s.g[bin];
        self.acc[2][k] += c[2] * d.b[bin] + n * s.b[bin];
        self.cov += n;
    }
    /// The pixel over `background`, as the dense coloured kernel gives it.
    #[inline]
    pub fn shade(self, background: [f32; 4]) -> [f32; 4] {
        let t = |a: [f32; LANES]| ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
        let open = 1.0 - self.cov;
        [
            t(self.acc[0]) + open * background[0],
            t(self.acc[1]) + open * background[1],
            t(self.acc[2]) + open * background[2],
            self.cov + open * background[3],
        ]
    }
}

/// `(r, g, b, coverage)` over the background, as every shading kernel
/// composites a pixel.
#[inline(always)]
fn composite([r, g, b, c]: [f32; 4], background: [f32; 4]) -> [f32; 4] {
    let open = 1.0 - c;
    [
        r + open * background[0],
        g + open * background[1],
        b + open * background[2],
        c + open * background[3],
    ]
}

/// [`shade_slice_into`] of a `[w, w]` view whose pixels are computed by
/// `pixel(scratch, x, y)` (a [`SparseDot`], say), rows in parallel with one
/// `init()` scratch per thread.
pub fn shade_pixels_from<S>(
    w: usize,
    out: &mut [[f32; 4]],
    init: impl Fn() -> S + Sync + Send,
    pixel: impl Fn(&mut S, usize, usize) -> [f32; 4] + Sync + Send,
) {
    assert_eq!(out.len(), w * w, "output is not w²");
    if w == 0 {
        return;
    }
    out.par_chunks_mut(w)
        .enumerate()
        .for_each_init(init, |scratch, (y, row)| {
            for (x, px) in row.iter_mut().enumerate() {
                *px = pixel(scratch, x, y);
            }
        });
}

/// The shaded value of one dense pixel histogram `h` (`B²`), bit-identical
/// to what the slice kernels give it.
pub fn shade_pixel(h: &[f32], rad: &BinRadiance, background: [f32; 4]) -> [f32; 4] {
    composite(dot4(h, rad), background)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The terms kernel is `Σ_t Σ_b S_t·R_t` per colour (an f64 reference),
    /// a width-1 term weighs every colour by its one sum, and blocks take
    /// their own tables.
    #[test]
    fn channel_terms_match_an_f64_reference_per_block() {
        for b2 in [1usize, 9, 64, 81] {
            let (w, h, block) = (5usize, 3usize, 2usize);
            let blocks = w.div_ceil(block) * h.div_ceil(block);
            let val = |i: usize, k: usize| ((i * 7 + k * 3) % 11) as f32 / 10.0;
            let counts: Vec<f32> = (0..w * h * b2).map(|i| val(i, 1) * 0.1).collect();
            // Sums only where a bin has samples, as every channel has.
            let three: Vec<f32> = (0..3 * w * h * b2)
                .map(|i| val(i, 2) * (counts[i / (3 * b2) * b2 + i % b2] > 0.0) as u8 as f32)
                .collect();
            let table = |seed: usize| -> Vec<BinRadiance> {
                (0..blocks)
                    .map(|k| BinRadiance {
                        r: (0..b2).map(|i| val(i + k, seed)).collect(),
                        g: (0..b2).map(|i| val(i + 2 * k, seed + 1)).collect(),
                        b: (0..b2).map(|i| val(i + 3 * k, seed + 2)).collect(),
                    })
                    .collect()
            };
            let (ra, rb) = (table(4), table(9));
            let terms = [
                ShadeTerm {
                    sums: &counts,
                    width: 1,
                    rads: &ra,
                },
                ShadeTerm {
                    sums: &three,
                    width: 3,
                    rads: &rb,
                },
            ];
            let bg = [0.2, 0.3, 0.4, 1.0];
            let mut out = vec![[0.0f32; 4]; w * h];
            shade_terms_blocks_into(&counts, &terms, w, h, block, bg, &mut out);
            for (p, px) in out.iter().enumerate() {
                let blk = (p / w) / block * w.div_ceil(block) + (p % w) / block;
                let cov: f64 = counts[p * b2..(p + 1) * b2].iter().map(|&v| v as f64).sum();
                for c in 0..3 {
                    let ch = |r: &BinRadiance| [&r.r, &r.g, &r.b][c][..].to_vec();
                    let (a, b) = (ch(&ra[blk]), ch(&rb[blk]));
                    let want: f64 = (0..b2)
                        .map(|i| {
                            counts[p * b2 + i] as f64 * a[i] as f64
                                + three[(3 * p + c) * b2 + i] as f64 * b[i] as f64
                        })
                        .sum::<f64>()
                        + (1.0 - cov) * bg[c] as f64;
                    assert!((px[c] as f64 - want).abs() <= 1e-5 * want.abs().max(1.0));
                }
                assert!((px[3] as f64 - 1.0).abs() < 1e-6, "opaque background");
            }
        }
    }

    #[test]
    fn dot_matches_f64_reference_for_odd_bin_counts() {
        for b2 in [1usize, 9, 64, 81, 256] {
            let h: Vec<f32> = (0..b2).map(|i| ((i * 7 % 13) as f32) / 100.0).collect();
            let rad = BinRadiance {
                r: (0..b2).map(|i| i as f32 * 0.5).collect(),
                g: vec![1.0; b2],
                b: (0..b2).map(|i| (i % 3) as f32).collect(),
            };
            let got = dot4(&h, &rad);
            let want = [&rad.r, &rad.g, &rad.b].map(|ch| {
                h.iter()
                    .zip(ch.iter())
                    .map(|(a, b)| *a as f64 * *b as f64)
                    .sum::<f64>()
            });
            for c in 0..3 {
                assert!((got[c] as f64 - want[c]).abs() <= 1e-5 * want[c].max(1.0));
            }
            assert!((got[3] as f64 - want[1]).abs() <= 1e-5 * want[1].max(1.0));
        }
    }

    #[test]
    fn uncovered_pixels_show_the_background() {
        let rad = BinRadiance {
            r: vec![2.0; 4],
            g: vec![0.0; 4],
            b: vec![0.0; 4],
        };
        // 2×2 pixels of 4 bins: empty, half covered in bin 1, full in bin 3, quarter.
        let ndf = [
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.5, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.25, 0.0, 0.0, 0.0],
        ]
        .concat();
        let bg = [0.0, 0.0, 1.0, 0.5];
        let img = shade_slice(&ndf, 2, &rad, bg);
        assert_eq!(img.get(0, 0), bg);
        assert_eq!(img.get(1, 0), [1.0, 0.0, 0.5, 0.75]);
        assert_eq!(img.get(0, 1), [2.0, 0.0, 0.0, 1.0]);
        assert_eq!(img.get(1, 1), [0.5, 0.0, 0.75, 0.625]);
    }

    /// Bins that exercise f16's range: subnormals, exact halves, rounding.
    fn f16_slice(w: usize, b2: usize) -> Vec<f16> {
        (0..w * w * b2)
            .map(|i| f16::from_f32(((i * 37 % 101) as f32 / 101.0).powi(3) / b2 as f32))
            .collect()
    }

    #[test]
    fn f16_slices_shade_bit_identically_to_their_f32_conversion() {
        // 64 and 256 bins (one and several pixels per batch), 81 and 4225 (a
        // ragged lane tail; more bins than one batch holds).
        for (w, b2) in [(5usize, 64usize), (7, 81), (3, 256), (2, 4225)] {
            let ndf = f16_slice(w, b2);
            let wide: Vec<f32> = ndf.iter().map(|h| h.to_f32()).collect();
            let rad = BinRadiance {
                r: (0..b2).map(|i| 0.1 + (i % 7) as f32 * 0.3).collect(),
                g: (0..b2).map(|i| (i % 5) as f32 * 0.7).collect(),
                b: vec![0.4; b2],
            };
            let bg = [0.1, 0.2, 0.3, 0.5];
            let want = shade_slice(&wide, w, &rad, bg);
            let mut got = vec![[f32::NAN; 4]; w * w];
            shade_slice_f16_into(&ndf, w, &rad, bg, &mut got);
            let bits =
                |p: &[[f32; 4]]| -> Vec<u32> { p.iter().flatten().map(|v| v.to_bits()).collect() };
            assert_eq!(bits(&got), bits(&want.pixels), "w {w}, B² {b2}");
        }
    }

    #[test]
    fn slices_shade_bit_identically_on_one_and_two_threads() {
        let (w, b2) = (33usize, 64usize);
        let ndf = f16_slice(w, b2);
        let wide: Vec<f32> = ndf.iter().map(|h| h.to_f32()).collect();
        let rad = BinRadiance {
            r: (0..b2).map(|i| (i % 9) as f32 * 0.21).collect(),
            g: vec![1.0; b2],
            b: (0..b2).map(|i| 1.0 / (1 + i) as f32).collect(),
        };
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut half = vec![[0.0; 4]; w * w];
                shade_slice_f16_into(&ndf, w, &rad, [0.0; 4], &mut half);
                (shade_slice(&wide, w, &rad, [0.0; 4]).pixels, half)
            })
        };
        let bits =
            |p: &[[f32; 4]]| -> Vec<u32> { p.iter().flatten().map(|v| v.to_bits()).collect() };
        let (a, b) = (run(1), run(2));
        assert_eq!(bits(&a.0), bits(&b.0));
        assert_eq!(bits(&a.1), bits(&b.1));
    }

    #[test]
    fn the_dispatched_row_kernel_equals_the_portable_one_bit_for_bit() {
        // On an AVX2 + F16C machine `shade_row` takes the AVX2 build; either
        // way it must give the portable build's bits (ragged tail: 81 bins).
        for (w, b2) in [(9usize, 64usize), (6, 81), (4, 256)] {
            let half = f16_slice(w, b2);
            let wide: Vec<f32> = half.iter().map(|h| h.to_f32()).collect();
            let rad = BinRadiance {
                r: (0..b2).map(|i| 0.3 + (i % 11) as f32 * 0.17).collect(),
                g: (0..b2).map(|i| (i % 4) as f32).collect(),
                b: vec![0.9; b2],
            };
            let bg = [0.25, 0.5, 0.75, 0.5];
            let bits =
                |p: &[[f32; 4]]| -> Vec<u32> { p.iter().flatten().map(|v| v.to_bits()).collect() };
            let mut buf = vec![0.0; w * b2];
            let mut a = vec![[0.0; 4]; w];
            let mut b = vec![[0.0; 4]; w];
            for y in 0..w {
                let rows = y * w * b2..(y + 1) * w * b2;
                shade_row(&mut a, &wide[rows.clone()], w, &rad, bg, &mut buf);
                shade_row_portable::<f32>(None, &mut b, &wide[rows.clone()], w, &rad, bg, &mut buf);
                assert_eq!(bits(&a), bits(&b), "f32 w {w} B² {b2} row {y}");
                shade_row(&mut a, &half[rows.clone()], 3, &rad, bg, &mut buf);
                shade_row_portable::<f16>(None, &mut b, &half[rows], 3, &rad, bg, &mut buf);
                assert_eq!(bits(&a), bits(&b), "f16 w {w} B² {b2} row {y}");
            }
        }
    }
}
