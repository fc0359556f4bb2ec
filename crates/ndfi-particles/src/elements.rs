//! The chemical elements ndfi knows by symbol: one table of each element's
//! colour (Jmol's CPK scheme) and van der Waals radius, which the colour
//! choice `--color-by element` and the readers of element-labelled files
//! (PDB, mmCIF, GROMACS, a LAMMPS `element` column) share.
//!
//! Radii are Alvarez's, in Å: S. Alvarez, "A cartography of the van der
//! Waals territories", Dalton Trans. 42 (2013) 8617–8636, Table 1 (the
//! radius of each element's most probable contact distance).

/// One element: its symbol, Jmol's sRGB colour and its radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Element {
    pub symbol: &'static str,
    /// Jmol's CPK colour, sRGB `0xRRGGBB`.
    pub jmol: u32,
    /// Van der Waals radius in Å (Alvarez 2013).
    pub vdw: f32,
}

const fn el(symbol: &'static str, jmol: u32, vdw: f32) -> Element {
    Element { symbol, jmol, vdw }
}

/// The elements MD and structural-biology datasets commonly hold.
pub const ELEMENTS: [Element; 58] = [
    el("H", 0xFFFFFF, 1.2),
    el("He", 0xD9FFFF, 1.43),
    el("Li", 0xCC80FF, 2.12),
    el("Be", 0xC2FF00, 1.98),
    el("B", 0xFFB5B5, 1.91),
    el("C", 0x909090, 1.77),
    el("N", 0x3050F8, 1.66),
    el("O", 0xFF0D0D, 1.5),
    el("F", 0x90E050, 1.46),
    el("Ne", 0xB3E3F5, 1.58),
    el("Na", 0xAB5CF2, 2.5),
    el("Mg", 0x8AFF00, 2.51),
    el("Al", 0xBFA6A6, 2.25),
    el("Si", 0xF0C8A0, 2.19),
    el("P", 0xFF8000, 1.9),
    el("S", 0xFFFF30, 1.89),
    el("Cl", 0x1FF01F, 1.82),
    el("Ar", 0x80D1E3, 1.83),
    el("K", 0x8F40D4, 2.73),
    el("Ca", 0x3DFF00, 2.62),
    el("Sc", 0xE6E6E6, 2.58),
    el("Ti", 0xBFC2C7, 2.46),
    el("V", 0xA6A6AB, 2.42),
    el("Cr", 0x8A99C7, 2.45),
    el("Mn", 0x9C7AC7, 2.45),
    el("Fe", 0xE06633, 2.44),
    el("Co", 0xF090A0, 2.4),
    el("Ni", 0x50D050, 2.4),
    el("Cu", 0xC88033, 2.38),
    el("Zn", 0x7D80B0, 2.39),
    el("Ga", 0xC28F8F, 2.32),
    el("Ge", 0x668F8F, 2.29),
    el("As", 0xBD80E3, 1.88),
    el("Se", 0xFFA100, 1.82),
    el("Br", 0xA62929, 1.86),
    el("Kr", 0x5CB8D1, 2.25),
    el("Rb", 0x702EB0, 3.21),
    el("Sr", 0x00FF00, 2.84),
    el("Y", 0x94FFFF, 2.75),
    el("Zr", 0x94E0E0, 2.52),
    el("Nb", 0x73C2C9, 2.56),
    el("Mo", 0x54B5B5, 2.45),
    el("Ag", 0xC0C0C0, 2.53),
    el("Cd", 0xFFD98F, 2.49),
    el("In", 0xA67573, 2.43),
    el("Sn", 0x668080, 2.42),
    el("Sb", 0x9E63B5, 2.47),
    el("Te", 0xD47A00, 1.99),
    el("I", 0x940094, 2.04),
    el("Xe", 0x429EB0, 2.06),
    el("Cs", 0x57178F, 3.48),
    el("Ba", 0x00C900, 3.03),
    el("W", 0x2194D6, 2.57),
    el("Pt", 0xD0D0E0, 2.29),
    el("Au", 0xFFD123, 2.32),
    el("Hg", 0xB8B8D0, 2.45),
    el("Pb", 0x575961, 2.6),
    el("U", 0x008FFF, 2.71),
];

/// The element of `symbol` (any letter case, surrounding blanks ignored).
pub fn element(symbol: &str) -> Option<&'static Element> {
    let s = symbol.trim();
    ELEMENTS.iter().find(|e| e.symbol.eq_ignore_ascii_case(s))
}

/// The element an atom name starts with, for files that name atoms but
/// state no element (GROMACS `.gro`): the first letter after any digits
/// (`CA` of an amino acid is its alpha carbon, `1HB` a hydrogen), except
/// for an ion, whose residue is named as the atom (`NA`/`NA`, `CL`/`CL`,
/// `ZN`/`ZN`): its name is the symbol.
pub fn element_of_atom_name(name: &str, residue: &str) -> Option<&'static Element> {
    let name = name.trim();
    if name.eq_ignore_ascii_case(residue.trim()) {
        let ion = name.trim_end_matches(['+', '-']);
        if let Some(e) = element(ion) {
            return Some(e);
        }
    }
    let first = name.trim_start_matches(|c: char| !c.is_ascii_alphabetic());
    element(first.get(..1)?)
}

/// Gives every particle of `set` whose element is known its van der Waals
/// radius (in Å), the others keeping theirs: its own element where the
/// set has one per particle ([`crate::ParticleSet::elements`]), else its
/// type's label. `false` (and nothing changed) when no symbol is an element.
pub fn radii_from_labels(set: &mut crate::ParticleSet) -> bool {
    let radii = match (&set.elements, &set.kind, &set.kind_labels) {
        (Some(e), _, _) => radii_of(set, &e.symbols, |i| Some(e.of[i] as usize)),
        (None, Some(kinds), Some(labels)) => {
            radii_of(set, labels, |i| (kinds[i] as usize).checked_sub(1))
        }
        _ => None,
    };
    let found = radii.is_some();
    if let Some(r) = radii {
        set.radius = Some(r);
    }
    found
}

/// Every particle's radius: that of `symbols[which(i)]` where it is an
/// element, else its own; `None` when no symbol is an element.
fn radii_of(
    set: &crate::ParticleSet,
    symbols: &[String],
    which: impl Fn(usize) -> Option<usize>,
) -> Option<Vec<f32>> {
    let radius_of: Vec<Option<f32>> = symbols.iter().map(|l| element(l).map(|e| e.vdw)).collect();
    if radius_of.iter().all(Option::is_none) {
        return None;
    }
    let radii = (0..set.len())
        .map(|i| {
            // Lists may not be laid out yet: their radius, else the default.
            let own = || match &set.radius {
                Some(r) => r[i],
                None => set
                    .lists
                    .iter()
                    .find(|l| l.range.contains(&i))
                    .map_or(crate::DEFAULT_RADIUS, |l| l.radius),
            };
            which(i)
                .and_then(|k| radius_of.get(k).copied().flatten())
                .unwrap_or_else(own)
        })
        .collect();
    Some(radii)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn symbols_radii_and_atom_names() {
        assert_eq!(element("fe").unwrap().vdw, 2.44);
        assert_eq!(element(" O ").unwrap().jmol, 0xFF0D0D);
        assert!(element("Xx").is_none());
        let sym = |n: &str, r: &str| element_of_atom_name(n, r).map(|e| e.symbol);
        assert_eq!(sym("CA", "ALA"), Some("C"));
        assert_eq!(sym("NA", "NA"), Some("Na"));
        assert_eq!(sym("CL-", "CL-"), Some("Cl"));
        assert_eq!(sym("OW", "SOL"), Some("O"));
        assert_eq!(sym("1HB", "ALA"), Some("H"));
        assert_eq!(sym("HW2", "SOL"), Some("H"));
        assert_eq!(sym("42", "X"), None);
        // Every symbol once.
        for (i, e) in ELEMENTS.iter().enumerate() {
            assert!(ELEMENTS[..i].iter().all(|o| o.symbol != e.symbol));
            assert!(e.vdw > 1.0 && e.vdw < 4.0);
        }
    }
}
