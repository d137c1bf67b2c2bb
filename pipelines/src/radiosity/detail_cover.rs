//! Detail polygons in radiosity (FvDFH 16.3.1 with 16.13): a detail is not a patch of its
//! own (it would double the base's area and energy); its reflectance and emission replace the
//! base's on the elements it covers. An element partly covered takes the area-weighted mix,
//! the covered area found by clipping the detail triangle against the element.

use foley_engine::batch::WorldBatch;
use glam::{Vec2, Vec3};

use super::meshing::{NO_CORNER, PatchMesh};

/// A detail triangle covers an element when its corners are within this fraction of the
/// scene's extent of the element's plane and the normals are parallel to within
/// [`PARALLEL_COS`].
pub const RELATIVE_PLANE_TOLERANCE: f32 = 1e-4;
/// Cosine between a detail's and an element's normals above which they are parallel.
pub const PARALLEL_COS: f32 = 0.999;

/// A detail triangle in world space, with what it brings.
struct Detail {
    group: u32,
    priority: u32,
    corners: [Vec3; 3],
    normal: Vec3,
    rho: Vec3,
    emission: Vec3,
}

/// Per element, `rho` and `L_e` with the detail polygons that cover it: `base + sum f_d
/// (detail - under)` over the details in increasing priority, `f_d` the covered fraction and
/// `under` what the detail lies on (the base, or the detail of one priority less holding its
/// centroid). `base_rho` is each element's own rho (its material's, with its texture's mean
/// over it). Exact for details inside their bases that do not overlap their siblings.
#[must_use]
pub fn element_materials(
    world: &WorldBatch,
    mesh: &PatchMesh,
    base_rho: &[Vec3],
) -> (Vec<Vec3>, Vec<Vec3>) {
    let material_of = |o: u32| &world.source_materials[world.objects[o as usize].material as usize];
    let base: Vec<(Vec3, Vec3)> = (0..mesh.element_count())
        .map(|e| {
            let m = material_of(mesh.patch_object(mesh.element_patch[e] as usize));
            (base_rho[e], m.emission)
        })
        .collect();
    let (mut rho, mut emission): (Vec<Vec3>, Vec<Vec3>) = base.iter().copied().unzip();
    if !world.has_details() {
        return (rho, emission);
    }
    let mut details: Vec<Detail> = Vec::new();
    for (o, object) in world.objects.iter().enumerate() {
        if object.detail.priority == 0 {
            continue;
        }
        let m = material_of(o as u32);
        for t in object.triangles.clone() {
            let corners = world.triangles[t as usize].map(|i| world.positions[i as usize]);
            let Some(normal) = (corners[1] - corners[0])
                .cross(corners[2] - corners[0])
                .try_normalize()
            else {
                continue;
            };
            details.push(Detail {
                group: object.detail.group,
                priority: object.detail.priority,
                corners,
                normal,
                rho: m.reflectance(),
                emission: m.emission,
            });
        }
    }
    details.sort_by_key(|d| d.priority);
    let tol = RELATIVE_PLANE_TOLERANCE * scene_extent(mesh);
    // What each detail lies on: the detail of one priority less holding its centroid, else
    // the base (None).
    let under: Vec<Option<usize>> = details
        .iter()
        .map(|d| {
            let c = (d.corners[0] + d.corners[1] + d.corners[2]) / 3.0;
            details.iter().position(|u| {
                u.group == d.group
                    && u.priority + 1 == d.priority
                    && inside_triangle(&u.corners, u.normal, c)
            })
        })
        .collect();
    for e in 0..mesh.element_count() {
        let object = mesh.patch_object(mesh.element_patch[e] as usize);
        let group = world.objects[object as usize].detail;
        if !group.is_ranked() {
            continue;
        }
        let n = mesh.element_normal(e);
        let corners: Vec<Vec3> = mesh.element_corners[e]
            .iter()
            .filter(|&&c| c != NO_CORNER)
            .map(|&c| mesh.positions[c as usize])
            .collect();
        let area = mesh.element_area[e];
        for (d, detail) in details.iter().enumerate() {
            if detail.group != group.group
                || detail.normal.dot(n).abs() < PARALLEL_COS
                || detail
                    .corners
                    .iter()
                    .any(|q| (*q - corners[0]).dot(n).abs() > tol)
            {
                continue;
            }
            let f = (clipped_area(&detail.corners, &corners, n) / area).clamp(0.0, 1.0);
            if f == 0.0 {
                continue;
            }
            let (under_rho, under_e) =
                under[d].map_or(base[e], |u| (details[u].rho, details[u].emission));
            rho[e] += f * (detail.rho - under_rho);
            emission[e] += f * (detail.emission - under_e);
        }
        rho[e] = rho[e].max(Vec3::ZERO);
        emission[e] = emission[e].max(Vec3::ZERO);
    }
    (rho, emission)
}

fn scene_extent(mesh: &PatchMesh) -> f32 {
    let (lo, hi) = mesh
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    if lo.x <= hi.x {
        (hi - lo).max_element()
    } else {
        0.0
    }
}

/// Whether `p` (in the triangle's plane) lies inside triangle `t` with unit normal `n`.
fn inside_triangle(t: &[Vec3; 3], n: Vec3, p: Vec3) -> bool {
    (0..3).all(|i| (t[(i + 1) % 3] - t[i]).cross(p - t[i]).dot(n) >= 0.0)
}

/// The area of the detail triangle `subject` inside the convex polygon `clip`, both in the
/// plane with unit normal `n` (Sutherland-Hodgman in the plane's 2-D frame).
#[must_use]
pub fn clipped_area(subject: &[Vec3; 3], clip: &[Vec3], n: Vec3) -> f32 {
    let (u, v) = n.any_orthonormal_pair();
    let origin = clip[0];
    let flat = |p: &Vec3| Vec2::new((*p - origin).dot(u), (*p - origin).dot(v));
    let mut poly: Vec<Vec2> = subject.iter().map(flat).collect();
    let mut window: Vec<Vec2> = clip.iter().map(flat).collect();
    if signed_area(&window) < 0.0 {
        window.reverse();
    }
    if signed_area(&poly) < 0.0 {
        poly.reverse();
    }
    for i in 0..window.len() {
        let (a, b) = (window[i], window[(i + 1) % window.len()]);
        let inside = |p: Vec2| (b - a).perp_dot(p - a);
        let mut out = Vec::with_capacity(poly.len() + 1);
        for j in 0..poly.len() {
            let (p, q) = (poly[j], poly[(j + 1) % poly.len()]);
            let (sp, sq) = (inside(p), inside(q));
            if sp >= 0.0 {
                out.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                out.push(p + (q - p) * (sp / (sp - sq)));
            }
        }
        poly = out;
        if poly.len() < 3 {
            return 0.0;
        }
    }
    signed_area(&poly).max(0.0)
}

fn signed_area(p: &[Vec2]) -> f32 {
    0.5 * (0..p.len())
        .map(|i| p[i].perp_dot(p[(i + 1) % p.len()]))
        .sum::<f32>()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipped_area_of_a_triangle_half_over_a_square() {
        let square = [
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        // The right triangle (0,0) (2,0) (0,2) holds the whole unit square (its hypotenuse
        // x + y = 2 touches the square's corner (1,1) only): area 1.
        let tri = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
        ];
        let a = clipped_area(&tri, &square, Vec3::Z);
        assert!((a - 1.0).abs() < 1e-6, "{a}");
        let shifted = tri.map(|p| p + Vec3::new(0.5, 0.0, 0.0));
        let a = clipped_area(&shifted, &square, Vec3::Z);
        // Inside the square x in [0.5, 1], y in [0, min(1, 2.5 - x)] = 1: area 0.5.
        assert!((a - 0.5).abs() < 1e-6, "{a}");
        let far = tri.map(|p| p + Vec3::new(5.0, 0.0, 0.0));
        assert_eq!(clipped_area(&far, &square, Vec3::Z), 0.0);
    }
}
