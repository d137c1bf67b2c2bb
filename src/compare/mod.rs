//! `foley compare` (DESIGN 7-8; issue 13): one scene through every pipeline, each along its own
//! quality ladder ([`sweep`]), measured against a physically based reference (the path tracer
//! of `foley_pipelines::reference`, cached; or `--reference FILE`), over the whole image and
//! outside the emitters. Writes each render and its error image, `sheet.png`, `report.json`,
//! `pareto.md` and `error_vs_time.svg`. A pipeline that refuses the scene gets a row saying
//! why; the others still run.

pub mod font;
pub mod pareto;
pub mod plot;
pub mod sheet;
pub mod sweep;

use std::path::{Path, PathBuf};

use foley_engine::error::ImageError;
use foley_engine::glam::Vec3;
use foley_engine::io::image_io;
use foley_engine::metrics::{ErrorMetrics, compare as error_of, compare_masked};
use foley_engine::scene::Framebuffer;
use foley_pipelines::PipelineName;
use foley_pipelines::reference::{ReferenceSettings, ReferenceStats};
use serde::Serialize;

pub use pareto::{ErrorFloor, ParetoPoint, error_floors, pareto_front};
pub use sweep::{LEVELS, QualityLevel, quality_level};

use crate::reference::{ReferenceOptions, emitter_mask_of, prepare, reference};
use crate::render::{FoleyError, RenderOptions, render};
use sheet::{Cell, error_image, write_sheet};

/// The pipelines `compare` runs.
pub const PIPELINES: [PipelineName; 6] = PipelineName::ALL;

/// What to compare.
#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// Scene path or built-in name.
    pub scene: String,
    /// A linear EXR/PFM reference; else the path-traced reference.
    pub reference: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Image width (else the camera's).
    pub width: Option<u32>,
    /// Image height (else the camera's).
    pub height: Option<u32>,
    /// Worker threads.
    pub threads: Option<usize>,
    /// The path-traced reference's budget, noise target and seed.
    pub reference_settings: ReferenceSettings,
    /// Where references are cached (`None`: not cached).
    pub cache: Option<PathBuf>,
    /// Rungs of each pipeline's ladder to run (1..=[`LEVELS`]).
    pub levels: usize,
    /// Draw a progress bar on a terminal.
    pub progress: bool,
}

impl CompareOptions {
    /// Defaults for `scene`: the path-traced reference with its default settings, cached in
    /// [`default_cache`], every rung, output in `compare/`.
    #[must_use]
    pub fn new(scene: &str) -> Self {
        Self {
            scene: scene.to_owned(),
            reference: None,
            out: PathBuf::from("compare"),
            width: None,
            height: None,
            threads: None,
            reference_settings: ReferenceSettings::default(),
            cache: Some(default_cache()),
            levels: LEVELS,
            progress: false,
        }
    }
}

/// The default cache folder: `foley-reference-cache` in the OS temp folder, so every output
/// folder shares it.
#[must_use]
pub fn default_cache() -> PathBuf {
    std::env::temp_dir().join("foley-reference-cache")
}

/// One render of the sweep.
#[derive(Clone, Debug, Serialize)]
pub struct CompareEntry {
    /// Pipeline CLI name.
    pub pipeline: String,
    /// Rung of the ladder (0 = cheapest).
    pub level: usize,
    /// The rung's label (`spp 4 area 16 map 1024`).
    pub label: String,
    /// Samples per pixel.
    pub spp: u32,
    /// Pipeline settings (`--set`).
    pub settings: std::collections::BTreeMap<String, String>,
    /// Wall seconds (scene loaded to image ready).
    pub seconds: f64,
    /// Error over the whole image.
    pub error: ErrorMetrics,
    /// Error outside the emitters (their pixels and a 1-pixel ring left out).
    pub error_outside_emitters: ErrorMetrics,
    /// The image written, relative to the output folder.
    pub image: String,
    /// Its false-colour error image.
    pub error_image: String,
}

/// A render that did not happen, and why.
#[derive(Clone, Debug, Serialize)]
pub struct CompareFailure {
    /// Pipeline CLI name.
    pub pipeline: String,
    /// The rung's label.
    pub setting: String,
    /// The error the pipeline gave.
    pub reason: String,
}

/// Where the reference came from.
#[derive(Clone, Debug, Serialize)]
pub struct ReferenceInfo {
    /// A sentence: the file, or the path tracer's samples and noise.
    pub source: String,
    /// The path tracer's figures (`None` for a file).
    pub stats: Option<ReferenceStats>,
    /// Read from the cache.
    pub cached: bool,
    /// The cache file.
    pub cache_file: Option<String>,
    /// Pixels left out of the "outside the emitters" error.
    pub masked_pixels: usize,
}

/// The `report.json` of a comparison.
#[derive(Clone, Debug, Serialize)]
pub struct CompareReport {
    /// Scene.
    pub scene: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Worker threads.
    pub threads: usize,
    /// The reference.
    pub reference: ReferenceInfo,
    /// Every render.
    pub entries: Vec<CompareEntry>,
    /// Renders a pipeline refused.
    pub failures: Vec<CompareFailure>,
    /// Each pipeline's lowest error outside the emitters.
    pub floors: Vec<ErrorFloor>,
    /// The fastest render for each error level.
    pub pareto: Vec<ParetoPoint>,
}

fn write_error(path: &Path, e: impl ToString) -> FoleyError {
    FoleyError::Image(ImageError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

fn framebuffer(width: u32, height: u32, color: Vec<Vec3>) -> Framebuffer {
    Framebuffer {
        width,
        height,
        display: color.clone(),
        color,
    }
}

/// The reference the renders are measured against.
struct Measured {
    /// Linear radiance per pixel.
    color: Vec<Vec3>,
    /// Width and height.
    size: (u32, u32),
    /// Pixels an emitter covers, with a 1-pixel ring.
    mask: Vec<bool>,
    /// Where it came from.
    info: ReferenceInfo,
}

/// The reference from `--reference`, else the path tracer's (through the cache).
fn make_reference(opts: &CompareOptions) -> Result<Measured, FoleyError> {
    if let Some(path) = &opts.reference {
        let (w, h, pixels) = image_io::read_exr(path)?;
        if opts.width.is_some_and(|x| x != w) || opts.height.is_some_and(|y| y != h) {
            return Err(ImageError::SizeMismatch {
                path: path.clone(),
                expected: format!("{}x{}", opts.width.unwrap_or(w), opts.height.unwrap_or(h)),
                found: format!("{w}x{h}"),
            }
            .into());
        }
        let mask = emitter_mask_of(&prepare(&opts.scene, (Some(w), Some(h)), opts.threads)?);
        let info = ReferenceInfo {
            source: path.display().to_string(),
            stats: None,
            cached: false,
            cache_file: None,
            masked_pixels: mask.iter().filter(|m| **m).count(),
        };
        return Ok(Measured {
            color: pixels,
            size: (w, h),
            mask,
            info,
        });
    }
    let r = reference(&ReferenceOptions {
        scene: opts.scene.clone(),
        width: opts.width,
        height: opts.height,
        threads: opts.threads,
        settings: opts.reference_settings,
        cache: opts.cache.clone(),
    })?;
    let s = &r.image.stats;
    let info = ReferenceInfo {
        source: format!(
            "path tracer, {} spp in {} passes ({:.1} s, stopped by {}), relative noise {:.4}{}",
            s.spp,
            s.passes,
            s.seconds,
            s.stopped_by,
            s.relative_noise,
            if r.cached { ", from the cache" } else { "" }
        ),
        stats: Some(s.clone()),
        cached: r.cached,
        cache_file: r.cache_file.as_ref().map(|p| p.display().to_string()),
        masked_pixels: r.mask.iter().filter(|m| **m).count(),
    };
    Ok(Measured {
        color: r.image.color,
        size: (r.image.width, r.image.height),
        mask: r.mask,
        info,
    })
}

/// Runs the comparison and writes its files into `opts.out`.
pub fn compare(opts: &CompareOptions) -> Result<CompareReport, FoleyError> {
    if !(1..=LEVELS).contains(&opts.levels) {
        return Err(FoleyError::Usage(format!(
            "--levels {}: must be between 1 and {LEVELS}",
            opts.levels
        )));
    }
    std::fs::create_dir_all(&opts.out).map_err(|e| write_error(&opts.out, e))?;
    let threads = opts
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get));
    let Measured {
        color: reference,
        size: (width, height),
        mask,
        info,
    } = make_reference(opts)?;
    image_io::write_exr(
        &opts.out.join("reference.exr"),
        &framebuffer(width, height, reference.clone()),
    )?;
    let keep: Vec<bool> = mask.iter().map(|m| !m).collect();
    let kept = keep.iter().filter(|k| **k).count().max(1);
    let scale = reference
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(r, _)| r.element_sum() / 3.0)
        .sum::<f32>()
        / kept as f32;
    let bar = if opts.progress {
        indicatif::ProgressBar::new((PIPELINES.len() * opts.levels) as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} [{elapsed}]")
            .expect("a valid template"),
    );
    let (mut entries, mut failures) = (Vec::new(), Vec::new());
    let (w, h) = (width as usize, height as usize);
    let reference_row = vec![Cell {
        image: Some(reference.clone()),
        error: Some(
            mask.iter()
                .map(|m| if *m { Vec3::ONE } else { Vec3::ZERO })
                .collect(),
        ),
        lines: vec!["reference / emitter mask".into(), info.source.clone()],
    }];
    let mut rows = vec![reference_row];
    for pipeline in PIPELINES {
        let mut row = Vec::new();
        for k in 0..opts.levels {
            let q = quality_level(pipeline, k);
            let label = q.label();
            bar.set_message(format!("{pipeline} {label}"));
            let result = render(&RenderOptions {
                settings: q.settings.clone(),
                width: Some(width),
                height: Some(height),
                spp: q.spp,
                threads: opts.threads,
                ..RenderOptions::new(&opts.scene, pipeline)
            });
            bar.inc(1);
            let out = match result {
                Ok(out) => out,
                Err(e) => {
                    row.push(Cell {
                        image: None,
                        error: None,
                        lines: vec![pipeline.to_string(), label.clone(), format!("failed: {e}")],
                    });
                    failures.push(CompareFailure {
                        pipeline: pipeline.name().to_owned(),
                        setting: label,
                        reason: e.to_string(),
                    });
                    // The rungs above refuse the scene for the same reason.
                    bar.inc((opts.levels - k - 1) as u64);
                    break;
                }
            };
            let fb = out.framebuffer();
            let error = error_of(&fb.color, &reference);
            let outside = compare_masked(&fb.color, &reference, &keep);
            let image = format!("{pipeline}-{k}.png");
            let error_name = format!("{pipeline}-{k}-error.png");
            image_io::write_png(&opts.out.join(&image), fb)?;
            let false_colour = error_image(&fb.color, &reference, &mask, scale);
            image_io::write_png(
                &opts.out.join(&error_name),
                &framebuffer(width, height, false_colour.clone()),
            )?;
            row.push(Cell {
                image: Some(fb.display.clone()),
                error: Some(false_colour),
                lines: vec![
                    pipeline.to_string(),
                    label.clone(),
                    format!(
                        "{:.3} s err {:.4} / {:.4}",
                        out.report.seconds, outside.rel_l2, error.rel_l2
                    ),
                ],
            });
            entries.push(CompareEntry {
                pipeline: pipeline.name().to_owned(),
                level: k,
                label,
                spp: q.spp,
                settings: q.settings,
                seconds: out.report.seconds,
                error,
                error_outside_emitters: outside,
                image,
                error_image: error_name,
            });
        }
        rows.push(row);
    }
    bar.finish_and_clear();
    write_sheet(&opts.out.join("sheet.png"), &rows, (w, h))?;
    let report = CompareReport {
        scene: opts.scene.clone(),
        width,
        height,
        threads,
        reference: info,
        floors: error_floors(&entries),
        pareto: pareto_front(&entries),
        entries,
        failures,
    };
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    let path = opts.out.join("report.json");
    std::fs::write(&path, json).map_err(|e| write_error(&path, e))?;
    let path = opts.out.join("pareto.md");
    std::fs::write(&path, pareto::pareto_markdown(&report)).map_err(|e| write_error(&path, e))?;
    let path = opts.out.join("error_vs_time.svg");
    plot::write_error_plot(&path, &report).map_err(|e| write_error(&path, e))?;
    Ok(report)
}
