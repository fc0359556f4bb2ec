//! E8: off the view grid. A baked imposter is exact only at its baked
//! directions; the live NDF is exact for any camera. On E1's dataset and on
//! the shocked slab (the MD case the method is for), seeded random
//! directions between baked views (orthographic) and a perspective camera
//! are rendered by baked nearest, baked blend, the live NDF and direct
//! 1-spp, each compared with the ground truth of the live NDF's own `S×S`
//! samples, so the live NDF's error is binning alone. The binning error of
//! the bake at its own views is the yardstick.

use std::fmt::Write as _;

use ndfi::math::{Image, NormalMapping, SplitMix64, Vec3};
use ndfi::metrics::compare;
use ndfi::ndf::{render_imposter, BakeParams, LiveNdf, LiveParams, MipChoice, ViewInterp};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render, Camera, ColorSource, ViewBasis};

use crate::bench::{bake_params, glossy, key_lighting, Bench};
use crate::config::Config;
use crate::error::Result;
use crate::output::{num, table, Output, Section};
use crate::{claims, Claim};

/// The live NDF must beat baked nearest off-grid by at least this (mean
/// PSNR over the directions, dB).
pub(crate) const LIVE_OVER_NEAREST_DB: f64 = 10.0;
/// "Within binning error": the worst live image at most this far (dB)
/// below its dataset's worst baked view, seen at the bake's own views.
pub(crate) const BINNING_SLACK_DB: f64 = 1.0;

pub(crate) struct OffGridResult {
    pub section: Section,
    pub claims: Vec<Claim>,
}

const METHODS: [&str; 4] = ["baked nearest", "baked blend", "live NDF", "direct 1-spp"];

/// A seeded direction at least `min_deg` from every baked one.
fn between_views(rng: &mut SplitMix64, baked: &[Vec3], min_deg: f64) -> Vec3 {
    loop {
        let v = rng.next_unit_vector();
        let nearest = baked
            .iter()
            .map(|b| b.dot(v).clamp(-1.0, 1.0).acos().to_degrees())
            .fold(f64::INFINITY, f64::min);
        if nearest >= min_deg {
            return v;
        }
    }
}

/// [`num`], or "n/a" where a method has no image.
fn or_na(v: f64, digits: usize) -> String {
    if v.is_nan() {
        "n/a".into()
    } else {
        num(v, digits)
    }
}

/// One dataset's measurements: PSNR and FLIP per method and camera (NaN
/// where a method has no image), and the bake's PSNR at its own views.
struct Measured {
    name: String,
    particles: usize,
    psnr: Vec<Vec<f64>>,
    flip: Vec<Vec<f64>>,
    /// Mean and worst PSNR of the bake at its own views.
    on_grid: f64,
    on_grid_worst: f64,
}

fn mean(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    f.iter().sum::<f64>() / f.len() as f64
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<OffGridResult> {
    let datasets = [
        (cfg.e1.dataset.name(), cfg.e1.dataset.clone()),
        ("slab", SynthKind::parse("slab", cfg.e8.slab_n)?),
    ];
    let mut csv = Vec::new();
    let mut shown: Vec<Vec<Image>> = Vec::new();
    let mut measured = Vec::new();
    for (k, (name, kind)) in datasets.iter().enumerate() {
        let set = kind.generate(cfg.seed);
        let m = measure(
            cfg,
            out,
            name,
            &set,
            cfg.seed ^ (0xE8 + k as u64),
            &mut csv,
            &mut shown,
        )?;
        measured.push(m);
    }
    out.csv(
        "e8_off_grid",
        &[
            "dataset",
            "camera",
            "degrees_to_nearest_baked_view",
            "method",
            "psnr_srgb_db",
            "flip_mean",
        ],
        &csv,
    )?;
    let rows: Vec<Vec<&Image>> = shown.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e8_off_grid", &rows, cfg.e8.cell)?;

    let n = cfg.e8.directions;
    let gains: Vec<f64> = measured
        .iter()
        .flat_map(|m| (0..n).map(move |i| m.psnr[2][i] - m.psnr[0][i]))
        .collect();
    let gain = mean(&gains);
    // Worst live image against its own dataset's worst baked view: the
    // binning error varies with the direction, so like is compared with like.
    let margin = measured
        .iter()
        .map(|m| m.psnr[2].iter().copied().fold(f64::INFINITY, f64::min) - m.on_grid_worst)
        .fold(f64::INFINITY, f64::min);
    let per_set =
        |f: &dyn Fn(&Measured) -> String| measured.iter().map(f).collect::<Vec<_>>().join("; ");
    let claims = vec![
        Claim {
            id: claims::LIVE_BEATS_BAKED_OFF_GRID.into(),
            statement: format!(
                "E8: off-grid, the live NDF is ≥ {LIVE_OVER_NEAREST_DB} dB above baked nearest \
                 (mean PSNR gain over {n} directions on each of {} datasets)",
                measured.len()
            ),
            measured: gain,
            threshold: LIVE_OVER_NEAREST_DB,
            holds: gain >= LIVE_OVER_NEAREST_DB,
            detail: per_set(&|m| {
                format!(
                    "{}: live {:.2} dB, baked nearest {:.2} dB, blend {:.2} dB",
                    m.name,
                    mean(&m.psnr[2][..n]),
                    mean(&m.psnr[0][..n]),
                    mean(&m.psnr[1][..n])
                )
            }),
        },
        Claim {
            id: claims::LIVE_WITHIN_BINNING.into(),
            statement: format!(
                "E8: the worst live NDF image (ortho and perspective) is at most \
                 {BINNING_SLACK_DB} dB below the bake's worst at its own views (margin, dB)"
            ),
            measured: margin,
            threshold: -BINNING_SLACK_DB,
            holds: margin >= -BINNING_SLACK_DB,
            detail: per_set(&|m| {
                format!(
                    "{}: worst live {:.2} dB, bake at its views worst {:.2} dB, mean {:.2} dB",
                    m.name,
                    m.psnr[2].iter().copied().fold(f64::INFINITY, f64::min),
                    m.on_grid_worst,
                    m.on_grid
                )
            }),
        },
    ];

    let mut md = String::new();
    let _ = writeln!(md, "## E8 off the view grid\n");
    let spacing = 180.0 / cfg.e8.views as f64;
    let _ = writeln!(
        md,
        "{}. Imposter W {} S {} B {} ({} mapping, the bake's default), {}×{} full-sphere \
         views (spacing about {spacing:.0}°), the evaluation's glossy Phong. {n} seeded random \
         orthographic directions per dataset at least {:.0}° from every baked view, and one \
         perspective camera (40°, eye at 3 frame radii), each lit by the evaluation's key \
         light from the camera's side. Every image is compared with the ground truth of the \
         live NDF's own {}×{} samples, so the live NDF's error is binning alone; the bake at \
         its own views (the same comparison) is the yardstick. Baked imposters are \
         orthographic, so they have no perspective image. CSV: `e8_off_grid.csv`.\n",
        per_set(&|m| format!("`{}` ({} particles)", m.name, m.particles)),
        cfg.e8.res,
        cfg.e8.spp,
        cfg.e1.bins,
        NormalMapping::EqualArea.name(),
        cfg.e8.views,
        cfg.e8.views,
        spacing / 4.0,
        cfg.e8.spp,
        cfg.e8.spp,
    );
    let mut rows: Vec<Vec<String>> = Vec::new();
    for m in &measured {
        for (k, method) in METHODS.iter().enumerate() {
            rows.push(vec![
                m.name.clone(),
                method.to_string(),
                or_na(mean(&m.psnr[k][..n]), 2),
                or_na(mean(&m.flip[k][..n]), 4),
                or_na(m.psnr[k][n], 2),
                or_na(m.flip[k][n], 4),
            ]);
        }
        rows.push(vec![
            m.name.clone(),
            "bake at its own views".into(),
            num(m.on_grid, 2),
            String::new(),
            "n/a".into(),
            String::new(),
        ]);
    }
    md.push_str(&table(
        &[
            "dataset",
            "method",
            "ortho PSNR (dB, mean)",
            "ortho FLIP (mean)",
            "perspective PSNR (dB)",
            "perspective FLIP",
        ]
        .map(String::from),
        &rows,
    ));
    let _ = writeln!(
        md,
        "\n![E8 montage]({png})\n\n*Columns: baked nearest, baked blend, live NDF, direct \
         1-spp, ground truth. Rows per dataset: an off-grid orthographic direction, then the \
         perspective camera (no baked image: black).*\n"
    );
    Ok(OffGridResult {
        section: ("E8".into(), md),
        claims,
    })
}

/// Bakes `set`, renders every method from the off-grid cameras and appends
/// the CSV rows and the montage rows (first ortho direction, perspective).
#[allow(clippy::too_many_arguments)]
fn measure(
    cfg: &Config,
    out: &mut Output,
    name: &str,
    set: &ParticleSet,
    seed: u64,
    csv: &mut Vec<Vec<String>>,
    shown: &mut Vec<Vec<Image>>,
) -> Result<Measured> {
    let params = BakeParams {
        mapping: NormalMapping::EqualArea,
        ..bake_params(cfg.e8.res, cfg.e8.spp, cfg.e1.bins, cfg.e8.views)
    };
    let bench = Bench::bake(
        set,
        &params,
        &out.work_dir().join(format!("e8-{name}.ndf")),
        0,
    )?;
    let res = cfg.e8.res;
    let brdf = glossy();
    let live_params = LiveParams {
        bins: params.bins,
        spp: params.spp,
        mapping: params.mapping,
    };
    let baked = bench.imp.info().view_grid().directions();
    // The yardstick: the bake against the same samples at its own views.
    let on_grid: Vec<f64> = (0..baked.len().min(8))
        .map(|k| {
            let light = key_lighting(baked[k], 50.0);
            let cam = ndfi::ndf::view_camera(bench.frame, baked[k], res);
            let truth = render(
                &bench.scene,
                &cam,
                params.spp,
                &brdf,
                &light,
                ColorSource::White,
            );
            let ndf = render_imposter(
                &bench.imp,
                baked[k],
                res,
                &brdf,
                &light,
                MipChoice::Auto,
                ViewInterp::Nearest,
            );
            Ok(compare(&truth, &ndf)?.psnr_srgb)
        })
        .collect::<Result<_>>()?;

    let mut rng = SplitMix64::new(seed);
    // A quarter of the grid's spacing from every baked view, at least.
    let min_deg = 180.0 / cfg.e8.views as f64 / 4.0;
    let mut cams: Vec<(String, Camera, Vec3)> = (0..cfg.e8.directions)
        .map(|i| {
            let omega = between_views(&mut rng, &baked, min_deg);
            let cam = ndfi::ndf::view_camera(bench.frame, omega, res);
            (format!("ortho {i}"), cam, omega)
        })
        .collect();
    let omega = between_views(&mut rng, &baked, min_deg);
    cams.push((
        "perspective".into(),
        Camera::perspective(
            bench.frame,
            ViewBasis::from_direction(omega, ndfi::ndf::UP),
            3.0 * bench.frame.radius,
            40.0,
            res,
            res,
        ),
        omega,
    ));
    let mut psnr = vec![Vec::new(); METHODS.len()];
    let mut flip = vec![Vec::new(); METHODS.len()];
    for (i, (camera, cam, omega)) in cams.iter().enumerate() {
        let light = key_lighting(*omega, 50.0);
        let truth = render(
            &bench.scene,
            cam,
            params.spp,
            &brdf,
            &light,
            ColorSource::White,
        );
        let ortho = matches!(cam, Camera::Ortho(_));
        let baked_img = |interp| {
            ortho.then(|| {
                render_imposter(
                    &bench.imp,
                    *omega,
                    res,
                    &brdf,
                    &light,
                    MipChoice::Auto,
                    interp,
                )
            })
        };
        let live = LiveNdf::sample(&bench.scene, cam, &live_params).shade(
            res,
            res,
            &brdf,
            &light,
            MipChoice::Auto,
        );
        let imgs = [
            baked_img(ViewInterp::Nearest),
            baked_img(ViewInterp::Blend),
            Some(live),
            Some(render(
                &bench.scene,
                cam,
                1,
                &brdf,
                &light,
                ColorSource::White,
            )),
        ];
        let nearest_deg = baked
            .iter()
            .map(|b| b.dot(*omega).clamp(-1.0, 1.0).acos().to_degrees())
            .fold(f64::INFINITY, f64::min);
        for (m, img) in imgs.iter().enumerate() {
            let c = img.as_ref().map(|i| compare(&truth, i)).transpose()?;
            psnr[m].push(c.map_or(f64::NAN, |c| c.psnr_srgb));
            flip[m].push(c.map_or(f64::NAN, |c| c.flip_mean));
            csv.push(vec![
                name.to_string(),
                camera.clone(),
                num(nearest_deg, 2),
                METHODS[m].to_string(),
                c.map_or(String::new(), |c| num(c.psnr_srgb, 3)),
                c.map_or(String::new(), |c| num(c.flip_mean, 5)),
            ]);
        }
        if i == 0 || !ortho {
            let blank = || Image::new(res, res, [0.0; 4]);
            let mut row: Vec<Image> = imgs.into_iter().map(|i| i.unwrap_or_else(blank)).collect();
            row.push(truth);
            shown.push(row);
        }
    }
    bench.remove()?;
    Ok(Measured {
        name: name.to_string(),
        particles: set.len(),
        psnr,
        flip,
        on_grid: mean(&on_grid),
        on_grid_worst: on_grid.iter().copied().fold(f64::INFINITY, f64::min),
    })
}
