//! The MMPLD reader: a structural scan of the seek table and the requested
//! frame's list headers (no allocation sized by the file), then one decoding
//! pass per list into pre-sized arrays.

use std::path::Path;

use rayon::prelude::*;

use super::{ColourType, VertexType, HEADER_LEN, MAGIC, MEGAMOL_DEFAULT_RADIUS};
use crate::error::{Location, ParticleError, Result};
use crate::options::ReadOptions;
use crate::set::{ListInfo, ParticleSet, SourceInfo};

/// Parses frame `opts.frame` of an MMPLD file already in memory. `path` names
/// the file in errors; every format error carries the byte offset at fault.
pub fn parse(path: &Path, bytes: &[u8], opts: &ReadOptions) -> Result<ParticleSet> {
    let header = FileHeader::parse(path, bytes)?;
    let frames = header.frames as usize;
    if opts.frame >= frames {
        return Err(ParticleError::format(
            path,
            Location::Offset(8),
            format!(
                "frame {} requested, but the file has {} frame{} (0..={})",
                opts.frame,
                frames,
                if frames == 1 { "" } else { "s" },
                frames - 1
            ),
        ));
    }
    let (start, end) = header.frame_extent(bytes, opts.frame);
    let (frame, layout_note) = scan_frame_for_version(path, bytes, start, end, header.version)?;
    check_limits(path, &frame, opts)?;

    let mut set = ParticleSet::new();
    let mut notes = vec![("clip box".to_string(), format!("{:?}", header.clip_box))];
    match frame.timestamp {
        Some(t) => notes.push(("timestamp".into(), format!("{t}"))),
        None if header.version >= 103 => {
            notes.push(("timestamps".into(), "absent (pre-2019 1.3 layout)".into()))
        }
        None => notes.push((
            "timestamps".into(),
            format!("absent (MMPLD {} has none)", version_name(header.version)),
        )),
    }
    notes.extend(layout_note.map(|n| ("1.3 layout".to_string(), n)));
    if frame.end < end {
        notes.push((
            "frame padding".into(),
            format!("{} bytes after the last list", end - frame.end),
        ));
    }
    for (i, list) in frame.lists.iter().enumerate() {
        if let Some((lo, hi)) = list.intensity_range {
            notes.push((format!("list {i} intensity range"), format!("{lo} .. {hi}")));
        }
        if let Some((clusters, len)) = list.clusters {
            notes.push((
                format!("list {i} cluster info"),
                format!("{clusters} clusters, {len} bytes"),
            ));
        }
        if list.vertex == VertexType::None && list.count > 0 {
            notes.push((
                format!("list {i}"),
                format!(
                    "vertex type NONE: {} particles stated, none stored",
                    list.count
                ),
            ));
        }
        // A share decodes only its run of each list: a mapped file then
        // reads only those pages.
        let list = match opts.share {
            None => list.clone(),
            Some(share) => {
                let wanted = share.range(frame.lists.iter().map(ListLayout::particles).sum());
                let first = frame.lists[..i]
                    .iter()
                    .map(|l| l.particles() as usize)
                    .sum();
                let (a, b) = (
                    wanted.start.max(first),
                    wanted.end.min(first + list.particles() as usize),
                );
                if a >= b {
                    continue;
                }
                ListLayout {
                    count: (b - a) as u64,
                    data_offset: list.data_offset + (a - first) * list.stride(),
                    ..list.clone()
                }
            }
        };
        let part = decode_list(path, bytes, &list)?;
        // The first list moves in whole; later ones go through `append`, which
        // materialises attributes that only some lists store.
        if set.lists.is_empty() {
            set = part;
        } else {
            set.append(part);
        }
    }
    set.source = SourceInfo {
        format: "MMPLD".into(),
        version: Some(format!(
            "{} ({})",
            version_name(header.version),
            header.version
        )),
        frames,
        frame: opts.frame,
        stated_bbox: Some(header.bbox),
        notes,
        // Its one per-particle value is the `intensity` keyword's.
        value_columns: Vec::new(),
    };
    Ok(set)
}

fn version_name(version: u16) -> &'static str {
    match version {
        100 => "1.0",
        101 => "1.1",
        102 => "1.2",
        _ => "1.3",
    }
}

fn err(path: &Path, offset: usize, message: impl Into<String>) -> ParticleError {
    ParticleError::format(path, Location::Offset(offset as u64), message)
}

/// Bounds-checked little-endian reads within `[pos, end)`.
struct Cursor<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    pos: usize,
    end: usize,
}

impl<'a> Cursor<'a> {
    fn take<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        let field = self
            .pos
            .checked_add(N)
            .filter(|&e| e <= self.end)
            .and_then(|e| self.bytes.get(self.pos..e))
            .and_then(|s| s.first_chunk::<N>());
        match field {
            Some(f) => {
                self.pos += N;
                Ok(*f)
            }
            None => Err(err(
                self.path,
                self.pos,
                format!(
                    "{what} ({N} bytes) runs past the end of the {} at byte {}",
                    if self.end == self.bytes.len() {
                        "file"
                    } else {
                        "frame"
                    },
                    self.end
                ),
            )),
        }
    }
    fn u8(&mut self, what: &str) -> Result<u8> {
        Ok(self.take::<1>(what)?[0])
    }
    fn u16(&mut self, what: &str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(what)?))
    }
    fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(what)?))
    }
    fn u64(&mut self, what: &str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(what)?))
    }
    fn f32(&mut self, what: &str) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(what)?))
    }
    fn box6(&mut self, what: &str) -> Result<[f32; 6]> {
        let raw: [u8; 24] = self.take(what)?;
        let mut b = [0.0f32; 6];
        for (v, c) in b.iter_mut().zip(raw.chunks_exact(4)) {
            *v = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        }
        Ok(b)
    }
}

struct FileHeader {
    version: u16,
    frames: u32,
    bbox: [f32; 6],
    clip_box: [f32; 6],
}

impl FileHeader {
    /// Reads the header and checks the whole seek table: inside the file,
    /// after the table itself, and non-decreasing.
    fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        let mut c = Cursor {
            path,
            bytes,
            pos: 0,
            end: bytes.len(),
        };
        if c.take::<6>("the magic \"MMPLD\\0\"")? != *MAGIC {
            return Err(err(
                path,
                0,
                "not an MMPLD file (magic is not \"MMPLD\\0\")",
            ));
        }
        let version = c.u16("the version")?;
        match version {
            100..=103 => {}
            0 => {
                return Err(err(
                    path,
                    6,
                    "version 0: the file was never finished (MegaMol writes 0 first and \
                     patches the real version in once the last frame is written)",
                ))
            }
            v => {
                return Err(err(
                    path,
                    6,
                    format!("unknown MMPLD version {v} (known: 100..=103, i.e. 1.0 to 1.3)"),
                ))
            }
        }
        let frames = c.u32("the frame count")?;
        if frames == 0 {
            return Err(err(path, 8, "the file states 0 frames"));
        }
        let bbox = c.box6("the bounding box")?;
        let clip_box = c.box6("the clip box")?;
        // frames < 2^32, so the table length cannot overflow a u64.
        let table_end = HEADER_LEN + 8 * (frames as u64 + 1);
        if table_end > bytes.len() as u64 {
            return Err(err(
                path,
                HEADER_LEN as usize,
                format!(
                    "the seek table of {} entries ends at byte {table_end}, past the end of \
                     the file ({} bytes)",
                    frames as u64 + 1,
                    bytes.len()
                ),
            ));
        }
        let mut prev = table_end;
        for i in 0..=frames as usize {
            let at = HEADER_LEN as usize + 8 * i;
            let entry = c.u64("a seek-table entry")?;
            if entry < prev || entry > bytes.len() as u64 {
                let why = if entry > bytes.len() as u64 {
                    format!("past the end of the file ({} bytes)", bytes.len())
                } else if i == 0 {
                    format!("inside the header and seek table (which end at {table_end})")
                } else {
                    format!("before the previous entry {prev}")
                };
                return Err(err(
                    path,
                    at,
                    format!("seek-table entry {i} points to byte {entry}, {why}"),
                ));
            }
            prev = entry;
        }
        Ok(FileHeader {
            version,
            frames,
            bbox,
            clip_box,
        })
    }

    /// Byte range of frame `f`, already checked to lie inside `bytes`.
    fn frame_extent(&self, bytes: &[u8], f: usize) -> (usize, usize) {
        let entry = |i: usize| {
            let at = HEADER_LEN as usize + 8 * i;
            bytes
                .get(at..at + 8)
                .and_then(|s| s.first_chunk::<8>())
                .map_or(0, |b| u64::from_le_bytes(*b) as usize)
        };
        (entry(f), entry(f + 1))
    }
}

/// One list header and where its particle data lies.
#[derive(Clone)]
struct ListLayout {
    vertex: VertexType,
    colour: ColourType,
    /// Stated global radius and its byte offset.
    radius: Option<(f32, usize)>,
    global_rgba: Option<[u8; 4]>,
    intensity_range: Option<(f32, f32)>,
    count: u64,
    count_offset: usize,
    bbox: Option<[f32; 6]>,
    data_offset: usize,
    clusters: Option<(u32, u64)>,
}

impl ListLayout {
    fn stride(&self) -> usize {
        self.vertex.size() + self.colour.size()
    }
    /// Particles this list yields (a NONE list stores none, whatever it states).
    fn particles(&self) -> u64 {
        if self.vertex == VertexType::None {
            0
        } else {
            self.count
        }
    }
}

struct FrameLayout {
    timestamp: Option<f32>,
    lists: Vec<ListLayout>,
    /// Where the last list ended.
    end: usize,
}

/// Scans frame `[start, end)` with the layout its version prescribes. For
/// version 103 both readings are tried and the one whose lists end exactly at
/// the next seek-table entry wins; the second value says which.
fn scan_frame_for_version(
    path: &Path,
    bytes: &[u8],
    start: usize,
    end: usize,
    version: u16,
) -> Result<(FrameLayout, Option<String>)> {
    if version < 103 {
        return Ok((
            scan_frame(path, bytes, start, end, version, version >= 102)?,
            None,
        ));
    }
    let exact = |with_ts| {
        scan_frame(path, bytes, start, end, version, with_ts).and_then(|f| {
            if f.end == end {
                Ok(f)
            } else {
                Err(err(
                    path,
                    f.end,
                    format!("lists end at byte {} instead of {end}", f.end),
                ))
            }
        })
    };
    match (exact(true), exact(false)) {
        (Ok(f), Err(_)) => Ok((f, Some("with timestamp (fits the seek table)".into()))),
        (Err(_), Ok(f)) => Ok((
            f,
            Some("without timestamp, pre-Dec-2019 MegaMol (fits the seek table)".into()),
        )),
        // Both fit only in degenerate frames; current MegaMol's reading wins.
        (Ok(f), Ok(_)) => Ok((
            f,
            Some(
                "with timestamp (both readings fit the seek table; current MegaMol's chosen)"
                    .into(),
            ),
        )),
        (Err(a), Err(b)) => Err(err(
            path,
            start,
            format!(
                "the version-103 frame at byte offset {start} fits its seek-table extent \
                 ({start}..{end}) neither with a timestamp ({a}) nor without one ({b})"
            ),
        )),
    }
}

fn scan_frame(
    path: &Path,
    bytes: &[u8],
    start: usize,
    end: usize,
    version: u16,
    with_timestamp: bool,
) -> Result<FrameLayout> {
    let mut c = Cursor {
        path,
        bytes,
        pos: start,
        end,
    };
    let timestamp = if with_timestamp {
        Some(c.f32("the frame timestamp")?)
    } else {
        None
    };
    let list_count = c.u32("the list count")?;
    // No capacity from `list_count`: each pushed list has a header that exists.
    let mut lists = Vec::new();
    for _ in 0..list_count {
        lists.push(scan_list(&mut c, version)?);
    }
    Ok(FrameLayout {
        timestamp,
        lists,
        end: c.pos,
    })
}

fn scan_list(c: &mut Cursor<'_>, version: u16) -> Result<ListLayout> {
    let path = c.path;
    let at = c.pos;
    let vb = c.u8("the vertex type")?;
    let vertex = VertexType::from_byte(vb)
        .ok_or_else(|| err(path, at, format!("unknown vertex type {vb} (known: 0..=4)")))?;
    let at = c.pos;
    let cb = c.u8("the colour type")?;
    let stated_colour = ColourType::from_byte(cb)
        .ok_or_else(|| err(path, at, format!("unknown colour type {cb} (known: 0..=7)")))?;
    let radius = if vertex.has_global_radius() {
        let at = c.pos;
        Some((c.f32("the global radius")?, at))
    } else {
        None
    };
    // The header fields follow the stated colour type even for NONE vertices.
    let global_rgba = if stated_colour == ColourType::None {
        Some(c.take::<4>("the global colour")?)
    } else {
        None
    };
    let intensity_range = if stated_colour.is_intensity() {
        Some((
            c.f32("the intensity minimum")?,
            c.f32("the intensity maximum")?,
        ))
    } else {
        None
    };
    let count_offset = c.pos;
    let count = c.u64("the particle count")?;
    let bbox = if version >= 103 {
        Some(c.box6("the list bounding box")?)
    } else {
        None
    };
    // MegaMol drops the colour of a list without vertices.
    let colour = if vertex == VertexType::None {
        ColourType::None
    } else {
        stated_colour
    };
    let mut list = ListLayout {
        vertex,
        colour,
        radius,
        global_rgba,
        intensity_range,
        count,
        count_offset,
        bbox,
        data_offset: c.pos,
        clusters: None,
    };
    let stride = list.stride() as u64;
    let data_len = count
        .checked_mul(stride)
        .filter(|&l| l <= (c.end - c.pos) as u64);
    let Some(data_len) = data_len else {
        return Err(err(
            path,
            count_offset,
            format!(
                "{count} particles of {stride} bytes do not fit in the {} bytes left in the frame",
                c.end - c.pos
            ),
        ));
    };
    c.pos += data_len as usize;
    if version == 101 {
        let clusters = c.u32("the cluster count")?;
        let at = c.pos;
        let len = c.u64("the cluster data size")?;
        if len > (c.end - c.pos) as u64 {
            return Err(err(
                path,
                at,
                format!(
                    "cluster data of {len} bytes does not fit in the {} bytes left in the frame",
                    c.end - c.pos
                ),
            ));
        }
        c.pos += len as usize;
        list.clusters = Some((clusters, len));
    }
    Ok(list)
}

/// Checks the frame's particles against `opts.limits` before anything is
/// allocated: the running total after each list, so that the error names the
/// count field of the first list that goes over.
fn check_limits(path: &Path, frame: &FrameLayout, opts: &ReadOptions) -> Result<()> {
    let any =
        |f: &dyn Fn(&ListLayout) -> bool| frame.lists.iter().any(|l| l.particles() > 0 && f(l));
    // Bytes per particle the final set holds, given which attributes any list
    // stores (`ParticleSet::append` fills the rest in for every particle).
    let bytes_each = 12
        + 4 * any(&|l| l.vertex == VertexType::FloatXyzr) as u64
        + 16 * any(&|l| l.colour.is_rgb()) as u64
        + 4 * any(&|l| l.colour.is_intensity()) as u64;
    let mut total: u64 = 0;
    for l in &frame.lists {
        // Each count fits in the bytes left, so the sum cannot overflow a u64.
        total = total.saturating_add(l.particles());
        let fits = opts.limits.check(total, bytes_each).and_then(|()| {
            usize::try_from(total)
                .map(|_| ())
                .map_err(|e| e.to_string())
        });
        if let Err(m) = fits {
            return Err(err(path, l.count_offset, m));
        }
    }
    Ok(())
}

fn u8_unit(v: u8) -> f32 {
    v as f32 / 255.0
}

/// Decodes one list into its own set, validating positions and radii on the way.
fn decode_list(path: &Path, bytes: &[u8], l: &ListLayout) -> Result<ParticleSet> {
    let n = l.particles() as usize;
    let stride = l.stride();
    // The scan proved `n * stride` bytes lie inside the frame.
    let data = bytes
        .get(l.data_offset..l.data_offset + n * stride)
        .unwrap_or(&[]);
    let global_radius = l.radius.map_or(MEGAMOL_DEFAULT_RADIUS, |(r, _)| r);
    if let Some((r, at)) = l.radius {
        if !(r.is_finite() && r > 0.0) {
            return Err(err(
                path,
                at,
                format!("global radius {r} is not a positive finite number"),
            ));
        }
    }
    let mut set = ParticleSet::new();
    let bad_component = match l.vertex {
        VertexType::None => None,
        VertexType::FloatXyz => fill_xyz::<12, 4>(&mut set, data, stride, n, |v| {
            [f32_at(v, 0), f32_at(v, 4), f32_at(v, 8)]
        }),
        VertexType::FloatXyzr => {
            let bad = fill_xyz::<16, 4>(&mut set, data, stride, n, |v| {
                [f32_at(v, 0), f32_at(v, 4), f32_at(v, 8)]
            });
            let mut radius = vec![0.0f32; n];
            let mut ok = true;
            for (r, c) in radius.iter_mut().zip(data.chunks_exact(stride)) {
                *r = f32_at(c, 12);
                ok &= r.is_finite() & (*r > 0.0);
            }
            if !ok {
                if let Some(i) = radius.iter().position(|r| !(r.is_finite() && *r > 0.0)) {
                    return Err(err(
                        path,
                        l.data_offset + i * stride + 12,
                        format!(
                            "particle {i} has radius {}, which is not a positive finite number",
                            radius[i]
                        ),
                    ));
                }
            }
            set.radius = Some(radius);
            bad
        }
        VertexType::ShortXyz => fill_xyz::<6, 2>(&mut set, data, stride, n, |v| {
            let s = |o: usize| i16::from_le_bytes([v[o], v[o + 1]]) as f32; // o < V: fixed layout
            [s(0), s(2), s(4)]
        }),
        VertexType::DoubleXyz => fill_xyz::<24, 8>(&mut set, data, stride, n, |v| {
            let d = |o: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&v[o..o + 8]);
                f64::from_le_bytes(b) as f32
            };
            [d(0), d(8), d(16)]
        }),
    };
    if let Some((i, axis, offset)) = bad_component {
        let p = set.position(i);
        return Err(err(
            path,
            l.data_offset + i * stride + offset,
            format!(
                "particle {i} has a non-finite {} coordinate ({})",
                ["x", "y", "z"][axis],
                p[axis]
            ),
        ));
    }
    let vs = l.vertex.size();
    let (colours, intensities) = (
        |f: fn(&[u8]) -> [f32; 4]| decode_records(data, stride, vs, n, f),
        |f: fn(&[u8]) -> f32| decode_records(data, stride, vs, n, f),
    );
    match l.colour {
        ColourType::None => {}
        ColourType::Uint8Rgb => {
            set.color = Some(colours(|c| {
                [
                    u8_unit(byte(c, 0)),
                    u8_unit(byte(c, 1)),
                    u8_unit(byte(c, 2)),
                    1.0,
                ]
            }))
        }
        ColourType::Uint8Rgba => {
            set.color = Some(colours(|c| [0, 1, 2, 3].map(|i| u8_unit(byte(c, i)))))
        }
        ColourType::FloatRgb => {
            set.color = Some(colours(|c| [float(c, 0), float(c, 1), float(c, 2), 1.0]))
        }
        ColourType::FloatRgba => set.color = Some(colours(|c| [0, 1, 2, 3].map(|i| float(c, i)))),
        ColourType::UshortRgba => {
            set.color = Some(colours(|c| {
                [0, 1, 2, 3].map(|i| ushort(c, i) as f32 / 65535.0)
            }))
        }
        ColourType::FloatI => set.intensity = Some(intensities(|c| float(c, 0))),
        ColourType::DoubleI => {
            set.intensity = Some(intensities(|c| {
                let mut b = [0u8; 8];
                if let Some(s) = c.first_chunk::<8>() {
                    b = *s;
                }
                f64::from_le_bytes(b) as f32
            }))
        }
    }
    set.lists.push(ListInfo {
        range: 0..n,
        radius: global_radius,
        color: l.global_rgba.map(|c| c.map(u8_unit)),
        description: format!("{} / {}", l.vertex.name(), l.colour.name()),
        stated_bbox: l.bbox,
    });
    Ok(set)
}

/// Decodes the attribute behind the vertex of each record; `f` sees the
/// record from byte `vs` on.
fn decode_records<T: Copy + Default>(
    data: &[u8],
    stride: usize,
    vs: usize,
    n: usize,
    f: fn(&[u8]) -> T,
) -> Vec<T> {
    let mut out = vec![T::default(); n];
    for (o, c) in out.iter_mut().zip(data.chunks_exact(stride)) {
        *o = f(c.get(vs..).unwrap_or(&[]));
    }
    out
}

// Field readers for colour records. `get` cannot miss with the fixed layouts;
// a miss would give 0 (or NaN), never a panic.
fn byte(c: &[u8], i: usize) -> u8 {
    c.get(i).copied().unwrap_or(0)
}
fn ushort(c: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([byte(c, 2 * i), byte(c, 2 * i + 1)])
}
fn float(c: &[u8], i: usize) -> f32 {
    f32_at(c, 4 * i)
}

/// The f32 at byte `o` of `b` (NaN if `b` is too short, which the callers'
/// layouts rule out; NaN then fails validation rather than panicking).
#[inline(always)]
fn f32_at(b: &[u8], o: usize) -> f32 {
    b.get(o..)
        .and_then(|s| s.first_chunk::<4>())
        .map_or(f32::NAN, |c| f32::from_le_bytes(*c))
}

/// Fills `set.x/y/z` from the first `V` bytes of each `stride`-byte record.
/// Finiteness is accumulated branch-free; on failure returns the first bad
/// particle, its axis and the axis's byte offset in the record (components
/// are `C` bytes wide).
fn fill_xyz<const V: usize, const C: usize>(
    set: &mut ParticleSet,
    data: &[u8],
    stride: usize,
    n: usize,
    get: impl Fn(&[u8; V]) -> [f32; 3] + Sync,
) -> Option<(usize, usize, usize)> {
    let (mut x, mut y, mut z) = (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
    // Chunks decode in parallel (a page-cache read is bound by this loop);
    // the result is a plain copy, so it is the same for any thread count.
    const CHUNK: usize = 1 << 15;
    let finite = x
        .par_chunks_mut(CHUNK)
        .zip(y.par_chunks_mut(CHUNK))
        .zip(z.par_chunks_mut(CHUNK))
        .zip(data.par_chunks(CHUNK * stride))
        .map(|(((xs, ys), zs), recs)| {
            let mut finite = true;
            for (((px, py), pz), rec) in xs
                .iter_mut()
                .zip(ys.iter_mut())
                .zip(zs.iter_mut())
                .zip(recs.chunks_exact(stride))
            {
                if let Some(v) = rec.first_chunk::<V>() {
                    let [a, b, c] = get(v);
                    (*px, *py, *pz) = (a, b, c);
                    finite &= a.is_finite() & b.is_finite() & c.is_finite();
                }
            }
            finite
        })
        .reduce(|| true, |a, b| a & b);
    let bad = if finite {
        None
    } else {
        (0..n).find_map(|i| {
            [x[i], y[i], z[i]]
                .iter()
                .position(|v| !v.is_finite())
                .map(|axis| (i, axis, axis * C))
        })
    };
    (set.x, set.y, set.z) = (x, y, z);
    bad
}
