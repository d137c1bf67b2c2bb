//! The `foley` command line (DESIGN 7).

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use foley::engine::io::{image_io, output_file};
use foley::pipelines::PipelineName;
use foley::{FoleyError, RenderOptions, render};

#[derive(Parser)]
#[command(
    name = "foley",
    version,
    about = "The illumination-and-shading chapter of Foley, van Dam, Feiner & Hughes"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene with one pipeline.
    Render(RenderArgs),
    /// Render a scene with every pipeline at several quality levels: images, a side-by-side
    /// sheet, report.json and an error-against-run-time plot (error_vs_time.svg).
    Compare(CompareArgs),
    /// Run a benchmark suite (a JSON file of cases): median times, stage times, counts and
    /// errors in OUT/bench.json, compared with a baseline bench.json (exit code 3 on a
    /// regression beyond the suite's tolerance).
    Bench(BenchArgs),
}

#[derive(Parser)]
struct BenchArgs {
    /// The suite file (JSON: name, repeats, tolerance, cases).
    #[arg(long)]
    suite: PathBuf,
    /// Output folder (bench.json).
    #[arg(long, default_value = "bench")]
    out: PathBuf,
    /// An earlier bench.json to compare against.
    #[arg(long)]
    baseline: Option<PathBuf>,
}

/// Exit code of `foley bench` when a case regressed.
const EXIT_REGRESSION: u8 = 3;

fn run_bench(args: BenchArgs) -> Result<ExitCode, FoleyError> {
    let suite = foley::bench::read_suite(&args.suite)?;
    let baseline = args
        .baseline
        .as_deref()
        .map(foley::bench::read_baseline)
        .transpose()?;
    std::fs::create_dir_all(&args.out)
        .map_err(|e| FoleyError::Usage(format!("{}: cannot create: {e}", args.out.display())))?;
    let terminal = std::io::stderr().is_terminal();
    let report = foley::bench::run_suite(&suite, &args.suite, baseline.as_ref(), |c| {
        if terminal {
            let ratio = c
                .ratio
                .map_or(String::new(), |r| format!("  x{r:.3} of baseline"));
            eprintln!(
                "{:>24}: {:9.2} ms median of {}{ratio}",
                c.name,
                c.median_seconds * 1e3,
                c.repeats
            );
        }
    })?;
    let path = args.out.join("bench.json");
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    std::fs::write(&path, json)
        .map_err(|e| FoleyError::Usage(format!("{}: cannot write: {e}", path.display())))?;
    for name in &report.regressions {
        eprintln!(
            "regression: {name} is more than {:.0} % slower than the baseline",
            report.tolerance * 100.0
        );
    }
    Ok(if report.regressions.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_REGRESSION)
    })
}

#[derive(Parser)]
struct CompareArgs {
    /// A .gltf/.glb file or a built-in scene.
    #[arg(default_value = "cornell-box")]
    scene: String,
    /// Linear EXR (or PFM) reference (default: the path-traced reference).
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "compare")]
    out: PathBuf,
    /// Image width in pixels.
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels.
    #[arg(long)]
    height: Option<u32>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Wall-seconds budget of the path-traced reference.
    #[arg(long, default_value_t = 30.0)]
    reference_seconds: f64,
    /// Relative noise at which the reference stops early.
    #[arg(long, default_value_t = 0.005)]
    reference_noise: f64,
    /// Seed of the reference's samples.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Reference cache folder (default: foley-reference-cache in the OS temp folder).
    #[arg(long)]
    cache: Option<PathBuf>,
    /// Rungs of each pipeline's quality ladder to run (1 to 4).
    #[arg(long, default_value_t = foley::compare::LEVELS)]
    levels: usize,
}

fn run_compare(args: CompareArgs) -> Result<(), FoleyError> {
    let mut opts = foley::compare::CompareOptions::new(&args.scene);
    opts.reference = args.reference;
    opts.out.clone_from(&args.out);
    opts.width = args.width;
    opts.height = args.height;
    opts.threads = args.threads;
    opts.reference_settings.seconds = args.reference_seconds;
    opts.reference_settings.target_noise = args.reference_noise;
    opts.reference_settings.seed = args.seed;
    if let Some(dir) = args.cache {
        opts.cache = Some(dir);
    }
    opts.levels = args.levels;
    opts.progress = std::io::stderr().is_terminal();
    let report = foley::compare::compare(&opts)?;
    if std::io::stderr().is_terminal() {
        eprintln!("reference: {}", report.reference.source);
        for f in &report.floors {
            eprintln!(
                "{:>16} floor: {:.4} outside emitters ({:.4} whole image) at {}",
                f.pipeline, f.rel_l2_outside_emitters, f.rel_l2, f.setting
            );
        }
        for f in &report.failures {
            eprintln!("{:>16} not rendered: {}", f.pipeline, f.reason);
        }
        eprintln!("-> {}", args.out.display());
    }
    Ok(())
}

#[derive(Parser)]
struct RenderArgs {
    /// A .gltf/.glb file or a built-in scene (cornell-box, phong-spheres, warn-lights, glass-and-mirror).
    #[arg(default_value = "cornell-box")]
    scene: String,
    /// zbuffer-flat, zbuffer-gouraud, zbuffer-phong, bsp-phong, radiosity, raytrace.
    #[arg(long, default_value = "zbuffer-phong")]
    pipeline: String,
    /// Output image: .png (sRGB after overflow control) or .exr (linear radiance).
    #[arg(short, long, default_value = "out.png")]
    output: PathBuf,
    /// Image width in pixels (default: the camera's, 512).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (default: from the camera's aspect).
    #[arg(long)]
    height: Option<u32>,
    /// Samples per pixel (stratified jitter when > 1).
    #[arg(long, default_value_t = 1)]
    spp: u32,
    /// Seed of the per-pixel jitter.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Write the report JSON here.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Linear EXR (or PFM) reference: the report gets RMSE, relative L2 and PSNR.
    #[arg(long)]
    reference: Option<PathBuf>,
    /// Pipeline settings, KEY=VALUE (z-buffer pipelines: area_samples).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Interpolate affinely in screen space (shows the perspective-distortion artefact).
    #[arg(long)]
    affine: bool,
    /// Progressive refinement: coarse images first, each step recorded in the report's
    /// convergence list (raytrace, radiosity).
    #[arg(long)]
    progressive: bool,
    /// Stop refining after this many seconds and keep the image reached (progressive).
    #[arg(long, value_name = "SECONDS")]
    time_budget: Option<f64>,
    /// Let the scene's buffer and image URIs name files outside its folder (absolute paths,
    /// file: URIs, ..); by default they are confined to it.
    #[arg(long)]
    allow_outside_paths: bool,
    /// The most memory the render may use (e.g. 4G, 512M; default half of the available
    /// memory or of the cgroup's limit, whichever is lower).
    #[arg(long, value_name = "SIZE")]
    max_memory: Option<String>,
    /// Keep a scene with no light black, instead of lighting it with the default rig (a
    /// directional key light from the camera's upper left and a little ambient).
    #[arg(long)]
    no_default_lights: bool,
}

/// The image and the report can be written, and neither overwrites the scene, the reference
/// or each other: checked before the render, not found after it.
fn check_render_outputs(args: &RenderArgs) -> Result<(), FoleyError> {
    let mut outputs = vec![("-o", args.output.as_path())];
    if let Some(report) = &args.report {
        outputs.push(("--report", report.as_path()));
    }
    let mut inputs = Vec::new();
    let scene = Path::new(&args.scene);
    if scene.is_file() {
        inputs.push(("scene", scene));
    }
    if let Some(reference) = &args.reference {
        inputs.push(("--reference", reference.as_path()));
    }
    output_file::check_outputs(&outputs, &inputs).map_err(FoleyError::Usage)
}

fn run_render(args: RenderArgs) -> Result<(), FoleyError> {
    let pipeline: PipelineName = args.pipeline.parse()?;
    image_io::check_output_format(&args.output)?;
    check_render_outputs(&args)?;
    let mut settings = BTreeMap::new();
    for kv in &args.set {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| FoleyError::Usage(format!("--set {kv}: expected KEY=VALUE")))?;
        settings.insert(k.trim().to_owned(), v.trim().to_owned());
    }
    let opts = RenderOptions {
        width: args.width,
        height: args.height,
        spp: args.spp,
        seed: args.seed,
        threads: args.threads,
        affine: args.affine,
        progressive: args.progressive || args.time_budget.is_some(),
        time_budget: args.time_budget,
        allow_outside_paths: args.allow_outside_paths,
        default_lights: !args.no_default_lights,
        max_memory: args
            .max_memory
            .as_deref()
            .map(foley::engine::memory::parse_bytes)
            .transpose()
            .map_err(|e| FoleyError::Usage(format!("--max-memory {e}")))?,
        reference: args.reference.clone(),
        settings,
        ..RenderOptions::new(&args.scene, pipeline)
    };
    let progress = indicatif::ProgressBar::new_spinner();
    progress.set_draw_target(indicatif::ProgressDrawTarget::stderr());
    progress.set_message(format!("rendering {} with {}", args.scene, pipeline));
    progress.enable_steady_tick(std::time::Duration::from_millis(100));
    let out = render(&opts);
    progress.finish_and_clear();
    let out = out?;
    for w in &out.report.warnings {
        eprintln!("warning: {w}");
    }
    image_io::write_image(&args.output, out.framebuffer())?;
    if let Some(path) = &args.report {
        let json = serde_json::to_string_pretty(&out.report).expect("report serialises");
        output_file::write_atomically(path, |w| {
            w.write_all(json.as_bytes()).map_err(|e| e.to_string())
        })
        .map_err(|e| {
            FoleyError::Usage(format!("{}: cannot write the report: {e}", path.display()))
        })?;
    }
    // A status line for people at a terminal; scripts read the report instead.
    if std::io::stderr().is_terminal() {
        eprintln!(
            "{}: {} {}x{} in {:.1} ms -> {}",
            out.report.scene,
            out.report.pipeline,
            out.report.width,
            out.report.height,
            out.report.seconds * 1e3,
            args.output.display()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => run_render(args).map(|()| ExitCode::SUCCESS),
        Command::Compare(args) => run_compare(args).map(|()| ExitCode::SUCCESS),
        Command::Bench(args) => run_bench(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
