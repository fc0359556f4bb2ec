//! One remote viewer of the live view: a browser tab of `ndfi serve` or a
//! notebook widget (docs/design.md §9). The front end (`web/view.js`)
//! sends JSON messages that change the camera, the light, the shading or
//! the colouring; [`Session::step`] does the next piece of work and hands
//! back the frame to send, as a compressed image with a JSON header.
//!
//! The session knows nothing of sockets: `ndfi serve` and the Python widget
//! carry its messages, each in its own way. Every value of a message is
//! checked before any is applied, so a malformed message changes nothing;
//! no message names a file (an environment is a built-in name or the one
//! the command line gave).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::{json, Map, Value};

use crate::color::{legend, Colormap, Legend};
use crate::math::Image;
use crate::ndf::{Imposter, LiveParams};
use crate::particles::BoundingSphere;
use crate::raycast::Scene;
use crate::spec::{Env, InputSpec, Options, ShadeSpec};

use super::particles::Particles;
use super::shading::{imposter_frame, output_res, to_rgba8, EnvCache};
use super::state::{DataSource, ViewState};
use super::{camera, max_side, window, Work};

/// The page's front end, shared by `ndfi serve` and the notebook widget
/// (an ES module with anywidget's `render({model, el})`).
pub const VIEW_JS: &str = include_str!("web/view.js");
/// The page `ndfi serve` answers at `/`; it imports [`VIEW_JS`].
pub const PAGE_HTML: &str = include_str!("web/index.html");

/// Largest canvas side a message may ask for, in device pixels.
pub const MAX_CANVAS: u32 = 8192;
/// Zoom range, as the desktop viewer's.
pub const MIN_ZOOM: f64 = 1.0 / 64.0;
pub const MAX_ZOOM: f64 = 16.0;
/// Largest live NDF side: beyond it the front end magnifies the image.
pub const MAX_RES: u32 = 4096;
/// Other frames of a trajectory kept loaded for the sessions that view them.
const FRAME_CACHE: usize = 2;
/// Images of more pixels than this are sampled at `1/preview` of their
/// side while the view moves (the resting image is always full size).
pub const PREVIEW_MIN_PIXELS: u64 = 1 << 18;
/// The default `preview` factor.
pub const PREVIEW: u32 = 2;
/// How long after the last input a previewed view counts as at rest: a
/// full-size round (tens of ms at 1280×720) started in a pause of a drag
/// would hold up the next move.
pub const REST_DELAY: Duration = Duration::from_millis(120);
/// JPEG quality of the frames sent while the view moves.
pub const MOVING_QUALITY: u8 = 85;

/// The shading options a message may set (`--light` comes as `light`, the
/// light the mouse moves).
fn shade_option(name: &str) -> bool {
    name != "--light" && ShadeSpec::OPTIONS.iter().any(|o| o.name == name)
}

/// The input options a message may set: the colouring and the frame.
const INPUT_OPTIONS: [&str; 4] = ["--color-by", "--colormap", "--range", "--frame"];

/// What a session shows: particles (their live NDF) or a baked imposter.
enum Source {
    /// Boxed: a session's own live view is large beside an imposter's `Arc`.
    Particles(Box<Particles>),
    Imposter(Arc<Imposter>),
}

impl Source {
    fn share(&self) -> Source {
        match self {
            Source::Particles(p) => Source::Particles(Box::new(p.share())),
            Source::Imposter(i) => Source::Imposter(i.clone()),
        }
    }
}

/// The data every session of one server (or one widget) views: opened
/// once, shared; other frames of a trajectory are loaded on demand.
pub struct Library {
    first: Source,
    /// Where every new session starts (the command line's view, zoom and
    /// shading).
    start: ViewState,
    /// The environment file the command line named, if any: the only file
    /// a message may choose.
    env_file: Option<PathBuf>,
    /// Other frames loaded, most recent last.
    frames: Mutex<Vec<Particles>>,
    /// Moving frames of large images are sampled at `1/preview` of the
    /// side (1: always full size).
    preview: u32,
}

impl Library {
    /// Particle data, read by `data` (uncoloured, then coloured per its
    /// colour options), viewed with the live NDF of `params`.
    pub fn particles(
        data: DataSource,
        params: LiveParams,
        start: ViewState,
    ) -> Result<Library, String> {
        let p = load(&data, params)?;
        Ok(Library::new(Source::Particles(Box::new(p)), start))
    }

    /// Particles already in memory (the notebook's `ndfi.show(particles)`);
    /// `data` says how they were read, for the printed command.
    pub fn from_set(
        set: crate::particles::ParticleSet,
        data: DataSource,
        params: LiveParams,
        start: ViewState,
    ) -> Result<Library, String> {
        let scene = Scene::new(&set);
        let p = Particles::new(set, data, scene, true, params)?;
        Ok(Library::new(Source::Particles(Box::new(p)), start))
    }

    /// A baked imposter, shaded as `ndfi shade` shades it.
    pub fn imposter(imp: Imposter, start: ViewState) -> Library {
        Library::new(Source::Imposter(Arc::new(imp)), start)
    }

    fn new(first: Source, mut start: ViewState) -> Library {
        if start.shade.lights.is_empty() {
            start.shade.lights.push(super::state::DEFAULT_LIGHT);
        }
        let env_file = match &start.shade.env {
            Env::File(p) => Some(p.clone()),
            _ => None,
        };
        Library {
            first,
            start,
            env_file,
            frames: Mutex::new(Vec::new()),
            preview: PREVIEW,
        }
    }

    /// Samples moving frames of large images at `1/factor` of the side
    /// (1: always full size); the resting image is full size whatever it is.
    pub fn with_preview(mut self, factor: u32) -> Library {
        self.preview = factor.clamp(1, 8);
        self
    }

    /// How many particles the first frame holds (none for an imposter).
    pub fn particle_count(&self) -> Option<usize> {
        match &self.first {
            Source::Particles(p) => Some(p.set.len()),
            Source::Imposter(_) => None,
        }
    }

    /// Frame `k` of the particle file, framed by its own bounding sphere
    /// as `ndfi render --frame k` frames it; loaded once, then shared.
    fn frame(&self, k: usize) -> Result<Particles, String> {
        let Source::Particles(first) = &self.first else {
            return Err("an imposter has no frames".into());
        };
        if first.data.input.frame.unwrap_or(0) == k {
            return Ok(first.share());
        }
        let mut cache = self.frames.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(p) = cache.iter().find(|p| p.data.input.frame == Some(k)) {
            return Ok(p.share());
        }
        let mut data = first.data.clone();
        data.input.frame = Some(k);
        let p = load(&data, *first.live.params())?;
        if cache.len() == FRAME_CACHE {
            cache.remove(0);
        }
        let shared = p.share();
        cache.push(p);
        Ok(shared)
    }
}

/// Reads `data` and builds its scene, framed by its own bounding sphere.
fn load(data: &DataSource, params: LiveParams) -> Result<Particles, String> {
    let set = super::particles::read(data)?;
    let scene = Scene::new(&set);
    Particles::new(set, data.clone(), scene, true, params)
}

/// What the last frame showed: a frame is sent when this changes, or when
/// the image came to rest and the last one sent was lossy.
#[derive(Clone, Debug, PartialEq)]
struct Shown {
    state: ViewState,
    canvas: [u32; 2],
    legend: bool,
    /// The live NDF's content version, or the imposter's shaded side.
    content: u64,
    settled: bool,
    lossless: bool,
}

impl Shown {
    /// Whether a frame of `content` would repeat this one: the same
    /// inputs, and no lossless frame owed (one is, once the image rests).
    fn repeats(
        &self,
        state: &ViewState,
        canvas: [u32; 2],
        legend: bool,
        content: u64,
        settled: bool,
        moving: bool,
    ) -> bool {
        self.state == *state
            && self.canvas == canvas
            && self.legend == legend
            && self.content == content
            && self.settled == settled
            && (self.lossless || !settled || moving)
    }
}

/// A frame to send: its header and the encoded image.
pub struct Frame {
    pub header: Value,
    /// PNG (lossless, at rest) or JPEG (while moving).
    pub image: Vec<u8>,
}

impl Frame {
    /// The frame as one binary message: the header's length (u32, little
    /// endian), the header as JSON, then the image.
    pub fn to_message(&self) -> Vec<u8> {
        let head = self.header.to_string();
        let mut out = Vec::with_capacity(4 + head.len() + self.image.len());
        out.extend_from_slice(&(head.len() as u32).to_le_bytes());
        out.extend_from_slice(head.as_bytes());
        out.extend_from_slice(&self.image);
        out
    }
}

/// One viewer's camera, shading and colouring over a shared [`Library`].
pub struct Session {
    lib: Arc<Library>,
    source: Source,
    state: ViewState,
    /// The viewer's canvas in device pixels.
    canvas: [u32; 2],
    legend: bool,
    env: EnvCache,
    seq: u64,
    shown: Option<Shown>,
    /// Input arrived since the last frame: the view is moving.
    moving: bool,
    /// Output path the printed command writes.
    out: PathBuf,
    /// The image of the last frame sent (linear, exposed, legend drawn).
    last: Option<Image>,
    /// The last step failed (see [`Session::step`]).
    stalled: bool,
    /// The viewer has said its canvas size: nothing is rendered before.
    sized: bool,
    /// When the last message was applied.
    last_input: Option<Instant>,
}

impl Session {
    /// A new viewer of `lib`, at the command line's view and shading.
    pub fn new(lib: Arc<Library>) -> Session {
        let state = lib.start.clone();
        Session {
            source: lib.first.share(),
            lib,
            state,
            canvas: [640, 480],
            legend: true,
            env: EnvCache::default(),
            seq: 0,
            shown: None,
            moving: true,
            out: PathBuf::from("view.png"),
            last: None,
            stalled: false,
            sized: false,
            last_input: None,
        }
    }

    pub fn state(&self) -> &ViewState {
        &self.state
    }

    /// The first message to a new viewer: what the data is, the values
    /// each panel option may take, and the state.
    pub fn hello(&self) -> Value {
        let mut choices = Map::new();
        let names = |v: Vec<String>| Value::from(v);
        choices.insert(
            "--brdf".into(),
            names(
                crate::spec::BrdfKind::ALL
                    .iter()
                    .map(|b| b.name().to_string())
                    .collect(),
            ),
        );
        let mut envs: Vec<String> = Env::BUILT_IN.iter().map(Env::arg).collect();
        envs.extend(self.lib.env_file.as_ref().map(|p| p.display().to_string()));
        choices.insert("--env".into(), names(envs));
        choices.insert(
            "--colormap".into(),
            names(Colormap::ALL.iter().map(|c| c.name().to_string()).collect()),
        );
        let (kind, path, particles) = match &self.source {
            Source::Particles(p) => {
                choices.insert(
                    "--color-by".into(),
                    names(
                        p.color_choices()
                            .iter()
                            .map(|c| c.name().to_string())
                            .collect(),
                    ),
                );
                ("live", p.data.path.clone(), Some(p.set.len()))
            }
            Source::Imposter(i) => ("imposter", i.path().to_path_buf(), None),
        };
        json!({
            "type": "hello",
            "kind": kind,
            "path": path.display().to_string(),
            "particles": particles,
            "choices": choices,
            "state": self.state_json(),
        })
    }

    /// The state as the front end and the widget's traits hold it.
    pub fn state_json(&self) -> Value {
        let s = &self.state;
        let light = s.shade.lights.first().map(|l| [l.az, l.el]);
        let mut options = Map::new();
        let words = s.shade.to_args();
        let mut i = 0;
        while i < words.len() {
            let name = &words[i];
            let takes = ShadeSpec::OPTIONS
                .iter()
                .find(|o| o.name == name)
                .is_some_and(|o| o.takes != crate::spec::Takes::Flag);
            if takes && i + 1 < words.len() {
                if name != "--light" {
                    options.insert(name.clone(), words[i + 1].clone().into());
                }
                i += 2;
            } else {
                options.insert(name.clone(), "true".into());
                i += 1;
            }
        }
        if let Source::Particles(p) = &self.source {
            let c = &p.data.input.color;
            options.insert("--color-by".into(), c.by.name().into());
            options.insert("--colormap".into(), c.map.name().into());
            let range = c.range.map(|(lo, hi)| format!("{lo},{hi}"));
            options.insert("--range".into(), range.unwrap_or_default().into());
            options.insert(
                "--frame".into(),
                p.data.input.frame.unwrap_or(0).to_string().into(),
            );
        }
        json!({
            "view": [s.view.az, s.view.el],
            "zoom": s.zoom,
            "light": light,
            "canvas": self.canvas,
            "legend": self.legend,
            "ao": s.ao,
            "options": options,
        })
    }

    /// Applies one message (a JSON object; see docs/design.md §9 for its
    /// keys). Every value is checked first: on error nothing changes.
    pub fn apply(&mut self, msg: &Value) -> Result<(), String> {
        let obj = msg.as_object().ok_or("a message is a JSON object")?;
        let mut state = self.state.clone();
        let mut canvas = self.canvas;
        let mut legend = self.legend;
        let mut input: Option<InputSpec> = None;
        for (key, v) in obj {
            match key.as_str() {
                // The transport's own keys.
                "type" | "ack" => {}
                "canvas" => {
                    let [w, h] = pair(v, key)?;
                    let side = |x: f64| {
                        (x.fract() == 0.0 && (1.0..=MAX_CANVAS as f64).contains(&x))
                            .then_some(x as u32)
                            .ok_or(format!("canvas sides are whole numbers in 1…{MAX_CANVAS}"))
                    };
                    canvas = [side(w)?, side(h)?];
                }
                "view" => {
                    let [az, el] = pair(v, key)?;
                    // Wrapped and clamped as an orbit is.
                    state.view = crate::spec::AzEl { az, el };
                    state.orbit(0.0, 0.0);
                }
                "zoom" => {
                    let z = number(v, key)?;
                    if !(MIN_ZOOM..=MAX_ZOOM).contains(&z) {
                        return Err(format!("zoom {z} is outside {MIN_ZOOM}…{MAX_ZOOM}"));
                    }
                    state.zoom = z;
                }
                "light" => {
                    let [az, el] = pair(v, key)?;
                    let l = state.light_mut();
                    (l.az, l.el) = (az, el);
                    state.move_light(0.0, 0.0);
                }
                "legend" => legend = v.as_bool().ok_or("legend is true or false")?,
                "ao" => {
                    state.ao = v.as_bool().ok_or("ao is true or false")?;
                    if state.ao && matches!(self.source, Source::Imposter(_)) {
                        return Err(
                            "ambient occlusion of an imposter is baked: `ndfi bake --ao`".into(),
                        );
                    }
                }
                "options" => {
                    let opts = v
                        .as_object()
                        .ok_or("options is an object of option: value")?;
                    for (name, value) in opts {
                        let value = value
                            .as_str()
                            .ok_or(format!("the value of {name} is a string"))?;
                        self.set_option(&mut state, &mut input, name, value)?;
                    }
                }
                other => return Err(format!("unknown key {other:?}")),
            }
        }
        // Fallible loads last, so that a failure leaves everything as it was.
        if let (Source::Particles(p), Some(input)) = (&mut self.source, &input) {
            if input.frame != p.data.input.frame {
                let mut next = self.lib.frame(input.frame.unwrap_or(0))?;
                if next.data.input.color != input.color {
                    next.recolor(input.color.clone())?;
                }
                **p = next;
            } else if p.data.input.color != input.color {
                // On error the colouring stays as it was.
                p.recolor(input.color.clone())?;
            }
        }
        if let Source::Particles(p) = &mut self.source {
            p.live.set_occlusion(state.ao);
        }
        self.state = state;
        self.sized |= obj.contains_key("canvas");
        self.canvas = canvas;
        self.legend = legend;
        self.moving = true;
        self.stalled = false;
        self.last_input = Some(Instant::now());
        Ok(())
    }

    /// One `--option value` of a message: a shading option, or a colouring
    /// or frame option of particle data.
    fn set_option(
        &self,
        state: &mut ViewState,
        input: &mut Option<InputSpec>,
        name: &str,
        value: &str,
    ) -> Result<(), String> {
        if name == "--normalized" {
            state.shade.normalized = match value {
                "true" => true,
                "false" => false,
                _ => return Err("--normalized is \"true\" or \"false\"".into()),
            };
            return Ok(());
        }
        if shade_option(name) {
            let mut shade = state.shade.clone();
            shade.set(name, value).map_err(|e| e.to_string())?;
            if let Env::File(p) = &shade.env {
                if self.lib.env_file.as_ref() != Some(p) {
                    return Err(format!(
                        "--env: only none, cube, white or the file the server was started with ({})",
                        self.lib
                            .env_file
                            .as_ref()
                            .map_or("none given".into(), |p| p.display().to_string())
                    ));
                }
            }
            state.shade = shade;
            return Ok(());
        }
        if INPUT_OPTIONS.contains(&name) {
            let Source::Particles(p) = &self.source else {
                return Err(format!("{name}: an imposter's colours and frame are baked"));
            };
            let spec = input.get_or_insert_with(|| p.data.input.clone());
            if name == "--range" && value.is_empty() {
                spec.color.range = None;
            } else {
                spec.set(name, value).map_err(|e| e.to_string())?;
            }
            return Ok(());
        }
        Err(format!("{name} is not an option a viewer may set"))
    }

    /// The billboard's side on the canvas, in device pixels: the framed
    /// square fits the shorter side at zoom 1.
    fn bill(&self) -> f64 {
        self.state.zoom * self.canvas[0].min(self.canvas[1]) as f64
    }

    /// The side an imposter is shaded at.
    fn imposter_res(&self, imp: &Imposter) -> u32 {
        output_res(self.bill(), imp.info().params.res, MAX_RES)
    }

    /// The live window of the canvas at the state's zoom.
    fn window(&self) -> super::Window {
        let [w, h] = self.canvas;
        let bill = self.bill();
        let max_res = match &self.source {
            Source::Particles(p) => max_side(
                MAX_RES,
                p.live.params(),
                p.live.is_colored(),
                p.live.is_occluded(),
            ),
            Source::Imposter(_) => MAX_RES,
        };
        window(bill, [w as f64, h as f64], max_res)
    }

    /// Whether the next [`Session::step`] may have work: input arrived, or
    /// the image is not final yet (never before the viewer's first
    /// `canvas`: the front end sends it first).
    pub fn busy(&self) -> bool {
        self.sized
            && !self.stalled
            && (self.moving
                || self
                    .shown
                    .as_ref()
                    .is_none_or(|s| !(s.settled && s.lossless)))
    }

    /// Whether this image's moving frames are previews (a smaller sample).
    fn previews(&self, full: &super::Window) -> bool {
        matches!(self.source, Source::Particles(_))
            && self.lib.preview > 1
            && full.width as u64 * full.height as u64 > PREVIEW_MIN_PIXELS
    }

    /// How long to wait before the next [`Session::step`] has work: the rest
    /// of [`REST_DELAY`] after the last input, when the view was previewed
    /// and no input came since its last frame. A transport waits for input
    /// that long rather than stepping.
    pub fn wait(&self) -> Option<Duration> {
        if !self.busy() || self.moving || !self.previews(&self.window()) {
            return None;
        }
        let since = self.last_input?.elapsed();
        REST_DELAY.checked_sub(since).filter(|d| !d.is_zero())
    }

    /// Samples and shades what the state needs now and returns the frame
    /// to send, or `None` when the last frame sent is still the image.
    /// While input keeps arriving, frames are JPEG; once the image is final
    /// it is sent once more, losslessly, as `ndfi render` writes it.
    pub fn step(&mut self) -> Result<Option<Frame>, String> {
        let r = self.step_once();
        // A state that cannot be shaded waits for the next message.
        self.stalled = r.is_err();
        r
    }

    fn step_once(&mut self) -> Result<Option<Frame>, String> {
        if !self.sized || self.wait().is_some() {
            return Ok(None);
        }
        let moving = std::mem::take(&mut self.moving);
        let t0 = Instant::now();
        let lighting = self.env.lighting(&self.state)?;
        let (full, bill) = (self.window(), self.bill());
        let win = match self.lib.preview {
            f if moving && self.previews(&full) => super::Window {
                width: (full.width / f).max(1),
                height: (full.height / f).max(1),
                ..full
            },
            _ => full,
        };
        let res = match &self.source {
            Source::Imposter(imp) => self.imposter_res(imp),
            Source::Particles(_) => 0,
        };
        let (mut img, content, settled, work, sample_ms, display) = match &mut self.source {
            Source::Particles(p) => {
                let cam = camera(p.live.scene().frame(), self.state.view, &win);
                let work = p.live.update(&cam);
                let settled = p.live.settled(&cam);
                let content = p.live.version();
                if self.shown.as_ref().is_some_and(|s| {
                    s.repeats(
                        &self.state,
                        self.canvas,
                        self.legend,
                        content,
                        settled,
                        moving,
                    )
                }) {
                    return Ok(None);
                }
                let glyph = self.state.shade.glyph();
                let mut img = Image::new(cam.width(), cam.height(), [0.0; 4]);
                p.live.shade_into(&cam, &mut img, glyph.brdf(), &lighting);
                self.state.shade.expose(&mut img);
                (img, content, settled, work, p.live.sample_ms, win.display)
            }
            Source::Imposter(imp) => {
                if self.shown.as_ref().is_some_and(|s| {
                    s.repeats(
                        &self.state,
                        self.canvas,
                        self.legend,
                        res as u64,
                        true,
                        moving,
                    )
                }) {
                    return Ok(None);
                }
                let img = imposter_frame(imp, &self.state, &lighting, res);
                (img, res as u64, true, Work::None, 0.0, [bill, bill])
            }
        };
        if let Some(l) = self.legend_shown() {
            legend::draw(&mut img, l);
        }
        let shade_ms = t0.elapsed().as_secs_f64() * 1e3 - sample_ms;
        let lossless = settled && !moving;
        let t1 = Instant::now();
        let image = encode(&img, lossless)?;
        let encode_ms = t1.elapsed().as_secs_f64() * 1e3;
        self.seq += 1;
        self.shown = Some(Shown {
            state: self.state.clone(),
            canvas: self.canvas,
            legend: self.legend,
            content,
            settled,
            lossless,
        });
        let (width, height) = (img.width, img.height);
        self.last = Some(img);
        let header = json!({
            "type": "frame",
            "seq": self.seq,
            "width": width,
            "height": height,
            "display": display,
            "format": if lossless { "png" } else { "jpeg" },
            "settled": settled,
            "work": work.name(),
            "sample_ms": sample_ms,
            "shade_ms": shade_ms.max(0.0),
            "encode_ms": encode_ms,
            "bytes": image.len(),
            "command": self.command(),
            "state": self.state_json(),
        });
        Ok(Some(Frame { header, image }))
    }

    fn legend_shown(&self) -> Option<&Legend> {
        match &self.source {
            Source::Particles(p) if self.legend => p.legend(),
            _ => None,
        }
    }

    /// Where the command of every frame's header writes its image.
    pub fn set_output(&mut self, out: &Path) {
        self.out = out.to_path_buf();
    }

    /// The `ndfi render --method ndf` (live NDF) or `ndfi shade`
    /// (imposter) line that writes the image at rest to the output path,
    /// as the desktop viewer's "Print command" gives it.
    pub fn command(&self) -> String {
        self.command_to(&self.out)
    }

    /// [`Session::command`] writing to `out`.
    pub fn command_to(&self, out: &Path) -> String {
        let cmd = match &self.source {
            Source::Particles(p) => {
                let win = self.window();
                let cam = camera(p.live.scene().frame(), self.state.view, &win);
                self.state
                    .render_command(&p.data, out, &cam, p.live.params())
            }
            Source::Imposter(imp) => {
                self.state
                    .shade_command(imp.path(), out, self.imposter_res(imp))
            }
        };
        match self.legend_shown() {
            Some(_) => cmd + " --legend",
            None => cmd,
        }
    }

    /// The image at rest, converged (what [`Session::command`] writes), as
    /// linear RGBA with exposure and legend applied: sampled to the end now.
    pub fn resting_image(&mut self) -> Result<&Image, String> {
        self.sized = true;
        // At rest now: no waiting for a pause to end.
        self.last_input = None;
        let mut stepped = false;
        while self.step()?.is_some() || self.busy() {
            stepped = true;
        }
        // The frames stepped here went nowhere: the viewer is owed the
        // resting one (the next step sends it again).
        if stepped {
            self.resend();
        }
        Ok(self
            .last
            .as_ref()
            .expect("a settled session has sent a frame"))
    }

    /// Makes the next [`Session::step`] send the image again, as it is (a
    /// viewer that joined late, or reloaded).
    pub fn resend(&mut self) {
        self.shown = None;
    }

    /// The frame of the data's bounding sphere (for tests and the bench).
    pub fn frame_sphere(&self) -> Option<BoundingSphere> {
        match &self.source {
            Source::Particles(p) => Some(p.live.scene().frame()),
            Source::Imposter(i) => Some(i.info().frame),
        }
    }
}

/// `[a, b]` of two finite numbers.
fn pair(v: &Value, key: &str) -> Result<[f64; 2], String> {
    match v.as_array().map(|a| a.as_slice()) {
        Some([a, b]) => Ok([number(a, key)?, number(b, key)?]),
        _ => Err(format!("{key} is [a, b]")),
    }
}

fn number(v: &Value, key: &str) -> Result<f64, String> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or(format!("{key} takes finite numbers"))
}

/// The image as sRGB bytes (as `ndfi::image::write_image` quantises them):
/// PNG, fast deflate, when `lossless`; else JPEG.
pub fn encode(img: &Image, lossless: bool) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let rgba = to_rgba8(img);
    let mut out = Vec::new();
    if lossless {
        image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Adaptive,
        )
        .write_image(
            &rgba,
            img.width,
            img.height,
            image::ExtendedColorType::Rgba8,
        )
        .map_err(|e| e.to_string())?;
    } else {
        let (w, h) = (img.width as u16, img.height as u16);
        jpeg_encoder::Encoder::new(&mut out, MOVING_QUALITY)
            .encode(&rgba, w, h, jpeg_encoder::ColorType::Rgba)
            .map_err(|e| e.to_string())?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::synth::SynthKind;

    fn session() -> Session {
        let set = SynthKind::parse("slab", 3000).unwrap().generate(1);
        let params = LiveParams {
            bins: 4,
            spp: 2,
            ..LiveParams::default()
        };
        let data = DataSource {
            path: "slab.mmpld".into(),
            ..DataSource::default()
        };
        let lib = Library::from_set(set, data, params, ViewState::default()).unwrap();
        Session::new(Arc::new(lib))
    }

    #[test]
    fn a_message_with_one_bad_value_changes_nothing() {
        let mut s = session();
        let before = (s.state().clone(), s.state_json());
        for bad in [
            json!({"view": [10, 20], "zoom": 0.0}),
            json!({"view": [10, 20], "options": {"--exposure": "x"}}),
            json!({"canvas": [64, 64], "options": {"--env": "/etc/passwd"}}),
            json!({"options": {"--brdf": "phong", "--light": "1,2"}}),
            json!({"options": {"--radius": "1"}}),
            json!({"legend": "yes"}),
            json!([1]),
        ] {
            assert!(s.apply(&bad).is_err(), "{bad}");
            assert_eq!((s.state().clone(), s.state_json()), before, "{bad}");
        }
        assert!(!s.busy(), "nothing is rendered before the canvas");
        assert!(s.step().unwrap().is_none());
    }

    #[test]
    fn frames_move_as_jpeg_and_rest_once_as_png() {
        let mut s = session();
        s.apply(&json!({"canvas": [40, 30], "view": [-200.0, 95.0], "light": [10.0, 5.0]}))
            .unwrap();
        // Wrapped and clamped as an orbit and a light move are.
        assert_eq!(s.state().view.az, 160.0);
        assert_eq!(s.state().view.el, super::super::state::MAX_VIEW_EL);
        let mut formats = Vec::new();
        while let Some(f) = s.step().unwrap() {
            formats.push(f.header["format"].as_str().unwrap().to_string());
            assert_eq!(f.header["seq"], formats.len());
            assert_eq!(
                f.to_message().len(),
                4 + f.header.to_string().len() + f.image.len()
            );
        }
        assert_eq!(formats.last().map(String::as_str), Some("png"));
        assert!(formats[..formats.len() - 1].iter().all(|f| f == "jpeg"));
        assert!(!s.busy());
        // A relight re-shades: one moving frame, then the resting one.
        s.apply(&json!({"options": {"--exposure": "1"}})).unwrap();
        let a = s.step().unwrap().unwrap();
        assert_eq!(
            (a.header["work"].as_str(), a.header["format"].as_str()),
            (Some("reshade"), Some("jpeg"))
        );
        let b = s.step().unwrap().unwrap();
        assert_eq!(b.header["format"], "png");
        assert!(s.step().unwrap().is_none());
        assert!(s.command().contains("--exposure 1"));
    }

    #[test]
    fn another_frame_is_read_once_and_shared_and_a_missing_one_changes_nothing() {
        let mut text = String::new();
        for (t, dx) in [(0, 0.0), (10, 5.0)] {
            text += &format!(
                "ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n\
                 0 9\n0 9\n0 9\nITEM: ATOMS id type x y z\n"
            );
            for i in 0..3 {
                text += &format!("{} 1 {} {i} 0\n", i + 1, i as f64 + dx);
            }
        }
        let path = std::env::temp_dir().join(format!("ndfi-session-{}.dump", std::process::id()));
        std::fs::write(&path, text).unwrap();
        let data = DataSource {
            path: path.clone(),
            ..DataSource::default()
        };
        let lib = Arc::new(
            Library::particles(data, LiveParams::default(), ViewState::default()).unwrap(),
        );
        let (mut a, mut b) = (Session::new(lib.clone()), Session::new(lib.clone()));
        a.apply(&json!({"canvas": [16, 16], "options": {"--frame": "1"}}))
            .unwrap();
        assert!(a.command().contains("--frame 1"), "{}", a.command());
        assert_eq!(a.state_json()["options"]["--frame"], "1");
        assert!(
            !b.command().contains("--frame"),
            "another viewer stays on its frame"
        );
        b.apply(&json!({"options": {"--frame": "1"}})).unwrap();
        assert_eq!(lib.frames.lock().unwrap().len(), 1, "frame 1 is read once");
        let before = a.state_json();
        let e = a
            .apply(&json!({"zoom": 2.0, "options": {"--frame": "7"}}))
            .unwrap_err();
        assert!(e.contains("7") || e.contains("frame"), "{e}");
        assert_eq!(a.state_json(), before);
        std::fs::remove_file(&path).ok();
    }

    #[test]
    fn a_large_image_moves_at_half_its_side_and_rests_full() {
        let mut s = session();
        s.apply(&json!({"canvas": [1200, 800]})).unwrap();
        let first = s.step().unwrap().unwrap();
        let mut sizes = vec![(
            first.header["width"].as_u64().unwrap(),
            first.header["format"].as_str().unwrap().to_string(),
        )];
        // Just after the input (set so, whatever this machine's speed):
        // no full-size round yet, for at most the rest delay.
        s.last_input = Some(Instant::now());
        let d = s.wait().expect("a pause after the input");
        assert!(d <= REST_DELAY);
        assert!(s.step().unwrap().is_none() && s.busy());
        while s.busy() {
            if let Some(d) = s.wait() {
                std::thread::sleep(d);
                continue;
            }
            let Some(f) = s.step().unwrap() else { continue };
            let h = &f.header;
            sizes.push((
                h["width"].as_u64().unwrap(),
                h["format"].as_str().unwrap().to_string(),
            ));
            assert_eq!(h["display"], json!([800.0, 800.0]));
        }
        assert_eq!(
            sizes[0],
            (400, "jpeg".into()),
            "the moving frame is a preview"
        );
        assert_eq!(
            sizes.last().unwrap(),
            &(800, "png".into()),
            "the resting one is full size"
        );
        // The command is the full image's, whatever was sent while moving.
        assert!(s.command().contains("--res 800 "), "{}", s.command());
    }
}
