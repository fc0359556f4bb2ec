//! The structural-biology and GROMACS readers (PDB, mmCIF, `.gro`), the
//! LAMMPS `element` column, and compressed input (gzip, bzip2, xz, zstd,
//! told by content): values against the text written, frames, element
//! radii, bad input at its line or offset, and truncation and byte flips
//! that never panic.

use std::io::Write;
use std::path::{Path, PathBuf};

use ndfi_math::SplitMix64;
use ndfi_particles::elements::element;
use ndfi_particles::{read_path, Location, ParticleError, ParticleSet, ReadOptions};

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("ndfi-formats-tests");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn write(name: &str, bytes: &[u8]) -> PathBuf {
    let p = scratch(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

fn read(path: &Path, frame: usize) -> Result<ParticleSet, ParticleError> {
    read_path(
        path,
        &ReadOptions {
            frame,
            ..Default::default()
        },
    )
}

fn labels(s: &ParticleSet) -> Vec<&str> {
    let l = s.kind_labels.as_ref().unwrap();
    s.kind
        .as_ref()
        .unwrap()
        .iter()
        .map(|&k| l[k as usize - 1].as_str())
        .collect()
}

fn positions(s: &ParticleSet) -> Vec<[f32; 3]> {
    (0..s.len()).map(|i| s.position(i)).collect()
}

/// An error naming `path` at line `line`, no panic.
fn assert_line_error(r: Result<ParticleSet, ParticleError>, path: &Path, line: u64, part: &str) {
    let e = r.expect_err("expected an error");
    let m = e.to_string();
    assert!(
        m.contains(&path.display().to_string()),
        "file not named: {m}"
    );
    assert_eq!(e.location(), Some(Location::Line(line)), "{m}");
    assert!(m.contains(part), "`{part}` not in: {m}");
}

/// `bytes` cut at 15 points, then with one random byte changed, 300 times.
fn damaged(bytes: &[u8]) -> Vec<Vec<u8>> {
    let mut rng = SplitMix64::new(0xda_4a6e);
    let mut cases: Vec<Vec<u8>> = (1..=15)
        .map(|k| bytes[..bytes.len() * k / 16].to_vec())
        .collect();
    for _ in 0..300 {
        let mut b = bytes.to_vec();
        let at = (rng.next_u64() % b.len() as u64) as usize;
        b[at] = (rng.next_u64() >> 8) as u8;
        cases.push(b);
    }
    cases
}

/// Truncation at 15 cut points and 300 byte flips: every outcome is an
/// error naming the file, or a set that validates.
fn survives_damage(name: &str, bytes: &[u8]) {
    for (i, b) in damaged(bytes).iter().enumerate() {
        let p = write(name, b);
        match read(&p, 0) {
            Ok(set) => set
                .validate(&p)
                .unwrap_or_else(|e| panic!("case {i}: accepted invalid set: {e}")),
            Err(e) => assert!(e.to_string().contains(name), "case {i}: {e}"),
        }
    }
}

const GRO: &str = "\
Protein in water t=   0.00000
    5
    1ALA      N    1   1.000   2.000   3.000  0.1000 -0.2000  0.3000
    1ALA     CA    2   1.100   2.100   3.100
    2SOL     OW    3   0.500   0.600   0.700
    2SOL    HW1    4   0.550   0.650   0.750
    3NA      NA    5   4.000   4.000   4.000
   5.00000   5.00000   5.00000
Protein in water t=  10.00000
    5
    1ALA      N    1   1.010   2.000   3.000
    1ALA     CA    2   1.110   2.100   3.100
    2SOL     OW    3   0.510   0.600   0.700
    2SOL    HW1    4   0.560   0.650   0.750
    3NA      NA    5   4.010   4.000   4.000
   5.00000   5.00000   5.00000
";

#[test]
fn gro_frames_elements_and_radii() {
    let p = write("water.gro", GRO.as_bytes());
    let s = read(&p, 0).unwrap();
    assert_eq!(s.source.format, "GROMACS gro");
    assert_eq!(s.source.frames, 2);
    // nm in the file, Å read.
    assert_eq!(positions(&s)[0], [10.0, 20.0, 30.0]);
    assert_eq!(positions(&s)[4], [40.0, 40.0, 40.0]);
    assert_eq!(labels(&s), ["N", "C", "O", "H", "Na"]);
    assert_eq!(s.radius_of(2), element("O").unwrap().vdw);
    assert_eq!(s.radius_of(4), element("Na").unwrap().vdw);
    let s1 = read(&p, 1).unwrap();
    assert_eq!(positions(&s1)[0], [1.01 * 10.0, 20.0, 30.0]);
    let e = read(&p, 2).unwrap_err().to_string();
    assert!(e.contains("2 complete frames"), "{e}");
    // Told by content without its extension.
    let q = write("water_gro.txt", GRO.as_bytes());
    assert_eq!(read(&q, 1).unwrap(), s1);
}

#[test]
fn gro_bad_input_names_the_line() {
    let short = GRO.replacen("   2.100   3.100", "   2.100", 1);
    let p = write("short.gro", short.as_bytes());
    assert_line_error(read(&p, 0), &p, 4, "before its z coordinate");
    let nan = GRO.replacen("0.500", "  nan", 1);
    let p = write("nan.gro", nan.as_bytes());
    assert_line_error(read(&p, 0), &p, 5, "x");
    let hostile = GRO.replacen("    5\n", "99999999999\n", 1);
    let p = write("count.gro", hostile.as_bytes());
    assert_line_error(read(&p, 0), &p, 2, "exceed");
    survives_damage("damaged.gro", GRO.as_bytes());
}

const PDB: &str = "\
HEADER    TEST PROTEIN
CRYST1   50.000   50.000   50.000  90.00  90.00  90.00 P 1           1
MODEL        1
ATOM      1  N   ALA A   1      11.104   6.134  -6.504  1.00  0.00           N
ATOM      2  CA  ALA A   1      11.639   6.071  -5.147  1.00  0.00           C
ATOM      3  CA  ALA A   1      12.000   6.000  -5.000  1.00  0.00
HETATM    4 ZN    ZN A 101      20.000  20.000  20.000  1.00  0.00          ZN
HETATM    5  O   HOH A 201      -1.500   2.250   3.125  1.00  0.00           O
ENDMDL
MODEL        2
ATOM      1  N   ALA A   1      11.204   6.134  -6.504  1.00  0.00           N
ATOM      2  CA  ALA A   1      11.739   6.071  -5.147  1.00  0.00           C
ATOM      3  CA  ALA A   1      12.100   6.000  -5.000  1.00  0.00
HETATM    4 ZN    ZN A 101      20.100  20.000  20.000  1.00  0.00          ZN
HETATM    5  O   HOH A 201      -1.400   2.250   3.125  1.00  0.00           O
ENDMDL
END
";

#[test]
fn pdb_models_hetatm_and_elements() {
    let p = write("protein.pdb", PDB.as_bytes());
    let s = read(&p, 0).unwrap();
    assert_eq!(s.source.format, "PDB");
    assert_eq!(s.source.frames, 2);
    assert_eq!(s.len(), 5, "ATOM and HETATM records");
    assert_eq!(positions(&s)[4], [-1.5, 2.25, 3.125]);
    // The third atom states no element: its name `CA` of ALA is a carbon.
    assert_eq!(labels(&s), ["N", "C", "C", "Zn", "O"]);
    assert_eq!(s.radius_of(3), element("Zn").unwrap().vdw);
    assert_eq!(read(&p, 1).unwrap().position(0), [11.204, 6.134, -6.504]);
    assert!(read(&p, 2).unwrap_err().to_string().contains("2 models"));
    // Without MODEL records: one model.
    let flat: String = PDB
        .lines()
        .filter(|l| !l.starts_with("MODEL") && !l.starts_with("ENDMDL"))
        .take(7)
        .map(|l| format!("{l}\n"))
        .collect();
    let q = write("flat_pdb.txt", flat.as_bytes());
    let f = read(&q, 0).unwrap();
    assert_eq!(f.source.frames, 1);
    assert_eq!(positions(&f), positions(&s));
}

#[test]
fn pdb_bad_input_names_the_line() {
    let missing = PDB.replacen("  6.071  -5.147", "               ", 1);
    let p = write("missing.pdb", missing.as_bytes());
    assert_line_error(read(&p, 0), &p, 5, "missing y coordinate");
    let cut = &PDB[..PDB.find("ENDMDL").unwrap()];
    let p = write("cut.pdb", cut.as_bytes());
    let e = read(&p, 0).unwrap_err().to_string();
    assert!(e.contains("no ENDMDL"), "{e}");
    survives_damage("damaged.pdb", PDB.as_bytes());
}

const CIF: &str = "\
data_TEST
#
_entry.id TEST
#
loop_
_atom_site.group_PDB
_atom_site.id
_atom_site.type_symbol
_atom_site.label_atom_id
_atom_site.label_comp_id
_atom_site.Cartn_x
_atom_site.Cartn_y
_atom_site.Cartn_z
_atom_site.pdbx_PDB_model_num
ATOM   1 N  N   ALA 11.104 6.134 -6.504 1
ATOM   2 C  CA  ALA 11.639 6.071 -5.147 1
ATOM   3 O  \"O5'\" DA 1.000 2.000 3.000 1
HETATM 4 ZN ZN  ZN 20.000 20.000
20.000 1
ATOM   1 N  N   ALA 11.204 6.134 -6.504 2
ATOM   2 C  CA  ALA 11.739 6.071 -5.147 2
ATOM   3 O  \"O5'\" DA 1.100 2.000 3.000 2
HETATM 4 ZN ZN  ZN 20.100 20.000 20.000 2
#
";

#[test]
fn mmcif_models_quotes_and_wrapped_rows() {
    let p = write("protein.cif", CIF.as_bytes());
    let s = read(&p, 0).unwrap();
    assert_eq!(s.source.format, "mmCIF");
    assert_eq!(s.source.frames, 2);
    assert_eq!(labels(&s), ["N", "C", "O", "Zn"]);
    assert_eq!(
        positions(&s)[3],
        [20.0, 20.0, 20.0],
        "a row wrapped onto two lines"
    );
    assert_eq!(read(&p, 1).unwrap().position(2), [1.1, 2.0, 3.0]);
    let q = write("protein_cif.txt", CIF.as_bytes());
    assert_eq!(
        positions(&read(&q, 1).unwrap()),
        positions(&read(&p, 1).unwrap())
    );
}

#[test]
fn mmcif_bad_input_names_the_line() {
    let missing = CIF.replacen("11.639", "?", 1);
    let p = write("missing.cif", missing.as_bytes());
    assert_line_error(read(&p, 0), &p, 16, "missing Cartn_x coordinate");
    let cut = &CIF[..CIF.find("20.000\n20.000").unwrap() + 7];
    let p = write("cut.cif", cut.as_bytes());
    let e = read(&p, 0).unwrap_err().to_string();
    assert!(e.contains("cut off"), "{e}");
    survives_damage("damaged.cif", CIF.as_bytes());
}

const DUMP: &str = "\
ITEM: TIMESTEP
0
ITEM: NUMBER OF ATOMS
4
ITEM: BOX BOUNDS pp pp pp
0 10
0 10
0 10
ITEM: ATOMS id type element x y z
1 1 Al 1 1 1
2 2 O 2 2 2
3 1 Al 3 3 3
4 3 Xq 4 4 4
";

#[test]
fn lammps_element_column_names_types_and_gives_radii() {
    let p = write("oxide.dump", DUMP.as_bytes());
    let s = read(&p, 0).unwrap();
    assert_eq!(
        s.kind.as_ref().unwrap(),
        &[1, 2, 1, 3],
        "types keep their numbers"
    );
    assert_eq!(labels(&s), ["Al", "O", "Al", "Xq"]);
    assert_eq!(s.radius_of(0), element("Al").unwrap().vdw);
    assert_eq!(s.radius_of(1), element("O").unwrap().vdw);
    assert_eq!(
        s.radius_of(3),
        ndfi_particles::DEFAULT_RADIUS,
        "no element: the default"
    );
    assert!(s.elements.is_none(), "the types name every atom's element");
    // A type of two elements reads, each atom keeping its own.
    let mixed = DUMP.replacen("3 1 Al", "3 1 O", 1);
    let p = write("mixed.dump", mixed.as_bytes());
    let s = read(&p, 0).unwrap();
    assert_eq!(s.kind.as_ref().unwrap(), &[1, 2, 1, 3]);
    assert_eq!(labels(&s), ["Al/O", "O", "Al/O", "Xq"]);
    assert_eq!(s.radius_of(2), element("O").unwrap().vdw);
    let e = s.elements.as_ref().unwrap();
    assert_eq!((e.symbol(0), e.symbol(2)), ("Al", "O"));
}

/// `DUMP` compressed by each codec's encoder.
fn compressed() -> Vec<(&'static str, Vec<u8>)> {
    let data = DUMP.as_bytes();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(data).unwrap();
    let mut bz = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
    bz.write_all(data).unwrap();
    let mut xz = liblzma::write::XzEncoder::new(Vec::new(), 6);
    xz.write_all(data).unwrap();
    let zst = ruzstd::encoding::compress_to_vec(data, ruzstd::encoding::CompressionLevel::Fastest);
    vec![
        ("gzip", gz.finish().unwrap()),
        ("bzip2", bz.finish().unwrap()),
        ("xz", xz.finish().unwrap()),
        ("zstd", zst),
    ]
}

#[test]
fn compressed_input_is_told_by_content() {
    let plain = read(&write("plain.dump", DUMP.as_bytes()), 0).unwrap();
    for (codec, bytes) in compressed() {
        // A name that says nothing of the compression.
        let p = write(&format!("oxide_{codec}.dump"), &bytes);
        assert_eq!(ndfi_particles::compression_of(&p).unwrap().name(), codec);
        let s = read(&p, 0).unwrap_or_else(|e| panic!("{codec}: {e}"));
        assert_eq!(positions(&s), positions(&plain), "{codec}");
        assert_eq!(labels(&s), labels(&plain), "{codec}");
        // A cut stream is an error naming the file, never a panic.
        for k in 1..=15 {
            let cut = &bytes[..bytes.len() * k / 16];
            let q = write(&format!("cut_{codec}.dump"), cut);
            let e = read(&q, 0).expect_err(codec).to_string();
            assert!(
                e.contains(&format!("cut_{codec}.dump")),
                "{codec} cut {k}: {e}"
            );
        }
        survives_damage(&format!("flipped_{codec}.dump"), &bytes);
    }
}

#[test]
fn a_broken_stream_names_its_compressed_offset() {
    let (_, mut gz) = compressed().remove(0);
    let mid = gz.len() / 2;
    gz[mid] ^= 0xff;
    gz[mid + 1] ^= 0xff;
    let p = write("broken.dump.gz", &gz);
    let e = read(&p, 0).unwrap_err();
    let m = e.to_string();
    assert!(m.contains("broken gzip stream"), "{m}");
    assert!(matches!(e.location(), Some(Location::Offset(_))), "{m}");
}

/// A `.gro` topology of `n` atoms and an XTC of `frames` frames of them
/// (positions moving by 0.01 nm a frame), written with molly's writer.
/// Files are named by `tag`, so that tests running at once never share one.
fn xtc_fixture(tag: &str, n: usize, frames: usize) -> (PathBuf, PathBuf, Vec<Vec<[f32; 3]>>) {
    let mut rng = SplitMix64::new(31);
    let base: Vec<[f32; 3]> = (0..n)
        .map(|_| [0; 3].map(|_| rng.next_f32() * 4.0))
        .collect();
    let mut gro = format!("xtc topology\n{n:5}\n");
    for (i, p) in base.iter().enumerate() {
        let (res, name) = if i % 3 == 0 {
            ("SOL", "OW")
        } else {
            ("SOL", "HW1")
        };
        gro.push_str(&format!(
            "{:5}{res:<5}{name:>5}{:5}{:8.3}{:8.3}{:8.3}\n",
            i / 3 + 1,
            i + 1,
            p[0],
            p[1],
            p[2]
        ));
    }
    gro.push_str("   4.00000   4.00000   4.00000\n");
    let topology = write(&format!("{tag}_top_{n}.gro"), gro.as_bytes());
    let path = scratch(&format!("{tag}_{n}.xtc"));
    let mut w = molly::XTCWriter::create(&path).unwrap();
    let mut all = Vec::new();
    for f in 0..frames {
        let pos: Vec<[f32; 3]> = base
            .iter()
            .map(|p| p.map(|c| c + 0.01 * f as f32))
            .collect();
        let frame = molly::Frame {
            step: f as u32 * 100,
            time: f as f32,
            boxvec: [4.0, 0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 4.0],
            precision: 1000.0,
            positions: pos.iter().flatten().copied().collect(),
        };
        w.write_frame(&frame).unwrap();
        all.push(pos);
    }
    drop(w);
    (topology, path, all)
}

fn read_traj(path: &Path, topology: &Path, frame: usize) -> Result<ParticleSet, ParticleError> {
    read_path(
        path,
        &ReadOptions {
            frame,
            topology: Some(topology.to_path_buf()),
            ..Default::default()
        },
    )
}

#[test]
fn xtc_frames_with_a_gro_topology() {
    for n in [7, 1000] {
        let (topology, path, frames) = xtc_fixture("frames", n, 3);
        let s = read_traj(&path, &topology, 2).unwrap();
        assert_eq!(s.source.format, "XTC");
        assert_eq!(s.source.frames, 3);
        assert_eq!(s.len(), n);
        // XTC keeps 3 decimals of nm (precision 1000); read in Å.
        for (i, want) in frames[2].iter().enumerate() {
            let got = s.position(i);
            for k in 0..3 {
                let d = (got[k] - 10.0 * want[k]).abs();
                assert!(d <= 0.006, "n {n} atom {i}: {got:?} vs {want:?}");
            }
        }
        assert_eq!(labels(&s)[..2], ["O", "H"]);
        let e = read_traj(&path, &topology, 3).unwrap_err().to_string();
        assert!(e.contains("3 complete frames"), "{e}");
        let e = read(&path, 0).unwrap_err().to_string();
        assert!(e.contains("--topology"), "{e}");
    }
    // The wrong topology: its atom count is named.
    let (_, path, _) = xtc_fixture("count", 1000, 2);
    let (small_top, _, _) = xtc_fixture("count", 7, 1);
    let e = read_traj(&path, &small_top, 0).unwrap_err();
    assert!(
        e.to_string()
            .contains("has 1000 atoms, but the topology has 7"),
        "{e}"
    );
    assert_eq!(e.location(), Some(Location::Offset(4)));
}

#[test]
fn damaged_xtc_never_panics() {
    let (topology, path, _) = xtc_fixture("damaged", 500, 3);
    let bytes = std::fs::read(&path).unwrap();
    for (i, b) in damaged(&bytes).iter().enumerate() {
        let p = write("damaged.xtc", b);
        for frame in [0, 2] {
            match read_traj(&p, &topology, frame) {
                Ok(set) => set.validate(&p).unwrap_or_else(|e| panic!("case {i}: {e}")),
                Err(e) => assert!(e.to_string().contains("damaged.xtc"), "case {i}: {e}"),
            }
        }
    }
}

#[test]
fn radius_by_type_takes_element_labels() {
    let p = write("labels.pdb", PDB.as_bytes());
    let rule = ndfi_particles::RadiusRule {
        global: None,
        by_type: ndfi_particles::RadiusRule::parse_by_type("c:1.0,Zn:0.5").unwrap(),
    };
    let opts = ReadOptions {
        radius: rule,
        ..Default::default()
    };
    let s = read_path(&p, &opts).unwrap();
    assert_eq!(s.radius_of(1), 1.0, "C, any letter case");
    assert_eq!(s.radius_of(2), 1.0);
    assert_eq!(s.radius_of(3), 0.5);
    assert_eq!(s.radius_of(0), element("N").unwrap().vdw, "N keeps its own");
    let bad = ReadOptions {
        radius: ndfi_particles::RadiusRule {
            global: None,
            by_type: ndfi_particles::RadiusRule::parse_by_type("Fe:1").unwrap(),
        },
        ..Default::default()
    };
    let e = read_path(&p, &bad).unwrap_err().to_string();
    assert!(
        e.contains("no type is labelled `Fe`") && e.contains("N, C, Zn, O"),
        "{e}"
    );
}

/// A DCD of `frames` frames of `n` atoms (CHARMM layout, with a unit cell
/// record when `cell`), in either byte order, as CHARMM and NAMD write it.
fn dcd_bytes(n: usize, frames: usize, big: bool, cell: bool) -> (Vec<u8>, Vec<Vec<[f32; 3]>>) {
    let u = |v: u32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let f = |v: f32| {
        if big {
            v.to_be_bytes()
        } else {
            v.to_le_bytes()
        }
    };
    let mut out = Vec::new();
    let record = |out: &mut Vec<u8>, body: &[u8]| {
        out.extend(u(body.len() as u32));
        out.extend_from_slice(body);
        out.extend(u(body.len() as u32));
    };
    let mut header = b"CORD".to_vec();
    let mut icntrl = [0u32; 20];
    icntrl[0] = frames as u32;
    icntrl[10] = cell as u32;
    icntrl[19] = 24; // CHARMM version
    for v in icntrl {
        header.extend(u(v));
    }
    record(&mut out, &header);
    let mut title = u(1).to_vec();
    title.extend_from_slice(&[b' '; 80]);
    record(&mut out, &title);
    record(&mut out, &u(n as u32));
    let mut rng = SplitMix64::new(13);
    let mut all = Vec::new();
    for _ in 0..frames {
        let pos: Vec<[f32; 3]> = (0..n)
            .map(|_| [0; 3].map(|_| rng.next_f32() * 30.0))
            .collect();
        if cell {
            record(&mut out, &[0u8; 48]);
        }
        for axis in 0..3 {
            let body: Vec<u8> = pos.iter().flat_map(|p| f(p[axis])).collect();
            record(&mut out, &body);
        }
        all.push(pos);
    }
    (out, all)
}

#[test]
fn dcd_frames_in_both_byte_orders() {
    let (topology, _, _) = xtc_fixture("dcd", 1000, 1);
    for (big, cell) in [(false, true), (true, false)] {
        let (bytes, frames) = dcd_bytes(1000, 3, big, cell);
        let p = write(&format!("traj_{big}_{cell}.dcd"), &bytes);
        let s = read_traj(&p, &topology, 1).unwrap();
        assert_eq!(s.source.format, "DCD");
        assert_eq!(s.source.frames, 3);
        assert_eq!(positions(&s), frames[1], "Å, exact");
        assert_eq!(labels(&s)[..2], ["O", "H"]);
        assert!(read_traj(&p, &topology, 3)
            .unwrap_err()
            .to_string()
            .contains("3 complete frames"));
        // A cut file keeps its whole frames.
        let cut = write("cut.dcd", &bytes[..bytes.len() - 100]);
        assert_eq!(read_traj(&cut, &topology, 1).unwrap().source.frames, 2);
    }
    let (small_top, _, _) = xtc_fixture("dcd", 7, 1);
    let (bytes, _) = dcd_bytes(1000, 1, false, true);
    let p = write("wrong_count.dcd", &bytes);
    let e = read_traj(&p, &small_top, 0).unwrap_err().to_string();
    assert!(e.contains("has 1000 atoms, but the topology has 7"), "{e}");
    for (i, b) in damaged(&bytes).iter().enumerate() {
        let q = write("damaged.dcd", b);
        match read_traj(&q, &topology, 0) {
            Ok(set) => set.validate(&q).unwrap_or_else(|e| panic!("case {i}: {e}")),
            Err(e) => assert!(e.to_string().contains("damaged.dcd"), "case {i}: {e}"),
        }
    }
}
