//! The `ndfi` binary end to end: the README's first command runs and writes
//! what it promises, and bad input ends in one clear message naming the file
//! and the place, with a non-zero exit and no panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ndfi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args(args)
        .output()
        .expect("run ndfi")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-cli-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_dir_all(&p);
    let _ = std::fs::remove_file(&p);
    p
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A failure: non-zero exit, one `error:` line naming `file`, no panic.
fn assert_clean_failure(o: &Output, file: &Path, place: &str) {
    let e = stderr(o);
    assert!(!o.status.success(), "expected failure, got success: {e}");
    assert!(!e.contains("panicked"), "panic: {e}");
    assert!(e.starts_with("error: "), "{e}");
    assert!(
        e.contains(&file.display().to_string()),
        "file not named: {e}"
    );
    assert!(e.contains(place), "`{place}` not in: {e}");
}

#[test]
fn demo_writes_images_numbers_and_an_imposter() {
    let out = scratch("demo");
    let o = ndfi(&[
        "demo",
        "--out",
        out.to_str().unwrap(),
        "--n",
        "20000",
        "--res",
        "32",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "dataset.mmpld",
        "dataset.ndf",
        "info.txt",
        "imposter.txt",
        "direct.png",
        "ndf.png",
        "ground_truth.png",
        "montage.png",
        "off_grid.png",
        "results.txt",
    ] {
        assert!(out.join(f).is_file(), "demo did not write {f}");
    }
    let results = std::fs::read_to_string(out.join("results.txt")).unwrap();
    assert!(results.contains("round trip bit-exact"), "{results}");
    assert!(
        results.contains("direct 1-spp") && results.contains("NDF imposter"),
        "{results}"
    );
    // Off the grid the live NDF beats the baked imposter's nearest view.
    let psnr_of = |name: &str| -> f64 {
        let line = results.lines().find(|l| l.starts_with(name)).unwrap();
        line[name.len()..]
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(
        psnr_of("live NDF") > psnr_of("baked nearest") + 3.0,
        "{results}"
    );
    // The imposter it wrote is a valid one.
    let info = ndfi(&["info", out.join("dataset.ndf").to_str().unwrap()]);
    assert!(info.status.success(), "{}", stderr(&info));
    assert!(String::from_utf8_lossy(&info.stdout).contains("views:       4×4"));
}

#[test]
fn gen_then_info_reports_the_count() {
    let f = scratch("gas.mmpld");
    let o = ndfi(&["gen", "gas", "-o", f.to_str().unwrap(), "--n", "1000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = ndfi(&["info", f.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("particles:   1000"), "{text}");
    assert!(text.contains("MMPLD 1.3 (103)"), "{text}");
}

#[test]
fn truncated_mmpld_names_file_and_offset() {
    let f = scratch("cut.mmpld");
    let o = ndfi(&["gen", "gas", "-o", f.to_str().unwrap(), "--n", "100"]);
    assert!(o.status.success());
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() - 5]).unwrap();
    for cmd in ["info", "render", "bake"] {
        let out = scratch("cut-out.ndf");
        let o = match cmd {
            "info" => ndfi(&["info", f.to_str().unwrap()]),
            _ => ndfi(&[cmd, f.to_str().unwrap(), "-o", out.to_str().unwrap()]),
        };
        assert_clean_failure(&o, &f, "byte offset");
        assert!(!out.exists(), "{cmd} left an output behind");
    }
}

#[test]
fn nan_coordinate_and_zero_radius_name_the_line() {
    let xyz = scratch("nan.xyz");
    std::fs::write(&xyz, "2\ncomment\nAl 0 0 0\nAl 1 nan 0\n").unwrap();
    assert_clean_failure(&ndfi(&["info", xyz.to_str().unwrap()]), &xyz, "line 4");
    let dump = scratch("zero.dump");
    std::fs::write(
        &dump,
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n\
         ITEM: ATOMS id type x y z radius\n1 1 0.5 0.5 0.5 0\n",
    )
    .unwrap();
    assert_clean_failure(&ndfi(&["info", dump.to_str().unwrap()]), &dump, "line 10");
}

#[test]
fn bad_options_are_refused_before_any_work() {
    let o = ndfi(&["render", "x.mmpld", "-o", "y.png", "--light", "30"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--light"), "{}", stderr(&o));
    let o = ndfi(&["gen", "no-such-kind", "-o", "z.mmpld"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("possible values"), "{}", stderr(&o));
}

/// A missing input or output directory: the file and the system's reason,
/// said once (each crate's I/O error shows its inner message itself and so
/// must not also hand it on as the error's source, or the chain repeats it).
#[test]
fn missing_files_give_the_reason_once() {
    let reason = std::io::Error::from_raw_os_error(2).to_string();
    let data = scratch("few.mmpld");
    let o = ndfi(&["gen", "gas", "-o", data.to_str().unwrap(), "--n", "50"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let missing = scratch("no-such-dir");
    let (d, m) = (data.to_str().unwrap(), missing.to_str().unwrap());
    let out = |name: &str| missing.join(name).to_str().unwrap().to_owned();
    let cases: [(Vec<String>, PathBuf); 6] = [
        (
            vec!["info".into(), out("in.mmpld")],
            missing.join("in.mmpld"),
        ),
        (
            vec![
                "bake".into(),
                d.into(),
                "-o".into(),
                out("x.ndf"),
                "--res".into(),
                "8".into(),
            ],
            ndfi::ndf::partial_path(&missing.join("x.ndf")),
        ),
        (
            vec![
                "render".into(),
                d.into(),
                "-o".into(),
                out("x.png"),
                "--res".into(),
                "8".into(),
            ],
            missing.join("x.png"),
        ),
        (
            vec!["export-pov".into(), d.into(), "-o".into(), out("x.pov")],
            missing.join("x.pov"),
        ),
        (
            vec!["shade".into(), out("x.ndf"), "-o".into(), out("y.png")],
            missing.join("x.ndf"),
        ),
        (
            vec!["compare".into(), out("a.png"), out("b.png")],
            missing.join("a.png"),
        ),
    ];
    for (args, file) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (o, at) = (ndfi(&args), file.display().to_string());
        let e = stderr(&o);
        assert!(
            !o.status.success() && !e.contains("panicked"),
            "{args:?}: {e}"
        );
        // (`bake` states its plan on the line before.)
        let line = e
            .lines()
            .find(|l| l.starts_with("error: "))
            .unwrap_or_default();
        assert!(line.contains(&at), "{args:?}: file not named: {e}");
        assert_eq!(e.matches(&reason).count(), 1, "{args:?}: {e}");
        assert!(line.ends_with(&reason), "{args:?}: {e}");
        assert!(!Path::new(m).exists(), "{args:?} made the directory");
    }
}

/// A file without particles: every command that draws refuses it up front,
/// naming the file, and writes nothing.
#[test]
fn empty_files_are_refused_naming_the_file() {
    let xyz = scratch("empty.xyz");
    std::fs::write(&xyz, "0\nno atoms\n").unwrap();
    for (cmd, ext) in [("bake", "ndf"), ("render", "png"), ("export-pov", "pov")] {
        let out = scratch(&format!("empty-out.{ext}"));
        let o = ndfi(&[cmd, xyz.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert_clean_failure(&o, &xyz, "holds no particles");
        assert_eq!(stderr(&o).lines().count(), 1, "{cmd}: {}", stderr(&o));
        assert!(!out.exists(), "{cmd} left an output behind");
    }
}

/// Ctrl-C during a bake: the bake stops after the view in hand, removes its
/// partial file and exits with the shell's 130; nothing that reads as an
/// imposter, and no partial file, is left.
#[cfg(unix)]
#[test]
fn ctrl_c_stops_a_bake_and_leaves_nothing() {
    let data = scratch("sigint.mmpld");
    let o = ndfi(&["gen", "gas", "-o", data.to_str().unwrap(), "--n", "20000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = scratch("sigint.ndf");
    let partial = ndfi::ndf::partial_path(&out);
    let _ = std::fs::remove_file(&partial);
    // 256 views of 1024² samples: many seconds, of which this waits for one.
    let mut child = Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args(["bake", data.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .args(["--res", "64", "--spp", "16", "--views", "16", "--bins", "2"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run ndfi");
    let t = std::time::Instant::now();
    while !partial.exists() {
        assert!(t.elapsed().as_secs() < 60, "the bake never started");
        assert!(child.try_wait().unwrap().is_none(), "the bake ended early");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = Command::new("sh")
        .args(["-c", &format!("kill -INT {}", child.id())])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(130), "{e}");
    assert!(e.contains("interrupted") && !e.contains("panicked"), "{e}");
    assert!(
        !out.exists() && !partial.exists(),
        "left a file behind: {e}"
    );
}

/// `render --method ndf` writes the live NDF of exactly the render camera,
/// shaded: the same image as the library computes for those options, with
/// sampling and shading timed apart; options that do not apply are refused.
#[test]
fn render_method_ndf_is_the_live_ndf_of_the_render_camera() {
    use ndfi::math::Vec3;
    use ndfi::ndf::{LiveNdf, LiveParams, MipChoice};
    use ndfi::raycast::{Camera, Scene, ViewBasis};
    use ndfi::shade::Lighting;
    let dir = scratch("live-ndf");
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("gas.mmpld");
    let o = ndfi(&["gen", "gas", "-o", data.to_str().unwrap(), "--n", "3000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = dir.join("live.exr");
    let o = ndfi(&[
        "render",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--method",
        "ndf",
        "--res",
        "48",
        "--height",
        "40",
        "--view",
        "77,41",
        "--bins",
        "6",
        "--spp",
        "3",
        "--light",
        "20,30,1.5",
        "--ambient",
        "0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("sampled in") && e.contains("shaded in"), "{e}");
    let got = ndfi::image::read_image(&out).unwrap();
    // The same computation through the library.
    let set = ndfi::particles::read_path(&data, &Default::default()).unwrap();
    let scene = Scene::new(&set);
    let omega = ndfi::spec::parse_az_el("77,41").unwrap().direction();
    let basis = ViewBasis::from_direction(omega, Vec3::Z);
    let cam = Camera::ortho(scene.frame(), basis, 48, 40);
    let params = LiveParams {
        bins: 6,
        spp: 3,
        ..LiveParams::default()
    };
    // As the CLI colours it: the file's one white list colour is no tint,
    // and no per-bin sums either (docs/design.md §3.9).
    let colors = ndfi::raycast::ColorSource::of(&set, true);
    assert!(matches!(colors, ndfi::raycast::ColorSource::White));
    let mut live = LiveNdf::new(&cam, &params).colored(&colors);
    assert!(!live.is_colored());
    live.converge(&scene);
    let spec = ndfi::spec::ShadeSpec::parse_args(&["--light", "20,30,1.5", "--ambient", "0"])
        .unwrap()
        .0;
    let lighting: Lighting = spec.lighting(&basis, ndfi::image::read_image).unwrap();
    let glyph = spec.glyph();
    let mut want = live.shade(48, 40, glyph.brdf(), &lighting, MipChoice::Auto);
    spec.expose(&mut want);
    assert_eq!((got.width, got.height), (48, 40));
    assert!(
        got.pixels == want.pixels,
        "the CLI's image differs from the library's"
    );
    // The image is not trivially empty or uniform.
    let distinct: std::collections::HashSet<[u32; 4]> =
        got.pixels.iter().map(|p| p.map(f32::to_bits)).collect();
    assert!(
        distinct.len() > 20,
        "only {} distinct pixels",
        distinct.len()
    );
    let o = ndfi(&[
        "render",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--method",
        "ndf",
        "--pyramid",
        "1",
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--pyramid"),
        "{}",
        stderr(&o)
    );
    // A size whose NDF would not fit is refused before anything is allocated.
    let o = ndfi(&[
        "render",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--method",
        "ndf",
        "--res",
        "65536",
        "--bins",
        "64",
    ]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("GiB") && !e.contains("panicked"),
        "{e}"
    );
}

/// A file with per-particle colours: `render --method ndf` carries them
/// through the NDF (per-bin albedo sums) and matches the coloured ground
/// truth of the same samples; `--no-colors` drops them.
#[test]
fn render_method_ndf_carries_the_files_colours() {
    let data = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/mmpld-public/testspheres_old.mmpld"
    ));
    assert!(
        data.is_file(),
        "the public sample {} is missing",
        data.display()
    );
    let dir = scratch("live-colour");
    std::fs::create_dir_all(&dir).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "render",
            data.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend(["--res", "96", "--view", "30,20"]);
        args.extend(extra);
        let o = ndfi(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        ndfi::image::read_image(&out).unwrap()
    };
    let truth = run("truth.exr", &["--spp", "4"]);
    let live = run("live.exr", &["--method", "ndf", "--bins", "16"]);
    let grey = run(
        "grey.exr",
        &["--method", "ndf", "--bins", "16", "--no-colors"],
    );
    let psnr = |img: &ndfi::math::Image| {
        -20.0
            * ndfi::metrics::compare(&truth, img)
                .unwrap()
                .rmse_linear
                .log10()
    };
    let (coloured, dropped) = (psnr(&live), psnr(&grey));
    assert!(coloured >= 35.0, "coloured live NDF {coloured:.1} dB");
    assert!(dropped < coloured - 10.0, "without colours {dropped:.1} dB");
    // The bake keeps them too (unless --no-colors), and says so.
    for (name, extra, want) in [
        ("coloured.ndf", &[][..], "per-bin albedo sums"),
        ("grey.ndf", &["--no-colors"][..], "none"),
    ] {
        let out = dir.join(name);
        let mut args = vec!["bake", data.to_str().unwrap(), "-o", out.to_str().unwrap()];
        args.extend(["--res", "16", "--views", "2"]);
        args.extend(extra);
        let o = ndfi(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let info = ndfi(&["info", out.to_str().unwrap()]);
        let text = String::from_utf8_lossy(&info.stdout);
        let line = text.lines().find(|l| l.starts_with("colour:")).unwrap();
        assert!(line.contains(want), "{name}: {line}");
    }
    // Effective-BRDF tables hold no colour: a coloured imposter is refused.
    let o = ndfi(&[
        "effective-brdf",
        dir.join("coloured.ndf").to_str().unwrap(),
        "-o",
        dir.join("eff.ndf").to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("no colour"),
        "{}",
        stderr(&o)
    );
}

/// A file whose particles share one colour records it as a tint: `info`
/// says so, and effective-BRDF tables (which cannot tint their diffuse part
/// alone) refuse it as they refuse per-bin colour.
#[test]
fn a_tinted_imposter_is_described_and_refused_by_effective_brdf() {
    let tinted = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/tinted.ndf");
    let o = ndfi(&["info", tinted.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().find(|l| l.starts_with("colour:")).unwrap();
    assert!(
        line.contains("a tint of linear RGB (0.9019608, 0.3019608, 0.2)"),
        "{line}"
    );
    let out = scratch("tinted-eff.ndf");
    let o = ndfi(&[
        "effective-brdf",
        tinted.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_clean_failure(&o, &tinted, "a tint");
    assert!(!out.exists());
}

/// `--color-by type` colours a LAMMPS dump by its types for every command
/// that draws: the ground truth and the live NDF agree, the bake stores the
/// colours; a colour source the file lacks is a clear error.
#[test]
fn color_by_type_colours_render_live_ndf_and_bake_alike() {
    let dir = scratch("color-by");
    std::fs::create_dir_all(&dir).unwrap();
    let dump = dir.join("two-types.dump");
    let mut text = String::from("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n400\n");
    text += "ITEM: BOX BOUNDS pp pp pp\n0 20\n0 20\n0 2\nITEM: ATOMS id type x y z\n";
    for i in 0..400 {
        let (x, y) = ((i % 20) as f32 + 0.5, (i / 20) as f32 + 0.5);
        text += &format!("{} {} {x} {y} 1\n", i + 1, 1 + (i % 20 >= 10) as u32);
    }
    std::fs::write(&dump, text).unwrap();
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "render",
            dump.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend(["--res", "48", "--view", "0,90", "--radius", "0.5"]);
        args.extend(extra);
        let o = ndfi(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        ndfi::image::read_image(&out).unwrap()
    };
    let truth = run("truth.exr", &["--color-by", "type", "--spp", "4"]);
    let live = run(
        "live.exr",
        &["--color-by", "type", "--method", "ndf", "--bins", "16"],
    );
    // The two halves take the palette's first two colours: not grey.
    let mid = |img: &ndfi::math::Image, x: u32| img.get(x, 24);
    let (left, right) = (mid(&truth, 12), mid(&truth, 36));
    assert!(
        left != right && (left[0] - left[2]).abs() > 0.05,
        "{left:?} {right:?}"
    );
    let psnr = -20.0
        * ndfi::metrics::compare(&truth, &live)
            .unwrap()
            .rmse_linear
            .log10();
    assert!(
        psnr >= 35.0,
        "live NDF vs ground truth by type: {psnr:.1} dB"
    );
    let ndf = dir.join("types.ndf");
    let o = ndfi(&[
        "bake",
        dump.to_str().unwrap(),
        "-o",
        ndf.to_str().unwrap(),
        "--res",
        "16",
        "--views",
        "2",
        "--color-by",
        "type",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(ndfi::ndf::Imposter::open(&ndf).unwrap().info().params.color);
    let o = ndfi(&[
        "render",
        dump.to_str().unwrap(),
        "-o",
        dir.join("x.png").to_str().unwrap(),
        "--color-by",
        "intensity",
    ]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("two-types.dump") && e.contains("intensity"),
        "{e}"
    );
    // An XYZ file names its types by element: Jmol's oxygen is red.
    let xyz = dir.join("oxide.xyz");
    let mut text = String::from("200\nO and Al\n");
    for i in 0..200 {
        let el = if i % 20 < 10 { "O" } else { "Al" };
        text += &format!(
            "{el} {} {} 0\n",
            (i % 20) as f32 + 0.5,
            (i / 20) as f32 * 2.0 + 0.5
        );
    }
    std::fs::write(&xyz, text).unwrap();
    let out = dir.join("oxide.exr");
    let o = ndfi(&[
        "render",
        xyz.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--res",
        "40",
        "--view",
        "0,90",
        "--color-by",
        "element",
        "--radius",
        "0.5",
        "--spp",
        "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = ndfi::image::read_image(&out).unwrap();
    // Jmol's O (#FF0D0D) has green at 0.4% of red; a palette's orange has 30%.
    let greenest = img
        .pixels
        .iter()
        .filter(|p| p[0] > 0.05 && p[0] > p[2])
        .map(|p| p[1] / p[0])
        .fold(f32::INFINITY, f32::min);
    assert!(greenest < 0.05, "no Jmol-red oxygen: green/red {greenest}");
}

/// A LAMMPS dump of a flat grid whose `c_pe` rises along x.
fn pe_dump(dir: &Path) -> PathBuf {
    let dump = dir.join("pe.dump");
    let mut text = String::from("ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n400\n");
    text += "ITEM: BOX BOUNDS pp pp pp\n0 20\n0 20\n0 2\nITEM: ATOMS id type x y z c_pe vx\n";
    for i in 0..400 {
        let (x, y) = ((i % 20) as f32 + 0.5, (i / 20) as f32 + 0.5);
        let pe = -4.0 + 0.25 * (i % 20) as f32 + 0.01 * (i / 20) as f32;
        text += &format!("{} 1 {x} {y} 1 {pe} 0.5\n", i + 1);
    }
    std::fs::write(&dump, text).unwrap();
    dump
}

/// `--color-by COLUMN`: the minimum and maximum particles take exactly the
/// ends of the colour map, the range used is printed, and an unknown column
/// is one error naming the file, the line and the columns there are.
#[test]
fn color_by_a_column_maps_its_range_and_names_unknown_columns() {
    use ndfi::color::{ColorBy, ColorSpec, Colormap};
    let dir = scratch("color-column");
    std::fs::create_dir_all(&dir).unwrap();
    let dump = pe_dump(&dir);
    let spec = ndfi::spec::InputSpec {
        color: ColorSpec {
            by: ColorBy::Column("c_pe".into()),
            map: Colormap::Inferno,
            range: None,
        },
        ..Default::default()
    };
    let (set, legend) = spec.read(&dump).unwrap();
    let pe = &set.column.as_ref().unwrap().values;
    let albedo = set.albedos();
    let arg = |f: fn(f32, f32) -> bool| {
        (0..pe.len())
            .reduce(|a, b| if f(pe[b], pe[a]) { b } else { a })
            .unwrap()
    };
    assert_eq!(albedo[arg(|a, b| a < b)], Colormap::Inferno.eval(0.0));
    assert_eq!(albedo[arg(|a, b| a > b)], Colormap::Inferno.eval(1.0));
    assert!(
        matches!(legend, Some(ndfi::color::Legend::Ramp { lo, hi, .. })
        if lo as f32 == -4.0 && hi as f32 == -4.0 + 0.25 * 19.0 + 0.01 * 19.0)
    );
    let out = dir.join("pe.png");
    let o = ndfi(&[
        "render",
        dump.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--res",
        "32",
        "--color-by",
        "c_pe",
        "--range=-4,0",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("colour by c_pe: viridis over -4 .. 0 (--range)"),
        "{}",
        stderr(&o)
    );
    let o = ndfi(&[
        "render",
        dump.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--color-by",
        "c_ke",
    ]);
    assert_clean_failure(&o, &dump, "line 9");
    assert!(
        stderr(&o).contains("`c_ke` is not a column of this file; its value columns are: c_pe vx"),
        "{}",
        stderr(&o)
    );
    // `ndfi info` lists the columns from the header.
    let o = ndfi(&["info", dump.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("value columns: c_pe vx"));
}

/// The pixels two PNGs differ in, and whether all lie inside `rect`.
fn differing(a: &Path, b: &Path, rect: ndfi::color::legend::Rect) -> (usize, bool) {
    let (a, b) = (
        ndfi::image::read_image(a).unwrap(),
        ndfi::image::read_image(b).unwrap(),
    );
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut n = 0;
    let mut inside = true;
    for y in 0..a.height {
        for x in 0..a.width {
            if a.get(x, y) != b.get(x, y) {
                n += 1;
                inside &= rect.contains(x, y);
            }
        }
    }
    (n, inside)
}

/// `--legend` changes only the legend's rectangle, in `render` and, from
/// the legend the bake recorded, in `shade`; without a colouring it is a
/// note, not an error.
#[test]
fn legend_changes_only_its_rectangle_in_render_and_shade() {
    use ndfi::color::{legend, ColorBy, ColorSpec};
    let dir = scratch("legend");
    std::fs::create_dir_all(&dir).unwrap();
    let dump = pe_dump(&dir);
    let d = dump.to_str().unwrap();
    let run = |args: &[&str]| {
        let o = ndfi(args);
        assert!(o.status.success(), "{}", stderr(&o));
        stderr(&o)
    };
    let (plain, with) = (dir.join("plain.png"), dir.join("legend.png"));
    let common = ["--res", "300", "--color-by", "c_pe", "--radius", "0.5"];
    let p = plain.to_str().unwrap();
    let w = with.to_str().unwrap();
    run(&[&["render", d, "-o", p][..], &common].concat());
    run(&[&["render", d, "-o", w, "--legend"][..], &common].concat());
    let spec = ndfi::spec::InputSpec {
        color: ColorSpec {
            by: ColorBy::Column("c_pe".into()),
            ..Default::default()
        },
        ..Default::default()
    };
    let l = spec.read(&dump).unwrap().1.unwrap();
    let rect = legend::layout(&l, 300, 300).rect;
    let (n, inside) = differing(&plain, &with, rect);
    assert!(
        n > 500 && inside,
        "{n} pixels differ, all inside {rect:?}: {inside}"
    );
    // The bake records the legend; shade draws it.
    let ndf = dir.join("pe.ndf");
    let n_ = ndf.to_str().unwrap();
    run(&[
        &["bake", d, "-o", n_, "--res", "32", "--views", "2"][..],
        &common[2..],
    ]
    .concat());
    let (sp, sw) = (dir.join("shade.png"), dir.join("shade-legend.png"));
    let sp_ = sp.to_str().unwrap();
    let sw_ = sw.to_str().unwrap();
    run(&["shade", n_, "-o", sp_, "--res", "300"]);
    run(&["shade", n_, "-o", sw_, "--res", "300", "--legend"]);
    let (n, inside) = differing(&sp, &sw, rect);
    assert!(
        n > 500 && inside,
        "shade: {n} pixels differ, inside: {inside}"
    );
    // No colouring: a note, the image as without --legend.
    let e = run(&["render", d, "-o", p, "--res", "300", "--legend"]);
    assert!(e.contains("note: --legend: no legend"), "{e}");
}

/// `bake` writes the sparse form by default, `info` says so with its ratio,
/// `convert` goes to dense and back byte for byte, and both shade alike.
#[test]
fn sparse_bakes_convert_both_ways_and_shade_alike() {
    let dir = scratch("sparse_cli");
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("gas.mmpld");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let o = ndfi(&["gen", "gas", "--n", "3000", "-o", &s(&data)]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sparse = dir.join("gas.ndf");
    let o = ndfi(&[
        "bake",
        &s(&data),
        "-o",
        &s(&sparse),
        "--res",
        "32",
        "--views",
        "2",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let info = String::from_utf8(ndfi(&["info", &s(&sparse)]).stdout).unwrap();
    assert!(
        info.contains("storage:     sparse CSR") && info.contains("smaller than dense f32"),
        "{info}"
    );
    let (dense, back) = (dir.join("dense.ndf"), dir.join("back.ndf"));
    for (from, to, repr) in [(&sparse, &dense, "dense"), (&dense, &back, "sparse")] {
        let o = ndfi(&["convert", &s(from), "-o", &s(to), "--repr", repr]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert!(std::fs::read(&sparse).unwrap() == std::fs::read(&back).unwrap());
    let shade = |imp: &Path, png: &str| {
        let out = dir.join(png);
        let o = ndfi(&["shade", &s(imp), "-o", &s(&out), "--res", "24"]);
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::read(out).unwrap()
    };
    assert!(shade(&sparse, "sparse.png") == shade(&dense, "dense.png"));
    // f16 is a dense-only option, refused with the reason.
    let o = ndfi(&[
        "bake",
        &s(&data),
        "-o",
        &s(&dir.join("f16.ndf")),
        "--res",
        "8",
        "--dtype",
        "f16",
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("dense files only"),
        "{}",
        stderr(&o)
    );
}

/// Ambient occlusion's bad input: each option names itself, a file without
/// occlusion sums refuses `shade --ao on`, and a bake with them says so in
/// `ndfi info` and shades with or without them.
#[test]
fn occlusion_options_are_checked_and_the_file_says_what_it_holds() {
    let data = scratch("ao-gas.mmpld");
    let d = data.to_str().unwrap();
    let o = ndfi(&["gen", "gas", "-o", d, "--n", "2000"]);
    assert!(o.status.success(), "{}", stderr(&o));
    for (args, names) in [
        (&["--ao", "rays", "--ao-rays", "0"][..], "--ao-rays"),
        (
            &["--ao", "rays", "--ao-distance", "-1"][..],
            "--ao-distance",
        ),
        (&["--ao", "sometimes"][..], "--ao"),
        (&["--ao-strength", "1.5"][..], "--ao-strength"),
    ] {
        let o = ndfi(&[&["render", d, "-o", "x.png"][..], args].concat());
        assert!(!o.status.success(), "{args:?}");
        let e = stderr(&o);
        assert!(e.contains(names) && !e.contains("panicked"), "{e}");
    }
    let o = ndfi(&[
        "render", d, "-o", "x.png", "--ao", "fast", "--method", "volume",
    ]);
    assert!(stderr(&o).contains("--ao applies to --method direct and ndf"));
    let (plain, occluded) = (scratch("ao-plain.ndf"), scratch("ao-rays.ndf"));
    let small = ["--res", "16", "--views", "2"];
    for (out, extra) in [
        (&plain, &[][..]),
        (&occluded, &["--ao", "rays", "--ao-rays", "4"][..]),
    ] {
        let o = ndfi(&[&["bake", d, "-o", out.to_str().unwrap()][..], &small, extra].concat());
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let png = scratch("ao-shade.png");
    let shade = |f: &Path, ao: &str| {
        ndfi(&[
            "shade",
            f.to_str().unwrap(),
            "-o",
            png.to_str().unwrap(),
            "--ao",
            ao,
            "--env",
            "white",
        ])
    };
    assert_clean_failure(&shade(&plain, "on"), &plain, "holds no ambient occlusion");
    let mut shaded = Vec::new();
    for (f, ao) in [
        (&occluded, "auto"),
        (&occluded, "on"),
        (&occluded, "off"),
        (&plain, "auto"),
    ] {
        assert!(shade(f, ao).status.success(), "{ao}");
        shaded.push(std::fs::read(&png).unwrap());
    }
    // Off, the occluded file is the plain one (the same counts); on, darker.
    assert_eq!(shaded[2], shaded[3]);
    assert!(shaded[0] == shaded[1] && shaded[0] != shaded[3]);
    let info = |f: &Path| {
        String::from_utf8_lossy(&ndfi(&["info", f.to_str().unwrap()]).stdout).into_owned()
    };
    assert!(info(&plain).contains("occlusion:   none"));
    assert!(info(&occluded).contains("per-bin ambient occlusion sums (rays, 4 a sample"));
}
