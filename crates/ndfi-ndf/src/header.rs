//! The imposter header, encoded and decoded in one place: the metadata a
//! bake records ([`encode`]) and the validating parser ([`parse`]) that every
//! reader goes through, on the safetensors frame of `crate::container`.

use std::collections::BTreeMap;
use std::path::Path;

use ndfi_math::{NormalBins, NormalMapping, Vec3, ViewGrid};
use ndfi_particles::{BoundingSphere, ParticleSet};
use ndfi_raycast::{AoMethod, AoParams};
use serde_json::Value;

use crate::container::{check_table, Container};
use crate::error::{NdfError, Result};
use crate::layout::{level_resolutions, Channel, Dtype, Layout, MAX_RES, MAX_VIEWS};
use crate::params::{BakeParams, Repr, UP};
use crate::sparse::layout::{self as sparse, SparseData, SparseInfo};

/// Value of the `format` metadata key.
pub const FORMAT_NAME: &str = "ndfi-imposter";
/// Value of the `format_version` metadata key of a dense file.
pub const FORMAT_VERSION: &str = "1";
/// Value of the `format_version` metadata key of a sparse file (older
/// readers refuse it by its version rather than by a confusing table).
pub const FORMAT_VERSION_SPARSE: &str = "2";
/// What an imposter file records of the dataset it was baked from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DatasetInfo {
    pub particles: u64,
    /// [`ParticleSet::checksum`] of the whole set.
    pub checksum: u64,
    /// The framing sphere of every view.
    pub frame: BoundingSphere,
}

impl DatasetInfo {
    /// Of a whole set in memory.
    pub fn of(set: &ParticleSet) -> DatasetInfo {
        DatasetInfo {
            particles: set.len() as u64,
            checksum: set.checksum(),
            frame: set.bounding_sphere(),
        }
    }
}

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
    /// The colour every particle shares (`r g b`, linear), where it is not
    /// white; absent: white.
    pub const TINT: &str = "tint";
    /// Present (as `occlusion-sums`) when the file holds occlusion sums.
    pub const AO: &str = "ao";
    pub const AO_DEFINITION: &str = "ao_definition";
    /// Present (as `occlusion-albedo-sums`) with occlusion and colour.
    pub const AO_COLOR: &str = "ao_color";
    pub const AO_COLOR_DEFINITION: &str = "ao_color_definition";
    /// How the occlusion was estimated: `rays` or `fast`.
    pub const AO_METHOD: &str = "ao_method";
    /// Rays a sample (`rays`).
    pub const AO_RAYS: &str = "ao_rays";
    /// `D`, or `inf`.
    pub const AO_DISTANCE: &str = "ao_distance";
    /// `sparse` in a sparse file (docs/design.md §5.1.1); absent in a dense one.
    pub const REPR: &str = "repr";
    pub const REPR_DEFINITION: &str = "repr_definition";
    /// Prefix of one key per mapping holding its formula, e.g. `mapping.disc`.
    pub const MAPPING_PREFIX: &str = "mapping.";
}

/// Value of the `color` metadata key of a file with colour tensors.
pub const COLOR_ALBEDO_SUMS: &str = "albedo-sums";

/// How the metadata declares a channel: its key, the value that names
/// what it sums, and the key and text of its definition.
struct ChannelMeta {
    key: &'static str,
    value: &'static str,
    definition_key: &'static str,
    definition: &'static str,
}

fn channel_meta(c: Channel) -> ChannelMeta {
    match c {
        Channel::Albedo => ChannelMeta {
            key: keys::COLOR,
            value: COLOR_ALBEDO_SUMS,
            definition_key: keys::COLOR_DEFINITION,
            definition: "colorL[k][row][col][c][bin_j][bin_i] = sum over the pixel's samples in \
                 the bin of the hit particle's linear albedo (channel c of RGB) / S^2; mips as the \
                 counts; shading: RGB_c = sum_b color_c[b]*diffuse_c(n_b) + NDF[b]*specular_c(n_b)",
        },
        Channel::Occlusion => ChannelMeta {
            key: keys::AO,
            value: "occlusion-sums",
            definition_key: keys::AO_DEFINITION,
            definition: "aoL[k][row][col][bin_j][bin_i] = sum over the pixel's samples in the bin \
                 of the sample's ambient occlusion A = (1/pi) int V(x,w)(n.w) dw / S^2 (ao_method); \
                 mips as the counts; shading: the ambient and environment terms of a bin are \
                 weighted by ao (by ao_color with colour), its direct lights by the counts",
        },
        Channel::OcclusionAlbedo => ChannelMeta {
            key: keys::AO_COLOR,
            value: "occlusion-albedo-sums",
            definition_key: keys::AO_COLOR_DEFINITION,
            definition: "ao_colorL[k][row][col][c][bin_j][bin_i] = sum over the pixel's samples in \
                 the bin of A times the hit particle's linear albedo (channel c) / S^2; mips as \
                 the counts; it weighs the tinted ambient and environment term of a coloured file",
        },
    }
}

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
    /// Each channel's sums of each level (`[V, V, W_l, W_l, width, B, B]`),
    /// in file order; empty without channels.
    pub channel_levels: ChannelLevels,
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
    /// The levels of `channel`'s sums (empty if the file has none).
    pub fn levels_of(&self, channel: Channel) -> &[LevelInfo] {
        self.channel_levels
            .iter()
            .find(|(c, _)| *c == channel)
            .map_or(&[], |(_, l)| l.as_slice())
    }
    /// The colour sums of each level (`[V, V, W_l, W_l, 3, B, B]`); empty
    /// without colour.
    pub fn color_levels(&self) -> &[LevelInfo] {
        self.levels_of(Channel::Albedo)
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
    if p.tint != [1.0; 3] {
        let [r, g, b] = p.tint;
        put(keys::TINT, format!("{r} {g} {b}"));
    }
    if let Some(ao) = &p.ao {
        put(keys::AO_METHOD, ao.method.name().into());
        put(keys::AO_RAYS, ao.rays.to_string());
        put(keys::AO_DISTANCE, ao.distance.to_string());
    }
    for c in p.channels() {
        let m = channel_meta(c);
        put(m.key, m.value.into());
        put(m.definition_key, m.definition.into());
    }
    set_storage(&mut m, p);
    m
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
    let c = Container::read(path, bytes)?;
    let meta_err = |m: String| NdfError::format(path, Some(8), m);
    let get = |k: &str| c.get(path, k);
    if get(keys::FORMAT)? != FORMAT_NAME {
        return Err(meta_err(format!(
            "metadata `format` is `{}`, not `{FORMAT_NAME}`: not an ndfi imposter",
            get(keys::FORMAT)?
        )));
    }
    let version = get(keys::FORMAT_VERSION)?;
    let repr = match (version, c.metadata.get(keys::REPR).map(String::as_str)) {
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
    let res = c.number(path, keys::RES, 1, MAX_RES)?;
    let views = c.number(path, keys::VIEWS, 1, MAX_VIEWS)?;
    let bins = c.number(path, keys::BINS, 1, NormalBins::MAX_BINS)?;
    let spp = c.number(path, keys::SPP, 1, u32::MAX)?;
    let particles = c.number(path, keys::PARTICLES, 0, u64::MAX)?;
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
    // A file without a channel has no key for it (and reads as before).
    let mut channels = Vec::new();
    for channel in Channel::ALL {
        let m = channel_meta(channel);
        match c.metadata.get(m.key).map(String::as_str) {
            None => {}
            Some(v) if v == m.value => channels.push(channel),
            Some(v) => {
                return Err(meta_err(format!(
                    "metadata `{}` = `{v}` is not `{}`",
                    m.key, m.value
                )))
            }
        }
    }
    let color = channels.contains(&Channel::Albedo);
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
    // Files without the key are white (and read as before).
    let tint = match c.metadata.get(keys::TINT) {
        None => [1.0; 3],
        Some(v) => {
            // As f32, token by token: the bits the bake wrote.
            let t: Vec<f32> = v
                .split_whitespace()
                .map(|t| t.parse::<f32>().ok().filter(|c| c.is_finite()))
                .collect::<Option<_>>()
                .unwrap_or_default();
            match t[..] {
                [r, g, b] if !color => [r, g, b],
                [_, _, _] => {
                    return Err(meta_err(format!(
                        "metadata `{}` with `{}`: a coloured file holds its colours per bin",
                        keys::TINT,
                        keys::COLOR
                    )))
                }
                _ => {
                    return Err(meta_err(format!(
                        "metadata `{}` = `{v}` is not three finite numbers",
                        keys::TINT
                    )))
                }
            }
        }
    };
    let ao = match channels.contains(&Channel::Occlusion) {
        false => None,
        true => {
            let method = get(keys::AO_METHOD)?;
            let method = AoMethod::from_name(method)
                .ok_or_else(|| meta_err(format!("unknown `{}` `{method}`", keys::AO_METHOD)))?;
            let rays = get(keys::AO_RAYS)?;
            let rays = rays
                .parse()
                .map_err(|_| meta_err(format!("metadata `{}` = `{rays}`", keys::AO_RAYS)))?;
            let d = get(keys::AO_DISTANCE)?;
            let distance = d
                .parse()
                .map_err(|_| meta_err(format!("metadata `{}` = `{d}`", keys::AO_DISTANCE)))?;
            let ao = AoParams {
                method,
                rays,
                distance,
            };
            ao.validate()
                .map_err(|e| meta_err(format!("occlusion: {e}")))?;
            Some(ao)
        }
    };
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
        source: c.metadata.get(keys::SOURCE).cloned().unwrap_or_default(),
        color_legend: c.metadata.get(keys::COLOR_LEGEND).cloned(),
        tint,
        ao,
    };
    if params.channels() != channels {
        return Err(meta_err(format!(
            "channels {channels:?} do not fit each other (occlusion with colour needs `{}`)",
            keys::AO_COLOR
        )));
    }
    let res_of = level_resolutions(res);
    let (root, data_start) = (&c.root, c.data_start);
    let (levels, sparse, channel_levels, storage) = match repr {
        Repr::Dense => {
            let (levels, channel_levels, layout) =
                dense_tensors(path, root, &params, data_start, file_len)?;
            (levels, None, channel_levels, Storage::Dense(layout))
        }
        Repr::Sparse => {
            let d = sparse::parse_tensors(path, root, &params, data_start, file_len)?;
            // Levels past 0 are summed from it: no bytes of their own.
            let level = |l: usize, at: u64, bytes: u64| LevelInfo {
                res: res_of[l],
                offset: if l == 0 { at } else { 0 },
                bytes: if l == 0 { bytes } else { 0 },
            };
            let levels = (0..res_of.len())
                .map(|l| level(l, d.offset(), d.bytes))
                .collect();
            let channel_levels = d
                .channels()
                .map(|(c, at, bytes)| (c, (0..res_of.len()).map(|l| level(l, at, bytes)).collect()))
                .collect();
            (levels, Some(d.info), channel_levels, Storage::Sparse(d))
        }
    };
    let info = ImposterInfo {
        params,
        levels,
        sparse,
        channel_levels,
        frame: BoundingSphere { center, radius },
        up,
        dataset_checksum,
        particles,
        ndfi_version: c
            .metadata
            .get(keys::NDFI_VERSION)
            .cloned()
            .unwrap_or_default(),
        header_bytes: data_start,
    };
    Ok((info, c.metadata, storage))
}

/// Each channel's levels, in file order.
type ChannelLevels = Vec<(Channel, Vec<LevelInfo>)>;

/// The levels (counts, then each channel's sums) of a dense file, every tensor
/// checked against the layout of `p` and the bytes present.
fn dense_tensors(
    path: &Path,
    root: &BTreeMap<String, Value>,
    p: &BakeParams,
    data_start: u64,
    file_len: u64,
) -> Result<(Vec<LevelInfo>, ChannelLevels, Layout)> {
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
    // Counts first, then each channel's sums of the same levels.
    let n = layout.level_res.len();
    let sums = levels.split_off(n);
    let channel_levels = layout
        .channels
        .iter()
        .zip(sums.chunks(n))
        .map(|(&c, l)| (c, l.to_vec()))
        .collect();
    Ok((levels, channel_levels, layout))
}
