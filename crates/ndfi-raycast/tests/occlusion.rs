//! Ambient occlusion (docs/design.md §4.10): exact where nothing occludes,
//! closed forms where a sphere does, convergence as rays grow, the
//! distance bound, and renders that do not depend on the thread count.

use ndfi_math::{SplitMix64, Vec3};
use ndfi_particles::ParticleSet;
use ndfi_raycast::*;
use ndfi_shade::{DirectionalLight, EnvLight, Lambert, Lighting, Phong};

fn rays(n: u32) -> AoParams {
    AoParams {
        method: AoMethod::Rays,
        rays: n,
        distance: f32::INFINITY,
    }
}

/// A small sphere at the origin and a big one of radius `big_r` whose
/// centre is `d` from the small sphere's top point `(0, 0, r)`, in the
/// direction `tilt` degrees from `+z` (towards `+x`). Particle 0 is the
/// small one.
fn sphere_under_a_ball(big_r: f32, d: f32, tilt: f64) -> (ParticleSet, Vec3) {
    let r = 0.1f32;
    let t = tilt.to_radians();
    let m = Vec3::new(t.sin(), 0.0, t.cos());
    let c = [m.x as f32 * d, m.y as f32 * d, r + m.z as f32 * d];
    let mut set = ParticleSet::from_positions(&[[0.0; 3], c], 1.0);
    set.radius = Some(vec![r, big_r]);
    (set, m)
}

/// `A` of the small sphere's top point under `params`.
fn top_occlusion(set: &ParticleSet, params: AoParams) -> f32 {
    let scene = Scene::new(set);
    let ao = SceneAo::new(&scene, params);
    ao.occlusion(&scene).at(0, Vec3::Z)
}

/// A ball subtending the half-angle `α` seen from a point, its cap wholly
/// above the horizon at angle `β` from the normal, hides the projected
/// solid angle `π·sin²α·cos β`: `A = 1 − sin²α·cos β`. Straight overhead
/// the rays are stratified in `sin²θ`, so `N` rays miss it by at most `1/N`.
#[test]
fn a_ball_overhead_hides_the_closed_form_fraction_within_one_ray() {
    for (big_r, d) in [(0.5f32, 1.0f32), (1.0, 3.0), (2.0, 2.5)] {
        let (set, _) = sphere_under_a_ball(big_r, d, 0.0);
        let want = 1.0 - (big_r as f64 / d as f64).powi(2);
        for n in [4, 16, 64, 256] {
            let a = top_occlusion(&set, rays(n)) as f64;
            assert!(
                (a - want).abs() <= 1.0 / n as f64 + 1e-6,
                "R {big_r} d {d}, {n} rays: A {a} vs {want}"
            );
        }
    }
}

/// Off the normal the azimuths matter too: the error falls as rays grow,
/// to within 2 % at 1024.
#[test]
fn a_tilted_ball_converges_to_its_closed_form_as_rays_grow() {
    let (big_r, d, tilt) = (0.6f32, 1.5f32, 40.0f64);
    let (set, _) = sphere_under_a_ball(big_r, d, tilt);
    let s2 = (big_r as f64 / d as f64).powi(2);
    // The cap's edge stays above the horizon: α + β < 90°.
    assert!(s2.sqrt().asin().to_degrees() + tilt < 90.0);
    let want = 1.0 - s2 * tilt.to_radians().cos();
    let errors: Vec<f64> = [4u32, 16, 64, 256, 1024]
        .iter()
        .map(|&n| (top_occlusion(&set, rays(n)) as f64 - want).abs())
        .collect();
    eprintln!("|A − closed form| at 4…1024 rays: {errors:?}");
    assert!(errors[4] < 0.02, "{errors:?}");
    assert!(errors[4] < errors[0] && errors[3] < errors[1], "{errors:?}");
}

/// A sphere that nothing occludes has `A = 1` exactly, and a point walled
/// in on every side has `A = 0`.
#[test]
fn open_points_are_exactly_one_and_walled_in_points_zero() {
    let lone = ParticleSet::from_positions(&[[3.0, -1.0, 2.0]], 0.7);
    let scene = Scene::new(&lone);
    let ao = SceneAo::new(&scene, rays(64));
    let mut rng = SplitMix64::new(9);
    for _ in 0..200 {
        assert_eq!(ao.occlusion(&scene).at(0, rng.next_unit_vector()), 1.0);
    }
    // A tight shell of overlapping spheres around a small one.
    let mut pos = vec![[0.0f32; 3]];
    let shell = 800;
    for k in 0..shell {
        // A Fibonacci sphere of radius 2.
        let z = 1.0 - 2.0 * (k as f64 + 0.5) / shell as f64;
        let phi = k as f64 * std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let s = (1.0 - z * z).sqrt();
        pos.push([0, 1, 2].map(|i| 2.0 * [s * phi.cos(), s * phi.sin(), z][i] as f32));
    }
    let mut set = ParticleSet::from_positions(&pos, 0.35);
    set.radius.get_or_insert_with(|| vec![0.35; pos.len()])[0] = 0.2;
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(64));
    for _ in 0..50 {
        assert_eq!(ao.occlusion(&scene).at(0, rng.next_unit_vector()), 0.0);
    }
}

/// Spheres farther than `D` along a ray do not occlude.
#[test]
fn the_distance_bound_ignores_far_occluders() {
    let (set, _) = sphere_under_a_ball(0.5, 1.0, 0.0);
    let near = |d: f32| {
        top_occlusion(
            &set,
            AoParams {
                distance: d,
                ..rays(64)
            },
        )
    };
    // The ball's surface is 0.5 above the point.
    assert_eq!(near(0.45), 1.0);
    assert_eq!(near(2.0), top_occlusion(&set, rays(64)));
    assert!(near(2.0) < 0.8);
}

fn spheres(n: usize, seed: u64) -> ParticleSet {
    let mut rng = SplitMix64::new(seed);
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| (rng.next_f64() * 4.0 - 2.0) as f32))
        .collect();
    ParticleSet::from_positions(&pos, 0.35)
}

fn lit() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(30.0, 40.0, [1.5, 1.4, 1.2])],
        [0.1; 3],
        [0.1, 0.2, 0.3, 1.0],
    )
    .with_env(EnvLight::white())
}

fn cameras(frame: ndfi_particles::BoundingSphere) -> [Camera; 2] {
    let b = ViewBasis::from_az_el(37.0, 21.0);
    [
        Camera::ortho(frame, b, 40, 32),
        Camera::perspective(frame, b, 2.5 * frame.radius, 45.0, 40, 32),
    ]
}

/// With nothing to occlude, the render with AO is the render without, bit
/// for bit: `A = 1` exactly and the radiance's terms keep their order.
#[test]
fn a_lone_sphere_renders_bit_identically_with_and_without_occlusion() {
    let set = ParticleSet::from_positions(&[[1.0, 2.0, 3.0]], 1.5);
    let scene = Scene::new(&set);
    let phong = Phong::povray([0.7; 3], [0.4; 3], 30.0);
    for params in [rays(16), rays(3)] {
        let ao = SceneAo::new(&scene, params);
        for cam in cameras(scene.frame()) {
            let plain = render(&scene, &cam, 3, &phong, &lit(), ColorSource::White);
            let occluded = render_occluded(
                &scene,
                &cam,
                3,
                &phong,
                &lit(),
                ColorSource::White,
                Some(&ao.occlusion(&scene)),
            );
            assert!(plain.pixels.iter().any(|p| p[3] > 0.0));
            assert_eq!(plain, occluded, "{cam:?}");
        }
    }
}

/// Occlusion darkens the ambient and environment light only: with them off,
/// the render is unchanged; with them on, no pixel brightens and some darken.
#[test]
fn occlusion_scales_the_ambient_and_environment_terms_only() {
    let set = spheres(300, 2);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(8));
    let occ = ao.occlusion(&scene);
    let white = Lambert { albedo: [0.8; 3] };
    let direct_only = Lighting::new(
        vec![DirectionalLight::from_az_el(30.0, 40.0, [1.5; 3])],
        [0.0; 3],
        [0.0; 4],
    );
    for cam in cameras(scene.frame()) {
        let a = render(&scene, &cam, 2, &white, &direct_only, ColorSource::White);
        let b = render_occluded(
            &scene,
            &cam,
            2,
            &white,
            &direct_only,
            ColorSource::White,
            Some(&occ),
        );
        assert_eq!(a, b, "direct lights are never occluded");
        let a = render(&scene, &cam, 2, &white, &lit(), ColorSource::White);
        let b = render_occluded(
            &scene,
            &cam,
            2,
            &white,
            &lit(),
            ColorSource::White,
            Some(&occ),
        );
        let mut darker = 0;
        for (p, q) in a.pixels.iter().zip(&b.pixels) {
            for c in 0..3 {
                assert!(q[c] <= p[c] + 1e-6, "{q:?} brighter than {p:?}");
            }
            darker += (q[0] < p[0] - 1e-3) as usize;
        }
        assert!(darker > 20, "only {darker} pixels darkened");
    }
}

#[test]
fn occluded_renders_are_bit_identical_on_one_and_two_threads() {
    let set = spheres(400, 3);
    let scene = Scene::new(&set);
    let ao = SceneAo::new(&scene, rays(6));
    let phong = Phong::povray([0.7; 3], [0.4; 3], 30.0);
    let run = |threads: usize, cam: &Camera| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| {
                let occ = ao.occlusion(&scene);
                render_occluded(
                    &scene,
                    cam,
                    2,
                    &phong,
                    &lit(),
                    ColorSource::White,
                    Some(&occ),
                )
            })
    };
    for cam in cameras(scene.frame()) {
        assert_eq!(run(1, &cam), run(2, &cam));
    }
}
