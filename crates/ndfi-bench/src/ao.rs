//! Ambient occlusion (docs/design.md §4.10): the fast estimate's
//! precompute and its error against the reference rays on four kinds of
//! data, the live NDF and the bake with and without it.

use anyhow::Result;
use ndfi::math::{Image, SplitMix64};
use ndfi::ndf::{bake_views, BakeParams, LiveNdf, LiveParams, MipChoice};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::{
    render_occluded, AoMethod, AoParams, Camera, ColorSource, FastAo, FastAoParams, Scene, SceneAo,
    ViewBasis, DEFAULT_AO_RAYS,
};
use ndfi::shade::{DirectionalLight, EnvLight, Lambert, Lighting};

use crate::data::{gas, shell};
use crate::report::{median, time_runs, Figure, Section, Target};
use crate::{Ctx, Which};

fn params(method: AoMethod, rays: u32) -> AoParams {
    AoParams {
        method,
        rays,
        distance: f32::INFINITY,
    }
}

/// A protein-like chain: a random walk of 1.5-unit steps confined to a
/// ball, atoms of radius 1.5–1.9 (carbon to oxygen), dense like a globule.
/// Synthetic: no protein file is bundled.
pub(crate) fn globule(n: usize) -> ParticleSet {
    let mut rng = SplitMix64::new(5);
    let ball = 1.2 * (n as f64).cbrt() * 1.5;
    let mut p = [0.0f64; 3];
    let mut pos = Vec::with_capacity(n);
    let mut radius = Vec::with_capacity(n);
    for _ in 0..n {
        let d = rng.next_unit_vector();
        let mut q = [p[0] + 1.5 * d.x, p[1] + 1.5 * d.y, p[2] + 1.5 * d.z];
        let r2: f64 = q.iter().map(|v| v * v).sum();
        if r2 > ball * ball {
            // Turn back towards the centre.
            q = [p[0] - 1.5 * d.x, p[1] - 1.5 * d.y, p[2] - 1.5 * d.z];
        }
        p = q;
        pos.push(p.map(|v| v as f32));
        radius.push(1.5 + 0.4 * rng.next_f64() as f32);
    }
    let mut set = ParticleSet::from_positions(&pos, 1.5);
    set.radius = Some(radius);
    set
}

/// White furnace: Lambert 1 under a unit uniform environment, nothing else,
/// a black background: each pixel is the coverage-weighted mean `A`.
fn furnace() -> Lighting {
    Lighting::new(vec![], [0.0; 3], [0.0; 4]).with_env(EnvLight::white())
}

/// The occlusion image of `scene` seen from az,el 30,20 at `res`², 2×2
/// samples a pixel.
fn occlusion_image(scene: &Scene, ao: &SceneAo, res: u32) -> Image {
    let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(30.0, 20.0), res, res);
    let white = Lambert { albedo: [1.0; 3] };
    let occ = ao.occlusion(scene);
    render_occluded(
        scene,
        &cam,
        2,
        &white,
        &furnace(),
        ColorSource::White,
        Some(&occ),
    )
}

/// PSNR (peak 1) over RGB of linear floats.
fn psnr(a: &Image, b: &Image) -> f64 {
    let mse: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum::<f64>()
        / (3 * a.pixels.len()) as f64;
    -10.0 * mse.log10()
}

fn ms(secs: &[f64]) -> Vec<f64> {
    secs.iter().map(|t| t * 1e3).collect()
}

pub fn ao(ctx: &Ctx) -> Result<Vec<Section>> {
    let runs = ctx.runs(Which::Ao);
    let n = ctx.size(1_000_000, 100_000);
    let full = n == 1_000_000;
    let slab = SynthKind::parse("slab", n)?.generate(1);
    let scene = Scene::new(&slab);
    let mut pre = Section::new(format!("ao: fast occlusion, {n}-particle slab"));
    let (t, fast) = time_runs(runs, || FastAo::build(&scene, &FastAoParams::default()));
    pre.push(
        Figure::new("precompute (K 32 views, 1.5 px a radius)", "s", t)
            .target_if(full, Target::AtMost(1.0)),
    );
    pre.push(Figure::once(
        "  memory",
        "MiB",
        fast.memory_bytes() as f64 / (1u64 << 20) as f64,
    ));
    pre.note(format!(
        "views of {}² pixels; 18 bytes a particle (bands 0–2 as 9 i16)",
        fast.resolution()
    ));

    // Error against the reference, on data none of the defaults were tuned on.
    let m = ctx.size(100_000, 20_000);
    let res = ctx.size(256, 128);
    let mut err = Section::new(format!(
        "ao: fast against 256 reference rays, {m} particles, occlusion images {res}², 2×2 spp"
    ));
    let kinds: [(&str, ParticleSet); 4] = [
        ("slab", SynthKind::parse("slab", m)?.generate(3)),
        ("gas", gas(m)),
        ("shell", shell(m)),
        ("protein-like globule", globule(m)),
    ];
    for (name, set) in &kinds {
        let s = Scene::new(set);
        let reference = occlusion_image(&s, &SceneAo::new(&s, params(AoMethod::Rays, 256)), res);
        for (label, p) in [
            ("fast", params(AoMethod::Fast, DEFAULT_AO_RAYS)),
            ("16 rays", params(AoMethod::Rays, 16)),
        ] {
            let img = occlusion_image(&s, &SceneAo::new(&s, p), res);
            err.push(Figure::once(
                format!("{name}: {label}"),
                "dB",
                psnr(&img, &reference),
            ));
        }
    }
    err.note("PSNR of the coverage-weighted mean A per pixel (white furnace, black background)");

    // The live NDF at 512²: per round and converged, with and without.
    let mut live = Section::new(format!("ao: live NDF, {n}-particle slab, 512², B 8, S 4"));
    let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(30.0, 35.0), 512, 512);
    let lp = LiveParams::default();
    let with = SceneAo::new(&scene, params(AoMethod::Fast, DEFAULT_AO_RAYS));
    let light = Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 50.0, [1.5; 3])],
        [0.05; 3],
        [0.0; 4],
    )
    .with_env(EnvLight::white());
    let brdf = Lambert { albedo: [0.8; 3] };
    let mut pair = |what: &str, f: &dyn Fn(Option<&SceneAo>) -> LiveNdf| {
        let (off, _) = time_runs(runs, || f(None));
        let (on, ndf) = time_runs(runs, || f(Some(&with)));
        let ratio = median(&on) / median(&off);
        live.push(Figure::new(format!("{what}, no AO"), "ms", ms(&off)));
        live.push(Figure::new(format!("{what}, fast AO"), "ms", ms(&on)));
        live.push(
            Figure::once(format!("  {what}: fast AO / none"), "×", ratio)
                .target_if(full, Target::AtMost(1.3)),
        );
        ndf
    };
    pair("first round (1 spp)", &|ao| {
        let mut l = LiveNdf::new(&cam, &lp).with_occlusion(ao.cloned());
        l.refine(&scene);
        l
    });
    let converged = pair("converged (4×4 spp)", &|ao| {
        let mut l = LiveNdf::new(&cam, &lp).with_occlusion(ao.cloned());
        l.converge(&scene);
        l
    });
    let plain = {
        let mut l = LiveNdf::new(&cam, &lp);
        l.converge(&scene);
        l
    };
    let mut img = Image::new(512, 512, [0.0; 4]);
    for (label, ndf) in [("no AO", &plain), ("fast AO", &converged)] {
        let (t, _) = time_runs(runs, || {
            ndf.shade_into(&mut img, &brdf, &light, MipChoice::Auto)
        });
        live.push(Figure::new(
            format!("relight (re-shade), {label}"),
            "ms",
            ms(&t),
        ));
    }
    live.note("the fast precompute is once per dataset (above) and not in these times");

    // The bake, with and without.
    let mut bake = Section::new(format!(
        "ao: bake, {n}-particle slab, the defaults (W 256, V 8, B 8, S 4; W 64 with --quick)"
    ));
    let bp = BakeParams {
        res: ctx.size(256, 64),
        ..BakeParams::default()
    };
    let mut t = Vec::new();
    for ao in [None, Some(params(AoMethod::Fast, DEFAULT_AO_RAYS))] {
        let p = BakeParams { ao, ..bp.clone() };
        let (secs, _) = time_runs(runs, || {
            bake_views(&scene, &p, None, &mut |_, _| Ok(()), &|_, _| {}).expect("bake")
        });
        let label = if ao.is_some() {
            "fast AO (precompute included)"
        } else {
            "no AO"
        };
        bake.push(Figure::new(format!("bake, {label}"), "s", secs.clone()));
        t.push(median(&secs));
    }
    bake.push(
        Figure::once("  fast AO / none", "×", t[1] / t[0]).target_if(full, Target::AtMost(1.3)),
    );
    Ok(vec![pre, err, live, bake])
}
