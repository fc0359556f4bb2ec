//! The imposter file: round trip, safetensors compatibility, and rejection of
//! truncated, corrupt and unfinished files with errors naming file and offset.

mod common;

use common::{bake_open, random_spheres, scratch, unit_sphere};
use ndfi_math::NormalMapping;
use ndfi_ndf::{bake, keys, partial_path, BakeParams, Dtype, Imposter, NdfError};

fn small(dtype: Dtype) -> BakeParams {
    BakeParams {
        res: 8,
        views: 2,
        bins: 4,
        spp: 2,
        mapping: NormalMapping::EqualArea,
        dtype,
        source: "spheres.xyz".into(),
        ..BakeParams::default()
    }
}

#[test]
fn header_round_trips_every_parameter() {
    let set = random_spheres(50, 3);
    let p = small(Dtype::F32);
    let imp = bake_open(&set, &p, "roundtrip.ndf");
    let info = imp.info();
    assert_eq!(
        (
            info.params.res,
            info.params.views,
            info.params.hemisphere,
            info.params.bins,
            info.params.spp
        ),
        (8, 2, false, 4, 2)
    );
    assert_eq!(
        (info.params.mapping, info.params.dtype),
        (p.mapping, p.dtype)
    );
    assert_eq!(info.frame, set.bounding_sphere());
    assert_eq!(info.dataset_checksum, set.checksum());
    assert_eq!(info.particles, 50);
    assert_eq!(info.params.source, "spheres.xyz");
    assert_eq!(info.ndfi_version, env!("CARGO_PKG_VERSION"));
    let res: Vec<u32> = info.levels.iter().map(|l| l.res).collect();
    assert_eq!(res, vec![8, 4, 2, 1]);
    let m = imp.metadata();
    for k in [
        keys::VIEW_MAP,
        keys::NORMAL_BASIS,
        keys::LAYOUT,
        keys::SAMPLING,
        "mapping.disc",
        "mapping.equal-area",
    ] {
        assert!(m.get(k).is_some_and(|v| !v.is_empty()), "{k}");
    }
    let reps: Vec<[f64; 3]> = serde_json::from_str(&m[keys::NORMAL_REPRESENTATIVES]).unwrap();
    assert_eq!(reps.len(), 16);
    assert_eq!(reps[5], info.normal_bins().representative(5).to_array());
    // Accessors agree with each other and reject out-of-range indices.
    let slice = imp.view_slice(0, 3).unwrap();
    assert_eq!(slice.len(), 8 * 8 * 16);
    assert_eq!(
        imp.pixel(0, 3, 5, 6).unwrap(),
        slice[(6 * 8 + 5) * 16..][..16].to_vec()
    );
    assert!(imp.view_slice(0, 4).is_none() && imp.view_slice(4, 0).is_none());
    assert!(imp.pixel(1, 0, 4, 0).is_none());
}

#[test]
fn f16_file_holds_the_rounded_f32_values() {
    let set = random_spheres(50, 3);
    let a = bake_open(&set, &small(Dtype::F32), "dtype-f32.ndf");
    let b = bake_open(&set, &small(Dtype::F16), "dtype-f16.ndf");
    for l in 0..4 {
        for v in 0..4 {
            let (x, y) = (a.view_slice(l, v).unwrap(), b.view_slice(l, v).unwrap());
            let rounded: Vec<f32> = x.iter().map(|f| half::f16::from_f32(*f).to_f32()).collect();
            assert_eq!(rounded, y.to_vec());
        }
    }
}

#[test]
fn safetensors_reads_what_we_write() {
    let set = random_spheres(50, 4);
    let imp = bake_open(&set, &small(Dtype::F32), "compat.ndf");
    let bytes = std::fs::read(imp.path()).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort();
    assert_eq!(names, ["level0", "level1", "level2", "level3"]);
    for (l, w) in [8usize, 4, 2, 1].into_iter().enumerate() {
        let t = st.tensor(&format!("level{l}")).unwrap();
        assert_eq!(t.dtype(), safetensors::Dtype::F32);
        assert_eq!(t.shape(), [2, 2, w, w, 4, 4]);
        assert_eq!(t.data(), imp.level_bytes(l).unwrap());
    }
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let meta = meta.metadata().clone().unwrap();
    assert_eq!(meta.get(keys::STATE).map(String::as_str), Some("complete"));
}

/// Writes `bytes` to a scratch file and returns the error opening it gives.
/// `bytes` with the header text `from` replaced by `to` (of its length).
fn edited(bytes: &[u8], from: &str, to: &str) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let at = bytes
        .windows(from.len())
        .position(|w| w == from.as_bytes())
        .unwrap_or_else(|| panic!("{from} not in header"));
    let mut b = bytes.to_vec();
    b[at..at + to.len()].copy_from_slice(to.as_bytes());
    b
}

fn open_err(name: &str, bytes: &[u8]) -> (NdfError, String) {
    let p = scratch(name);
    std::fs::write(&p, bytes).unwrap();
    let e = Imposter::open(&p).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains(name), "error does not name the file: {msg}");
    (e, msg)
}

fn offset_of(e: &NdfError) -> Option<u64> {
    match e {
        NdfError::Format { offset, .. } => *offset,
        _ => None,
    }
}

#[test]
fn truncated_files_are_rejected_at_the_right_offset() {
    let imp = bake_open(&unit_sphere(), &small(Dtype::F32), "whole.ndf");
    let bytes = std::fs::read(imp.path()).unwrap();
    let data_start = imp.info().header_bytes as usize;
    let cuts = [
        0,
        5,
        8,
        8 + (data_start - 8) / 2,
        data_start,
        data_start + 1,
        bytes.len() - 1,
    ];
    for cut in cuts {
        let (e, msg) = open_err(&format!("cut-{cut}.ndf"), &bytes[..cut]);
        let off = offset_of(&e).unwrap_or_else(|| panic!("no offset: {msg}"));
        if cut < data_start {
            // The header length itself, or the header running past the end.
            assert_eq!(off, 0, "{msg}");
        } else {
            // Data cut short: reported where the file ends.
            assert_eq!(off, cut as u64, "{msg}");
            assert!(msg.contains("truncated"), "{msg}");
        }
    }
    // Bytes past the last tensor are refused too.
    let mut long = bytes.clone();
    long.extend_from_slice(&[0; 4]);
    let (e, msg) = open_err("long.ndf", &long);
    assert_eq!(offset_of(&e), Some(bytes.len() as u64), "{msg}");
}

#[test]
fn corrupt_headers_give_clear_errors() {
    let imp = bake_open(&unit_sphere(), &small(Dtype::F32), "intact.ndf");
    let bytes = std::fs::read(imp.path()).unwrap();
    let edit = |from: &str, to: &str| edited(&bytes, from, to);
    let mut huge = bytes.clone();
    huge[..8].copy_from_slice(&u64::MAX.to_le_bytes());
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("huge-header.ndf", huge, "exceeds the limit"),
        (
            "not-json.ndf",
            edit("{\"__metadata__\"", "[\"__metadata__\""),
            "not valid JSON",
        ),
        (
            "dtype.ndf",
            edit("\"dtype\":\"F32\",\"shape\"", "\"dtype\":\"I32\",\"shape\""),
            "dtype",
        ),
        (
            "shape.ndf",
            edit("\"shape\":[2,2,8", "\"shape\":[2,2,9"),
            "shape",
        ),
        (
            "offsets.ndf",
            edit("\"data_offsets\":[0,", "\"data_offsets\":[1,"),
            "data_offsets",
        ),
        ("res.ndf", edit("\"res\":\"8\"", "\"res\":\"9\""), "shape"),
        (
            "format.ndf",
            edit("ndfi-imposter", "ndfi-imposteR"),
            "not an ndfi imposter",
        ),
        (
            "mapping.ndf",
            edit("\"mapping\":\"equal-area\"", "\"mapping\":\"equal-aaea\""),
            "unknown normal mapping",
        ),
    ];
    for (name, b, needle) in cases {
        let (e, msg) = open_err(name, &b);
        assert!(msg.contains(needle), "{name}: {msg}");
        assert!(offset_of(&e).is_some(), "{name}: {msg}");
    }
}

#[test]
fn an_unfinished_bake_leaves_only_a_partial_file_that_is_refused() {
    let out = scratch("interrupted.ndf");
    let partial = partial_path(&out);
    let _ = std::fs::remove_file(&partial);
    // What a crash (SIGKILL, power loss) after the first view would leave:
    // the partial file as it is on disk at that moment.
    let snapshot = scratch("crashed.partial.ndf");
    let set = unit_sphere();
    let p = small(Dtype::F32);
    // A bake that fails after its first view (the panic stands in for any
    // error or crash inside the process).
    let failed = std::panic::catch_unwind(|| {
        bake(&set, &p, &out, &|done, _| {
            if done == 1 {
                std::fs::copy(partial_path(&out), &snapshot).unwrap();
                panic!("simulated failure");
            }
        })
    });
    assert!(failed.is_err());
    assert!(
        !out.exists(),
        "the final name must appear only when complete"
    );
    assert!(
        !partial.exists(),
        "a failure inside the process removes the partial file"
    );
    let e = Imposter::open(&snapshot).unwrap_err();
    assert!(
        matches!(&e, NdfError::Incomplete { state, .. } if state == "partial"),
        "{e}"
    );
    assert!(e.to_string().contains("crashed.partial.ndf"), "{e}");
    // It is still a well-formed safetensors file, as numpy would see it.
    let bytes = std::fs::read(&snapshot).unwrap();
    assert!(safetensors::SafeTensors::deserialize(&bytes).is_ok());
}

/// The `tint` key reads back as the f32 bits the bake wrote, and a tint that
/// is no three finite numbers, or one beside colour sums, is refused at the
/// header's offset.
#[test]
fn tints_read_back_exactly_and_bad_ones_are_refused() {
    let tint = [0.1f32 + f32::EPSILON, 0.7, 0.3 + f32::EPSILON];
    let params = BakeParams {
        tint,
        ..small(Dtype::F32)
    };
    let imp = bake_open(&unit_sphere(), &params, "tinted.ndf");
    assert_eq!(
        imp.info().params.tint.map(f32::to_bits),
        tint.map(f32::to_bits)
    );
    let bytes = std::fs::read(imp.path()).unwrap();
    let edit = |from: &str, to: &str| edited(&bytes, from, to);
    let written = format!("\"tint\":\"{} {} {}\"", tint[0], tint[1], tint[2]);
    let junk = written.replacen("0.7", "x.7", 1);
    let two = written.replacen(" 0.7", ",0.7", 1);
    let nan = written.replacen("0.7", "NaN", 1);
    for (name, b) in [
        ("tint-junk.ndf", edit(&written, &junk)),
        ("tint-two.ndf", edit(&written, &two)),
        ("tint-nan.ndf", edit(&written, &nan)),
    ] {
        let (e, msg) = open_err(name, &b);
        assert!(msg.contains("not three finite numbers"), "{name}: {msg}");
        assert!(offset_of(&e).is_some(), "{name}: {msg}");
    }
    // A tint beside colour sums: the source key of a coloured file, renamed.
    let colored = BakeParams {
        color: true,
        source: "abcdefghi".into(),
        ..small(Dtype::F32)
    };
    let set = unit_sphere();
    let albedo_set = {
        let mut s = set.clone();
        s.color = Some(vec![[0.5, 0.2, 0.1, 1.0]; s.len()]);
        s
    };
    let imp = bake_open(&albedo_set, &colored, "colored-source.ndf");
    let bytes = std::fs::read(imp.path()).unwrap();
    let b = edited(
        &bytes,
        "\"source\":\"abcdefghi\"",
        "\"tint\":\"0.5 0.5 0.5\"",
    );
    let (e, msg) = open_err("tint-and-color.ndf", &b);
    assert!(
        msg.contains("a coloured file holds its colours per bin"),
        "{msg}"
    );
    assert!(offset_of(&e).is_some(), "{msg}");
}
