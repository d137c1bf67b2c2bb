//! foley_pipelines: the pipelines of the chapter (FvDFH 16.13), each a `bevy_ecs::Schedule`
//! assembled from the stages of [`foley_engine::stage`] and only the systems a scene needs.

pub mod bsp;
pub mod emitter_pixels;
pub mod radiosity;
pub mod ray_trace;
pub mod reference;
pub mod zbuffer;

use std::fmt;
use std::str::FromStr;

use bevy_ecs::prelude::*;
use foley_engine::batch::{WorldBatch, WorldOrigin};
use foley_engine::features::SceneFeatures;
use foley_engine::lighting::SceneLights;
use foley_engine::raster::stages::ViewBatch;
use foley_engine::recipe::{Recipe, StageClock};
use foley_engine::report::RenderCounts;
use foley_engine::scene::{Ambient, Overflow, RenderSettings, View};
use foley_engine::shading::phong::PHONG_ATTRIBUTES;
use foley_engine::shadow::{ShadowFilter, ShadowMaps, ShadowMethod, ShadowSettings, ShadowVolumes};

/// The pipelines, by their CLI names.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PipelineName {
    /// `zbuffer-flat`: lighting once per polygon, z-buffer.
    ZBufferFlat,
    /// `zbuffer-gouraud`: lighting at vertices, z-buffer, colour interpolation.
    ZBufferGouraud,
    /// `zbuffer-phong`: z-buffer, normal interpolation, lighting per pixel.
    ZBufferPhong,
    /// `bsp-phong`: BSP list priority with Phong shading.
    BspPhong,
    /// `radiosity`: two-pass radiosity.
    Radiosity,
    /// `raytrace`: Whitted ray tracing.
    RayTrace,
}

impl PipelineName {
    /// Every pipeline.
    pub const ALL: [Self; 6] = [
        Self::ZBufferFlat,
        Self::ZBufferGouraud,
        Self::ZBufferPhong,
        Self::BspPhong,
        Self::Radiosity,
        Self::RayTrace,
    ];

    /// The CLI name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::ZBufferFlat => "zbuffer-flat",
            Self::ZBufferGouraud => "zbuffer-gouraud",
            Self::ZBufferPhong => "zbuffer-phong",
            Self::BspPhong => "bsp-phong",
            Self::Radiosity => "radiosity",
            Self::RayTrace => "raytrace",
        }
    }

    /// One line on what the pipeline does (the CLI's help for its `--pipeline` value).
    #[must_use]
    pub fn summary(self) -> &'static str {
        match self {
            Self::ZBufferFlat => "lighting once per polygon, z-buffer",
            Self::ZBufferGouraud => "lighting at vertices, z-buffer, colour interpolation",
            Self::ZBufferPhong => "z-buffer, normal interpolation, lighting per pixel",
            Self::BspPhong => "BSP tree painted back to front, Phong shading",
            Self::Radiosity => "two-pass radiosity, z-buffer display",
            Self::RayTrace => "Whitted ray tracing",
        }
    }

    /// Every CLI name, comma separated (for messages).
    #[must_use]
    pub fn names() -> String {
        Self::ALL.map(Self::name).join(", ")
    }
}

/// `--pipeline` values and their help come from [`PipelineName::ALL`], the one list.
#[cfg(feature = "clap")]
impl clap::ValueEnum for PipelineName {
    fn value_variants<'a>() -> &'a [Self] {
        &Self::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        Some(clap::builder::PossibleValue::new(self.name()).help(self.summary()))
    }
}

impl fmt::Display for PipelineName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown or not yet available pipeline.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// Not a pipeline name.
    #[error("unknown pipeline {0:?} (known: {known})", known = PipelineName::names())]
    Unknown(String),
    /// Named in the design but not built yet.
    #[error("pipeline {0} is not implemented yet")]
    NotImplemented(PipelineName),
    /// The scene holds a value the pipeline cannot render (named in the message).
    #[error("{0}")]
    Scene(String),
    /// A `--set KEY=VALUE` the pipeline does not accept.
    #[error("--set {key}={value}: {reason}")]
    Setting {
        /// The key.
        key: String,
        /// The value given.
        value: String,
        /// What is wrong, with the accepted range.
        reason: String,
    },
}

impl PipelineError {
    /// A rejected setting.
    #[must_use]
    pub fn setting(key: &str, value: &str, reason: impl Into<String>) -> Self {
        Self::Setting {
            key: key.to_owned(),
            value: value.to_owned(),
            reason: reason.into(),
        }
    }
}

/// Parses `--set key=value` into a `T` within `valid`, or the pipeline's clear error.
pub fn parse_setting<T>(
    settings: &std::collections::BTreeMap<String, String>,
    key: &str,
    default: T,
    valid: impl Fn(&T) -> bool,
    expected: &str,
) -> Result<T, PipelineError>
where
    T: FromStr,
{
    match settings.get(key) {
        None => Ok(default),
        Some(v) => v
            .parse::<T>()
            .ok()
            .filter(|x| valid(x))
            .ok_or_else(|| PipelineError::setting(key, v, format!("expected {expected}"))),
    }
}

impl FromStr for PipelineName {
    type Err = PipelineError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| PipelineError::Unknown(s.to_owned()))
    }
}

impl PipelineName {
    /// The `--set` keys this pipeline reads (besides the common `area_samples`).
    #[must_use]
    pub fn setting_keys(self) -> &'static [&'static str] {
        match self {
            Self::Radiosity => radiosity::SETTING_KEYS,
            Self::RayTrace => ray_trace::SETTING_KEYS,
            Self::ZBufferFlat | Self::ZBufferGouraud | Self::ZBufferPhong | Self::BspPhong => {
                SHADOW_SETTING_KEYS
            }
        }
    }
}

/// Reads the pipeline's own `--set` keys into its settings resource; a bad value is an error
/// naming the key and the accepted range.
pub fn configure(pipeline: PipelineName, world: &mut World) -> Result<(), PipelineError> {
    let extra = world
        .get_resource::<RenderSettings>()
        .map(|s| s.extra.clone())
        .unwrap_or_default();
    match pipeline {
        PipelineName::Radiosity => radiosity::configure(world, &extra),
        PipelineName::RayTrace => ray_trace::configure(world, &extra),
        PipelineName::ZBufferFlat
        | PipelineName::ZBufferGouraud
        | PipelineName::ZBufferPhong
        | PipelineName::BspPhong => configure_shadows(world, &extra, pipeline),
    }
}

/// The `--set` keys of the local pipelines' shadows: `shadows` (`map`, `volume`, `svbsp` or
/// `off`; default `svbsp` for `bsp-phong`, `map` for the z-buffer pipelines), `shadow_map_size`
/// (texels across a single face, default 2048) and `shadow_area_filter` (`nearest`, the
/// default, or `bilinear`: how an area-light sample's map is read).
pub const SHADOW_SETTING_KEYS: &[&str] = &["shadows", "shadow_map_size", "shadow_area_filter"];

/// Reads `shadows`, `shadow_map_size` and `shadow_area_filter` into [`ShadowSettings`].
fn configure_shadows(
    world: &mut World,
    s: &std::collections::BTreeMap<String, String>,
    pipeline: PipelineName,
) -> Result<(), PipelineError> {
    if let Some(v) = s.get("shadows") {
        match ShadowMethod::from_name(v) {
            None => {
                return Err(PipelineError::setting(
                    "shadows",
                    v,
                    "expected map, volume, svbsp or off",
                ));
            }
            Some(ShadowMethod::Svbsp) if pipeline != PipelineName::BspPhong => {
                return Err(PipelineError::setting(
                    "shadows",
                    v,
                    "svbsp splits the polygons of bsp-phong's BSP tree: expected map, volume or off",
                ));
            }
            Some(_) => {}
        }
    }
    let map_size = parse_setting(
        s,
        "shadow_map_size",
        ShadowSettings::DEFAULT_MAP_SIZE,
        |v| (ShadowSettings::MIN_MAP_SIZE..=ShadowSettings::MAX_MAP_SIZE).contains(v),
        "an integer in 16..=16384",
    )?;
    let area_filter = match s.get("shadow_area_filter") {
        None => ShadowSettings::default().area_filter,
        Some(v) => ShadowFilter::from_name(v).ok_or_else(|| {
            PipelineError::setting("shadow_area_filter", v, "expected nearest or bilinear")
        })?,
    };
    world.insert_resource(ShadowSettings {
        map_size,
        area_filter,
    });
    Ok(())
}

/// Inserts the resources every pipeline reads, keeping those already present.
pub fn prepare_world(world: &mut World) {
    world.init_resource::<View>();
    world.init_resource::<WorldBatch>();
    world.init_resource::<WorldOrigin>();
    world.init_resource::<SceneLights>();
    world.init_resource::<RenderCounts>();
    world.init_resource::<StageClock>();
    world.init_resource::<RenderSettings>();
    world.init_resource::<Ambient>();
    world.init_resource::<Overflow>();
    world.init_resource::<ViewBatch<3>>();
    world.init_resource::<foley_engine::shading::polygons::Polygons>();
    world.init_resource::<foley_engine::shading::bumped::TangentFrames>();
    world.init_resource::<ViewBatch<PHONG_ATTRIBUTES>>();
    world.init_resource::<ViewBatch<{ foley_engine::shading::textured::DETAIL_ATTRIBUTES }>>();
    world
        .init_resource::<ViewBatch<{ foley_engine::shading::textured::COLOR_DETAIL_ATTRIBUTES }>>();
    world.init_resource::<bsp::BspTree>();
    world.init_resource::<foley_engine::report::Convergence>();
    world.init_resource::<ShadowSettings>();
    world.init_resource::<ShadowMaps>();
    world.init_resource::<ShadowVolumes>();
    world.init_resource::<foley_engine::shadow::SvbspShadows>();
    radiosity::prepare_world(world);
    ray_trace::prepare_world(world);
}

/// The schedule of `pipeline` for a scene with `features`.
pub fn build_recipe(
    pipeline: PipelineName,
    features: &SceneFeatures,
) -> Result<Recipe, PipelineError> {
    match pipeline {
        PipelineName::ZBufferFlat => Ok(zbuffer::recipe(zbuffer::Shading::Flat, features)),
        PipelineName::ZBufferGouraud => Ok(zbuffer::recipe(zbuffer::Shading::Gouraud, features)),
        PipelineName::ZBufferPhong => Ok(zbuffer::recipe(zbuffer::Shading::Phong, features)),
        PipelineName::BspPhong => Ok(bsp::recipe::recipe(features)),
        PipelineName::Radiosity => radiosity::recipe(features),
        PipelineName::RayTrace => ray_trace::recipe(features),
    }
}
