//! What the CPU can do, as proof tokens, and the one cache hint the kernels
//! use: the single home of the x86-64 feature checks of every ndfi crate.
//!
//! A token ([`Avx2`], [`Avx2F16c`]) is a zero-sized proof that the CPU has
//! the features it names: its only constructor is its `detect`, so code
//! holding one may run those instructions, and an `unsafe` call into a
//! `#[target_feature]` function needs no argument beyond "the token exists".
//! Off x86-64 the tokens are uninhabited: `detect` is always `None`, and the
//! paths taking one compile away.

/// Proof that the CPU has AVX2: only [`Avx2::detect`] makes one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug)]
pub struct Avx2(());

/// Without x86-64 there is no AVX2, and no token to hold.
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Copy, Debug)]
pub enum Avx2 {}

impl Avx2 {
    /// `Some` exactly where the CPU has AVX2.
    #[inline]
    pub fn detect() -> Option<Avx2> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Some(Avx2(()));
        }
        None
    }

    /// `f()`, inlined into a function compiled for AVX2, so that
    /// `#[inline(always)]` kernels called from `f` inline into its loops and
    /// they may use wide vectors.
    #[inline(always)]
    pub fn run<R>(self, f: impl FnOnce() -> R) -> R {
        #[cfg(target_arch = "x86_64")]
        {
            #[target_feature(enable = "avx2")]
            fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
                f()
            }
            // SAFETY: `self` exists, so the CPU has AVX2.
            unsafe { with_avx2(f) }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = f;
            match self {}
        }
    }
}

/// Proof that the CPU has AVX2 and F16C: only [`Avx2F16c::detect`] makes
/// one.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy, Debug)]
pub struct Avx2F16c(());

/// Without x86-64 there is no AVX2 or F16C, and no token to hold.
#[cfg(not(target_arch = "x86_64"))]
#[derive(Clone, Copy, Debug)]
pub enum Avx2F16c {}

impl Avx2F16c {
    /// `Some` exactly where the CPU has both AVX2 and F16C.
    #[inline]
    pub fn detect() -> Option<Avx2F16c> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("f16c")
        {
            return Some(Avx2F16c(()));
        }
        None
    }
}

/// Asks for the cache line holding `at` to be brought into every cache
/// level (`_MM_HINT_T0`). A hint only: it reads nothing and cannot fault, so
/// any address is allowed (one past a slice's end, or further, included;
/// compute it with `wrapping_add` to keep the arithmetic defined). A no-op
/// off x86-64.
#[inline(always)]
pub fn prefetch<T>(at: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is only a hint; any address is allowed.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(at.cast())
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = at;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_agree_with_the_cpu() {
        #[cfg(target_arch = "x86_64")]
        {
            assert_eq!(
                Avx2::detect().is_some(),
                std::arch::is_x86_feature_detected!("avx2")
            );
            assert_eq!(
                Avx2F16c::detect().is_some(),
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("f16c")
            );
        }
        #[cfg(not(target_arch = "x86_64"))]
        assert!(Avx2::detect().is_none() && Avx2F16c::detect().is_none());
        if let Some(avx2) = Avx2::detect() {
            assert_eq!(avx2.run(|| 6 * 7), 42);
        }
    }

    #[test]
    fn prefetch_takes_any_address() {
        let v = [1u64; 4];
        prefetch(v.as_ptr());
        prefetch(v.as_ptr().wrapping_add(1 << 20));
        prefetch(std::ptr::null::<u8>());
        assert_eq!(v, [1; 4]);
    }
}
