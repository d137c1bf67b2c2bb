//! A live window on a scene (feature `viewer`: minifb over X11): keys `1`-`6` switch the
//! pipeline, `S` the z-buffer's shading (flat, Gouraud, Phong), `R` resets the camera, the mouse
//! drags the camera around the scene and the wheel zooms; the pipeline and the frame time are
//! drawn at the top-left. The loop's logic is `foley::embed::Viewer` (tested without a window);
//! this file only moves events and pixels between it and the window.
//!
//! `cargo run --release --features viewer --example viewer -- cornell-box --size 384`

use bevy_ecs::prelude::*;
use clap::Parser;
use foley::embed::{Input, Key, Viewer};
use foley::engine::io::load_scene_with;
use foley::pipelines::PipelineName;
use foley::{FoleyError, RenderOptions};
use minifb::{KeyRepeat, MouseButton, MouseMode, Scale, Window, WindowOptions};

/// The viewer's options.
#[derive(Parser, Clone, Debug)]
#[command(about = "A live window drawing a scene with a pipeline of the chapter")]
struct Args {
    /// A built-in scene or a glTF file.
    #[arg(default_value = "cornell-box")]
    scene: String,
    /// The pipeline shown first.
    #[arg(long, default_value = "zbuffer-phong")]
    pipeline: String,
    /// Image side, pixels (the window shows it at twice that).
    #[arg(long, default_value_t = 320, value_parser = clap::value_parser!(u32).range(16..=2048))]
    size: u32,
    /// Pipeline settings, as the CLI's `--set KEY=VALUE` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    settings: Vec<String>,
    /// Close after this many frames (for a screenshot or a smoke test).
    #[arg(long)]
    frames: Option<u64>,
}

/// The viewer's key for a window key.
fn key(k: minifb::Key) -> Option<Key> {
    use minifb::Key as K;
    let digits = [K::Key1, K::Key2, K::Key3, K::Key4, K::Key5, K::Key6];
    match k {
        K::S => Some(Key::Shading),
        K::R => Some(Key::Reset),
        _ => digits
            .iter()
            .position(|d| *d == k)
            .map(|i| Key::Pipeline(i + 1)),
    }
}

fn run(args: &Args) -> Result<(), FoleyError> {
    let mut world = World::new();
    load_scene_with(&mut world, &args.scene, false)?;
    let pipeline: PipelineName = args.pipeline.parse()?;
    let mut options = RenderOptions::new(&args.scene, pipeline);
    options.width = Some(args.size);
    options.height = Some(args.size);
    for kv in &args.settings {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| FoleyError::Usage(format!("--set {kv}: expected KEY=VALUE")))?;
        options.settings.insert(k.to_owned(), v.to_owned());
    }
    let mut viewer = Viewer::new(&mut world, options)?;
    let side = args.size as usize;
    let mut window = Window::new(
        &format!("foley: {}", args.scene),
        side,
        side,
        WindowOptions {
            scale: Scale::X2,
            ..WindowOptions::default()
        },
    )
    .map_err(|e| FoleyError::Usage(format!("cannot open a window: {e}")))?;
    let mut buffer = Vec::new();
    let mut last_mouse: Option<(f32, f32)> = None;
    let mut frames = 0_u64;
    while window.is_open() && !window.is_key_down(minifb::Key::Escape) {
        for k in window.get_keys_pressed(KeyRepeat::No) {
            if let Some(k) = key(k) {
                viewer.handle(Input::Key(k));
            }
        }
        let mouse = window.get_mouse_pos(MouseMode::Discard);
        if window.get_mouse_down(MouseButton::Left) {
            if let (Some((x0, y0)), Some((x1, y1))) = (last_mouse, mouse) {
                viewer.handle(Input::Drag(x1 - x0, y1 - y0));
            }
            last_mouse = mouse;
        } else {
            last_mouse = None;
        }
        if let Some((_, dy)) = window.get_scroll_wheel() {
            viewer.handle(Input::Zoom(dy.signum()));
        }
        viewer.frame(&mut world, &mut buffer)?;
        window
            .update_with_buffer(&buffer, side, side)
            .map_err(|e| FoleyError::Usage(format!("cannot draw the window: {e}")))?;
        frames += 1;
        if args.frames.is_some_and(|n| frames >= n) {
            break;
        }
    }
    Ok(())
}

fn main() {
    if let Err(e) = run(&Args::parse()) {
        eprintln!("viewer: {e}");
        std::process::exit(1);
    }
}
