//! E3: the four micro-geometry spheres at macro scale (thesis Fig. 3.5).
//! Their ground truths differ from one another; the NDF imposter must
//! reproduce each, i.e. its error must be far below those differences. The
//! volume baseline is measured the same way, to show what its grid smooths.

use std::fmt::Write as _;

use ndfi::math::Image;
use ndfi::metrics::{compare, Comparison};
use ndfi::particles::synth::SynthKind;

use crate::bench::{bake_params, baseline_volume, glossy, key_lighting, Bench};
use crate::config::Config;
use crate::error::Result;
use crate::output::{metric_fields, num, sci, table, Output, Section, METRIC_HEADER};
use crate::{claims, Claim};

/// Accepted relative error of the imposter's difference image between two
/// spheres: `RMSE((NDF_i − NDF_j) − (truth_i − truth_j)) / RMSE(truth_i − truth_j)`.
pub(crate) const MICRO_MAX_RATIO: f64 = 0.5;

/// Voxels of the volume baseline per output pixel across the sphere: finer
/// than the pixel, so what it loses is the grid's smoothing of the relief,
/// not a coarser image.
const VOLUME_VOXELS_PER_PIXEL: u32 = 4;

/// RMSE over linear R, G, B of `(a − b) − (c − d)`.
fn rmse_of_difference(a: &Image, b: &Image, c: &Image, d: &Image) -> f64 {
    let mut s = 0.0;
    for k in 0..a.pixels.len() {
        for ch in 0..3 {
            let v = |i: &Image| i.pixels[k][ch] as f64;
            s += ((v(a) - v(b)) - (v(c) - v(d))).powi(2);
        }
    }
    (s / (3 * a.pixels.len()) as f64).sqrt()
}

const KINDS: [&str; 4] = [
    "sphere-smooth",
    "sphere-checker",
    "sphere-sawtooth",
    "sphere-vgroove",
];

pub(crate) struct MicroResult {
    pub section: Section,
    pub claim: Claim,
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<MicroResult> {
    let brdf = glossy();
    let mut truths = Vec::new();
    let mut ndfs = Vec::new();
    let mut directs = Vec::new();
    let mut volumes = Vec::new();
    let volume_grid = VOLUME_VOXELS_PER_PIXEL * cfg.e3.res;
    let mut ppp = 0.0;
    let mut counts = Vec::new();
    for kind in KINDS {
        let set = SynthKind::parse(kind, cfg.e3.n)?.generate(cfg.seed);
        ppp = set.particles_per_pixel(cfg.e3.res);
        counts.push(set.len());
        let params = bake_params(cfg.e3.res, cfg.e3.spp, cfg.e3.bins, 2);
        let path = out.work_dir().join(format!("e3-{kind}.ndf"));
        let bench = Bench::bake(&set, &params, &path, 0)?;
        let light = key_lighting(bench.omega, 50.0);
        truths.push(bench.ground_truth(0, &brdf, &light));
        ndfs.push(bench.ndf(0, &brdf, &light));
        directs.push(bench.direct(0, &brdf, &light));
        let volume = baseline_volume(&set, volume_grid)?;
        volumes.push(bench.volume(&volume, 0, &brdf, &light));
        bench.remove()?;
    }
    let mut csv = Vec::new();
    let mut push = |a: &str, b: &str, what: &str, c: &Comparison| {
        let mut row = vec![a.to_string(), b.to_string(), what.to_string()];
        row.extend(metric_fields(c));
        csv.push(row);
    };
    // Per sphere: (NDF, volume) against the ground truth.
    let mut self_err: Vec<(Comparison, Comparison)> = Vec::new();
    for (i, kind) in KINDS.iter().enumerate() {
        let nd = compare(&truths[i], &ndfs[i])?;
        let vo = compare(&truths[i], &volumes[i])?;
        push(kind, kind, "ndf-vs-truth", &nd);
        push(kind, kind, "volume-vs-truth", &vo);
        self_err.push((nd, vo));
    }
    // Pairwise: truth_i vs truth_j, ndf_i vs ndf_j and volume_i vs volume_j.
    let mut worst_rel: f64 = 0.0;
    let mut worst_vol_rel: f64 = 0.0;
    let mut pair_rows = Vec::new();
    for i in 0..KINDS.len() {
        for j in i + 1..KINDS.len() {
            let gt = compare(&truths[i], &truths[j])?;
            let nd = compare(&ndfs[i], &ndfs[j])?;
            push(KINDS[i], KINDS[j], "truth-vs-truth", &gt);
            push(KINDS[i], KINDS[j], "ndf-vs-ndf", &nd);
            push(
                KINDS[i],
                KINDS[j],
                "volume-vs-volume",
                &compare(&volumes[i], &volumes[j])?,
            );
            let rel_to_truth = |imgs: &[Image]| {
                rmse_of_difference(&imgs[i], &imgs[j], &truths[i], &truths[j]) / gt.rmse_linear
            };
            let (rel, vol_rel) = (rel_to_truth(&ndfs), rel_to_truth(&volumes));
            worst_rel = worst_rel.max(rel);
            worst_vol_rel = worst_vol_rel.max(vol_rel);
            pair_rows.push(vec![
                format!("{} vs {}", short(KINDS[i]), short(KINDS[j])),
                sci(gt.rmse_linear),
                num(gt.psnr_srgb, 2),
                sci(nd.rmse_linear),
                num(nd.psnr_srgb, 2),
                num(rel, 3),
                num(vol_rel, 3),
            ]);
        }
    }
    let mut header = vec!["a", "b", "pair"];
    header.extend(METRIC_HEADER);
    out.csv("e3_micro_geometry", &header, &csv)?;
    let worst_self = self_err
        .iter()
        .map(|(nd, _)| nd.rmse_linear)
        .fold(0.0, f64::max);
    let claim = Claim {
        id: claims::MICRO_GEOMETRY_REPRODUCED.into(),
        statement: format!(
            "E3: for every pair of spheres, RMSE((NDF_i − NDF_j) − (truth_i − truth_j)) ≤ {MICRO_MAX_RATIO} × RMSE(truth_i − truth_j)"
        ),
        measured: worst_rel,
        threshold: MICRO_MAX_RATIO,
        holds: worst_rel <= MICRO_MAX_RATIO,
        detail: format!("worst per-sphere RMSE(NDF, truth) {worst_self:.3e}"),
    };
    let rows: Vec<Vec<&Image>> = [&directs, &ndfs, &volumes, &truths]
        .iter()
        .map(|r| r.iter().collect())
        .collect();
    let png = out.montage("e3_micro_geometry", &rows, cfg.cell)?;

    let mut md = String::new();
    let _ = writeln!(md, "## E3 micro-geometry (thesis Fig. 3.5)\n");
    let _ = writeln!(
        md,
        "The four spheres ({} particles) at {}² ({} ppp; the patterns repeat every \
         8 particle spacings), seen along a horizontal baked view. Bake W {} S {} B \
         {}; each compared at level 0 with the ground truth of the same samples. \
         The spheres differ only in sub-pixel relief, yet their ground truths \
         differ; the imposter keeps those differences. Volume: `ndfi-volume` \
         baseline, {}³ grid ({VOLUME_VOXELS_PER_PIXEL} voxels a pixel), default \
         transfer function, one ray per pixel. CSV: `e3_micro_geometry.csv`.\n",
        counts
            .iter()
            .map(|n| n.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        cfg.e3.res,
        num(ppp, 0),
        cfg.e3.res,
        cfg.e3.spp,
        cfg.e3.bins,
        volume_grid
    );
    let self_rows: Vec<Vec<String>> = KINDS
        .iter()
        .zip(&self_err)
        .map(|(k, (nd, vo))| {
            vec![
                short(k).to_string(),
                sci(nd.rmse_linear),
                num(nd.psnr_srgb, 2),
                num(nd.flip_mean, 4),
                sci(vo.rmse_linear),
                num(vo.psnr_srgb, 2),
                num(vo.flip_mean, 4),
            ]
        })
        .collect();
    let _ = writeln!(
        md,
        "**NDF imposter and volume against the sphere's ground truth**\n"
    );
    md.push_str(&table(
        &[
            "sphere",
            "NDF RMSE",
            "NDF PSNR",
            "NDF FLIP",
            "volume RMSE",
            "volume PSNR",
            "volume FLIP",
        ]
        .map(String::from),
        &self_rows,
    ));
    let _ = writeln!(
        md,
        "\n**Between spheres** (*difference error* = RMSE((NDF_i − NDF_j) − \
         (truth_i − truth_j)) / RMSE(truth_i − truth_j): how well the imposter \
         reproduces that difference; 0 is exact; the same with the volume in \
         place of NDF in the last column)\n"
    );
    md.push_str(&table(
        &[
            "pair",
            "truth RMSE",
            "truth PSNR",
            "NDF RMSE",
            "NDF PSNR",
            "difference error",
            "volume difference error",
        ]
        .map(String::from),
        &pair_rows,
    ));
    let _ = writeln!(
        md,
        "\nWorst difference error over the pairs: volume {}, NDF imposter {}.",
        num(worst_vol_rel, 3),
        num(worst_rel, 3)
    );
    let _ = writeln!(
        md,
        "\n![E3 montage]({png})\n\n*Rows: direct 1-spp, NDF imposter, volume \
         baseline, ground truth. \
         Columns: smooth, checkerboard, saw tooth, V-groove. {}² magnified to about \
         {} px.*\n",
        cfg.e3.res, cfg.cell
    );
    Ok(MicroResult {
        section: ("E3".into(), md),
        claim,
    })
}

fn short(kind: &str) -> &str {
    kind.trim_start_matches("sphere-")
}
