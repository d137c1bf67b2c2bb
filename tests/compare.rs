//! `foley compare` against the path-traced reference: every pipeline along its own ladder,
//! the error over the whole image and outside the emitters (fewer pixels), the Pareto front below the local
//! pipelines' floors held by radiosity (the only pipeline with interreflection), the files, and
//! a pipeline that refuses the scene reported without stopping the others.

use foley::compare::plot::COLOURS;
use foley::compare::{CompareOptions, CompareReport, PIPELINES, compare};

fn run(
    scene: &str,
    size: u32,
    levels: usize,
    seconds: f64,
    dir: &std::path::Path,
) -> CompareReport {
    let mut opts = CompareOptions::new(scene);
    opts.out = dir.join("out");
    opts.cache = Some(dir.join("cache"));
    opts.width = Some(size);
    opts.height = Some(size);
    opts.threads = Some(2);
    opts.levels = levels;
    opts.reference_settings.seconds = seconds;
    opts.reference_settings.target_noise = 0.01;
    compare(&opts).expect("compares")
}

#[test]
fn on_the_cornell_box_the_front_below_the_local_floors_is_radiosity() {
    let dir = tempfile::tempdir().expect("temp dir");
    let report = run("cornell-box", 24, 2, 4.0, dir.path());
    let out = dir.path().join("out");
    assert_eq!(report.entries.len(), PIPELINES.len() * 2);
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    for name in [
        "report.json",
        "sheet.png",
        "error_vs_time.svg",
        "pareto.md",
        "reference.exr",
    ] {
        assert!(out.join(name).is_file(), "{name} written");
    }
    let pixels = 24 * 24;
    let masked = report.reference.masked_pixels;
    assert!(masked > 0 && masked < pixels / 4, "{masked} pixels masked");
    for e in &report.entries {
        assert!(out.join(&e.image).is_file() && out.join(&e.error_image).is_file());
        assert!(e.seconds > 0.0);
        assert_eq!(e.error.pixels, pixels);
        assert_eq!(e.error_outside_emitters.pixels, pixels - masked);
    }
    // Every pipeline has a floor; the local ones' lowest is above radiosity's.
    assert_eq!(report.floors.len(), PIPELINES.len());
    let local_floor = report
        .floors
        .iter()
        .filter(|f| f.pipeline != "radiosity")
        .map(|f| f.rel_l2_outside_emitters)
        .fold(f64::INFINITY, f64::min);
    let below: Vec<_> = report
        .pareto
        .iter()
        .filter(|p| p.rel_l2_outside_emitters < local_floor)
        .collect();
    assert!(
        !below.is_empty(),
        "no front point below {local_floor}: {:?}",
        report.pareto
    );
    assert!(below.iter().all(|p| p.pipeline == "radiosity"), "{below:?}");
    // The front falls as it gets slower.
    assert!(
        report
            .pareto
            .windows(2)
            .all(|w| w[1].seconds >= w[0].seconds
                && w[1].rel_l2_outside_emitters < w[0].rel_l2_outside_emitters)
    );
    // The plot: six colours, every pipeline in the legend, labelled axes.
    let svg = std::fs::read_to_string(out.join("error_vs_time.svg"))
        .unwrap()
        .to_lowercase();
    for c in COLOURS {
        let hex = format!("#{:02x}{:02x}{:02x}", c.0, c.1, c.2);
        assert!(svg.contains(&hex), "{hex} in the plot");
    }
    for p in PIPELINES {
        assert!(
            svg.contains(&format!(">\n{}\n<", p.name())),
            "{p} in the legend"
        );
    }
    assert!(svg.contains("seconds") && svg.contains("relative l2 error outside the emitters"));
    assert!(svg.contains("24x24, 2 threads"));
    let md = std::fs::read_to_string(out.join("pareto.md")).unwrap();
    assert!(md.matches("| radiosity |").count() >= below.len());
    // A second run reads the reference from the cache and measures the same errors.
    let again = run("cornell-box", 24, 1, 4.0, dir.path());
    assert!(again.reference.cached);
    // The cache's JSON gives the stored figures back to the last bits serde_json's float
    // parser keeps (one ulp).
    let (a, b) = (
        again.reference.stats.as_ref().expect("stats"),
        report.reference.stats.as_ref().expect("stats"),
    );
    assert_eq!(
        (a.spp, a.passes, &a.stopped_by),
        (b.spp, b.passes, &b.stopped_by)
    );
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-12 * y.abs().max(1e-300);
    assert!(
        close(a.seconds, b.seconds)
            && close(a.standard_error, b.standard_error)
            && close(a.relative_noise, b.relative_noise),
        "{a:?} against {b:?}"
    );
}

#[test]
fn a_pipeline_that_refuses_the_scene_gets_a_row_and_the_rest_still_run() {
    // phong-spheres has rho = pi k_d O_d = 1.41: radiosity refuses it, the others render.
    let dir = tempfile::tempdir().expect("temp dir");
    let report = run("phong-spheres", 16, 1, 1.0, dir.path());
    assert_eq!(report.failures.len(), 1, "{:?}", report.failures);
    assert_eq!(report.failures[0].pipeline, "radiosity");
    assert!(
        report.failures[0].reason.contains("rho"),
        "{}",
        report.failures[0].reason
    );
    assert_eq!(report.entries.len(), PIPELINES.len() - 1);
    let md = std::fs::read_to_string(dir.path().join("out/pareto.md")).unwrap();
    assert!(md.contains("## Not rendered") && md.contains("| radiosity |"));
    let svg = std::fs::read_to_string(dir.path().join("out/error_vs_time.svg")).unwrap();
    assert!(svg.contains("radiosity (not rendered)"));
}
