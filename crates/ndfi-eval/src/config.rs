//! The two sizes of the evaluation. `quick` runs in CI (dev profile, seconds);
//! the full run regenerates `docs/eval/` (release, minutes). Both exercise
//! the same code paths; only counts and resolutions differ.

/// Parameters of every experiment.
#[derive(Clone, Debug)]
pub(crate) struct Config {
    pub quick: bool,
    pub seed: u64,
    /// Side of one montage cell in pixels (images are magnified by whole
    /// factors, nearest neighbour, to this side).
    pub cell: u32,
    /// E1/E4/E7: dataset, its size, the bake (level 0 side, S, B, V) and the
    /// volume grid of the baseline.
    pub e1_kind: &'static str,
    pub e1_n: usize,
    pub e1_res: u32,
    pub e1_spp: u32,
    pub e1_bins: u32,
    pub e1_volume_grid: u32,
    /// E7: the level of the E1 imposter shaded (a macro scale).
    pub e7_level: usize,
    /// E2: groove disc size, bake side and S; B runs over `e2_bins`.
    pub e2_n: usize,
    pub e2_res: u32,
    pub e2_spp: u32,
    pub e2_bins: [u32; 4],
    /// E3: sphere size, side and S (the bake is at the compared side).
    pub e3_n: usize,
    pub e3_res: u32,
    pub e3_spp: u32,
    /// E3 uses finer bins than E1: at B 8 the binning error of the glossy
    /// highlight is about half the spheres' differences (measured).
    pub e3_bins: u32,
    /// E5: bake side, S, views per side (upper hemisphere), frames, step.
    pub e5_res: u32,
    pub e5_spp: u32,
    /// Samples per pixel side of E5's ground truth (converged, unlike the bake's).
    pub e5_truth_spp: u32,
    pub e5_views: u32,
    pub e5_frames: usize,
    pub e5_step_deg: f64,
    /// E6: slab size, bake side and S; images are compared at level 1.
    pub e6_n: usize,
    pub e6_res: u32,
    pub e6_spp: u32,
    pub e6_radius_scales: [f32; 3],
    /// E8: bake side, S and views per side (full sphere), off-grid
    /// orthographic directions, montage cell.
    pub e8_res: u32,
    pub e8_spp: u32,
    pub e8_views: u32,
    pub e8_directions: usize,
    pub e8_cell: u32,
    /// E8's second dataset: the shocked slab, this many particles.
    pub e8_slab_n: usize,
    /// E9's image side.
    pub e9_res: u32,
}

impl Config {
    pub fn new(quick: bool, seed: u64) -> Config {
        let common = Config {
            quick,
            seed,
            cell: 256,
            e1_kind: "sphere-sawtooth",
            e1_n: 50_000,
            e1_res: 256,
            e1_spp: 8,
            e1_bins: 8,
            e1_volume_grid: 192,
            e7_level: 3,
            e2_n: 1_000_000,
            e2_res: 128,
            e2_spp: 8,
            e2_bins: [4, 8, 16, 32],
            e3_n: 1_000_000,
            e3_res: 32,
            e3_spp: 16,
            e3_bins: 16,
            e5_res: 64,
            e5_spp: 8,
            e5_truth_spp: 24,
            e5_views: 4,
            e5_frames: 16,
            e5_step_deg: 0.5,
            e6_n: 1_000_000,
            e6_res: 512,
            e6_spp: 4,
            e6_radius_scales: [0.5, 1.0, 1.5],
            e8_res: 256,
            e8_spp: 4,
            e8_views: 8,
            e8_directions: 6,
            e8_cell: 192,
            e8_slab_n: 157_000,
            e9_res: 192,
        };
        if !quick {
            return common;
        }
        Config {
            cell: 128,
            e1_n: 12_000,
            e1_res: 128,
            e1_spp: 2,
            e1_volume_grid: 48,
            e7_level: 3,
            e2_n: 20_000,
            e2_res: 32,
            e2_spp: 4,
            e3_n: 40_000,
            e3_res: 16,
            e3_spp: 8,
            e5_res: 32,
            e5_spp: 4,
            e5_truth_spp: 16,
            e6_n: 20_000,
            e6_res: 64,
            e6_spp: 4,
            e8_res: 64,
            e8_views: 4,
            e8_directions: 4,
            e8_cell: 96,
            e8_slab_n: 20_000,
            e9_res: 48,
            ..common
        }
    }
}
