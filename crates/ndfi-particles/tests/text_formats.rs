//! LAMMPS dump and (extended) XYZ readers: every column convention against
//! hand-computed values, frame selection, gzip and radius rules through
//! `read_path`, every bad-input case at its exact line, and a no-panic loop
//! over truncated and corrupted fixtures.

use std::io::Write;
use std::path::{Path, PathBuf};

use ndfi_particles::{
    lammps, read_path, xyz, Limits, Location, ParticleError, ParticleSet, RadiusRule, ReadOptions,
    DEFAULT_RADIUS,
};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/text")
        .join(name)
}

fn read(name: &str, frame: usize) -> ParticleSet {
    let opts = ReadOptions {
        frame,
        ..Default::default()
    };
    read_path(&fixture(name), &opts).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn positions(s: &ParticleSet) -> Vec<[f32; 3]> {
    (0..s.len()).map(|i| s.position(i)).collect()
}

fn note<'a>(s: &'a ParticleSet, key: &str) -> &'a str {
    s.source
        .notes
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
        .unwrap_or_else(|| panic!("no note `{key}` in {:?}", s.source.notes))
}

#[test]
fn lammps_scaled_orthogonal_maps_through_the_box() {
    let s = read("atom_scaled.dump", 0);
    assert_eq!(s.source.format, "LAMMPS dump");
    assert_eq!(positions(&s), [[1.0, 0.0, 2.0], [0.0, -5.0, 0.0]]);
    assert_eq!(s.kind.as_deref(), Some(&[1, 2][..]));
    assert_eq!(s.source.stated_bbox, Some([0.0, -5.0, 0.0, 10.0, 5.0, 2.0]));
    assert_eq!((s.source.frames, s.source.frame), (1, 0));
    // No radius column: one list radius, and a note telling the user what to do.
    assert!(s.radius.is_none());
    assert_eq!(s.radii().as_ref(), &[DEFAULT_RADIUS; 2]);
    assert_eq!(
        note(&s, "radius"),
        "no radius column: default 0.5, use --radius or --radius-by-type"
    );
}

#[test]
fn lammps_triclinic_scaled_matches_hand_computed_cell() {
    // Cell xlo=1 lx=10, ylo=-2 ly=8, zlo=3 lz=6, tilt xy=2 xz=-1 yz=0.5; the
    // file states the bounding box: xlo_bound = 1 + min(0,2,-1,1) = 0,
    // xhi_bound = 11 + max(0,2,-1,1) = 13, yhi_bound = 6 + 0.5.
    // x = xlo + xs·lx + ys·xy + zs·xz, y = ylo + ys·ly + zs·yz, z = zlo + zs·lz.
    let s = read("triclinic_radius.dump", 0);
    assert_eq!(
        positions(&s),
        [[6.0, 0.25, 6.0], [12.0, 6.5, 9.0], [1.0, -2.0, 3.0]]
    );
    assert_eq!(s.radius.as_deref(), Some(&[0.3, 0.4, 0.5][..]));
    assert_eq!(note(&s, "timestep"), "500");
    assert_eq!(note(&s, "boundary"), "pp pp ff");
    assert_eq!(s.source.stated_bbox, Some([0.0, -2.0, 3.0, 13.0, 6.5, 9.0]));
}

#[test]
fn lammps_general_triclinic_uses_edge_vectors() {
    // origin (1,0,-1), a=(2,0,0), b=(1,3,0), c=(0,1,4); s=(½,½,½).
    let s = read("general_triclinic.dump", 0);
    assert_eq!(positions(&s), [[2.5, 2.0, 1.0]]);
    assert_eq!(s.source.stated_bbox, Some([1.0, 0.0, -1.0, 4.0, 4.0, 3.0]));
}

#[test]
fn lammps_timesteps_select_sort_by_id_and_halve_diameters() {
    let name = "trajectory.lammpstrj";
    let s0 = read(name, 0);
    assert_eq!(s0.source.frames, 3);
    // Written as ids 2, 1: sorted by id on reading.
    assert_eq!(positions(&s0), [[1.0, 1.5, 2.0], [2.0, 2.5, 3.0]]);
    assert_eq!(s0.radius.as_deref(), Some(&[1.0, 0.5][..]));
    assert_eq!(s0.kind.as_deref(), Some(&[1, 2][..]));
    assert_eq!(note(&s0, "order"), "by id (sorted on reading)");
    assert_eq!(note(&s0, "value columns"), "vx ix iy iz (--color-by NAME)");
    let s1 = read(name, 1);
    assert_eq!(note(&s1, "timestep"), "100");
    assert_eq!(s1.source.frame, 1);
    assert_eq!(
        positions(&s1),
        [[1.1, 1.6, 2.1], [2.1, 2.6, 3.1], [3.0, 3.0, 3.0]]
    );
    assert_eq!(s1.radius.as_deref(), Some(&[1.0, 0.5, 0.3][..]));
    let s2 = read(name, 2);
    assert_eq!(note(&s2, "timestep"), "200");
    assert_eq!(positions(&s2), [[1.2, 1.7, 2.2]]);
    // CRLF line ends read the same.
    let crlf = std::fs::read_to_string(fixture(name))
        .unwrap()
        .replace('\n', "\r\n");
    let opts = ReadOptions {
        frame: 1,
        ..Default::default()
    };
    assert_eq!(
        lammps::parse(Path::new(name), crlf.as_bytes(), &opts).unwrap(),
        s1
    );
}

#[test]
fn lammps_unwrapped_keeps_file_order_without_ids() {
    let s = read("unwrapped.dump", 0);
    assert_eq!(
        positions(&s),
        [[-3.5, 12.25, 4.0], [0.5, 0.5, 0.5], [9.0, 10.0, -0.25]]
    );
    assert_eq!(s.kind.as_deref(), Some(&[1, 2, 1][..]));
    assert_eq!(note(&s, "order"), "file order (no id column)");
    assert_eq!(note(&s, "value columns"), "c_pe (--color-by NAME)");
}

#[test]
fn lammps_element_column_and_scaled_unwrapped() {
    // `xsu` may leave the box (an unwrapped image): 1.5 of lx=2 from xlo=-1 is 2.
    let text =
        "ITEM: TIMESTEP\n3\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS ff ff ff\n-1 1\n0 4\n0 1\n\
                ITEM: ATOMS element xsu ysu zsu\nCu 1.5 0.25 0\nAu 0.5 -0.5 1\n";
    let s = lammps::parse(
        Path::new("e.dump"),
        text.as_bytes(),
        &ReadOptions::default(),
    )
    .unwrap();
    assert_eq!(positions(&s), [[2.0, 1.0, 0.0], [0.0, -2.0, 1.0]]);
    assert_eq!(s.kind.as_deref(), Some(&[1, 2][..]));
    assert_eq!(note(&s, "types"), "1=Cu, 2=Au");
}

/// The elements of a set, atom by atom (its own where it has them).
fn own_elements(s: &ParticleSet) -> Vec<&str> {
    let e = s.elements.as_ref().expect("per-atom elements");
    (0..s.len()).map(|i| e.symbol(i)).collect()
}

#[test]
fn lammps_type_of_several_elements_keeps_each_atoms_own() {
    // MDAnalysisTests 2.11.0 data/lammps/nomass_elemx.lammpstrj (see the
    // fixtures' README): type 6 holds the dummy `X` and two `H`.
    let s = read("nomass_elemx.lammpstrj", 0);
    assert_eq!(s.len(), 5);
    assert_eq!(s.kind.as_deref(), Some(&[9, 6, 6, 6, 7][..]));
    assert_eq!(own_elements(&s), ["C", "X", "H", "H", "C"]);
    let vdw = |e: &str| ndfi_particles::elements::element(e).unwrap().vdw;
    assert!(ndfi_particles::elements::element("X").is_none());
    assert_eq!(
        s.radius.as_deref(),
        Some(&[vdw("C"), DEFAULT_RADIUS, vdw("H"), vdw("H"), vdw("C")][..])
    );
    let labels = s.kind_labels.as_ref().unwrap();
    assert_eq!((labels[5].as_str(), labels[6].as_str()), ("H/X", "C"));
    assert_eq!(note(&s, "types"), "6=H/X, 7=C, 9=C");
    assert_eq!(
        note(&s, "elements"),
        "type 6 holds H and X; each atom keeps its own element"
    );
    assert_eq!(
        note(&s, "unknown elements"),
        "X (radius 0.5, grey under --color-by element)"
    );
}

#[test]
fn own_elements_follow_the_id_sort_the_share_cut_and_append() {
    // Written in rank order (ids 3, 1, 2): the elements move with their atoms.
    let text = dump(
        "3",
        "id type element x y z",
        &["3 1 O 3 0 0", "1 1 H 1 0 0", "2 2 Na 2 0 0"],
    );
    let parse = |opts: &ReadOptions| lammps::parse(Path::new("m.dump"), text.as_bytes(), opts);
    let s = parse(&ReadOptions::default()).unwrap();
    assert_eq!(s.x, [1.0, 2.0, 3.0]);
    assert_eq!(own_elements(&s), ["H", "Na", "O"]);
    assert_eq!(s.kind_labels.as_ref().unwrap(), &["H/O", "Na"]);
    let vdw = |e: &str| ndfi_particles::elements::element(e).unwrap().vdw;
    assert_eq!(s.radii().as_ref(), &[vdw("H"), vdw("Na"), vdw("O")]);
    assert!(!s.source.notes.iter().any(|(k, _)| k == "unknown elements"));
    s.validate(Path::new("m.dump")).unwrap();
    // The last of two shares, as an MPI rank reads it.
    let mut share = s.clone();
    share.keep_range(1..3);
    assert_eq!(own_elements(&share), ["Na", "O"]);
    share.validate(Path::new("m.dump")).unwrap();
    // Appended to a set whose types name its elements, and the other way.
    let mut named = ParticleSet::from_positions(&[[0.0; 3]], 0.5);
    named.kind = Some(vec![1]);
    named.kind_labels = Some(vec!["Cl".into()]);
    let mut both = s.clone();
    both.append(named.clone());
    assert_eq!(own_elements(&both), ["H", "Na", "O", "Cl"]);
    both.validate(Path::new("m")).unwrap();
    named.append(s);
    assert_eq!(own_elements(&named), ["Cl", "H", "Na", "O"]);
    named.validate(Path::new("m")).unwrap();
}

#[test]
fn radius_by_type_through_read_path() {
    let opts = ReadOptions {
        radius: RadiusRule {
            by_type: vec![(ndfi_particles::TypeKey::Number(1), 1.43)],
            ..Default::default()
        },
        ..Default::default()
    };
    let s = read_path(&fixture("unwrapped.dump"), &opts).unwrap();
    assert_eq!(s.radii().as_ref(), &[1.43, 0.5, 1.43]);
    let s = read_path(&fixture("extended.xyz"), &opts).unwrap();
    assert_eq!(s.radii().as_ref(), &[1.43, 0.75, 1.43]);
}

fn unique_temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "ndfi-text-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

#[test]
fn gzipped_files_read_like_plain_ones() {
    for (name, gz_name) in [
        ("trajectory.lammpstrj", "traj.lammpstrj.gz"),
        ("extended.xyz", "ext.xyz.gz"),
    ] {
        let plain = std::fs::read(fixture(name)).unwrap();
        let path = unique_temp(gz_name);
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        enc.write_all(&plain).unwrap();
        std::fs::write(&path, enc.finish().unwrap()).unwrap();
        let opts = ReadOptions {
            frame: if name.ends_with("xyz") { 0 } else { 1 },
            ..Default::default()
        };
        let mut from_gz = read_path(&path, &opts).unwrap();
        let _ = std::fs::remove_file(&path);
        // The same set, and `ndfi info` says how it was stored.
        let note = from_gz.source.notes.remove(0);
        assert_eq!(note.0, "compression");
        assert!(note.1.starts_with("gzip ("), "{note:?}");
        assert_eq!(from_gz, read_path(&fixture(name), &opts).unwrap(), "{name}");
    }
}

#[test]
fn extended_xyz_properties_and_lattice() {
    let s = read("extended.xyz", 0);
    assert_eq!(s.source.format, "extended XYZ");
    assert_eq!(
        positions(&s),
        [[0.0, 0.0, 0.0], [1.5, 2.5, 3.5], [-1.0, -2.0, -3.0]]
    );
    assert_eq!(s.kind.as_deref(), Some(&[1, 2, 1][..]));
    assert_eq!(note(&s, "types"), "1=Al, 2=O");
    assert_eq!(s.radius.as_deref(), Some(&[1.25, 0.75, 1.5][..]));
    assert_eq!(note(&s, "ignored columns"), "forces");
    assert_eq!(note(&s, "pbc"), "T T T");
    // Box around the cell a=(10,0,0), b=(2,8,0), c=(0,0,6).
    assert_eq!(s.source.stated_bbox, Some([0.0, 0.0, 0.0, 12.0, 8.0, 6.0]));
}

#[test]
fn plain_xyz_element_radii_and_frames() {
    let s = read("plain.xyz", 0);
    assert_eq!(s.source.format, "XYZ");
    assert_eq!(s.source.frames, 2);
    assert_eq!(
        positions(&s),
        [[0.0, 0.0, 0.0], [0.75, 0.5, 0.0], [1.0, 1.0, 1.0]]
    );
    assert_eq!(note(&s, "types"), "1=O, 2=H, 3=Xx");
    // Alvarez O and H (the one element table); Xx is not an element.
    assert_eq!(s.radius.as_deref(), Some(&[1.50, 1.20, DEFAULT_RADIUS][..]));
    assert!(note(&s, "radius").contains("default 0.5 for Xx"));
    let s = read("plain.xyz", 1);
    assert_eq!(positions(&s), [[5.0, 5.0, 5.0], [6.0, 6.0, 6.0]]);
    // Lower-case `al` still finds aluminium (Alvarez 2.25 Å).
    assert_eq!(s.radius.as_deref(), Some(&[2.25, 1.50][..]));
    assert_eq!(note(&s, "types"), "1=al, 2=O");
}

#[test]
fn truncated_trailing_frames_do_not_hide_earlier_ones() {
    let text = "1\nc\nO 0 0 0\n2\nc\nO 1 1 1\n";
    let s = xyz::parse(Path::new("t.xyz"), text.as_bytes(), &ReadOptions::default()).unwrap();
    assert_eq!(s.source.frames, 1);
    assert!(note(&s, "incomplete frame").contains("line 4"));
    // Cut inside the last timestep's atom line.
    let full = std::fs::read_to_string(fixture("trajectory.lammpstrj")).unwrap();
    let cut = &full.as_bytes()[..full.rfind("1 1 1.2").unwrap() + 3];
    let s = lammps::parse(Path::new("t.dump"), cut, &ReadOptions::default()).unwrap();
    assert_eq!(s.source.frames, 3);
    assert_eq!(s.len(), 2);
}

// ---- bad input: each case must fail with a Format error at the exact line ----

enum Reader {
    Lammps,
    Xyz,
}

fn fail(reader: Reader, text: &[u8], opts: &ReadOptions) -> (Location, String) {
    let path = Path::new("bad");
    let res = match reader {
        Reader::Lammps => lammps::parse(path, text, opts),
        Reader::Xyz => xyz::parse(path, text, opts),
    };
    match res {
        Err(ParticleError::Format {
            location, message, ..
        }) => (location, message),
        other => panic!("expected a Format error, got {other:?}"),
    }
}

fn assert_line(reader: Reader, text: &str, line: u64, words: &[&str]) {
    let (loc, msg) = fail(reader, text.as_bytes(), &ReadOptions::default());
    assert_eq!(loc, Location::Line(line), "{msg}\n---\n{text}");
    for w in words {
        assert!(msg.contains(w), "`{msg}` lacks `{w}`");
    }
}

/// A one-timestep dump: the count is line 4, the ATOMS header line 9, atoms from line 10.
fn dump(count: &str, columns: &str, atoms: &[&str]) -> String {
    let mut s = format!(
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n{count}\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\nITEM: ATOMS {columns}\n"
    );
    for a in atoms {
        s += a;
        s += "\n";
    }
    s
}

#[test]
fn lammps_bad_numbers_name_line_and_column() {
    let c = "id type x y z";
    assert_line(
        Reader::Lammps,
        &dump("2", c, &["1 1 0 0 0", "2 1 0 abc 0"]),
        11,
        &["`y`", "abc"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1 nan 0 0"]),
        10,
        &["`x`", "finite"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1 0 0 -inf"]),
        10,
        &["`z`", "finite"],
    );
    // Overflows f32 to infinity.
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1 0 1e39 0"]),
        10,
        &["`y`", "finite"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1.5 0 0 0"]),
        10,
        &["`type`"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["-1 1 0 0 0"]),
        10,
        &["`id`"],
    );
    let r = "id type x y z radius";
    assert_line(
        Reader::Lammps,
        &dump("1", r, &["1 1 0 0 0 0"]),
        10,
        &["`radius`", "positive"],
    );
    let d = "id type x y z diameter";
    assert_line(
        Reader::Lammps,
        &dump("1", d, &["1 1 0 0 0 -1"]),
        10,
        &["`diameter`", "positive"],
    );
    let mut bytes = dump("1", c, &["1 1 0 X 0"]).into_bytes();
    let at = bytes.iter().rposition(|b| *b == b'X').unwrap();
    bytes[at] = 0xff;
    let (loc, msg) = fail(Reader::Lammps, &bytes, &ReadOptions::default());
    assert_eq!(loc, Location::Line(10), "{msg}");
    assert!(msg.contains("UTF-8"), "{msg}");
}

#[test]
fn lammps_bad_structure_names_the_line() {
    let c = "id type x y z";
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1 0 0"]),
        10,
        &["missing column `z`", "4 of 5"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1 0 0 0 9"]),
        10,
        &["more than the 5"],
    );
    assert_line(
        Reader::Lammps,
        &dump("3", c, &["1 1 0 0 0", "2 1 0 0 0"]),
        12,
        &["after 2 of 3"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", c, &["1 1 0 0 0", "2 1 0 0 0"]),
        11,
        &["more atom lines than NUMBER OF ATOMS (1)"],
    );
    assert_line(
        Reader::Lammps,
        &dump("18446744073709551615", c, &["1 1 0 0 0"]),
        4,
        &["exceed"],
    );
    assert_line(
        Reader::Lammps,
        &dump("18446744073709551616", c, &["1 1 0 0 0"]),
        4,
        &["not a particle count"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1000", c, &["1 1 0 0 0", "2 1 0 0 0"]),
        4,
        &["cannot fit"],
    );
    assert_line(
        Reader::Lammps,
        &dump("1", "id type x y", &["1 1 0 0"]),
        9,
        &["no position columns"],
    );
    // Everything up to the ATOMS header, then nothing.
    let no_atoms: String = dump("1", c, &[])
        .lines()
        .take(8)
        .map(|l| format!("{l}\n"))
        .collect();
    assert_line(Reader::Lammps, &no_atoms, 1, &["no `ITEM: ATOMS`"]);
    assert_line(Reader::Lammps, "hello\n", 1, &["expected `ITEM: TIMESTEP`"]);
    assert_line(Reader::Lammps, "", 1, &["not a LAMMPS dump"]);
    assert_line(
        Reader::Lammps,
        "ITEM: TIMESTEP\nabc\n",
        2,
        &["TIMESTEP value"],
    );
    assert_line(
        Reader::Lammps,
        "ITEM: TIMESTEP\n0\nITEM: ATOMS id x y z\n1 0 0 0\n",
        3,
        &["before `ITEM: NUMBER OF ATOMS`"],
    );
    assert_line(
        Reader::Lammps,
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n1\nITEM: ATOMS xs ys zs\n0 0 0\n",
        5,
        &["BOX BOUNDS"],
    );
    let short_box = dump("1", c, &["1 1 0 0 0"]).replace("0 1\n0 1\n0 1\n", "0 1\n0\n0 1\n");
    assert_line(Reader::Lammps, &short_box, 7, &["`yhi`"]);
    let bad_box = dump("1", c, &["1 1 0 0 0"]).replace("0 1\n0 1\n0 1\n", "0 1\n0 1\n0 inf\n");
    assert_line(Reader::Lammps, &bad_box, 8, &["`zhi`"]);
    assert_line(
        Reader::Lammps,
        &(dump("1", c, &["1 1 0 0 0"]) + "stray\n"),
        11,
        &["more atom lines"],
    );
}

#[test]
fn lammps_limits_and_frame_range() {
    let text = dump("2", "id type x y z", &["1 1 0 0 0", "2 1 0 0 0"]);
    let opts = ReadOptions {
        limits: Limits {
            max_particles: 1,
            ..Limits::default()
        },
        ..Default::default()
    };
    let (loc, msg) = fail(Reader::Lammps, text.as_bytes(), &opts);
    assert_eq!(loc, Location::Line(4), "{msg}");
    let bytes = std::fs::read(fixture("trajectory.lammpstrj")).unwrap();
    let opts = ReadOptions {
        frame: 3,
        ..Default::default()
    };
    let (loc, msg) = fail(Reader::Lammps, &bytes, &opts);
    assert_eq!(loc, Location::File);
    assert!(msg.contains("file has 3 timesteps"), "{msg}");
}

#[test]
fn xyz_bad_input_names_the_line() {
    let x = || Reader::Xyz;
    assert_line(x(), "x\nc\n", 1, &["atom count"]);
    assert_line(x(), "", 1, &["empty"]);
    assert_line(x(), "2\nc\nO 0 0 0\nO 0 z 0\n", 4, &["`y`", "`z`"]);
    assert_line(x(), "1\nc\nO 0 0 NaN\n", 3, &["`z`", "finite"]);
    assert_line(x(), "1\nc\nO 0 0\n", 3, &["missing column `z`"]);
    assert_line(x(), "3\nc\nO 0 0 0\n", 4, &["after 1 of 3"]);
    assert_line(x(), "1\n", 2, &["comment"]);
    assert_line(x(), "18446744073709551615\nc\nO 0 0 0\n", 1, &["exceed"]);
    assert_line(x(), "99999\nc\nO 0 0 0\n", 1, &["cannot fit"]);
    assert_line(
        x(),
        "1\nc\nO 0 0 0\nO 1 1 1\n",
        4,
        &["atom count of the next frame"],
    );
    let ext = "Properties=species:S:1:pos:R:3:radius:R:1";
    assert_line(
        x(),
        &format!("1\n{ext}\nO 0 0 0 0\n"),
        3,
        &["`radius`", "positive"],
    );
    assert_line(
        x(),
        &format!("1\n{ext}\nO 0 0 0\n"),
        3,
        &["missing column `radius`"],
    );
    assert_line(
        x(),
        &format!("1\n{ext}\nO 0 0 0 1 2\n"),
        3,
        &["more than the 5"],
    );
    assert_line(x(), &format!("1\n{ext}\nO 0 0 inf 1\n"), 3, &["`pos[2]`"]);
    assert_line(
        x(),
        "1\nLattice=\"1 0 0 Properties=pos:R:3\n0 0 0\n",
        2,
        &["unterminated"],
    );
    assert_line(x(), "1\nProperties=species:S:1\nO\n", 2, &["pos:R:3"]);
    assert_line(
        x(),
        "1\nLattice=\"1 0 0 0 1 0 0 0\"\nO 0 0 0\n",
        2,
        &["Lattice has 8"],
    );
    // A free-text comment with a stray quote is just a comment.
    let s = xyz::parse(
        Path::new("ok"),
        b"1\nsaid \"hi\nO 0 0 0\n",
        &ReadOptions::default(),
    );
    assert_eq!(s.unwrap().len(), 1);
    let bytes = std::fs::read(fixture("plain.xyz")).unwrap();
    let opts = ReadOptions {
        frame: 5,
        ..Default::default()
    };
    let (loc, msg) = fail(Reader::Xyz, &bytes, &opts);
    assert_eq!(loc, Location::File);
    assert!(msg.contains("2 complete frames"), "{msg}");
}

// ---- robustness: no input makes a reader panic, and what it accepts is valid ----

fn survives(reader: &Reader, bytes: &[u8]) {
    let path = Path::new("fuzz");
    for frame in 0..2 {
        let opts = ReadOptions {
            frame,
            ..Default::default()
        };
        let res = match reader {
            Reader::Lammps => lammps::parse(path, bytes, &opts),
            Reader::Xyz => xyz::parse(path, bytes, &opts),
        };
        if let Ok(set) = res {
            set.validate(path)
                .unwrap_or_else(|e| panic!("accepted invalid set: {e}"));
        }
    }
}

#[test]
fn truncation_and_byte_flips_never_panic() {
    let cases = [
        (Reader::Lammps, "trajectory.lammpstrj"),
        (Reader::Lammps, "triclinic_radius.dump"),
        (Reader::Lammps, "general_triclinic.dump"),
        (Reader::Xyz, "extended.xyz"),
        (Reader::Xyz, "plain.xyz"),
    ];
    // Bytes that change structure more often than random ones do.
    const SPICY: &[u8] = b"\n \t-+.e9:=\"{}IT\xff\x00";
    let mut rng = ndfi_math::SplitMix64::new(0x5eed_7e47);
    for (reader, name) in &cases {
        let bytes = std::fs::read(fixture(name)).unwrap();
        for cut in 0..=bytes.len() {
            survives(reader, &bytes[..cut]);
        }
        for _ in 0..2000 {
            let mut b = bytes.clone();
            for _ in 0..=rng.next_u64() % 3 {
                let at = (rng.next_u64() % b.len() as u64) as usize;
                let r = rng.next_u64();
                b[at] = if r & 1 == 0 {
                    SPICY[(r >> 8) as usize % SPICY.len()]
                } else {
                    (r >> 8) as u8
                };
            }
            survives(reader, &b);
        }
    }
}

fn read_column(name: &str, frame: usize, column: &str) -> Result<ParticleSet, ParticleError> {
    let opts = ReadOptions {
        frame,
        column: Some(column.into()),
        ..Default::default()
    };
    read_path(&fixture(name), &opts)
}

#[test]
fn value_columns_are_listed_and_only_the_one_asked_for_is_kept() {
    let s = read("unwrapped.dump", 0);
    assert_eq!(note(&s, "value columns"), "c_pe (--color-by NAME)");
    assert!(s.column.is_none(), "no column unless asked for");
    assert_eq!(s.source.value_columns, ["c_pe"]);
    let s = read_column("unwrapped.dump", 0, "c_pe").unwrap();
    let c = s.column.as_ref().unwrap();
    assert_eq!(c.name, "c_pe");
    assert_eq!(c.values, [-1.0, -2.0, -3.0]);
    // Sorted by id with the positions: ids 2, 1 written, vx of id 1 first.
    let s = read_column("trajectory.lammpstrj", 0, "vx").unwrap();
    assert_eq!(positions(&s), [[1.0, 1.5, 2.0], [2.0, 2.5, 3.0]]);
    let text = std::fs::read_to_string(fixture("trajectory.lammpstrj")).unwrap();
    let atoms: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("ITEM: ATOMS"))
        .collect();
    let vx = atoms[0]
        .split_whitespace()
        .skip(2)
        .position(|c| c == "vx")
        .unwrap();
    let of = |line: &str| {
        line.split_whitespace()
            .nth(vx)
            .unwrap()
            .parse::<f32>()
            .unwrap()
    };
    // The line of id 1 is the second written.
    assert_eq!(s.column.unwrap().values, [of(atoms[2]), of(atoms[1])]);
    // Extended XYZ: numeric properties, one name per component.
    let s = read("extended.xyz", 0);
    assert_eq!(
        note(&s, "value columns"),
        "forces[0] forces[1] forces[2] (--color-by NAME)"
    );
    assert_eq!(
        s.source.value_columns,
        ["forces[0]", "forces[1]", "forces[2]"]
    );
    let s = read_column("extended.xyz", 0, "forces[2]").unwrap();
    assert_eq!(s.column.unwrap().values, [0.3, 0.0, 0.0]);
}

#[test]
fn an_unknown_or_unreadable_column_names_the_file_line_and_the_columns() {
    let e = read_column("unwrapped.dump", 0, "c_ke")
        .unwrap_err()
        .to_string();
    assert!(e.contains("unwrapped.dump at line 9:"), "{e}");
    assert!(
        e.contains("`c_ke` is not a column of this file; its value columns are: c_pe"),
        "{e}"
    );
    let e = read_column("unwrapped.dump", 0, "xu")
        .unwrap_err()
        .to_string();
    assert!(e.contains("`xu` is read as a position"), "{e}");
    let e = read_column("extended.xyz", 0, "energy")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("extended.xyz at line 2:") && e.contains("forces[0]"),
        "{e}"
    );
    let e = read_column("plain.xyz", 0, "q").unwrap_err().to_string();
    assert!(e.contains("the file has no value columns"), "{e}");
    // MMPLD names no columns.
    let path = unique_temp("col.mmpld");
    let set = ParticleSet::from_positions(&[[0.0; 3]], 1.0);
    ndfi_particles::mmpld::write(&path, &set, &Default::default()).unwrap();
    let opts = ReadOptions {
        column: Some("c_pe".into()),
        ..Default::default()
    };
    let e = read_path(&path, &opts).unwrap_err().to_string();
    let _ = std::fs::remove_file(&path);
    assert!(e.contains("MMPLD has no named per-particle columns"), "{e}");
}

#[test]
fn non_finite_values_in_the_column_are_refused_at_their_line() {
    let text =
        "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp pp\n0 1\n0 1\n0 1\n\
                ITEM: ATOMS id x y z c_pe\n1 0 0 0 1.5\n2 1 1 1 nan\n";
    let opts = ReadOptions {
        column: Some("c_pe".into()),
        ..Default::default()
    };
    let e = lammps::parse(Path::new("pe.dump"), text.as_bytes(), &opts).unwrap_err();
    assert_eq!(e.location(), Some(Location::Line(11)));
    assert!(e.to_string().contains("column `c_pe` is `nan`"), "{e}");
    // Not asked for, the column is not even parsed.
    assert!(lammps::parse(
        Path::new("pe.dump"),
        text.as_bytes(),
        &ReadOptions::default()
    )
    .is_ok());
}
