//! E9: ambient occlusion through the NDF (docs/design.md §4.10). On the
//! shocked slab and a sphere shell at macro scale, lit by a white
//! environment and a key light, every image is compared with the occluded
//! ground truth of the live NDF's own `S×S` samples: the live NDF with the
//! reference occlusion (binning is then its only error), the live NDF with
//! the fast occlusion, the live NDF without occlusion, and direct 1-spp
//! with the reference occlusion. The unoccluded live NDF against the
//! unoccluded ground truth is the yardstick of binning.

use std::fmt::Write as _;

use ndfi::math::{Image, Vec3};
use ndfi::metrics::compare;
use ndfi::ndf::{LiveNdf, LiveParams, MipChoice};
use ndfi::particles::synth::SynthKind;
use ndfi::raycast::{
    render_occluded, AoMethod, AoParams, Camera, ColorSource, Scene, SceneAo, ViewBasis,
    DEFAULT_AO_RAYS,
};
use ndfi::shade::{EnvLight, Lighting};

use crate::bench::{glossy, key_lighting};
use crate::config::Config;
use crate::error::Result;
use crate::output::{num, table, Output, Section};
use crate::{claims, Claim};

/// "Within binning error": the occluded live NDF's linear RMSE against the
/// occluded truth at most this many times the unoccluded NDF's against the
/// unoccluded truth. Linear, because PSNR on sRGB weighs the darker,
/// occluded image's same errors more (the sRGB curve is steeper there).
pub(crate) const BINNING_RATIO: f64 = 1.2;

pub(crate) struct OcclusionResult {
    pub section: Section,
    pub claims: Vec<Claim>,
}

const METHODS: [&str; 4] = [
    "live NDF with AO rays",
    "live NDF with AO fast",
    "live NDF without AO",
    "direct 1-spp with AO rays",
];

/// One dataset's PSNR per method (rows) and camera, and the yardstick per
/// camera.
struct Measured {
    name: String,
    particles: usize,
    psnr: Vec<Vec<f64>>,
    yardstick: Vec<f64>,
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

fn min(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::INFINITY, f64::min)
}

/// The key light from the camera's side and the six-coloured cube
/// environment, no ambient: the terms occlusion scales are most of the
/// light, and they vary with the normal (a uniform environment's would
/// not, and its occluded terms would have no binning error to measure).
fn lighting(omega: Vec3) -> Lighting {
    let key = key_lighting(omega, 50.0);
    Lighting {
        ambient: [0.0; 3],
        ..key
    }
    .with_env(EnvLight::new(ndfi::shade::EnvMap::Cube, 0.6, 20.0))
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<OcclusionResult> {
    let datasets = [
        ("slab", SynthKind::parse("slab", cfg.e8.slab_n)?),
        (cfg.e1.dataset.name(), cfg.e1.dataset.clone()),
    ];
    let (res, spp) = (cfg.e9.res, cfg.e8.spp);
    let params = LiveParams {
        bins: cfg.e1.bins,
        spp,
        ..LiveParams::default()
    };
    let brdf = glossy();
    let rays = AoParams {
        method: AoMethod::Rays,
        rays: DEFAULT_AO_RAYS,
        distance: f32::INFINITY,
    };
    let fast = AoParams {
        method: AoMethod::Fast,
        ..rays
    };
    let mut csv = Vec::new();
    let mut shown: Vec<Vec<Image>> = Vec::new();
    // Per dataset: PSNR per method (rows) and camera; the yardstick per
    // camera; and the ratio of linear RMSEs, occluded over unoccluded.
    let mut psnr: Vec<Measured> = Vec::new();
    let mut ratios: Vec<f64> = Vec::new();
    for (name, kind) in &datasets {
        let set = kind.generate(cfg.seed);
        let scene = Scene::new(&set);
        let frame = scene.frame();
        let (ao_rays, ao_fast) = (SceneAo::new(&scene, rays), SceneAo::new(&scene, fast));
        let cams = [
            ("ortho 30/35", ViewBasis::from_az_el(30.0, 35.0), false),
            ("ortho 200/-20", ViewBasis::from_az_el(200.0, -20.0), false),
            (
                "perspective 120/25",
                ViewBasis::from_az_el(120.0, 25.0),
                true,
            ),
        ];
        let mut rows = vec![Vec::new(); METHODS.len()];
        let mut yardstick = Vec::new();
        for (k, (label, basis, persp)) in cams.iter().enumerate() {
            let cam = if *persp {
                Camera::perspective(frame, *basis, 3.0 * frame.radius, 40.0, res, res)
            } else {
                Camera::ortho(frame, *basis, res, res)
            };
            let light = lighting(basis.omega);
            let truth = |ao: Option<&SceneAo>, s: u32| {
                let occ = ao.map(|a| a.occlusion(&scene));
                render_occluded(
                    &scene,
                    &cam,
                    s,
                    &brdf,
                    &light,
                    ColorSource::White,
                    occ.as_ref(),
                )
            };
            let live = |ao: Option<&SceneAo>| {
                let mut l = LiveNdf::new(&cam, &params).with_occlusion(ao.cloned());
                l.converge(&scene);
                l.shade(res, res, &brdf, &light, MipChoice::Auto)
            };
            let reference = truth(Some(&ao_rays), spp);
            let images = [
                live(Some(&ao_rays)),
                live(Some(&ao_fast)),
                live(None),
                truth(Some(&ao_rays), 1),
            ];
            for (m, img) in images.iter().enumerate() {
                let c = compare(&reference, img)?;
                rows[m].push(c.psnr_srgb);
                csv.push(vec![
                    name.to_string(),
                    label.to_string(),
                    METHODS[m].to_string(),
                    num(c.psnr_srgb, 3),
                    num(c.flip_mean, 5),
                ]);
            }
            let unoccluded = compare(&truth(None, spp), &images[2])?;
            let plain = unoccluded.psnr_srgb;
            yardstick.push(plain);
            ratios.push(compare(&reference, &images[0])?.rmse_linear / unoccluded.rmse_linear);
            csv.push(vec![
                name.to_string(),
                label.to_string(),
                "yardstick: live NDF without AO against the unoccluded truth".into(),
                num(plain, 3),
                String::new(),
            ]);
            if k == 0 {
                let [a, b, c, d] = images;
                shown.push(vec![c, d, b, a, reference]);
            }
        }
        psnr.push(Measured {
            name: name.to_string(),
            particles: set.len(),
            psnr: rows,
            yardstick,
        });
    }
    out.csv(
        "e9_occlusion",
        &["dataset", "camera", "method", "psnr_srgb_db", "flip_mean"],
        &csv,
    )?;
    let montage: Vec<Vec<&Image>> = shown.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e9_occlusion", &montage, cfg.e8.cell)?;

    let worst_ratio = ratios.iter().copied().fold(0.0, f64::max);
    // Fast occlusion against none: how much of the occlusion it captures.
    let fast_gain = min(&psnr
        .iter()
        .flat_map(|m| m.psnr[1].iter().zip(&m.psnr[2]).map(|(f, n)| f - n))
        .collect::<Vec<_>>());
    let detail = |f: &dyn Fn(&Measured) -> String| {
        psnr.iter()
            .map(|m| format!("{}: {}", m.name, f(m)))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let claims = vec![
        Claim {
            id: claims::AO_WITHIN_BINNING.into(),
            statement: format!(
                "E9: the live NDF with ray-traced occlusion is within binning error of the \
                 occluded truth: its linear RMSE at most {BINNING_RATIO}× the unoccluded NDF's \
                 against the unoccluded truth (worst ratio over cameras and datasets)"
            ),
            measured: worst_ratio,
            threshold: BINNING_RATIO,
            holds: worst_ratio <= BINNING_RATIO,
            detail: format!(
                "RMSE ratios {}; sRGB PSNR {}",
                ratios
                    .iter()
                    .map(|r| format!("{r:.3}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                detail(&|m| format!(
                    "occluded {:.2} dB mean, unoccluded {:.2} dB mean",
                    mean(&m.psnr[0]),
                    mean(&m.yardstick)
                ))
            ),
        },
        Claim {
            id: claims::AO_FAST_CAPTURES_OCCLUSION.into(),
            statement: "E9: the live NDF with the fast occlusion is closer to the occluded ground \
                 truth than the NDF without occlusion, on every camera (worst PSNR gain, dB)"
                .into(),
            measured: fast_gain,
            threshold: 0.0,
            holds: fast_gain > 0.0,
            detail: detail(&|m| {
                format!(
                    "fast {:.2} dB, no AO {:.2} dB, direct 1-spp {:.2} dB (means)",
                    mean(&m.psnr[1]),
                    mean(&m.psnr[2]),
                    mean(&m.psnr[3])
                )
            }),
        },
    ];

    let mut md = String::new();
    let _ = writeln!(md, "## E9 ambient occlusion\n");
    let _ = writeln!(
        md,
        "{}. Live NDF {res}², S {spp}, B {} (equal-area), the evaluation's glossy Phong, the key \
         light from the camera's side and the six-coloured test cube environment (intensity 0.6, turned 20°), no ambient. \
         Every image is compared with the occluded ground truth of the live NDF's own \
         {spp}×{spp} samples ({} reference rays a sample); the unoccluded NDF against the \
         unoccluded truth is the yardstick of binning. CSV: `e9_occlusion.csv`.\n",
        psnr.iter()
            .map(|m| format!("`{}` ({} particles)", m.name, m.particles))
            .collect::<Vec<_>>()
            .join(", "),
        params.bins,
        DEFAULT_AO_RAYS,
    );
    let mut rows: Vec<Vec<String>> = Vec::new();
    for Measured {
        name,
        psnr: r,
        yardstick: y,
        ..
    } in &psnr
    {
        for (m, method) in METHODS.iter().enumerate() {
            rows.push(vec![
                name.clone(),
                method.to_string(),
                num(mean(&r[m]), 2),
                num(min(&r[m]), 2),
            ]);
        }
        rows.push(vec![
            name.clone(),
            "yardstick: live NDF without AO against the unoccluded truth".into(),
            num(mean(y), 2),
            num(min(y), 2),
        ]);
    }
    md.push_str(&table(
        &["dataset", "method", "PSNR (dB, mean of 3 cameras)", "worst"].map(String::from),
        &rows,
    ));
    let _ = writeln!(
        md,
        "\n![E9 montage]({png})\n\n*Columns: live NDF without occlusion, direct 1-spp with \
         occlusion, live NDF with fast occlusion, live NDF with ray-traced occlusion, occluded \
         ground truth; one row per dataset (ortho, az 30°, el 35°).*\n"
    );
    Ok(OcclusionResult {
        section: ("E9".into(), md),
        claims,
    })
}
