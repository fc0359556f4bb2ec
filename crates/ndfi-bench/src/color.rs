//! Colour through the NDF: the bake with and without per-bin albedo sums,
//! the file size, and shading frame rates with colour.

use anyhow::Result;
use ndfi::ndf::{bake_views, render_imposter, BakeParams, Imposter, MipChoice, Repr, ViewInterp};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::Scene;
use ndfi::shade::{DirectionalLight, Lighting, Phong};

use crate::report::{median, time_runs, Figure, Section, Target, MIB};
use crate::{Ctx, Scratch, Which};

/// The shocked slab coloured per particle by height (a smooth ramp, as a
/// potential-energy colour coding would give).
fn coloured_slab(n: usize) -> Result<ParticleSet> {
    let mut set = SynthKind::parse("slab", n)?.generate(1);
    let (lo, hi) = set
        .z
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &z| {
            (a.min(z), b.max(z))
        });
    let span = (hi - lo).max(f32::MIN_POSITIVE);
    set.color = Some(
        set.z
            .iter()
            .map(|&z| {
                let t = (z - lo) / span;
                [t, 0.3, 1.0 - t, 1.0]
            })
            .collect(),
    );
    Ok(set)
}

/// Bake compute time with colour over without, file sizes, shading fps.
pub fn color(ctx: &Ctx) -> Result<Section> {
    let runs = ctx.runs(Which::Color);
    let n = ctx.size(1_000_000, 200_000);
    let (res, views) = ctx.size((256, 4), (128, 2));
    let set = coloured_slab(n)?;
    let mut s = Section::new(format!(
        "color: {} slab particles coloured per particle, W {res} V {views} B 8 S 4",
        set.len()
    ));
    let scene = Scene::new(&set);
    let albedo = set.albedos();
    let plain = BakeParams {
        res,
        views,
        source: "slab".into(),
        ..BakeParams::default()
    };
    let colored = BakeParams {
        color: true,
        ..plain.clone()
    };
    let compute = |p: &BakeParams| {
        time_runs(runs, || {
            let a = p.color.then_some(&albedo[..]);
            bake_views(&scene, p, a, &mut |_, _| Ok(()), &|_, _| {})
        })
        .0
    };
    let (t_plain, t_color) = (compute(&plain), compute(&colored));
    s.push(Figure::new("bake compute, no colour", "s", t_plain.clone()));
    s.push(Figure::new("bake compute, colour", "s", t_color.clone()));
    s.push(
        Figure::once(
            "colour / no colour",
            "×",
            median(&t_color) / median(&t_plain),
        )
        .target_if(!ctx.quick, Target::AtMost(1.5)),
    );
    let bytes = |p: &BakeParams| p.file_data_bytes().unwrap_or(0) as f64;
    s.push(Figure::once(
        "file data, colour / no colour",
        "×",
        bytes(&colored) / bytes(&plain),
    ));
    let dir = Scratch::new("color")?;
    // The sparse files (the default of `ndfi bake`), written: colour adds
    // three f32 sums to each stored entry, and forces the counts form.
    let mut sparse_bytes = Vec::new();
    for p in [&plain, &colored] {
        let p = BakeParams {
            repr: Repr::Sparse,
            ..p.clone()
        };
        let path = dir.path("sparse.ndf");
        let sum = ndfi::ndf::bake(&set, &p, &path, &|_, _| {})?;
        sparse_bytes.push(sum.file_bytes as f64);
        let _ = std::fs::remove_file(&path);
    }
    s.push(Figure::once(
        "sparse file, colour / no colour",
        "×",
        sparse_bytes[1] / sparse_bytes[0],
    ));
    s.note(format!(
        "files: dense f32 {:.1} / {:.1} MiB, sparse {:.1} / {:.1} MiB (no colour / colour)",
        bytes(&plain) / MIB,
        bytes(&colored) / MIB,
        sparse_bytes[0] / MIB,
        sparse_bytes[1] / MIB
    ));
    // Shading: one coloured file, its level-0 side and 512² through the mips.

    let path = dir.path("color.ndf");
    let p512 = BakeParams {
        res: ctx.size(512, 256),
        views: 1,
        ..colored.clone()
    };
    ndfi::ndf::bake(&set, &p512, &path, &|_, _| {})?;
    let sparse_path = dir.path("color-sparse.ndf");
    let sparse512 = BakeParams {
        repr: Repr::Sparse,
        ..p512.clone()
    };
    ndfi::ndf::bake(&set, &sparse512, &sparse_path, &|_, _| {})?;
    let imp = Imposter::open(&path)?;
    let omega = imp.info().view_grid().direction(0, 0);
    let light = Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 50.0, [2.0, 1.8, 1.5])],
        [0.02; 3],
        [0.0; 4],
    );
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    let side = p512.res;
    let sparse = Imposter::open(&sparse_path)?;
    for (imp, repr) in [(&imp, Repr::Dense), (&sparse, Repr::Sparse)] {
        let (secs, _) = time_runs(runs, || {
            render_imposter(
                imp,
                omega,
                side,
                &brdf,
                &light,
                MipChoice::Auto,
                ViewInterp::Nearest,
            )
        });
        s.push(
            Figure::new(
                format!("shade {side}² B 8 with colour, {}", repr.name()),
                "fps",
                secs.iter().map(|t| 1.0 / t).collect(),
            )
            .target_if(!ctx.quick, Target::AtLeast(60.0)),
        );
    }
    s.note("colour: per-particle RGB by height; the bake is the compute-only loop (no file), the same as `bake`'s compute figure");
    Ok(s)
}
