//! The imposter header, encoded and decoded in one place: the metadata a
//! bake records ([`encode`]), the JSON with the tensor table
//! ([`header_json`]), and the validating parser ([`parse`]) that every
//! reader goes through.

use std::collections::BTreeMap;
use std::path::Path;

use ndfi_math::{NormalBins, NormalMapping, Vec3, ViewGrid};
use ndfi_particles::BoundingSphere;

use crate::bake::DatasetInfo;
use serde_json::Value;

use crate::error::{NdfError, Result};
use crate::layout::{level_resolutions, Dtype, Layout, MAX_RES, MAX_VIEWS};
use crate::params::{BakeParams, Repr, UP};
use crate::sparse::{self, SparseData, SparseInfo};

/// Value of the `format` metadata key.
pub const FORMAT_NAME: &str = "ndfi-imposter";
/// Value of the `format_version` metadata key of a dense file.
pub const FORMAT_VERSION: &str = "1";
/// Value of the `format_version` metadata key of a sparse file (older
/// readers refuse it by its version rather than by a confusing table).
pub const FORMAT_VERSION_SPARSE: &str = "2";
/// Longest header accepted (the safetensors limit).
pub const MAX_HEADER_BYTES: u64 = 100 << 20;

/// Metadata keys. All values are strings (safetensors requires it).
pub mod keys {
    pub const FORMAT: &str = "format";
    pub const FORMAT_VERSION: &str = "format_version";
    pub const NDFI_VERSION: &str = "ndfi_version";
    /// `partial` while baking, `complete` once every slice is written.
    pub const STATE: &str = "state";
    pub const RES: &str = "res";
    pub const VIEWS: &str = "views";
    pub const HEMISPHERE: &str = "hemisphere";
    pub const BINS: &str = "bins";
    pub const SPP: &str = "spp";
    pub const MAPPING: &str = "mapping";
    pub const DTYPE: &str = "dtype";
    pub const SAMPLING: &str = "sampling";
    pub const LEVEL_RES: &str = "level_res";
    pub const LAYOUT: &str = "layout";
    pub const VIEW_MAP: &str = "view_map";
    pub const NORMAL_BASIS: &str = "normal_basis";
    pub const NORMAL_REPRESENTATIVES: &str = "normal_representatives";
    pub const CENTER: &str = "frame_center";
    pub const RADIUS: &str = "frame_radius";
    pub const UP: &str = "up";
    pub const CHECKSUM: &str = "dataset_checksum";
    pub const PARTICLES: &str = "particles";
    pub const SOURCE: &str = "source";
    /// Present (as `albedo-sums`) when the file holds colour tensors.
    pub const COLOR: &str = "color";
    pub const COLOR_DEFINITION: &str = "color_definition";
    /// The colouring's legend as JSON (`ndfi_color::Legend`), when recorded.
    pub const COLOR_LEGEND: &str = "color_legend";
    /// `sparse` in a sparse file (docs/design.md §5.1.1); absent in a dense one.
    pub const REPR: &str = "repr";
    pub const REPR_DEFINITION: &str = "repr_definition";
    /// Prefix of one key per mapping holding its formula, e.g. `mapping.disc`.
    pub const MAPPING_PREFIX: &str = "mapping.";
}

/// Value of the `color` metadata key of a file with colour tensors.
pub const COLOR_ALBEDO_SUMS: &str = "albedo-sums";

pub(crate) const STATE_COMPLETE: &str = "complete";
pub(crate) const STATE_PARTIAL: &str = "partial";

/// One mip level as found in a file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelInfo {
    /// Side length `W_l` in pixels.
    pub res: u32,
    /// Absolute byte offset of the level's data in the file.
    pub offset: u64,
    /// Bytes of the level.
    pub bytes: u64,
}

/// The validated contents of an imposter header.
#[derive(Clone, Debug, PartialEq)]
pub struct ImposterInfo {
    /// The parameters the file was baked with (`source` from its metadata).
    pub params: BakeParams,
    pub levels: Vec<LevelInfo>,
    /// The form and entry count of a sparse file (docs/design.md §5.1.1).
    pub sparse: Option<SparseInfo>,
    /// The colour sums of each level (`[V, V, W_l, W_l, 3, B, B]`); empty
    /// without colour.
    pub color_levels: Vec<LevelInfo>,
    pub frame: BoundingSphere,
    pub up: Vec3,
    pub dataset_checksum: u64,
    pub particles: u64,
    pub ndfi_version: String,
    /// Bytes of the header including its 8-byte length.
    pub header_bytes: u64,
}

impl ImposterInfo {
    pub fn view_grid(&self) -> ViewGrid {
        ViewGrid::new(self.params.views, self.params.hemisphere)
    }
    /// The bins with their representative normals (computed, not read).
    pub fn normal_bins(&self) -> NormalBins {
        NormalBins::new(self.params.mapping, self.params.bins)
    }
}

fn view_map_formula(hemisphere: bool) -> &'static str {
    if hemisphere {
        "upper-hemisphere octahedral: (a,b) = 2*(u,v)-1, px = (a+b)/2, py = (a-b)/2, \
         omega = normalize(px, py, 1-|px|-|py|); view (i,j) is the cell centre \
         (u,v) = ((i+0.5)/V, (j+0.5)/V); file order k = j*V + i"
    } else {
        "full-sphere octahedral: (px,py) = 2*(u,v)-1, z = 1-|px|-|py|; if z < 0: \
         (px,py) = ((1-|py|)*sign(px), (1-|px|)*sign(py)); omega = normalize(px, py, z); \
         view (i,j) is the cell centre (u,v) = ((i+0.5)/V, (j+0.5)/V); file order k = j*V + i"
    }
}

/// The `format_version` a file of `repr` carries.
pub(crate) fn format_version(repr: Repr) -> &'static str {
    match repr {
        Repr::Dense => FORMAT_VERSION,
        Repr::Sparse => FORMAT_VERSION_SPARSE,
    }
}

const SPARSE_DEFINITION: &str = "level 0 only, a CSR matrix of rows view*W^2 + row*W + column \
     (view k = j*V + i) and columns bin_j*B + bin_i: level0.indptr [V^2*W^2+1], \
     level0.bins [n] ascending within a row; without level0.counts each entry is one hit sample \
     (a bin repeats), with it each non-empty bin appears once with its count; \
     scipy: csr_matrix((counts or ones, bins, indptr), shape=(V*V*W*W, B*B)) sums repeats. \
     Level l: count = sum over the 2^l x 2^l block of level 0, NDF = count / (S^2 * 4^l) as one \
     f32 division; level0.color [n, 3]: the colour sums of each entry, coarser levels by the \
     dense mip rule";

/// The keys that say how a file stores its values (format version, dtype,
/// representation), set for `p`: a bake and a conversion write them alike.
pub(crate) fn set_storage(m: &mut BTreeMap<String, String>, p: &BakeParams) {
    m.insert(keys::FORMAT_VERSION.into(), format_version(p.repr).into());
    m.insert(keys::DTYPE.into(), p.dtype.name().into());
    match p.repr {
        Repr::Dense => {
            m.remove(keys::REPR);
            m.remove(keys::REPR_DEFINITION);
        }
        Repr::Sparse => {
            m.insert(keys::REPR.into(), p.repr.name().into());
            m.insert(keys::REPR_DEFINITION.into(), SPARSE_DEFINITION.into());
        }
    }
}

pub(crate) fn encode(
    dataset: &DatasetInfo,
    p: &BakeParams,
    bins: &NormalBins,
) -> BTreeMap<String, String> {
    let frame = dataset.frame;
    let v3 = |v: Vec3| format!("{} {} {}", v.x, v.y, v.z);
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put(keys::FORMAT, FORMAT_NAME.into());
    put(keys::NDFI_VERSION, env!("CARGO_PKG_VERSION").into());
    put(keys::RES, p.res.to_string());
    put(keys::VIEWS, p.views.to_string());
    put(keys::HEMISPHERE, p.hemisphere.to_string());
    put(keys::BINS, p.bins.to_string());
    put(keys::SPP, p.spp.to_string());
    put(keys::MAPPING, p.mapping.name().into());
    put(
        keys::SAMPLING,
        "S*S stratified samples at ((i+0.5)/S, (j+0.5)/S) of each pixel, no jitter \
         (no seed); orthographic rays along -omega; first hit wins; \
         NDF[p][b] = hits in bin b / S^2"
            .into(),
    );
    put(
        keys::LEVEL_RES,
        level_resolutions(p.res)
            .iter()
            .map(u32::to_string)
            .collect::<Vec<_>>()
            .join(" "),
    );
    put(
        keys::LAYOUT,
        "level l: [view_j, view_i, row (0 = top), column, bin_j (n_y), bin_i (n_x)]; \
         level l+1 pixel = ((a+b)+(c+d))*0.25 of its 2x2 block in level l (f32), \
         odd sides drop the last row and column"
            .into(),
    );
    put(keys::VIEW_MAP, view_map_formula(p.hemisphere).into());
    put(
        keys::NORMAL_BASIS,
        "view basis: f = -omega, right = normalize(f x up), up' = right x f \
         (when omega is parallel to up: up = +y, or +z if omega is parallel to y); \
         n = (n.right, n.up', n.omega), n_z >= 0; pixel columns grow along right, rows along -up'"
            .into(),
    );
    for mapping in NormalMapping::ALL {
        put(
            &format!("{}{}", keys::MAPPING_PREFIX, mapping.name()),
            mapping.formula().into(),
        );
    }
    let reps: Vec<[f64; 3]> = bins
        .representatives()
        .iter()
        .map(|n| n.to_array())
        .collect();
    put(
        keys::NORMAL_REPRESENTATIVES,
        serde_json::to_string(&reps).expect("finite numbers"),
    );
    put(keys::CENTER, v3(frame.center));
    put(keys::RADIUS, frame.radius.to_string());
    put(keys::UP, v3(UP));
    put(keys::CHECKSUM, format!("fnv1a64:{:016x}", dataset.checksum));
    put(keys::PARTICLES, dataset.particles.to_string());
    put(keys::SOURCE, p.source.clone());
    if let Some(legend) = &p.color_legend {
        put(keys::COLOR_LEGEND, legend.clone());
    }
    if p.color {
        put(keys::COLOR, COLOR_ALBEDO_SUMS.into());
        put(
            keys::COLOR_DEFINITION,
            "colorL[k][row][col][c][bin_j][bin_i] = sum over the pixel's samples in the bin of \
             the hit particle's linear albedo (channel c of RGB) / S^2; mips as the counts; \
             shading: RGB_c = sum_b color_c[b]*diffuse_c(n_b) + NDF[b]*specular_c(n_b)"
                .into(),
        );
    }
    set_storage(&mut m, p);
    m
}

/// One tensor of a safetensors header, stored after the previous one.
pub(crate) struct TensorEntry {
    pub name: String,
    pub dtype: &'static str,
    pub shape: Vec<u64>,
    pub bytes: u64,
}

/// A safetensors header (JSON padded with spaces to a multiple of 8, at
/// least `min_len` long) for `tensors` stored contiguously in the given
/// order; shared by imposters and effective-BRDF tables.
pub(crate) fn header_json(
    meta: &BTreeMap<String, String>,
    tensors: &[TensorEntry],
    min_len: usize,
) -> Vec<u8> {
    let mut root = serde_json::Map::new();
    root.insert(
        "__metadata__".into(),
        Value::Object(
            meta.iter()
                .map(|(k, v)| (k.clone(), Value::String(v.clone())))
                .collect(),
        ),
    );
    let mut at = 0u64;
    for t in tensors {
        let end = at + t.bytes;
        root.insert(
            t.name.clone(),
            serde_json::json!({
                "dtype": t.dtype,
                "shape": t.shape,
                "data_offsets": [at, end],
            }),
        );
        at = end;
    }
    let mut bytes = serde_json::to_vec(&Value::Object(root)).expect("JSON of strings");
    let len = bytes.len().max(min_len).next_multiple_of(8);
    bytes.resize(len, b' ');
    bytes
}

/// Where a file's histograms are: the dense layout, or the sparse levels.
#[derive(Clone, Debug)]
pub(crate) enum Storage {
    Dense(Layout),
    Sparse(SparseData),
}

pub(crate) type Parsed = (ImposterInfo, BTreeMap<String, String>, Storage);

pub(crate) fn parse(path: &Path, bytes: &[u8]) -> Result<Parsed> {
    let file_len = bytes.len() as u64;
    let err = |offset: u64, m: String| NdfError::format(path, Some(offset), m);
    if file_len < 8 {
        return Err(err(
            0,
            format!("file is {file_len} bytes, too short for the 8-byte header length"),
        ));
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap());
    if n > MAX_HEADER_BYTES {
        return Err(err(
            0,
            format!("header length {n} exceeds the limit of {MAX_HEADER_BYTES} bytes"),
        ));
    }
    let data_start = 8 + n;
    if data_start > file_len {
        return Err(err(
            0,
            format!("header length {n} runs past the end of the {file_len}-byte file (truncated?)"),
        ));
    }
    let header = &bytes[8..data_start as usize];
    let root: BTreeMap<String, Value> = serde_json::from_slice(header).map_err(|e| {
        // Our headers are one line, so the column is the byte position.
        let at = if e.line() == 1 {
            8 + e.column().saturating_sub(1) as u64
        } else {
            8
        };
        err(at, format!("header is not valid JSON: {e}"))
    })?;
    let meta_err = |m: String| err(8, m);
    let metadata: BTreeMap<String, String> = match root.get("__metadata__") {
        Some(Value::Object(m)) => m
            .iter()
            .map(|(k, v)| match v {
                Value::String(s) => Ok((k.clone(), s.clone())),
                _ => Err(meta_err(format!("metadata `{k}` is not a string"))),
            })
            .collect::<Result<_>>()?,
        _ => return Err(meta_err("header has no `__metadata__` object".into())),
    };
    let get = |k: &str| {
        metadata
            .get(k)
            .map(String::as_str)
            .ok_or_else(|| meta_err(format!("metadata has no `{k}`")))
    };
    if get(keys::FORMAT)? != FORMAT_NAME {
        return Err(meta_err(format!(
            "metadata `format` is `{}`, not `{FORMAT_NAME}`: not an ndfi imposter",
            get(keys::FORMAT)?
        )));
    }
    let version = get(keys::FORMAT_VERSION)?;
    let repr = match (version, metadata.get(keys::REPR).map(String::as_str)) {
        (FORMAT_VERSION, None) => Repr::Dense,
        (FORMAT_VERSION_SPARSE, Some("sparse")) => Repr::Sparse,
        (FORMAT_VERSION | FORMAT_VERSION_SPARSE, r) => {
            return Err(meta_err(format!(
                "format_version `{version}` with metadata `repr` = {r:?}: a dense file is \
                 version {FORMAT_VERSION} without `repr`, a sparse one version \
                 {FORMAT_VERSION_SPARSE} with `repr` = `sparse`"
            )))
        }
        _ => {
            return Err(meta_err(format!(
                "unsupported format_version `{version}` (this reader knows {FORMAT_VERSION} \
                 and {FORMAT_VERSION_SPARSE})"
            )))
        }
    };
    let state = get(keys::STATE)?;
    if state != STATE_COMPLETE {
        return Err(NdfError::Incomplete {
            path: path.to_path_buf(),
            state: state.to_string(),
        });
    }
    fn num<T>(k: &str, v: &str, lo: T, hi: T, e: &dyn Fn(String) -> NdfError) -> Result<T>
    where
        T: std::str::FromStr + PartialOrd + std::fmt::Display,
    {
        match v.parse::<T>() {
            Ok(x) if x >= lo && x <= hi => Ok(x),
            _ => Err(e(format!(
                "metadata `{k}` = `{v}` is not a number in {lo}..={hi}"
            ))),
        }
    }
    let res = num(keys::RES, get(keys::RES)?, 1, MAX_RES, &meta_err)?;
    let views = num(keys::VIEWS, get(keys::VIEWS)?, 1, MAX_VIEWS, &meta_err)?;
    let bins = num(
        keys::BINS,
        get(keys::BINS)?,
        1,
        NormalBins::MAX_BINS,
        &meta_err,
    )?;
    let spp = num(keys::SPP, get(keys::SPP)?, 1, u32::MAX, &meta_err)?;
    let particles = num(
        keys::PARTICLES,
        get(keys::PARTICLES)?,
        0,
        u64::MAX,
        &meta_err,
    )?;
    let hemisphere = match get(keys::HEMISPHERE)? {
        "true" => true,
        "false" => false,
        v => {
            return Err(meta_err(format!(
                "metadata `hemisphere` = `{v}` is not true/false"
            )))
        }
    };
    let mapping_name = get(keys::MAPPING)?;
    let mapping = NormalMapping::from_name(mapping_name)
        .ok_or_else(|| meta_err(format!("unknown normal mapping `{mapping_name}`")))?;
    let dtype_name = get(keys::DTYPE)?;
    let dtype = Dtype::from_name(dtype_name)
        .ok_or_else(|| meta_err(format!("unknown dtype `{dtype_name}`")))?;
    // Files without colour have no `color` key (and read as before).
    let color = match metadata.get(keys::COLOR).map(String::as_str) {
        None => false,
        Some(COLOR_ALBEDO_SUMS) => true,
        Some(v) => {
            return Err(meta_err(format!(
                "metadata `color` = `{v}` is not `{COLOR_ALBEDO_SUMS}`"
            )))
        }
    };
    let vec3 = |k: &str| -> Result<Vec3> {
        let v = get(k)?;
        let c: Vec<f64> = v
            .split_whitespace()
            .filter_map(|t| t.parse().ok())
            .collect();
        match c[..] {
            [x, y, z] if c.iter().all(|c| c.is_finite()) => Ok(Vec3::new(x, y, z)),
            _ => Err(meta_err(format!(
                "metadata `{k}` = `{v}` is not three finite numbers"
            ))),
        }
    };
    let center = vec3(keys::CENTER)?;
    let up = vec3(keys::UP)?;
    let radius: f64 = get(keys::RADIUS)?
        .parse()
        .ok()
        .filter(|r: &f64| r.is_finite() && *r >= 0.0)
        .ok_or_else(|| meta_err("metadata `frame_radius` is not a finite number ≥ 0".into()))?;
    let checksum_text = get(keys::CHECKSUM)?;
    let dataset_checksum = checksum_text
        .strip_prefix("fnv1a64:")
        .and_then(|h| u64::from_str_radix(h, 16).ok())
        .ok_or_else(|| {
            meta_err(format!(
                "metadata `dataset_checksum` = `{checksum_text}` is not fnv1a64:HEX"
            ))
        })?;

    let params = BakeParams {
        res,
        views,
        hemisphere,
        bins,
        spp,
        mapping,
        dtype,
        color,
        repr,
        source: metadata.get(keys::SOURCE).cloned().unwrap_or_default(),
        color_legend: metadata.get(keys::COLOR_LEGEND).cloned(),
    };
    let res_of = level_resolutions(res);
    let (levels, sparse, color_levels, storage) = match repr {
        Repr::Dense => {
            let (levels, color_levels, layout) =
                dense_tensors(path, &root, &params, data_start, file_len)?;
            (levels, None, color_levels, Storage::Dense(layout))
        }
        Repr::Sparse => {
            let d = sparse::parse_tensors(path, &root, &params, data_start, file_len)?;
            // Levels past 0 are summed from it: no bytes of their own.
            let level = |l: usize, at: u64, bytes: u64| LevelInfo {
                res: res_of[l],
                offset: if l == 0 { at } else { 0 },
                bytes: if l == 0 { bytes } else { 0 },
            };
            let levels = (0..res_of.len())
                .map(|l| level(l, d.offset(), d.bytes))
                .collect();
            let color_levels = match d.color_offset() {
                Some(at) => (0..res_of.len())
                    .map(|l| level(l, at, d.color_bytes))
                    .collect(),
                None => Vec::new(),
            };
            (levels, Some(d.info), color_levels, Storage::Sparse(d))
        }
    };
    let info = ImposterInfo {
        params,
        levels,
        sparse,
        color_levels,
        frame: BoundingSphere { center, radius },
        up,
        dataset_checksum,
        particles,
        ndfi_version: metadata
            .get(keys::NDFI_VERSION)
            .cloned()
            .unwrap_or_default(),
        header_bytes: data_start,
    };
    Ok((info, metadata, storage))
}

/// Checks a header's tensor table against the one expected (`what` names
/// it in the message): as many tensors, each with exactly its dtype, shape
/// and contiguous data offsets in the given order, inside the file, and no
/// bytes after the last. Returns each tensor's absolute offset. Dense and
/// sparse files both go through here.
pub(crate) fn check_table(
    path: &Path,
    root: &BTreeMap<String, Value>,
    expected: &[TensorEntry],
    what: &str,
    data_start: u64,
    file_len: u64,
) -> Result<Vec<u64>> {
    let err = |offset: u64, m: String| NdfError::format(path, Some(offset), m);
    let stated = root.len() - 1;
    if stated != expected.len() {
        return Err(err(
            8,
            format!(
                "header has {stated} tensors, expected {} for {what}",
                expected.len()
            ),
        ));
    }
    let data_len = file_len - data_start;
    let mut at = 0u64;
    let mut offsets = Vec::with_capacity(expected.len());
    let numbers = |v: &Value| -> Option<Vec<u64>> {
        v.as_array()
            .and_then(|s| s.iter().map(Value::as_u64).collect())
    };
    for e in expected {
        let name = &e.name;
        let t = root
            .get(name)
            .ok_or_else(|| err(8, format!("header has no tensor `{name}`")))?;
        if t["dtype"].as_str() != Some(e.dtype) {
            return Err(err(
                8,
                format!(
                    "tensor `{name}` has dtype {}, expected {}",
                    t["dtype"], e.dtype
                ),
            ));
        }
        if numbers(&t["shape"]).as_deref() != Some(&e.shape[..]) {
            return Err(err(
                8,
                format!(
                    "tensor `{name}` has shape {}, expected {:?}",
                    t["shape"], e.shape
                ),
            ));
        }
        let end = at + e.bytes;
        if numbers(&t["data_offsets"]).as_deref() != Some(&[at, end][..]) {
            return Err(err(
                8,
                format!(
                    "tensor `{name}` has data_offsets {}, expected [{at}, {end}] (contiguous, in file order)",
                    t["data_offsets"]
                ),
            ));
        }
        if end > data_len {
            return Err(err(
                file_len,
                format!(
                    "tensor `{name}` ends at byte offset {} but the file ends here (truncated)",
                    data_start + end
                ),
            ));
        }
        offsets.push(data_start + at);
        at = end;
    }
    if at != data_len {
        return Err(err(
            data_start + at,
            format!("{} bytes after the last tensor", data_len - at),
        ));
    }
    Ok(offsets)
}

/// The levels (counts, then colour sums) of a dense file, every tensor
/// checked against the layout of `p` and the bytes present.
fn dense_tensors(
    path: &Path,
    root: &BTreeMap<String, Value>,
    p: &BakeParams,
    data_start: u64,
    file_len: u64,
) -> Result<(Vec<LevelInfo>, Vec<LevelInfo>, Layout)> {
    let meta_err = |m: String| NdfError::format(path, Some(8), m);
    let (res, color) = (p.res, p.color);
    let layout = p.layout();
    let tensors = layout
        .tensors()
        .ok_or_else(|| meta_err("tensor sizes overflow 64 bits".into()))?;
    let what = format!("res {res}{}", if color { " with colour" } else { "" });
    let offsets = check_table(path, root, &tensors, &what, data_start, file_len)?;
    let mut levels: Vec<LevelInfo> = offsets
        .iter()
        .zip(&tensors)
        .enumerate()
        .map(|(l, (&offset, t))| LevelInfo {
            res: layout.level_res[l % layout.level_res.len()],
            offset,
            bytes: t.bytes,
        })
        .collect();
    // Counts first, then (with colour) the colour sums of the same levels.
    let color_levels = levels.split_off(layout.level_res.len());
    Ok((levels, color_levels, layout))
}
