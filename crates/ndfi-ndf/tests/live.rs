//! The live NDF (docs/design.md §3.8): bit-identical to the bake at baked
//! views, progressive rounds that are exactly the histograms of the samples
//! taken, shading that differs from the ground truth of the same samples by
//! binning only, the furnace, and thread-count independence.

mod common;

use common::{bake_open, random_spheres, rmse};
use ndfi_math::{Image, NormalBins, NormalMapping, SplitMix64, Vec3, ViewGrid};
use ndfi_ndf::{view_camera, BakeParams, LiveNdf, LiveParams, MipChoice};
use ndfi_particles::synth::SynthKind;
use ndfi_particles::ParticleSet;
use ndfi_raycast::{render, Camera, ColorSource, Scene, Strata, ViewBasis};
use ndfi_shade::{DirectionalLight, EnvLight, Lambert, Lighting, Phong};

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn image_bits(img: &Image) -> Vec<u32> {
    img.pixels.iter().flatten().map(|x| x.to_bits()).collect()
}

/// The largest difference of any channel of any pixel.
fn max_abs_diff(a: &Image, b: &Image) -> f32 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(a, b)| (0..4).map(move |c| (a[c] - b[c]).abs()))
        .fold(0.0f32, f32::max)
}

fn lighting() -> Lighting {
    Lighting::new(
        vec![
            DirectionalLight::from_az_el(40.0, 35.0, [1.6, 1.5, 1.3]),
            DirectionalLight::from_az_el(220.0, -20.0, [0.4, 0.45, 0.6]),
        ],
        [0.05; 3],
        [0.1, 0.15, 0.2, 1.0],
    )
}

#[test]
fn live_equals_the_baked_slices_at_baked_views_at_every_level() {
    let set = random_spheres(400, 5);
    // An odd side, so the mip chain drops rows and columns on the way.
    let params = BakeParams {
        res: 37,
        views: 3,
        bins: 4,
        spp: 3,
        ..BakeParams::default()
    };
    let imp = bake_open(&set, &params, "live_vs_bake.ndf");
    let scene = Scene::new(&set);
    let live_params = LiveParams {
        bins: params.bins,
        spp: params.spp,
        mapping: params.mapping,
    };
    let grid = ViewGrid::new(params.views, params.hemisphere);
    for (k, omega) in grid.directions().into_iter().enumerate() {
        let cam = view_camera(scene.frame(), omega, params.res);
        let live = LiveNdf::sample(&scene, &cam, &live_params);
        assert_eq!(live.level_sizes().len(), imp.info().levels.len());
        for l in 0..imp.info().levels.len() {
            let baked = imp.view_slice(l, k).unwrap();
            assert!(
                bits(live.level(l).unwrap()) == bits(&baked),
                "view {k} level {l} differs from the bake"
            );
        }
    }
}

/// Each round's level 0 is the histogram of exactly the samples of its
/// strata, computed here independently from the full sampler's hits; the
/// last round is the one-shot NDF bit for bit.
#[test]
fn progressive_rounds_are_the_histograms_of_the_samples_taken() {
    let set = random_spheres(300, 9);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let b = ViewBasis::from_az_el(23.0, 31.0);
    let cams = [
        Camera::ortho(frame, b, 29, 17),
        Camera::perspective(frame, b, 2.8 * frame.radius, 45.0, 29, 17),
    ];
    for cam in cams {
        for spp in [4, 6] {
            let params = LiveParams {
                bins: 4,
                spp,
                mapping: NormalMapping::EqualArea,
            };
            let one_shot = LiveNdf::sample(&scene, &cam, &params);
            let mut live = LiveNdf::new(&cam, &params);
            let bins = NormalBins::new(params.mapping, params.bins);
            let b2 = bins.len();
            // Every sample of every pixel, in sample_offsets order.
            let mut full = vec![Vec::new(); (cam.width() * cam.height()) as usize];
            scene
                .sampler(&cam, spp)
                .trace_rows(0..cam.height(), &mut |x, y, h| {
                    full[(y * cam.width() + x) as usize] = h.to_vec();
                });
            let mut rounds = 0;
            while live.refine(&scene) {
                rounds += 1;
                let strata = Strata::rounds(spp)[rounds - 1];
                let m = strata.per_side();
                assert_eq!(live.spp_taken(), m);
                let level0 = live.level(0).unwrap();
                for (p, hits) in full.iter().enumerate() {
                    let (x, y) = (p as u32 % cam.width(), p as u32 / cam.width());
                    let mut expect = vec![0u32; b2];
                    for k in 0..m * m {
                        let i = strata.sample_index(k % m, k / m) as usize;
                        let Some(h) = hits[i] else { continue };
                        // The normal in the basis the live NDF bins in.
                        let basis = match cam {
                            Camera::Ortho(_) => *cam.basis(),
                            Camera::Perspective(_) => block_basis(&cam, x, y),
                        };
                        let n = basis.to_view(h.normal);
                        let mut one = [0u32];
                        bins.bin_planes(&[[n.x as f32, n.y as f32]], &mut one);
                        expect[one[0] as usize] += 1;
                    }
                    let got = &level0[p * b2..(p + 1) * b2];
                    let want: Vec<f32> =
                        expect.iter().map(|&c| c as f32 / (m * m) as f32).collect();
                    assert_eq!(
                        bits(got),
                        bits(&want),
                        "{cam:?} S {spp} round {rounds} pixel {p}"
                    );
                }
                for l in 0..live.level_sizes().len() {
                    for px in live.level(l).unwrap().chunks(b2) {
                        let c: f32 = px.iter().sum();
                        assert!((0.0..=1.0 + 1e-6).contains(&c), "coverage {c}");
                    }
                }
            }
            assert!(live.converged() && rounds == Strata::rounds(spp).len());
            for l in 0..live.level_sizes().len() {
                assert!(
                    bits(live.level(l).unwrap()) == bits(one_shot.level(l).unwrap()),
                    "{cam:?} S {spp}: final round differs from one-shot at level {l}"
                );
            }
        }
    }
}

/// The block basis of `ndfi_ndf::live`, spelled out from its definition.
fn block_basis(cam: &Camera, x: u32, y: u32) -> ViewBasis {
    let b = ndfi_ndf::PERSPECTIVE_BLOCK;
    let centre = |i: u32, n: u32| {
        let (lo, hi) = (i / b * b, ((i / b + 1) * b).min(n));
        (lo + hi) as f64 / 2.0
    };
    let d = cam.ray(centre(x, cam.width()), centre(y, cam.height())).dir;
    let omega = -Vec3::new(d[0] as f64, d[1] as f64, d[2] as f64);
    ViewBasis::from_direction(omega.normalize(), cam.basis().up)
}

fn live_shaded(
    scene: &Scene,
    cam: &Camera,
    bins: u32,
    spp: u32,
    brdf: &dyn ndfi_shade::Brdf,
    lighting: &Lighting,
) -> Image {
    let live = LiveNdf::sample(
        scene,
        cam,
        &LiveParams {
            bins,
            spp,
            mapping: NormalMapping::EqualArea,
        },
    );
    live.shade(cam.width(), cam.height(), brdf, lighting, MipChoice::Auto)
}

/// Off the view grid, the live NDF shades like the ground truth of the same
/// samples up to binning: coverage exactly, colour converging as B grows.
#[test]
fn off_grid_live_shading_converges_to_the_ground_truth_as_bins_grow() {
    let set: ParticleSet = SynthKind::parse("sphere-smooth", 20_000)
        .unwrap()
        .generate(1);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let (res, spp) = (64, 4);
    let lighting = lighting();
    let lambert = Lambert { albedo: [0.8; 3] };
    let phong = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    let mut rng = SplitMix64::new(2024);
    let mut cams: Vec<Camera> = (0..4)
        .map(|_| {
            let basis = ViewBasis::from_direction(rng.next_unit_vector(), Vec3::Z);
            Camera::ortho(frame, basis, res, res)
        })
        .collect();
    let basis = ViewBasis::from_direction(rng.next_unit_vector(), Vec3::Z);
    cams.push(Camera::perspective(
        frame,
        basis,
        2.6 * frame.radius,
        50.0,
        res,
        res,
    ));
    for cam in &cams {
        for (name, brdf) in [
            ("lambert", &lambert as &dyn ndfi_shade::Brdf),
            ("phong", &phong),
        ] {
            let truth = render(&scene, cam, spp, brdf, &lighting, ColorSource::White);
            let mut errors = vec![];
            for bins in [4, 8, 16] {
                let img = live_shaded(&scene, cam, bins, spp, brdf, &lighting);
                // Coverage is binning-free: the ground truth's own.
                for (a, b) in img.pixels.iter().zip(&truth.pixels) {
                    assert!(
                        (a[3] - b[3]).abs() < 1e-6,
                        "{name} alpha {} vs {}",
                        a[3],
                        b[3]
                    );
                }
                errors.push(rmse(&img, &truth));
            }
            let kind = match cam {
                Camera::Ortho(_) => "ortho",
                Camera::Perspective(_) => "perspective",
            };
            eprintln!("{kind} {name}: linear RMSE at B = 4, 8, 16: {errors:?}");
            assert!(
                errors[0] > errors[1] && errors[1] > errors[2],
                "{kind} {name}: {errors:?}"
            );
            if name == "lambert" {
                let psnr = -20.0 * errors[2].log10();
                eprintln!("{kind} lambert B=16 PSNR {psnr:.1} dB");
                assert!(psnr >= 40.0, "{kind} Lambert B=16 PSNR {psnr}");
            }
        }
    }
}

#[test]
fn white_furnace_gives_exactly_the_coverage_ortho_and_perspective() {
    let set = random_spheres(500, 3);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let lighting = Lighting::new(vec![], [0.0; 3], [0.0; 4]).with_env(EnvLight::white());
    let white = Lambert { albedo: [1.0; 3] };
    let b = ViewBasis::from_az_el(71.0, -33.0);
    for cam in [
        Camera::ortho(frame, b, 41, 30),
        Camera::perspective(frame, b, 2.5 * frame.radius, 40.0, 41, 30),
    ] {
        let truth = render(&scene, &cam, 3, &white, &lighting, ColorSource::White);
        let img = live_shaded(&scene, &cam, 8, 3, &white, &lighting);
        for (a, t) in img.pixels.iter().zip(&truth.pixels) {
            for c in 0..3 {
                assert!(
                    (a[c] - a[3]).abs() < 1e-5,
                    "{cam:?}: colour {a:?} is not its coverage"
                );
            }
            assert!(
                (a[3] - t[3]).abs() < 1e-6,
                "{cam:?}: coverage {} vs {}",
                a[3],
                t[3]
            );
        }
    }
}

#[test]
fn live_ndfs_and_their_shading_are_bit_identical_on_one_and_two_threads() {
    let set = random_spheres(2000, 4);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let b = ViewBasis::from_az_el(130.0, 12.0);
    let params = LiveParams {
        bins: 8,
        spp: 4,
        mapping: NormalMapping::EqualArea,
    };
    let phong = Phong::normalized([0.5; 3], [0.5; 3], 20.0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            [
                Camera::ortho(frame, b, 70, 45),
                Camera::perspective(frame, b, 2.5 * frame.radius, 40.0, 70, 45),
            ]
            .map(|cam| {
                let live = LiveNdf::sample(&scene, &cam, &params);
                let levels: Vec<Vec<u32>> = (0..live.level_sizes().len())
                    .map(|l| bits(live.level(l).unwrap()))
                    .collect();
                let img = live.shade(33, 21, &phong, &lighting(), MipChoice::Auto);
                (levels, image_bits(&img))
            })
        })
    };
    assert!(run(1) == run(2));
}

/// Shading at a coarser size picks mips by footprint; at a level's own size
/// it is exactly that level shaded. Odd sizes, so perspective levels lose
/// partial blocks on the way down.
#[test]
fn shading_at_a_levels_size_is_that_level() {
    let set = random_spheres(800, 6);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let b = ViewBasis::from_az_el(10.0, 60.0);
    let phong = Phong::normalized([0.5; 3], [0.5; 3], 20.0);
    let l = lighting();
    for cam in [
        Camera::ortho(frame, b, 64, 48),
        Camera::perspective(frame, b, 2.5 * frame.radius, 40.0, 103, 77),
    ] {
        let live = LiveNdf::sample(&scene, &cam, &LiveParams::default());
        for (level, &(w, h)) in live.level_sizes().iter().enumerate() {
            let direct = live.shade_level(level, &phong, &l);
            let auto = live.shade(w, h, &phong, &l, MipChoice::Auto);
            assert_eq!(
                image_bits(&auto),
                image_bits(&direct),
                "{cam:?} level {level}"
            );
        }
        // Every in-between size too (resampled mixes of two levels).
        let (w0, h0) = live.level_sizes()[0];
        for k in 2..6 {
            let img = live.shade(w0 * 2 / k, h0 * 2 / k, &phong, &l, MipChoice::Auto);
            assert!(img.pixels.iter().flatten().all(|v| v.is_finite()));
        }
    }
}

/// A live NDF serves relights and zoom-outs of its own view from its mips
/// and nothing else; its memory estimate is what it allocates.
#[test]
fn a_live_ndf_serves_smaller_sizes_of_its_view_only() {
    let set = random_spheres(200, 1);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let p = LiveParams::default();
    let cam = Camera::ortho(frame, ViewBasis::from_az_el(30.0, 20.0), 64, 48);
    let live = LiveNdf::sample(&scene, &cam, &p);
    // Zooming out (a smaller billboard of the same view): served by mips.
    assert!(live.serves(&cam.with_resolution(32, 24), &p));
    assert!(live.serves(&cam, &p));
    // Larger, another aspect, another direction or other bins: not.
    assert!(!live.serves(&cam.with_resolution(128, 96), &p));
    assert!(!live.serves(&cam.with_resolution(64, 47), &p));
    let turned = Camera::ortho(frame, ViewBasis::from_az_el(31.0, 20.0), 64, 48);
    assert!(!live.serves(&turned, &p));
    assert!(!live.serves(&cam, &LiveParams { bins: 4, ..p }));
    // The estimate is what is allocated.
    let n = LiveNdf::new(&cam, &p);
    assert_eq!(
        LiveNdf::bytes_for(&cam, &p, false, false),
        n.memory_bytes() as u64
    );
    let albedo: std::sync::Arc<[[f32; 3]]> = vec![[0.5; 3]; set.len()].into();
    let c = LiveNdf::new(&cam, &p).with_albedo(albedo);
    assert_eq!(
        LiveNdf::bytes_for(&cam, &p, true, false),
        c.memory_bytes() as u64
    );
}

/// A live NDF pointed at another camera keeps its buffers, yet after each
/// round equals a fresh one bit for bit: nothing of the old view survives
/// (a sparse scene, so the known-zero maps are exercised both ways).
#[test]
fn a_retargeted_live_ndf_equals_a_fresh_one() {
    let set = random_spheres(60, 12);
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let p = LiveParams::default();
    // The last one another size: new buffers, the same bins.
    let views = [
        (10.0, 5.0, 40),
        (100.0, 60.0, 40),
        (250.0, -40.0, 40),
        (300.0, 10.0, 31),
    ];
    let cam =
        |(az, el, w): (f64, f64, u32)| Camera::ortho(frame, ViewBasis::from_az_el(az, el), w, w);
    let mut reused = LiveNdf::sample(&scene, &cam(views[0]), &p);
    for &v in &views[1..] {
        reused.retarget(&cam(v));
        let mut fresh = LiveNdf::new(&cam(v), &p);
        while fresh.refine(&scene) {
            assert!(reused.refine(&scene));
            for l in 0..fresh.level_sizes().len() {
                assert!(
                    bits(reused.level(l).unwrap()) == bits(fresh.level(l).unwrap()),
                    "view {v:?} round {:?} level {l}",
                    fresh.progress()
                );
            }
        }
        assert!(reused.converged());
    }
}

/// A V-grooved plane seen from above at macro scale: particles on the
/// facets facing +x are red, those facing −x blue, so inside a pixel colour
/// correlates with the normal. Returns the set and each particle's albedo.
fn grooved_plane() -> (ParticleSet, Vec<[f32; 3]>) {
    let (period, r, step) = (1.0f32, 0.04f32, 0.07f32);
    let slope = 35f32.to_radians().tan();
    let mut pos = Vec::new();
    let mut albedo = Vec::new();
    let mut x = -8.0f32;
    while x < 8.0 {
        let t = (x + 8.0).rem_euclid(period) / period;
        // Rising on the first half (facing −x), falling on the second (+x).
        let z = if t < 0.5 { t } else { 1.0 - t } * period * slope;
        let facing_plus_x = t >= 0.5;
        let mut y = -8.0f32;
        while y < 8.0 {
            pos.push([x, y, z]);
            albedo.push(if facing_plus_x {
                [0.9, 0.1, 0.1]
            } else {
                [0.1, 0.2, 0.9]
            });
            y += step;
        }
        // Along the facet, not the axis: the same spacing on the slope.
        x += step * (1.0 / (1.0 + slope * slope)).sqrt();
    }
    let mut set = ParticleSet::from_positions(&pos, r);
    set.color = Some(albedo.iter().map(|a| [a[0], a[1], a[2], 1.0]).collect());
    (set, albedo)
}

/// Colour through the NDF (docs/design.md §3.9): per-bin albedo sums shade
/// like the coloured ground truth; a per-pixel mean colour does not.
#[test]
fn colour_sums_follow_the_normal_inside_a_pixel_and_a_mean_colour_does_not() {
    let (set, albedo) = grooved_plane();
    let scene = Scene::new(&set);
    // From above, a light grazing from +x: the +x (red) facets are lit.
    let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(0.0, 90.0), 32, 32);
    let ppp = set.particles_per_pixel(32);
    eprintln!("{ppp:.0} particles per pixel");
    assert!(ppp >= 30.0, "macro scale: {ppp} particles per pixel");
    let lighting = Lighting::new(
        vec![DirectionalLight::from_az_el(0.0, 25.0, [3.0; 3])],
        [0.0; 3],
        [0.0; 4],
    );
    let lambert = Lambert { albedo: [1.0; 3] };
    let spp = 4;
    let truth = render(
        &scene,
        &cam,
        spp,
        &lambert,
        &lighting,
        ColorSource::Particles(&set),
    );
    let params = LiveParams {
        bins: 8,
        spp,
        mapping: NormalMapping::EqualArea,
    };
    let mut live = LiveNdf::new(&cam, &params).with_albedo(albedo.into());
    live.converge(&scene);
    assert!(live.is_colored());
    let colored = live.shade(32, 32, &lambert, &lighting, MipChoice::Auto);
    let psnr = |img: &Image| -20.0 * rmse(img, &truth).log10();
    // The negative control: the uncoloured NDF's shading times each pixel's
    // mean albedo (colour sums over coverage), the ratio a file must not store.
    let white =
        LiveNdf::sample(&scene, &cam, &params).shade(32, 32, &lambert, &lighting, MipChoice::Auto);
    let b2 = (params.bins * params.bins) as usize;
    let (counts, sums) = (live.level(0).unwrap(), live.level_color(0).unwrap());
    let mut mean_colour = white.clone();
    for (p, px) in mean_colour.pixels.iter_mut().enumerate() {
        let cov: f32 = counts[p * b2..(p + 1) * b2].iter().sum();
        for c in 0..3 {
            let s: f32 = sums[(3 * p + c) * b2..(3 * p + c + 1) * b2].iter().sum();
            px[c] *= if cov > 0.0 { s / cov } else { 0.0 };
        }
    }
    let (good, bad) = (psnr(&colored), psnr(&mean_colour));
    eprintln!(
        "coloured NDF {good:.1} dB, per-pixel mean colour {bad:.1} dB vs the coloured ground truth"
    );
    assert!(good >= 35.0, "coloured NDF {good:.1} dB");
    assert!(
        bad < good - 6.0,
        "the mean colour ({bad:.1} dB) should fail where the sums ({good:.1} dB) hold"
    );
}

/// Coloured levels are the 2×2 means of the level above, so shading a
/// level equals box-downsampling the shaded level 0; white albedo shades
/// as no colour; one and two threads agree.
#[test]
fn coloured_live_ndfs_mip_exactly_reduce_to_white_and_ignore_threads() {
    let (set, albedo) = grooved_plane();
    let scene = Scene::new(&set);
    let frame = scene.frame();
    let cam = Camera::ortho(frame, ViewBasis::from_az_el(20.0, 70.0), 64, 64);
    let p = LiveParams::default();
    let phong = Phong::normalized([0.6; 3], [0.4; 3], 20.0);
    let l = lighting();
    let colored = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let mut live = LiveNdf::new(&cam, &p).with_albedo(albedo.clone().into());
                live.converge(&scene);
                live
            })
    };
    let live = colored(1);
    let two = colored(2);
    for level in 0..live.level_sizes().len() {
        assert!(bits(live.level_color(level).unwrap()) == bits(two.level_color(level).unwrap()));
    }
    let level0 = live.shade_level(0, &phong, &l);
    let mut boxed = level0.clone();
    for level in 1..live.level_sizes().len() {
        boxed = boxed.downsample2x2();
        let shaded = live.shade_level(level, &phong, &l);
        let d = max_abs_diff(&shaded, &boxed);
        assert!(d <= 1e-5, "level {level}: {d}");
    }
    let mut white = LiveNdf::new(&cam, &p).with_albedo(vec![[1.0; 3]; set.len()].into());
    white.converge(&scene);
    let plain = LiveNdf::sample(&scene, &cam, &p);
    let (a, b) = (
        white.shade_level(0, &phong, &l),
        plain.shade_level(0, &phong, &l),
    );
    let d = max_abs_diff(&a, &b);
    assert!(d <= 1e-5, "white albedo vs no colour: {d}");
}

/// A coloured bake (`BakeParams::color`) stores the colour sums beside the
/// counts: the live NDF at a baked view's camera equals both, bit for bit,
/// and shading the file tints like the live NDF.
#[test]
fn coloured_bakes_equal_coloured_live_ndfs_at_baked_views() {
    let (set, albedo) = grooved_plane();
    let params = BakeParams {
        res: 29,
        views: 2,
        bins: 4,
        spp: 3,
        color: true,
        ..BakeParams::default()
    };
    let imp = bake_open(&set, &params, "live_vs_bake_colour.ndf");
    assert!(imp.info().params.color);
    assert_eq!(imp.info().color_levels().len(), imp.info().levels.len());
    let scene = Scene::new(&set);
    let live_params = LiveParams {
        bins: params.bins,
        spp: params.spp,
        mapping: params.mapping,
    };
    let phong = Phong::normalized([0.6; 3], [0.4; 3], 20.0);
    let l = lighting();
    let albedo: std::sync::Arc<[[f32; 3]]> = albedo.into();
    let grid = ViewGrid::new(params.views, params.hemisphere);
    for (k, omega) in grid.directions().into_iter().enumerate() {
        let cam = view_camera(scene.frame(), omega, params.res);
        let mut live = LiveNdf::new(&cam, &live_params).with_albedo(albedo.clone());
        live.converge(&scene);
        for level in 0..imp.info().levels.len() {
            assert!(bits(live.level(level).unwrap()) == bits(&imp.view_slice(level, k).unwrap()));
            assert!(
                bits(live.level_color(level).unwrap()) == bits(&imp.color_slice(level, k).unwrap()),
                "view {k} level {level}: colour differs from the bake"
            );
        }
        let basis = *cam.basis();
        let shaded = ndfi_ndf::shade_view(&imp, 0, k, &basis, &phong, &l).unwrap();
        assert_eq!(
            image_bits(&shaded),
            image_bits(&live.shade_level(0, &phong, &l))
        );
    }
    // An uncoloured file has no colour tensors and reads as before.
    let plain = bake_open(
        &set,
        &BakeParams {
            color: false,
            ..params
        },
        "live_vs_bake_plain.ndf",
    );
    assert!(plain.info().color_levels().is_empty() && plain.color_slice(0, 0).is_none());
    assert!(!plain.metadata().contains_key("color"));
}

/// One colour for every particle is a tint (docs/design.md §3.9): the live
/// NDF carries no colour sums for it (the memory of an uncoloured one), yet
/// shades as the per-particle sums of that colour do, and so does a bake,
/// whose file holds the tint in its metadata instead of colour tensors.
#[test]
fn one_colour_is_a_tint_not_per_bin_sums() {
    let (set, _) = grooved_plane();
    let red = [0.9f32, 0.25, 0.1];
    let mut uniform = set.clone();
    uniform.color = Some(vec![[red[0], red[1], red[2], 1.0]; set.len()]);
    let colors = ColorSource::of(&uniform, true);
    assert!(matches!(colors, ColorSource::Uniform(c) if c == red));
    let scene = Scene::new(&uniform);
    let p = LiveParams {
        bins: 4,
        spp: 3,
        ..LiveParams::default()
    };
    let cam = view_camera(scene.frame(), Vec3::new(0.3, -0.2, 1.0).normalize(), 29);
    let live = LiveNdf::of_scene(&scene, &cam, &p, &colors, None).unwrap();
    let plain = LiveNdf::sample(&scene, &cam, &p);
    assert!(!live.is_colored() && live.tint() == red);
    assert_eq!(live.memory_bytes(), plain.memory_bytes());
    let mut sums = LiveNdf::new(&cam, &p).with_albedo(vec![red; set.len()].into());
    sums.converge(&scene);
    let phong = Phong::normalized([0.6; 3], [0.4; 3], 20.0);
    let l = lighting();
    let tinted = live.shade_level(0, &phong, &l);
    let d = max_abs_diff(&tinted, &sums.shade_level(0, &phong, &l));
    assert!(d <= 1e-5, "tint vs per-bin sums of one colour: {d}");
    // Not white: the tint is applied.
    assert!(max_abs_diff(&tinted, &plain.shade_level(0, &phong, &l)) > 0.05);

    // The bake: no colour tensors, the tint in the metadata, the same pixels.
    let params = BakeParams {
        res: 29,
        views: 2,
        bins: 4,
        spp: 3,
        tint: red,
        ..BakeParams::default()
    };
    let imp = bake_open(&uniform, &params, "tint.ndf");
    assert!(!imp.info().params.color && imp.info().color_levels().is_empty());
    assert_eq!(imp.info().params.tint, red);
    assert_eq!(imp.metadata()["tint"], "0.9 0.25 0.1");
    let colored = bake_open(
        &uniform,
        &BakeParams {
            color: true,
            tint: [1.0; 3],
            ..params.clone()
        },
        "tint_as_sums.ndf",
    );
    let basis = ViewBasis::from_direction(ViewGrid::new(2, false).direction(0, 0), Vec3::Z);
    let a = ndfi_ndf::shade_view(&imp, 0, 0, &basis, &phong, &l).unwrap();
    let b = ndfi_ndf::shade_view(&colored, 0, 0, &basis, &phong, &l).unwrap();
    assert!(max_abs_diff(&a, &b) <= 1e-5, "tinted file vs coloured file");
    // A tint on a coloured bake is refused: its sums hold the colours.
    let both = BakeParams {
        color: true,
        ..params
    };
    assert!(both.validate().is_err());
}
