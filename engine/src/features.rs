//! What a scene needs (DESIGN 4): computed from the world before a schedule is built, so the
//! schedule holds only the systems the scene calls for.

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::scene::{
    AreaLight, DepthCue, DirectionalLight, Material, PointLight, RenderSettings, WarnLight,
};
use crate::shadow::ShadowMethod;

/// The features of a scene that decide which systems a pipeline needs.
#[derive(Resource, Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct SceneFeatures {
    /// Number of point lights.
    pub point_lights: usize,
    /// Number of directional lights.
    pub directional_lights: usize,
    /// Number of Warn (and glTF spot) lights.
    pub warn_lights: usize,
    /// Number of emissive surfaces sampled as area lights.
    pub area_lights: usize,
    /// Any material emits (seen directly).
    pub emissive: bool,
    /// Any material has a texture map or a solid texture, or any mesh has vertex colours
    /// (surface detail is interpolated and sampled per pixel).
    pub textured: bool,
    /// Any material is bump-mapped (Blinn's height map or a normal map): implies `textured`.
    pub bump_mapped: bool,
    /// Any material transmits (k_t > 0).
    pub transparent: bool,
    /// Any material has a mirror ray (k_r > 0).
    pub reflective: bool,
    /// Any light asks for shadows.
    pub shadows: bool,
    /// How the local pipelines compute S_i (`--set shadows=`, read off [`RenderSettings`]);
    /// `None` when not set: each pipeline has its default ([`Self::with_default_shadows`]).
    pub shadow_method: Option<ShadowMethod>,
    /// The scene has a depth cue.
    pub depth_cue: bool,
    /// Number of Bezier surfaces (entities with bicubic patches to tessellate).
    pub bezier_surfaces: usize,
    /// Number of displacement-mapped meshes.
    pub displaced: usize,
}

impl SceneFeatures {
    /// The shadow method: the one set, else [`ShadowMethod::default`] (maps).
    #[must_use]
    pub fn shadow_method(&self) -> ShadowMethod {
        self.shadow_method.unwrap_or_default()
    }

    /// These features with `method` where `--set shadows=` was not given (a pipeline's own
    /// default: `svbsp` for `bsp-phong`).
    #[must_use]
    pub fn with_default_shadows(&self, method: ShadowMethod) -> Self {
        Self {
            shadow_method: Some(self.shadow_method.unwrap_or(method)),
            ..self.clone()
        }
    }

    /// Whether the local pipelines draw shadow maps: a light asks for shadows and the method
    /// is `map`, or `volume` or `svbsp` (maps for the lights those do not take).
    #[must_use]
    pub fn shadow_maps(&self) -> bool {
        self.shadows && self.shadow_method() != ShadowMethod::Off
    }

    /// Whether the local pipelines that count per pixel build shadow volumes: a light asks
    /// for shadows and the method is `volume`.
    #[must_use]
    pub fn shadow_volumes(&self) -> bool {
        self.shadows && self.shadow_method() == ShadowMethod::Volume
    }

    /// Whether `bsp-phong` builds shadow-volume BSP trees: a light asks for shadows and the
    /// method is `svbsp`.
    #[must_use]
    pub fn svbsp(&self) -> bool {
        self.shadows && self.shadow_method() == ShadowMethod::Svbsp
    }

    /// Number of punctual lights (point, directional, Warn).
    #[must_use]
    pub fn punctual_lights(&self) -> usize {
        self.point_lights + self.directional_lights + self.warn_lights
    }
}

/// Reads the features off the world.
pub fn scene_features(world: &mut World) -> SceneFeatures {
    let mut f = SceneFeatures {
        point_lights: world.query::<&PointLight>().iter(world).count(),
        directional_lights: world.query::<&DirectionalLight>().iter(world).count(),
        warn_lights: world.query::<&WarnLight>().iter(world).count(),
        depth_cue: world.contains_resource::<DepthCue>(),
        bezier_surfaces: world
            .query::<&crate::bezier::BezierSurface>()
            .iter(world)
            .count(),
        displaced: world
            .query::<&crate::displacement::Displacement>()
            .iter(world)
            .count(),
        ..SceneFeatures::default()
    };
    f.shadows = world.query::<&PointLight>().iter(world).any(|l| l.shadows)
        || world
            .query::<&DirectionalLight>()
            .iter(world)
            .any(|l| l.shadows)
        || world.query::<&WarnLight>().iter(world).any(|l| l.shadows);
    for (material, area) in world.query::<(&Material, Option<&AreaLight>)>().iter(world) {
        f.emissive |= material.is_emissive();
        if material.is_emissive() && area.is_some_and(|a| a.samples > 0) {
            f.area_lights += 1;
            f.shadows |= area.is_some_and(|a| a.shadows);
        }
        f.transparent |= material.kt > 0.0;
        f.reflective |= material.kr > 0.0;
        f.textured |= material.textures.any();
        f.bump_mapped |= material.textures.bump_mapped();
    }
    // An unknown value is the pipeline's `configure` error; here it keeps the default.
    f.shadow_method = world
        .get_resource::<RenderSettings>()
        .and_then(|s| s.extra.get("shadows"))
        .and_then(|v| ShadowMethod::from_name(v));
    f.textured |= world
        .query::<&crate::scene::Mesh>()
        .iter(world)
        .any(|m| !m.0.colors.is_empty());
    f
}
