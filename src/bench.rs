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

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use foley_engine::metrics::ErrorMetrics;
use foley_pipelines::PipelineName;
use serde::{Deserialize, Serialize};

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

/// One case's measurements.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CaseResult {
    /// Case name.
    pub name: String,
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
    /// Median seconds per stage.
    pub stages: BTreeMap<String, f64>,
    /// Counters of the last render.
    pub counts: BTreeMap<String, u64>,
    /// Error against the reference.
    pub error: Option<ErrorMetrics>,
    /// Against the baseline: `median / baseline median` (absent without one).
    pub ratio: Option<f64>,
    /// Slower than the baseline by more than the tolerance.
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
    /// Every case.
    pub cases: Vec<CaseResult>,
    /// Names of the regressed cases.
    pub regressions: Vec<String>,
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
    let n = sorted.len();
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Runs `suite` (read from `suite_path`, for relative paths), compared with `baseline`.
///
/// # Errors
/// The first case that fails to render, named.
pub fn run_suite(
    suite: &Suite,
    suite_path: &Path,
    baseline: Option<&BenchReport>,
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
    let mut cases = Vec::new();
    for case in &suite.cases {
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
        let repeats = case.repeats.unwrap_or(suite.repeats);
        let mut seconds = Vec::new();
        let mut stages: BTreeMap<String, Vec<f64>> = BTreeMap::new();
        let mut last = None;
        for _ in 0..repeats {
            let out = render(&opts).map_err(|e| {
                FoleyError::Usage(format!(
                    "{}: case {:?}: {e}",
                    suite_path.display(),
                    case.name
                ))
            })?;
            seconds.push(out.report.seconds);
            for s in &out.report.stages {
                stages.entry(s.name.clone()).or_default().push(s.seconds);
            }
            last = Some(out.report);
        }
        let report = last.expect("repeats >= 1");
        seconds.sort_by(f64::total_cmp);
        let median_seconds = median(&seconds);
        let ratio = baseline
            .and_then(|b| b.cases.iter().find(|c| c.name == case.name))
            .filter(|b| b.median_seconds > 0.0)
            .map(|b| median_seconds / b.median_seconds);
        let result = CaseResult {
            name: case.name.clone(),
            pipeline: report.pipeline.clone(),
            scene: report.scene.clone(),
            width: report.width,
            height: report.height,
            repeats,
            median_seconds,
            min_seconds: seconds[0],
            max_seconds: seconds[seconds.len() - 1],
            stages: stages
                .into_iter()
                .map(|(k, mut v)| {
                    v.sort_by(f64::total_cmp);
                    (k, median(&v))
                })
                .collect(),
            counts: report.counts.clone(),
            error: report.error,
            ratio,
            regression: ratio.is_some_and(|r| r > 1.0 + suite.tolerance),
        };
        progress(&result);
        cases.push(result);
    }
    Ok(BenchReport {
        suite: suite.name.clone(),
        threads: rayon::current_num_threads(),
        tolerance: suite.tolerance,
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
