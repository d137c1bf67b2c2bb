//! The render report (DESIGN 7): timings per stage, the systems in and left out, counts,
//! convergence history and error metrics, written as JSON by `--report`.

use std::collections::BTreeMap;
use std::time::Instant;

use bevy_ecs::prelude::*;
use serde::Serialize;

use crate::features::SceneFeatures;
use crate::metrics::ErrorMetrics;
use crate::recipe::{LeftOut, LeftOutPart};

/// Seconds spent in one stage.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageTime {
    /// Stage name (`StageSystems::name`).
    pub name: String,
    /// Wall seconds.
    pub seconds: f64,
}

/// One point of a convergence history (progressive refinement, iterative solvers).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConvergencePoint {
    /// Wall seconds since the render started.
    pub seconds: f64,
    /// Iteration (or refinement step).
    pub iteration: u64,
    /// Relative residual, where it applies.
    pub residual: Option<f64>,
    /// Unshot energy fraction, where it applies.
    pub unshot: Option<f64>,
    /// Error against the reference, where one is given.
    pub error: Option<f64>,
}

/// The convergence history systems record during a run, timed from `started` (the scene
/// loaded, as the report's `seconds`).
#[derive(Resource, Clone, Debug)]
pub struct Convergence {
    /// When the render started.
    pub started: Instant,
    /// The points, in order.
    pub points: Vec<ConvergencePoint>,
}

impl Default for Convergence {
    fn default() -> Self {
        Self {
            started: Instant::now(),
            points: Vec::new(),
        }
    }
}

impl Convergence {
    /// Seconds since the render started.
    #[must_use]
    pub fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Records a point at the current time.
    pub fn record(
        &mut self,
        iteration: u64,
        residual: Option<f64>,
        unshot: Option<f64>,
        error: Option<f64>,
    ) {
        let seconds = self.elapsed();
        self.points.push(ConvergencePoint {
            seconds,
            iteration,
            residual,
            unshot,
            error,
        });
    }
}

/// The `--reference` image (linear radiance, row-major from the top), for pipelines that
/// report their error per refinement step.
#[derive(Resource, Clone, Debug)]
pub struct Reference {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels.
    pub pixels: Vec<glam::Vec3>,
}

impl Reference {
    /// Relative L2 error of `image` against the reference, if the sizes agree.
    #[must_use]
    pub fn rel_l2(&self, width: u32, height: u32, image: &[glam::Vec3]) -> Option<f64> {
        ((width, height) == (self.width, self.height) && image.len() == self.pixels.len())
            .then(|| crate::metrics::compare(image, &self.pixels).rel_l2)
    }
}

/// Counters systems add to during a run (triangles in/clipped/drawn, samples, rays...).
#[derive(Resource, Clone, Debug, Default, PartialEq, Eq)]
pub struct RenderCounts(pub BTreeMap<&'static str, u64>);

impl RenderCounts {
    /// Sets a counter.
    pub fn set(&mut self, name: &'static str, value: u64) {
        self.0.insert(name, value);
    }

    /// A counter's value (0 if never set).
    #[must_use]
    pub fn get(&self, name: &str) -> u64 {
        self.0.get(name).copied().unwrap_or(0)
    }
}

/// Everything `--report` writes.
#[derive(Clone, Debug, Serialize)]
pub struct RenderReport {
    /// Pipeline CLI name.
    pub pipeline: String,
    /// Scene name or path.
    pub scene: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Worker threads.
    pub threads: usize,
    /// Wall seconds from the scene loaded to the image ready, both passes included.
    pub seconds: f64,
    /// Seconds per stage, summing to `seconds`.
    pub stages: Vec<StageTime>,
    /// Systems in the schedule, in order.
    pub systems: Vec<String>,
    /// Systems left out, with reasons.
    pub left_out: Vec<LeftOut>,
    /// Work systems in the schedule skip (a ray kind not cast), with reasons.
    pub left_out_parts: Vec<LeftOutPart>,
    /// Counters.
    pub counts: BTreeMap<String, u64>,
    /// Convergence history (empty where it does not apply).
    pub convergence: Vec<ConvergencePoint>,
    /// Error against `--reference`, over the whole image.
    pub error: Option<ErrorMetrics>,
    /// Error against `--reference` outside the emitters (their pixels and a 1-pixel ring left
    /// out, [`crate::metrics::compare_outside_emitters`]): the figure to judge a render by,
    /// since the emitters' own pixels dominate the whole-image norm.
    pub error_outside_emitters: Option<ErrorMetrics>,
    /// With `--reference-noise-image` (half the difference of the reference's two halves): the
    /// error outside the emitters with the reference's own noise taken out in quadrature, and
    /// that noise floor ([`crate::metrics::compare_less_noise`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_less_reference_noise: Option<crate::metrics::NoiseAware>,
    /// What the scene needs.
    pub features: SceneFeatures,
    /// The scene had no light and was lit by the default rig (`--no-default-lights` keeps it
    /// black).
    pub default_lights: bool,
    /// Loader warnings (unsupported features).
    pub warnings: Vec<String>,
}
