//! Exact properties of NDF shading (docs/design.md §4): the white furnace, mip
//! linearity, agreement with the supersampled ground truth up to binning,
//! and the effective-BRDF tables.

mod common;

use common::{bake_open, random_spheres, rmse, scratch};
use ndfi_math::{Image, NormalMapping, Vec3};
use ndfi_ndf::{
    effective_brdf, render_imposter, render_imposter_into, shade_effective, shade_view,
    view_camera, views_for, BakeParams, Dtype, Imposter, MipChoice, ViewInterp,
};
use ndfi_particles::synth::SynthKind;
use ndfi_raycast::{render, ColorSource, Scene, ViewBasis};
use ndfi_shade::{
    bin_radiance, shade_slice, BlinnPhong, Brdf, DirectionalLight, EnvLight, EnvMap, Ggx, Lambert,
    Lighting, Phong,
};

fn params(res: u32, views: u32, bins: u32, spp: u32) -> BakeParams {
    BakeParams {
        res,
        views,
        bins,
        spp,
        ..BakeParams::default()
    }
}

fn all_brdfs() -> Vec<(&'static str, Box<dyn Brdf>)> {
    vec![
        ("lambert", Box::new(Lambert { albedo: [0.8; 3] })),
        (
            "phong-pov",
            Box::new(Phong::povray([0.6; 3], [0.4; 3], 20.0)),
        ),
        (
            "phong",
            Box::new(Phong::normalized([0.6; 3], [0.4; 3], 20.0)),
        ),
        (
            "blinn-pov",
            Box::new(BlinnPhong::povray([0.6; 3], [0.4; 3], 20.0)),
        ),
        (
            "blinn",
            Box::new(BlinnPhong::normalized([0.6; 3], [0.4; 3], 20.0)),
        ),
        ("ggx", Box::new(Ggx::new([0.7; 3], [0.04; 3], 0.4))),
    ]
}

fn cube_lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(40.0, 50.0, [2.0, 1.8, 1.5])],
        [0.02; 3],
        [0.1, 0.2, 0.3, 0.5],
    )
    .with_env(EnvLight::new(EnvMap::Cube, 0.7, 15.0))
}

fn baked_basis(imp: &Imposter, view: usize) -> ViewBasis {
    let grid = imp.info().view_grid();
    let v = grid.v as usize;
    let omega = grid.direction((view % v) as u32, (view / v) as u32);
    ViewBasis::from_direction(omega, imp.info().up)
}

fn max_abs_diff(a: &Image, b: &Image) -> f32 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0, f32::max)
}

#[test]
fn white_furnace_gives_exactly_the_coverage() {
    let set = random_spheres(6, 21);
    let imp = bake_open(&set, &params(32, 2, 8, 4), "shade_furnace.ndfi");
    let lighting = Lighting::new(vec![], [0.0; 3], [0.0; 4]).with_env(EnvLight::white());
    let brdf = Lambert { albedo: [1.0; 3] };
    let b2 = 64;
    let mut covered = 0;
    for view in 0..4 {
        let img = shade_view(&imp, 0, view, &baked_basis(&imp, view), &brdf, &lighting).unwrap();
        let slice = imp.view_slice(0, view).unwrap();
        for (px, hist) in img.pixels.iter().zip(slice.chunks(b2)) {
            let cov: f32 = hist.iter().sum();
            covered += usize::from(cov > 0.0);
            for c in 0..3 {
                assert!((px[c] - cov).abs() <= 2e-7, "{px:?} vs coverage {cov}");
            }
            assert!((px[3] - cov).abs() <= 2e-7);
        }
    }
    assert!(covered > 100, "the spheres cover some pixels ({covered})");
}

#[test]
fn shading_a_mip_level_equals_downsampling_the_shaded_image() {
    let set = random_spheres(40, 5);
    let imp = bake_open(&set, &params(32, 2, 8, 2), "shade_mip.ndfi");
    let lighting = cube_lighting();
    let levels = imp.info().levels.len();
    for (name, brdf) in all_brdfs() {
        for view in [0, 3] {
            let basis = baked_basis(&imp, view);
            let mut boxed = shade_view(&imp, 0, view, &basis, brdf.as_ref(), &lighting).unwrap();
            let peak = boxed.pixels.iter().flatten().fold(0.0f32, |a, &v| a.max(v));
            for level in 1..levels {
                boxed = boxed.downsample2x2();
                let direct =
                    shade_view(&imp, level, view, &basis, brdf.as_ref(), &lighting).unwrap();
                let d = max_abs_diff(&direct, &boxed);
                assert!(d <= 4e-6 * peak, "{name} view {view} level {level}: {d}");
                // The renderer picks exactly that level for that output size.
                let omega = basis.omega;
                let auto = render_imposter(
                    &imp,
                    omega,
                    direct.width,
                    brdf.as_ref(),
                    &lighting,
                    MipChoice::Auto,
                    ViewInterp::Nearest,
                );
                assert_eq!(auto, direct, "{name} level {level}");
            }
        }
    }
}

#[test]
fn ndf_shading_converges_to_the_ground_truth_as_bins_grow() {
    let set = SynthKind::parse("sphere-smooth", 20_000)
        .unwrap()
        .generate(1);
    let frame = set.bounding_sphere();
    let scene = Scene::with_frame(&set, frame);
    let (res, spp) = (64, 4);
    let lighting = cube_lighting();
    let lambert = Lambert { albedo: [0.8; 3] };
    let phong = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    let brdfs: [(&str, &dyn Brdf); 2] = [("lambert", &lambert), ("phong", &phong)];
    let mut errors = vec![vec![]; 2];
    let mut truth: Vec<Image> = vec![];
    let view = 1;
    for bins in [4, 8, 16] {
        let p = BakeParams {
            mapping: NormalMapping::Disc,
            ..params(res, 2, bins, spp)
        };
        let imp = bake_open(&set, &p, &format!("shade_gt_{bins}.ndfi"));
        let basis = baked_basis(&imp, view);
        for (i, (_, brdf)) in brdfs.iter().enumerate() {
            if truth.len() <= i {
                let cam = view_camera(frame, basis.omega, res);
                truth.push(render(
                    &scene,
                    &cam,
                    spp,
                    *brdf,
                    &lighting,
                    ColorSource::White,
                ));
            }
            let img = shade_view(&imp, 0, view, &basis, *brdf, &lighting).unwrap();
            // Coverage is binning-free: identical to the ground truth's.
            for (a, b) in img.pixels.iter().zip(&truth[i].pixels) {
                assert!((a[3] - b[3]).abs() < 1e-6);
            }
            errors[i].push(rmse(&img, &truth[i]));
        }
    }
    for (i, (name, _)) in brdfs.iter().enumerate() {
        let e = &errors[i];
        eprintln!("{name}: linear RMSE at B = 4, 8, 16: {e:?}");
        assert!(e[0] > e[1] && e[1] > e[2], "{name}: {e:?}");
    }
    let psnr = -20.0 * errors[0][2].log10();
    eprintln!("lambert B=16 PSNR {psnr:.1} dB");
    assert!(psnr >= 40.0, "Lambert B=16 PSNR {psnr}");
}

#[test]
fn blending_at_a_baked_direction_is_that_view() {
    let set = random_spheres(30, 8);
    let imp = bake_open(&set, &params(16, 3, 4, 2), "shade_blend.ndfi");
    let lighting = cube_lighting();
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    for view in 0..9 {
        let omega = baked_basis(&imp, view).omega;
        let v = views_for(&imp, omega, ViewInterp::Blend);
        let main = v.iter().find(|e| e.0 == view).expect("own view");
        assert!((main.2 - 1.0).abs() < 1e-9, "{v:?}");
        let a = render_imposter(
            &imp,
            omega,
            16,
            &brdf,
            &lighting,
            MipChoice::Auto,
            ViewInterp::Nearest,
        );
        let b = render_imposter(
            &imp,
            omega,
            16,
            &brdf,
            &lighting,
            MipChoice::Auto,
            ViewInterp::Blend,
        );
        assert!(max_abs_diff(&a, &b) < 1e-5);
    }
}

#[test]
fn effective_brdf_converges_to_full_shading_as_the_light_grid_grows() {
    let set = random_spheres(60, 3);
    let imp = bake_open(&set, &params(16, 2, 8, 2), "shade_eff.ndfi");
    let lighting = Lighting::new(
        vec![
            DirectionalLight::from_az_el(40.0, 50.0, [2.0, 1.8, 1.5]),
            DirectionalLight::from_az_el(-120.0, 10.0, [0.5; 3]),
        ],
        [0.05; 3],
        [0.1, 0.2, 0.3, 0.5],
    );
    let brdf = Lambert { albedo: [0.8; 3] };
    let view = 2;
    let basis = baked_basis(&imp, view);
    let full = shade_view(&imp, 0, view, &basis, &brdf, &lighting).unwrap();
    let mut errs = vec![];
    for l in [4, 8, 16, 32] {
        let out = scratch(&format!("shade_eff_{l}.safetensors"));
        let eff = effective_brdf(&imp, &brdf, "lambert 0.8", l, 0, &out).unwrap();
        assert_eq!(
            eff.memory_bytes(),
            4 * 16 * 16 * (l * l * 3 + 1) as usize * 4
        );
        let img = shade_effective(&eff, basis.omega, &lighting);
        // Coverage and background are exact; only the light lookup interpolates.
        for (a, b) in img.pixels.iter().zip(&full.pixels) {
            assert!((a[3] - b[3]).abs() < 1e-6);
        }
        errs.push(rmse(&img, &full));
        // The file is plain safetensors with the documented shapes.
        let bytes = std::fs::read(&out).unwrap();
        let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let t = st.tensor("effective").unwrap();
        assert_eq!(t.shape(), &[2, 2, 16, 16, l as usize, l as usize, 3]);
        assert_eq!(st.tensor("coverage").unwrap().shape(), &[2, 2, 16, 16]);
    }
    eprintln!("effective BRDF RMSE at L = 4, 8, 16, 32: {errs:?}");
    for w in errs.windows(2) {
        assert!(w[1] < w[0], "{errs:?}");
    }
    assert!(errs[3] < 0.01, "{errs:?}");
    assert!(effective_brdf(&imp, &brdf, "", 0, 0, &scratch("bad.st")).is_err());
    assert!(effective_brdf(&imp, &brdf, "", 4, 99, &scratch("bad.st")).is_err());
}

#[test]
fn white_furnace_holds_through_the_renderer_at_any_size() {
    // Zooming out mixes levels; coverage and radiance mix identically, so
    // the furnace still gives colour == alpha at every output size.
    let set = random_spheres(10, 2);
    let imp = bake_open(&set, &params(32, 2, 4, 2), "shade_furnace_sizes.ndfi");
    let lighting = Lighting::new(vec![], [0.0; 3], [0.0; 4]).with_env(EnvLight::white());
    let omega = Vec3::new(0.3, -0.5, 0.8).normalize();
    for out in [7, 24, 32, 50] {
        for interp in [ViewInterp::Nearest, ViewInterp::Blend] {
            let img = render_imposter(
                &imp,
                omega,
                out,
                &Lambert { albedo: [1.0; 3] },
                &lighting,
                MipChoice::Auto,
                interp,
            );
            for p in &img.pixels {
                assert!((p[0] - p[3]).abs() < 1e-6 && (p[2] - p[3]).abs() < 1e-6);
            }
        }
    }
}

fn bits(img: &Image) -> Vec<u32> {
    img.pixels.iter().flatten().map(|v| v.to_bits()).collect()
}

fn render_cube(
    imp: &Imposter,
    omega: Vec3,
    side: u32,
    brdf: &dyn Brdf,
    interp: ViewInterp,
) -> Image {
    let lighting = cube_lighting();
    render_imposter(imp, omega, side, brdf, &lighting, MipChoice::Auto, interp)
}

#[test]
fn f16_imposters_render_bit_identically_to_shading_their_widened_slices() {
    let set = random_spheres(30, 5);
    let p = BakeParams {
        dtype: Dtype::F16,
        ..params(16, 2, 8, 2)
    };
    let imp = bake_open(&set, &p, "shade_f16.ndfi");
    let lighting = cube_lighting();
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    for view in 0..4 {
        let basis = baked_basis(&imp, view);
        for level in 0..imp.info().levels.len() {
            let w = imp.info().levels[level].res;
            let wide = imp.view_slice(level, view).unwrap();
            assert!(matches!(wide, std::borrow::Cow::Owned(_)), "F16 widens");
            let rad = bin_radiance(
                &imp.info().normal_bins(),
                [basis.right, basis.up, basis.omega],
                &brdf,
                &lighting,
                [1.0; 3],
            );
            let want = shade_slice(&wide, w as usize, &rad, lighting.background);
            // Nearest at the level's own side takes the in-place path.
            let got = render_cube(&imp, basis.omega, w, &brdf, ViewInterp::Nearest);
            assert_eq!(bits(&got), bits(&want), "view {view} level {level}");
            let got = shade_view(&imp, level, view, &basis, &brdf, &lighting).unwrap();
            assert_eq!(bits(&got), bits(&want), "view {view} level {level}");
        }
    }
    assert!(imp.view_slice_f16(0, 4).is_none() && imp.view_slice_f16(5, 0).is_none());
    let f32_file = bake_open(&set, &params(16, 2, 8, 2), "shade_f16_as_f32.ndfi");
    assert!(f32_file.view_slice_f16(0, 0).is_none(), "not an F16 file");
}

#[test]
fn rendering_into_a_reused_buffer_equals_a_fresh_render() {
    let set = random_spheres(30, 6);
    let imp = bake_open(&set, &params(16, 3, 4, 2), "shade_into.ndfi");
    let lighting = cube_lighting();
    let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
    let between = Vec3::new(0.3, -0.5, 0.8).normalize();
    // Nearest at a level side (shaded in place), a magnified level, a
    // blend of views and levels (accumulated).
    for (omega, side, interp) in [
        (baked_basis(&imp, 4).omega, 8, ViewInterp::Nearest),
        (between, 16, ViewInterp::Nearest),
        (between, 21, ViewInterp::Nearest),
        (between, 11, ViewInterp::Blend),
    ] {
        let fresh = render_cube(&imp, omega, side, &brdf, interp);
        let mut reused = Image::new(side, side, [f32::NAN, -1.0, 7.0, 0.25]);
        render_imposter_into(
            &imp,
            omega,
            &mut reused,
            &brdf,
            &lighting,
            MipChoice::Auto,
            interp,
        );
        assert_eq!(bits(&reused), bits(&fresh), "side {side} {interp:?}");
    }
    // The in-place path is the weight-1 blend: the shaded level itself.
    let basis = baked_basis(&imp, 4);
    let level1 = shade_view(&imp, 1, 4, &basis, &brdf, &lighting).unwrap();
    let nearest = render_cube(&imp, basis.omega, 8, &brdf, ViewInterp::Nearest);
    assert_eq!(bits(&nearest), bits(&level1));
}

#[test]
fn renders_are_bit_identical_on_one_and_two_threads() {
    let set = random_spheres(30, 7);
    for dtype in [Dtype::F32, Dtype::F16] {
        let p = BakeParams {
            dtype,
            ..params(16, 3, 8, 2)
        };
        let imp = bake_open(&set, &p, &format!("shade_threads_{}.ndfi", dtype.name()));
        let brdf = Phong::normalized([0.5; 3], [0.5; 3], 10.0);
        let omega = Vec3::new(0.3, -0.5, 0.8).normalize();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                [
                    render_cube(&imp, omega, 16, &brdf, ViewInterp::Nearest),
                    render_cube(&imp, omega, 12, &brdf, ViewInterp::Blend),
                ]
                .map(|img| bits(&img))
            })
        };
        assert_eq!(run(1), run(2), "{}", dtype.name());
    }
}
