//! E5: temporal stability on a slow orbit. Aliasing shows as frame-to-frame
//! change far above the ground truth's.

use std::fmt::Write as _;

use ndfi::math::Image;
use ndfi::metrics::compare;
use ndfi::ndf::{render_imposter, view_camera, LiveNdf, LiveParams, MipChoice, ViewInterp};
use ndfi::raycast::{render, ColorSource};
use ndfi::shade::az_el_direction;

use crate::bench::{bake_params, glossy, key_lighting, Bench};
use crate::config::Config;
use crate::error::Result;
use crate::output::{num, sci, table, Output, Section};
use crate::{claims, Claim};

/// Direct rendering must flicker at least this many times the ground truth.
pub(crate) const DIRECT_MIN_RATIO: f64 = 2.0;
/// The view-exact live NDF must flicker like the ground truth: within this
/// factor of it either way. (A baked imposter's blend flickers far less
/// than the truth only because its cross-faded baked views barely move with
/// the camera; that ratio is reported, not claimed.)
pub(crate) const NDF_MAX_RATIO: f64 = 1.5;

pub(crate) struct TemporalResult {
    pub section: Section,
    pub claims: Vec<Claim>,
}

/// Mean |a − b| over the pixels' linear R, G, B.
fn mean_abs_change(a: &Image, b: &Image) -> f64 {
    let s: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            (0..3)
                .map(|c| (p[c] as f64 - q[c] as f64).abs())
                .sum::<f64>()
        })
        .sum();
    s / (3 * a.pixels.len()) as f64
}

/// `|a − b|·gain`, opaque, for display.
fn abs_diff(a: &Image, b: &Image, gain: f32) -> Image {
    let mut out = a.clone();
    for (o, q) in out.pixels.iter_mut().zip(&b.pixels) {
        for c in 0..3 {
            o[c] = (o[c] - q[c]).abs() * gain;
        }
        o[3] = 1.0;
    }
    out
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<TemporalResult> {
    let set = cfg.e1.dataset.generate(cfg.seed);
    let mut params = bake_params(cfg.e5.res, cfg.e5.spp, cfg.e1.bins, cfg.e5.views);
    params.hemisphere = true;
    // Start on the baked view nearest 30° elevation; the orbit then runs
    // between baked views, so view blending is exercised.
    let grid = ndfi::math::ViewGrid::new(cfg.e5.views, true);
    let start = grid
        .directions()
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let off = |z: f64| (z.clamp(-1.0, 1.0).asin().to_degrees() - 30.0).abs();
            off(a.1.z).total_cmp(&off(b.1.z))
        })
        .map(|(k, _)| k)
        .expect("at least one view");
    let bench = Bench::bake(&set, &params, &out.work_dir().join("e5.ndf"), start)?;
    let o = bench.omega;
    let az0 = o.y.atan2(o.x).to_degrees();
    let el0 = o.z.clamp(-1.0, 1.0).asin().to_degrees();
    let (brdf, light) = (glossy(), key_lighting(o, 50.0));
    let res = cfg.e5.res;
    const METHODS: [&str; 4] = [
        "direct 1-spp",
        "NDF imposter (blend)",
        "live NDF",
        "ground truth",
    ];
    const TRUTH: usize = 3;
    // The live NDF takes the ground truth's own samples, so the two differ
    // by binning alone and their flicker can be compared like for like (at
    // the bake's S it would flicker as an S×S render does); its bins are the
    // bake's default, equal-area.
    let live_params = LiveParams {
        bins: params.bins,
        spp: cfg.e5.truth_spp,
        mapping: LiveParams::default().mapping,
    };
    let mut frames: Vec<Vec<Image>> = vec![Vec::new(); METHODS.len()];
    let mut csv = Vec::new();
    let mut ndf_psnr = Vec::new();
    let mut live_psnr = Vec::new();
    for t in 0..cfg.e5.frames {
        let az = az0 + t as f64 * cfg.e5.step_deg;
        let omega = az_el_direction(az, el0);
        let cam = view_camera(bench.frame, omega, res);
        let imgs = [
            render(&bench.scene, &cam, 1, &brdf, &light, ColorSource::White),
            render_imposter(
                &bench.imp,
                omega,
                res,
                &brdf,
                &light,
                MipChoice::Auto,
                ViewInterp::Blend,
            ),
            LiveNdf::sample(&bench.scene, &cam, &live_params).shade(
                res,
                res,
                &brdf,
                &light,
                MipChoice::Auto,
            ),
            render(
                &bench.scene,
                &cam,
                cfg.e5.truth_spp,
                &brdf,
                &light,
                ColorSource::White,
            ),
        ];
        for (m, img) in imgs.iter().enumerate() {
            let change = frames[m].last().map(|p| mean_abs_change(p, img));
            let psnr = compare(&imgs[TRUTH], img)?.psnr_srgb;
            csv.push(vec![
                t.to_string(),
                num(az, 3),
                METHODS[m].to_string(),
                change.map_or(String::new(), sci),
                num(psnr, 3),
            ]);
            match m {
                1 => ndf_psnr.push(psnr),
                2 => live_psnr.push(psnr),
                _ => {}
            }
        }
        for (m, img) in imgs.into_iter().enumerate() {
            frames[m].push(img);
        }
    }
    out.csv(
        "e5_temporal",
        &[
            "frame",
            "azimuth_deg",
            "method",
            "mean_abs_change_from_previous",
            "psnr_vs_truth_db",
        ],
        &csv,
    )?;
    let flicker: Vec<f64> = frames
        .iter()
        .map(|f| {
            let s: f64 = f.windows(2).map(|w| mean_abs_change(&w[0], &w[1])).sum();
            s / (f.len() - 1) as f64
        })
        .collect();
    let truth = flicker[TRUTH];
    let (rd, rb, rl) = (flicker[0] / truth, flicker[1] / truth, flicker[2] / truth);
    let claims = vec![
        Claim {
            id: claims::DIRECT_FLICKERS.into(),
            statement: format!(
                "E5: direct 1-spp flicker ≥ {DIRECT_MIN_RATIO} × ground-truth flicker"
            ),
            measured: rd,
            threshold: DIRECT_MIN_RATIO,
            holds: rd >= DIRECT_MIN_RATIO,
            detail: format!(
                "mean abs change per frame: direct {:.3e}, truth {truth:.3e}",
                flicker[0]
            ),
        },
        Claim {
            id: claims::NDF_STABLE.into(),
            statement: format!(
                "E5: live NDF flicker within {NDF_MAX_RATIO}× of the ground truth's (either way)"
            ),
            measured: rl,
            threshold: NDF_MAX_RATIO,
            holds: (1.0 / NDF_MAX_RATIO..=NDF_MAX_RATIO).contains(&rl),
            detail: format!(
                "mean abs change per frame: live NDF {:.3e}, truth {truth:.3e}; baked blend \
                 {:.3e} ({rb:.3}×, not claimed: its views barely move with the camera)",
                flicker[2], flicker[1]
            ),
        },
    ];
    let gain = 10.0;
    let shown: Vec<Vec<Image>> = frames
        .iter()
        .map(|f| vec![f[0].clone(), f[1].clone(), abs_diff(&f[0], &f[1], gain)])
        .collect();
    let rows: Vec<Vec<&Image>> = shown.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e5_temporal", &rows, cfg.cell)?;
    bench.remove()?;

    let mut md = String::new();
    let _ = writeln!(md, "## E5 temporal stability\n");
    let _ = writeln!(
        md,
        "`{}` ({} particles, {} ppp at {res}²), an orbit of {} frames {}° apart in \
         azimuth starting at the baked view {start} (azimuth {az0:.1}°, elevation \
         {el0:.1}°); the light stays fixed in the world. Imposter: W {res} S {} B {}, \
         {}×{} upper-hemisphere views, `ViewInterp::Blend`. Ground truth: {} spp. \
         Live NDF: B {} equal-area bins (the bake's default) for exactly each \
         frame's camera, sampled with the ground \
         truth's {}×{} samples (so the two differ by binning alone). \
         Flicker is the mean over consecutive frame pairs of the mean |ΔRGB| \
         (linear). The baked imposter's flicker far *below* the ground truth's \
         is not a virtue: between baked views the blend cross-fades fixed images \
         instead of moving the surface, so the claim is made for the live NDF, \
         which should flicker like the ground truth. Mean PSNR against the \
         frame's ground truth: baked blend {:.2} dB, live NDF {:.2} dB. \
         CSV: `e5_temporal.csv`.\n",
        cfg.e1.dataset.name(),
        set.len(),
        num(set.particles_per_pixel(res), 1),
        cfg.e5.frames,
        cfg.e5.step_deg,
        cfg.e5.spp,
        cfg.e1.bins,
        cfg.e5.views,
        cfg.e5.views,
        cfg.e5.truth_spp * cfg.e5.truth_spp,
        cfg.e1.bins,
        cfg.e5.truth_spp,
        cfg.e5.truth_spp,
        ndf_psnr.iter().sum::<f64>() / ndf_psnr.len() as f64,
        live_psnr.iter().sum::<f64>() / live_psnr.len() as f64
    );
    let rows: Vec<Vec<String>> = METHODS
        .iter()
        .zip(&flicker)
        .map(|(m, f)| vec![m.to_string(), sci(*f), num(f / truth, 2)])
        .collect();
    md.push_str(&table(
        &["method", "flicker (mean abs change)", "× ground truth"].map(String::from),
        &rows,
    ));
    let _ = writeln!(
        md,
        "\n![E5 montage]({png})\n\n*Rows: direct 1-spp, NDF imposter (blend), live \
         NDF, ground truth. Columns: frame 0, frame 1 ({}° later), |frame 1 − frame 0| × {gain} \
         (linear). {res}² magnified to about {} px.*\n",
        cfg.e5.step_deg, cfg.cell
    );
    Ok(TemporalResult {
        section: ("E5".into(), md),
        claims,
    })
}
