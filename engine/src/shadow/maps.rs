//! The shadow maps of a scene (Williams 1978): one per light that asks for shadows, drawn in
//! the Lighting stage before anything is shaded, and kept while neither that light nor the
//! geometry changed (a camera move reuses them).

use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;

use super::depth_map::DepthFace;
use super::fitting::{Bounds, MapFaces, MapLayout, cube_face, fit_light};
use super::{ShadowSettings, ShadowVolumes};
use crate::batch::WorldBatch;
use crate::lighting::{LightSource, SceneLights};
use crate::report::RenderCounts;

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
        let face = match &self.faces.layout {
            MapLayout::Single => self.faces.faces.first(),
            MapLayout::Cube { origin, frame } => self.faces.faces.get(cube_face(*origin, frame, p)),
        };
        match face {
            Some(Some(face)) => face.visibility(p, normal, n_dot_l),
            // A hemicube's missing back face: the light sends nothing there.
            _ => 1.0,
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
    /// The world batch generation the maps were drawn from.
    pub generation: u64,
    /// The settings they were drawn with.
    pub settings: Option<ShadowSettings>,
}

impl ShadowMaps {
    /// Whether any light has a map (else every S_i is 1 and shading takes the unshadowed path).
    #[must_use]
    pub fn is_active(&self) -> bool {
        self.maps.iter().any(Option::is_some)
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

/// Draws the map of `light` over `world` (`None` if it casts no shadow or there is nothing).
#[must_use]
pub fn draw_shadow_map(
    light: &LightSource,
    world: &WorldBatch,
    settings: &ShadowSettings,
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
    let own = light.emitter;
    let keep =
        |t: usize| own.is_none_or(|e| world.objects[world.triangle_object[t] as usize].entity != e);
    faces
        .faces
        .par_iter_mut()
        .flatten()
        .for_each(|face: &mut DepthFace| face.draw(&world.positions, &world.triangles, keep));
    Some(ShadowMap {
        light: *light,
        faces,
    })
}

/// Lighting (shadows): draws the shadow map of every light that asks for shadows and has no
/// shadow volume (`build_shadow_volumes` runs first where the pipeline counts volumes),
/// redrawing only those whose light changed since the last frame, or all when the geometry
/// (the world batch's generation) or the map settings changed.
pub fn build_shadow_maps(
    (settings, volumes): (Res<ShadowSettings>, Option<Res<ShadowVolumes>>),
    world: Res<WorldBatch>,
    lights: Res<SceneLights>,
    mut maps: ResMut<ShadowMaps>,
    mut counts: ResMut<RenderCounts>,
) {
    // The lights whose S_i the volumes give (of this geometry) need no map.
    let taken = |k: usize| {
        volumes
            .as_deref()
            .is_some_and(|v| v.generation == world.generation && v.covers(k))
    };
    let geometry_changed =
        maps.generation != world.generation || maps.settings.as_ref() != Some(&*settings);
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
    if stale.iter().any(|s| *s) {
        let maps = &mut *maps;
        maps.maps.resize(all.len(), None);
        maps.maps.truncate(all.len());
        let (world, settings) = (&*world, &*settings);
        maps.maps
            .par_iter_mut()
            .zip(&all)
            .zip(stale.par_iter().zip(&wants))
            .filter(|(_, (stale, _))| **stale)
            .for_each(|((map, light), (_, wants))| {
                *map = if *wants {
                    draw_shadow_map(light, world, settings)
                } else {
                    None
                }
            });
        maps.generation = world.generation;
        maps.settings = Some(*settings);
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
