//! The bake against analytic expectations: a single sphere seen
//! orthographically has visible normals uniform over the unit disc.

mod common;

use common::{bake_open, random_spheres, scratch, unit_sphere};
use ndfi_math::{NormalBins, NormalMapping, ViewGrid};
use ndfi_ndf::{
    bake, bake_view, bake_views, downsample_ndf, level_resolutions, view_camera, BakeParams,
    Imposter, NdfError,
};
use ndfi_raycast::Scene;

fn params(res: u32, views: u32, bins: u32, spp: u32, mapping: NormalMapping) -> BakeParams {
    BakeParams {
        res,
        views,
        bins,
        spp,
        mapping,
        ..BakeParams::default()
    }
}

/// Largest deviation, over every view, of the coarsest (1×1) histogram from
/// the analytic one: bin area ∩ disc / π times the covered fraction π/4.
fn coarsest_error(mapping: NormalMapping, spp: u32) -> f64 {
    let p = params(8, 2, 8, spp, mapping);
    let imp = bake_open(
        &unit_sphere(),
        &p,
        &format!("sphere-{}-{spp}.ndf", mapping.name()),
    );
    let bins = NormalBins::new(mapping, 8);
    let last = imp.info().levels.len() - 1;
    assert_eq!(imp.info().levels[last].res, 1);
    let mut worst: f64 = 0.0;
    for view in 0..4 {
        let h = imp.view_slice(last, view).unwrap();
        for (b, &v) in h.iter().enumerate() {
            let expect = bins.area_fraction(b as u32) * std::f64::consts::FRAC_PI_4;
            worst = worst.max((v as f64 - expect).abs());
        }
    }
    worst
}

#[test]
fn disc_histogram_of_a_sphere_converges_to_the_disc_areas() {
    let (e4, e16) = (
        coarsest_error(NormalMapping::Disc, 4),
        coarsest_error(NormalMapping::Disc, 16),
    );
    // Samples per side: 32 and 128. Bin edges fall between samples, so only
    // the rim of the disc contributes sampling error.
    assert!(e16 < e4, "S=16 error {e16} not below S=4 error {e4}");
    assert!(e4 < 2e-3 && e16 < 2e-4, "errors {e4} {e16}");
}

#[test]
fn equal_area_histogram_of_a_sphere_is_flat() {
    let (e4, e16) = (
        coarsest_error(NormalMapping::EqualArea, 4),
        coarsest_error(NormalMapping::EqualArea, 16),
    );
    assert!(e16 < e4, "S=16 error {e16} not below S=4 error {e4}");
    // Each bin expects π/4/64 ≈ 0.0123.
    assert!(e4 < 4e-3 && e16 < 1e-3, "errors {e4} {e16}");
}

#[test]
fn coverage_is_a_fraction_and_empty_pixels_stay_empty() {
    let imp = bake_open(
        &unit_sphere(),
        &params(8, 2, 8, 4, NormalMapping::Disc),
        "coverage.ndf",
    );
    let b2 = 64;
    for view in 0..4 {
        let s = imp.view_slice(0, view).unwrap();
        let cov: Vec<f32> = s.chunks(b2).map(|p| p.iter().sum()).collect();
        assert!(
            cov.iter().all(|c| (0.0..=1.0 + 1e-6).contains(c)),
            "{cov:?}"
        );
        // Pixel squares of side 0.25 on [-1,1]²: the four centre pixels lie
        // inside the unit disc, the four corner pixels entirely outside it.
        for (x, y) in [(3, 3), (4, 3), (3, 4), (4, 4)] {
            assert_eq!(cov[y * 8 + x], 1.0, "view {view} pixel ({x},{y})");
        }
        for (x, y) in [(0, 0), (7, 0), (0, 7), (7, 7)] {
            assert!(s[(y * 8 + x) * b2..][..b2].iter().all(|v| *v == 0.0));
        }
        // Total coverage is the disc's share of the square.
        let total: f64 = cov.iter().map(|c| *c as f64).sum::<f64>() / 64.0;
        assert!(
            (total - std::f64::consts::FRAC_PI_4).abs() < 0.01,
            "{total}"
        );
    }
}

#[test]
fn mip_levels_are_exact_two_by_two_means() {
    // 12 → 6 → 3 → 1: the last step drops a row and a column. At 257 with 4
    // samples a side the view is sampled in bands of 14 rows, each making its
    // own level-1 rows, and the last band has an odd 5 rows.
    for (res, views, spp, levels) in [
        (12, 2, 2, vec![12, 6, 3, 1]),
        (257, 1, 4, vec![257, 128, 64, 32, 16, 8, 4, 2, 1]),
    ] {
        let imp = bake_open(
            &random_spheres(200, 5),
            &params(res, views, 4, spp, NormalMapping::EqualArea),
            "mips.ndf",
        );
        let res: Vec<u32> = imp.info().levels.iter().map(|l| l.res).collect();
        assert_eq!(res, levels);
        let mut nonzero = false;
        for view in 0..(views * views) as usize {
            for l in 0..res.len() - 1 {
                let fine = imp.view_slice(l, view).unwrap();
                let coarse = imp.view_slice(l + 1, view).unwrap();
                let w = res[l] as usize;
                let w2 = res[l + 1] as usize;
                for y in 0..w2 {
                    for x in 0..w2 {
                        for b in 0..16 {
                            let at = |xx: usize, yy: usize| fine[(yy * w + xx) * 16 + b];
                            let expect = ((at(2 * x, 2 * y) + at(2 * x + 1, 2 * y))
                                + (at(2 * x, 2 * y + 1) + at(2 * x + 1, 2 * y + 1)))
                                * 0.25;
                            let got = coarse[(y * w2 + x) * 16 + b];
                            assert_eq!(
                                got.to_bits(),
                                expect.to_bits(),
                                "W {} view {view} level {l}",
                                res[0]
                            );
                            nonzero |= got > 0.0;
                        }
                    }
                }
                assert_eq!(downsample_ndf(&fine, w, 16), coarse.to_vec());
            }
        }
        assert!(nonzero, "W {}: all levels empty", res[0]);
    }
}

#[test]
fn file_is_bit_identical_for_one_and_two_threads() {
    let set = random_spheres(300, 9);
    let p = params(16, 2, 8, 3, NormalMapping::Disc);
    let run = |threads: usize, name: &str| {
        let out = scratch(name);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| bake(&set, &p, &out, &|_, _| {})).unwrap();
        std::fs::read(&out).unwrap()
    };
    let (a, b) = (run(1, "threads1.ndf"), run(2, "threads2.ndf"));
    assert_eq!(a.len(), b.len());
    assert!(a == b, "files differ between 1 and 2 threads");
}

#[test]
fn progress_counts_every_view_in_order() {
    let seen = std::cell::RefCell::new(Vec::new());
    let out = scratch("progress.ndf");
    let s = bake(
        &unit_sphere(),
        &params(4, 3, 2, 1, NormalMapping::Disc),
        &out,
        &|done, total| seen.borrow_mut().push((done, total)),
    )
    .unwrap();
    assert_eq!(*seen.borrow(), (1..=9).map(|k| (k, 9)).collect::<Vec<_>>());
    assert_eq!(s.samples, 9 * 16);
    assert_eq!(s.file_bytes, std::fs::metadata(&out).unwrap().len());
    assert!(Imposter::open(&out).is_ok());
}

#[test]
fn invalid_parameters_are_refused_before_writing() {
    let out = scratch("bad-params.ndf");
    for p in [
        params(0, 2, 8, 4, NormalMapping::Disc),
        params(8, 0, 8, 4, NormalMapping::Disc),
        params(8, 2, 0, 4, NormalMapping::Disc),
        params(8, 2, 8, 0, NormalMapping::Disc),
        params(1 << 15, 2, 256, 4, NormalMapping::Disc),
    ] {
        let e = bake(&unit_sphere(), &p, &out, &|_, _| {}).unwrap_err();
        assert!(matches!(e, ndfi_ndf::NdfError::Params(_)), "{e}");
    }
    assert!(!out.exists() && !ndfi_ndf::partial_path(&out).exists());
}

/// A bake told to stop (as `ndfi bake` is on Ctrl-C) ends within a view or
/// two with `Interrupted` and leaves neither the file nor its partial one;
/// an earlier bake's file of the same name is left as it was.
#[test]
fn an_interrupted_bake_leaves_nothing_behind() {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let set = random_spheres(300, 7);
    let p = params(16, 4, 4, 2, NormalMapping::EqualArea);
    let out = scratch("interrupted.ndf");
    std::fs::write(&out, b"an earlier file").unwrap();
    let (stop, seen) = (AtomicBool::new(false), AtomicUsize::new(0));
    let e = ndfi_ndf::bake_interruptible(
        &set,
        &p,
        &out,
        &|done, _| {
            seen.store(done, Ordering::Relaxed);
            if done == 3 {
                stop.store(true, Ordering::Relaxed);
            }
        },
        &stop,
    )
    .unwrap_err();
    assert!(matches!(e, ndfi_ndf::NdfError::Interrupted), "{e}");
    let done = seen.load(Ordering::Relaxed);
    assert!((3..6).contains(&done), "stopped after {done} of 16 views");
    assert!(!ndfi_ndf::partial_path(&out).exists());
    assert_eq!(std::fs::read(&out).unwrap(), b"an earlier file");
}

#[test]
fn bake_views_hands_a_consumer_exactly_what_the_file_holds() {
    let set = random_spheres(200, 6);
    let p = params(12, 2, 4, 2, NormalMapping::EqualArea);
    let out = scratch("consumer.ndf");
    let summary = bake(&set, &p, &out, &|_, _| {}).unwrap();
    let imp = Imposter::open(&out).unwrap();
    let scene = Scene::with_frame(&set, set.bounding_sphere());
    let mut seen: Vec<(usize, Vec<Vec<f32>>)> = Vec::new();
    let mut keep = |k: usize, levels: &[&[f32]]| {
        seen.push((k, levels.iter().map(|l| l.to_vec()).collect()));
        Ok(())
    };
    let hits = bake_views(&scene, &p, None, &mut keep, &|_, _| {}).unwrap();
    assert_eq!(hits, summary.hits);
    assert_eq!(seen.iter().map(|v| v.0).collect::<Vec<_>>(), [0, 1, 2, 3]);
    for (k, levels) in &seen {
        assert_eq!(levels.len(), 4);
        for (l, data) in levels.iter().enumerate() {
            assert!(
                imp.view_slice(l, *k).unwrap()[..] == data[..],
                "view {k} level {l}"
            );
        }
    }
    assert!(seen[0].1[0].iter().any(|v| *v > 0.0));
}

/// View slices are reused from view to view, and pixels known to be zero
/// from a slice's last view are not written again: every view must still
/// equal a bake of that view alone into fresh slices (filled with NaN, so
/// that an unwritten element shows), bit for bit, at every level.
#[test]
fn reused_view_slices_hold_each_views_own_values() {
    let set = random_spheres(60, 11);
    let p = params(14, 3, 4, 2, NormalMapping::EqualArea);
    let scene = Scene::with_frame(&set, set.bounding_sphere());
    let mut seen: Vec<Vec<Vec<f32>>> = Vec::new();
    let mut keep = |_: usize, levels: &[&[f32]]| {
        seen.push(levels.iter().map(|l| l.to_vec()).collect());
        Ok(())
    };
    bake_views(&scene, &p, None, &mut keep, &|_, _| {}).unwrap();
    let bins = NormalBins::new(p.mapping, p.bins);
    let directions = ViewGrid::new(p.views, p.hemisphere).directions();
    assert_eq!(seen.len(), directions.len());
    let mut empty_then_covered = 0;
    for (k, omega) in directions.iter().enumerate() {
        let cam = view_camera(scene.frame(), *omega, p.res);
        let mut fresh: Vec<Vec<f32>> = level_resolutions(p.res)
            .iter()
            .map(|&w| vec![f32::NAN; (w * w) as usize * bins.len()])
            .collect();
        bake_view(&scene, &cam, p.spp, &bins, &mut fresh);
        for (l, (got, want)) in seen[k].iter().zip(&fresh).enumerate() {
            let same = got
                .iter()
                .zip(want)
                .all(|(a, b)| a.to_bits() == b.to_bits());
            assert!(same, "view {k} level {l}");
        }
        // The case that matters: a pixel empty here but not two views ago
        // (the last view of the same slices).
        if k >= 2 {
            let b2 = bins.len();
            let covered = |v: &[f32], px: usize| v[px * b2..(px + 1) * b2].iter().any(|&x| x > 0.0);
            empty_then_covered += (0..(p.res * p.res) as usize)
                .filter(|&px| covered(&seen[k - 2][0], px) && !covered(&seen[k][0], px))
                .count();
        }
    }
    assert!(
        empty_then_covered > 10,
        "too few pixels to test reuse: {empty_then_covered}"
    );
}

#[test]
fn a_failing_consumer_stops_the_bake_with_its_error() {
    let scene = Scene::new(&unit_sphere());
    let p = params(4, 3, 2, 1, NormalMapping::Disc);
    let mut views = Vec::new();
    let mut fail_third = |k: usize, _: &[&[f32]]| {
        views.push(k);
        if k == 2 {
            Err(NdfError::Params("disk full".into()))
        } else {
            Ok(())
        }
    };
    let progress = std::sync::Mutex::new(Vec::new());
    let e = bake_views(&scene, &p, None, &mut fail_third, &|done, total| {
        progress.lock().unwrap().push((done, total))
    })
    .unwrap_err();
    assert!(matches!(&e, NdfError::Params(m) if m == "disk full"), "{e}");
    assert_eq!(views, [0, 1, 2], "no view is handed over after the error");
    assert_eq!(*progress.lock().unwrap(), [(1, 9), (2, 9)]);
}

/// The output's directory disappears during the bake (after the first view
/// is written): the bake fails with an I/O error naming the file, and leaves
/// neither file nor partial file.
#[cfg(unix)]
#[test]
fn a_bake_whose_directory_vanishes_fails_naming_the_file() {
    let dir = scratch("vanishing");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("gone.ndf");
    let e = bake(
        &unit_sphere(),
        &params(8, 2, 4, 2, NormalMapping::Disc),
        &out,
        &|done, _| {
            if done == 1 {
                std::fs::remove_dir_all(&dir).unwrap();
            }
        },
    )
    .unwrap_err();
    assert!(
        matches!(&e, NdfError::Io { path, .. } if path == &out),
        "{e}"
    );
    assert!(e.to_string().contains("gone.ndf"), "{e}");
    assert!(!out.exists() && !ndfi_ndf::partial_path(&out).exists());
}
