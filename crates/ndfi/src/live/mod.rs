//! The live NDF of a viewer's camera (docs/design.md §3.8), without any
//! GUI: which camera the viewport needs, and which NDF serves it this frame.
//! The desktop viewer, `ndfi serve`'s page and the notebook widget all
//! drive it.
//!
//! * A new camera (orbit, zoom in past the NDF's size, another window)
//!   starts a new NDF and samples its first round (one sample a pixel) in
//!   the frame that needs it.
//! * While the camera rests, one more round a frame until converged.
//! * Shading inputs never enter here: a relight, BRDF, environment,
//!   exposure or background change re-shades the NDF held.
//! * Zooming out (the same view at a smaller size of the same aspect) is
//!   shaded at once from the held NDF's mips ([`LiveNdf::serves`]). Once the camera rests there, the NDF of exactly that camera
//!   is sampled beside it and replaces it when converged, so that the image
//!   at rest is always the one `ndfi render --method ndf` writes for the
//!   printed line (a mip shaded at another size is not).

pub mod particles;
pub mod session;
pub mod shading;
pub mod state;

use std::sync::{Arc, OnceLock};
use std::time::Instant;

use crate::math::Image;
use crate::ndf::{LiveNdf, LiveParams, MipChoice, UP};
use crate::particles::BoundingSphere;
use crate::raycast::{AoMethod, AoParams, Camera, Scene, SceneAo, ViewBasis};
use crate::shade::{Brdf, Lighting};
use crate::spec::AzEl;

/// The part of the billboard the viewport shows, as an orthographic camera:
/// `width × height` shaded pixels (zoom and pan as `ndfi render`'s, pan 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    pub width: u32,
    pub height: u32,
    /// `ndfi render --zoom`: the shorter side spans `2R/zoom`.
    pub zoom: f64,
    /// Size on screen in physical pixels (the shaded size unless `--max-res`
    /// capped it; the texture is then magnified).
    pub display: [f64; 2],
}

/// The window for a billboard (the framed `2R` square) `bill` physical
/// pixels wide, centred in a pane of `pane` physical pixels: the part of the
/// billboard inside the pane, at one shaded pixel per screen pixel up to
/// `max_res` a side. While the billboard fits, it is the whole square at
/// zoom 1 (`ndfi render --res W`); zoomed in past the pane it is the
/// visible rectangle, at the zoom that keeps the billboard's scale.
pub fn window(bill: f64, pane: [f64; 2], max_res: u32) -> Window {
    let side = |v: f64| (v.round().max(1.0)) as u32;
    let (b, w, h) = (side(bill), side(bill.min(pane[0])), side(bill.min(pane[1])));
    let (zoom, (w, h)) = if w == b && h == b {
        (1.0, (b, b))
    } else {
        (b as f64 / w.min(h) as f64, (w, h))
    };
    let display = [w as f64, h as f64];
    let max_res = max_res.max(1);
    let (w, h) = if w.max(h) > max_res {
        let k = max_res as f64 / w.max(h) as f64;
        (
            side(w as f64 * k).min(max_res),
            side(h as f64 * k).min(max_res),
        )
    } else {
        (w, h)
    };
    Window {
        width: w,
        height: h,
        zoom,
        display,
    }
}

/// The camera `ndfi render --method ndf --res W --height H --zoom Z --view
/// AZ,EL` builds (`--up 0,0,1`, no pan), framed by `frame`.
pub fn camera(frame: BoundingSphere, view: AzEl, win: &Window) -> Camera {
    let basis = ViewBasis::from_direction(view.direction(), UP);
    let mut cam = Camera::ortho(frame, basis, win.width, win.height);
    if let Camera::Ortho(c) = &mut cam {
        c.zoom = win.zoom;
    }
    cam
}

/// Most bytes one live NDF of the viewer may hold (two are held for a
/// moment after a zoom-out: the one shaded and the exact one beside it).
pub const MAX_NDF_BYTES: u64 = 2 << 30;

/// The largest shaded side up to `max_res` whose square live NDF with
/// `params` (coloured or not, occluded or not) fits [`MAX_NDF_BYTES`]
/// ([`LiveNdf::bytes_for`]).
pub fn max_side(max_res: u32, params: &LiveParams, colored: bool, occluded: bool) -> u32 {
    let frame = BoundingSphere {
        center: crate::math::Vec3::ZERO,
        radius: 1.0,
    };
    let bytes = |side: u32| {
        let cam = camera(
            frame,
            AzEl { az: 0.0, el: 0.0 },
            &window(side as f64, [side as f64; 2], side),
        );
        LiveNdf::bytes_for(&cam, params, colored, occluded)
    };
    let mut side = max_res.max(1);
    while side > 1 && bytes(side) > MAX_NDF_BYTES {
        side = (side as f64 * 0.97) as u32;
    }
    side
}

/// What one [`LiveView::update`] sampled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Work {
    /// Nothing: the held NDF serves the camera as it is.
    None,
    /// A new camera: a new NDF and its first round.
    NewView,
    /// The next round of the held NDF (`round` of `of`).
    Refine { round: usize, of: usize },
    /// The same view at a smaller size: shaded from the held NDF's mips.
    Mips,
    /// At rest on a zoomed-out camera: a round of the NDF of exactly that
    /// camera, sampled beside the held one (which it replaces, `swapped`,
    /// once converged).
    Exact {
        round: usize,
        of: usize,
        swapped: bool,
    },
}

impl Work {
    /// Whether the shaded image changes with this work (apart from the
    /// camera size, which the caller sees itself).
    pub fn changes_image(&self) -> bool {
        match self {
            Work::None | Work::Mips => false,
            Work::NewView | Work::Refine { .. } => true,
            Work::Exact { swapped, .. } => *swapped,
        }
    }

    /// A short name for `--frame-times`.
    pub fn name(&self) -> &'static str {
        match self {
            Work::None => "reshade",
            Work::NewView => "view",
            Work::Refine { .. } => "refine",
            Work::Mips => "mips",
            Work::Exact { .. } => "exact",
        }
    }
}

/// The particles' scene and the live NDF that serves the viewport.
pub struct LiveView {
    /// Shared by every view of the same data (each tab of `ndfi serve`).
    scene: Arc<Scene>,
    params: LiveParams,
    /// The NDF shaded.
    held: Option<LiveNdf>,
    /// The NDF of exactly a zoomed-out camera that `held` serves by mips.
    exact: Option<LiveNdf>,
    /// The camera of the last update (rest detection).
    last: Option<Camera>,
    /// Bumped whenever `held`'s content changes.
    version: u64,
    /// Milliseconds the last update spent sampling.
    pub sample_ms: f64,
    /// Every particle's albedo, when the colours vary.
    albedo: Option<std::sync::Arc<[[f32; 3]]>>,
    /// The colour every particle has, when they share one (white otherwise).
    tint: [f32; 3],
    /// Ambient occlusion of the NDFs, when on.
    ao: Option<SceneAo>,
    /// The buffers of another size, kept for the way back (a served
    /// view's smaller moving frames and its full resting ones, a window
    /// resized and back): at most one NDF beside the held one.
    spare: Option<LiveNdf>,
    /// The fast occlusion, precomputed the first time any view of the
    /// scene switches it on (seconds at millions of particles) and kept.
    fast: Arc<OnceLock<SceneAo>>,
}

/// How the particles' colours reach the live NDF (docs/design.md §3.9):
/// every particle's albedo where colours vary, else the one colour they
/// share as a tint ([`colors_from`]).
pub type Colors = (Option<std::sync::Arc<[[f32; 3]]>>, [f32; 3]);

/// [`Colors`] of every particle's `albedo`: a tint where all are one
/// colour (`crate::particles::uniform_rgb`, the rule of every renderer).
pub fn colors_from(albedo: Vec<[f32; 3]>) -> Colors {
    match crate::particles::uniform_rgb(albedo.iter().copied()) {
        Some(tint) => (None, tint),
        None => (Some(albedo.into()), [1.0; 3]),
    }
}

impl LiveView {
    pub fn new(scene: impl Into<Arc<Scene>>, params: LiveParams) -> LiveView {
        LiveView {
            scene: scene.into(),
            params,
            held: None,
            exact: None,
            last: None,
            version: 0,
            sample_ms: 0.0,
            albedo: None,
            tint: [1.0; 3],
            ao: None,
            fast: Arc::default(),
            spare: None,
        }
    }

    /// Another view of the same scene, colours and parameters, with no
    /// NDF yet and occlusion off: the scene and the occlusion precompute
    /// are shared, not copied.
    pub fn share(&self) -> LiveView {
        LiveView {
            scene: self.scene.clone(),
            params: self.params,
            held: None,
            exact: None,
            last: None,
            version: 0,
            sample_ms: 0.0,
            albedo: self.albedo.clone(),
            tint: self.tint,
            ao: None,
            fast: self.fast.clone(),
            spare: None,
        }
    }

    /// Before a new camera: when the held NDF is of another size, the
    /// spare one of the camera's size (if any) takes its place, and the
    /// held one becomes the spare, so that alternating between two sizes
    /// allocates nothing after the first time.
    fn keep_buffers_for(&mut self, cam: &Camera) {
        let size = (cam.width(), cam.height());
        let fits = |l: &LiveNdf| (l.camera().width(), l.camera().height()) == size;
        if self.held.as_ref().is_none_or(fits) {
            return;
        }
        let spare = self.spare.take().filter(fits);
        self.spare = self.held.take();
        self.held = spare;
    }

    /// Switches the fast ambient occlusion on or off: the NDFs held are
    /// dropped and the next update samples the view anew (its strength is
    /// a relight, the shading's `ao_strength`).
    pub fn set_occlusion(&mut self, on: bool) {
        if on == self.ao.is_some() {
            return;
        }
        self.ao = on.then(|| {
            let scene = &self.scene;
            self.fast
                .get_or_init(|| {
                    let params = AoParams {
                        method: AoMethod::Fast,
                        ..AoParams::default()
                    };
                    SceneAo::new(scene, params)
                })
                .clone()
        });
        self.held = None;
        self.exact = None;
        self.spare = None;
        self.version += 1;
    }

    /// Whether the live NDF carries ambient occlusion.
    pub fn is_occluded(&self) -> bool {
        self.ao.is_some()
    }

    /// Colours the live NDF with the particles' albedos (as `ndfi render
    /// --method ndf` does for data with colours).
    pub fn with_albedo(mut self, (albedo, tint): Colors) -> LiveView {
        self.albedo = albedo;
        self.tint = tint;
        self.held = None;
        self.exact = None;
        self.spare = None;
        self
    }

    /// Re-colours the particles (another `--color-by`): the NDFs held are
    /// dropped, as their colour sums are the old albedos', and the next
    /// update samples the view anew.
    pub fn set_albedo(&mut self, (albedo, tint): Colors) {
        self.albedo = albedo;
        self.tint = tint;
        self.held = None;
        self.exact = None;
        self.spare = None;
        self.version += 1;
    }

    /// Whether the live NDF is coloured.
    pub fn is_colored(&self) -> bool {
        self.albedo.is_some()
    }

    /// A new, unsampled NDF of `cam`, coloured if the data is.
    fn new_ndf(&self, cam: &Camera) -> LiveNdf {
        let live = LiveNdf::new(cam, &self.params);
        let live = match &self.albedo {
            Some(a) => live.with_albedo(a.clone()),
            None if self.tint != [1.0; 3] => live.with_tint(self.tint),
            None => live,
        };
        live.with_occlusion(self.ao.clone())
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn params(&self) -> &LiveParams {
        &self.params
    }

    /// The NDF shaded now.
    pub fn ndf(&self) -> Option<&LiveNdf> {
        self.held.as_ref()
    }

    /// Changes whenever the held NDF's content does.
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Whether the held NDF serves `cam` from its mips ([`LiveNdf::serves`]).
    fn serves(&self, cam: &Camera) -> bool {
        self.held
            .as_ref()
            .is_some_and(|live| live.serves(cam, &self.params))
    }

    /// Whether the image shaded for `cam` is final: the converged NDF of
    /// exactly `cam`, what `ndfi render --method ndf` computes.
    pub fn settled(&self, cam: &Camera) -> bool {
        self.held
            .as_ref()
            .is_some_and(|l| l.camera() == cam && l.converged())
    }

    /// Makes the NDF that serves `cam` ready for this frame (see the module
    /// docs); the camera rests when it equals the last update's.
    pub fn update(&mut self, cam: &Camera) -> Work {
        let resting = self.last.as_ref() == Some(cam);
        self.last = Some(*cam);
        let t0 = Instant::now();
        let work = self.step(cam, resting);
        self.sample_ms = match work {
            Work::None | Work::Mips => 0.0,
            _ => t0.elapsed().as_secs_f64() * 1e3,
        };
        if work.changes_image() {
            self.version += 1;
        }
        work
    }

    fn step(&mut self, cam: &Camera, resting: bool) -> Work {
        if !self.serves(cam) {
            self.exact = None;
            self.keep_buffers_for(cam);
            match &mut self.held {
                // An orbit: the same buffers (and bins), no allocation.
                Some(live) if live.params() == &self.params => live.retarget(cam),
                _ => self.held = Some(self.new_ndf(cam)),
            }
            let live = self.held.as_mut().expect("just set");
            live.refine(&self.scene);
            return Work::NewView;
        }
        let held = self.held.as_mut().expect("serves");
        if held.camera() == cam {
            self.exact = None;
            if resting && held.refine(&self.scene) {
                let (round, of) = held.progress();
                return Work::Refine { round, of };
            }
            return Work::None;
        }
        if !resting {
            return Work::Mips;
        }
        if self.exact.as_ref().is_some_and(|e| e.camera() != cam) {
            self.exact = None;
        }
        if self.exact.is_none() {
            self.exact = Some(self.new_ndf(cam));
        }
        let exact = self.exact.as_mut().expect("just set");
        exact.refine(&self.scene);
        let (round, of) = exact.progress();
        let swapped = exact.converged();
        if swapped {
            self.held = self.exact.take();
        }
        Work::Exact { round, of, swapped }
    }

    /// Shades the held NDF for `cam` into `out` (resized to the camera's
    /// size): `shade_into` with [`MipChoice::Auto`], as `ndfi render`.
    pub fn shade_into(&self, cam: &Camera, out: &mut Image, brdf: &dyn Brdf, lighting: &Lighting) {
        let (w, h) = (cam.width(), cam.height());
        if (out.width, out.height) != (w, h) {
            *out = Image::new(w, h, [0.0; 4]);
        }
        if let Some(live) = &self.held {
            live.shade_into(out, brdf, lighting, MipChoice::Auto);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::synth::SynthKind;
    use crate::spec::ShadeSpec;

    #[test]
    fn memory_caps_the_side_only_for_huge_bins() {
        let p = |bins| LiveParams {
            bins,
            ..LiveParams::default()
        };
        assert_eq!(max_side(1024, &p(8), false, false), 1024);
        assert_eq!(max_side(1024, &p(16), false, false), 1024);
        let s = max_side(1024, &p(64), false, false);
        assert!((200..1024).contains(&s), "{s}");
        // Colour quadruples the bytes, so it caps sooner.
        assert_eq!(max_side(1024, &p(8), true, false), 1024);
        assert!(max_side(1024, &p(16), true, false) < 1024);
    }

    #[test]
    fn window_is_the_square_while_it_fits_and_the_visible_part_beyond() {
        let w = window(300.4, [540.0, 560.0], 1024);
        assert_eq!((w.width, w.height, w.zoom), (300, 300, 1.0));
        // Zoomed in past the pane's width: the visible 540×560 at 810/540.
        let w = window(810.0, [540.0, 560.0], 1024);
        assert_eq!((w.width, w.height, w.zoom), (540, 560, 1.5));
        assert_eq!(w.display, [540.0, 560.0]);
        // Capped by --max-res: fewer pixels, the same world window.
        let w = window(2000.0, [1600.0, 1000.0], 800);
        assert_eq!((w.width, w.height, w.zoom), (800, 500, 2.0));
        assert_eq!(w.display, [1600.0, 1000.0]);
        let w = window(0.2, [540.0, 560.0], 1024);
        assert_eq!((w.width, w.height), (1, 1));
    }

    fn view() -> LiveView {
        let set = SynthKind::parse("sphere-checker", 3000)
            .unwrap()
            .generate(5);
        let params = LiveParams {
            bins: 4,
            spp: 4,
            ..LiveParams::default()
        };
        LiveView::new(Scene::new(&set), params)
    }

    fn cam(lv: &LiveView, az: f64, w: &Window) -> Camera {
        camera(lv.scene().frame(), AzEl { az, el: 20.0 }, w)
    }

    /// Level 0 of `ndf`, as bits.
    fn level0_bits(ndf: &LiveNdf) -> Vec<u32> {
        ndf.level(0).unwrap().iter().map(|v| v.to_bits()).collect()
    }

    fn level0(lv: &LiveView) -> Vec<u32> {
        level0_bits(lv.ndf().unwrap())
    }

    #[test]
    fn orbit_samples_one_round_rest_refines_to_the_one_shot_ndf() {
        let mut lv = view();
        let win = window(40.0, [60.0, 50.0], 1024);
        let (a, b) = (cam(&lv, 30.0, &win), cam(&lv, 32.0, &win));
        assert_eq!(lv.update(&a), Work::NewView);
        assert_eq!(lv.update(&b), Work::NewView);
        assert_eq!(lv.ndf().unwrap().progress(), (1, 3));
        assert_eq!(lv.update(&b), Work::Refine { round: 2, of: 3 });
        assert_eq!(lv.update(&b), Work::Refine { round: 3, of: 3 });
        assert!(lv.settled(&b));
        let v = lv.version();
        assert_eq!(lv.update(&b), Work::None);
        assert_eq!(lv.version(), v, "a converged NDF is never resampled");
        assert_eq!(level0(&lv), one_shot_level0(&lv, &b));
    }

    /// Level 0 of the one-shot NDF of `cam`, as bits.
    fn one_shot_level0(lv: &LiveView, cam: &Camera) -> Vec<u32> {
        level0_bits(&LiveNdf::sample(lv.scene(), cam, lv.params()))
    }

    #[test]
    fn zoom_out_shades_mips_then_resamples_exactly_at_rest_zoom_in_resamples() {
        let mut lv = view();
        let big = window(48.0, [60.0, 60.0], 1024);
        let small = window(20.0, [60.0, 60.0], 1024);
        let (b, s) = (cam(&lv, 10.0, &big), cam(&lv, 10.0, &small));
        while lv.update(&b) != Work::None {}
        let v = lv.version();
        // Zooming out: the held NDF's mips, nothing sampled.
        assert_eq!(lv.update(&s), Work::Mips);
        assert_eq!(lv.ndf().unwrap().camera(), &b);
        assert_eq!(lv.version(), v);
        assert!(!lv.settled(&s));
        let spec = ShadeSpec::default();
        let lighting = spec.lighting(b.basis(), crate::image::read_image).unwrap();
        let glyph = spec.glyph();
        let mut img = Image::new(1, 1, [0.0; 4]);
        lv.shade_into(&s, &mut img, glyph.brdf(), &lighting);
        assert_eq!((img.width, img.height), (20, 20));
        // At rest: the exact NDF, beside the held one until converged.
        let mut rounds = 0;
        loop {
            match lv.update(&s) {
                Work::Exact { swapped, .. } => {
                    rounds += 1;
                    if swapped {
                        break;
                    }
                    assert_eq!(lv.ndf().unwrap().camera(), &b);
                }
                w => panic!("unexpected {w:?}"),
            }
        }
        assert_eq!(rounds, 3);
        assert!(lv.settled(&s));
        assert_eq!(level0(&lv), one_shot_level0(&lv, &s));
        // Zooming back in past the held size resamples at the new size.
        assert_eq!(lv.update(&b), Work::NewView);
        assert_eq!(lv.ndf().unwrap().camera(), &b);
    }
}

#[cfg(test)]
mod occlusion_tests {
    use super::*;
    use crate::ndf::Channel;
    use crate::particles::synth::SynthKind;
    use crate::raycast::ColorSource;

    /// The toggle resamples: on, the converged NDF is `ndfi render --method
    /// ndf --ao fast`'s bit for bit; off again, the plain one.
    #[test]
    fn the_occlusion_toggle_gives_the_clis_occluded_ndf() {
        let set = SynthKind::parse("slab", 4000).unwrap().generate(2);
        let params = LiveParams {
            bins: 4,
            spp: 2,
            ..LiveParams::default()
        };
        let mut lv = LiveView::new(Scene::new(&set), params);
        let win = window(32.0, [32.0, 32.0], 1024);
        let cam = camera(lv.scene().frame(), AzEl { az: 30.0, el: 35.0 }, &win);
        let converge = |lv: &mut LiveView| while lv.update(&cam) != Work::None {};
        converge(&mut lv);
        let plain: Vec<f32> = lv.ndf().unwrap().level(0).unwrap().to_vec();
        let v = lv.version();
        lv.set_occlusion(true);
        assert!(lv.is_occluded() && lv.version() > v);
        converge(&mut lv);
        let ao = SceneAo::new(
            lv.scene(),
            AoParams {
                method: AoMethod::Fast,
                ..AoParams::default()
            },
        );
        let cli =
            LiveNdf::of_scene(lv.scene(), &cam, &params, &ColorSource::White, Some(&ao)).unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let held = lv.ndf().unwrap();
        let sums = |n: &LiveNdf| bits(n.level_channel(Channel::Occlusion, 0).unwrap());
        assert_eq!(sums(held), sums(&cli));
        assert!(
            sums(held) != bits(held.level(0).unwrap()),
            "something is occluded"
        );
        lv.set_occlusion(false);
        converge(&mut lv);
        assert!(lv.ndf().unwrap().occlusion().is_none());
        assert_eq!(bits(lv.ndf().unwrap().level(0).unwrap()), bits(&plain));
    }
}
