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
//!   rows are cut into `P` [`tile_rows`], each process gathers the hits of
//!   its tile from all (one all-to-all) and keeps the nearest sample by
//!   `(key, id)` ([`TileMerge`]); rank 0 gathers the composited
//!   tiles and bins them. Histograms are never summed across processes, so
//!   a hidden sample is never counted.
//!
//! This crate without its `mpi` feature is the transport-free part (shares,
//! tiles, sampling a share, packing and merging hits), which its tests
//! check by compositing several shares in one process. The `mpi` feature
//! adds [`job`], the MPI driver.

#![forbid(unsafe_code)]

use std::ops::Range;

use ndfi_ndf::ViewHits;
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

/// Which rank samples each view in the view split: view `k` goes to rank
/// `k mod P`. (Rank 0 also bins every view and writes the file; giving it
/// a quarter or 1.5× of the others' views measured slower on the 1M slab at
/// P = 2, 2.07 s and 2.04 s against 1.75 s.)
pub fn view_owners(views: usize, ranks: u32) -> Vec<u32> {
    (0..views)
        .map(|k| (k % ranks.max(1) as usize) as u32)
        .collect()
}

/// Pixel rows `⌊h·j/P⌋ .. ⌊h·(j+1)/P⌋` of a view `h` rows high: tile `j`
/// of `ranks`, the rows process `j` composites. The tiles cover `0..h` in
/// order.
pub fn tile_rows(h: u32, ranks: u32, j: u32) -> Range<u32> {
    let at = |j: u32| (h as u64 * j as u64 / ranks.max(1) as u64) as u32;
    at(j)..at(j + 1)
}

/// 32-bit words a packed hit takes: its sample index in the view, then
/// [`Depth`]'s key bits, id and the normal's two f32 bits, then with colour
/// its albedo's three.
pub fn hit_words(color: bool) -> usize {
    if color {
        8
    } else {
        5
    }
}

/// One process's hits of a view over its share, packed as [`hit_words`]
/// each, in sample order (pixels row-major, `S²` samples a pixel): only
/// the samples that hit a sphere of the share, which is what the other
/// processes need to composite (most samples of a share miss). Ids are
/// global (the scene was built with [`Scene::with_frame_ids`]); `albedo`
/// is by share index. An empty scene has no hits.
pub fn share_hits(
    scene: &Scene,
    cam: &Camera,
    spp: u32,
    albedo: Option<&[[f32; 3]]>,
    first_id: u32,
) -> Vec<u32> {
    if scene.is_empty() {
        return Vec::new();
    }
    let (w, h) = (cam.width(), cam.height());
    let s2 = spp * spp;
    let sampler = scene.sampler(cam, spp);
    let band = sampler.band_pixels().max(1);
    let bands: Vec<Vec<u32>> = (0..h.div_ceil(band))
        .into_par_iter()
        .map(|b| {
            let mut out = Vec::new();
            let rows = b * band..((b + 1) * band).min(h);
            sampler.view_depths(rows, &mut |x, y, depths| {
                let first = (y * w + x) * s2;
                for (i, d) in depths.iter().enumerate().filter(|(_, d)| d.is_hit()) {
                    out.extend([
                        first + i as u32,
                        d.key.to_bits(),
                        d.id,
                        d.normal[0].to_bits(),
                        d.normal[1].to_bits(),
                    ]);
                    if let Some(a) = albedo {
                        out.extend(a[(d.id - first_id) as usize].map(f32::to_bits));
                    }
                }
            });
            out
        })
        .collect();
    bands.concat()
}

/// Where each tile's hits lie in `packed` ([`share_hits`]' order): word
/// ranges, one per tile of [`tile_rows`].
pub fn tile_ranges(
    packed: &[u32],
    color: bool,
    cam: &Camera,
    spp: u32,
    ranks: u32,
) -> Vec<Range<usize>> {
    let n = hit_words(color);
    let hits = packed.len() / n;
    let per_row = cam.width() * spp * spp;
    let start = |j: u32| {
        let first = tile_rows(cam.height(), ranks, j).start * per_row;
        // Sample indices ascend, so a tile's hits are one run.
        let mut lo = 0;
        let mut hi = hits;
        while lo < hi {
            let mid = (lo + hi) / 2;
            if packed[mid * n] < first {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo * n
    };
    (0..ranks)
        .map(|j| {
            start(j)..if j + 1 == ranks {
                hits * n
            } else {
                start(j + 1)
            }
        })
        .collect()
}

/// The nearest sample of every process at each sample of one tile: each
/// sample keeps the least `(key, id)` of the hits merged into it
/// ([`Depth::wins_over`], a strict order on distinct ids, so the order in
/// which processes' hits arrive does not matter). Kept between views.
#[derive(Default)]
pub struct TileMerge {
    /// First sample index of the tile in its view.
    first: usize,
    rows: Range<u32>,
    depths: Vec<Depth>,
    albedo: Vec<[f32; 3]>,
}

impl TileMerge {
    /// Empties it for tile `rows` of a view of `cam` at `spp`.
    pub fn reset(&mut self, cam: &Camera, spp: u32, rows: Range<u32>, color: bool) {
        let per_row = (cam.width() * spp * spp) as usize;
        let samples = rows.len() * per_row;
        self.first = rows.start as usize * per_row;
        self.rows = rows;
        self.depths.clear();
        self.depths.resize(samples, Depth::MISS);
        self.albedo.clear();
        if color {
            self.albedo.resize(samples, [0.0; 3]);
        }
    }

    /// Takes one process's packed hits of this tile.
    ///
    /// # Errors
    /// Words that are not whole hits, or a sample outside the tile.
    pub fn merge(&mut self, packed: &[u32]) -> Result<(), String> {
        let color = !self.albedo.is_empty();
        let n = hit_words(color);
        if !packed.len().is_multiple_of(n) {
            return Err(format!("{} words are not whole hits of {n}", packed.len()));
        }
        let f = f32::from_bits;
        for hit in packed.chunks_exact(n) {
            let i = (hit[0] as usize)
                .checked_sub(self.first)
                .filter(|&i| i < self.depths.len())
                .ok_or_else(|| format!("sample {} is outside the tile", hit[0]))?;
            let d = Depth {
                key: f(hit[1]),
                id: hit[2],
                normal: [f(hit[3]), f(hit[4])],
            };
            if d.wins_over(&self.depths[i]) {
                self.depths[i] = d;
                if color {
                    self.albedo[i] = [f(hit[5]), f(hit[6]), f(hit[7])];
                }
            }
        }
        Ok(())
    }

    /// The tile's composited hits.
    pub fn hits(&self, cam: Camera, spp: u32) -> ndfi_ndf::Result<ViewHits> {
        let albedo = (!self.albedo.is_empty()).then_some(&self.albedo[..]);
        ViewHits::from_samples(cam, spp, self.rows.clone(), &self.depths, albedo)
    }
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

/// What a share says about [`ParticleSet::uniform_color`] of the whole:
/// `[non-empty, its colour is uniform, that colour's RGB]`, as f32 for one
/// all-gather.
pub fn color_facts(set: &ParticleSet) -> [f32; 5] {
    let c = set.uniform_color();
    let [r, g, b] = c.unwrap_or([0.0; 3]);
    let t = |v: bool| v as u8 as f32;
    [t(!set.is_empty()), t(c.is_some()), r, g, b]
}

/// [`ParticleSet::uniform_color`] of the whole from every share's
/// [`color_facts`]: the colour every non-empty share has, if they agree.
pub fn uniform_color(facts: &[[f32; 5]]) -> Option<[f32; 3]> {
    let mut shares = facts.iter().filter(|f| f[0] != 0.0);
    let Some(first) = shares.next() else {
        return Some([1.0; 3]);
    };
    let agree = first[1] != 0.0 && shares.all(|f| f[1] != 0.0 && f[2..] == first[2..]);
    agree.then_some([first[2], first[3], first[4]])
}

/// [`ParticleSet::has_varying_colors`] of the whole from every share's
/// [`color_facts`].
pub fn colors_vary(facts: &[[f32; 5]]) -> bool {
    uniform_color(facts).is_none()
}
