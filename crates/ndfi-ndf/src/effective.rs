//! Effective BRDFs (thesis §4.3.3): for a fixed glyph BRDF, each pixel's NDF
//! convolved with it once, tabulated over light directions, so that shading
//! is one bilinear lookup per light instead of `B²` BRDF evaluations.
//!
//! Table entry `T_k[p][d] = Σ_b NDF_k[p][b] · f_r(n_b, l_d, ω_k) · max(0, n_b·l_d)`
//! (RGB, tint white) for the light directions `l_d` at the cell centres of a
//! full-sphere octahedral `L×L` grid ([`ViewGrid`]). A light of irradiance `E`
//! from `l` then adds `E ⊙ bilinear_d(T_k[p], l)`. Ambient is `coverage ·
//! ambient`. Environments are not tabulated (they would need the table
//! integrated against the map per frame); [`shade_effective`] ignores them.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use ndfi_math::{Image, Vec3, ViewGrid};
use ndfi_raycast::ViewBasis;
use ndfi_shade::{Brdf, Lighting};
use rayon::prelude::*;

use crate::container::{header_json, Container, TensorEntry};
use crate::error::{NdfError, Result};
use crate::format::Imposter;

/// The `format` metadata value of an effective-BRDF file.
pub const EFFECTIVE_FORMAT: &str = "ndfi-effective-brdf";
/// Most light cells per side accepted.
pub const MAX_LIGHT_RES: u32 = 64;

/// Every view's table at one resolution, in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct EffectiveBrdf {
    /// Side `W` of each view's table.
    pub res: u32,
    /// The imposter's view grid.
    pub views: ViewGrid,
    /// Light directions: a full-sphere octahedral `L×L` grid.
    pub lights: ViewGrid,
    /// `[V², W, W, L², 3]` row-major (`d = j·L + i` as in [`ViewGrid`]).
    pub table: Vec<f32>,
    /// `[V², W, W]`: `Σ_b NDF`.
    pub coverage: Vec<f32>,
}

impl EffectiveBrdf {
    fn per_pixel(&self) -> usize {
        self.lights.len() * 3
    }

    /// Bytes held (table and coverage).
    pub fn memory_bytes(&self) -> usize {
        (self.table.len() + self.coverage.len()) * 4
    }

    /// Tabulates `brdf` for every view of level `level` of `imp`.
    pub fn compute(imp: &Imposter, brdf: &dyn Brdf, light_res: u32, level: usize) -> Result<Self> {
        let info = imp.info();
        if !(1..=MAX_LIGHT_RES).contains(&light_res) {
            return Err(NdfError::Params(format!(
                "light_res = {light_res} is outside 1..={MAX_LIGHT_RES}"
            )));
        }
        let w = info
            .levels
            .get(level)
            .ok_or_else(|| {
                NdfError::Params(format!(
                    "level {level} does not exist ({} levels)",
                    info.levels.len()
                ))
            })?
            .res as usize;
        let views = info.view_grid();
        let lights = ViewGrid::new(light_res, false);
        let light_dirs = lights.directions();
        let bins = info.normal_bins();
        let b2 = bins.len();
        let per_pixel = light_dirs.len() * 3;
        let mut table = Vec::with_capacity(views.len() * w * w * per_pixel);
        let mut coverage = Vec::with_capacity(views.len() * w * w);
        for (k, omega) in views.directions().into_iter().enumerate() {
            let basis = ViewBasis::from_direction(omega, info.up);
            // M[b][d] = f_r(n_b, l_d, ω)·max(0, n_b·l_d), RGB.
            let mut m = vec![0.0f32; b2 * per_pixel];
            for (b, nb) in bins.representatives().iter().enumerate() {
                let n = basis.to_world(*nb).normalize();
                for (d, &l) in light_dirs.iter().enumerate() {
                    let cos = n.dot(l);
                    if cos > 0.0 {
                        let f = brdf.eval(n, l, omega);
                        for c in 0..3 {
                            m[b * per_pixel + d * 3 + c] = f[c] * cos as f32;
                        }
                    }
                }
            }
            let slice = imp
                .view_slice(level, k)
                .expect("indices come from the validated header");
            let mut view_table = vec![0.0f32; w * w * per_pixel];
            view_table
                .par_chunks_mut(per_pixel)
                .zip(slice.par_chunks(b2))
                .for_each(|(t, hist)| {
                    // Sparse axpy in bin order: most bins of a pixel are empty.
                    for (b, &h) in hist.iter().enumerate() {
                        if h != 0.0 {
                            let row = &m[b * per_pixel..(b + 1) * per_pixel];
                            for (o, r) in t.iter_mut().zip(row) {
                                *o += h * r;
                            }
                        }
                    }
                });
            table.extend_from_slice(&view_table);
            coverage.extend(slice.chunks(b2).map(|h| h.iter().sum::<f32>()));
        }
        Ok(EffectiveBrdf {
            res: w as u32,
            views,
            lights,
            table,
            coverage,
        })
    }

    /// Writes a safetensors file with tensors `effective` `[V, V, W, W, L, L, 3]`
    /// and `coverage` `[V, V, W, W]` (F32), and metadata describing both grids.
    pub fn write(&self, path: &Path, description: &str) -> Result<()> {
        let (v, w, l) = (self.views.v as u64, self.res as u64, self.lights.v as u64);
        let table: &[u8] = bytemuck::cast_slice(&self.table);
        let cov: &[u8] = bytemuck::cast_slice(&self.coverage);
        let tensors = [
            TensorEntry {
                name: "effective".into(),
                dtype: "F32",
                shape: vec![v, v, w, w, l, l, 3],
                bytes: table.len() as u64,
            },
            TensorEntry {
                name: "coverage".into(),
                dtype: "F32",
                shape: vec![v, v, w, w],
                bytes: cov.len() as u64,
            },
        ];
        let meta: BTreeMap<String, String> = [
            ("format", EFFECTIVE_FORMAT.to_string()),
            ("res", self.res.to_string()),
            ("views", self.views.v.to_string()),
            ("hemisphere", self.views.hemisphere.to_string()),
            ("light_res", self.lights.v.to_string()),
            (
                "light_map",
                "full-sphere octahedral, light (i,j) at the cell centre ((i+0.5)/L, (j+0.5)/L), \
                 d = j*L + i; world axes"
                    .to_string(),
            ),
            (
                "definition",
                "effective[k][p][d] = sum_b NDF_k[p][b] * f_r(n_b, l_d, omega_k) * max(0, n_b.l_d), \
                 linear RGB per unit irradiance, tint white"
                    .to_string(),
            ),
            ("brdf", description.to_string()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v))
        .collect();
        let header = header_json(&meta, &tensors, 0);
        ndfi_atomic::write_atomic(path, |f| {
            f.write_all(&(header.len() as u64).to_le_bytes())?;
            f.write_all(&header)?;
            f.write_all(table)?;
            f.write_all(cov)
        })
        .map_err(|e| {
            let (ndfi_atomic::WriteError::Io(e) | ndfi_atomic::WriteError::Write(e)) = e;
            NdfError::io(path, e)
        })
    }

    /// Reads a table written by [`Self::write`]. `Ok(None)` if `path` is a
    /// safetensors file of another kind (e.g. an imposter), so callers can
    /// try the next reader; every size is checked against the header's
    /// grids and the bytes present before anything is copied.
    pub fn try_open(path: &Path) -> Result<Option<Self>> {
        use safetensors::SafeTensors;
        let map = ndfi_particles::mmap::map_file(path).map_err(|e| NdfError::io(path, e))?;
        let bad = |m: String| NdfError::format(path, None, m);
        // Read the metadata from the raw header, so that a damaged table is
        // still recognised as a table (and rejected) rather than passed on.
        let Ok(c) = Container::read(path, &map) else {
            return Ok(None);
        };
        if c.metadata.get("format").map(String::as_str) != Some(EFFECTIVE_FORMAT) {
            return Ok(None);
        }
        let num = |k: &str, hi: u32| c.number(path, k, 1, hi);
        let (res, v, l) = (
            num("res", crate::MAX_RES)?,
            num("views", crate::MAX_VIEWS)?,
            num("light_res", MAX_LIGHT_RES)?,
        );
        let hemisphere = c.metadata.get("hemisphere").map(String::as_str) == Some("true");
        let st = SafeTensors::deserialize(&map[..]).map_err(|e| bad(e.to_string()))?;
        let (vu, wu, lu) = (v as usize, res as usize, l as usize);
        let tensor = |name: &str, shape: Vec<usize>| -> Result<Vec<f32>> {
            let t = st
                .tensor(name)
                .map_err(|_| bad(format!("tensor `{name}` is missing")))?;
            if t.dtype() != safetensors::Dtype::F32 || t.shape() != shape.as_slice() {
                return Err(bad(format!(
                    "tensor `{name}` is {:?} {:?}, expected F32 {shape:?}",
                    t.dtype(),
                    t.shape()
                )));
            }
            Ok(t.data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect())
        };
        Ok(Some(EffectiveBrdf {
            res,
            views: ViewGrid::new(v, hemisphere),
            lights: ViewGrid::new(l, false),
            table: tensor("effective", vec![vu, vu, wu, wu, lu, lu, 3])?,
            coverage: tensor("coverage", vec![vu, vu, wu, wu])?,
        }))
    }

    /// Shades view `view` (file index) at the table's resolution: per pixel
    /// `Σ_j E_j ⊙ bilinear(T[p], l_j) + coverage·ambient + (1 − coverage)·bg`.
    /// The environment of `lighting` is not included (see the module docs).
    pub fn shade_view(&self, view: usize, lighting: &Lighting) -> Image {
        let w = self.res as usize;
        let pp = self.per_pixel();
        let base = view * w * w;
        // Per light: its four table cells and weights, premultiplied by E.
        let taps: Vec<[(usize, [f32; 3]); 4]> = lighting
            .lights
            .iter()
            .map(|light| {
                self.lights.bilinear(light.dir).map(|((i, j), wt)| {
                    let d = (j * self.lights.v + i) as usize;
                    (d * 3, light.intensity.map(|e| e * wt as f32))
                })
            })
            .collect();
        let bg = lighting.background;
        let mut img = Image::new(self.res, self.res, [0.0; 4]);
        img.pixels.par_iter_mut().enumerate().for_each(|(p, px)| {
            let t = &self.table[(base + p) * pp..(base + p + 1) * pp];
            let cov = self.coverage[base + p];
            let mut acc = lighting.ambient.map(|a| a * cov);
            for light in &taps {
                for &(at, e) in light {
                    for c in 0..3 {
                        acc[c] += e[c] * t[at + c];
                    }
                }
            }
            let open = 1.0 - cov;
            *px = [
                acc[0] + open * bg[0],
                acc[1] + open * bg[1],
                acc[2] + open * bg[2],
                cov + open * bg[3],
            ];
        });
        img
    }
}

/// Tabulates `brdf` over `light_res²` light directions for every view of
/// `level` and writes the table to `out` (see [`EffectiveBrdf::write`]).
pub fn effective_brdf(
    imp: &Imposter,
    brdf: &dyn Brdf,
    description: &str,
    light_res: u32,
    level: usize,
    out: &Path,
) -> Result<EffectiveBrdf> {
    let eff = EffectiveBrdf::compute(imp, brdf, light_res, level)?;
    eff.write(out, description)?;
    Ok(eff)
}

/// The nearest baked view of `omega`, shaded from the table.
pub fn shade_effective(eff: &EffectiveBrdf, omega: Vec3, lighting: &Lighting) -> Image {
    let (i, j) = eff.views.nearest(omega);
    eff.shade_view((j * eff.views.v + i) as usize, lighting)
}
