//! The eframe application: panel, image area, inspector, scripted steps and
//! the screenshot. All shading is CPU work from [`crate::frame`]; the GPU
//! only draws the resulting texture.

use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use eframe::egui::{self, Color32, ColorImage, Pos2, Rect, Sense, TextureHandle, TextureOptions};
use ndfi::math::Image;
use ndfi::ndf::{Imposter, MipChoice, ViewInterp};

use crate::frame::{self, Direct, EnvCache, Inspected};
use crate::script::{Show, Step, MAX_ZOOM, MIN_ZOOM};
use ndfi::spec::{BrdfKind, Env};

use crate::state::ViewState;

/// How the run is driven, from the command line.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// Scripted steps, one per frame from the first.
    pub script: Vec<Step>,
    /// Write the imposter image here once the script is done and at least
    /// `after_frames` frames were drawn, print the state line, then exit.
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
}

/// What was loaded: an imposter (and maybe its particles), or why not.
pub struct Loaded {
    pub imposter: Imposter,
    pub direct: Option<Direct>,
}

/// Both images of one frame and the inputs that made them.
struct Shown {
    key: (ViewState, u32, Show),
    imposter: Image,
    direct: Option<Image>,
    tex: TextureHandle,
    direct_tex: Option<TextureHandle>,
}

pub struct ViewerApp {
    source: Result<Loaded, String>,
    state: ViewState,
    show: Show,
    opts: RunOptions,
    script: VecDeque<Step>,
    frame_no: u64,
    env: EnvCache,
    shown: Option<Shown>,
    inspected: Option<(Inspected, TextureHandle, TextureHandle)>,
    last_frame: Option<Instant>,
    interval_ms: f64,
    render_ms: f64,
    times: Vec<(f64, f64)>,
    message: String,
    screenshot_done: Option<Instant>,
    exit_code: Arc<AtomicI32>,
}

impl ViewerApp {
    pub fn new(
        source: Result<Loaded, String>,
        state: ViewState,
        opts: RunOptions,
        exit_code: Arc<AtomicI32>,
    ) -> Self {
        let has_direct = matches!(&source, Ok(l) if l.direct.is_some());
        let show = match opts.show {
            Some(s) if has_direct => s,
            _ => Show::Imposter,
        };
        ViewerApp {
            source,
            state,
            show,
            script: opts.script.iter().cloned().collect(),
            opts,
            frame_no: 0,
            env: EnvCache::default(),
            shown: None,
            inspected: None,
            last_frame: None,
            interval_ms: 0.0,
            render_ms: 0.0,
            times: Vec::new(),
            message: String::new(),
            screenshot_done: None,
            exit_code,
        }
    }

    fn imposter_path(&self) -> PathBuf {
        match &self.source {
            Ok(l) => l.imposter.path().to_path_buf(),
            Err(_) => PathBuf::new(),
        }
    }

    /// The state line for the current image written to `out`.
    fn command(&self, out: &std::path::Path) -> Option<String> {
        let shown = self.shown.as_ref()?;
        Some(
            self.state
                .shade_command(&self.imposter_path(), out, shown.key.1),
        )
    }

    /// Re-renders when anything that decides the images changed.
    fn update_images(&mut self, ctx: &egui::Context, res: u32) {
        let Ok(loaded) = &self.source else { return };
        let key = (self.state.clone(), res, self.show);
        if self.shown.as_ref().is_some_and(|s| s.key == key) {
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
        let imposter = frame::imposter_frame(&loaded.imposter, &self.state, &lighting, res);
        let direct = match (&loaded.direct, self.show) {
            (Some(d), Show::Direct | Show::Split) => Some(d.frame(&self.state, &lighting, res)),
            _ => None,
        };
        let shade_ms = t0.elapsed().as_secs_f64() * 1e3;
        let upload = |img: &Image, old: Option<TextureHandle>, name: &str| {
            let ci = ColorImage::from_rgba_unmultiplied(
                [img.width as usize, img.height as usize],
                &frame::to_rgba8(img),
            );
            match old {
                Some(mut t) => {
                    t.set(ci, TextureOptions::LINEAR);
                    t
                }
                None => ctx.load_texture(name, ci, TextureOptions::LINEAR),
            }
        };
        let (old, old_direct) = match self.shown.take() {
            Some(s) => (Some(s.tex), s.direct_tex),
            None => (None, None),
        };
        let tex = upload(&imposter, old, "imposter");
        let direct_tex = direct.as_ref().map(|d| upload(d, old_direct, "direct"));
        self.render_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.times.push((self.render_ms, self.interval_ms));
        if self.opts.frame_times {
            eprintln!(
                "frame {} render {:.2} ms (shade {shade_ms:.2}, encode+upload {:.2}; {res}² imposter{}), frame interval {:.2} ms",
                self.frame_no,
                self.render_ms,
                self.render_ms - shade_ms,
                if direct.is_some() { " + direct" } else { "" },
                self.interval_ms
            );
        }
        self.shown = Some(Shown {
            key,
            imposter,
            direct,
            tex,
            direct_tex,
        });
    }

    fn save_screenshot(&mut self, path: &std::path::Path) -> Result<String, String> {
        let shown = self.shown.as_ref().ok_or("nothing rendered yet")?;
        ndfi::image::write_image(path, &shown.imposter, ndfi::image::BitDepth::Eight)
            .map_err(|e| e.to_string())?;
        if let Some(d) = &shown.direct {
            let dp = path.with_extension("direct.png");
            ndfi::image::write_image(&dp, d, ndfi::image::BitDepth::Eight)
                .map_err(|e| e.to_string())?;
        }
        let cmd = self.command(path).ok_or("nothing rendered yet")?;
        println!("{cmd}");
        Ok(cmd)
    }

    fn panel(&mut self, ui: &mut egui::Ui) {
        let has_direct = matches!(&self.source, Ok(l) if l.direct.is_some());
        let levels = match &self.source {
            Ok(l) => l.imposter.info().levels.len(),
            Err(_) => 1,
        };
        let s = &mut self.state;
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
        if let Some(sh) = &self.shown {
            ui.label(format!("shaded at {0}×{0}", sh.key.1));
        }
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
        ui.horizontal(|ui| {
            ui.color_edit_button_rgba_unmultiplied(&mut sh.background);
            ui.label("background");
        });
        ui.separator();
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
        ui.add_enabled_ui(has_direct, |ui| {
            ui.horizontal(|ui| {
                ui.selectable_value(&mut self.show, Show::Imposter, "imposter");
                ui.selectable_value(&mut self.show, Show::Direct, "direct 1-spp");
                ui.selectable_value(&mut self.show, Show::Split, "split");
            });
        });
        if !has_direct {
            ui.small("direct comparison: open particle data (--data)");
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
                if let Some(cmd) = self.command(std::path::Path::new("view.png")) {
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

    fn inspector(&self, ui: &mut egui::Ui) {
        ui.label("inspector (hover the image)");
        let Some((p, ndf_tex, eff_tex)) = &self.inspected else {
            return;
        };
        ui.label(format!(
            "pixel ({}, {}) of level {} ({}²), view {} (cell {},{})",
            p.x, p.y, p.level, p.level_res, p.view, p.cell.0, p.cell.1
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
        let level0 = match &self.source {
            Ok(l) => l.imposter.info().params.res,
            Err(_) => 1,
        };
        let res = frame::output_res(shown_px * ppp, level0, self.opts.max_res);
        self.update_images(ui.ctx(), res);
        let Some(shown) = &self.shown else { return };
        let textures: Vec<&TextureHandle> = match self.show {
            Show::Imposter => vec![&shown.tex],
            Show::Direct => shown.direct_tex.iter().collect(),
            Show::Split => std::iter::once(&shown.tex)
                .chain(shown.direct_tex.iter())
                .collect(),
        };
        let mut billboards = Vec::new();
        for (pane, tex) in panes.iter().zip(textures) {
            let rect = Rect::from_center_size(pane.center(), egui::Vec2::splat(shown_px as f32));
            let painter = ui.painter().with_clip_rect(*pane);
            let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            painter.image(tex.id(), rect, uv, Color32::WHITE);
            billboards.push(rect);
        }
        let hover = resp.hover_pos().filter(|_| !resp.dragged());
        let target = hover.and_then(|p| {
            let r = billboards.iter().find(|r| r.contains(p))?;
            let (u, v) = ((p.x - r.min.x) / r.width(), (p.y - r.min.y) / r.height());
            Some((u as f64, v as f64))
        });
        self.update_inspector(ui.ctx(), res, target);
    }

    fn update_inspector(&mut self, ctx: &egui::Context, res: u32, at: Option<(f64, f64)>) {
        let (Ok(loaded), Some((u, v))) = (&self.source, at) else {
            return;
        };
        let glyph = self.state.shade.glyph();
        let Some(p) = frame::inspect(&loaded.imposter, &self.state, res, u, v, glyph.brdf()) else {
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
            if !matches!(&self.source, Ok(l) if l.direct.is_some()) {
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
        let key_now = self.shown.as_ref().map(|s| s.key.0 == self.state);
        let code = match (&self.source, key_now) {
            (Err(e), _) => {
                eprintln!("ndfi-viewer: {e}");
                1
            }
            // The image of the last step is drawn next frame.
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

    /// Render and frame-interval statistics for `--frame-times`.
    pub fn summary(times: &[(f64, f64)]) -> Option<String> {
        if times.is_empty() {
            return None;
        }
        let stat = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            (
                mean,
                v[v.len() / 2],
                v[(v.len() * 95 / 100).min(v.len() - 1)],
            )
        };
        // The first frame pays for texture creation and window start.
        let rest = if times.len() > 1 { &times[1..] } else { times };
        let (rm, r50, r95) = stat(rest.iter().map(|t| t.0).collect());
        let (im, i50, _) = stat(rest.iter().map(|t| t.1).collect());
        Some(format!(
            "frames {}: render mean {rm:.2} ms, median {r50:.2}, p95 {r95:.2}; \
             frame interval mean {im:.2} ms, median {i50:.2} ({:.1} fps)",
            rest.len(),
            1e3 / i50.max(1e-9)
        ))
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame_no += 1;
        let now = Instant::now();
        if let Some(t) = self.last_frame {
            self.interval_ms = (now - t).as_secs_f64() * 1e3;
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

/// `ndfi-view-N.png` in the working directory, the first that is free.
fn next_screenshot_path() -> PathBuf {
    (1..)
        .map(|k| PathBuf::from(format!("ndfi-view-{k}.png")))
        .find(|p| !p.exists())
        .expect("some name is free")
}
