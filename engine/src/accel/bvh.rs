//! [`SceneBvh`]: a CWBVH (obvhs, PLOC build with reinsertion) over every triangle of the
//! [`WorldBatch`], with the triangles copied in the BVH's leaf order so a leaf reads contiguous
//! memory. Rebuilt only when the batch's generation changed (a camera move does not touch it).
//!
//! CWBVH over BVH2 by measurement: on the 1M-triangle sphere it traces primary rays about 1.6x
//! faster (see `examples/ray_bench.rs`).

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;
use glam::{UVec2, Vec3};
use obvhs::BvhBuildParams;
use obvhs::cwbvh::CwBvh;
use obvhs::cwbvh::builder::build_cwbvh_from_tris;
use obvhs::triangle::Triangle;

use super::node::intersect_node;
use super::ray::Ray;
use super::watertight::{RayPrecomputed, TriangleHit, intersect_triangle_axes, with_axes};
use crate::batch::WorldBatch;
use crate::report::RenderCounts;

/// The nearest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f32,
    /// Triangle index in the [`WorldBatch`].
    pub triangle: u32,
    /// Barycentric weights of the triangle's three vertices.
    pub barycentric: [f32; 3],
}

/// The scene's BVH (DESIGN 3: a per-pipeline cache), with the triangles in leaf order.
#[derive(Resource, Default)]
pub struct SceneBvh {
    bvh: Option<CwBvh>,
    /// Vertices of each leaf slot's triangle.
    positions: Vec<[Vec3; 3]>,
    /// Batch triangle of each leaf slot.
    triangle: Vec<u32>,
    /// The [`WorldBatch::generation`] it was built from (0: never built).
    pub generation: u64,
    /// Seconds the last build took.
    pub build_seconds: f64,
}

impl SceneBvh {
    /// Builds the BVH over `batch`'s triangles.
    #[must_use]
    pub fn build(batch: &WorldBatch) -> Self {
        let start = Instant::now();
        let tris: Vec<Triangle> = batch
            .triangles
            .iter()
            .map(|t| {
                let [v0, v1, v2] = t.map(|i| batch.positions[i as usize].into());
                Triangle { v0, v1, v2 }
            })
            .collect();
        let (bvh, positions, triangle) = if tris.is_empty() {
            (None, Vec::new(), Vec::new())
        } else {
            let params = BvhBuildParams {
                max_prims_per_leaf: 2,
                ..BvhBuildParams::medium_build()
            };
            let bvh = build_cwbvh_from_tris(&tris, params, &mut Duration::default());
            let triangle: Vec<u32> = bvh.primitive_indices.clone();
            let positions = triangle
                .iter()
                .map(|&i| {
                    let t = &tris[i as usize];
                    [t.v0.into(), t.v1.into(), t.v2.into()]
                })
                .collect();
            (Some(bvh), positions, triangle)
        };
        Self {
            bvh,
            positions,
            triangle,
            generation: batch.generation,
            build_seconds: start.elapsed().as_secs_f64(),
        }
    }

    /// Number of triangles.
    #[must_use]
    pub fn len(&self) -> usize {
        self.triangle.len()
    }

    /// Whether there are no triangles.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.triangle.is_empty()
    }

    /// Number of BVH nodes.
    #[must_use]
    pub fn nodes(&self) -> usize {
        self.bvh.as_ref().map_or(0, |b| b.nodes.len())
    }

    /// The nearest hit in `(t_min, t_max)`, ignoring batch triangle `skip` (the triangle a
    /// secondary ray leaves: a plane cannot be re-entered).
    #[must_use]
    pub fn closest_hit(&self, ray: &Ray, skip: Option<u32>) -> Option<Hit> {
        let bvh = self.bvh.as_ref()?;
        let pre = RayPrecomputed::new(ray);
        with_axes!(pre.k, closest_hit_axes, self, bvh, &pre, ray, skip)
    }

    /// Visits every hit in `(t_min, t_max)` (in BVH order, not by distance) until `visit`
    /// returns `false`; `skip` as in [`Self::closest_hit`]. Returns `false` if stopped early.
    pub fn for_each_hit(
        &self,
        ray: &Ray,
        skip: Option<u32>,
        mut visit: impl FnMut(Hit) -> bool,
    ) -> bool {
        let Some(bvh) = self.bvh.as_ref() else {
            return true;
        };
        let pre = RayPrecomputed::new(ray);
        with_axes!(pre.k, each_hit_axes, self, bvh, &pre, ray, skip, &mut visit)
    }

    /// Whether anything blocks `ray` in `(t_min, t_max)` (any hit ends the search).
    #[must_use]
    pub fn occluded(&self, ray: &Ray, skip: Option<u32>) -> bool {
        !self.for_each_hit(ray, skip, |_| false)
    }

    /// Whether the segment from `a` to `b` is free of geometry (both ends excluded by a
    /// relative margin, so points on surfaces can see each other).
    #[must_use]
    pub fn visible(&self, a: Vec3, b: Vec3) -> bool {
        let d = b - a;
        let length = d.length();
        match Ray::new(a, d, 0.0, length * (1.0 - 1e-4)) {
            Ok(mut ray) => {
                ray.t_min = length * 1e-4;
                !self.occluded(&ray, None)
            }
            Err(_) => true,
        }
    }
}

/// [`SceneBvh::closest_hit`] for one axis permutation of the watertight test.
#[inline(always)]
fn closest_hit_axes<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    bvh: &CwBvh,
    pre: &RayPrecomputed,
    ray: &Ray,
    skip: Option<u32>,
) -> Option<Hit> {
    let mut traverse_ray = ray.to_obvhs();
    let mut best: Option<(u32, TriangleHit)> = None;
    let mut state = bvh.new_traversal(traverse_ray.direction);
    let mut node;
    obvhs::traverse!(
        bvh,
        node,
        state,
        intersect_node(node, &traverse_ray, state.oct_inv4),
        {
            let slot = state.primitive_id as usize;
            if skip != Some(scene.triangle[slot])
                && let Some(h) = intersect_triangle_axes::<KX, KY, KZ>(
                    pre,
                    scene.positions[slot],
                    traverse_ray.tmax,
                )
            {
                traverse_ray.tmax = h.t;
                best = Some((slot as u32, h));
            }
        }
    );
    best.map(|(slot, h)| Hit {
        t: h.t,
        triangle: scene.triangle[slot as usize],
        barycentric: h.barycentric,
    })
}

/// [`SceneBvh::for_each_hit`] for one axis permutation of the watertight test.
#[inline(always)]
fn each_hit_axes<const KX: usize, const KY: usize, const KZ: usize>(
    scene: &SceneBvh,
    bvh: &CwBvh,
    pre: &RayPrecomputed,
    ray: &Ray,
    skip: Option<u32>,
    visit: &mut impl FnMut(Hit) -> bool,
) -> bool {
    let traverse_ray = ray.to_obvhs();
    let mut state = bvh.new_traversal(traverse_ray.direction);
    let mut node;
    let mut finished = true;
    'walk: {
        obvhs::traverse!(
            bvh,
            node,
            state,
            intersect_node(node, &traverse_ray, state.oct_inv4),
            {
                let slot = state.primitive_id as usize;
                if skip != Some(scene.triangle[slot])
                    && let Some(h) = intersect_triangle_axes::<KX, KY, KZ>(
                        pre,
                        scene.positions[slot],
                        traverse_ray.tmax,
                    )
                    && !visit(Hit {
                        t: h.t,
                        triangle: scene.triangle[slot],
                        barycentric: h.barycentric,
                    })
                {
                    finished = false;
                    break 'walk;
                }
            }
        );
    }
    finished
}

/// First pass of `raytrace` (modeling transform): (re)builds the [`SceneBvh`] when the world
/// batch changed, and reports `bvh_rebuilt` (0 or 1), its size and build time.
pub fn build_scene_bvh(
    batch: Res<WorldBatch>,
    mut bvh: ResMut<SceneBvh>,
    mut counts: ResMut<RenderCounts>,
) {
    let stale = bvh.generation == 0 || bvh.generation != batch.generation;
    counts.set("bvh_rebuilt", stale as u64);
    if stale {
        *bvh = SceneBvh::build(&batch);
    }
    counts.set("bvh_triangles", bvh.len() as u64);
    counts.set("bvh_nodes", bvh.nodes() as u64);
    counts.set("bvh_build_microseconds", (bvh.build_seconds * 1e6) as u64);
}
