//! Synthetic datasets: the micro-geometry spheres of thesis Fig. 3.5, the
//! radially brushed disc of Fig. 4.3, a laser-ablation stand-in slab (§1.3) and a
//! uniform gas.
//!
//! Every generator computes each particle's position from its index alone (and,
//! where it is random, from `SplitMix64::stream(seed, index)`), writing in
//! parallel into pre-sized arrays. The output is therefore bit-identical for a
//! given kind and seed whatever the thread count, and peak memory is the
//! particle data itself.
//!
//! Units: the spheres, disc and gas are in arbitrary units (default radius 1);
//! the slab is in Ångström.

mod disc;
mod gas;
mod rings;
mod shell;
mod slab;

use std::fmt;

use rayon::prelude::*;

use crate::{ListInfo, ParticleSet, SourceInfo};

pub use disc::GrooveDisc;
pub use gas::Gas;
pub use shell::{Micro, SphereShell};
pub use slab::ShockSlab;

/// A synthetic dataset and its parameters.
#[derive(Clone, Debug, PartialEq)]
pub enum SynthKind {
    SphereShell(SphereShell),
    GrooveDisc(GrooveDisc),
    ShockSlab(ShockSlab),
    Gas(Gas),
}

/// The CLI names of the generators, each with a one-line description.
pub const NAMES: &[(&str, &str)] = &[
    (
        "sphere-smooth",
        "sphere shell of particles, smooth surface (Fig. 3.5)",
    ),
    (
        "sphere-checker",
        "sphere shell with raised/lowered checkerboard patches",
    ),
    (
        "sphere-sawtooth",
        "sphere shell with asymmetric saw-tooth ramps along longitude",
    ),
    (
        "sphere-vgroove",
        "sphere shell with symmetric V-grooves along longitude",
    ),
    (
        "groove-disc",
        "flat disc with radial V-grooves, 'brushed metal' (Fig. 4.3)",
    ),
    (
        "slab",
        "FCC aluminium slab with a shock band and an ablation crown (Å)",
    ),
    ("gas", "uniform random cloud in a box"),
];

/// Why a generator request was refused.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SynthError {
    #[error("unknown synthetic dataset `{name}`; known: {}", known_names())]
    UnknownName { name: String },
    #[error("{n} particles exceed the limit of {limit}")]
    TooMany { n: usize, limit: u64 },
}

fn known_names() -> String {
    NAMES.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ")
}

impl SynthKind {
    /// The kind named `name` (one of [`NAMES`]) with about `n` particles and
    /// default values for every other parameter. `n` is checked against
    /// [`crate::Limits::default`], so a typo cannot ask for terabytes.
    pub fn parse(name: &str, n: usize) -> Result<SynthKind, SynthError> {
        let limit = crate::Limits::default().max_particles;
        if n as u64 > limit {
            return Err(SynthError::TooMany { n, limit });
        }
        let sphere = |micro| Ok(SynthKind::SphereShell(SphereShell::new(micro, n)));
        match name {
            "sphere-smooth" => sphere(Micro::Smooth),
            "sphere-checker" => sphere(Micro::Checkerboard),
            "sphere-sawtooth" => sphere(Micro::SawTooth),
            "sphere-vgroove" => sphere(Micro::VGroove),
            "groove-disc" => Ok(SynthKind::GrooveDisc(GrooveDisc::new(n))),
            "slab" => Ok(SynthKind::ShockSlab(ShockSlab::new(n))),
            "gas" => Ok(SynthKind::Gas(Gas::new(n))),
            _ => Err(SynthError::UnknownName { name: name.into() }),
        }
    }

    /// The CLI name of this kind (inverse of [`SynthKind::parse`]).
    pub fn name(&self) -> &'static str {
        match self {
            SynthKind::SphereShell(s) => match s.micro {
                Micro::Smooth => "sphere-smooth",
                Micro::Checkerboard => "sphere-checker",
                Micro::SawTooth => "sphere-sawtooth",
                Micro::VGroove => "sphere-vgroove",
            },
            SynthKind::GrooveDisc(_) => "groove-disc",
            SynthKind::ShockSlab(_) => "slab",
            SynthKind::Gas(_) => "gas",
        }
    }

    /// Generates the dataset. The spheres and the disc are regular layouts and
    /// ignore `seed` (it is still recorded); the slab and the gas depend on it.
    pub fn generate(&self, seed: u64) -> ParticleSet {
        generate(self, seed)
    }
}

impl fmt::Display for SynthKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Generates `kind` with `seed`; see [`SynthKind::generate`].
pub fn generate(kind: &SynthKind, seed: u64) -> ParticleSet {
    let mut set = match kind {
        SynthKind::SphereShell(s) => s.build(),
        SynthKind::GrooveDisc(d) => d.build(),
        SynthKind::ShockSlab(s) => s.build(seed),
        SynthKind::Gas(g) => g.build(seed),
    };
    set.source.notes.splice(
        0..0,
        [
            ("generator".to_string(), kind.name().to_string()),
            ("seed".to_string(), seed.to_string()),
            ("parameters".to_string(), format!("{kind:?}")),
        ],
    );
    set
}

/// One logical part of a generated set: a contiguous list of particles.
struct Part {
    name: &'static str,
    len: usize,
    radius: f32,
}

impl Part {
    /// The two lists of a ring layout: the surface layer over its backing
    /// layer, both of one particle radius.
    fn layers(surface: usize, backing: usize, radius: f32) -> [Part; 2] {
        [
            Part {
                name: "surface layer",
                len: surface,
                radius,
            },
            Part {
                name: "backing layer",
                len: backing,
                radius,
            },
        ]
    }
}

/// Particles per parallel work item: large enough to amortise scheduling, small
/// enough to balance two to many cores.
const CHUNK: usize = 1 << 15;

/// Builds a set from its parts, in order, computing particle `i`'s position as
/// `at(i)`. With `kinds`, particles of part `k` get type `k + 1`. `notes` are
/// derived facts (spacing, counts) for `ndfi info`.
fn assemble(
    parts: &[Part],
    kinds: bool,
    notes: Vec<(String, String)>,
    at: impl Fn(usize) -> [f32; 3] + Sync,
) -> ParticleSet {
    let n: usize = parts.iter().map(|p| p.len).sum();
    // Zeroed allocation maps pages lazily: each page is touched once, by the
    // thread that fills it.
    let (mut x, mut y, mut z) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
    x.par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(z.par_chunks_mut(CHUNK))
        .enumerate()
        .for_each(|(c, ((xs, ys), zs))| {
            let base = c * CHUNK;
            for (k, ((x, y), z)) in xs.iter_mut().zip(ys).zip(zs).enumerate() {
                [*x, *y, *z] = at(base + k);
            }
        });
    let mut lists = Vec::with_capacity(parts.len());
    let mut start = 0;
    for p in parts {
        lists.push(ListInfo {
            range: start..start + p.len,
            radius: p.radius,
            color: None,
            description: format!("synthetic {}", p.name),
            stated_bbox: None,
        });
        start += p.len;
    }
    let kind = kinds.then(|| {
        let mut kind = vec![0u32; n];
        for (k, l) in lists.iter().enumerate() {
            kind[l.range.clone()]
                .par_iter_mut()
                .for_each(|t| *t = k as u32 + 1);
        }
        kind
    });
    ParticleSet {
        x,
        y,
        z,
        radius: None,
        color: None,
        intensity: None,
        kind,
        kind_labels: None,
        elements: None,
        column: None,
        lists,
        source: SourceInfo {
            format: "synthetic".into(),
            version: None,
            frames: 1,
            frame: 0,
            stated_bbox: None,
            notes,
            value_columns: Vec::new(),
        },
    }
}

/// `(key, value)` note with a formatted value.
fn note(key: &str, value: impl fmt::Display) -> (String, String) {
    (key.to_string(), value.to_string())
}

/// Triangle wave on `t` with period 1: 0 at integers, peak 1 at one half.
#[inline]
fn triangle(t: f64) -> f64 {
    1.0 - (2.0 * (t - t.floor()) - 1.0).abs()
}
