//! Writing finished pixels past the caches: the tile pass writes each pixel of the image and of
//! its display once and never reads them again in the frame, so on x86_64 the rows go out with
//! non-temporal stores (no read for ownership: half the memory traffic of a plain store, and
//! the 24 MB of a 1024^2 frame do not evict the tile's working set). Elsewhere, and at the
//! unaligned ends of a row, plain stores.

use glam::Vec3;

/// Copies `src` into `dst` (the same length), the 16-byte-aligned middle with streaming
/// stores. Call [`fence`] before another thread reads `dst`.
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn stream_copy(dst: &mut [Vec3], src: &[Vec3]) {
    debug_assert_eq!(dst.len(), src.len());
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_ps, _mm_stream_ps};
        let n = 3 * dst.len().min(src.len());
        let (d, s) = (dst.as_mut_ptr().cast::<f32>(), src.as_ptr().cast::<f32>());
        // Floats before the first 16-byte boundary (Vec3 is 4-byte aligned: at most 3).
        let head = d.align_offset(16).min(n);
        let body = head + (n - head) / 4 * 4;
        #[allow(unsafe_code)]
        // SAFETY: `d` and `s` point to `n` floats each (`Vec3` is three f32 with no padding),
        // `dst` is borrowed mutably and does not overlap `src`; every index below is < n; the
        // streaming stores are at `d + i` with `i` from `head`, which is 16-byte aligned,
        // stepping by four floats.
        unsafe {
            for i in 0..head {
                *d.add(i) = *s.add(i);
            }
            let mut i = head;
            while i < body {
                _mm_stream_ps(d.add(i), _mm_loadu_ps(s.add(i)));
                i += 4;
            }
            for i in body..n {
                *d.add(i) = *s.add(i);
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    dst.copy_from_slice(src);
}

/// Orders the streaming stores before whatever this thread writes next (the end of its work
/// item, which another thread then reads the image after).
#[inline(always)]
pub fn fence() {
    #[cfg(target_arch = "x86_64")]
    #[allow(unsafe_code)]
    // SAFETY: sfence has no preconditions (SSE, in the x86_64 baseline).
    unsafe {
        std::arch::x86_64::_mm_sfence();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_offset_and_length_copies_exactly() {
        let src: Vec<Vec3> = (0..40)
            .map(|i| Vec3::new(i as f32, -(i as f32), f32::from_bits(0x7fc0_0000 + i)))
            .collect();
        for start in 0..4 {
            for len in 0..33 {
                let mut dst = vec![Vec3::splat(7.0); 40];
                stream_copy(&mut dst[start..start + len], &src[..len]);
                fence();
                let bits = |v: &[Vec3]| -> Vec<[u32; 3]> {
                    v.iter().map(|c| c.to_array().map(f32::to_bits)).collect()
                };
                assert_eq!(bits(&dst[start..start + len]), bits(&src[..len]));
                assert!(dst[..start].iter().all(|c| *c == Vec3::splat(7.0)));
                assert!(dst[start + len..].iter().all(|c| *c == Vec3::splat(7.0)));
            }
        }
    }
}
