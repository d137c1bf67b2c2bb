//! A pipeline run once per frame over a world the program owns (a game's): the schedule is
//! assembled once per pipeline and reused, rebuilt only when the scene's features change, so
//! each frame costs only the work bevy's change detection says is stale.

use std::collections::HashMap;
use std::time::Instant;

use bevy_ecs::prelude::*;
use foley_engine::features::{SceneFeatures, scene_features};
use foley_engine::memory::MemoryLimit;
use foley_engine::recipe::Recipe;
use foley_engine::report::{Convergence, RenderCounts};
use foley_engine::scene::default_lights::spawn_default_lights;
use foley_engine::scene::precision::check_camera_frames;
use foley_engine::scene::radiometry::{check_radiometry, first_non_finite};
use foley_engine::scene::{Ambient, Framebuffer, View};
use foley_pipelines::{PipelineError, PipelineName, build_recipe, configure, prepare_world};

use super::FrameStats;
use crate::render::{apply_options, validate};
use crate::{FoleyError, RenderOptions};

/// One pipeline's schedule and the features it was assembled for.
struct Assembled {
    features: SceneFeatures,
    recipe: Recipe,
}

/// Renders frames of a world the caller keeps and changes between frames.
///
/// [`Renderer::new`] applies the options to the world once (image size, `--set` keys, the
/// default light rig for an unlit scene); [`Renderer::render`] runs the current pipeline's
/// schedule. Each pipeline's schedule is kept after its first frame, so switching back and forth
/// costs no rebuild, and its systems' change ticks survive: a system that did not run for a while
/// sees everything that changed since it last ran.
///
/// The caller ends each frame with `world.clear_trackers()`, as `bevy_app` does after its
/// schedules, so removed-component messages do not pile up.
pub struct Renderer {
    options: RenderOptions,
    assembled: HashMap<PipelineName, Assembled>,
    pool: Option<rayon::ThreadPool>,
    default_lights: bool,
}

impl Renderer {
    /// Prepares `world` (holding a scene, loaded or built by hand) for `options.pipeline`.
    /// `options.scene` names the scene in messages; `reference`, `progressive` and
    /// `time_budget` are not used here (a frame loop has no reference image).
    ///
    /// # Errors
    /// Options out of range, a light or material that would overflow the image, a singular
    /// camera frame, or a scene over the memory limit: one message naming the value.
    pub fn new(world: &mut World, options: RenderOptions) -> Result<Self, FoleyError> {
        validate_for(&options, options.pipeline)?;
        apply_options(world, &options)?;
        let scene = options.scene.clone();
        check_camera_frames(world).map_err(|m| FoleyError::Usage(format!("{scene}: {m}")))?;
        if !world.contains_resource::<MemoryLimit>() {
            let limit = options
                .max_memory
                .map_or_else(MemoryLimit::detect, |bytes| MemoryLimit { bytes });
            world.insert_resource(limit);
        }
        let features = scene_features(world);
        let ambient = world
            .get_resource::<Ambient>()
            .map_or(0.0, |a| a.0.max_element());
        let unlit = features.punctual_lights() == 0 && !features.emissive && ambient <= 0.0;
        let default_lights = unlit && options.default_lights;
        if default_lights {
            spawn_default_lights(world);
        }
        prepare_world(world);
        let pool = options
            .threads
            .map(|n| rayon::ThreadPoolBuilder::new().num_threads(n).build())
            .transpose()
            .map_err(|e| FoleyError::Usage(format!("--threads: {e}")))?;
        Ok(Self {
            options,
            assembled: HashMap::new(),
            pool,
            default_lights,
        })
    }

    /// The pipeline the next frame runs.
    #[must_use]
    pub fn pipeline(&self) -> PipelineName {
        self.options.pipeline
    }

    /// Switches the pipeline from the next frame on (its `--set` keys are checked then).
    pub fn set_pipeline(&mut self, pipeline: PipelineName) {
        self.options.pipeline = pipeline;
    }

    /// Whether [`Renderer::new`] spawned the default light rig (the scene had no light).
    #[must_use]
    pub fn default_lights(&self) -> bool {
        self.default_lights
    }

    /// Renders one frame of `world` with the current pipeline into the camera's
    /// [`Framebuffer`].
    ///
    /// # Errors
    /// The pipeline refuses the scene or a `--set` key, a light or material spawned since the
    /// last schedule was assembled would overflow the image, or the frame has a non-finite
    /// pixel.
    pub fn render(&mut self, world: &mut World) -> Result<FrameStats, FoleyError> {
        let started = Instant::now();
        let pipeline = self.options.pipeline;
        let features = scene_features(world);
        let stale = self
            .assembled
            .get(&pipeline)
            .is_none_or(|a| a.features != features);
        if stale {
            self.assemble(world, pipeline, features)?;
        }
        let assembled = self.assembled.get_mut(&pipeline).expect("assembled above");
        // Counts describe this frame only, and the convergence history this frame's solve: the
        // bookkeeping is not a change any system reacts to.
        world
            .resource_mut::<RenderCounts>()
            .bypass_change_detection()
            .0
            .clear();
        {
            let mut convergence = world.resource_mut::<Convergence>();
            let convergence = convergence.bypass_change_detection();
            convergence.started = started;
            convergence.points.clear();
        }
        match &self.pool {
            Some(pool) => pool.install(|| assembled.recipe.run(world)),
            None => assembled.recipe.run(world),
        }
        let seconds = started.elapsed().as_secs_f64();
        let scene = &self.options.scene;
        if let Some(why) = world
            .get_resource::<foley_pipelines::radiosity::RadiositySolution>()
            .and_then(|s| s.refused.clone())
            .filter(|_| pipeline == PipelineName::Radiosity)
        {
            return Err(PipelineError::Scene(format!("{scene}: {why}")).into());
        }
        let camera = world
            .resource::<View>()
            .camera
            .ok_or_else(|| FoleyError::Usage(format!("{scene}: the scene has no camera")))?;
        let fb = world
            .get::<Framebuffer>(camera)
            .expect("a rendered camera has a framebuffer");
        if let Some((x, y, value)) = first_non_finite(&fb.color, fb.width) {
            return Err(FoleyError::Usage(format!(
                "{scene}: {pipeline} produced a non-finite pixel ({x}, {y}) = {value}"
            )));
        }
        Ok(FrameStats {
            pipeline,
            camera,
            seconds,
            schedule_built: stale,
            systems: assembled.recipe.systems.len(),
            left_out: assembled.recipe.left_out.len(),
            counts: world.resource::<RenderCounts>().0.clone(),
        })
    }

    /// Assembles `pipeline`'s schedule for `features` (first use, or the features changed).
    fn assemble(
        &mut self,
        world: &mut World,
        pipeline: PipelineName,
        features: SceneFeatures,
    ) -> Result<(), FoleyError> {
        let scene = &self.options.scene;
        // What the game spawned since the last check is validated with the new schedule.
        check_radiometry(world).map_err(|m| FoleyError::Usage(format!("{scene}: {m}")))?;
        validate_for(&self.options, pipeline)?;
        let mut recipe = build_recipe(pipeline, &features)?;
        if world.get_resource::<SceneFeatures>() != Some(&features) {
            world.insert_resource(features.clone());
        }
        configure(pipeline, world).map_err(|e| match e {
            PipelineError::Scene(m) => PipelineError::Scene(format!("{scene}: {m}")),
            other => other,
        })?;
        recipe
            .schedule
            .initialize(world)
            .map_err(|e| FoleyError::Usage(format!("schedule of {pipeline}: {e}")))?;
        self.assembled
            .insert(pipeline, Assembled { features, recipe });
        Ok(())
    }
}

/// Checks `options` for `pipeline`: a `--set` key is accepted if some pipeline reads it (a
/// frame loop switches pipelines with one set of keys), and checked by those that read it.
fn validate_for(options: &RenderOptions, pipeline: PipelineName) -> Result<(), FoleyError> {
    let alone = |p: PipelineName, key: &String, value: &String| {
        let mut one = options.clone();
        one.pipeline = p;
        one.settings = [(key.clone(), value.clone())].into();
        validate(&one).is_ok()
    };
    let mut own = options.clone();
    own.pipeline = pipeline;
    own.settings
        .retain(|k, v| alone(pipeline, k, v) || PipelineName::ALL.iter().all(|p| !alone(*p, k, v)));
    validate(&own)
}
