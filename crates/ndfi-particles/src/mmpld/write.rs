//! The MMPLD writer: one frame, one list per [`ListInfo`], streamed.

use std::io::{self, Write};
use std::path::Path;

use super::{ColourType, VertexType, MAGIC};
use crate::error::{ParticleError, Result};
use crate::set::{ListInfo, ParticleSet};

/// MMPLD versions the writer produces.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MmpldVersion {
    /// 1.0 (100): no timestamp, no per-list bounding box.
    V1_0,
    /// 1.3 (103) in the current layout: frame timestamp and per-list boxes.
    #[default]
    V1_3,
}

impl MmpldVersion {
    fn number(self) -> u16 {
        match self {
            MmpldVersion::V1_0 => 100,
            MmpldVersion::V1_3 => 103,
        }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WriteOptions {
    pub version: MmpldVersion,
    /// Frame timestamp (written by 1.3 only).
    pub timestamp: f32,
}

/// Writes `set` as a one-frame MMPLD file, atomically (see `ndfi_atomic`):
/// an interrupted write never leaves a file under `path`.
pub fn write(path: &Path, set: &ParticleSet, opts: &WriteOptions) -> Result<()> {
    ndfi_atomic::write_atomic(path, |w| write_to(w, set, opts)).map_err(|e| {
        let (ndfi_atomic::WriteError::Io(e) | ndfi_atomic::WriteError::Write(e)) = e;
        ParticleError::io(path, e)
    })
}

/// How one list is stored.
struct ListPlan<'a> {
    list: &'a ListInfo,
    vertex: VertexType,
    colour: ColourType,
}

impl ListPlan<'_> {
    fn header_len(&self, version: MmpldVersion) -> u64 {
        let mut n = 2 + 8;
        n += 4 * self.vertex.has_global_radius() as u64;
        n += match self.colour {
            ColourType::None => 4,
            c if c.is_intensity() => 8,
            _ => 0,
        };
        n + if version == MmpldVersion::V1_3 { 24 } else { 0 }
    }
    fn data_len(&self) -> u64 {
        self.list.range.len() as u64 * (self.vertex.size() + self.colour.size()) as u64
    }
}

fn invalid(m: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, m)
}

/// Streams `set` as a one-frame MMPLD file into `w` (buffer it). Lists are
/// FLOAT_XYZ with the list's radius, or FLOAT_XYZR when the set stores radii
/// per particle; colour is FLOAT_RGBA per particle, else FLOAT_I when the set
/// has intensities, else NONE with the list colour (opaque white if none).
/// Fails with `InvalidInput` if the lists do not tile the set or an attribute
/// array has the wrong length.
pub fn write_to<W: Write>(w: &mut W, set: &ParticleSet, opts: &WriteOptions) -> io::Result<()> {
    let n = set.len();
    let lens_ok = set.y.len() == n
        && set.z.len() == n
        && set.radius.as_ref().is_none_or(|v| v.len() == n)
        && set.color.as_ref().is_none_or(|v| v.len() == n)
        && set.intensity.as_ref().is_none_or(|v| v.len() == n);
    if !lens_ok {
        return Err(invalid("attribute arrays differ in length".into()));
    }
    let mut next = 0;
    for l in &set.lists {
        if l.range.start != next || l.range.end < l.range.start {
            return Err(invalid("lists do not tile the particle set".into()));
        }
        next = l.range.end;
    }
    if next != n {
        return Err(invalid("lists do not cover every particle".into()));
    }
    let list_count = u32::try_from(set.lists.len()).map_err(|_| {
        invalid(format!(
            "{} lists exceed MMPLD's u32 list count",
            set.lists.len()
        ))
    })?;

    let vertex = if set.radius.is_some() {
        VertexType::FloatXyzr
    } else {
        VertexType::FloatXyz
    };
    let colour = if set.color.is_some() {
        ColourType::FloatRgba
    } else if set.intensity.is_some() {
        ColourType::FloatI
    } else {
        ColourType::None
    };
    let plans: Vec<ListPlan> = set
        .lists
        .iter()
        .map(|list| ListPlan {
            list,
            vertex,
            colour,
        })
        .collect();

    let v13 = opts.version == MmpldVersion::V1_3;
    let table_end = super::HEADER_LEN + 16;
    let frame_len = 4 * v13 as u64
        + 4
        + plans
            .iter()
            .map(|p| p.header_len(opts.version) + p.data_len())
            .sum::<u64>();

    w.write_all(MAGIC)?;
    w.write_all(&opts.version.number().to_le_bytes())?;
    w.write_all(&1u32.to_le_bytes())?;
    let bbox = box_f32(set.bounding_box());
    write_f32s(w, &bbox)?; // bounding box
    write_f32s(w, &bbox)?; // clip box
    w.write_all(&table_end.to_le_bytes())?;
    w.write_all(&(table_end + frame_len).to_le_bytes())?;

    if v13 {
        w.write_all(&opts.timestamp.to_le_bytes())?;
    }
    w.write_all(&list_count.to_le_bytes())?;
    for p in &plans {
        write_list(w, set, p, v13)?;
    }
    w.flush()
}

fn write_f32s<W: Write>(w: &mut W, v: &[f32]) -> io::Result<()> {
    for x in v {
        w.write_all(&x.to_le_bytes())?;
    }
    Ok(())
}

/// The largest f32 not above `v` (f64 → f32 rounds to nearest, which could
/// move a box side inwards past a sphere).
fn f32_down(v: f64) -> f32 {
    let f = v as f32;
    if (f as f64) <= v || !f.is_finite() {
        f
    } else if f == 0.0 {
        -f32::from_bits(1)
    } else if f > 0.0 {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f32::from_bits(f.to_bits() + 1)
    }
}

fn f32_up(v: f64) -> f32 {
    -f32_down(-v)
}

fn box_f32((lo, hi): (ndfi_math::Vec3, ndfi_math::Vec3)) -> [f32; 6] {
    [
        f32_down(lo.x),
        f32_down(lo.y),
        f32_down(lo.z),
        f32_up(hi.x),
        f32_up(hi.y),
        f32_up(hi.z),
    ]
}

/// Box around the spheres of one list, radii included.
fn list_box(set: &ParticleSet, l: &ListInfo) -> [f32; 6] {
    if l.range.is_empty() {
        return [0.0; 6];
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for i in l.range.clone() {
        let r = set.radius.as_ref().map_or(l.radius, |v| v[i]) as f64;
        for (axis, c) in set.position(i).into_iter().enumerate() {
            lo[axis] = lo[axis].min(c as f64 - r);
            hi[axis] = hi[axis].max(c as f64 + r);
        }
    }
    let v = |a: [f64; 3]| ndfi_math::Vec3::new(a[0], a[1], a[2]);
    box_f32((v(lo), v(hi)))
}

fn unit_to_u8(c: f32) -> u8 {
    (c.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn write_list<W: Write>(w: &mut W, set: &ParticleSet, p: &ListPlan, v13: bool) -> io::Result<()> {
    let l = p.list;
    w.write_all(&[p.vertex.byte(), p.colour.byte()])?;
    if p.vertex.has_global_radius() {
        w.write_all(&l.radius.to_le_bytes())?;
    }
    let intensities = set.intensity.as_deref().map(|v| &v[l.range.clone()]);
    match p.colour {
        ColourType::None => {
            let c = l.color.unwrap_or([1.0; 4]);
            w.write_all(&c.map(unit_to_u8))?;
        }
        ColourType::FloatI => {
            let (lo, hi) = intensities
                .unwrap_or(&[])
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                    (lo.min(v), hi.max(v))
                });
            let (lo, hi) = if lo <= hi { (lo, hi) } else { (0.0, 1.0) };
            write_f32s(w, &[lo, hi])?;
        }
        _ => {}
    }
    w.write_all(&(l.range.len() as u64).to_le_bytes())?;
    if v13 {
        write_f32s(w, &list_box(set, l))?;
    }
    // Records are encoded in blocks so the writer neither copies the whole
    // list nor pays a `write_all` per field.
    let mut block = Vec::with_capacity(4096 * 32);
    for chunk_start in l.range.clone().step_by(4096) {
        block.clear();
        for i in chunk_start..(chunk_start + 4096).min(l.range.end) {
            for v in set.position(i) {
                block.extend_from_slice(&v.to_le_bytes());
            }
            if let Some(r) = &set.radius {
                block.extend_from_slice(&r[i].to_le_bytes());
            }
            if let Some(c) = &set.color {
                for v in c[i] {
                    block.extend_from_slice(&v.to_le_bytes());
                }
            } else if let Some(v) = &set.intensity {
                block.extend_from_slice(&v[i].to_le_bytes());
            }
        }
        w.write_all(&block)?;
    }
    Ok(())
}
