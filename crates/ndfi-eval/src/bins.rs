//! E2: normal bins on the radial V-groove disc (thesis Fig. 4.3), both
//! mappings, error against the ground truth and memory.

use std::fmt::Write as _;

use ndfi::math::{Image, NormalBins, NormalMapping};
use ndfi::metrics::{compare, Comparison};
use ndfi::particles::synth::SynthKind;

use crate::bench::{bake_params, glossy, key_lighting, Bench};
use crate::config::Config;
use crate::error::Result;
use crate::output::{metric_fields, num, sci, table, Output, Section, METRIC_HEADER};
use crate::{claims, Claim};

pub(crate) struct BinsResult {
    pub section: Section,
    pub claim: Claim,
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<BinsResult> {
    let set = SynthKind::parse("groove-disc", cfg.e2.n)?.generate(cfg.seed);
    let brdf = glossy();
    let mut truth: Option<Image> = None;
    let mut csv = Vec::new();
    let mut md_rows = Vec::new();
    let mut imgs: Vec<Vec<Image>> = Vec::new();
    // Largest rmse(B_{k+1}) / rmse(B_k) over both mappings: < 1 is monotone.
    let mut worst_ratio: f64 = 0.0;
    let mut ratios = Vec::new();
    for mapping in NormalMapping::ALL {
        let mut row_imgs = Vec::new();
        let mut prev: Option<Comparison> = None;
        for &b in &cfg.e2.bins {
            let mut params = bake_params(cfg.e2.res, cfg.e2.spp, b, 1);
            params.mapping = mapping;
            let path = out
                .work_dir()
                .join(format!("e2-{}-{b}.ndf", mapping.name()));
            // One full-sphere view: straight down onto the disc (+z).
            let bench = Bench::bake(&set, &params, &path, 0)?;
            let light = key_lighting(bench.omega, 0.0);
            let gt = truth.get_or_insert_with(|| bench.ground_truth(0, &brdf, &light));
            let ndf = bench.ndf(0, &brdf, &light);
            let c = compare(gt, &ndf)?;
            let bins = NormalBins::new(mapping, b);
            let used = (0..bins.len() as u32)
                .filter(|&k| bins.area_fraction(k) > 0.0)
                .count();
            let slice = (cfg.e2.res as u64).pow(2) * (b as u64).pow(2) * 4;
            let mut row = vec![
                mapping.name().to_string(),
                b.to_string(),
                used.to_string(),
                (b * b * 4).to_string(),
                slice.to_string(),
                bench.file_bytes.to_string(),
            ];
            row.extend(metric_fields(&c));
            csv.push(row);
            md_rows.push(vec![
                mapping.name().to_string(),
                format!("{b}×{b}"),
                format!("{used} / {}", b * b),
                format!("{:.2} MiB", slice as f64 / (1 << 20) as f64),
                sci(c.rmse_linear),
                num(c.psnr_srgb, 2),
                num(c.flip_mean, 4),
            ]);
            if let Some(p) = prev {
                let r = c.rmse_linear / p.rmse_linear;
                ratios.push(format!("{} {b}: {r:.3}", mapping.name()));
                worst_ratio = worst_ratio.max(r);
            }
            prev = Some(c);
            row_imgs.push(ndf);
            bench.remove()?;
        }
        row_imgs.push(truth.clone().expect("set in the loop"));
        imgs.push(row_imgs);
    }
    let mut header = vec![
        "mapping",
        "bins",
        "bins_used",
        "bytes_per_pixel",
        "level0_slice_bytes",
        "file_bytes",
    ];
    header.extend(METRIC_HEADER);
    out.csv("e2_bins", &header, &csv)?;
    let rows: Vec<Vec<&Image>> = imgs.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e2_bins", &rows, cfg.cell)?;
    let claim = Claim {
        id: claims::BINS_MONOTONE.into(),
        statement: "E2: RMSE vs ground truth falls strictly with B = 4, 8, 16, 32 for each mapping (largest ratio rmse(2B)/rmse(B) < 1)".into(),
        measured: worst_ratio,
        threshold: 1.0,
        holds: worst_ratio < 1.0,
        detail: ratios.join("; "),
    };
    let mut md = String::new();
    let _ = writeln!(md, "## E2 normal bins (thesis Fig. 4.3)\n");
    let _ = writeln!(
        md,
        "`groove-disc` ({} particles, 30° facets) seen straight down (+z, the one \
         view of a 1×1 full-sphere grid), light at 0° azimuth, 35° elevation. \
         Bake W {} S {}, compared at level 0 ({} ppp) against the ground truth of \
         the same samples. Memory is f32: `B²·4` bytes per pixel and view; the \
         file holds the whole mip chain. `disc` is the thesis mapping (bins \
         outside the unit disc stay empty), `equal-area` the concentric square. \
         CSV: `e2_bins.csv`.\n",
        set.len(),
        cfg.e2.res,
        cfg.e2.spp,
        num(set.particles_per_pixel(cfg.e2.res), 1)
    );
    md.push_str(&table(
        &[
            "mapping",
            "B",
            "bins used",
            "level-0 view slice",
            "RMSE",
            "PSNR",
            "FLIP",
        ]
        .map(String::from),
        &md_rows,
    ));
    let _ = writeln!(
        md,
        "\n![E2 montage]({png})\n\n*Rows: disc mapping, equal-area mapping. Columns: \
         B = {} and, last, the ground truth. {}² magnified to about {} px.*\n",
        cfg.e2.bins.map(|b| b.to_string()).join(", "),
        cfg.e2.res,
        cfg.cell
    );
    Ok(BinsResult {
        section: ("E2".into(), md),
        claim,
    })
}
