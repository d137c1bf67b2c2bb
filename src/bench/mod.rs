//! `foley bench` (DESIGN 7): a benchmark suite for scheduled runs. A suite file lists cases
//! (scene, pipeline, size, samples, settings, optional reference); each case is rendered
//! `repeats` times and its median wall time, spread, stage times, counts and error go to
//! `bench.json`. Against a `--baseline` (an earlier `bench.json`) every case present in both is
//! compared; a case slower than the baseline by more than the suite's `tolerance` is a
//! regression (listed, and the exit code says so).
//!
//! ```json
//! { "name": "nightly", "repeats": 5, "tolerance": 0.1,
//!   "cases": [ { "name": "cornell-phong", "scene": "cornell-box", "pipeline": "zbuffer-phong",
//!                "width": 512, "height": 512, "spp": 1, "settings": { "area_samples": "16" },
//!                "reference": "refs/cornell.exr" } ] }
//! ```
//! Relative `scene` and `reference` paths are read from the suite file's folder.
//!
//! For scheduled runs: `bencher.json` ([`bencher`]), `--history` ([`history`]), an earlier
//! binary run in alternation ([`paired`], [`child`]), instruction counts ([`counter`]) and
//! shards with their merge ([`shard`]).

pub mod bencher;
pub mod child;
pub mod counter;
pub mod history;
pub mod paired;
pub mod sample;
pub mod shard;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use foley_engine::metrics::ErrorMetrics;
use foley_pipelines::PipelineName;
use serde::{Deserialize, Serialize};

use self::child::ChildRenderer;
use self::counter::{Counter, InstructionTool};
use self::paired::{PairedComparison, Verdict, median_of};
use self::sample::Sample;
use self::shard::Shard;
use crate::render::{FoleyError, RenderOptions, render};

/// Largest `repeats` a suite may ask for.
pub const MAX_REPEATS: u32 = 1000;

/// A suite file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    /// Suite name.
    pub name: String,
    /// Renders per case (the median is kept), unless a case says otherwise.
    #[serde(default = "default_repeats")]
    pub repeats: u32,
    /// Relative slowdown against the baseline that counts as a regression.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// The cases.
    pub cases: Vec<Case>,
}

fn default_repeats() -> u32 {
    3
}

fn default_tolerance() -> f64 {
    0.1
}

/// One case of a suite.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Unique name (the key a baseline is matched on).
    pub name: String,
    /// Scene path (relative to the suite file) or built-in name.
    pub scene: String,
    /// Pipeline CLI name.
    pub pipeline: String,
    /// Image width.
    pub width: Option<u32>,
    /// Image height.
    pub height: Option<u32>,
    /// Samples per pixel.
    #[serde(default = "default_spp")]
    pub spp: u32,
    /// Worker threads.
    pub threads: Option<usize>,
    /// Pipeline settings (`--set`).
    #[serde(default)]
    pub settings: BTreeMap<String, String>,
    /// A linear EXR/PFM reference (relative to the suite file).
    pub reference: Option<PathBuf>,
    /// Renders of this case (else the suite's).
    pub repeats: Option<u32>,
}

fn default_spp() -> u32 {
    1
}

/// Median, fewest and most instructions of a case's repeats.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InstructionCounts {
    /// Median over the repeats.
    pub median: f64,
    /// Fewest.
    pub min: f64,
    /// Most.
    pub max: f64,
}

/// One case's measurements.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CaseResult {
    /// Case name.
    pub name: String,
    /// Position in the suite file (0-based; shards are merged back in this order).
    #[serde(default)]
    pub index: usize,
    /// Pipeline.
    pub pipeline: String,
    /// Scene.
    pub scene: String,
    /// Image size.
    pub width: u32,
    /// Image size.
    pub height: u32,
    /// Renders measured.
    pub repeats: u32,
    /// Median wall seconds (scene loaded to image ready).
    pub median_seconds: f64,
    /// Fastest render.
    pub min_seconds: f64,
    /// Slowest render.
    pub max_seconds: f64,
    /// Instructions retired per render process (`--counter instructions`).
    #[serde(default)]
    pub instructions: Option<InstructionCounts>,
    /// Median seconds per stage.
    pub stages: BTreeMap<String, f64>,
    /// Counters of the last render.
    pub counts: BTreeMap<String, u64>,
    /// Error against the reference.
    pub error: Option<ErrorMetrics>,
    /// Against the `--baseline` file: `median / baseline median` of the measured counter
    /// (absent without one).
    pub ratio: Option<f64>,
    /// Against the `--baseline-bin` binary, run in alternation with this one.
    #[serde(default)]
    pub paired: Option<PairedComparison>,
    /// Slower than the baseline file by more than the tolerance, or a `regression` verdict
    /// against the baseline binary.
    pub regression: bool,
}

/// `bench.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct BenchReport {
    /// Suite name.
    pub suite: String,
    /// Worker threads of the machine's default pool.
    pub threads: usize,
    /// The tolerance used.
    pub tolerance: f64,
    /// What each repeat measured.
    #[serde(default)]
    pub counter: Counter,
    /// The instruction counter's tool (`perf`, `valgrind-callgrind`).
    #[serde(default)]
    pub counter_tool: Option<String>,
    /// The earlier binary of `--baseline-bin`.
    #[serde(default)]
    pub baseline_bin: Option<PathBuf>,
    /// Cases in the suite file (a shard holds some of them).
    #[serde(default)]
    pub suite_cases: usize,
    /// The shard this run measured (absent for a whole or merged suite).
    #[serde(default)]
    pub shard: Option<Shard>,
    /// Every case (of the shard).
    pub cases: Vec<CaseResult>,
    /// Names of the regressed cases.
    pub regressions: Vec<String>,
}

/// How `run_suite` measures.
#[derive(Clone, Debug, Default)]
pub struct RunOptions {
    /// An earlier `bench.json` to compare with.
    pub baseline: Option<BenchReport>,
    /// An earlier `foley` binary, run in alternation with this one.
    pub baseline_bin: Option<PathBuf>,
    /// What each repeat measures.
    pub counter: Counter,
    /// Only this shard's cases.
    pub shard: Option<Shard>,
    /// A folder for child processes' images and reports (`--counter instructions`,
    /// `--baseline-bin`).
    pub scratch: PathBuf,
}

fn usage(path: &Path, what: impl std::fmt::Display) -> FoleyError {
    FoleyError::Usage(format!("{}: {what}", path.display()))
}

/// Reads and checks a suite file.
///
/// # Errors
/// If the file cannot be read or parsed, or a case is out of range (named).
pub fn read_suite(path: &Path) -> Result<Suite, FoleyError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| usage(path, format!("cannot read: {e}")))?;
    let suite: Suite = serde_json::from_str(&text).map_err(|e| usage(path, e))?;
    if !(1..=MAX_REPEATS).contains(&suite.repeats) {
        return Err(usage(
            path,
            format!("repeats {}: must be in 1..={MAX_REPEATS}", suite.repeats),
        ));
    }
    if !(suite.tolerance.is_finite() && suite.tolerance >= 0.0) {
        return Err(usage(
            path,
            format!("tolerance {}: must be a number >= 0", suite.tolerance),
        ));
    }
    if suite.cases.is_empty() {
        return Err(usage(path, "cases: the suite has no case"));
    }
    let mut seen = std::collections::BTreeSet::new();
    for case in &suite.cases {
        if !seen.insert(case.name.as_str()) {
            return Err(usage(
                path,
                format!("cases: the name {:?} is used twice", case.name),
            ));
        }
        case.pipeline
            .parse::<PipelineName>()
            .map_err(|e| usage(path, format!("case {:?}: {e}", case.name)))?;
        if let Some(r) = case.repeats
            && !(1..=MAX_REPEATS).contains(&r)
        {
            return Err(usage(
                path,
                format!(
                    "case {:?}: repeats {r}: must be in 1..={MAX_REPEATS}",
                    case.name
                ),
            ));
        }
    }
    Ok(suite)
}

/// Reads a baseline `bench.json`.
///
/// # Errors
/// If it cannot be read or is not a `bench.json`.
pub fn read_baseline(path: &Path) -> Result<BenchReport, FoleyError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| usage(path, format!("cannot read: {e}")))?;
    serde_json::from_str(&text).map_err(|e| usage(path, format!("not a bench.json: {e}")))
}

fn median(sorted: &[f64]) -> f64 {
    median_of(&mut sorted.to_vec())
}

/// Renders one repeat: in this process, or as a child when counting instructions or beside
/// a baseline binary (so both pay the same process costs).
fn measure(opts: &RenderOptions, child: Option<&ChildRenderer>) -> Result<Sample, String> {
    match child {
        Some(c) => c.render(opts),
        None => {
            let out = render(opts).map_err(|e| e.to_string())?;
            let report = serde_json::to_value(&out.report).expect("the report serialises");
            Sample::from_report(&report)
        }
    }
}

/// Runs `suite` (read from `suite_path`, for relative paths) as `run` says.
///
/// # Errors
/// No instruction counter when one is asked for; the first case that fails to render, named
/// (with the binary when a child failed).
pub fn run_suite(
    suite: &Suite,
    suite_path: &Path,
    run: &RunOptions,
    mut progress: impl FnMut(&CaseResult),
) -> Result<BenchReport, FoleyError> {
    let folder = suite_path.parent().unwrap_or(Path::new("."));
    let resolve = |p: &Path| {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            folder.join(p)
        }
    };
    let tool = match run.counter {
        Counter::WallTime => None,
        Counter::Instructions => {
            Some(InstructionTool::detect(&run.scratch).map_err(FoleyError::Usage)?)
        }
    };
    let current_exe = || {
        std::env::current_exe()
            .map_err(|e| FoleyError::Usage(format!("cannot find this foley binary: {e}")))
    };
    let child = |program: PathBuf| ChildRenderer {
        program,
        counter: tool,
        scratch: run.scratch.clone(),
    };
    let baseline_child = run.baseline_bin.clone().map(child);
    let current_child = if tool.is_some() || baseline_child.is_some() {
        Some(child(current_exe()?))
    } else {
        None
    };
    let instructions_of = |s: &[Sample]| -> Option<Vec<f64>> {
        s.iter().map(|s| s.instructions.map(|n| n as f64)).collect()
    };
    let mut cases = Vec::new();
    for (index, case) in suite.cases.iter().enumerate() {
        if run.shard.is_some_and(|s| !s.holds(index)) {
            continue;
        }
        let pipeline: PipelineName = case.pipeline.parse()?;
        let scene = if crate::render::is_builtin(&case.scene) {
            case.scene.clone()
        } else {
            resolve(Path::new(&case.scene)).display().to_string()
        };
        let opts = RenderOptions {
            width: case.width,
            height: case.height,
            spp: case.spp,
            threads: case.threads,
            settings: case.settings.clone(),
            reference: case.reference.as_deref().map(resolve),
            ..RenderOptions::new(&scene, pipeline)
        };
        let failed = |e: String| {
            FoleyError::Usage(format!(
                "{}: case {:?}: {e}",
                suite_path.display(),
                case.name
            ))
        };
        let repeats = case.repeats.unwrap_or(suite.repeats);
        let mut samples = Vec::new();
        let mut baseline_samples = Vec::new();
        // Baseline, this, baseline, this: a slow moment of the machine hits a pair.
        for _ in 0..repeats {
            if let Some(b) = &baseline_child {
                baseline_samples.push(measure(&opts, Some(b)).map_err(failed)?);
            }
            samples.push(measure(&opts, current_child.as_ref()).map_err(failed)?);
        }
        let mut seconds: Vec<f64> = samples.iter().map(|s| s.seconds).collect();
        seconds.sort_by(f64::total_cmp);
        let median_seconds = median(&seconds);
        let instructions = instructions_of(&samples).map(|mut n| {
            n.sort_by(f64::total_cmp);
            InstructionCounts {
                median: median(&n),
                min: n[0],
                max: n[n.len() - 1],
            }
        });
        // The measured counter: instructions when counted, else seconds.
        let (measure_name, measured, baseline_measured) = match tool {
            Some(_) => (
                "instructions",
                instructions_of(&samples).unwrap_or_default(),
                instructions_of(&baseline_samples).unwrap_or_default(),
            ),
            None => (
                "seconds",
                samples.iter().map(|s| s.seconds).collect(),
                baseline_samples
                    .iter()
                    .map(|s| s.seconds)
                    .collect::<Vec<_>>(),
            ),
        };
        let paired = (!baseline_measured.is_empty())
            .then(|| paired::compare(measure_name, &measured, &baseline_measured, suite.tolerance));
        let ratio = run
            .baseline
            .as_ref()
            .and_then(|b| b.cases.iter().find(|c| c.name == case.name))
            .and_then(|b| match &instructions {
                Some(i) => Some((i.median, b.instructions.as_ref()?.median)),
                None => Some((median_seconds, b.median_seconds)),
            })
            .filter(|(_, b)| *b > 0.0)
            .map(|(m, b)| m / b);
        let mut stages: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        for s in &samples {
            for (name, t) in &s.stages {
                stages.entry(name.clone()).or_default().push(*t);
            }
        }
        let last = samples.last().expect("repeats >= 1");
        let result = CaseResult {
            name: case.name.clone(),
            index,
            pipeline: last.pipeline.clone(),
            scene: last.scene.clone(),
            width: last.width,
            height: last.height,
            repeats,
            median_seconds,
            min_seconds: seconds[0],
            max_seconds: seconds[seconds.len() - 1],
            instructions,
            stages: stages
                .into_iter()
                .map(|(k, mut v)| {
                    v.sort_by(f64::total_cmp);
                    (k, median(&v))
                })
                .collect(),
            counts: last.counts.clone(),
            error: last.error,
            ratio,
            regression: ratio.is_some_and(|r| r > 1.0 + suite.tolerance)
                || paired
                    .as_ref()
                    .is_some_and(|p| p.verdict == Verdict::Regression),
            paired,
        };
        progress(&result);
        cases.push(result);
    }
    Ok(BenchReport {
        suite: suite.name.clone(),
        threads: rayon::current_num_threads(),
        tolerance: suite.tolerance,
        counter: run.counter,
        counter_tool: tool.map(|t| t.name().to_owned()),
        baseline_bin: run.baseline_bin.clone(),
        suite_cases: suite.cases.len(),
        shard: run.shard,
        regressions: cases
            .iter()
            .filter(|c| c.regression)
            .map(|c| c.name.clone())
            .collect(),
        cases,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn medians() {
        assert_eq!(median(&[1.0, 2.0, 10.0]), 2.0);
        assert_eq!(median(&[1.0, 2.0, 3.0, 10.0]), 2.5);
    }
}
