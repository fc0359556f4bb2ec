//! Analytic and structural properties of the density volume, the ray
//! marcher and the blend.

use ndfi_math::{SplitMix64, Vec3};
use ndfi_particles::ParticleSet;
use ndfi_raycast::{render, Camera, ColorSource, Ray, Scene, ViewBasis};
use ndfi_shade::{DirectionalLight, Lambert, Lighting};
use ndfi_volume::*;

/// erf(3/√2): the mass of a 1D Gaussian within ±3σ.
const ERF_3_OVER_SQRT2: f64 = 0.997_300_203_936_739_8;

fn lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(30.0, 40.0, [1.0, 0.9, 0.8])],
        [0.1; 3],
        [0.05, 0.1, 0.2, 0.5],
    )
}

const BRDF: Lambert = Lambert { albedo: [0.8; 3] };

fn shading<'a>(l: &'a Lighting, tf: &'a TransferFunction) -> Shading<'a> {
    Shading {
        brdf: &BRDF,
        lighting: l,
        tf,
    }
}

/// `n` spheres of radius `r` uniformly in the cube `[0, side]³`.
fn cloud(n: usize, side: f32, r: f32, seed: u64) -> ParticleSet {
    let mut rng = SplitMix64::new(seed);
    let pts: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * side))
        .collect();
    ParticleSet::from_positions(&pts, r)
}

fn all_samples(vol: &Volume, ray: &Ray, t_min: f32, fp: Footprint, sh: Shading) -> Vec<Sample> {
    let mut out = Vec::new();
    vol.march(ray, t_min, fp, sh, &mut |s| {
        out.push(*s);
        true
    });
    out
}

fn front_to_back(samples: &[Sample]) -> Accum {
    let mut acc = Accum::default();
    for s in samples {
        acc.add_behind(s);
    }
    acc
}

const LEVEL0: Footprint = Footprint {
    at_origin: 0.0,
    per_t: 0.0,
};

/// The continuous model: opacity `1 − exp(−∫κρ ds)` of one truncated
/// Gaussian along a ray through its centre, `∫ρ ds = A·σ·√(2π)·erf(3/√2)`.
/// The marcher is a midpoint rule on the trilinear interpolant; along a
/// voxel row through the centre that is the trapezoid rule on the voxel
/// values, whose error is bounded by the kernel's jump at 3σ:
/// `|Δ∫ρ| ≤ 2·h·A·e^{−9/2}`, shrinking with the voxel (and step).
#[test]
fn blob_opacity_matches_the_continuous_integral() {
    let r = 0.5f32;
    let set = ParticleSet::from_positions(&[[1.25, -2.0, 3.5]], r);
    let l = lighting();
    let mut errors = Vec::new();
    for grid in [4u32, 8, 16, 32] {
        let vol = Volume::build(
            &set,
            &VolumeParams {
                grid: Some(grid),
                ..Default::default()
            },
        )
        .unwrap();
        let h = vol.level(0).voxel() as f64;
        let k = Kernel::for_particle(r, h as f32, 1.0);
        let (a, s) = (k.amplitude as f64, k.sigma as f64);
        // Keep the ramp linear (peak at 0.5) and the optical depth near 1.
        let density_scale = (0.5 / a) as f32;
        let line = a * s * (2.0 * std::f64::consts::PI).sqrt() * ERF_3_OVER_SQRT2;
        let kappa_per_rho = density_scale as f64 * 0.75 / r as f64;
        let opacity_scale = (1.0 / (kappa_per_rho * line)) as f32;
        let tf = TransferFunction {
            density_scale,
            opacity_scale,
            color: [1.0; 3],
        };
        let per_rho = opacity_scale as f64 * kappa_per_rho;
        let tau = per_rho * line;
        for dir in [[-1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]] {
            let ray = Ray {
                origin: dir.map(|d| -10.0 * d),
                dir,
            };
            let acc = front_to_back(&all_samples(
                &vol,
                &ray,
                f32::NEG_INFINITY,
                LEVEL0,
                shading(&l, &tf),
            ));
            let got = -(1.0 - acc.alpha as f64).ln();
            let bound = per_rho * 2.0 * h * a * (-4.5f64).exp() + 1e-4;
            let err = (got - tau).abs();
            assert!(
                err <= bound,
                "grid {grid}: depth {got} vs {tau}, err {err} > {bound}"
            );
            errors.push(err);
        }
    }
    assert!(
        errors[9] < errors[0],
        "error must fall with the step: {errors:?}"
    );
}

/// Stored gradients are the analytic derivative `−ρ·(x−p)/σ²` at voxel
/// centres, and interpolated ones point inwards, so the shading normal
/// `−∇ρ/|∇ρ|` points away from the particle.
#[test]
fn splat_gradient_points_inwards() {
    let r = 1.0f32;
    let set = ParticleSet::from_positions(&[[0.3, 0.2, -0.1]], r);
    let vol = Volume::build(
        &set,
        &VolumeParams {
            grid: Some(24),
            ..Default::default()
        },
    )
    .unwrap();
    let g = vol.level(0);
    let k = Kernel::for_particle(r, g.voxel(), 1.0);
    let [nx, ny, nz] = g.dims();
    let mut checked = 0;
    for kz in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let v = g.get(i, j, kz);
                let x = g.voxel_center(i, j, kz);
                let d2: f32 = x.iter().map(|c| c * c).sum();
                if d2 >= (3.0 * k.sigma).powi(2) * 0.999 {
                    continue;
                }
                let rho = k.amplitude * (-d2 / (2.0 * k.sigma * k.sigma)).exp();
                assert!((v[0] - rho).abs() <= 1e-5 * k.amplitude, "{v:?} vs {rho}");
                for a in 0..3 {
                    let want = -rho * x[a] / (k.sigma * k.sigma);
                    assert!((v[1 + a] - want).abs() <= 1e-5 * k.amplitude / k.sigma);
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 1000, "{checked}");

    let mut rng = SplitMix64::new(3);
    for n in 0..200 {
        let dir = Vec3::new(
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
            rng.next_f64() - 0.5,
        )
        .normalize();
        let dist = k.sigma as f64 * (0.3 + 1.7 * n as f64 / 200.0);
        let p = dir * dist;
        let v = g.sample([p.x as f32, p.y as f32, p.z as f32]);
        let normal = -Vec3::new(v[1] as f64, v[2] as f64, v[3] as f64).normalize();
        assert!(normal.dot(dir) > 0.98, "at {p:?}: normal {normal:?}");
    }
}

#[test]
fn front_to_back_equals_back_to_front() {
    let set = cloud(400, 10.0, 0.4, 1);
    let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
    let l = lighting();
    let tf = TransferFunction {
        density_scale: 2.0,
        opacity_scale: 0.3,
        color: [0.9, 0.6, 0.3],
    };
    let cam = Camera::ortho(
        set.bounding_sphere(),
        ViewBasis::from_az_el(20.0, 30.0),
        9,
        9,
    );
    let mut rng = SplitMix64::new(9);
    let mut nonempty = 0;
    for _ in 0..30 {
        let ray = cam.ray(rng.next_f64() * 9.0, rng.next_f64() * 9.0);
        let samples = all_samples(&vol, &ray, f32::NEG_INFINITY, LEVEL0, shading(&l, &tf));
        let (f, b) = (front_to_back(&samples), composite_back_to_front(&samples));
        for c in 0..3 {
            assert!((f.rgb[c] - b.rgb[c]).abs() <= 1e-5, "{f:?} vs {b:?}");
        }
        assert!((f.alpha - b.alpha).abs() <= 1e-5, "{f:?} vs {b:?}");
        nonempty += usize::from(f.alpha > 0.1);
    }
    assert!(nonempty > 10, "{nonempty}");
}

/// The renderer is the front-to-back composite stopped at 0.99, over the
/// background as `ndfi_raycast::render` composites it.
#[test]
fn render_is_the_ray_composite_over_the_background() {
    let set = cloud(300, 8.0, 0.5, 2);
    let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
    let l = lighting();
    let tf = TransferFunction {
        density_scale: 1.0,
        opacity_scale: 2.0,
        color: [1.0; 3],
    };
    let cam = Camera::ortho(
        set.bounding_sphere(),
        ViewBasis::from_az_el(10.0, 5.0),
        16,
        12,
    );
    let img = render_volume(&vol, &cam, &BRDF, &l, &tf);
    let bg = l.background;
    for (x, y) in [(0u32, 0u32), (8, 6), (3, 9), (15, 11), (7, 2)] {
        let ray = cam.ray(x as f64 + 0.5, y as f64 + 0.5);
        let fp = Footprint::of_pixel(&cam, x as f64 + 0.5, y as f64 + 0.5);
        let samples = all_samples(&vol, &ray, f32::NEG_INFINITY, fp, shading(&l, &tf));
        let full = front_to_back(&samples);
        let px = img.get(x, y);
        // Early termination leaves out at most 1 − 0.99 of the opacity.
        assert!(px[3] <= full.over(bg)[3] + 1e-6 && px[3] >= full.over(bg)[3] - 0.011);
        if full.alpha < OPAQUE {
            assert_eq!(px, full.over(bg));
        }
    }
    let center = img.get(8, 6);
    assert!(center[3] > bg[3], "the cloud is visible: {center:?}");
}

#[test]
fn mip_of_a_constant_volume_is_constant() {
    for value in [[0.75f32, -0.25, 0.5, 1.0], [0.3, 0.1, -0.7, 1e-3]] {
        let mut g = Grid::from_fn([5, 3, 7], 0.5, [-1.0, 0.0, 2.0], |_, _, _| value);
        let dims = mip_dims([5, 3, 7]);
        for want in &dims[1..] {
            g = g.downsample();
            assert_eq!(g.dims().map(|n| n as u64), *want);
            for v in g.voxels() {
                for c in 0..4 {
                    assert!(
                        (v[c] - value[c]).abs() <= value[c].abs() * 2.0 * f32::EPSILON,
                        "{v:?} vs {value:?}"
                    );
                }
            }
        }
        assert_eq!(g.dims(), [1, 1, 1]);
        // The first value's sums are exact in f32: the mean is exact too.
        if value[0] == 0.75 {
            assert_eq!(g.voxels()[0], value);
        }
    }
}

/// Mip levels are means: at even sizes the total mass `Σρ·h³` is kept, and
/// level 0 holds the truncated kernel mass (97.07 % of the sphere volume).
#[test]
fn mip_levels_keep_the_mass() {
    let r = 0.7f32;
    let set = cloud(50, 6.0, r, 4);
    let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
    let mass = |g: &Grid| -> f64 {
        let h = g.voxel() as f64;
        g.voxels().iter().map(|v| v[0] as f64).sum::<f64>() * h * h * h
    };
    let sphere = 4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3);
    let truncated = 0.970_709_4 * sphere * 50.0;
    let m0 = mass(vol.level(0));
    assert!((m0 / truncated - 1.0).abs() < 0.02, "{m0} vs {truncated}");
    for pair in vol.levels().windows(2) {
        let even = pair[0].dims().iter().all(|n| n % 2 == 0);
        if even {
            let (a, b) = (mass(&pair[0]), mass(&pair[1]));
            assert!((a - b).abs() <= 1e-4 * a, "{a} vs {b}");
        }
    }
    assert_eq!(
        vol.memory_bytes(),
        state_bytes(vol.level(0).dims().map(|n| n as u64))
    );
}

#[test]
fn volume_and_images_are_bit_identical_for_any_thread_count() {
    // More than one binning chunk of 65536 particles.
    let set = cloud(70_000, 40.0, 0.5, 5);
    let scene = Scene::new(&set);
    let l = lighting();
    let tf = TransferFunction::default();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
            let cam = Camera::perspective(
                set.bounding_sphere(),
                ViewBasis::from_az_el(30.0, 20.0),
                60.0,
                45.0,
                24,
                20,
            );
            let img = render_volume(&vol, &cam, &BRDF, &l, &tf);
            let blend = render_blend(
                &vol,
                &scene,
                &set,
                &cam,
                &BRDF,
                &l,
                &tf,
                BlendParams::default(),
            );
            let bits: Vec<[u32; 4]> = vol
                .levels()
                .iter()
                .flat_map(|g| g.voxels().iter().map(|v| v.map(f32::to_bits)))
                .collect();
            (bits, img, blend)
        })
    };
    let (a, b) = (run(1), run(2));
    assert!(a.0 == b.0, "volumes differ");
    assert_eq!(a.1, b.1);
    assert_eq!(a.2, b.2);
}

#[test]
fn translated_data_gives_the_same_image() {
    let mut base = cloud(200, 8.0, 0.5, 6);
    // Coordinates on a 1/64 grid stay exact after the shift.
    for c in [&mut base.x, &mut base.y, &mut base.z] {
        for v in c.iter_mut() {
            *v = (*v * 64.0).round() / 64.0;
        }
    }
    let mut moved = base.clone();
    // Power-of-two shift: the offsets relative to c are exact in f64.
    for x in moved.x.iter_mut() {
        *x += 1024.0;
    }
    for z in moved.z.iter_mut() {
        *z -= 4096.0;
    }
    let l = lighting();
    let tf = TransferFunction::default();
    let image = |set: &ParticleSet| {
        let vol = Volume::build(set, &VolumeParams::default()).unwrap();
        let cam = Camera::ortho(
            set.bounding_sphere(),
            ViewBasis::from_az_el(45.0, 30.0),
            16,
            16,
        );
        render_volume(&vol, &cam, &BRDF, &l, &tf)
    };
    let (a, b) = (image(&base), image(&moved));
    assert!(a.pixels.iter().any(|p| p[3] > 0.9));
    assert!(a == b, "translated image differs");
}

#[test]
fn oversize_and_degenerate_grids_are_typed_errors() {
    let set = cloud(10, 5.0, 0.5, 7);
    let err = Volume::build(
        &set,
        &VolumeParams {
            grid: Some(100_000),
            ..Default::default()
        },
    )
    .unwrap_err();
    match err {
        VolumeError::GridTooLarge { bytes, budget, .. } => assert!(bytes > budget),
        e => panic!("{e:?}"),
    }
    // The automatic voxel cannot shrink the kernel margin below a few voxels.
    let tiny = VolumeParams {
        max_bytes: 100,
        ..Default::default()
    };
    assert!(matches!(
        Volume::build(&set, &tiny),
        Err(VolumeError::GridTooLarge { .. })
    ));
    let zero = VolumeParams {
        grid: Some(0),
        ..Default::default()
    };
    assert_eq!(
        Volume::build(&set, &zero).unwrap_err(),
        VolumeError::ZeroGrid(0)
    );
    assert_eq!(
        Volume::build(&ParticleSet::new(), &VolumeParams::default()).unwrap_err(),
        VolumeError::Empty
    );
    let mut bad = set.clone();
    bad.x[3] = f32::NAN;
    let nan = Volume::build(&bad, &VolumeParams::default());
    assert_eq!(nan.unwrap_err(), VolumeError::NotFinite { index: 3 });
}

#[test]
fn automatic_grid_fits_the_budget() {
    let set = cloud(2000, 100.0, 0.5, 8);
    let budget = 4 << 20;
    let vol = Volume::build(
        &set,
        &VolumeParams {
            max_bytes: budget,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(vol.memory_bytes() <= budget);
    // Coarsened from the mean radius, since 200³ voxels would not fit.
    assert!(vol.level(0).voxel() > 0.5);
    assert!(vol.memory_bytes() > budget / 4, "{}", vol.memory_bytes());
}

#[test]
fn level_follows_the_footprint() {
    let set = cloud(100, 10.0, 0.5, 10);
    let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
    let h = vol.level(0).voxel();
    assert_eq!(vol.level_for(0.0), 0);
    assert_eq!(vol.level_for(1.9 * h), 0);
    assert_eq!(vol.level_for(2.1 * h), 1);
    assert_eq!(vol.level_for(4.5 * h), 2);
    assert_eq!(vol.level_for(1e9), vol.levels().len() - 1);
    // A far perspective camera marches coarser levels with longer steps.
    let cam = Camera::perspective(
        set.bounding_sphere(),
        ViewBasis::from_az_el(0.0, 0.0),
        2000.0,
        30.0,
        8,
        8,
    );
    let ray = cam.ray(4.0, 4.0);
    let fp = Footprint::of_pixel(&cam, 4.0, 4.0);
    let (l, tf) = (lighting(), TransferFunction::default());
    let samples = all_samples(&vol, &ray, 0.0, fp, shading(&l, &tf));
    assert!(!samples.is_empty());
    let (last, inner) = samples.split_last().unwrap();
    for s in inner {
        assert!(s.level >= 1, "{s:?}");
        assert_eq!(s.step, 0.5 * vol.level(s.level as usize).voxel());
    }
    // The last step ends at the box exit.
    assert!(last.step <= 0.5 * vol.level(last.level as usize).voxel());
}

#[test]
fn perspective_camera_inside_the_volume_sees_it_all_around() {
    let set = cloud(3000, 10.0, 0.4, 11);
    let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
    let frame = set.bounding_sphere();
    let (l, tf) = (lighting(), TransferFunction::default());
    let mut opaque_pixels = 0;
    for (az, el) in [(0.0, 0.0), (90.0, 45.0), (200.0, -60.0)] {
        let cam = Camera::perspective(frame, ViewBasis::from_az_el(az, el), 1.0, 90.0, 10, 10);
        let img = render_volume(&vol, &cam, &BRDF, &l, &tf);
        for p in &img.pixels {
            assert!(p.iter().all(|c| c.is_finite()));
            // Every ray crosses at least ~4 units of the cloud.
            assert!(p[3] > 0.9, "{p:?}");
            opaque_pixels += usize::from(p[3] > 0.99);
        }
    }
    assert!(opaque_pixels > 0);
}

#[test]
fn blend_weight_is_a_smoothstep_between_the_thresholds() {
    let b = BlendParams {
        volume_px: 1.0,
        particle_px: 3.0,
    };
    assert_eq!(b.weight(0.5), 0.0);
    assert_eq!(b.weight(1.0), 0.0);
    assert_eq!(b.weight(2.0), 0.5);
    assert_eq!(b.weight(3.0), 1.0);
    assert_eq!(b.weight(30.0), 1.0);
    let mut last = 0.0;
    for i in 0..=100 {
        let w = b.weight(1.0 + 0.02 * i as f32);
        assert!(w >= last);
        last = w;
    }
}

/// Big thresholds give the volume image exactly; tiny ones give the direct
/// render (`ndfi_raycast::render`, one centre sample) wherever a sphere is
/// hit and the volume elsewhere.
#[test]
fn blend_limits_are_volume_and_direct_rendering() {
    let set = cloud(150, 10.0, 0.6, 12);
    let scene = Scene::new(&set);
    let vol = Volume::build(&set, &VolumeParams::default()).unwrap();
    let l = lighting();
    let tf = TransferFunction {
        color: [0.9, 0.7, 0.5],
        ..Default::default()
    };
    for cam in [
        Camera::ortho(
            set.bounding_sphere(),
            ViewBasis::from_az_el(30.0, 20.0),
            24,
            24,
        ),
        Camera::perspective(
            set.bounding_sphere(),
            ViewBasis::from_az_el(30.0, 20.0),
            25.0,
            40.0,
            24,
            24,
        ),
    ] {
        let volume = render_volume(&vol, &cam, &BRDF, &l, &tf);
        let blend = |volume_px, particle_px| {
            render_blend(
                &vol,
                &scene,
                &set,
                &cam,
                &BRDF,
                &l,
                &tf,
                BlendParams {
                    volume_px,
                    particle_px,
                },
            )
        };
        assert_eq!(blend(1e8, 1e9), volume);
        let crisp = blend(0.0, 1e-6);
        let direct = render(&scene, &cam, 1, &BRDF, &l, ColorSource::Uniform(tf.color));
        let mut hits = 0;
        for (i, (c, d)) in crisp.pixels.iter().zip(&direct.pixels).enumerate() {
            if d[3] == 1.0 {
                hits += 1;
                for k in 0..4 {
                    assert!((c[k] - d[k]).abs() < 1e-4, "pixel {i}: {c:?} vs {d:?}");
                }
            } else {
                assert_eq!(*c, volume.pixels[i], "pixel {i}");
            }
        }
        assert!(hits > 20, "{hits}");
    }
}

/// Empty-space skipping only skips blocks whose one-voxel surround is zero,
/// so a trilinear sample in a skipped block is exactly 0.
#[test]
fn empty_blocks_include_their_one_voxel_surround() {
    let g = Grid::from_fn([40, 40, 40], 1.0, [0.0; 3], |i, j, k| {
        if (i, j, k) == (16, 20, 20) {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            [0.0; 4]
        }
    });
    let d = [1.0, 0.0, 0.0];
    // Block x 0 (voxels 0..8) is empty: the run ends at its wall x = 8.
    assert_eq!(g.empty_run([3.0, 20.5, 20.5], d), Some(5.0));
    // Blocks x 1 and 2 see voxel 16 (block 1 through its surround).
    assert_eq!(g.empty_run([12.0, 20.5, 20.5], d), None);
    assert_eq!(g.empty_run([17.0, 20.5, 20.5], d), None);
    assert!(g.sample([15.9, 20.5, 20.5])[0] > 0.0);
    // Block x 3 starts at voxel 24: empty again.
    assert_eq!(g.empty_run([25.0, 20.5, 20.5], [-1.0, 0.0, 0.0]), Some(1.0));
    assert_eq!(g.empty_run([-1.0, 20.5, 20.5], d), None);
}
