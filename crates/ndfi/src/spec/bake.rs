//! [`BakeSpec`]: the bake's user-facing options and their defaults, one
//! definition for every front end that bakes (`ndfi bake`, its MPI job,
//! `ndfi view DATA --bake-res W`, Python's `ndfi.bake`), so that the same
//! numbers write the same file wherever they are given.

use super::options::{field, Choice, OptionDef, Options, SpecError};
use super::parse::one_of;
use crate::color::Legend;
use crate::math::NormalMapping;
use crate::ndf::{BakeParams, Dtype, Repr};
use crate::raycast::{AoMethod, AoParams, ColorSource, DEFAULT_AO_RAYS};

/// What a user chooses of a bake. [`BakeParams`] adds what the data decides
/// (its colours, its name, its legend): [`BakeSpec::params`].
#[derive(Clone, Debug, PartialEq)]
pub struct BakeSpec {
    /// `--res`: imposter side `W` at level 0.
    pub res: u32,
    /// `--views`: `V×V` octahedral view cells.
    pub views: u32,
    /// `--bins`: `B×B` normal bins a pixel.
    pub bins: u32,
    /// `--spp`: `S×S` samples a pixel.
    pub spp: u32,
    pub mapping: NormalMapping,
    /// `--hemisphere`: views over the upper hemisphere only.
    pub hemisphere: bool,
    pub repr: Repr,
    pub dtype: Dtype,
    /// `--no-colors`: bake white whatever the particles' colours.
    pub no_colors: bool,
    /// `--ao`: ambient occlusion sums and how they are estimated (`None`:
    /// off), with `--ao-rays` and `--ao-distance`.
    pub ao: AoSpec,
}

/// The ambient occlusion a user asks for (`--ao off|rays|fast`,
/// `--ao-rays N`, `--ao-distance D`), one definition for every command
/// that draws or bakes (docs/design.md §4.10).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AoSpec {
    pub method: Option<AoMethod>,
    pub rays: u32,
    /// `D`, unbounded by default.
    pub distance: f32,
}

impl Default for AoSpec {
    /// Off: occlusion changes what the ambient and environment terms of an
    /// image mean, and the reference costs `N` rays a sample, so a user asks
    /// for it (docs/design.md §4.10).
    fn default() -> Self {
        AoSpec {
            method: None,
            rays: DEFAULT_AO_RAYS,
            distance: f32::INFINITY,
        }
    }
}

impl AoSpec {
    /// The checked parameters, `None` when off.
    pub fn params(&self) -> Result<Option<AoParams>, SpecError> {
        let Some(method) = self.method else {
            return Ok(None);
        };
        let p = AoParams {
            method,
            rays: self.rays,
            distance: self.distance,
        };
        p.validate().map_err(SpecError::Invalid)?;
        Ok(Some(p))
    }
}

/// `--ao`'s value: `off`, `rays` or `fast`.
pub fn parse_ao(s: &str) -> Result<Option<AoMethod>, String> {
    if s == "off" {
        return Ok(None);
    }
    AoMethod::from_name(s).map(Some).ok_or_else(|| {
        let names: Vec<&str> = AoMethod::ALL.iter().map(|m| m.name()).collect();
        format!("not one of off, {}", names.join(", "))
    })
}

/// `--ao-rays`'s value: a whole number of rays, at least 1.
pub fn parse_ao_rays(s: &str) -> Result<u32, String> {
    match s.parse::<u32>() {
        Ok(n) if (1..=crate::raycast::MAX_AO_RAYS).contains(&n) => Ok(n),
        _ => Err(format!(
            "not a whole number of rays in 1..={}",
            crate::raycast::MAX_AO_RAYS
        )),
    }
}

/// `--ao-distance`'s value: a positive distance in the data's units, or
/// `inf`.
pub fn parse_ao_distance(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(d) if d > 0.0 => Ok(d),
        _ => Err("not a positive distance (or inf)".into()),
    }
}

impl Default for BakeSpec {
    /// The library's numbers ([`BakeParams::default`]: W 256, V 8, B 8, S 4,
    /// equal-area bins), stored in the exact sparse form, the particles'
    /// colours kept.
    fn default() -> Self {
        let p = BakeParams::default();
        BakeSpec {
            res: p.res,
            views: p.views,
            bins: p.bins,
            spp: p.spp,
            mapping: p.mapping,
            hemisphere: p.hemisphere,
            // Lossless and 20–60× smaller than dense f32 (docs/design.md §5.1.1).
            repr: Repr::Sparse,
            dtype: p.dtype,
            no_colors: false,
            ao: AoSpec::default(),
        }
    }
}

impl BakeSpec {
    /// How `set`'s colours reach the bake: [`ColorSource::of`], off with
    /// `--no-colors`.
    pub fn colors<'a>(&self, set: &'a crate::particles::ParticleSet) -> ColorSource<'a> {
        ColorSource::of(set, !self.no_colors)
    }

    /// The parameters of a bake of particles coloured as `colors` says
    /// ([`Self::colors`]): per-bin colour sums where colours vary, a tint
    /// where one colour is every particle's (docs/design.md §3.9). `source`
    /// names the data file in the metadata; `legend` is its colouring's,
    /// kept only where the colours are baked.
    pub fn params(
        &self,
        colors: &ColorSource<'_>,
        source: &std::path::Path,
        legend: Option<&Legend>,
    ) -> Result<BakeParams, SpecError> {
        let color = matches!(colors, ColorSource::Particles(_));
        // What the baked colours mean: the sums' colouring, or the tint's.
        let colored = !matches!(colors, ColorSource::White);
        Ok(BakeParams {
            res: self.res,
            views: self.views,
            hemisphere: self.hemisphere,
            bins: self.bins,
            spp: self.spp,
            mapping: self.mapping,
            dtype: self.dtype,
            repr: self.repr,
            color,
            source: source
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            // For `ndfi shade --legend`; only what the baked colours mean.
            color_legend: legend.filter(|_| colored).map(Legend::to_metadata),
            tint: colors.tint(),
            ao: self.ao.params()?,
        })
    }
}

/// `--mapping`'s value.
pub fn parse_mapping(s: &str) -> Result<NormalMapping, String> {
    NormalMapping::from_name(s).ok_or_else(|| {
        format!(
            "not one of {}",
            NormalMapping::ALL.map(NormalMapping::name).join(", ")
        )
    })
}

/// `--repr`'s value.
pub fn parse_repr(s: &str) -> Result<Repr, String> {
    Repr::from_name(s).ok_or_else(|| format!("not one of {}", Repr::ALL.map(Repr::name).join(", ")))
}

/// `--dtype`'s value.
pub fn parse_dtype(s: &str) -> Result<Dtype, String> {
    one_of(&Dtype::ALL, Dtype::arg, s)
}

fn ao_choices() -> Vec<Choice> {
    let mut c = vec![("off", None)];
    c.extend(AoMethod::ALL.map(|m| (m.name(), None)));
    c
}

impl Options for AoSpec {
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value(
            "--ao",
            "off|rays|fast",
            "Ambient occlusion: off; rays (the reference: --ao-rays stratified cosine rays per \
             sample, deterministic); or fast (each particle's visibility precomputed once from \
             orthographic splats, then looked up per sample). It darkens the ambient and \
             environment light of what is hidden, never the direct lights. Off by default: it \
             changes what those terms mean, and rays cost N rays a sample.",
        )
        .default("off")
        .choices(ao_choices),
        OptionDef::value("--ao-rays", "N", "Rays per sample of --ao rays.").default("16"),
        OptionDef::value(
            "--ao-distance",
            "D",
            "Spheres farther than D (data units) along a ray do not occlude (default: unbounded).",
        )
        .default("inf")
        .signed(),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        match name {
            "--ao" => self.method = field(name, value, parse_ao)?,
            "--ao-rays" => self.rays = field(name, value, parse_ao_rays)?,
            "--ao-distance" => self.distance = field(name, value, parse_ao_distance)?,
            _ => return Ok(false),
        }
        Ok(true)
    }
}

fn mapping_choices() -> Vec<Choice> {
    NormalMapping::ALL
        .map(|m| (m.name(), Some(m.help())))
        .to_vec()
}

/// A `--repr` value's help line.
pub fn repr_help(r: Repr) -> Option<&'static str> {
    Some(match r {
        Repr::Dense => "every bin of every pixel in --dtype (numpy loads each level as one array)",
        Repr::Sparse => {
            "only the non-zero bins, as exact integer counts in CSR form: lossless, \
             shades to the same bits, typically 20-60× smaller than dense f32"
        }
    })
}

fn repr_choices() -> Vec<Choice> {
    Repr::ALL.map(|r| (r.name(), repr_help(r))).to_vec()
}

fn dtype_choices() -> Vec<Choice> {
    Dtype::ALL.map(|d| (d.arg(), None)).to_vec()
}

/// A whole number, within [`BakeParams::validate`]'s ranges (checked there).
fn count(v: &str) -> Result<u32, String> {
    v.parse().map_err(|_| "not a whole number".to_string())
}

impl Options for BakeSpec {
    /// The bake's own options; [`BakeSpec::set`] also takes [`AoSpec`]'s
    /// (front ends declare those once, as [`AoSpec`]'s).
    const OPTIONS: &'static [OptionDef] = &[
        OptionDef::value("--res", "W", "Imposter side W in pixels at mip level 0.").default("256"),
        OptionDef::value("--views", "V", "V: V×V octahedral view directions over the sphere.")
            .default("8"),
        OptionDef::value("--bins", "B", "B: B×B normal bins per pixel.").default("8"),
        OptionDef::value("--spp", "S", "S: S×S stratified samples per pixel.").default("4"),
        OptionDef::value(
            "--mapping",
            "MAPPING",
            "Normal-bin mapping (equal-area shades closer to the ground truth at B ≥ 8: docs/eval, E2).",
        )
        .default("equal-area")
        .choices(mapping_choices),
        OptionDef::flag(
            "--hemisphere",
            "Bake only the upper hemisphere of view directions (z ≥ 0).",
        ),
        OptionDef::value(
            "--repr",
            "REPR",
            "How the file stores the histograms (docs/design.md §5).",
        )
        .default("sparse")
        .choices(repr_choices),
        OptionDef::value(
            "--dtype",
            "DTYPE",
            "Value type of a dense file's histograms, and of a sparse file's colour sums \
             (sparse counts are exact integers).",
        )
        .default("f32")
        .choices(dtype_choices),
        OptionDef::flag(
            "--no-colors",
            "Bake no colour even if the particles differ in colour (by default such data gets \
             per-bin albedo sums beside the counts, 4× the size; one colour for every particle \
             is recorded as a tint, not baked per bin).",
        ),
    ];

    fn set(&mut self, name: &str, value: &str) -> Result<bool, SpecError> {
        let v = value;
        match name {
            "--res" => self.res = field(name, v, count)?,
            "--views" => self.views = field(name, v, count)?,
            "--bins" => self.bins = field(name, v, count)?,
            "--spp" => self.spp = field(name, v, count)?,
            "--mapping" => self.mapping = field(name, v, parse_mapping)?,
            "--repr" => self.repr = field(name, v, parse_repr)?,
            "--dtype" => self.dtype = field(name, v, parse_dtype)?,
            _ => return self.ao.set(name, value),
        }
        Ok(true)
    }

    fn set_flag(&mut self, name: &str) -> bool {
        match name {
            "--hemisphere" => self.hemisphere = true,
            "--no-colors" => self.no_colors = true,
            _ => return false,
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::particles::{ListInfo, ParticleSet};

    fn set_of(colors: &[[f32; 4]]) -> ParticleSet {
        let mut s = ParticleSet::from_positions(&vec![[0.0; 3]; colors.len()], 1.0);
        s.color = Some(colors.to_vec());
        s
    }

    #[test]
    fn every_option_parses_as_the_cli_reads_it_and_bad_values_say_why() {
        let mut s = BakeSpec::default();
        for (name, value) in [
            ("--res", "64"),
            ("--views", "3"),
            ("--bins", "6"),
            ("--spp", "2"),
            ("--mapping", "disc"),
            ("--repr", "dense"),
            ("--dtype", "f16"),
        ] {
            assert_eq!(s.set(name, value), Ok(true), "{name}");
        }
        assert!(s.set_flag("--hemisphere") && s.set_flag("--no-colors"));
        let want = BakeSpec {
            res: 64,
            views: 3,
            bins: 6,
            spp: 2,
            mapping: NormalMapping::Disc,
            hemisphere: true,
            repr: Repr::Dense,
            dtype: Dtype::F16,
            no_colors: true,
            ao: AoSpec::default(),
        };
        assert_eq!(s, want);
        assert_eq!(s.set("--albedo", "1"), Ok(false));
        assert!(!s.set_flag("--res"));
        let e = s.set("--repr", "csr").unwrap_err();
        assert!(
            e.to_string().contains("--repr csr") && e.to_string().contains("dense, sparse"),
            "{e}"
        );
        assert!(s
            .set("--res", "-1")
            .unwrap_err()
            .to_string()
            .contains("whole number"));
    }

    /// One colour is a tint, colours that vary are per-bin sums, and
    /// `--no-colors` is white: the rule of docs/design.md §3.9.
    #[test]
    fn colours_become_sums_only_where_they_vary() {
        let spec = BakeSpec::default();
        let src = std::path::Path::new("/data/run.mmpld");
        let red = [0.8, 0.1, 0.1, 1.0];
        let params =
            |set: &ParticleSet, spec: &BakeSpec| spec.params(&spec.colors(set), src, None).unwrap();
        let uniform = params(&set_of(&[red, red]), &spec);
        assert!(!uniform.color && uniform.tint == [0.8, 0.1, 0.1]);
        assert_eq!(uniform.source, "run.mmpld");
        let varying = params(&set_of(&[red, [0.1, 0.1, 0.8, 1.0]]), &spec);
        assert!(varying.color && varying.tint == [1.0; 3]);
        // Two lists of one colour are uniform; a white file is plain.
        let mut lists = set_of(&[red, red]);
        lists.color = None;
        lists.lists = (0..2)
            .map(|i| ListInfo {
                range: i..i + 1,
                radius: 1.0,
                color: Some(red),
                description: String::new(),
                stated_bbox: None,
            })
            .collect();
        assert!(!params(&lists, &spec).color && params(&lists, &spec).tint[0] == 0.8);
        let white = params(&set_of(&[[1.0; 4]; 3]), &spec);
        assert!(!white.color && white.tint == [1.0; 3]);
        let off = BakeSpec {
            no_colors: true,
            ..BakeSpec::default()
        };
        let plain = params(&set_of(&[red, [0.0, 0.0, 1.0, 1.0]]), &off);
        assert!(!plain.color && plain.tint == [1.0; 3]);
        assert!(uniform.validate().is_ok() && varying.validate().is_ok());
    }
}
