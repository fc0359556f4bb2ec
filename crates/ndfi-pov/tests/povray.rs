//! ndfi's ground truth against POV-Ray 3.7 rendering the exported scene.
//!
//! Sampling is matched exactly instead of trusting POV's adaptive
//! antialiasing: POV renders `S·W × S·H` with one ray per pixel centre and
//! no antialiasing, which we box-reduce by `S×S`; that is the same stratified
//! grid `((i+½)/S, (j+½)/S)` that `render(.., S, ..)` uses. What remains is
//! f32 (ndfi) vs f64 (POV) geometry, f32 shading and the 16-bit PNG
//! quantisation (≤ 0.5/65535), so the images must agree far more closely than
//! any convention error allows; the negative controls at the end show that
//! each such error exceeds the tolerance by a wide margin.

use std::path::{Path, PathBuf};
use std::process::Command;

use ndfi_math::{Image, SplitMix64, Vec3};
use ndfi_particles::ParticleSet;
use ndfi_pov::{write_scene_path, Material};
use ndfi_raycast::{render, Camera, ColorSource, OrthoCamera, Scene, ViewBasis};
use ndfi_shade::{BlinnPhong, DirectionalLight, Lambert, Lighting, Phong};

/// Samples per pixel side on both sides.
const S: u32 = 8;

/// Tolerances, linear RGB over all pixels and channels. Measured agreement
/// is the PNG quantisation (max 0.5/65535 ≈ 7.6e-6, from the background).
/// The slack is for edge flips (ndfi intersects in f32, POV in f64): one
/// sample hitting in one renderer only moves its pixel by ≤ 1/S² ≈ 0.016
/// (radiance < 1), so `MAX_ABS` admits one flip per pixel, and `RMSE`
/// admits a handful per image. Convention errors are far above: the
/// half-pixel control below gives RMSE 0.046, so by linear scaling a shift
/// of ~1/100 pixel would already reach the RMSE bound.
const MAX_ABS: f64 = 1.5 / (S * S) as f64;
const RMSE: f64 = 5.0e-4;

#[derive(Clone, Copy, Debug, PartialEq)]
struct Metrics {
    rmse: f64,
    max_abs: f64,
}

impl Metrics {
    fn within_tolerance(&self) -> bool {
        self.rmse <= RMSE && self.max_abs <= MAX_ABS
    }
}

fn compare(a: &[[f64; 3]], b: &[[f64; 3]]) -> Metrics {
    assert_eq!(a.len(), b.len());
    let (mut sq, mut max_abs) = (0.0f64, 0.0f64);
    for (p, q) in a.iter().zip(b) {
        for c in 0..3 {
            let d = (p[c] - q[c]).abs();
            sq += d * d;
            max_abs = max_abs.max(d);
        }
    }
    Metrics {
        rmse: (sq / (3 * a.len()) as f64).sqrt(),
        max_abs,
    }
}

/// `true` when povray runs. Without it the comparison cannot be made: CI
/// must not pass silently, a developer box may skip with a notice.
fn have_povray() -> bool {
    let ok = Command::new("povray")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "povray (POV-Ray 3.7) is not installed: install it (apt-get install povray) to run the POV-Ray comparison"
        );
        eprintln!(
            "NOTICE: povray not found; skipping the POV-Ray comparison (install POV-Ray 3.7)"
        );
    }
    ok
}

/// A few hundred spheres of varied radii in an L (asymmetric under every
/// flip), plus one big sphere, far from the origin (the export must remove
/// the offset) and with per-particle colours.
fn l_scene(seed: u64) -> ParticleSet {
    let mut rng = SplitMix64::new(seed);
    let off = [1.0e5f64, -2.0e4, 3.0e3];
    let (mut pos, mut radii, mut colors) = (Vec::new(), Vec::new(), Vec::new());
    let mut push = |p: [f64; 3], r: f64, c: [f32; 4]| {
        pos.push([0, 1, 2].map(|k| (p[k] + off[k]) as f32));
        radii.push(r as f32);
        colors.push(c);
    };
    for i in 0..320 {
        // Foot of the L along +x, stem along +y.
        let (x, y) = if i % 3 == 0 {
            (rng.next_f64() * 3.0, 4.0 + rng.next_f64() * 6.0)
        } else {
            (rng.next_f64() * 10.0, rng.next_f64() * 4.0)
        };
        let z = rng.next_f64() * 2.0;
        let r = 0.15 + 0.55 * rng.next_f64();
        let c = [
            0.3 + 0.7 * rng.next_f64() as f32,
            0.3 + 0.7 * rng.next_f64() as f32,
            0.3 + 0.7 * rng.next_f64() as f32,
            1.0,
        ];
        push([x, y, z], r, c);
    }
    push([7.5, 7.0, 1.0], 2.2, [0.9, 0.8, 0.4, 1.0]);
    let mut set = ParticleSet::from_positions(&pos, 1.0);
    set.radius = Some(radii);
    set.color = Some(colors);
    set
}

struct Case {
    name: &'static str,
    cam: Camera,
    material: Material,
    lighting: Lighting,
    colors: bool,
}

impl Case {
    fn colors<'a>(&self, set: &'a ParticleSet) -> ColorSource<'a> {
        if self.colors {
            ColorSource::Particles(set)
        } else {
            ColorSource::White
        }
    }
}

fn light(az: f64, el: f64, e: f32) -> DirectionalLight {
    DirectionalLight::from_az_el(az, el, [e; 3])
}

fn cases(set: &ParticleSet) -> Vec<Case> {
    let frame = set.bounding_sphere();
    let bg = [0.1, 0.15, 0.2, 1.0];
    let pi = std::f32::consts::PI;
    let pan_zoom = Camera::Ortho(OrthoCamera {
        basis: ViewBasis::from_az_el(-20.0, 55.0),
        frame,
        zoom: 1.7,
        pan: [0.25 * frame.radius, -0.15 * frame.radius],
        width: 96,
        height: 64,
    });
    vec![
        Case {
            name: "ortho_lambert",
            cam: Camera::ortho(frame, ViewBasis::from_az_el(30.0, 35.0), 96, 96),
            material: Lambert { albedo: [0.7; 3] }.into(),
            lighting: Lighting {
                lights: vec![light(120.0, 50.0, pi)],
                ambient: [0.05; 3],
                background: bg,
                env: None,
                ao_strength: 1.0,
            },
            colors: false,
        },
        Case {
            name: "ortho_phong_pan_zoom_colors",
            cam: pan_zoom,
            material: Phong::povray([0.6, 0.5, 0.4], [0.25; 3], 30.0).into(),
            lighting: Lighting {
                lights: vec![light(60.0, 40.0, 1.2), light(-100.0, 20.0, 0.8)],
                ambient: [0.04, 0.03, 0.02],
                background: bg,
                env: None,
                ao_strength: 1.0,
            },
            colors: true,
        },
        Case {
            name: "perspective_blinn_phong",
            cam: Camera::perspective(
                frame,
                ViewBasis::from_az_el(-60.0, 20.0),
                2.8 * frame.radius,
                36.0,
                80,
                96,
            ),
            material: BlinnPhong::povray([0.7; 3], [0.35; 3], 20.0).into(),
            lighting: Lighting {
                lights: vec![light(-30.0, 45.0, 1.3)],
                ambient: [0.03; 3],
                background: [0.0, 0.0, 0.0, 1.0],
                env: None,
                ao_strength: 1.0,
            },
            colors: false,
        },
        Case {
            // el = 90: ViewBasis's pole fallback (right = +x, up' = +y).
            name: "ortho_top_lambert",
            cam: Camera::ortho(frame, ViewBasis::from_az_el(0.0, 90.0), 64, 64),
            material: Lambert {
                albedo: [0.8, 0.6, 0.5],
            }
            .into(),
            lighting: Lighting {
                lights: vec![light(200.0, 60.0, 2.5)],
                ambient: [0.05; 3],
                background: bg,
                env: None,
                ao_strength: 1.0,
            },
            colors: true,
        },
    ]
}

fn work_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ndfi-pov-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// RGB of an `Image`, f64.
fn rgb(img: &Image) -> Vec<[f64; 3]> {
    img.pixels
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64, p[2] as f64])
        .collect()
}

fn ndfi_image(set: &ParticleSet, case: &Case, cam: &Camera, lighting: &Lighting) -> Image {
    let scene = Scene::with_frame(set, cam.frame());
    let img = render(
        &scene,
        cam,
        S,
        case.material.brdf(),
        lighting,
        case.colors(set),
    );
    let peak = img
        .pixels
        .iter()
        .flat_map(|p| &p[..3])
        .cloned()
        .fold(0.0, f32::max);
    // POV's PNG clips at 1: a brighter scene would compare clipping, not shading.
    assert!(
        peak < 0.999,
        "{}: peak radiance {peak} would clip in the PNG",
        case.name
    );
    img
}

/// Exports the case, renders it with POV at `S×` resolution without
/// antialiasing (16-bit linear PNG) and box-reduces it to the camera's size.
fn povray_image(set: &ParticleSet, case: &Case, dir: &Path) -> Vec<[f64; 3]> {
    let (w, h) = (case.cam.width(), case.cam.height());
    write_scene_path(
        &dir.join("scene.pov"),
        set,
        &case.cam,
        &case.material,
        &case.lighting,
        case.colors(set),
    )
    .expect("export");
    let out = Command::new("povray")
        .current_dir(dir) // POV's default I/O restrictions allow the working directory.
        .args([
            "+Iscene.pov",
            "+Oout.png",
            "+FN16",
            "File_Gamma=1.0",
            "-A",
            "-D",
            "-V",
            "-P",
        ])
        .arg(format!("+W{}", w * S))
        .arg(format!("+H{}", h * S))
        .output()
        .expect("run povray");
    assert!(
        out.status.success(),
        "{}: povray failed:\n{}",
        case.name,
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(dir.join("out.png"))
        .expect("read POV-Ray PNG")
        .into_rgb16();
    assert_eq!((img.width(), img.height()), (w * S, h * S));
    let inv = 1.0 / (65535.0 * (S * S) as f64);
    let mut px = vec![[0.0f64; 3]; (w * h) as usize];
    for (x, y, p) in img.enumerate_pixels() {
        let q = &mut px[((y / S) * w + x / S) as usize];
        for c in 0..3 {
            q[c] += p[c] as f64 * inv;
        }
    }
    px
}

fn flip_rows(img: &Image) -> Image {
    let mut out = img.clone();
    for y in 0..img.height {
        for x in 0..img.width {
            out.set(x, y, img.get(x, img.height - 1 - y));
        }
    }
    out
}

fn flip_columns(img: &Image) -> Image {
    let mut out = img.clone();
    for y in 0..img.height {
        for x in 0..img.width {
            out.set(x, y, img.get(img.width - 1 - x, y));
        }
    }
    out
}

#[test]
fn povray_renders_the_exported_scene_like_ndfi() {
    if !have_povray() {
        return;
    }
    let set = l_scene(11);
    let mut failures = Vec::new();
    for case in cases(&set) {
        let dir = work_dir(case.name);
        let pov = povray_image(&set, &case, &dir);
        let ndfi = ndfi_image(&set, &case, &case.cam, &case.lighting);
        // A view that missed the spheres would agree trivially.
        let bg = case.lighting.background;
        let lit = ndfi
            .pixels
            .iter()
            .filter(|p| (0..3).any(|c| (p[c] - bg[c]).abs() > 0.02));
        let lit = lit.count() as f64 / ndfi.pixels.len() as f64;
        assert!(
            lit > 0.25,
            "{}: only {:.0}% of pixels show spheres",
            case.name,
            100.0 * lit
        );
        let m = compare(&rgb(&ndfi), &pov);
        eprintln!(
            "{}: {m:?} (tolerance rmse {RMSE}, max {MAX_ABS:.4})",
            case.name
        );
        if !m.within_tolerance() {
            failures.push(format!("{}: {m:?}", case.name));
        }
        // The controls need a scene that shows each error: the first case.
        if case.name == "ortho_lambert" {
            negative_controls(&set, &case, &ndfi, &pov);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    assert!(failures.is_empty(), "outside tolerance: {failures:#?}");
}

/// Each convention error, applied to the ndfi side, must fail the tolerance
/// against the same POV-Ray image: otherwise the tolerance could not tell.
fn negative_controls(set: &ParticleSet, case: &Case, ndfi: &Image, pov: &[[f64; 3]]) {
    let Camera::Ortho(oc) = case.cam else {
        panic!("controls need the orthographic case")
    };
    // (a) A wrong normal/light convention: the light mirrored in x.
    let mut mirrored = case.lighting.clone();
    for l in &mut mirrored.lights {
        l.dir = Vec3::new(-l.dir.x, l.dir.y, l.dir.z);
    }
    // (c) The window moved by half a pixel along right'.
    let pixel = 2.0 * oc.frame.radius / oc.zoom / oc.width.min(oc.height) as f64;
    let shifted = Camera::Ortho(OrthoCamera {
        pan: [oc.pan[0] + 0.5 * pixel, oc.pan[1]],
        ..oc
    });
    let controls = [
        (
            "light mirrored in x",
            ndfi_image(set, case, &case.cam, &mirrored),
        ),
        ("rows flipped", flip_rows(ndfi)),
        ("columns flipped", flip_columns(ndfi)),
        (
            "half-pixel window shift",
            ndfi_image(set, case, &shifted, &case.lighting),
        ),
    ];
    for (what, img) in controls {
        let m = compare(&rgb(&img), pov);
        eprintln!("  control {what}: {m:?}");
        assert!(
            !m.within_tolerance(),
            "control '{what}' passes the tolerance ({m:?}): the comparison cannot detect it"
        );
    }
}
