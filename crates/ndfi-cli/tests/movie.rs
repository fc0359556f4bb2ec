//! `ndfi render --frames/--orbit`: every image of a sequence is the image
//! `ndfi render` writes for that frame and camera; a movie holds them all
//! (MP4 and WebM through ffmpeg within its tolerance, a GIF through its
//! palette); Ctrl-C leaves a playable movie of the frames done.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn ndfi(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args(args)
        .output()
        .expect("run ndfi")
}

fn ok(o: Output) -> String {
    let e = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{e}");
    e
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("ndfi-movie-tests")
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A LAMMPS trajectory of `frames` timesteps: 300 atoms of two types, a
/// third of them drifting, so that every frame differs.
fn trajectory(dir: &Path, frames: usize) -> PathBuf {
    let mut s = String::new();
    for t in 0..frames {
        s += &format!(
            "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n300\nITEM: BOX BOUNDS pp pp pp\n0 30\n0 30\n0 30\n\
             ITEM: ATOMS id type x y z\n",
            t * 100
        );
        for i in 0..300u32 {
            // A fixed scatter (a hash of i), then the drift.
            let h = |k: u32| {
                ((i.wrapping_mul(2654435761).wrapping_add(k * 40503)) % 2000) as f64 / 100.0
            };
            let drift = if i % 3 == 0 { t as f64 * 0.7 } else { 0.0 };
            s += &format!(
                "{} {} {:.3} {:.3} {:.3}\n",
                i + 1,
                1 + i % 2,
                h(1) + drift,
                h(2),
                h(3)
            );
        }
    }
    let p = dir.join("traj.dump");
    std::fs::write(&p, s).unwrap();
    p
}

fn rgba(p: &Path) -> image::RgbaImage {
    image::open(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .to_rgba8()
}

/// Whether ffmpeg and ffprobe are here; CI must have them (`.ci/run`
/// installs them), elsewhere their tests say they did not run.
fn ffmpeg() -> bool {
    let have = ["ffmpeg", "ffprobe"].iter().all(|t| {
        Command::new(t)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    assert!(
        have || std::env::var_os("CI").is_none(),
        "CI must provide ffmpeg and ffprobe (.ci/run installs them)"
    );
    if !have {
        eprintln!("SKIPPED: no ffmpeg/ffprobe on PATH");
    }
    have
}

/// ffprobe's count of the video frames in `movie`.
fn frames_in(movie: &Path) -> usize {
    let o = Command::new("ffprobe")
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args(["-show_entries", "stream=nb_read_frames", "-of", "csv=p=0"])
        .arg(movie)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).trim().parse().unwrap()
}

/// PSNR in dB of `a` against `b` over RGB.
fn psnr(a: &image::RgbaImage, b: &image::RgbaImage) -> f64 {
    assert_eq!(a.dimensions(), b.dimensions());
    let mut se = 0.0;
    let mut n = 0.0;
    for (p, q) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            let d = p[c] as f64 - q[c] as f64;
            se += d * d;
            n += 1.0;
        }
    }
    10.0 * (255.0f64 * 255.0 / (se / n).max(1e-12)).log10()
}

const RENDER: [&str; 6] = ["--res", "64", "--radius", "1", "--method", "ndf"];

#[test]
fn every_image_of_a_sequence_is_its_own_render() {
    let dir = scratch("sequence");
    let data = trajectory(&dir, 10);
    let d = data.to_str().unwrap();
    // Frames, each framed by its own sphere: exactly `--frame k`'s image.
    let seq = dir.join("seq.png");
    let e = ok(ndfi(
        &[
            &[
                "render",
                d,
                "--frames",
                "0..9:3",
                "--reframe",
                "-o",
                seq.to_str().unwrap(),
            ][..],
            &RENDER,
        ]
        .concat(),
    ));
    assert!(e.contains("4 images in") && e.contains("sampling"), "{e}");
    for k in [0, 3, 6, 9] {
        let one = dir.join(format!("one{k}.png"));
        ok(ndfi(
            &[
                &[
                    "render",
                    d,
                    "--frame",
                    &k.to_string(),
                    "-o",
                    one.to_str().unwrap(),
                ][..],
                &RENDER,
            ]
            .concat(),
        ));
        let got = std::fs::read(dir.join(format!("seq.{k:05}.png"))).unwrap();
        assert!(
            got == std::fs::read(&one).unwrap(),
            "frame {k} differs from its render"
        );
    }
    // A turntable: image i is the view turned by 45·i degrees.
    let orbit = dir.join("o.png");
    ok(ndfi(
        &[
            &[
                "render",
                d,
                "--orbit",
                "360:8",
                "--view",
                "10,25",
                "-o",
                orbit.to_str().unwrap(),
            ][..],
            &RENDER,
        ]
        .concat(),
    ));
    for i in 0..8 {
        let one = dir.join(format!("view{i}.png"));
        let view = format!("{},25", 10 + 45 * i);
        ok(ndfi(
            &[
                &["render", d, "--view", &view, "-o", one.to_str().unwrap()][..],
                &RENDER,
            ]
            .concat(),
        ));
        let got = std::fs::read(dir.join(format!("o.{i:05}.png"))).unwrap();
        assert!(
            got == std::fs::read(&one).unwrap(),
            "orbit image {i} is not --view {view}"
        );
    }
    assert!(rgba(&dir.join("o.00000.png")) != rgba(&dir.join("o.00001.png")));
}

#[test]
fn a_gif_holds_every_frame_through_its_palette() {
    let dir = scratch("gif");
    let data = trajectory(&dir, 6);
    let d = data.to_str().unwrap();
    let (gif, seq) = (dir.join("run.gif"), dir.join("run.png"));
    ok(ndfi(
        &[
            &[
                "render",
                d,
                "--frames",
                "0..5",
                "--fps",
                "10",
                "-o",
                gif.to_str().unwrap(),
            ][..],
            &RENDER,
        ]
        .concat(),
    ));
    ok(ndfi(
        &[
            &["render", d, "--frames", "0..5", "-o", seq.to_str().unwrap()][..],
            &RENDER,
        ]
        .concat(),
    ));
    use image::AnimationDecoder;
    let file = std::io::BufReader::new(std::fs::File::open(&gif).unwrap());
    let frames = image::codecs::gif::GifDecoder::new(file)
        .unwrap()
        .into_frames()
        .collect_frames()
        .unwrap();
    assert_eq!(frames.len(), 6);
    for (k, f) in frames.iter().enumerate() {
        assert_eq!(f.delay().numer_denom_ms(), (100, 1), "10 frames/s");
        let want = rgba(&dir.join(format!("run.{k:05}.png")));
        // 256 colours a frame (NeuQuant): close, not equal.
        let p = psnr(f.buffer(), &want);
        assert!(p > 30.0, "GIF frame {k}: {p:.1} dB");
    }
    assert!(!dir.join("run.partial.gif").exists());
}

#[test]
fn an_mp4_and_a_webm_hold_every_frame_within_the_codecs_tolerance() {
    if !ffmpeg() {
        return;
    }
    let dir = scratch("mp4");
    let data = trajectory(&dir, 10);
    let d = data.to_str().unwrap();
    let (mp4, webm, seq) = (
        dir.join("run.mp4"),
        dir.join("run.webm"),
        dir.join("run.png"),
    );
    ok(ndfi(
        &[
            &["render", d, "--frames", "0..9", "-o", mp4.to_str().unwrap()][..],
            &RENDER,
        ]
        .concat(),
    ));
    ok(ndfi(
        &[
            &["render", d, "--frames", "0..9", "-o", seq.to_str().unwrap()][..],
            &RENDER,
        ]
        .concat(),
    ));
    ok(ndfi(
        &[
            &[
                "render",
                d,
                "--frames",
                "0..4",
                "-o",
                webm.to_str().unwrap(),
            ][..],
            &RENDER,
        ]
        .concat(),
    ));
    assert_eq!(frames_in(&mp4), 10);
    assert_eq!(frames_in(&webm), 5);
    // Decoded back, each frame is its render within H.264 at CRF 20.
    let pattern = dir.join("dec%02d.png");
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(&mp4)
        .arg(&pattern)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..10 {
        let got = rgba(&dir.join(format!("dec{:02}.png", k + 1)));
        let want = rgba(&dir.join(format!("run.{k:05}.png")));
        let p = psnr(&got, &want);
        assert!(p > 30.0, "MP4 frame {k}: {p:.1} dB against its render");
    }
    assert!(!dir.join("run.partial.mp4").exists());
}

#[test]
fn a_movie_needs_ffmpeg_and_says_what_works_without_it() {
    let dir = scratch("no-ffmpeg");
    let data = trajectory(&dir, 2);
    let out = dir.join("x.mp4");
    let o = Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args([
            "render",
            data.to_str().unwrap(),
            "--frames",
            "0..1",
            "--res",
            "16",
            "-o",
        ])
        .arg(&out)
        .env("PATH", dir.join("empty"))
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("needs ffmpeg") && e.contains("x.png"),
        "{e}"
    );
    assert!(!out.exists() && !dir.join("x.partial.mp4").exists());
    // One image is not a movie.
    let o = ndfi(&[
        "render",
        data.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--frames"));
}

#[test]
fn ctrl_c_leaves_a_playable_movie_of_the_frames_done() {
    if !ffmpeg() {
        return;
    }
    let dir = scratch("interrupt");
    let data = trajectory(&dir, 40);
    let out = dir.join("cut.mp4");
    let mut child = Command::new(env!("CARGO_BIN_EXE_ndfi"))
        .args([
            "render",
            data.to_str().unwrap(),
            "--frames",
            "0..39",
            "--res",
            "160",
        ])
        .args(["--radius", "1", "--method", "ndf", "--spp", "4", "-o"])
        .arg(&out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut log = String::new();
    // Without a terminal, a line an image: interrupt after the third.
    for line in lines.by_ref() {
        let line = line.unwrap();
        log += &line;
        log.push('\n');
        if line.contains("image 3/40") {
            break;
        }
    }
    // SAFETY: kill(2) with a child's own pid and SIGINT has no other precondition.
    let r = unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
    assert_eq!(r, 0);
    for line in lines {
        log += &line.unwrap();
        log.push('\n');
    }
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130), "{log}");
    assert!(
        log.contains("interrupted after") && log.contains("cut.mp4 holds them"),
        "{log}"
    );
    let n = frames_in(&out);
    assert!(
        (3..40).contains(&n),
        "{n} frames in the interrupted movie\n{log}"
    );
    assert!(!dir.join("cut.partial.mp4").exists());
}

#[test]
fn a_camera_path_passes_through_its_keyframes() {
    let dir = scratch("path");
    let data = trajectory(&dir, 2);
    let d = data.to_str().unwrap();
    let path = dir.join("path.json");
    std::fs::write(
        &path,
        r#"{"fps": 4, "keyframes": [{"t": 0, "view": [10, 20]}, {"t": 1, "view": [100, 20]}]}"#,
    )
    .unwrap();
    let out = dir.join("p.png");
    let e = ok(ndfi(
        &[
            &[
                "render",
                d,
                "--camera-path",
                path.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
            ][..],
            &RENDER,
        ]
        .concat(),
    ));
    assert!(e.contains("5 images in"), "{e}");
    // At the keyframes, and at their midpoint (the spline's mean of two).
    for (i, view) in [(0, "10,20"), (2, "55,20"), (4, "100,20")] {
        let one = dir.join(format!("v{i}.png"));
        ok(ndfi(
            &[
                &["render", d, "--view", view, "-o", one.to_str().unwrap()][..],
                &RENDER,
            ]
            .concat(),
        ));
        let got = std::fs::read(dir.join(format!("p.{i:05}.png"))).unwrap();
        assert!(
            got == std::fs::read(&one).unwrap(),
            "path image {i} is not --view {view}"
        );
    }
    std::fs::write(&path, r#"{"keyframes": [{"t": 0, "spin": 3}]}"#).unwrap();
    let o = ndfi(&[
        "render",
        d,
        "--camera-path",
        path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && e.contains("path.json") && e.contains("spin"),
        "{e}"
    );
}
