//! The viewer under a real X server (Xvfb): a scripted orbit, zoom and
//! relight must give a screenshot that equals `render_imposter` for the
//! `ndfi shade` line the viewer prints, within 2/255 per sRGB channel; the
//! window must really draw; a truncated imposter must give an error exit.
//!
//! Without `DISPLAY` each test starts its own Xvfb, which picks a free
//! display. Without Xvfb it fails
//! when `CI` is set and prints SKIPPED otherwise.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use ndfi::image::read_image;
use ndfi::math::{Image, Vec3};
use ndfi::ndf::{bake, render_imposter, BakeParams};
use ndfi::particles::synth::SynthKind;
use ndfi::raycast::ViewBasis;
use ndfi::spec::{parse_az_el, parse_interp, parse_mip, ShadeSpec};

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

/// A tiny imposter: a checkered sphere shell, 32² × 4×4 views × 4×4 bins.
fn tiny_imposter(dir: &Path) -> PathBuf {
    let set = SynthKind::parse("sphere-checker", 4000)
        .unwrap()
        .generate(3);
    let params = BakeParams {
        res: 32,
        views: 4,
        bins: 4,
        spp: 2,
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
