//! The film (docs/design.md §3.5 and §3.9): one view's NDF as it is
//! sampled, per pixel and bin a count plus, for each [`Channel`], the linear
//! sum of what its samples carry, with the mip chain of both. The bake, the
//! live NDF and the hits of a distributed bake all fill it through
//! [`bake_sampled`], so they hold the same bits for the same samples.
//!
//! A channel is one rule for every quantity that multiplies a sample's
//! radiance: each sample adds its `width` values to its bin, the sums are
//! divided by `S²` like the counts, coarser levels are the 2×2 means of the
//! finer ones (crate::mip), the file stores them beside the counts (a dense
//! tensor per level, a per-entry tensor in the sparse counts form), and
//! shading weighs each bin's radiance by them. Adding a channel is declaring
//! it in [`Channel`] and giving the samples its values.

use ndfi_math::NormalBins;
use ndfi_raycast::{view_plane_normal, Camera, Occlusion, Sampler};
use rayon::prelude::*;

use crate::layout::{level_sizes, Channel};
use crate::mip::{downsample_rect_into, mean4};

/// What the per-view loop samples: a prepared view whose hits arrive as
/// view-plane normals `(n_x, n_y)` in pixel order (a [`Sampler`], or the
/// live NDF's perspective sampler that expresses them per block).
/// Where [`ViewSamples::view_normals`] hands each pixel's normals.
pub(crate) type NormalSink<'a> = dyn FnMut(u32, u32, &[[f32; 2]]) + 'a;
/// Where [`ViewSamples::view_samples`] hands each pixel's normals and
/// particle indices.
pub(crate) type SampleSink<'a> = dyn FnMut(u32, u32, &[[f32; 2]], &[u32]) + 'a;
/// Where [`ViewSamples::view_samples_occluded`] hands each pixel's normals,
/// particle indices and occlusions.
pub(crate) type OccludedSink<'a> = dyn FnMut(u32, u32, &[[f32; 2]], &[u32], &[f32]) + 'a;

pub(crate) trait ViewSamples: Sync {
    fn camera(&self) -> &Camera;
    /// Samples taken per pixel side.
    fn spp(&self) -> u32;
    fn band_pixels(&self) -> u32;
    fn view_normals(&self, rows: std::ops::Range<u32>, sink: &mut NormalSink<'_>);
    /// [`Self::view_normals`] with each hit's particle index.
    fn view_samples(&self, rows: std::ops::Range<u32>, sink: &mut SampleSink<'_>);
    /// [`Self::view_samples`] with each sample's occlusion `ao`, evaluated
    /// at the world normal of its view normal in the camera basis
    /// ([`view_plane_normal`]: what the orthographic ground truth evaluates
    /// it at too, so both see the same `A`).
    fn view_samples_occluded(
        &self,
        rows: std::ops::Range<u32>,
        ao: &Occlusion<'_>,
        sink: &mut OccludedSink<'_>,
    ) {
        let basis = *self.camera().basis();
        let mut a = Vec::new();
        self.view_samples(rows, &mut |x, y, normals, keys| {
            a.clear();
            a.extend(
                normals
                    .iter()
                    .zip(keys)
                    .map(|(&n, &k)| ao.at(k, view_plane_normal(&basis, n))),
            );
            sink(x, y, normals, keys, &a)
        })
    }
}

impl ViewSamples for Sampler<'_> {
    fn camera(&self) -> &Camera {
        Sampler::camera(self)
    }
    fn spp(&self) -> u32 {
        Sampler::spp(self)
    }
    fn band_pixels(&self) -> u32 {
        Sampler::band_pixels(self)
    }
    fn view_normals(&self, rows: std::ops::Range<u32>, sink: &mut NormalSink<'_>) {
        Sampler::view_normals(self, rows, &mut |x, y, n| sink(x, y, n))
    }
    fn view_samples(&self, rows: std::ops::Range<u32>, sink: &mut SampleSink<'_>) {
        Sampler::view_samples(self, rows, &mut |x, y, n, i| sink(x, y, n, i))
    }
}

/// What the samples of a view add to one channel: `width` values per
/// sample key, the key being what [`ViewSamples::view_samples`] hands with
/// each hit (a particle index for a scene's samples, a hit index for hits
/// from elsewhere), times the sample's occlusion for an occluded channel.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ChannelValues<'a> {
    pub channel: Channel,
    /// By key: `width` values (the albedo of a coloured channel); empty for
    /// [`Channel::Occlusion`], whose value is the occlusion alone.
    pub values: &'a [f32],
}

impl<'a> ChannelValues<'a> {
    /// The values of each of `channels` (file order): `albedo` by key for
    /// the coloured ones.
    pub fn of_channels(channels: &[Channel], albedo: Option<&'a [[f32; 3]]>) -> Vec<Self> {
        let albedo = albedo.map_or(&[][..], |a| a.as_flattened());
        channels
            .iter()
            .map(|&channel| ChannelValues {
                channel,
                values: if channel.colored() { albedo } else { &[] },
            })
            .collect()
    }

    /// Adds one sample's values, of key `key` and occlusion `a`, to bin `b`
    /// of a pixel's sums (`width·B²`, value-major).
    #[inline]
    fn add(&self, sums: &mut [f32], b2: usize, b: usize, key: u32, a: f32) {
        match self.channel {
            Channel::Occlusion => sums[b] += a,
            c => {
                let w = c.width();
                for (k, &v) in self.values[key as usize * w..][..w].iter().enumerate() {
                    sums[k * b2 + b] += if c.occluded() { a * v } else { v };
                }
            }
        }
    }
}

/// One view's slice of every level, reused view after view, and which
/// pixels of levels 0 and 1 are known to hold zeros: an empty pixel that
/// was empty in the set's last view too is not written again. Rewriting the
/// zeros of a sparse view's empty pixels was a sixth of the bake.
pub(crate) struct ViewSlices {
    /// The counts over `S²` of each level (`B²` a pixel).
    pub levels: Vec<Vec<f32>>,
    pub zero: [Vec<bool>; 2],
    /// Each channel's sums of each level (`width·B²` a pixel, value-major),
    /// in [`Channel`] order.
    pub channels: Vec<(Channel, Vec<Vec<f32>>)>,
}

impl ViewSlices {
    /// All zeros, for levels of `(width, height)` `sizes` (finest first),
    /// with the sums of `channels`.
    pub fn new(sizes: &[(u32, u32)], b2: usize, channels: &[Channel]) -> Self {
        let levels: Vec<Vec<f32>> = sizes
            .iter()
            .map(|&(w, h)| vec![0.0f32; w as usize * h as usize * b2])
            .collect();
        let (w, h) = (sizes[0].0 as usize, sizes[0].1 as usize);
        let zero = [vec![true; w * h], vec![true; (w / 2) * (h / 2)]];
        let channels = channels
            .iter()
            .map(|&c| {
                let sums = levels.iter().map(|l| vec![0.0; c.width() * l.len()]);
                (c, sums.collect())
            })
            .collect();
        ViewSlices {
            levels,
            zero,
            channels,
        }
    }

    /// Every slice in file order: the counts of each level, finest first,
    /// then each channel's levels.
    pub fn tensors(&self) -> Vec<&[f32]> {
        self.levels
            .iter()
            .chain(self.channels.iter().flat_map(|(_, l)| l))
            .map(Vec::as_slice)
            .collect()
    }

    /// The sums of `channel`'s levels, if the film carries it.
    pub fn channel(&self, channel: Channel) -> Option<&[Vec<f32>]> {
        self.channels
            .iter()
            .find(|(c, _)| *c == channel)
            .map(|(_, l)| l.as_slice())
    }

    /// Bytes of the slices and their known-zero maps.
    pub fn memory_bytes(&self) -> usize {
        self.tensors().iter().map(|l| l.len() * 4).sum::<usize>()
            + self.zero.iter().map(Vec::len).sum::<usize>()
    }
}

/// `v` (rows of `row` elements) cut into `parts` runs of `rows` rows, the
/// last ones shorter or empty where `v` runs out.
fn row_runs<T>(mut v: &mut [T], parts: usize, rows: usize, row: usize) -> Vec<&mut [T]> {
    (0..parts)
        .map(|_| {
            let n = (rows * row).min(v.len() / row.max(1) * row);
            let (mine, rest) = std::mem::take(&mut v).split_at_mut(n);
            v = rest;
            mine
        })
        .collect()
}

/// One band's rows of one channel's levels 0 and 1, with its values and
/// the scratch sums of the pixel being binned.
struct BandSums<'a> {
    values: ChannelValues<'a>,
    /// Sums a pixel: `width·B²`.
    len: usize,
    level0: &'a mut [f32],
    level1: &'a mut [f32],
    scratch: Vec<f32>,
}

/// Every level of one prepared view into `slices` (see `crate::bake_view`):
/// the counts, and each channel's sums from `values` (one per channel of
/// `slices`, in its order). The next view's preparation (partly serial)
/// can overlap this one's sampling. Returns the number of hits.
///
/// Each view is sampled in parallel over the sampler's bands of rows; each
/// pixel's bins are integer counts divided once, and its sums are added in
/// sample order and divided once, so the result is bit-identical for any
/// thread count. A band's level-1 rows are made as soon as its level-0 rows
/// are, while they are still in cache. Every element is written exactly
/// once, so `slices` may hold an earlier view.
pub(crate) fn bake_sampled(
    sampler: &(impl ViewSamples + ?Sized),
    bins: &NormalBins,
    slices: &mut ViewSlices,
    values: &[ChannelValues<'_>],
    ao: Option<&Occlusion<'_>>,
) -> u64 {
    let cam = sampler.camera();
    let (w, h, spp) = (cam.width() as usize, cam.height() as usize, sampler.spp());
    let b2 = bins.len();
    let sizes = level_sizes(w as u32, h as u32);
    let ViewSlices {
        levels,
        zero,
        channels,
    } = slices;
    // A caller may keep fewer levels (a perspective live NDF stops at its
    // block size), never other sizes.
    let n_levels = levels.len();
    let sized = |l: &[Vec<f32>], per_pixel: usize| {
        l.len() == n_levels
            && l.iter()
                .zip(&sizes)
                .all(|(l, &(lw, lh))| l.len() == lw as usize * lh as usize * per_pixel)
    };
    assert!(
        n_levels >= 1 && n_levels <= sizes.len() && sized(levels, b2),
        "level slice lengths"
    );
    assert!(
        values.len() == channels.len()
            && values
                .iter()
                .zip(channels.iter())
                .all(|(v, (c, l))| { v.channel == *c && sized(l, c.width() * b2) }),
        "one set of values for each channel of the film, and its slice lengths"
    );
    assert!(
        ao.is_some() || !values.iter().any(|v| v.channel.occluded()),
        "occluded channels need an occlusion"
    );
    // Whole pairs of rows, so that every band makes its own level-1 rows.
    let band = (sampler.band_pixels() as usize).next_multiple_of(2);
    let s2 = (spp * spp) as f32;
    assert!(zero[0].len() == w * h && zero[1].len() == (w / 2) * (h / 2));
    let (level0, coarser) = levels.split_first_mut().expect("level 0");
    // Level-1 rows of each band (none past the last whole pair, nor at W 1).
    let (w1, bands) = (w / 2, h.div_ceil(band));
    let has_level1 = !coarser.is_empty();
    let level1 = row_runs(
        coarser.first_mut().map_or(&mut [][..], |l| &mut l[..]),
        bands,
        band / 2,
        w1 * b2,
    );
    let [zero0, zero1] = zero;
    // Without a level 1 (a side of 1, or a caller keeping level 0 only)
    // its known-zero map stays as it is.
    let zero1 = if has_level1 {
        row_runs(zero1, bands, band / 2, w1)
    } else {
        row_runs(&mut [][..], bands, band / 2, w1)
    };
    // Each channel's rows of each band, the same bands as the counts.
    let mut band_sums: Vec<Vec<BandSums>> = (0..bands).map(|_| Vec::new()).collect();
    for ((_, sums), v) in channels.iter_mut().zip(values) {
        let len = v.channel.width() * b2;
        let (s0, finer) = sums.split_first_mut().expect("level 0");
        let s1 = finer.first_mut().map_or(&mut [][..], |l| &mut l[..]);
        let runs0 = row_runs(s0, bands, band, w * len);
        let runs1 = row_runs(s1, bands, band / 2, w1 * len);
        for (out, (level0, level1)) in band_sums.iter_mut().zip(runs0.into_iter().zip(runs1)) {
            out.push(BandSums {
                values: *v,
                len,
                level0,
                level1,
                scratch: vec![0.0; len],
            });
        }
    }
    let carried = !values.is_empty();
    let hits = level0
        .par_chunks_mut(band * w * b2)
        .zip(zero0.par_chunks_mut(band * w))
        .zip(level1)
        .zip(zero1)
        .zip(band_sums)
        .enumerate()
        .map(
            |(band_index, ((((chunk, zero0), level1), zero1), mut sums))| {
                let y0 = (band_index * band) as u32;
                let pixels = chunk.len() / b2;
                let y1 = y0 + (pixels / w) as u32;
                let mut counts = vec![0u32; b2];
                let mut sample_bins = vec![0u32; (spp * spp) as usize];
                let ones = vec![1.0f32; (spp * spp) as usize];
                let (mut hits, mut seen) = (0u64, 0usize);
                let mut pixel = |x: u32, y: u32, samples: &[[f32; 2]], keys: &[u32], a: &[f32]| {
                    // Unoccluded channels' samples weigh 1.
                    let occlusion = if a.is_empty() { &ones[..] } else { a };
                    let p = (y - y0) as usize * w + x as usize;
                    let at = p * b2;
                    seen += 1;
                    if samples.is_empty() {
                        // Most pixels of a sparse view: no bins to count, and
                        // mostly zeros already.
                        if !zero0[p] {
                            chunk[at..at + b2].fill(0.0);
                            for s in sums.iter_mut() {
                                s.level0[p * s.len..(p + 1) * s.len].fill(0.0);
                            }
                            zero0[p] = true;
                        }
                        return;
                    }
                    zero0[p] = false;
                    let sample_bins = &mut sample_bins[..samples.len()];
                    bins.bin_planes(samples, sample_bins);
                    counts.fill(0);
                    for &b in sample_bins.iter() {
                        counts[b as usize] += 1;
                    }
                    hits += samples.len() as u64;
                    for (dst, &c) in chunk[at..at + b2].iter_mut().zip(&counts) {
                        *dst = c as f32 / s2;
                    }
                    for s in sums.iter_mut() {
                        // Premultiplied: each sample's values in its bin, over S².
                        s.scratch.fill(0.0);
                        for ((&b, &key), &a) in sample_bins.iter().zip(keys).zip(occlusion) {
                            s.values.add(&mut s.scratch, b2, b as usize, key, a);
                        }
                        let dst = &mut s.level0[p * s.len..(p + 1) * s.len];
                        for (dst, &v) in dst.iter_mut().zip(&s.scratch) {
                            *dst = v / s2;
                        }
                    }
                };
                match ao {
                    Some(ao) => sampler.view_samples_occluded(y0..y1, ao, &mut pixel),
                    None if carried => {
                        sampler.view_samples(y0..y1, &mut |x, y, s, k| pixel(x, y, s, k, &[]))
                    }
                    None => sampler.view_normals(y0..y1, &mut |x, y, s| pixel(x, y, s, &[], &[])),
                }
                // A skipped pixel would keep an earlier view's values.
                assert_eq!(seen, pixels, "the sampler hands every pixel once");
                // Level 1: a pixel over four empty ones is zero (and mostly was).
                for q in 0..zero1.len() {
                    let p = q / w1 * 2 * w + q % w1 * 2;
                    let out = &mut level1[q * b2..(q + 1) * b2];
                    if zero0[p] & zero0[p + 1] & zero0[p + w] & zero0[p + w + 1] {
                        if !zero1[q] {
                            out.fill(0.0);
                            for s in sums.iter_mut() {
                                s.level1[q * s.len..(q + 1) * s.len].fill(0.0);
                            }
                            zero1[q] = true;
                        }
                        continue;
                    }
                    let px = |p: usize| &chunk[p * b2..(p + 1) * b2];
                    mean4(px(p), px(p + 1), px(p + w), px(p + w + 1), out);
                    for s in sums.iter_mut() {
                        let n = s.len;
                        let cx = |p: usize| &s.level0[p * n..(p + 1) * n];
                        let out = &mut s.level1[q * n..(q + 1) * n];
                        mean4(cx(p), cx(p + 1), cx(p + w), cx(p + w + 1), out);
                    }
                    zero1[q] = false;
                }
                hits
            },
        )
        .sum();
    for l in 2..n_levels {
        let (fw, fh) = sizes[l - 1];
        let (fine, coarse) = levels.split_at_mut(l);
        downsample_rect_into(&fine[l - 1], fw as usize, fh as usize, b2, &mut coarse[0]);
        for (c, sums) in channels.iter_mut() {
            let (fine, coarse) = sums.split_at_mut(l);
            let len = c.width() * b2;
            downsample_rect_into(&fine[l - 1], fw as usize, fh as usize, len, &mut coarse[0]);
        }
    }
    hits
}
