//! Which surface a shadow-map face sees nearest the light, per tile of texels, and how near:
//! a shortcut for the lit majority of lookups and for the shadowed inside of an umbra. A
//! planar surface cannot shadow itself, so a span of samples on plane P whose filter taps all
//! read texels where P, nothing, or a surface farther from the light than the span is nearest
//! the light is lit, without its per-lane projection, bias and texel reads (the last case is
//! where two surfaces meet, the one behind seen past the other's edge); and a span whose every
//! tap reads an occluder nearer the light than any of its lanes' biased depths can be is
//! shadowed. The chapter's two-pass z-buffer keeps depth only; the surface ids are the "item
//! buffer" idea of priority-based shadow buffers (Hourcade and Nicolas 1985), ids of coplanar
//! groups ([`super::planes`]), kept per 8 x 8 tile with the least closeness and the other
//! surfaces' greatest; a span reads the tiles its unlifted points fall in widened by how far
//! its lanes' normal offsets and filter footprint can reach, bounded from the lanes' own
//! angle of incidence and place in the face (a few texels under a light overhead).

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
/// A span whose surface is not known ([`ShadowLanes::source`]): no lit shortcut.
pub const NO_SOURCE: u32 = u32::MAX;

/// One tile, as the shortcuts read it (16 bytes: a span's tiles come in one or two cache
/// lines).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Tile {
    /// The surface the tile is kept for: the first drawn in it ([`EMPTY`]: nothing drawn).
    owner: u32,
    /// The least closeness (`-inf` where a texel is empty).
    least: f32,
    /// The greatest closeness of a texel another surface than `owner` is nearest at (`-inf`
    /// if none): where it is farther from the light than a span of `owner`, the span is lit.
    other: f32,
    /// The greatest closeness of any drawn texel (`-inf` if none), for a span of any other
    /// surface.
    nearest: f32,
}

/// Per tile of texels, its surface, the least closeness and the greatest closeness of the
/// other surfaces ([`Tile`]).
#[derive(Clone, Debug, PartialEq)]
pub struct TileOwners {
    /// Tiles across (and down).
    across: u32,
    /// Row-major, y down.
    tiles: Vec<Tile>,
    /// The face's projection scale (1 / tan of its half-angle; 0 for orthographic), for the
    /// stretch of a lift across the face ([`lift_stretch`]).
    scale: f32,
    /// How far the face's taps read from a point ([`super::filter::ShadowFilter::footprint`]).
    footprint: f32,
    /// A bound on a texel's world size per metre of depth inside a perspective face (the
    /// texel at the corner, with rounding's slack), so the end lanes need no square root.
    texel_per_depth: f32,
}

/// One tile's texels while they are read: the first surface drawn, the greatest closeness of
/// its texels and of the other surfaces' texels, the least closeness.
#[derive(Clone, Copy)]
struct OwnTile {
    first: u32,
    first_nearest: f32,
    others_nearest: f32,
    least: f32,
}

impl TileOwners {
    /// From the surface nearest the light at each texel (`ids`, [`EMPTY`] where none) of a
    /// drawn `face`; `None` where the face's taps can reach farther than a tile from a lane's
    /// unlifted point (a wide perspective face).
    #[must_use]
    pub fn new(face: &DepthFace, ids: &[u32]) -> Option<Self> {
        let footprint = face.filter.footprint();
        tap_reach(face.projection, footprint)?;
        let size = face.size as usize;
        let t = OWNER_TILE as usize;
        let across = size.div_ceil(t);
        let tiles = (0..across * across)
            .into_par_iter()
            .with_min_len(64)
            .map(|i| {
                let (tx, ty) = (i % across, i / across);
                let rows = ty * t..((ty + 1) * t).min(size);
                let row = |y: usize| y * size + tx * t..y * size + ((tx + 1) * t).min(size);
                // The first surface drawn, in row order; then the bounds by selects, with no
                // branch per texel (a moving light's faces redo this for every texel).
                let first = rows
                    .clone()
                    .flat_map(|y| &ids[row(y)])
                    .copied()
                    .find(|&id| id != EMPTY)
                    .unwrap_or(EMPTY);
                let mut tile = OwnTile {
                    first,
                    first_nearest: f32::NEG_INFINITY,
                    others_nearest: f32::NEG_INFINITY,
                    least: f32::INFINITY,
                };
                for y in rows {
                    for (&id, &c) in ids[row(y)].iter().zip(&face.closeness[row(y)]) {
                        // (As `min` and `max`: a NaN is passed over.)
                        tile.least = if c < tile.least { c } else { tile.least };
                        let drawn = id != EMPTY;
                        let own = if drawn && id == first {
                            c
                        } else {
                            f32::NEG_INFINITY
                        };
                        let other = if drawn && id != first {
                            c
                        } else {
                            f32::NEG_INFINITY
                        };
                        tile.first_nearest = if own > tile.first_nearest {
                            own
                        } else {
                            tile.first_nearest
                        };
                        tile.others_nearest = if other > tile.others_nearest {
                            other
                        } else {
                            tile.others_nearest
                        };
                    }
                }
                Tile {
                    owner: tile.first,
                    least: tile.least,
                    other: tile.others_nearest,
                    nearest: tile.first_nearest.max(tile.others_nearest),
                }
            })
            .collect();
        // |x / w|, |y / w| <= 1 / scale inside the face: |local| <= w sqrt(1 + 2 / scale^2).
        let texel_per_depth = match face.projection {
            FaceProjection::Perspective { scale, .. } => {
                2.0 * (1.0 + 2.0 / (scale * scale)).sqrt() / (scale * face.size as f32) * 1.0001
            }
            FaceProjection::Orthographic { .. } => 0.0,
        };
        let scale = match face.projection {
            FaceProjection::Perspective { scale, .. } => scale,
            FaceProjection::Orthographic { .. } => 0.0,
        };
        Some(Self {
            across: across as u32,
            tiles,
            scale,
            footprint,
            texel_per_depth,
        })
    }
}

/// How far (texels) the filter taps (`footprint` from the point) of any lane of a face can
/// lie from its unlifted point's texel coordinates ([`reach`] at the face's corner, at any
/// angle); `None` beyond a tile (a wide face: no shortcut, as the tiles read would grow past
/// a tile each way).
fn tap_reach(projection: FaceProjection, footprint: f32) -> Option<f32> {
    let lift = match projection {
        FaceProjection::Perspective { scale, .. } => {
            // |x/w|, |y/w| <= tan = 1 / scale inside the face: reach / w <= sqrt(1 + 2 tan^2)
            // and the gradient of x stretches by sqrt(1 + tan^2).
            let t2 = 1.0 / (scale * scale);
            NORMAL_OFFSET_TEXELS * ((1.0 + 2.0 * t2) * (1.0 + t2)).sqrt()
        }
        FaceProjection::Orthographic { .. } => NORMAL_OFFSET_TEXELS,
    };
    let reach = 1.25 * lift + footprint;
    (reach <= OWNER_TILE as f32).then_some(reach)
}

/// How far (texels) the filter taps of a lane can lie from its unlifted point's texel
/// coordinates: the normal offset, `NORMAL_OFFSET_TEXELS * max(sin theta, 1/4)` texels of the
/// point's ray length ([`DepthFace::texel_size`]), moved through the projection's gradient
/// (`stretch`, [`lift_stretch`]), with a quarter of slack for the lifted point's own depth,
/// plus the filter's `footprint` (one texel bilinearly, half a texel for the nearest).
#[inline(always)]
fn reach(sin_theta: f32, stretch: f32, footprint: f32) -> f32 {
    1.25 * NORMAL_OFFSET_TEXELS * sin_theta.max(0.25) * stretch + footprint
}

/// The most a lift of one texel (of the ray's length) at a point with `|x/w|, |y/w| <= t`
/// moves its texel coordinates, in texels: the gradient of `x/w` is `sqrt(1 + (x/w)^2) / w`
/// and the ray's length `w sqrt(1 + (x/w)^2 + (y/w)^2)`. The point's coordinates along a
/// segment are monotonic, so the ends' bound holds between them. 1 for orthographic faces.
#[inline(always)]
fn lift_stretch(t2: f32) -> f32 {
    ((1.0 + 2.0 * t2) * (1.0 + t2)).sqrt()
}

/// Where a span's end lane falls in a face: texel coordinates of its unlifted point, its
/// local coordinates, the texel's world size there and the square of the larger of `|x/w|`,
/// `|y/w|` (0 for orthographic).
#[derive(Clone, Copy, Default)]
struct EndLane {
    fx: f32,
    fy: f32,
    local: Vec3,
    texel: f32,
    t2: f32,
}

impl DepthFace {
    /// S_i at every lane of `lanes` in `mask`, when the tiles decide it for all of them: 1 when
    /// each tap reads a texel where the lanes' own surface (`lanes.source`, a coplanar group),
    /// nothing, or a surface farther from the light than any lane's biased depth can be is
    /// nearest the light; 0 when each tap reads an occluder nearer the light than any lane's
    /// biased depth can be. The lanes are the samples of one span, on one line in one
    /// triangle, so their unlifted points, their depths and their texels' sizes lie between
    /// (or, for the size, below) the first and the last lane's; both must be inside the face
    /// by the taps' reach (no clamping, no seam). `None`: the lanes need the depth test.
    #[must_use]
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    pub fn decided_by_tiles(&self, lanes: &ShadowLanes, mask: u32) -> Option<f32> {
        let owners = self.owners.as_ref()?;
        if mask == 0 {
            return None;
        }
        let end = |l: usize| Vec3::new(lanes.point[0][l], lanes.point[1][l], lanes.point[2][l]);
        let first = mask.trailing_zeros() as usize;
        let last = 31 - mask.leading_zeros() as usize;
        let a = self.end_lane(end(first), owners)?;
        let b = self.end_lane(end(last), owners)?;
        // The largest sin theta of the lanes looked up, from their least N.L.
        let mut n_dot_l = f32::INFINITY;
        for (l, d) in lanes.n_dot_l.iter().enumerate() {
            // A select, not a branch per lane.
            n_dot_l = n_dot_l.min(if (mask >> l) & 1 != 0 {
                *d
            } else {
                f32::INFINITY
            });
        }
        let sin_theta = (1.0 - n_dot_l * n_dot_l).max(0.0).sqrt();
        // (NaN, from a NaN N.L, fails every test below: no decision.)
        let sin_theta = if n_dot_l > 0.0 { sin_theta } else { 1.0 };
        self.decided_between(&[a, b], (lanes.source, sin_theta), owners)
    }

    /// [`Self::decided_by_tiles`] for every point of a convex planar polygon of surface
    /// `source` (a coplanar group) given by its `corners`, whatever their normals and `N.L`:
    /// its projection into the face is the convex hull of theirs, its depth and texel size
    /// bounded by theirs.
    #[must_use]
    pub fn decided_for_polygon(&self, corners: &[Vec3], source: u32) -> Option<f32> {
        let owners = self.owners.as_ref()?;
        let mut ends = [EndLane::default(); 8];
        if corners.is_empty() || corners.len() > ends.len() {
            return None;
        }
        for (e, c) in ends.iter_mut().zip(corners) {
            *e = self.end_lane(*c, owners)?;
        }
        // Any normal: sin theta up to 1.
        self.decided_between(&ends[..corners.len()], (source, 1.0), owners)
    }

    /// What the tiles say for every point between `ends` (their convex hull) of surface
    /// `source` whose angle of incidence has a sine of at most `sin_theta`.
    #[inline(always)]
    fn decided_between(
        &self,
        ends: &[EndLane],
        (source, sin_theta): (u32, f32),
        owners: &TileOwners,
    ) -> Option<f32> {
        let t = OWNER_TILE as f32;
        let (mut lo, mut hi) = (
            (f32::INFINITY, f32::INFINITY),
            (f32::NEG_INFINITY, f32::NEG_INFINITY),
        );
        let mut t2 = 0.0f32;
        for e in ends {
            lo = (lo.0.min(e.fx), lo.1.min(e.fy));
            hi = (hi.0.max(e.fx), hi.1.max(e.fy));
            t2 = t2.max(e.t2);
        }
        // The texels every tap can read, inside the face (no clamping at its edge).
        let r = reach(sin_theta, lift_stretch(t2), owners.footprint);
        let (lo, hi) = ((lo.0 - r, lo.1 - r), (hi.0 + r, hi.1 + r));
        let last = (self.size - 1) as f32;
        // (False for NaN too.)
        let inside = lo.0 >= 0.0 && lo.1 >= 0.0 && hi.0 <= last && hi.1 <= last;
        if !inside {
            return None;
        }
        let (x0, x1) = ((lo.0 / t) as u32, (hi.0 / t) as u32);
        let (y0, y1) = ((lo.1 / t) as u32, (hi.1 / t) as u32);
        // The nearest texel of another surface and the least closeness over the taps.
        let (mut other, mut least) = (f32::NEG_INFINITY, f32::INFINITY);
        for ty in y0..=y1 {
            // A row's tiles as one slice: one bounds check a row, not one a tile.
            let row = (ty * owners.across) as usize;
            for tile in &owners.tiles[row + x0 as usize..=row + x1 as usize] {
                // (A span of unknown surface matches only an empty tile, whose `nearest` is
                // -inf as well.)
                other = other.max(if tile.owner == source {
                    tile.other
                } else {
                    tile.nearest
                });
                least = least.min(tile.least);
            }
        }
        // Only its own surface (or nothing) within reach: a plane cannot shadow itself.
        if other == f32::NEG_INFINITY {
            return Some(1.0);
        }
        let (lowest, greatest) = self.closeness_bounds(ends)?;
        if other <= lowest {
            return Some(1.0);
        }
        (least > greatest).then_some(0.0)
    }

    /// Bounds on the biased closeness the depth test gives any point between `ends` (`None`
    /// where they reach the light): the lift moves a point at most [`NORMAL_OFFSET_TEXELS`]
    /// texels along its normal, the bias moves it toward the light by at most the constant
    /// and the bounded slope terms plus the relative one (and by no less than nothing), with
    /// as much again for rounding.
    #[inline(always)]
    fn closeness_bounds(&self, ends: &[EndLane]) -> Option<(f32, f32)> {
        let (mut texel, mut z_lo, mut z_hi, mut far) =
            (0.0f32, f32::INFINITY, f32::NEG_INFINITY, 0.0f32);
        for e in ends {
            texel = texel.max(e.texel);
            z_lo = z_lo.min(e.local.z);
            z_hi = z_hi.max(e.local.z);
            far = far.max(e.local.z.abs());
        }
        let far = far + NORMAL_OFFSET_TEXELS * texel;
        let texels = NORMAL_OFFSET_TEXELS + DEPTH_BIAS_TEXELS + SLOPE_BIAS_TEXELS * MAX_SLOPE;
        let w_lo = z_lo - texels * texel - 2.0 * RELATIVE_BIAS * far;
        let w_hi = z_hi + NORMAL_OFFSET_TEXELS * texel + 2.0 * RELATIVE_BIAS * far;
        match self.projection {
            FaceProjection::Perspective { near, .. } => {
                (w_lo > 0.0).then(|| (near / w_hi, near / w_lo))
            }
            FaceProjection::Orthographic { near, range, .. } => Some((
                1.0 - (w_hi + RELATIVE_BIAS * range - near) / range,
                1.0 - (w_lo - RELATIVE_BIAS * range - near) / range,
            )),
        }
    }

    /// Point `p` unlifted in the face, if, its lift included, it lies in front of the near
    /// plane; the texel size is a bound (at the face's corner for the point's depth), which
    /// holds for every lane between two end lanes.
    #[inline(always)]
    fn end_lane(&self, p: Vec3, owners: &TileOwners) -> Option<EndLane> {
        let size = self.size as f32;
        let q = self.local(p);
        let (x, y, texel, t2) = match self.projection {
            FaceProjection::Perspective { scale, near } => {
                // In front of the near plane (false for NaN too); the lift is checked below.
                let in_front = q.z > near;
                if !in_front {
                    return None;
                }
                let inv = 1.0 / q.z;
                let (x, y) = (scale * q.x * inv, scale * q.y * inv);
                // |x/w|, |y/w| with a hair of slack for the rounding of x, y.
                let t = x.abs().max(y.abs()) * 1.0001 / owners.scale;
                (x, y, owners.texel_per_depth * q.z, t * t)
            }
            FaceProjection::Orthographic { centre, scale, .. } => (
                scale * (q.x - centre[0]),
                scale * (q.y - centre[1]),
                2.0 / (scale * size),
                0.0,
            ),
        };
        let (fx, fy) = ((x + 1.0) * 0.5 * size - 0.5, (1.0 - y) * 0.5 * size - 0.5);
        let near = match self.projection {
            FaceProjection::Perspective { near, .. } => near,
            FaceProjection::Orthographic { .. } => f32::NEG_INFINITY,
        };
        // The lifted point stays in front of the near plane.
        let in_front = q.z - 2.0 * NORMAL_OFFSET_TEXELS * texel > near;
        in_front.then_some(EndLane {
            fx,
            fy,
            local: q,
            texel,
            t2,
        })
    }
}

#[cfg(test)]
mod tests {
    use glam::Mat3;

    use super::*;
    use crate::raster::LANES;
    use crate::shadow::filter::ShadowFilter;

    /// A 512^2 face 2 m above the origin looking down, 90 degrees wide.
    fn face_looking_down() -> DepthFace {
        let m = Mat3::from_cols(Vec3::X, Vec3::Z, -Vec3::Y).transpose();
        DepthFace::new(
            Vec3::new(0.0, 2.0, 0.0),
            m,
            FaceProjection::Perspective {
                scale: 1.0,
                near: 2e-3,
            },
            512,
        )
    }

    /// A floor 4 m square (triangles 0 and 1, one coplanar group) under a 0.5 m occluder (2
    /// and 3, another) at 1 m, seen by a face looking down from 2 m (90 degrees, 512 texels):
    /// spans of 8 samples along x on the floor. Where the tiles say lit, every lane's filtered
    /// depth test says 1, where they say shadowed 0; they say lit for every span clear of the
    /// shadow's edge (across the floor's diagonal too: one group), shadowed for every span
    /// deep inside it, never lit for a span of unknown surface or of a surface not drawn.
    #[test]
    fn the_tiles_decide_only_what_the_depth_test_says() {
        tiles_decide_only_what_the_depth_test_says(ShadowFilter::Bilinear);
    }

    /// As [`the_tiles_decide_only_what_the_depth_test_says`] for a face read through the
    /// nearest tap (an area sample's): its reach is half a texel shorter.
    #[test]
    fn the_tiles_decide_only_what_the_nearest_tap_says() {
        tiles_decide_only_what_the_depth_test_says(ShadowFilter::Nearest);
    }

    fn tiles_decide_only_what_the_depth_test_says(filter: ShadowFilter) {
        let mut face = face_looking_down();
        face.filter = filter;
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
        face.draw_recording_owners(&positions, &triangles, (|_| true, |_| false), group);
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
            // A span of unknown surface, or of one not drawn, gets no help from the floor's
            // own texels: they are as near the light as its lanes.
            for other in [NO_SOURCE, 7] {
                let s = face.decided_by_tiles(&lanes(other), mask);
                assert_ne!(s, Some(1.0));
                assert!(s.is_none_or(|s| exact.iter().all(|e| *e == s)));
            }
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
        // Quads on the floor (an image tile's part of it): where the tiles decide one, every
        // point inside it, at any normal, gets that from the filtered depth test.
        let (mut quads_lit, mut quads_dark) = (0, 0);
        for _ in 0..600 {
            let (x, z) = (3.4 * next() - 1.7, 3.4 * next() - 1.7);
            let (dx, dz) = (0.01 + 0.1 * next(), 0.01 + 0.1 * next());
            let skew = 0.02 * next();
            let quad = [
                Vec3::new(x, 0.0, z),
                Vec3::new(x + dx, 0.0, z + skew),
                Vec3::new(x + dx + skew, 0.0, z + dz),
                Vec3::new(x, 0.0, z + dz),
            ];
            let Some(s) = face.decided_for_polygon(&quad, 0) else {
                continue;
            };
            for _ in 0..40 {
                let (u, v) = (next(), next());
                let p = quad[0].lerp(quad[1], u).lerp(quad[3].lerp(quad[2], u), v);
                let n = Vec3::new(0.1 * next() - 0.05, 1.0, 0.1 * next() - 0.05).normalize();
                let n_dot_l = n.dot((face.origin - p).normalize()).max(0.05);
                assert_eq!(face.visibility(p, n, n_dot_l), s, "{p} in {quad:?}");
            }
            if s == 1.0 {
                quads_lit += 1;
            } else {
                quads_dark += 1;
            }
        }
        assert!(
            quads_lit > 200 && quads_dark > 5,
            "{quads_lit} lit, {quads_dark} dark"
        );
    }

    /// A step: a floor at y = 0 for x < 0 (group 0) beside one 0.5 m lower for x > 0 (group
    /// 1), under a face looking down from 2 m. Spans on the upper floor along the step are
    /// lit by the tiles (the lower floor within their reach is farther from the light than
    /// they are), which the tiles' own-surface test alone could not say; spans of the lower
    /// floor starting within half a texel of the step are not (the upper floor's texels are
    /// nearer the light); every answer is the filtered depth test's.
    #[test]
    fn a_surface_behind_within_reach_leaves_a_span_lit() {
        for filter in [ShadowFilter::Bilinear, ShadowFilter::Nearest] {
            a_surface_behind_within_reach(filter);
        }
    }

    fn a_surface_behind_within_reach(filter: ShadowFilter) {
        let mut face = face_looking_down();
        face.filter = filter;
        let rect = |x0: f32, x1: f32, y: f32| {
            [
                Vec3::new(x0, y, -2.0),
                Vec3::new(x1, y, -2.0),
                Vec3::new(x1, y, 2.0),
                Vec3::new(x0, y, 2.0),
            ]
        };
        let mut positions = rect(-2.0, 0.0, 0.0).to_vec();
        positions.extend(rect(0.0, 2.5, -0.5));
        let triangles = [[0, 2, 1], [0, 3, 2], [4, 6, 5], [4, 7, 6]];
        face.draw_recording_owners(&positions, &triangles, (|_| true, |_| false), |k| {
            (k / 2) as u32
        });
        let mut state = 4242u32;
        let mut next = || {
            state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (state >> 8) as f32 / (1u32 << 24) as f32
        };
        let (mut along, mut lit_along, mut beside, mut open) = (0, 0, 0, 0);
        for _ in 0..2000 {
            // Spans of the upper floor ending within 2 cm of the step (a tile is 1/64 of the
            // 4 m the face spans at y = 0), or on the lower floor beside it.
            let upper = next() < 0.7;
            let step = 0.001 + 0.002 * next();
            let (x, y, group) = if upper {
                (-0.02 - 7.0 * step - 0.03 * next(), 0.0, 0)
            } else {
                // Within half a texel of the step (the face spans 5 m at y = -0.5): the
                // upper floor's texels are within every span's reach.
                (0.001 + 0.004 * next(), -0.5, 1)
            };
            let z = 3.0 * next() - 1.5;
            let mut point = [[0.0; LANES]; 3];
            let mut normal = [[0.0; LANES]; 3];
            let mut n_dot_l = [0.0; LANES];
            for l in 0..LANES {
                let p = Vec3::new(x + step * l as f32, y, z);
                (point[0][l], point[1][l], point[2][l]) = (p.x, p.y, p.z);
                let n = Vec3::new(0.1 * next() - 0.05, 1.0, 0.1 * next() - 0.05).normalize();
                (normal[0][l], normal[1][l], normal[2][l]) = (n.x, n.y, n.z);
                n_dot_l[l] = n.dot((face.origin - p).normalize()).max(0.05);
            }
            let lanes = ShadowLanes {
                point: &point,
                normal: &normal,
                n_dot_l: &n_dot_l,
                source: group,
            };
            let mask = 0xff;
            let says = face.decided_by_tiles(&lanes, mask);
            if let Some(s) = says {
                for l in 0..LANES {
                    let p = Vec3::new(point[0][l], point[1][l], point[2][l]);
                    let n = Vec3::new(normal[0][l], normal[1][l], normal[2][l]);
                    assert_eq!(face.visibility(p, n, n_dot_l[l]), s, "lane {l} at {p}");
                }
            }
            if upper {
                along += 1;
                lit_along += usize::from(says == Some(1.0));
            } else {
                // The upper floor's texels are nearer the light: no lit shortcut there.
                beside += 1;
                open += usize::from(says.is_none());
            }
        }
        assert!(
            along > 1000 && lit_along == along && beside > 400 && open == beside,
            "{lit_along} of {along} spans along the step lit, {open} of {beside} beside it open"
        );
    }
}
