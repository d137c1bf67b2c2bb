//! Discontinuity meshing of D0 lines where surfaces touch (Heckbert 1992, Lischinski et al.
//! 1992): the radiosity of a floor jumps where a box stands on it, so no element may straddle
//! that line.
//!
//! For every pair of input polygons whose bounds meet, the segment where one touches or passes
//! through the other's plane, clipped to the other, is a *contact segment* of the receiving
//! polygon (a box's bottom edges on the floor, a wall's edge on another wall's face, a box's side
//! where it pierces the floor; a coplanar polygon's edges across the receiver's interior too).
//! The receiver is cut along the whole line through each segment (convex pieces stay convex),
//! and each piece records the contact segments along its edges: the display never averages the
//! vertex radiosities across them (`vertex_radiosity`). Pieces with more than four corners are
//! cut into quads and triangles by diagonals (no new points), which is also how a piece absorbs
//! the T-vertices another polygon's cut leaves on its edges ([`decompose`]).

use glam::Vec3;

/// A convex piece of an input polygon (counter-clockwise about its normal) and the contact
/// segments lying along its edges.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    /// Corners, counter-clockwise; may hold points on a straight edge (T-vertices to absorb).
    pub corners: Vec<Vec3>,
    /// D0 segments along its boundary, each `[start, end]`.
    pub contacts: Vec<[Vec3; 2]>,
}

/// One input polygon for [`split_at_contacts`].
#[derive(Clone, Copy, Debug)]
pub struct Outline<'a> {
    /// Corners, counter-clockwise about `normal`, convex.
    pub corners: &'a [Vec3],
    /// Unit normal.
    pub normal: Vec3,
    /// Both sides receive (a double-sided surface, meshed once per side after the cuts).
    pub double_sided: bool,
}

/// Bounds of a point set, grown by `pad`.
fn bounds(points: &[Vec3], pad: f32) -> (Vec3, Vec3) {
    let (lo, hi) = points
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    (lo - Vec3::splat(pad), hi + Vec3::splat(pad))
}

/// The segment where polygon `q` meets the plane of `p` (through `p[0]`, normal `n`): its
/// points on the plane and its edges' crossings; `None` when it only touches at a point or
/// stays on one side. A coplanar `q` gives `None` (its edges are handled apart).
fn plane_section(q: &[Vec3], origin: Vec3, n: Vec3, tol: f32) -> Option<[Vec3; 2]> {
    let d: Vec<f32> = q
        .iter()
        .map(|x| {
            let s = n.dot(*x - origin);
            if s.abs() <= tol { 0.0 } else { s }
        })
        .collect();
    let above = d.iter().any(|s| *s > 0.0);
    let below = d.iter().any(|s| *s < 0.0);
    if !above && !below {
        return None;
    }
    let mut points = Vec::new();
    for i in 0..q.len() {
        let j = (i + 1) % q.len();
        if d[i] == 0.0 {
            points.push(q[i]);
        }
        if d[i] * d[j] < 0.0 {
            let t = d[i] / (d[i] - d[j]);
            points.push(q[i] + (q[j] - q[i]) * t);
        }
    }
    // A convex polygon meets a plane in a segment: its two farthest points.
    let mut best = None;
    let mut longest = tol;
    for a in 0..points.len() {
        for b in a + 1..points.len() {
            let l = points[a].distance(points[b]);
            if l > longest {
                longest = l;
                best = Some([points[a], points[b]]);
            }
        }
    }
    best
}

/// Clips segment `s` to the convex polygon `p` (normal `n`); `None` when less than `tol` of it
/// is inside.
fn clip_segment(s: [Vec3; 2], p: &[Vec3], n: Vec3, tol: f32) -> Option<[Vec3; 2]> {
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    let d = s[1] - s[0];
    for i in 0..p.len() {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        // Inward normal of edge a -> b in the plane.
        let m = n.cross(b - a).normalize_or_zero();
        let f0 = m.dot(s[0] - a) + tol;
        let fd = m.dot(d);
        if fd.abs() < 1e-30 {
            if f0 < 0.0 {
                return None;
            }
            continue;
        }
        let t = -f0 / fd;
        if fd > 0.0 {
            t0 = t0.max(t);
        } else {
            t1 = t1.min(t);
        }
    }
    (t1 > t0 && (t1 - t0) * d.length() > tol).then(|| [s[0] + d * t0, s[0] + d * t1])
}

/// Whether segment `s` lies along one of `p`'s edges (then it cuts nothing).
fn along_boundary(s: [Vec3; 2], p: &[Vec3], tol: f32) -> bool {
    (0..p.len()).any(|i| {
        let (a, b) = (p[i], p[(i + 1) % p.len()]);
        distance_to_line(s[0], a, b) <= tol && distance_to_line(s[1], a, b) <= tol
    })
}

fn distance_to_line(x: Vec3, a: Vec3, b: Vec3) -> f32 {
    let u = (b - a).normalize_or_zero();
    let r = x - a;
    (r - u * r.dot(u)).length()
}

/// The contact segments of every polygon: where another polygon touches it, passes through it,
/// or (coplanar) has an edge across its interior, and the outline of a parallel polygon lying
/// in front of it closer than `gap` and than a quarter of its own diameter (a lamp just below
/// a ceiling: what it hides has an edge as sharp as the gap, narrower than an element). `tol` is the distance below which points are
/// on a plane or line (metres).
#[must_use]
pub fn contact_segments(polygons: &[Outline<'_>], tol: f32, gap: f32) -> Vec<Vec<[Vec3; 2]>> {
    let pad = tol.max(gap);
    let boxes: Vec<(Vec3, Vec3)> = polygons.iter().map(|p| bounds(p.corners, pad)).collect();
    // Sweep over x: only polygons whose bounds overlap can touch.
    let mut order: Vec<usize> = (0..polygons.len()).collect();
    order.sort_by(|&a, &b| boxes[a].0.x.total_cmp(&boxes[b].0.x).then(a.cmp(&b)));
    let mut out = vec![Vec::new(); polygons.len()];
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if boxes[j].0.x > boxes[i].1.x {
                break;
            }
            let (a, b) = (boxes[i], boxes[j]);
            if a.0.y > b.1.y || b.0.y > a.1.y || a.0.z > b.1.z || b.0.z > a.1.z {
                continue;
            }
            for (p, q) in [(i, j), (j, i)] {
                contacts_of(&polygons[p], &polygons[q], tol, gap, &mut out[p]);
            }
        }
    }
    out
}

/// Adds to `out` the contact segments polygon `q` makes on `p`: where it meets `p`'s plane,
/// or its edges if it lies in that plane or parallel in front of `p` within `gap`.
fn contacts_of(p: &Outline<'_>, q: &Outline<'_>, tol: f32, gap: f32, out: &mut Vec<[Vec3; 2]>) {
    let (pc, n) = (p.corners, p.normal);
    let height: Vec<f32> = q.corners.iter().map(|x| n.dot(*x - pc[0])).collect();
    let coplanar = height.iter().all(|h| h.abs() <= tol);
    // Parallel and just in front: the edge of what it hides on p is as sharp as the gap, if
    // the gap is small against q too (else its penumbra spans its whole footprint: the far
    // side of a sphere).
    let (lo, hi) = bounds(q.corners, 0.0);
    let near = gap.min(HOVER * lo.distance(hi));
    // In front of a receiving side: p's front, or either side of a double-sided p.
    let side = if p.double_sided && height[0] < 0.0 {
        -1.0
    } else {
        1.0
    };
    let hovering = q.normal.dot(n).abs() > PARALLEL
        && height.iter().all(|h| side * h > tol && side * h <= near);
    let candidates: Vec<[Vec3; 2]> = if coplanar || hovering {
        (0..q.corners.len())
            .map(|i| [q.corners[i], q.corners[(i + 1) % q.corners.len()]])
            .collect()
    } else {
        plane_section(q.corners, pc[0], n, tol)
            .into_iter()
            .collect()
    };
    for s in candidates {
        // Onto p's plane (a section is on it within tol, a hovering edge is moved there).
        let s = s.map(|x| x - n * n.dot(x - pc[0]));
        let Some(s) = clip_segment(s, pc, n, tol) else {
            continue;
        };
        if along_boundary(s, pc, tol) {
            continue;
        }
        let duplicate = out.iter().any(|o| {
            (o[0].distance(s[0]) <= tol && o[1].distance(s[1]) <= tol)
                || (o[0].distance(s[1]) <= tol && o[1].distance(s[0]) <= tol)
        });
        if !duplicate {
            out.push(s);
        }
    }
}

/// Splits convex `piece` by the line through `a` along `u` (in the plane of normal `n`); a
/// line that leaves all corners within `tol` on one side cuts nothing.
fn cut(piece: &[Vec3], a: Vec3, u: Vec3, n: Vec3, tol: f32) -> Option<[Vec<Vec3>; 2]> {
    let m = n.cross(u).normalize_or_zero();
    let side: Vec<f32> = piece
        .iter()
        .map(|x| {
            let s = m.dot(*x - a);
            if s.abs() <= tol { 0.0 } else { s }
        })
        .collect();
    if !(side.iter().any(|s| *s > 0.0) && side.iter().any(|s| *s < 0.0)) {
        return None;
    }
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for i in 0..piece.len() {
        let j = (i + 1) % piece.len();
        let (x, s) = (piece[i], side[i]);
        if s >= 0.0 {
            left.push(x);
        }
        if s <= 0.0 {
            right.push(x);
        }
        if s * side[j] < 0.0 {
            let t = s / (s - side[j]);
            let y = x + (piece[j] - x) * t;
            left.push(y);
            right.push(y);
        }
    }
    Some([left, right])
}

/// Cuts polygon `corners` (convex, normal `n`) along the lines of `contacts`, and records on
/// each piece the contact segments lying along its edges.
#[must_use]
pub fn cut_along(corners: &[Vec3], n: Vec3, contacts: &[[Vec3; 2]], tol: f32) -> Vec<Piece> {
    let mut pieces = vec![corners.to_vec()];
    for s in contacts {
        let u = (s[1] - s[0]).normalize_or_zero();
        let mut next = Vec::with_capacity(pieces.len() + 1);
        for piece in pieces {
            match cut(&piece, s[0], u, n, tol) {
                Some([l, r]) => {
                    next.push(l);
                    next.push(r);
                }
                None => next.push(piece),
            }
        }
        pieces = next;
    }
    pieces
        .into_iter()
        .map(|corners| {
            let contacts = edge_contacts(&corners, contacts, tol);
            Piece { corners, contacts }
        })
        .collect()
}

/// The parts of `contacts` that lie along an edge of `corners` (each clipped to its edge).
#[must_use]
pub fn edge_contacts(corners: &[Vec3], contacts: &[[Vec3; 2]], tol: f32) -> Vec<[Vec3; 2]> {
    let mut out = Vec::new();
    for i in 0..corners.len() {
        let (a, b) = (corners[i], corners[(i + 1) % corners.len()]);
        let len = a.distance(b);
        if len <= tol {
            continue;
        }
        let u = (b - a) / len;
        for s in contacts {
            if distance_to_line(s[0], a, b) > tol || distance_to_line(s[1], a, b) > tol {
                continue;
            }
            let (t0, t1) = (u.dot(s[0] - a), u.dot(s[1] - a));
            let (lo, hi) = (t0.min(t1).max(0.0), t0.max(t1).min(len));
            if hi - lo > tol {
                out.push([a + u * lo, a + u * hi]);
            }
        }
    }
    out
}

/// Sine of the turn at `b` (from `a -> b` to `b -> c`) about `n`: positive for a convex corner.
fn turn(a: Vec3, b: Vec3, c: Vec3, n: Vec3) -> f32 {
    let (u, v) = ((b - a).normalize_or_zero(), (c - b).normalize_or_zero());
    u.cross(v).dot(n)
}

/// Twice the area of polygon `p` about `n`.
fn area2(p: &[Vec3], n: Vec3) -> f32 {
    (1..p.len().saturating_sub(1))
        .map(|i| (p[i] - p[0]).cross(p[i + 1] - p[0]).dot(n))
        .sum()
}

/// Smallest corner sine of polygon `p` about `n` (its worst angle; <= 0 when not convex).
fn worst_corner(p: &[Vec3], n: Vec3) -> f32 {
    let k = p.len();
    (0..k)
        .map(|i| turn(p[(i + k - 1) % k], p[i], p[(i + 1) % k], n))
        .fold(f32::INFINITY, f32::min)
}

/// Two polygons face the same way when their normals' dot product is above this.
const SAME_FACING: f32 = 1.0 - 1e-5;

/// Two planes are parallel when their normals' dot product is above this in magnitude (about
/// 0.8 degrees).
const PARALLEL: f32 = 1.0 - 1e-4;

/// A parallel polygon in front of another cuts it only within this fraction of its own
/// diameter.
const HOVER: f32 = 0.25;

/// Below this sine a corner is straight (a point on an edge): about 0.06 degrees.
const STRAIGHT: f32 = 1e-3;

/// Corners `i..i + m` of `p` (cyclic).
fn parts_of(p: &[Vec3], i: usize, m: usize) -> Vec<Vec3> {
    (0..m).map(|d| p[(i + d) % p.len()]).collect()
}

/// The corners sorted by x, then y, then z, as a comparable key.
fn corner_order(p: &[Vec3]) -> Vec<[u32; 3]> {
    // Order-preserving bits of an f32 (negative values flipped).
    let key = |x: f32| {
        let b = x.to_bits();
        if b >> 31 == 1 { !b } else { b | 1 << 31 }
    };
    let mut k: Vec<[u32; 3]> = p.iter().map(|c| [key(c.x), key(c.y), key(c.z)]).collect();
    k.sort_unstable();
    k
}

/// Cuts a convex polygon (counter-clockwise about `n`, possibly with points on its straight
/// edges) into strictly convex quads and triangles whose corners are its points (diagonals
/// only, no new points), best-shaped first: the quad whose worst corner is best, else the
/// triangle ear whose worst corner is best.
#[must_use]
pub fn decompose(polygon: &[Vec3], n: Vec3, min_area2: f32) -> Vec<Vec<Vec3>> {
    let mut out = Vec::new();
    let mut rest = polygon.to_vec();
    loop {
        let k = rest.len();
        if k < 3 || area2(&rest, n) <= min_area2 {
            return out;
        }
        if k <= 4 && worst_corner(&rest, n) > STRAIGHT {
            out.push(rest);
            return out;
        }
        let remainder_ok = |r: &[Vec3]| r.len() < 3 || area2(r, n) > min_area2;
        // The best quad (i, i+1, i+2, i+3), the rest keeping i and i+3; the best ear
        // (i, i+1, i+2), the rest dropping i+1.
        let best_of = |m: usize| {
            let mut best: Option<(f32, usize, usize)> = None;
            for i in 0..k {
                let part: Vec<Vec3> = (0..m).map(|d| rest[(i + d) % k]).collect();
                let r: Vec<Vec3> = (m - 1..=k).map(|d| rest[(i + d) % k]).collect();
                let w = worst_corner(&part, n);
                // Ties go to the part whose corners come first in x, y, z order, so the cut
                // does not depend on where the outline starts or which way it runs (the two
                // sides of a double-sided surface).
                let better = |b: &(f32, usize, usize)| {
                    w > b.0 + 1e-6
                        || (w >= b.0 - 1e-6
                            && corner_order(&part) < corner_order(&parts_of(&rest, b.1, b.2)))
                };
                if w > STRAIGHT && remainder_ok(&r) && best.as_ref().is_none_or(better) {
                    best = Some((w, i, m));
                }
            }
            best
        };
        let quad = if k >= 5 { best_of(4) } else { None };
        let ear = best_of(3);
        // A quad wins unless an ear is far better shaped (fewer, squarer elements).
        let best = match (quad, ear) {
            (Some(q), Some(e)) if e.0 > 2.0 * q.0 => Some(e),
            (Some(q), _) => Some(q),
            (None, e) => e,
        };
        let Some((_, i, m)) = best else {
            // Nothing strictly convex to cut off: a sliver below the tolerance.
            return out;
        };
        out.push((0..m).map(|d| rest[(i + d) % k]).collect());
        rest = (m - 1..=k).map(|d| rest[(i + d) % k]).collect();
    }
}

/// Inserts into each edge of `corners` (a polygon facing `normal`) the points of `sorted`
/// (corner and its polygon's normal, sorted by x) of polygons facing the same way that lie
/// strictly inside the edge (within `tol` of it, ordered along it): T-vertices another
/// polygon's cut left there. Points of surfaces meeting at a crease are left out: both sides
/// of a crease are straight through the point (no crack) and the display never interpolates
/// across it, so they would only cost elements.
#[must_use]
pub fn with_points_on_edges(
    corners: &[Vec3],
    normal: Vec3,
    sorted: &[(Vec3, Vec3)],
    tol: f32,
) -> Vec<Vec3> {
    let mut out = Vec::with_capacity(corners.len());
    for i in 0..corners.len() {
        let (a, b) = (corners[i], corners[(i + 1) % corners.len()]);
        out.push(a);
        let len = a.distance(b);
        if len <= 2.0 * tol {
            continue;
        }
        let u = (b - a) / len;
        let (x0, x1) = (a.x.min(b.x) - tol, a.x.max(b.x) + tol);
        let first = sorted.partition_point(|p| p.0.x < x0);
        let mut inside: Vec<(f32, Vec3)> = sorted[first..]
            .iter()
            .take_while(|p| p.0.x <= x1)
            .filter(|p| p.1.dot(normal) > SAME_FACING)
            .filter_map(|&(x, _)| {
                let t = u.dot(x - a);
                (t > tol && t < len - tol && (x - a - u * t).length() <= tol).then_some((t, x))
            })
            .collect();
        inside.sort_by(|x, y| x.0.total_cmp(&y.0));
        inside.dedup_by(|x, y| (x.0 - y.0).abs() <= tol);
        out.extend(inside.into_iter().map(|(_, x)| x));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(lo: f32, hi: f32) -> Vec<Vec3> {
        vec![
            Vec3::new(lo, 0.0, hi),
            Vec3::new(hi, 0.0, hi),
            Vec3::new(hi, 0.0, lo),
            Vec3::new(lo, 0.0, lo),
        ]
    }

    #[test]
    fn a_wall_standing_on_a_floor_is_a_contact_segment_of_the_floor_only() {
        let floor = square(-1.0, 1.0);
        // A wall x = 0.2, z in [-0.5, 0.5], y in [0, 1], facing +x.
        let wall = vec![
            Vec3::new(0.2, 0.0, 0.5),
            Vec3::new(0.2, 0.0, -0.5),
            Vec3::new(0.2, 1.0, -0.5),
            Vec3::new(0.2, 1.0, 0.5),
        ];
        let outlines = [
            Outline {
                corners: &floor,
                normal: Vec3::Y,
                double_sided: false,
            },
            Outline {
                corners: &wall,
                normal: Vec3::X,
                double_sided: false,
            },
        ];
        let c = contact_segments(&outlines, 1e-5, 0.0);
        assert_eq!(c[0].len(), 1);
        assert!(
            c[1].is_empty(),
            "the floor meets the wall along its boundary"
        );
        let s = c[0][0];
        assert!((s[0].x - 0.2).abs() < 1e-6 && (s[1].x - 0.2).abs() < 1e-6);
        assert!((s[0].z - s[1].z).abs() > 0.999);
        // The floor cut along x = 0.2: two pieces, their areas summing to 4, the contact on
        // both pieces' shared edge.
        let pieces = cut_along(&floor, Vec3::Y, &c[0], 1e-5);
        assert_eq!(pieces.len(), 2);
        let total: f32 = pieces
            .iter()
            .map(|p| 0.5 * area2(&p.corners, Vec3::Y))
            .sum();
        assert!((total - 4.0).abs() < 1e-5);
        assert!(pieces.iter().all(|p| p.contacts.len() == 1));
    }

    #[test]
    fn decomposition_keeps_the_area_and_uses_no_new_points() {
        // A pentagon and a square with two points on one edge.
        let pentagon = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, -1.0),
            Vec3::new(1.0, 0.0, -1.8),
            Vec3::new(0.0, 0.0, -1.0),
        ];
        let mut t = square(0.0, 1.0);
        t.insert(1, Vec3::new(0.3, 0.0, 1.0));
        t.insert(2, Vec3::new(0.6, 0.0, 1.0));
        for p in [pentagon, t] {
            let parts = decompose(&p, Vec3::Y, 1e-12);
            let whole = 0.5 * area2(&p, Vec3::Y);
            let sum: f32 = parts.iter().map(|q| 0.5 * area2(q, Vec3::Y)).sum();
            assert!((whole - sum).abs() < 1e-5 * whole, "{whole} vs {sum}");
            for q in &parts {
                assert!(q.len() == 3 || q.len() == 4);
                assert!(worst_corner(q, Vec3::Y) > STRAIGHT);
                assert!(q.iter().all(|x| p.contains(x)));
            }
        }
    }
}
