//! POV-Ray carries the colours: `ndfi render` (the ground truth) against
//! POV-Ray 3.7 rendering what `ndfi export-pov` writes, with the same
//! options, for coloured scenes: per-particle colours, MMPLD list colours,
//! and a LAMMPS dump coloured by `--color-by type`. The uncoloured and
//! library-level counterpart is `ndfi-pov/tests/povray.rs`; this one goes
//! through the command line, the way `export-pov` tells its user to
//! render (`+FN16 File_Gamma=sRGB`, a PNG read back as ndfi reads PNGs).
//!
//! Sampling is matched as there: POV renders `S·W × S·H` with one ray per
//! pixel centre and no antialiasing, box-reduced by `S×S` in linear RGB,
//! the grid `render --spp S` samples. Same tolerances, same metric (RMSE
//! and the largest difference, linear RGB), PSNR printed. The negative
//! control of each case: the ground truth of the file with two colours
//! swapped must fail against the same POV-Ray image.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ndfi::math::{Image, SplitMix64};
use ndfi::particles::mmpld::{self, WriteOptions};
use ndfi::particles::{ListInfo, ParticleSet};

/// Samples per pixel side on both sides.
const S: u32 = 8;
/// The tolerances of `ndfi-pov/tests/povray.rs`: one edge flip per pixel
/// (`MAX_ABS`), a handful per image (`RMSE`).
const MAX_ABS: f64 = 1.5 / (S * S) as f64;
const RMSE: f64 = 5.0e-4;

fn ndfi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args(args)
        .output()
        .expect("run ndfi")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("ndfi-cli-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// `true` when povray runs. In CI (`CI` set) a missing povray fails; a
/// developer box skips with a notice.
fn have_povray() -> bool {
    let ok = Command::new("povray")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "povray (POV-Ray 3.7) is not installed: install it (apt-get install povray) to run the POV-Ray comparison"
        );
        eprintln!("SKIPPED: povray not found; the coloured POV-Ray comparison needs POV-Ray 3.7");
    }
    ok
}

#[derive(Clone, Copy, Debug)]
struct Metrics {
    rmse: f64,
    max_abs: f64,
}

impl Metrics {
    fn within_tolerance(&self) -> bool {
        self.rmse <= RMSE && self.max_abs <= MAX_ABS
    }
    fn psnr(&self) -> f64 {
        -20.0 * self.rmse.log10()
    }
}

fn compare(a: &Image, b: &Image) -> Metrics {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let (mut sq, mut max_abs) = (0.0f64, 0.0f64);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        for c in 0..3 {
            let d = (p[c] as f64 - q[c] as f64).abs();
            sq += d * d;
            max_abs = max_abs.max(d);
        }
    }
    Metrics {
        rmse: (sq / (3 * a.pixels.len()) as f64).sqrt(),
        max_abs,
    }
}

/// One comparison: a data file and the options both commands get.
struct Case {
    name: &'static str,
    data: PathBuf,
    /// The same file with two colours swapped (the negative control).
    swapped: PathBuf,
    args: Vec<&'static str>,
}

const W: u32 = 64;

/// `ndfi render` of `data` at `W²`, `S×S` samples a pixel, as linear RGB.
fn ground_truth(case: &Case, data: &Path, dir: &Path) -> Image {
    let out = dir.join(format!(
        "{}.exr",
        data.file_stem().unwrap().to_string_lossy()
    ));
    let (res, spp) = (W.to_string(), S.to_string());
    let mut args = vec![
        "render",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--res",
        &res,
        "--spp",
        &spp,
    ];
    args.extend(&case.args);
    let o = ndfi(&args);
    assert!(o.status.success(), "{}: {}", case.name, stderr(&o));
    let img = ndfi::image::read_image(&out).unwrap();
    let peak = img
        .pixels
        .iter()
        .flat_map(|p| &p[..3])
        .fold(0.0f32, |a, &b| a.max(b));
    // POV's PNG clips at 1: a brighter scene would compare clipping, not shading.
    assert!(
        peak < 0.999,
        "{}: peak radiance {peak} would clip",
        case.name
    );
    img
}

/// `ndfi export-pov` of the case, rendered by POV-Ray at `S·W` without
/// antialiasing into a 16-bit sRGB PNG (as export-pov says), read back
/// linear and box-reduced by `S×S`.
fn povray(case: &Case, dir: &Path) -> Image {
    let res = W.to_string();
    let scene = dir.join("scene.pov");
    let mut args = vec![
        "export-pov",
        case.data.to_str().unwrap(),
        "-o",
        scene.to_str().unwrap(),
        "--res",
        &res,
    ];
    args.extend(&case.args);
    let o = ndfi(&args);
    assert!(o.status.success(), "{}: {}", case.name, stderr(&o));
    let out = Command::new("povray")
        .current_dir(dir) // POV's default I/O restrictions allow the working directory.
        .args([
            "+Iscene.pov",
            "+Oout.png",
            "+FN16",
            "File_Gamma=sRGB",
            "-A",
            "-D",
            "-V",
            "-P",
        ])
        .arg(format!("+W{}", W * S))
        .arg(format!("+H{}", W * S))
        .output()
        .expect("run povray");
    assert!(
        out.status.success(),
        "{}: povray failed:\n{}",
        case.name,
        String::from_utf8_lossy(&out.stderr)
    );
    let full = ndfi::image::read_image(&dir.join("out.png")).unwrap();
    assert_eq!((full.width, full.height), (W * S, W * S));
    // S×S box means, S a power of two: halvings by the project's 2×2 box.
    assert!(S.is_power_of_two());
    let mut img = full;
    while img.width > W {
        img = img.downsample2x2();
    }
    img.pixels.iter_mut().for_each(|p| p[3] = 1.0);
    img
}

/// About 150 spheres of varied radii and one big one, in colours far apart.
fn spheres(seed: u64) -> (Vec<[f32; 3]>, Vec<f32>) {
    let mut rng = SplitMix64::new(seed);
    let mut pos: Vec<[f32; 3]> = (0..150)
        .map(|_| {
            [
                8.0 * rng.next_f32(),
                6.0 * rng.next_f32(),
                2.0 * rng.next_f32(),
            ]
        })
        .collect();
    let mut radii: Vec<f32> = (0..150).map(|_| 0.25 + 0.45 * rng.next_f32()).collect();
    pos.push([6.0, 4.5, 1.0]);
    radii.push(1.8);
    (pos, radii)
}

/// An MMPLD file with per-particle colours (`swap`: the big sphere and
/// particle 0 trade theirs).
fn per_particle_file(path: &Path, swap: bool) {
    let (pos, radii) = spheres(3);
    let mut rng = SplitMix64::new(4);
    let mut colors: Vec<[f32; 4]> = (0..pos.len())
        .map(|_| {
            [
                0.15 + 0.8 * rng.next_f32(),
                0.15 + 0.8 * rng.next_f32(),
                0.15 + 0.8 * rng.next_f32(),
                1.0,
            ]
        })
        .collect();
    let big = pos.len() - 1;
    colors[big] = [0.9, 0.3, 0.1, 1.0];
    colors[0] = [0.1, 0.4, 0.9, 1.0];
    if swap {
        colors.swap(0, big);
    }
    let mut set = ParticleSet::from_positions(&pos, 1.0);
    set.radius = Some(radii);
    set.color = Some(colors);
    mmpld::write(path, &set, &WriteOptions::default()).unwrap();
}

/// An MMPLD file of three lists, each with its own colour and no colour per
/// particle (`swap`: the first two lists trade colours).
fn list_colour_file(path: &Path, swap: bool) {
    let (pos, _) = spheres(5);
    let mut set = ParticleSet::from_positions(&pos, 0.45);
    let mut colours = [
        [0.85, 0.2, 0.2, 1.0],
        [0.2, 0.75, 0.3, 1.0],
        [0.3, 0.4, 0.9, 1.0],
    ];
    if swap {
        colours.swap(0, 1);
    }
    let n = pos.len();
    let cuts = [0, n / 3, 2 * n / 3, n];
    set.lists = (0..3)
        .map(|k| ListInfo {
            range: cuts[k]..cuts[k + 1],
            radius: [0.45, 0.35, 0.55][k],
            color: Some(colours[k]),
            description: String::new(),
            stated_bbox: None,
        })
        .collect();
    mmpld::write(path, &set, &WriteOptions::default()).unwrap();
}

/// A LAMMPS dump of three types with radii (`swap`: types 1 and 2 trade).
fn typed_dump(path: &Path, swap: bool) {
    let (pos, radii) = spheres(9);
    let mut text = format!("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{}\n", pos.len());
    text += "ITEM: BOX BOUNDS pp pp pp\n0 10\n0 10\n0 4\nITEM: ATOMS id type x y z radius\n";
    for (i, (p, r)) in pos.iter().zip(&radii).enumerate() {
        let mut t = 1 + i % 3;
        if swap && t < 3 {
            t = 3 - t;
        }
        text += &format!("{} {t} {} {} {} {r}\n", i + 1, p[0], p[1], p[2]);
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn povray_renders_the_exported_colours_like_ndfi() {
    if !have_povray() {
        return;
    }
    let mut cases = Vec::new();
    let dir = scratch("pov-colours");
    let mut make =
        |name: &'static str, ext: &str, write: fn(&Path, bool), args: Vec<&'static str>| {
            let data = dir.join(format!("{name}.{ext}"));
            let swapped = dir.join(format!("{name}-swapped.{ext}"));
            write(&data, false);
            write(&swapped, true);
            cases.push(Case {
                name,
                data,
                swapped,
                args,
            });
        };
    let bg = "0.1,0.12,0.15";
    make(
        "per_particle_ortho_lambert",
        "mmpld",
        per_particle_file,
        vec![
            "--view",
            "30,40",
            "--brdf",
            "lambert",
            "--albedo",
            "0.8",
            "--light",
            "120,50,0.9",
            "--light",
            "-60,20,0.3",
            "--ambient",
            "0.04",
            "--background",
            bg,
        ],
    );
    make(
        "list_colours_perspective_phong",
        "mmpld",
        list_colour_file,
        vec![
            "--view",
            "-40,25",
            "--perspective",
            "40",
            "--brdf",
            "phong",
            "--albedo",
            "0.6,0.55,0.5",
            "--specular",
            "0.25",
            "--shininess",
            "30",
            "--light",
            "60,40,0.8",
            "--ambient",
            "0.03",
            "--background",
            bg,
        ],
    );
    make(
        "color_by_type_ortho_blinn_phong",
        "dump",
        typed_dump,
        vec![
            "--color-by",
            "type",
            "--view",
            "200,60",
            "--brdf",
            "blinn-phong",
            "--albedo",
            "0.7",
            "--specular",
            "0.2",
            "--shininess",
            "20",
            "--light",
            "30,50,0.6",
            "--ambient",
            "0.05",
            "--background",
            bg,
        ],
    );
    let mut failures = Vec::new();
    for case in &cases {
        let work = dir.join(case.name);
        std::fs::create_dir_all(&work).unwrap();
        let truth = ground_truth(case, &case.data, &work);
        // Coloured: the spheres are not all one hue.
        let hues = truth
            .pixels
            .iter()
            .filter(|p| (p[0] - p[2]).abs() > 0.05 || (p[1] - p[2]).abs() > 0.05)
            .count();
        assert!(
            hues * 5 > truth.pixels.len(),
            "{}: only {hues} of {} pixels are coloured",
            case.name,
            truth.pixels.len()
        );
        let pov = povray(case, &work);
        let m = compare(&truth, &pov);
        eprintln!(
            "{}: {m:?}, PSNR {:.1} dB (tolerance rmse {RMSE}, max {MAX_ABS:.4})",
            case.name,
            m.psnr()
        );
        if !m.within_tolerance() {
            failures.push(format!("{}: {m:?}", case.name));
        }
        let control = compare(&ground_truth(case, &case.swapped, &work), &pov);
        eprintln!(
            "  control, two colours swapped: {control:?}, PSNR {:.1} dB",
            control.psnr()
        );
        assert!(
            !control.within_tolerance(),
            "{}: the control (two colours swapped) passes ({control:?}): the comparison cannot see colour",
            case.name
        );
    }
    assert!(failures.is_empty(), "outside tolerance: {failures:#?}");
    let _ = std::fs::remove_dir_all(&dir);
}
