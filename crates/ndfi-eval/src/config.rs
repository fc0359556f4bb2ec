//! The two sizes of the evaluation. `quick` runs in CI (dev profile, seconds);
//! the full run regenerates `docs/eval/` (release, minutes). Both exercise
//! the same code paths; only counts and resolutions differ.
//!
//! Each experiment has its own parameters, whose [`Default`] is the full
//! run's and whose `quick()` is CI's. E4 (mip consistency) has none of its
//! own: it measures E1's bake.

use ndfi::particles::synth::{Micro, SphereShell, SynthKind};

/// Parameters of every experiment.
#[derive(Clone, Debug)]
pub(crate) struct Config {
    pub quick: bool,
    pub seed: u64,
    /// Side of one montage cell in pixels (images are magnified by whole
    /// factors, nearest neighbour, to this side).
    pub cell: u32,
    pub e1: E1Config,
    pub e2: E2Config,
    pub e3: E3Config,
    pub e5: E5Config,
    pub e6: E6Config,
    pub e7: E7Config,
    pub e8: E8Config,
    pub e9: E9Config,
}

impl Config {
    pub fn new(quick: bool, seed: u64) -> Config {
        if !quick {
            return Config {
                quick,
                seed,
                cell: 256,
                e1: E1Config::default(),
                e2: E2Config::default(),
                e3: E3Config::default(),
                e5: E5Config::default(),
                e6: E6Config::default(),
                e7: E7Config::default(),
                e8: E8Config::default(),
                e9: E9Config::default(),
            };
        }
        Config {
            quick,
            seed,
            cell: 128,
            e1: E1Config::quick(),
            e2: E2Config::quick(),
            e3: E3Config::quick(),
            e5: E5Config::quick(),
            e6: E6Config::quick(),
            e7: E7Config::quick(),
            e8: E8Config::quick(),
            e9: E9Config::quick(),
        }
    }
}

/// E1/E4/E7: the dataset, the bake (level 0 side, S, B, V) and the volume
/// grid of the baseline. E5, E8 and E9 also use the dataset and B.
#[derive(Clone, Debug)]
pub(crate) struct E1Config {
    /// The dataset and its size; its name labels the tables.
    pub dataset: SynthKind,
    pub res: u32,
    pub spp: u32,
    pub bins: u32,
    pub volume_grid: u32,
}

/// The saw-tooth sphere of `n` particles, E1's dataset.
fn sawtooth_sphere(n: usize) -> SynthKind {
    SynthKind::SphereShell(SphereShell::new(Micro::SawTooth, n))
}

impl Default for E1Config {
    fn default() -> Self {
        E1Config {
            dataset: sawtooth_sphere(50_000),
            res: 256,
            spp: 8,
            bins: 8,
            volume_grid: 192,
        }
    }
}

impl E1Config {
    pub fn quick() -> Self {
        E1Config {
            dataset: sawtooth_sphere(12_000),
            res: 128,
            spp: 2,
            volume_grid: 48,
            ..Self::default()
        }
    }
}

/// E2: groove disc size, bake side and S; B runs over `bins`.
#[derive(Clone, Debug)]
pub(crate) struct E2Config {
    pub n: usize,
    pub res: u32,
    pub spp: u32,
    pub bins: [u32; 4],
}

impl Default for E2Config {
    fn default() -> Self {
        E2Config {
            n: 1_000_000,
            res: 128,
            spp: 8,
            bins: [4, 8, 16, 32],
        }
    }
}

impl E2Config {
    pub fn quick() -> Self {
        E2Config {
            n: 20_000,
            res: 32,
            spp: 4,
            ..Self::default()
        }
    }
}

/// E3: sphere size, side and S (the bake is at the compared side).
#[derive(Clone, Debug)]
pub(crate) struct E3Config {
    pub n: usize,
    pub res: u32,
    pub spp: u32,
    /// E3 uses finer bins than E1: at B 8 the binning error of the glossy
    /// highlight is about half the spheres' differences (measured).
    pub bins: u32,
}

impl Default for E3Config {
    fn default() -> Self {
        E3Config {
            n: 1_000_000,
            res: 32,
            spp: 16,
            bins: 16,
        }
    }
}

impl E3Config {
    pub fn quick() -> Self {
        E3Config {
            n: 40_000,
            res: 16,
            spp: 8,
            ..Self::default()
        }
    }
}

/// E5: bake side, S, views per side (upper hemisphere), frames, step.
#[derive(Clone, Debug)]
pub(crate) struct E5Config {
    pub res: u32,
    pub spp: u32,
    /// Samples per pixel side of E5's ground truth (converged, unlike the bake's).
    pub truth_spp: u32,
    pub views: u32,
    pub frames: usize,
    pub step_deg: f64,
}

impl Default for E5Config {
    fn default() -> Self {
        E5Config {
            res: 64,
            spp: 8,
            truth_spp: 24,
            views: 4,
            frames: 16,
            step_deg: 0.5,
        }
    }
}

impl E5Config {
    pub fn quick() -> Self {
        E5Config {
            res: 32,
            spp: 4,
            truth_spp: 16,
            ..Self::default()
        }
    }
}

/// E6: slab size, bake side and S; images are compared at level 1.
#[derive(Clone, Debug)]
pub(crate) struct E6Config {
    pub n: usize,
    pub res: u32,
    pub spp: u32,
    pub radius_scales: [f32; 3],
}

impl Default for E6Config {
    fn default() -> Self {
        E6Config {
            n: 1_000_000,
            res: 512,
            spp: 4,
            radius_scales: [0.5, 1.0, 1.5],
        }
    }
}

impl E6Config {
    pub fn quick() -> Self {
        E6Config {
            n: 20_000,
            res: 64,
            ..Self::default()
        }
    }
}

/// E7: the level of the E1 imposter shaded (a macro scale).
#[derive(Clone, Debug)]
pub(crate) struct E7Config {
    pub level: usize,
}

impl Default for E7Config {
    fn default() -> Self {
        E7Config { level: 3 }
    }
}

impl E7Config {
    pub fn quick() -> Self {
        Self::default()
    }
}

/// E8: bake side, S and views per side (full sphere), off-grid
/// orthographic directions, montage cell. E9 shares S and the cell.
#[derive(Clone, Debug)]
pub(crate) struct E8Config {
    pub res: u32,
    pub spp: u32,
    pub views: u32,
    pub directions: usize,
    pub cell: u32,
    /// E8's second dataset (and E9's first): the shocked slab, this many
    /// particles.
    pub slab_n: usize,
}

impl Default for E8Config {
    fn default() -> Self {
        E8Config {
            res: 256,
            spp: 4,
            views: 8,
            directions: 6,
            cell: 192,
            slab_n: 157_000,
        }
    }
}

impl E8Config {
    pub fn quick() -> Self {
        E8Config {
            res: 64,
            views: 4,
            directions: 4,
            cell: 96,
            slab_n: 20_000,
            ..Self::default()
        }
    }
}

/// E9: the image side.
#[derive(Clone, Debug)]
pub(crate) struct E9Config {
    pub res: u32,
}

impl Default for E9Config {
    fn default() -> Self {
        E9Config { res: 192 }
    }
}

impl E9Config {
    pub fn quick() -> Self {
        E9Config { res: 48 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e1_dataset_is_what_its_name_parses_to() {
        // The tables print the name; the name must give back the same set.
        for (quick, n) in [(false, 50_000), (true, 12_000)] {
            let cfg = Config::new(quick, 1);
            let parsed = SynthKind::parse(cfg.e1.dataset.name(), n).unwrap();
            assert_eq!(cfg.e1.dataset, parsed);
        }
    }
}
