//! Ray casting, baking, NDF shading, volumes and image
//! metrics.

use anyhow::Result;
use ndfi::metrics::compare as compare_images;
use ndfi::ndf::{
    bake as bake_ndf, bake_views, render_imposter, view_camera, BakeParams, Dtype, Imposter,
    MipChoice, Repr, ViewInterp,
};
use ndfi::particles::synth::SynthKind;
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render as render_direct, Camera, ColorSource, Scene, ViewBasis};
use ndfi::shade::{DirectionalLight, EnvLight, EnvMap, Lambert, Lighting, Phong};
use ndfi::volume::{render_volume, TransferFunction, Volume, VolumeParams};
use rayon::prelude::*;
use std::time::Instant;

use crate::data::{gas, noisy, picture, shell};
use crate::report::{
    median, rates, reset_peak_rss, status_bytes, time_runs, Figure, Section, Target, MIB,
};
use crate::{Ctx, Scratch, Which};

/// Builds a dataset only when its figures are measured.
type MakeSet = Box<dyn Fn() -> ParticleSet>;

fn slab(n: usize) -> Result<ParticleSet> {
    Ok(SynthKind::parse("slab", n)?.generate(1))
}

/// Hits of one whole view: prepared once (included, as every consumer pays
/// it), then traced in parallel blocks of rows.
fn trace_view(scene: &Scene, cam: &Camera, s: u32) -> u64 {
    const BLOCK: u32 = 32;
    let sampler = scene.sampler(cam, s);
    (0..cam.height().div_ceil(BLOCK))
        .into_par_iter()
        .map(|b| {
            let rows = b * BLOCK..((b + 1) * BLOCK).min(cam.height());
            let mut n = 0u64;
            sampler.trace_rows(rows, &mut |_, _, hs| {
                n += hs.iter().filter(|h| h.is_some()).count() as u64
            });
            n
        })
        .sum()
}

/// BVH build, structure size, and rays/s ortho and perspective at 1 and
/// 16×16 spp, on 1M gas, 1M shell and a 10M slab.
pub fn raycast(ctx: &Ctx) -> Vec<Section> {
    let runs = ctx.runs(Which::Raycast);
    let m = 1_000_000;
    let slab_n = ctx.size(10_000_000, 1_000_000);
    let sets: [(&str, MakeSet); 3] = [
        ("1M gas", Box::new(move || gas(m))),
        ("1M sphere shell", Box::new(move || shell(m))),
        (
            if ctx.quick { "1M slab" } else { "10M slab" },
            Box::new(move || slab(slab_n).expect("slab is a known kind")),
        ),
    ];
    // Image sides: the targets', halved with --quick (rays/s barely depends on it).
    let (big, small, tiny) = ctx.size((1024, 256, 128), (512, 128, 64));
    let mut out = Vec::new();
    for (name, make) in sets {
        let set = make();
        // The rays/s targets are for the 1M gas and shell.
        let at_1m = set.len() == m && !name.ends_with("slab");
        let (builds, scene) = time_runs(runs.min(3), || Scene::new(&set));
        let data = set.len() as f64 * 16.0;
        let mut s = Section::new(format!("raycast: {name} ({} particles)", set.len()));
        s.push(Figure::new(
            "BVH build (Scene::new)",
            "ms",
            builds.iter().map(|t| t * 1e3).collect(),
        ));
        s.push(Figure::once(
            "  structure (scene.memory_bytes)",
            "MiB",
            scene.memory_bytes() as f64 / MIB,
        ));
        s.push(Figure::once(
            "  structure / particle data (xyz+r f32)",
            "×",
            scene.memory_bytes() as f64 / data,
        ));
        let frame = scene.frame();
        let b = ViewBasis::from_az_el(30.0, 20.0);
        let persp = |w| Camera::perspective(frame, b, 3.0 * frame.radius, 45.0, w, w);
        let cases = [
            ("ortho", big, 1, Camera::ortho(frame, b, big, big), 50.0),
            (
                "ortho",
                small,
                16,
                Camera::ortho(frame, b, small, small),
                50.0,
            ),
            ("perspective", big, 1, persp(big), 10.0),
            ("perspective", tiny, 16, persp(tiny), 10.0),
        ];
        let mut coverage = Vec::new();
        for (kind, w, spp, cam, target) in cases {
            let (secs, hits) = time_runs(runs, || trace_view(&scene, &cam, spp));
            let rays = (w as f64).powi(2) * (spp * spp) as f64;
            coverage.push(format!(
                "{kind} {w}² {spp}×{spp}: {:.3}",
                hits as f64 / rays
            ));
            s.push(
                Figure::new(
                    format!("{kind} {w}² {spp}×{spp} spp"),
                    "M rays/s",
                    rates(rays, &secs, 1e-6),
                )
                .target_if(at_1m, Target::AtLeast(target)),
            );
        }
        s.note(format!(
            "view az 30 el 20, sampler preparation included; hit fraction {}",
            coverage.join(", ")
        ));
        out.push(s);
    }
    out
}

fn bake_params(res: u32, views: u32, spp: u32) -> BakeParams {
    BakeParams {
        res,
        views,
        spp,
        source: "sphere-sawtooth".into(),
        ..BakeParams::default()
    }
}

/// Visible-normal samples per second, `V²·(W·S)² / time`, twice: compute
/// only (scene build, sampling, binning and mips, through the same
/// `bake_views` loop the file bake runs, with a consumer that drops every
/// view) and end to end (the file written and fsynced); dataset generation
/// excluded. The scaling rows vary one parameter on the compute figure.
pub fn bake(ctx: &Ctx) -> Result<Section> {
    let runs = ctx.runs(Which::Bake);
    let dir = Scratch::new("bake")?;
    let out = dir.path("bench.ndf");
    // The target's defaults; --quick keeps a smaller base.
    let (res, views, spp) = ctx.size((256, 8, 4), (128, 2, 2));
    let sizes = ctx.size(vec![1_000_000, 10_000_000], vec![1_000_000]);
    let mut s = Section::new(format!(
        "bake: W {res} V {views} B 8 S {spp} on sphere-sawtooth"
    ));
    let samples = |p: &BakeParams| (p.views as f64).powi(2) * ((p.res * p.spp) as f64).powi(2);
    let compute = |set: &ParticleSet, p: &BakeParams| -> Result<Vec<f64>> {
        let mut msps = Vec::new();
        for _ in 0..runs {
            let start = Instant::now();
            let scene = Scene::new(set);
            bake_views(&scene, p, None, &mut |_, _| Ok(()), &|_, _| {})?;
            msps.push(samples(p) / start.elapsed().as_secs_f64() / 1e6);
        }
        Ok(msps)
    };
    let end_to_end =
        |set: &ParticleSet, p: &BakeParams| -> Result<(Vec<f64>, ndfi::ndf::BakeSummary)> {
            let mut last = None;
            let mut msps = Vec::new();
            for _ in 0..runs {
                // A new file each run: replacing the last run's would time
                // the freeing of its blocks too (~0.6 s for 1.4 GB here).
                let _ = std::fs::remove_file(&out);
                let sum = bake_ndf(set, p, &out, &|_, _| {})?;
                msps.push(sum.samples as f64 / sum.seconds / 1e6);
                last = Some(sum);
            }
            Ok((msps, last.expect("runs ≥ 1")))
        };
    let base = bake_params(res, views, spp);
    for n in sizes {
        let set = SynthKind::parse("sphere-sawtooth", n)?.generate(1);
        let m = n / 1_000_000;
        let at_1m = n == 1_000_000 && !ctx.quick;
        let msps = compute(&set, &base)?;
        let base_msps = median(&msps);
        s.push(
            Figure::new(
                format!("{m}M compute: sampling + binning + mips, no file"),
                "M samples/s",
                msps,
            )
            .target_if(at_1m, Target::AtLeast(100.0)),
        );
        // Both representations in one run: the sparse default and dense.
        for repr in [Repr::Sparse, Repr::Dense] {
            let p = BakeParams {
                repr,
                ..base.clone()
            };
            let (msps, sum) = end_to_end(&set, &p)?;
            let secs = sum.samples as f64 / median(&msps) / 1e6;
            s.push(
                Figure::new(
                    format!("{m}M end-to-end {}: file written and fsynced", repr.name()),
                    "M samples/s",
                    msps,
                )
                .target_if(at_1m && repr == Repr::Sparse, Target::AtLeast(40.0)),
            );
            s.note(format!(
                "{m}M {}: {:.1} M samples ({:.0}% hit), file {:.1} MiB written at {:.0} MiB/s end \
                 to end (median), slices held {:.1} MiB, scene {:.1} MiB ({:.1} B/particle)",
                repr.name(),
                sum.samples as f64 / 1e6,
                100.0 * sum.hits as f64 / sum.samples as f64,
                sum.file_bytes as f64 / MIB,
                sum.file_bytes as f64 / MIB / secs,
                sum.peak_slice_bytes as f64 / MIB,
                sum.scene_bytes as f64 / MIB,
                sum.scene_bytes as f64 / set.len() as f64,
            ));
        }
        if n != 1_000_000 {
            continue;
        }
        // Scaling at 1M: one parameter changed at a time from the base.
        let mut scaling = Vec::new();
        for (label, p) in [
            ("W", bake_params(res / 2, views, spp)),
            ("W", bake_params(res * 2, views, spp)),
            ("S", bake_params(res, views, spp / 2)),
            ("S", bake_params(res, views, spp * 2)),
            ("V", bake_params(res, views / 2, spp)),
            ("V", bake_params(res, views * 2, spp)),
        ] {
            let msps = compute(&set, &p)?;
            let value = match label {
                "W" => p.res,
                "S" => p.spp,
                _ => p.views,
            };
            scaling.push(format!(
                "{label} {value}: {:.2}×",
                median(&msps) / base_msps
            ));
            s.push(Figure::new(
                format!("  1M compute, {label} {value}"),
                "M samples/s",
                msps,
            ));
        }
        s.note(format!(
            "compute samples/s relative to the base (1 = time linear in V²·(W·S)²): {}",
            scaling.join(", ")
        ));
    }
    // The figure depends on the scene as much as on N: how many spheres a
    // view must rasterise (occlusion culls most of a dense solid, little of
    // a shell with pinholes or a sparse gas) and how many samples hit.
    if !ctx.quick {
        for kind in ["slab", "gas"] {
            let set = SynthKind::parse(kind, 1_000_000)?.generate(1);
            let msps = compute(&set, &base)?;
            s.push(
                Figure::new(
                    format!("1M {kind} compute ({} particles)", set.len()),
                    "M samples/s",
                    msps,
                )
                .target_if(true, Target::AtLeast(100.0)),
            );
        }
        s.note(
            "slab: the FCC aluminium slab of `ndfi gen slab` (a dense solid, 11% of samples hit \
             at this framing); gas: uniform random spheres (37% hit); sphere-sawtooth: a two-layer \
             shell (78% hit) whose pinholes show its far side, so culling skips least",
        );
    }
    s.note(
        "peak memory = scene (spheres + tree, linear in N) + two views' slices of every level \
         (one sampled while the other is written) with their known-zero maps, \
         2·(Σ_l W_l²·B²·4 + 1.25·W²) B ≈ (8/3)·W²·B²·4 B (+ 1 MiB conversion buffer for f16) \
         + a 512 KiB z-buffer band per thread; independent of V and S",
    );
    Ok(s)
}

/// The 48M slab baked at W 256, V 8, B 8, S 4: time and whole-process peak RSS.
pub fn slab_bake(ctx: &Ctx) -> Result<Section> {
    let n = ctx.size(48_000_000, 4_800_000);
    let views = ctx.size(8, 2);
    let full = !ctx.quick;
    let dir = Scratch::new("slab-bake")?;
    let out = dir.path("slab.ndf");
    let reset = reset_peak_rss();
    let (gen_s, set) = time_runs(1, || slab(n));
    let set = set?;
    let p = BakeParams {
        res: 256,
        views,
        bins: 8,
        spp: 4,
        source: "slab".into(),
        ..BakeParams::default()
    };
    let mut secs = Vec::new();
    let mut last = None;
    for _ in 0..ctx.runs(Which::SlabBake) {
        let sum = bake_ndf(&set, &p, &out, &|_, _| {})?;
        secs.push(sum.seconds);
        last = Some(sum);
    }
    let sum = last.expect("runs ≥ 1");
    let peak = status_bytes("VmHWM").unwrap_or(0) as f64;
    let mut s = Section::new(format!(
        "slab-bake: {} slab particles, W 256 V {views} B 8 S 4",
        set.len()
    ));
    s.push(
        Figure::new("bake (scene build + views + file)", "s", secs)
            .target_if(full, Target::AtMost(120.0)),
    );
    s.push(Figure::new(
        "  M samples/s",
        "M/s",
        vec![sum.samples as f64 / sum.seconds / 1e6],
    ));
    s.push(
        Figure::once("  peak RSS with the dataset", "GB", peak / 1e9)
            .target_if(full, Target::AtMost(4.0)),
    );
    s.note(format!(
        "generation {:.1} s (not in the bake time); scene {:.0} MiB, slices {:.0} MiB, file {:.0} MiB",
        gen_s[0],
        sum.scene_bytes as f64 / MIB,
        sum.peak_slice_bytes as f64 / MIB,
        sum.file_bytes as f64 / MIB
    ));
    if !reset {
        s.note("VmHWM could not be reset: the peak includes earlier figures; run `ndfi bench slab-bake` alone");
    }
    Ok(s)
}

fn shade_lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 50.0, [2.0, 1.8, 1.5])],
        [0.02; 3],
        [0.0; 4],
    )
    .with_env(EnvLight::new(EnvMap::Cube, 0.7, 15.0))
}

/// GB/s of a parallel f32 sum: the read bandwidth NDF shading is bound by.
fn bandwidth_probe(mib: usize, runs: usize) -> Vec<f64> {
    let big = vec![1.0f32; mib << 18];
    let (secs, _) = time_runs(runs, || {
        big.par_chunks(1 << 16)
            .map(|c| c.iter().sum::<f32>())
            .sum::<f32>()
    });
    rates((big.len() * 4) as f64, &secs, 1e-9)
}

/// `render_imposter` frame rates, the bandwidth they imply, and the ratio
/// to supersampled ground truth of the same view.
pub fn shade(ctx: &Ctx) -> Result<Section> {
    let runs = ctx.runs(Which::Shade);
    let sides: Vec<u32> = ctx.size(vec![256, 512, 1024], vec![256, 512]);
    let finest = *sides.last().expect("sizes");
    let spp = 4;
    let set = SynthKind::parse("sphere-smooth", 200_000)?.generate(1);
    let dir = Scratch::new("shade")?;
    let light = shade_lighting();
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    let mut s = Section::new("shade: render_imposter, Phong + 1 light + cube environment");
    let bw = bandwidth_probe(ctx.size(512, 128), 3);
    let bw_med = median(&bw);
    s.push(Figure::new("memory probe: parallel f32 sum", "GB/s", bw));
    let mut fps_512_b8 = None;
    for (bins, dtype, repr) in [8u32, 16].into_iter().flat_map(|b| {
        [
            (b, Dtype::F32, Repr::Dense),
            (b, Dtype::F16, Repr::Dense),
            (b, Dtype::F32, Repr::Sparse),
        ]
    }) {
        // One imposter whose mip levels are the sides measured: a W-side
        // output reads exactly level W (MipChoice::Auto).
        let p = BakeParams {
            res: finest,
            views: 1,
            bins,
            spp,
            dtype,
            repr,
            source: "sphere-smooth".into(),
            ..BakeParams::default()
        };
        let path = dir.path(&format!("b{bins}-{}-{}.ndf", dtype.name(), repr.name()));
        bake_ndf(&set, &p, &path, &|_, _| {})?;
        let imp = Imposter::open(&path)?;
        let omega = imp.info().view_grid().direction(0, 0);
        // f32 rows keep their names (and their target); f16 is marked.
        let suffix = match (repr, dtype) {
            (Repr::Sparse, _) => " sparse",
            (_, Dtype::F16) => " f16",
            _ => "",
        };
        for &w in &sides {
            let (secs, _) = time_runs(runs, || {
                render_imposter(
                    &imp,
                    omega,
                    w,
                    &brdf,
                    &light,
                    MipChoice::Auto,
                    ViewInterp::Nearest,
                )
            });
            let fps: Vec<f64> = secs.iter().map(|t| 1.0 / t).collect();
            let bin_bytes = (bins * bins) as f64 * dtype.size() as f64;
            let bytes = (w as f64).powi(2) * (bin_bytes + 16.0);
            let gbs = median(&rates(bytes, &secs, 1e-9));
            let headline = w == 512 && bins == 8 && dtype == Dtype::F32 && repr == Repr::Dense;
            let target = headline.then_some(Target::AtLeast(100.0));
            let mut f = Figure::new(format!("{w}² B {bins}{suffix}"), "fps", fps);
            f.target = target;
            s.push(f);
            if repr == Repr::Dense {
                s.note(format!(
                    "{w}² B {bins}{suffix}: {:.1} GB/s of NDF read + image write = {:.0}% of the probe",
                    gbs,
                    100.0 * gbs / bw_med
                ));
            }
            if headline {
                fps_512_b8 = Some((median(&secs), omega));
            }
        }
        drop(imp);
        let _ = std::fs::remove_file(&path);
    }
    if let Some((t_ndf, omega)) = fps_512_b8 {
        let scene = Scene::new(&set);
        let cam = view_camera(scene.frame(), omega, 512);
        let (secs, _) = time_runs(runs.min(3), || {
            render_direct(&scene, &cam, spp, &brdf, &light, ColorSource::White)
        });
        s.push(Figure::new(
            format!("ground truth render 512² at {spp}×{spp} spp / NDF 512² B 8"),
            "× slower",
            secs.iter().map(|t| t / t_ndf).collect(),
        ));
    }
    s.note(format!(
        "200k-particle sphere-smooth baked with V 1, S {spp}; ground truth is `render` of the baked view with the bake's samples"
    ));
    Ok(s)
}

/// Splatting time and memory, and ray-marching frame rates at 512².
pub fn volume(ctx: &Ctx) -> Result<Section> {
    let runs = ctx.runs(Which::Volume);
    let sizes = ctx.size(vec![1_000_000, 10_000_000], vec![100_000, 1_000_000]);
    let lighting = Lighting::new(
        vec![DirectionalLight::from_az_el(30.0, 50.0, [1.0; 3])],
        [0.1; 3],
        [0.0; 4],
    );
    let brdf = Lambert { albedo: [0.8; 3] };
    let tf = TransferFunction::default();
    let mut s = Section::new("volume: slab splatted and ray marched");
    for n in sizes {
        let set = slab(n)?;
        let label = format!("{:.1}M", set.len() as f64 / 1e6);
        let reset = reset_peak_rss();
        let rss0 = status_bytes("VmRSS").unwrap_or(0) as f64;
        let (secs, vol) = time_runs(runs.min(3), || {
            Volume::build(&set, &VolumeParams::default())
        });
        let vol = vol?;
        let peak = status_bytes("VmHWM").unwrap_or(0) as f64;
        s.push(Figure::new(
            format!("{label}: splat (Volume::build)"),
            "s",
            secs,
        ));
        s.push(Figure::once(
            format!("  {label}: volume + mips"),
            "MiB",
            vol.memory_bytes() as f64 / MIB,
        ));
        if reset {
            s.push(Figure::once(
                format!("  {label}: peak RSS growth while splatting"),
                "MiB",
                (peak - rss0) / MIB,
            ));
        }
        let frame = set.bounding_sphere();
        let basis = ViewBasis::from_az_el(30.0, 25.0);
        for (name, cam) in [
            ("ortho", Camera::ortho(frame, basis, 512, 512)),
            (
                "perspective",
                Camera::perspective(frame, basis, 2.5 * frame.radius, 40.0, 512, 512),
            ),
        ] {
            let (secs, _) = time_runs(runs, || render_volume(&vol, &cam, &brdf, &lighting, &tf));
            s.push(Figure::new(
                format!("  {label}: ray march {name} 512²"),
                "fps",
                secs.iter().map(|t| 1.0 / t).collect(),
            ));
        }
        s.note(format!(
            "{label}: grid {:?}, {} levels",
            vol.level(0).dims(),
            vol.levels().len()
        ));
    }
    s.note("the volume's size follows VolumeParams::default (voxel ≈ mean radius, capped by its byte budget), not N");
    Ok(s)
}

/// `compare` (RMSE, PSNR, SSIM, FLIP) on two 1024² images.
pub fn compare(ctx: &Ctx) -> Result<Section> {
    let side = ctx.size(1024, 256);
    let a = picture(side);
    let b = noisy(&a, 0.05, 1);
    let (secs, c) = time_runs(ctx.runs(Which::Compare), || compare_images(&a, &b));
    c?;
    let mut s = Section::new("compare: image metrics");
    s.push(Figure::new(
        format!("compare {side}² (RMSE, PSNR, SSIM, FLIP)"),
        "s",
        secs,
    ));
    Ok(s)
}
