//! The shadow maps of a scene (Williams 1978): one per light that asks for shadows, drawn in
//! the Lighting stage before anything is shaded, and kept while neither that light nor the
//! geometry changed (a camera move reuses them).

use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemChangeTick;
use glam::Vec3;
use rayon::prelude::*;

use super::depth_map::{DepthFace, FaceProjection, ShadowLanes};
use super::fitting::{Bounds, MapFaces, MapLayout, cube_face, fit_light};
use super::owners::NO_SOURCE;
use super::planes::coplanar_groups;
use super::shortcut_counts::ShortcutCounts;
use super::solid::SolidMeshes;
use super::{ShadowSettings, ShadowVolumes, SvbspShadows};
use crate::batch::WorldBatch;
use crate::lighting::{LightSource, SceneLights};
use crate::raster::LANES;
use crate::report::RenderCounts;
use crate::scene::Mesh;

/// The shadow map of one light.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadowMap {
    /// The light it was drawn for.
    pub light: LightSource,
    /// Its faces.
    pub faces: MapFaces,
}

impl ShadowMap {
    /// S_i at world point `p` with unit `normal` on the lit side and `n_dot_l = N.L > 0`.
    #[must_use]
    #[inline]
    pub fn visibility(&self, p: Vec3, normal: Vec3, n_dot_l: f32) -> f32 {
        match self.face_at(p) {
            Some(face) => face.visibility(p, normal, n_dot_l),
            None => 1.0,
        }
    }

    /// S_i per channel at world point `p` (as [`Self::visibility`], transparent occluders
    /// letting `k_t O_t` through where a face has their layer).
    #[must_use]
    #[inline]
    pub fn transmittance(&self, p: Vec3, normal: Vec3, n_dot_l: f32) -> Vec3 {
        match self.face_at(p) {
            Some(face) => face.transmittance(p, normal, n_dot_l),
            None => Vec3::ONE,
        }
    }

    /// The face that holds world point `p` (`None`: a hemicube's missing back face, where the
    /// light sends nothing).
    #[inline]
    fn face_at(&self, p: Vec3) -> Option<&DepthFace> {
        match &self.faces.layout {
            MapLayout::Single => self.faces.faces.first(),
            MapLayout::Cube { origin, frame } => self.faces.faces.get(cube_face(*origin, frame, p)),
        }
        .and_then(Option::as_ref)
    }

    /// Whether a face has transparent occluders' layer (its S_i is then per channel, and
    /// [`Self::visibility_lanes`], the opaque test, does not hold for it).
    #[must_use]
    pub fn transmits(&self) -> bool {
        self.faces
            .faces
            .iter()
            .flatten()
            .any(|f| f.transmittance.is_some())
    }

    /// [`Self::visibility`] at the lanes of `lanes` in `mask`, into `s` (the rest keep theirs).
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    #[allow(clippy::needless_range_loop)] // lane loops index several arrays alike
    pub fn visibility_lanes(
        &self,
        lanes: &ShadowLanes,
        mask: u32,
        s: &mut [f32; LANES],
        tally: &mut ShortcutCounts,
    ) {
        match &self.faces.layout {
            MapLayout::Single => match self.faces.faces.first() {
                Some(Some(face)) => face.visibility_lanes(lanes, mask, s, tally),
                _ => set_lanes(s, mask, 1.0),
            },
            MapLayout::Cube { origin, frame } => {
                // The face of each lane (as `cube_face`, one component at a time and by
                // selects, so that it vectorises), then each face over its lanes
                // (neighbouring pixels mostly share one).
                let t = frame.transpose();
                let (tx, ty, tz) = (t.x_axis, t.y_axis, t.z_axis);
                // The span's end lanes well inside one face's pyramid (by 1e-4 of the major
                // axis, far above rounding): the pyramid is convex, so the lanes between them,
                // on the segment between their points, are in it too.
                if mask != 0 {
                    // (Only here: an empty mask has no last lane.)
                    let first = mask.trailing_zeros() as usize;
                    let last = 31 - mask.leading_zeros() as usize;
                    let clear_face = |l: usize| {
                        let p = Vec3::new(lanes.point[0][l], lanes.point[1][l], lanes.point[2][l]);
                        clear_cube_face(t * (p - *origin))
                    };
                    if let (Some(fa), Some(fb)) = (clear_face(first), clear_face(last))
                        && fa == fb
                    {
                        match self.faces.faces.get(fa) {
                            Some(Some(face)) => face.visibility_lanes(lanes, mask, s, tally),
                            _ => {
                                set_lanes(s, mask, 1.0);
                                tally.span_lit += 1;
                            }
                        }
                        return;
                    }
                }
                let mut face_of = [0u8; LANES];
                for l in 0..LANES {
                    let (dx, dy, dz) = (
                        lanes.point[0][l] - origin.x,
                        lanes.point[1][l] - origin.y,
                        lanes.point[2][l] - origin.z,
                    );
                    let x = tx.x * dx + ty.x * dy + tz.x * dz;
                    let y = tx.y * dx + ty.y * dy + tz.y * dz;
                    let z = tx.z * dx + ty.z * dy + tz.z * dz;
                    let (ax, ay, az) = (x.abs(), y.abs(), z.abs());
                    let major_x = (ax >= ay) & (ax >= az);
                    let major_y = !major_x & (ay >= az);
                    let (axis, value) = if major_x {
                        (0, x)
                    } else if major_y {
                        (1, y)
                    } else {
                        (2, z)
                    };
                    face_of[l] = 2 * axis + u8::from(value < 0.0);
                }
                let mut left = mask;
                while left != 0 {
                    let k = face_of[left.trailing_zeros() as usize];
                    let mut on_face = 0u32;
                    for l in 0..LANES {
                        on_face |= u32::from(face_of[l] == k) << l;
                    }
                    on_face &= left;
                    left &= !on_face;
                    match self.faces.faces.get(usize::from(k)) {
                        Some(Some(face)) => face.visibility_lanes(lanes, on_face, s, tally),
                        // A hemicube's missing back face: the light sends nothing there.
                        _ => {
                            set_lanes(s, on_face, 1.0);
                            tally.span_lit += 1;
                        }
                    }
                }
            }
        }
    }

    /// S_i at every point of a convex planar polygon of coplanar group `group` (its
    /// `corners`), when the faces' tiles decide it for all of them
    /// ([`DepthFace::decided_for_polygon`]); a cube map's polygon must lie clear inside one
    /// face's pyramid (convex: its corners are).
    #[must_use]
    pub fn decided_for_polygon(&self, corners: &[Vec3], group: u32) -> Option<f32> {
        let face = match &self.faces.layout {
            MapLayout::Single => 0,
            MapLayout::Cube { origin, frame } => {
                let t = frame.transpose();
                let mut faces = corners.iter().map(|c| clear_cube_face(t * (*c - *origin)));
                let first = faces.next()??;
                if !faces.all(|f| f == Some(first)) {
                    return None;
                }
                first
            }
        };
        match self.faces.faces.get(face) {
            Some(Some(face)) => face.decided_for_polygon(corners, group),
            // A hemicube's missing back face: the light sends nothing there.
            _ => Some(1.0),
        }
    }

    /// Number of faces drawn.
    #[must_use]
    pub fn face_count(&self) -> usize {
        self.faces.faces.iter().flatten().count()
    }
}

/// Every light's shadow map, by the light's index in [`SceneLights::iter`] (`None` for a light
/// without shadows or with nothing to shadow).
#[derive(Resource, Clone, Debug, Default)]
pub struct ShadowMaps {
    /// Per light.
    pub maps: Vec<Option<ShadowMap>>,
    /// The settings they were drawn with (`None`: never drawn). Compared by value, since a
    /// settings resource re-inserted with the same values must not redraw.
    pub settings: Option<ShadowSettings>,
    /// Whether any map has a transparent occluders' layer ([`ShadowMaps::transmits`]), kept
    /// when they are drawn: shading asks it per span.
    pub transmitting: bool,
    /// Each world-batch triangle's coplanar group ([`super::planes`]), the surface ids the
    /// area samples' tile owners record (empty when no map records them).
    pub planes: Vec<u32>,
}

impl ShadowMaps {
    /// Whether any light has a map (else every S_i is 1 and shading takes the unshadowed path).
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.maps.iter().any(Option::is_some)
    }

    /// S_i of light `index` at the lanes of `lanes` in `mask`, into `s` (1 for a light without
    /// a map; the other lanes keep theirs), what decided it counted in `tally`.
    #[inline(always)] // into the rasterizer's AVX2 build of the tile pass
    pub fn visibility_lanes(
        &self,
        index: usize,
        lanes: &ShadowLanes,
        mask: u32,
        s: &mut [f32; LANES],
        tally: &mut ShortcutCounts,
    ) {
        // The tile owners know surfaces by their coplanar group.
        let group = self.planes.get(lanes.source as usize).copied();
        let lanes = ShadowLanes {
            source: group.unwrap_or(NO_SOURCE),
            ..*lanes
        };
        match self.maps.get(index) {
            Some(Some(map)) => map.visibility_lanes(&lanes, mask, s, tally),
            _ => set_lanes(s, mask, 1.0),
        }
    }

    /// S_i of light `index` at every point of a convex planar polygon on world-batch triangle
    /// `source` (its `corners`), when the map's tiles decide it ([`ShadowMap::decided_for_polygon`]).
    #[must_use]
    pub fn decided_for_polygon(&self, index: usize, corners: &[Vec3], source: u32) -> Option<f32> {
        let group = *self.planes.get(source as usize)?;
        match self.maps.get(index) {
            Some(Some(map)) => map.decided_for_polygon(corners, group),
            _ => Some(1.0),
        }
    }

    /// Whether any map has a transparent occluders' layer: S_i is then per channel somewhere,
    /// and the lane-batched opaque test ([`Self::visibility_lanes`]) does not hold.
    #[must_use]
    #[inline]
    pub fn transmits(&self) -> bool {
        self.transmitting
    }

    /// S_i of light `index` at `p` per channel (1 for a light without a map).
    #[must_use]
    #[inline]
    pub fn transmittance(&self, index: usize, p: Vec3, normal: Vec3, n_dot_l: f32) -> Vec3 {
        match self.maps.get(index) {
            Some(Some(map)) => map.transmittance(p, normal, n_dot_l),
            _ => Vec3::ONE,
        }
    }

    /// S_i of light `index` at `p` (1 for a light without a map).
    #[must_use]
    #[inline]
    pub fn visibility(&self, index: usize, p: Vec3, normal: Vec3, n_dot_l: f32) -> f32 {
        match self.maps.get(index) {
            Some(Some(map)) => map.visibility(p, normal, n_dot_l),
            _ => 1.0,
        }
    }
}

/// The cube face (as [`cube_face`] picks it) of a point at `v` in the cube's frame, if it lies
/// inside that face's pyramid by 1e-4 of the major axis (far above rounding: no tie), so that
/// the segment (or convex polygon) between such points of one face lies in it too.
#[inline(always)]
fn clear_cube_face(v: Vec3) -> Option<usize> {
    let a = v.abs();
    let major = a.max_element();
    let middle = a.x + a.y + a.z - major - a.min_element();
    let axis = if a.x == major {
        0
    } else if a.y == major {
        1
    } else {
        2
    };
    (major > (1.0 + 1e-4) * middle).then(|| 2 * axis + usize::from(v[axis] < 0.0))
}

/// `s[lane] = value` at the lanes in `mask`.
#[inline(always)]
fn set_lanes(s: &mut [f32; LANES], mask: u32, value: f32) {
    for (l, s) in s.iter_mut().enumerate() {
        if mask & (1 << l) != 0 {
            *s = value;
        }
    }
}

/// The union of every object's bounds.
#[must_use]
pub fn scene_bounds(world: &WorldBatch) -> Bounds {
    world
        .objects
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), o| {
            (lo.min(o.bounds.0), hi.max(o.bounds.1))
        })
}

/// Draws the map of `light` over `world` (`None` if it casts no shadow or there is nothing);
/// an area sample's faces record the tile owners by `planes` (each triangle's coplanar group,
/// [`super::planes::coplanar_groups`]). The objects `solid` marks (per object, bounding a
/// solid polyhedron, [`super::solid`]) are drawn without the faces they turn away from the
/// light, when it lies outside their bounds: their front faces hold the same depths.
#[must_use]
pub fn draw_shadow_map(
    light: &LightSource,
    world: &WorldBatch,
    settings: &ShadowSettings,
    (planes, solid): (&[u32], &[bool]),
) -> Option<ShadowMap> {
    if !light.shadows {
        return None;
    }
    let bounds = scene_bounds(world);
    let (size, cube_size) = if light.emitter.is_some() {
        (settings.area_size(), settings.area_size())
    } else {
        (settings.map_size, settings.cube_size())
    };
    let mut faces = fit_light(light, bounds, size, cube_size)?;
    // An area-light sample's own emitter does not shadow it (as the ray tracer skips it).
    // Transparent occluders go to the second map, with what they let through.
    let own = light.emitter;
    let lets = |t: usize| {
        let object = &world.objects[world.triangle_object[t] as usize];
        if own == Some(object.entity) {
            return None;
        }
        let m = &world.source_materials[object.material as usize];
        Some(if m.kt > 0.0 {
            (m.kt * m.ot).min(Vec3::ONE)
        } else {
            Vec3::ZERO
        })
    };
    let transparent = world.source_materials.iter().any(|m| m.kt > 0.0);
    faces
        .faces
        .par_iter_mut()
        .flatten()
        .for_each(|face: &mut DepthFace| {
            // Without transparent occluders or an own emitter every triangle is drawn, and
            // the per-triangle material look-up (1M of them per face) is skipped.
            let opaque = |t| (own.is_none() && !transparent) || lets(t) == Some(Vec3::ZERO);
            // The solids the light is outside of (a directional light is outside all): their
            // back faces are not drawn.
            // A point light nearer a solid's box than the near plane may see its front faces
            // clipped away: its back faces are kept then.
            let (directional, near) = match face.projection {
                FaceProjection::Orthographic { .. } => (true, 0.0),
                FaceProjection::Perspective { near, .. } => (false, near),
            };
            let origin = face.origin;
            let culled: Vec<bool> = world
                .objects
                .iter()
                .zip(solid)
                .map(|(o, s)| {
                    let gap = (o.bounds.0 - origin)
                        .max(origin - o.bounds.1)
                        .max(Vec3::ZERO)
                        .length();
                    *s && (directional || gap > near)
                })
                .collect();
            let culls = culled.iter().any(|c| *c);
            let solid = |t: usize| culls && culled[world.triangle_object[t] as usize];
            // Only the area samples' maps are read by the batched sum's lit shortcut.
            if own.is_some() {
                face.filter = settings.area_filter;
                let group = |t: usize| planes.get(t).copied().unwrap_or(NO_SOURCE);
                face.draw_recording_owners(
                    &world.positions,
                    &world.triangles,
                    (opaque, solid),
                    group,
                );
            } else {
                face.draw(&world.positions, &world.triangles, opaque, solid);
            }
            if transparent {
                face.draw_transmittance(&world.positions, &world.triangles, |t| {
                    lets(t).filter(|l| *l != Vec3::ZERO)
                });
            }
        });
    Some(ShadowMap {
        light: *light,
        faces,
    })
}

/// Lighting (shadows): draws the shadow map of every light that asks for shadows and has no
/// shadow volume nor shadow tree (`build_shadow_volumes` and `build_svbsp` run first where the
/// pipeline has them),
/// redrawing only those whose light changed since the last frame, or all when the geometry
/// (the world batch, by bevy's change detection) or the map settings (by value) changed.
pub fn build_shadow_maps(
    (settings, ticks): (Res<ShadowSettings>, SystemChangeTick),
    (volumes, svbsp): (Option<Res<ShadowVolumes>>, Option<Res<SvbspShadows>>),
    (meshes, mut solids): (Query<Ref<Mesh>>, Local<SolidMeshes>),
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    mut maps: ResMut<ShadowMaps>,
    mut counts: ResMut<RenderCounts>,
) {
    // The lights whose S_i the volumes give need no map, if the volumes are of this geometry:
    // `build_shadow_volumes` brings them up to date every time it runs, so they are when it
    // wrote them after the batch last changed.
    let current = volumes.as_ref().is_some_and(|v| {
        v.last_changed()
            .is_newer_than(world.last_changed(), ticks.this_run())
    });
    let trees = svbsp.as_ref().is_some_and(|s| {
        s.last_changed()
            .is_newer_than(world.last_changed(), ticks.this_run())
    });
    let taken = |k: usize| {
        (current && volumes.as_deref().is_some_and(|v| v.covers(k)))
            || (trees && svbsp.as_deref().is_some_and(|s| s.covers(k)))
    };
    let geometry_changed = world.is_changed() || maps.settings.as_ref() != Some(&*settings);
    let all: Vec<&LightSource> = lights.iter().collect();
    let wants: Vec<bool> = all
        .iter()
        .enumerate()
        .map(|(k, light)| light.shadows && !taken(k))
        .collect();
    let stale: Vec<bool> = all
        .iter()
        .enumerate()
        .map(|(k, light)| {
            geometry_changed
                || match maps.maps.get(k) {
                    Some(Some(m)) => m.light != **light || !wants[k],
                    Some(None) => wants[k],
                    None => true,
                }
        })
        .collect();
    let (mut built, mut reused, mut faces) = (0u64, 0u64, 0u64);
    // On every run, so a mesh edited while no map was stale is not missed (its change tick
    // is only seen in this run).
    let solid = solids.update(&world, &meshes);
    if stale.iter().any(|s| *s) {
        let maps = &mut *maps;
        // Only the area samples' faces record owners.
        let owners = all
            .iter()
            .zip(&wants)
            .any(|(l, w)| *w && l.emitter.is_some());
        if !owners {
            maps.planes.clear();
        } else if geometry_changed || maps.planes.len() != world.triangles.len() {
            let (lo, hi) = scene_bounds(&world);
            let extent = (hi - lo).max_element();
            maps.planes = coplanar_groups(&world.positions, &world.triangles, extent);
        }
        maps.maps.resize(all.len(), None);
        maps.maps.truncate(all.len());
        let (world, settings, planes) = (&*world, &*settings, &maps.planes);
        maps.maps
            .par_iter_mut()
            .zip(&all)
            .zip(stale.par_iter().zip(&wants))
            .filter(|(_, (stale, _))| **stale)
            .for_each(|((map, light), (_, wants))| {
                *map = if *wants {
                    draw_shadow_map(light, world, settings, (planes, &solid))
                } else {
                    None
                }
            });
        maps.settings = Some(*settings);
        maps.transmitting = maps.maps.iter().flatten().any(ShadowMap::transmits);
    }
    for (map, stale) in maps.maps.iter().zip(&stale) {
        if let Some(m) = map {
            faces += m.face_count() as u64;
            if *stale {
                built += 1;
            } else {
                reused += 1;
            }
        }
    }
    counts.set("shadow_maps_built", built);
    counts.set("shadow_maps_reused", reused);
    counts.set("shadow_map_faces", faces);
}
