//! Which triangle a shadow-map face sees nearest the light, per tile of texels: a shortcut
//! for the lit majority of lookups. A planar triangle cannot shadow itself, so a span of
//! samples on triangle T whose filter taps all read texels where T (or nothing) is nearest
//! the light is lit, without its per-lane projection, bias and texel reads. The chapter's
//! two-pass z-buffer keeps depth only; the triangle ids are the "item buffer" idea of
//! priority-based shadow buffers (Hourcade and Nicolas 1985), kept per 8 x 8 tile and
//! widened by a tile each way, so that the tiles a span's unlifted points fall in answer for
//! every tap its lanes' normal offsets and bilinear footprint can reach.

use glam::Vec3;
use rayon::prelude::*;

use super::depth_map::{DepthFace, FaceProjection, NORMAL_OFFSET_TEXELS, ShadowLanes};

/// Texels across a tile.
pub const OWNER_TILE: u32 = 8;
/// No triangle drawn in the tile's neighbourhood.
pub const EMPTY: u32 = u32::MAX;
/// More than one triangle nearest the light in the tile's neighbourhood.
pub const MIXED: u32 = u32::MAX - 1;
/// A span whose triangle is not known ([`ShadowLanes::source`]): no shortcut.
pub const NO_SOURCE: u32 = u32::MAX;

/// Per tile, the one triangle nearest the light at every drawn texel of the tile and of its
/// eight neighbours ([`EMPTY`], [`MIXED`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TileOwners {
    /// Tiles across (and down).
    across: u32,
    /// Row-major, y down.
    owner: Vec<u32>,
    /// How far from a lane's unlifted point its taps can reach, texels (<= one tile).
    reach: f32,
}

/// The unique owner of two (ignoring [`EMPTY`]).
#[inline]
fn merge(a: u32, b: u32) -> u32 {
    if a == b || b == EMPTY {
        a
    } else if a == EMPTY {
        b
    } else {
        MIXED
    }
}

impl TileOwners {
    /// From the triangle nearest the light at each texel (`ids`, [`EMPTY`] where none) of a
    /// `face`; `None` where the face's taps can reach farther than a tile from a lane's
    /// unlifted point (a wide perspective face).
    #[must_use]
    pub fn new(face: &DepthFace, ids: &[u32]) -> Option<Self> {
        let reach = tap_reach(face.projection)?;
        let size = face.size as usize;
        let t = OWNER_TILE as usize;
        let across = size.div_ceil(t);
        let tiles: Vec<u32> = (0..across * across)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let (tx, ty) = (i % across, i / across);
                let mut o = EMPTY;
                for y in ty * t..((ty + 1) * t).min(size) {
                    for &id in &ids[y * size + tx * t..y * size + ((tx + 1) * t).min(size)] {
                        o = merge(o, id);
                    }
                }
                o
            })
            .collect();
        let owner = (0..across * across)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let (tx, ty) = ((i % across) as isize, (i / across) as isize);
                let mut o = EMPTY;
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (x, y) = (tx + dx, ty + dy);
                        if x >= 0 && y >= 0 && (x as usize) < across && (y as usize) < across {
                            o = merge(o, tiles[y as usize * across + x as usize]);
                        }
                    }
                }
                o
            })
            .collect();
        Some(Self {
            across: across as u32,
            owner,
            reach,
        })
    }
}

/// How far (texels) the filter taps of a lane can lie from its unlifted point's texel
/// coordinates: the normal offset (at most [`NORMAL_OFFSET_TEXELS`] texels of the point's
/// reach, moved through the projection's gradient, with a quarter of slack for the lifted
/// point's own depth) plus the bilinear footprint's one texel; `None` beyond a tile.
fn tap_reach(projection: FaceProjection) -> Option<f32> {
    let lift = match projection {
        FaceProjection::Perspective { scale, .. } => {
            // |x/w|, |y/w| <= tan = 1 / scale inside the face: reach / w <= sqrt(1 + 2 tan^2)
            // and the gradient of x stretches by sqrt(1 + tan^2).
            let t2 = 1.0 / (scale * scale);
            NORMAL_OFFSET_TEXELS * ((1.0 + 2.0 * t2) * (1.0 + t2)).sqrt()
        }
        FaceProjection::Orthographic { .. } => NORMAL_OFFSET_TEXELS,
    };
    let reach = 1.25 * lift + 1.0;
    (reach <= OWNER_TILE as f32).then_some(reach)
}

impl DepthFace {
    /// Whether every lane of `lanes` in `mask` is lit because each of its taps reads a texel
    /// where the lanes' own triangle, or nothing, is nearest the light. The lanes are the
    /// samples of one span, on one line in one triangle, so their unlifted points lie between
    /// the first and the last lane's; both must be inside the face by the taps' reach (no
    /// clamping, no seam).
    #[must_use]
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    pub fn lit_by_owner(&self, lanes: &ShadowLanes, mask: u32) -> bool {
        let Some(owners) = &self.owners else {
            return false;
        };
        if lanes.source == NO_SOURCE || mask == 0 {
            return false;
        }
        let reach = owners.reach;
        let texel_of = |l: usize| self.owner_texel(lanes, l, reach);
        let first = mask.trailing_zeros() as usize;
        let last = 31 - mask.leading_zeros() as usize;
        let (Some(a), Some(b)) = (texel_of(first), texel_of(last)) else {
            return false;
        };
        let t = OWNER_TILE as f32;
        let (x0, x1) = ((a.0.min(b.0) / t) as u32, (a.0.max(b.0) / t) as u32);
        let (y0, y1) = ((a.1.min(b.1) / t) as u32, (a.1.max(b.1) / t) as u32);
        (y0..=y1).all(|ty| {
            (x0..=x1).all(|tx| {
                let o = owners.owner[(ty * owners.across + tx) as usize];
                o == lanes.source || o == EMPTY
            })
        })
    }

    /// Texel coordinates of lane `l`'s unlifted point, if it lies inside the face by `reach`
    /// texels and, its lift included, in front of the near plane.
    #[inline(always)]
    fn owner_texel(&self, lanes: &ShadowLanes, l: usize, reach: f32) -> Option<(f32, f32)> {
        let size = self.size as f32;
        let p = Vec3::new(lanes.point[0][l], lanes.point[1][l], lanes.point[2][l]);
        let q = self.local(p);
        let (x, y) = match self.projection {
            FaceProjection::Perspective { scale, near } => {
                // The lifted point stays in front of the near plane (false for NaN too).
                let in_front = q.z - 2.0 * NORMAL_OFFSET_TEXELS * self.texel_size(q) > near;
                if !in_front {
                    return None;
                }
                (scale * q.x / q.z, scale * q.y / q.z)
            }
            FaceProjection::Orthographic { centre, scale, .. } => {
                (scale * (q.x - centre[0]), scale * (q.y - centre[1]))
            }
        };
        let (fx, fy) = ((x + 1.0) * 0.5 * size - 0.5, (1.0 - y) * 0.5 * size - 0.5);
        let inside = |f: f32| f >= reach && f <= size - 1.0 - reach;
        (inside(fx) && inside(fy)).then_some((fx, fy))
    }
}

#[cfg(test)]
mod tests {
    use glam::Mat3;

    use super::*;
    use crate::raster::LANES;

    /// A floor 4 m square (triangles 0 and 1) under a 0.5 m occluder (2 and 3) at 1 m, seen
    /// by a face looking down from 2 m (90 degrees, 128 texels): spans of 8 samples along x
    /// on the floor. Where the shortcut says lit, every lane's filtered depth test says 1;
    /// it says so for most spans clear of the shadow, never for one inside it, never for a
    /// span of unknown triangle, and not for a span claimed by the occluder's triangle.
    #[test]
    fn the_shortcut_says_lit_only_where_the_depth_test_does() {
        let m = Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y).transpose();
        let mut face = DepthFace::new(
            Vec3::new(0.0, 2.0, 0.0),
            m,
            FaceProjection::Perspective {
                scale: 1.0,
                near: 2e-3,
            },
            128,
        );
        let square = |y: f32, h: f32| {
            [
                Vec3::new(-h, y, -h),
                Vec3::new(h, y, -h),
                Vec3::new(h, y, h),
                Vec3::new(-h, y, h),
            ]
        };
        let mut positions = square(0.0, 2.0).to_vec();
        positions.extend(square(1.0, 0.25));
        let triangles = [[0, 2, 1], [0, 3, 2], [4, 6, 5], [4, 7, 6]];
        face.draw_recording_owners(&positions, &triangles, |_| true);
        let mut state = 777u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let (mut shortcut, mut clear) = (0, 0);
        for _ in 0..2000 {
            let (x, z) = (3.6 * next() - 1.8, 3.6 * next() - 1.8);
            let step = 0.004 + 0.01 * next();
            let mut point = [[0.0; LANES]; 3];
            let mut normal = [[0.0; LANES]; 3];
            let mut n_dot_l = [0.0; LANES];
            for l in 0..LANES {
                let p = Vec3::new(x + step * l as f32, 0.0, z);
                (point[0][l], point[1][l], point[2][l]) = (p.x, p.y, p.z);
                // Interpolated normals tilt a little from the face's.
                let n = Vec3::new(0.1 * next() - 0.05, 1.0, 0.1 * next() - 0.05).normalize();
                (normal[0][l], normal[1][l], normal[2][l]) = (n.x, n.y, n.z);
                n_dot_l[l] = n.dot((face.origin - p).normalize()).max(0.05);
            }
            // Triangle 0 or 1 by the floor's diagonal x = z (the lanes' middle decides).
            let source = u32::from(x + 4.0 * step < z);
            let lanes = |source| ShadowLanes {
                point: &point,
                normal: &normal,
                n_dot_l: &n_dot_l,
                source,
            };
            let mask = 0b1101_1111;
            let exact: Vec<f32> = (0..LANES)
                .filter(|l| mask & (1 << l) != 0)
                .map(|l| {
                    let p = Vec3::new(point[0][l], point[1][l], point[2][l]);
                    let n = Vec3::new(normal[0][l], normal[1][l], normal[2][l]);
                    face.visibility(p, n, n_dot_l[l])
                })
                .collect();
            let says = face.lit_by_owner(&lanes(source), mask);
            assert!(!face.lit_by_owner(&lanes(NO_SOURCE), mask));
            assert!(!face.lit_by_owner(&lanes(2), mask));
            if says {
                shortcut += 1;
                assert!(exact.iter().all(|s| *s == 1.0), "{exact:?} at ({x}, {z})");
            }
            // Clear of the shadow (|x|, |z| < 0.5), of the diagonal and of the face's edge
            // by two tiles (a tile is 1/16 of the 4 m the face spans at the floor).
            let far = |a: f32, b: f32| (a - b).abs() > 0.8;
            let span_x = (x, x + 7.0 * step);
            let outside_shadow = span_x.1 < -1.0 || span_x.0 > 1.0 || z.abs() > 1.0;
            if outside_shadow && far(span_x.0, z) && far(span_x.1, z) && x.abs().max(z.abs()) < 1.4
            {
                clear += 1;
                assert!(says, "a span clear of edges at ({x}, {z})");
            }
            if span_x.0 > -0.45 && span_x.1 < 0.45 && z.abs() < 0.45 {
                assert!(!says, "inside the shadow at ({x}, {z})");
            }
        }
        assert!(
            clear > 200 && shortcut >= clear,
            "{shortcut} shortcuts, {clear} clear"
        );
    }
}
