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
use ndfi::color::{legend, ColorBy, ColorError, ColorSpec, Colormap, Legend};
use ndfi::math::Image;
use ndfi::ndf::{view_camera, Imposter, LiveParams, MipChoice, ViewInterp};
use ndfi::particles::ParticleSet;
use ndfi::raycast::{Camera, ColorSource, Scene};

use crate::frame::{self, EnvCache, Inspected};
use crate::live::{self, LiveView, Work};
use crate::script::{Show, Step, MAX_ZOOM, MIN_ZOOM};
use ndfi::spec::{BrdfKind, Env};

use crate::state::{DataSource, ViewState};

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

/// The particles: their scene (inside the live view) and where they came
/// from, for the printed `ndfi render` line.
pub struct Particles {
    pub live: LiveView,
    /// Where they came from and how they are read and coloured
    /// (`data.input.color` is the colouring shown).
    pub data: DataSource,
    /// Whether the scene is framed by the data's own bounding sphere, as
    /// `ndfi render DATA` frames it (an imposter's frame may differ when
    /// `--data` is not what it was baked from).
    pub own_frame: bool,
    /// The particles as read, with the file's own colours: every
    /// re-colouring starts from them.
    set: ParticleSet,
    /// The legend of the colouring shown (none for the file's colours).
    legend: Option<Legend>,
}

impl Particles {
    /// `set`, read by `data` without colouring it
    /// ([`ndfi::spec::InputSpec::read_uncolored`]), in `scene`, coloured
    /// per `data.input.color`.
    pub fn new(
        set: ParticleSet,
        data: DataSource,
        scene: Scene,
        own_frame: bool,
        params: LiveParams,
    ) -> Result<Particles, String> {
        let (albedo, legend) = colors_of(&set, &data.input.color)
            .map_err(|e| format!("{}: {e}", data.path.display()))?;
        Ok(Particles {
            live: LiveView::new(scene, params).with_albedo(albedo),
            data,
            own_frame,
            set,
            legend,
        })
    }

    /// Colours the particles per `color`, resampling the live NDF. Another
    /// column than the one held reads the file again (readers keep only the
    /// column asked for); the scene stays, as positions and radii do not
    /// change. On error nothing changes.
    pub fn recolor(&mut self, color: ColorSpec) -> Result<(), String> {
        let path = &self.data.path;
        let held = self.set.column.as_ref().map(|c| c.name.as_str());
        if color.column().is_some_and(|c| Some(c) != held) {
            let mut input = self.data.input.clone();
            input.color = color.clone();
            let set = input.read_uncolored(path)?;
            if set.len() != self.set.len() {
                return Err(format!(
                    "{}: the file now holds {} particles, not {}: reopen it",
                    path.display(),
                    set.len(),
                    self.set.len()
                ));
            }
            self.set = set;
        }
        let (albedo, legend) =
            colors_of(&self.set, &color).map_err(|e| format!("{}: {e}", path.display()))?;
        self.live.set_albedo(albedo);
        self.legend = legend;
        self.data.input.color = color;
        Ok(())
    }

    /// The colourings the data offers: its own colours, the keywords it
    /// has data for, and its value columns.
    pub fn color_choices(&self) -> Vec<ColorBy> {
        let s = &self.set;
        let mut out = vec![ColorBy::File];
        out.extend(s.kind.as_ref().map(|_| ColorBy::Type));
        out.extend(s.kind_labels.as_ref().map(|_| ColorBy::Element));
        out.extend(s.intensity.as_ref().map(|_| ColorBy::Intensity));
        out.extend(
            s.source
                .value_columns
                .iter()
                .map(|c| ColorBy::Column(c.clone())),
        );
        out
    }

    /// The legend of the colouring shown.
    pub fn legend(&self) -> Option<&Legend> {
        self.legend.as_ref()
    }
}

/// The colours `color` gives `set` (the file's own for `file`), as per-bin
/// albedos where they vary or a tint where all share one, and the
/// colouring's legend.
fn colors_of(set: &ParticleSet, color: &ColorSpec) -> Result<ColorsOf, ColorError> {
    Ok(match color.colors(set)? {
        Some(c) => (
            live::colors_from(c.colors.iter().map(|c| [c[0], c[1], c[2]]).collect()),
            Some(c.legend),
        ),
        None => {
            let colors = match ColorSource::of(set, true) {
                // Already known to vary: no second scan.
                ColorSource::Particles(set) => (Some(set.albedos().into()), [1.0; 3]),
                other => (None, other.tint()),
            };
            (colors, None)
        }
    })
}

type ColorsOf = (live::Colors, Option<Legend>);

/// What was loaded: an imposter, its particles, or both.
pub struct Loaded {
    pub imposter: Option<Imposter>,
    pub particles: Option<Particles>,
}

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

/// One re-rendered frame for `--frame-times`.
#[derive(Clone, Copy, Debug)]
pub struct FrameTime {
    pub frame: u64,
    /// What the frame did (`view`, `refine`, `exact`, `mips`, `reshade`, `baked`).
    pub kind: &'static str,
    pub render_ms: f64,
    /// From this frame's start to the next one's (its whole cost,
    /// egui and GL painting included).
    pub interval_ms: Option<f64>,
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
    last_frame: Option<Instant>,
    interval_ms: f64,
    render_ms: f64,
    times: Vec<FrameTime>,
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
            last_frame: None,
            interval_ms: 0.0,
            render_ms: 0.0,
            times: Vec::new(),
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
        self.render_ms = total;
        self.times.push(FrameTime {
            frame: self.frame_no,
            kind,
            render_ms: total,
            interval_ms: None,
        });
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

    fn panel(&mut self, ui: &mut egui::Ui) {
        let (has_direct, levels, has_imposter) = match &self.source {
            Ok(l) => (
                l.particles.is_some(),
                l.imposter.as_ref().map_or(1, |i| i.info().levels.len()),
                l.imposter.is_some(),
            ),
            Err(_) => (false, 1, false),
        };
        ui.heading("ndfi viewer");
        let fps = if self.interval_ms > 0.0 {
            1e3 / self.interval_ms
        } else {
            0.0
        };
        ui.label(format!(
            "render {:.1} ms · frame {:.1} ms ({fps:.0} fps)",
            self.render_ms, self.interval_ms
        ));
        let live_ndf = match &self.source {
            Ok(l) => l.particles.as_ref().and_then(|p| p.live.ndf()),
            Err(_) => None,
        };
        if let Some(sh) = &self.shown {
            let (w, h) = (sh.main.width, sh.main.height);
            match &sh.key.1 {
                Source::Baked { .. } => ui.label(format!("imposter shaded at {w}×{h}")),
                Source::Live { cam, .. } => ui.label(format!(
                    "live NDF shaded at {w}×{h}{}",
                    match live_ndf {
                        Some(l) if l.camera() != cam => format!(
                            " from the mips of {}×{}",
                            l.camera().width(),
                            l.camera().height()
                        ),
                        _ => String::new(),
                    }
                )),
            };
        }
        if let Some(l) = live_ndf {
            let (done, all) = l.progress();
            let p = l.params();
            ui.label(format!(
                "live: round {done}/{all}, {0}×{0} of {1}×{1} spp, {2}×{2} {3} bins, {4:.0} MiB{5}",
                l.spp_taken(),
                p.spp,
                p.bins,
                p.mapping.name(),
                l.memory_bytes() as f64 / 1048576.0,
                if l.converged() { "" } else { " · refining" }
            ));
        }
        if has_imposter && has_direct {
            ui.checkbox(&mut self.live_refine, "live refine when resting")
                .on_hover_text("show the imposter while the camera moves, the live NDF of the view, refined, once it stops");
        }
        ui.separator();
        self.color_panel(ui);
        let s = &mut self.state;
        ui.separator();
        ui.label(format!(
            "view az {:.1}° el {:.1}° · zoom {:.3}",
            s.view.az, s.view.el, s.zoom
        ));
        ui.add(
            egui::Slider::new(&mut s.zoom, MIN_ZOOM..=MAX_ZOOM)
                .logarithmic(true)
                .text("zoom"),
        );
        egui::ComboBox::from_label("BRDF")
            .selected_text(s.shade.brdf.name())
            .show_ui(ui, |ui| {
                for b in BrdfKind::ALL {
                    ui.selectable_value(&mut s.shade.brdf, b, b.name());
                }
            });
        let sh = &mut s.shade;
        ui.horizontal(|ui| {
            ui.color_edit_button_rgb(&mut sh.albedo);
            ui.label("albedo");
        });
        match sh.brdf {
            BrdfKind::Lambert => {}
            BrdfKind::Phong | BrdfKind::BlinnPhong => {
                ui.add(egui::Slider::new(&mut sh.specular, 0.0..=1.0).text("specular"));
                ui.checkbox(&mut sh.normalized, "normalized");
                ui.add(
                    egui::Slider::new(&mut sh.shininess, 1.0..=1000.0)
                        .logarithmic(true)
                        .text("shininess"),
                );
            }
            BrdfKind::Ggx => {
                ui.add(egui::Slider::new(&mut sh.specular, 0.0..=1.0).text("F0"));
                ui.add(egui::Slider::new(&mut sh.roughness, 0.02..=1.0).text("roughness"));
            }
        }
        ui.separator();
        ui.label("light (drag the sphere, or shift-drag the image)");
        light_sphere(ui, s);
        ui.add(egui::Slider::new(&mut s.light_mut().intensity, 0.0..=4.0).text("intensity"));
        let sh = &mut s.shade;
        ui.horizontal(|ui| {
            ui.color_edit_button_rgb(&mut sh.ambient);
            ui.label("ambient");
        });
        // The built-in environments, and a file given on the command line.
        let mut choices = Env::BUILT_IN.to_vec();
        if !choices.contains(&sh.env) {
            choices.push(sh.env.clone());
        }
        egui::ComboBox::from_label("environment")
            .selected_text(sh.env.arg())
            .show_ui(ui, |ui| {
                for e in choices {
                    let name = e.arg();
                    ui.selectable_value(&mut sh.env, e, name);
                }
            });
        if sh.env != Env::None {
            ui.add(egui::Slider::new(&mut sh.env_intensity, 0.0..=4.0).text("env intensity"));
            ui.add(egui::Slider::new(&mut sh.env_rotate, -180.0..=180.0).text("env rotate °"));
        }
        ui.add(egui::Slider::new(&mut sh.exposure, -4.0..=4.0).text("exposure (stops)"));
        // Occlusion resamples the live NDF (once per switch, after the fast
        // precompute the first time); its strength is a relight.
        ui.add_enabled_ui(has_direct, |ui| {
            ui.checkbox(&mut s.ao, "ambient occlusion (fast)")
                .on_hover_text("darkens the ambient and environment light of what is hidden (ndfi render --ao fast)");
            ui.add_enabled(
                s.ao,
                egui::Slider::new(&mut sh.ao_strength, 0.0..=1.0).text("occlusion strength"),
            );
        });
        ui.horizontal(|ui| {
            ui.color_edit_button_rgba_unmultiplied(&mut sh.background);
            ui.label("background");
        });
        ui.separator();
        // Mip override and view interpolation are the imposter's; the live
        // NDF is always shaded as `ndfi render --method ndf` shades it.
        ui.add_enabled_ui(has_imposter, |ui| {
            let mut auto = s.mip == MipChoice::Auto;
            ui.checkbox(&mut auto, "mip from footprint");
            if auto {
                s.mip = MipChoice::Auto;
            } else {
                let mut l = match s.mip {
                    MipChoice::Level(l) => l,
                    MipChoice::Auto => 0,
                };
                ui.add(egui::Slider::new(&mut l, 0..=levels - 1).text("mip level"));
                s.mip = MipChoice::Level(l);
            }
            ui.horizontal(|ui| {
                ui.label("views");
                ui.selectable_value(&mut s.interp, ViewInterp::Nearest, "nearest");
                ui.selectable_value(&mut s.interp, ViewInterp::Blend, "blend");
            });
        });
        ui.add_enabled_ui(has_direct, |ui| {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.show, Show::Imposter, "NDF");
                ui.selectable_value(&mut self.show, Show::Direct, "direct 1-spp");
                ui.selectable_value(&mut self.show, Show::Split, "split");
            });
        });
        if !has_direct {
            ui.small("direct comparison and live refinement: open the particles (--data)");
        }
        ui.separator();
        ui.horizontal(|ui| {
            if ui.button("Screenshot").clicked() {
                let path = next_screenshot_path();
                self.message = match self.save_screenshot(&path) {
                    Ok(_) => format!("wrote {}", path.display()),
                    Err(e) => format!("screenshot failed: {e}"),
                };
            }
            if ui.button("Print command").clicked() {
                if let Some(cmd) = self.command(Path::new("view.png")) {
                    self.frame_note();
                    println!("{cmd}");
                    ui.ctx().copy_text(cmd.clone());
                    self.message = cmd;
                }
            }
        });
        if !self.message.is_empty() {
            ui.add(egui::Label::new(egui::RichText::new(&self.message).monospace().small()).wrap());
        }
        ui.separator();
        self.inspector(ui);
    }

    /// Colour by (file, type, element, intensity, the file's columns), the
    /// colour map and its range: the particles are re-coloured at once.
    fn color_panel(&mut self, ui: &mut egui::Ui) {
        let has_baked = self.baked_legend.is_some();
        let Ok(Loaded {
            particles: Some(p),
            imposter,
        }) = &mut self.source
        else {
            ui.small("colour: the imposter's own (open its particles with --data to re-colour)");
            ui.checkbox(&mut self.show_legend, "legend");
            return;
        };
        let mut spec = p.data.input.color.clone();
        egui::ComboBox::from_label("colour by")
            .selected_text(spec.by.name().to_string())
            .show_ui(ui, |ui| {
                for c in p.color_choices() {
                    let name = c.name().to_string();
                    ui.selectable_value(&mut spec.by, c, name);
                }
            });
        if spec.by.is_mapped() {
            egui::ComboBox::from_label("colour map")
                .selected_text(spec.map.name())
                .show_ui(ui, |ui| {
                    for m in Colormap::ALL {
                        ui.selectable_value(&mut spec.map, m, m.name());
                    }
                });
            let mut auto = spec.range.is_none();
            ui.checkbox(&mut auto, "range from the data");
            if auto {
                spec.range = None;
            } else {
                // Starting from the range shown.
                let (mut lo, mut hi) = spec.range.unwrap_or(match p.legend() {
                    Some(Legend::Ramp { lo, hi, .. }) if lo < hi => (*lo, *hi),
                    _ => (0.0, 1.0),
                });
                let speed = (hi - lo).abs().max(1e-9) * 0.005;
                ui.horizontal(|ui| {
                    ui.add(egui::DragValue::new(&mut lo).speed(speed).prefix("lo "));
                    ui.add(egui::DragValue::new(&mut hi).speed(speed).prefix("hi "));
                });
                if lo < hi && lo.is_finite() && hi.is_finite() {
                    spec.range = Some((lo, hi));
                }
            }
        }
        if imposter.is_some() {
            ui.small("the baked imposter keeps the colours it was baked with");
        }
        ui.add_enabled(
            p.legend().is_some() || has_baked,
            egui::Checkbox::new(&mut self.show_legend, "legend"),
        );
        if spec != p.data.input.color {
            if let Err(e) = p.recolor(spec) {
                self.message = e;
            }
        }
    }

    fn inspector(&self, ui: &mut egui::Ui) {
        ui.label("inspector (hover the image)");
        let Some((p, ndf_tex, eff_tex)) = &self.inspected else {
            return;
        };
        let (w, h) = p.level_size;
        ui.label(format!(
            "pixel ({}, {}) of level {} ({w}×{h}), {}",
            p.x,
            p.y,
            p.level,
            match p.view {
                Some((k, (i, j))) => format!("view {k} (cell {i},{j})"),
                None => "live NDF".into(),
            }
        ));
        ui.label(format!("coverage {:.4}", p.coverage));
        ui.horizontal(|ui| {
            let side = egui::vec2(96.0, 96.0);
            ui.vertical(|ui| {
                ui.image((ndf_tex.id(), side));
                ui.small(format!("NDF {0}×{0}", p.bins));
            });
            ui.vertical(|ui| {
                ui.image((eff_tex.id(), side));
                ui.small("effective BRDF");
            });
        });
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
                    let g8 = (ndfi::image::linear_to_srgb(g) * 255.0 + 0.5) as u8;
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

    /// Render and frame-interval statistics for `--frame-times`: over all
    /// re-rendered frames, then by what the frame did.
    pub fn summary(times: &[FrameTime]) -> Option<String> {
        if times.is_empty() {
            return None;
        }
        let stat = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let n = v.len().max(1);
            let mean = v.iter().sum::<f64>() / n as f64;
            let at = |q: usize| {
                v.get((v.len() * q / 100).min(v.len().saturating_sub(1)))
                    .copied()
            };
            (mean, at(50).unwrap_or(f64::NAN), at(95).unwrap_or(f64::NAN))
        };
        // The first frame pays for texture creation and window start.
        let rest = if times.len() > 1 { &times[1..] } else { times };
        let line = |ts: &[&FrameTime]| {
            let (rm, r50, r95) = stat(ts.iter().map(|t| t.render_ms).collect());
            let (im, i50, _) = stat(ts.iter().filter_map(|t| t.interval_ms).collect());
            format!(
                "render mean {rm:.2} ms, median {r50:.2}, p95 {r95:.2}; \
                 frame interval mean {im:.2} ms, median {i50:.2} ({:.1} fps)",
                1e3 / i50.max(1e-9)
            )
        };
        let all: Vec<&FrameTime> = rest.iter().collect();
        let mut out = format!("frames {}: {}", all.len(), line(&all));
        let mut kinds: Vec<&str> = rest.iter().map(|t| t.kind).collect();
        kinds.dedup();
        kinds.sort_unstable();
        kinds.dedup();
        for k in kinds {
            let ts: Vec<&FrameTime> = rest.iter().filter(|t| t.kind == k).collect();
            out += &format!("\n  {k} ({} frames): {}", ts.len(), line(&ts));
        }
        Some(out)
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_no += 1;
        let now = Instant::now();
        if let Some(t) = self.last_frame {
            self.interval_ms = (now - t).as_secs_f64() * 1e3;
            // The interval that just ended is the last frame's whole cost.
            if let Some(last) = self.times.last_mut() {
                if last.frame + 1 == self.frame_no {
                    last.interval_ms = Some(self.interval_ms);
                }
            }
        }
        self.last_frame = Some(now);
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
            if let Some(s) = Self::summary(&self.times) {
                eprintln!("{s}");
            }
        }
    }
}

/// A light-direction widget: the disc is the hemisphere facing the camera
/// (centre = light behind the viewer); dragging places the light there.
fn light_sphere(ui: &mut egui::Ui, s: &mut ViewState) {
    let size = 90.0;
    let (rect, resp) = ui.allocate_exact_size(egui::vec2(size, size), Sense::click_and_drag());
    let c = rect.center();
    let r = size * 0.45;
    let basis = s.basis();
    let light_frame = s.shade.light_frame;
    if let Some(p) = resp.interact_pointer_pos() {
        let (x, y) = (((p.x - c.x) / r) as f64, ((c.y - p.y) / r) as f64);
        let d2 = (x * x + y * y).min(1.0);
        let (x, y) = if x * x + y * y > 1.0 {
            let k = (x * x + y * y).sqrt();
            (x / k, y / k)
        } else {
            (x, y)
        };
        let l = basis.right * x + basis.up * y + basis.omega * (1.0 - d2).max(0.0).sqrt();
        let (az, el) = light_frame.az_el(&basis, l.normalize());
        let light = s.light_mut();
        (light.az, light.el) = (az, el);
    }
    let painter = ui.painter();
    painter.circle_filled(c, r, Color32::from_gray(40));
    painter.circle_stroke(c, r, egui::Stroke::new(1.0, Color32::GRAY));
    let light = *s.light_mut();
    let l = light_frame.direction(&basis, light.az, light.el);
    let v = basis.to_view(l);
    let dot = Pos2::new(c.x + (v.x * r as f64) as f32, c.y - (v.y * r as f64) as f32);
    // Filled when the light is on the camera's side, hollow when behind.
    if v.z >= 0.0 {
        painter.circle_filled(dot, 5.0, Color32::YELLOW);
    } else {
        painter.circle_stroke(dot, 5.0, egui::Stroke::new(1.5, Color32::YELLOW));
    }
}

/// An sRGB `Color32` of a linear RGB colour.
fn color32(c: [f32; 3]) -> Color32 {
    let q = |v: f32| (ndfi::image::linear_to_srgb(v) * 255.0 + 0.5) as u8;
    Color32::from_rgb(q(c[0]), q(c[1]), q(c[2]))
}

/// The legend in the bottom-right corner of `pane`, with egui's own text:
/// a gradient bar with the low, middle and high values (the ticks of
/// `ndfi render --legend`), or a swatch per type or element.
fn paint_legend(painter: &egui::Painter, pane: Rect, l: &Legend) {
    use egui::{vec2, Align2, FontId, Stroke};
    let font = FontId::monospace(12.0);
    let (pad, line) = (6.0, 15.0);
    let white = Color32::WHITE;
    let backing = |size: egui::Vec2| {
        let r = Rect::from_min_size(pane.right_bottom() - size - vec2(10.0, 10.0), size);
        painter.rect_filled(r, 4.0, Color32::from_black_alpha(180));
        r
    };
    match l {
        Legend::Ramp { title, map, lo, hi } => {
            let (bw, bh) = (180.0, 12.0);
            let r = backing(vec2(bw + 2.0 * pad, 2.0 * pad + 2.0 * line + bh + 4.0));
            painter.text(
                r.min + vec2(pad, pad),
                Align2::LEFT_TOP,
                title,
                font.clone(),
                white,
            );
            let bar = Rect::from_min_size(r.min + vec2(pad, pad + line), vec2(bw, bh));
            let mut mesh = egui::Mesh::default();
            const STEPS: u32 = 64;
            for i in 0..=STEPS {
                let t = i as f32 / STEPS as f32;
                let c = color32(map.eval(t as f64));
                let x = bar.min.x + t * bw;
                mesh.colored_vertex(Pos2::new(x, bar.min.y), c);
                mesh.colored_vertex(Pos2::new(x, bar.max.y), c);
                if i > 0 {
                    let k = 2 * i;
                    mesh.add_triangle(k - 2, k - 1, k);
                    mesh.add_triangle(k - 1, k + 1, k);
                }
            }
            painter.add(egui::Shape::mesh(mesh));
            painter.rect_stroke(
                bar,
                0.0,
                Stroke::new(1.0, Color32::GRAY),
                egui::StrokeKind::Outside,
            );
            let y = bar.max.y + 4.0;
            let mid = 0.5 * (lo + hi);
            for (x, v, align) in [
                (bar.min.x, *lo, Align2::LEFT_TOP),
                (bar.center().x, mid, Align2::CENTER_TOP),
                (bar.max.x, *hi, Align2::RIGHT_TOP),
            ] {
                painter.text(
                    Pos2::new(x, y),
                    align,
                    legend::tick_label(v),
                    font.clone(),
                    white,
                );
            }
        }
        Legend::Swatches {
            title,
            entries,
            more,
        } => {
            let rows = entries.len() + (*more > 0) as usize;
            let widest = entries
                .iter()
                .map(|(label, _)| label.chars().count())
                .chain([title.chars().count(), 12])
                .max()
                .unwrap_or(0) as f32;
            let r = backing(vec2(
                2.0 * pad + line + 7.5 * widest,
                2.0 * pad + line * (rows + 1) as f32,
            ));
            painter.text(
                r.min + vec2(pad, pad),
                Align2::LEFT_TOP,
                title,
                font.clone(),
                white,
            );
            for (i, (label, c)) in entries.iter().enumerate() {
                let top = r.min + vec2(pad, pad + line * (i + 1) as f32);
                let sw = Rect::from_min_size(top + vec2(0.0, 2.0), vec2(11.0, 11.0));
                painter.rect_filled(sw, 1.0, color32(*c));
                painter.rect_stroke(
                    sw,
                    1.0,
                    Stroke::new(1.0, Color32::GRAY),
                    egui::StrokeKind::Outside,
                );
                painter.text(
                    top + vec2(line, 0.0),
                    Align2::LEFT_TOP,
                    label,
                    font.clone(),
                    white,
                );
            }
            if *more > 0 {
                let top = r.min + vec2(pad, pad + line * (entries.len() + 1) as f32);
                painter.text(top, Align2::LEFT_TOP, format!("+{more} more"), font, white);
            }
        }
    }
}

/// `ndfi-view-N.png` in the working directory, the first that is free.
fn next_screenshot_path() -> PathBuf {
    (1..)
        .map(|k| PathBuf::from(format!("ndfi-view-{k}.png")))
        .find(|p| !p.exists())
        .expect("some name is free")
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndfi::spec::InputSpec;

    /// A dump with types and two columns, written to a temporary file.
    fn dump(name: &str) -> PathBuf {
        let mut text = String::from(
            "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n3\nITEM: BOX BOUNDS pp pp pp\n\
             0 4\n0 4\n0 4\nITEM: ATOMS id type x y z c_pe vx\n",
        );
        for i in 0..3 {
            text += &format!(
                "{} {} {i} 0 0 {} {}\n",
                i + 1,
                1 + i % 2,
                -(i as f32),
                i * 10
            );
        }
        let p = std::env::temp_dir().join(format!("ndfi-viewer-{}-{name}", std::process::id()));
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn recolouring_reads_another_column_and_a_failure_changes_nothing() {
        let path = dump("recolor.dump");
        let data = DataSource {
            path: path.clone(),
            input: InputSpec::default(),
        };
        let set = data.input.read_uncolored(&path).unwrap();
        let scene = Scene::new(&set);
        let mut p = Particles::new(set, data, scene, true, LiveParams::default()).unwrap();
        assert!(p.legend().is_none() && !p.live.is_colored());
        let names: Vec<String> = p.color_choices().iter().map(|c| c.name().into()).collect();
        assert_eq!(names, ["file", "type", "c_pe", "vx"]);
        let by = |by: ColorBy| ColorSpec {
            by,
            ..ColorSpec::default()
        };
        p.recolor(by(ColorBy::Column("vx".into()))).unwrap();
        assert!(
            matches!(p.legend(), Some(Legend::Ramp { title, lo, hi, .. })
            if title == "vx" && *lo == 0.0 && *hi == 20.0)
        );
        assert!(p.live.is_colored());
        let v = p.live.version();
        let e = p.recolor(by(ColorBy::Column("c_ke".into()))).unwrap_err();
        assert!(e.contains("c_ke") && e.contains("c_pe vx"), "{e}");
        assert_eq!(p.data.input.color.by, ColorBy::Column("vx".into()));
        assert_eq!(p.live.version(), v, "a failed re-colouring resampled");
        p.recolor(by(ColorBy::Type)).unwrap();
        assert!(matches!(p.legend(), Some(Legend::Swatches { .. })));
        // Back to the file's colours: none in a dump, so white again.
        p.recolor(by(ColorBy::File)).unwrap();
        assert!(p.legend().is_none() && !p.live.is_colored());
        std::fs::remove_file(&path).ok();
    }
}
