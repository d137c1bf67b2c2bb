//! `FoleyPlugin`: a pipeline of the chapter as part of a `bevy_app` App's frame (feature
//! `plugin`). The App's own systems change the world in `Update`; the pipeline's schedule runs
//! after `PostUpdate`, in its own [`FoleyRender`] schedule, and the image is in the camera's
//! [`Framebuffer`](foley_engine::scene::Framebuffer).

use bevy_app::{App, MainScheduleOrder, Plugin, PostUpdate};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleLabel;
use foley_pipelines::PipelineName;

use crate::RenderOptions;
use crate::embed::{FrameStats, Renderer};

/// The schedule the plugin renders in, run by `Main` right after `PostUpdate`.
#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
pub struct FoleyRender;

/// Adds [`FoleyRender`] (one system, [`render_frame`]) to the App's main schedule order, and
/// the [`FoleyPipeline`] and [`FoleyFrame`] resources. The scene is the App's: spawn or load it
/// in `Startup` (e.g. with [`load_scene`](foley_engine::io::load_scene)); the renderer is
/// prepared on the first frame, once it is there.
pub struct FoleyPlugin {
    /// The render options (pipeline, size, `--set` keys); `scene` names the scene in messages.
    pub options: RenderOptions,
}

impl FoleyPlugin {
    /// The plugin for `pipeline` with the default options at the camera's own size.
    #[must_use]
    pub fn new(pipeline: PipelineName) -> Self {
        Self {
            options: RenderOptions::new("app", pipeline),
        }
    }
}

/// The pipeline to draw with: set it to switch from the next frame on.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
pub struct FoleyPipeline(pub PipelineName);

/// The last frame: its stats (camera, seconds, counts), or why it failed.
#[derive(Resource, Clone, Debug, Default)]
pub struct FoleyFrame {
    /// The last frame rendered.
    pub stats: Option<FrameStats>,
    /// The error that stopped the last frame (the App keeps running; the image is stale).
    pub error: Option<String>,
    /// Frames rendered.
    pub frames: u64,
}

/// The renderer's options until the first frame prepares it.
#[derive(Resource)]
struct FoleyOptions(RenderOptions);

/// The prepared renderer.
#[derive(Resource)]
struct FoleyRenderer(Renderer);

impl Plugin for FoleyPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(FoleyPipeline(self.options.pipeline))
            .insert_resource(FoleyOptions(self.options.clone()))
            .init_resource::<FoleyFrame>()
            .init_schedule(FoleyRender)
            .add_systems(FoleyRender, render_frame);
        app.world_mut()
            .resource_mut::<MainScheduleOrder>()
            .insert_after(PostUpdate, FoleyRender);
    }
}

/// Renders one frame with the [`FoleyPipeline`] (switched when the resource changed) and
/// records it in [`FoleyFrame`]. Exclusive: the pipeline's own schedule runs on the world.
pub fn render_frame(world: &mut World) {
    if !world.contains_resource::<FoleyRenderer>() {
        let Some(FoleyOptions(options)) = world.remove_resource::<FoleyOptions>() else {
            return;
        };
        match Renderer::new(world, options) {
            Ok(renderer) => world.insert_resource(FoleyRenderer(renderer)),
            Err(e) => {
                world.resource_mut::<FoleyFrame>().error = Some(e.to_string());
                return;
            }
        }
    }
    let pipeline = world.resource_ref::<FoleyPipeline>();
    let switch = pipeline.is_changed().then_some(pipeline.0);
    let result = world.resource_scope(|world, mut renderer: Mut<FoleyRenderer>| {
        if let Some(p) = switch {
            renderer.0.set_pipeline(p);
        }
        renderer.0.render(world)
    });
    let mut frame = world.resource_mut::<FoleyFrame>();
    match result {
        Ok(stats) => {
            frame.stats = Some(stats);
            frame.error = None;
            frame.frames += 1;
        }
        Err(e) => frame.error = Some(e.to_string()),
    }
}
