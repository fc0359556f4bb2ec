//! MMPLD reader and writer: the public MegaMol samples, hand-built files for
//! every vertex × colour type and version, writer round trips, and hostile input.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;

use ndfi_math::SplitMix64;
use ndfi_particles::mmpld::{self, MmpldVersion, WriteOptions};
use ndfi_particles::{Limits, Location, ParticleError, ParticleSet, ReadOptions};

// ---------------------------------------------------------------------------
// Largest single allocation made by the current thread, so a test can prove a
// hostile header was rejected before anything was sized from it.

struct PeakAlloc;

thread_local! {
    static PEAK: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: every call is forwarded unchanged to `System`, which upholds the
// `GlobalAlloc` contract; the peak bookkeeping allocates nothing.
unsafe impl GlobalAlloc for PeakAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(layout.size())));
        // SAFETY: the caller's contract for `alloc`, passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` through this allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(layout.size())));
        // SAFETY: the caller's contract for `alloc_zeroed`, passed on.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = PEAK.try_with(|p| p.set(p.get().max(new_size)));
        // SAFETY: `ptr` came from `System` through this allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: PeakAlloc = PeakAlloc;

// ---------------------------------------------------------------------------

const PUBLIC: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../../shared/data/mmpld-public/"
);

fn sample(name: &str) -> Vec<u8> {
    std::fs::read(format!("{PUBLIC}{name}")).unwrap_or_else(|e| panic!("{PUBLIC}{name}: {e}"))
}

fn opts(frame: usize) -> ReadOptions {
    ReadOptions {
        frame,
        ..Default::default()
    }
}

fn parse(bytes: &[u8], frame: usize) -> Result<ParticleSet, ParticleError> {
    mmpld::parse(Path::new("t.mmpld"), bytes, &opts(frame))
}

fn note<'a>(s: &'a ParticleSet, key: &str) -> Option<&'a str> {
    s.source
        .notes
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

fn offset_of(e: &ParticleError) -> u64 {
    match e.location() {
        Some(Location::Offset(o)) => o,
        other => panic!("expected a byte offset, got {other:?} in {e}"),
    }
}

// ---------------------------------------------------------------------------
// Hand-built files come from the shared builder (written from the format
// description, not the reader).

mod common;

use common::mmpld_bytes::{file_bytes, frame_bytes, one_frame, ListSpec};

// Known values for particle k of the all-types test.
fn position(k: usize) -> [f32; 3] {
    let k = k as f32 + 1.0;
    [k, -2.0 * k, 1000.0 * k]
}
fn radius(k: usize) -> f32 {
    0.25 * (k as f32 + 1.0)
}

fn vertex_bytes(vertex: u8, k: usize) -> Vec<u8> {
    let p = position(k);
    let mut b = Vec::new();
    match vertex {
        1 | 2 => p.iter().for_each(|v| b.extend(v.to_le_bytes())),
        3 => p.iter().for_each(|v| b.extend((*v as i16).to_le_bytes())),
        4 => p.iter().for_each(|v| b.extend((*v as f64).to_le_bytes())),
        _ => {}
    }
    if vertex == 2 {
        b.extend(radius(k).to_le_bytes());
    }
    b
}

/// Colour bytes for particle k and the RGBA or intensity the reader must give.
fn colour_bytes(colour: u8, k: usize) -> (Vec<u8>, Option<[f32; 4]>, Option<f32>) {
    let k8 = k as u8;
    let kf = k as f32;
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    match colour {
        1 => (
            vec![10 + k8, 20, 255],
            Some([(10 + k8) as f32 / 255.0, 20.0 / 255.0, 1.0, 1.0]),
            None,
        ),
        2 => (
            vec![10 + k8, 20, 255, 0],
            Some([(10 + k8) as f32 / 255.0, 20.0 / 255.0, 1.0, 0.0]),
            None,
        ),
        3 => (f32s(&[0.5 + kf]), None, Some(0.5 + kf)),
        4 => (
            f32s(&[0.125, 0.25 + kf, 0.5]),
            Some([0.125, 0.25 + kf, 0.5, 1.0]),
            None,
        ),
        5 => (
            f32s(&[0.125, 0.25 + kf, 0.5, 0.75]),
            Some([0.125, 0.25 + kf, 0.5, 0.75]),
            None,
        ),
        6 => {
            let u = [1000 + k as u16, 0, 65535, 32768];
            (
                u.iter().flat_map(|v| v.to_le_bytes()).collect(),
                Some(u.map(|v| v as f32 / 65535.0)),
                None,
            )
        }
        7 => (
            (0.25f64 + k as f64).to_le_bytes().to_vec(),
            None,
            Some(0.25 + kf),
        ),
        _ => (Vec::new(), None, None),
    }
}

const VERTEX_NAMES: [&str; 5] = ["NONE", "FLOAT_XYZ", "FLOAT_XYZR", "SHORT_XYZ", "DOUBLE_XYZ"];
const COLOUR_NAMES: [&str; 8] = [
    "NONE",
    "UINT8_RGB",
    "UINT8_RGBA",
    "FLOAT_I",
    "FLOAT_RGB",
    "FLOAT_RGBA",
    "USHORT_RGBA",
    "DOUBLE_I",
];

fn all_types_list(vertex: u8, colour: u8) -> ListSpec {
    let mut data = Vec::new();
    if vertex != 0 {
        for k in 0..2 {
            data.extend(vertex_bytes(vertex, k));
            data.extend(colour_bytes(colour, k).0);
        }
    }
    ListSpec::new(vertex, colour, 2, data)
}

// ---------------------------------------------------------------------------
// Public samples.

#[test]
fn testspheres_old_frames_0_and_99() {
    let bytes = sample("testspheres_old.mmpld");
    for frame in [0, 99] {
        let s = parse(&bytes, frame).unwrap();
        assert_eq!(s.len(), 15);
        assert_eq!(s.lists.len(), 1);
        assert_eq!(s.lists[0].range, 0..15);
        assert_eq!(s.lists[0].description, "FLOAT_XYZR / FLOAT_RGBA");
        assert_eq!(s.lists[0].stated_bbox, None);
        assert_eq!(s.lists[0].color, None);
        assert_eq!(s.radius.as_ref().map(Vec::len), Some(15));
        assert_eq!(s.color.as_ref().map(Vec::len), Some(15));
        assert_eq!(s.intensity, None);
        assert_eq!(s.source.format, "MMPLD");
        assert_eq!(s.source.version.as_deref(), Some("1.0 (100)"));
        assert_eq!(s.source.frames, 100);
        assert_eq!(s.source.frame, frame);
        assert_eq!(
            s.source.stated_bbox,
            Some([-1.0, -1.0, -1.0, 1.0, 1.0, 1.0])
        );
        assert_eq!(note(&s, "timestamps"), Some("absent (MMPLD 1.0 has none)"));
        s.validate(Path::new("t")).unwrap();
    }
    // Frame 0's first particle, decoded by hand from the file's bytes at 882
    // (frame at 868: list count, types, u64 count, then data).
    let s = parse(&bytes, 0).unwrap();
    let word = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    assert_eq!(s.position(0), [word(882), word(886), word(890)]);
    assert_eq!(s.radius_of(0), word(894));
    assert_eq!(s.color_of(0), [word(898), word(902), word(906), word(910)]);
    // Frames differ (the spheres move).
    assert_ne!(parse(&bytes, 99).unwrap().x, s.x);
}

#[test]
fn frame_out_of_range_says_how_many_frames_exist() {
    let bytes = sample("testspheres_old.mmpld");
    let e = parse(&bytes, 100).unwrap_err();
    assert!(e.to_string().contains("100 frames"), "{e}");
    assert_eq!(offset_of(&e), 8);
}

#[test]
fn part_rnk_is_a_103_file_without_timestamps() {
    let bytes = sample("part_rnk000000.mmpld");
    let s = parse(&bytes, 0).unwrap();
    assert_eq!(s.len(), 5344);
    assert_eq!(s.lists.len(), 1);
    let l = &s.lists[0];
    assert_eq!(l.description, "FLOAT_XYZ / NONE");
    assert_eq!(l.radius, 1.0);
    assert_eq!(l.color, Some([204.0 / 255.0; 4]));
    assert_eq!(l.stated_bbox, Some([0.0; 6]));
    assert_eq!(s.radius, None);
    assert_eq!(s.color, None);
    assert_eq!(s.source.version.as_deref(), Some("1.3 (103)"));
    assert_eq!(s.source.frames, 1);
    assert_eq!(
        s.source.stated_bbox,
        Some([0.0, 0.0, 0.0, 30.0, 60.0, 30.0])
    );
    assert_eq!(note(&s, "timestamps"), Some("absent (pre-2019 1.3 layout)"));
    assert!(note(&s, "1.3 layout")
        .unwrap()
        .starts_with("without timestamp"));
    assert_eq!(note(&s, "timestamp"), None);
    s.validate(Path::new("t")).unwrap();
    // First particle: data starts after the 24-byte list box at 98.
    let word = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
    assert_eq!(s.position(0), [word(122), word(126), word(130)]);
}

// ---------------------------------------------------------------------------
// Hand-built files.

#[test]
fn every_vertex_and_colour_type_in_every_version() {
    for version in 100..=103u16 {
        for vertex in 0..5u8 {
            for colour in 0..8u8 {
                let what = format!("version {version}, vertex {vertex}, colour {colour}");
                let bytes = one_frame(version, &[all_types_list(vertex, colour)]);
                let s = parse(&bytes, 0).unwrap_or_else(|e| panic!("{what}: {e}"));
                let l = &s.lists[0];
                // MegaMol drops the colour of a list without vertices.
                let shown_colour = if vertex == 0 { 0 } else { colour };
                assert_eq!(
                    l.description,
                    format!(
                        "{} / {}",
                        VERTEX_NAMES[vertex as usize], COLOUR_NAMES[shown_colour as usize]
                    ),
                    "{what}"
                );
                assert_eq!(
                    l.stated_bbox,
                    (version >= 103).then_some([-9.0, -8.0, -7.0, 7.0, 8.0, 9.0]),
                    "{what}"
                );
                if vertex == 0 {
                    assert_eq!(s.len(), 0, "{what}");
                    assert!(note(&s, "list 0").unwrap().contains("2 particles stated"));
                    continue;
                }
                assert_eq!(s.len(), 2, "{what}");
                for k in 0..2 {
                    assert_eq!(s.position(k), position(k), "{what}");
                }
                match vertex {
                    2 => {
                        assert_eq!(s.radius, Some(vec![radius(0), radius(1)]), "{what}");
                        assert_eq!(l.radius, 0.05, "{what}: MegaMol's default");
                    }
                    _ => {
                        assert_eq!(s.radius, None, "{what}");
                        assert_eq!(l.radius, 0.75, "{what}");
                    }
                }
                let (_, rgba0, i0) = colour_bytes(colour, 0);
                let (_, rgba1, i1) = colour_bytes(colour, 1);
                assert_eq!(s.color, rgba0.map(|c0| vec![c0, rgba1.unwrap()]), "{what}");
                assert_eq!(s.intensity, i0.map(|i0| vec![i0, i1.unwrap()]), "{what}");
                if colour == 0 {
                    assert_eq!(
                        l.color,
                        Some([51.0 / 255.0, 102.0 / 255.0, 153.0 / 255.0, 204.0 / 255.0])
                    );
                } else {
                    assert_eq!(l.color, None, "{what}");
                }
                if colour == 3 || colour == 7 {
                    assert_eq!(
                        note(&s, "list 0 intensity range"),
                        Some("-1 .. 2"),
                        "{what}"
                    );
                }
                if version == 101 {
                    assert_eq!(
                        note(&s, "list 0 cluster info"),
                        Some("3 clusters, 5 bytes"),
                        "{what}"
                    );
                }
                assert_eq!(
                    note(&s, "timestamp"),
                    (version >= 102).then_some("4.5"),
                    "{what}"
                );
                s.validate(Path::new("t")).unwrap();
            }
        }
    }
}

#[test]
fn short_xyz_is_signed_and_unscaled() {
    let mut data = Vec::new();
    for v in [-32768i16, 32767, -1] {
        data.extend(v.to_le_bytes());
    }
    let s = parse(&one_frame(100, &[ListSpec::new(3, 0, 1, data)]), 0).unwrap();
    assert_eq!(s.position(0), [-32768.0, 32767.0, -1.0]);
}

#[test]
fn mixed_lists_materialise_radius_and_colour() {
    let xyzr = all_types_list(2, 5);
    let mut plain = all_types_list(1, 0);
    plain.radius = 3.0;
    let s = parse(&one_frame(102, &[plain, xyzr]), 0).unwrap();
    assert_eq!(s.len(), 4);
    assert_eq!(s.lists.len(), 2);
    assert_eq!(s.lists[1].range, 2..4);
    assert_eq!(s.radius, Some(vec![3.0, 3.0, radius(0), radius(1)]));
    let gc = [51.0 / 255.0, 102.0 / 255.0, 153.0 / 255.0, 204.0 / 255.0];
    assert_eq!(s.color.as_ref().unwrap()[..2], [gc, gc]);
    assert_eq!(s.color.as_ref().unwrap()[2], colour_bytes(5, 0).1.unwrap());
}

#[test]
fn multi_frame_file_reads_each_frame_through_the_seek_table() {
    let frames: Vec<Vec<u8>> = (0..3)
        .map(|f| {
            let mut l = all_types_list(1, 0);
            l.radius = f as f32 + 1.0;
            frame_bytes(102, Some(f as f32 * 10.0), &[l.clone(), l])
        })
        .collect();
    let bytes = file_bytes(102, &frames);
    for f in 0..3 {
        let s = parse(&bytes, f).unwrap();
        assert_eq!(s.source.frames, 3);
        assert_eq!(s.source.frame, f);
        assert_eq!(s.len(), 4);
        assert_eq!(s.lists[1].radius, f as f32 + 1.0);
        assert_eq!(
            note(&s, "timestamp"),
            Some(format!("{}", f as f32 * 10.0).as_str())
        );
    }
    assert!(parse(&bytes, 3)
        .unwrap_err()
        .to_string()
        .contains("3 frames"));
}

#[test]
fn version_103_layout_is_detected_per_frame() {
    let lists = [all_types_list(1, 2), all_types_list(4, 7)];
    let with = file_bytes(103, &[frame_bytes(103, Some(7.25), &lists)]);
    let without = file_bytes(103, &[frame_bytes(103, None, &lists)]);
    let a = parse(&with, 0).unwrap();
    let b = parse(&without, 0).unwrap();
    assert_eq!(note(&a, "timestamp"), Some("7.25"));
    assert!(note(&a, "1.3 layout")
        .unwrap()
        .starts_with("with timestamp"));
    assert_eq!(note(&b, "timestamps"), Some("absent (pre-2019 1.3 layout)"));
    assert_eq!(
        (a.x.clone(), a.color.clone()),
        (b.x.clone(), b.color.clone())
    );
    // A frame that fits neither reading names its offset.
    let mut padded = frame_bytes(103, None, &lists);
    padded.extend([0u8; 3]);
    let e = parse(&file_bytes(103, &[padded]), 0).unwrap_err();
    assert_eq!(offset_of(&e), 76);
    assert!(e.to_string().contains("neither with a timestamp"), "{e}");
}

#[test]
fn version_0_is_an_unfinished_write_and_unknown_versions_fail() {
    let mut bytes = one_frame(100, &[all_types_list(1, 0)]);
    bytes[6..8].copy_from_slice(&0u16.to_le_bytes());
    let e = parse(&bytes, 0).unwrap_err();
    assert_eq!(offset_of(&e), 6);
    assert!(e.to_string().contains("never finished"), "{e}");
    bytes[6..8].copy_from_slice(&104u16.to_le_bytes());
    let e = parse(&bytes, 0).unwrap_err();
    assert!(e.to_string().contains("unknown MMPLD version 104"), "{e}");
    bytes[0] = b'm';
    assert_eq!(offset_of(&parse(&bytes, 0).unwrap_err()), 0);
}

#[test]
fn bad_seek_tables_are_rejected_at_their_entry() {
    let frames = vec![frame_bytes(100, None, &[all_types_list(1, 0)]); 2];
    let good = file_bytes(100, &frames);
    parse(&good, 1).unwrap();
    let set_entry = |i: usize, v: u64| {
        let mut b = good.clone();
        b[60 + 8 * i..68 + 8 * i].copy_from_slice(&v.to_le_bytes());
        b
    };
    // Past the end, inside the header, decreasing.
    let e = parse(&set_entry(2, good.len() as u64 + 1), 0).unwrap_err();
    assert_eq!(offset_of(&e), 76);
    let e = parse(&set_entry(0, 10), 0).unwrap_err();
    assert_eq!(offset_of(&e), 60);
    let e = parse(&set_entry(1, 83), 0).unwrap_err();
    assert_eq!(offset_of(&e), 68);
    // A huge frame count: the table cannot be in the file.
    let mut b = good.clone();
    b[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
    assert_eq!(offset_of(&parse(&b, 0).unwrap_err()), 60);
}

#[test]
fn nan_coordinate_and_bad_radii_name_their_byte_offset() {
    // Version 100, one FLOAT_XYZ/NONE list: the list starts at 80 (60 header +
    // 16 seek table + 4 list count); data starts at 80 + 2 + 4 + 4 + 8 = 98.
    let mut l = all_types_list(1, 0);
    l.data[12 + 4..12 + 8].copy_from_slice(&f32::NAN.to_le_bytes()); // particle 1, y
    let e = parse(&one_frame(100, &[l]), 0).unwrap_err();
    assert_eq!(offset_of(&e), 98 + 12 + 4, "{e}");
    assert!(e.to_string().contains("particle 1"), "{e}");

    let mut l = all_types_list(4, 0); // DOUBLE_XYZ: inf in z of particle 0
    l.data[16..24].copy_from_slice(&f64::INFINITY.to_le_bytes());
    assert_eq!(
        offset_of(&parse(&one_frame(100, &[l]), 0).unwrap_err()),
        98 + 16
    );

    let mut l = all_types_list(1, 0); // zero global radius at 82
    l.radius = 0.0;
    let e = parse(&one_frame(100, &[l]), 0).unwrap_err();
    assert_eq!(offset_of(&e), 82, "{e}");

    // FLOAT_XYZR/NONE: data at 80 + 2 + 4 + 8 = 94; radius of particle 1 at +16+12.
    for bad in [0.0f32, -1.0, f32::NAN] {
        let mut l = all_types_list(2, 0);
        l.data[16 + 12..16 + 16].copy_from_slice(&bad.to_le_bytes());
        let e = parse(&one_frame(100, &[l]), 0).unwrap_err();
        assert_eq!(offset_of(&e), 94 + 16 + 12, "{e}");
    }
}

#[test]
fn hostile_counts_fail_before_allocating() {
    for count in [u64::MAX, u64::MAX - 3, u64::MAX / 12, 1 << 40, 3] {
        let l = ListSpec::new(1, 0, count, vec![0u8; 24]);
        let bytes = one_frame(100, &[l]);
        PEAK.with(|p| p.set(0));
        let e = parse(&bytes, 0).unwrap_err();
        let peak = PEAK.with(|p| p.get());
        assert_eq!(offset_of(&e), 90, "{e}");
        assert!(peak < 4096, "count {count}: allocated {peak} bytes");
    }
    // A huge list count with no lists behind it.
    let mut bytes = one_frame(100, &[]);
    bytes[76..80].copy_from_slice(&u32::MAX.to_le_bytes());
    PEAK.with(|p| p.set(0));
    assert_eq!(offset_of(&parse(&bytes, 0).unwrap_err()), 80);
    assert!(PEAK.with(|p| p.get()) < 4096);
}

#[test]
fn limits_are_checked_against_the_stated_count() {
    let bytes = sample("part_rnk000000.mmpld");
    let o = ReadOptions {
        limits: Limits {
            max_particles: 5343,
            ..Limits::default()
        },
        ..Default::default()
    };
    let e = mmpld::parse(Path::new("p"), &bytes, &o).unwrap_err();
    assert_eq!(offset_of(&e), 90);
    assert!(e.to_string().contains("exceed the limit"), "{e}");
    let o = ReadOptions {
        limits: Limits {
            max_particles: 5344,
            max_alloc_bytes: 5344 * 12,
        },
        ..Default::default()
    };
    assert_eq!(
        mmpld::parse(Path::new("p"), &bytes, &o).unwrap().len(),
        5344
    );
}

// ---------------------------------------------------------------------------
// Robustness on the public samples.

/// Parse must return Ok (and then a valid set) or a format error inside the file.
fn check_clean(bytes: &[u8], frame: usize) {
    match parse(bytes, frame) {
        Ok(s) => s.validate(Path::new("t")).unwrap(),
        Err(e @ ParticleError::Format { .. }) => {
            assert!(offset_of(&e) <= bytes.len() as u64, "{e}")
        }
        Err(e) => panic!("unexpected error kind: {e}"),
    }
}

fn seek_entry(bytes: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(bytes[60 + 8 * i..68 + 8 * i].try_into().unwrap())
}

#[test]
fn truncation_at_every_byte_is_a_clean_error() {
    for name in ["testspheres_old.mmpld", "part_rnk000000.mmpld"] {
        let bytes = sample(name);
        let frames = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize;
        let table_end = 60 + 8 * (frames + 1);
        let mut cut_bytes = Vec::with_capacity(bytes.len());
        for cut in 0..bytes.len() {
            // As is: the seek table points past the end.
            assert!(parse(&bytes[..cut], 0).is_err(), "{name} cut at {cut}");
            if cut < table_end {
                continue;
            }
            // With the seek table clamped to the cut, so the frame parser
            // meets the short frame itself.
            cut_bytes.clear();
            cut_bytes.extend_from_slice(&bytes[..cut]);
            let mut short_frame = 0;
            for i in 0..=frames {
                if seek_entry(&bytes, i) > cut as u64 {
                    cut_bytes[60 + 8 * i..68 + 8 * i].copy_from_slice(&(cut as u64).to_le_bytes());
                } else if i < frames {
                    short_frame = i;
                }
            }
            check_clean(&cut_bytes, short_frame);
            if (cut as u64) < seek_entry(&bytes, short_frame + 1) {
                assert!(
                    parse(&cut_bytes, short_frame).is_err(),
                    "{name} cut at {cut}"
                );
            }
        }
    }
}

#[test]
fn random_byte_flips_never_panic() {
    let mut rng = SplitMix64::new(0x004d_4d50_4c44);
    for name in ["testspheres_old.mmpld", "part_rnk000000.mmpld"] {
        let bytes = sample(name);
        let frames = u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as u64;
        let mut flipped = bytes.clone();
        for case in 0..2000 {
            flipped.copy_from_slice(&bytes);
            // Half the cases hit the header, seek table and first list header.
            let span = if case % 2 == 0 {
                200
            } else {
                bytes.len() as u64
            };
            for _ in 0..1 + rng.next_u64() % 3 {
                let at = (rng.next_u64() % span) as usize;
                flipped[at] ^= 1 << (rng.next_u64() % 8);
            }
            check_clean(&flipped, (rng.next_u64() % frames) as usize);
        }
    }
}

// ---------------------------------------------------------------------------
// Writer.

fn write_vec(set: &ParticleSet, version: MmpldVersion) -> Vec<u8> {
    let mut out = Vec::new();
    let o = WriteOptions {
        version,
        timestamp: 2.5,
    };
    mmpld::write_to(&mut out, set, &o).unwrap();
    out
}

fn rich_set() -> ParticleSet {
    let mut rng = SplitMix64::new(7);
    let mut set = ParticleSet::new();
    for (n, r) in [(5usize, 0.5f32), (0, 1.0), (3, 2.0)] {
        let pos: Vec<[f32; 3]> = (0..n)
            .map(|_| [0; 3].map(|_| rng.next_f32() * 200.0 - 100.0))
            .collect();
        let mut part = ParticleSet::from_positions(&pos, r);
        part.radius = Some((0..n).map(|_| rng.next_f32() + 0.01).collect());
        part.color = Some((0..n).map(|_| [0; 4].map(|_| rng.next_f32())).collect());
        if set.lists.is_empty() {
            set = part;
        } else {
            set.append(part);
        }
    }
    set
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn writer_round_trip_is_bit_exact_in_1_0_and_1_3() {
    let set = rich_set();
    for version in [MmpldVersion::V1_0, MmpldVersion::V1_3] {
        let back = parse(&write_vec(&set, version), 0).unwrap();
        assert_eq!(bits(&back.x), bits(&set.x));
        assert_eq!(bits(&back.y), bits(&set.y));
        assert_eq!(bits(&back.z), bits(&set.z));
        assert_eq!(
            bits(back.radius.as_ref().unwrap()),
            bits(set.radius.as_ref().unwrap())
        );
        assert_eq!(back.color, set.color);
        let ranges: Vec<_> = back.lists.iter().map(|l| l.range.clone()).collect();
        assert_eq!(ranges, vec![0..5, 5..5, 5..8]);
        assert!(back
            .lists
            .iter()
            .all(|l| l.description == "FLOAT_XYZR / FLOAT_RGBA"));
        let (lo, hi) = set.bounding_box();
        let b = back.source.stated_bbox.unwrap();
        assert!(b[0] as f64 <= lo.x && b[1] as f64 <= lo.y && b[2] as f64 <= lo.z);
        assert!(b[3] as f64 >= hi.x && b[4] as f64 >= hi.y && b[5] as f64 >= hi.z);
        assert!((b[0] as f64 - lo.x).abs() < 1e-4 && (b[5] as f64 - hi.z).abs() < 1e-4);
        if version == MmpldVersion::V1_3 {
            assert_eq!(back.source.version.as_deref(), Some("1.3 (103)"));
            assert_eq!(note(&back, "timestamp"), Some("2.5"));
            assert_eq!(back.lists[1].stated_bbox, Some([0.0; 6]));
            let lb = back.lists[2].stated_bbox.unwrap();
            for i in 5..8 {
                let (p, r) = (set.position(i), set.radius_of(i));
                for a in 0..3 {
                    assert!(lb[a] <= p[a] - r && lb[a + 3] >= p[a] + r);
                }
            }
        } else {
            assert_eq!(back.source.version.as_deref(), Some("1.0 (100)"));
            assert_eq!(back.lists[0].stated_bbox, None);
        }
    }
}

#[test]
fn writer_keeps_global_radius_colour_and_intensity() {
    let mut a = ParticleSet::from_positions(&[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], 0.25);
    a.lists[0].color = Some([51.0 / 255.0, 1.0, 0.0, 204.0 / 255.0]);
    let b = ParticleSet::from_positions(&[[-1.0, 0.5, 9.0]], 3.0);
    a.append(b);
    for version in [MmpldVersion::V1_0, MmpldVersion::V1_3] {
        let back = parse(&write_vec(&a, version), 0).unwrap();
        assert_eq!((&back.x, &back.y, &back.z), (&a.x, &a.y, &a.z));
        assert_eq!(back.radius, None);
        assert_eq!(back.lists.len(), 2);
        assert_eq!(back.lists[0].description, "FLOAT_XYZ / NONE");
        assert_eq!((back.lists[0].radius, back.lists[1].radius), (0.25, 3.0));
        assert_eq!(back.lists[0].color, a.lists[0].color);
        assert_eq!(back.lists[1].color, Some([1.0; 4]));
    }
    let mut i = a.clone();
    i.intensity = Some(vec![0.5, -2.0, 7.0]);
    let back = parse(&write_vec(&i, MmpldVersion::V1_3), 0).unwrap();
    assert_eq!(back.intensity, i.intensity);
    assert_eq!(back.lists[0].description, "FLOAT_XYZ / FLOAT_I");
    assert_eq!(note(&back, "list 0 intensity range"), Some("-2 .. 0.5"));
}

#[test]
fn writer_rejects_lists_that_do_not_tile_the_set() {
    let mut s = ParticleSet::from_positions(&[[0.0; 3]; 3], 1.0);
    s.lists[0].range = 0..2;
    let e = mmpld::write_to(&mut Vec::new(), &s, &WriteOptions::default()).unwrap_err();
    assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput);
}

#[test]
fn write_renames_a_complete_file_into_place() {
    let dir = std::env::temp_dir().join(format!("ndfi-mmpld-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("out.mmpld");
    let src = parse(&sample("testspheres_old.mmpld"), 42).unwrap();
    mmpld::write(&path, &src, &WriteOptions::default()).unwrap();
    assert!(!dir.join("out.mmpld.tmp").exists());
    let bytes = std::fs::read(&path).unwrap();
    let back = parse(&bytes, 0).unwrap();
    assert_eq!(bits(&back.x), bits(&src.x));
    assert_eq!(back.color, src.color);
    assert_eq!(back.source.frames, 1);
    std::fs::remove_dir_all(&dir).unwrap();
}
