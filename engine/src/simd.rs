//! Runtime choice of the instruction set for the hot loops that are compiled twice (the ray
//! packets and single-ray walks in [`crate::accel`], the raster tile pass): for the baseline
//! target and with AVX2 enabled. Both builds run the same operations with no FMA contraction,
//! so their results are identical bit for bit.

/// Whether the running CPU has AVX2. `FOLEY_NO_AVX2` in the environment turns it off (to
/// compare the two builds).
#[inline]
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        static AVX2: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        *AVX2.get_or_init(|| {
            std::arch::is_x86_feature_detected!("avx2")
                && std::env::var_os("FOLEY_NO_AVX2").is_none()
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}
