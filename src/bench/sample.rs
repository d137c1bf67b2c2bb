//! One render of a case, measured: read off a render report (the in-process `RenderReport`
//! or a child's `--report` JSON, so both ways measure the same fields).

use std::collections::BTreeMap;

use foley_engine::metrics::ErrorMetrics;
use serde_json::Value;

/// What one render of a case measured.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Wall seconds from the scene loaded to the image ready (the report's `seconds`).
    pub seconds: f64,
    /// Instructions the whole render process retired (`--counter instructions`).
    pub instructions: Option<u64>,
    /// Seconds per stage.
    pub stages: Vec<(String, f64)>,
    /// The report's counters.
    pub counts: BTreeMap<String, u64>,
    /// Error against the case's reference.
    pub error: Option<ErrorMetrics>,
    /// Pipeline, scene, width and height as the report gives them.
    pub pipeline: String,
    /// Scene name or path.
    pub scene: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
}

impl Sample {
    /// Reads a report. Only `seconds` is required (an earlier binary's report may lack the
    /// rest); `seconds` must be finite and positive.
    ///
    /// # Errors
    /// A report without a usable `seconds`.
    pub fn from_report(report: &Value) -> Result<Self, String> {
        let seconds = report["seconds"]
            .as_f64()
            .filter(|s| s.is_finite() && *s > 0.0)
            .ok_or_else(|| format!("the report's seconds {} is not a time", report["seconds"]))?;
        let stages = report["stages"]
            .as_array()
            .map(|stages| {
                stages
                    .iter()
                    .filter_map(|s| Some((s["name"].as_str()?.to_owned(), s["seconds"].as_f64()?)))
                    .collect()
            })
            .unwrap_or_default();
        let counts = report["counts"]
            .as_object()
            .map(|c| {
                c.iter()
                    .filter_map(|(k, v)| Some((k.clone(), v.as_u64()?)))
                    .collect()
            })
            .unwrap_or_default();
        let error = serde_json::from_value(report["error"].clone()).ok();
        let text = |key: &str| report[key].as_str().unwrap_or_default().to_owned();
        let size = |key: &str| {
            report[key]
                .as_u64()
                .and_then(|v| u32::try_from(v).ok())
                .unwrap_or(0)
        };
        Ok(Self {
            seconds,
            instructions: None,
            stages,
            counts,
            error,
            pipeline: text("pipeline"),
            scene: text("scene"),
            width: size("width"),
            height: size("height"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_report_without_seconds_is_refused() {
        assert!(Sample::from_report(&serde_json::json!({ "pipeline": "raytrace" })).is_err());
        assert!(Sample::from_report(&serde_json::json!({ "seconds": -1.0 })).is_err());
        let s = Sample::from_report(&serde_json::json!({
            "seconds": 0.5, "stages": [{ "name": "display", "seconds": 0.1 }],
            "counts": { "rays": 7 }, "error": null, "width": 4
        }))
        .expect("a report");
        assert_eq!((s.seconds, s.width, s.counts["rays"]), (0.5, 4, 7));
        assert_eq!(s.stages, vec![("display".to_owned(), 0.1)]);
        assert!(s.error.is_none());
    }
}
