//! The viewer under a real X server (Xvfb): a scripted orbit, zoom and
//! relight must give a screenshot that equals `render_imposter` for the
//! `ndfi shade` line the viewer prints (an imposter), or the live NDF that
//! `ndfi render --method ndf` computes for the printed line (particle
//! data), within 2/255 per sRGB channel; relights of a converged live NDF
//! only re-shade; `--radius`, `--radius-by-type` and `--frame` are read and
//! carried; the window must really draw; a truncated imposter must give an
//! error exit.
//!
//! Without `DISPLAY` each test starts its own Xvfb, which picks a free
//! display. Without Xvfb it fails
//! when `CI` is set and prints SKIPPED otherwise.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use ndfi::color::{ColorBy, ColorSpec, Colormap};
use ndfi::image::read_image;
use ndfi::math::{Image, NormalMapping, Vec3};
use ndfi::ndf::{bake, render_imposter, BakeParams, LiveNdf, LiveParams, MipChoice, Repr};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::{read_path, RadiusRule, ReadOptions};
use ndfi::raycast::{Camera, ColorSource, Scene, ViewBasis};
use ndfi::spec::{
    parse_az_el, parse_interp, parse_mip, parse_range, BakeSpec, InputSpec, ShadeSpec,
};

/// Largest allowed difference per sRGB 8-bit channel. The screenshot is the
/// viewer's own buffer, so it should be exact; 2 allows a last-bit rounding
/// difference in the sRGB curve and nothing a person could see.
const TOLERANCE: u8 = 2;

/// Kills the Xvfb we started when the test ends, on every exit path: the
/// guard exists from the moment the server is spawned, so a panic while
/// waiting for it (or anywhere in the test) still kills it.
struct Server(Option<Child>);
impl Drop for Server {
    fn drop(&mut self) {
        if let Some(c) = &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn have(tool: &str) -> bool {
    Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The display to use, or `None` (after printing SKIPPED) when there is none.
fn display(name: &str) -> Option<(String, Server)> {
    if let Ok(d) = std::env::var("DISPLAY") {
        return Some((d, Server(None)));
    }
    if !have("Xvfb") {
        if std::env::var_os("CI").is_some() {
            panic!("Xvfb is not installed (apt-get install xvfb) and CI is set");
        }
        eprintln!("SKIPPED: no DISPLAY and no Xvfb");
        return None;
    }
    Some(start_xvfb(name))
}

/// Starts an Xvfb and returns its display once it accepts connections.
///
/// Xvfb picks a free display itself and writes its number to `-displayfd`
/// only when it is ready, so there is no guessed number to collide on and no
/// socket file to poll (a server that lost the race to create
/// `/tmp/.X11-unix` listens on the abstract socket only, which clients use
/// anyway). Starts are serialised: two servers creating that directory at
/// the same moment is what made one of them fail.
fn start_xvfb(name: &str) -> (String, Server) {
    static START: Mutex<()> = Mutex::new(());
    let _one_at_a_time = START.lock().unwrap_or_else(|e| e.into_inner());
    let log = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("xvfb-{name}.log"));
    let mut child = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-nolisten",
            "tcp",
            "-screen",
            "0",
            "1024x768x24",
        ])
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&log).expect("create the Xvfb log"))
        .spawn()
        .expect("start Xvfb");
    let stdout = child.stdout.take().expect("Xvfb stdout");
    let server = Server(Some(child));
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut reader = BufReader::new(stdout);
        let mut line = String::new();
        let _ = reader.read_line(&mut line);
        let _ = tx.send(line);
        // Keep the pipe open and drained for the server's lifetime.
        let _ = std::io::copy(&mut reader, &mut std::io::sink());
    });
    let why = |what: &str| {
        let log = std::fs::read_to_string(&log).unwrap_or_default();
        format!("Xvfb {what}; its log:\n{log}")
    };
    match rx.recv_timeout(Duration::from_secs(60)) {
        Ok(line) => match line.trim().parse::<u32>() {
            Ok(n) => (format!(":{n}"), server),
            Err(_) => panic!("{}", why(&format!("exited without a display ({line:?})"))),
        },
        Err(_) => panic!("{}", why("reported no display within 60 s")),
    }
}

fn work_dir(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("viewer-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A tiny imposter: a checkered sphere shell, 32² × 4×4 views × 4×4 bins,
/// in the sparse form `ndfi bake` writes by default.
fn tiny_imposter(dir: &Path) -> PathBuf {
    let set = SynthKind::parse("sphere-checker", 4000)
        .unwrap()
        .generate(3);
    let params = BakeParams {
        res: 32,
        views: 4,
        bins: 4,
        spp: 2,
        repr: Repr::Sparse,
        ..BakeParams::default()
    };
    let out = dir.join("tiny.ndf");
    bake(&set, &params, &out, &|_, _| {}).unwrap();
    out
}

fn viewer(display: &str, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_ndfi-viewer"))
        .args(args)
        .args(["--size", "800x560"])
        .env("DISPLAY", display)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run ndfi-viewer")
}

fn finish(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("viewer still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

/// The value after `--name` in a command line.
fn opt<'a>(line: &'a str, name: &str) -> &'a str {
    let mut it = line.split_whitespace();
    it.find(|t| *t == name)
        .and_then(|_| it.next())
        .unwrap_or_else(|| panic!("{name} missing from `{line}`"))
}

fn floats(s: &str) -> Vec<f64> {
    s.split(',').map(|x| x.parse().unwrap()).collect()
}

/// Renders what `ndfi shade` renders for `line`: its options parsed by
/// `ndfi::spec`, the functions `ndfi shade` parses with, then
/// `render_imposter` and the spec's exposure.
fn render_line(imp: &ndfi::ndf::Imposter, line: &str) -> Image {
    let words: Vec<&str> = line.split_whitespace().collect();
    let (shade, rest) = ShadeSpec::parse_args(&words).unwrap();
    let rest = rest.join(" ");
    let res: u32 = opt(&rest, "--res").parse().unwrap();
    let view = parse_az_el(opt(&rest, "--view")).unwrap();
    let mip = parse_mip(opt(&rest, "--mip")).unwrap();
    let interp = parse_interp(opt(&rest, "--interp")).unwrap();
    // `ndfi shade`'s basis: `--up` defaults to +z.
    let basis = ViewBasis::from_direction(view.direction(), Vec3::Z);
    let lighting = shade.lighting(&basis, read_image).unwrap();
    let glyph = shade.glyph();
    let mut img = render_imposter(imp, basis.omega, res, glyph.brdf(), &lighting, mip, interp);
    shade.expose(&mut img);
    img
}

/// Largest per-channel difference between a PNG and an image quantised
/// like the PNG writer (sRGB, round half up).
fn max_diff(png: &image::RgbaImage, img: &Image) -> u8 {
    assert_eq!((png.width(), png.height()), (img.width, img.height));
    let srgb = ndfi::image::to_srgb(img);
    png.pixels()
        .zip(&srgb.pixels)
        .flat_map(|(a, b)| (0..4).map(move |c| a.0[c].abs_diff((b[c] * 255.0 + 0.5) as u8)))
        .max()
        .unwrap()
}

#[test]
fn scripted_screenshot_matches_the_printed_shade_line_and_the_window_draws() {
    let Some((disp, _server)) = display("script") else {
        return;
    };
    let dir = work_dir("script");
    let imp_path = tiny_imposter(&dir);
    let shot = dir.join("shot.png");
    let script =
        "orbit 20,10; zoom 0.05; light 45,30,1.5; brdf ggx; roughness 0.25; env cube; exposure 1.5";
    let child = viewer(
        &disp,
        &[
            imp_path.to_str().unwrap(),
            "--script",
            script,
            "--screenshot",
            shot.to_str().unwrap(),
            "--after-frames",
            "4",
            "--linger-ms",
            "2500",
        ],
    );
    // Capture the real screen while the viewer lingers after its screenshot.
    let start = Instant::now();
    while !shot.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(40),
            "no screenshot written"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let screen = dir.join("screen.png");
    let captured = have("import")
        && Command::new("import")
            .args(["-display", &disp, "-window", "root"])
            .arg(&screen)
            .status()
            .is_ok_and(|s| s.success());
    let out = finish(child, Duration::from_secs(30));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "viewer failed: {stderr}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("ndfi shade "))
        .unwrap_or_else(|| panic!("no state line in {stdout}"));
    // The script reached the state: view 30,20 orbited by 20,10, the light moved.
    assert_eq!(floats(opt(line, "--view")), vec![50.0, 30.0]);
    assert_eq!(floats(opt(line, "--light")), vec![45.0, 30.0, 1.5]);
    assert_eq!(opt(line, "--brdf"), "ggx");
    assert_eq!(opt(line, "--env"), "cube");
    // Exposure in stops and GGX roughness as the script set them.
    assert_eq!(opt(line, "--exposure"), "1.5");
    assert_eq!(opt(line, "--roughness"), "0.25");
    assert_eq!(opt(line, "-o"), shot.to_str().unwrap());

    let imp = ndfi::ndf::Imposter::open(&imp_path).unwrap();
    let png = image::open(&shot).unwrap().to_rgba8();
    let expected = render_line(&imp, line);
    let d = max_diff(&png, &expected);
    assert!(
        d <= TOLERANCE,
        "screenshot differs from the shade line by {d}/255"
    );
    // Negative control: the unorbited view is far outside the tolerance,
    // so the comparison can fail.
    let before = line.replace("--view 50,30", "--view 30,20");
    assert!(max_diff(&png, &render_line(&imp, &before)) > 20);
    // Zoom 0.05 makes the ~540-point billboard ~27 px: below the imposter's
    // 32², so the footprint mixes levels 0 and 1 (larger would only magnify).
    let res: u32 = opt(line, "--res").parse().unwrap();
    assert!((17..32).contains(&res), "res {res}");

    if captured {
        let screen = image::open(&screen).unwrap().to_rgb8();
        let mut colours = std::collections::HashSet::new();
        for p in screen.pixels() {
            colours.insert(p.0);
        }
        assert!(
            colours.len() > 50,
            "screen capture looks blank: {} colours",
            colours.len()
        );
    } else if std::env::var_os("CI").is_some() {
        panic!("imagemagick `import` is needed for the screen capture in CI");
    } else {
        eprintln!("screen capture SKIPPED: no `import`");
    }
}

#[test]
fn truncated_imposter_is_an_error_exit_not_a_panic() {
    let Some((disp, _server)) = display("truncated") else {
        return;
    };
    let dir = work_dir("truncated");
    let full = std::fs::read(tiny_imposter(&dir)).unwrap();
    let bad = dir.join("truncated.ndf");
    std::fs::write(&bad, &full[..full.len() / 2]).unwrap();
    let shot = dir.join("never.png");
    let child = viewer(
        &disp,
        &[
            bad.to_str().unwrap(),
            "--screenshot",
            shot.to_str().unwrap(),
            "--after-frames",
            "2",
        ],
    );
    let out = finish(child, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("cannot open imposter") && stderr.contains("truncated.ndf"),
        "{stderr}"
    );
    assert!(!shot.exists(), "a screenshot was written for a broken file");
}

/// A small particle file: the checkered sphere shell written as MMPLD.
fn checker_data(dir: &Path) -> PathBuf {
    let set = SynthKind::parse("sphere-checker", 4000)
        .unwrap()
        .generate(3);
    let out = dir.join("checker.mmpld");
    ndfi::particles::mmpld::write(&out, &set, &Default::default()).unwrap();
    out
}

/// The value after `--name`, if the line has one.
fn opt_maybe<'a>(line: &'a str, name: &str) -> Option<&'a str> {
    let mut it = line.split_whitespace();
    it.find(|t| *t == name).and_then(|_| it.next())
}

/// Renders what `ndfi render --method ndf` writes for `line`, as its
/// `run_ndf` does: the particles read with the line's `--frame`,
/// `--radius` and `--radius-by-type`, `Scene::new`, the orthographic camera
/// of `--res`/`--height`/`--zoom`/`--view` (`--up` +z, no pan),
/// the live NDF (coloured if the file has colours, or by `--color-by`
/// with `--colormap` and `--range`), shaded at its own size with
/// `MipChoice::Auto`, then the spec's exposure and, with `--legend`, the
/// legend.
fn render_ndf_line(line: &str) -> Image {
    let words: Vec<&str> = line.split_whitespace().collect();
    let (shade, rest) = ShadeSpec::parse_args(&words).unwrap();
    assert_eq!(&rest[..2], ["ndfi", "render"], "{line}");
    let rest = rest.join(" ");
    assert_eq!(opt(&rest, "--method"), "ndf");
    let data = PathBuf::from(&rest.split_whitespace().nth(2).unwrap());
    let width: u32 = opt(&rest, "--res").parse().unwrap();
    let height: u32 = opt_maybe(&rest, "--height").map_or(width, |h| h.parse().unwrap());
    let zoom: f64 = opt_maybe(&rest, "--zoom").map_or(1.0, |z| z.parse().unwrap());
    let view = parse_az_el(opt(&rest, "--view")).unwrap();
    let params = LiveParams {
        bins: opt(&rest, "--bins").parse().unwrap(),
        spp: opt(&rest, "--spp").parse().unwrap(),
        mapping: NormalMapping::from_name(opt(&rest, "--mapping")).unwrap(),
    };
    let input = InputSpec {
        frame: opt_maybe(&rest, "--frame").map(|f| f.parse().unwrap()),
        radius: opt_maybe(&rest, "--radius").map(|r| r.parse().unwrap()),
        radius_by_type: opt_maybe(&rest, "--radius-by-type")
            .map(|t| RadiusRule::parse_by_type(t).unwrap())
            .unwrap_or_default(),
        color: ColorSpec {
            by: ColorBy::parse(opt_maybe(&rest, "--color-by").unwrap_or("file")).unwrap(),
            map: Colormap::ALL
                .into_iter()
                .find(|m| Some(m.name()) == opt_maybe(&rest, "--colormap"))
                .unwrap_or_default(),
            range: opt_maybe(&rest, "--range").map(|r| parse_range(r).unwrap()),
        },
        topology: opt_maybe(&rest, "--topology").map(std::path::PathBuf::from),
    };
    let (set, legend) = input.read(&data).unwrap();
    let scene = Scene::new(&set);
    let mut cam = Camera::ortho(
        scene.frame(),
        ViewBasis::from_direction(view.direction(), Vec3::Z),
        width,
        height,
    );
    if let Camera::Ortho(c) = &mut cam {
        c.zoom = zoom;
    }
    // Coloured as `run_ndf` colours it: sums where colours vary, a tint
    // where all share one.
    let mut live = LiveNdf::new(&cam, &params).colored(&ColorSource::of(&set, true));
    live.converge(&scene);
    let lighting = shade.lighting(cam.basis(), read_image).unwrap();
    let glyph = shade.glyph();
    let mut img = live.shade(width, height, glyph.brdf(), &lighting, MipChoice::Auto);
    shade.expose(&mut img);
    if rest.split_whitespace().any(|w| w == "--legend") {
        ndfi::color::legend::draw(&mut img, &legend.expect("--legend with a legend"));
    }
    img
}

/// Runs the viewer to its screenshot; its state line (starting `prefix`),
/// the screenshot and stderr. With `screen`, the viewer lingers and the
/// real screen is captured there meanwhile (`false` when it could not be).
fn screenshot_run(
    disp: &str,
    dir: &Path,
    name: &str,
    args: &[&str],
    prefix: &str,
    screen: Option<&Path>,
) -> (String, image::RgbaImage, String, bool) {
    let shot = dir.join(format!("{name}.png"));
    let mut all: Vec<&str> = args.to_vec();
    all.extend(["--screenshot", shot.to_str().unwrap()]);
    if screen.is_some() {
        all.extend(["--linger-ms", "2500"]);
    }
    let child = viewer(disp, &all);
    let mut captured = false;
    if let Some(screen) = screen {
        let start = Instant::now();
        while !shot.exists() {
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "no screenshot written"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(500));
        captured = have("import")
            && Command::new("import")
                .args(["-display", disp, "-window", "root"])
                .arg(screen)
                .status()
                .is_ok_and(|s| s.success());
    }
    let out = finish(child, Duration::from_secs(60));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "viewer failed: {stderr}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with(prefix))
        .unwrap_or_else(|| panic!("no `{prefix}` line in {stdout}"))
        .to_string();
    assert_eq!(opt(&line, "-o"), shot.to_str().unwrap());
    let png = image::open(&shot).unwrap().to_rgba8();
    (line, png, stderr, captured)
}

/// Where `img` appears in `screen` texel for pixel (RGB), if anywhere.
fn find_on_screen(screen: &image::RgbImage, img: &image::RgbaImage) -> Option<(u32, u32)> {
    let (w, h) = img.dimensions();
    let (sw, sh) = screen.dimensions();
    if w > sw || h > sh {
        return None;
    }
    let same = |x0: u32, y0: u32| {
        (0..h).all(|y| {
            (0..w).all(|x| screen.get_pixel(x0 + x, y0 + y).0 == img.get_pixel(x, y).0[..3])
        })
    };
    (0..=sh - h)
        .flat_map(|y| (0..=sw - w).map(move |x| (x, y)))
        .find(|&(x, y)| same(x, y))
}

#[test]
fn live_screenshot_matches_the_printed_render_line_and_relights_only_reshade() {
    let Some((disp, _server)) = display("live") else {
        return;
    };
    let dir = work_dir("live");
    let data = checker_data(&dir);
    // Orbit, rest until converged, relight and change the BRDF (each only
    // re-shades), then zoom in past the pane (a new, non-square view).
    let script = "orbit 20,10; orbit 1,0*3; wait*4; light 45,30,1.5; brdf ggx; \
                  roughness 0.25; env cube; exposure -0.5; zoom 1.5";
    let screen = dir.join("screen.png");
    let (line, png, stderr, captured) = screenshot_run(
        &disp,
        &dir,
        "live",
        &[
            data.to_str().unwrap(),
            "--spp",
            "2",
            "--bins",
            "4",
            "--mapping",
            "disc",
            "--script",
            script,
            "--frame-times",
        ],
        "ndfi render ",
        Some(&screen),
    );
    assert_eq!(opt(&line, "--method"), "ndf");
    assert_eq!(floats(opt(&line, "--view")), vec![53.0, 30.0]);
    assert_eq!(floats(opt(&line, "--light")), vec![45.0, 30.0, 1.5]);
    assert_eq!(
        (
            opt(&line, "--spp"),
            opt(&line, "--bins"),
            opt(&line, "--mapping")
        ),
        ("2", "4", "disc")
    );
    assert_eq!((opt(&line, "--brdf"), opt(&line, "--env")), ("ggx", "cube"));
    // Zoom 1.5 makes the ~540-point billboard wider than the pane: the
    // visible part, at the zoom that keeps its scale.
    let zoom: f64 = opt(&line, "--zoom").parse().unwrap();
    assert!((1.4..1.6).contains(&zoom), "zoom {zoom}");
    assert_ne!(opt(&line, "--res"), opt(&line, "--height"));

    let expected = render_ndf_line(&line);
    let d = max_diff(&png, &expected);
    assert!(
        d <= TOLERANCE,
        "screenshot differs from the render line by {d}/255"
    );
    // Negative control: the unorbited view is far outside the tolerance.
    let before = line.replace("--view 53,30", "--view 30,20");
    assert!(max_diff(&png, &render_ndf_line(&before)) > 20);

    // The light, BRDF, roughness, environment and exposure steps came after
    // convergence: five frames in a row that only re-shaded.
    let kinds: Vec<&str> = stderr
        .lines()
        .filter(|l| l.starts_with("frame "))
        .map(|l| l.split_whitespace().nth(2).unwrap().trim_end_matches(':'))
        .collect();
    let run = kinds.windows(5).any(|w| w.iter().all(|k| *k == "reshade"));
    assert!(run, "no five re-shades in a row: {kinds:?}");
    for l in stderr.lines().filter(|l| l.contains(" reshade: ")) {
        assert!(l.contains("(sample 0.00,"), "a re-shade sampled: {l}");
    }
    assert!(kinds.contains(&"refine"), "{kinds:?}");

    // The window shows the shaded image texel for pixel: shaded at the
    // viewport's own size, not magnified.
    if captured {
        let screen = image::open(&screen).unwrap().to_rgb8();
        assert!(
            find_on_screen(&screen, &png).is_some(),
            "the screenshot does not appear unscaled on the screen"
        );
    } else if std::env::var_os("CI").is_some() {
        panic!("imagemagick `import` is needed for the screen capture in CI");
    } else {
        eprintln!("screen capture SKIPPED: no `import`");
    }
}

/// A LAMMPS dump with atom types and two timesteps: a 6×6×6 cube of atoms,
/// types alternating, the second timestep sheared.
fn typed_dump(dir: &Path) -> PathBuf {
    let mut text = String::new();
    for (step, shear) in [(0, 0.0), (100, 0.6)] {
        text += &format!(
            "ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n216\n\
             ITEM: BOX BOUNDS pp pp pp\n0 10\n0 10\n0 10\nITEM: ATOMS id type x y z\n"
        );
        let mut id = 0;
        for k in 0..6 {
            for j in 0..6 {
                for i in 0..6 {
                    id += 1;
                    let t = 1 + (i + j + k) % 2;
                    let (x, y, z) = (i as f64 * 1.5, j as f64 * 1.5, k as f64 * 1.5);
                    text += &format!("{id} {t} {} {y} {z}\n", x + shear * z);
                }
            }
        }
    }
    let p = dir.join("cube.dump");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn input_options_are_accepted_carried_and_change_the_picture() {
    let Some((disp, _server)) = display("input") else {
        return;
    };
    let dir = work_dir("input");
    let dump = typed_dump(&dir);
    let common = ["--spp", "2", "--bins", "4", "--script", "orbit 15,5"];
    // --radius: carried by the line, and the picture is not the default one.
    let mut args = vec![dump.to_str().unwrap(), "--radius", "0.3"];
    args.extend(common);
    let (line, png, _, _) = screenshot_run(&disp, &dir, "radius", &args, "ndfi render ", None);
    assert_eq!(opt(&line, "--radius"), "0.3");
    let d = max_diff(&png, &render_ndf_line(&line));
    assert!(d <= TOLERANCE, "--radius screenshot differs by {d}/255");
    let without = line.replace(" --radius 0.3", "");
    assert!(max_diff(&png, &render_ndf_line(&without)) > 20);

    // --radius-by-type and --frame: the second timestep, radii by type.
    let mut args = vec![
        dump.to_str().unwrap(),
        "--radius-by-type",
        "1:0.7,2:0.35",
        "--frame",
        "1",
    ];
    args.extend(common);
    let (line, png, _, _) = screenshot_run(&disp, &dir, "by-type", &args, "ndfi render ", None);
    assert_eq!(opt(&line, "--radius-by-type"), "1:0.7,2:0.35");
    assert_eq!(opt(&line, "--frame"), "1");
    let d = max_diff(&png, &render_ndf_line(&line));
    assert!(
        d <= TOLERANCE,
        "--radius-by-type screenshot differs by {d}/255"
    );
    let frame0 = line.replace(" --frame 1", " --frame 0");
    assert!(max_diff(&png, &render_ndf_line(&frame0)) > 20);
}

/// The colour panel's choices, scripted: another column read on the fly
/// and another colour map re-colour the live NDF; the printed line carries
/// them and `--legend`, and the screenshot (legend drawn in) is what that
/// line renders.
#[test]
fn recolouring_by_a_column_is_live_carried_and_legended() {
    let Some((disp, _server)) = display("color") else {
        return;
    };
    let dir = work_dir("color");
    let mut text = String::from(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n216\n\
         ITEM: BOX BOUNDS pp pp pp\n0 10\n0 10\n0 10\nITEM: ATOMS id type x y z c_pe vx\n",
    );
    for id in 0..216 {
        let (i, j, k) = (id % 6, id / 6 % 6, id / 36);
        let (x, y, z) = (i as f64 * 1.5, j as f64 * 1.5, k as f64 * 1.5);
        text += &format!("{} {} {x} {y} {z} {} {}\n", id + 1, 1 + id % 2, -z, x);
    }
    let dump = dir.join("pe.dump");
    std::fs::write(&dump, text).unwrap();
    let args = [
        dump.to_str().unwrap(),
        "--color-by",
        "c_pe",
        "--spp",
        "2",
        "--bins",
        "4",
        "--script",
        "orbit 10,5; color-by vx; colormap magma",
    ];
    let (line, png, stderr, _) = screenshot_run(&disp, &dir, "vx", &args, "ndfi render ", None);
    assert!(!stderr.contains("ndfi-viewer: "), "{stderr}");
    assert_eq!(opt(&line, "--color-by"), "vx");
    assert_eq!(opt(&line, "--colormap"), "magma");
    assert!(line.ends_with(" --legend"), "{line}");
    let d = max_diff(&png, &render_ndf_line(&line));
    assert!(d <= TOLERANCE, "re-coloured screenshot differs by {d}/255");
    let before = line.replace("--color-by vx", "--color-by c_pe");
    assert!(max_diff(&png, &render_ndf_line(&before)) > 20);
}

#[test]
fn baked_imposter_with_data_refines_live_at_rest_unless_turned_off() {
    let Some((disp, _server)) = display("baked") else {
        return;
    };
    let dir = work_dir("baked");
    let data = checker_data(&dir);
    // Baked from the file's own particles, so its frame is the data's.
    let set = read_path(&data, &ReadOptions::default()).unwrap();
    let imp = dir.join("checker.ndf");
    let params = BakeParams {
        res: 32,
        views: 4,
        bins: 4,
        spp: 2,
        ..BakeParams::default()
    };
    bake(&set, &params, &imp, &|_, _| {}).unwrap();
    let args = [
        imp.to_str().unwrap(),
        "--data",
        data.to_str().unwrap(),
        "--spp",
        "2",
        "--bins",
        "4",
        "--script",
        "orbit 10,5; brdf phong",
    ];
    // On by default with --data: the live NDF once the camera rests.
    let (line, png, _, _) = screenshot_run(&disp, &dir, "refined", &args, "ndfi render ", None);
    assert_eq!(floats(opt(&line, "--view")), vec![40.0, 25.0]);
    let d = max_diff(&png, &render_ndf_line(&line));
    assert!(d <= TOLERANCE, "refined screenshot differs by {d}/255");
    // Off: the imposter, as `ndfi shade` shades it.
    let mut off = args.to_vec();
    off.extend(["--live-refine", "off"]);
    let (line, png, _, _) = screenshot_run(&disp, &dir, "baked", &off, "ndfi shade ", None);
    let imp = ndfi::ndf::Imposter::open(&imp).unwrap();
    let d = max_diff(&png, &render_line(&imp, &line));
    assert!(d <= TOLERANCE, "imposter screenshot differs by {d}/255");
}

/// `ndfi view DATA --bake-res W` writes the file `ndfi bake` writes with the
/// same numbers: `BakeSpec`'s defaults (the sparse form, colours kept), not
/// the library's dense, colourless `BakeParams::default()`.
#[test]
fn bake_res_writes_the_file_ndfi_bake_writes() {
    let Some((disp, _server)) = display("bake-res") else {
        return;
    };
    let dir = work_dir("bake-res");
    // Colours that vary, from the file itself.
    let mut set = SynthKind::parse("sphere-checker", 4000)
        .unwrap()
        .generate(3);
    set.color = Some(
        (0..set.len())
            .map(|i| [(i % 7) as f32 / 6.0, 0.4, 1.0 - (i % 5) as f32 / 4.0, 1.0])
            .collect(),
    );
    let data = dir.join("colored.mmpld");
    ndfi::particles::mmpld::write(&data, &set, &Default::default()).unwrap();
    let kept = dir.join("viewer.ndf");
    let args = [
        data.to_str().unwrap(),
        "--bake-res",
        "32",
        "--bake-views",
        "2",
        "--bake-out",
        kept.to_str().unwrap(),
    ];
    let (line, _, _, _) = screenshot_run(&disp, &dir, "bake-res", &args, "ndfi shade ", None);
    assert!(line.contains("viewer.ndf"), "{line}");
    // What `ndfi bake DATA -o OUT --res 32 --views 2` bakes.
    let spec = BakeSpec {
        res: 32,
        views: 2,
        ..BakeSpec::default()
    };
    let (set, legend) = InputSpec::default().read(&data).unwrap();
    let cli = dir.join("cli.ndf");
    let params = spec
        .params(&spec.colors(&set), &data, legend.as_ref())
        .unwrap();
    bake(&set, &params, &cli, &|_, _| {}).unwrap();
    let viewer_file = std::fs::read(&kept).unwrap();
    assert!(
        viewer_file == std::fs::read(&cli).unwrap(),
        "the viewer's bake differs from ndfi bake's"
    );
    let imp = ndfi::ndf::Imposter::open(&kept).unwrap();
    assert!(imp.is_sparse() && imp.info().params.color);
}
