//! Files of a report: CSV tables, PNG montages, the Markdown page.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ndfi::image::{montage, write_image, BitDepth};
use ndfi::math::Image;
use ndfi::metrics::Comparison;

use crate::config::Config;
use crate::error::{EvalError, Result};
use crate::EvalReport;

/// A report section: its sort key (`"E1"`…) and Markdown.
pub(crate) type Section = (String, String);

/// The output folder and the files written into it so far.
pub(crate) struct Output {
    dir: PathBuf,
    files: Vec<String>,
}

impl Output {
    pub fn create(dir: &Path) -> Result<Output> {
        std::fs::create_dir_all(dir).map_err(|e| EvalError::io(dir, e))?;
        Ok(Output {
            dir: dir.to_path_buf(),
            files: Vec::new(),
        })
    }

    /// Scratch folder for imposter files, removed by [`Output::finish`].
    pub fn work_dir(&self) -> PathBuf {
        self.dir.join(".work")
    }

    pub fn files(&self) -> &[String] {
        &self.files
    }

    pub fn text(&mut self, name: &str, text: &str) -> Result<()> {
        let path = self.dir.join(name);
        std::fs::write(&path, text).map_err(|e| EvalError::io(&path, e))?;
        self.files.push(name.to_string());
        Ok(())
    }

    /// Writes `name.csv`: a header line and one line per row, comma separated
    /// (no field contains a comma or a quote).
    pub fn csv(&mut self, name: &str, header: &[&str], rows: &[Vec<String>]) -> Result<()> {
        let mut s = header.join(",");
        s.push('\n');
        for r in rows {
            assert_eq!(r.len(), header.len(), "{name}: row width");
            assert!(
                r.iter().all(|f| !f.contains([',', '"', '\n'])),
                "{name}: a field needs quoting: {r:?}"
            );
            s.push_str(&r.join(","));
            s.push('\n');
        }
        self.text(&format!("{name}.csv"), &s)
    }

    /// Writes `name.png` (8-bit sRGB), a montage of `rows` after
    /// [`display`] at `cell`, and returns the file name.
    pub fn montage(&mut self, name: &str, rows: &[Vec<&Image>], cell: u32) -> Result<String> {
        let shown: Vec<Vec<Image>> = rows
            .iter()
            .map(|r| r.iter().map(|i| display(i, cell)).collect())
            .collect();
        let refs: Vec<Vec<&Image>> = shown.iter().map(|r| r.iter().collect()).collect();
        let m = montage(&refs, 4, [1.0; 4]);
        let file = format!("{name}.png");
        write_image(&self.dir.join(&file), &m, BitDepth::Eight)?;
        self.files.push(file.clone());
        Ok(file)
    }

    /// Removes the scratch folder.
    pub fn finish(&self) -> Result<()> {
        let w = self.work_dir();
        if w.exists() {
            std::fs::remove_dir_all(&w).map_err(|e| EvalError::io(&w, e))?;
        }
        Ok(())
    }
}

/// `img` made opaque (RGB already holds the background's share) and
/// magnified by the largest whole factor that fits `cell`, nearest
/// neighbour, so every displayed pixel is a rendered one. Images larger than
/// `cell` are shown at their own size.
pub(crate) fn display(img: &Image, cell: u32) -> Image {
    let k = (cell / img.width.max(img.height).max(1)).max(1);
    let mut out = Image::new(img.width * k, img.height * k, [0.0; 4]);
    for y in 0..out.height {
        for x in 0..out.width {
            let p = img.get(x / k, y / k);
            out.set(x, y, [p[0], p[1], p[2], 1.0]);
        }
    }
    out
}

/// Mean linear luminance (Rec. 709) of a pixel.
#[inline]
pub(crate) fn luminance(p: [f32; 4]) -> f64 {
    0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64
}

/// Fixed-precision number for tables and CSV; PSNR ∞ is written `inf`.
pub(crate) fn num(v: f64, digits: usize) -> String {
    if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{v:.digits$}")
    }
}

/// Four decimals, or scientific notation below 0.01.
fn short_num(v: f64) -> String {
    if v != 0.0 && v.abs() < 0.01 {
        sci(v)
    } else {
        num(v, 4)
    }
}

/// Scientific notation for small differences.
pub(crate) fn sci(v: f64) -> String {
    format!("{v:.2e}")
}

/// The CSV fields of a comparison: rmse, psnr, ssim, flip.
pub(crate) fn metric_fields(c: &Comparison) -> Vec<String> {
    vec![
        sci(c.rmse_linear),
        num(c.psnr_srgb, 3),
        num(c.ssim_srgb, 5),
        num(c.flip_mean, 5),
    ]
}

pub(crate) const METRIC_HEADER: [&str; 4] =
    ["rmse_linear", "psnr_srgb_db", "ssim_srgb", "flip_mean"];

/// A Markdown table.
pub(crate) fn table(header: &[String], rows: &[Vec<String>]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "| {} |", header.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(header.len()));
    for r in rows {
        // A `|` inside a cell (|Δ| in a statement) would split it.
        let cells: Vec<String> = r.iter().map(|c| c.replace('|', "\\|")).collect();
        let _ = writeln!(s, "| {} |", cells.join(" | "));
    }
    s
}

/// The whole page: how to regenerate, the claims, the timings, the sections.
pub(crate) fn report_markdown(cfg: &Config, report: &EvalReport, sections: &[Section]) -> String {
    let mut s = String::new();
    let mode = if cfg.quick { "quick" } else { "full" };
    let _ = writeln!(s, "# ndfi evaluation ({mode} run)\n");
    let _ = writeln!(
        s,
        "Regenerate with `ndfi eval --out DIR{}` (seed {}), or \
         `cargo run --release -p ndfi-eval --example full` for `docs/eval/`. \
         Every number below is in the CSV file named in its section; the \
         images are 8-bit sRGB PNGs, magnified by whole factors with nearest \
         neighbour so each shown pixel is a rendered one.\n",
        if cfg.quick { " --quick" } else { "" },
        cfg.seed
    );
    let _ = writeln!(
        s,
        "**Conventions.** *Ground truth* is the supersampled ray caster with the \
         same `S×S` stratified samples per level-0 pixel as the NDF bake, \
         box-filtered to the compared size (`render_pyramid`), so at a baked view \
         the NDF imposter differs from it by normal binning only. *Direct* is one \
         sample at each pixel centre. PSNR, SSIM and FLIP are on the sRGB image \
         (PSNR peak 1; `inf` = identical), RMSE on linear RGB; the reference is \
         always the ground truth. *ppp* is particles per pixel \
         (`ParticleSet::particles_per_pixel`: all particles over the pixels of the \
         projected bounding disc). The material is energy-normalised Phong (kd 0.6, \
         ks 0.4, shininess 20) under one directional light (irradiance 2.6, 50° \
         azimuth from the view, 35° elevation) and ambient 0.03, background \
         transparent black, unless a section says otherwise.\n"
    );
    let _ = writeln!(s, "## Headline claims\n");
    let rows: Vec<Vec<String>> = report
        .claims
        .iter()
        .map(|c| {
            vec![
                format!("`{}`", c.id),
                c.statement.clone(),
                short_num(c.measured),
                short_num(c.threshold),
                if c.holds { "**holds**" } else { "**FAILS**" }.into(),
                c.detail.clone(),
            ]
        })
        .collect();
    let h = [
        "claim",
        "statement",
        "measured",
        "threshold",
        "verdict",
        "detail",
    ];
    s.push_str(&table(&h.map(String::from), &rows));
    let _ = writeln!(s, "\n## Timings\n");
    let rows: Vec<Vec<String>> = report
        .timings
        .iter()
        .map(|t| vec![t.experiment.clone(), num(t.seconds, 1)])
        .collect();
    s.push_str(&table(&["experiment".into(), "seconds".into()], &rows));
    let _ = writeln!(
        s,
        "\nTotal {:.1} s ({} cores available).\n",
        report.seconds,
        rayon_threads()
    );
    for (_, md) in sections {
        s.push_str(md);
        s.push('\n');
    }
    s
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
