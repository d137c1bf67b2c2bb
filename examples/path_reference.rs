//! The physically based reference (`foley_pipelines::reference`, what `foley compare` measures
//! against) of a scene, written as EXR (or PFM), and the radiosity image at the same size
//! measured against it, over the whole image and outside the emitters.
//!
//! `cargo run --release --example path_reference -- [SCENE] [--size N] [--seconds S]
//!  [--noise X] [--out ref.exr] [--set KEY=VALUE ...]` (defaults: cornell-box, 64, 60 s, 0.002,
//! /tmp/path_reference.exr; `--set` goes to the radiosity render, which runs at 256 spp since
//! the reference is box-filtered).

use foley::engine::io::image_io::write_image;
use foley::engine::metrics::{compare, compare_masked};
use foley::engine::scene::Framebuffer;
use foley::pipelines::PipelineName;
use foley::pipelines::reference::ReferenceSettings;
use foley::reference::{ReferenceOptions, reference};
use foley::{RenderOptions, render};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut scene = "cornell-box".to_owned();
    let mut size = 64u32;
    let mut settings = ReferenceSettings {
        seconds: 60.0,
        target_noise: 0.002,
        ..ReferenceSettings::default()
    };
    let mut out = std::path::PathBuf::from("/tmp/path_reference.exr");
    let mut sets = Vec::new();
    let mut i = 0;
    while i < args.len() {
        let value = || args.get(i + 1).cloned().expect("a value after the flag");
        match args[i].as_str() {
            "--size" => size = value().parse().expect("--size N"),
            "--seconds" => settings.seconds = value().parse().expect("--seconds S"),
            "--noise" => settings.target_noise = value().parse().expect("--noise X"),
            "--out" => out = value().into(),
            "--set" => sets.push(value()),
            s => {
                scene = s.to_owned();
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    let r = reference(&ReferenceOptions {
        scene: scene.clone(),
        width: Some(size),
        height: Some(size),
        threads: None,
        settings,
        cache: None,
    })
    .expect("the reference renders");
    let s = &r.image.stats;
    let fb = Framebuffer {
        width: size,
        height: size,
        color: r.image.color.clone(),
        display: Vec::new(),
    };
    write_image(&out, &fb).expect("write the reference (.exr or .pfm)");
    println!(
        "path reference: {scene} {size}x{size}, {} spp in {} passes, {:.1} s on {} threads \
         (stopped by {}), relative noise {:.4} -> {}",
        s.spp,
        s.passes,
        s.seconds,
        rayon::current_num_threads(),
        s.stopped_by,
        s.relative_noise,
        out.display()
    );
    let mut o = RenderOptions::new(&scene, PipelineName::Radiosity);
    o.width = Some(size);
    o.height = Some(size);
    o.spp = 256;
    for kv in &sets {
        let (k, v) = kv.split_once('=').expect("--set KEY=VALUE");
        o.settings.insert(k.to_owned(), v.to_owned());
    }
    let rad = render(&o).expect("radiosity renders");
    let color = &rad.framebuffer().color;
    let keep: Vec<bool> = r.mask.iter().map(|m| !m).collect();
    println!(
        "radiosity ({} patches, 256 spp, {:.3} s): rel L2 {:.4} (whole image), {:.4} (outside the emitters)",
        rad.report.counts.get("patches").copied().unwrap_or(0),
        rad.report.seconds,
        compare(color, &fb.color).rel_l2,
        compare_masked(color, &fb.color, &keep).rel_l2
    );
}
