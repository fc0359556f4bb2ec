//! Image sequences and movies of `ndfi render` (docs/design.md §10): the
//! frames of a trajectory (`--frames A..B[:STEP]`), a turntable of one
//! frame (`--orbit DEGREES[:N]`), or both, each image exactly what `ndfi
//! render` writes for that frame and camera. They go to numbered images,
//! an animated GIF (no external tool) or MP4/WebM through an `ffmpeg` on
//! PATH, fed raw RGBA frames through a pipe.
//!
//! Ctrl-C stops after the current image and finishes the output: a movie
//! then plays the frames done (numbered images are each complete anyway).
//! A movie is written under a `.partial` name and renamed when finished, so
//! no other failure leaves a file under its final name.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ndfi::color::legend;
use ndfi::image::{write_image, BitDepth};
use ndfi::math::Image;

use super::{draw, frame_path, Args};
use ndfi_atomic::{partial_path, AtomicFile};

use crate::progress::{self, Interrupted};

/// `--frames A..B[:STEP]`: frames A, A+STEP, … up to B (inclusive).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Frames {
    pub first: usize,
    pub last: usize,
    pub step: usize,
}

impl Frames {
    pub fn numbers(&self) -> impl Iterator<Item = usize> {
        (self.first..=self.last).step_by(self.step)
    }
}

pub fn parse_frames(s: &str) -> Result<Frames, String> {
    let (range, step) = match s.split_once(':') {
        Some((r, st)) => (r, Some(st)),
        None => (s, None),
    };
    let (a, b) = range
        .split_once("..")
        .ok_or("expected A..B or A..B:STEP, e.g. 0..99:2")?;
    let n = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("`{t}` is not a frame number"))
    };
    let (first, last) = (n(a)?, n(b)?);
    if first > last {
        return Err(format!("the first frame {first} is after the last {last}"));
    }
    let step = match step {
        Some(t) => n(t).and_then(|v| {
            (v > 0)
                .then_some(v)
                .ok_or_else(|| "the step is at least 1".to_string())
        })?,
        None => 1,
    };
    Ok(Frames { first, last, step })
}

/// `--orbit DEGREES[:N]`: the camera turns by DEGREES about the up axis,
/// in N images of one frame, or spread over `--frames`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Orbit {
    pub degrees: f64,
    pub images: Option<usize>,
}

pub fn parse_orbit(s: &str) -> Result<Orbit, String> {
    let (d, n) = match s.split_once(':') {
        Some((d, n)) => (d, Some(n)),
        None => (s, None),
    };
    let degrees = d
        .trim()
        .parse::<f64>()
        .ok()
        .filter(|x| x.is_finite())
        .ok_or_else(|| format!("`{d}` is not a number of degrees"))?;
    let images = match n {
        Some(n) => Some(
            n.trim()
                .parse::<usize>()
                .ok()
                .filter(|&v| (1..=100_000).contains(&v))
                .ok_or_else(|| format!("`{n}` is not a number of images in 1…100000"))?,
        ),
        None => None,
    };
    Ok(Orbit { degrees, images })
}

/// One image of a sequence: which frame (None: the input options' own),
/// the camera's azimuth, and the number in a numbered file's name.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Shot {
    pub frame: Option<usize>,
    pub az: f64,
    /// A camera path's elevation, zoom and pan (else the command line's).
    pub el: Option<f64>,
    pub zoom: Option<f64>,
    pub pan: Option<[f64; 2]>,
    pub number: usize,
}

/// The images `--frames` and `--orbit` ask for, from the view azimuth
/// `az0`: image `i` of `n` turns by `degrees · i / n` (so `360:8` gives
/// eight distinct views, 45° apart).
pub fn shots(frames: Option<Frames>, orbit: Option<Orbit>, az0: f64) -> Result<Vec<Shot>, String> {
    let turn = |i: usize, n: usize| match orbit {
        Some(o) => az0 + o.degrees * i as f64 / n as f64,
        None => az0,
    };
    match (frames, orbit) {
        (Some(f), _) => {
            let numbers: Vec<usize> = f.numbers().collect();
            let n = numbers.len();
            if let Some(Orbit {
                images: Some(k), ..
            }) = orbit
            {
                if k != n {
                    return Err(format!(
                        "--orbit asks for {k} images but --frames gives {n}: with --frames, \
                         give --orbit DEGREES alone (the turn spreads over the frames)"
                    ));
                }
            }
            Ok(numbers
                .iter()
                .enumerate()
                .map(|(i, &frame)| Shot {
                    frame: Some(frame),
                    az: turn(i, n),
                    number: frame,
                    ..Shot::default()
                })
                .collect())
        }
        (None, Some(o)) => {
            let n = o
                .images
                .ok_or("--orbit DEGREES:N needs N, the number of images (or --frames)")?;
            Ok((0..n)
                .map(|i| Shot {
                    az: turn(i, n),
                    number: i,
                    ..Shot::default()
                })
                .collect())
        }
        (None, None) => Err("neither --frames nor --orbit".into()),
    }
}

/// What the output's name asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `OUT.NNNNN.png` (or `.exr`), one file an image.
    Images,
    Gif,
    Mp4,
    Webm,
}

impl Format {
    pub fn of(path: &Path) -> Format {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "gif" => Format::Gif,
            "mp4" | "m4v" | "mov" => Format::Mp4,
            "webm" => Format::Webm,
            _ => Format::Images,
        }
    }

    pub fn is_movie(self) -> bool {
        self != Format::Images
    }
}

/// Where the images go.
enum Sink {
    Images { base: PathBuf, depth: BitDepth },
    Gif(Box<GifSink>),
    Ffmpeg(FfmpegSink),
}

struct GifSink {
    encoder: image::codecs::gif::GifEncoder<std::io::BufWriter<std::fs::File>>,
    delay: image::Delay,
    file: AtomicFile,
}

struct FfmpegSink {
    child: Child,
    stdin: Option<ChildStdin>,
    /// Created empty here; ffmpeg writes it (`-y` truncates the same file).
    file: AtomicFile,
    size: (u32, u32),
}

/// The error of an MP4/WebM without ffmpeg: what to install, and what
/// works without it.
fn no_ffmpeg(out: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "writing {} needs ffmpeg on PATH (Debian/Ubuntu: apt install ffmpeg; conda: conda install ffmpeg); \
         without it, write numbered images (-o {}) or a GIF (-o {})",
        out.display(),
        out.with_extension("png").display(),
        out.with_extension("gif").display()
    )
}

impl Sink {
    fn open(args: &Args, format: Format, size: (u32, u32)) -> Result<Sink> {
        let out = &args.output;
        let fps = args.fps;
        Ok(match format {
            Format::Images => Sink::Images {
                base: out.clone(),
                depth: if args.png16 {
                    BitDepth::Sixteen
                } else {
                    BitDepth::Eight
                },
            },
            Format::Gif => {
                let mut file = AtomicFile::create(out)
                    .with_context(|| format!("creating {}", partial_path(out).display()))?;
                let f = file.file().try_clone()?;
                // Speed 10 of NeuQuant's 1…30: a good palette in a
                // fraction of the time of 1.
                let mut encoder =
                    image::codecs::gif::GifEncoder::new_with_speed(std::io::BufWriter::new(f), 10);
                encoder.set_repeat(image::codecs::gif::Repeat::Infinite)?;
                let ms = (1000.0 / fps).round().max(1.0) as u32;
                Sink::Gif(Box::new(GifSink {
                    encoder,
                    delay: image::Delay::from_numer_denom_ms(ms, 1),
                    file,
                }))
            }
            Format::Mp4 | Format::Webm => {
                let file = AtomicFile::create(out)
                    .with_context(|| format!("creating {}", partial_path(out).display()))?;
                let (w, h) = size;
                let crf = args
                    .crf
                    .unwrap_or(if format == Format::Mp4 { 20 } else { 32 })
                    .to_string();
                let mut cmd = Command::new("ffmpeg");
                cmd.args(["-hide_banner", "-loglevel", "error", "-nostdin", "-y"])
                    .args(["-f", "rawvideo", "-pix_fmt", "rgba"])
                    .args(["-s", &format!("{w}x{h}"), "-framerate", &fps.to_string()])
                    .args(["-i", "-"])
                    // 4:2:0 needs even sides: pad by a black row or column.
                    .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"]);
                match format {
                    Format::Mp4 => cmd
                        .args(["-c:v", "libx264", "-preset", "medium", "-crf", &crf])
                        .args([
                            "-pix_fmt",
                            "yuv420p",
                            "-movflags",
                            "+faststart",
                            "-f",
                            "mp4",
                        ]),
                    _ => cmd
                        .args(["-c:v", "libvpx-vp9", "-crf", &crf, "-b:v", "0"])
                        .args(["-deadline", "good", "-cpu-used", "4", "-row-mt", "1"])
                        .args(["-pix_fmt", "yuv420p", "-f", "webm"]),
                };
                cmd.arg(file.tmp_path())
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped());
                // Ctrl-C is ours to handle: ffmpeg must not stop on it, but
                // finish the file when its input ends.
                #[cfg(unix)]
                {
                    use std::os::unix::process::CommandExt;
                    cmd.process_group(0);
                }
                let mut child = match cmd.spawn() {
                    Ok(c) => c,
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                        return Err(no_ffmpeg(out))
                    }
                    Err(e) => return Err(e).context("starting ffmpeg"),
                };
                let stdin = child.stdin.take();
                Sink::Ffmpeg(FfmpegSink {
                    child,
                    stdin,
                    file,
                    size,
                })
            }
        })
    }

    /// Adds image `shot` (legend drawn, exposure applied).
    fn push(&mut self, number: usize, img: &Image) -> Result<()> {
        match self {
            Sink::Images { base, depth } => {
                let p = frame_path(base, number);
                write_image(&p, img, *depth).with_context(|| format!("writing {}", p.display()))?;
            }
            Sink::Gif(g) => {
                let rgba = ndfi::live::shading::to_rgba8(img);
                let buf =
                    image::RgbaImage::from_raw(img.width, img.height, rgba).expect("w·h·4 bytes");
                g.encoder
                    .encode_frame(image::Frame::from_parts(buf, 0, 0, g.delay))
                    .context("encoding the GIF")?;
            }
            Sink::Ffmpeg(f) => {
                assert_eq!((img.width, img.height), f.size, "one size a movie");
                let rgba = ndfi::live::shading::to_rgba8(img);
                let stdin = f.stdin.as_mut().expect("open until finished");
                if let Err(e) = stdin.write_all(&rgba) {
                    // ffmpeg ended early: its own message says why.
                    let why = finish_ffmpeg(f).err().map(|e| format!("{e:#}"));
                    bail!("ffmpeg stopped reading: {}", why.unwrap_or(e.to_string()));
                }
            }
        }
        Ok(())
    }

    /// Finishes the output; returns what was written.
    fn finish(self) -> Result<String> {
        match self {
            Sink::Images { .. } => Ok(String::new()),
            Sink::Gif(g) => {
                let GifSink { encoder, file, .. } = *g;
                // Dropping the encoder writes the GIF's trailer and flushes
                // (its errors are not reported: the file is read back).
                drop(encoder);
                image::ImageReader::open(file.tmp_path())
                    .and_then(|r| r.with_guessed_format())
                    .map_err(anyhow::Error::from)
                    .and_then(|r| r.into_dimensions().map_err(anyhow::Error::from))
                    .with_context(|| {
                        format!("{} did not finish as a GIF", file.tmp_path().display())
                    })?;
                commit(file)
            }
            Sink::Ffmpeg(mut f) => {
                finish_ffmpeg(&mut f)?;
                let FfmpegSink { file, .. } = f;
                commit(file)
            }
        }
    }
}

/// Closes ffmpeg's input and waits for it to write the file; its stderr
/// is the error when it fails.
fn finish_ffmpeg(f: &mut FfmpegSink) -> Result<()> {
    use std::io::Read;
    drop(f.stdin.take());
    let mut err = String::new();
    if let Some(mut e) = f.child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let status = f.child.wait().context("waiting for ffmpeg")?;
    if !status.success() {
        bail!("ffmpeg failed ({status}): {}", err.trim());
    }
    Ok(())
}

/// Renames a finished movie into place; returns its name.
fn commit(file: AtomicFile) -> Result<String> {
    let name = file.path().display().to_string();
    let tmp = file.tmp_path().display().to_string();
    file.commit()
        .with_context(|| format!("renaming {tmp} into place"))?;
    Ok(name)
}

/// Where a sequence's time went, summed over its images.
#[derive(Default)]
struct Times {
    read: Duration,
    build: Duration,
    sample: Duration,
    shade: Duration,
    encode: Duration,
}

/// Renders every shot of the sequence into the output.
pub fn run(args: &mut Args) -> Result<()> {
    let format = Format::of(&args.output);
    if args.pyramid > 0 {
        bail!("--pyramid writes the levels of one image; a sequence has one level an image");
    }
    let base = args.request();
    if (args.orbit.is_some() || args.camera_path.is_some())
        && (base.view.dir.is_some() || base.view.up != ndfi::math::Vec3::new(0.0, 0.0, 1.0))
    {
        bail!("--orbit and --camera-path move --view's angles about +z: give --view AZ,EL (not --dir) and the default --up");
    }
    let shots = match &args.camera_path {
        Some(path) => {
            let v = &base.view;
            let start = super::camera_path::Start {
                az: v.view.az,
                el: v.view.el,
                zoom: v.zoom,
                pan: v.pan.unwrap_or([0.0, 0.0]),
                frame: args.input.frame,
            };
            super::camera_path::shots(path, start, args.fps)?
        }
        None => shots(args.frames, args.orbit, base.view.view.az).map_err(anyhow::Error::msg)?,
    };
    let n = shots.len();
    let stop = progress::stop_on_interrupt("image");
    let tty = std::io::stderr().is_terminal();
    let bar = progress::bar(n as u64, "render");
    let t0 = Instant::now();
    let mut times = Times::default();
    let mut framing = None;
    let mut sink: Option<Sink> = None;
    let mut kept = None;
    let mut done = 0;
    for shot in &shots {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let mut req = base.clone();
        req.view.view.az = shot.az;
        if let Some(el) = shot.el {
            req.view.view.el = el;
        }
        if let Some(z) = shot.zoom {
            req.view.zoom = z;
        }
        if let Some(p) = shot.pan {
            req.view.pan = Some(p);
        }
        let mut input = args.input.spec();
        if shot.frame.is_some() {
            input.frame = shot.frame;
        }
        let what = match shot.frame {
            Some(f) => format!("frame {f}"),
            None => format!("image {}", shot.number),
        };
        let drawn =
            draw(args, &req, &input, &mut kept, framing, false).with_context(|| what.clone())?;
        if !args.reframe {
            framing = Some(drawn.frame);
        }
        let mut img = drawn.images.into_iter().next_back().expect("one level");
        if let Some(l) = &drawn.legend {
            legend::draw(&mut img, l);
        }
        let t_enc = Instant::now();
        if sink.is_none() {
            sink = Some(Sink::open(args, format, (img.width, img.height))?);
        }
        sink.as_mut()
            .expect("just opened")
            .push(shot.number, &img)
            .with_context(|| what.clone())?;
        times.read += drawn.times.read;
        times.build += drawn.times.build;
        times.sample += drawn.times.sample;
        times.shade += drawn.times.shade;
        times.encode += t_enc.elapsed();
        done += 1;
        let fps = done as f64 / t0.elapsed().as_secs_f64();
        bar.set_message(format!("{fps:.1} images/s"));
        bar.inc(1);
        if !tty {
            // In logs, a line an image (what a pipe or a test reads).
            eprintln!("{what}: image {done}/{n} ({fps:.1} images/s)");
        }
    }
    bar.finish_and_clear();
    let wrote = match sink {
        Some(s) => s.finish()?,
        None => String::new(),
    };
    let secs = t0.elapsed().as_secs_f64();
    let per = |d: Duration| d.as_secs_f64() * 1e3 / done.max(1) as f64;
    let target = match format {
        Format::Images => match (shots.first(), shots.get(done.max(1) - 1)) {
            (Some(a), Some(b)) => format!(
                "{} … {}",
                frame_path(&args.output, a.number).display(),
                frame_path(&args.output, b.number).display()
            ),
            _ => String::new(),
        },
        _ => wrote,
    };
    eprintln!(
        "{done} images in {secs:.2} s ({:.2} images/s) → {target}; an image: read {:.1} ms, scene {:.1} ms, \
         sampling {:.1} ms, shading {:.1} ms, writing {:.1} ms",
        done as f64 / secs,
        per(times.read),
        per(times.build),
        per(times.sample),
        per(times.shade),
        per(times.encode),
    );
    if done < n {
        return Err(Interrupted(format!(
            "interrupted after {done} of {n} images: {} holds them",
            if target.is_empty() {
                "nothing"
            } else {
                &target
            }
        ))
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_and_orbits_parse_and_plan() {
        assert_eq!(
            parse_frames("0..9:3"),
            Ok(Frames {
                first: 0,
                last: 9,
                step: 3
            })
        );
        assert!(parse_frames("3..1").is_err() && parse_frames("0..9:0").is_err());
        let f = parse_frames("2..5").unwrap();
        assert_eq!(f.numbers().collect::<Vec<_>>(), [2, 3, 4, 5]);
        assert_eq!(
            parse_orbit("360:8"),
            Ok(Orbit {
                degrees: 360.0,
                images: Some(8)
            })
        );
        assert!(parse_orbit("x:3").is_err() && parse_orbit("90:0").is_err());
        let o = shots(None, parse_orbit("360:8").ok(), 10.0).unwrap();
        let az: Vec<f64> = o.iter().map(|s| s.az).collect();
        assert_eq!(az, [10.0, 55.0, 100.0, 145.0, 190.0, 235.0, 280.0, 325.0]);
        assert!(o.iter().all(|s| s.frame.is_none()));
        // With frames, the turn spreads over them.
        let both = shots(
            Some(parse_frames("0..3").unwrap()),
            parse_orbit("90").ok(),
            0.0,
        )
        .unwrap();
        assert_eq!(
            both.iter().map(|s| (s.frame, s.az)).collect::<Vec<_>>(),
            [
                (Some(0), 0.0),
                (Some(1), 22.5),
                (Some(2), 45.0),
                (Some(3), 67.5)
            ]
        );
        assert!(shots(Some(f), parse_orbit("90:3").ok(), 0.0).is_err());
        assert!(shots(None, parse_orbit("90").ok(), 0.0).is_err());
        assert_eq!(Format::of(Path::new("a.MP4")), Format::Mp4);
        assert_eq!(Format::of(Path::new("a.png")), Format::Images);
    }
}
