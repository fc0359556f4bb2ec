//! Analytic and brute-force checks of cameras, first hits and renders.

use ndfi_math::{Image, SplitMix64, Vec3};
use ndfi_particles::ParticleSet;
use ndfi_raycast::*;
use ndfi_shade::{DirectionalLight, Lambert, Lighting, Phong};

/// Seeded spheres in a cube of half-size 5 with per-particle radii in [0.2, 1).
fn random_spheres(n: usize, seed: u64) -> ParticleSet {
    let mut rng = SplitMix64::new(seed);
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| (rng.next_f64() * 10.0 - 5.0) as f32))
        .collect();
    let mut set = ParticleSet::from_positions(&pos, 1.0);
    set.radius = Some(
        (0..n)
            .map(|_| (0.2 + 0.8 * rng.next_f64()) as f32)
            .collect(),
    );
    set
}

fn lighting() -> Lighting {
    Lighting {
        lights: vec![DirectionalLight::from_az_el(30.0, 40.0, [2.0, 1.8, 1.5])],
        ambient: [0.05; 3],
        background: [0.1, 0.2, 0.3, 0.0],
        env: None,
        ao_strength: 1.0,
    }
}

fn cameras(set: &ParticleSet, w: u32, h: u32) -> Vec<Camera> {
    let frame = set.bounding_sphere();
    let mut out = Vec::new();
    for (az, el) in [(0.0, 0.0), (37.0, 21.0), (200.0, -60.0), (0.0, 90.0)] {
        let b = ViewBasis::from_az_el(az, el);
        out.push(Camera::ortho(frame, b, w, h));
        out.push(Camera::perspective(
            frame,
            b,
            2.5 * frame.radius,
            50.0,
            w,
            h,
        ));
    }
    out
}

/// Nearest entering hit with t > 0 in f64 over all spheres: (t, particle).
fn brute(set: &ParticleSet, frame_c: Vec3, ray: &Ray) -> Option<(f64, usize)> {
    let o = Vec3::from_f32(ray.origin);
    let d = Vec3::from_f32(ray.dir).normalize();
    let mut best: Option<(f64, usize)> = None;
    for i in 0..set.len() {
        let p = Vec3::from_f32(set.position(i)) - frame_c;
        let r = set.radius_of(i) as f64;
        let oc = p - o;
        let b = oc.dot(d);
        let l = oc - d * b;
        let disc = r * r - l.dot(l);
        if disc < 0.0 {
            continue;
        }
        let t = b - disc.sqrt();
        if t > 0.0 && best.is_none_or(|(bt, _)| t < bt) {
            best = Some((t, i));
        }
    }
    best
}

/// Every reported hit lies on its sphere with a consistent normal, and no
/// sphere is hit closer; misses are misses up to grazing rounding.
fn check_against_brute_force(
    set: &ParticleSet,
    cam: &Camera,
    hits_of: impl Fn(&mut dyn FnMut(u32, u32, &[Option<Hit>])),
) -> usize {
    let c = set.bounding_sphere().center;
    let eps = 1e-4 * set.bounding_sphere().radius;
    let s = 2;
    let mut n_hits = 0;
    hits_of(&mut |x, y, hits| {
        assert_eq!(hits.len(), 4);
        for (k, h) in hits.iter().enumerate() {
            let (ox, oy) = sample_offset(s, k as u32);
            let ray = cam.ray(x as f64 + ox, y as f64 + oy);
            let want = brute(set, c, &ray);
            match (h, want) {
                (Some(h), Some((bt, _))) => {
                    n_hits += 1;
                    let i = h.particle as usize;
                    let p = Vec3::from_f32(set.position(i)) - c;
                    let q = Vec3::from_f32(ray.origin)
                        + Vec3::from_f32(ray.dir).normalize() * h.t as f64;
                    let r = set.radius_of(i) as f64;
                    assert!(
                        ((q - p).length() - r).abs() < eps,
                        "hit off its sphere at ({x},{y},{k})"
                    );
                    assert!(
                        (h.t as f64) < bt + eps,
                        "closer hit exists at ({x},{y},{k}): {} vs {bt}",
                        h.t
                    );
                    assert!(
                        ((h.t as f64) - bt).abs() < eps,
                        "({x},{y},{k}): t {} vs brute {bt}",
                        h.t
                    );
                    let n = (q - p) / r;
                    assert!(
                        (h.normal - n).length() < 1e-3,
                        "normal {:?} vs {n:?}",
                        h.normal
                    );
                    assert!((h.normal.length() - 1.0).abs() < 1e-6);
                    assert!((cam.basis().to_world(h.view_normal) - h.normal).length() < 1e-5);
                    if matches!(cam, Camera::Ortho(_)) {
                        assert!(h.view_normal.z >= 0.0);
                    }
                }
                (None, None) => {}
                (got, want) => {
                    // Only a grazing ray may disagree: recheck its margin.
                    let (i, _) = match (got, want) {
                        (Some(h), _) => (h.particle as usize, 0),
                        (_, Some((_, i))) => (i, 0),
                        _ => unreachable!(),
                    };
                    let p = Vec3::from_f32(set.position(i)) - c;
                    let o = Vec3::from_f32(ray.origin);
                    let d = Vec3::from_f32(ray.dir).normalize();
                    let l = (p - o) - d * (p - o).dot(d);
                    let r = set.radius_of(i) as f64;
                    assert!(
                        (l.length() - r).abs() < eps,
                        "({x},{y},{k}) got {got:?} want {want:?}"
                    );
                }
            }
        }
    });
    n_hits
}

#[test]
fn hits_match_brute_force_for_splat_and_rays() {
    let set = random_spheres(300, 11);
    let scene = Scene::new(&set);
    for cam in cameras(&set, 37, 29) {
        let h = cam.height();
        let a = check_against_brute_force(&set, &cam, |sink| {
            scene.trace_rows(&cam, 2, 0..h, &mut |x, y, hs| sink(x, y, hs))
        });
        let b = check_against_brute_force(&set, &cam, |sink| {
            scene.trace_rows_by_rays(&cam, 2, 0..h, &mut |x, y, hs| sink(x, y, hs))
        });
        assert!(a > 500, "too few hits to mean anything: {a}");
        assert!(a.abs_diff(b) <= 2, "splat {a} vs rays {b}");
    }
}

#[test]
fn single_sphere_coverage_is_its_area() {
    let r = 3.0f32;
    let set = ParticleSet::from_positions(&[[1.0, 2.0, 3.0]], r);
    let scene = Scene::new(&set);
    let frame = set.bounding_sphere();
    assert_eq!(frame.radius, r as f64);
    let (w, s) = (64u32, 4u32);
    let cam = Camera::ortho(frame, ViewBasis::from_az_el(10.0, 20.0), w, w);
    let light = Lighting {
        lights: vec![],
        ambient: [1.0; 3],
        background: [0.0; 4],
        env: None,
        ao_strength: 1.0,
    };
    let img = render(
        &scene,
        &cam,
        s,
        &Lambert { albedo: [1.0; 3] },
        &light,
        ColorSource::White,
    );
    let covered: f64 = img.pixels.iter().map(|p| p[3] as f64).sum();
    // Pixel area (2R/W)²; the disc is πr². Lattice-count error ~ perimeter·spacing.
    let pixel_area = (2.0 * r as f64 / w as f64).powi(2);
    let want = std::f64::consts::PI * (r as f64).powi(2) / pixel_area;
    assert!(
        (covered - want).abs() < 0.003 * want,
        "covered {covered} vs {want}"
    );
    // Ambient-only shading of a white sphere: RGB = coverage.
    assert!(img.pixels.iter().all(|p| (p[0] - p[3]).abs() < 1e-6));
    assert_eq!(img.get(w / 2, w / 2)[3], 1.0);
    assert_eq!(img.get(0, 0)[3], 0.0);
}

/// Positions on a 1/8 grid and radii 1/2, 1/4: exactly representable in f32
/// after a translation by 10⁵.
fn grid_set(offset: [f32; 3]) -> ParticleSet {
    let mut rng = SplitMix64::new(5);
    let pos: Vec<[f32; 3]> = (0..400)
        .map(|_| [0, 1, 2].map(|k| ((rng.next_u64() % 64) as f32 - 32.0) / 8.0 + offset[k]))
        .collect();
    let mut set = ParticleSet::from_positions(&pos, 0.5);
    set.radius = Some(
        (0..400)
            .map(|i| if i % 3 == 0 { 0.25 } else { 0.5 })
            .collect(),
    );
    set
}

#[test]
fn image_is_invariant_under_translation_by_1e5() {
    let a = grid_set([0.0; 3]);
    let b = grid_set([1e5, -1e5, 1e5]);
    for i in 0..a.len() {
        assert_eq!(
            a.x[i] as f64 + 1e5,
            b.x[i] as f64,
            "setup: not exactly representable"
        );
    }
    let (sa, sb) = (Scene::new(&a), Scene::new(&b));
    let brdf = Phong::povray([0.7; 3], [0.3; 3], 20.0);
    for (ca, cb) in cameras(&a, 40, 40).into_iter().zip(cameras(&b, 40, 40)) {
        let ia = render(&sa, &ca, 2, &brdf, &lighting(), ColorSource::White);
        let ib = render(&sb, &cb, 2, &brdf, &lighting(), ColorSource::White);
        assert!(ia.pixels.iter().any(|p| p[3] > 0.0));
        assert_eq!(ia, ib, "{ca:?}");
    }
}

#[test]
fn output_is_bit_identical_for_any_thread_count_and_row_split() {
    let set = random_spheres(2000, 3);
    let scene = Scene::new(&set);
    let brdf = Phong::povray([0.7; 3], [0.3; 3], 20.0);
    let run = |threads: usize| -> Vec<Image> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            cameras(&set, 45, 33)
                .iter()
                .map(|cam| {
                    render(
                        &Scene::new(&set),
                        cam,
                        3,
                        &brdf,
                        &lighting(),
                        ColorSource::White,
                    )
                })
                .collect()
        })
    };
    let one = run(1);
    assert_eq!(one, run(2));
    // An arbitrary caller split of the rows gives the same pixels.
    for (cam, whole) in cameras(&set, 45, 33).iter().zip(&one) {
        let w = cam.width() as usize;
        let mut top = vec![[0.0; 4]; 7 * w];
        let mut rest = vec![[0.0; 4]; (cam.height() as usize - 7) * w];
        render_rows(
            &scene,
            cam,
            3,
            &brdf,
            &lighting(),
            ColorSource::White,
            0..7,
            &mut top,
        );
        render_rows(
            &scene,
            cam,
            3,
            &brdf,
            &lighting(),
            ColorSource::White,
            7..cam.height(),
            &mut rest,
        );
        top.extend(rest);
        assert_eq!(&top, &whole.pixels);
    }
}

#[test]
fn per_particle_colour_tints_the_diffuse_term() {
    let mut set = ParticleSet::from_positions(&[[0.0, 0.0, 0.0]], 1.0);
    set.color = Some(vec![[1.0, 0.5, 0.0, 1.0]]);
    let scene = Scene::new(&set);
    let cam = Camera::ortho(set.bounding_sphere(), ViewBasis::from_az_el(0.0, 0.0), 8, 8);
    let light = Lighting {
        lights: vec![],
        ambient: [0.8; 3],
        background: [0.0; 4],
        env: None,
        ao_strength: 1.0,
    };
    let img = render(
        &scene,
        &cam,
        1,
        &Lambert { albedo: [1.0; 3] },
        &light,
        ColorSource::Particles(&set),
    );
    assert_eq!(img.get(4, 4), [0.8, 0.4, 0.0, 1.0]);
}

#[test]
fn camera_basis_is_orthonormal_right_handed_with_stated_conventions() {
    let close = |a: Vec3, b: Vec3| (a - b).length() < 1e-12;
    for az in [0.0, 45.0, 90.0, 180.0, 271.0] {
        for el in [-90.0, -89.0, -30.0, 0.0, 30.0, 89.9999, 90.0] {
            let b = ViewBasis::from_az_el(az, el);
            for v in [b.omega, b.right, b.up] {
                assert!((v.length() - 1.0).abs() < 1e-12);
            }
            assert!(b.omega.dot(b.right).abs() < 1e-12 && b.omega.dot(b.up).abs() < 1e-12);
            assert!(b.right.dot(b.up).abs() < 1e-12);
            assert!(
                close(b.right.cross(b.up), b.omega),
                "not right-handed at {az},{el}"
            );
        }
    }
    let b = ViewBasis::from_az_el(0.0, 0.0);
    assert!(close(b.omega, Vec3::X) && close(b.right, Vec3::Y) && close(b.up, Vec3::Z));
    // Straight down: fallback up +y gives a map view.
    let b = ViewBasis::from_direction(Vec3::Z, Vec3::Z);
    assert!(close(b.omega, Vec3::Z) && close(b.right, Vec3::X) && close(b.up, Vec3::Y));
    let b = ViewBasis::from_az_el(0.0, 90.0);
    assert!(close(b.omega, Vec3::Z) && (b.up.z).abs() < 1e-12);
}

#[test]
fn ortho_framing_puts_the_bounding_sphere_exactly_in_the_square() {
    let set = random_spheres(50, 9);
    let frame = set.bounding_sphere();
    let b = ViewBasis::from_az_el(33.0, 12.0);
    let cam = Camera::ortho(frame, b, 100, 100);
    let uv = |px: f64, py: f64| {
        let o = Vec3::from_f32(cam.ray(px, py).origin);
        (o.dot(b.right), o.dot(b.up), o.dot(b.omega))
    };
    let tol = 1e-6 * frame.radius;
    let (u, v, w) = uv(0.0, 0.0);
    assert!(
        (u + frame.radius).abs() < tol
            && (v - frame.radius).abs() < tol
            && (w - frame.radius).abs() < tol
    );
    let (u, v, _) = uv(100.0, 100.0);
    assert!((u - frame.radius).abs() < tol && (v + frame.radius).abs() < tol);
    let (u, v, _) = uv(50.0, 50.0);
    assert!(u.abs() < tol && v.abs() < tol);
    assert!(close3(cam.ray(3.0, 4.0).dir, -b.omega));
}

fn close3(a: [f32; 3], b: Vec3) -> bool {
    (Vec3::from_f32(a) - b).length() < 1e-6
}

#[test]
fn sample_offsets_are_the_stratified_centres() {
    assert_eq!(sample_offsets(1).collect::<Vec<_>>(), vec![(0.5, 0.5)]);
    let v: Vec<_> = sample_offsets(4).collect();
    assert_eq!(v.len(), 16);
    assert_eq!(v[0], (0.125, 0.125));
    assert_eq!(v[1], (0.375, 0.125));
    assert_eq!(v[4], (0.125, 0.375));
}

#[test]
fn pyramid_equals_full_render_downsampled() {
    let set = random_spheres(3000, 4);
    let scene = Scene::new(&set);
    let brdf = Lambert { albedo: [0.8; 3] };
    let cam = Camera::ortho(
        set.bounding_sphere(),
        ViewBasis::from_az_el(20.0, 30.0),
        12,
        10,
    );
    let levels = render_pyramid(
        &scene,
        &cam,
        2,
        &brdf,
        &lighting(),
        ColorSource::White,
        None,
        3,
    );
    assert_eq!(levels.len(), 3);
    let full = render(
        &scene,
        &cam.with_resolution(96, 80),
        2,
        &brdf,
        &lighting(),
        ColorSource::White,
    );
    let mut want = full.downsample2x2();
    for got in &levels {
        assert_eq!(got, &want);
        want = want.downsample2x2();
    }
    assert_eq!((levels[2].width, levels[2].height), (12, 10));
}

#[test]
fn empty_set_renders_the_background() {
    let set = ParticleSet::new();
    let scene = Scene::new(&set);
    assert!(scene.is_empty());
    let cam = Camera::ortho(set.bounding_sphere(), ViewBasis::from_az_el(0.0, 0.0), 4, 3);
    let img = render(
        &scene,
        &cam,
        2,
        &Lambert { albedo: [1.0; 3] },
        &lighting(),
        ColorSource::White,
    );
    assert!(img.pixels.iter().all(|p| *p == lighting().background));
}

/// The orthographic whole-view splatter against one ray per sample through
/// the tree: the same particle at every sample, up to grazing rays and near
/// ties (which must be rare and within rounding), for zoomed and panned
/// windows that cut spheres at their edges; and a view prepared once equals
/// views prepared per row range, bit for bit.
#[test]
fn whole_view_splat_equals_ray_path_hit_for_hit() {
    // Dense enough that whole column blocks fill and occlusion culling acts.
    let set = random_spheres(20_000, 21);
    let scene = Scene::new(&set);
    let frame = set.bounding_sphere();
    let eps = 1e-4 * frame.radius;
    let (w, h, s) = (53u32, 41u32, 3u32);
    let mut compared = 0usize;
    for (k, (az, el)) in [(0.0, 0.0), (37.0, 21.0), (200.0, -60.0), (0.0, 90.0)]
        .into_iter()
        .enumerate()
    {
        let Camera::Ortho(mut oc) = Camera::ortho(frame, ViewBasis::from_az_el(az, el), w, h)
        else {
            unreachable!()
        };
        // Window edges cut through spheres; the last view is the plain framing.
        if k < 3 {
            oc.zoom = 1.7 + k as f64;
            oc.pan = [0.3 * frame.radius, -0.2 * frame.radius];
        }
        let cam = Camera::Ortho(oc);
        let mut splat = Vec::new();
        scene
            .sampler(&cam, s)
            .trace_rows(0..h, &mut |x, y, hs| splat.push((x, y, hs.to_vec())));
        let mut rays = Vec::new();
        scene.trace_rows_by_rays(&cam, s, 0..h, &mut |x, y, hs| {
            rays.push((x, y, hs.to_vec()))
        });
        assert_eq!(splat.len(), (w * h) as usize);
        // Row ranges prepared on their own give the same hits.
        let mut split = Vec::new();
        for rows in [0..5, 5..6, 6..h] {
            scene.trace_rows(&cam, s, rows, &mut |x, y, hs| {
                split.push((x, y, hs.to_vec()))
            });
        }
        assert!(
            split == splat,
            "view {k}: row-range preparation changed hits"
        );
        let (mut hits, mut tolerated) = (0usize, 0usize);
        for ((x, y, a), (rx, ry, b)) in splat.iter().zip(&rays) {
            assert_eq!((x, y), (rx, ry));
            for (i, (a, b)) in a.iter().zip(b).enumerate() {
                compared += 1;
                match (a, b) {
                    (None, None) => {}
                    (Some(a), Some(b)) if a.particle == b.particle => {
                        hits += 1;
                        assert!(((a.t - b.t) as f64).abs() < eps, "t {} vs {}", a.t, b.t);
                        assert!((a.view_normal - b.view_normal).length() < 1e-3);
                    }
                    (Some(a), Some(b)) => {
                        // A near tie between two spheres.
                        assert!(
                            ((a.t - b.t) as f64).abs() < eps,
                            "({x},{y},{i}) {a:?} vs {b:?}"
                        );
                        tolerated += 1;
                    }
                    (got, want) => {
                        // A grazing sample: on its sphere's silhouette.
                        let hit = got.or(*want).unwrap();
                        assert!(
                            hit.view_normal.z < 0.02,
                            "({x},{y},{i}) {got:?} vs {want:?}"
                        );
                        tolerated += 1;
                    }
                }
            }
        }
        assert!(
            hits > 2000,
            "view {k}: too few hits to mean anything: {hits}"
        );
        assert!(
            tolerated * 1000 <= hits,
            "view {k}: {tolerated} mismatches of {hits}"
        );
    }
    assert_eq!(compared, 4 * (w * h * s * s) as usize);
}

#[test]
fn strata_rounds_are_nested_and_end_in_the_full_grid() {
    for s in [1, 2, 3, 4, 5, 6, 8, 12] {
        let rounds = Strata::rounds(s);
        assert_eq!(rounds[0].per_side(), 1, "S {s}: one sample first");
        assert_eq!(*rounds.last().unwrap(), Strata::full(s), "S {s}");
        let taken = |st: &Strata| -> std::collections::BTreeSet<u32> {
            let m = st.per_side();
            (0..m * m).map(|k| st.sample_index(k % m, k / m)).collect()
        };
        for pair in rounds.windows(2) {
            let (a, b) = (taken(&pair[0]), taken(&pair[1]));
            assert!(a.is_subset(&b) && a.len() < b.len(), "S {s}: {a:?} ⊄ {b:?}");
        }
        // Offsets are sample_offsets' own, bit for bit.
        for st in &rounds {
            let m = st.per_side();
            for t in 0..m {
                let k = st.sample_index(t, t);
                assert_eq!(st.offset(t), sample_offset(s, k).0);
                assert_eq!(st.offset(t), sample_offset(s, k).1);
            }
        }
    }
}

/// A sampler of some strata gives the full sampler's hits at those samples,
/// bit for bit, for both cameras (the progressive live NDF relies on it).
#[test]
fn a_strata_sampler_gives_the_full_samplers_hits_at_its_samples() {
    let set = random_spheres(3000, 11);
    let scene = Scene::new(&set);
    for cam in cameras(&set, 37, 23) {
        for s in [4u32, 6, 3] {
            let mut full = std::collections::HashMap::new();
            scene
                .sampler(&cam, s)
                .trace_rows(0..cam.height(), &mut |x, y, h| {
                    full.insert((x, y), h.to_vec());
                });
            for st in Strata::rounds(s) {
                let m = st.per_side();
                let mut pixels = 0;
                scene
                    .sampler_of(&cam, st)
                    .trace_rows(0..cam.height(), &mut |x, y, h| {
                        pixels += 1;
                        assert_eq!(h.len() as u32, m * m);
                        for (k, hit) in h.iter().enumerate() {
                            let k = k as u32;
                            let i = st.sample_index(k % m, k / m) as usize;
                            assert_eq!(*hit, full[&(x, y)][i], "{cam:?} S {s} m {m} ({x},{y})");
                        }
                    });
                assert_eq!(pixels, cam.width() * cam.height());
            }
        }
    }
}
