//! `bencher.json`: a `bench.json` in Bencher Metric Format (BMF), the JSON that `bencher run
//! --adapter json` and other dashboards read: `{ "<benchmark>": { "<measure>": { "value",
//! "lower_value", "upper_value" } } }`. Each case is a benchmark; its measures are `latency`
//! (ns: median, min, max), `instructions` when counted, each error figure against the
//! reference (`rmse`, `rel-l2`, `psnr`, `mae`, `max-abs`), `baseline-ratio` with its interval
//! under `--baseline-bin`, and every count (the report's key in kebab case).

use serde_json::{Map, Value, json};

use super::BenchReport;

/// A measure slug from a report key (`triangles_drawn` -> `triangles-drawn`).
fn slug(key: &str) -> String {
    key.to_ascii_lowercase().replace('_', "-")
}

fn spread(value: f64, low: f64, high: f64) -> Value {
    json!({ "value": value, "lower_value": low, "upper_value": high })
}

/// The BMF document of `report`.
#[must_use]
pub fn bencher_json(report: &BenchReport) -> Value {
    let mut benchmarks = Map::new();
    for case in &report.cases {
        let mut measures = Map::new();
        measures.insert(
            "latency".into(),
            spread(
                case.median_seconds * 1e9,
                case.min_seconds * 1e9,
                case.max_seconds * 1e9,
            ),
        );
        if let Some(i) = &case.instructions {
            measures.insert("instructions".into(), spread(i.median, i.min, i.max));
        }
        if let Some(p) = &case.paired {
            measures.insert(
                "baseline-ratio".into(),
                spread(p.ratio, p.ratio_low, p.ratio_high),
            );
        }
        if let Some(e) = &case.error {
            for (name, value) in [
                ("rmse", Some(e.rmse)),
                ("rel-l2", Some(e.rel_l2)),
                ("psnr", e.psnr),
                ("mae", Some(e.mae)),
                ("max-abs", Some(e.max_abs)),
            ] {
                if let Some(v) = value.filter(|v| v.is_finite()) {
                    measures.insert(name.into(), json!({ "value": v }));
                }
            }
        }
        for (key, n) in &case.counts {
            measures
                .entry(slug(key))
                .or_insert_with(|| json!({ "value": *n as f64 }));
        }
        benchmarks.insert(case.name.clone(), Value::Object(measures));
    }
    Value::Object(benchmarks)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_are_kebab_case() {
        assert_eq!(slug("bvh_build_microseconds"), "bvh-build-microseconds");
    }
}
