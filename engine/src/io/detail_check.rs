//! Checks glTF `extras.foley.detail_of` before anything is spawned: the named node exists
//! (once), the chain of details has no cycle, and every detail triangle lies on a base
//! triangle's plane (FvDFH 16.3.1: detail polygons are coplanar with their base).

use std::collections::HashMap;
use std::path::Path;

use glam::{Affine3A, Vec3};

use crate::error::SceneError;
use crate::scene::MeshData;

/// A detail triangle is coplanar with a base triangle when each of its corners is within this
/// fraction of the scene's bounding-box diagonal of the base's plane...
pub const RELATIVE_PLANE_TOLERANCE: f32 = 1e-4;
/// ... and their unit normals are parallel to within this (the sine of the angle).
pub const PARALLEL_TOLERANCE: f32 = 1e-3;

/// What the check reads of one planned node.
pub struct DetailNode<'a> {
    /// `nodes[3] "door"`, for messages.
    pub element: &'a str,
    /// glTF's name, which `detail_of` refers to.
    pub name: Option<&'a str>,
    /// `extras.foley.detail_of`.
    pub detail_of: Option<&'a str>,
    /// `world_from_local` of the node.
    pub world_from_local: Affine3A,
    /// Its meshes (in its local frame).
    pub meshes: Vec<&'a MeshData>,
}

fn invalid(source: &Path, node: &DetailNode<'_>, message: String) -> SceneError {
    SceneError::Invalid {
        path: source.to_owned(),
        element: format!("{} extras.foley.detail_of", node.element),
        message,
    }
}

/// World-space triangles of a node.
fn triangles(node: &DetailNode<'_>) -> Vec<[Vec3; 3]> {
    node.meshes
        .iter()
        .flat_map(|m| (0..m.triangle_count()).map(|t| m.triangle(t)))
        .map(|t| t.map(|p| node.world_from_local.transform_point3(p)))
        .collect()
}

/// The base node index of every node (`None` where it has no `detail_of`).
///
/// # Errors
/// A name no node has, or two nodes have; a node that is (through a chain) a detail of
/// itself; a detail node or base node without triangles; a detail triangle on no base
/// triangle's plane (each naming the detail node and the value).
pub fn resolve_detail_of(
    source: &Path,
    nodes: &[DetailNode<'_>],
) -> Result<Vec<Option<usize>>, SceneError> {
    if nodes.iter().all(|n| n.detail_of.is_none()) {
        return Ok(vec![None; nodes.len()]);
    }
    let mut by_name: HashMap<&str, Vec<usize>> = HashMap::new();
    for (i, n) in nodes.iter().enumerate() {
        if let Some(name) = n.name {
            by_name.entry(name).or_default().push(i);
        }
    }
    let mut base = vec![None; nodes.len()];
    for (i, n) in nodes.iter().enumerate() {
        let Some(target) = n.detail_of else {
            continue;
        };
        match by_name.get(target).map(Vec::as_slice) {
            None | Some([]) => {
                return Err(invalid(
                    source,
                    n,
                    format!("names node {target:?}, which the scene does not have"),
                ));
            }
            Some([b]) => base[i] = Some(*b),
            Some(many) => {
                return Err(invalid(
                    source,
                    n,
                    format!(
                        "names node {target:?}, which {} nodes are called: the base is ambiguous",
                        many.len()
                    ),
                ));
            }
        }
    }
    // Cycles: a walk down the bases longer than the node count repeats a node.
    for (i, n) in nodes.iter().enumerate() {
        let (mut at, mut steps) = (i, 0);
        while let Some(b) = base[at] {
            at = b;
            steps += 1;
            if at == i || steps > nodes.len() {
                return Err(invalid(
                    source,
                    n,
                    format!(
                        "{:?} makes a cycle: the node is, through its bases, a detail of itself",
                        n.detail_of.unwrap_or_default()
                    ),
                ));
            }
        }
    }
    // Coplanarity, with the tolerance relative to the scene's size.
    let world: Vec<Vec<[Vec3; 3]>> = nodes.iter().map(triangles).collect();
    let (lo, hi) = world
        .iter()
        .flatten()
        .flatten()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let diagonal = if lo.x <= hi.x {
        (hi - lo).length()
    } else {
        0.0
    };
    let tol = RELATIVE_PLANE_TOLERANCE * diagonal;
    for (i, n) in nodes.iter().enumerate() {
        let Some(b) = base[i] else {
            continue;
        };
        let target = n.detail_of.unwrap_or_default();
        if world[i].is_empty() {
            return Err(invalid(
                source,
                n,
                format!("the node has no triangles to be a detail of {target:?}"),
            ));
        }
        if world[b].is_empty() {
            return Err(invalid(
                source,
                n,
                format!("names node {target:?}, which has no triangles to carry details"),
            ));
        }
        let planes: Vec<(Vec3, Vec3)> = world[b]
            .iter()
            .filter_map(|[a, b, c]| {
                let normal = (*b - *a).cross(*c - *a).try_normalize()?;
                Some((normal, *a))
            })
            .collect();
        for (t, tri) in world[i].iter().enumerate() {
            let Some(normal) = (tri[1] - tri[0]).cross(tri[2] - tri[0]).try_normalize() else {
                continue; // degenerate: covers nothing
            };
            let on_a_plane = planes.iter().any(|(m, p)| {
                m.cross(normal).length() <= PARALLEL_TOLERANCE
                    && tri.iter().all(|q| (*q - *p).dot(*m).abs() <= tol)
            });
            if !on_a_plane {
                let distance = planes
                    .iter()
                    .map(|(m, p)| {
                        tri.iter()
                            .map(|q| (*q - *p).dot(*m).abs())
                            .fold(0.0, f32::max)
                    })
                    .fold(f32::INFINITY, f32::min);
                return Err(invalid(
                    source,
                    n,
                    format!(
                        "triangle {t} is not coplanar with any polygon of {target:?} (nearest \
                         plane {distance:.3e} m away or not parallel; tolerance {tol:.3e} m, \
                         {RELATIVE_PLANE_TOLERANCE} of the scene's diagonal)"
                    ),
                ));
            }
        }
    }
    Ok(base)
}
