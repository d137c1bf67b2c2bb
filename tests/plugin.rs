//! `FoleyPlugin` in a `bevy_app` App (feature `plugin`): the scene loaded in `Startup`, the
//! App's system moving the camera in `Update`, the pipeline's image in the camera's
//! framebuffer after each `App::update`.

use bevy_app::{App, Startup, Update};
use bevy_ecs::prelude::*;
use foley::engine::glam::Vec3;
use foley::engine::io::load_scene;
use foley::engine::scene::{Camera, Framebuffer, Transform};
use foley::pipelines::PipelineName;
use foley::plugin::{FoleyFrame, FoleyPipeline, FoleyPlugin};

/// How far the App's camera system moves the camera this frame, metres along +X.
#[derive(Resource, Default)]
struct Nudge(f32);

fn load_cornell_box(world: &mut World) {
    load_scene(world, "cornell-box").expect("the built-in scene loads");
}

fn nudge_camera(mut nudge: ResMut<Nudge>, mut cameras: Query<&mut Transform, With<Camera>>) {
    if nudge.0 != 0.0 {
        for mut t in &mut cameras {
            t.translation += Vec3::X * nudge.0;
        }
        nudge.0 = 0.0;
    }
}

fn app(pipeline: PipelineName) -> App {
    let mut plugin = FoleyPlugin::new(pipeline);
    plugin.options.width = Some(48);
    plugin.options.height = Some(48);
    plugin
        .options
        .settings
        .insert("shadow_map_size".into(), "256".into());
    let mut app = App::new();
    app.add_plugins(plugin)
        .init_resource::<Nudge>()
        .add_systems(Startup, load_cornell_box)
        .add_systems(Update, nudge_camera);
    app
}

/// The image after the last update, and its frame's counts.
fn image(app: &mut App) -> (Vec<Vec3>, FoleyFrame) {
    let frame = app.world().resource::<FoleyFrame>().clone();
    assert_eq!(frame.error, None);
    let stats = frame.stats.as_ref().expect("a frame was rendered");
    let fb = app
        .world()
        .get::<Framebuffer>(stats.camera)
        .expect("the camera has a framebuffer");
    assert_eq!((fb.width, fb.height), (48, 48));
    (fb.color.clone(), frame)
}

fn mean(image: &[Vec3]) -> f32 {
    image.iter().map(|c| c.element_sum()).sum::<f32>() / (3 * image.len()) as f32
}

/// Relative L2 difference of two images.
fn rel_l2(a: &[Vec3], b: &[Vec3]) -> f32 {
    let d: f32 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x - *y).length_squared())
        .sum();
    let n: f32 = b.iter().map(|y| y.length_squared()).sum();
    (d / n).sqrt()
}

#[test]
fn an_app_renders_each_frame_and_follows_the_camera() {
    let mut app = app(PipelineName::ZBufferPhong);
    app.update();
    let (first, frame) = image(&mut app);
    assert_eq!(frame.frames, 1);
    assert!(mean(&first) > 0.02, "black image: mean {}", mean(&first));
    assert!(first.iter().all(|c| c.is_finite()));

    // Nothing changed: the frame reuses the world batch and draws the same image.
    app.update();
    let (still, frame) = image(&mut app);
    let stats = frame.stats.expect("stats");
    assert_eq!(frame.frames, 2);
    assert_eq!(stats.count("world_batch_rebuilt"), 0);
    assert_eq!(stats.count("shadow_maps_built"), 0);
    assert_eq!(still, first, "an unchanged frame drew a different image");

    // The App's system moves the camera in Update: the plugin's frame, after it, shows it.
    app.world_mut().resource_mut::<Nudge>().0 = 0.3;
    app.update();
    let (moved, frame) = image(&mut app);
    let stats = frame.stats.expect("stats");
    assert_eq!(stats.count("world_batch_rebuilt"), 0, "only the view moved");
    let d = rel_l2(&moved, &first);
    assert!(d > 0.01, "the camera moved but the image changed by {d}");
}

#[test]
fn setting_the_pipeline_resource_switches_the_next_frame() {
    let mut app = app(PipelineName::ZBufferGouraud);
    app.update();
    let (_, frame) = image(&mut app);
    assert_eq!(
        frame.stats.expect("stats").pipeline,
        PipelineName::ZBufferGouraud
    );
    app.world_mut().resource_mut::<FoleyPipeline>().0 = PipelineName::RayTrace;
    app.update();
    let (traced, frame) = image(&mut app);
    let stats = frame.stats.expect("stats");
    assert_eq!(stats.pipeline, PipelineName::RayTrace);
    assert!(stats.schedule_built);
    assert_eq!(
        stats.count("bvh_rebuilt"),
        1,
        "the first traced frame builds its BVH"
    );
    assert!(mean(&traced) > 0.02, "black image: mean {}", mean(&traced));
    // Back to Gouraud: its schedule is kept, not assembled again.
    app.world_mut().resource_mut::<FoleyPipeline>().0 = PipelineName::ZBufferGouraud;
    app.update();
    let (_, frame) = image(&mut app);
    let stats = frame.stats.expect("stats");
    assert_eq!(stats.pipeline, PipelineName::ZBufferGouraud);
    assert!(!stats.schedule_built);
}
