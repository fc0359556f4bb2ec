//! The sparse form's tensors (docs/design.md §5.1.1): their element types,
//! names and shapes, shared by the writer and the parser, and the checks a
//! file passes before anything reads it.

use std::collections::BTreeMap;
use std::path::Path;

use serde_json::Value;

use crate::container::{check_table, TensorEntry};
use crate::error::{NdfError, Result};
use crate::layout::{Channel, Dtype};
use crate::mip::full_count;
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
    pub(crate) fn put_n(self, out: &mut Vec<u8>, v: u64, n: u64) {
        match (self, n) {
            // The common widths of bins and counts, without a copy loop.
            (UInt::U8, 1) => out.push(v as u8),
            (UInt::U8, _) => out.resize(out.len() + n as usize, v as u8),
            (_, _) => (0..n).for_each(|_| out.extend_from_slice(&v.to_le_bytes()[..self.size()])),
        }
    }
    #[inline]
    pub(crate) fn put(self, out: &mut Vec<u8>, v: u64) {
        self.put_n(out, v, 1)
    }
}

/// A little-endian unsigned element read from the map by index (the
/// widths of [`UInt`], and [`One`] for the samples form's implicit counts).
pub(crate) trait Le {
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
pub(crate) struct One;
impl Le for One {
    #[inline(always)]
    fn at(_: &[u8], _: usize) -> u64 {
        1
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

/// The name of `channel`'s per-entry sums: `level0.{stem}` (`level0.color`).
fn channel_tensor(channel: Channel) -> String {
    format!("level0.{}", channel.stem())
}

/// The element types of the tensors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Types {
    pub indptr: UInt,
    pub bins: UInt,
    pub counts: UInt,
}

pub(crate) fn types(p: &BakeParams, entries: u64) -> Types {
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
pub(crate) fn tensors(p: &BakeParams, form: SparseForm, entries: u64) -> Vec<TensorEntry> {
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
    for c in p.channels() {
        let shape = vec![entries, c.width() as u64];
        put(&channel_tensor(c), Dtype::F32.name(), shape, 4);
    }
    out
}

/// A sparse file's tensors, found and checked.
#[derive(Clone, Debug)]
pub(crate) struct SparseData {
    pub info: SparseInfo,
    pub types: Types,
    /// Absolute offsets of the tensors.
    pub indptr: u64,
    pub bins: u64,
    pub counts: Option<u64>,
    /// Each channel's per-entry sums: `(channel, offset, bytes)`.
    sums: Vec<(Channel, u64, u64)>,
    /// Bytes of the count tensors (row starts, bins, counts).
    pub bytes: u64,
}

impl SparseData {
    pub fn offset(&self) -> u64 {
        self.indptr
    }
    /// Each channel's `(channel, offset, bytes)`, in file order.
    pub fn channels(&self) -> impl Iterator<Item = (Channel, u64, u64)> + '_ {
        self.sums.iter().copied()
    }
    /// The offset of `channel`'s sums (`width` f32 an entry), if stored.
    pub fn channel_offset(&self, channel: Channel) -> Option<u64> {
        self.sums.iter().find(|s| s.0 == channel).map(|s| s.1)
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
    if !p.channels().is_empty() && form == SparseForm::Samples {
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
    let sums = p
        .channels()
        .into_iter()
        .map(|c| {
            let (at, bytes) = offsets[channel_tensor(c).as_str()];
            (c, at, bytes)
        })
        .collect();
    Ok(SparseData {
        info: SparseInfo { form, entries },
        types: types(p, entries),
        indptr: offsets[INDPTR].0,
        bins: offsets[BINS].0,
        counts: offsets.get(COUNTS).map(|o| o.0),
        sums,
        bytes: [INDPTR, BINS, COUNTS]
            .iter()
            .filter_map(|n| offsets.get(n))
            .map(|o| o.1)
            .sum(),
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
}
