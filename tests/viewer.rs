//! The viewer's frame loop driven without a window: input events to the orbit and the
//! pipeline, frames into a `u32` buffer with the overlay.

use bevy_ecs::prelude::*;
use foley::RenderOptions;
use foley::embed::{Input, Key, Viewer};
use foley::engine::glam::Vec3;
use foley::engine::io::load_scene;
use foley::engine::scene::{GlobalTransform, Transform};
use foley::pipelines::PipelineName;

const SIDE: u32 = 96;

fn viewer() -> (World, Viewer) {
    let mut world = World::new();
    load_scene(&mut world, "cornell-box").expect("built-in scene");
    let mut options = RenderOptions::new("cornell-box", PipelineName::ZBufferPhong);
    options.width = Some(SIDE);
    options.height = Some(SIDE);
    options
        .settings
        .insert("shadow_map_size".into(), "256".into());
    let viewer = Viewer::new(&mut world, options).expect("viewer");
    (world, viewer)
}

fn eye(world: &World, viewer: &Viewer) -> Vec3 {
    world
        .get::<Transform>(viewer.camera())
        .expect("camera")
        .translation
}

/// The overlay's pixels: exactly the text colour (no rendered pixel of the box is that yellow).
fn overlay_pixels(buffer: &[u32]) -> usize {
    buffer
        .iter()
        .filter(|p| **p == foley::embed::OVERLAY_COLOR)
        .count()
}

#[test]
fn keys_switch_the_pipeline_and_the_shading() {
    let (mut world, mut viewer) = viewer();
    let mut buffer = Vec::new();
    let mut shown = Vec::new();
    for input in [
        Input::Key(Key::Pipeline(6)),
        Input::Key(Key::Pipeline(4)),
        Input::Key(Key::Shading),
        Input::Key(Key::Shading),
        Input::Key(Key::Shading),
        Input::Key(Key::Shading),
        Input::Key(Key::Pipeline(9)),
    ] {
        viewer.handle(input);
        let stats = viewer.frame(&mut world, &mut buffer).expect("frame");
        shown.push(stats.pipeline);
    }
    use PipelineName::*;
    assert_eq!(
        shown,
        [
            RayTrace,
            BspPhong,
            ZBufferFlat,
            ZBufferGouraud,
            ZBufferPhong,
            ZBufferFlat,
            ZBufferFlat
        ],
        "key 9 names no pipeline and keeps the current one"
    );
}

#[test]
fn a_drag_orbits_the_target_at_the_same_distance_and_redraws() {
    let (mut world, mut viewer) = viewer();
    let mut buffer = Vec::new();
    viewer.frame(&mut world, &mut buffer).expect("frame");
    let before = buffer.clone();
    assert_eq!(buffer.len(), (SIDE * SIDE) as usize);
    let lit = buffer.iter().filter(|p| **p & 0x00ff_ffff != 0).count();
    assert!(lit > buffer.len() / 2, "only {lit} pixels lit");
    assert!(overlay_pixels(&buffer) > 50, "no frame time drawn");

    // A still frame: nothing re-done, the same pixels.
    let stats = viewer
        .frame(&mut world, &mut buffer)
        .expect("frame")
        .clone();
    assert_eq!(stats.count("world_batch_rebuilt"), 0);
    assert_eq!(stats.count("shadow_maps_built"), 0);

    let target = viewer.orbit.target;
    let e0 = eye(&world, &viewer);
    let dx = 20.0;
    viewer.handle(Input::Drag(dx, 0.0));
    viewer.frame(&mut world, &mut buffer).expect("frame");
    let e1 = eye(&world, &viewer);
    // Same distance, turned about +Y by dx radians-per-pixel, at the same height.
    assert!((e1.distance(target) - e0.distance(target)).abs() < 1e-4);
    assert!((e1.y - e0.y).abs() < 1e-4);
    let (a, b) = ((e0 - target).with_y(0.0), (e1 - target).with_y(0.0));
    let turned = a.angle_between(b);
    let expected = dx * foley::embed::RADIANS_PER_PIXEL;
    assert!((turned - expected).abs() < 1e-4, "{turned} vs {expected}");
    // The scene follows the mouse: dragging right moves the eye to its left (clockwise seen
    // from above).
    assert!(a.cross(b).y < 0.0);
    // The camera's global transform follows (the orbit writes a world transform).
    let global = world
        .get::<GlobalTransform>(viewer.camera())
        .expect("global");
    assert!(global.translation().distance(e1) < 1e-4);
    let changed = buffer.iter().zip(&before).filter(|(a, b)| a != b).count();
    assert!(changed > buffer.len() / 10, "only {changed} pixels changed");

    // Zoom in, then reset: back where the scene put the camera.
    viewer.handle(Input::Zoom(2.0));
    viewer.frame(&mut world, &mut buffer).expect("frame");
    let e2 = eye(&world, &viewer);
    let ratio = e2.distance(target) / e1.distance(target);
    assert!((ratio - 1.1_f32.powi(-2)).abs() < 1e-4, "{ratio}");
    viewer.handle(Input::Key(Key::Reset));
    viewer.frame(&mut world, &mut buffer).expect("frame");
    assert!(eye(&world, &viewer).distance(e0) < 1e-4);
    // Below the overlay (whose milliseconds differ) the reset view draws the first frame again.
    let below = (foley::embed::OVERLAY_ROWS * SIDE) as usize;
    assert_eq!(
        buffer[below..],
        before[below..],
        "the reset view drew another image"
    );
}
