//! A view's hit samples detached from any scene (docs/design.md §5.4): what
//! a process of a distributed bake hands the process that writes the file.
//! Baking a [`ViewHits`] gives the bits that baking the view from the scene
//! gives, because the bake sees nothing else of a view than each pixel's
//! hits in sample order: their view-plane normals and, with colour, the
//! albedo of each hit's particle.

use std::ops::Range;

use ndfi_raycast::{Camera, Depth, Sampler};
use rayon::prelude::*;

use crate::error::{NdfError, Result};
use crate::film::{NormalSink, SampleSink, ViewSamples};

/// Rows of pixels a [`ViewHits`] hands the bake at a time: the unit of its
/// parallel loop (any whole number of row pairs gives the same bits).
const BAND_PIXELS: u32 = 16;

/// The hits of pixel rows `rows` of one view, pixel by pixel in row-major
/// order, each pixel's in sample order, misses left out.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewHits {
    cam: Camera,
    spp: u32,
    rows: Range<u32>,
    /// Hits per pixel.
    counts: Vec<u32>,
    /// Where each pixel's hits start: `counts.len() + 1` prefix sums.
    starts: Vec<usize>,
    normals: Vec<[f32; 2]>,
    /// The linear albedo of each hit's particle; empty without colour.
    albedo: Vec<[f32; 3]>,
}

impl ViewHits {
    /// From its parts: `counts[p]` hits for pixel `p` of `rows` (all
    /// columns), whose normals (and albedos, if `albedo` is not empty) follow
    /// one another. Checked, as parts that crossed a network are.
    pub fn new(
        cam: Camera,
        spp: u32,
        rows: Range<u32>,
        counts: Vec<u32>,
        normals: Vec<[f32; 2]>,
        albedo: Vec<[f32; 3]>,
    ) -> Result<ViewHits> {
        let bad = |m: String| Err(NdfError::Protocol(format!("view hits: {m}")));
        let pixels = rows.len() * cam.width() as usize;
        if rows.end > cam.height() || counts.len() != pixels {
            return bad(format!(
                "{} pixel counts for rows {rows:?} of a {}×{} view",
                counts.len(),
                cam.width(),
                cam.height()
            ));
        }
        let s2 = spp as usize * spp as usize;
        let mut starts = Vec::with_capacity(pixels + 1);
        let mut at = 0usize;
        starts.push(0);
        for &c in &counts {
            if c as usize > s2 {
                return bad(format!("a pixel holds {c} hits, more than S² = {s2}"));
            }
            at += c as usize;
            starts.push(at);
        }
        if normals.len() != at || !(albedo.is_empty() || albedo.len() == at) {
            return bad(format!(
                "{} normals and {} albedos for {at} hits",
                normals.len(),
                albedo.len()
            ));
        }
        Ok(ViewHits {
            cam,
            spp,
            rows,
            counts,
            starts,
            normals,
            albedo,
        })
    }

    /// Every hit of `sampler`'s view (all its rows), sampled in parallel;
    /// with `albedo` (by particle index) each hit's albedo beside it.
    pub fn from_sampler(sampler: &Sampler<'_>, albedo: Option<&[[f32; 3]]>) -> ViewHits {
        let cam = *sampler.camera();
        let h = cam.height();
        let band = sampler.band_pixels().max(1);
        let parts: Vec<ViewHits> = (0..h.div_ceil(band))
            .into_par_iter()
            .map(|b| {
                let rows = b * band..((b + 1) * band).min(h);
                let mut part = ViewHits::empty(cam, sampler.spp(), rows.clone());
                sampler.view_samples(rows, &mut |_, _, normals, ids| {
                    part.push_normals(
                        normals,
                        ids.iter().filter_map(|&i| Some(albedo?[i as usize])),
                    );
                });
                part
            })
            .collect();
        ViewHits::concat(parts).expect("bands in order")
    }

    /// From every sample of rows `rows`, misses included: `S²` [`Depth`]s a
    /// pixel in sample order, pixels row-major, and with colour each
    /// sample's albedo (what compositing several processes' samples by
    /// [`Depth::wins_over`] leaves).
    pub fn from_samples(
        cam: Camera,
        spp: u32,
        rows: Range<u32>,
        depths: &[Depth],
        albedo: Option<&[[f32; 3]]>,
    ) -> Result<ViewHits> {
        let s2 = spp as usize * spp as usize;
        let samples = rows.len() * cam.width() as usize * s2;
        if depths.len() != samples || albedo.is_some_and(|a| a.len() != samples) {
            return Err(NdfError::Protocol(format!(
                "view hits: {} samples for the {samples} of rows {rows:?}",
                depths.len()
            )));
        }
        let mut out = ViewHits::empty(cam, spp, rows);
        let mut normals = Vec::with_capacity(s2);
        let mut colors = Vec::with_capacity(s2);
        for (p, pixel) in depths.chunks_exact(s2.max(1)).enumerate() {
            normals.clear();
            colors.clear();
            for (i, d) in pixel.iter().enumerate() {
                if d.is_hit() {
                    normals.push(d.normal);
                    colors.extend(albedo.map(|a| a[p * s2 + i]));
                }
            }
            out.push_normals(&normals, colors.iter().copied());
        }
        Ok(out)
    }

    /// The hits of consecutive row ranges as one (`parts` in row order).
    pub fn concat(parts: Vec<ViewHits>) -> Result<ViewHits> {
        let mut parts = parts.into_iter();
        let Some(mut all) = parts.next() else {
            return Err(NdfError::Protocol("view hits: no parts".into()));
        };
        for p in parts {
            if p.rows.start != all.rows.end
                || p.cam != all.cam
                || p.spp != all.spp
                || (!p.normals.is_empty()
                    && !all.normals.is_empty()
                    && p.albedo.is_empty() != all.albedo.is_empty())
            {
                return Err(NdfError::Protocol(format!(
                    "view hits: rows {:?} do not follow rows {:?} of the same view",
                    p.rows, all.rows
                )));
            }
            let base = all.normals.len();
            all.rows.end = p.rows.end;
            all.counts.extend_from_slice(&p.counts);
            all.starts.extend(p.starts[1..].iter().map(|s| s + base));
            all.normals.extend_from_slice(&p.normals);
            all.albedo.extend_from_slice(&p.albedo);
        }
        Ok(all)
    }

    fn empty(cam: Camera, spp: u32, rows: Range<u32>) -> ViewHits {
        ViewHits {
            cam,
            spp,
            rows,
            counts: Vec::new(),
            starts: vec![0],
            normals: Vec::new(),
            albedo: Vec::new(),
        }
    }

    /// Appends the next pixel's hits.
    fn push_normals(&mut self, normals: &[[f32; 2]], albedo: impl Iterator<Item = [f32; 3]>) {
        self.counts.push(normals.len() as u32);
        self.normals.extend_from_slice(normals);
        self.albedo.extend(albedo);
        self.starts.push(self.normals.len());
    }

    pub fn camera(&self) -> &Camera {
        &self.cam
    }

    pub fn rows(&self) -> Range<u32> {
        self.rows.clone()
    }

    /// Hits per pixel, row-major over [`Self::rows`].
    pub fn counts(&self) -> &[u32] {
        &self.counts
    }

    /// Every hit's view-plane normal, pixel after pixel.
    pub fn normals(&self) -> &[[f32; 2]] {
        &self.normals
    }

    /// Every hit's albedo (empty without colour).
    pub fn albedo(&self) -> &[[f32; 3]] {
        &self.albedo
    }

    /// Bytes of the three arrays: what sending them moves.
    pub fn payload_bytes(&self) -> u64 {
        (self.counts.len() * 4 + self.normals.len() * 8 + self.albedo.len() * 12) as u64
    }

    /// Hits `(first index, normals)` of pixel `(x, y)`.
    fn pixel(&self, x: u32, y: u32) -> (usize, &[[f32; 2]]) {
        let p = (y - self.rows.start) as usize * self.cam.width() as usize + x as usize;
        let (a, b) = (self.starts[p], self.starts[p + 1]);
        (a, &self.normals[a..b])
    }
}

impl ViewSamples for ViewHits {
    fn camera(&self) -> &Camera {
        &self.cam
    }
    fn spp(&self) -> u32 {
        self.spp
    }
    fn band_pixels(&self) -> u32 {
        BAND_PIXELS
    }
    fn view_normals(&self, rows: Range<u32>, sink: &mut NormalSink<'_>) {
        for y in rows {
            for x in 0..self.cam.width() {
                sink(x, y, self.pixel(x, y).1);
            }
        }
    }
    /// The "particle index" of a hit is its index into [`ViewHits::albedo`].
    fn view_samples(&self, rows: Range<u32>, sink: &mut SampleSink<'_>) {
        let mut ids = Vec::with_capacity((self.spp * self.spp) as usize);
        for y in rows {
            for x in 0..self.cam.width() {
                let (first, normals) = self.pixel(x, y);
                ids.clear();
                ids.extend((first..first + normals.len()).map(|i| i as u32));
                sink(x, y, normals, &ids);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use ndfi_math::Vec3;
    use ndfi_particles::BoundingSphere;
    use ndfi_raycast::ViewBasis;

    use super::*;

    /// Hits that do not fit their view are a fault of the job's messages,
    /// not the caller's parameters (Python reports those as `ValueError`).
    #[test]
    fn malformed_hits_are_a_protocol_error() {
        let frame = BoundingSphere {
            center: Vec3::new(0.0, 0.0, 0.0),
            radius: 1.0,
        };
        let basis = ViewBasis::from_direction(Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 0.0, 1.0));
        let cam = Camera::ortho(frame, basis, 4, 4);
        let e = ViewHits::new(cam, 1, 0..1, vec![0; 3], Vec::new(), Vec::new()).unwrap_err();
        assert!(
            matches!(&e, NdfError::Protocol(m) if m.contains("3 pixel counts")),
            "{e}"
        );
        assert!(e.to_string().starts_with("job protocol: view hits:"), "{e}");
        assert!(matches!(
            ViewHits::concat(Vec::new()),
            Err(NdfError::Protocol(_))
        ));
    }
}
