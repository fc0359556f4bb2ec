//! The sRGB transfer curve (IEC 61966-2-1). It lives here, not in the file
//! crates, because both encoders and image metrics need it and the metrics
//! must not pull in codecs.

/// Linear [0,1] → sRGB-encoded [0,1]. Inputs outside [0,1] are clamped: the
/// curve describes what an 8/16-bit display file can hold.
#[inline]
pub fn linear_to_srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// Inverse of [`linear_to_srgb`].
#[inline]
pub fn srgb_to_linear(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.040_45 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curve_is_continuous_at_the_breakpoint_and_clamps() {
        // The two pieces meet at linear 0.0031308 / encoded 0.04045.
        let below = linear_to_srgb(0.003_130_8);
        let above = linear_to_srgb(0.003_130_9);
        assert!((below - 0.040_45).abs() < 1e-5 && (above - below).abs() < 1e-5);
        assert_eq!(linear_to_srgb(-1.0), 0.0);
        assert_eq!(linear_to_srgb(7.0), linear_to_srgb(1.0));
        assert_eq!(srgb_to_linear(2.0), srgb_to_linear(1.0));
    }

    #[test]
    fn every_8bit_code_survives_decode_then_encode() {
        // PNG readers decode with srgb_to_linear and writers encode with
        // linear_to_srgb: an 8-bit file must come back unchanged.
        for code in 0..=255u8 {
            let back = linear_to_srgb(srgb_to_linear(code as f32 / 255.0)) * 255.0;
            assert_eq!((back + 0.5) as u8, code);
        }
    }
}
