//! The physically based reference `foley compare` measures the pipelines against (issue 13): a
//! path tracer over the project's world batch and BVH (see [`path`] for what it models), run in
//! progressive passes with its own noise estimate ([`progressive`]), and the mask of the pixels
//! the emitters cover ([`emitter_mask`]).

pub mod emitter_mask;
pub mod emitters;
pub mod path;
pub mod progressive;
pub mod rng;

use foley_engine::accel::SceneBvh;
use foley_engine::batch::WorldBatch;
use foley_engine::glam::Vec3;
use foley_engine::lighting::sources::LightSource;
use foley_engine::scene::View;

pub use emitter_mask::emitter_mask;
pub use progressive::{ReferenceImage, ReferenceSettings, ReferenceStats, render_reference};

use crate::PipelineError;
use crate::ray_trace::primary::PrimaryRays;
use emitters::Emitters;
use path::PathScene;

/// Bumped whenever the estimator changes what it converges to or how it samples, so cached
/// references of an older version are not reused.
pub const REFERENCE_VERSION: u32 = 1;

/// What the reference renders from: the world batch, the lights and the view as a pipeline's
/// run left them.
pub struct ReferenceInput<'a> {
    /// Triangles and materials.
    pub batch: &'a WorldBatch,
    /// Point, directional and Warn lights.
    pub punctual: &'a [LightSource],
    /// The chapter's `I_a`.
    pub ambient: Vec3,
    /// The camera's view.
    pub view: &'a View,
    /// Image size.
    pub size: (u32, u32),
}

/// The reference image and the emitter mask of `input`; an error when there is nothing the
/// estimator could converge on (no triangle, no light, or a non-finite value in the scene).
pub fn reference_of(
    input: &ReferenceInput<'_>,
    settings: &ReferenceSettings,
) -> Result<(ReferenceImage, Vec<bool>), PipelineError> {
    let batch = input.batch;
    if batch.triangles.is_empty() {
        return Err(PipelineError::Scene(
            "reference: the scene has no triangles to trace".to_owned(),
        ));
    }
    let emitters = Emitters::of(batch);
    if emitters.is_empty() && input.punctual.is_empty() && input.ambient.max_element() <= 0.0 {
        return Err(PipelineError::Scene(
            "reference: the scene has no light (no emitter, no punctual light, ambient 0)"
                .to_owned(),
        ));
    }
    if let Some(p) = batch.positions.iter().find(|p| !p.is_finite()) {
        return Err(PipelineError::Scene(format!(
            "reference: vertex position {p} is not finite"
        )));
    }
    if !(settings.seconds.is_finite() && settings.seconds > 0.0) {
        return Err(PipelineError::Scene(format!(
            "--reference-seconds {}: must be a positive number of seconds",
            settings.seconds
        )));
    }
    let (lo, hi) = batch
        .positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let bvh = SceneBvh::build(batch);
    let scene = PathScene {
        batch,
        bvh: &bvh,
        emitters,
        punctual: input.punctual,
        ambient: input.ambient,
        eps: 1e-5 * (hi - lo).max_element().max(1e-6),
    };
    let primary = PrimaryRays::new(input.view);
    let image = render_reference(&scene, &primary, input.size, settings);
    if let Some(c) = image.color.iter().find(|c| !c.is_finite()) {
        return Err(PipelineError::Scene(format!(
            "reference: a pixel came out {c} (a material reflecting more than it receives?)"
        )));
    }
    let mask = emitter_mask(batch, &bvh, &primary, input.size);
    Ok((image, mask))
}
