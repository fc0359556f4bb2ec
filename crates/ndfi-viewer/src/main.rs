//! `ndfi-viewer DATA [options]` (the live NDF), `ndfi-viewer IMP.ndf
//! [--data DATA]` or `ndfi-viewer DATA --bake-res W …` (an imposter).

#![forbid(unsafe_code)]

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::Parser;
use eframe::egui;
use ndfi::color::ColorBy;
use ndfi::math::NormalMapping;
use ndfi::ndf::{bake, LiveParams, MipChoice, ViewInterp};
use ndfi::particles::ParticleSet;
use ndfi::raycast::Scene;
use ndfi::spec::{AzEl, BakeSpec, ImposterSpec, InputSpec, RenderSpec, ShadeSpec, ViewSpec};
use ndfi_args::{field_parser, help, Bake, Opts};
use ndfi_viewer::app::{Loaded, Particles, RunOptions, ViewerApp};
use ndfi_viewer::frame::open_imposter;
use ndfi_viewer::script::{self, Show};
use ndfi_viewer::state::{DataSource, ViewState, DEFAULT_LIGHT};

/// Interactive viewer for particle data and ndfi NDF imposters: drag to
/// orbit, wheel to zoom, shift/ctrl-drag (or the sphere in the panel) to move
/// the light, hover to inspect a pixel's normal distribution.
///
/// Particle data opens in the live NDF: the NDF of exactly the view on
/// screen, at the viewport's pixel size, sampled by the bake's own loop. A
/// camera change samples one round (one sample a pixel) at once, and the
/// NDF is refined one round a frame while the camera rests, up to
/// --spp×--spp samples. Light, BRDF, environment, exposure and background
/// changes only re-shade it; zooming out shades its mips (and resamples
/// the exact size once the camera rests); zooming in past its size
/// resamples. An imposter (`.ndf`, or particle data with --bake-res) is
/// shaded as `ndfi shade` shades it.
#[derive(Parser, Debug)]
#[command(name = "ndfi-viewer", version, after_help = shading_help())]
struct Args {
    /// Particle data (.mmpld, LAMMPS dump, .xyz, .pdb, .cif, .gro, .xtc or
    /// .dcd with --topology; gzip, bzip2, xz or zstd compressed), shown as
    /// its live NDF; or an imposter (`.ndf`).
    input: PathBuf,
    /// Particles of the imposter INPUT: the direct comparison, and the live
    /// NDF while the camera rests (--live-refine).
    #[arg(long, value_name = "FILE")]
    data: Option<PathBuf>,

    /// Live NDF: as `ndfi render --method ndf --bins`.
    #[arg(long, value_name = "B", default_value = "8",
          help = help::<RenderSpec>("--bins"),
          value_parser = field_parser::<RenderSpec, u32>("--bins", |r| r.bins))]
    bins: u32,
    /// Live NDF: S×S samples per pixel once converged (the first round
    /// takes one).
    #[arg(long, default_value = "4", value_name = "S",
          value_parser = field_parser::<RenderSpec, u32>("--spp", |r| r.live_params().spp))]
    spp: u32,
    /// Live NDF: as `ndfi render --method ndf --mapping`.
    #[arg(long, value_name = "MAPPING", default_value = "equal-area",
          help = help::<RenderSpec>("--mapping"),
          value_parser = field_parser::<RenderSpec, NormalMapping>("--mapping", |r| r.mapping))]
    mapping: NormalMapping,
    /// With an imposter and --data: show the live NDF, refined, while the
    /// camera rests (on by default with --data; the panel's "live refine
    /// when resting").
    #[arg(long, value_name = "on|off", value_parser = on_off)]
    live_refine: Option<bool>,

    #[command(flatten)]
    reading: Opts<InputSpec>,
    /// Bake INPUT (particle data) first (`--bake-res W` asks for it; the
    /// other `--bake-…` options are `ndfi bake`'s), and view that imposter
    /// instead of the live NDF.
    #[command(flatten)]
    bake: Opts<BakeSpec, Bake>,
    /// Keep the baked imposter here (default: a temporary file, removed at exit).
    #[arg(long, value_name = "PATH")]
    bake_out: Option<PathBuf>,
    #[command(flatten)]
    shade: Opts<ShadeSpec>,

    /// The starting view direction (`ndfi render --view`; the panel and
    /// the mouse orbit from there).
    #[arg(long, value_name = "AZ,EL", allow_hyphen_values = true, default_value = "30,20",
          help = help::<ViewSpec>("--view"),
          value_parser = field_parser::<ViewSpec, AzEl>("--view", |v| v.view))]
    view: AzEl,
    /// Imposter: as `ndfi shade --mip`.
    #[arg(long, value_name = "auto|LEVEL", default_value = "auto",
          help = help::<ImposterSpec>("--mip"),
          value_parser = field_parser::<ImposterSpec, MipChoice>("--mip", |i| i.mip))]
    mip: MipChoice,
    /// Imposter: as `ndfi shade --interp`, but blending by default (orbiting
    /// shows no jumps between views).
    #[arg(long, value_name = "nearest|blend", default_value = "blend",
          help = help::<ImposterSpec>("--interp"),
          value_parser = field_parser::<ImposterSpec, ViewInterp>("--interp", |i| i.interp))]
    interp: ViewInterp,
    /// Start with the live NDF's ambient occlusion on (the fast estimate,
    /// as `ndfi render --ao fast`; a toggle and a strength in the panel).
    /// Off by default: its precompute takes seconds at millions of
    /// particles, and it slows sampling by about 1.6×.
    #[arg(long)]
    ao: bool,
    /// Billboard size relative to the image area.
    #[arg(long, default_value_t = 1.0)]
    zoom: f64,
    /// imposter | direct | split (direct needs particle data; `imposter`
    /// is the NDF image, live or baked).
    #[arg(long, value_parser = show)]
    show: Option<Show>,

    /// Scripted steps, one per frame: e.g. "orbit 20,10; zoom 2; light 45,30".
    #[arg(long, default_value = "")]
    script: String,
    /// Write the NDF image here once it is final (the live NDF converged),
    /// print the command line that writes it (`ndfi render --method ndf`,
    /// or `ndfi shade` for an imposter), and exit.
    #[arg(long, value_name = "OUT.png")]
    screenshot: Option<PathBuf>,
    /// Frames to draw before the screenshot (and after the script); the
    /// screenshot also waits for the live NDF to converge.
    #[arg(long, default_value_t = 3, value_name = "N")]
    after_frames: u64,
    /// Keep the window this long after the screenshot.
    #[arg(long, default_value_t = 0, value_name = "MS")]
    linger_ms: u64,
    /// Print every re-render's time to stderr and a summary at exit.
    #[arg(long)]
    frame_times: bool,
    /// Largest shaded side; larger billboards magnify the texture (the live
    /// NDF's side is also kept to 2 GiB per NDF, which only huge --bins reach).
    #[arg(long, default_value_t = 1024, value_name = "N")]
    max_res: u32,
    /// Window inner size.
    #[arg(long, value_name = "WxH", value_parser = size, default_value = "1100x760")]
    size: [f32; 2],
}

fn on_off(s: &str) -> Result<bool, String> {
    match s {
        "on" => Ok(true),
        "off" => Ok(false),
        _ => Err("expected on or off".into()),
    }
}

fn show(s: &str) -> Result<Show, String> {
    Show::parse(s).ok_or_else(|| "expected imposter, direct or split".into())
}
fn size(s: &str) -> Result<[f32; 2], String> {
    let (w, h) = s.split_once('x').ok_or("expected WxH")?;
    let p = |v: &str| {
        v.parse::<f32>()
            .ok()
            .filter(|x| (64.0..=8192.0).contains(x))
            .ok_or("sides must be in 64..=8192")
    };
    Ok([p(w)?, p(h)?])
}

impl Args {
    /// The starting state: `shade` from the shading options, the rest here.
    fn state(&self, shade: ShadeSpec) -> ViewState {
        ViewState {
            view: self.view,
            zoom: self.zoom.clamp(script::MIN_ZOOM, script::MAX_ZOOM),
            shade,
            mip: self.mip,
            interp: self.interp,
            ao: self.ao,
        }
    }

    fn is_imposter(&self) -> bool {
        !self.bakes()
            && self
                .input
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ndf") || e == "safetensors")
    }

    /// A particle file with the input options.
    fn data_source(&self, path: &Path) -> DataSource {
        DataSource {
            path: path.to_path_buf(),
            input: self.reading.spec(),
        }
    }

    /// Whether `--bake-res` asks for a bake.
    fn bakes(&self) -> bool {
        self.bake.given("--res")
    }

    fn live_params(&self) -> LiveParams {
        LiveParams {
            bins: self.bins,
            spp: self.spp,
            mapping: self.mapping,
        }
    }
}

/// Removes the temporary bake when the viewer exits.
struct TempFile(Option<PathBuf>);
impl Drop for TempFile {
    fn drop(&mut self) {
        if let Some(p) = &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Reads particles with the input options, not yet coloured (the viewer
/// re-colours them from the file's own colours); an empty file is an error.
fn read(source: &DataSource) -> Result<ParticleSet, String> {
    let t0 = Instant::now();
    let set = ndfi::live::particles::read(source)?;
    eprintln!(
        "read {} particles from {} in {:.2} s",
        set.len(),
        source.path.display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(set)
}

/// The particles' scene, framed by `frame` (an imposter's) or their own
/// bounding sphere, coloured per the input options.
fn particles(
    set: ParticleSet,
    data: DataSource,
    frame: Option<ndfi::particles::BoundingSphere>,
    params: LiveParams,
) -> Result<Particles, String> {
    let t0 = Instant::now();
    let own = set.bounding_sphere();
    let scene = Scene::with_frame(&set, frame.unwrap_or(own));
    eprintln!("scene built in {:.2} s", t0.elapsed().as_secs_f64());
    Particles::new(set, data, scene, frame.is_none_or(|f| f == own), params)
}

/// Opens the particles (live NDF), or the imposter (baking it first from
/// particle data with --bake-res) and its particles; errors become the
/// window's message.
fn load(args: &Args, temp: &mut TempFile) -> Result<Loaded, String> {
    let params = args.live_params();
    if args.is_imposter() {
        let imp = open_imposter(&args.input)?;
        let particles = match &args.data {
            Some(d) => {
                let source = args.data_source(d);
                let set = read(&source)?;
                Some(particles(set, source, Some(imp.info().frame), params)?)
            }
            None => None,
        };
        return Ok(Loaded {
            imposter: Some(imp),
            particles,
        });
    }
    let source = args.data_source(&args.input);
    let set = read(&source)?;
    if !args.bakes() {
        return Ok(Loaded {
            imposter: None,
            particles: Some(particles(set, source, None, params)?),
        });
    };
    let out = match &args.bake_out {
        Some(p) => p.clone(),
        None => {
            let p = std::env::temp_dir().join(format!("ndfi-viewer-{}.ndf", std::process::id()));
            temp.0 = Some(p.clone());
            p
        }
    };
    // The file `ndfi bake --res W …` with the same bake and input options
    // writes, coloured as it colours.
    let spec = args.bake.spec();
    let color = &source.input.color;
    let colored = match color.by {
        // The set stays as read: every re-colouring starts from it.
        ColorBy::File => None,
        _ => {
            let mut c = set.clone();
            let legend = color
                .apply(&mut c)
                .map_err(|e| format!("{}: {e}", args.input.display()))?;
            Some((c, legend))
        }
    };
    let (baked, legend) = match &colored {
        Some((c, legend)) => (c, legend.as_ref()),
        None => (&set, None),
    };
    let bake_params = spec
        .params(&spec.colors(baked), &args.input, legend)
        .map_err(|e| e.to_string())?;
    // A live counter on a terminal; in logs, a line per quarter.
    let tty = std::io::stderr().is_terminal();
    let progress = |done: usize, total: usize| {
        if tty {
            eprint!("\rbaking {}: view {done}/{total}", args.input.display());
            if done == total {
                eprintln!();
            }
        } else if (done * 4 / total) != ((done - 1) * 4 / total) {
            eprintln!("baking {}: view {done}/{total}", args.input.display());
        }
    };
    let summary = bake(baked, &bake_params, &out, &progress).map_err(|e| e.to_string())?;
    drop(colored);
    eprintln!(
        "baked {} views at {}² in {:.1} s → {}",
        summary.views,
        bake_params.res,
        summary.seconds,
        out.display()
    );
    let imp = open_imposter(&out)?;
    let frame = imp.info().frame;
    Ok(Loaded {
        imposter: Some(imp),
        particles: Some(particles(set, source, Some(frame), params)?),
    })
}

/// What the viewer does without a shading option.
fn shading_help() -> String {
    format!("Without --light the viewer starts with --light {DEFAULT_LIGHT} (world axes).")
}

fn main() -> ExitCode {
    let args = Args::parse();
    let mut shade = args.shade.spec();
    if shade.lights.is_empty() {
        shade.lights.push(DEFAULT_LIGHT);
    }
    // An environment file that cannot be used is a usage error, not a
    // window that never draws.
    if let Err(e) = shade.env_light(ndfi::image::read_image) {
        eprintln!("ndfi-viewer: --env {e}");
        return ExitCode::from(2);
    }
    let steps = match script::parse(&args.script) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("ndfi-viewer: {e}");
            return ExitCode::from(2);
        }
    };
    let reads = ["--frame", "--radius", "--radius-by-type", "--color-by"]
        .iter()
        .any(|o| args.reading.given(o));
    if args.is_imposter() && args.data.is_none() && reads {
        eprintln!("ndfi-viewer: note: --frame, --radius, --radius-by-type and --color-by apply to particle data (INPUT or --data)");
    }
    let mut temp = TempFile(None);
    let source = load(&args, &mut temp);
    if let Err(e) = &source {
        eprintln!("ndfi-viewer: {e}");
    }
    let opts = RunOptions {
        script: steps,
        screenshot: args.screenshot.clone(),
        after_frames: args.after_frames,
        linger: Duration::from_millis(args.linger_ms),
        frame_times: args.frame_times,
        max_res: args.max_res.max(1),
        show: args.show,
        // On by default for an imposter opened with its particles (--data);
        // an imposter baked here (--bake-res) is viewed as it is.
        live_refine: args.live_refine.unwrap_or(args.data.is_some()),
    };
    let exit = Arc::new(AtomicI32::new(0));
    let app = ViewerApp::new(source, args.state(shade), opts, exit.clone());
    let mut native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size(args.size)
            .with_title(format!("ndfi viewer — {}", args.input.display())),
        // Frame times measure our work, not the display's refresh.
        dithering: false,
        ..Default::default()
    };
    native.glow_options.vsync = false;
    if let Err(e) = eframe::run_native("ndfi-viewer", native, Box::new(|_| Ok(Box::new(app)))) {
        eprintln!("ndfi-viewer: cannot open the window: {e}");
        return ExitCode::from(3);
    }
    match exit.load(Ordering::SeqCst) {
        0 => ExitCode::SUCCESS,
        c => ExitCode::from(c as u8),
    }
}
