//! One dataset's results and how they are printed (text or Markdown).

use crate::report::{num, MIB};

use super::metric::EXPONENTS;

/// What one candidate measured over every view.
pub(super) struct Row {
    pub name: String,
    pub bytes: u64,
    /// Fixed forms storing only covered pixels, with a 1-bit occupancy
    /// mask per pixel of every level.
    pub masked: Option<f64>,
    pub secs: f64,
    /// Per shaded level, every image's PSNR.
    pub psnr: Vec<Vec<f64>>,
    pub mip_err: Option<f64>,
    pub lin_err: f64,
    /// Decoded bit for bit equal to dense at every shaded level.
    pub exact: bool,
    /// Level 0's PSNRs by exponent.
    pub by_exponent: Vec<Vec<f64>>,
    /// Per shaded level, on the ground-truth views: PSNR against the ground
    /// truth, and dense f32's PSNR minus it (dB lost by the form).
    pub gt_psnr: Vec<Vec<f64>>,
    pub gt_loss: Vec<Vec<f64>>,
}

/// One dataset's results.
pub(super) struct Table {
    pub title: String,
    pub shaded: Vec<(usize, usize)>,
    pub rows: Vec<Row>,
    pub notes: Vec<String>,
}

pub(super) fn median_worst(v: &[f64]) -> (f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = s.len();
    let med = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    (med, s[0])
}

pub(super) fn db(v: f64) -> String {
    if v.is_infinite() {
        "∞".into()
    } else {
        format!("{v:.1}")
    }
}

fn bytes_cell(b: u64) -> String {
    let mib = b as f64 / MIB;
    if mib >= 1.0 {
        format!("{} MiB", num(mib))
    } else {
        format!("{} KiB", num(b as f64 / 1024.0))
    }
}

impl Table {
    fn cells(&self) -> (Vec<String>, Vec<Vec<String>>) {
        let mut head = vec![
            "candidate".to_string(),
            "bytes".into(),
            "/ dense f32".into(),
            "covered pixels only + mask".into(),
        ];
        for &(l, w) in &self.shaded {
            head.push(format!("PSNR L{l} ({w}²) med / worst"));
        }
        head.push(format!(
            "L0 med by exponent {}",
            EXPONENTS.map(|e| e.to_string()).join(" / ")
        ));
        for &(l, _) in self.shaded.iter().take(2) {
            head.push(format!("dB lost vs truth L{l} med / worst"));
        }
        head.extend(["mip err".into(), "encode".into()]);
        let dense = self.rows.first().map_or(1, |r| r.bytes.max(1)) as f64;
        let rows = self
            .rows
            .iter()
            .map(|r| {
                let mut c = vec![
                    r.name.clone(),
                    bytes_cell(r.bytes),
                    format!("{:.4}", r.bytes as f64 / dense),
                    r.masked.map_or("—".into(), |m| {
                        format!("{} ({:.4})", bytes_cell(m as u64), m / dense)
                    }),
                ];
                for p in &r.psnr {
                    let (m, w) = median_worst(p);
                    c.push(format!("{} / {} dB", db(m), db(w)));
                }
                let by: Vec<String> = r
                    .by_exponent
                    .iter()
                    .map(|p| db(median_worst(p).0))
                    .collect();
                c.push(by.join(" / "));
                for loss in r.gt_loss.iter().take(2) {
                    let (m, _) = median_worst(loss);
                    let worst = loss.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    c.push(format!("{m:.2} / {worst:.2}"));
                }
                c.push(match r.mip_err {
                    None => "—".into(),
                    Some(0.0) => "0".into(),
                    Some(e) => format!("{e:.1e}"),
                });
                c.push(if r.name == "dense f32" {
                    "—".into()
                } else {
                    format!("{:.2} s", r.secs)
                });
                c
            })
            .collect();
        (head, rows)
    }

    pub fn print(&self, markdown: bool) {
        let (head, rows) = self.cells();
        if markdown {
            println!("\n### {}\n", self.title);
            println!("| {} |", head.join(" | "));
            let align: Vec<&str> = head
                .iter()
                .enumerate()
                .map(|(i, _)| if i == 0 { "---" } else { "--:" })
                .collect();
            println!("|{}|", align.join("|"));
            for r in &rows {
                println!("| {} |", r.join(" | "));
            }
            println!();
            for n in &self.notes {
                println!("- {n}");
            }
        } else {
            println!("\n== {} ==", self.title);
            let widths: Vec<usize> = (0..head.len())
                .map(|i| {
                    rows.iter()
                        .map(|r| r[i].chars().count())
                        .chain([head[i].chars().count()])
                        .max()
                        .unwrap_or(0)
                })
                .collect();
            let line = |cells: &[String]| {
                let parts: Vec<String> = cells
                    .iter()
                    .zip(&widths)
                    .enumerate()
                    .map(|(i, (c, &w))| {
                        let pad = " ".repeat(w - c.chars().count());
                        if i == 0 {
                            format!("{c}{pad}")
                        } else {
                            format!("{pad}{c}")
                        }
                    })
                    .collect();
                println!("  {}", parts.join("  "));
            };
            line(&head);
            for r in &rows {
                line(r);
            }
            for n in &self.notes {
                println!("  note: {n}");
            }
        }
    }
}
