//! The quick evaluation as CI runs it: every headline claim must hold, and
//! the report, its CSV tables and its images must exist and parse.

use std::path::Path;

use ndfi_eval::{claims, run_eval, EvalOptions};

/// Parses `path` as the CSV the evaluation writes: a header, then rows of
/// the same width; returns the header and the rows.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).expect("csv exists");
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(String::from)
        .collect();
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    for r in &rows {
        assert_eq!(
            r.len(),
            header.len(),
            "{}: ragged row {r:?}",
            path.display()
        );
    }
    assert!(!rows.is_empty(), "{}: no rows", path.display());
    (header, rows)
}

fn column(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<f64> {
    let k = header.iter().position(|h| h == name).expect("column");
    rows.iter()
        .filter(|r| !r[k].is_empty())
        .map(|r| {
            r[k].parse::<f64>()
                .unwrap_or_else(|_| panic!("{name}: {}", r[k]))
        })
        .collect()
}

#[test]
fn quick_eval_holds_every_claim_and_writes_a_parsable_report() {
    let dir = std::env::temp_dir().join(format!("ndfi-eval-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let report = run_eval(
        &dir,
        &EvalOptions {
            quick: true,
            seed: 1,
            progress: &|line| eprintln!("{line}"),
        },
    )
    .expect("quick eval runs");

    for id in [
        claims::MACRO_NDF_BEATS_DIRECT,
        claims::MIP_CONSISTENCY,
        claims::BINS_MONOTONE,
        claims::DIRECT_FLICKERS,
        claims::NDF_STABLE,
        claims::MICRO_GEOMETRY_REPRODUCED,
        claims::LIVE_BEATS_BAKED_OFF_GRID,
        claims::LIVE_WITHIN_BINNING,
        claims::AO_WITHIN_BINNING,
        claims::AO_FAST_CAPTURES_OCCLUSION,
    ] {
        let c = report
            .claim(id)
            .unwrap_or_else(|| panic!("claim {id} missing"));
        assert!(c.measured.is_finite(), "{id}: {c:?}");
        assert!(c.holds, "headline claim broke: {c:?}");
    }
    assert!(report.all_hold());

    let md = std::fs::read_to_string(dir.join("REPORT.md")).expect("REPORT.md");
    for e in ["E1", "E2", "E3", "E4", "E5", "E6", "E7", "E8", "E9"] {
        assert!(md.contains(&format!("## {e} ")), "REPORT.md lacks {e}");
    }
    // Every image the report embeds exists and is a PNG.
    let mut embedded = 0;
    for part in md.split("](").skip(1) {
        let name = &part[..part.find(')').expect("closing paren")];
        let bytes = std::fs::read(dir.join(name)).expect("embedded image exists");
        assert_eq!(&bytes[1..4], b"PNG", "{name}");
        embedded += 1;
    }
    assert_eq!(embedded, 9, "one montage per experiment E1–E9");

    let csv = |n: &str| read_csv(&dir.join(n));
    let (h, rows) = csv("e1_scale_sweep.csv");
    let ppp = column(&h, &rows, "ppp");
    assert!(ppp.iter().any(|&p| p < 1.0) && ppp.iter().any(|&p| p >= 10.0));
    assert!(column(&h, &rows, "psnr_srgb_db")
        .iter()
        .all(|v| v.is_finite()));
    let (h, rows) = csv("e2_bins.csv");
    assert_eq!(rows.len(), 8, "4 bin counts × 2 mappings");
    assert!(column(&h, &rows, "rmse_linear").iter().all(|&v| v > 0.0));
    let (h, rows) = csv("e4_mip_consistency.csv");
    assert!(column(&h, &rows, "max_abs_rgba").iter().all(|&v| v <= 1e-5));
    // E3: per sphere the imposter and the volume against the truth, per pair
    // the truths, the imposters and the volumes against each other.
    let (h, rows) = csv("e3_micro_geometry.csv");
    let k = h.iter().position(|c| c == "pair").expect("pair column");
    for (what, n) in [
        ("ndf-vs-truth", 4),
        ("volume-vs-truth", 4),
        ("truth-vs-truth", 6),
        ("ndf-vs-ndf", 6),
        ("volume-vs-volume", 6),
    ] {
        assert_eq!(rows.iter().filter(|r| r[k] == what).count(), n, "{what}");
    }
    assert_eq!(rows.len(), 26);
    assert!(column(&h, &rows, "rmse_linear").iter().all(|&v| v > 0.0));
    for n in ["e5_temporal.csv", "e6_radius_sweep.csv", "e7_lighting.csv"] {
        csv(n);
    }
    // E8: four methods for each off-grid direction (baked ones blank under
    // perspective), the live NDF's PSNR finite everywhere.
    let (h, rows) = csv("e8_off_grid.csv");
    let m = h.iter().position(|c| c == "method").expect("method column");
    let live: Vec<&Vec<String>> = rows.iter().filter(|r| r[m] == "live NDF").collect();
    assert_eq!(
        live.len(),
        10,
        "4 directions and a perspective camera, 2 datasets"
    );
    assert_eq!(rows.len(), 4 * live.len());
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap())
            .expect("report.json parses");
    assert_eq!(
        json["claims"].as_array().map(Vec::len),
        Some(report.claims.len())
    );
    assert!(!dir.join(".work").exists(), "scratch imposters removed");
    std::fs::remove_dir_all(&dir).unwrap();
}
