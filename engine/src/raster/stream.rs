//! Writing finished rows: the tile pass writes each pixel of the image and of its display once
//! and never reads them again in the frame. A frame larger than the last-level cache goes out
//! past the caches ([`past_caches`]): on x86_64 with non-temporal stores (no read for
//! ownership: half the memory traffic of a plain store, and the frame does not evict the
//! tile's working set); elsewhere, and at the unaligned ends of a row, plain stores. A frame
//! that fits is written with plain stores and stays cached.

use glam::Vec3;

use crate::display::overflow::clamp_channel;
use crate::simd::Avx2;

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

/// `src` into `dst` and its display clamp ([`clamp_channel`]) into `display`, in one pass:
/// with `stream`, as [`stream_copy_mapped`] does (streaming stores from the rows' 16-byte
/// boundary), else with plain stores. In the AVX2 build eight floats per instruction (the
/// clamp spelt as the max, min and compare the scalar one compiles to, so the same bits),
/// where the generic map ran four-wide with the stores' address arithmetic in each step.
#[inline(always)] // into the rasterizer's AVX2 build of the tile pass
pub fn copy_clamped(
    avx2: Option<Avx2>,
    stream: bool,
    dst: &mut [Vec3],
    display: &mut [Vec3],
    src: &[Vec3],
) {
    debug_assert!(dst.len() == src.len() && display.len() == src.len());
    #[cfg(target_arch = "x86_64")]
    if avx2.is_some() {
        use std::arch::x86_64::{
            __m256, _CMP_EQ_OQ, _mm_stream_ps, _mm256_and_ps, _mm256_castps256_ps128,
            _mm256_cmp_ps, _mm256_extractf128_ps, _mm256_loadu_ps, _mm256_max_ps, _mm256_min_ps,
            _mm256_mul_ps, _mm256_set1_ps, _mm256_setzero_ps, _mm256_storeu_ps,
        };
        /// clamp_channel: (0 > x ? 0 : x), then (1 < c ? 1 : c), then 0 unless x * 0 == 0
        /// (NaN and infinities): what `maxps`, `minps` and an ordered compare give.
        #[inline(always)]
        #[allow(unsafe_code)]
        unsafe fn clamp(x: __m256) -> __m256 {
            // SAFETY: called from the AVX2 build only (see the caller).
            unsafe {
                let (zero, one) = (_mm256_setzero_ps(), _mm256_set1_ps(1.0));
                let c = _mm256_min_ps(one, _mm256_max_ps(zero, x));
                _mm256_and_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(_mm256_mul_ps(x, zero), zero), c)
            }
        }
        /// Both halves of `x` at `p` with streaming stores (a whole 32-byte store would need
        /// the rows 32-byte aligned: their 16-byte ends, stored plainly into the lines the
        /// streaming stores fill, cost more than the stores).
        #[inline(always)]
        #[allow(unsafe_code)]
        unsafe fn stream8(p: *mut f32, x: __m256) {
            // SAFETY: the caller's: the AVX2 build, `p` 16-byte aligned, eight floats to write.
            unsafe {
                _mm_stream_ps(p, _mm256_castps256_ps128(x));
                _mm_stream_ps(p.add(4), _mm256_extractf128_ps::<1>(x));
            }
        }
        let n = 3 * src.len().min(dst.len()).min(display.len());
        let (d, m) = (
            dst.as_mut_ptr().cast::<f32>(),
            display.as_mut_ptr().cast::<f32>(),
        );
        let s = src.as_ptr().cast::<f32>();
        // Streamed, the floats before `dst`'s first 16-byte boundary (at most 3) go one by one.
        let head = if stream { d.align_offset(16).min(n) } else { 0 };
        let alike = m.align_offset(16).min(n) == head;
        let body = head + (n - head) / 8 * 8;
        #[allow(unsafe_code)]
        // SAFETY: an `Avx2` exists only where the CPU has AVX2 (`Isa::run_with`). `d`, `m` and
        // `s` point to at least `n` floats each (`Vec3` is three f32 with no padding); `dst`
        // and `display` are borrowed mutably, so neither overlaps the other or `src`; every
        // index is < n (`i + 8 <= body <= n` in the loops); the streaming stores into `d` are
        // at `head + 4j`, 16-byte aligned, and into `m` only when `m + head` is too (`alike`).
        unsafe {
            for i in (0..head).chain(body..n) {
                let x = *s.add(i);
                *d.add(i) = x;
                *m.add(i) = clamp_channel(x);
            }
            let mut i = head;
            match (stream, alike) {
                (true, true) => {
                    while i < body {
                        let x = _mm256_loadu_ps(s.add(i));
                        stream8(d.add(i), x);
                        stream8(m.add(i), clamp(x));
                        i += 8;
                    }
                }
                (true, false) => {
                    while i < body {
                        let x = _mm256_loadu_ps(s.add(i));
                        stream8(d.add(i), x);
                        _mm256_storeu_ps(m.add(i), clamp(x));
                        i += 8;
                    }
                }
                (false, _) => {
                    while i < body {
                        let x = _mm256_loadu_ps(s.add(i));
                        _mm256_storeu_ps(d.add(i), x);
                        _mm256_storeu_ps(m.add(i), clamp(x));
                        i += 8;
                    }
                }
            }
        }
        return;
    }
    let _ = avx2;
    if stream {
        stream_copy_mapped(dst, display, src, clamp_channel);
    } else {
        dst.copy_from_slice(src);
        for (o, c) in display.iter_mut().zip(src) {
            *o = Vec3::from_array(c.to_array().map(clamp_channel));
        }
    }
}

/// Whether a frame that writes `bytes` (its image and display) should write them past the
/// caches: when they exceed the last-level cache. A frame that fits stays there for whoever
/// reads it next (the display, the next frame's writes): measured on a 32 MiB L3 with the
/// 24 MiB of a 1024^2 image and display, plain stores took a quarter less CPU time than
/// streaming ones at the same instruction count.
#[must_use]
pub fn past_caches(bytes: usize) -> bool {
    bytes > last_level_cache()
}

/// The last-level cache's size in bytes (Linux: cpu0's highest cache level in sysfs, read
/// once), 8 MiB where it cannot be read.
fn last_level_cache() -> usize {
    static BYTES: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *BYTES.get_or_init(|| {
        (0..8)
            .rev()
            .find_map(|i| {
                let path = format!("/sys/devices/system/cpu/cpu0/cache/index{i}/size");
                parse_cache_size(std::fs::read_to_string(path).ok()?.trim())
            })
            .unwrap_or(8 << 20)
    })
}

/// A sysfs cache size: bytes, or with a `K`, `M` or `G` suffix.
fn parse_cache_size(text: &str) -> Option<usize> {
    let (digits, unit) = match text.char_indices().find(|(_, c)| !c.is_ascii_digit()) {
        Some((at, _)) => text.split_at(at),
        None => (text, ""),
    };
    let shift = match unit {
        "" => 0,
        "K" => 10,
        "M" => 20,
        "G" => 30,
        _ => return None,
    };
    digits.parse::<usize>().ok()?.checked_mul(1 << shift)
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
        // The two destinations aligned alike and not (offsets of one and two Vec3): both rows
        // carved from one buffer, 40 Vec3 (480 bytes, 30 times 16) apart, so equal offsets are
        // aligned alike whatever the allocator gives.
        for (start, other) in [(0, 0), (1, 1), (0, 1), (3, 2)] {
            for len in 0..33 {
                let mut rows = vec![Vec3::splat(7.0); 80];
                let (dst, out) = rows.split_at_mut(40);
                let alike = |a: &[Vec3], b: &[Vec3]| {
                    a.as_ptr().align_offset(16) == b.as_ptr().align_offset(16)
                };
                assert!(alike(&dst[start..], &out[start..]));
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
                assert!(untouched(dst, start..start + len) && untouched(out, other..other + len));
            }
        }
    }

    #[test]
    fn clamped_copy_gives_the_scalar_clamp_bits_in_both_builds_and_store_kinds() {
        use crate::simd::Isa;
        // Past 1, negative, signed zeros, NaN and infinities: every arm of the clamp.
        let pick = [
            0.5f32,
            1.0,
            1.5,
            -0.25,
            -0.0,
            0.0,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE,
            f32::from_bits(1),
        ];
        let src: Vec<Vec3> = (0..60usize)
            .map(|i| Vec3::from_array([0, 1, 2].map(|c| pick[(7 * i + 3 * c) % pick.len()])))
            .collect();
        let bits = |v: &[Vec3]| -> Vec<[u32; 3]> {
            v.iter().map(|c| c.to_array().map(f32::to_bits)).collect()
        };
        let want: Vec<[u32; 3]> = bits(&src)
            .iter()
            .map(|c| c.map(|b| clamp_channel(f32::from_bits(b)).to_bits()))
            .collect();
        let builds = [Some(Isa::BASELINE), Isa::avx2()];
        for (isa, stream) in builds
            .into_iter()
            .flatten()
            .flat_map(|i| [(i, true), (i, false)])
        {
            // Both rows from one buffer, 64 Vec3 (768 bytes, 24 times 32) apart: equal
            // offsets aligned alike, others not, at every 32-byte phase.
            for (start, other) in [(0, 0), (1, 1), (2, 2), (5, 5), (0, 1), (3, 2), (7, 4)] {
                for len in [0, 1, 3, 8, 11, 32, 45] {
                    let mut rows = vec![Vec3::splat(7.0); 128];
                    let (dst, out) = rows.split_at_mut(64);
                    let (d, o) = (start..start + len, other..other + len);
                    isa.run_with(
                        #[inline(always)]
                        |avx2| {
                            let (dst, out) = (&mut dst[d.clone()], &mut out[o.clone()]);
                            copy_clamped(avx2, stream, dst, out, &src[..len]);
                            fence();
                        },
                    );
                    let at = format!("{isa:?} stream {stream}: {start} {other} {len}");
                    assert_eq!(bits(&dst[d.clone()]), bits(&src[..len]), "{at}");
                    assert_eq!(bits(&out[o.clone()]), want[..len], "{at}");
                    let untouched = |v: &[Vec3], r: std::ops::Range<usize>| {
                        v[..r.start]
                            .iter()
                            .chain(&v[r.end..])
                            .all(|c| *c == Vec3::splat(7.0))
                    };
                    assert!(untouched(dst, d) && untouched(out, o), "{at}");
                }
            }
        }
    }

    #[test]
    fn cache_sizes_read_as_sysfs_writes_them() {
        assert_eq!(parse_cache_size("32768K"), Some(32 << 20));
        assert_eq!(parse_cache_size("1M"), Some(1 << 20));
        assert_eq!(parse_cache_size("512"), Some(512));
        assert_eq!(parse_cache_size("12x"), None);
        assert_eq!(parse_cache_size("K"), None);
        assert!(past_caches(usize::MAX) && !past_caches(0));
    }
}
