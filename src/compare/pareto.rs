//! The Pareto front of a comparison: the renders no other render beats on both run time and
//! error, i.e. the fastest pipeline for each error level; and each pipeline's error floor.

use serde::Serialize;

use super::CompareEntry;

/// A render on the front.
#[derive(Clone, Debug, Serialize)]
pub struct ParetoPoint {
    /// Pipeline CLI name.
    pub pipeline: String,
    /// Its quality level's label.
    pub setting: String,
    /// Wall seconds.
    pub seconds: f64,
    /// Relative L2 error outside the emitters (the front's measure).
    pub rel_l2_outside_emitters: f64,
    /// Relative L2 error over the whole image.
    pub rel_l2: f64,
}

/// A pipeline's lowest error over its sweep.
#[derive(Clone, Debug, Serialize)]
pub struct ErrorFloor {
    /// Pipeline CLI name.
    pub pipeline: String,
    /// The setting that reached it.
    pub setting: String,
    /// Lowest relative L2 error outside the emitters.
    pub rel_l2_outside_emitters: f64,
    /// The whole image's relative L2 error at that setting.
    pub rel_l2: f64,
}

/// The measure the front and the floors use: relative L2 outside the emitters.
fn measure(e: &CompareEntry) -> f64 {
    e.error_outside_emitters.rel_l2
}

/// The front, fastest first: each point has a lower error than every faster render.
#[must_use]
pub fn pareto_front(entries: &[CompareEntry]) -> Vec<ParetoPoint> {
    let mut sorted: Vec<&CompareEntry> =
        entries.iter().filter(|e| measure(e).is_finite()).collect();
    sorted.sort_by(|a, b| {
        a.seconds
            .total_cmp(&b.seconds)
            .then(measure(a).total_cmp(&measure(b)))
    });
    let mut best = f64::INFINITY;
    let mut front = Vec::new();
    for e in sorted {
        if measure(e) < best {
            best = measure(e);
            front.push(ParetoPoint {
                pipeline: e.pipeline.clone(),
                setting: e.label.clone(),
                seconds: e.seconds,
                rel_l2_outside_emitters: measure(e),
                rel_l2: e.error.rel_l2,
            });
        }
    }
    front
}

/// Each pipeline's floor, in the order the pipelines first appear.
#[must_use]
pub fn error_floors(entries: &[CompareEntry]) -> Vec<ErrorFloor> {
    let mut floors: Vec<ErrorFloor> = Vec::new();
    for e in entries.iter().filter(|e| measure(e).is_finite()) {
        match floors.iter_mut().find(|f| f.pipeline == e.pipeline) {
            Some(f) if measure(e) < f.rel_l2_outside_emitters => {
                f.setting.clone_from(&e.label);
                f.rel_l2_outside_emitters = measure(e);
                f.rel_l2 = e.error.rel_l2;
            }
            Some(_) => {}
            None => floors.push(ErrorFloor {
                pipeline: e.pipeline.clone(),
                setting: e.label.clone(),
                rel_l2_outside_emitters: measure(e),
                rel_l2: e.error.rel_l2,
            }),
        }
    }
    floors
}

/// `pareto.md`: the front, the floors and the renders that failed.
#[must_use]
pub fn pareto_markdown(report: &super::CompareReport) -> String {
    let mut s = format!(
        "# Pareto front: {} at {}x{}, {} threads\n\nReference: {}\n\n\
         Error is the relative L2 distance from the reference outside the emitters (their \
         pixels and a 1-pixel ring masked); the whole image's is beside it.\n\n\
         | error outside emitters | whole image | fastest pipeline | setting | seconds |\n\
         |---|---|---|---|---|\n",
        report.scene, report.width, report.height, report.threads, report.reference.source
    );
    for p in &report.pareto {
        s.push_str(&format!(
            "| {:.4} | {:.4} | {} | {} | {:.4} |\n",
            p.rel_l2_outside_emitters, p.rel_l2, p.pipeline, p.setting, p.seconds
        ));
    }
    s.push_str("\n## Error floors\n\n| pipeline | lowest error outside emitters | whole image | at |\n|---|---|---|---|\n");
    for f in &report.floors {
        s.push_str(&format!(
            "| {} | {:.4} | {:.4} | {} |\n",
            f.pipeline, f.rel_l2_outside_emitters, f.rel_l2, f.setting
        ));
    }
    if !report.failures.is_empty() {
        s.push_str("\n## Not rendered\n\n| pipeline | setting | why |\n|---|---|---|\n");
        for f in &report.failures {
            s.push_str(&format!(
                "| {} | {} | {} |\n",
                f.pipeline,
                f.setting,
                f.reason.replace('|', "\\|")
            ));
        }
    }
    s
}
