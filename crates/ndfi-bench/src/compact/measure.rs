//! The two bake passes over a dataset: the PCA covariance, then every
//! candidate on every view.

use std::time::Instant;

use anyhow::Result;
use ndfi::math::{NormalBins, ViewGrid};
use ndfi::ndf::{bake_views, view_camera, BakeParams};
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render as render_truth, ColorSource, Scene};
use ndfi::shade::{bin_radiance, shade_slice_into, BinRadiance};

use super::codec::{encode, Codec};
use super::geom::{area_distribution, Geom};
use super::linear::{hsh_basis, Moments};
use super::metric::{
    conditions, halve, mip_error, psnr_images, psnr_of_delta, EXPONENTS, SHADED_LEVELS,
};
use super::quant::Quant;
use super::table::{db, median_worst, Row, Table};
use crate::report::MIB;

/// Sizes and the PCA components measured on a set.
#[derive(Clone, Debug)]
pub(super) struct Config {
    pub res: u32,
    pub views: u32,
    pub bins: u32,
    pub spp: u32,
    pub pca_k: Vec<usize>,
    pub hsh_orders: Vec<usize>,
    /// Candidates whose encoding is slow (the Gaussian fit) included.
    pub gauss: bool,
}

/// Every candidate on `set`: a first bake pass for the PCA covariance, a
/// second for the measurements.
pub(super) fn measure(set: &ParticleSet, label: &str, cfg: &Config) -> Result<Table> {
    let t_all = Instant::now();
    let scene = Scene::new(set);
    let params = BakeParams {
        res: cfg.res,
        views: cfg.views,
        bins: cfg.bins,
        spp: cfg.spp,
        source: label.into(),
        ..BakeParams::default()
    };
    let g = Geom::new(cfg.res, cfg.bins, cfg.spp);
    let b2 = g.b2();
    let bins = NormalBins::new(params.mapping, params.bins);
    let u = area_distribution(&bins);
    let directions = ViewGrid::new(params.views, params.hemisphere).directions();
    let frame = scene.frame();
    let nl = g.levels();

    // Pass 1: second moments over every pixel of every level of every view,
    // each weighted by the level-0 area it covers (4^l), so every level
    // counts as much as level 0 and its sampling noise does not dominate;
    // `NDFI_BENCH_COMPACT_PCA_FIT=pixels` weighs every pixel 1 instead.
    let area_weights = !matches!(
        std::env::var("NDFI_BENCH_COMPACT_PCA_FIT").as_deref(),
        Ok("pixels")
    );
    let t1 = Instant::now();
    let mut moments = Moments::new(b2);
    let mut nnz0 = (0u64, 0u64);
    bake_views(
        &scene,
        &params,
        None,
        &mut |_, slices: &[&[f32]]| {
            for (l, s) in slices[..nl].iter().enumerate() {
                moments.add_weighted(
                    s,
                    if area_weights {
                        4f64.powi(l as i32)
                    } else {
                        1.0
                    },
                );
            }
            for px in slices[0].chunks_exact(b2) {
                let nz = px.iter().filter(|&&v| v != 0.0).count() as u64;
                if nz > 0 {
                    nnz0.0 += 1;
                    nnz0.1 += nz;
                }
            }
            Ok(())
        },
        &|_, _| {},
    )?;
    let pca_secs = t1.elapsed().as_secs_f64();
    let mut codecs = vec![
        Codec::DenseF32,
        Codec::DenseF16,
        Codec::Sparse,
        Codec::SparseLevel0 { samples: false },
        Codec::SparseLevel0 { samples: true },
    ];
    let mut kept = Vec::new();
    for &k in &cfg.pca_k {
        let k = k.min(b2 - 1);
        let (basis, values) = moments.pca(&u, k);
        let all: f64 = values.iter().filter(|v| **v > 0.0).sum();
        let top: f64 = values.iter().take(basis.k).sum();
        kept.push(format!(
            "K {}: {:.1}%",
            basis.k,
            100.0 * top / all.max(1e-300)
        ));
        for quant in [Quant::F16, Quant::Q8Tile] {
            codecs.push(Codec::Linear {
                name: "PCA".into(),
                basis: basis.clone(),
                quant,
            });
        }
    }
    for &order in &cfg.hsh_orders {
        let basis = hsh_basis(&bins, order);
        let quants: &[Quant] = if Some(&order) == cfg.hsh_orders.last() {
            &[Quant::F16, Quant::Q8Tile]
        } else {
            &[Quant::F16]
        };
        for &quant in quants {
            codecs.push(Codec::Linear {
                name: format!("HSH order {order}"),
                basis: basis.clone(),
                quant,
            });
        }
    }
    codecs.push(Codec::Lean);
    if cfg.gauss {
        codecs.push(Codec::Gauss);
    }
    let shaded: Vec<usize> = SHADED_LEVELS.iter().copied().filter(|&l| l < nl).collect();
    let mut rows: Vec<Row> = codecs
        .iter()
        .map(|c| Row {
            name: c.name(),
            bytes: 0,
            masked: c.pixel_bytes(&g, 0).map(|_| 0.0),
            secs: 0.0,
            psnr: vec![Vec::new(); shaded.len()],
            mip_err: c.linear().then_some(0.0),
            lin_err: 0.0,
            exact: true,
            by_exponent: vec![Vec::new(); EXPONENTS.len()],
            gt_psnr: vec![Vec::new(); shaded.len()],
            gt_loss: vec![Vec::new(); shaded.len()],
        })
        .collect();

    // Pass 2: every candidate on every view.
    let t2 = Instant::now();
    let mut shade_secs = 0.0;
    let mut gt_secs = 0.0;
    let gt_step = (directions.len() / 4).max(1);
    let mut dense_gt: Vec<Vec<f64>> = vec![Vec::new(); SHADED_LEVELS.len()];
    bake_views(
        &scene,
        &params,
        None,
        &mut |k, slices: &[&[f32]]| {
            let levels = &slices[..nl];
            let cam = view_camera(frame, directions[k], params.res);
            let vb = cam.basis();
            let vframe = [vb.right, vb.up, vb.omega];
            let conds = conditions(vframe);
            let rads: Vec<BinRadiance> = conds
                .iter()
                .map(|(brdf, light)| bin_radiance(&bins, vframe, brdf, light, [1.0; 3]))
                .collect();
            // Ground truth of the same samples on every `gt_step`-th view,
            // each shaded level's side by 2×2 means of level 0's.
            let gt: Option<Vec<Vec<Vec<[f32; 4]>>>> = (k % gt_step == 0).then(|| {
                let t = Instant::now();
                let out = conds
                    .iter()
                    .map(|(brdf, light)| {
                        let img =
                            render_truth(&scene, &cam, params.spp, brdf, light, ColorSource::White);
                        let mut lv = vec![img.pixels];
                        for l in 1..nl {
                            let h = halve(&lv[l - 1], g.sides[l - 1]);
                            lv.push(h);
                        }
                        shaded.iter().map(|&l| lv[l].clone()).collect()
                    })
                    .collect();
                gt_secs += t.elapsed().as_secs_f64();
                out
            });
            let covered: Vec<Vec<bool>> = shaded
                .iter()
                .map(|&l| {
                    levels[l]
                        .chunks_exact(b2)
                        .map(|px| px.iter().any(|&v| v != 0.0))
                        .collect()
                })
                .collect();
            let covered_all: Vec<usize> = levels
                .iter()
                .map(|s| {
                    s.chunks_exact(b2)
                        .filter(|px| px.iter().any(|&v| v != 0.0))
                        .count()
                })
                .collect();
            for (ci, (codec, row)) in codecs.iter().zip(&mut rows).enumerate() {
                if let Some(m) = row.masked.as_mut() {
                    for (l, &c) in covered_all.iter().enumerate() {
                        let per = codec.pixel_bytes(&g, l).expect("fixed form");
                        *m += c as f64 * per + g.pixels(l).div_ceil(8) as f64;
                    }
                }
                let need: Vec<bool> = (0..nl)
                    .map(|l| codec.linear() || shaded.contains(&l))
                    .collect();
                let enc = encode(codec, &g, &bins, levels, &need);
                row.bytes += enc.bytes;
                row.secs += enc.secs;
                row.lin_err = row.lin_err.max(enc.lin_err);
                if let Some(m) = row.mip_err.as_mut() {
                    *m = m.max(mip_error(&g, &enc.decoded));
                }
                let t = Instant::now();
                for (i, &l) in shaded.iter().enumerate() {
                    let dec = enc.decoded[l].as_ref().expect("decoded");
                    let same = dec
                        .iter()
                        .zip(levels[l])
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    let p = if same {
                        let n = if covered[i].iter().any(|&c| c) {
                            rads.len()
                        } else {
                            0
                        };
                        vec![f64::INFINITY; n]
                    } else {
                        row.exact = false;
                        psnr_of_delta(dec, levels[l], b2, &rads, &covered[i])
                    };
                    if i == 0 {
                        for (r, &v) in p.iter().enumerate() {
                            row.by_exponent[r % EXPONENTS.len()].push(v);
                        }
                    }
                    row.psnr[i].extend(p);
                    if let (Some(gt), true) = (&gt, covered[i].iter().any(|&c| c)) {
                        // Against the ground truth: dense f32 (the first
                        // row, so its PSNRs are kept) and this candidate.
                        let w = g.sides[l];
                        let mut img = vec![[0.0f32; 4]; w * w];
                        let start = dense_gt[i].len() - if ci == 0 { 0 } else { rads.len() };
                        for (r, rad) in rads.iter().enumerate() {
                            shade_slice_into(dec, w, rad, [0.0; 4], &mut img);
                            let p = psnr_images(&img, &gt[r][i], &covered[i]);
                            if ci == 0 {
                                dense_gt[i].push(p);
                            }
                            let base = dense_gt[i][start + r];
                            row.gt_loss[i].push(base - p);
                            row.gt_psnr[i].push(p);
                        }
                    }
                }
                shade_secs += t.elapsed().as_secs_f64();
            }
            Ok(())
        },
        &|_, _| {},
    )?;
    let pass2 = t2.elapsed().as_secs_f64();
    let truth: Vec<String> = shaded
        .iter()
        .zip(&dense_gt)
        .map(|(l, p)| {
            let (m, w) = median_worst(p);
            format!("L{l} {} / {} dB", db(m), db(w))
        })
        .collect();
    let views = directions.len() as u64;
    let w0 = g.pixels(0) as u64 * views;
    let notes = vec![
        format!(
            "level 0: {:.1}% of pixels covered, {:.2} non-zero bins per covered pixel (of {b2}); dense f32 {:.1} MiB",
            100.0 * nnz0.0 as f64 / w0 as f64,
            nnz0.1 as f64 / nnz0.0.max(1) as f64,
            (g.dense_bytes(4) * views) as f64 / MIB
        ),
        format!(
            "PCA fitted on every pixel of every level of all {} views, {} ({} covered pixels; first bake pass {:.1} s); variance kept {}",
            views,
            if area_weights { "each weighted by the level-0 area it covers (4^l)" } else { "each weighted 1" },
            moments.pixels,
            pca_secs,
            kept.join(", ")
        ),
        format!(
            "ground truth (the bake's own samples shaded one by one, `ndfi_raycast::render`; coarser levels by 2×2 means) on views {} ({} images each level): dense f32 against it {}; \"dB lost\" is dense f32's PSNR against the truth minus the candidate's, per image",
            (0..directions.len()).step_by(gt_step).map(|k| k.to_string()).collect::<Vec<_>>().join(", "),
            dense_gt.first().map_or(0, Vec::len),
            truth.join(", ")
        ),
        format!(
            "wall: {:.0} s in all, of which pass 2 {:.0} s ({:.0} s shading the {} images per candidate, {:.0} s rendering the truth)",
            t_all.elapsed().as_secs_f64(),
            pass2,
            shade_secs,
            rows.first().map_or(0, |r| r.psnr.iter().map(Vec::len).sum::<usize>()),
            gt_secs
        ),
    ];
    Ok(Table {
        title: format!(
            "compact: {} {label} particles, W {} V {} B {} S {}",
            set.len(),
            cfg.res,
            cfg.views,
            cfg.bins,
            cfg.spp
        ),
        shaded: shaded.iter().map(|&l| (l, g.sides[l])).collect(),
        rows,
        notes,
    })
}
