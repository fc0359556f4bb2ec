//! E6: glyph radius sweep on the shocked slab (thesis Fig. 5.4): how the
//! visible shock band changes with the radius, as a contrast figure.

use std::fmt::Write as _;

use ndfi::math::{Image, Vec3};
use ndfi::particles::synth::{ShockSlab, SynthKind};
use ndfi::particles::ParticleSet;

use crate::bench::{bake_params, glossy, key_lighting, Bench};
use crate::config::Config;
use crate::error::Result;
use crate::output::{luminance, num, table, Output, Section};

/// World heights `[lo, hi]` of the particles of list `list` below `below`.
fn z_range(set: &ParticleSet, list: usize, below: f32) -> (f64, f64) {
    let r = set.lists[list].range.clone();
    let (lo, hi) = set.z[r]
        .iter()
        .filter(|&&z| z < below)
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &z| {
            (a.min(z), b.max(z))
        });
    (lo as f64, hi as f64)
}

/// Luminance statistics of the band rows against the lattice rows below.
#[derive(Clone, Copy, Debug)]
struct BandStats {
    band_mean: f64,
    lattice_mean: f64,
    /// Weber contrast `(band − lattice) / lattice`.
    contrast: f64,
    /// Standard deviation over mean inside the band: its visible structure.
    band_cv: f64,
    pixels: usize,
}

/// The pixels whose centre lies at a height in `band` (resp. `lattice`) and,
/// across, in `across` (offsets along the view's right from the frame
/// centre). The view is horizontal, so image up is world +z: row `y` sits at
/// `c_z + R·(1 − 2(y + ½)/H)`, column `x` at `R·(2(x + ½)/W − 1)`.
fn band_stats(
    img: &Image,
    cz: f64,
    radius: f64,
    across: (f64, f64),
    band: (f64, f64),
    lattice: (f64, f64),
) -> BandStats {
    let (w, h) = (img.width as f64, img.height as f64);
    let (mut b, mut l) = (Vec::new(), Vec::new());
    for y in 0..img.height {
        let z = cz + radius * (1.0 - 2.0 * (y as f64 + 0.5) / h);
        let bucket = if (band.0..=band.1).contains(&z) {
            &mut b
        } else if (lattice.0..lattice.1).contains(&z) {
            &mut l
        } else {
            continue;
        };
        for x in 0..img.width {
            let u = radius * (2.0 * (x as f64 + 0.5) / w - 1.0);
            if (across.0..=across.1).contains(&u) {
                bucket.push(luminance(img.get(x, y)));
            }
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (bm, lm) = (mean(&b), mean(&l));
    let var = b.iter().map(|v| (v - bm).powi(2)).sum::<f64>() / b.len().max(1) as f64;
    BandStats {
        band_mean: bm,
        lattice_mean: lm,
        contrast: (bm - lm) / lm,
        band_cv: var.sqrt() / bm,
        pixels: b.len(),
    }
}

/// The lattice's extent along the view's right (offsets from the frame
/// centre), its outer tenth on each side left out (edges and corners).
fn lattice_across(set: &ParticleSet, bench: &Bench) -> (f64, f64) {
    let right = bench.camera(1).basis().right;
    let c = bench.frame.center;
    let (lo, hi) = set.lists[0]
        .range
        .clone()
        .map(|i| {
            let [x, y, z] = set.position(i);
            (Vec3::new(x as f64, y as f64, z as f64) - c).dot(right)
        })
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), u| {
            (a.min(u), b.max(u))
        });
    let margin = 0.1 * (hi - lo);
    (lo + margin, hi - margin)
}

pub(crate) fn run(cfg: &Config, out: &mut Output) -> Result<Section> {
    // Crown fraction 0: the crown would widen the bounding sphere and shrink
    // the slab, whose band is the subject. The generator still puts the
    // particles that do not fill whole lattice cells into a sparse crown.
    let slab = ShockSlab {
        crown_fraction: 0.0,
        ..ShockSlab::new(cfg.e6.n)
    };
    let base = SynthKind::ShockSlab(slab).generate(cfg.seed);
    let r0 = base.lists[0].radius;
    let brdf = glossy();
    let level = 1;
    let res = cfg.e6.res >> level;
    const METHODS: [&str; 3] = ["direct 1-spp", "NDF imposter", "ground truth"];
    let mut imgs: Vec<Vec<Image>> = vec![Vec::new(); 3];
    let mut csv = Vec::new();
    let mut md_rows = Vec::new();
    let band = z_range(&base, 1, f32::INFINITY);
    let lattice = z_range(&base, 0, band.0 as f32);
    for &k in &cfg.e6.radius_scales {
        let mut set = base.clone();
        set.set_global_radius(r0 * k);
        let params = bake_params(cfg.e6.res, cfg.e6.spp, cfg.e1.bins, 2);
        let path = out.work_dir().join(format!("e6-{k}.ndf"));
        let bench = Bench::bake(&set, &params, &path, 0)?;
        let light = key_lighting(bench.omega, 50.0);
        let shots = [
            bench.direct(level, &brdf, &light),
            bench.ndf(level, &brdf, &light),
            bench.ground_truth(level, &brdf, &light),
        ];
        let (cz, rad) = (bench.frame.center.z, bench.frame.radius);
        let across = lattice_across(&set, &bench);
        let mut md_row = vec![format!("×{k} ({:.2} Å)", r0 * k)];
        for (m, img) in shots.iter().enumerate() {
            let s = band_stats(img, cz, rad, across, band, lattice);
            csv.push(vec![
                num(k as f64, 2),
                num((r0 * k) as f64, 3),
                METHODS[m].to_string(),
                num(s.band_mean, 5),
                num(s.lattice_mean, 5),
                num(s.contrast, 4),
                num(s.band_cv, 4),
                s.pixels.to_string(),
            ]);
            md_row.push(format!("{} / {}", num(s.contrast, 3), num(s.band_cv, 3)));
        }
        md_rows.push(md_row);
        for (m, img) in shots.into_iter().enumerate() {
            imgs[m].push(img);
        }
        bench.remove()?;
    }
    out.csv(
        "e6_radius_sweep",
        &[
            "radius_scale",
            "radius_angstrom",
            "method",
            "band_luminance",
            "lattice_luminance",
            "weber_contrast",
            "band_cv",
            "band_pixels",
        ],
        &csv,
    )?;
    let rows: Vec<Vec<&Image>> = imgs.iter().map(|r| r.iter().collect()).collect();
    let png = out.montage("e6_radius_sweep", &rows, cfg.cell)?;
    let mut md = String::new();
    let _ = writeln!(md, "## E6 radius sweep (thesis Fig. 5.4)\n");
    let _ = writeln!(
        md,
        "`slab` with crown fraction 0 ({} particles, {} of them in the sparse \
         remainder crown; seed {}, FCC aluminium, a = 4.05 Å, 8% compressed shock \
         band) with every glyph \
         radius scaled by {} of {r0} Å, seen from the side (horizontal baked view \
         0). Bake W {} S {} B {}, shown and measured at level {level} ({res}²). \
         The shock band is the height range of the band's particles \
         ({:.1}–{:.1} Å); the lattice reference is the lattice below it \
         ({:.1}–{:.1} Å). Over the pixels of those rows in front of the \
         lattice (its horizontal extent less a tenth at each side): *Weber \
         contrast* = (band − lattice)/lattice of the mean linear luminance, and \
         *band CV* = std/mean inside the band (its visible structure). Each cell \
         is contrast / CV. CSV: `e6_radius_sweep.csv`.\n",
        base.len(),
        base.lists.get(2).map_or(0, |l| l.range.len()),
        cfg.seed,
        cfg.e6.radius_scales.map(|k| format!("×{k}")).join(", "),
        cfg.e6.res,
        cfg.e6.spp,
        cfg.e1.bins,
        band.0,
        band.1,
        lattice.0,
        lattice.1
    );
    let mut head = vec!["radius".to_string()];
    head.extend(METHODS.map(String::from));
    md.push_str(&table(&head, &md_rows));
    let _ = writeln!(
        md,
        "\n![E6 montage]({png})\n\n*Rows: direct 1-spp, NDF imposter, ground truth. \
         Columns: radius {}. {res}² magnified to about {} px.*\n",
        cfg.e6.radius_scales.map(|k| format!("×{k}")).join(", "),
        cfg.cell
    );
    Ok(("E6".into(), md))
}
