/// The `S×S` stratified sample positions inside a pixel, in pixel units from
/// its top-left corner (y down): `((i+0.5)/S, (j+0.5)/S)`, row `j` outer,
/// column `i` inner. `S = 1` is the pixel centre (direct particle rendering).
/// Every consumer (render, bake) takes sample `k = j·S + i` of a pixel from
/// here, so `k` names the same position everywhere.
pub fn sample_offsets(s: u32) -> impl Iterator<Item = (f64, f64)> + Clone {
    (0..s * s).map(move |k| sample_offset(s, k))
}

/// Offset of sample `k` of [`sample_offsets`].
#[inline]
pub fn sample_offset(s: u32, k: u32) -> (f64, f64) {
    let inv = 1.0 / s as f64;
    (((k % s) as f64 + 0.5) * inv, ((k / s) as f64 + 0.5) * inv)
}

/// Which of the `S×S` strata of every pixel a sampler takes: along each
/// axis the stratum indices `first + t·step` for `t < S/step`, so a square
/// sub-grid of [`sample_offsets`]' positions, computed by the same
/// expression, bit for bit. [`Strata::full`] is every stratum. The
/// progressive live NDF samples [`Strata::rounds`], each round's grid
/// holding the one before.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Strata {
    s: u32,
    step: u32,
    first: u32,
}

impl Strata {
    /// All `S×S` strata.
    pub fn full(s: u32) -> Strata {
        assert!(s >= 1, "at least one sample per side");
        Strata {
            s,
            step: 1,
            first: 0,
        }
    }

    /// The grid's `S`.
    pub fn grid(&self) -> u32 {
        self.s
    }

    /// Samples taken per pixel side, `S/step`.
    pub fn per_side(&self) -> u32 {
        self.s / self.step
    }

    /// Offset (pixel units) of the `t`-th taken stratum along either axis:
    /// `(i + 0.5)/S` with `i = first + t·step`, the expression of
    /// [`sample_offset`].
    #[inline]
    pub fn offset(&self, t: u32) -> f64 {
        let inv = 1.0 / self.s as f64;
        ((self.first + t * self.step) as f64 + 0.5) * inv
    }

    /// The index `k` in [`sample_offsets`]`(S)` of taken sample (`tx`, `ty`).
    pub fn sample_index(&self, tx: u32, ty: u32) -> u32 {
        (self.first + ty * self.step) * self.s + self.first + tx * self.step
    }

    /// Nested rounds ending in [`Strata::full`]: one sample a pixel (the
    /// stratum nearest the centre), then grids growing by the smallest
    /// prime factor left (`S = 4`: 1, 2×2, 4×4; `S = 6`: 1, 2×2, 6×6).
    /// Each round's strata contain the previous round's, so its samples
    /// include every sample taken before.
    pub fn rounds(s: u32) -> Vec<Strata> {
        assert!(s >= 1, "at least one sample per side");
        let centre = s / 2;
        let mut out = Vec::new();
        let mut m = 1;
        loop {
            let step = s / m;
            out.push(Strata {
                s,
                step,
                first: centre % step,
            });
            if m == s {
                return out;
            }
            let rest = s / m;
            let p = (2..=rest)
                .find(|p| rest.is_multiple_of(*p))
                .expect("rest > 1");
            m *= p;
        }
    }
}
