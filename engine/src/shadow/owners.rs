//! Which surface a shadow-map face sees nearest the light, per tile of texels, and how near:
//! a shortcut for the lit majority of lookups and for the shadowed inside of an umbra. A
//! planar surface cannot shadow itself, so a span of samples on plane P whose filter taps all
//! read texels where P (or nothing) is nearest the light is lit, without its per-lane
//! projection, bias and texel reads; and a span whose every tap reads an occluder nearer the
//! light than any of its lanes' biased depths can be is shadowed. The chapter's two-pass
//! z-buffer keeps depth only; the surface ids are the "item buffer" idea of priority-based
//! shadow buffers (Hourcade and Nicolas 1985), ids of coplanar groups ([`super::planes`]),
//! kept per 8 x 8 tile with the tile's least closeness, both widened by a tile each way, so
//! that the tiles a span's unlifted points fall in answer for every tap its lanes' normal
//! offsets and bilinear footprint can reach.

use glam::Vec3;
use rayon::prelude::*;

use super::depth_map::{
    DEPTH_BIAS_TEXELS, DepthFace, FaceProjection, MAX_SLOPE, NORMAL_OFFSET_TEXELS, RELATIVE_BIAS,
    SLOPE_BIAS_TEXELS, ShadowLanes,
};

/// Texels across a tile.
pub const OWNER_TILE: u32 = 8;
/// No surface drawn in the tile's neighbourhood.
pub const EMPTY: u32 = u32::MAX;
/// More than one surface nearest the light in the tile's neighbourhood.
pub const MIXED: u32 = u32::MAX - 1;
/// A span whose surface is not known ([`ShadowLanes::source`]): no lit shortcut.
pub const NO_SOURCE: u32 = u32::MAX;

/// Per tile, the one surface nearest the light at every drawn texel of the tile and of its
/// eight neighbours ([`EMPTY`], [`MIXED`]), and the least closeness there (`-inf` where a
/// texel is empty).
#[derive(Clone, Debug, PartialEq)]
pub struct TileOwners {
    /// Tiles across (and down).
    across: u32,
    /// Row-major, y down.
    owner: Vec<u32>,
    /// The least closeness over the tile and its neighbours, row-major.
    least: Vec<f32>,
    /// How far from a lane's unlifted point its taps can reach, texels (<= one tile).
    reach: f32,
    /// A bound on a texel's world size per metre of depth inside a perspective face (the
    /// texel at the corner, with rounding's slack), so the end lanes need no square root.
    texel_per_depth: f32,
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
    /// From the surface nearest the light at each texel (`ids`, [`EMPTY`] where none) of a
    /// drawn `face`; `None` where the face's taps can reach farther than a tile from a lane's
    /// unlifted point (a wide perspective face).
    #[must_use]
    pub fn new(face: &DepthFace, ids: &[u32]) -> Option<Self> {
        let reach = tap_reach(face.projection)?;
        let size = face.size as usize;
        let t = OWNER_TILE as usize;
        let across = size.div_ceil(t);
        let tiles: Vec<(u32, f32)> = (0..across * across)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let (tx, ty) = (i % across, i / across);
                let (mut o, mut least) = (EMPTY, f32::INFINITY);
                for y in ty * t..((ty + 1) * t).min(size) {
                    let row = y * size + tx * t..y * size + ((tx + 1) * t).min(size);
                    for (&id, &c) in ids[row.clone()].iter().zip(&face.closeness[row]) {
                        o = merge(o, id);
                        least = least.min(c);
                    }
                }
                (o, least)
            })
            .collect();
        let (owner, least) = (0..across * across)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let (tx, ty) = ((i % across) as isize, (i / across) as isize);
                let (mut o, mut least) = (EMPTY, f32::INFINITY);
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (x, y) = (tx + dx, ty + dy);
                        if x >= 0 && y >= 0 && (x as usize) < across && (y as usize) < across {
                            let (to, tl) = tiles[y as usize * across + x as usize];
                            o = merge(o, to);
                            least = least.min(tl);
                        }
                    }
                }
                (o, least)
            })
            .unzip();
        // |x / w|, |y / w| <= 1 / scale inside the face: |local| <= w sqrt(1 + 2 / scale^2).
        let texel_per_depth = match face.projection {
            FaceProjection::Perspective { scale, .. } => {
                2.0 * (1.0 + 2.0 / (scale * scale)).sqrt() / (scale * face.size as f32) * 1.0001
            }
            FaceProjection::Orthographic { .. } => 0.0,
        };
        Some(Self {
            across: across as u32,
            owner,
            least,
            reach,
            texel_per_depth,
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

/// Where a span's end lane falls in a face: texel coordinates of its unlifted point, its
/// local coordinates and the texel's world size there.
#[derive(Clone, Copy)]
struct EndLane {
    fx: f32,
    fy: f32,
    local: Vec3,
    texel: f32,
}

impl DepthFace {
    /// S_i at every lane of `lanes` in `mask`, when the tiles decide it for all of them: 1 when
    /// each tap reads a texel where the lanes' own surface (`lanes.source`, a coplanar group),
    /// or nothing, is nearest the light; 0 when each tap reads an occluder nearer the light
    /// than any lane's biased depth can be. The lanes are the samples of one span, on one line
    /// in one triangle, so their unlifted points, their depths and their texels' sizes lie
    /// between (or, for the size, below) the first and the last lane's; both must be inside the
    /// face by the taps' reach (no clamping, no seam). `None`: the lanes need the depth test.
    #[must_use]
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    pub fn decided_by_tiles(&self, lanes: &ShadowLanes, mask: u32) -> Option<f32> {
        let owners = self.owners.as_ref()?;
        if mask == 0 {
            return None;
        }
        let first = mask.trailing_zeros() as usize;
        let last = 31 - mask.leading_zeros() as usize;
        let a = self.end_lane(lanes, first, owners)?;
        let b = self.end_lane(lanes, last, owners)?;
        let t = OWNER_TILE as f32;
        let (x0, x1) = ((a.fx.min(b.fx) / t) as u32, (a.fx.max(b.fx) / t) as u32);
        let (y0, y1) = ((a.fy.min(b.fy) / t) as u32, (a.fy.max(b.fy) / t) as u32);
        let (mut own, mut least) = (lanes.source != NO_SOURCE, f32::INFINITY);
        let mut ty = y0;
        while ty <= y1 {
            let row = (ty * owners.across) as usize;
            let mut tx = x0;
            while tx <= x1 {
                let o = owners.owner[row + tx as usize];
                own &= o == lanes.source || o == EMPTY;
                least = least.min(owners.least[row + tx as usize]);
                tx += 1;
            }
            ty += 1;
        }
        if own {
            return Some(1.0);
        }
        (least > self.greatest_closeness(a, b)?).then_some(0.0)
    }

    /// A bound on the biased closeness the depth test gives any lane between end lanes `a`
    /// and `b` (`None` where the bound reaches the light): the lift moves a lane at most
    /// [`NORMAL_OFFSET_TEXELS`] texels toward the light, the bias at most the constant and the
    /// bounded slope terms plus the relative one, with as much again for rounding.
    #[inline(always)]
    fn greatest_closeness(&self, a: EndLane, b: EndLane) -> Option<f32> {
        let texel = a.texel.max(b.texel);
        let far = a.local.z.abs().max(b.local.z.abs()) + NORMAL_OFFSET_TEXELS * texel;
        let texels = NORMAL_OFFSET_TEXELS + DEPTH_BIAS_TEXELS + SLOPE_BIAS_TEXELS * MAX_SLOPE;
        let w = a.local.z.min(b.local.z) - texels * texel - 2.0 * RELATIVE_BIAS * far;
        match self.projection {
            FaceProjection::Perspective { near, .. } => (w > 0.0).then(|| near / w),
            FaceProjection::Orthographic { near, range, .. } => {
                Some(1.0 - (w - RELATIVE_BIAS * range - near) / range)
            }
        }
    }

    /// Lane `l`'s unlifted point in the face, if it lies inside the face by the taps' reach
    /// and, its lift included, in front of the near plane; the texel size is a bound (at the
    /// face's corner for the point's depth), which holds for every lane between two end lanes.
    #[inline(always)]
    fn end_lane(&self, lanes: &ShadowLanes, l: usize, owners: &TileOwners) -> Option<EndLane> {
        let size = self.size as f32;
        let p = Vec3::new(lanes.point[0][l], lanes.point[1][l], lanes.point[2][l]);
        let q = self.local(p);
        let (x, y, texel) = match self.projection {
            FaceProjection::Perspective { scale, near } => {
                // In front of the near plane (false for NaN too); the lift is checked below.
                let in_front = q.z > near;
                if !in_front {
                    return None;
                }
                let inv = 1.0 / q.z;
                (
                    scale * q.x * inv,
                    scale * q.y * inv,
                    owners.texel_per_depth * q.z,
                )
            }
            FaceProjection::Orthographic { centre, scale, .. } => (
                scale * (q.x - centre[0]),
                scale * (q.y - centre[1]),
                2.0 / (scale * size),
            ),
        };
        let (fx, fy) = ((x + 1.0) * 0.5 * size - 0.5, (1.0 - y) * 0.5 * size - 0.5);
        let reach = owners.reach;
        let inside = |f: f32| f >= reach && f <= size - 1.0 - reach;
        let near = match self.projection {
            FaceProjection::Perspective { near, .. } => near,
            FaceProjection::Orthographic { .. } => f32::NEG_INFINITY,
        };
        // The lifted point stays in front of the near plane.
        let in_front = q.z - 2.0 * NORMAL_OFFSET_TEXELS * texel > near;
        (inside(fx) && inside(fy) && in_front).then_some(EndLane {
            fx,
            fy,
            local: q,
            texel,
        })
    }
}

#[cfg(test)]
mod tests {
    use glam::Mat3;

    use super::*;
    use crate::raster::LANES;

    /// A floor 4 m square (triangles 0 and 1, one coplanar group) under a 0.5 m occluder (2
    /// and 3, another) at 1 m, seen by a face looking down from 2 m (90 degrees, 512 texels):
    /// spans of 8 samples along x on the floor. Where the tiles say lit, every lane's filtered
    /// depth test says 1, where they say shadowed 0; they say lit for every span clear of the
    /// shadow's edge (across the floor's diagonal too: one group), shadowed for every span
    /// deep inside it, never lit for a span of unknown surface or of a surface not drawn.
    #[test]
    fn the_tiles_decide_only_what_the_depth_test_says() {
        let m = Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y).transpose();
        let mut face = DepthFace::new(
            Vec3::new(0.0, 2.0, 0.0),
            m,
            FaceProjection::Perspective {
                scale: 1.0,
                near: 2e-3,
            },
            512,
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
        let group = |k: usize| if k < 2 { 0 } else { 2 };
        face.draw_recording_owners(&positions, &triangles, |_| true, group);
        let mut state = 777u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let (mut lit, mut clear, mut dark, mut deep) = (0, 0, 0, 0);
        for _ in 0..4000 {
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
            let says = face.decided_by_tiles(&lanes(0), mask);
            assert_ne!(face.decided_by_tiles(&lanes(NO_SOURCE), mask), Some(1.0));
            assert_ne!(face.decided_by_tiles(&lanes(7), mask), Some(1.0));
            if let Some(s) = says {
                assert!(
                    exact.iter().all(|e| *e == s),
                    "{s}: {exact:?} at ({x}, {z})"
                );
                if s == 1.0 {
                    lit += 1;
                } else {
                    dark += 1;
                }
            }
            // The shadow spans |x|, |z| < 0.5 (a tile is 1/64 of the 4 m the face spans at
            // the floor): clear of its edge and of the face's by three tiles.
            let span_x = (x, x + 7.0 * step);
            let outside_shadow = span_x.1 < -0.7 || span_x.0 > 0.7 || z.abs() > 0.7;
            if outside_shadow && x.abs().max(z.abs()) < 1.7 && span_x.1 < 1.7 {
                clear += 1;
                assert_eq!(says, Some(1.0), "a span clear of edges at ({x}, {z})");
            }
            if span_x.0 > -0.3 && span_x.1 < 0.3 && z.abs() < 0.3 {
                deep += 1;
                assert_eq!(says, Some(0.0), "deep inside the shadow at ({x}, {z})");
            }
        }
        assert!(
            clear > 1000 && lit >= clear && deep > 20 && dark >= deep,
            "{lit} lit of {clear} clear, {dark} shadowed of {deep} deep"
        );
    }
}
