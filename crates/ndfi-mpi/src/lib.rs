//! Bakes beyond one process (docs/design.md §5.4), written so that the file
//! is byte for byte the one-process bake's:
//!
//! - **view-parallel** ([`Split::Views`]): every process holds the whole
//!   dataset and samples views `k ≡ rank (mod P)`; rank 0 bins every view
//!   and writes the file, taking the others' views as their hits
//!   ([`ndfi_ndf::ViewHits`]);
//! - **data-parallel** ([`Split::Data`]): process `r` holds only its
//!   [`Share`] of the particles (a contiguous run in file order). Every
//!   process samples every view over its share, keeping each sample's depth
//!   key, winner id and normal ([`ndfi_raycast::Depth`]); the view's pixel
//!   rows are cut into `P` [`tile_rows`], each process gathers its tile from
//!   all (one all-to-all) and keeps the nearest sample by `(key, id)`
//!   ([`ndfi_ndf::ViewHits::composite`]); rank 0 gathers the composited
//!   tiles and bins them. Histograms are never summed across processes, so
//!   a hidden sample is never counted.
//!
//! This crate without its `mpi` feature is the transport-free part (shares,
//! tiles, sampling a share, packing samples into words), which its tests
//! check by compositing several shares in one process. The `mpi` feature
//! adds [`job`], the MPI driver.

use std::ops::Range;

use ndfi_particles::{BoundingSphere, Checksum, ParticleSet};
use ndfi_raycast::{Camera, Depth, Scene};
use rayon::prelude::*;

pub use ndfi_particles::Share;

#[cfg(feature = "mpi")]
pub mod job;

/// How a distributed bake divides the work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    Views,
    Data,
}

impl Split {
    pub const ALL: [Split; 2] = [Split::Views, Split::Data];

    pub fn name(self) -> &'static str {
        match self {
            Split::Views => "views",
            Split::Data => "data",
        }
    }

    pub fn help(self) -> &'static str {
        match self {
            Split::Views => {
                "every process reads the whole dataset and samples every P-th view \
                 (fastest while the data fits each node)"
            }
            Split::Data => {
                "every process reads 1/P of the particles and samples every view over \
                 them; samples are composited by depth (for data larger than one node)"
            }
        }
    }
}

/// Pixel rows `⌊h·j/P⌋ .. ⌊h·(j+1)/P⌋` of a view `h` rows high: tile `j`
/// of `ranks`, the rows process `j` composites. The tiles cover `0..h` in
/// order.
pub fn tile_rows(h: u32, ranks: u32, j: u32) -> Range<u32> {
    let at = |j: u32| (h as u64 * j as u64 / ranks.max(1) as u64) as u32;
    at(j)..at(j + 1)
}

/// 32-bit words a packed sample takes: key, id, normal; then its albedo
/// with colour.
pub fn sample_words(color: bool) -> usize {
    if color {
        7
    } else {
        4
    }
}

/// One process's samples of a view over its share, every sample (misses
/// included), `S²` a pixel in sample order, pixels row-major, packed as
/// [`sample_words`] 32-bit words each: `Depth::key` bits, `Depth::id`,
/// the normal's two f32 bits, and with `albedo` (by share index) the hit
/// particle's albedo (zeros for a miss). Ids are global: the scene was
/// built with [`Scene::with_frame_ids`]. An empty scene misses everywhere.
pub fn share_samples(
    scene: &Scene,
    cam: &Camera,
    spp: u32,
    albedo: Option<&[[f32; 3]]>,
    first_id: u32,
) -> Vec<u32> {
    let (w, h) = (cam.width() as usize, cam.height());
    let s2 = spp as usize * spp as usize;
    let words = sample_words(albedo.is_some());
    let mut out = vec![0u32; w * h as usize * s2 * words];
    if scene.is_empty() {
        for sample in out.chunks_exact_mut(words) {
            pack(&Depth::MISS, None, sample);
        }
        return out;
    }
    let sampler = scene.sampler(cam, spp);
    let band = sampler.band_pixels().max(1) as usize;
    out.par_chunks_mut(band * w * s2 * words)
        .enumerate()
        .for_each(|(b, chunk)| {
            let y0 = (b * band) as u32;
            let rows = y0..y0 + (chunk.len() / (w * s2 * words)) as u32;
            sampler.view_depths(rows, &mut |x, y, depths| {
                let p = (y - y0) as usize * w + x as usize;
                let at = &mut chunk[p * s2 * words..(p + 1) * s2 * words];
                for (d, sample) in depths.iter().zip(at.chunks_exact_mut(words)) {
                    let color = albedo.map(|a| {
                        if d.is_hit() {
                            a[(d.id - first_id) as usize]
                        } else {
                            [0.0; 3]
                        }
                    });
                    pack(d, color, sample);
                }
            });
        });
    out
}

fn pack(d: &Depth, albedo: Option<[f32; 3]>, out: &mut [u32]) {
    out[0] = d.key.to_bits();
    out[1] = d.id;
    out[2] = d.normal[0].to_bits();
    out[3] = d.normal[1].to_bits();
    if let Some(a) = albedo {
        for (o, v) in out[4..7].iter_mut().zip(a) {
            *o = v.to_bits();
        }
    }
}

/// The samples and albedos of words packed by [`share_samples`].
pub fn unpack(words: &[u32], color: bool) -> (Vec<Depth>, Vec<[f32; 3]>) {
    let n = sample_words(color);
    let f = f32::from_bits;
    let depths = words
        .chunks_exact(n)
        .map(|w| Depth {
            key: f(w[0]),
            id: w[1],
            normal: [f(w[2]), f(w[3])],
        })
        .collect();
    let albedo = if color {
        words
            .chunks_exact(n)
            .map(|w| [f(w[4]), f(w[5]), f(w[6])])
            .collect()
    } else {
        Vec::new()
    };
    (depths, albedo)
}

/// The reducible parts of a share's framing: its sphere box (empty shares
/// give an inverted box, which the minimum and maximum ignore).
pub fn share_box(set: &ParticleSet) -> ([f64; 3], [f64; 3]) {
    if set.is_empty() {
        return ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    }
    let (lo, hi) = set.bounding_box();
    (lo.to_array(), hi.to_array())
}

/// The framing sphere of the whole from the box of all shares (their
/// element-wise minimum and maximum) and the largest of the shares'
/// [`ParticleSet::radius_about`] its centre: what
/// [`ParticleSet::bounding_sphere`] of the whole gives, bit for bit.
pub fn frame_of(lo: [f64; 3], hi: [f64; 3], radius: f64) -> BoundingSphere {
    let v = |a: [f64; 3]| ndfi_math::Vec3::new(a[0], a[1], a[2]);
    BoundingSphere {
        center: (v(lo) + v(hi)) * 0.5,
        radius,
    }
}

/// The centre [`frame_of`] gives for a box (what each share's radius is
/// taken about).
pub fn frame_center(lo: [f64; 3], hi: [f64; 3]) -> ndfi_math::Vec3 {
    frame_of(lo, hi, 0.0).center
}

/// One share's turn in the whole set's [`ParticleSet::checksum`]: phase
/// `0..4` takes its x, y, z, then radii, after the shares before it.
pub fn checksum_phase(set: &ParticleSet, phase: usize, state: &mut Checksum) {
    match phase {
        0 => state.eat(&set.x),
        1 => state.eat(&set.y),
        2 => state.eat(&set.z),
        _ => state.eat(&set.radii()),
    }
}

/// Phases of [`checksum_phase`].
pub const CHECKSUM_PHASES: usize = 4;

/// This process's peak resident memory in bytes (`VmHWM`), where the
/// system says (Linux); 0 elsewhere.
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
            let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kb * 1024)
        })
        .unwrap_or(0)
}

/// What a share says about [`ParticleSet::has_varying_colors`] of the whole:
/// `[non-empty, has per-particle colours, its lists agree with its first,
/// its first list has a colour, that colour's RGBA]`, as f32 for one
/// all-gather.
pub fn color_facts(set: &ParticleSet) -> [f32; 8] {
    let mut lists = set
        .lists
        .iter()
        .filter(|l| !l.range.is_empty())
        .map(|l| l.color);
    let first = lists.next().flatten();
    let uniform = lists.all(|c| c == first);
    let c = first.unwrap_or([0.0; 4]);
    let b = |v: bool| v as u8 as f32;
    [
        b(!set.is_empty()),
        b(set.color.is_some()),
        b(uniform),
        b(first.is_some()),
        c[0],
        c[1],
        c[2],
        c[3],
    ]
}

/// [`ParticleSet::has_varying_colors`] of the whole from every share's
/// [`color_facts`], in rank order.
pub fn colors_vary(facts: &[[f32; 8]]) -> bool {
    let nonempty: Vec<&[f32; 8]> = facts.iter().filter(|f| f[0] != 0.0).collect();
    if nonempty.iter().any(|f| f[1] != 0.0) {
        return true;
    }
    // The whole's first list is the first non-empty share's first list.
    let Some(first) = nonempty.first() else {
        return false;
    };
    first[3] != 0.0
        && nonempty
            .iter()
            .any(|f| f[2] == 0.0 || f[3..8] != first[3..8])
}
