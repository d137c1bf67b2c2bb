//! Shadows for the local pipelines: the shadow factor S_i of the illumination equation
//! (FvDFH 16.4), by shadow maps, the two-pass z-buffer of Williams (1978), or by shadow
//! volumes with per-pixel counters (Crow 1977).
//!
//! [`build_shadow_maps`] draws a depth map per light that asks for shadows; shading reads them
//! through [`illuminate_scene_shadowed`], wherever its frequency evaluates the equation (per
//! polygon, per vertex, per pixel). [`build_shadow_volumes`] builds each light's volumes; the
//! Phong rasterizers count them per sample in the tile pass and read the counters through
//! [`illuminate_scene_with_shadows`] (lights without a volume keep their map). `bsp-phong`
//! splits its polygons into lit and shadowed fragments per light with Chin and Feiner's
//! shadow-volume BSP tree ([`svbsp`]). Transparent occluders let `k_t O_t` through, per
//! channel, in the maps (a second map per face, [`transmittance`]) and in the shadow trees;
//! volumes treat every occluder as opaque.

pub mod depth_map;
pub mod filter;
pub mod fitting;
pub mod maps;
pub mod owners;
pub mod planes;
pub mod region;
pub mod shadow_factor;
pub mod shortcut_counts;
pub mod solid;
pub mod svbsp;
pub mod transmittance;
pub mod volumes;

use bevy_ecs::prelude::*;
use serde::Serialize;

pub use filter::ShadowFilter;
pub use maps::{ShadowMap, ShadowMaps, build_shadow_maps};
pub use shadow_factor::{
    Shadowing, ViewShadows, illuminate_scene_shadowed, illuminate_scene_with_shadows,
};
pub use svbsp::SvbspShadows;
pub use volumes::{ShadowVolumes, build_shadow_volumes};

/// How a local pipeline computes S_i (`--set shadows=...`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize)]
pub enum ShadowMethod {
    /// Shadow maps (Williams 1978): the default of every local pipeline.
    #[default]
    Map,
    /// Shadow volumes (Crow 1977) counted per pixel: `zbuffer-phong` and `bsp-phong` (opaque,
    /// textured or not); the lights it does not take (area samples beyond 64 lights, volumes over
    /// the face budget, every light of flat and Gouraud shading, which light before
    /// rasterization) keep their maps.
    Volume,
    /// Chin and Feiner's shadow-volume BSP trees: `bsp-phong` only (its default), its polygons
    /// split into lit and shadowed fragments per light once, view independent; over
    /// [`svbsp::MAX_SVBSP_POLYGONS`] the maps take over.
    Svbsp,
    /// No shadows: S_i = 1.
    Off,
}

impl ShadowMethod {
    /// The `--set shadows=` value.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Map => "map",
            Self::Volume => "volume",
            Self::Svbsp => "svbsp",
            Self::Off => "off",
        }
    }

    /// The method named `s`, if known.
    #[must_use]
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "map" => Some(Self::Map),
            "volume" => Some(Self::Volume),
            "svbsp" => Some(Self::Svbsp),
            "off" => Some(Self::Off),
            _ => None,
        }
    }
}

/// Shadow-map resolution and filter (`--set shadow_map_size=N`, `--set shadow_area_filter=F`).
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct ShadowSettings {
    /// Texels across the single face of a directional or Warn (spot) light's map. Point
    /// lights' cube faces get half of it, area-light samples' faces a quarter (16 of them share
    /// an emitter, and their penumbra is the samples' own).
    pub map_size: u32,
    /// How an area-light sample's depth test reads its map (the other lights filter 2x2).
    pub area_filter: ShadowFilter,
}

impl ShadowSettings {
    /// The default `shadow_map_size`.
    pub const DEFAULT_MAP_SIZE: u32 = 2048;
    /// The smallest accepted size.
    pub const MIN_MAP_SIZE: u32 = 16;
    /// The largest accepted size.
    pub const MAX_MAP_SIZE: u32 = 16384;

    /// Texels across a point light's cube face.
    #[must_use]
    pub fn cube_size(&self) -> u32 {
        (self.map_size / 2).max(Self::MIN_MAP_SIZE)
    }

    /// Texels across an area-light sample's face.
    #[must_use]
    pub fn area_size(&self) -> u32 {
        (self.map_size / 4).max(Self::MIN_MAP_SIZE)
    }
}

impl Default for ShadowSettings {
    fn default() -> Self {
        Self {
            map_size: Self::DEFAULT_MAP_SIZE,
            area_filter: ShadowFilter::Nearest,
        }
    }
}
