//! The mip rule (docs/design.md §3.6), one definition for every form: a
//! coarser level's pixel is the mean of its 2×2 block in f32, and where that
//! chain could round, the value is the integer count over `S²·4^l` that the
//! sparse form stores ([`canonical_mips`]), so a dense bake, its sparse twin
//! and a live NDF of the same samples hold the same bits. Every channel sum
//! beside the counts takes the f32 mean chain.

use rayon::prelude::*;

/// One mip step of a `[w, w, B², …]` slice: pixel `(x, y)` of the result is
/// `((a + b) + (c + d)) · 0.25` of the pixels `a = (2x, 2y)`, `b = (2x+1, 2y)`,
/// `c = (2x, 2y+1)`, `d = (2x+1, 2y+1)`, bin by bin, in f32. An odd side drops
/// its last row and column. A side below 2 is copied.
pub fn downsample_ndf(src: &[f32], w: usize, b2: usize) -> Vec<f32> {
    if w < 2 {
        return src.to_vec();
    }
    let mut dst = vec![0.0f32; (w / 2).pow(2) * b2];
    downsample_ndf_into(src, w, b2, &mut dst);
    dst
}

/// [`downsample_ndf`] into `dst` (`⌊w/2⌋²·B²` long, every element written).
/// Each output element is a pure function of four inputs, so any split into
/// rows gives the same bits.
///
/// # Panics
/// If `w < 2` or a length does not match.
pub fn downsample_ndf_into(src: &[f32], w: usize, b2: usize, dst: &mut [f32]) {
    downsample_rect_into(src, w, w, b2, dst)
}

/// [`downsample_ndf_into`] of a `[h, w, B²]` slice into `⌊h/2⌋·⌊w/2⌋·B²`.
///
/// # Panics
/// If a side is below 2 or a length does not match.
pub fn downsample_rect_into(src: &[f32], w: usize, h: usize, b2: usize, dst: &mut [f32]) {
    let w2 = w / 2;
    let row = w * b2;
    assert!(w >= 2 && h >= 2 && src.len() == h * row && dst.len() == (h / 2) * w2 * b2);
    dst.par_chunks_mut(w2 * b2)
        .zip(src.par_chunks_exact(2 * row))
        .for_each(|(out, pair)| {
            let (top, bottom) = pair.split_at(row);
            downsample_row(top, bottom, b2, out);
        });
}

/// One row of [`downsample_ndf`]: `out` (`⌊w/2⌋·B²`) from the rows `top`
/// and `bottom` (`w·B²` each) above it.
fn downsample_row(top: &[f32], bottom: &[f32], b2: usize, out: &mut [f32]) {
    // `chunks_exact(2·B²)` leaves out an odd side's last column.
    for ((o, t), b) in out
        .chunks_exact_mut(b2)
        .zip(top.chunks_exact(2 * b2))
        .zip(bottom.chunks_exact(2 * b2))
    {
        let (a, bb) = t.split_at(b2);
        let (c, d) = b.split_at(b2);
        mean4(a, bb, c, d, o);
    }
}

/// One pixel of [`downsample_ndf`] from its four (`a b` above `c d`).
#[inline]
pub(crate) fn mean4(a: &[f32], b: &[f32], c: &[f32], d: &[f32], out: &mut [f32]) {
    for ((((o, a), b), c), d) in out.iter_mut().zip(a).zip(b).zip(c).zip(d) {
        *o = ((a + b) + (c + d)) * 0.25;
    }
}

/// Samples a full bin of level `l` holds: `S²·4^l` (below 2⁴⁷ within the
/// parameter limits).
pub(crate) fn full_count(spp: u32, level: usize) -> u64 {
    (spp as u64 * spp as u64) << (2 * level)
}

/// Whether the f32 mean chain of `levels` mip levels of `spp²` samples a
/// pixel already gives `count / (S²·4^l)` exactly: with `S²` a power of two
/// and every full count at most 2²⁴, each value and partial sum is a dyadic
/// number f32 holds.
pub(crate) fn mips_exact(spp: u32, levels: usize) -> bool {
    (spp * spp).is_power_of_two() && full_count(spp, levels.saturating_sub(1)) <= 1 << 24
}

/// The NDF value of `count` samples at level `l`: the one definition both
/// representations hold (docs/design.md §5.1.1).
#[inline]
pub(crate) fn ndf_value(count: u64, full: u64) -> f32 {
    count as f32 / full as f32
}

/// The integer count a level-0 value stands for, or `None` if it is not a
/// count over `S²` (a file that is not a bake, or an f16 one of too many
/// samples to round back: f16 holds counts over `S²` exactly up to S 32).
#[inline(always)]
pub(crate) fn level0_count(v: f32, s2: u32) -> Option<u64> {
    let x = v * s2 as f32;
    // Rounding by truncation of x + ½ (no libm call on baseline x86-64);
    // a NaN or negative x fails the checks below.
    let k = (x + 0.5) as u32;
    (x > -0.25 && k <= s2 && (x - k as f32).abs() < 0.25).then_some(k as u64)
}

/// Integer counts of levels `1..` of one view from its level-0 slice (the
/// `sizes[0]` rectangle, `[h, w, B²]`): each is the sum of its 2×2 block
/// below (odd sides drop the last row and column, as the f32 mips do).
/// `coarse[l − 1]` is level `l`. `Err(i)` names the first level-0 element
/// that is not a count.
fn count_levels(
    level0: &[f32],
    sizes: &[(u32, u32)],
    s2: u32,
    b2: usize,
    coarse: &mut [Vec<u64>],
) -> std::result::Result<(), usize> {
    // Every element, also those of an odd side's dropped row and column.
    if let Some(i) = level0.iter().position(|&v| level0_count(v, s2).is_none()) {
        return Err(i);
    }
    for l in 1..sizes.len().min(coarse.len() + 1) {
        let (fine_w, (w, h)) = (sizes[l - 1].0 as usize, sizes[l]);
        let (below, this) = coarse.split_at_mut(l - 1);
        let out = &mut this[0];
        for y in 0..h as usize {
            for x in 0..w as usize {
                let o = (y * w as usize + x) * b2;
                out[o..o + b2].fill(0);
                for (cx, cy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                    let at = ((2 * y + cy) * fine_w + 2 * x + cx) * b2;
                    for b in 0..b2 {
                        out[o + b] += match below.last() {
                            Some(fine) => fine[at + b],
                            None => level0_count(level0[at + b], s2).expect("checked above"),
                        };
                    }
                }
            }
        }
    }
    Ok(())
}

/// Rewrites levels `1..` of a view (level `l` of `sizes[l]`, `S = spp`) as
/// `count / (S²·4^l)` where the f32 mean chain could round ([`mips_exact`]
/// false), so that a bake, its sparse twin and a live NDF of the same
/// samples hold the same bits. Level 0 is already exact.
pub(crate) fn canonical_mips(levels: &mut [Vec<f32>], sizes: &[(u32, u32)], spp: u32, b2: usize) {
    if mips_exact(spp, levels.len()) {
        return;
    }
    let mut coarse: Vec<Vec<u64>> = sizes[1..levels.len()]
        .iter()
        .map(|&(w, h)| vec![0; (w * h) as usize * b2])
        .collect();
    count_levels(&levels[0], sizes, spp * spp, b2, &mut coarse)
        .expect("a bake's level 0 holds counts over S²");
    for (l, counts) in coarse.iter().enumerate() {
        let full = full_count(spp, l + 1);
        for (v, &k) in levels[l + 1].iter_mut().zip(counts) {
            *v = ndf_value(k, full);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level0_values_round_back_to_counts_and_others_are_refused() {
        for s2 in [1u32, 9, 16, 49, 256, 65_536] {
            for c in [0, 1, s2 / 3, s2 - 1, s2] {
                assert_eq!(level0_count(c as f32 / s2 as f32, s2), Some(c as u64));
            }
        }
        assert_eq!(level0_count(0.5 / 9.0, 9), None);
        assert_eq!(level0_count(-1.0 / 9.0, 9), None);
        assert_eq!(level0_count(f32::NAN, 9), None);
        assert_eq!(level0_count(2.0, 9), None);
    }

    #[test]
    fn coarse_counts_are_block_sums_and_odd_sides_drop_the_last_row() {
        // A 3×3 level 0 of one bin, S² 4: level 1 is 1×1 over the top-left 2×2.
        let level0: Vec<f32> = (1..=9).map(|c| (c % 5) as f32 / 4.0).collect();
        let mut coarse = vec![vec![0u64; 1]];
        count_levels(&level0, &[(3, 3), (1, 1)], 4, 1, &mut coarse).unwrap();
        assert_eq!(coarse[0], [1 + 2 + 4]);
        let bad = [0.4f32; 9];
        assert_eq!(
            count_levels(&bad, &[(3, 3), (1, 1)], 4, 1, &mut coarse),
            Err(0)
        );
    }
}
