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
