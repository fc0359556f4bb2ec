//! The eframe application: panel, image area, inspector, scripted steps and
//! the screenshot. All sampling and shading is CPU work from
//! [`crate::live`] and [`crate::frame`]; the GPU only draws the resulting
//! texture.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui::{self, Color32, ColorImage, Pos2, Rect, Sense, TextureHandle, TextureOptions};
use ndfi::color::{legend, Legend};
use ndfi::math::Image;
use ndfi::ndf::view_camera;
use ndfi::raycast::Camera;

use crate::frame::{self, EnvCache, Inspected};
use crate::live::{self, Work};
use crate::script::{Show, Step, MAX_ZOOM, MIN_ZOOM};

use crate::state::ViewState;

/// How the run is driven, from the command line.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Scripted steps, one per frame from the first.
    pub script: Vec<Step>,
    /// Write the NDF image here once the script is done, at least
    /// `after_frames` frames were drawn and the image is final (the live
    /// NDF converged), print the state line, then exit.
    pub screenshot: Option<PathBuf>,
    pub after_frames: u64,
    /// Keep the window open this long after the screenshot (for an outside
    /// screen capture), then exit.
    pub linger: Duration,
    /// Print each re-rendered frame's times to stderr, a summary at exit.
    pub frame_times: bool,
    /// Largest shaded image side; beyond it the texture is magnified.
    pub max_res: u32,
    pub show: Option<Show>,
    /// With an imposter and its particles: show the live NDF, refined,
    /// while the camera rests (the panel's "live refine when resting").
    pub live_refine: bool,
}

mod clock;
mod panel;

use clock::FrameClock;

pub use ndfi::live::particles::{Loaded, Particles};
use panel::paint_legend;

/// Which NDF image a frame shows, and what decides it.
#[derive(Clone, Debug, PartialEq)]
enum Source {
    /// The baked imposter shaded at `res²`.
    Baked { res: u32 },
    /// The live NDF of `cam` (its content at `version`).
    Live { cam: Camera, version: u64 },
}

/// The images of one frame and the inputs that made them.
struct Shown {
    /// State, image source, comparison mode, and the live-refine toggle.
    key: (ViewState, Source, Show, bool),
    /// What decided the direct image (it does not change as the NDF refines).
    direct_key: Option<(ViewState, Camera)>,
    /// The NDF image (baked or live), exposure applied.
    main: Image,
    direct: Option<Image>,
    tex: TextureHandle,
    direct_tex: Option<TextureHandle>,
    /// Size on screen in physical pixels (of the direct image too: it is
    /// rendered with the NDF image's camera).
    display: [f64; 2],
    /// The image is final: no refinement will change it.
    settled: bool,
}

pub struct ViewerApp {
    source: Result<Loaded, String>,
    state: ViewState,
    show: Show,
    opts: RunOptions,
    live_refine: bool,
    script: VecDeque<Step>,
    frame_no: u64,
    env: EnvCache,
    shown: Option<Shown>,
    /// The live camera of the last frame (rest detection for the imposter
    /// path's live refinement).
    last_cam: Option<Camera>,
    inspected: Option<(Inspected, TextureHandle, TextureHandle)>,
    clock: FrameClock,
    message: String,
    frame_note_shown: bool,
    screenshot_done: Option<Instant>,
    exit_code: Arc<AtomicI32>,
    /// Draw the legend of the colours shown (on screen, into screenshots,
    /// and `--legend` in the printed line).
    show_legend: bool,
    /// The legend the imposter's bake recorded, if any.
    baked_legend: Option<Legend>,
}

impl ViewerApp {
    pub fn new(
        source: Result<Loaded, String>,
        state: ViewState,
        opts: RunOptions,
        exit_code: Arc<AtomicI32>,
    ) -> Self {
        let has_direct = matches!(&source, Ok(l) if l.particles.is_some());
        let show = match opts.show {
            Some(s) if has_direct => s,
            _ => Show::Imposter,
        };
        // A legend that does not parse is not worth refusing the file for.
        let baked_legend = match &source {
            Ok(Loaded {
                imposter: Some(imp),
                ..
            }) => {
                let p = &imp.info().params;
                p.color_legend
                    .as_deref()
                    .filter(|_| p.color)
                    .and_then(|m| Legend::from_metadata(m).ok())
            }
            _ => None,
        };
        ViewerApp {
            source,
            state,
            show,
            script: opts.script.iter().cloned().collect(),
            live_refine: opts.live_refine,
            opts,
            frame_no: 0,
            env: EnvCache::default(),
            shown: None,
            last_cam: None,
            inspected: None,
            clock: FrameClock::default(),
            message: String::new(),
            frame_note_shown: false,
            screenshot_done: None,
            exit_code,
            show_legend: true,
            baked_legend,
        }
    }

    /// The legend of the image shown, when legends are on: the live
    /// colouring's, or the one the imposter was baked with.
    fn legend_shown(&self) -> Option<&Legend> {
        let loaded = self.source.as_ref().ok()?;
        if !self.show_legend {
            return None;
        }
        match &self.shown.as_ref()?.key.1 {
            Source::Live { .. } => loaded.particles.as_ref()?.legend(),
            Source::Baked { .. } => self.baked_legend.as_ref(),
        }
    }

    /// The state line for the current image written to `out`: `ndfi
    /// render --method ndf` for the live NDF, `ndfi shade` for an imposter.
    fn command(&self, out: &Path) -> Option<String> {
        let shown = self.shown.as_ref()?;
        let loaded = self.source.as_ref().ok()?;
        let (state, source, _, _) = &shown.key;
        let cmd = match source {
            Source::Live { cam, .. } => {
                let p = loaded.particles.as_ref()?;
                state.render_command(&p.data, out, cam, p.live.params())
            }
            Source::Baked { res } => {
                state.shade_command(loaded.imposter.as_ref()?.path(), out, *res)
            }
        };
        // The screenshot holds the legend that `--legend` draws.
        Some(match self.legend_shown() {
            Some(_) => cmd + " --legend",
            None => cmd,
        })
    }

    /// Which image this frame shows, after sampling what it needs: the live
    /// NDF (a new view's first round, or the next round at rest) or the
    /// imposter; with its size on screen in physical pixels. `bill`: the
    /// billboard's side, `pane`: the pane's size, both in physical pixels.
    fn choose(&mut self, bill: f64, pane: [f64; 2]) -> Option<(Source, Work, [f64; 2])> {
        let Ok(loaded) = &mut self.source else {
            return None;
        };
        let baked = loaded.imposter.as_ref().map(|imp| {
            let level0 = imp.info().params.res;
            Source::Baked {
                res: frame::output_res(bill, level0, self.opts.max_res),
            }
        });
        let square = [bill, bill];
        let Some(p) = &mut loaded.particles else {
            return baked.map(|b| (b, Work::None, square));
        };
        // --max-res, and the NDF's memory (which only huge --bins reach).
        if p.live.is_occluded() != self.state.ao {
            p.live.set_occlusion(self.state.ao);
        }
        let live_p = &p.live;
        let max_res = live::max_side(
            self.opts.max_res,
            live_p.params(),
            live_p.is_colored(),
            live_p.is_occluded(),
        );
        let win = live::window(bill, pane, max_res);
        let cam = live::camera(p.live.scene().frame(), self.state.view, &win);
        let resting = self.last_cam == Some(cam);
        self.last_cam = Some(cam);
        let live = |p: &mut Particles| {
            let work = p.live.update(&cam);
            let src = Source::Live {
                cam,
                version: p.live.version(),
            };
            (src, work, win.display)
        };
        Some(match baked {
            None => live(p),
            // The imposter while the camera moves; the live NDF, refined, at rest.
            Some(b) if self.live_refine && resting => {
                let (src, work, display) = live(p);
                if p.live.settled(&cam) {
                    (src, work, display)
                } else {
                    (b, work, square)
                }
            }
            Some(b) => (b, Work::None, square),
        })
    }

    /// Whether the image shown can still change without input: the live
    /// NDF refining, or the imposter path waiting to refine at rest.
    fn refining(&self) -> bool {
        match &self.shown {
            Some(s) => !s.settled,
            None => true,
        }
    }

    /// Re-renders when anything that decides the images changed.
    fn update_images(
        &mut self,
        ctx: &egui::Context,
        source: Source,
        work: Work,
        display: [f64; 2],
    ) {
        let Ok(loaded) = &self.source else { return };
        let key = (self.state.clone(), source, self.show, self.live_refine);
        let sample_ms = match &loaded.particles {
            Some(p) if work != Work::None => p.live.sample_ms,
            _ => 0.0,
        };
        if self.shown.as_ref().is_some_and(|s| s.key == key) {
            if sample_ms > 0.0 {
                // Sampled beside the image shown (the next view's NDF).
                self.record(
                    work.name(),
                    sample_ms,
                    sample_ms,
                    0.0,
                    "beside the image shown",
                );
            }
            return;
        }
        let t0 = Instant::now();
        let lighting = match self.env.lighting(&self.state) {
            Ok(l) => l,
            Err(e) => {
                self.message = e;
                return;
            }
        };
        let glyph = self.state.shade.glyph();
        let old = self.shown.take();
        let refining = self.live_refine && loaded.particles.is_some();
        let (main, direct_cam, settled, kind) = match &key.1 {
            Source::Baked { res } => {
                let imp = loaded
                    .imposter
                    .as_ref()
                    .expect("a baked source has an imposter");
                let img = frame::imposter_frame(imp, &self.state, &lighting, *res);
                let cam = view_camera(imp.info().frame, self.state.omega(), *res);
                (img, cam, !refining, "baked")
            }
            Source::Live { cam, .. } => {
                let p = loaded
                    .particles
                    .as_ref()
                    .expect("a live source has particles");
                let mut img = Image::new(cam.width(), cam.height(), [0.0; 4]);
                p.live.shade_into(cam, &mut img, glyph.brdf(), &lighting);
                self.state.shade.expose(&mut img);
                let kind = match work {
                    Work::None => "reshade",
                    w => w.name(),
                };
                (img, *cam, p.live.settled(cam), kind)
            }
        };
        let direct_key = match (&loaded.particles, self.show) {
            (Some(_), Show::Direct | Show::Split) => Some((self.state.clone(), direct_cam)),
            _ => None,
        };
        let (old_tex, old_direct) = match old {
            Some(s) => (
                Some(s.tex),
                match (s.direct_key, s.direct, s.direct_tex) {
                    (Some(k), Some(d), Some(t)) => Some((k, d, t)),
                    _ => None,
                },
            ),
            None => (None, None),
        };
        // The direct image of the same state and camera is kept, texture and all.
        let (kept, direct_tex_old) = match old_direct {
            Some((k, d, t)) if direct_key.as_ref() == Some(&k) => (Some((d, t)), None),
            Some((_, _, t)) => (None, Some(t)),
            None => (None, None),
        };
        let direct = match (&loaded.particles, &direct_key, &kept) {
            (Some(p), Some(_), None) => Some(frame::direct_frame(
                &p.set,
                p.live.scene(),
                &direct_cam,
                &self.state,
                &lighting,
            )),
            _ => None,
        };
        let shade_ms = t0.elapsed().as_secs_f64() * 1e3;
        let upload = |img: &Image, old: Option<TextureHandle>, name: &str| {
            use rayon::prelude::*;
            let pixels: Vec<Color32> = img
                .pixels
                .par_iter()
                .map(|p| {
                    let [r, g, b, a] = frame::rgba8(p);
                    Color32::from_rgba_unmultiplied(r, g, b, a)
                })
                .collect();
            let ci = ColorImage::new([img.width as usize, img.height as usize], pixels);
            match old {
                Some(mut t) => {
                    t.set(ci, TextureOptions::LINEAR);
                    t
                }
                None => ctx.load_texture(name, ci, TextureOptions::LINEAR),
            }
        };
        let tex = upload(&main, old_tex, "image");
        let (direct, direct_tex) = match (kept, direct) {
            (Some((d, t)), _) => (Some(d), Some(t)),
            (None, Some(d)) => {
                let t = upload(&d, direct_tex_old, "direct");
                (Some(d), Some(t))
            }
            (None, None) => (None, None),
        };
        let total = sample_ms + t0.elapsed().as_secs_f64() * 1e3;
        let what = format!(
            "{}×{} {}{}",
            main.width,
            main.height,
            match key.1 {
                Source::Baked { .. } => "imposter",
                Source::Live { .. } => "live NDF",
            },
            if direct.is_some() { " + direct" } else { "" }
        );
        self.record(kind, total, sample_ms, shade_ms, &what);
        self.shown = Some(Shown {
            key,
            direct_key,
            main,
            direct,
            tex,
            direct_tex,
            display,
            settled,
        });
    }

    /// Notes a frame's render time for `--frame-times` (and the panel).
    fn record(
        &mut self,
        kind: &'static str,
        total: f64,
        sample_ms: f64,
        shade_ms: f64,
        what: &str,
    ) {
        self.clock.record(self.frame_no, kind, total);
        if self.opts.frame_times {
            eprintln!(
                "frame {} {kind}: render {total:.2} ms (sample {sample_ms:.2}, shade {shade_ms:.2}, encode+upload {:.2}; {what})",
                self.frame_no,
                (total - sample_ms - shade_ms).max(0.0),
            );
        }
    }

    fn save_screenshot(&mut self, path: &Path) -> Result<String, String> {
        let shown = self.shown.as_ref().ok_or("nothing rendered yet")?;
        // What `--legend` writes: the legend drawn onto the exposed image.
        let mut main = std::borrow::Cow::Borrowed(&shown.main);
        if let Some(l) = self.legend_shown() {
            legend::draw(main.to_mut(), l);
        }
        ndfi::image::write_image(path, &main, ndfi::image::BitDepth::Eight)
            .map_err(|e| e.to_string())?;
        if let Some(d) = &shown.direct {
            let dp = path.with_extension("direct.png");
            ndfi::image::write_image(&dp, d, ndfi::image::BitDepth::Eight)
                .map_err(|e| e.to_string())?;
        }
        let cmd = self.command(path).ok_or("nothing rendered yet")?;
        self.frame_note();
        println!("{cmd}");
        Ok(cmd)
    }

    /// Once: a live line for an imposter's frame that is not the data's own.
    fn frame_note(&mut self) {
        let foreign =
            matches!(&self.source, Ok(l) if l.particles.as_ref().is_some_and(|p| !p.own_frame));
        let live = matches!(&self.shown, Some(s) if matches!(s.key.1, Source::Live { .. }));
        if foreign && live && !self.frame_note_shown {
            self.frame_note_shown = true;
            eprintln!(
                "ndfi-viewer: note: the live NDF is framed by the imposter's bounding sphere, \
                 which is not the data's own; `ndfi render DATA` frames DATA by its own"
            );
        }
    }

    /// Drag to orbit, shift/ctrl-drag for the light, wheel to zoom, hover to
    /// inspect; then draws the image(s).
    fn image_area(&mut self, ui: &mut egui::Ui) {
        let area = ui.available_rect_before_wrap();
        let resp = ui.allocate_rect(area, Sense::click_and_drag());
        if let Err(e) = &self.source {
            ui.painter().text(
                area.center(),
                egui::Align2::CENTER_CENTER,
                e,
                egui::FontId::proportional(16.0),
                Color32::from_rgb(255, 120, 120),
            );
            return;
        }
        if resp.dragged() {
            let d = resp.drag_delta();
            // Half a degree per point: a full turn across ~700 points.
            let (daz, del) = (-0.5 * d.x as f64, 0.5 * d.y as f64);
            let m = ui.input(|i| i.modifiers);
            if m.shift || m.ctrl {
                self.state.move_light(-daz, -del);
            } else {
                self.state.orbit(daz, del);
            }
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y) as f64;
            if scroll != 0.0 {
                let z = self.state.zoom * (scroll / 200.0).exp();
                self.state.zoom = z.clamp(MIN_ZOOM, MAX_ZOOM);
            }
        }
        let panes: Vec<Rect> = if self.show == Show::Split {
            let (l, r) = area.split_left_right_at_fraction(0.5);
            vec![l, r]
        } else {
            vec![area]
        };
        let side = panes[0].width().min(panes[0].height()) as f64;
        let shown_px = side * self.state.zoom;
        let ppp = ui.ctx().pixels_per_point() as f64;
        let pane_px = [
            panes[0].width() as f64 * ppp,
            panes[0].height() as f64 * ppp,
        ];
        let Some((source, work, display)) = self.choose(shown_px * ppp, pane_px) else {
            return;
        };
        self.update_images(ui.ctx(), source, work, display);
        if self.refining() || work != Work::None {
            // Refine at rest: the frame after a camera change is the first one at rest.
            ui.ctx().request_repaint();
        }
        let Some(shown) = &self.shown else { return };
        let textures: Vec<&TextureHandle> = match self.show {
            Show::Imposter => vec![&shown.tex],
            Show::Direct => shown.direct_tex.iter().collect(),
            Show::Split => std::iter::once(&shown.tex)
                .chain(shown.direct_tex.iter())
                .collect(),
        };
        let size = egui::vec2(
            (shown.display[0] / ppp) as f32,
            (shown.display[1] / ppp) as f32,
        );
        let mut billboards = Vec::new();
        for (pane, tex) in panes.iter().zip(textures) {
            // On whole physical pixels, so a live image shows texel for pixel.
            let snap = |v: f32| (v * ppp as f32).round() / ppp as f32;
            let min = pane.center() - size / 2.0;
            let rect = Rect::from_min_size(Pos2::new(snap(min.x), snap(min.y)), size);
            let painter = ui.painter().with_clip_rect(*pane);
            let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            painter.image(tex.id(), rect, uv, Color32::WHITE);
            billboards.push(rect);
        }
        // Over the NDF image's pane (the left one when split).
        if self.show != Show::Direct {
            if let Some(l) = self.legend_shown() {
                paint_legend(&ui.painter().with_clip_rect(panes[0]), panes[0], l);
            }
        }
        let hover = resp.hover_pos().filter(|_| !resp.dragged());
        let target = hover.and_then(|p| {
            let r = billboards.iter().find(|r| r.contains(p))?;
            let (u, v) = ((p.x - r.min.x) / r.width(), (p.y - r.min.y) / r.height());
            Some((u as f64, v as f64))
        });
        self.update_inspector(ui.ctx(), target);
    }

    fn update_inspector(&mut self, ctx: &egui::Context, at: Option<(f64, f64)>) {
        let (Ok(loaded), Some(shown), Some((u, v))) = (&self.source, &self.shown, at) else {
            return;
        };
        let glyph = self.state.shade.glyph();
        let p = match &shown.key.1 {
            Source::Baked { res } => loaded
                .imposter
                .as_ref()
                .and_then(|imp| frame::inspect(imp, &self.state, *res, u, v, glyph.brdf())),
            Source::Live { cam, .. } => loaded
                .particles
                .as_ref()
                .and_then(|p| p.live.ndf())
                .and_then(|l| frame::inspect_live(l, cam.width(), u, v, glyph.brdf())),
        };
        let Some(p) = p else {
            return;
        };
        if self.inspected.as_ref().is_some_and(|(q, _, _)| *q == p) {
            return;
        }
        let grey = |vals: &[f32], side: u32| {
            let max = vals.iter().cloned().fold(0.0f32, f32::max);
            let px: Vec<Color32> = vals
                .iter()
                .map(|v| {
                    let g = if max > 0.0 { v / max } else { 0.0 };
                    let g8 = (ndfi::math::linear_to_srgb(g) * 255.0 + 0.5) as u8;
                    Color32::from_gray(g8)
                })
                .collect();
            ColorImage::new([side as usize, side as usize], px)
        };
        // Bin rows run up in n_y; flip so that +y is up as in the image.
        let b = p.bins as usize;
        let flipped: Vec<f32> = (0..b)
            .rev()
            .flat_map(|j| p.ndf[j * b..(j + 1) * b].to_vec())
            .collect();
        let ndf = ctx.load_texture("ndf", grey(&flipped, p.bins), TextureOptions::NEAREST);
        let eff = ctx.load_texture(
            "effective",
            grey(&p.effective, frame::EFFECTIVE_RES),
            TextureOptions::NEAREST,
        );
        self.inspected = Some((p, ndf, eff));
    }

    /// One scripted step a frame; the screenshot once the script is done.
    fn drive(&mut self, ctx: &egui::Context) {
        if let Some(step) = self.script.pop_front() {
            step.apply(&mut self.state, &mut self.show);
            self.script_color(&step);
            if !matches!(&self.source, Ok(l) if l.particles.is_some()) {
                self.show = Show::Imposter;
            }
        }
        let Some(path) = self.opts.screenshot.clone() else {
            if !self.script.is_empty() || self.opts.frame_times {
                ctx.request_repaint();
            }
            return;
        };
        ctx.request_repaint();
        if let Some(t) = self.screenshot_done {
            if t.elapsed() >= self.opts.linger {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            return;
        }
        if !self.script.is_empty() || self.frame_no < self.opts.after_frames {
            return;
        }
        // The image of the last step, final (the live NDF converged).
        let key_now = self
            .shown
            .as_ref()
            .map(|s| s.key.0 == self.state && s.settled);
        let code = match (&self.source, key_now) {
            (Err(e), _) => {
                eprintln!("ndfi-viewer: {e}");
                1
            }
            // Drawn (or refined) in a later frame.
            (Ok(_), Some(false) | None) => return,
            (Ok(_), Some(true)) => match self.save_screenshot(&path) {
                Ok(_) => 0,
                Err(e) => {
                    eprintln!("ndfi-viewer: {}: {e}", path.display());
                    1
                }
            },
        };
        self.exit_code.store(code, Ordering::SeqCst);
        self.screenshot_done = Some(Instant::now());
    }

    /// A scripted colour step, as the colour panel applies it.
    fn script_color(&mut self, step: &Step) {
        let Ok(Loaded {
            particles: Some(p), ..
        }) = &mut self.source
        else {
            return;
        };
        let mut spec = p.data.input.color.clone();
        match step {
            Step::ColorBy(by) => spec.by = by.clone(),
            Step::Colormap(m) => spec.map = *m,
            _ => return,
        }
        if let Err(e) = p.recolor(spec) {
            eprintln!("ndfi-viewer: {e}");
            self.message = e;
        }
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_no += 1;
        self.clock.tick(self.frame_no, Instant::now());
        self.drive(ui.ctx());
        egui::Panel::left("controls")
            .resizable(false)
            .exact_size(260.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.panel(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| self.image_area(ui));
        if self.state.zoom.is_nan() {
            self.state.zoom = 1.0;
        }
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        if self.opts.frame_times {
            if let Some(s) = self.clock.summary() {
                eprintln!("{s}");
            }
        }
    }
}
