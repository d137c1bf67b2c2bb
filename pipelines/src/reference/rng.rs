//! The reference's random numbers: PCG32 streams seeded per (seed, pass, pixel), so an image
//! does not depend on the thread count or on the order tiles run in.

/// A small, fast, seedable generator (O'Neill's PCG32, XSH-RR output).
pub struct Pcg(u64);

impl Pcg {
    /// The stream of pixel `pixel` in pass `pass` under `seed` (SplitMix64 decorrelates the
    /// neighbouring keys before PCG sees them).
    #[must_use]
    pub fn for_pixel(seed: u64, pass: u32, pixel: u32) -> Self {
        let key =
            seed ^ (u64::from(pass) << 32 | u64::from(pixel)).wrapping_mul(0xA24B_AED4_963E_E407);
        let mut p = Self(splitmix(key));
        p.next_u32();
        p
    }

    /// The next 32 random bits.
    pub fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        let x = (((old >> 18) ^ old) >> 27) as u32;
        x.rotate_right((old >> 59) as u32)
    }

    /// Uniform in [0, 1).
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::Pcg;

    #[test]
    fn neighbouring_pixels_get_different_streams_in_unit_range() {
        let mut a = Pcg::for_pixel(7, 0, 10);
        let mut b = Pcg::for_pixel(7, 0, 11);
        let (xa, xb): (Vec<f32>, Vec<f32>) = (0..64).map(|_| (a.uniform(), b.uniform())).unzip();
        assert_ne!(xa, xb);
        assert!(xa.iter().chain(&xb).all(|x| (0.0..1.0).contains(x)));
        let mean = xa.iter().chain(&xb).sum::<f32>() / 128.0;
        assert!((mean - 0.5).abs() < 0.1, "{mean}");
    }
}
