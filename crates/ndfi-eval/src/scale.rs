//! E1 scale sweep, E4 mip consistency and E7 light and BRDF: three views of
//! one baked dataset (thesis Fig. 1.2, 5.1, 4.4, 4.5).

use std::fmt::Write as _;

use ndfi::math::Image;
use ndfi::metrics::{compare, Comparison};
use ndfi::ndf::shade_view;
use ndfi::particles::ParticleSet;
use ndfi::raycast::ViewBasis;
use ndfi::shade::{Brdf, EnvLight, EnvMap, Lambert, Lighting};

use crate::bench::{bake_params, baseline_volume, glossy, key_lighting, Bench};
use crate::config::Config;
use crate::error::Result;
use crate::output::{metric_fields, num, sci, table, Output, Section, METRIC_HEADER};
use crate::{claims, Claim};

pub(crate) struct ScaleResult {
    pub sections: Vec<Section>,
    pub claims: Vec<Claim>,
}

/// PSNR gain (dB) the NDF imposter must have over direct rendering at the
/// coarsest scale, besides a lower FLIP.
pub(crate) const MACRO_MIN_GAIN_DB: f64 = 3.0;
/// Largest |shade(level l) − boxdownsample_l(shade(level 0))| accepted.
pub(crate) const MIP_MAX_ABS: f64 = 1e-5;

/// Thesis §1.4 scale of a particles-per-pixel figure.
fn scale_name(ppp: f64) -> &'static str {
    ndfi::particles::Scale::of(ppp).name()
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<ScaleResult> {
    let set = cfg.e1.dataset.generate(cfg.seed);
    let params = bake_params(cfg.e1.res, cfg.e1.spp, cfg.e1.bins, 2);
    let bench = Bench::bake(&set, &params, &out.work_dir().join("e1.ndf"), 0)?;
    let mut sections = Vec::new();
    let mut claims = Vec::new();
    let (s, c) = scale_sweep(cfg, out, &set, &bench)?;
    sections.push(s);
    claims.push(c);
    let (s, c) = mip_consistency(cfg, out, &bench)?;
    sections.push(s);
    claims.push(c);
    sections.push(lighting(cfg, out, &set, &bench)?);
    bench.remove()?;
    Ok(ScaleResult { sections, claims })
}

/// E1: direct, NDF and volume against the ground truth at every level whose
/// side fits SSIM's window.
fn scale_sweep(
    cfg: &Config,
    out: &mut Output,
    set: &ParticleSet,
    bench: &Bench,
) -> Result<(Section, Claim)> {
    let (brdf, light) = (glossy(), key_lighting(bench.omega, 50.0));
    let volume = baseline_volume(set, cfg.e1.volume_grid)?;
    let levels: Vec<usize> = (0..bench.level_res.len())
        .filter(|&l| bench.level_res[l] >= ndfi::metrics::SSIM_WINDOW)
        .collect();
    const METHODS: [&str; 3] = ["direct 1-spp", "NDF imposter", "volume"];
    // images[method][column], metrics[method][column]; ground truth last.
    let mut images: Vec<Vec<Image>> = vec![Vec::new(); 4];
    let mut metrics: Vec<Vec<Comparison>> = vec![Vec::new(); 3];
    let mut csv = Vec::new();
    let mut ppp = Vec::new();
    for &l in &levels {
        let res = bench.level_res[l];
        let gt = bench.ground_truth(l, &brdf, &light);
        let tests = [
            bench.direct(l, &brdf, &light),
            bench.ndf(l, &brdf, &light),
            bench.volume(&volume, l, &brdf, &light),
        ];
        let p = set.particles_per_pixel(res);
        ppp.push(p);
        for (m, img) in tests.into_iter().enumerate() {
            let c = compare(&gt, &img)?;
            let mut row = vec![
                l.to_string(),
                res.to_string(),
                num(p, 3),
                scale_name(p).into(),
                METHODS[m].into(),
            ];
            row.extend(metric_fields(&c));
            csv.push(row);
            metrics[m].push(c);
            images[m].push(img);
        }
        images[3].push(gt);
    }
    let mut header = vec!["level", "res", "ppp", "scale", "method"];
    header.extend(METRIC_HEADER);
    out.csv("e1_scale_sweep", &header, &csv)?;
    let rows: Vec<Vec<&Image>> = images.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e1_scale_sweep", &rows, cfg.cell)?;

    // Claim 1 at the coarsest column (the largest ppp).
    let last = levels.len() - 1;
    let (direct, ndf) = (&metrics[0][last], &metrics[1][last]);
    let gain = ndf.psnr_srgb - direct.psnr_srgb;
    let claim = Claim {
        id: claims::MACRO_NDF_BEATS_DIRECT.into(),
        statement: format!(
            "E1 at {:.0} ppp: NDF PSNR − direct PSNR ≥ {MACRO_MIN_GAIN_DB} dB and NDF FLIP < direct FLIP",
            ppp[last]
        ),
        measured: gain,
        threshold: MACRO_MIN_GAIN_DB,
        holds: gain >= MACRO_MIN_GAIN_DB && ndf.flip_mean < direct.flip_mean,
        detail: format!(
            "PSNR {:.2} vs {:.2} dB, FLIP {:.4} vs {:.4}",
            ndf.psnr_srgb, direct.psnr_srgb, ndf.flip_mean, direct.flip_mean
        ),
    };

    let mut md = String::new();
    let _ = writeln!(md, "## E1 scale sweep (thesis Fig. 1.2, 5.1)\n");
    let n = set.len();
    let _ = writeln!(
        md,
        "`{}` ({n} particles, seed {}) seen along baked view 0 (horizontal, azimuth \
         {:.0}°), orthographic, framed by the bounding sphere. The distance is \
         simulated by the output side: each column is level `l` of the imposter \
         (side `{}/2^l`). NDF imposter: W {} S {} B {} (disc mapping), 2×2 \
         full-sphere views, shaded at its own level (`MipChoice::Auto` at the \
         level's side, nearest view = the baked one). Ground truth: `S²·4^l` \
         samples a pixel. Volume: `ndfi-volume` baseline, {}³ grid, default \
         transfer function, one ray per pixel. CSV: `e1_scale_sweep.csv`.\n",
        cfg.e1.dataset.name(),
        cfg.seed,
        bench.omega.y.atan2(bench.omega.x).to_degrees(),
        cfg.e1.res,
        cfg.e1.res,
        cfg.e1.spp,
        cfg.e1.bins,
        cfg.e1.volume_grid
    );
    let mut head = vec!["method".to_string()];
    for (k, &l) in levels.iter().enumerate() {
        head.push(format!(
            "{}² ({}, {} ppp)",
            bench.level_res[l],
            scale_name(ppp[k]),
            num(ppp[k], 1)
        ));
    }
    type Pick = fn(&Comparison) -> String;
    let picks: [(&str, Pick); 3] = [
        ("PSNR (dB, higher is better)", |c| num(c.psnr_srgb, 2)),
        ("SSIM (higher is better)", |c| num(c.ssim_srgb, 4)),
        ("mean FLIP (lower is better)", |c| num(c.flip_mean, 4)),
    ];
    for (title, pick) in picks {
        let _ = writeln!(md, "**{title}**\n");
        let rows: Vec<Vec<String>> = METHODS
            .iter()
            .zip(&metrics)
            .map(|(m, cs)| {
                let mut r = vec![m.to_string()];
                r.extend(cs.iter().map(pick));
                r
            })
            .collect();
        md.push_str(&table(&head, &rows));
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "![E1 montage]({png})\n\n*Rows, top to bottom: direct 1-spp, NDF imposter, \
         volume baseline, ground truth. Columns, left to right: {}. Each image is \
         shown magnified to about {} px (nearest neighbour).*\n",
        head[1..].join(", "),
        cfg.cell
    );
    Ok((("E1".into(), md), claim))
}

/// E4: every level shaded from its own NDFs against the image-space box
/// downsampling of the shaded level 0, for two lightings.
fn mip_consistency(cfg: &Config, out: &mut Output, bench: &Bench) -> Result<(Section, Claim)> {
    let basis = ViewBasis::from_direction(bench.omega, bench.imp.info().up);
    let brdf = glossy();
    let key = key_lighting(bench.omega, 50.0);
    let env = key.clone().with_env(EnvLight::new(EnvMap::Cube, 0.6, 0.0));
    let mut csv = Vec::new();
    let mut worst: f64 = 0.0;
    let mut rows_img: Vec<Vec<Image>> = vec![Vec::new(), Vec::new()];
    for (name, light) in [("key light", &key), ("key light + cube environment", &env)] {
        let shade = |l: usize| {
            shade_view(&bench.imp, l, bench.view, &basis, &brdf, light)
                .expect("level and view exist")
        };
        let mut down = shade(0);
        for l in 1..bench.level_res.len() {
            down = down.downsample2x2();
            let mip = shade(l);
            let (mut max, mut sq) = (0.0f64, 0.0f64);
            for (a, b) in mip.pixels.iter().zip(&down.pixels) {
                for c in 0..4 {
                    let d = (a[c] as f64 - b[c] as f64).abs();
                    max = max.max(d);
                    sq += d * d;
                }
            }
            worst = worst.max(max);
            let rms = (sq / (4 * mip.pixels.len()) as f64).sqrt();
            csv.push(vec![
                name.to_string(),
                l.to_string(),
                bench.level_res[l].to_string(),
                sci(max),
                sci(rms),
            ]);
            if name == "key light" && bench.level_res[l] >= 4 {
                rows_img[0].push(mip);
                rows_img[1].push(down.clone());
            }
        }
    }
    out.csv(
        "e4_mip_consistency",
        &["lighting", "level", "res", "max_abs_rgba", "rms_rgba"],
        &csv,
    )?;
    let rows: Vec<Vec<&Image>> = rows_img.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e4_mip_consistency", &rows, cfg.cell)?;
    let claim = Claim {
        id: claims::MIP_CONSISTENCY.into(),
        statement: format!(
            "E4: max |shade(level l) − boxdownsample_l(shade(level 0))| ≤ {MIP_MAX_ABS:.0e} over all levels, pixels, RGBA"
        ),
        measured: worst,
        threshold: MIP_MAX_ABS,
        holds: worst <= MIP_MAX_ABS,
        detail: format!("{} level comparisons, 2 lightings", csv.len()),
    };
    let mut md = String::new();
    let _ = writeln!(md, "## E4 mip consistency (thesis Fig. 5.1)\n");
    let _ = writeln!(
        md,
        "The E1 imposter's view {}: level `l` shaded from its own (2×2-averaged) \
         NDFs against level 0 shaded and then box-downsampled `l` times in image \
         space (`Image::downsample2x2`, f32). Shading is linear in the NDF, so the \
         two agree to float rounding. CSV: `e4_mip_consistency.csv`.\n",
        bench.view
    );
    let rows: Vec<Vec<String>> = csv.clone();
    md.push_str(&table(
        &["lighting", "level", "side", "max abs", "rms"].map(String::from),
        &rows,
    ));
    let _ = writeln!(
        md,
        "\n![E4 montage]({png})\n\n*Top row: levels 1, 2, … of the imposter shaded \
         directly (key light). Bottom row: level 0 shaded, then box-downsampled to \
         the same side. Magnified to about {} px.*\n",
        cfg.cell
    );
    Ok((("E4".into(), md), claim))
}

/// E7: the E1 imposter at a macro level under other BRDFs and lights.
fn lighting(cfg: &Config, out: &mut Output, set: &ParticleSet, bench: &Bench) -> Result<Section> {
    let level = cfg.e7.level.min(bench.level_res.len() - 1);
    let res = bench.level_res[level];
    let lambert = Lambert { albedo: [0.8; 3] };
    let phong = glossy();
    let light = |az: f64| key_lighting(bench.omega, az);
    let env = light(50.0).with_env(EnvLight::new(EnvMap::Cube, 0.6, 0.0));
    let configs: [(&str, &dyn Brdf, Lighting); 5] = [
        ("Lambert; light +50°", &lambert, light(50.0)),
        ("Phong; light +50°", &phong, light(50.0)),
        ("Phong; light 0°", &phong, light(0.0)),
        ("Phong; light −60°", &phong, light(-60.0)),
        ("Phong; light +50° + cube env", &phong, env),
    ];
    let mut csv = Vec::new();
    let mut md_rows = Vec::new();
    let mut imgs: Vec<Vec<Image>> = vec![Vec::new(); 3];
    for (name, brdf, lighting) in &configs {
        let gt = bench.ground_truth(level, *brdf, lighting);
        let ndf = bench.ndf(level, *brdf, lighting);
        let direct = bench.direct(level, *brdf, lighting);
        let cn = compare(&gt, &ndf)?;
        let cd = compare(&gt, &direct)?;
        for (method, c) in [("NDF imposter", &cn), ("direct 1-spp", &cd)] {
            let mut row = vec![name.to_string(), method.to_string()];
            row.extend(metric_fields(c));
            csv.push(row);
        }
        md_rows.push(vec![
            name.to_string(),
            num(cn.psnr_srgb, 2),
            num(cn.flip_mean, 4),
            sci(cn.rmse_linear),
            num(cd.psnr_srgb, 2),
            num(cd.flip_mean, 4),
        ]);
        imgs[0].push(direct);
        imgs[1].push(ndf);
        imgs[2].push(gt);
    }
    let mut header = vec!["lighting", "method"];
    header.extend(METRIC_HEADER);
    out.csv("e7_lighting", &header, &csv)?;
    let rows: Vec<Vec<&Image>> = imgs.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e7_lighting", &rows, cfg.cell)?;
    let mut md = String::new();
    let _ = writeln!(md, "## E7 light and BRDF (thesis Fig. 4.4, 4.5)\n");
    let _ = writeln!(
        md,
        "The E1 imposter at level {level} ({res}², {} ppp), one bake shaded five \
         ways. Light azimuths are relative to the view's; all lights at 35° \
         elevation, irradiance 2.6. Lambert albedo 0.8. Cube environment: \
         `EnvMap::Cube` at intensity 0.6. The moving light is the three Phong \
         rows with one light each. CSV: `e7_lighting.csv`.\n",
        num(set.particles_per_pixel(res), 1)
    );
    md.push_str(&table(
        &[
            "lighting",
            "NDF PSNR",
            "NDF FLIP",
            "NDF RMSE",
            "direct PSNR",
            "direct FLIP",
        ]
        .map(String::from),
        &md_rows,
    ));
    let _ = writeln!(
        md,
        "\n![E7 montage]({png})\n\n*Rows: direct 1-spp, NDF imposter, ground truth. \
         Columns: {}. {res}² magnified to about {} px.*\n",
        configs.map(|c| c.0).join(", "),
        cfg.cell
    );
    Ok(("E7".into(), md))
}
