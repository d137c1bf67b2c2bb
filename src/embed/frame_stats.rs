//! What one frame of a [`Renderer`](super::Renderer) cost and what it reused.

use std::collections::BTreeMap;

use bevy_ecs::prelude::Entity;
use foley_pipelines::PipelineName;

/// One frame: its pipeline, wall time and the counts its systems set (the report's `counts`
/// for this frame alone).
#[derive(Clone, Debug)]
pub struct FrameStats {
    /// The pipeline that drew it.
    pub pipeline: PipelineName,
    /// The camera whose [`Framebuffer`](foley_engine::scene::Framebuffer) holds the image.
    pub camera: Entity,
    /// Wall seconds of the frame (schedule assembly, when it happened, included).
    pub seconds: f64,
    /// The pipeline's schedule was assembled for this frame (its first, or the scene's
    /// features changed).
    pub schedule_built: bool,
    /// Systems in the schedule.
    pub systems: usize,
    /// Systems the scene does not need, left out of the schedule.
    pub left_out: usize,
    /// Counters of this frame (`world_batch_rebuilt`, `bvh_refit`, `shadow_maps_reused`...).
    pub counts: BTreeMap<&'static str, u64>,
}

impl FrameStats {
    /// A counter's value (0 if this frame's systems did not set it).
    #[must_use]
    pub fn count(&self, name: &str) -> u64 {
        self.counts.get(name).copied().unwrap_or(0)
    }
}
