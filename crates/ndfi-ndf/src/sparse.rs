//! The exact sparse imposter (docs/design.md §5.1.1). It stores level 0
//! only, as a CSR matrix over every view's pixels (row
//! `view·W² + row·W + column`) and the `B²` bins (columns), in one of two
//! forms:
//!
//! ```text
//! level0.indptr  U32|U64 [V²·W² + 1]  row starts; U64 only past 2³² entries
//! level0.bins    U8|U16  [n]          samples form: the bin of every hit sample,
//!                                     ascending (a count is its repeats);
//!                                     counts form: each non-empty bin once
//! level0.counts  U8…     [n]          counts form only: samples in the bin
//! level0.color   F32     [n, 3]       colour files (counts form): the bin's albedo sums
//! ```
//!
//! Level `l` is never stored: its pixel's count is the sum over its
//! `2^l × 2^l` block of level 0, and every level's value is
//! `count / (S²·4^l)`, one correctly rounded division, which is the dense
//! bake's value bit for bit ([`canonical_mips`] holds the dense bake to that
//! definition where its f32 mean chain would round). Colour sums of level
//! `l` are the bake's own f32 mean chain over the stored level 0. The writer
//! keeps whichever form is smaller (samples at few samples a pixel: one
//! byte a hit).
//!
//! The bake writes each tensor to an anonymous scratch file beside the
//! output as the views stream by, and assembles the file (header first)
//! when the last view is in: the sizes are known only then.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use ndfi_atomic::AtomicFile;
use serde_json::Value;

use crate::error::{NdfError, Result};
use crate::header::{check_table, header_json, keys, TensorEntry, STATE_COMPLETE, STATE_PARTIAL};
use ndfi_shade::{shade_pixel, BinRadiance, SparseColorDot, SparseDot};

use crate::layout::Dtype;

use crate::params::BakeParams;

/// An unsigned integer element type of a sparse tensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum UInt {
    U8,
    U16,
    U32,
    U64,
}

impl UInt {
    /// The narrowest type holding `max`.
    pub fn for_max(max: u64) -> UInt {
        match max {
            0..=0xFF => UInt::U8,
            0x100..=0xFFFF => UInt::U16,
            0x1_0000..=0xFFFF_FFFF => UInt::U32,
            _ => UInt::U64,
        }
    }
    pub fn size(self) -> usize {
        match self {
            UInt::U8 => 1,
            UInt::U16 => 2,
            UInt::U32 => 4,
            UInt::U64 => 8,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            UInt::U8 => "U8",
            UInt::U16 => "U16",
            UInt::U32 => "U32",
            UInt::U64 => "U64",
        }
    }
    /// Element `i` of little-endian `bytes` (which must hold it).
    #[inline]
    pub fn get(self, bytes: &[u8], i: usize) -> u64 {
        match self {
            UInt::U8 => u8::at(bytes, i),
            UInt::U16 => u16::at(bytes, i),
            UInt::U32 => u32::at(bytes, i),
            UInt::U64 => u64::at(bytes, i),
        }
    }
    /// Appends `v` (which must fit) little-endian, `n` times.
    #[inline]
    fn put_n(self, out: &mut Vec<u8>, v: u64, n: u64) {
        match (self, n) {
            // The common widths of bins and counts, without a copy loop.
            (UInt::U8, 1) => out.push(v as u8),
            (UInt::U8, _) => out.resize(out.len() + n as usize, v as u8),
            (_, _) => (0..n).for_each(|_| out.extend_from_slice(&v.to_le_bytes()[..self.size()])),
        }
    }
    #[inline]
    fn put(self, out: &mut Vec<u8>, v: u64) {
        self.put_n(out, v, 1)
    }
}

/// A little-endian unsigned element read from the map by index (the
/// widths of [`UInt`], and [`One`] for the samples form's implicit counts).
trait Le {
    fn at(bytes: &[u8], i: usize) -> u64;
}

macro_rules! le {
    ($($t:ty),*) => {$(
        impl Le for $t {
            #[inline(always)]
            fn at(bytes: &[u8], i: usize) -> u64 {
                const N: usize = std::mem::size_of::<$t>();
                <$t>::from_le_bytes(bytes[i * N..i * N + N].try_into().expect("N bytes")) as u64
            }
        }
    )*};
}
le!(u8, u16, u32, u64);

/// The count of every entry of the samples form: one hit.
struct One;
impl Le for One {
    #[inline(always)]
    fn at(_: &[u8], _: usize) -> u64 {
        1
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
fn level0_count(v: f32, s2: u32) -> Option<u64> {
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

/// How a sparse file lists a pixel's level-0 samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SparseForm {
    /// The bin of every sample that hit, ascending: a count is the number of
    /// repeats (one byte a hit; the smaller form at few samples a pixel).
    Samples,
    /// Each non-empty bin once with its count (smaller at many samples a
    /// pixel; the form of coloured files, whose sums go with each entry).
    Counts,
}

impl SparseForm {
    pub fn name(self) -> &'static str {
        match self {
            SparseForm::Samples => "samples",
            SparseForm::Counts => "counts",
        }
    }
}

/// What `ndfi info` reports of a sparse file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SparseInfo {
    pub form: SparseForm,
    /// Entries stored: hits (samples form) or non-empty bins (counts form).
    pub entries: u64,
}

const INDPTR: &str = "level0.indptr";
const BINS: &str = "level0.bins";
const COUNTS: &str = "level0.counts";
const COLOR: &str = "level0.color";

/// The element types of the tensors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Types {
    indptr: UInt,
    bins: UInt,
    counts: UInt,
}

fn types(p: &BakeParams, entries: u64) -> Types {
    Types {
        // Row starts run to the entry count; most files need 32 bits.
        indptr: if entries <= u32::MAX as u64 {
            UInt::U32
        } else {
            UInt::U64
        },
        bins: UInt::for_max((p.bins * p.bins - 1) as u64),
        counts: UInt::for_max(full_count(p.spp, 0)),
    }
}

/// The tensor table of a sparse file of `p` in `form` with `entries`
/// entries, in file order; shared by the writer and the parser.
fn tensors(p: &BakeParams, form: SparseForm, entries: u64) -> Vec<TensorEntry> {
    let t = types(p, entries);
    let pixels = (p.views as u64).pow(2) * (p.res as u64).pow(2);
    let mut out = Vec::with_capacity(4);
    let mut put = |name: &str, dtype: &'static str, shape: Vec<u64>, size: u64| {
        out.push(TensorEntry {
            name: name.into(),
            dtype,
            bytes: shape.iter().product::<u64>() * size,
            shape,
        })
    };
    put(
        INDPTR,
        t.indptr.name(),
        vec![pixels + 1],
        t.indptr.size() as u64,
    );
    put(BINS, t.bins.name(), vec![entries], t.bins.size() as u64);
    if form == SparseForm::Counts {
        put(
            COUNTS,
            t.counts.name(),
            vec![entries],
            t.counts.size() as u64,
        );
    }
    if p.color {
        put(COLOR, Dtype::F32.name(), vec![entries, 3], 4);
    }
    out
}

/// A sparse file's tensors, found and checked.
#[derive(Clone, Debug)]
pub(crate) struct SparseData {
    pub info: SparseInfo,
    types: Types,
    /// Absolute offsets of the tensors.
    indptr: u64,
    bins: u64,
    counts: Option<u64>,
    color: Option<u64>,
    /// Bytes of the count tensors (row starts, bins, counts) and of colour.
    pub bytes: u64,
    pub color_bytes: u64,
}

impl SparseData {
    pub fn offset(&self) -> u64 {
        self.indptr
    }
    pub fn color_offset(&self) -> Option<u64> {
        self.color
    }
}

/// Finds and checks a sparse file's tensors against its parameters: every
/// name, dtype, shape and offset must be the table [`tensors`] gives for the
/// form and entry count the file states, with the data inside the file and
/// nothing after it. The contents are checked by [`check_contents`].
pub(crate) fn parse_tensors(
    path: &Path,
    root: &BTreeMap<String, Value>,
    p: &BakeParams,
    data_start: u64,
    file_len: u64,
) -> Result<SparseData> {
    let err = |m: String| NdfError::format(path, Some(8), m);
    let entries = root
        .get(BINS)
        .and_then(|t| t["shape"].as_array())
        .and_then(|s| match s[..] {
            [ref n] => n.as_u64(),
            _ => None,
        })
        .ok_or_else(|| err(format!("header has no one-dimensional tensor `{BINS}`")))?;
    let form = if root.contains_key(COUNTS) {
        SparseForm::Counts
    } else {
        SparseForm::Samples
    };
    // Each pixel holds at most S² samples in at most B² bins, so a larger
    // count is hostile (and would overflow the sizes below).
    let pixels = (p.views as u64).pow(2) * (p.res as u64).pow(2);
    let per_pixel = match form {
        SparseForm::Samples => full_count(p.spp, 0),
        SparseForm::Counts => full_count(p.spp, 0).min((p.bins as u64).pow(2)),
    };
    if entries > pixels * per_pixel {
        return Err(err(format!(
            "`{BINS}` states {entries} entries, more than {pixels} pixels can hold"
        )));
    }
    if p.color && form == SparseForm::Samples {
        return Err(err(format!(
            "a coloured sparse file needs `{COUNTS}`: its sums go with each bin"
        )));
    }
    let expected = tensors(p, form, entries);
    let what = format!(
        "a sparse file in the {} form{}",
        form.name(),
        if p.color { " with colour" } else { "" }
    );
    let at = check_table(path, root, &expected, &what, data_start, file_len)?;
    let offsets: BTreeMap<&str, (u64, u64)> = expected
        .iter()
        .zip(at)
        .map(|(e, at)| (e.name.as_str(), (at, e.bytes)))
        .collect();
    let color = offsets.get(COLOR).copied();
    Ok(SparseData {
        info: SparseInfo { form, entries },
        types: types(p, entries),
        indptr: offsets[INDPTR].0,
        bins: offsets[BINS].0,
        counts: offsets.get(COUNTS).map(|o| o.0),
        color: color.map(|o| o.0),
        bytes: [INDPTR, BINS, COUNTS]
            .iter()
            .filter_map(|n| offsets.get(n))
            .map(|o| o.1)
            .sum(),
        color_bytes: color.map_or(0, |o| o.1),
    })
}

/// Checks what the readers rely on, so that no later access can index out
/// of bounds or decode a value the bake could not have written: row starts
/// begin at 0, never decrease and end at the entry count; bins are below
/// `B²` and ascend within a pixel (strictly in the counts form); counts are
/// at least 1; a pixel holds at most `S²` samples (coverage ≤ 1). The first
/// fault is named with its byte offset.
pub(crate) fn check_contents(
    path: &Path,
    map: &[u8],
    d: &SparseData,
    p: &BakeParams,
) -> Result<()> {
    let (b2, s2) = ((p.bins as u64).pow(2), full_count(p.spp, 0));
    let ptr = &map[d.indptr as usize..];
    let bins = &map[d.bins as usize..];
    let counts = d.counts.map(|c| &map[c as usize..]);
    let rows = (d.bins - d.indptr) as usize / d.types.indptr.size() - 1;
    let at = |base: u64, t: UInt, i: usize| base + (i * t.size()) as u64;
    let fault = |offset: u64, m: String| Err(NdfError::format(path, Some(offset), m));
    if d.types.indptr.get(ptr, 0) != 0 {
        return fault(d.indptr, format!("`{INDPTR}` does not start at 0"));
    }
    let entries = d.info.entries;
    let mut start = 0u64;
    for r in 0..rows {
        let end = d.types.indptr.get(ptr, r + 1);
        if end < start || end > entries {
            return fault(
                at(d.indptr, d.types.indptr, r + 1),
                format!(
                    "`{INDPTR}`[{}] = {end} is outside {start}..={entries}",
                    r + 1
                ),
            );
        }
        let mut last: Option<u64> = None;
        let mut sum = 0u64;
        for e in start as usize..end as usize {
            let b = d.types.bins.get(bins, e);
            let order = match (last, counts) {
                (None, _) => true,
                (Some(l), Some(_)) => b > l,
                (Some(l), None) => b >= l,
            };
            if b >= b2 || !order {
                return fault(
                    at(d.bins, d.types.bins, e),
                    format!("bin {b} of pixel {r} is not below {b2} and after the one before"),
                );
            }
            last = Some(b);
            let k = counts.map_or(1, |c| d.types.counts.get(c, e));
            sum += k;
            if k == 0 || sum > s2 {
                let offset = d
                    .counts
                    .map_or(at(d.bins, d.types.bins, e), |c| at(c, d.types.counts, e));
                return fault(
                    offset,
                    format!("count {k} of pixel {r} (pixel total {sum}) is outside 1..={s2}"),
                );
            }
        }
        start = end;
    }
    if start != entries {
        return fault(
            at(d.indptr, d.types.indptr, rows),
            format!("`{INDPTR}` ends at {start}, not at the entry count {entries}"),
        );
    }
    Ok(())
}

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
        let col = self.d.color.map_or(&[][..], |c| &self.map[c as usize..]);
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

    /// The view's colour sums at level `level` as a dense
    /// `[W_l, W_l, 3, B²]` slice: level 0 as stored, coarser levels by the
    /// bake's own f32 mean chain over it, so the bits are the dense file's.
    pub fn dense_color(&self, level: usize) -> Vec<f32> {
        let b2 = self.b2();
        let c2 = 3 * b2;
        let w = self.p.res as usize;
        let mut out = vec![0.0f32; w * w * c2];
        if let Some(color) = self.d.color {
            let col = &self.map[color as usize..];
            let value =
                |i: usize| f32::from_le_bytes(col[4 * i..4 * i + 4].try_into().expect("4 bytes"));
            for y in 0..w {
                for x in 0..w {
                    let px = &mut out[(y * w + x) * c2..][..c2];
                    self.for_entries(x, y, |b, _, e| {
                        for c in 0..3 {
                            px[c * b2 + b] = value(3 * e + c);
                        }
                    });
                }
            }
        }
        let mut side = w;
        for _ in 0..level {
            let mut next = vec![0.0f32; (side / 2).pow(2) * c2];
            crate::bake::downsample_rect_into(&out, side, side, c2, &mut next);
            (out, side) = (next, side / 2);
        }
        out
    }
}

/// The scratch streams of the level-0 data as the views go by, in both
/// forms, and the current view's bytes of each.
struct Streams {
    /// Row starts (u64, narrowed when assembled) and bins of the samples
    /// form; row starts, bins and counts of the counts form; colour.
    files: Vec<File>,
    bufs: Vec<Vec<u8>>,
    hits: u64,
    entries: u64,
}

const SAMPLE_PTR: usize = 0;
const SAMPLE_BINS: usize = 1;
const COUNT_PTR: usize = 2;
const COUNT_BINS: usize = 3;
const COUNT_COUNTS: usize = 4;
const COLOR_SUMS: usize = 5;

/// Streams a sparse imposter: view after view into scratch files, then the
/// file under [`ndfi_atomic::partial_path`] of `OUT`, renamed when complete.
pub(crate) struct SparseWriter {
    file: AtomicFile,
    params: BakeParams,
    meta: BTreeMap<String, String>,
    streams: Streams,
    next_view: usize,
}

impl SparseWriter {
    /// `meta` must not contain `state`; the writer owns that key.
    pub fn create(
        path: &Path,
        mut meta: BTreeMap<String, String>,
        params: &BakeParams,
    ) -> Result<Self> {
        let mut file =
            AtomicFile::create(path).map_err(|e| NdfError::io(&crate::partial_path(path), e))?;
        // Until the end the file is just a header saying `partial`, which
        // every reader refuses.
        meta.insert(keys::STATE.into(), STATE_PARTIAL.into());
        let header = header_json(&meta, &[], 0);
        meta.remove(keys::STATE);
        let f = file.file();
        f.write_all(&(header.len() as u64).to_le_bytes())
            .and_then(|_| f.write_all(&header))
            .map_err(|e| NdfError::io(file.tmp_path(), e))?;
        let kinds = 5 + params.color as usize;
        let files = (0..kinds)
            .map(|_| ndfi_atomic::scratch_file(path))
            .collect::<std::io::Result<Vec<_>>>()
            .map_err(|e| NdfError::io(path, e))?;
        let mut bufs = vec![Vec::new(); kinds];
        for k in [SAMPLE_PTR, COUNT_PTR] {
            bufs[k].extend_from_slice(&0u64.to_le_bytes());
        }
        Ok(SparseWriter {
            file,
            params: params.clone(),
            meta,
            streams: Streams {
                files,
                bufs,
                hits: 0,
                entries: 0,
            },
            next_view: 0,
        })
    }

    /// Bytes the writer holds besides the slices: one view's encoded bytes
    /// in both forms (at most about `17·W²·B²`, in practice a few per cent).
    pub fn memory_bytes(p: &BakeParams) -> u64 {
        (p.res as u64).pow(2) * (p.bins as u64).pow(2) * (2 + 2 * p.color as u64)
    }

    /// Encodes view `view` (the next in order) from its level-0 counts and
    /// (with colour) colour sums, dense, and appends it.
    pub fn write_view(&mut self, view: usize, level0: &[f32], color: Option<&[f32]>) -> Result<()> {
        assert_eq!(view, self.next_view, "views arrive in file order");
        assert_eq!(
            color.is_some(),
            self.params.color,
            "colour exactly with `color`"
        );
        self.next_view += 1;
        let p = &self.params;
        let b2 = (p.bins * p.bins) as usize;
        let s2 = p.spp * p.spp;
        let t = types(p, 0);
        let st = &mut self.streams;
        for (px, bins) in level0.chunks_exact(b2).enumerate() {
            // Most pixels of most views are empty: skip them on their bits.
            if bins.iter().fold(0, |a, v| a | v.to_bits()) != 0 {
                for (b, &v) in bins.iter().enumerate() {
                    if v.to_bits() == 0 {
                        continue;
                    }
                    let k = level0_count(v, s2).ok_or_else(|| {
                        NdfError::Params(format!(
                            "view {view}, pixel {px}, bin {b}: {v} is not a count over S² = {s2}"
                        ))
                    })?;
                    if k == 0 {
                        // -0.0, say, from a converted file: no samples.
                        continue;
                    }
                    t.bins.put_n(&mut st.bufs[SAMPLE_BINS], b as u64, k);
                    t.bins.put(&mut st.bufs[COUNT_BINS], b as u64);
                    t.counts.put(&mut st.bufs[COUNT_COUNTS], k);
                    if let Some(c) = color {
                        let out = &mut st.bufs[COLOR_SUMS];
                        for ch in 0..3 {
                            out.extend_from_slice(&c[(px * 3 + ch) * b2 + b].to_le_bytes());
                        }
                    }
                    st.hits += k;
                    st.entries += 1;
                }
            }
            st.bufs[SAMPLE_PTR].extend_from_slice(&st.hits.to_le_bytes());
            st.bufs[COUNT_PTR].extend_from_slice(&st.entries.to_le_bytes());
        }
        for (file, buf) in st.files.iter_mut().zip(&mut st.bufs) {
            file.write_all(buf)
                .map_err(|e| NdfError::io(self.file.tmp_path(), e))?;
            buf.clear();
        }
        Ok(())
    }

    /// The form to write: counts where colour needs it or it is smaller.
    fn form(&self) -> SparseForm {
        let p = &self.params;
        let t = types(p, 0);
        let samples = self.streams.hits * t.bins.size() as u64;
        let counts = self.streams.entries * (t.bins.size() + t.counts.size()) as u64;
        if p.color || counts < samples {
            SparseForm::Counts
        } else {
            SparseForm::Samples
        }
    }

    /// Assembles the file from the scratch streams (written with
    /// `state = partial`, then the header is rewritten `complete`), syncs
    /// and renames it. On a failure the partial file is removed.
    pub fn finish(mut self) -> Result<()> {
        let views = (self.params.views as usize).pow(2);
        assert_eq!(self.next_view, views, "every view was written");
        let form = self.form();
        let entries = match form {
            SparseForm::Samples => self.streams.hits,
            SparseForm::Counts => self.streams.entries,
        };
        let table = tensors(&self.params, form, entries);
        self.meta.insert(keys::STATE.into(), STATE_COMPLETE.into());
        let final_header = header_json(&self.meta, &table, 0);
        self.meta.insert(keys::STATE.into(), STATE_PARTIAL.into());
        let partial_header = header_json(&self.meta, &table, final_header.len());
        assert_eq!(partial_header.len(), final_header.len());
        let narrow = types(&self.params, entries).indptr == UInt::U32;
        let parts: &[usize] = match form {
            SparseForm::Samples => &[SAMPLE_PTR, SAMPLE_BINS],
            SparseForm::Counts if self.params.color => {
                &[COUNT_PTR, COUNT_BINS, COUNT_COUNTS, COLOR_SUMS]
            }
            SparseForm::Counts => &[COUNT_PTR, COUNT_BINS, COUNT_COUNTS],
        };
        let tmp = self.file.tmp_path().to_path_buf();
        let io = |e| NdfError::io(&tmp, e);
        let out = self.file.file();
        out.set_len(0).map_err(io)?;
        out.seek(SeekFrom::Start(0)).map_err(io)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, &mut *out);
        w.write_all(&(final_header.len() as u64).to_le_bytes())
            .map_err(io)?;
        w.write_all(&partial_header).map_err(io)?;
        for &k in parts {
            let file = &mut self.streams.files[k];
            file.seek(SeekFrom::Start(0)).map_err(io)?;
            if narrow && (k == SAMPLE_PTR || k == COUNT_PTR) {
                copy_narrowed(file, &mut w).map_err(io)?;
            } else {
                std::io::copy(file, &mut w).map_err(io)?;
            }
        }
        w.flush().map_err(io)?;
        drop(w);
        out.seek(SeekFrom::Start(8)).map_err(io)?;
        out.write_all(&final_header).map_err(io)?;
        let path = self.file.path().to_path_buf();
        self.file.commit().map_err(|e| NdfError::io(&path, e))
    }

    /// Removes the partial file (and, with the writer, the scratch files).
    pub fn abandon(self) {}
}

/// Copies a stream of u64 LE as u32 LE (every value fits: checked by the
/// caller through the entry count).
fn copy_narrowed(src: &mut File, dst: &mut impl Write) -> std::io::Result<()> {
    let mut buf = vec![0u8; 1 << 20];
    let mut out = Vec::with_capacity(buf.len() / 2);
    loop {
        let mut n = 0;
        while n < buf.len() {
            match src.read(&mut buf[n..])? {
                0 => break,
                r => n += r,
            }
        }
        if n % 8 != 0 {
            return Err(std::io::Error::other("row-start stream is not whole u64s"));
        }
        out.clear();
        for c in buf[..n].chunks_exact(8) {
            let v = u64::from_le_bytes(c.try_into().expect("8 bytes"));
            out.extend_from_slice(&(v as u32).to_le_bytes());
        }
        dst.write_all(&out)?;
        if n < buf.len() {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_are_the_narrowest_that_hold_the_largest_count() {
        assert_eq!(UInt::for_max(255), UInt::U8);
        assert_eq!(UInt::for_max(256), UInt::U16);
        assert_eq!(UInt::for_max(65_536), UInt::U32);
        assert_eq!(UInt::for_max(1 << 32), UInt::U64);
        // S 4: 16 samples at level 0, 64 at 1, 256 at 2.
        let c = |l| UInt::for_max(full_count(4, l));
        assert_eq!([c(0), c(1), c(2)], [UInt::U8, UInt::U8, UInt::U16]);
        for t in [UInt::U8, UInt::U16, UInt::U32, UInt::U64] {
            let mut b = Vec::new();
            t.put(&mut b, 200);
            assert_eq!((b.len(), t.get(&b, 0)), (t.size(), 200));
        }
    }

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
