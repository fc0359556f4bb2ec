/// SplitMix64 finaliser: a stateless hash of one u64. Used wherever a
/// deterministic pseudo-random value must depend only on an index and a seed,
/// so results never depend on thread scheduling.
#[inline]
pub fn hash_u64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Sequential SplitMix64 generator (Steele, Lea, Flood 2014). Small, fast and
/// reproducible across platforms; streams are split by seeding with
/// `hash_u64(seed ^ stream)`.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }
    /// An independent stream for item `index` of a computation seeded by `seed`.
    pub fn stream(seed: u64, index: u64) -> Self {
        SplitMix64::new(hash_u64(seed ^ hash_u64(index)))
    }
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 53 bits of resolution.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    /// Uniform in [0, 1) as f32 (24 bits).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u32 << 24) as f32)
    }
    /// A direction uniform on the unit sphere (rejection from the cube,
    /// discarding points too near the centre to normalise well).
    pub fn next_unit_vector(&mut self) -> crate::Vec3 {
        loop {
            let v = crate::Vec3::new(
                self.next_f64() * 2.0 - 1.0,
                self.next_f64() * 2.0 - 1.0,
                self.next_f64() * 2.0 - 1.0,
            );
            let l = v.dot(v).sqrt();
            if (0.1..=1.0).contains(&l) {
                return v * (1.0 / l);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_vectors_are_unit_and_cover_every_octant() {
        let mut r = SplitMix64::new(7);
        let mut octants = [0u32; 8];
        for _ in 0..4000 {
            let v = r.next_unit_vector();
            assert!((v.dot(v) - 1.0).abs() < 1e-12);
            octants[(v.x > 0.0) as usize
                | ((v.y > 0.0) as usize) << 1
                | ((v.z > 0.0) as usize) << 2] += 1;
        }
        // Uniform: 500 each; far below 400 or above 600 would be a bias.
        assert!(
            octants.iter().all(|&n| (400..600).contains(&n)),
            "{octants:?}"
        );
    }

    #[test]
    fn known_first_value() {
        // Reference value of SplitMix64 seeded with 0 (from the published algorithm).
        assert_eq!(SplitMix64::new(0).next_u64(), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn unit_floats_stay_in_range_and_average_half() {
        let mut r = SplitMix64::new(42);
        let n = 100_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let v = r.next_f64();
            assert!((0.0..1.0).contains(&v));
            sum += v;
        }
        assert!((sum / n as f64 - 0.5).abs() < 0.01);
    }
}
