//! The illumination equation with S_i from the shadow maps or the shadow volumes' counters
//! (FvDFH 16.4): the hook every shading frequency calls in place of the unshadowed sum.

use glam::Vec3;

use super::volumes::ScreenVolumes;
use super::{ShadowMaps, ShadowVolumes, SvbspShadows};
use crate::lighting::unlit_intensity;
use crate::lighting::{LocalModel, SceneLights, SurfacePoint, illuminate_scene, light_terms};
use crate::raster::tiles::CounterFaces;
use crate::report::RenderCounts;
use crate::scene::View;

/// Where S_i comes from at one shading point: the lights in `volumes` (bit k for light k of
/// [`SceneLights::iter`]) from the counters of their shadow volumes, which hold the point for
/// the lights in `in_shadow`; the lights `svbsp` has a shadow tree of from the fragment of
/// triangle `source` holding the point; the other lights from `maps`, where they have one.
#[derive(Clone, Copy, Debug, Default)]
pub struct Shadowing<'a> {
    /// The shadow trees' fragments (`bsp-phong`).
    pub svbsp: Option<&'a SvbspShadows>,
    /// The triangle the shading point is on (read with `svbsp`).
    pub source: u32,
    /// The shadow maps (the lights without a volume).
    pub maps: Option<&'a ShadowMaps>,
    /// Lights whose S_i comes from their volumes.
    pub volumes: u64,
    /// Of those, the lights whose volumes hold the point (S_i = 0).
    pub in_shadow: u64,
}

impl<'a> Shadowing<'a> {
    /// Whether every S_i is 1 (no map drawn, no volume).
    #[must_use]
    #[inline]
    pub fn is_none(&self) -> bool {
        self.volumes == 0
            && !self.maps.is_some_and(ShadowMaps::is_active)
            && !self.svbsp.is_some_and(SvbspShadows::is_active)
    }

    /// The maps, when every S_i comes from them (no light has a volume or a shadow tree): the
    /// case the rasterizers' batched area-light sums take with S_i per sample.
    #[must_use]
    #[inline]
    pub fn maps_only(&self) -> Option<&'a ShadowMaps> {
        self.maps
            .filter(|_| self.volumes == 0 && !self.svbsp.is_some_and(SvbspShadows::is_active))
    }

    /// This shadowing at a sample whose volume counters hold it for the lights in `in_shadow`
    /// ([`crate::raster::Span::shadowed`]).
    #[must_use]
    #[inline]
    pub fn at(&self, in_shadow: u64) -> Self {
        Self { in_shadow, ..*self }
    }

    /// This shadowing at a point of triangle `source` (the fragments [`Self::svbsp`] reads).
    #[must_use]
    #[inline]
    pub fn on(&self, source: u32) -> Self {
        Self { source, ..*self }
    }
}

/// S_i's sources for one view of a per-pixel rasterizer (untextured and textured Phong, in
/// z-buffer and list-priority order alike): the maps drawn, and the shadow volumes projected to
/// the view for the tile pass to count per sample.
#[derive(Debug, Default)]
pub struct ViewShadows<'a> {
    /// The lights' sources; `in_shadow` is 0 until a sample's counters give it ([`Shadowing::at`]).
    pub shadowing: Shadowing<'a>,
    /// The volumes' faces in screen space, when any light has a volume.
    pub screen: Option<ScreenVolumes>,
}

impl<'a> ViewShadows<'a> {
    /// The maps that were drawn and the volumes that cover a light, projected through `view`;
    /// records `shadow_volume_faces_drawn`.
    #[must_use]
    pub fn new(
        maps: Option<&'a ShadowMaps>,
        volumes: Option<&ShadowVolumes>,
        view: &View,
        counts: &mut RenderCounts,
    ) -> Self {
        let volumes = volumes.filter(|v| v.covered() != 0);
        let screen = volumes.map(|v| v.project(view));
        counts.set(
            "shadow_volume_faces_drawn",
            screen.as_ref().map_or(0, |s| s.faces.len() as u64),
        );
        Self {
            shadowing: Shadowing {
                maps: maps.filter(|m| m.is_active()),
                volumes: volumes.map_or(0, ShadowVolumes::covered),
                in_shadow: 0,
                ..Shadowing::default()
            },
            screen,
        }
    }

    /// These sources with the shadow trees' fragments (`bsp-phong`, `--set shadows=svbsp`).
    #[must_use]
    pub fn with_svbsp(mut self, svbsp: Option<&'a SvbspShadows>) -> Self {
        self.shadowing.svbsp = svbsp.filter(|s| s.is_active());
        self
    }

    /// What the tile pass counts, if any light has a volume.
    #[must_use]
    pub fn counter_faces(&self) -> Option<CounterFaces<'_>> {
        self.screen.as_ref().map(ScreenVolumes::counter_faces)
    }
}

/// `I = L_e + I_a k_a O_d + sum_i S_i f_att,i I_p,i [...]` over every light of the scene, S_i
/// read from `maps` for the lights that have one; without maps (none given, or none drawn),
/// [`illuminate_scene`] itself.
#[must_use]
#[inline]
pub fn illuminate_scene_shadowed(
    model: &LocalModel,
    point: &SurfacePoint,
    ambient: Vec3,
    lights: &SceneLights,
    maps: Option<&ShadowMaps>,
) -> Vec3 {
    let shadowing = Shadowing {
        maps,
        ..Shadowing::default()
    };
    illuminate_scene_with_shadows(model, point, ambient, lights, &shadowing)
}

/// As [`illuminate_scene_shadowed`], S_i (per channel: transparent occluders let `k_t O_t`
/// through) from the shadow trees' fragments for the lights `shadowing.svbsp` covers, from the
/// volumes' counters for the lights in `shadowing.volumes`, and from the maps for the rest.
#[must_use]
#[inline]
pub fn illuminate_scene_with_shadows(
    model: &LocalModel,
    point: &SurfacePoint,
    ambient: Vec3,
    lights: &SceneLights,
    shadowing: &Shadowing,
) -> Vec3 {
    if shadowing.is_none() {
        return illuminate_scene(model, point, ambient, lights);
    }
    let maps = shadowing.maps.filter(|m| m.is_active());
    let mut intensity = unlit_intensity(model, ambient);
    for (k, light) in lights.iter().enumerate() {
        light_terms(
            model,
            point,
            std::iter::once(light),
            |light, incident, reflected| {
                let bit = if k < 64 { 1u64 << k } else { 0 };
                let s = if !light.shadows {
                    Vec3::ONE
                } else if let Some(t) = shadowing
                    .svbsp
                    .and_then(|s| s.transmittance(k, shadowing.source, point.position))
                {
                    t
                } else if shadowing.volumes & bit != 0 {
                    if shadowing.in_shadow & bit != 0 {
                        Vec3::ZERO
                    } else {
                        Vec3::ONE
                    }
                } else if let Some(maps) = maps {
                    let n_dot_l = point.normal.dot(incident.to_light);
                    maps.transmittance(k, point.position, point.normal, n_dot_l)
                } else {
                    Vec3::ONE
                };
                intensity += s * incident.attenuated_intensity * reflected;
            },
        );
    }
    intensity
}
