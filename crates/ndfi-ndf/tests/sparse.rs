//! The exact sparse representation (docs/design.md §5.1.1): it decodes and
//! shades to the dense file's bits, converts both ways bit-identically, and
//! refuses truncated, corrupt and hostile files with an offset, never
//! reading out of bounds.

mod common;

use common::{random_spheres, scratch};
use ndfi_math::{SplitMix64, Vec3};
use ndfi_ndf::{
    bake, convert, partial_path, render_imposter, BakeParams, Dtype, Imposter, MipChoice, NdfError,
    Repr, SparseForm, ViewInterp,
};
use ndfi_particles::ParticleSet;
use ndfi_shade::{BlinnPhong, DirectionalLight, Lighting, SpecularNorm};

fn coloured(n: usize, seed: u64) -> ParticleSet {
    let mut set = random_spheres(n, seed);
    set.color = Some(
        (0..set.len())
            .map(|i| [(i % 3) as f32 / 2.0, 0.25, 1.0 - (i % 5) as f32 / 4.0, 1.0])
            .collect(),
    );
    set
}

/// Parameter sets that exercise the definition's corners: S² a power of two
/// (f32 means exact), S 3 (the bake rewrites its mips as count/(S²·4^l)), an
/// odd side, more than 256 bins (u16 indices), colour.
fn cases() -> Vec<(&'static str, ParticleSet, BakeParams)> {
    let p = |res, views, bins, spp, color, dtype| BakeParams {
        res,
        views,
        bins,
        spp,
        color,
        dtype,
        source: "spheres".into(),
        ..BakeParams::default()
    };
    vec![
        (
            "s4",
            random_spheres(60, 1),
            p(16, 2, 4, 4, false, Dtype::F32),
        ),
        (
            "s3_colour",
            coloured(60, 2),
            p(12, 2, 4, 3, true, Dtype::F32),
        ),
        (
            "odd_wide",
            random_spheres(30, 3),
            p(13, 1, 17, 2, false, Dtype::F32),
        ),
        (
            "s5_colour",
            coloured(40, 4),
            p(10, 2, 3, 5, true, Dtype::F32),
        ),
        // 36 bins: a remainder of 4 past the 8-lane part, which the
        // coloured kernel sums apart from the lanes.
        (
            "b6_colour",
            coloured(50, 6),
            p(12, 2, 6, 2, true, Dtype::F32),
        ),
    ]
}

fn bake_both(name: &str, set: &ParticleSet, p: &BakeParams) -> (Imposter, Imposter) {
    let open = |repr: Repr| {
        let out = scratch(&format!("{name}_{}.ndf", repr.name()));
        bake(set, &BakeParams { repr, ..p.clone() }, &out, &|_, _| {}).unwrap();
        Imposter::open(&out).unwrap()
    };
    (open(Repr::Dense), open(Repr::Sparse))
}

fn lighting() -> Lighting {
    Lighting::new(
        vec![DirectionalLight::from_az_el(30.0, 40.0, [1.5, 1.2, 1.0])],
        [0.05; 3],
        [0.1, 0.2, 0.3, 0.5],
    )
}

#[test]
fn sparse_bakes_decode_and_shade_to_the_dense_bits() {
    for (name, set, p) in cases() {
        let (dense, sparse) = bake_both(name, &set, &p);
        assert!(sparse.is_sparse() && !dense.is_sparse());
        let info = sparse.info();
        let views = (p.views as usize).pow(2);
        let (mut bins, mut hits) = (0u64, 0u64);
        for l in 0..info.levels.len() {
            for v in 0..views {
                let (a, b) = (
                    dense.view_slice(l, v).unwrap(),
                    sparse.view_slice(l, v).unwrap(),
                );
                assert!(
                    a.iter()
                        .zip(b.iter())
                        .all(|(x, y)| x.to_bits() == y.to_bits()),
                    "{name}: level {l} view {v}"
                );
                if l == 0 {
                    bins += a.iter().filter(|x| **x != 0.0).count() as u64;
                    hits += a
                        .iter()
                        .map(|x| (x * (p.spp * p.spp) as f32).round() as u64)
                        .sum::<u64>();
                }
                if p.color {
                    let (a, b) = (
                        dense.color_slice(l, v).unwrap(),
                        sparse.color_slice(l, v).unwrap(),
                    );
                    assert!(
                        a.iter()
                            .zip(b.iter())
                            .all(|(x, y)| x.to_bits() == y.to_bits()),
                        "{name}: colour of level {l} view {v}"
                    );
                }
            }
        }
        // One entry a hit, or one a non-empty bin (colour files, and where
        // that is smaller).
        let s = info.sparse.unwrap();
        let stored = match s.form {
            SparseForm::Samples => hits,
            SparseForm::Counts => bins,
        };
        assert_eq!(
            s.entries,
            stored,
            "{name}: entries in the {} form",
            s.form.name()
        );
        assert!(!p.color || s.form == SparseForm::Counts);
        let w = info.params.res;
        assert_eq!(
            sparse.pixel(0, 0, w / 2, w / 3),
            dense.pixel(0, 0, w / 2, w / 3)
        );
        let brdf = BlinnPhong {
            kd: [0.6; 3],
            ks: [0.4; 3],
            shininess: 16.0,
            norm: SpecularNorm::Energy,
        };
        // A baked direction at two levels, and one between views.
        let omegas = [
            (info.view_grid().directions()[0], MipChoice::Level(0), w),
            (info.view_grid().directions()[0], MipChoice::Level(1), w / 2),
            (
                Vec3::new(0.3, -0.5, 0.8).normalize(),
                MipChoice::Auto,
                w - 3,
            ),
        ];
        for (omega, mip, res) in omegas {
            let shade = |imp: &Imposter| {
                render_imposter(imp, omega, res, &brdf, &lighting(), mip, ViewInterp::Blend)
            };
            let (a, b) = (shade(&dense), shade(&sparse));
            assert!(
                a.pixels
                    .iter()
                    .flatten()
                    .zip(b.pixels.iter().flatten())
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{name}: shading at {omega:?}"
            );
        }
    }
}

#[test]
fn conversion_round_trips_bit_identically() {
    for (name, set, p) in cases() {
        let (dense, sparse) = bake_both(name, &set, &p);
        let to = |src: &Imposter, repr: Repr, tag: &str| {
            let out = scratch(&format!("{name}_{tag}.ndf"));
            convert(src, &out, repr, Dtype::F32, &|_, _| {}).unwrap();
            out
        };
        let read = |p: &std::path::Path| std::fs::read(p).unwrap();
        // A converted file is byte for byte the bake straight to its form.
        assert!(
            read(&to(&dense, Repr::Sparse, "to_sparse")) == read(sparse.path()),
            "{name}"
        );
        assert!(
            read(&to(&sparse, Repr::Dense, "to_dense")) == read(dense.path()),
            "{name}"
        );
    }
}

#[test]
fn converting_onto_the_input_is_refused() {
    let (_, sparse) = bake_both("same", &random_spheres(10, 5), &cases()[0].2);
    let e = convert(&sparse, sparse.path(), Repr::Dense, Dtype::F32, &|_, _| {}).unwrap_err();
    assert!(e.to_string().contains("must differ"), "{e}");
}

/// The sparse file of case `k`, its bytes and the opened file.
fn sample_file(name: &str, k: usize) -> (Vec<u8>, Imposter) {
    let (_, set, p) = cases().swap_remove(k);
    let (_, sparse) = bake_both(name, &set, &p);
    (std::fs::read(sparse.path()).unwrap(), sparse)
}

fn open_bytes(name: &str, bytes: &[u8]) -> Result<Imposter, NdfError> {
    let p = scratch(name);
    std::fs::write(&p, bytes).unwrap();
    Imposter::open(&p)
}

/// Decodes every slice of an opened file (the reads a shader makes).
fn read_everything(imp: &Imposter) {
    let info = imp.info();
    for l in 0..info.levels.len() {
        for v in 0..(info.params.views as usize).pow(2) {
            let s = imp.view_slice(l, v).unwrap();
            assert!(s.iter().all(|x| (0.0..=1.0).contains(x)));
        }
    }
}

#[test]
fn truncated_sparse_files_are_refused_with_an_offset() {
    for k in [0, 1] {
        let (bytes, _) = sample_file("trunc", k);
        for c in 1..=15 {
            let cut = bytes.len() * c / 16;
            let e = open_bytes("trunc_cut.ndf", &bytes[..cut]).unwrap_err();
            let m = e.to_string();
            assert!(
                m.contains("trunc_cut.ndf") && m.contains("byte offset"),
                "cut {cut}: {m}"
            );
        }
    }
}

type Corruption = Box<dyn Fn(&mut Vec<u8>)>;

#[test]
fn hostile_row_starts_bins_and_counts_are_refused() {
    for k in [0, 1] {
        let (bytes, imp) = sample_file("hostile", k);
        let info = imp.info();
        let s = info.sparse.unwrap();
        // Both forms: few samples a pixel, and colour.
        assert_eq!(s.form, [SparseForm::Samples, SparseForm::Counts][k]);
        let entries = s.entries as usize;
        let pixels = (info.params.views * info.params.res).pow(2) as usize;
        let indptr = info.levels[0].offset as usize;
        let bins = indptr + 4 * (pixels + 1);
        let put32 =
            |b: &mut Vec<u8>, at: usize, v: u32| b[at..at + 4].copy_from_slice(&v.to_le_bytes());
        let mut cases: Vec<(&str, Corruption, &str)> = vec![
            (
                "past_the_end",
                Box::new(move |b| put32(b, indptr + 4 * 7, u32::MAX)),
                "[7]",
            ),
            (
                "backwards",
                Box::new(move |b| put32(b, indptr + 4 * pixels, 0)),
                "indptr",
            ),
            (
                "nonzero_start",
                Box::new(move |b| put32(b, indptr, 1)),
                "does not start at 0",
            ),
            (
                "bin_out_of_range",
                Box::new(move |b| b[bins] = 200),
                "not below 16",
            ),
        ];
        let s2 = info.params.spp.pow(2);
        match s.form {
            SparseForm::Counts => {
                let counts = bins + entries;
                cases.push((
                    "zero_count",
                    Box::new(move |b| b[counts] = 0),
                    "outside 1..=",
                ));
                let big = (s2 + 1) as u8;
                cases.push((
                    "count_too_big",
                    Box::new(move |b| b[counts] = big),
                    "outside 1..=",
                ));
            }
            SparseForm::Samples => {
                // All of the data's hits in pixel 0: more than S² samples.
                let n = entries as u32;
                let hog = move |b: &mut Vec<u8>| {
                    for r in 1..=pixels {
                        put32(b, indptr + 4 * r, n);
                    }
                };
                // Refused as out of order or as too many, whichever comes first.
                cases.push(("too_many_samples", Box::new(hog), "of pixel 0"));
            }
        }
        for (name, corrupt, needle) in cases {
            let mut b = bytes.clone();
            corrupt(&mut b);
            let e = open_bytes(&format!("hostile_{name}.ndf"), &b).unwrap_err();
            let m = e.to_string();
            assert!(
                m.contains(needle) && m.contains("byte offset"),
                "case {k} {name}: {m}"
            );
        }
        // A header stating more entries than the pixels can hold is refused
        // before any size is computed from it.
        let data = info.header_bytes as usize;
        let text = std::str::from_utf8(&bytes[8..data]).unwrap();
        let at = text.find("\"level0.bins\"").unwrap();
        let (head, tail) = text.split_at(at);
        let stated = format!("\"shape\":[{entries}]");
        assert!(tail.contains(&stated));
        let tail = tail.replacen(&stated, &format!("\"shape\":[{}]", u64::MAX / 2), 1);
        let hostile = format!("{head}{tail}");
        let mut b = (hostile.len() as u64).to_le_bytes().to_vec();
        b.extend_from_slice(hostile.as_bytes());
        b.extend_from_slice(&bytes[data..]);
        let e = open_bytes("hostile_entries.ndf", &b).unwrap_err();
        assert!(e.to_string().contains("entries"), "{e}");
    }
}

#[test]
fn byte_flips_in_a_sparse_file_never_panic_nor_read_out_of_bounds() {
    let (bytes, imp) = sample_file("flips", 1);
    let data = imp.info().header_bytes as usize;
    let mut rng = SplitMix64::new(77);
    let (mut refused, mut read) = (0, 0);
    for trial in 0..300 {
        let mut b = bytes.clone();
        for _ in 0..1 + trial % 4 {
            let at = data + (rng.next_u64() as usize) % (b.len() - data);
            b[at] ^= 1 << (rng.next_u64() % 8);
        }
        match open_bytes("flip.ndf", &b) {
            Ok(imp) => {
                read_everything(&imp);
                read += 1;
            }
            Err(e) => {
                assert!(e.to_string().contains("byte offset"), "{e}");
                refused += 1;
            }
        }
    }
    // Both outcomes occur: flips in colour-free count bytes can stay valid.
    assert!(refused > 0 && read > 0, "refused {refused}, read {read}");
}

#[test]
fn an_unfinished_sparse_bake_leaves_nothing_that_reads_as_complete() {
    let out = scratch("sparse_interrupted.ndf");
    let snapshot = scratch("sparse_crashed.partial.ndf");
    let p = BakeParams {
        repr: Repr::Sparse,
        ..cases()[1].2.clone()
    };
    let set = coloured(30, 9);
    let failed = std::panic::catch_unwind(|| {
        bake(&set, &p, &out, &|done, _| {
            if done == 2 {
                std::fs::copy(partial_path(&out), &snapshot).unwrap();
                panic!("simulated failure");
            }
        })
    });
    assert!(failed.is_err());
    assert!(!out.exists() && !partial_path(&out).exists());
    let e = Imposter::open(&snapshot).unwrap_err();
    assert!(
        matches!(&e, NdfError::Incomplete { state, .. } if state == "partial"),
        "{e}"
    );
    // The scratch streams were anonymous: nothing of them is left. Only
    // this bake's names count: tests running beside it in the same folder
    // hold a scratch name for the instant between creating and unlinking it.
    let dir = out.parent().unwrap();
    let mine = format!(".{}.scratch.", out.file_name().unwrap().to_string_lossy());
    let left: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(&mine))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// A dense f16 file's counts round back to the exact integers (f16 holds
/// counts over S² exactly to S 32), so its sparse form is the f32 bake's.
#[test]
fn a_dense_f16_file_converts_to_the_exact_counts() {
    let (_, set, p) = cases().swap_remove(0);
    let f16 = BakeParams {
        dtype: Dtype::F16,
        repr: Repr::Dense,
        ..p.clone()
    };
    let out = scratch("f16_dense.ndf");
    bake(&set, &f16, &out, &|_, _| {}).unwrap();
    let converted = scratch("f16_to_sparse.ndf");
    convert(
        &Imposter::open(&out).unwrap(),
        &converted,
        Repr::Sparse,
        Dtype::F32,
        &|_, _| {},
    )
    .unwrap();
    let (_, sparse) = bake_both("f16_reference", &set, &p);
    let (a, b) = (Imposter::open(&converted).unwrap(), sparse);
    for l in 0..a.info().levels.len() {
        for v in 0..4 {
            assert!(
                a.view_slice(l, v) == b.view_slice(l, v),
                "level {l} view {v}"
            );
        }
    }
}

#[test]
fn sparse_f16_is_refused_with_a_reason() {
    let (_, set, p) = cases().swap_remove(0);
    let bad = BakeParams {
        dtype: Dtype::F16,
        repr: Repr::Sparse,
        ..p
    };
    let e = bake(&set, &bad, &scratch("sparse_f16.ndf"), &|_, _| {}).unwrap_err();
    assert!(e.to_string().contains("exact"), "{e}");
}
