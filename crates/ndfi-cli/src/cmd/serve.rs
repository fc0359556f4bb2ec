//! `ndfi serve`: the live NDF of particle data (or a baked imposter) in a
//! browser, on this machine or through an SSH tunnel (docs/design.md §9).

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Parser;
use ndfi::live::session::{Library, MAX_ZOOM, MIN_ZOOM};
use ndfi::live::state::{DataSource, ViewState};
use ndfi::math::NormalMapping;
use ndfi::ndf::{Imposter, LiveParams};
use ndfi::spec::{AzEl, RenderSpec, ViewSpec};
use ndfi_args::{field_parser, help};
use ndfi_serve::{Config, Limits, Server};

use crate::common::{InputArgs, ShadingArgs};

/// Serve the live NDF of DATA (or a baked IMP.ndf) to a browser: open the
/// printed URL, drag to orbit, shift-drag to move the light, scroll to zoom.
#[derive(Parser, Debug)]
#[command(
    after_help = "Over SSH: run `ndfi serve` on the remote machine, then on your own \
    `ssh -L 8750:localhost:8750 HOST` and open the printed URL there. The server binds \
    127.0.0.1 and needs the URL's token on every request."
)]
pub struct Args {
    /// Particle data, or an imposter (.ndf) to shade as `ndfi shade` does.
    pub input: PathBuf,
    /// Port to listen on (0: any free one).
    #[arg(long, default_value_t = 8750)]
    pub port: u16,
    /// Address to bind. Anything but 127.0.0.1 lets other machines reach
    /// the server (still only with the token).
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// The token the URL carries (default: a random one each start).
    #[arg(long, value_name = "TOKEN")]
    pub token: Option<String>,
    /// Most browser tabs viewing at once; each holds a live NDF of its canvas.
    #[arg(long, default_value_t = 8, value_name = "N")]
    pub max_viewers: usize,
    #[arg(long, value_name = "B", default_value = "8",
          help = help::<RenderSpec>("--bins"),
          value_parser = field_parser::<RenderSpec, u32>("--bins", |r| r.bins))]
    pub bins: u32,
    /// Samples a pixel the image at rest refines to (the first round is one).
    #[arg(long, default_value = "4", value_name = "S",
          value_parser = field_parser::<RenderSpec, u32>("--spp", |r| r.live_params().spp))]
    pub spp: u32,
    #[arg(long, value_name = "MAPPING", default_value = "equal-area",
          help = help::<RenderSpec>("--mapping"),
          value_parser = field_parser::<RenderSpec, NormalMapping>("--mapping", |r| r.mapping))]
    pub mapping: NormalMapping,
    #[arg(long, value_name = "AZ,EL", allow_hyphen_values = true, default_value = "30,20",
          help = help::<ViewSpec>("--view"),
          value_parser = field_parser::<ViewSpec, AzEl>("--view", |v| v.view))]
    pub view: AzEl,
    /// Billboard size relative to the canvas (1: the data fits).
    #[arg(long, default_value_t = 1.0)]
    pub zoom: f64,
    /// While the view moves, sample images above 512² pixels at 1/N of
    /// their side, magnified in the page (1: full size always). The image
    /// at rest is full size.
    #[arg(long, default_value_t = ndfi::live::session::PREVIEW, value_name = "N",
          value_parser = clap::value_parser!(u32).range(1..=8))]
    pub preview: u32,
    /// Start with ambient occlusion (the fast method) in the live NDF.
    #[arg(long)]
    pub ao: bool,
    #[command(flatten)]
    pub input_opts: InputArgs,
    #[command(flatten)]
    pub shading: ShadingArgs,
}

pub fn run(args: Args) -> Result<()> {
    if !(MIN_ZOOM..=MAX_ZOOM).contains(&args.zoom) {
        anyhow::bail!("--zoom {} is outside {MIN_ZOOM}…{MAX_ZOOM}", args.zoom);
    }
    let shade = args.shading.spec();
    // An environment that cannot be used is an error now, not in a tab.
    shade.env_light(ndfi::image::read_image).context("--env")?;
    let start = ViewState {
        view: args.view,
        zoom: args.zoom,
        shade,
        ao: args.ao,
        ..ViewState::default()
    };
    let imposter = args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("ndf"));
    let t0 = Instant::now();
    let lib = if imposter {
        let imp = Imposter::open(&args.input)
            .with_context(|| format!("cannot open imposter {}", args.input.display()))?;
        Library::imposter(imp, start)
    } else {
        let params = LiveParams {
            bins: args.bins,
            spp: args.spp,
            mapping: args.mapping,
        };
        let data = DataSource {
            path: args.input.clone(),
            input: args.input_opts.spec(),
        };
        Library::particles(data, params, start)
            .map_err(anyhow::Error::msg)?
            .with_preview(args.preview)
    };
    if let Some(n) = lib.particle_count() {
        eprintln!(
            "read {n} particles from {} and built the scene in {:.2} s",
            args.input.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    let config = Config {
        host: args.host.clone(),
        port: args.port,
        token: args.token.clone(),
        limits: Limits {
            sessions: args.max_viewers.max(1),
            ..Limits::default()
        },
    };
    let server = Server::bind(&config, Arc::new(lib))?;
    let url = server.url()?;
    let port = server.local_addr()?.port();
    // The URL first, alone on stdout, for scripts; the advice on stderr.
    println!("{url}");
    std::io::stdout().flush()?;
    eprintln!("ndfi serve: open {url}");
    eprintln!(
        "  from another machine: ssh -L {port}:localhost:{port} {}  then open the URL there",
        hostname()
    );
    if args.host != "127.0.0.1" && args.host != "localhost" && args.host != "::1" {
        eprintln!(
            "  note: bound to {}, reachable from other machines (the token still guards it)",
            args.host
        );
    }
    eprintln!("  Ctrl-C stops the server.");
    server.run()
}

/// This machine's name for the tunnelling hint.
fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "HOST".into())
}
