//! Ambient occlusion through the NDF (docs/design.md §4.10): occlusion
//! sums beside the counts, bit-identical between the live NDF and both file
//! forms at baked views, shading that differs from the occluded ground
//! truth of the same samples by binning only, exact mips, the furnace, and
//! thread-count independence.

mod common;

use std::sync::Arc;

use common::{bake_open, random_spheres, rmse};
use ndfi_math::{Image, NormalMapping, Vec3, ViewGrid};
use ndfi_ndf::{view_camera, BakeParams, Channel, LiveNdf, LiveParams, MipChoice, Repr};
use ndfi_particles::synth::SynthKind;
use ndfi_particles::ParticleSet;
use ndfi_raycast::{
    render_occluded, AoMethod, AoParams, Camera, ColorSource, Scene, SceneAo, ViewBasis,
};
use ndfi_shade::{Brdf, DirectionalLight, EnvLight, EnvMap, Lambert, Lighting, Phong};

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn rays(n: u32) -> AoParams {
    AoParams {
        method: AoMethod::Rays,
        rays: n,
        distance: f32::INFINITY,
    }
}

/// Lights, ambient and the coloured cube environment: every term occlusion
/// touches, varying with the normal (a uniform environment's would not, so
/// its occluded part would have no binning error), and one it does not.
fn lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 35.0, [1.2, 1.1, 1.0])],
        [0.08; 3],
        [0.1, 0.15, 0.2, 1.0],
    )
    .with_env(EnvLight::new(EnvMap::Cube, 0.8, 15.0))
}

/// Random spheres coloured in two groups, so colour varies inside pixels.
fn coloured(n: usize) -> (ParticleSet, Arc<[[f32; 3]]>) {
    let mut set = random_spheres(n, 11);
    let albedo: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            if i % 3 == 0 {
                [0.9, 0.2, 0.1]
            } else {
                [0.2, 0.4, 0.9]
            }
        })
        .collect();
    set.color = Some(albedo.iter().map(|a| [a[0], a[1], a[2], 1.0]).collect());
    (set, albedo.into())
}

fn live_of(
    scene: &Scene,
    cam: &Camera,
    p: &LiveParams,
    albedo: Option<&Arc<[[f32; 3]]>>,
    ao: Option<&SceneAo>,
) -> LiveNdf {
    let mut live = LiveNdf::new(cam, p);
    if let Some(a) = albedo {
        live = live.with_albedo(a.clone());
    }
    let mut live = live.with_occlusion(ao.cloned());
    live.converge(scene);
    live
}

/// At every baked view the live NDF with occlusion holds the file's counts
/// and every channel's sums bit for bit at every level, in both forms, with
/// and without colour; the forms shade to the same bits as the live NDF.
#[test]
fn occluded_bakes_equal_occluded_live_ndfs_at_baked_views() {
    let (set, albedo) = coloured(300);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(4));
    let phong = Phong::normalized([0.6; 3], [0.4; 3], 20.0);
    let l = lighting();
    for color in [false, true] {
        let params = BakeParams {
            res: 21,
            views: 2,
            bins: 4,
            spp: 2,
            color,
            ao: Some(rays(4)),
            ..BakeParams::default()
        };
        let files = Repr::ALL.map(|repr| {
            let name = format!("ao_{color}_{}.ndf", repr.name());
            bake_open(
                &set,
                &BakeParams {
                    repr,
                    ..params.clone()
                },
                &name,
            )
        });
        let live_params = LiveParams {
            bins: params.bins,
            spp: params.spp,
            mapping: params.mapping,
        };
        let grid = ViewGrid::new(params.views, params.hemisphere);
        for (k, omega) in grid.directions().into_iter().enumerate() {
            let cam = view_camera(scene.frame(), omega, params.res);
            let live = live_of(
                &scene,
                &cam,
                &live_params,
                color.then_some(&albedo),
                Some(&ao),
            );
            for imp in &files {
                assert_eq!(imp.info().params.ao, Some(rays(4)));
                assert!(imp.has(Channel::Occlusion));
                assert_eq!(imp.has(Channel::OcclusionAlbedo), color);
                for level in 0..imp.info().levels.len() {
                    assert!(
                        bits(live.level(level).unwrap())
                            == bits(&imp.view_slice(level, k).unwrap())
                    );
                    for c in params.channels() {
                        assert!(
                            bits(live.level_channel(c, level).unwrap())
                                == bits(&imp.channel_slice(c, level, k).unwrap()),
                            "colour {color} view {k} level {level}: {c:?} differs"
                        );
                    }
                }
                let basis = *cam.basis();
                for level in [0, 2] {
                    let shaded = ndfi_ndf::shade_view(imp, level, k, &basis, &phong, &l).unwrap();
                    assert_eq!(shaded, live.shade_level(level, &phong, &l), "level {level}");
                }
            }
        }
    }
}

/// Nothing occludes a lone sphere: its occlusion sums are its counts, and
/// it shades as without occlusion up to the order of the sums.
#[test]
fn a_lone_spheres_occlusion_sums_are_its_counts() {
    let set = ParticleSet::from_positions(&[[0.5, 0.0, 0.0]], 1.0);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(16));
    let p = LiveParams::default();
    let brdf = Phong::povray([0.7; 3], [0.4; 3], 30.0);
    for cam in cameras(&scene) {
        let live = live_of(&scene, &cam, &p, None, Some(&ao));
        let plain = live_of(&scene, &cam, &p, None, None);
        let ao0 = live.level_channel(Channel::Occlusion, 0).unwrap();
        assert!(bits(ao0) == bits(live.level(0).unwrap()));
        let (a, b) = (
            live.shade(
                cam.width(),
                cam.height(),
                &brdf,
                &lighting(),
                MipChoice::Auto,
            ),
            plain.shade(
                cam.width(),
                cam.height(),
                &brdf,
                &lighting(),
                MipChoice::Auto,
            ),
        );
        assert!(max_abs_diff(&a, &b) < 2e-6, "{}", max_abs_diff(&a, &b));
    }
}

fn max_abs_diff(a: &Image, b: &Image) -> f32 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(a, b)| (0..4).map(move |c| (a[c] - b[c]).abs()))
        .fold(0.0f32, f32::max)
}

fn cameras(scene: &Scene) -> [Camera; 2] {
    let frame = scene.frame();
    let b = ViewBasis::from_direction(Vec3::new(0.4, -0.7, 0.55).normalize(), Vec3::Z);
    [
        Camera::ortho(frame, b, 48, 40),
        Camera::perspective(frame, b, 2.6 * frame.radius, 45.0, 48, 40),
    ]
}

/// Off the view grid, at macro scale (many particles a pixel), the NDF
/// with occlusion shades like the occluded ground truth of the same samples
/// up to binning: converging as bins grow, and at least as close as the
/// NDF without occlusion is to the ground truth without it.
#[test]
fn the_occluded_ndf_matches_the_occluded_ground_truth_up_to_binning() {
    let set: ParticleSet = SynthKind::parse("slab", 30_000).unwrap().generate(1);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(8));
    let occ = ao.occlusion(&scene);
    let lambert = Lambert { albedo: [0.8; 3] };
    let l = lighting();
    let spp = 3;
    for cam in cameras(&scene) {
        let truth_ao = render_occluded(
            &scene,
            &cam,
            spp,
            &lambert,
            &l,
            ColorSource::White,
            Some(&occ),
        );
        let truth = render_occluded(&scene, &cam, spp, &lambert, &l, ColorSource::White, None);
        let shaded = |bins: u32, ao: Option<&SceneAo>| {
            let p = LiveParams {
                bins,
                spp,
                mapping: NormalMapping::EqualArea,
            };
            let live = live_of(&scene, &cam, &p, None, ao);
            live.shade(cam.width(), cam.height(), &lambert, &l, MipChoice::Auto)
        };
        let errors: Vec<f64> = [4, 8, 16]
            .iter()
            .map(|&b| rmse(&shaded(b, Some(&ao)), &truth_ao))
            .collect();
        let plain = rmse(&shaded(8, None), &truth);
        let kind = if matches!(cam, Camera::Ortho(_)) {
            "ortho"
        } else {
            "perspective"
        };
        eprintln!("{kind}: occluded RMSE at B 4, 8, 16: {errors:?}; unoccluded at B 8: {plain}");
        assert!(
            errors[0] > errors[1] && errors[1] > errors[2],
            "{kind} {errors:?}"
        );
        assert!(
            errors[1] <= plain * 1.05,
            "{kind}: {} vs {plain}",
            errors[1]
        );
        // Occlusion visibly changes the picture: far more than the binning.
        assert!(rmse(&truth, &truth_ao) > 5.0 * errors[1], "{kind}");
    }
}

/// Shading commutes with the 2×2 mean for occluded NDFs too, and under a
/// white furnace (Lambert 1, uniform unit environment, nothing else) each
/// pixel is its occlusion sum: at most the coverage, and below it where
/// particles hide each other.
#[test]
fn occluded_mips_are_box_filters_and_the_furnace_gives_at_most_the_coverage() {
    let (set, albedo) = coloured(800);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(8));
    let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(20.0, 30.0), 32, 32);
    let p = LiveParams {
        bins: 6,
        spp: 2,
        ..LiveParams::default()
    };
    let brdf = Phong::normalized([0.6; 3], [0.3; 3], 15.0);
    for a in [None, Some(&albedo)] {
        let live = live_of(&scene, &cam, &p, a, Some(&ao));
        for level in 1..live.level_sizes().len() {
            let fine = live.shade_level(level - 1, &brdf, &lighting());
            let coarse = live.shade_level(level, &brdf, &lighting());
            let d = max_abs_diff(&coarse, &fine.downsample2x2());
            assert!(d < 2e-5, "level {level}: {d}");
        }
    }
    let furnace = Lighting::new(vec![], [0.0; 3], [0.0; 4]).with_env(EnvLight::white());
    let white = Lambert { albedo: [1.0; 3] };
    let live = live_of(&scene, &cam, &p, None, Some(&ao));
    let img = live.shade_level(0, &white, &furnace);
    let mut hidden = 0.0;
    for px in &img.pixels {
        assert!(px[0] == px[1] && px[1] == px[2]);
        assert!(px[0] <= px[3] + 1e-6, "{px:?}");
        hidden += (px[3] - px[0]) as f64;
    }
    assert!(hidden > 1.0, "occlusion hides something: {hidden}");
}

#[test]
fn occluded_live_ndfs_are_bit_identical_on_one_and_two_threads() {
    let (set, albedo) = coloured(600);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(4));
    let brdf = Phong::normalized([0.6; 3], [0.3; 3], 15.0);
    for cam in cameras(&scene) {
        let run = |threads: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap()
                .install(|| {
                    let live = live_of(
                        &scene,
                        &cam,
                        &LiveParams::default(),
                        Some(&albedo),
                        Some(&ao),
                    );
                    let img = live.shade_level(0, &brdf as &dyn Brdf, &lighting());
                    let sums = live
                        .level_channel(Channel::OcclusionAlbedo, 0)
                        .unwrap()
                        .to_vec();
                    (img, sums)
                })
        };
        let (a, b) = (run(1), run(2));
        assert!(a.0 == b.0 && bits(&a.1) == bits(&b.1));
    }
}

/// The live NDF's memory estimate is what it allocates with occlusion.
#[test]
fn the_memory_estimate_counts_the_occlusion_sums() {
    let (set, albedo) = coloured(50);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(2));
    let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(0.0, 0.0), 33, 20);
    let p = LiveParams::default();
    for colored in [false, true] {
        let mut live = LiveNdf::new(&cam, &p);
        if colored {
            live = live.with_albedo(albedo.clone());
        }
        let live = live.with_occlusion(Some(ao.clone()));
        assert_eq!(
            LiveNdf::bytes_for(&cam, &p, colored, true),
            live.memory_bytes() as u64
        );
    }
}

/// With colour, the occluded tinted part comes from the per-sample sums of
/// `A·albedo`: the coloured occluded NDF matches the coloured occluded
/// ground truth of the same samples as closely as the coloured NDF matches
/// its unoccluded truth, far closer than occlusion moves the picture.
#[test]
fn coloured_occlusion_matches_the_coloured_occluded_ground_truth() {
    let (set, albedo) = coloured(3000);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(8));
    let occ = ao.occlusion(&scene);
    let lambert = Lambert { albedo: [0.8; 3] };
    let l = lighting();
    let colors = ColorSource::Particles(&set);
    let p = LiveParams {
        bins: 8,
        spp: 3,
        ..LiveParams::default()
    };
    for cam in cameras(&scene) {
        let (w, h) = (cam.width(), cam.height());
        let truth_ao = render_occluded(&scene, &cam, 3, &lambert, &l, colors, Some(&occ));
        let truth = render_occluded(&scene, &cam, 3, &lambert, &l, colors, None);
        let shade = |ao: Option<&SceneAo>| {
            live_of(&scene, &cam, &p, Some(&albedo), ao).shade(w, h, &lambert, &l, MipChoice::Auto)
        };
        let (with, without) = (
            rmse(&shade(Some(&ao)), &truth_ao),
            rmse(&shade(None), &truth),
        );
        let moved = rmse(&truth, &truth_ao);
        assert!(with <= 1.1 * without, "{with} vs {without}");
        assert!(
            moved > 5.0 * with,
            "occlusion moves the picture {moved}, error {with}"
        );
    }
}
