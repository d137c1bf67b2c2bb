//! Sample positions inside a pixel: the centre at 1 spp, stratified jitter otherwise (a grid when
//! spp is a square, n-rooks otherwise), seeded per pixel so results do not depend on threads.

/// A 64-bit mix (SplitMix64's finaliser): decorrelates per-pixel seeds.
#[must_use]
#[inline]
pub fn hash64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A uniform float in [0, 1) from a hash.
#[must_use]
#[inline]
pub fn unit(h: u64) -> f32 {
    (h >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
}

/// Writes the `spp` sample offsets (in [0, 1)^2) of pixel (x, y) into `out`.
pub fn sample_offsets(spp: u32, seed: u64, x: u32, y: u32, out: &mut Vec<(f32, f32)>) {
    out.clear();
    if spp <= 1 {
        out.push((0.5, 0.5));
        return;
    }
    let mut h = hash64(seed ^ hash64(((y as u64) << 32) | x as u64));
    let mut next = || {
        h = hash64(h.wrapping_add(0x9e37_79b9_7f4a_7c15));
        unit(h)
    };
    let side = (spp as f32).sqrt() as u32;
    if side * side == spp {
        let inv = 1.0 / side as f32;
        for j in 0..side {
            for i in 0..side {
                out.push(((i as f32 + next()) * inv, (j as f32 + next()) * inv));
            }
        }
    } else {
        // n-rooks: one sample per row and per column, columns shuffled.
        let n = spp as usize;
        let mut cols: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = (next() * (i + 1) as f32) as usize;
            cols.swap(i, j.min(i));
        }
        let inv = 1.0 / n as f32;
        for (row, &col) in cols.iter().enumerate() {
            out.push(((col as f32 + next()) * inv, (row as f32 + next()) * inv));
        }
    }
    for s in out.iter_mut() {
        s.0 = s.0.min(0.999_999);
        s.1 = s.1.min(0.999_999);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stratified_one_per_stratum() {
        let mut s = Vec::new();
        sample_offsets(16, 7, 3, 4, &mut s);
        assert_eq!(s.len(), 16);
        for (k, (x, y)) in s.iter().enumerate() {
            let (i, j) = (k % 4, k / 4);
            assert_eq!(((x * 4.0) as usize, (y * 4.0) as usize), (i, j));
        }
        let mut t = Vec::new();
        sample_offsets(16, 7, 3, 4, &mut t);
        assert_eq!(s, t, "deterministic per pixel");
        sample_offsets(5, 7, 3, 4, &mut t);
        let mut rows: Vec<usize> = t.iter().map(|p| (p.1 * 5.0) as usize).collect();
        rows.sort();
        assert_eq!(rows, vec![0, 1, 2, 3, 4]);
    }
}
