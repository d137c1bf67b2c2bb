//! Runtime choice of the instruction set for the hot loops that are compiled twice (the ray
//! packets and single-ray walks in [`crate::accel`], the raster tile pass): for the baseline
//! target and with AVX2 enabled. Both builds run the same operations with no FMA contraction,
//! so their results are identical bit for bit (tested beside each loop, both builds forced).
//!
//! [`Isa::run`] is the one place that enters an AVX2 build: the `unsafe` call of a
//! `#[target_feature]` function, behind a value that only exists where the CPU has AVX2.

/// An instruction set a twice-compiled loop can run with, one the running CPU has: a value
/// with AVX2 is only made by [`Isa::avx2`] (and [`Isa::detect`]), which check the CPU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Isa {
    avx2: bool,
}

impl Isa {
    /// The target's baseline (SSE2 on x86_64): every CPU has it.
    pub(crate) const BASELINE: Self = Self { avx2: false };

    /// AVX2, if the running CPU has it (whatever `FOLEY_NO_AVX2` says, so tests can compare
    /// the two builds on any machine that has both).
    #[must_use]
    pub(crate) fn avx2() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            return Some(Self { avx2: true });
        }
        None
    }

    /// What the hot loops use: AVX2 where the CPU has it, unless `FOLEY_NO_AVX2` is in the
    /// environment (read once per process).
    #[inline]
    #[must_use]
    pub(crate) fn detect() -> Self {
        static DETECTED: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *DETECTED.get_or_init(|| {
            Self::avx2()
                .filter(|_| std::env::var_os("FOLEY_NO_AVX2").is_none())
                .unwrap_or(Self::BASELINE)
        })
    }

    /// Whether this is AVX2.
    #[cfg(test)]
    #[must_use]
    pub(crate) fn is_avx2(self) -> bool {
        self.avx2
    }

    /// Runs `body` compiled for this instruction set. Pass an `#[inline(always)]` closure
    /// whose callees on the hot path are `#[inline(always)]` too: only code inlined into the
    /// `#[target_feature]` function below is compiled with AVX2. A closure without the
    /// attribute is only a candidate for inlining, and a large body called from both builds
    /// may be left out of line, compiled for the baseline, in both.
    #[inline(always)]
    pub(crate) fn run<R>(self, body: impl FnOnce() -> R) -> R {
        /// `body` compiled with AVX2.
        ///
        /// # Safety
        /// The CPU must support AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(unsafe_code)]
        unsafe fn with_avx2<R>(body: impl FnOnce() -> R) -> R {
            body()
        }
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        if self.avx2 {
            // SAFETY: an `Isa` with `avx2` set is only made where the CPU was detected to have
            // AVX2 (`Isa::avx2`).
            return unsafe { with_avx2(body) };
        }
        body()
    }
}

impl Default for Isa {
    /// [`Isa::detect`].
    fn default() -> Self {
        Self::detect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn avx2_only_where_the_cpu_has_it() {
        #[cfg(target_arch = "x86_64")]
        let cpu = std::arch::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let cpu = false;
        assert_eq!(Isa::avx2().is_some(), cpu);
        assert!(Isa::avx2().is_none_or(Isa::is_avx2));
        assert!(!Isa::BASELINE.is_avx2());
        if !cpu {
            assert_eq!(Isa::detect(), Isa::BASELINE);
        }
        let no_avx2 = std::env::var_os("FOLEY_NO_AVX2").is_some();
        assert_eq!(Isa::detect().is_avx2(), cpu && !no_avx2);
    }

    #[test]
    fn run_returns_the_body_result_in_both_builds() {
        let data: Vec<f32> = (0..1000).map(|i| i as f32 * 0.37).collect();
        let sum = |isa: Isa| {
            isa.run(
                #[inline(always)]
                || data.iter().map(|x| x * x).sum::<f32>(),
            )
        };
        let baseline = sum(Isa::BASELINE);
        match Isa::avx2() {
            Some(avx2) => assert_eq!(sum(avx2).to_bits(), baseline.to_bits()),
            None => println!("this CPU has no AVX2: only the baseline build runs"),
        }
    }
}
