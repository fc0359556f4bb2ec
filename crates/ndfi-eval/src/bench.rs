//! One dataset, one baked imposter and the renderers that the experiments
//! compare: direct 1-spp, NDF imposter, ground truth, and the volume baseline.

use std::path::{Path, PathBuf};

use ndfi::math::{Image, NormalMapping, Vec3};
use ndfi::metrics::{compare, Comparison};
use ndfi::ndf::{bake, render_imposter, view_camera, BakeParams, Imposter, MipChoice, ViewInterp};
use ndfi::particles::{BoundingSphere, ParticleSet};
use ndfi::raycast::{render, render_pyramid, Camera, ColorSource, Scene};
use ndfi::shade::{Brdf, DirectionalLight, Lighting, Phong};
use ndfi::volume::{render_volume, TransferFunction, Volume, VolumeParams};

use crate::error::{EvalError, Result};

/// A baked dataset, seen along one of its baked view directions.
pub(crate) struct Bench {
    pub frame: BoundingSphere,
    pub scene: Scene,
    pub imp: Imposter,
    pub spp: u32,
    /// The baked view direction every image of this bench is seen from.
    pub omega: Vec3,
    /// Index of that view in the file.
    pub view: usize,
    pub level_res: Vec<u32>,
    pub file_bytes: u64,
    path: PathBuf,
}

impl Bench {
    /// Bakes `set` with `params` into `path` and picks baked view `view`.
    pub fn bake(set: &ParticleSet, params: &BakeParams, path: &Path, view: usize) -> Result<Bench> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
        }
        let summary = bake(set, params, path, &|_, _| {})?;
        let imp = Imposter::open(path)?;
        let frame = imp.info().frame;
        let omega = imp.info().view_grid().directions()[view];
        Ok(Bench {
            frame,
            scene: Scene::with_frame(set, frame),
            imp,
            spp: params.spp,
            omega,
            view,
            level_res: summary.level_res,
            file_bytes: summary.file_bytes,
            path: path.to_path_buf(),
        })
    }

    pub fn camera(&self, res: u32) -> Camera {
        view_camera(self.frame, self.omega, res)
    }

    /// The ground truth of level `level`: the bake's `S×S` samples of every
    /// level-0 pixel, shaded exactly and box-filtered down to the level
    /// (`S²·4^level` samples a pixel).
    pub fn ground_truth(&self, level: usize, brdf: &dyn Brdf, lighting: &Lighting) -> Image {
        let cam = self.camera(self.level_res[level]);
        render_pyramid(
            &self.scene,
            &cam,
            self.spp,
            brdf,
            lighting,
            ColorSource::White,
            None,
            level as u32,
        )
        .pop()
        .expect("render_pyramid returns at least one level")
    }

    /// The imposter's level `level` at its own side, at the baked view.
    pub fn ndf(&self, level: usize, brdf: &dyn Brdf, lighting: &Lighting) -> Image {
        render_imposter(
            &self.imp,
            self.omega,
            self.level_res[level],
            brdf,
            lighting,
            MipChoice::Auto,
            ViewInterp::Nearest,
        )
    }

    /// Direct particle rendering: one sample at each pixel centre.
    pub fn direct(&self, level: usize, brdf: &dyn Brdf, lighting: &Lighting) -> Image {
        let cam = self.camera(self.level_res[level]);
        render(&self.scene, &cam, 1, brdf, lighting, ColorSource::White)
    }

    /// The volume baseline at level `level`'s side, with the camera of the
    /// other renderers and the default transfer function, one ray a pixel.
    pub fn volume(
        &self,
        volume: &Volume,
        level: usize,
        brdf: &dyn Brdf,
        lighting: &Lighting,
    ) -> Image {
        let cam = self.camera(self.level_res[level]);
        render_volume(volume, &cam, brdf, lighting, &TransferFunction::default())
    }

    /// Removes the imposter file (the bench must not be used afterwards).
    pub fn remove(self) -> Result<()> {
        let Bench { imp, path, .. } = self;
        drop(imp);
        std::fs::remove_file(&path).map_err(|e| EvalError::io(&path, e))
    }
}

/// The `ndfi-volume` baseline of `set` with `grid` voxels across the longest
/// axis of its bounding box, otherwise default parameters.
pub(crate) fn baseline_volume(set: &ParticleSet, grid: u32) -> Result<Volume> {
    let params = VolumeParams {
        grid: Some(grid),
        ..VolumeParams::default()
    };
    Ok(Volume::build(set, &params)?)
}

/// The glossy material of the evaluation: energy-normalised Phong, 60%
/// diffuse, 40% specular, shininess 20 (the highlight is what aliases).
pub fn glossy() -> Phong {
    Phong::normalized([0.6; 3], [0.4; 3], 20.0)
}

/// One directional light of irradiance 2.6 at `az_offset_deg` from the
/// view's azimuth and 35° elevation, ambient 0.03, transparent black
/// background (alpha is the coverage).
pub fn key_lighting(omega: Vec3, az_offset_deg: f64) -> Lighting {
    let az = omega.y.atan2(omega.x).to_degrees();
    Lighting::new(
        vec![DirectionalLight::from_az_el(
            az + az_offset_deg,
            35.0,
            [2.6; 3],
        )],
        [0.03; 3],
        [0.0; 4],
    )
}

/// Parameters of [`macro_comparison`].
#[derive(Clone, Debug, PartialEq)]
pub struct MacroSetup {
    /// Output side in pixels (at least 11, SSIM's window).
    pub res: u32,
    /// The imposter is baked at `res·2^levels` and shaded at level `levels`;
    /// the ground truth box-filters the same samples.
    pub levels: u32,
    /// Samples per level-0 pixel side.
    pub spp: u32,
    /// Normal bins per side.
    pub bins: u32,
    /// Folder for the temporary imposter file (removed again).
    pub work_dir: PathBuf,
}

/// Direct 1-spp, NDF imposter and ground truth of one dataset at one scale,
/// and the metrics of the first two against the ground truth.
#[derive(Clone, Debug)]
pub struct MacroComparison {
    pub direct: Image,
    pub ndf: Image,
    pub ground_truth: Image,
    pub direct_vs_truth: Comparison,
    pub ndf_vs_truth: Comparison,
    /// Particles per pixel at `res` (`ParticleSet::particles_per_pixel`).
    pub particles_per_pixel: f64,
    /// The view direction (a baked one: +x+y diagonal, horizontal).
    pub omega: Vec3,
    /// Ground-truth samples per output pixel.
    pub truth_spp: u64,
}

/// The side-by-side of `ndfi demo`: `set` baked at `res·2^levels` (2×2 full
/// sphere views, the glossy Phong of the evaluation, one key light), seen
/// along baked view 0 at `res`: the construction of E1's columns.
pub fn macro_comparison(set: &ParticleSet, setup: &MacroSetup) -> Result<MacroComparison> {
    let params = bake_params(setup.res << setup.levels, setup.spp, setup.bins, 2);
    let path = setup.work_dir.join("macro-comparison.ndf");
    let bench = Bench::bake(set, &params, &path, 0)?;
    let (brdf, lighting) = (glossy(), key_lighting(bench.omega, 50.0));
    let level = setup.levels as usize;
    let direct = bench.direct(level, &brdf, &lighting);
    let ndf = bench.ndf(level, &brdf, &lighting);
    let ground_truth = bench.ground_truth(level, &brdf, &lighting);
    let direct_vs_truth = compare(&ground_truth, &direct)?;
    let ndf_vs_truth = compare(&ground_truth, &ndf)?;
    let omega = bench.omega;
    let truth_spp = (setup.spp as u64).pow(2) << (2 * setup.levels);
    bench.remove()?;
    Ok(MacroComparison {
        direct,
        ndf,
        ground_truth,
        direct_vs_truth,
        ndf_vs_truth,
        particles_per_pixel: set.particles_per_pixel(setup.res),
        omega,
        truth_spp,
    })
}

/// Bake parameters of the evaluation: f32, thesis disc mapping, `views×views`
/// full-sphere grid (2: four horizontal views on the diagonals).
pub(crate) fn bake_params(res: u32, spp: u32, bins: u32, views: u32) -> BakeParams {
    BakeParams {
        res,
        views,
        bins,
        spp,
        source: "ndfi eval".into(),
        mapping: NormalMapping::Disc,
        ..BakeParams::default()
    }
}
