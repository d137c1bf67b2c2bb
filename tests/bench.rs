//! `foley bench`: a suite runs, writes bench.json and bencher.json (Bencher Metric Format),
//! appends to its history, compares against a baseline file or binary and says so in its exit
//! code, counts instructions, runs in shards that merge into the unsharded report; bad suites
//! are refused by name.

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
    read_json(&dir.join("bench.json"))
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("JSON")
}

/// Checks `bencher.json` against Bencher Metric Format (its JSON schema: an object of
/// benchmarks, each an object of measures, each with a numeric `value` and optional numeric
/// `lower_value`, `upper_value`) and against `bench.json`: one benchmark per case, `latency`
/// in nanoseconds from the median, min and max, every count and error figure a measure.
fn check_bencher(dir: &std::path::Path) -> serde_json::Value {
    let bmf = read_json(&dir.join("bencher.json"));
    let bench = bench_json(dir);
    let benchmarks = bmf.as_object().expect("BMF is an object of benchmarks");
    let cases = bench["cases"].as_array().expect("cases");
    assert_eq!(benchmarks.len(), cases.len());
    for (name, measures) in benchmarks {
        let measures = measures
            .as_object()
            .expect("a benchmark is an object of measures");
        assert!(!measures.is_empty() && !name.is_empty());
        for (slug, m) in measures {
            assert!(!slug.is_empty() && slug.len() <= 64, "{slug}");
            let value = m["value"]
                .as_f64()
                .unwrap_or_else(|| panic!("{name}/{slug}: value {m}"));
            assert!(value.is_finite(), "{name}/{slug}");
            for key in m.as_object().expect("a measure is an object").keys() {
                assert!(
                    ["value", "lower_value", "upper_value"].contains(&key.as_str()),
                    "{key}"
                );
            }
            if let Some(lo) = m.get("lower_value") {
                assert!(
                    lo.as_f64().expect("numeric lower_value") <= value,
                    "{name}/{slug}: {m}"
                );
            }
            if let Some(hi) = m.get("upper_value") {
                assert!(
                    value <= hi.as_f64().expect("numeric upper_value"),
                    "{name}/{slug}: {m}"
                );
            }
        }
    }
    for c in cases {
        let m = &bmf[c["name"].as_str().unwrap()];
        let ns = |k: &str| c[k].as_f64().unwrap() * 1e9;
        assert!((m["latency"]["value"].as_f64().unwrap() - ns("median_seconds")).abs() < 1.0);
        assert!((m["latency"]["lower_value"].as_f64().unwrap() - ns("min_seconds")).abs() < 1.0);
        assert!((m["latency"]["upper_value"].as_f64().unwrap() - ns("max_seconds")).abs() < 1.0);
        for (key, n) in c["counts"].as_object().unwrap() {
            let slug = key.replace('_', "-");
            assert_eq!(m[&slug]["value"].as_f64(), n.as_f64(), "{slug}");
        }
        if let Some(e) = c["error"].as_object() {
            assert_eq!(m["rmse"]["value"], e["rmse"]);
            assert_eq!(m["rel-l2"]["value"], e["rel_l2"]);
            assert_eq!(m["max-abs"]["value"], e["max_abs"]);
        }
    }
    bmf
}

/// The lines of a history file, each parsed.
fn history_lines(path: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .expect("history written")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}")))
        .collect()
}

#[test]
fn a_suite_runs_and_compares_with_its_baseline() {
    let dir = tempfile::tempdir().expect("tmp");
    let suite = at(dir.path(), "suite.json");
    std::fs::write(&suite, SUITE).expect("write suite");
    let out = at(dir.path(), "first");
    let history = at(dir.path(), "history.jsonl");
    let r = foley()
        .args(["bench", "--suite", s(&suite), "--out", s(&out)])
        .args(["--history", s(&history)])
        .env("FOLEY_COMMIT", "0123abc")
        .output()
        .expect("foley runs");
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let first = bench_json(&out);
    check_bencher(&out);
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
        "--history",
        s(&history),
    ]);
    assert_eq!(
        r.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let second = bench_json(&out2);
    assert_eq!(second["regressions"].as_array().unwrap().len(), 2);

    // One line per run, each a whole JSON object with the run's medians.
    let lines = history_lines(&history);
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["commit"], "0123abc");
    // Without FOLEY_COMMIT (and GITHUB_SHA): git's hash of HEAD, or null outside a checkout.
    let commit = &lines[1]["commit"];
    assert!(
        commit.is_null()
            || std::env::var("GITHUB_SHA").is_ok()
            || commit
                .as_str()
                .is_some_and(|c| c.len() == 40 && c.bytes().all(|b| b.is_ascii_hexdigit())),
        "{commit}"
    );
    for (line, report) in lines.iter().zip([&first, &second]) {
        assert_eq!(line["suite"], "smoke");
        let date = line["date"].as_str().expect("date");
        assert!(
            date.len() == 20 && date.ends_with('Z') && date.as_bytes()[10] == b'T',
            "{date}"
        );
        assert!(line["machine"]["cores"].as_u64().expect("cores") >= 1);
        assert!(!line["machine"]["cpu"].as_str().expect("cpu").is_empty());
        assert!(!line["machine"]["os"].as_str().expect("os").is_empty());
        for c in report["cases"].as_array().unwrap() {
            let name = c["name"].as_str().unwrap();
            assert_eq!(line["cases"][name]["median_seconds"], c["median_seconds"]);
        }
    }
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

/// `bench.json` without what changes from run to run: timings, the counts that are timings,
/// comparisons.
fn without_timings(mut report: serde_json::Value) -> serde_json::Value {
    for c in report["cases"].as_array_mut().expect("cases") {
        let c = c.as_object_mut().unwrap();
        for key in [
            "median_seconds",
            "min_seconds",
            "max_seconds",
            "ratio",
            "paired",
        ] {
            c.remove(key);
        }
        for t in c["stages"].as_object_mut().unwrap().values_mut() {
            *t = serde_json::Value::Null;
        }
        c["counts"]
            .as_object_mut()
            .unwrap()
            .retain(|k, _| !k.ends_with("_microseconds"));
    }
    report
}

#[test]
fn sharded_then_merged_equals_unsharded() {
    let dir = tempfile::tempdir().expect("tmp");
    let reference = at(dir.path(), "ref.exr");
    let r = run(&[
        "render",
        "cornell-box",
        "--pipeline",
        "raytrace",
        "--width",
        "16",
        "--height",
        "16",
        "--spp",
        "4",
        "-o",
        s(&reference),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let suite = at(dir.path(), "suite.json");
    std::fs::write(
        &suite,
        r#"{ "name": "shards", "repeats": 1, "cases": [
  { "name": "flat", "scene": "cornell-box", "pipeline": "zbuffer-flat", "width": 16, "height": 16, "reference": "ref.exr" },
  { "name": "gouraud", "scene": "cornell-box", "pipeline": "zbuffer-gouraud", "width": 16, "height": 16, "reference": "ref.exr" },
  { "name": "traced", "scene": "cornell-box", "pipeline": "raytrace", "width": 16, "height": 16, "reference": "ref.exr" }
] }"#,
    )
    .expect("write suite");
    let bench = |out: &str, extra: &[&str]| {
        let out = at(dir.path(), out);
        let r = foley()
            .args(["bench", "--suite", s(&suite), "--out", s(&out)])
            .args(extra)
            .output()
            .expect("foley runs");
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        out
    };
    let whole = bench("whole", &[]);
    let one = bench("one", &["--shard", "1/2"]);
    let two = bench("two", &["--shard", "2/2"]);
    let names = |dir: &std::path::Path| -> Vec<String> {
        bench_json(dir)["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["name"].as_str().unwrap().to_owned())
            .collect()
    };
    // Case k goes to shard k mod 2 + 1.
    assert_eq!(names(&one), ["flat", "traced"]);
    assert_eq!(names(&two), ["gouraud"]);
    assert_eq!(
        bench_json(&two)["shard"],
        serde_json::json!({ "index": 2, "count": 2 })
    );

    let merged = at(dir.path(), "merged");
    let history = at(dir.path(), "history.jsonl");
    // Given in either order, as folders or as files.
    let r = run(&[
        "bench",
        "merge",
        s(&two),
        s(&one.join("bench.json")),
        "--out",
        s(&merged),
        "--history",
        s(&history),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let (m, w) = (bench_json(&merged), bench_json(&whole));
    assert!(m["cases"][2]["error"]["rmse"].as_f64().expect("an error") > 0.0);
    assert!(
        m["cases"][0]["counts"]["triangles_drawn"]
            .as_u64()
            .expect("counts")
            > 0
    );
    assert_eq!(without_timings(m), without_timings(w));
    let (bm, bw) = (check_bencher(&merged), check_bencher(&whole));
    for (name, measures) in bw.as_object().unwrap() {
        for (slug, v) in measures.as_object().unwrap() {
            if slug != "latency" && !slug.ends_with("-microseconds") {
                assert_eq!(&bm[name][slug], v, "{name}/{slug}");
            }
        }
        assert_eq!(
            bm[name].as_object().unwrap().len(),
            measures.as_object().unwrap().len()
        );
    }
    assert_eq!(
        history_lines(&history)[0]["cases"]
            .as_object()
            .unwrap()
            .len(),
        3
    );

    // A shard missing, a shard twice, a report that is not a shard: refused by name.
    for (inputs, needle) in [
        (vec![&one], "shard 2/2 is missing"),
        (vec![&one, &two, &one], "given twice"),
        (vec![&whole, &one], "not a shard"),
    ] {
        let mut args = vec!["bench", "merge"];
        args.extend(inputs.iter().map(|p| s(p)));
        args.extend(["--out", s(&merged)]);
        let r = run(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{err}");
        assert!(err.contains(needle), "{err}");
    }
    let r = run(&["bench", "--suite", s(&suite), "--shard", "3/2"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("--shard") && err.contains("3/2"),
        "{err}"
    );
}

const ONE_CASE: &str = r#"{ "name": "one", "repeats": 3, "tolerance": 1.0, "cases": [
  { "name": "flat", "scene": "cornell-box", "pipeline": "zbuffer-flat", "width": 32, "height": 32, "threads": 1,
    "settings": { "shadows": "off" } }
] }"#;

/// A case long enough (about 0.1 s) that the pairs' ratio is not all process noise.
const PAIRED_CASE: &str = r#"{ "name": "paired", "repeats": 5, "tolerance": 1.0, "cases": [
  { "name": "traced", "scene": "glass-and-mirror", "pipeline": "raytrace", "width": 48, "height": 48,
    "threads": 1 }
] }"#;

#[test]
fn a_binary_against_itself_is_no_regression() {
    let dir = tempfile::tempdir().expect("tmp");
    let suite = at(dir.path(), "suite.json");
    std::fs::write(&suite, PAIRED_CASE).expect("write suite");
    // The baseline is this binary behind a script that logs each run.
    let log = at(dir.path(), "runs.log");
    let baseline = at(dir.path(), "baseline.sh");
    std::fs::write(
        &baseline,
        format!(
            "#!/bin/sh\necho run >> '{}'\nexec '{}' \"$@\"\n",
            s(&log),
            env!("CARGO_BIN_EXE_foley")
        ),
    )
    .expect("write script");
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&baseline, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    let out = at(dir.path(), "out");
    let r = run(&[
        "bench",
        "--suite",
        s(&suite),
        "--out",
        s(&out),
        "--baseline-bin",
        s(&baseline),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        std::fs::read_to_string(&log)
            .expect("the baseline ran")
            .lines()
            .count(),
        5
    );
    let report = bench_json(&out);
    let p = &report["cases"][0]["paired"];
    let f = |k: &str| p[k].as_f64().unwrap_or_else(|| panic!("{k}: {p}"));
    assert_eq!(p["measure"], "seconds");
    assert!(f("median") > 0.0 && f("baseline_median") > 0.0, "{p}");
    assert!((f("ratio") - f("median") / f("baseline_median")).abs() < 1e-9);
    assert!(
        f("ratio_low") <= f("ratio") && f("ratio") <= f("ratio_high"),
        "{p}"
    );
    // No bound on the ratio itself: two timings of one binary on a shared machine can differ
    // 2x (seen in CI); the verdict, which weighs the interval, is what must hold.
    assert!(f("ratio").is_finite() && f("ratio") > 0.0, "{p}");
    assert_ne!(p["verdict"], "regression");
    assert_eq!(report["regressions"].as_array().unwrap().len(), 0);
    assert!(!std::fs::read_dir(&out).unwrap().any(|e| {
        e.unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with(".scratch")
    }));
    let bmf = check_bencher(&out);
    assert_eq!(bmf["traced"]["baseline-ratio"]["value"], p["ratio"]);
}

#[test]
fn instructions_are_counted_or_refused_clearly() {
    let dir = tempfile::tempdir().expect("tmp");
    let suite = at(dir.path(), "suite.json");
    std::fs::write(
        &suite,
        ONE_CASE.replace(r#""repeats": 3"#, r#""repeats": 1"#),
    )
    .expect("write");
    let out = at(dir.path(), "out");
    let r = run(&[
        "bench",
        "--suite",
        s(&suite),
        "--out",
        s(&out),
        "--counter",
        "instructions",
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    if r.status.success() {
        let report = bench_json(&out);
        assert_eq!(report["counter"], "instructions");
        assert!(["perf", "valgrind-callgrind"].contains(&report["counter_tool"].as_str().unwrap()));
        let i = &report["cases"][0]["instructions"];
        // A render of even 32x32 pixels retires millions of instructions.
        assert!(i["min"].as_f64().unwrap() > 1e6, "{i}");
        assert!(i["min"] == i["median"] && i["median"] == i["max"], "{i}");
        assert_eq!(
            check_bencher(&out)["flat"]["instructions"]["value"],
            i["median"]
        );
    } else {
        assert!(
            err.contains("--counter instructions") && err.contains("valgrind"),
            "{err}"
        );
    }
    // With neither tool on the PATH: one clear error, no bench.json.
    let empty = at(dir.path(), "no-tools");
    std::fs::create_dir(&empty).expect("mkdir");
    let out2 = at(dir.path(), "out2");
    let r = foley()
        .args([
            "bench",
            "--suite",
            s(&suite),
            "--out",
            s(&out2),
            "--counter",
            "instructions",
        ])
        .env("PATH", &empty)
        .output()
        .expect("foley runs");
    let err = String::from_utf8_lossy(&r.stderr);
    assert_eq!(r.status.code(), Some(1), "{err}");
    assert_eq!(err.matches("error:").count(), 1, "{err}");
    assert!(
        err.contains("--counter instructions") && err.contains("perf") && err.contains("valgrind"),
        "{err}"
    );
    assert!(!out2.join("bench.json").exists());
}
