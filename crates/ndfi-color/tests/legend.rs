//! Colouring by a column and the legends: the map's ends land exactly on
//! the data's extremes, a legend's bar shows the map it describes, labels
//! draw, nothing outside the legend's rectangle changes, and the legend
//! survives its metadata string.

use ndfi_color::legend::{self, Layout};
use ndfi_color::{
    element_color, type_color, ColorBy, ColorError, ColorSpec, Colormap, Legend, MAX_SWATCHES,
};
use ndfi_math::{srgb_to_linear, Image};
use ndfi_particles::{ParticleSet, ValueColumn};

fn set_with_column(values: &[f32]) -> ParticleSet {
    let pos: Vec<[f32; 3]> = (0..values.len()).map(|i| [i as f32, 0.0, 0.0]).collect();
    let mut s = ParticleSet::from_positions(&pos, 0.5);
    s.column = Some(ValueColumn {
        name: "c_pe".into(),
        values: values.to_vec(),
    });
    s
}

#[test]
fn a_column_maps_its_minimum_and_maximum_to_the_ends_of_the_map() {
    let mut s = set_with_column(&[-3.25, 7.5, -1.0, 2.0]);
    let spec = ColorSpec {
        by: ColorBy::parse("c_pe").unwrap(),
        map: Colormap::Magma,
        range: None,
    };
    assert_eq!(spec.column(), Some("c_pe"));
    let legend = spec.apply(&mut s).unwrap().unwrap();
    let c = s.color.as_ref().unwrap();
    assert_eq!(c[0][..3], Colormap::Magma.eval(0.0));
    assert_eq!(c[1][..3], Colormap::Magma.eval(1.0));
    assert_eq!(
        legend,
        Legend::Ramp {
            title: "c_pe".into(),
            map: Colormap::Magma,
            lo: -3.25,
            hi: 7.5
        }
    );
    // Another column name than the one read is an error, not white.
    let other = ColorSpec {
        by: ColorBy::Column("v_temp".into()),
        ..spec.clone()
    };
    assert_eq!(
        other.apply(&mut s),
        Err(ColorError::NoColumn("v_temp".into()))
    );
    let mut bad = set_with_column(&[1.0, f32::NAN]);
    assert!(matches!(
        spec.apply(&mut bad),
        Err(ColorError::NonFinite { index: 1, .. })
    ));
}

#[test]
fn keywords_win_and_other_words_are_columns() {
    assert_eq!(ColorBy::parse("type"), Ok(ColorBy::Type));
    assert_eq!(ColorBy::parse("intensity"), Ok(ColorBy::Intensity));
    assert_eq!(ColorBy::parse("vx"), Ok(ColorBy::Column("vx".into())));
    assert!(ColorBy::parse("").is_err() && ColorBy::parse("a b").is_err());
    assert!(ColorBy::Column("q".into()).is_mapped() && !ColorBy::Type.is_mapped());
}

fn ramp_of(title: &str, lo: f64) -> Legend {
    Legend::Ramp {
        title: title.into(),
        map: Colormap::Viridis,
        lo,
        hi: 1.25,
    }
}

fn ramp() -> Legend {
    ramp_of("c_pe", -3.5)
}

fn srgb8(v: f32) -> i32 {
    (ndfi_math::linear_to_srgb(v) * 255.0).round() as i32
}

#[test]
fn the_bar_shows_the_map_and_only_the_legend_rectangle_changes() {
    let bg = [0.2, 0.5, 0.9, 1.0];
    let mut img = Image::new(512, 384, bg);
    let lay: Layout = legend::draw(&mut img, &ramp());
    let bar = lay.bar.unwrap();
    assert!(lay.rect.contains(bar.x, bar.y) && bar.w >= 128);
    for k in [0, 1, bar.w / 4, bar.w / 2, bar.w - 2, bar.w - 1] {
        let t = (k as f64 + 0.5) / bar.w as f64;
        let want = Colormap::Viridis.eval(t);
        let got = img.get(bar.x + k, bar.y + bar.h / 2);
        for ch in 0..3 {
            // Within one 8-bit step of what a PNG of the map holds.
            assert!(
                (srgb8(got[ch]) - srgb8(want[ch])).abs() <= 1,
                "bar column {k}: {got:?} vs {want:?}"
            );
        }
    }
    // The ends are the map's ends.
    let first = img.get(bar.x, bar.y)[..3].to_vec();
    let dark = Colormap::Viridis.eval(0.0);
    assert!(first.iter().zip(dark).all(|(a, b)| (a - b).abs() < 0.01));
    for y in 0..img.height {
        for x in 0..img.width {
            if !lay.rect.contains(x, y) {
                assert_eq!(
                    img.get(x, y),
                    bg,
                    "pixel {x},{y} outside the legend changed"
                );
            }
        }
    }
    // The backing darkens what it covers, yet keeps some of it.
    let corner = img.get(lay.rect.x, lay.rect.y);
    assert!(corner[2] < bg[2] && corner[2] > 0.0);
}

#[test]
fn labels_draw_and_differ_with_the_values() {
    let draw = |legend: &Legend| {
        let mut img = Image::new(512, 512, [0.0, 0.0, 0.0, 1.0]);
        let lay = legend::draw(&mut img, legend);
        (img, lay)
    };
    let (a, lay) = draw(&ramp());
    let white = (0..lay.rect.h)
        .flat_map(|y| (0..lay.rect.w).map(move |x| (x, y)))
        .filter(|&(x, y)| a.get(lay.rect.x + x, lay.rect.y + y) == [1.0; 4])
        .count();
    assert!(white > 100, "text pixels: {white}");
    let other = ramp_of("c_pe", -9.0);
    let (b, lay_b) = draw(&other);
    assert_eq!(lay, lay_b, "same label lengths, same layout");
    let bar = lay.bar.unwrap();
    let below = |img: &Image| -> Vec<[f32; 4]> {
        (bar.y + bar.h..lay.rect.y + lay.rect.h)
            .flat_map(|y| (bar.x..bar.x + bar.w / 3).map(move |x| (x, y)))
            .map(|(x, y)| img.get(x, y))
            .collect()
    };
    assert_ne!(below(&a), below(&b), "the low label did not change");
    let title = ramp_of("v_temp", -3.5);
    assert_ne!(draw(&title).0.pixels, a.pixels, "the title did not change");
}

#[test]
fn swatches_show_each_types_colour() {
    let mut s = ParticleSet::from_positions(&[[0.0; 3]; 4], 0.5);
    s.kind = Some(vec![2, 1, 2, 3]);
    s.kind_labels = Some(vec!["O".into(), "Al".into(), "Xx".into()]);
    let spec = ColorSpec {
        by: ColorBy::Element,
        ..Default::default()
    };
    let legend = spec.apply(&mut s).unwrap().unwrap();
    let Legend::Swatches {
        title,
        entries,
        more,
    } = &legend
    else {
        panic!("{legend:?}")
    };
    assert_eq!((title.as_str(), *more), ("element", 0));
    let labels: Vec<&str> = entries.iter().map(|e| e.0.as_str()).collect();
    assert_eq!(labels, ["O", "Al", "Xx"]);
    // Particle 1 is type 1 (O): its colour is the first swatch's.
    assert_eq!(s.color.as_ref().unwrap()[1][..3], entries[0].1);
    let mut img = Image::new(256, 256, [1.0; 4]);
    let lay = legend::draw(&mut img, &legend);
    let has = |c: [f32; 3]| img.pixels.iter().any(|p| p[..3] == c && p[3] == 1.0);
    assert!(entries.iter().all(|e| has(e.1)), "a swatch is missing");
    assert!(lay.bar.is_none());
    // Thousands of types: the legend keeps a readable number.
    s.kind = Some((1..=1000).collect());
    s.x = vec![0.0; 1000];
    s.y = vec![0.0; 1000];
    s.z = vec![0.0; 1000];
    s.lists[0].range = 0..1000;
    let spec = ColorSpec {
        by: ColorBy::Type,
        ..Default::default()
    };
    let Some(Legend::Swatches { entries, more, .. }) = spec.apply(&mut s).unwrap() else {
        panic!()
    };
    assert_eq!((entries.len(), more), (MAX_SWATCHES, 1000 - MAX_SWATCHES));
    assert_eq!(entries[1].0, "2 Al");
}

#[test]
fn legends_survive_their_metadata_string() {
    let swatches = Legend::Swatches {
        title: "type".into(),
        entries: vec![("1 \"Al\"".into(), [0.25, 0.5, 1.0])],
        more: 3,
    };
    for l in [ramp(), swatches] {
        assert_eq!(Legend::from_metadata(&l.to_metadata()), Ok(l));
    }
    assert!(Legend::from_metadata("{\"kind\":\"pie\"}")
        .unwrap_err()
        .contains("pie"));
    assert!(Legend::from_metadata("nope").is_err());
}

/// A fixture of the particle reader's tests.
fn text_fixture(name: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../ndfi-particles/tests/data/text")
        .join(name)
}

/// A swatch legend's entries: label and linear RGB.
type Swatches = Vec<(String, [f32; 3])>;

/// `--color-by element` of `s`: each particle's RGB, the legend's
/// swatches and how many it left out.
fn by_element(s: &ParticleSet) -> (Vec<[f32; 3]>, Swatches, usize) {
    let spec = ColorSpec {
        by: ColorBy::Element,
        ..Default::default()
    };
    let coloring = spec.colors(s).unwrap().unwrap();
    let rgb = coloring.colors.iter().map(|c| [c[0], c[1], c[2]]).collect();
    let Legend::Swatches {
        title,
        entries,
        more,
    } = coloring.legend
    else {
        panic!("{:?}", coloring.legend)
    };
    assert_eq!(title, "element");
    (rgb, entries, more)
}

fn swatch_list(entries: &[(&str, [f32; 3])]) -> Swatches {
    entries.iter().map(|(l, c)| (l.to_string(), *c)).collect()
}

#[test]
fn own_elements_colour_each_atom_and_an_unknown_symbol_grey() {
    // MDAnalysisTests 2.11.0 data/lammps/nomass_elemx.lammpstrj: atoms 1-5
    // are C, X, H, H, C, and X (a dummy) shares type 6 with both H.
    let path = text_fixture("nomass_elemx.lammpstrj");
    let s = ndfi_particles::read_path(&path, &Default::default()).unwrap();
    let (c, entries, _) = by_element(&s);
    let (carbon, hydrogen) = (element_color("C").unwrap(), element_color("H").unwrap());
    let grey = [srgb_to_linear(0x60 as f32 / 255.0); 3];
    assert_eq!(c, [carbon, grey, hydrogen, hydrogen, carbon]);
    assert_ne!(grey, carbon, "a dummy must not look like carbon");
    // By atomic number, the unknown symbol last.
    let expect = swatch_list(&[("H", hydrogen), ("C", carbon), ("X", grey)]);
    assert_eq!(entries, expect);
}

#[test]
fn a_consistent_element_column_colours_and_names_by_type_as_before() {
    // Every type names one element: the types carry them, an unknown label
    // keeps its type's palette colour, and no new note appears.
    let dump = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n4\nITEM: BOX BOUNDS pp pp pp\n\
                0 10\n0 10\n0 10\nITEM: ATOMS id type element x y z\n\
                2 2 O 2 2 2\n1 1 Al 1 1 1\n3 1 Al 3 3 3\n4 3 Xq 4 4 4\n";
    let s = ndfi_particles::lammps::parse(
        std::path::Path::new("oxide.dump"),
        dump.as_bytes(),
        &Default::default(),
    )
    .unwrap();
    assert!(s.elements.is_none());
    assert_eq!(s.kind.as_deref(), Some(&[1, 2, 1, 3][..]));
    assert_eq!(s.kind_labels.as_ref().unwrap(), &["Al", "O", "Xq"]);
    let keys: Vec<&str> = s.source.notes.iter().map(|(k, _)| k.as_str()).collect();
    assert_eq!(
        keys.join(", "),
        "timestep, boundary, box, value columns, positions, types, radius, order"
    );
    let (c, entries, more) = by_element(&s);
    let (al, o) = (element_color("Al").unwrap(), element_color("O").unwrap());
    assert_eq!(c, [al, o, al, type_color(3)]);
    let expect = swatch_list(&[("Al", al), ("O", o), ("Xq", type_color(3))]);
    assert_eq!((entries, more), (expect, 0));
}
