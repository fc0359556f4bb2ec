//! Synthetic datasets: determinism, counts, and the geometric facts the
//! experiments rely on.

use std::path::Path;

use ndfi_particles::synth::{
    self, GrooveDisc, Micro, ShockSlab, SphereShell, SynthError, SynthKind, NAMES,
};
use ndfi_particles::ParticleSet;

fn bits(s: &ParticleSet) -> Vec<u32> {
    [&s.x, &s.y, &s.z]
        .iter()
        .flat_map(|a| a.iter().map(|v| v.to_bits()))
        .collect()
}

fn gen(name: &str, n: usize, seed: u64) -> ParticleSet {
    synth::generate(&SynthKind::parse(name, n).unwrap(), seed)
}

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

fn radius(p: [f32; 3]) -> f64 {
    p.iter().map(|&c| (c as f64).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn same_seed_is_bit_identical_and_thread_count_does_not_matter() {
    // 100k particles span several parallel chunks.
    for (name, _) in NAMES {
        let one = in_pool(1, || gen(name, 100_000, 7));
        let two = in_pool(2, || gen(name, 100_000, 7));
        let again = gen(name, 100_000, 7);
        assert_eq!(bits(&one), bits(&two), "{name}: 1 vs 2 threads");
        assert_eq!(bits(&one), bits(&again), "{name}: rerun");
        assert_eq!(one, two, "{name}: attributes and lists");
    }
}

#[test]
fn seed_changes_random_sets_only() {
    for name in ["slab", "gas"] {
        assert_ne!(
            bits(&gen(name, 20_000, 1)),
            bits(&gen(name, 20_000, 2)),
            "{name}"
        );
    }
    // The regular layouts do not use the seed.
    for name in ["sphere-sawtooth", "groove-disc"] {
        assert_eq!(
            bits(&gen(name, 20_000, 1)),
            bits(&gen(name, 20_000, 2)),
            "{name}"
        );
    }
}

#[test]
fn counts_are_near_target_and_sets_are_valid() {
    for (name, _) in NAMES {
        for n in [10_000usize, 123_457] {
            let s = gen(name, n, 3);
            s.validate(Path::new(name)).unwrap();
            let err = (s.len() as f64 - n as f64).abs() / n as f64;
            assert!(err < 0.01, "{name} n={n}: got {} ({err:.4})", s.len());
            assert_eq!(s.source.format, "synthetic");
            assert_eq!(s.source.notes[0], ("generator".into(), name.to_string()));
            assert_eq!(s.source.notes[1], ("seed".into(), "3".into()));
            assert!(
                s.lists.iter().all(|l| !l.range.is_empty()),
                "{name}: empty list"
            );
        }
    }
    // The slab is exact: the crown takes up the rest.
    assert_eq!(gen("slab", 123_457, 0).len(), 123_457);
}

#[test]
fn parse_knows_every_name_and_refuses_the_rest() {
    for (name, help) in NAMES {
        let k = SynthKind::parse(name, 1000).unwrap();
        assert_eq!(k.name(), *name);
        assert!(!help.is_empty());
    }
    let e = SynthKind::parse("sphere-plaid", 10).unwrap_err();
    assert!(matches!(e, SynthError::UnknownName { .. }));
    assert!(e.to_string().contains("sphere-checker"), "{e}");
    assert!(matches!(
        SynthKind::parse("gas", usize::MAX),
        Err(SynthError::TooMany { .. })
    ));
}

#[test]
fn tiny_counts_still_give_valid_sets() {
    for (name, _) in NAMES {
        for n in [0usize, 1, 5] {
            let s = gen(name, n, 0);
            s.validate(Path::new(name)).unwrap();
        }
    }
}

#[test]
fn smooth_shell_lies_on_the_sphere() {
    let shell = SphereShell::new(Micro::Smooth, 50_000);
    let s = synth::generate(&SynthKind::SphereShell(shell.clone()), 0);
    let d = shell.spacing();
    assert_eq!(s.lists.len(), 2);
    for (list, expect) in s.lists.iter().zip([1.0, 1.0 - d / 2.0]) {
        for i in list.range.clone() {
            let r = radius(s.position(i));
            assert!(
                (r - expect).abs() < 1e-6,
                "particle {i}: r = {r}, want {expect}"
            );
        }
    }
    // Touching particles: the default radius is half the spacing.
    assert!((s.lists[0].radius as f64 - d / 2.0).abs() < 1e-7);
}

#[test]
fn checkerboard_has_two_levels_in_equal_shares() {
    // Relief 1.5: levels at ±0.75 d, so the scale is applied exactly once.
    let shell = SphereShell {
        relief: 1.5,
        ..SphereShell::new(Micro::Checkerboard, 80_000)
    };
    let s = synth::generate(&SynthKind::SphereShell(shell.clone()), 0);
    let d = 1.5 * shell.spacing();
    let surface = s.lists[0].range.clone();
    let (mut up, mut down) = (0usize, 0usize);
    for i in surface.clone() {
        let h = radius(s.position(i)) - 1.0;
        if (h - d / 2.0).abs() < 1e-6 {
            up += 1;
        } else if (h + d / 2.0).abs() < 1e-6 {
            down += 1;
        } else {
            panic!("particle {i} at displacement {h}, not ±{}", d / 2.0);
        }
    }
    let share = up as f64 / surface.len() as f64;
    assert!((share - 0.5).abs() < 0.05, "raised share {share}");
    assert!(down > 0);
}

/// Consecutive surface particles of the same latitude ring of a shell, within
/// `|z| < 0.3 R` (where the teeth are full size): (radial step, θ) pairs.
fn equatorial_steps(s: &ParticleSet) -> Vec<(f64, f64)> {
    let theta = |p: [f32; 3]| (p[2] as f64 / radius(p)).acos();
    let mut out = Vec::new();
    let surface = s.lists[0].range.clone();
    for i in surface.start..surface.end - 1 {
        let (a, b) = (s.position(i), s.position(i + 1));
        let (ta, tb) = (theta(a), theta(b));
        if (ta - tb).abs() < 1e-4 && ta.cos().abs() < 0.3 {
            out.push((radius(b) - radius(a), ta));
        }
    }
    out
}

#[test]
fn saw_tooth_is_uniform_in_height_and_asymmetric_along_longitude() {
    let shell = SphereShell::new(Micro::SawTooth, 200_000);
    let s = synth::generate(&SynthKind::SphereShell(shell.clone()), 0);
    let d = shell.spacing();
    // Normalised height g = h / (2d sinθ) is uniform on [-1/2, 1/2].
    let mut hist = [0usize; 4];
    let mut total = 0;
    for i in s.lists[0].range.clone() {
        let p = s.position(i);
        let sin = (1.0 - (p[2] as f64 / radius(p)).powi(2)).sqrt();
        if sin > 0.9 {
            let g = (radius(p) - 1.0) / (2.0 * d * sin);
            assert!((-0.5 - 1e-5..=0.5 + 1e-5).contains(&g), "g = {g}");
            hist[(((g + 0.5) * 4.0) as usize).min(3)] += 1;
            total += 1;
        }
    }
    for h in hist {
        let share = h as f64 / total as f64;
        assert!((share - 0.25).abs() < 0.03, "histogram {hist:?}");
    }
    // With P ≈ 8 samples per tooth, 0.75 P − 1 steps lie on the ramp, 0.25 P − 1
    // on the cliff, and of the two straddling the crest or the trough each rises
    // with probability 1/4 (slopes 1/3 vs 1): 0.75 − 0.5/P rise.
    let steps = equatorial_steps(&s);
    let rising = steps.iter().filter(|(dr, _)| *dr > 0.0).count() as f64 / steps.len() as f64;
    let expect = 0.75 - 0.5 / SphereShell::TOOTH_PERIOD;
    assert!(
        (rising - expect).abs() < 0.01,
        "rising share {rising}, want {expect}"
    );
    let max_rise = steps.iter().map(|s| s.0).fold(0.0, f64::max);
    let max_fall = steps.iter().map(|s| -s.0).fold(0.0, f64::max);
    assert!(
        max_fall > 2.0 * max_rise,
        "fall {max_fall} vs rise {max_rise}"
    );
}

#[test]
fn v_groove_shell_is_symmetric_along_longitude() {
    let shell = SphereShell::new(Micro::VGroove, 200_000);
    let s = synth::generate(&SynthKind::SphereShell(shell), 0);
    let steps = equatorial_steps(&s);
    let rising = steps.iter().filter(|(dr, _)| *dr > 0.0).count() as f64 / steps.len() as f64;
    assert!((rising - 0.5).abs() < 0.03, "rising share {rising}");
}

#[test]
fn groove_disc_facets_tilt_azimuthally_and_symmetrically() {
    let disc = GrooveDisc::new(200_000);
    let s = synth::generate(&SynthKind::GrooveDisc(disc.clone()), 0);
    let tan = (disc.tilt_deg as f64).to_radians().tan();
    let rho = |p: [f32; 3]| (p[0] as f64).hypot(p[1] as f64);
    let (mut up, mut down) = (Vec::new(), Vec::new());
    let surface = s.lists[0].range.clone();
    for i in surface.start..surface.end - 1 {
        let (a, b) = (s.position(i), s.position(i + 1));
        // Same ring (the storage is ring by ring), outer half of the disc.
        if (rho(a) - rho(b)).abs() > 1e-5 || rho(a) < 0.5 {
            continue;
        }
        let arc = rho(a) * ((b[1] as f64).atan2(b[0] as f64) - (a[1] as f64).atan2(a[0] as f64));
        let slope = (b[2] - a[2]) as f64 / arc;
        if slope > 0.0 {
            up.push(slope)
        } else {
            down.push(-slope)
        }
    }
    let n = (up.len() + down.len()) as f64;
    assert!(
        (up.len() as f64 / n - 0.5).abs() < 0.03,
        "{} up, {} down",
        up.len(),
        down.len()
    );
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    // Steps inside one facet have slope exactly tan α (only ridge steps are less).
    for v in [&mut up, &mut down] {
        let m = median(v);
        assert!((m - tan).abs() < 0.02 * tan, "median slope {m}, want {tan}");
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!((mean(&up) - mean(&down)).abs() < 0.03 * tan);
}

#[test]
fn slab_lattice_is_fcc_with_aluminium_spacing() {
    let slab = ShockSlab::new(40_000);
    let s = synth::generate(&SynthKind::ShockSlab(slab.clone()), 11);
    let a = slab.lattice as f64;
    let nn = a / 2f64.sqrt();
    let kind = s.kind.as_ref().unwrap();
    let [lat, shocked, crown] = slab.counts();
    assert_eq!(
        s.lists.iter().map(|l| l.range.len()).collect::<Vec<_>>(),
        [lat, shocked, crown]
    );
    for (k, l) in s.lists.iter().enumerate() {
        assert!(kind[l.range.clone()].iter().all(|&t| t == k as u32 + 1));
        assert_eq!(l.radius, 1.43);
    }
    assert!(crown > 0 && shocked > 0);
    let lattice: Vec<[f64; 3]> = (0..lat).map(|i| s.position(i).map(f64::from)).collect();
    let solid = ParticleSet::from_positions(
        &lattice
            .iter()
            .map(|p| p.map(|c| c as f32))
            .collect::<Vec<_>>(),
        1.0,
    );
    let (lo, hi) = solid.center_box();
    let shocked_lo = (lat..lat + shocked)
        .map(|i| s.z[i])
        .fold(f32::INFINITY, f32::min) as f64;
    // Interior atoms well below the band: all 12 neighbours at a/√2 ± jitter.
    let max_dev = 6.0 * slab.jitter as f64 * a;
    let mut checked = 0;
    for p in lattice.iter().step_by(37) {
        let inside = p[0] > lo.x + a && p[0] < hi.x - a && p[1] > lo.y + a && p[1] < hi.y - a;
        if !inside || p[2] < a || p[2] > shocked_lo - 1.5 * a {
            continue;
        }
        let near: Vec<f64> = lattice
            .iter()
            .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
            .filter(|&r| r > 0.0 && r < 0.85 * a)
            .collect();
        assert_eq!(near.len(), 12, "atom at {p:?}");
        for r in near {
            assert!(
                (r - nn).abs() <= max_dev,
                "neighbour at {r}, want {nn} ± {max_dev}"
            );
        }
        checked += 1;
    }
    assert!(checked > 20, "only {checked} interior atoms checked");
}

#[test]
fn slab_shock_band_is_compressed_and_crown_is_above_the_top() {
    let slab = ShockSlab::new(100_000);
    let s = synth::generate(&SynthKind::ShockSlab(slab.clone()), 5);
    let [lat, shocked, _] = slab.counts();
    let solid_top = s.z[..lat + shocked]
        .iter()
        .copied()
        .fold(f32::MIN, f32::max);
    let crown = &s.z[lat + shocked..];
    assert!(
        crown.iter().all(|&z| z > solid_top),
        "crown below the slab top"
    );
    // Density decays with height: the lower half of the crown's range holds most of it.
    let (cmin, cmax) = crown
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
    let low = crown.iter().filter(|&&z| z < (cmin + cmax) / 2.0).count();
    assert!(low as f64 > 0.8 * crown.len() as f64);
    // The band's z extent is (planes − 1) spacings of (1 − compression)·a/2.
    let a = slab.lattice as f64;
    let per_plane = s.z[..lat].iter().filter(|&&z| (z as f64) < a / 4.0).count();
    assert_eq!(shocked % per_plane, 0);
    let band_planes = (shocked / per_plane) as f64;
    let band = &s.z[lat..lat + shocked];
    let (bmin, bmax) = band
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &z| (a.min(z), b.max(z)));
    let expect = (band_planes - 1.0) * (1.0 - slab.compression as f64) * a / 2.0;
    let slack = 2.0 * 3f64.sqrt() * slab.shock_jitter as f64 * a;
    let extent = (bmax - bmin) as f64;
    assert!(
        (extent - expect).abs() <= slack,
        "band extent {extent}, want {expect} ± {slack}"
    );
}

#[test]
fn gas_fills_its_box_uniformly() {
    let s = gen("gas", 100_000, 9);
    let mut mean = [0f64; 3];
    for i in 0..s.len() {
        let p = s.position(i);
        for k in 0..3 {
            assert!((-1.0..=1.0).contains(&p[k]), "particle {i} at {p:?}");
            mean[k] += p[k] as f64 / s.len() as f64;
        }
    }
    // Standard error of the mean of U(-1, 1) is 1/√(3n) ≈ 0.0018.
    assert!(mean.iter().all(|m| m.abs() < 0.01), "mean {mean:?}");
}
