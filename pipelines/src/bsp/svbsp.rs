//! Object-space shadows of `bsp-phong` (Chin and Feiner 1989): per light, the scene tree's
//! polygons inserted front to back as the light sees them into a shadow-volume BSP tree
//! ([`foley_engine::shadow::svbsp`]), which splits them into lit and shadowed fragments. View
//! independent, like the scene tree: rebuilt only when a light or the geometry changes.

use std::time::Instant;

use bevy_ecs::prelude::*;
use foley_engine::batch::WorldBatch;
use foley_engine::lighting::{LightKind, LightSource, SceneLights};
use foley_engine::report::RenderCounts;
use foley_engine::shadow::SvbspShadows;
use foley_engine::shadow::maps::scene_bounds;
use foley_engine::shadow::svbsp::{MAX_SVBSP_POLYGONS, Occluder, light_fragments};
use glam::Vec3;
use rayon::prelude::*;

use super::{BspTree, NO_NODE};

/// The tree's polygons front to back from `light` (Fuchs, Kedem and Naylor's traversal with
/// the light for the eye: at each node the light's half-space first, then the node's own
/// polygons, then the other half-space). No polygon listed later hides one listed earlier.
#[must_use]
pub fn order_from_light(tree: &BspTree, light: &LightSource) -> Vec<u32> {
    let mut out = Vec::with_capacity(tree.polygons.len());
    if tree.nodes.is_empty() {
        return out;
    }
    enum Step {
        Visit(u32),
        List(u32),
    }
    let mut stack = vec![Step::Visit(0)];
    while let Some(step) = stack.pop() {
        match step {
            Step::Visit(i) => {
                let node = &tree.nodes[i as usize];
                // A directional light is at infinity against its direction of travel.
                let side = match light.kind {
                    LightKind::Directional => -node.plane.normal.dot(light.frame.z_axis),
                    LightKind::Point | LightKind::Warn => node.plane.distance(light.position),
                };
                let (near, far) = if side >= 0.0 {
                    (node.front, node.back)
                } else {
                    (node.back, node.front)
                };
                if far != NO_NODE {
                    stack.push(Step::Visit(far));
                }
                stack.push(Step::List(i));
                if near != NO_NODE {
                    stack.push(Step::Visit(near));
                }
            }
            Step::List(i) => out.extend(tree.nodes[i as usize].polygons.clone()),
        }
    }
    out
}

/// What triangle `t` lets through as an occluder of `light`: `k_t O_t` (per channel, zero
/// when opaque, as the ray tracer's shadow rays), `None` for an area sample's own emitter.
fn lets_through(world: &WorldBatch, light: &LightSource, t: u32) -> Option<Vec3> {
    let object = &world.objects[world.triangle_object[t as usize] as usize];
    if light.emitter == Some(object.entity) {
        return None;
    }
    let m = &world.source_materials[object.material as usize];
    Some(if m.kt > 0.0 {
        (m.kt * m.ot).min(Vec3::ONE)
    } else {
        Vec3::ZERO
    })
}

/// Lighting (shadows, `--set shadows=svbsp`): the shadow-volume BSP tree of every light that
/// asks for shadows, rebuilding only those whose light changed, or all when the scene tree
/// changed (bevy's change detection); a camera move reuses them. Above
/// [`MAX_SVBSP_POLYGONS`] no tree is built and the maps take every light (with a warning).
/// Reports `svbsp_built`, `svbsp_reused`, the fragments (shadowed and lit), the trees' nodes,
/// `svbsp_build_microseconds` of this run and `svbsp_fallbacks`.
pub fn build_svbsp(
    tree: Res<BspTree>,
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    mut svbsp: ResMut<SvbspShadows>,
    mut counts: ResMut<RenderCounts>,
) {
    let started = Instant::now();
    let all: Vec<&LightSource> = lights.iter().collect();
    let over = tree.polygons.len() > MAX_SVBSP_POLYGONS;
    let wants = |light: &LightSource| light.shadows && !over;
    let geometry_changed = tree.is_changed() || world.is_changed();
    let stale: Vec<bool> = all
        .iter()
        .enumerate()
        .map(|(k, light)| {
            geometry_changed
                || match svbsp.lights.get(k) {
                    Some(Some(f)) => f.light.as_ref() != Some(*light),
                    Some(None) => wants(light),
                    None => true,
                }
        })
        .collect();
    let mut built = 0u64;
    if stale.iter().any(|s| *s) {
        // Every polygon's corners, in the tree's corner order.
        let corners: Vec<Vec3> = tree
            .corners
            .iter()
            .map(|&c| tree.positions[c as usize])
            .collect();
        let (lo, hi) = scene_bounds(&world);
        let extent = f64::from((hi - lo).max_element().max(0.0));
        let triangles = world.triangles.len();
        let s = &mut *svbsp;
        s.lights.resize(all.len(), None);
        s.lights.truncate(all.len());
        s.over_budget = over.then_some(tree.polygons.len());
        let (tree, world) = (&*tree, &*world);
        s.lights
            .par_iter_mut()
            .zip(&all)
            .zip(&stale)
            .filter(|(_, stale)| **stale)
            .for_each(|((out, light), _)| {
                *out = wants(light).then(|| {
                    let order = order_from_light(tree, light);
                    let polygons = order.iter().map(|&p| {
                        let p = &tree.polygons[p as usize];
                        Occluder {
                            corners: &corners[p.corners.start as usize..p.corners.end as usize],
                            source: p.source,
                            lets_through: lets_through(world, light, p.source),
                        }
                    });
                    light_fragments(light, polygons, triangles, extent)
                });
            });
        built = all
            .iter()
            .zip(&stale)
            .filter(|(l, s)| **s && wants(l))
            .count() as u64;
    }
    let present: Vec<_> = svbsp.lights.iter().flatten().collect();
    counts.set("svbsp_built", built);
    counts.set("svbsp_reused", (present.len() as u64).saturating_sub(built));
    counts.set(
        "svbsp_fragments_shadowed",
        present.iter().map(|f| f.fragments.len() as u64).sum(),
    );
    counts.set("svbsp_fragments_lit", present.iter().map(|f| f.lit).sum());
    counts.set("svbsp_nodes", present.iter().map(|f| f.nodes).sum());
    counts.set(
        "svbsp_build_microseconds",
        if built > 0 {
            started.elapsed().as_micros() as u64
        } else {
            0
        },
    );
    counts.set("svbsp_fallbacks", u64::from(svbsp.over_budget.is_some()));
}
