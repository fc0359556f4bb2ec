//! The README promises a one-line numpy load of an imposter. This test runs
//! exactly that line in Python (numpy + safetensors, installed in a venv by
//! `.ci/run`, found through `NDFI_PYTHON`) and checks shapes and values
//! against the Rust reader.

mod common;

use std::process::Command;

use common::{bake_open, random_spheres};
use ndfi_ndf::{BakeParams, Repr};

fn python() -> Option<String> {
    if let Ok(p) = std::env::var("NDFI_PYTHON") {
        return Some(p);
    }
    // Outside CI a developer may have both packages on the system python.
    let ok = Command::new("python3")
        .args(["-c", "import numpy, safetensors, scipy"])
        .output()
        .is_ok_and(|o| o.status.success());
    ok.then(|| "python3".to_string())
}

/// [`python`], or `None` after printing SKIPPED outside CI; in CI a missing
/// interpreter is a failure, never a silent pass.
fn python_or_skip() -> Option<String> {
    let py = python();
    if py.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI must provide numpy + safetensors + scipy (NDFI_PYTHON); see .ci/run"
        );
        eprintln!("SKIPPED: no python with numpy + safetensors + scipy (set NDFI_PYTHON)");
    }
    py
}

/// Runs `script` with `py` and returns its standard output; a failing
/// script fails the test with its error.
fn run_python(py: &str, script: &str) -> String {
    let out = Command::new(py)
        .args(["-c", script])
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "python failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn numpy_loads_the_imposter_in_one_line() {
    let Some(py) = python_or_skip() else {
        return;
    };
    let params = BakeParams {
        res: 12,
        views: 3,
        bins: 4,
        spp: 3,
        ..BakeParams::default()
    };
    let imp = bake_open(&random_spheres(40, 7), &params, "numpy.ndf");
    let info = imp.info();
    // Rust-side reference: total mass and one value of every level.
    let mut expect = Vec::new();
    for (l, lv) in info.levels.iter().enumerate() {
        let mut total = 0.0f64;
        for v in 0..9 {
            total += imp
                .view_slice(l, v)
                .unwrap()
                .iter()
                .map(|x| *x as f64)
                .sum::<f64>();
        }
        let probe = imp.pixel(l, 4, lv.res / 2, lv.res / 2).unwrap()[5];
        expect.push((lv.res, total, probe));
    }
    let script = format!(
        r#"
from safetensors.numpy import load_file
t = load_file({path:?})
import json
out = []
for l in range({levels}):
    a = t[f"level{{l}}"]
    w = a.shape[2]
    out.append([list(a.shape), str(a.dtype), float(a.astype("float64").sum()),
                float(a[4 // 3, 4 % 3, w // 2, w // 2].reshape(-1)[5])])
print(json.dumps(out))
"#,
        path = imp.path().to_string_lossy(),
        levels = info.levels.len()
    );
    let text = run_python(&py, &script);
    let got: Vec<(Vec<u64>, String, f64, f64)> = serde_json::from_str(text.trim()).unwrap();
    assert_eq!(got.len(), expect.len());
    for ((shape, dtype, total, probe), (res, etotal, eprobe)) in got.iter().zip(&expect) {
        let r = *res as u64;
        assert_eq!(shape, &vec![3, 3, r, r, 4, 4]);
        assert_eq!(dtype, "float32");
        assert!(
            (total - etotal).abs() <= 1e-9 * etotal.abs().max(1.0),
            "{total} vs {etotal}"
        );
        assert_eq!(*probe as f32, *eprobe);
    }
}

/// A coloured imposter's colour sums load in the same line, `color0` of
/// shape `[V, V, W, W, 3, B, B]`, with the Rust reader's values.
#[test]
fn numpy_loads_the_colour_sums_too() {
    let Some(py) = python_or_skip() else {
        return;
    };
    let mut set = random_spheres(40, 8);
    set.color = Some(
        (0..set.len())
            .map(|i| [(i % 3) as f32 / 2.0, 0.5, 1.0 - (i % 5) as f32 / 4.0, 1.0])
            .collect(),
    );
    let params = BakeParams {
        res: 12,
        views: 2,
        bins: 4,
        spp: 3,
        color: true,
        ..BakeParams::default()
    };
    let imp = bake_open(&set, &params, "numpy_colour.ndf");
    let total: f64 = (0..4)
        .map(|v| {
            imp.color_slice(0, v)
                .unwrap()
                .iter()
                .map(|x| *x as f64)
                .sum::<f64>()
        })
        .sum();
    let script = format!(
        r#"
from safetensors.numpy import load_file
t = load_file({path:?})
a = t["color0"]
print(list(a.shape), float(a.astype("float64").sum()))
"#,
        path = imp.path().to_string_lossy()
    );
    let text = run_python(&py, &script);
    let (shape, sum) = text.trim().rsplit_once(' ').unwrap();
    assert_eq!(shape, "[2, 2, 12, 12, 3, 4, 4]");
    let sum: f64 = sum.parse().unwrap();
    assert!(
        total > 0.0 && (sum - total).abs() <= 1e-9 * total,
        "{sum} vs {total}"
    );
}

/// A sparse file's level 0 loads as one scipy CSR matrix in one line (the
/// README's), and numpy's 2×2 block sums of it are level 1, bit for bit
/// the Rust reader's values.
#[test]
fn scipy_loads_a_sparse_level_in_one_line() {
    let Some(py) = python_or_skip() else {
        return;
    };
    let set = random_spheres(40, 11);
    let params = BakeParams {
        res: 12,
        views: 2,
        bins: 4,
        spp: 3,
        repr: Repr::Sparse,
        ..BakeParams::default()
    };
    let imp = bake_open(&set, &params, "scipy_sparse.ndf");
    let total: f64 = (0..4)
        .map(|v| {
            imp.view_slice(0, v)
                .unwrap()
                .iter()
                .map(|x| *x as f64)
                .sum::<f64>()
        })
        .sum();
    // Level 1 (6×6 pixels), pixel (4, 2) of view 3 (j 1, i 1).
    let probe = imp.pixel(1, 3, 4, 2).unwrap();
    let script = format!(
        r#"
from safetensors.numpy import load_file
import numpy as np, scipy.sparse
t = load_file({path:?})
counts = scipy.sparse.csr_matrix((t.get("level0.counts", np.ones(len(t["level0.bins"]), np.uint32)), t["level0.bins"], t["level0.indptr"]), shape=(2*2*12*12, 16))
c = counts.toarray().reshape(2, 2, 12, 12, 16)
ndf0 = c.astype("float32") / np.float32(3 * 3)
ndf1 = c.reshape(2, 2, 6, 2, 6, 2, 16).sum(axis=(3, 5)).astype("float32") / np.float32(3 * 3 * 4)
print(float(ndf0.astype("float64").sum()), " ".join(repr(float(x)) for x in ndf1[1, 1, 2, 4]))
"#,
        path = imp.path().to_string_lossy()
    );
    let text = run_python(&py, &script);
    let mut it = text.split_whitespace().map(|t| t.parse::<f64>().unwrap());
    let sum = it.next().unwrap();
    assert!(
        total > 0.0 && (sum - total).abs() <= 1e-6 * total,
        "{sum} vs {total}"
    );
    let pixel: Vec<f32> = it.map(|x| x as f32).collect();
    assert_eq!(pixel, probe);
}
