//! `ndfi-viewer IMP.ndf [options]` or `ndfi-viewer DATA --bake-res W …`.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;
use std::time::Duration;

use clap::Parser;
use eframe::egui;
use ndfi::ndf::{bake, BakeParams, MipChoice, ViewInterp};
use ndfi::particles::{read_path, ReadOptions};
use ndfi::spec::{parse_az_el, parse_interp, parse_mip, AzEl, ShadeSpec, VALUE_OPTIONS};
use ndfi_viewer::app::{Loaded, RunOptions, ViewerApp};
use ndfi_viewer::frame::{open_imposter, Direct};
use ndfi_viewer::script::{self, Show};
use ndfi_viewer::state::{ViewState, DEFAULT_LIGHT};

/// Interactive viewer for ndfi NDF imposters: drag to orbit, wheel to zoom,
/// shift/ctrl-drag (or the sphere in the panel) to move the light, hover to
/// inspect a pixel's normal distribution.
#[derive(Parser, Debug)]
#[command(name = "ndfi-viewer", version, after_help = shading_help())]
struct Args {
    /// An imposter (`.ndf`), or particle data (MMPLD, LAMMPS dump, XYZ),
    /// which is baked into a small imposter first.
    input: PathBuf,
    /// Particle data for the direct 1-spp comparison, when INPUT is an imposter.
    #[arg(long, value_name = "FILE")]
    data: Option<PathBuf>,
    /// Bake side W when INPUT is particle data (default 128).
    #[arg(long, value_name = "W")]
    bake_res: Option<u32>,
    /// Bake view cells per side.
    #[arg(long, default_value_t = 8, value_name = "V")]
    bake_views: u32,
    /// Bake normal bins per side.
    #[arg(long, default_value_t = 8, value_name = "B")]
    bake_bins: u32,
    /// Bake samples per pixel side.
    #[arg(long, default_value_t = 4, value_name = "S")]
    bake_spp: u32,
    /// Keep the baked imposter here (default: a temporary file, removed at exit).
    #[arg(long, value_name = "PATH")]
    bake_out: Option<PathBuf>,

    /// Starting view direction, as `ndfi shade --view`.
    #[arg(long, value_name = "AZ,EL", allow_hyphen_values = true, value_parser = parse_az_el, default_value = "30,20")]
    view: AzEl,
    /// `auto` (from the footprint) or a level index.
    #[arg(long, default_value = "auto", value_parser = parse_mip)]
    mip: MipChoice,
    #[arg(long, default_value = "blend", value_parser = parse_interp)]
    interp: ViewInterp,
    /// Billboard size relative to the image area.
    #[arg(long, default_value_t = 1.0)]
    zoom: f64,
    /// imposter | direct | split (direct needs particle data).
    #[arg(long, value_parser = show)]
    show: Option<Show>,

    /// Scripted steps, one per frame: e.g. "orbit 20,10; zoom 2; light 45,30".
    #[arg(long, default_value = "")]
    script: String,
    /// Write the shaded image (exactly what `ndfi shade` writes) here, print
    /// the equivalent command line, and exit.
    #[arg(long, value_name = "OUT.png")]
    screenshot: Option<PathBuf>,
    /// Frames to draw before the screenshot (and after the script).
    #[arg(long, default_value_t = 3, value_name = "N")]
    after_frames: u64,
    /// Keep the window this long after the screenshot.
    #[arg(long, default_value_t = 0, value_name = "MS")]
    linger_ms: u64,
    /// Print every re-render's time to stderr and a summary at exit.
    #[arg(long)]
    frame_times: bool,
    /// Largest shaded side; larger billboards magnify the texture.
    #[arg(long, default_value_t = 1024, value_name = "N")]
    max_res: u32,
    /// Window inner size.
    #[arg(long, value_name = "WxH", value_parser = size, default_value = "1100x760")]
    size: [f32; 2],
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
        }
    }

    fn is_imposter(&self) -> bool {
        self.bake_res.is_none()
            && self
                .input
                .extension()
                .is_some_and(|e| e.eq_ignore_ascii_case("ndf") || e == "safetensors")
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

/// Opens the imposter (baking it first from particle data) and the
/// particles for the direct comparison; errors become the window's message.
fn load(args: &Args, temp: &mut TempFile) -> Result<Loaded, String> {
    let read = |p: &Path| read_path(p, &ReadOptions::default()).map_err(|e| e.to_string());
    let (imposter, set) = if args.is_imposter() {
        let imp = open_imposter(&args.input)?;
        let set = args.data.as_deref().map(read).transpose()?;
        (imp, set)
    } else {
        let set = read(&args.input)?;
        let out = match &args.bake_out {
            Some(p) => p.clone(),
            None => {
                let p =
                    std::env::temp_dir().join(format!("ndfi-viewer-{}.ndf", std::process::id()));
                temp.0 = Some(p.clone());
                p
            }
        };
        let params = BakeParams {
            res: args.bake_res.unwrap_or(128),
            views: args.bake_views,
            bins: args.bake_bins,
            spp: args.bake_spp,
            source: args
                .input
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            ..BakeParams::default()
        };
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
        let summary = bake(&set, &params, &out, &progress).map_err(|e| e.to_string())?;
        eprintln!(
            "baked {} views at {}² in {:.1} s → {}",
            summary.views,
            params.res,
            summary.seconds,
            out.display()
        );
        (open_imposter(&out)?, Some(set))
    };
    let direct = set.map(|s| Direct::new(&s, imposter.info().frame));
    Ok(Loaded { imposter, direct })
}

/// The shading options are read by `ndfi::spec` itself (clap never sees
/// them), so they mean exactly what they mean to `ndfi shade`.
fn shading_help() -> String {
    format!(
        "Shading options, as in `ndfi shade --help`: {} and --normalized.\n\
         Without --light the viewer starts with --light {DEFAULT_LIGHT} (world axes).",
        VALUE_OPTIONS.join(", ")
    )
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    let (mut shade, rest) = match ShadeSpec::parse_args(&argv[1..]) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("ndfi-viewer: {e}");
            return ExitCode::from(2);
        }
    };
    if shade.lights.is_empty() {
        shade.lights.push(DEFAULT_LIGHT);
    }
    // An environment file that cannot be used is a usage error, not a
    // window that never draws.
    if let Err(e) = shade.env_light(ndfi::image::read_image) {
        eprintln!("ndfi-viewer: --env {e}");
        return ExitCode::from(2);
    }
    let args = Args::parse_from(argv[..1].iter().chain(&rest));
    let steps = match script::parse(&args.script) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("ndfi-viewer: {e}");
            return ExitCode::from(2);
        }
    };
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
