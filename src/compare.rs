//! `foley compare` (DESIGN 7-8): one scene through every available pipeline at several quality
//! levels, each image's error against a reference plotted against its run time.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use foley_engine::error::ImageError;
use foley_engine::glam::Vec3;
use foley_engine::io::image_io;
use foley_engine::metrics::{ErrorMetrics, compare as error_of};
use foley_engine::scene::Framebuffer;
use foley_pipelines::PipelineName;
use serde::Serialize;

use crate::render::{FoleyError, RenderOptions, render};

/// The pipelines `compare` runs.
pub const PIPELINES: [PipelineName; 6] = PipelineName::ALL;
/// Samples per pixel of each quality level.
pub const LEVELS: [u32; 3] = [1, 4, 16];
/// Patch size (metres) of each quality level of `radiosity`, whose knob is the mesh.
pub const RADIOSITY_PATCH_SIZES: [&str; 3] = ["0.4", "0.2", "0.1"];
/// Samples per pixel of the self-made reference: `raytrace`, the converged local model with
/// shadows (DESIGN 8: the project's own converged ray tracer for the local model).
pub const REFERENCE_SPP: u32 = 64;

/// The pipeline settings of quality level `level` of `pipeline`.
#[must_use]
pub fn level_settings(pipeline: PipelineName, level: usize) -> BTreeMap<String, String> {
    let mut settings = BTreeMap::new();
    if pipeline == PipelineName::Radiosity {
        settings.insert(
            "patch_size".to_owned(),
            RADIOSITY_PATCH_SIZES[level].to_owned(),
        );
    }
    settings
}

/// What to compare.
#[derive(Clone, Debug)]
pub struct CompareOptions {
    /// Scene path or built-in name.
    pub scene: String,
    /// A linear EXR/PFM reference; else `raytrace` at [`REFERENCE_SPP`] spp is rendered.
    pub reference: Option<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Image width (else the camera's).
    pub width: Option<u32>,
    /// Image height (else the camera's).
    pub height: Option<u32>,
    /// Worker threads.
    pub threads: Option<usize>,
}

/// One point of the error-against-run-time curve.
#[derive(Clone, Debug, Serialize)]
pub struct CompareEntry {
    /// Pipeline CLI name.
    pub pipeline: String,
    /// Samples per pixel.
    pub spp: u32,
    /// Pipeline settings of the level (`--set`).
    pub settings: BTreeMap<String, String>,
    /// Wall seconds (scene loaded to image ready).
    pub seconds: f64,
    /// Error against the reference.
    pub error: ErrorMetrics,
    /// The image written, relative to the output folder.
    pub image: String,
}

/// The `report.json` of a comparison.
#[derive(Clone, Debug, Serialize)]
pub struct CompareReport {
    /// Scene.
    pub scene: String,
    /// Where the reference came from.
    pub reference: String,
    /// Every render.
    pub entries: Vec<CompareEntry>,
}

fn write_error(path: &Path, e: impl ToString) -> FoleyError {
    FoleyError::Image(ImageError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Runs the comparison and writes the images, `sheet.png`, `report.json` and `error_vs_time.svg`
/// into `opts.out`.
pub fn compare(opts: &CompareOptions) -> Result<CompareReport, FoleyError> {
    std::fs::create_dir_all(&opts.out).map_err(|e| write_error(&opts.out, e))?;
    let base = |pipeline, spp| RenderOptions {
        width: opts.width,
        height: opts.height,
        spp,
        threads: opts.threads,
        ..RenderOptions::new(&opts.scene, pipeline)
    };
    let (reference, source) = match &opts.reference {
        Some(path) => {
            let (w, h, pixels) = image_io::read_exr(path)?;
            (
                Framebuffer {
                    width: w,
                    height: h,
                    color: pixels,
                    display: Vec::new(),
                },
                path.display().to_string(),
            )
        }
        None => {
            let out = render(&base(PipelineName::RayTrace, REFERENCE_SPP))?;
            let fb = out.framebuffer().clone();
            let path = opts.out.join("reference.exr");
            image_io::write_exr(&path, &fb)?;
            (
                fb,
                format!("raytrace at {REFERENCE_SPP} spp (reference.exr)"),
            )
        }
    };
    let mut entries = Vec::new();
    let mut sheet: Vec<Framebuffer> = Vec::new();
    for pipeline in PIPELINES {
        for (level, spp) in LEVELS.into_iter().enumerate() {
            let settings = level_settings(pipeline, level);
            let out = render(&RenderOptions {
                settings: settings.clone(),
                ..base(pipeline, spp)
            })?;
            let fb = out.framebuffer();
            if (fb.width, fb.height) != (reference.width, reference.height) {
                return Err(ImageError::SizeMismatch {
                    path: PathBuf::from(&source),
                    expected: format!("{}x{}", fb.width, fb.height),
                    found: format!("{}x{}", reference.width, reference.height),
                }
                .into());
            }
            let image = format!("{pipeline}-spp{spp}.png");
            image_io::write_png(&opts.out.join(&image), fb)?;
            entries.push(CompareEntry {
                pipeline: pipeline.name().to_owned(),
                spp,
                settings,
                seconds: out.report.seconds,
                error: error_of(&fb.color, &reference.color),
                image,
            });
            sheet.push(fb.clone());
        }
    }
    write_sheet(&opts.out.join("sheet.png"), &sheet, LEVELS.len())?;
    let report = CompareReport {
        scene: opts.scene.clone(),
        reference: source,
        entries,
    };
    let json = serde_json::to_string_pretty(&report).expect("the report serialises");
    let path = opts.out.join("report.json");
    std::fs::write(&path, json).map_err(|e| write_error(&path, e))?;
    let path = opts.out.join("error_vs_time.svg");
    std::fs::write(&path, error_plot(&report.entries)).map_err(|e| write_error(&path, e))?;
    Ok(report)
}

/// The images side by side, `columns` to a row (one row per pipeline).
fn write_sheet(path: &Path, images: &[Framebuffer], columns: usize) -> Result<(), FoleyError> {
    let (w, h) = (images[0].width as usize, images[0].height as usize);
    let rows = images.len().div_ceil(columns);
    let mut sheet = Framebuffer::new((w * columns) as u32, (h * rows) as u32);
    sheet.display = vec![Vec3::ZERO; sheet.color.len()];
    for (k, image) in images.iter().enumerate() {
        let (ox, oy) = ((k % columns) * w, (k / columns) * h);
        for y in 0..h {
            let row = &image.display[y * w..(y + 1) * w];
            let start = (oy + y) * w * columns + ox;
            sheet.display[start..start + w].copy_from_slice(row);
            sheet.color[start..start + w].copy_from_slice(&image.color[y * w..(y + 1) * w]);
        }
    }
    Ok(image_io::write_png(path, &sheet)?)
}

/// An SVG plot of RMSE against seconds, log-log, one polyline per pipeline.
#[must_use]
pub fn error_plot(entries: &[CompareEntry]) -> String {
    let (w, h, m) = (640.0, 400.0, 50.0);
    let finite = |v: f64| v.is_finite() && v > 0.0;
    let xs: Vec<f64> = entries
        .iter()
        .map(|e| e.seconds)
        .filter(|v| finite(*v))
        .collect();
    let ys: Vec<f64> = entries
        .iter()
        .map(|e| e.error.rmse)
        .filter(|v| finite(*v))
        .collect();
    let range = |v: &[f64]| {
        let lo = v.iter().cloned().fold(f64::INFINITY, f64::min).log10();
        let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max).log10();
        if lo.is_finite() && hi.is_finite() && hi > lo {
            (lo, hi)
        } else {
            (lo - 1.0, lo + 1.0)
        }
    };
    let ((x0, x1), (y0, y1)) = (range(&xs), range(&ys));
    let px = |s: f64| m + (s.log10() - x0) / (x1 - x0) * (w - 2.0 * m);
    let py = |e: f64| h - m - (e.log10() - y0) / (y1 - y0) * (h - 2.0 * m);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{m}\" y=\"20\" font-size=\"14\">RMSE against run time (log-log)</text>\n\
         <text x=\"{}\" y=\"{}\" font-size=\"12\">seconds</text>\n",
        w / 2.0,
        h - 10.0
    );
    let colours = ["#d62728", "#2ca02c", "#1f77b4", "#9467bd"];
    for (k, pipeline) in PIPELINES.iter().enumerate() {
        let points: Vec<String> = entries
            .iter()
            .filter(|e| e.pipeline == pipeline.name() && finite(e.seconds) && finite(e.error.rmse))
            .map(|e| format!("{:.1},{:.1}", px(e.seconds), py(e.error.rmse)))
            .collect();
        let colour = colours[k % colours.len()];
        let _ = writeln!(
            svg,
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\" points=\"{}\"/>\n\
             <text x=\"{}\" y=\"{}\" font-size=\"12\" fill=\"{colour}\">{pipeline}</text>",
            points.join(" "),
            w - m - 110.0,
            m + 16.0 * k as f64
        );
    }
    svg.push_str("</svg>\n");
    svg
}
