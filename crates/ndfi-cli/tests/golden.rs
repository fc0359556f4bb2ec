//! Golden outputs: small files from seeded generators, committed under
//! `tests/golden/`, that the current code must reproduce byte for byte.
//!
//! Every other bit-identity test compares two paths of the same build, so a
//! change that moves every path at once (a mip rounding, a renamed header
//! key, a PNG encoder setting) passes them; it fails here. Each stage reads
//! the *committed* output of the stage before (renders and bakes read the
//! golden `.mmpld`, shading reads the golden imposters), so one change shows
//! up where it happens, and files of every format version written so far
//! (dense version 1, sparse version 2, with and without colour) keep being
//! read by the current reader.
//!
//! Tolerance: none, byte for byte. A change meant to move an output is
//! blessed with
//!
//! ```sh
//! NDFI_BLESS=1 cargo test -p ndfi-cli --test golden
//! ```
//!
//! which rewrites the files that differ (and says which); run it until it
//! blesses nothing (a blessed input moves the stages that read it), then
//! commit the files with a note of why they moved. The files were made on x86-64 with AVX2; every
//! SIMD path gives the scalar path's bits (their own tests check that).

use std::path::{Path, PathBuf};
use std::process::Command;

fn golden(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name)
}

fn scratch_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-golden");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `ndfi args…` with `OUT` standing for a scratch file of `name`'s, and
/// compares that file with the golden `name` (or rewrites the golden file
/// under `NDFI_BLESS=1`). Returns a failure message, or none.
fn check<S: AsRef<str>>(name: &str, args: &[S]) -> Option<String> {
    let out = scratch_dir().join(name);
    let _ = std::fs::remove_file(&out);
    let out_s = out.to_str().unwrap();
    let g = |f: &str| golden(f).to_str().unwrap().to_string();
    let args: Vec<String> = args
        .iter()
        .map(|a| match a.as_ref() {
            "OUT" => out_s.to_string(),
            a if a.starts_with("golden:") => g(&a["golden:".len()..]),
            a => a.to_string(),
        })
        .collect();
    let o = Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args(&args)
        .output()
        .expect("run ndfi");
    if !o.status.success() {
        return Some(format!(
            "{name}: `ndfi {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    let got = std::fs::read(&out).expect("output written");
    compare(name, &got, &out)
}

/// Compares `got` (kept at `kept`) with the golden `name`, or rewrites the
/// golden file under `NDFI_BLESS=1`. Returns a failure message, or none.
fn compare(name: &str, got: &[u8], kept: &Path) -> Option<String> {
    let path = golden(name);
    let want = std::fs::read(&path).ok();
    if want.as_deref() == Some(got) {
        return None;
    }
    if std::env::var_os("NDFI_BLESS").is_some() {
        std::fs::write(&path, got).unwrap();
        eprintln!("blessed {}", path.display());
        return None;
    }
    Some(match want {
        None => format!("{name}: no golden file {} (bless it)", path.display()),
        Some(want) => {
            let at = got
                .iter()
                .zip(&want)
                .position(|(a, b)| a != b)
                .unwrap_or(got.len().min(want.len()));
            format!(
                "{name}: {} bytes against the golden {}, first difference at byte {at}; \
                 output kept at {}",
                got.len(),
                want.len(),
                kept.display()
            )
        }
    })
}

/// Checks every case and fails once with all mismatches, so a deliberate
/// change shows its whole reach in one run.
fn check_all<S: AsRef<str>>(cases: &[(&str, Vec<S>)]) {
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|(name, args)| check(name, args))
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} golden outputs differ (NDFI_BLESS=1 cargo test -p ndfi-cli --test golden \
         rewrites them when the change is meant):\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// A LAMMPS dump of a 12×12×8 lattice in three typed layers with a
/// spherical pit: typed data for the coloured cases (`ndfi gen` writes
/// MMPLD, which has no types). Written here, so its text is pinned too.
fn lattice_dump() -> String {
    let mut s = String::from(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\nN\nITEM: BOX BOUNDS pp pp pp\n\
         0 12\n0 12\n0 8\nITEM: ATOMS id type x y z\n",
    );
    let mut id = 0;
    for z in 0..8 {
        for y in 0..12 {
            for x in 0..12 {
                let (dx, dy, dz) = (x as f64 - 6.0, y as f64 - 6.0, z as f64 - 8.0);
                if dx * dx + dy * dy + dz * dz < 16.0 {
                    continue;
                }
                id += 1;
                let shift = if z % 2 == 0 { 0.0 } else { 0.5 };
                s += &format!(
                    "{id} {} {:.3} {:.3} {:.3}\n",
                    1 + z / 3,
                    x as f64 + shift,
                    y as f64 + shift,
                    z as f64 * 0.9
                );
            }
        }
    }
    s.replace("\nN\n", &format!("\n{id}\n"))
}

#[test]
fn generators_write_the_golden_particle_files() {
    check_all(&[
        (
            "shell.mmpld",
            vec![
                "gen",
                "sphere-vgroove",
                "-o",
                "OUT",
                "--n",
                "3000",
                "--seed",
                "7",
            ],
        ),
        (
            "slab.mmpld",
            vec!["gen", "slab", "-o", "OUT", "--n", "3000", "--seed", "7"],
        ),
    ]);
    // The shell in one red list colour: a tint, not per-bin sums.
    let mut red = ndfi::particles::synth::SynthKind::parse("sphere-vgroove", 3000)
        .unwrap()
        .generate(7);
    for l in &mut red.lists {
        l.color = Some([0.9, 0.3, 0.2, 1.0]);
    }
    let file = scratch_dir().join("red.mmpld");
    ndfi::particles::mmpld::write(&file, &red, &Default::default()).unwrap();
    let differs = compare("red.mmpld", &std::fs::read(&file).unwrap(), &file);
    assert!(differs.is_none(), "{}", differs.unwrap_or_default());
    // The lattice is no generator's, but it is pinned the same way.
    let dump = scratch_dir().join("lattice.dump");
    std::fs::write(&dump, lattice_dump()).unwrap();
    let differs = compare("lattice.dump", lattice_dump().as_bytes(), &dump);
    assert!(differs.is_none(), "{}", differs.unwrap_or_default());
}

/// W 32, V 2, B 4, S 2: every level, both views, a few hundred bytes to a
/// few hundred KiB.
const SMALL: [&str; 8] = ["--res", "32", "--views", "2", "--bins", "4", "--spp", "2"];

/// `ndfi CMD golden:DATA -o OUT EXTRA…`: a command on a committed input.
fn on_golden(cmd: &str, data: &str, extra: &[&str]) -> Vec<String> {
    let data = format!("golden:{data}");
    [cmd, &data, "-o", "OUT"]
        .into_iter()
        .chain(extra.iter().copied())
        .map(String::from)
        .collect()
}

#[test]
fn bakes_write_the_golden_imposters() {
    let bake = |data: &str, extra: &[&str]| on_golden("bake", data, &[&SMALL[..], extra].concat());
    let sparse = bake("shell.mmpld", &[]);
    let dense = bake("shell.mmpld", &["--repr", "dense"]);
    let f16 = bake("shell.mmpld", &["--repr", "dense", "--dtype", "f16"]);
    let colored = bake("lattice.dump", &["--color-by", "type"]);
    let tinted = bake("red.mmpld", &[]);
    // Dense colour is four tensors a level: one view of W 16 keeps it small.
    let colored_dense = on_golden(
        "bake",
        "lattice.dump",
        &[
            "--res",
            "16",
            "--views",
            "1",
            "--bins",
            "4",
            "--spp",
            "2",
            "--color-by",
            "type",
            "--repr",
            "dense",
        ],
    );
    // Occlusion sums (and occlusion × albedo with colour), by both methods.
    let occluded = bake(
        "lattice.dump",
        &["--color-by", "type", "--ao", "rays", "--ao-rays", "4"],
    );
    let occluded_fast = bake("shell.mmpld", &["--ao", "fast"]);
    check_all(&[
        ("occluded.ndf", occluded),
        ("occluded-fast.ndf", occluded_fast),
        ("sparse.ndf", sparse),
        ("dense.ndf", dense),
        ("dense-f16.ndf", f16),
        ("colored.ndf", colored),
        ("tinted.ndf", tinted),
        ("colored-dense.ndf", colored_dense),
    ]);
}

#[test]
fn every_render_method_draws_the_golden_pixels() {
    let render = |data: &str, extra: &[&str]| {
        on_golden("render", data, &[&["--res", "64"][..], extra].concat())
    };
    let direct = render("shell.mmpld", &["--spp", "1"]);
    let truth = render("shell.mmpld", &["--spp", "4", "--view", "30,20"]);
    let ndf = render("shell.mmpld", &["--method", "ndf", "--view", "30,20"]);
    let persp = render(
        "shell.mmpld",
        &[
            "--method",
            "ndf",
            "--perspective",
            "40",
            "--brdf",
            "blinn-phong",
        ],
    );
    let volume = render("shell.mmpld", &["--method", "volume"]);
    let blend = render("shell.mmpld", &["--method", "blend"]);
    let colored = render(
        "lattice.dump",
        &["--method", "ndf", "--color-by", "type", "--view", "30,40"],
    );
    let tinted = render("red.mmpld", &["--method", "ndf", "--view", "30,20"]);
    let colored_truth = render(
        "lattice.dump",
        &["--spp", "2", "--color-by", "type", "--view", "30,40"],
    );
    let truth_ao = render(
        "lattice.dump",
        &[
            "--spp",
            "2",
            "--ao",
            "rays",
            "--ao-rays",
            "4",
            "--env",
            "cube",
            "--view",
            "30,40",
        ],
    );
    let ndf_ao = render(
        "shell.mmpld",
        &[
            "--method",
            "ndf",
            "--ao",
            "fast",
            "--env",
            "white",
            "--ao-strength",
            "0.7",
        ],
    );
    check_all(&[
        ("render-truth-ao.png", truth_ao),
        ("render-ndf-ao-fast.png", ndf_ao),
        ("render-direct.png", direct),
        ("render-truth.png", truth),
        ("render-ndf.png", ndf),
        ("render-ndf-perspective.png", persp),
        ("render-volume.png", volume),
        ("render-blend.png", blend),
        ("render-ndf-colored.png", colored),
        ("render-ndf-tinted.png", tinted),
        ("render-truth-colored.png", colored_truth),
    ]);
}

/// Shading reads the committed imposters: files of every format version
/// written so far keep shading to the same pixels.
#[test]
fn golden_imposters_shade_to_the_golden_pixels() {
    let shade = |data: &str, extra: &[&str]| on_golden("shade", data, extra);
    let at_64 = ["--res", "64"];
    check_all(&[
        ("shade-sparse.png", shade("sparse.ndf", &at_64)),
        ("shade-dense.png", shade("dense.ndf", &at_64)),
        (
            "shade-dense-f16.png",
            shade("dense-f16.ndf", &["--res", "48", "--view", "30,20"]),
        ),
        ("shade-tinted.png", shade("tinted.ndf", &at_64)),
        (
            "shade-occluded.png",
            shade("occluded.ndf", &["--res", "64", "--env", "cube"]),
        ),
        ("shade-colored.png", shade("colored.ndf", &at_64)),
        (
            "shade-colored-dense.png",
            shade("colored-dense.ndf", &["--res", "16", "--mip", "1"]),
        ),
    ]);
}
