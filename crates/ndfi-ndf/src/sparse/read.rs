//! Reading a checked sparse file (docs/design.md §5.1.1): one view at a
//! time, level 0 from its entries, coarser levels summed from them.

use ndfi_shade::{shade_pixel, BinRadiance, SparseColorDot, SparseDot};

use super::layout::{Le, One, SparseData, UInt};
use crate::layout::Channel;
use crate::mip::{downsample_rect_into, full_count, ndf_value};
use crate::params::BakeParams;

/// One view of a checked sparse file, read from the map: level 0 as stored,
/// coarser levels summed from it on the fly.
pub(crate) struct SliceRef<'a> {
    d: &'a SparseData,
    map: &'a [u8],
    p: &'a BakeParams,
    view: usize,
}

impl<'a> SliceRef<'a> {
    pub fn new(map: &'a [u8], d: &'a SparseData, p: &'a BakeParams, view: usize) -> Self {
        SliceRef { d, map, p, view }
    }

    fn b2(&self) -> usize {
        (self.p.bins as usize).pow(2)
    }

    /// Calls `f(bin, count, entry)` for each entry of level-0 pixel
    /// `(x, y)`, bins ascending (a bin may repeat in the samples form).
    #[inline]
    fn for_entries(&self, x: usize, y: usize, mut f: impl FnMut(usize, u64, usize)) {
        let w = self.p.res as usize;
        let row = (self.view * w + y) * w + x;
        let (t, d) = (self.d.types, self.d);
        let ptr = &self.map[d.indptr as usize..];
        let bins = &self.map[d.bins as usize..];
        let counts = d.counts.map(|c| &self.map[c as usize..]);
        for e in t.indptr.get(ptr, row) as usize..t.indptr.get(ptr, row + 1) as usize {
            let k = counts.map_or(1, |c| t.counts.get(c, e));
            f(t.bins.get(bins, e) as usize, k, e);
        }
    }

    /// The integer counts of level `level`'s pixel `(x, y)` into `out`
    /// (`B²`, added to): the sum over its `2^l × 2^l` level-0 block.
    fn add_counts(&self, level: usize, x: usize, y: usize, out: &mut [u64]) {
        let side = 1usize << level;
        for y0 in y * side..(y + 1) * side {
            for x0 in x * side..(x + 1) * side {
                self.for_entries(x0, y0, |b, k, _| out[b] += k);
            }
        }
    }

    /// Pixel `(x, y)` of level `level` (`B²` values; the caller checks the
    /// range).
    pub fn pixel_into(&self, level: usize, x: usize, y: usize, out: &mut [f32]) {
        let full = full_count(self.p.spp, level);
        if full <= 1 << 24 {
            // Integer partial sums f32 holds exactly: one division at the end
            // is `ndf_value` of the count (as in `fill_row`).
            out.fill(0.0);
            let side = 1usize << level;
            for y0 in y * side..(y + 1) * side {
                for x0 in x * side..(x + 1) * side {
                    self.for_entries(x0, y0, |b, k, _| out[b] += k as f32);
                }
            }
            let n = full as f32;
            out.iter_mut().for_each(|v| *v /= n);
            return;
        }
        let mut counts = vec![0u64; self.b2()];
        self.add_counts(level, x, y, &mut counts);
        for (o, &k) in out.iter_mut().zip(&counts) {
            *o = ndf_value(k, full);
        }
    }

    /// Row `y` of the view's level `level` (`W_l·B²` values) into `out`: the
    /// level-0 entries of its `2^l` rows summed into their level-`l` pixel
    /// (level-0 pixels past the last whole block, on odd sides, drop out).
    pub fn fill_row(&self, level: usize, y: usize, out: &mut [f32]) {
        let b2 = self.b2();
        let w = self.p.res as usize >> level;
        let full = full_count(self.p.spp, level);
        let rows = y << level..(y + 1) << level;
        if full <= 1 << 24 {
            // Every partial sum is an integer f32 holds exactly, so summing
            // in f32 and dividing once is `ndf_value` of the integer count.
            out.fill(0.0);
            let t = self.d.types;
            macro_rules! dispatch {
                ($($p:ident $pt:ty, $b:ident $bt:ty, $c:pat => $ct:ty;)*) => {
                    match (t.indptr, t.bins, self.d.counts.map(|_| t.counts)) {
                        $((UInt::$p, UInt::$b, $c) => self.sum_rows::<$pt, $bt, $ct>(level, rows, out),)*
                        _ => unreachable!("widths are checked when the file is opened"),
                    }
                };
            }
            dispatch! {
                U32 u32, U8 u8, None => One;
                U32 u32, U16 u16, None => One;
                U64 u64, U8 u8, None => One;
                U64 u64, U16 u16, None => One;
                U32 u32, U8 u8, Some(UInt::U8) => u8;
                U32 u32, U8 u8, Some(UInt::U16) => u16;
                U32 u32, U8 u8, Some(UInt::U32) => u32;
                U32 u32, U16 u16, Some(UInt::U8) => u8;
                U32 u32, U16 u16, Some(UInt::U16) => u16;
                U32 u32, U16 u16, Some(UInt::U32) => u32;
                U64 u64, U8 u8, Some(UInt::U8) => u8;
                U64 u64, U8 u8, Some(UInt::U16) => u16;
                U64 u64, U8 u8, Some(UInt::U32) => u32;
                U64 u64, U16 u16, Some(UInt::U8) => u8;
                U64 u64, U16 u16, Some(UInt::U16) => u16;
                U64 u64, U16 u16, Some(UInt::U32) => u32;
            }
            let n = full as f32;
            out.iter_mut().for_each(|v| *v /= n);
        } else {
            let mut counts = vec![0u64; w * b2];
            for y0 in rows {
                for x0 in 0..w << level {
                    let px = &mut counts[(x0 >> level) * b2..][..b2];
                    self.for_entries(x0, y0, |b, k, _| px[b] += k);
                }
            }
            for (o, &k) in out.iter_mut().zip(&counts) {
                *o = ndf_value(k, full);
            }
        }
    }

    /// [`Self::fill_row`]'s sum of level-0 `rows` into `out` (in f32), for
    /// one combination of stored widths: the reads compile to plain loads.
    fn sum_rows<P: Le, B: Le, C: Le>(
        &self,
        level: usize,
        rows: std::ops::Range<usize>,
        out: &mut [f32],
    ) {
        let b2 = self.b2();
        let w0 = self.p.res as usize;
        let w = w0 >> level;
        let d = self.d;
        let ptr = &self.map[d.indptr as usize..];
        let bins = &self.map[d.bins as usize..];
        let counts = d.counts.map_or(&[][..], |c| &self.map[c as usize..]);
        for y0 in rows {
            let first = (self.view * w0 + y0) * w0;
            // Entry indices fit usize: they index the mapped file.
            let mut start = P::at(ptr, first) as usize;
            for x0 in 0..w << level {
                let end = P::at(ptr, first + x0 + 1) as usize;
                let px = &mut out[(x0 >> level) * b2..][..b2];
                for e in start..end {
                    px[B::at(bins, e) as usize] += C::at(counts, e) as f32;
                }
                start = end;
            }
        }
    }

    /// Pixel `(x, y)` of level `level` shaded with `rad` over `background`,
    /// the bits the dense kernel gives its decoded histogram: level 0 from
    /// its entries straight into a [`SparseDot`], coarser levels through
    /// `scratch` (`B²`), the block's counts summed first.
    pub fn shade_pixel(
        &self,
        level: usize,
        x: usize,
        y: usize,
        rad: &BinRadiance,
        background: [f32; 4],
        scratch: &mut [f32],
    ) -> [f32; 4] {
        let full = full_count(self.p.spp, level);
        if level > 0 {
            self.pixel_into(level, x, y, scratch);
            return shade_pixel(scratch, rad, background);
        }
        let mut dot = SparseDot::new();
        // Equal bins arrive together (repeats in the samples form).
        let mut run: Option<(usize, u64)> = None;
        self.for_entries(x, y, |b, k, _| match &mut run {
            Some((bin, n)) if *bin == b => *n += k,
            _ => {
                if let Some((bin, n)) = run.replace((b, k)) {
                    dot.add(bin, ndf_value(n, full), rad);
                }
            }
        });
        if let Some((bin, n)) = run {
            dot.add(bin, ndf_value(n, full), rad);
        }
        dot.shade(background)
    }

    /// Level-0 pixel `(x, y)` of a coloured file shaded with the per-bin
    /// diffuse `d` and specular `s` radiances, the bits the dense coloured
    /// kernel gives (the counts form: one entry a bin, its sums beside it).
    pub fn shade_color_pixel(
        &self,
        x: usize,
        y: usize,
        d: &BinRadiance,
        s: &BinRadiance,
        background: [f32; 4],
    ) -> [f32; 4] {
        let full = full_count(self.p.spp, 0);
        let mut dot = SparseColorDot::new(self.b2());
        let col = self
            .d
            .channel_offset(Channel::Albedo)
            .map_or(&[][..], |c| &self.map[c as usize..]);
        let sum = |i: usize| f32::from_le_bytes(col[4 * i..4 * i + 4].try_into().expect("4 bytes"));
        self.for_entries(x, y, |b, k, e| {
            let c = [sum(3 * e), sum(3 * e + 1), sum(3 * e + 2)];
            dot.add(b, ndf_value(k, full), c, d, s);
        });
        dot.shade(background)
    }

    /// The view's level `level` as a dense `[W_l, W_l, B²]` slice.
    pub fn dense(&self, level: usize) -> Vec<f32> {
        let row = (self.p.res as usize >> level) * self.b2();
        let mut out = vec![0.0f32; row * (self.p.res as usize >> level)];
        for (y, r) in out.chunks_exact_mut(row.max(1)).enumerate() {
            self.fill_row(level, y, r);
        }
        out
    }

    /// The view's sums of `channel` at level `level` as a dense
    /// `[W_l, W_l, width, B²]` slice: level 0 as stored, coarser levels by
    /// the bake's own f32 mean chain over it, so the bits are the dense
    /// file's.
    pub fn dense_channel(&self, channel: Channel, level: usize) -> Vec<f32> {
        let b2 = self.b2();
        let width = channel.width();
        let len = width * b2;
        let w = self.p.res as usize;
        let mut out = vec![0.0f32; w * w * len];
        if let Some(at) = self.d.channel_offset(channel) {
            let sums = &self.map[at as usize..];
            let value =
                |i: usize| f32::from_le_bytes(sums[4 * i..4 * i + 4].try_into().expect("4 bytes"));
            for y in 0..w {
                for x in 0..w {
                    let px = &mut out[(y * w + x) * len..][..len];
                    self.for_entries(x, y, |b, _, e| {
                        for c in 0..width {
                            px[c * b2 + b] = value(width * e + c);
                        }
                    });
                }
            }
        }
        let mut side = w;
        for _ in 0..level {
            let mut next = vec![0.0f32; (side / 2).pow(2) * len];
            downsample_rect_into(&out, side, side, len, &mut next);
            (out, side) = (next, side / 2);
        }
        out
    }
}
