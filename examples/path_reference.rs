//! The physically based reference (`foley_pipelines::reference`, what `foley compare` measures
//! against) of a scene, written as EXR (or PFM), and the radiosity image at the same size
//! measured against it, over the whole image and outside the emitters.
//!
//! `cargo run --release --example path_reference -- [SCENE] [--size N] [--seconds S]
//!  [--noise X] [--spp N] [--seed K] [--halves] [--out ref.exr] [--no-radiosity]
//!  [--set KEY=VALUE ...]` (defaults: cornell-box, 64, 60 s, 0.002, /tmp/path_reference.exr;
//! `--set` goes to the radiosity render, which runs at 256 spp since the reference is
//! box-filtered).
//!
//! `--halves` renders two independent references (seeds K and K + 1, each with the budget and
//! `--spp`), writes them beside OUT as `STEM_a.EXT` and `STEM_b.EXT`, their mean as OUT and half
//! their difference `(A - B) / 2` as `STEM_noise.EXT`: the mean's own error has the same
//! distribution as that difference, so the difference is a sample of the reference's noise
//! (what `foley render --reference-noise-image` takes out). It prints that noise floor, rel L2 of
//! `(A - B) / 2` against the mean, outside the emitters and over the whole image.

use std::path::{Path, PathBuf};

use foley::engine::glam::Vec3;
use foley::engine::io::image_io::write_image;
use foley::engine::metrics::{compare, compare_masked};
use foley::engine::scene::Framebuffer;
use foley::pipelines::PipelineName;
use foley::pipelines::reference::ReferenceSettings;
use foley::reference::{Reference, ReferenceOptions, reference};
use foley::{RenderOptions, render};

#[derive(clap::Parser)]
struct Args {
    /// Scene path or built-in name.
    #[arg(default_value = "cornell-box")]
    scene: String,
    /// Image width and height.
    #[arg(long, default_value_t = 64)]
    size: u32,
    /// Wall-seconds budget (of each half with `--halves`).
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// Relative noise (whole image) at which a reference stops early.
    #[arg(long, default_value_t = 0.002)]
    noise: f64,
    /// Most samples per pixel (of each half); a power of two times 4 is reached exactly.
    #[arg(long)]
    spp: Option<u32>,
    /// Seed of the samples (the second half takes seed + 1).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Two independent halves, their mean and half their difference (see the module text).
    #[arg(long)]
    halves: bool,
    /// Where to write the reference (.exr or .pfm).
    #[arg(long, default_value = "/tmp/path_reference.exr")]
    out: PathBuf,
    /// Two halves already rendered (as `--halves` wrote them): read them instead of rendering,
    /// and write the mean and noise as `--halves` does (to OUT's format, e.g. .pfm).
    #[arg(long, num_args = 2, value_names = ["A", "B"])]
    halves_from: Vec<PathBuf>,
    /// Skip the radiosity render and its comparison.
    #[arg(long)]
    no_radiosity: bool,
    /// KEY=VALUE settings of the radiosity render.
    #[arg(long = "set")]
    sets: Vec<String>,
}

/// `dir/STEM_suffix.EXT` beside `out`.
fn beside(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or("reference".into(), |s| s.to_string_lossy());
    let ext = out
        .extension()
        .map_or("exr".into(), |e| e.to_string_lossy());
    out.with_file_name(format!("{stem}_{suffix}.{ext}"))
}

fn write(path: &Path, size: u32, color: Vec<Vec3>) {
    let fb = Framebuffer {
        width: size,
        height: size,
        color,
        display: Vec::new(),
    };
    write_image(path, &fb).expect("write the reference (.exr or .pfm)");
}

fn render_one(args: &Args, seed: u64) -> Reference {
    let mut settings = ReferenceSettings {
        seconds: args.seconds,
        target_noise: args.noise,
        seed,
        ..ReferenceSettings::default()
    };
    if let Some(spp) = args.spp {
        settings.max_spp = spp.max(2);
    }
    let r = reference(&ReferenceOptions {
        scene: args.scene.clone(),
        width: Some(args.size),
        height: Some(args.size),
        threads: None,
        settings,
        cache: None,
    })
    .expect("the reference renders");
    let s = &r.image.stats;
    println!(
        "path reference: {} {}x{}, seed {seed}, {} spp in {} passes, {:.1} s on {} threads \
         (stopped by {}), relative noise {:.4} (whole image, from the sample variance)",
        args.scene,
        args.size,
        args.size,
        s.spp,
        s.passes,
        s.seconds,
        rayon::current_num_threads(),
        s.stopped_by,
        s.relative_noise,
    );
    r
}

/// The pixels outside the emitters and their 1-pixel ring at `size`, as `foley render
/// --reference` takes them (the emitters seen by the pixels' centre rays).
fn outside_emitters(args: &Args) -> Vec<bool> {
    let prepared = foley::reference::prepare(&args.scene, (Some(args.size), Some(args.size)), None)
        .expect("the scene loads");
    let world = &prepared.world;
    let emitter = foley::pipelines::emitter_pixels::emitter_pixels(
        world.resource::<foley::engine::batch::WorldBatch>(),
        world.resource::<foley::engine::scene::View>(),
    );
    foley::engine::metrics::outside_emitters(
        &emitter,
        args.size,
        foley::engine::metrics::EMITTER_RING,
    )
}

fn main() {
    let args: Args = clap::Parser::parse();
    let (color, keep) = if args.halves || !args.halves_from.is_empty() {
        let (a, b) = if let [a, b] = args.halves_from.as_slice() {
            let read = |p: &Path| {
                let (w, h, c) = foley::engine::io::image_io::read_exr(p).expect("a half reads");
                assert_eq!(
                    (w, h),
                    (args.size, args.size),
                    "{}: not --size",
                    p.display()
                );
                c
            };
            (read(a), read(b))
        } else {
            let a = render_one(&args, args.seed);
            let b = render_one(&args, args.seed + 1);
            write(&beside(&args.out, "a"), args.size, a.image.color.clone());
            write(&beside(&args.out, "b"), args.size, b.image.color.clone());
            (a.image.color, b.image.color)
        };
        // The pixels `foley render --reference` measures outside the emitters.
        let keep = outside_emitters(&args);
        let mean: Vec<Vec3> = a.iter().zip(&b).map(|(x, y)| (*x + *y) * 0.5).collect();
        let noise: Vec<Vec3> = a.iter().zip(&b).map(|(x, y)| (*x - *y) * 0.5).collect();
        // Half the difference against zero: its norm over the mean's is the noise floor.
        let zero = vec![Vec3::ZERO; noise.len()];
        let norm = |mask: Option<&[bool]>| {
            let n = mask.map_or_else(
                || compare(&noise, &zero),
                |m| compare_masked(&noise, &zero, m),
            );
            let m = mask.map_or_else(
                || compare(&mean, &zero),
                |m| compare_masked(&mean, &zero, m),
            );
            n.rmse / m.rmse
        };
        println!(
            "noise floor of the mean, rel L2 of (A - B) / 2: {:.4} outside the emitters, {:.4} \
             whole image",
            norm(Some(&keep)),
            norm(None)
        );
        write(&beside(&args.out, "noise"), args.size, noise);
        (mean, keep)
    } else {
        let r = render_one(&args, args.seed);
        let keep = r.mask.iter().map(|m| !m).collect();
        (r.image.color, keep)
    };
    write(&args.out, args.size, color.clone());
    println!("wrote {}", args.out.display());
    if args.no_radiosity {
        return;
    }
    let mut o = RenderOptions::new(&args.scene, PipelineName::Radiosity);
    o.width = Some(args.size);
    o.height = Some(args.size);
    o.spp = 256;
    for kv in &args.sets {
        let (k, v) = kv.split_once('=').expect("--set KEY=VALUE");
        o.settings.insert(k.to_owned(), v.to_owned());
    }
    let rad = render(&o).expect("radiosity renders");
    let image = &rad.framebuffer().color;
    println!(
        "radiosity ({} patches, 256 spp, {:.3} s): rel L2 {:.4} (whole image), {:.4} (outside the emitters)",
        rad.report.counts.get("patches").copied().unwrap_or(0),
        rad.report.seconds,
        compare(image, &color).rel_l2,
        compare_masked(image, &color, &keep).rel_l2
    );
}
