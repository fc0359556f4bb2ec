/// Upper bounds on what a reader may allocate because a file said so
/// (modelled on image-rs's `Limits`). Counts read from a header are checked
/// against these and against the bytes actually present before any buffer is
/// sized from them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Most particles a single read may return.
    pub max_particles: u64,
    /// Most bytes of particle data a single read may allocate.
    pub max_alloc_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            // 2^31 particles: far beyond the thesis's 48M, still addressable by u32 indices.
            max_particles: 1 << 31,
            max_alloc_bytes: 64 << 30,
        }
    }
}

impl Limits {
    pub fn none() -> Self {
        Limits {
            max_particles: u64::MAX,
            max_alloc_bytes: u64::MAX,
        }
    }

    /// Checks that `count` items of `bytes_each` bytes fit these limits.
    /// Returns a description of the violation for the caller to place in an error.
    pub fn check(&self, count: u64, bytes_each: u64) -> Result<(), String> {
        if count > self.max_particles {
            return Err(format!(
                "{count} particles exceed the limit of {}",
                self.max_particles
            ));
        }
        match count.checked_mul(bytes_each) {
            Some(b) if b <= self.max_alloc_bytes => Ok(()),
            _ => Err(format!(
                "{count} particles of {bytes_each} bytes exceed the allocation limit of {} bytes",
                self.max_alloc_bytes
            )),
        }
    }
}
