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

/// [`stream_copy`] of `src` into `dst` and, in the same pass, of `map` of each of its floats
/// into `mapped` (the display's clamp, while the row is in registers: `src` is read once and
/// neither destination goes through a scratch row). `mapped` takes streaming stores where it is
/// aligned as `dst` is (rows of two images of one size are), plain ones otherwise. Call
/// [`fence`] before another thread reads either.
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn stream_copy_mapped(
    dst: &mut [Vec3],
    mapped: &mut [Vec3],
    src: &[Vec3],
    map: impl Fn(f32) -> f32,
) {
    debug_assert!(dst.len() == src.len() && mapped.len() == src.len());
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_ps, _mm_stream_ps};
        let n = 3 * src.len().min(dst.len()).min(mapped.len());
        let (d, m) = (
            dst.as_mut_ptr().cast::<f32>(),
            mapped.as_mut_ptr().cast::<f32>(),
        );
        let s = src.as_ptr().cast::<f32>();
        let head = d.align_offset(16).min(n);
        let alike = m.align_offset(16).min(n) == head;
        // Eight floats a step: one AVX register of `map`'s arithmetic, two 16-byte stores each.
        let body = head + (n - head) / 8 * 8;
        #[allow(unsafe_code)]
        // SAFETY: `d`, `m` and `s` point to at least `n` floats each (`Vec3` is three f32 with
        // no padding); `dst` and `mapped` are borrowed mutably, so neither overlaps the other
        // or `src`; every index below is < n (`i + 8 <= body <= n` in the loop); the
        // streaming stores into `d` are at `head + 4j`, 16-byte aligned, and into `m` only
        // when `m + head` is aligned too (`alike`).
        unsafe {
            for i in (0..head).chain(body..n) {
                let x = *s.add(i);
                *d.add(i) = x;
                *m.add(i) = map(x);
            }
            let mut i = head;
            while i < body {
                let x = s.add(i).cast::<[f32; 8]>().read_unaligned();
                let y = x.map(&map);
                _mm_stream_ps(d.add(i), _mm_loadu_ps(x.as_ptr()));
                _mm_stream_ps(d.add(i + 4), _mm_loadu_ps(x.as_ptr().add(4)));
                if alike {
                    _mm_stream_ps(m.add(i), _mm_loadu_ps(y.as_ptr()));
                    _mm_stream_ps(m.add(i + 4), _mm_loadu_ps(y.as_ptr().add(4)));
                } else {
                    m.add(i).cast::<[f32; 8]>().write_unaligned(y);
                }
                i += 8;
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        dst.copy_from_slice(src);
        for (o, c) in mapped.iter_mut().zip(src) {
            *o = Vec3::from_array(c.to_array().map(&map));
        }
    }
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

    #[test]
    fn mapped_copy_writes_both_rows_exactly_at_any_alignment() {
        let src: Vec<Vec3> = (0..40)
            .map(|i| {
                Vec3::new(
                    i as f32 - 3.0,
                    0.1 * i as f32,
                    f32::from_bits(0x7fc0_0000 + i),
                )
            })
            .collect();
        let map = |x: f32| if x > 1.0 { 1.0 } else { -x };
        let bits = |v: &[Vec3]| -> Vec<[u32; 3]> {
            v.iter().map(|c| c.to_array().map(f32::to_bits)).collect()
        };
        // The two destinations aligned alike and not (offsets of one and two Vec3).
        for (start, other) in [(0, 0), (1, 1), (0, 1), (3, 2)] {
            for len in 0..33 {
                let (mut dst, mut out) = (vec![Vec3::splat(7.0); 40], vec![Vec3::splat(7.0); 40]);
                let (d, o) = (start..start + len, other..other + len);
                stream_copy_mapped(&mut dst[d.clone()], &mut out[o.clone()], &src[..len], map);
                fence();
                let want: Vec<Vec3> = src[..len]
                    .iter()
                    .map(|c| Vec3::from_array(c.to_array().map(map)))
                    .collect();
                assert_eq!(bits(&dst[d]), bits(&src[..len]), "{start} {other} {len}");
                assert_eq!(bits(&out[o]), bits(&want), "{start} {other} {len}");
                let untouched = |v: &[Vec3], r: std::ops::Range<usize>| {
                    v[..r.start]
                        .iter()
                        .chain(&v[r.end..])
                        .all(|c| *c == Vec3::splat(7.0))
                };
                assert!(untouched(&dst, start..start + len) && untouched(&out, other..other + len));
            }
        }
    }
}
