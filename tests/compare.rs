//! `foley compare`: every pipeline at every quality level against a reference, with the files
//! DESIGN 7 names, and error that falls as the samples rise.

use foley::compare::{CompareOptions, LEVELS, PIPELINES, compare};

#[test]
fn compare_writes_the_curve_and_its_error_falls_with_samples() {
    let dir = tempfile::tempdir().expect("temp dir");
    let report = compare(&CompareOptions {
        scene: "cornell-box".into(),
        reference: None,
        out: dir.path().to_path_buf(),
        width: Some(48),
        height: Some(48),
        threads: Some(2),
    })
    .expect("compares");
    assert_eq!(report.entries.len(), PIPELINES.len() * LEVELS.len());
    for name in [
        "report.json",
        "sheet.png",
        "error_vs_time.svg",
        "reference.exr",
    ] {
        assert!(dir.path().join(name).is_file(), "{name} written");
    }
    for e in &report.entries {
        assert!(dir.path().join(&e.image).is_file(), "{} written", e.image);
        assert!(e.seconds > 0.0 && e.error.rmse.is_finite());
    }
    // Against raytrace at 64 spp, its own error falls as its samples rise; bsp-phong paints the
    // same visible surfaces as zbuffer-phong, so their curves match.
    let rmse = |p: &str| -> Vec<f64> {
        report
            .entries
            .iter()
            .filter(|e| e.pipeline == p)
            .map(|e| e.error.rmse)
            .collect()
    };
    let traced = rmse("raytrace");
    assert!(traced.windows(2).all(|w| w[1] < w[0]), "{traced:?}");
    let phong = rmse("zbuffer-phong");
    // The local pipelines compute no shadows: further from the reference than the tracer.
    assert!(
        phong[2] > traced[2],
        "phong {phong:?} vs raytrace {traced:?}"
    );
    let patches: Vec<&str> = report
        .entries
        .iter()
        .filter(|e| e.pipeline == "radiosity")
        .map(|e| e.settings["patch_size"].as_str())
        .collect();
    assert_eq!(patches, ["0.4", "0.2", "0.1"]);
    let bsp = rmse("bsp-phong");
    for (a, b) in phong.iter().zip(&bsp) {
        assert!((a - b).abs() <= 0.05 * a, "bsp {b} vs z-buffer {a}");
    }
    let svg = std::fs::read_to_string(dir.path().join("error_vs_time.svg")).unwrap();
    assert_eq!(svg.matches("<polyline").count(), PIPELINES.len());
}
