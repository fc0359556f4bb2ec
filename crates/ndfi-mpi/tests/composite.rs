//! The distributed bake's arithmetic in one process: P shares read from a
//! file, sampled, cut into tiles, composited by depth and baked give the
//! file one process bakes, byte for byte; so do views sampled elsewhere
//! and handed over as hits. The MPI tests (ndfi-cli, feature `mpi`) check
//! the same over real processes.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use ndfi_math::{SplitMix64, ViewGrid};
use ndfi_mpi::{
    checksum_phase, color_facts, colors_vary, frame_center, frame_of, share_box, share_hits,
    tile_ranges, tile_rows, uniform_color, Share, TileMerge, CHECKSUM_PHASES,
};
use ndfi_ndf::{
    bake, bake_to_file, view_camera, BakeParams, DatasetInfo, Repr, ViewHits, ViewSource,
};
use ndfi_particles::{mmpld, read_path, synth::SynthKind, Checksum, ParticleSet, ReadOptions};
use ndfi_raycast::Scene;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-mpi-tests");
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

/// A coloured cloud whose second half repeats the first exactly (same
/// centres and radii, other colours): every sample of a duplicate is a tie
/// in depth between two shares, which must go to the lower id, as in one
/// scene; the colours show which one won.
fn twins(n: usize) -> ParticleSet {
    let mut rng = SplitMix64::new(11);
    let pos: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * 8.0 - 4.0))
        .collect();
    let all: Vec<[f32; 3]> = pos.iter().chain(&pos).copied().collect();
    let mut set = ParticleSet::from_positions(&all, 0.35);
    set.color = Some(
        (0..2 * n)
            .map(|i| {
                let a = if i < n { 0.9 } else { 0.1 };
                [a, rng.next_f32(), 1.0 - a, 1.0]
            })
            .collect(),
    );
    set
}

/// Two MMPLD lists of different layouts (per-particle radii and colours;
/// a global radius and list colour), as one file.
fn two_lists() -> ParticleSet {
    let mut a = SynthKind::parse("gas", 3000).unwrap().generate(5);
    a.materialize_radii();
    a.color = Some(
        (0..a.len())
            .map(|i| [(i % 7) as f32 / 7.0, 0.5, 0.2, 1.0])
            .collect(),
    );
    let mut b = SynthKind::parse("sphere-sawtooth", 4000)
        .unwrap()
        .generate(6);
    b.lists[0].color = Some([0.2, 0.8, 0.3, 1.0]);
    a.append(b);
    a
}

/// The dataset facts of the shares, reduced as the MPI job reduces them.
fn dataset_of(shares: &[ParticleSet]) -> (DatasetInfo, Vec<u32>) {
    let boxes: Vec<_> = shares.iter().map(share_box).collect();
    let lo = [0, 1, 2].map(|k| boxes.iter().map(|b| b.0[k]).fold(f64::INFINITY, f64::min));
    let hi = [0, 1, 2].map(|k| {
        boxes
            .iter()
            .map(|b| b.1[k])
            .fold(f64::NEG_INFINITY, f64::max)
    });
    let c = frame_center(lo, hi);
    let radius = shares.iter().map(|s| s.radius_about(c)).fold(0.0, f64::max);
    let particles: u64 = shares.iter().map(|s| s.len() as u64).sum();
    let mut h = Checksum::of_count(particles);
    for phase in 0..CHECKSUM_PHASES {
        for s in shares {
            checksum_phase(s, phase, &mut h);
        }
    }
    let firsts = shares
        .iter()
        .scan(0u32, |at, s| {
            let first = *at;
            *at += s.len() as u32;
            Some(first)
        })
        .collect();
    (
        DatasetInfo {
            particles,
            checksum: h.0,
            frame: frame_of(lo, hi, radius),
        },
        firsts,
    )
}

/// Every rank's share of `path`, as each rank reads it.
fn read_shares(path: &std::path::Path, ranks: u32) -> Vec<ParticleSet> {
    (0..ranks)
        .map(|rank| {
            let opts = ReadOptions {
                share: Some(Share { rank, ranks }),
                ..Default::default()
            };
            read_path(path, &opts).unwrap()
        })
        .collect()
}

/// The data-parallel bake of `path`'s particles in `ranks` shares, in one
/// process: every view's samples of every share, tiles composited.
fn bake_by_shares(path: &std::path::Path, ranks: u32, params: &BakeParams, out: &std::path::Path) {
    let shares = read_shares(path, ranks);
    let (dataset, firsts) = dataset_of(&shares);
    let facts: Vec<_> = shares.iter().map(color_facts).collect();
    assert_eq!(
        params.color,
        colors_vary(&facts),
        "colour agreed from the shares"
    );
    let scenes: Vec<Scene> = shares
        .iter()
        .zip(&firsts)
        .map(|(s, &f)| Scene::with_frame_ids(s, dataset.frame, f))
        .collect();
    let albedos: Vec<Vec<[f32; 3]>> = shares.iter().map(|s| s.albedos()).collect();
    let directions = ViewGrid::new(params.views, params.hemisphere).directions();
    let color = params.color;
    let prepare = |k: usize| {
        let cam = view_camera(dataset.frame, directions[k], params.res);
        let hits: Vec<Vec<u32>> = (0..ranks as usize)
            .map(|r| {
                let albedo = color.then_some(&albedos[r][..]);
                share_hits(&scenes[r], &cam, params.spp, albedo, firsts[r])
            })
            .collect();
        let ranges: Vec<_> = hits
            .iter()
            .map(|h| tile_ranges(h, color, &cam, params.spp, ranks))
            .collect();
        let mut merge = TileMerge::default();
        let tiles = (0..ranks)
            .map(|j| {
                merge.reset(&cam, params.spp, tile_rows(cam.height(), ranks, j), color);
                // The ranks' hits in an order other than rank order: the
                // merge must not depend on it.
                for r in (0..ranks as usize).rev() {
                    merge
                        .merge(&hits[r][ranges[r][j as usize].clone()])
                        .unwrap();
                }
                merge.hits(cam, params.spp)
            })
            .collect::<ndfi_ndf::Result<Vec<_>>>()?;
        Ok(ViewSource::Hits(ViewHits::concat(tiles)?))
    };
    bake_to_file(
        &dataset,
        params,
        out,
        None,
        None,
        &prepare,
        &|_, _| {},
        &AtomicBool::new(false),
    )
    .unwrap();
}

fn params(set: &ParticleSet, res: u32, views: u32, repr: Repr) -> BakeParams {
    BakeParams {
        res,
        views,
        bins: 6,
        spp: 3,
        repr,
        color: set.has_varying_colors(),
        source: "test.mmpld".into(),
        ..Default::default()
    }
}

#[test]
fn depth_composited_shares_bake_the_one_process_file() {
    let cases = [
        ("gas", SynthKind::parse("gas", 6000).unwrap().generate(3)),
        ("slab", SynthKind::parse("slab", 8000).unwrap().generate(4)),
        ("twins", twins(2500)),
        ("two_lists", two_lists()),
    ];
    for (name, set) in &cases {
        let file = scratch(&format!("{name}.mmpld"));
        mmpld::write(&file, set, &Default::default()).unwrap();
        // What the distributed bake reads is what one process reads.
        let whole = read_path(&file, &ReadOptions::default()).unwrap();
        for (repr, res, views) in [(Repr::Sparse, 40, 3), (Repr::Dense, 29, 2)] {
            let p = params(&whole, res, views, repr);
            let one = scratch(&format!("{name}_{}_one.ndf", repr.name()));
            bake(&whole, &p, &one, &|_, _| {}).unwrap();
            let want = std::fs::read(&one).unwrap();
            // 5 ranks with 29 rows: tiles of 5 and 6 rows; 64 ranks leave
            // most tiles and, for small sets, no share empty.
            for ranks in [1, 2, 3, 5, 64] {
                let out = scratch(&format!("{name}_{}_{ranks}.ndf", repr.name()));
                bake_by_shares(&file, ranks, &p, &out);
                assert!(
                    std::fs::read(&out).unwrap() == want,
                    "{name}, {} file, {ranks} shares: not the one-process bytes",
                    repr.name()
                );
            }
        }
    }
}

/// The control for the twins case: which of two tied spheres wins shows in
/// the file. With every tie won by the higher id (the colours of each
/// pair swapped) the bytes differ, so the composited twins above could not
/// match by luck.
#[test]
fn ties_show_in_the_file() {
    let set = twins(1500);
    let file = scratch("twins_control.mmpld");
    mmpld::write(&file, &set, &Default::default()).unwrap();
    let p = params(&set, 32, 2, Repr::Sparse);
    let one = scratch("twins_control_one.ndf");
    bake(&set, &p, &one, &|_, _| {}).unwrap();
    let (dataset, _) = dataset_of(std::slice::from_ref(&set));
    // The twins alone, each one the winner of its ties: the second half's
    // colours show wherever the tie went the wrong way.
    let mut flipped = set.clone();
    let n = set.len() / 2;
    flipped.color.as_mut().unwrap().rotate_left(n);
    let scene = Scene::with_frame(&flipped, dataset.frame);
    let directions = ViewGrid::new(p.views, p.hemisphere).directions();
    let albedo = flipped.albedos();
    let prepare = |k: usize| {
        let cam = view_camera(dataset.frame, directions[k], p.res);
        Ok(ViewSource::Hits(ViewHits::from_sampler(
            &scene.sampler(&cam, p.spp),
            Some(&albedo),
        )))
    };
    let out = scratch("twins_control_flipped.ndf");
    bake_to_file(
        &dataset,
        &p,
        &out,
        None,
        None,
        &prepare,
        &|_, _| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    assert!(std::fs::read(&out).unwrap() != std::fs::read(&one).unwrap());
}

/// Views sampled elsewhere and handed over as hits bake to the same bytes
/// as views sampled from the scene (the view-parallel path), with colour.
#[test]
fn views_handed_over_as_hits_bake_the_same_file() {
    let set = two_lists();
    for repr in [Repr::Sparse, Repr::Dense] {
        let p = params(&set, 33, 3, repr);
        assert!(p.color);
        let one = scratch(&format!("hits_{}_one.ndf", repr.name()));
        bake(&set, &p, &one, &|_, _| {}).unwrap();
        let dataset = DatasetInfo::of(&set);
        let scene = Scene::with_frame(&set, dataset.frame);
        let albedo = set.albedos();
        let directions = ViewGrid::new(p.views, p.hemisphere).directions();
        let prepare = |k: usize| {
            let sampler = scene.sampler(&view_camera(dataset.frame, directions[k], p.res), p.spp);
            Ok(if k.is_multiple_of(2) {
                ViewSource::Scene(sampler)
            } else {
                ViewSource::Hits(ViewHits::from_sampler(&sampler, Some(&albedo)))
            })
        };
        let out = scratch(&format!("hits_{}.ndf", repr.name()));
        bake_to_file(
            &dataset,
            &p,
            &out,
            Some(&albedo),
            None,
            &prepare,
            &|_, _| {},
            &AtomicBool::new(false),
        )
        .unwrap();
        assert!(std::fs::read(&out).unwrap() == std::fs::read(&one).unwrap());
    }
}

/// Shares read from MMPLD (decoded share by share), LAMMPS and XYZ (parsed,
/// then cut) tile the whole file in order, and the shares' checksum chain
/// and colour facts give the whole's.
#[test]
fn shares_tile_the_whole_file() {
    let mmpld_file = scratch("lists.mmpld");
    mmpld::write(&mmpld_file, &two_lists(), &Default::default()).unwrap();
    let xyz = scratch("cloud.xyz");
    let mut text = String::from("5\nfive atoms\n");
    for i in 0..5 {
        text.push_str(&format!("C {i} {} 0.5\n", i * 2));
    }
    std::fs::write(&xyz, text).unwrap();
    let dump = scratch("dump.lammpstrj");
    let mut d = String::from(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n7\nITEM: BOX BOUNDS pp pp pp\n0 10\n0 10\n0 10\nITEM: ATOMS id type x y z\n",
    );
    for i in 0..7 {
        d.push_str(&format!("{} {} {i}.5 1 2\n", i + 1, 1 + i % 2));
    }
    std::fs::write(&dump, d).unwrap();
    for file in [&mmpld_file, &xyz, &dump] {
        let whole = read_path(file, &ReadOptions::default()).unwrap();
        for ranks in [1u32, 2, 3, 8] {
            let shares = read_shares(file, ranks);
            let (dataset, _) = dataset_of(&shares);
            assert_eq!(
                dataset,
                DatasetInfo::of(&whole),
                "{}: {ranks}",
                file.display()
            );
            let facts: Vec<_> = shares.iter().map(color_facts).collect();
            assert_eq!(colors_vary(&facts), whole.has_varying_colors());
            assert_eq!(uniform_color(&facts), whole.uniform_color());
            let mut i = 0;
            for s in &shares {
                for j in 0..s.len() {
                    assert_eq!(s.position(j), whole.position(i));
                    assert_eq!(s.radius_of(j), whole.radius_of(i));
                    assert_eq!(s.color_of(j), whole.color_of(i));
                    assert_eq!(
                        s.kind.as_ref().map(|k| k[j]),
                        whole.kind.as_ref().map(|k| k[i])
                    );
                    i += 1;
                }
            }
            assert_eq!(i, whole.len(), "{}: {ranks} shares", file.display());
        }
    }
}

/// [`colors_vary`] agrees with the whole set's answer for the list layouts
/// that decide it: same colours, a differing later list, a first list
/// without colour, per-particle colours in one share only.
#[test]
fn colour_facts_reduce_to_the_whole_answer() {
    let list = |n: usize, c: Option<[f32; 4]>| {
        let mut s = ParticleSet::from_positions(&vec![[0.0; 3]; n], 0.5);
        s.lists[0].color = c;
        s
    };
    let red = Some([1.0, 0.0, 0.0, 1.0]);
    let blue = Some([0.0, 0.0, 1.0, 1.0]);
    let mut per_particle = list(3, None);
    per_particle.color = Some(vec![[0.5; 4]; 3]);
    let layouts = vec![
        vec![list(4, red), list(4, red)],
        vec![list(4, red), list(4, blue)],
        vec![list(4, None), list(4, red)],
        vec![list(4, red), per_particle.clone()],
        vec![list(4, red), list(4, None), list(4, red)],
    ];
    for lists in layouts {
        let mut whole = lists[0].clone();
        for l in &lists[1..] {
            whole.append(l.clone());
        }
        for ranks in [1u32, 2, 3, 5] {
            let facts: Vec<_> = (0..ranks)
                .map(|rank| {
                    let mut s = whole.clone();
                    s.keep_range(Share { rank, ranks }.range(whole.len() as u64));
                    color_facts(&s)
                })
                .collect();
            assert_eq!(colors_vary(&facts), whole.has_varying_colors());
            assert_eq!(uniform_color(&facts), whole.uniform_color());
        }
    }
}
