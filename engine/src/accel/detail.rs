//! Detail polygons in ray casting (FvDFH 16.3.1): at a hit on a polygon of a detail group,
//! a detail of higher priority hit at the same `t` (within the tolerance) is taken instead, so
//! a door on a wall shows at every distance and angle however the two coplanar hits round.

use std::collections::HashMap;

use glam::Vec3;

use super::bvh::Hit;
use super::ray::Ray;
use super::watertight::{RayPrecomputed, intersect_triangle};
use crate::batch::WorldBatch;
use crate::scene::DetailRank;

/// Two coplanar hits are the same when their `t` differ by less than this fraction of `t`:
/// the watertight test's error is a few ulps of the coordinates, amplified by 1 / cos of the
/// incidence angle (57 at 89 degrees), far below it; distinct surfaces of one group are not
/// this close.
pub const RELATIVE_T_TOLERANCE: f32 = 1e-4;

/// One detail triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
struct DetailTriangle {
    priority: u32,
    triangle: u32,
    positions: [Vec3; 3],
}

/// The detail triangles of the batch by group, highest priority first, and every triangle's
/// rank (both empty when the scene has no detail polygons).
#[derive(Clone, Debug, Default)]
pub struct DetailHits {
    ranks: Vec<DetailRank>,
    groups: HashMap<u32, Vec<DetailTriangle>>,
}

impl DetailHits {
    /// Collects `batch`'s detail triangles.
    #[must_use]
    pub fn new(batch: &WorldBatch) -> Self {
        if !batch.has_details() {
            return Self::default();
        }
        let ranks: Vec<DetailRank> = (0..batch.triangles.len() as u32)
            .map(|t| batch.triangle_detail(t))
            .collect();
        let mut groups: HashMap<u32, Vec<DetailTriangle>> = HashMap::new();
        for (t, rank) in ranks.iter().enumerate() {
            if rank.priority > 0 {
                groups.entry(rank.group).or_default().push(DetailTriangle {
                    priority: rank.priority,
                    triangle: t as u32,
                    positions: batch.triangles[t].map(|i| batch.positions[i as usize]),
                });
            }
        }
        for list in groups.values_mut() {
            list.sort_by_key(|d| std::cmp::Reverse(d.priority));
        }
        Self { ranks, groups }
    }

    /// `hit`, or the detail of highest priority above its triangle's that `ray` hits at the
    /// same `t` (ignoring triangle `skip`, as the traversal did).
    #[must_use]
    pub fn prefer(&self, ray: &Ray, hit: Hit, skip: Option<u32>) -> Hit {
        let Some(&rank) = self.ranks.get(hit.triangle as usize) else {
            return hit;
        };
        let Some(list) = rank
            .is_ranked()
            .then(|| self.groups.get(&rank.group))
            .flatten()
        else {
            return hit;
        };
        let tol = RELATIVE_T_TOLERANCE * hit.t.abs();
        let pre = RayPrecomputed::new(ray);
        for d in list {
            if d.priority <= rank.priority {
                break;
            }
            if Some(d.triangle) == skip {
                continue;
            }
            if let Some(h) = intersect_triangle(&pre, d.positions, hit.t + tol)
                && (h.t - hit.t).abs() <= tol
            {
                return Hit {
                    t: h.t,
                    triangle: d.triangle,
                    barycentric: h.barycentric,
                };
            }
        }
        hit
    }

    /// Whether the scene has detail polygons.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }
}
