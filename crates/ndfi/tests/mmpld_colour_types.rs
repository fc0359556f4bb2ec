//! Every MMPLD colour type gives the same colours everywhere (docs/design.md
//! §3.9): one scene of spheres in three colours whose components are
//! `k/255` (exact in every type), written once per colour type by hand
//! (`ndfi-particles/tests/common/mmpld_bytes.rs`), read back through
//! `InputSpec::read` as every command reads. Then
//!
//! (a) the albedos read are identical across the types;
//! (b) the ground truth (`render` with the file's colours), the coloured
//!     live NDF shaded, and a coloured bake (its tensors, and
//!     `render_imposter` at the baked views and between them) are each
//!     bit-identical across the types;
//! (c) at a baked view the baked-and-shaded image is within binning of the
//!     coloured ground truth of the same samples (Lambert, PSNR ≥
//!     [`MIN_PSNR`] = 50 dB).
//!
//! Intensity (FLOAT_I, DOUBLE_I) goes through the colour map: coloured with
//! `--color-by intensity` it equals, in all three renderers and bit for bit,
//! a FLOAT_RGB file holding `ndfi_color::map_values`' colours. The public
//! MegaMol samples (FLOAT_RGBA; a NONE list colour) are re-encoded in every
//! type that holds their colours exactly and go through (a) and the ground
//! truth of (b). Swapping two colours fails every comparison (the negative
//! control at the end of each test).

#[path = "../../ndfi-particles/tests/common/mmpld_bytes.rs"]
mod mmpld_bytes;

use std::path::{Path, PathBuf};

use mmpld_bytes::{one_frame, ListSpec};
use ndfi::color::{map_values, ColorBy, ColorSpec, Colormap};
use ndfi::math::{Image, NormalMapping, SplitMix64, ViewGrid};
use ndfi::ndf::{
    bake, render_imposter, view_camera, BakeParams, Imposter, LiveNdf, LiveParams, MipChoice, Repr,
    ViewInterp,
};
use ndfi::particles::ParticleSet;
use ndfi::raycast::{render, Camera, ColorSource, Scene, ViewBasis};
use ndfi::shade::{Brdf, DirectionalLight, Lambert, Lighting, Phong};
use ndfi::spec::InputSpec;

// MMPLD colour type bytes (ndfi-particles/src/mmpld/mod.rs).
const NONE: u8 = 0;
const UINT8_RGB: u8 = 1;
const UINT8_RGBA: u8 = 2;
const FLOAT_I: u8 = 3;
const FLOAT_RGB: u8 = 4;
const FLOAT_RGBA: u8 = 5;
const USHORT_RGBA: u8 = 6;
const DOUBLE_I: u8 = 7;
// Vertex types with a global radius, and with one per particle.
const FLOAT_XYZ: u8 = 1;
const FLOAT_XYZR: u8 = 2;

/// Particles as a file's lists hold them: positions, radii, and one colour
/// (linear RGBA) and one intensity each.
#[derive(Clone)]
struct Particles {
    pos: Vec<[f32; 3]>,
    /// One radius for all (a global list radius), or one each.
    radius: Result<f32, Vec<f32>>,
    rgba: Vec<[f32; 4]>,
    intensity: Vec<f32>,
}

/// The byte `k` with `k/255 == v` exactly; panics when `v` is not one, so
/// a type that cannot hold a colour is never silently rounded.
fn exact_u8(v: f32) -> u8 {
    let k = (v * 255.0).round();
    assert!(
        (0.0..=255.0).contains(&k) && (k as u8) as f32 / 255.0 == v,
        "{v} is no k/255"
    );
    k as u8
}

/// Whether every colour of `p` is made of exact `k/255` components.
fn all_u8(p: &Particles) -> bool {
    p.rgba.iter().flatten().all(|&v| {
        let k = (v * 255.0).round();
        (0.0..=255.0).contains(&k) && (k as u8) as f32 / 255.0 == v
    })
}

/// One particle's colour record in colour type `colour`.
fn colour_record(colour: u8, c: [f32; 4], intensity: f32) -> Vec<u8> {
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    match colour {
        NONE => Vec::new(),
        UINT8_RGB => c[..3].iter().map(|&v| exact_u8(v)).collect(),
        UINT8_RGBA => c.iter().map(|&v| exact_u8(v)).collect(),
        FLOAT_RGB => f32s(&c[..3]),
        FLOAT_RGBA => f32s(&c),
        // k/255 = 257·k/65535, and both divisions round the same real.
        USHORT_RGBA => c
            .iter()
            .flat_map(|&v| (exact_u8(v) as u16 * 257).to_le_bytes())
            .collect(),
        FLOAT_I => intensity.to_le_bytes().to_vec(),
        DOUBLE_I => (intensity as f64).to_le_bytes().to_vec(),
        _ => unreachable!("colour type {colour}"),
    }
}

/// `p` as a one-frame MMPLD 1.3 file in colour type `colour`: one list, or
/// for NONE one list per run of equal colours with that colour (RGBA8) in
/// its header. `stated_range` is the intensity range the header states.
fn mmpld(p: &Particles, colour: u8, stated_range: (f32, f32)) -> Vec<u8> {
    let n = p.pos.len();
    let runs: Vec<std::ops::Range<usize>> = if colour == NONE {
        let mut runs = Vec::new();
        let mut start = 0;
        for i in 1..=n {
            if i == n || p.rgba[i] != p.rgba[start] {
                runs.push(start..i);
                start = i;
            }
        }
        runs
    } else {
        std::iter::once(0..n).collect()
    };
    let lists: Vec<ListSpec> = runs
        .into_iter()
        .map(|run| {
            let vertex = if p.radius.is_ok() {
                FLOAT_XYZ
            } else {
                FLOAT_XYZR
            };
            let mut data = Vec::new();
            for i in run.clone() {
                p.pos[i].iter().for_each(|v| data.extend(v.to_le_bytes()));
                if let Err(r) = &p.radius {
                    data.extend(r[i].to_le_bytes());
                }
                data.extend(colour_record(colour, p.rgba[i], p.intensity[i]));
            }
            let mut l = ListSpec::new(vertex, colour, run.len() as u64, data);
            if let Ok(r) = p.radius {
                l.radius = r;
            }
            if colour == NONE {
                l.rgba = p.rgba[run.start].map(exact_u8);
            }
            l.range = stated_range;
            l
        })
        .collect();
    one_frame(103, &lists)
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-colour-types");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Writes `bytes` and reads them as every command does, coloured by `by`.
fn read(name: &str, bytes: &[u8], by: ColorBy) -> ParticleSet {
    let path = scratch(name);
    std::fs::write(&path, bytes).unwrap();
    let spec = InputSpec {
        color: ColorSpec {
            by,
            map: Colormap::Viridis,
            range: None,
        },
        ..Default::default()
    };
    spec.read(&path).unwrap().0
}

const COLOURS: [[u8; 3]; 3] = [[204, 51, 26], [26, 178, 77], [51, 102, 229]];

/// 48 spheres on a jittered 4×4×3 grid, colour `i mod 3`, stored grouped
/// by colour (so that NONE can hold them as three lists); each group's
/// intensities are distinct multiples of 1/64. `swap` exchanges the
/// colours (and intensities) of groups 0 and 1: the negative control.
fn scene(alpha: u8, swap: bool) -> Particles {
    let mut rng = SplitMix64::new(7);
    let mut cells: Vec<(usize, [f32; 3])> = (0..48)
        .map(|i| {
            let g = [i % 4, (i / 4) % 4, i / 16].map(|k| k as f32);
            let j = [0; 3].map(|_| 0.3 * rng.next_f32() - 0.15);
            (i % 3, [0, 1, 2].map(|k| 1.1 * g[k] + j[k]))
        })
        .collect();
    cells.sort_by_key(|c| c.0);
    let group = |g: usize| if swap && g < 2 { 1 - g } else { g };
    Particles {
        pos: cells.iter().map(|c| c.1).collect(),
        radius: Ok(0.5),
        rgba: cells
            .iter()
            .map(|c| {
                let [r, g, b] = COLOURS[group(c.0)];
                [r, g, b, alpha].map(|v| v as f32 / 255.0)
            })
            .collect(),
        intensity: cells
            .iter()
            .enumerate()
            .map(|(i, c)| (16 * group(c.0) + i % 16) as f32 / 64.0)
            .collect(),
    }
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn image_bits(img: &Image) -> Vec<u32> {
    img.pixels.iter().flatten().map(|x| x.to_bits()).collect()
}

fn psnr(a: &Image, b: &Image) -> f64 {
    let s: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |c| (p[c] as f64 - q[c] as f64).powi(2)))
        .sum();
    -10.0 * (s / (3 * a.pixels.len()) as f64).log10()
}

fn lighting() -> Lighting {
    Lighting::new(
        vec![
            DirectionalLight::from_az_el(50.0, 40.0, [1.5, 1.4, 1.3]),
            DirectionalLight::from_az_el(230.0, -10.0, [0.3, 0.35, 0.45]),
        ],
        [0.04; 3],
        [0.1, 0.12, 0.15, 1.0],
    )
}

fn brdfs() -> [(&'static str, Box<dyn Brdf>); 2] {
    [
        ("lambert", Box::new(Lambert { albedo: [0.8; 3] })),
        (
            "phong",
            Box::new(Phong::normalized([0.6; 3], [0.3; 3], 25.0)),
        ),
    ]
}

/// Everything (b) compares, as bits.
#[derive(PartialEq)]
struct Drawn {
    albedo: Vec<[u32; 3]>,
    truth: Vec<Vec<u32>>,
    live: Vec<Vec<u32>>,
    tensors: Vec<Vec<u32>>,
    baked: Vec<Vec<u32>>,
}

/// The bake of (b) and (c): sparse, as `ndfi bake` writes by default.
fn bake_params() -> BakeParams {
    BakeParams {
        res: 32,
        views: 2,
        bins: 16,
        spp: 4,
        mapping: NormalMapping::EqualArea,
        color: true,
        repr: Repr::Sparse,
        ..BakeParams::default()
    }
}

/// Per baked view, the baked-and-shaded image and the ground truth of the
/// same samples (Lambert): what (c) compares.
type AtViews = Vec<(Image, Image)>;

/// Draws `set` every way (b) compares (the NDFs only `with_ndf`); returns
/// the bits and (c)'s images.
fn draw(set: &ParticleSet, name: &str, with_ndf: bool) -> (Drawn, AtViews) {
    let params = bake_params();
    let scene = Scene::new(set);
    let l = lighting();
    let albedo = set.albedos();
    // A view off the bake's grid, for the ground truth and the live NDF.
    let cam = Camera::ortho(scene.frame(), ViewBasis::from_az_el(27.0, 31.0), 40, 40);
    let mut d = Drawn {
        albedo: albedo.iter().map(|a| a.map(f32::to_bits)).collect(),
        truth: Vec::new(),
        live: Vec::new(),
        tensors: Vec::new(),
        baked: Vec::new(),
    };
    let mut at_views = Vec::new();
    let live_params = LiveParams {
        bins: params.bins,
        spp: 3,
        mapping: params.mapping,
    };
    let mut live = LiveNdf::new(&cam, &live_params).with_albedo(albedo.into());
    if with_ndf {
        live.converge(&scene);
    }
    for (_, brdf) in brdfs() {
        let truth = render(&scene, &cam, 3, &*brdf, &l, ColorSource::Particles(set));
        d.truth.push(image_bits(&truth));
        if with_ndf {
            let shaded = live.shade(40, 40, &*brdf, &l, MipChoice::Auto);
            d.live.push(image_bits(&shaded));
        }
    }
    if !with_ndf {
        return (d, at_views);
    }
    let path = scratch(&format!("{name}.ndf"));
    bake(set, &params, &path, &|_, _| {}).unwrap();
    let imp = Imposter::open(&path).unwrap();
    assert!(imp.info().params.color, "{name}: the bake holds no colour");
    let directions = ViewGrid::new(params.views, params.hemisphere).directions();
    for k in 0..directions.len() {
        for level in 0..imp.info().levels.len() {
            d.tensors.push(bits(&imp.view_slice(level, k).unwrap()));
            d.tensors.push(bits(&imp.color_slice(level, k).unwrap()));
        }
    }
    // Between the baked views too (four views blended, a coarser level).
    let between = ViewBasis::from_az_el(27.0, 31.0).omega;
    for (b, (brdf_name, brdf)) in brdfs().iter().enumerate() {
        for &omega in &directions {
            let baked = render_imposter(
                &imp,
                omega,
                params.res,
                &**brdf,
                &l,
                MipChoice::Auto,
                ViewInterp::Nearest,
            );
            d.baked.push(image_bits(&baked));
            if b == 0 {
                let cam = view_camera(scene.frame(), omega, params.res);
                let truth = render(
                    &scene,
                    &cam,
                    params.spp,
                    &**brdf,
                    &l,
                    ColorSource::Particles(set),
                );
                at_views.push((baked.clone(), truth));
            }
        }
        let blended = render_imposter(
            &imp,
            between,
            params.res / 2,
            &**brdf,
            &l,
            MipChoice::Auto,
            ViewInterp::Blend,
        );
        assert!(
            blended
                .pixels
                .iter()
                .all(|p| p.iter().all(|v| v.is_finite())),
            "{name} {brdf_name}"
        );
        d.baked.push(image_bits(&blended));
    }
    let _ = std::fs::remove_file(&path);
    (d, at_views)
}

/// Which parts of `a` and `b` differ, by name.
fn differing(a: &Drawn, b: &Drawn) -> Vec<&'static str> {
    let mut out = Vec::new();
    for (name, same) in [
        ("albedos", a.albedo == b.albedo),
        ("ground truth", a.truth == b.truth),
        ("live NDF", a.live == b.live),
        ("bake tensors", a.tensors == b.tensors),
        ("baked render", a.baked == b.baked),
    ] {
        if !same {
            out.push(name);
        }
    }
    out
}

/// (c)'s bound. The colour tests of ndfi-ndf and the CLI ask 35 dB where
/// many particles share a pixel (binning error dominates); this scene is
/// micro scale at 32² with B = 16, where the bake shades within 59–66 dB of
/// its ground truth, so 50 dB is asked, which also rejects the controls
/// (two colours swapped: 24–32 dB for RGB, 35–43 dB for the neighbouring
/// intensity groups).
const MIN_PSNR: f64 = 50.0;

/// (c): each baked view's PSNR against the ground truth of its samples.
fn psnrs(at_views: &AtViews) -> Vec<f64> {
    at_views
        .iter()
        .map(|(baked, truth)| psnr(baked, truth))
        .collect()
}

/// Asserts every variant draws as the first, and that the control differs
/// from it in every part, and fails (c) against the first's ground truth.
fn assert_all_alike(what: &str, variants: &[(String, Drawn, AtViews)], control: &(Drawn, AtViews)) {
    let (ref_name, reference, ref_views) = &variants[0];
    let mut failures = Vec::new();
    for (name, d, _) in &variants[1..] {
        let diff = differing(reference, d);
        if !diff.is_empty() {
            failures.push(format!("{name} differs from {ref_name} in {diff:?}"));
        }
    }
    assert!(failures.is_empty(), "{what}: {failures:#?}");
    let diff = differing(reference, &control.0);
    let crossed: Vec<f64> = control
        .1
        .iter()
        .zip(ref_views)
        .map(|((baked, _), (_, truth))| psnr(baked, truth))
        .collect();
    eprintln!(
        "{what}: control (two colours swapped) differs in {diff:?}; its bake vs the \
         unswapped ground truth {crossed:.1?} dB"
    );
    assert_eq!(
        diff.len(),
        5,
        "{what}: swapping two colours must change every part, changed only {diff:?}"
    );
    assert!(
        crossed.iter().all(|&p| p < MIN_PSNR),
        "{what}: (c) cannot tell two colours swapped: {crossed:.1?} dB"
    );
}

#[test]
fn every_rgb_colour_type_draws_the_same_colours() {
    let types = [
        ("NONE (a list per colour)", NONE, 255),
        ("UINT8_RGB", UINT8_RGB, 255),
        ("UINT8_RGBA", UINT8_RGBA, 255),
        ("FLOAT_RGB", FLOAT_RGB, 255),
        ("FLOAT_RGBA", FLOAT_RGBA, 255),
        ("USHORT_RGBA", USHORT_RGBA, 255),
        // Opacity is ignored (particles are opaque): the same images.
        ("UINT8_RGBA alpha 153", UINT8_RGBA, 153),
        ("FLOAT_RGBA alpha 0.6", FLOAT_RGBA, 153),
        ("USHORT_RGBA alpha 0.6", USHORT_RGBA, 153),
        ("NONE alpha 0.6", NONE, 153),
    ];
    let want: Vec<[f32; 3]> = scene(255, false)
        .rgba
        .iter()
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    let mut variants = Vec::new();
    for (i, (name, colour, alpha)) in types.into_iter().enumerate() {
        let set = read(
            &format!("rgb{i}.mmpld"),
            &mmpld(&scene(alpha, false), colour, (0.0, 1.0)),
            ColorBy::File,
        );
        assert_eq!(set.len(), 48, "{name}");
        assert_eq!(set.albedos(), want, "{name}: albedos");
        let (d, at_views) = draw(&set, &format!("rgb{i}"), true);
        let psnrs = psnrs(&at_views);
        eprintln!("{name}: baked vs ground truth (Lambert) per baked view {psnrs:.1?} dB");
        for p in &psnrs {
            assert!(*p >= MIN_PSNR, "{name}: baked view at {p:.1} dB");
        }
        variants.push((name.to_string(), d, at_views));
    }
    // The scene really is coloured: three distinct albedos, none grey.
    let set = read(
        "rgb0.mmpld",
        &mmpld(&scene(255, false), NONE, (0.0, 1.0)),
        ColorBy::File,
    );
    assert_eq!(set.lists.len(), 3);
    assert!(set.has_varying_colors());
    let control = read(
        "rgb-swapped.mmpld",
        &mmpld(&scene(255, true), UINT8_RGB, (0.0, 1.0)),
        ColorBy::File,
    );
    let control = draw(&control, "rgb-swapped", true);
    assert_all_alike("RGB colour types", &variants, &control);
}

#[test]
fn intensity_goes_through_the_colour_map_alike_in_every_renderer() {
    let p = scene(255, false);
    // The mapped colours, written as FLOAT_RGB: what intensity must equal.
    let (mapped, range) = map_values(&p.intensity, Colormap::Viridis, None).unwrap();
    assert_eq!(range, (0.0, 47.0 / 64.0));
    let as_rgb = Particles {
        rgba: mapped.clone(),
        ..p.clone()
    };
    let cases = [
        (
            "FLOAT_RGB of map_values' colours",
            mmpld(&as_rgb, FLOAT_RGB, (0.0, 1.0)),
            ColorBy::File,
        ),
        (
            "FLOAT_I --color-by intensity",
            mmpld(&p, FLOAT_I, (0.0, 1.0)),
            ColorBy::Intensity,
        ),
        (
            "DOUBLE_I --color-by intensity",
            mmpld(&p, DOUBLE_I, (0.0, 1.0)),
            ColorBy::Intensity,
        ),
        // The header's stated range is a note only: the map runs over the
        // data's range unless --range says otherwise.
        (
            "FLOAT_I stating range -5..5",
            mmpld(&p, FLOAT_I, (-5.0, 5.0)),
            ColorBy::Intensity,
        ),
    ];
    let want: Vec<[f32; 3]> = mapped.iter().map(|c| [c[0], c[1], c[2]]).collect();
    let mut variants = Vec::new();
    for (i, (name, bytes, by)) in cases.into_iter().enumerate() {
        let set = read(&format!("int{i}.mmpld"), &bytes, by);
        assert_eq!(set.albedos(), want, "{name}: albedos");
        let (d, at_views) = draw(&set, &format!("int{i}"), true);
        let psnrs = psnrs(&at_views);
        eprintln!("{name}: baked vs ground truth (Lambert) per baked view {psnrs:.1?} dB");
        for p in &psnrs {
            assert!(*p >= MIN_PSNR, "{name}: baked view at {p:.1} dB");
        }
        variants.push((name.to_string(), d, at_views));
    }
    // `--color-by file` does not map intensity: such a file reads white.
    let plain = read(
        "int-file.mmpld",
        &mmpld(&p, FLOAT_I, (0.0, 1.0)),
        ColorBy::File,
    );
    assert!(
        !plain.has_colors() && plain.albedos().iter().all(|a| *a == [1.0; 3]),
        "an intensity file with --color-by file reads white (ColorBy::File's help)"
    );
    let control = read(
        "int-swapped.mmpld",
        &mmpld(&scene(255, true), DOUBLE_I, (0.0, 1.0)),
        ColorBy::Intensity,
    );
    let control = draw(&control, "int-swapped", true);
    assert_all_alike("intensity", &variants, &control);
}

const PUBLIC: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/mmpld-public/"
);

/// The particles of a read set, as `mmpld` writes them.
fn particles_of(set: &ParticleSet) -> Particles {
    let rgba = (0..set.len()).map(|i| set.color_of(i)).collect();
    Particles {
        pos: (0..set.len()).map(|i| set.position(i)).collect(),
        radius: match &set.radius {
            Some(r) => Err(r.clone()),
            None => {
                assert_eq!(set.lists.len(), 1);
                Ok(set.lists[0].radius)
            }
        },
        rgba,
        intensity: vec![0.0; set.len()],
    }
}

#[test]
fn the_public_samples_read_alike_in_every_type_that_holds_their_colours() {
    for file in ["testspheres_old.mmpld", "part_rnk000000.mmpld"] {
        let path = Path::new(PUBLIC).join(file);
        let original = InputSpec::default().read(&path).unwrap().0;
        let p = particles_of(&original);
        let mut types = vec![FLOAT_RGB, FLOAT_RGBA];
        let byte_exact = all_u8(&p);
        if byte_exact {
            types.extend([UINT8_RGB, UINT8_RGBA, USHORT_RGBA]);
        }
        if p.rgba.iter().all(|c| *c == p.rgba[0]) {
            types.push(NONE);
        }
        eprintln!(
            "{file}: {} particles, lists {:?}, colours k/255: {byte_exact}; re-encoded as types {types:?}",
            original.len(),
            original.lists.iter().map(|l| &l.description).collect::<Vec<_>>()
        );
        let (reference, _) = draw(&original, file, false);
        for colour in types {
            let set = read(
                &format!("public-{colour}-{file}"),
                &mmpld(&p, colour, (0.0, 1.0)),
                ColorBy::File,
            );
            assert_eq!(set.albedos(), original.albedos(), "{file} as type {colour}");
            let (d, _) = draw(&set, file, false);
            assert!(
                d.albedo == reference.albedo && d.truth == reference.truth,
                "{file} as type {colour}: the ground truth differs"
            );
        }
        // The control: two particles of different position trade colours.
        let mut swapped = p.clone();
        let j = (1..p.pos.len()).find(|&j| p.rgba[j] != p.rgba[0]);
        match j {
            Some(j) => {
                swapped.rgba.swap(0, j);
                let set = read(
                    &format!("public-swapped-{file}"),
                    &mmpld(&swapped, FLOAT_RGBA, (0.0, 1.0)),
                    ColorBy::File,
                );
                let (d, _) = draw(&set, file, false);
                assert!(
                    d.albedo != reference.albedo && d.truth != reference.truth,
                    "{file}: the control (two colours swapped) passes"
                );
            }
            None => eprintln!("{file}: one colour for all, no swap to control"),
        }
    }
}
