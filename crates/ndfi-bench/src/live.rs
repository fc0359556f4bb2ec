//! The live NDF: the first image after one round, the converged NDF, the
//! relight, side by side with the ground truth of the same samples.

use anyhow::Result;
use ndfi::math::Image;
use ndfi::ndf::{LiveNdf, LiveParams, MipChoice};
use ndfi::particles::mmpld::{self, WriteOptions};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render as render_direct, Camera, ColorSource, Scene, ViewBasis};
use ndfi::shade::{Brdf, DirectionalLight, EnvLight, EnvMap, Lighting, Phong};

use crate::data::{gas, shell};
use crate::report::{median, run_process, time_runs, Figure, Section, Target, MIB};
use crate::{Ctx, Scratch, Which};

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

/// `ndfi render --method ndf` against the ground truth of the same samples
/// (`--spp 4`), whole processes at 512² (reading, scene, sampling, shading,
/// PNG), interleaved, with each process's own peak RSS. Particles that
/// share one colour are a tint (docs/design.md §3.9), so the live NDF of such
/// a file costs what an uncoloured one does: the target is 1.1× the ground
/// truth. Per-particle colours carry per-bin sums and are shown for scale.
pub fn live_process(ctx: &Ctx) -> Result<Section> {
    let runs = ctx.runs(Which::LiveProcess);
    let n = ctx.size(1_000_000, 100_000);
    let res = ctx.size(512, 128).to_string();
    let dir = Scratch::new("live-process")?;
    let write = |name: &str, set: &ParticleSet| -> Result<()> {
        mmpld::write(&dir.path(name), set, &WriteOptions::default())?;
        Ok(())
    };
    // `ndfi gen gas`: one list, written with MMPLD's white global colour.
    let mut set = SynthKind::parse("gas", n)?.generate(1);
    write("gas.mmpld", &set)?;
    for l in &mut set.lists {
        l.color = Some([0.9, 0.3, 0.2, 1.0]);
    }
    write("red.mmpld", &set)?;
    set.color = Some(
        (0..set.len())
            .map(|i| [(i % 7) as f32 / 6.0, 0.5, (i % 3) as f32 / 2.0, 1.0])
            .collect(),
    );
    write("varying.mmpld", &set)?;
    let mut s = Section::new(format!(
        "live-process: ndfi render --method ndf vs the ground truth, {} gas particles, {res}², S 4, whole processes",
        set.len()
    ));
    drop(set);
    let exe = std::env::current_exe()?;
    let at_target = !ctx.quick;
    let cases: [(&str, &str, &[&str], bool); 4] = [
        ("one white list (ndfi gen gas)", "gas.mmpld", &[], true),
        ("one red list (a tint)", "red.mmpld", &[], true),
        ("--no-colors", "gas.mmpld", &["--no-colors"], true),
        (
            "a colour per particle (per-bin sums)",
            "varying.mmpld",
            &[],
            false,
        ),
    ];
    for (label, file, extra, uniform) in cases {
        let render = |method: &[&str]| {
            let mut c = std::process::Command::new(&exe);
            c.current_dir(dir.dir())
                .args(["render", file, "-o", "out.png", "--res", &res, "--spp", "4"])
                .args(method)
                .args(extra);
            run_process(c)
        };
        let (mut truth, mut ndf) = (Vec::new(), Vec::new());
        for _ in 0..runs {
            truth.push(render(&[])?);
            ndf.push(render(&["--method", "ndf"])?);
        }
        let secs = |v: &[(f64, u64)]| v.iter().map(|r| r.0).collect::<Vec<_>>();
        let mib = |v: &[(f64, u64)]| v.iter().map(|r| r.1 as f64 / MIB).collect::<Vec<_>>();
        let ratio: Vec<f64> = ndf.iter().zip(&truth).map(|(a, b)| a.0 / b.0).collect();
        s.push(Figure::new(
            format!("{label}: ground truth"),
            "s",
            secs(&truth),
        ));
        s.push(Figure::new("  live NDF", "s", secs(&ndf)));
        s.push(
            Figure::new("  live NDF / ground truth", "×", ratio)
                .target_if(at_target && uniform, Target::AtMost(1.1)),
        );
        s.push(Figure::new("  peak RSS, ground truth", "MiB", mib(&truth)));
        s.push(Figure::new("  peak RSS, live NDF", "MiB", mib(&ndf)));
    }
    s.note(format!(
        "each run is `ndfi render FILE -o out.png --res {res} --spp 4 [--method ndf]`, the two interleaved; peak RSS from wait4"
    ));
    Ok(s)
}
