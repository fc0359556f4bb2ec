//! The side panel (view, light, shading, colour, inspector, screenshot)
//! and the widgets it draws: the light sphere and the colour legend.

use std::path::{Path, PathBuf};

use eframe::egui::{self, Color32, Pos2, Rect, Sense};
use ndfi::color::{legend, Colormap, Legend};
use ndfi::ndf::{MipChoice, ViewInterp};

use crate::script::{Show, MAX_ZOOM, MIN_ZOOM};
use ndfi::spec::{BrdfKind, Env};

use crate::state::ViewState;

use super::*;

impl ViewerApp {
    pub(super) fn panel(&mut self, ui: &mut egui::Ui) {
        let (has_direct, levels, has_imposter) = match &self.source {
            Ok(l) => (
                l.particles.is_some(),
                l.imposter.as_ref().map_or(1, |i| i.info().levels.len()),
                l.imposter.is_some(),
            ),
            Err(_) => (false, 1, false),
        };
        ui.heading("ndfi viewer");
        let fps = if self.clock.interval_ms > 0.0 {
            1e3 / self.clock.interval_ms
        } else {
            0.0
        };
        ui.label(format!(
            "render {:.1} ms · frame {:.1} ms ({fps:.0} fps)",
            self.clock.render_ms, self.clock.interval_ms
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
    let q = |v: f32| (ndfi::math::linear_to_srgb(v) * 255.0 + 0.5) as u8;
    Color32::from_rgb(q(c[0]), q(c[1]), q(c[2]))
}

/// The legend in the bottom-right corner of `pane`, with egui's own text:
/// a gradient bar with the low, middle and high values (the ticks of
/// `ndfi render --legend`), or a swatch per type or element.
pub(super) fn paint_legend(painter: &egui::Painter, pane: Rect, l: &Legend) {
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
