//! Shadow volumes (Crow 1977; FvDFH 16.4.3): per light, the region an occluder keeps the light
//! from, bounded by polygons the rasterizer counts per pixel.
//!
//! A closed mesh (every edge shared by exactly two consistently wound triangles once equal
//! positions are welded) casts one volume bounded by its silhouette as the light sees it: the
//! edges between a triangle facing the light and one facing away, extruded away from the light
//! to infinity (homogeneous w = 0). Any other mesh (an open one such as the Cornell room, or a
//! closed one with the light inside its bounds) casts one volume per triangle, turned to face
//! the light. Every volume is capped: near by its light-facing triangles, far by their
//! extrusion to infinity (a point at infinity for a directional light, so no far cap), because
//! the counting is z-fail (see [`crate::raster::tiles::CounterFaces`]).
//!
//! The faces are built once per light and kept while neither that light nor the geometry
//! changed (world space, view independent); each view projects them ([`ShadowVolumes::project`])
//! and the tile pass counts them against its z-buffer, one counter per light per sample.

use std::collections::HashMap;

use bevy_ecs::prelude::*;
use glam::{Vec3, Vec4};
use rayon::prelude::*;

use crate::batch::WorldBatch;
use crate::lighting::{LightKind, LightSource, SceneLights};
use crate::raster::clip::{ViewTriangle, clip_triangle_positions, outcode};
use crate::raster::tiles::CounterFaces;
use crate::raster::{DepthFromClip, ScreenVertex};
use crate::report::RenderCounts;
use crate::scene::View;

/// Lights beyond this many (in [`SceneLights::iter`] order) take shadow maps: a sample's
/// counters are summarised in one 64-bit mask.
pub const MAX_VOLUME_LIGHTS: usize = 64;
/// A light whose volume would have more faces than this takes a shadow map instead (with a
/// warning): z-fail caps every volume with the light-facing triangles, so a million-triangle
/// mesh costs about a million cap faces per light.
pub const MAX_VOLUME_FACES: usize = 1 << 22;
/// The volume is pushed back by this fraction of the view distance when a face is compared
/// with the z-buffer, so a surface coinciding with its own cap or with a side face rooted on
/// it counts as outside (f32 rounding of the two depth planes), and an occluder resting on a
/// floor leaks no more than this under it.
pub const DEPTH_TOLERANCE: f32 = 1e-5;
/// The far plane bit of [`outcode`]: volume faces are not clipped there (their depth stays
/// monotonic past it and z-fail counts faces behind every visible surface).
const FAR_PLANE: u8 = 1 << 4;

/// The edges of one object: for each of its triangles' three edges (a b, b c, c a) the
/// triangle across it, once equal positions are welded.
#[derive(Clone, Debug, Default, PartialEq)]
struct ObjectEdges {
    /// Every edge has exactly one opposite, consistently wound neighbour.
    closed: bool,
    /// Per triangle of the object (in order), the batch triangle across each edge.
    across: Vec<[u32; 3]>,
}

const NONE: u32 = u32::MAX;

/// The welded adjacency of an object's triangles `range` over `positions`.
fn object_edges(world: &WorldBatch, object: usize) -> ObjectEdges {
    let o = &world.objects[object];
    let tris = &world.triangles[o.triangles.start as usize..o.triangles.end as usize];
    // Weld: the first vertex with these exact coordinates stands for all of them.
    let mut weld: HashMap<[u32; 3], u32> = HashMap::new();
    let id = |v: u32, weld: &mut HashMap<[u32; 3], u32>| {
        let p = world.positions[v as usize];
        *weld
            .entry([p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .or_insert(v)
    };
    let welded: Vec<[u32; 3]> = tris.iter().map(|t| t.map(|v| id(v, &mut weld))).collect();
    let mut directed: HashMap<(u32, u32), u32> = HashMap::with_capacity(3 * tris.len());
    let mut closed = true;
    for (k, t) in welded.iter().enumerate() {
        for e in 0..3 {
            let (a, b) = (t[e], t[(e + 1) % 3]);
            closed &= a != b;
            closed &= directed
                .insert((a, b), o.triangles.start + k as u32)
                .is_none();
        }
    }
    let across: Vec<[u32; 3]> = welded
        .iter()
        .map(|t| {
            std::array::from_fn(|e| {
                let (a, b) = (t[e], t[(e + 1) % 3]);
                directed.get(&(b, a)).copied().unwrap_or(NONE)
            })
        })
        .collect();
    closed &= across.iter().flatten().all(|&n| n != NONE);
    ObjectEdges { closed, across }
}

/// The faces of one light's shadow volumes, world space (relative to the world origin).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LightVolume {
    /// The light it was built for.
    pub light: Option<LightSource>,
    /// Homogeneous corners: w = 1 on the occluders, w = 0 extruded to infinity.
    pub vertices: Vec<Vec4>,
    /// Triangles over `vertices`, wound counter-clockwise seen from outside the volume.
    pub faces: Vec<[u32; 3]>,
}

/// Builds `light`'s volumes over `world` with the welded `edges` of its objects; `None` when
/// the light casts no shadow or would need more than [`MAX_VOLUME_FACES`] faces (`Err` with
/// the count then).
fn light_volume(
    light: &LightSource,
    world: &WorldBatch,
    edges: &[ObjectEdges],
) -> Result<LightVolume, usize> {
    let mut volume = LightVolume {
        light: Some(*light),
        ..LightVolume::default()
    };
    let directional = light.kind == LightKind::Directional;
    let travel = light.frame.z_axis;
    // Towards the light from p (unnormalised), and p extruded away from it to infinity.
    let to_light = |p: Vec3| {
        if directional {
            -travel
        } else {
            light.position - p
        }
    };
    let v = &mut volume.vertices;
    let n = world.positions.len() as u32;
    v.extend(world.positions.iter().map(|p| p.extend(1.0)));
    if directional {
        v.push(travel.extend(0.0));
    } else {
        v.extend(
            world
                .positions
                .iter()
                .map(|p| (*p - light.position).extend(0.0)),
        );
    }
    let far = |i: u32| if directional { n } else { n + i };
    // A triangle's own volume lies behind its plane (seen from the light): when no corner of
    // the scene's bounds does, it holds no receiver and is not built (a floor under
    // everything, the walls of a room).
    let (lo, hi) = super::maps::scene_bounds(world);
    let tolerance = 1e-6 * (hi - lo).max_element();
    let corners: [Vec3; 8] = std::array::from_fn(|k| {
        Vec3::new(
            if k & 1 == 0 { lo.x } else { hi.x },
            if k & 2 == 0 { lo.y } else { hi.y },
            if k & 4 == 0 { lo.z } else { hi.z },
        )
    });
    let shadows_something = |p0: Vec3, normal: Vec3| {
        let unit = normal.normalize_or_zero();
        corners.iter().any(|c| unit.dot(*c - p0) < -tolerance)
    };
    let faces = &mut volume.faces;
    // One side of the volume through edge (a, b) of a light-facing triangle wound a b c.
    let side = |faces: &mut Vec<[u32; 3]>, a: u32, b: u32| {
        faces.push([b, a, far(a)]);
        if !directional {
            faces.push([b, far(a), far(b)]);
        }
    };
    for (k, object) in world.objects.iter().enumerate() {
        // An area-light sample's own emitter does not shadow it (as the ray tracer skips it).
        if light.emitter == Some(object.entity) {
            continue;
        }
        let (lo, hi) = object.bounds;
        let inside_bounds =
            !directional && light.position.cmpge(lo).all() && light.position.cmple(hi).all();
        let silhouette = edges[k].closed && !inside_bounds;
        let range = object.triangles.start..object.triangles.end;
        for t in range.clone() {
            let mut tri = world.triangles[t as usize];
            let [p0, p1, p2] = tri.map(|i| world.positions[i as usize]);
            // A one-sided light (an area sample) lights nothing behind its plane.
            if light.one_sided
                && [p0, p1, p2]
                    .iter()
                    .all(|p| (*p - light.position).dot(travel) <= 0.0)
            {
                continue;
            }
            let facing = world.face_normal(t).dot(to_light((p0 + p1 + p2) / 3.0));
            if silhouette {
                if facing <= 0.0 {
                    continue;
                }
                let across = &edges[k].across[(t - range.start) as usize];
                for e in 0..3 {
                    let m = across[e];
                    let [q0, q1, q2] =
                        world.triangles[m as usize].map(|i| world.positions[i as usize]);
                    let lit = world.face_normal(m).dot(to_light((q0 + q1 + q2) / 3.0)) > 0.0;
                    if !lit {
                        side(faces, tri[e], tri[(e + 1) % 3]);
                    }
                }
            } else {
                if facing == 0.0 || facing.is_nan() {
                    continue;
                }
                if facing < 0.0 {
                    tri.swap(1, 2);
                }
                if !shadows_something(p0, world.face_normal(t) * facing.signum()) {
                    continue;
                }
                for e in 0..3 {
                    side(faces, tri[e], tri[(e + 1) % 3]);
                }
            }
            // Caps: the triangle itself (outward towards the light), its extrusion reversed.
            faces.push(tri);
            if !directional {
                faces.push([far(tri[0]), far(tri[2]), far(tri[1])]);
            }
            if faces.len() > MAX_VOLUME_FACES {
                return Err(faces.len());
            }
        }
    }
    Ok(volume)
}

/// Every light's shadow volumes, by the light's index in [`SceneLights::iter`] (`None` for a
/// light without shadows, beyond [`MAX_VOLUME_LIGHTS`], or over [`MAX_VOLUME_FACES`]: those
/// take shadow maps).
#[derive(Resource, Clone, Debug, Default)]
pub struct ShadowVolumes {
    /// Per light.
    pub volumes: Vec<Option<LightVolume>>,
    /// Welded adjacency per object of the world batch they were built from.
    edges: Vec<ObjectEdges>,
    /// Lights that needed more faces than [`MAX_VOLUME_FACES`] (index, faces).
    pub over_budget: Vec<(usize, usize)>,
}

impl ShadowVolumes {
    /// Bit k set when light k's S_i comes from its volume's counters.
    #[must_use]
    pub fn covered(&self) -> u64 {
        self.volumes
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_some())
            .fold(0, |m, (k, _)| m | (1 << k))
    }

    /// Whether light `k` has a volume.
    #[must_use]
    pub fn covers(&self, k: usize) -> bool {
        matches!(self.volumes.get(k), Some(Some(_)))
    }

    /// The volumes' faces seen from `view`: to clip space, clipped against the sides and the
    /// near plane of the view volume (not the far plane: z-fail counts what lies beyond it),
    /// divided by w and mapped to the viewport, each tagged with its light's index.
    #[must_use]
    pub fn project(&self, view: &View) -> ScreenVolumes {
        let mut out = ScreenVolumes::default();
        let m = view.clip_from_world;
        let (w, h) = (view.width as f32, view.height as f32);
        let to_screen = |c: Vec4| {
            let inv_w = 1.0 / c.w;
            ScreenVertex {
                x: (c.x * inv_w + 1.0) * 0.5 * w,
                y: (1.0 - c.y * inv_w) * 0.5 * h,
                z: c.z * inv_w,
                inv_w,
                view_depth: 0.0,
            }
        };
        for (k, volume) in self.volumes.iter().enumerate() {
            let Some(volume) = volume else { continue };
            let clip: Vec<Vec4> = volume
                .vertices
                .par_iter()
                .with_min_len(4096)
                .map(|p| m * *p)
                .collect();
            let codes: Vec<u8> = clip.iter().map(|c| outcode(*c) & !FAR_PLANE).collect();
            let base = out.vertices.len() as u32;
            out.vertices.extend(clip.iter().map(|c| {
                if c.w > 0.0 {
                    to_screen(*c)
                } else {
                    // Not referenced by any emitted face (outside the near plane).
                    ScreenVertex::default()
                }
            }));
            out.base.resize(k + 1, 0);
            for f in &volume.faces {
                if view.orthographic && f.iter().all(|&i| volume.vertices[i as usize].w == 0.0) {
                    // A far cap at infinity covers no pixel of a parallel view, but every view
                    // ray ends at the point at infinity ahead: if the cap holds it, each ray
                    // leaves the volume there, behind every surface.
                    let d = f.map(|i| volume.vertices[i as usize].truncate());
                    if direction_in_cone(view.forward, d) {
                        out.base[k] += 1;
                    }
                    continue;
                }
                let c = f.map(|i| codes[i as usize]);
                if c[0] & c[1] & c[2] != 0 {
                    continue;
                }
                if c[0] | c[1] | c[2] == 0 {
                    out.faces.push(ViewTriangle {
                        v: f.map(|i| base + i),
                        a: [0; 3],
                        source: k as u32,
                        back: false,
                        door: 0,
                        detail: crate::scene::DetailRank::NONE,
                    });
                    continue;
                }
                let corners = f.map(|i| clip[i as usize]);
                let (poly, len) = clip_triangle_positions(corners, c[0] | c[1] | c[2]);
                if len < 3 || poly[..len].iter().any(|p| p.w.is_nan() || p.w <= 0.0) {
                    continue;
                }
                let first = out.vertices.len() as u32;
                out.vertices
                    .extend(poly[..len].iter().map(|p| to_screen(*p)));
                for j in 1..len as u32 - 1 {
                    out.faces.push(ViewTriangle {
                        v: [first, first + j, first + j + 1],
                        a: [0; 3],
                        source: k as u32,
                        back: false,
                        door: 0,
                        detail: crate::scene::DetailRank::NONE,
                    });
                }
            }
            out.lights = out.lights.max(k + 1);
        }
        // z as a function of the view distance d: perspective z = b / d - a, orthographic
        // z = (far - d) r; the tolerance is DEPTH_TOLERANCE d |dz/dd|.
        let clip_from_view = view.view_from_clip.inverse();
        out.tolerance = match view.depth_from_clip {
            DepthFromClip::Perspective => {
                [DEPTH_TOLERANCE * clip_from_view.z_axis.z, DEPTH_TOLERANCE]
            }
            DepthFromClip::Orthographic { .. } => {
                [DEPTH_TOLERANCE * clip_from_view.w_axis.z, -DEPTH_TOLERANCE]
            }
        };
        out
    }
}

/// Whether direction `f` lies in the cone spanned by `d` (`f = a d0 + b d1 + c d2`, all of
/// a, b, c >= 0, ties on one side only so that neighbouring cones do not both hold it).
fn direction_in_cone(f: Vec3, d: [Vec3; 3]) -> bool {
    let whole = d[0].dot(d[1].cross(d[2]));
    if whole == 0.0 {
        return false;
    }
    let part = [
        f.dot(d[1].cross(d[2])),
        d[0].dot(f.cross(d[2])),
        d[0].dot(d[1].cross(f)),
    ];
    // Each part has the whole's sign where f is inside: strictly, or zero on the first edges.
    part.iter().enumerate().all(|(k, &p)| {
        let p = p * whole.signum();
        p > 0.0 || (p == 0.0 && k < 2)
    }) && f.dot(d[0] + d[1] + d[2]) > 0.0
}

/// The volumes' faces of one view, in screen space.
#[derive(Clone, Debug, Default)]
pub struct ScreenVolumes {
    /// Screen vertices.
    pub vertices: Vec<ScreenVertex>,
    /// Faces; `source` is the light's index.
    pub faces: Vec<ViewTriangle>,
    /// One more than the greatest light index with a volume.
    pub lights: usize,
    /// Per light, where its counters start ([`CounterFaces::base`]).
    pub base: Vec<i16>,
    /// The depth tolerance `k0 + k1 z` (see [`DEPTH_TOLERANCE`]).
    pub tolerance: [f32; 2],
}

impl ScreenVolumes {
    /// What the tile pass counts.
    #[must_use]
    pub fn counter_faces(&self) -> CounterFaces<'_> {
        CounterFaces {
            vertices: &self.vertices,
            faces: &self.faces,
            lights: self.lights,
            base: &self.base,
            tolerance: self.tolerance,
        }
    }
}

/// Lighting (shadows): builds the shadow volumes of every light that asks for shadows (up to
/// [`MAX_VOLUME_LIGHTS`]), rebuilding only those whose light changed since the last frame, or
/// all when the geometry (the world batch, by bevy's change detection) changed. A light over
/// [`MAX_VOLUME_FACES`] gets none and is left to `build_shadow_maps`.
pub fn build_shadow_volumes(
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    mut volumes: ResMut<ShadowVolumes>,
    mut counts: ResMut<RenderCounts>,
) {
    let geometry_changed = world.is_changed() || volumes.edges.is_empty();
    let v = &mut *volumes;
    if geometry_changed {
        v.edges = (0..world.objects.len())
            .into_par_iter()
            .map(|o| object_edges(&world, o))
            .collect();
    }
    let all: Vec<&LightSource> = lights.iter().collect();
    let wanted = |k: usize, l: &LightSource| l.shadows && k < MAX_VOLUME_LIGHTS;
    let stale: Vec<bool> = all
        .iter()
        .enumerate()
        .map(|(k, light)| {
            geometry_changed
                || match v.volumes.get(k) {
                    Some(Some(vol)) => vol.light.as_ref() != Some(*light),
                    Some(None) => wanted(k, light),
                    None => true,
                }
        })
        .collect();
    v.volumes.resize(all.len(), None);
    v.volumes.truncate(all.len());
    let edges = &v.edges;
    let built: Vec<(usize, Result<Option<LightVolume>, usize>)> = all
        .par_iter()
        .enumerate()
        .filter(|(k, _)| stale[*k])
        .map(|(k, light)| {
            let r = if wanted(k, light) {
                light_volume(light, &world, edges).map(Some)
            } else {
                Ok(None)
            };
            (k, r)
        })
        .collect();
    v.over_budget
        .retain(|(k, _)| !stale.get(*k).copied().unwrap_or(true));
    let mut rebuilt = 0u64;
    for (k, r) in built {
        rebuilt += 1;
        match r {
            Ok(vol) => v.volumes[k] = vol,
            Err(faces) => {
                v.volumes[k] = None;
                v.over_budget.push((k, faces));
            }
        }
    }
    let present = v.volumes.iter().flatten().count() as u64;
    let faces: usize = v.volumes.iter().flatten().map(|l| l.faces.len()).sum();
    counts.set("shadow_volumes_built", rebuilt.min(present));
    counts.set("shadow_volumes_reused", present.saturating_sub(rebuilt));
    counts.set("shadow_volume_faces", faces as u64);
    counts.set("shadow_volume_fallbacks", v.over_budget.len() as u64);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::BatchObject;

    /// A batch of one object from `positions` and `triangles`.
    fn batch(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> WorldBatch {
        let lo = positions.iter().fold(Vec3::INFINITY, |a, p| a.min(*p));
        let hi = positions.iter().fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
        WorldBatch {
            objects: vec![BatchObject {
                entity: Entity::PLACEHOLDER,
                material: 0,
                vertices: 0..positions.len() as u32,
                triangles: 0..triangles.len() as u32,
                bounds: (lo, hi),
                detail: crate::scene::DetailRank::NONE,
            }],
            triangle_object: vec![0; triangles.len()],
            positions,
            triangles,
            ..WorldBatch::default()
        }
    }

    fn cube() -> WorldBatch {
        let m = crate::io::primitives::cuboid(Vec3::splat(0.5));
        let tris = m.indices.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        batch(m.positions, tris)
    }

    #[test]
    fn a_cuboid_is_closed_once_welded_and_a_quad_is_open() {
        let c = cube();
        assert!(object_edges(&c, 0).closed);
        let quad = batch(
            vec![Vec3::ZERO, Vec3::X, Vec3::new(1.0, 0.0, -1.0), Vec3::NEG_Z],
            vec![[0, 1, 2], [0, 2, 3]],
        );
        let e = object_edges(&quad, 0);
        assert!(!e.closed);
        assert_eq!(e.across[0][2], 1, "the diagonal is shared");
    }

    /// The signed count of faces a ray from `origin` along `dir` crosses: +1 leaving, -1
    /// entering (outward normals), by brute force over the world-space faces.
    fn crossings(v: &LightVolume, origin: Vec3, dir: Vec3) -> i32 {
        let mut count = 0;
        for f in &v.faces {
            // Finite representatives: points at infinity pushed far out.
            let p = f.map(|i| {
                let q = v.vertices[i as usize];
                if q.w == 0.0 {
                    q.truncate() * 1e4
                } else {
                    q.truncate()
                }
            });
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            let denom = n.dot(dir);
            if denom == 0.0 {
                continue;
            }
            let t = n.dot(p[0] - origin) / denom;
            if t <= 0.0 {
                continue;
            }
            let x = origin + t * dir;
            let inside = (0..3).all(|k| (p[(k + 1) % 3] - p[k]).cross(x - p[k]).dot(n) >= 0.0);
            if inside {
                count += if denom > 0.0 { 1 } else { -1 };
            }
        }
        count
    }

    #[test]
    fn the_cube_s_volume_is_closed_and_holds_what_is_behind_it() {
        let world = cube();
        let edges = vec![object_edges(&world, 0)];
        let down = LightSource {
            kind: LightKind::Directional,
            position: Vec3::ZERO,
            // Columns x, y, z: z the direction of travel (down, a little slanted).
            frame: glam::Mat3::from_cols(Vec3::X, Vec3::Z, Vec3::new(0.1, -1.0, 0.05).normalize()),
            intensity: Vec3::ONE,
            attenuation: crate::scene::Attenuation::InverseSquare,
            p: 0.0,
            cos_cone: None,
            smooth: None,
            flaps: crate::scene::Flaps::default(),
            one_sided: false,
            shadows: true,
            emitter: None,
        };
        let point = LightSource {
            kind: LightKind::Point,
            position: Vec3::new(0.3, 4.0, 0.2),
            ..down
        };
        for light in [point, down] {
            let v = light_volume(&light, &world, &edges).expect("within budget");
            // Silhouette only: 4 side edges (a point light above sees the top face only).
            assert!(v.faces.len() <= 4 * 2 + 2 * 2, "{}", v.faces.len());
            // Below the cube: inside (one more exit than entries along any ray).
            let below = Vec3::new(0.0, -2.0, 0.0);
            assert_eq!(
                crossings(&v, below, Vec3::new(0.1, -1.0, 0.2).normalize()),
                1
            );
            assert_eq!(
                crossings(&v, below, Vec3::new(0.3, 1.0, 0.1).normalize()),
                1
            );
            // Beside it: outside.
            let beside = Vec3::new(3.0, -2.0, 0.0);
            assert_eq!(
                crossings(&v, beside, Vec3::new(-1.0, 0.1, 0.05).normalize()),
                0
            );
        }
    }
}
