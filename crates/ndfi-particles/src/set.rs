use std::borrow::Cow;
use std::ops::Range;
use std::path::Path;

use ndfi_math::Vec3;

use crate::error::{Location, ParticleError, Result};

/// One list of particles as it appeared in the source (an MMPLD particle list,
/// or the whole of a LAMMPS/XYZ frame). Its particles are the contiguous range
/// `range` of the set, so merging lists never loses where a particle came from.
#[derive(Clone, Debug, PartialEq)]
pub struct ListInfo {
    pub range: Range<usize>,
    /// Radius of every particle of the list that has no per-particle radius.
    pub radius: f32,
    /// Colour shared by the whole list (linear RGBA in [0,1]), if the list has one.
    pub color: Option<[f32; 4]>,
    /// How the list was stored, e.g. `FLOAT_XYZ / NONE`.
    pub description: String,
    /// Bounding box the file states for this list (MMPLD 1.3), as written.
    pub stated_bbox: Option<[f32; 6]>,
}

/// What file a set came from and how it was laid out, for `ndfi info`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SourceInfo {
    /// Format name, e.g. `MMPLD`, `LAMMPS dump`, `XYZ`.
    pub format: String,
    /// Format version as the file states it, e.g. `1.3 (103)`.
    pub version: Option<String>,
    /// Number of frames or timesteps in the file.
    pub frames: usize,
    /// The frame that was read (0-based).
    pub frame: usize,
    /// Bounding box the file header states, as written (min xyz, max xyz).
    pub stated_bbox: Option<[f32; 6]>,
    /// Format-specific facts worth showing (`key`, `value`).
    pub notes: Vec<(String, String)>,
    /// The per-particle value columns of a text file (`--color-by NAME`
    /// may pick one), from its header, whether read or not.
    pub value_columns: Vec<String>,
}

/// The bounding sphere that frames every view (docs/design.md §2): centre of the
/// axis-aligned box around all spheres, radii included, and the smallest radius
/// about that centre that contains every sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundingSphere {
    pub center: Vec3,
    pub radius: f64,
}

/// The thesis's scales (§1.4), by particles per pixel footprint: micro below
/// 1, meso from 1 to 10, macro from 10 up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    Micro,
    Meso,
    Macro,
}

impl Scale {
    pub fn of(particles_per_pixel: f64) -> Scale {
        if particles_per_pixel < 1.0 {
            Scale::Micro
        } else if particles_per_pixel < 10.0 {
            Scale::Meso
        } else {
            Scale::Macro
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Scale::Micro => "micro",
            Scale::Meso => "meso",
            Scale::Macro => "macro",
        }
    }
}

/// One per-particle column of a text file, kept for colouring
/// (`--color-by NAME`, [`crate::ReadOptions::column`]): readers keep only the
/// column asked for, never every extra column.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ValueColumn {
    /// The column's name as the file spells it (`c_pe`, `forces[2]`).
    pub name: String,
    /// One finite value per particle.
    pub values: Vec<f32>,
}

/// Each particle's own element symbol, where a file names one per atom and
/// a type holds atoms of several elements (one LAMMPS type for `H` and the
/// dummy `X`), so the type's label cannot name it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Elements {
    /// The symbols as the file spells them, each once (a symbol the
    /// element table lacks, such as `X`, included).
    pub symbols: Vec<String>,
    /// Each particle's symbol, as an index into `symbols`.
    pub of: Vec<u32>,
}

impl Elements {
    /// The symbol of particle `i`.
    pub fn symbol(&self, i: usize) -> &str {
        &self.symbols[self.of[i] as usize]
    }

    /// The index of `symbol`, added if new.
    fn index(&mut self, symbol: &str) -> u32 {
        match self.symbols.iter().position(|s| s == symbol) {
            Some(i) => i as u32,
            None => {
                self.symbols.push(symbol.to_string());
                self.symbols.len() as u32 - 1
            }
        }
    }

    /// The elements of a set that has none of its own: each particle's
    /// type label, or `""` (no element) where its type has none.
    fn of_types(from: &ParticleSet) -> Elements {
        let mut e = Elements::default();
        let labels = from.kind_labels.as_deref().unwrap_or_default();
        // Index 0 stands for a type without a label.
        let none = e.index("");
        let by_type: Vec<u32> = labels.iter().map(|l| e.index(l)).collect();
        e.of = match &from.kind {
            Some(kinds) => kinds
                .iter()
                .map(|&t| {
                    let t = (t as usize).checked_sub(1);
                    t.and_then(|t| by_type.get(t)).copied().unwrap_or(none)
                })
                .collect(),
            None => vec![none; from.len()],
        };
        e
    }

    /// Appends `other`'s particles, renumbering its symbols into ours.
    fn extend(&mut self, other: Elements) {
        let to: Vec<u32> = other.symbols.iter().map(|s| self.index(s)).collect();
        self.of.extend(other.of.iter().map(|&i| to[i as usize]));
    }
}

/// Particles as a structure of arrays. Optional attributes are either present
/// for every particle or absent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleSet {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    /// Per-particle radii; when absent each particle has its list's radius.
    pub radius: Option<Vec<f32>>,
    /// Per-particle linear RGBA in [0,1].
    pub color: Option<Vec<[f32; 4]>>,
    /// Per-particle scalar intensity (MMPLD FLOAT_I / DOUBLE_I).
    pub intensity: Option<Vec<f32>>,
    /// Per-particle atom type (LAMMPS `type`, XYZ element index).
    pub kind: Option<Vec<u32>>,
    /// The label of type `t` at index `t − 1` (an element symbol, where the
    /// file named the types: XYZ species, a LAMMPS `element` column). A
    /// type whose atoms name several elements is labelled with them all,
    /// sorted and joined by `/` (`H/X`), and its atoms' own are in
    /// [`Self::elements`].
    pub kind_labels: Option<Vec<String>>,
    /// Each particle's own element, only where a type holds several
    /// (otherwise `kind_labels` names every particle's element). Radii and
    /// `--color-by element` then follow the particle, not its type.
    pub elements: Option<Elements>,
    /// The per-particle column asked for with [`crate::ReadOptions::column`].
    pub column: Option<ValueColumn>,
    pub lists: Vec<ListInfo>,
    pub source: SourceInfo,
}

impl ParticleSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A single-list set with one global radius.
    pub fn from_positions(positions: &[[f32; 3]], radius: f32) -> Self {
        let mut s = ParticleSet::new();
        s.reserve(positions.len());
        for p in positions {
            s.x.push(p[0]);
            s.y.push(p[1]);
            s.z.push(p[2]);
        }
        s.lists.push(ListInfo {
            range: 0..positions.len(),
            radius,
            color: None,
            description: "positions".into(),
            stated_bbox: None,
        });
        s
    }

    pub fn reserve(&mut self, n: usize) {
        self.x.reserve(n);
        self.y.reserve(n);
        self.z.reserve(n);
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    #[inline]
    pub fn position(&self, i: usize) -> [f32; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    /// The list a particle belongs to.
    pub fn list_of(&self, i: usize) -> usize {
        self.lists.partition_point(|l| l.range.end <= i)
    }

    /// Radius of particle `i`: its own, or its list's.
    pub fn radius_of(&self, i: usize) -> f32 {
        match &self.radius {
            Some(r) => r[i],
            None => self.lists[self.list_of(i)].radius,
        }
    }

    /// All radii as one slice (borrowed when stored per particle).
    pub fn radii(&self) -> Cow<'_, [f32]> {
        match &self.radius {
            Some(r) => Cow::Borrowed(r),
            None => {
                let mut out = Vec::with_capacity(self.len());
                for l in &self.lists {
                    out.resize(l.range.end, l.radius);
                }
                out.resize(self.len(), self.lists.last().map_or(0.0, |l| l.radius));
                Cow::Owned(out)
            }
        }
    }

    /// Colour of particle `i`: its own, its list's, or opaque white.
    pub fn color_of(&self, i: usize) -> [f32; 4] {
        match &self.color {
            Some(c) => c[i],
            None => self.lists[self.list_of(i)].color.unwrap_or([1.0; 4]),
        }
    }

    /// Whether any particle carries a colour (its own or its list's).
    pub fn has_colors(&self) -> bool {
        self.color.is_some() || self.lists.iter().any(|l| l.color.is_some())
    }

    /// The one linear RGB colour every particle has ([`Self::color_of`],
    /// opacity aside: particles are opaque), or `None` where colours vary.
    /// The rule every renderer follows (docs/design.md §3.9): one colour for
    /// all is a tint multiplied in at shading time; only colours that vary
    /// are worth per-bin sums (4× an NDF's size and much of its time).
    pub fn uniform_color(&self) -> Option<[f32; 3]> {
        let rgb = |c: [f32; 4]| [c[0], c[1], c[2]];
        match &self.color {
            Some(c) => uniform_rgb(c.iter().map(|&c| rgb(c))),
            None => uniform_rgb(
                self.lists
                    .iter()
                    .filter(|l| !l.range.is_empty())
                    .map(|l| rgb(l.color.unwrap_or([1.0; 4]))),
            ),
        }
    }

    /// Whether particles differ in colour: [`Self::uniform_color`] is none.
    pub fn has_varying_colors(&self) -> bool {
        self.uniform_color().is_none()
    }

    /// Every particle's linear RGB albedo, [`Self::color_of`] without its
    /// opacity (particles are opaque): what the renderers tint with.
    pub fn albedos(&self) -> Vec<[f32; 3]> {
        (0..self.len())
            .map(|i| {
                let c = self.color_of(i);
                [c[0], c[1], c[2]]
            })
            .collect()
    }

    /// Stores every particle's radius explicitly (e.g. before per-type radii are applied).
    pub fn materialize_radii(&mut self) {
        if self.radius.is_none() {
            self.radius = Some(self.radii().into_owned());
        }
    }

    /// Sets every particle's radius to `r` (keeps list structure).
    pub fn set_global_radius(&mut self, r: f32) {
        self.radius = None;
        for l in &mut self.lists {
            l.radius = r;
        }
    }

    /// Appends `other`'s particles as new lists. Attributes present on only one
    /// side are filled in for the other (radius and colour from the list, type 0,
    /// intensity and column value 0, element the type's label), so every
    /// attribute stays all-or-nothing.
    pub fn append(&mut self, mut other: ParticleSet) {
        let base = self.len();
        if self.radius.is_some() || other.radius.is_some() {
            self.materialize_radii();
            other.materialize_radii();
        }
        fn merge<T: Clone>(
            a: &mut Option<Vec<T>>,
            b: Option<Vec<T>>,
            na: usize,
            nb: usize,
            fa: impl Fn(usize) -> T,
            fb: impl Fn(usize) -> T,
        ) {
            match (a.as_mut(), b) {
                (None, None) => {}
                (Some(va), Some(vb)) => va.extend(vb),
                (Some(va), None) => va.extend((0..nb).map(fb)),
                (None, Some(vb)) => {
                    let mut va: Vec<T> = (0..na).map(fa).collect();
                    va.extend(vb);
                    *a = Some(va);
                }
            }
        }
        let (na, nb) = (self.len(), other.len());
        let ra = other.radius.take();
        merge(&mut self.radius, ra, na, nb, |_| 0.0, |_| 0.0);
        let colors_a: Vec<[f32; 4]> = if self.color.is_none() && other.color.is_some() {
            (0..na).map(|i| self.color_of(i)).collect()
        } else {
            Vec::new()
        };
        let colors_b: Vec<[f32; 4]> = if other.color.is_none() && self.color.is_some() {
            (0..nb).map(|i| other.color_of(i)).collect()
        } else {
            Vec::new()
        };
        let cb = other.color.take();
        merge(
            &mut self.color,
            cb,
            na,
            nb,
            |i| colors_a[i],
            |i| colors_b[i],
        );
        let ib = other.intensity.take();
        merge(&mut self.intensity, ib, na, nb, |_| 0.0, |_| 0.0);
        // Elements before kinds: a side without them takes its types' labels.
        match (self.elements.is_some(), other.elements.take()) {
            (false, None) => {}
            (true, eb) => {
                let eb = eb.unwrap_or_else(|| Elements::of_types(&other));
                self.elements.as_mut().expect("checked").extend(eb);
            }
            (false, Some(eb)) => {
                let mut ea = Elements::of_types(self);
                ea.extend(eb);
                self.elements = Some(ea);
            }
        }
        let kb = other.kind.take();
        merge(&mut self.kind, kb, na, nb, |_| 0, |_| 0);
        let name = self
            .column
            .as_ref()
            .or(other.column.as_ref())
            .map(|c| c.name.clone());
        let mut values = self.column.take().map(|c| c.values);
        let vb = other.column.take().map(|c| c.values);
        merge(&mut values, vb, na, nb, |_| 0.0, |_| 0.0);
        self.column = name
            .zip(values)
            .map(|(name, values)| ValueColumn { name, values });
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.z.extend_from_slice(&other.z);
        for mut l in other.lists {
            l.range = (l.range.start + base)..(l.range.end + base);
            self.lists.push(l);
        }
    }

    /// Axis-aligned box around all spheres, radii included, as (min, max).
    /// An empty set gives an empty box at the origin.
    pub fn bounding_box(&self) -> (Vec3, Vec3) {
        if self.is_empty() {
            return (Vec3::ZERO, Vec3::ZERO);
        }
        let radii = self.radii();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for (axis, coords) in [&self.x, &self.y, &self.z].into_iter().enumerate() {
            for (c, r) in coords.iter().zip(radii.iter()) {
                let (c, r) = (*c as f64, *r as f64);
                lo[axis] = lo[axis].min(c - r);
                hi[axis] = hi[axis].max(c + r);
            }
        }
        (
            Vec3::new(lo[0], lo[1], lo[2]),
            Vec3::new(hi[0], hi[1], hi[2]),
        )
    }

    /// Axis-aligned box around the particle centres only.
    pub fn center_box(&self) -> (Vec3, Vec3) {
        let mut lo = Vec3::splat(f64::INFINITY);
        let mut hi = Vec3::splat(f64::NEG_INFINITY);
        for i in 0..self.len() {
            let p = Vec3::from_f32(self.position(i));
            lo = lo.min(p);
            hi = hi.max(p);
        }
        if self.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            (lo, hi)
        }
    }

    /// The framing sphere of docs/design.md §2: `c` = centre of [`Self::bounding_box`],
    /// `R = max_i (|p_i − c| + r_i)`, computed in f64.
    pub fn bounding_sphere(&self) -> BoundingSphere {
        let (lo, hi) = self.bounding_box();
        let center = (lo + hi) * 0.5;
        BoundingSphere {
            center,
            radius: self.radius_about(center),
        }
    }

    /// `max_i (|p_i − center| + r_i)` in f64 (0 for an empty set): the
    /// radius of [`Self::bounding_sphere`] about its centre. A maximum, so
    /// the shares of a set give the whole's as the largest of theirs.
    pub fn radius_about(&self, center: Vec3) -> f64 {
        let radii = self.radii();
        let mut radius: f64 = 0.0;
        for (i, r) in radii.iter().enumerate() {
            let d = (Vec3::from_f32(self.position(i)) - center).length() + *r as f64;
            radius = radius.max(d);
        }
        radius
    }

    /// (min, mean, max) of the radii; `None` for an empty set.
    pub fn radius_stats(&self) -> Option<(f32, f64, f32)> {
        if self.is_empty() {
            return None;
        }
        let radii = self.radii();
        let (mut lo, mut hi, mut sum) = (f32::INFINITY, f32::NEG_INFINITY, 0.0f64);
        for &r in radii.iter() {
            lo = lo.min(r);
            hi = hi.max(r);
            sum += r as f64;
        }
        Some((lo, sum / radii.len() as f64, hi))
    }

    /// Mean number of particle centres per pixel when the framing square
    /// (2R × 2R) is drawn at `res`×`res` pixels, counting the particles whose
    /// projections share a pixel footprint along the view (thesis §1.4 scales).
    /// This is the dataset-wide mean over the pixels that the set's projected
    /// disc covers, for an orthographic view.
    pub fn particles_per_pixel(&self, res: u32) -> f64 {
        if self.is_empty() || res == 0 {
            return 0.0;
        }
        let bs = self.bounding_sphere();
        let pixel = 2.0 * bs.radius / res as f64;
        // The projected bounding disc covers π R² of the plane.
        let disc_pixels = std::f64::consts::PI * bs.radius * bs.radius / (pixel * pixel);
        self.len() as f64 / disc_pixels.max(1.0)
    }

    /// Checks the invariants downstream code relies on: all attribute arrays
    /// match in length, lists tile the set, positions are finite and radii
    /// positive and finite. `path` names the file in the error; the location is
    /// the particle index, as readers report byte offsets themselves.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let n = self.len();
        let bad = |m: String| ParticleError::format(path, Location::File, m);
        if self.y.len() != n || self.z.len() != n {
            return Err(bad("coordinate arrays differ in length".into()));
        }
        let lens = [
            self.radius.as_ref().map(Vec::len),
            self.color.as_ref().map(Vec::len),
            self.intensity.as_ref().map(Vec::len),
            self.kind.as_ref().map(Vec::len),
            self.column.as_ref().map(|c| c.values.len()),
            self.elements.as_ref().map(|e| e.of.len()),
        ];
        if lens.iter().flatten().any(|&l| l != n) {
            return Err(bad("attribute arrays differ in length".into()));
        }
        if let Some(e) = &self.elements {
            if let Some(i) = e.of.iter().position(|&s| s as usize >= e.symbols.len()) {
                return Err(bad(format!("particle {i} has no element symbol")));
            }
        }
        let mut next = 0;
        for l in &self.lists {
            if l.range.start != next || l.range.end < l.range.start {
                return Err(bad("lists do not tile the particle set".into()));
            }
            next = l.range.end;
            if self.radius.is_none() && !(l.radius.is_finite() && l.radius > 0.0) {
                return Err(bad(format!(
                    "list radius {} is not a positive finite number",
                    l.radius
                )));
            }
        }
        if next != n {
            return Err(bad("lists do not cover every particle".into()));
        }
        // Branch-free scan first (it vectorises); find the culprit only on failure.
        let finite = self
            .x
            .iter()
            .zip(&self.y)
            .zip(&self.z)
            .fold(true, |ok, ((x, y), z)| {
                ok & x.is_finite() & y.is_finite() & z.is_finite()
            });
        if !finite {
            let i = (0..n)
                .find(|&i| !self.position(i).iter().all(|c| c.is_finite()))
                .unwrap_or(0);
            return Err(bad(format!(
                "particle {i} has a non-finite position {:?}",
                self.position(i)
            )));
        }
        if let Some(r) = &self.radius {
            if let Some(i) = r.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
                return Err(bad(format!(
                    "particle {i} has radius {}, which is not a positive finite number",
                    r[i]
                )));
            }
        }
        Ok(())
    }

    /// A 64-bit FNV-1a checksum of the particle count, the positions and every
    /// particle's radius (its own or its list's), as little-endian bytes, so
    /// it is stable across platforms; imposter files record it to tie a bake
    /// to its dataset. The bytes go in as [`Checksum`] takes them: the count,
    /// then every x, every y, every z, every radius.
    pub fn checksum(&self) -> u64 {
        let mut h = Checksum::of_count(self.len() as u64);
        for a in [&self.x[..], &self.y, &self.z, &self.radii()] {
            h.eat(a);
        }
        h.0
    }

    /// Keeps only the particles of `range` (clamped to the set), with their
    /// attributes and the parts of their lists; list ranges are renumbered
    /// from 0 and lists left empty dropped.
    pub fn keep_range(&mut self, range: Range<usize>) {
        let n = self.len();
        let range = range.start.min(n)..range.end.clamp(range.start.min(n), n);
        fn cut<T>(v: &mut Vec<T>, r: &Range<usize>) {
            v.truncate(r.end);
            v.drain(..r.start);
            v.shrink_to_fit();
        }
        for a in [&mut self.x, &mut self.y, &mut self.z] {
            cut(a, &range);
        }
        if let Some(v) = &mut self.radius {
            cut(v, &range);
        }
        if let Some(v) = &mut self.color {
            cut(v, &range);
        }
        if let Some(v) = &mut self.intensity {
            cut(v, &range);
        }
        if let Some(v) = &mut self.kind {
            cut(v, &range);
        }
        if let Some(c) = &mut self.column {
            cut(&mut c.values, &range);
        }
        if let Some(e) = &mut self.elements {
            cut(&mut e.of, &range);
        }
        self.lists.retain_mut(|l| {
            let (a, b) = (l.range.start.max(range.start), l.range.end.min(range.end));
            l.range = a.saturating_sub(range.start)..b.max(a) - range.start;
            a < b
        });
    }
}

/// The colour all of `colors` share (white for none), or `None` if any
/// differs: the one test of uniform colour, for a set's colours and for the
/// viewer's colourings alike.
pub fn uniform_rgb(colors: impl IntoIterator<Item = [f32; 3]>) -> Option<[f32; 3]> {
    let mut colors = colors.into_iter();
    let Some(first) = colors.next() else {
        return Some([1.0; 3]);
    };
    colors.all(|c| c == first).then_some(first)
}

/// One process's part of a dataset split across `ranks` processes: the
/// contiguous run of particles [`Share::range`] gives, so that particle `i`
/// of the share is particle `range.start + i` of the whole.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Share {
    pub rank: u32,
    pub ranks: u32,
}

impl Share {
    /// Particles `⌊n·rank/ranks⌋ .. ⌊n·(rank+1)/ranks⌋` of `n`: the shares of
    /// all ranks tile `0..n` in order and differ in size by at most one.
    pub fn range(&self, n: u64) -> Range<usize> {
        let at = |r: u32| (n as u128 * r as u128 / self.ranks.max(1) as u128) as usize;
        at(self.rank)..at(self.rank + 1)
    }
}

/// The running state of [`ParticleSet::checksum`], so that processes holding
/// consecutive shares of a set can compute the checksum of the whole by
/// passing it along.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Checksum(pub u64);

impl Checksum {
    /// The state after the particle count, the first thing hashed.
    pub fn of_count(n: u64) -> Checksum {
        let mut h = Checksum(0xcbf2_9ce4_8422_2325);
        h.eat_bytes(&n.to_le_bytes());
        h
    }

    /// Takes `values` as little-endian bytes, in order.
    pub fn eat(&mut self, values: &[f32]) {
        for v in values {
            self.eat_bytes(&v.to_le_bytes());
        }
    }

    fn eat_bytes(&mut self, bytes: &[u8]) {
        for b in bytes {
            self.0 ^= *b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_lists() -> ParticleSet {
        let mut a = ParticleSet::from_positions(&[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]], 0.5);
        let mut b = ParticleSet::from_positions(&[[0.0, 4.0, 0.0]], 1.0);
        b.color = Some(vec![[1.0, 0.0, 0.0, 1.0]]);
        a.lists[0].color = Some([0.0, 1.0, 0.0, 1.0]);
        a.append(std::mem::take(&mut b));
        a
    }

    #[test]
    fn append_keeps_list_membership_and_fills_attributes() {
        let s = two_lists();
        assert_eq!(s.len(), 3);
        assert_eq!(s.lists.len(), 2);
        assert_eq!(s.lists[1].range, 2..3);
        assert_eq!(s.list_of(0), 0);
        assert_eq!(s.list_of(1), 0);
        assert_eq!(s.list_of(2), 1);
        assert_eq!(s.radii().as_ref(), &[0.5, 0.5, 1.0]);
        // List 0 had a list colour, list 1 per-particle colour: both survive.
        assert_eq!(s.color_of(0), [0.0, 1.0, 0.0, 1.0]);
        assert_eq!(s.color_of(2), [1.0, 0.0, 0.0, 1.0]);
        s.validate(Path::new("mem")).unwrap();
    }

    #[test]
    fn bounding_box_and_sphere_include_radii() {
        let s = two_lists();
        let (lo, hi) = s.bounding_box();
        assert_eq!(lo, Vec3::new(-1.0, -0.5, -1.0));
        assert_eq!(hi, Vec3::new(2.5, 5.0, 1.0));
        let bs = s.bounding_sphere();
        assert_eq!(bs.center, Vec3::new(0.75, 2.25, 0.0));
        // Farthest sphere surface: the r=0.5 sphere at (2,0,0).
        let expect = (1.25f64 * 1.25 + 2.25 * 2.25).sqrt() + 0.5;
        assert!((bs.radius - expect).abs() < 1e-12);
    }

    #[test]
    fn validate_rejects_nan_and_nonpositive_radius() {
        let mut s = ParticleSet::from_positions(&[[0.0, f32::NAN, 0.0]], 1.0);
        assert!(s.validate(Path::new("f")).is_err());
        s.y[0] = 0.0;
        s.validate(Path::new("f")).unwrap();
        s.radius = Some(vec![0.0]);
        let e = s.validate(Path::new("f")).unwrap_err().to_string();
        assert!(e.contains("radius 0"), "{e}");
        s.radius = Some(vec![-1.0]);
        assert!(s.validate(Path::new("f")).is_err());
    }

    #[test]
    fn scales_follow_the_thesis_thresholds() {
        assert_eq!(Scale::of(0.99), Scale::Micro);
        assert_eq!(Scale::of(1.0), Scale::Meso);
        assert_eq!(Scale::of(9.99), Scale::Meso);
        assert_eq!(Scale::of(10.0), Scale::Macro);
        assert_eq!(Scale::of(500.0).name(), "macro");
    }

    #[test]
    fn checksum_sees_a_single_bit() {
        let s = two_lists();
        let mut t = s.clone();
        t.x[1] = f32::from_bits(t.x[1].to_bits() ^ 1);
        assert_ne!(s.checksum(), t.checksum());
        assert_eq!(s.checksum(), s.clone().checksum());
    }
}
