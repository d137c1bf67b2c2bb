//! Clipping in homogeneous coordinates against the six planes of the view volume
//! (Sutherland-Hodgman; FvDFH 6.5.4), with attributes interpolated at the new vertices.
//!
//! The volume is `-w <= x <= w`, `-w <= y <= w`, `0 <= z <= w` (reversed depth: z = w is the
//! near plane, which also cuts away everything at or behind the eye).

use crate::par;
use glam::Vec4;

/// A triangle on its way through the view pipeline: indices of its corners' clip positions and
/// attributes, the world triangle it came from, and which side the eye sees.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ViewTriangle {
    /// Indices into [`ClipBatch::clip`].
    pub v: [u32; 3],
    /// Indices into [`ClipBatch::attrs`].
    pub a: [u32; 3],
    /// The source triangle (index into the pipeline's world triangle list).
    pub source: u32,
    /// The eye sees the back side.
    pub back: bool,
    /// Screen-door transparency: this many sixteenths of the samples let what is behind show
    /// through (0 is opaque); see [`screen_door_level`].
    pub door: u8,
    /// Its object's place among coplanar detail polygons (the depth test's priority).
    pub detail: crate::scene::DetailRank,
}

/// The screen-door level of a material: its k_t in sixteenths when its transparency is
/// screen-door (FvDFH 16.5.1: a mask draws only some pixels of the transparent surface), else 0.
#[must_use]
pub fn screen_door_level(material: &crate::scene::Material) -> u8 {
    if material.transparency == crate::scene::TransparencyMode::ScreenDoor && material.kt > 0.0 {
        (material.kt.min(1.0) * 16.0).round() as u8
    } else {
        0
    }
}

/// Clip-space vertices and attributes; clipping appends the vertices it makes.
#[derive(Clone, Debug, Default)]
pub struct ClipBatch<const N: usize> {
    /// Clip-space positions.
    pub clip: Vec<Vec4>,
    /// Attribute sets.
    pub attrs: Vec<[f32; N]>,
    /// The triangles accepted so far.
    pub triangles: Vec<ViewTriangle>,
}

/// What the clip stage did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ClipCounts {
    /// Triangles entirely inside (passed through).
    pub inside: u64,
    /// Triangles entirely outside one plane (rejected).
    pub rejected: u64,
    /// Triangles cut by at least one plane.
    pub clipped: u64,
    /// Triangles that reach the rasterizer.
    pub emitted: u64,
}

/// Bit i set when `p` is outside plane i (x >= -w, x <= w, y >= -w, y <= w, z >= 0, z <= w).
#[must_use]
#[inline]
pub fn outcode(p: Vec4) -> u8 {
    let mut code = 0u8;
    for (i, d) in plane_distances(p).iter().enumerate() {
        if *d < 0.0 {
            code |= 1 << i;
        }
    }
    code
}

#[inline]
fn plane_distances(p: Vec4) -> [f32; 6] {
    [p.w + p.x, p.w - p.x, p.w + p.y, p.w - p.y, p.z, p.w - p.z]
}

const MAX_POLY: usize = 9;

#[derive(Clone, Copy)]
struct PolyVertex<const N: usize> {
    clip: Vec4,
    attrs: [f32; N],
}

/// Clips one triangle; returns the polygon's vertices (up to 9), or an empty polygon.
fn clip_polygon<const N: usize>(
    tri: [PolyVertex<N>; 3],
    codes: u8,
) -> ([PolyVertex<N>; MAX_POLY], usize) {
    let mut a = [tri[0]; MAX_POLY];
    let mut b = [tri[0]; MAX_POLY];
    a[..3].copy_from_slice(&tri);
    let mut len = 3;
    for plane in 0..6 {
        if codes & (1 << plane) == 0 {
            continue;
        }
        let mut out = 0;
        for i in 0..len {
            let cur = a[i];
            let next = a[(i + 1) % len];
            let dc = plane_distances(cur.clip)[plane];
            let dn = plane_distances(next.clip)[plane];
            if dc >= 0.0 {
                b[out] = cur;
                out += 1;
            }
            if (dc >= 0.0) != (dn >= 0.0) {
                // The new vertex: clip position and every attribute at the same parameter, so
                // perspective-correct interpolation stays continuous across the cut.
                // Always from the inside end to the outside end: the two triangles sharing
                // this edge walk it in opposite directions, and must make the same point.
                let (from, to, d_from, d_to) = if dc >= 0.0 {
                    (&cur, &next, dc, dn)
                } else {
                    (&next, &cur, dn, dc)
                };
                let t = d_from / (d_from - d_to);
                let mut attrs = from.attrs;
                for (a, n) in attrs.iter_mut().zip(&to.attrs) {
                    *a += t * (n - *a);
                }
                b[out] = PolyVertex {
                    clip: from.clip + t * (to.clip - from.clip),
                    attrs,
                };
                out += 1;
            }
            if out >= MAX_POLY {
                break;
            }
        }
        len = out;
        std::mem::swap(&mut a, &mut b);
        if len < 3 {
            return (a, 0);
        }
    }
    (a, len)
}

/// Clips one clip-space triangle against the planes in `codes` (its corners' OR-ed outcodes):
/// the convex polygon left, up to 9 corners (`len < 3` when nothing is). For callers that
/// rasterize positions only, such as the radiosity hemicube's patch-id buffers.
#[must_use]
pub fn clip_triangle_positions(corners: [Vec4; 3], codes: u8) -> ([Vec4; 9], usize) {
    let (poly, len) = clip_polygon::<0>(corners.map(|clip| PolyVertex { clip, attrs: [] }), codes);
    (poly.map(|p| p.clip), len)
}

/// Clips one triangle cut by the planes in `any` (its corners' OR-ed outcodes), appending the
/// new vertices to `batch` and the fan to `out`.
fn cut_triangle<const N: usize>(
    batch: &mut ClipBatch<N>,
    tri: &ViewTriangle,
    any: u8,
    out: &mut Vec<ViewTriangle>,
) {
    let corners = [0, 1, 2].map(|k| PolyVertex {
        clip: batch.clip[tri.v[k] as usize],
        attrs: batch.attrs[tri.a[k] as usize],
    });
    let (poly, len) = clip_polygon(corners, any);
    if len < 3 {
        return;
    }
    let base_v = batch.clip.len() as u32;
    let base_a = batch.attrs.len() as u32;
    for p in &poly[..len] {
        batch.clip.push(p.clip);
        batch.attrs.push(p.attrs);
    }
    for k in 1..len as u32 - 1 {
        out.push(ViewTriangle {
            door: tri.door,
            detail: tri.detail,
            v: [base_v, base_v + k, base_v + k + 1],
            a: [base_a, base_a + k, base_a + k + 1],
            source: tri.source,
            back: tri.back,
        });
    }
}

/// Clips every triangle of `batch.triangles` against the view volume. Triangles inside pass
/// unchanged; cut ones become fans over new vertices appended to `batch.clip` and
/// `batch.attrs`. The result replaces `batch.triangles`: the inside ones in input order, then
/// the fans of the cut ones in input order (deterministic for any thread count).
pub fn clip_triangles_in_batch<const N: usize>(
    batch: &mut ClipBatch<N>,
    scratch: &mut Vec<ViewTriangle>,
) -> ClipCounts {
    clip_triangles(batch, scratch, false)
}

/// Clips every triangle of `batch.triangles` like [`clip_triangles_in_batch`], but keeps the
/// input order exactly (a cut triangle's fan takes its place): the list-priority pipelines
/// paint in submission order, so the clip stage must not reorder them.
pub fn clip_triangles_in_order<const N: usize>(
    batch: &mut ClipBatch<N>,
    scratch: &mut Vec<ViewTriangle>,
) -> ClipCounts {
    clip_triangles(batch, scratch, true)
}

fn clip_triangles<const N: usize>(
    batch: &mut ClipBatch<N>,
    scratch: &mut Vec<ViewTriangle>,
    keep_order: bool,
) -> ClipCounts {
    let mut counts = ClipCounts::default();
    // Outcodes once per vertex, then per triangle their OR (cut by) and AND (outside of).
    let mut vertex_codes = Vec::with_capacity(batch.clip.len());
    par::extend_mapped(batch.clip.len(), &mut vertex_codes, &batch.clip, |p| {
        outcode(*p)
    });
    let triangle_codes = |t: &ViewTriangle| {
        let c = t.v.map(|i| vertex_codes[i as usize]);
        (c[0] | c[1] | c[2], c[0] & c[1] & c[2])
    };
    scratch.clear();
    let mut rest = Vec::new();
    if !keep_order {
        // The triangles cut by or outside the volume (usually few) are picked out in
        // parallel; when there are none, the batch stands as it is.
        par::extend_filtered(batch.triangles.len(), &mut rest, &batch.triangles, |t| {
            triangle_codes(t).0 != 0
        });
        if rest.is_empty() {
            counts.inside = batch.triangles.len() as u64;
            counts.emitted = counts.inside;
            return counts;
        }
        // Else the wholly inside ones pass through in parallel and in order.
        par::extend_filtered(batch.triangles.len(), scratch, &batch.triangles, |t| {
            triangle_codes(t).0 == 0
        });
        counts.inside = scratch.len() as u64;
    }
    // Then (or, keeping order, among them) the cut ones, appending the vertices clipping makes.
    // Taken out while clipping appends to the batch; the allocation returns as scratch.
    let triangles = std::mem::take(&mut batch.triangles);
    for tri in if keep_order { &triangles } else { &rest } {
        let (any, all) = triangle_codes(tri);
        if any == 0 {
            if keep_order {
                counts.inside += 1;
                scratch.push(*tri);
            }
            continue;
        }
        if all != 0 {
            counts.rejected += 1;
            continue;
        }
        counts.clipped += 1;
        cut_triangle(batch, tri, any, scratch);
    }
    counts.emitted = scratch.len() as u64;
    batch.triangles = std::mem::replace(scratch, triangles);
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(points: [Vec4; 3]) -> ClipBatch<1> {
        ClipBatch {
            clip: points.to_vec(),
            attrs: vec![[0.0], [1.0], [2.0]],
            triangles: vec![ViewTriangle {
                door: 0,
                detail: crate::scene::DetailRank::NONE,
                v: [0, 1, 2],
                a: [0, 1, 2],
                source: 0,
                back: false,
            }],
        }
    }

    #[test]
    fn ordered_clip_keeps_submission_order() {
        // Triangle 0 is cut by x <= w, triangle 1 is inside: the cut one's fan stays first.
        let mut b = ClipBatch::<1> {
            clip: vec![
                Vec4::new(0.0, 0.0, 0.5, 1.0),
                Vec4::new(2.0, 0.0, 0.5, 1.0),
                Vec4::new(0.0, 0.5, 0.5, 1.0),
                Vec4::new(0.5, 0.5, 0.5, 1.0),
            ],
            attrs: vec![[0.0], [1.0], [2.0], [3.0]],
            triangles: vec![
                ViewTriangle {
                    door: 0,
                    detail: crate::scene::DetailRank::NONE,
                    v: [0, 1, 2],
                    a: [0, 1, 2],
                    source: 7,
                    back: false,
                },
                ViewTriangle {
                    door: 0,
                    detail: crate::scene::DetailRank::NONE,
                    v: [0, 3, 2],
                    a: [0, 3, 2],
                    source: 8,
                    back: false,
                },
            ],
        };
        let counts = clip_triangles_in_order(&mut b, &mut Vec::new());
        assert_eq!((counts.inside, counts.clipped), (1, 1));
        let sources: Vec<u32> = b.triangles.iter().map(|t| t.source).collect();
        assert_eq!(sources.last(), Some(&8));
        assert!(sources[..sources.len() - 1].iter().all(|&s| s == 7));
    }

    #[test]
    fn inside_triangle_passes_unchanged() {
        let mut b = batch([
            Vec4::new(0.0, 0.0, 0.5, 1.0),
            Vec4::new(0.5, 0.0, 0.5, 1.0),
            Vec4::new(0.0, 0.5, 0.5, 1.0),
        ]);
        let counts = clip_triangles_in_batch(&mut b, &mut Vec::new());
        assert_eq!(counts.inside, 1);
        assert_eq!(b.triangles.len(), 1);
        assert_eq!(b.clip.len(), 3);
    }

    #[test]
    fn triangle_behind_the_eye_is_cut_at_the_near_plane() {
        // One vertex behind the eye (w < 0): the near plane z <= w cuts it off.
        let mut b = batch([
            Vec4::new(0.0, 0.0, 0.1, 1.0),
            Vec4::new(0.5, 0.0, 0.1, 1.0),
            Vec4::new(0.0, 0.0, 0.1, -1.0),
        ]);
        let counts = clip_triangles_in_batch(&mut b, &mut Vec::new());
        assert_eq!(counts.clipped, 1);
        for t in &b.triangles {
            for &v in &t.v {
                let p = b.clip[v as usize];
                assert!(p.w > 0.0, "{p}");
                assert!(plane_distances(p).iter().all(|d| *d >= -1e-6), "{p}");
            }
        }
        // The attribute is continuous: new vertices lie between the old values.
        for a in &b.attrs {
            assert!((0.0..=2.0).contains(&a[0]));
        }
    }

    #[test]
    fn outside_one_plane_is_rejected() {
        let mut b = batch([
            Vec4::new(2.0, 0.0, 0.5, 1.0),
            Vec4::new(3.0, 0.0, 0.5, 1.0),
            Vec4::new(2.0, 0.5, 0.5, 1.0),
        ]);
        let counts = clip_triangles_in_batch(&mut b, &mut Vec::new());
        assert_eq!(counts.rejected, 1);
        assert!(b.triangles.is_empty());
    }
}
