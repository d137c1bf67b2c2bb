//! `foley bench`: a suite runs, writes bench.json, compares against a baseline and says so in
//! its exit code; bad suites are refused by name.

mod common;

use common::*;

const SUITE: &str = r#"{
  "name": "smoke",
  "repeats": 3,
  "tolerance": 0.5,
  "cases": [
    { "name": "flat", "scene": "cornell-box", "pipeline": "zbuffer-flat", "width": 32, "height": 32 },
    { "name": "traced", "scene": "glass-and-mirror", "pipeline": "raytrace", "width": 24, "height": 24,
      "spp": 2, "settings": { "max_depth": "2" }, "repeats": 1 }
  ]
}"#;

fn bench_json(dir: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("bench.json")).expect("bench.json written");
    serde_json::from_str(&text).expect("bench.json is JSON")
}

#[test]
fn a_suite_runs_and_compares_with_its_baseline() {
    let dir = tempfile::tempdir().expect("tmp");
    let suite = at(dir.path(), "suite.json");
    std::fs::write(&suite, SUITE).expect("write suite");
    let out = at(dir.path(), "first");
    let r = run(&["bench", "--suite", s(&suite), "--out", s(&out)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let first = bench_json(&out);
    let cases = first["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 2);
    assert_eq!(cases[0]["repeats"], 3);
    assert_eq!(cases[1]["repeats"], 1);
    assert_eq!(cases[1]["width"], 24);
    assert!(cases[1]["counts"]["refracted_rays"].as_u64().expect("rays") > 0);
    for c in cases {
        let (lo, mid, hi) = (
            c["min_seconds"].as_f64().unwrap(),
            c["median_seconds"].as_f64().unwrap(),
            c["max_seconds"].as_f64().unwrap(),
        );
        assert!(0.0 < lo && lo <= mid && mid <= hi, "{c}");
        assert!(c["ratio"].is_null() && c["regression"] == false);
        assert!(c["stages"]["display"].as_f64().is_some());
    }

    // A baseline 1000x faster: every case regressed, exit code 3.
    let mut fast = first.clone();
    for c in fast["cases"].as_array_mut().unwrap() {
        let m = c["median_seconds"].as_f64().unwrap();
        c["median_seconds"] = serde_json::json!(m / 1000.0);
    }
    let baseline = at(dir.path(), "fast.json");
    std::fs::write(&baseline, fast.to_string()).expect("write");
    let out2 = at(dir.path(), "second");
    let r = run(&[
        "bench",
        "--suite",
        s(&suite),
        "--out",
        s(&out2),
        "--baseline",
        s(&baseline),
    ]);
    assert_eq!(
        r.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let second = bench_json(&out2);
    assert_eq!(second["regressions"].as_array().unwrap().len(), 2);
    assert!(second["cases"][0]["ratio"].as_f64().unwrap() > 10.0);

    // A baseline 1000x slower: no regression.
    let mut slow = first.clone();
    for c in slow["cases"].as_array_mut().unwrap() {
        let m = c["median_seconds"].as_f64().unwrap();
        c["median_seconds"] = serde_json::json!(m * 1000.0);
    }
    std::fs::write(&baseline, slow.to_string()).expect("write");
    let r = run(&[
        "bench",
        "--suite",
        s(&suite),
        "--out",
        s(&out2),
        "--baseline",
        s(&baseline),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(bench_json(&out2)["cases"][1]["ratio"].as_f64().unwrap() < 0.1);
}

#[test]
fn bad_suites_are_refused_naming_the_file_and_the_fault() {
    let dir = tempfile::tempdir().expect("tmp");
    for (text, needle) in [
        (
            r#"{"name": "x", "cases": [{"name": "a", "scene": "cornell-box", "pipeline": "nope"}]}"#,
            "nope",
        ),
        (
            r#"{"name": "x", "cases": [{"name": "a", "scene": "cornell-box", "pipeline": "raytrace", "spd": 2}]}"#,
            "spd",
        ),
        (
            r#"{"name": "x", "repeats": 0, "cases": [{"name": "a", "scene": "cornell-box", "pipeline": "raytrace"}]}"#,
            "repeats 0",
        ),
        (r#"{"name": "x", "cases": []}"#, "no case"),
        (
            r#"{"name": "x", "cases": [{"name": "a", "scene": "cornell-box", "pipeline": "raytrace"}, {"name": "a", "scene": "cornell-box", "pipeline": "raytrace"}]}"#,
            "twice",
        ),
        (
            r#"{"name": "x", "cases": [{"name": "a", "scene": "missing.gltf", "pipeline": "raytrace"}]}"#,
            "missing.gltf",
        ),
        ("not json", "suite.json"),
    ] {
        let suite = at(dir.path(), "suite.json");
        std::fs::write(&suite, text).expect("write");
        let r = run(&[
            "bench",
            "--suite",
            s(&suite),
            "--out",
            s(&at(dir.path(), "o")),
        ]);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{text}: {err}");
        assert!(
            err.contains(needle) && err.contains("suite.json"),
            "{text}: {err}"
        );
        assert_eq!(err.matches("error:").count(), 1, "{err}");
    }
}
