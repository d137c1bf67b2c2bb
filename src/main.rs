//! The `foley` command line (DESIGN 7).

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use foley::bench::BenchReport;
use foley::bench::counter::Counter;
use foley::bench::shard::Shard;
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
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct BenchArgs {
    #[command(subcommand)]
    command: Option<BenchCommand>,
    /// The suite file (JSON: name, repeats, tolerance, cases).
    #[arg(long, required = true)]
    suite: Option<PathBuf>,
    /// Output folder (bench.json, bencher.json).
    #[arg(long, default_value = "bench")]
    out: PathBuf,
    /// An earlier bench.json to compare against.
    #[arg(long)]
    baseline: Option<PathBuf>,
    /// An earlier foley binary, run in alternation with this one (repeat by repeat); each
    /// case gets the ratio of the medians with a paired bootstrap interval, a regression only
    /// when the interval lies above 1 + tolerance.
    #[arg(long, value_name = "PATH")]
    baseline_bin: Option<PathBuf>,
    /// What a repeat measures: wall time, or the instructions the render process retires
    /// (perf events, else valgrind's callgrind).
    #[arg(long, value_enum, default_value_t = Counter::WallTime)]
    counter: Counter,
    /// Run only shard I of N (case k goes to shard k mod N + 1); join them with
    /// `foley bench merge`.
    #[arg(long, value_name = "I/N", value_parser = Shard::parse)]
    shard: Option<Shard>,
    /// Append one JSON line (commit, date, machine, medians) to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    history: Option<PathBuf>,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Join the shards' output folders (or bench.json files) into one bench.json and
    /// bencher.json, as the unsharded run writes them.
    Merge(MergeArgs),
}

#[derive(Parser)]
struct MergeArgs {
    /// The shards' output folders or their bench.json files.
    #[arg(required = true, value_name = "OUT")]
    shards: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    out: PathBuf,
    /// Append one JSON line of the merged medians to this file.
    #[arg(long, value_name = "FILE.jsonl")]
    history: Option<PathBuf>,
}

/// Exit code of `foley bench` when a case regressed.
const EXIT_REGRESSION: u8 = 3;

/// Writes `bench.json` and `bencher.json` into `out`, appends to the history, and lists the
/// regressions.
fn write_bench_outputs(
    report: &BenchReport,
    out: &Path,
    history: Option<&Path>,
) -> Result<ExitCode, FoleyError> {
    let bencher = foley::bench::bencher::bencher_json(report);
    for (name, json) in [
        ("bench.json", serde_json::to_string_pretty(report)),
        ("bencher.json", serde_json::to_string_pretty(&bencher)),
    ] {
        let path = out.join(name);
        let json = json.expect("the report serialises");
        output_file::write_atomically(&path, |w| {
            w.write_all(json.as_bytes()).map_err(|e| e.to_string())
        })
        .map_err(|e| FoleyError::Usage(format!("{}: cannot write: {e}", path.display())))?;
    }
    if let Some(path) = history {
        let line = foley::bench::history::history_line(report);
        foley::bench::history::append(path, &line).map_err(FoleyError::Usage)?;
    }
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

fn create_folder(path: &Path) -> Result<(), FoleyError> {
    std::fs::create_dir_all(path)
        .map_err(|e| FoleyError::Usage(format!("{}: cannot create: {e}", path.display())))
}

fn run_bench(args: BenchArgs) -> Result<ExitCode, FoleyError> {
    if let Some(BenchCommand::Merge(merge)) = args.command {
        return run_bench_merge(merge);
    }
    let suite_path = args
        .suite
        .expect("clap requires --suite without a subcommand");
    let suite = foley::bench::read_suite(&suite_path)?;
    let baseline = args
        .baseline
        .as_deref()
        .map(foley::bench::read_baseline)
        .transpose()?;
    if let (Some(b), Some(path)) = (&baseline, &args.baseline)
        && b.counter != args.counter
    {
        return Err(FoleyError::Usage(format!(
            "--baseline {}: it measured {}, this run --counter {}",
            path.display(),
            b.counter.name(),
            args.counter.name()
        )));
    }
    if let Some(bin) = &args.baseline_bin
        && !bin.is_file()
    {
        return Err(FoleyError::Usage(format!(
            "--baseline-bin {}: no such file",
            bin.display()
        )));
    }
    create_folder(&args.out)?;
    let scratch = foley::bench::child::Scratch::new(&args.out).map_err(FoleyError::Usage)?;
    let run = foley::bench::RunOptions {
        baseline,
        baseline_bin: args.baseline_bin.clone(),
        counter: args.counter,
        shard: args.shard,
        scratch: scratch.0.clone(),
    };
    let terminal = std::io::stderr().is_terminal();
    let report = foley::bench::run_suite(&suite, &suite_path, &run, |c| {
        if terminal {
            let ratio = c
                .ratio
                .map_or(String::new(), |r| format!("  x{r:.3} of baseline"));
            let paired = c.paired.as_ref().map_or(String::new(), |p| {
                format!(
                    "  x{:.3} [{:.3}, {:.3}] of baseline-bin: {:?}",
                    p.ratio, p.ratio_low, p.ratio_high, p.verdict
                )
            });
            let instructions = c.instructions.as_ref().map_or(String::new(), |i| {
                format!("  {:.4e} instructions", i.median)
            });
            eprintln!(
                "{:>24}: {:9.2} ms median of {}{instructions}{ratio}{paired}",
                c.name,
                c.median_seconds * 1e3,
                c.repeats
            );
        }
    })?;
    drop(scratch);
    write_bench_outputs(&report, &args.out, args.history.as_deref())
}

fn run_bench_merge(args: MergeArgs) -> Result<ExitCode, FoleyError> {
    let reports = args
        .shards
        .iter()
        .map(|p| {
            let file = if p.is_dir() {
                p.join("bench.json")
            } else {
                p.clone()
            };
            foley::bench::read_baseline(&file).map(|r| (file, r))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let report = foley::bench::shard::merge(reports).map_err(FoleyError::Usage)?;
    create_folder(&args.out)?;
    write_bench_outputs(&report, &args.out, args.history.as_deref())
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
    /// The pipeline.
    #[arg(long, value_enum, default_value_t = PipelineName::ZBufferPhong)]
    pipeline: PipelineName,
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
    /// The reference's noise image, `(A - B) / 2` of two independent halves whose mean is
    /// `--reference` (`examples/path_reference --halves`): the report's
    /// `error_less_reference_noise` takes it out of the error in quadrature. (Not
    /// `--reference-noise`: `compare` has that, the reference's noise target.)
    #[arg(long, requires = "reference")]
    reference_noise_image: Option<PathBuf>,
    /// Pipeline settings, KEY=VALUE (z-buffer pipelines: area_samples).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = foley::key_value::parse_key_value)]
    set: Vec<(String, String)>,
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
    if let Some(noise) = &args.reference_noise_image {
        inputs.push(("--reference-noise-image", noise.as_path()));
    }
    output_file::check_outputs(&outputs, &inputs).map_err(FoleyError::Usage)
}

fn run_render(args: RenderArgs) -> Result<(), FoleyError> {
    let pipeline = args.pipeline;
    image_io::check_output_format(&args.output)?;
    check_render_outputs(&args)?;
    let settings: BTreeMap<String, String> = args.set.iter().cloned().collect();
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
        reference_noise: args.reference_noise_image.clone(),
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
