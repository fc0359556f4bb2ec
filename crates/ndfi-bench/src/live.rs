//! The live NDF: the first image after one round, the converged NDF, the
//! relight, side by side with the ground truth of the same samples.

use anyhow::Result;
use ndfi::math::Image;
use ndfi::ndf::{LiveNdf, LiveParams, MipChoice};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render as render_direct, Camera, ColorSource, Scene, ViewBasis};
use ndfi::shade::{Brdf, DirectionalLight, EnvLight, EnvMap, Lighting, Phong};

use crate::data::{gas, shell};
use crate::report::{median, time_runs, Figure, Section, Target, MIB};
use crate::{Ctx, Which};

fn lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 50.0, [2.0, 1.8, 1.5])],
        [0.02; 3],
        [0.0; 4],
    )
    .with_env(EnvLight::new(EnvMap::Cube, 0.7, 15.0))
}

/// `cam` orbited by `deg` degrees of azimuth about the frame's up axis.
fn turned(cam: &Camera, deg: f64) -> Camera {
    let omega = cam.basis().omega;
    let (az, el) = (
        omega.y.atan2(omega.x).to_degrees() + deg,
        omega.z.clamp(-1.0, 1.0).asin().to_degrees(),
    );
    let basis = ViewBasis::from_az_el(az, el);
    match cam {
        Camera::Ortho(c) => Camera::ortho(c.frame, basis, c.width, c.height),
        Camera::Perspective(c) => {
            Camera::perspective(c.frame, basis, c.distance, c.fov_y_deg, c.width, c.height)
        }
    }
}

/// Milliseconds of each run.
fn ms(secs: &[f64]) -> Vec<f64> {
    secs.iter().map(|t| t * 1e3).collect()
}

/// One camera's figures: first round, converged one-shot, every round
/// progressively, relight, and the ground truth of the same samples.
fn camera_figures(
    s: &mut Section,
    label: &str,
    scene: &Scene,
    cam: &Camera,
    runs: usize,
    at_target: bool,
) {
    let params = LiveParams::default();
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    let light = lighting();
    let (w, h) = (cam.width(), cam.height());
    let shade =
        |live: &LiveNdf, out: &mut Image| live.shade_into(out, &brdf, &light, MipChoice::Auto);
    let mut img = Image::new(w, h, [0.0; 4]);
    let (cold, _) = time_runs(runs, || {
        let mut live = LiveNdf::new(cam, &params);
        live.refine(scene);
        shade(&live, &mut img);
    });
    s.push(Figure::new(
        format!("{label}: first image, new NDF (round 1, 1 spp) + shade"),
        "ms",
        ms(&cold),
    ));
    // An orbit: each frame a camera 1° on, the NDF's buffers reused.
    let mut live = LiveNdf::new(cam, &params);
    let mut step = 0.0;
    let (orbit, _) = time_runs(runs, || {
        step += 1.0;
        live.retarget(&turned(cam, step));
        live.refine(scene);
        shade(&live, &mut img);
    });
    s.push(
        Figure::new(
            format!("{label}: first image after a camera change (buffers reused) + shade"),
            "ms",
            ms(&orbit),
        )
        .target_if(at_target, Target::AtMost(30.0)),
    );
    let (sample, live) = time_runs(runs, || LiveNdf::sample(scene, cam, &params));
    let (shades, _) = time_runs(runs, || shade(&live, &mut img));
    let converged: Vec<f64> = sample.iter().zip(&shades).map(|(a, b)| a + b).collect();
    s.push(
        Figure::new(
            format!("{label}: converged 4×4 (one pass) + shade"),
            "ms",
            ms(&converged),
        )
        .target_if(at_target, Target::AtMost(150.0)),
    );
    let (progressive, _) = time_runs(runs, || {
        let mut live = LiveNdf::new(cam, &params);
        while live.refine(scene) {
            shade(&live, &mut img);
        }
    });
    s.push(Figure::new(
        format!("{label}: every round, each shaded (1, 2×2, 4×4)"),
        "ms",
        ms(&progressive),
    ));
    s.push(
        Figure::new(
            format!("{label}: relight (shade only)"),
            "fps",
            shades.iter().map(|t| 1.0 / t).collect(),
        )
        .target_if(at_target, Target::AtLeast(100.0)),
    );
    let (truth, _) = time_runs(runs, || {
        render_direct(
            scene,
            cam,
            params.spp,
            &brdf as &dyn Brdf,
            &light,
            ColorSource::White,
        )
    });
    s.push(Figure::new(
        format!("{label}: ground truth render, the same 4×4 samples"),
        "ms",
        ms(&truth),
    ));
    let ratio = median(&sample) / median(&truth);
    let mut f = Figure::once(
        format!("{label}: live sampling / ground-truth render"),
        "×",
        ratio,
    );
    if at_target {
        f.target = Some(Target::AtMost(1.3));
    }
    s.push(f);
    s.note(format!(
        "{label}: NDF {:.0} MiB ({} levels)",
        live.memory_bytes() as f64 / MIB,
        live.level_sizes().len()
    ));
}

/// The live NDF at 512², B 8, S 4 on the 1M slab, gas and shell.
pub fn live(ctx: &Ctx) -> Result<Vec<Section>> {
    let runs = ctx.runs(Which::Live);
    let n = ctx.size(1_000_000, 200_000);
    let res = ctx.size(512, 256);
    let full = !ctx.quick;
    type MakeSet = Box<dyn Fn() -> Result<ParticleSet>>;
    let sets: [(&str, MakeSet); 3] = [
        (
            "slab",
            Box::new(move || Ok(SynthKind::parse("slab", n)?.generate(1))),
        ),
        ("gas", Box::new(move || Ok(gas(n)))),
        ("shell", Box::new(move || Ok(shell(n)))),
    ];
    let mut out = Vec::new();
    for (name, make) in sets {
        let set = make()?;
        let (builds, scene) = time_runs(1, || Scene::new(&set));
        let mut s = Section::new(format!(
            "live: {} {name} particles, {res}², B 8, S 4, equal-area",
            set.len()
        ));
        let basis = ViewBasis::from_az_el(30.0, 20.0);
        let ortho = Camera::ortho(scene.frame(), basis, res, res);
        camera_figures(&mut s, "ortho", &scene, &ortho, runs, full);
        let f = scene.frame();
        let persp = Camera::perspective(f, basis, 3.0 * f.radius, 40.0, res, res);
        camera_figures(&mut s, "perspective 40°", &scene, &persp, runs, false);
        s.note(format!(
            "scene build {:.2} s (once per dataset); view 30,20; Phong + 1 light + cube environment; targets apply to the orthographic 1M rows",
            builds[0]
        ));
        out.push(s);
    }
    Ok(out)
}

/// The converged live NDF of the 48M slab at 512², B 8, S 4 (slow).
pub fn live_slab(ctx: &Ctx) -> Result<Section> {
    let runs = ctx.runs(Which::LiveSlab);
    let n = ctx.size(48_000_000, 2_000_000);
    let set = SynthKind::parse("slab", n)?.generate(1);
    let (builds, scene) = time_runs(1, || Scene::new(&set));
    let mut s = Section::new(format!(
        "live-slab: {} slab particles, 512², B 8, S 4",
        set.len()
    ));
    let params = LiveParams::default();
    let mut secs = Vec::new();
    for (k, (az, el)) in [(30.0, 20.0), (77.0, 41.0), (143.0, -12.0)]
        .into_iter()
        .cycle()
        .take(runs.max(3))
        .enumerate()
    {
        let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(az, el), 512, 512);
        let (t, _) = time_runs(1, || LiveNdf::sample(&scene, &cam, &params));
        secs.push(t[0]);
        let _ = k;
    }
    s.push(
        Figure::new("converged 512² 4×4, per view", "s", secs)
            .target_if(!ctx.quick, Target::AtMost(2.0)),
    );
    s.note(format!(
        "views 30,20 / 77,41 / 143,-12 in turn; scene build {:.1} s (once)",
        builds[0]
    ));
    Ok(s)
}
