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

/// Proof that the running CPU has AVX2: made only inside [`Isa::run_with`]'s AVX2 build, so
/// code holding one may use AVX2 intrinsics (see [`mask_le8`]). A body given `None` runs in
/// the baseline build; after inlining, the `Option` is a constant in each build, so the test
/// of it costs nothing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Avx2 {
    _cpu_has_it: (),
}

impl Isa {
    /// [`Isa::run`], the body told which build it is in: `Some(Avx2)` in the AVX2 build,
    /// `None` in the baseline one (the same inlining rules as [`Isa::run`]).
    #[inline(always)]
    pub(crate) fn run_with<R>(self, body: impl FnOnce(Option<Avx2>) -> R) -> R {
        /// `body` compiled with AVX2, given the token.
        ///
        /// # Safety
        /// The CPU must support AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(unsafe_code)]
        unsafe fn with_avx2<R>(body: impl FnOnce(Option<Avx2>) -> R) -> R {
            body(Some(Avx2 { _cpu_has_it: () }))
        }
        #[cfg(target_arch = "x86_64")]
        #[allow(unsafe_code)]
        if self.avx2 {
            // SAFETY: as in `Isa::run`.
            return unsafe { with_avx2(body) };
        }
        body(None)
    }
}

/// The mask of the lanes `c` with `a[c] <= b[c]` (false where either is NaN): bit `c` for
/// lane `c`. With AVX2 one compare and one `vmovmskps`; in the baseline build two SSE
/// compares and `movmskps` through glam (a shift-and-or reduction of the eight lanes, which
/// is what the compiler makes of a plain loop, cost seven shuffles and ors).
#[inline(always)]
#[must_use]
pub(crate) fn mask_le8(avx2: Option<Avx2>, a: &[f32; 8], b: &[f32; 8]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    if avx2.is_some() {
        use std::arch::x86_64::{_CMP_LE_OQ, _mm256_cmp_ps, _mm256_loadu_ps, _mm256_movemask_ps};
        // SAFETY: an `Avx2` exists only where the CPU has AVX2 (`Isa::run_with`), and the
        // loads read exactly the two eight-float arrays.
        return unsafe {
            let (a, b) = (_mm256_loadu_ps(a.as_ptr()), _mm256_loadu_ps(b.as_ptr()));
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a, b)) as u32
        };
    }
    let _ = avx2;
    let half = |k: usize| {
        let v = |x: &[f32; 8]| glam::Vec4::new(x[k], x[k + 1], x[k + 2], x[k + 3]);
        v(a).cmple(v(b)).bitmask()
    };
    half(0) | (half(4) << 4)
}

/// `a * b + c` per lane, the product rounded then the sum (no FMA: the bits of the plain
/// loop). With AVX2 one multiply and one add on registers; the plain loop over the arrays
/// is what the baseline build gets (in the AVX2 build LLVM's SLP vectorizer turned it into
/// a transpose of single floats).
#[inline(always)]
#[must_use]
pub(crate) fn mul_add8(avx2: Option<Avx2>, a: &[f32; 8], b: &[f32; 8], c: &[f32; 8]) -> [f32; 8] {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    if avx2.is_some() {
        use std::arch::x86_64::{_mm256_add_ps, _mm256_loadu_ps, _mm256_mul_ps, _mm256_storeu_ps};
        let mut out = [0.0; 8];
        // SAFETY: an `Avx2` exists only where the CPU has AVX2 (`Isa::run_with`); the loads
        // and the store touch exactly the eight-float arrays.
        unsafe {
            let (a, b, c) = (
                _mm256_loadu_ps(a.as_ptr()),
                _mm256_loadu_ps(b.as_ptr()),
                _mm256_loadu_ps(c.as_ptr()),
            );
            _mm256_storeu_ps(out.as_mut_ptr(), _mm256_add_ps(_mm256_mul_ps(a, b), c));
        }
        return out;
    }
    let _ = avx2;
    let mut out = [0.0; 8];
    for (o, ((a, b), c)) in out.iter_mut().zip(a.iter().zip(b).zip(c)) {
        *o = a * b + c;
    }
    out
}

/// `a * b` per lane, as [`mul_add8`].
#[inline(always)]
#[must_use]
pub(crate) fn mul8(avx2: Option<Avx2>, a: &[f32; 8], b: &[f32; 8]) -> [f32; 8] {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    if avx2.is_some() {
        use std::arch::x86_64::{_mm256_loadu_ps, _mm256_mul_ps, _mm256_storeu_ps};
        let mut out = [0.0; 8];
        // SAFETY: as in `mul_add8`.
        unsafe {
            let (a, b) = (_mm256_loadu_ps(a.as_ptr()), _mm256_loadu_ps(b.as_ptr()));
            _mm256_storeu_ps(out.as_mut_ptr(), _mm256_mul_ps(a, b));
        }
        return out;
    }
    let _ = avx2;
    let mut out = [0.0; 8];
    for (o, (a, b)) in out.iter_mut().zip(a.iter().zip(b)) {
        *o = a * b;
    }
    out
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

    /// The movemask of either build is the lane-by-lane comparison: random lanes with ties,
    /// NaNs and signed zeros.
    #[test]
    fn mask_le8_is_the_lane_comparison() {
        let pick = [0.0f32, -0.0, 1.0, -1.0, f32::NAN, f32::INFINITY, 2.5, 1.0];
        for i in 0..4096u32 {
            let (mut a, mut b) = ([0f32; 8], [0f32; 8]);
            for c in 0..8 {
                a[c] = pick[((i >> (c % 4)) as usize + c) % 8];
                b[c] = pick[((i * 7 + c as u32 * 3) as usize) % 8];
            }
            let want = (0..8).fold(0u32, |m, c| m | (u32::from(a[c] <= b[c]) << c));
            assert_eq!(mask_le8(None, &a, &b), want, "{a:?} {b:?}");
            if let Some(avx2) = Isa::avx2() {
                let got = avx2.run_with(|t| {
                    assert!(t.is_some());
                    mask_le8(t, &a, &b)
                });
                assert_eq!(got, want, "{a:?} {b:?}");
            }
        }
        assert!(Isa::BASELINE.run_with(|t| t.is_none()));
    }

    /// Both builds of the lane products give the plain expressions' bits.
    #[test]
    fn lane_products_are_the_plain_expressions() {
        let lane =
            |k: u32| std::array::from_fn::<f32, 8, _>(|l| (k * 8 + l as u32) as f32 * 0.37 - 9.0);
        let (a, b, c) = (lane(0), lane(1), lane(2));
        let want_fma = std::array::from_fn::<f32, 8, _>(|l| a[l] * b[l] + c[l]);
        let want_mul = std::array::from_fn::<f32, 8, _>(|l| a[l] * b[l]);
        for isa in [Some(Isa::BASELINE), Isa::avx2()].into_iter().flatten() {
            let (fma, mul) = isa.run_with(|t| (mul_add8(t, &a, &b, &c), mul8(t, &a, &b)));
            assert_eq!(fma.map(f32::to_bits), want_fma.map(f32::to_bits), "{isa:?}");
            assert_eq!(mul.map(f32::to_bits), want_mul.map(f32::to_bits), "{isa:?}");
        }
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
