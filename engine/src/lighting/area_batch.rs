//! Area-light samples laid out for the hot loop: one plain record per sample (position, beam,
//! intensity), its values broadcast across the lanes of pixels, so the diffuse sum over a
//! Cornell-box emitter's samples compiles to straight-line SIMD arithmetic instead of a match
//! per light.

use glam::Vec3;

use crate::raster::LANES;

use super::sources::{LightKind, LightSource};
use crate::scene::{Attenuation, Flaps};

/// The area-light samples of a scene that are plain one-sided Warn lights with p = 1 and
/// `f_att = 1/d^2` (every sample `sample_area_lights` makes), in arrays.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AreaBatch {
    samples: Vec<BatchSample>,
    /// Any sample casts shadows (then callers needing S_i use the general path).
    pub shadows: bool,
    /// Bit k set where sample k (of the first 64) casts shadows.
    shadowing: u64,
}

/// One sample as the sums read it (a record, so a sample's nine values take one bounds
/// check).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct BatchSample {
    /// Position.
    p: [f32; 3],
    /// The beam (the emitter's normal).
    b: [f32; 3],
    /// `I_p` per channel.
    i: [f32; 3],
}

impl AreaBatch {
    /// The batch of `samples`, or `None` if any is not of the batched form.
    #[must_use]
    pub fn from_samples(samples: &[LightSource]) -> Option<Self> {
        let plain = |l: &LightSource| {
            l.kind == LightKind::Warn
                && l.p == 1.0
                && l.one_sided
                && l.cos_cone.is_none()
                && l.smooth.is_none()
                && l.flaps == Flaps::default()
                && l.attenuation == Attenuation::InverseSquare
        };
        if !samples.iter().all(plain) {
            return None;
        }
        let mut b = Self::default();
        for (k, l) in samples.iter().enumerate() {
            b.samples.push(BatchSample {
                p: l.position.to_array(),
                b: l.frame.z_axis.to_array(),
                i: l.intensity.to_array(),
            });
            b.shadows |= l.shadows;
            if k < 64 {
                b.shadowing |= u64::from(l.shadows) << k;
            }
        }
        Some(b)
    }

    /// Number of samples.
    #[must_use]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether there is no sample.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// `sum_i f_att,i I_p,i cos(gamma_i) max(N.L_i, 0)` at `point` with unit `normal`: the
    /// diffuse sum of the equation before `k_d O_d` (S_i = 1).
    #[must_use]
    #[inline]
    pub fn diffuse_sum(&self, point: Vec3, normal: Vec3) -> Vec3 {
        let min_d2 = Attenuation::MIN_DISTANCE * Attenuation::MIN_DISTANCE;
        let inv_min_d2 = 1.0 / min_d2;
        let (mut r, mut g, mut b) = (0.0f32, 0.0f32, 0.0f32);
        for smp in &self.samples {
            let (dx, dy, dz) = (smp.p[0] - point.x, smp.p[1] - point.y, smp.p[2] - point.z);
            let d2 = dx * dx + dy * dy + dz * dz;
            let n_dot_d = normal.x * dx + normal.y * dy + normal.z * dz;
            // cos(gamma) |d|: the beam against the direction from the sample to the point.
            let b_dot_d = -(smp.b[0] * dx + smp.b[1] * dy + smp.b[2] * dz);
            let w = weight(d2, n_dot_d, b_dot_d, min_d2, inv_min_d2);
            r += smp.i[0] * w;
            g += smp.i[1] * w;
            b += smp.i[2] * w;
        }
        Vec3::new(r, g, b)
    }

    /// [`Self::diffuse_sum`] at [`LANES`] points at once (`point[axis][lane]`, likewise the
    /// unit normals), per channel and lane: the same arithmetic lane by lane, so the same
    /// bits, with the lanes in SIMD registers.
    #[must_use]
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    #[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
    pub fn diffuse_sum_lanes(
        &self,
        point: &[[f32; LANES]; 3],
        normal: &[[f32; LANES]; 3],
    ) -> [[f32; LANES]; 3] {
        let min_d2 = Attenuation::MIN_DISTANCE * Attenuation::MIN_DISTANCE;
        let inv_min_d2 = 1.0 / min_d2;
        let mut sum = [[0.0f32; LANES]; 3];
        for smp in &self.samples {
            let ([px, py, pz], [bx, by, bz], [ir, ig, ib]) = (smp.p, smp.b, smp.i);
            for l in 0..LANES {
                let (dx, dy, dz) = (px - point[0][l], py - point[1][l], pz - point[2][l]);
                let d2 = dx * dx + dy * dy + dz * dz;
                let n_dot_d = normal[0][l] * dx + normal[1][l] * dy + normal[2][l] * dz;
                let b_dot_d = -(bx * dx + by * dy + bz * dz);
                let w = weight(d2, n_dot_d, b_dot_d, min_d2, inv_min_d2);
                sum[0][l] += ir * w;
                sum[1][l] += ig * w;
                sum[2][l] += ib * w;
            }
        }
        sum
    }

    /// [`Self::diffuse_sum_lanes`] with each sample's contribution scaled by S_i per lane,
    /// with the samples whose S_i is known for every lane in `(known, dark)` (bit k of the
    /// first 64: sample k is 1 at every lane, or 0 where `dark` has it too): for the others,
    /// `visibility(k, (n_dot_d, d2, w), s)` fills `s[lane]`, given per lane `N.d` and `|d|^2`
    /// of the unnormalised direction d from the point to the sample (as the weights use them)
    /// and the weight `w` itself; it is called only when some lane's weight is above 0. The
    /// lanes of weight 0 (facing away, behind the sample's one-sided emitter) are 0 whatever
    /// S_i is, so `visibility` may skip them (`s` holds 1 when it is called). Returns the sum
    /// and the samples (of the first 64) with a lane's weight above 0.
    ///
    /// In three passes over blocks of [`BLOCK`] samples: the weights, then S_i where it is not
    /// known, then the sum, so that the first and the last run as straight-line vector
    /// arithmetic with no call between the samples (the same arithmetic per lane as a single
    /// loop, so the same bits).
    #[must_use]
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    #[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
    pub fn diffuse_sum_lanes_shadowed(
        &self,
        point: &[[f32; LANES]; 3],
        normal: &[[f32; LANES]; 3],
        (known, dark): (u64, u64),
        mut visibility: impl FnMut(
            usize,
            (&[f32; LANES], &[f32; LANES], &[f32; LANES]),
            &mut [f32; LANES],
        ),
    ) -> ([[f32; LANES]; 3], u64) {
        let min_d2 = Attenuation::MIN_DISTANCE * Attenuation::MIN_DISTANCE;
        let inv_min_d2 = 1.0 / min_d2;
        let mut sum = [[0.0f32; LANES]; 3];
        let mut weighted = 0u64;
        for (b, block) in self.samples.chunks(BLOCK).enumerate() {
            let (mut n_dot_d, mut d2) = ([[0.0f32; LANES]; BLOCK], [[0.0f32; LANES]; BLOCK]);
            let mut w = [[0.0f32; LANES]; BLOCK];
            // Bit j: some lane's weight of the block's sample j is above 0.
            let mut lit = 0u32;
            for (j, smp) in block.iter().enumerate().take(BLOCK) {
                let ([px, py, pz], [bx, by, bz]) = (smp.p, smp.b);
                let (w, n_dot_d, d2) = (&mut w[j], &mut n_dot_d[j], &mut d2[j]);
                let mut any = false;
                for l in 0..LANES {
                    let (dx, dy, dz) = (px - point[0][l], py - point[1][l], pz - point[2][l]);
                    d2[l] = dx * dx + dy * dy + dz * dz;
                    n_dot_d[l] = normal[0][l] * dx + normal[1][l] * dy + normal[2][l] * dz;
                    let b_dot_d = -(bx * dx + by * dy + bz * dz);
                    w[l] = weight(d2[l], n_dot_d[l], b_dot_d, min_d2, inv_min_d2);
                    // `|`, not `||`: a compare of the lanes at once.
                    any |= w[l] > 0.0;
                }
                lit |= u32::from(any) << j;
            }
            // S_i of the weighed samples: the decided ones from the masks, the others asked.
            let mut s = [[1.0f32; LANES]; BLOCK];
            let (known, dark) = if b * BLOCK < 64 {
                ((known >> (b * BLOCK)) as u32, (dark >> (b * BLOCK)) as u32)
            } else {
                (0, 0)
            };
            let first = if b * BLOCK < 64 { lit } else { 0 };
            weighted |= u64::from(first) << (b * BLOCK).min(63);
            let mut left = lit;
            while left != 0 {
                let j = left.trailing_zeros() as usize;
                left &= left - 1;
                if known & (1 << j) != 0 {
                    if dark & (1 << j) != 0 {
                        s[j] = [0.0; LANES];
                    }
                    continue;
                }
                visibility(b * BLOCK + j, (&n_dot_d[j], &d2[j], &w[j]), &mut s[j]);
            }
            for (j, smp) in block.iter().enumerate().take(BLOCK) {
                let [ir, ig, ib] = smp.i;
                let (w, s) = (&w[j], &s[j]);
                for l in 0..LANES {
                    let w = w[l] * s[l];
                    sum[0][l] += ir * w;
                    sum[1][l] += ig * w;
                    sum[2][l] += ib * w;
                }
            }
        }
        (sum, weighted)
    }

    /// Bit k set where sample k (of the first 64) casts shadows.
    #[must_use]
    #[inline]
    pub fn shadowing(&self) -> u64 {
        self.shadowing
    }
}

/// Samples per block of [`AreaBatch::diffuse_sum_lanes_shadowed`]: an emitter's default 16,
/// whose weights (three 512-byte arrays) stay in the first-level cache between the passes.
const BLOCK: usize = 16;

/// One sample's `cos(theta) cos(gamma) f_att` from the squared distance `d2`, `N.d` and
/// `-B.d` (d from the point to the sample, B the beam): `(N.d / d^2)(-B.d) / max(d^2, d_min^2)`,
/// 0 facing away on either side. One division (`1 / d^2`, with `1 / d_min^2` given) where
/// normalising d first would take a square root and three: this loop is most of a Phong frame
/// under an area light. Each partial product stays bounded (`N.d / d^2 <= 1 / |d|`), so a
/// distant bright emitter keeps its tiny weight; a non-finite result (d overflowing, or
/// within 1e-19 of the sample) gives 0, never NaN. A select, not a branch, so lanes vectorise.
#[inline(always)]
fn weight(d2: f32, n_dot_d: f32, b_dot_d: f32, min_d2: f32, inv_min_d2: f32) -> f32 {
    let r = 1.0 / d2;
    let w = n_dot_d * r * b_dot_d * if d2 > min_d2 { r } else { inv_min_d2 };
    // NaN fails `<` too.
    if n_dot_d > 0.0 && b_dot_d > 0.0 && w < f32::INFINITY {
        w
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lighting::equation::{LocalModel, SurfacePoint, illuminate_unshadowed};
    use crate::lighting::sources::area_sample_light;
    use crate::scene::Material;

    /// A one-sided p = 1 Warn sample at `position` shining along `beam`.
    fn sample(position: Vec3, beam: Vec3, intensity: Vec3) -> LightSource {
        area_sample_light(position, beam, intensity, false, None)
    }

    #[test]
    fn batched_sum_equals_the_general_equation() {
        let samples: Vec<LightSource> = (0..16)
            .map(|k| {
                let beam = Vec3::new(0.1 * k as f32 - 0.8, -1.0, 0.05 * k as f32).normalize();
                let position = Vec3::new(0.2 * k as f32 - 1.5, 2.0, 0.1 * k as f32);
                sample(position, beam, Vec3::new(1.0, 0.5, 0.25) * (1.0 + k as f32))
            })
            .collect();
        let batch = AreaBatch::from_samples(&samples).expect("plain samples");
        let model = LocalModel::from_material(&Material::lambertian(Vec3::new(0.7, 0.6, 0.5)));
        for (p, n) in [
            (Vec3::ZERO, Vec3::Y),
            (
                Vec3::new(1.0, 0.5, -0.3),
                Vec3::new(0.3, 1.0, 0.2).normalize(),
            ),
            (Vec3::new(-2.0, 1.9, 0.4), Vec3::X),
        ] {
            let point = SurfacePoint {
                position: p,
                normal: n,
                to_eye: Vec3::Z,
            };
            let general = illuminate_unshadowed(&model, &point, Vec3::ZERO, samples.iter());
            let batched = model.kd_od * batch.diffuse_sum(p, n);
            assert!(
                (general - batched).length() <= 1e-5 * general.length().max(1e-6),
                "{general} vs {batched}"
            );
        }
    }

    /// A very bright emitter 1e10 m away keeps its weight (I_p / d^2, here 1e5); one 1e20 m away
    /// (d^2 past f32) and a point on a sample give finite sums, never NaN.
    #[test]
    fn far_and_coincident_samples_stay_finite() {
        let (p, n) = (Vec3::ZERO, Vec3::Y);
        let far = [sample(
            Vec3::new(0.0, 1e10, 0.0),
            Vec3::NEG_Y,
            Vec3::splat(1e25),
        )];
        let sum = AreaBatch::from_samples(&far)
            .expect("plain")
            .diffuse_sum(p, n);
        assert!((sum.x - 1e5).abs() <= 1e-5 * 1e5, "{sum}");
        for samples in [
            [sample(
                Vec3::new(0.0, 1e20, 0.0),
                Vec3::NEG_Y,
                Vec3::splat(1e30),
            )],
            [sample(p, Vec3::NEG_Y, Vec3::ONE)],
            [sample(Vec3::new(0.0, 1e-25, 0.0), Vec3::NEG_Y, Vec3::ONE)],
        ] {
            let batch = AreaBatch::from_samples(&samples).expect("plain");
            let sum = batch.diffuse_sum(p, n);
            assert!(sum.is_finite() && sum.min_element() >= 0.0, "{sum}");
            let lanes = batch.diffuse_sum_lanes(
                &[[p.x; LANES], [p.y; LANES], [p.z; LANES]],
                &[[n.x; LANES], [n.y; LANES], [n.z; LANES]],
            );
            assert_eq!([lanes[0][0], lanes[1][0], lanes[2][0]], sum.to_array());
        }
    }

    /// The shadowed sum in blocks (20 samples: two blocks) gives the plain sum's bits where
    /// S_i is 1, and the sum without the samples decided dark; `visibility` is asked only for
    /// the undecided samples some lane weighs, and the weighed samples come back as a mask.
    #[test]
    fn the_shadowed_sum_gives_the_plain_sums_bits() {
        let make = |ks: &mut dyn Iterator<Item = usize>| -> Vec<LightSource> {
            ks.map(|k| {
                // Samples 3 and 17 face away from every point (up): no lane weighs them.
                let beam = if k == 3 || k == 17 {
                    Vec3::Y
                } else {
                    Vec3::NEG_Y
                };
                let position = Vec3::new(0.15 * k as f32 - 1.4, 2.0, 0.05 * k as f32);
                sample(position, beam, Vec3::new(1.0, 0.5, 0.25) * (1.0 + k as f32))
            })
            .collect()
        };
        let all = AreaBatch::from_samples(&make(&mut (0..20))).expect("plain samples");
        let (mut point, mut normal) = ([[0.0f32; LANES]; 3], [[0.0f32; LANES]; 3]);
        for l in 0..LANES {
            let p = Vec3::new(0.3 * l as f32 - 1.0, 0.05 * l as f32, 0.2);
            let n = Vec3::new(0.05 * l as f32, 1.0, -0.1).normalize();
            for axis in 0..3 {
                point[axis][l] = p[axis];
                normal[axis][l] = n[axis];
            }
        }
        let plain = all.diffuse_sum_lanes(&point, &normal);
        let mut asked = Vec::new();
        let (lit, weighted) = all.diffuse_sum_lanes_shadowed(&point, &normal, (0, 0), |k, _, _| {
            asked.push(k);
        });
        assert_eq!(lit, plain);
        let facing: Vec<usize> = (0..20).filter(|k| *k != 3 && *k != 17).collect();
        assert_eq!(asked, facing);
        assert_eq!(weighted, facing.iter().fold(0u64, |m, k| m | 1 << k));
        // Samples 1 and 18 decided dark, 2 and 19 decided lit, 5 left dark by `visibility`.
        let (known, dark) = (0b11 << 1 | 0b11 << 18, 1 << 1 | 1 << 18);
        let mut asked = Vec::new();
        let (shadowed, _) =
            all.diffuse_sum_lanes_shadowed(&point, &normal, (known, dark), |k, _, s| {
                asked.push(k);
                if k == 5 {
                    *s = [0.0; LANES];
                }
            });
        let rest = AreaBatch::from_samples(&make(&mut (0..20).filter(|k| ![1, 5, 18].contains(k))))
            .expect("plain samples");
        assert_eq!(shadowed, rest.diffuse_sum_lanes(&point, &normal));
        let undecided: Vec<usize> = facing
            .into_iter()
            .filter(|k| ![1, 2, 18, 19].contains(k))
            .collect();
        assert_eq!(asked, undecided);
    }

    #[test]
    fn lanes_give_the_scalar_sum_exactly() {
        let samples: Vec<LightSource> = (0..5)
            .map(|k| {
                let position = Vec3::new(0.3 * k as f32 - 0.6, 2.0, 0.2);
                sample(
                    position,
                    Vec3::NEG_Y,
                    Vec3::new(1.0, 0.5, 0.25) * (1.0 + k as f32),
                )
            })
            .collect();
        let batch = AreaBatch::from_samples(&samples).expect("plain samples");
        let (mut point, mut normal) = ([[0.0f32; LANES]; 3], [[0.0f32; LANES]; 3]);
        for l in 0..LANES {
            let p = Vec3::new(0.37 * l as f32 - 1.2, 0.1 * l as f32, -0.3);
            // Lane 3 faces away from every sample; lane 5 sits on one.
            let n = if l == 3 {
                Vec3::NEG_Y
            } else {
                Vec3::new(0.1 * l as f32, 1.0, 0.2).normalize()
            };
            let p = if l == 5 { samples[2].position } else { p };
            for axis in 0..3 {
                point[axis][l] = p[axis];
                normal[axis][l] = n[axis];
            }
        }
        let lanes = batch.diffuse_sum_lanes(&point, &normal);
        for l in 0..LANES {
            let p = Vec3::new(point[0][l], point[1][l], point[2][l]);
            let n = Vec3::new(normal[0][l], normal[1][l], normal[2][l]);
            let scalar = batch.diffuse_sum(p, n);
            assert_eq!(
                scalar.to_array(),
                [lanes[0][l], lanes[1][l], lanes[2][l]],
                "lane {l}"
            );
        }
    }
}
