//! `error_vs_time.svg`, drawn with plotters' SVG backend (its text needs no font files):
//! relative L2 error outside the emitters against seconds, log-log, one colour and marker per
//! pipeline, the legend in its own panel right of the axes so it never covers a point.

use std::path::Path;

use foley_pipelines::PipelineName;
use plotters::element::{Drawable, PointCollection};
use plotters::prelude::*;

use super::CompareReport;

/// One colour per pipeline, in [`PipelineName::ALL`] order (Tableau 10's first six).
pub const COLOURS: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0x8c, 0x56, 0x4b),
];

/// Draws marker `k` at each point of `$points` with `$draw` (filled circle, hollow circle,
/// filled triangle, hollow square, cross, filled square): one arm per element type.
macro_rules! markers {
    ($draw:expr, $k:expr, $points:expr, $colour:expr) => {{
        let (filled, hollow) = ($colour.filled(), $colour.stroke_width(2));
        let points = $points;
        match $k % 6 {
            0 => $draw(points.map(|p| Circle::new(p, 5, filled))),
            1 => $draw(points.map(|p| Circle::new(p, 5, hollow))),
            2 => $draw(points.map(|p| TriangleMarker::new(p, 7, filled))),
            3 => $draw(
                points.map(|p| EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], hollow)),
            ),
            4 => $draw(points.map(|p| Cross::new(p, 5, hollow))),
            _ => $draw(
                points.map(|p| (EmptyElement::at(p) + Rectangle::new([(-4, -4), (4, 4)], filled))),
            ),
        }
    }};
}

/// Draws every element of `series` on `area` (pixel coordinates).
fn draw_each<DB: DrawingBackend, E>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    series: impl Iterator<Item = E>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    for<'b> &'b E: PointCollection<'b, (i32, i32)>,
    E: Drawable<DB>,
{
    for e in series {
        area.draw(&e)?;
    }
    Ok(())
}

/// The log range covering `values`, out to whole decades: plotters labels a log axis from its
/// first power of ten, so a range starting at 0.02 would have no tick below 0.1.
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite() && *v > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo.is_finite() && hi > 0.0 {
        let (a, b) = (lo.log10().floor(), hi.log10().ceil());
        // Just below the power of ten: log10(0.01) rounds to -1.9999999999999996, and plotters
        // would start the ticks at the next decade.
        10f64.powf(a) * (1.0 - 1e-9)..10f64.powf(if b > a { b } else { a + 1.0 })
    } else {
        1e-3..1.0
    }
}

/// Tick labels 1, 2, 3 and 5 times a power of ten, with two significant figures and no
/// trailing zeros (0.03, 0.5, 20); the other ticks keep their grid line but no text, so the
/// labels at the top of a decade do not overlap.
fn tick(v: &f64) -> String {
    let leading = (v / 10f64.powf(v.log10().floor())).round() as u32;
    if ![1, 2, 3, 5, 10].contains(&leading) {
        return String::new();
    }
    if *v >= 100.0 {
        return format!("{v:.0}");
    }
    let digits = (1 - v.abs().log10().floor() as i32).clamp(0, 8) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s
    }
}

/// Writes the plot of `report` to `path`.
pub fn write_error_plot(path: &Path, report: &CompareReport) -> Result<(), String> {
    let root = SVGBackend::new(path, (960, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (plot_area, legend_area) = root.split_horizontally(760);
    let measure = |e: &super::CompareEntry| e.error_outside_emitters.rel_l2;
    let xs = log_range(report.entries.iter().map(|e| e.seconds));
    let ys = log_range(report.entries.iter().map(measure));
    let title = format!(
        "{}: error against run time ({}x{}, {} threads)",
        report.scene, report.width, report.height, report.threads
    );
    let mut chart = ChartBuilder::on(&plot_area)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(80)
        .build_cartesian_2d(xs.log_scale(), ys.log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("seconds (scene loaded to image ready)")
        .y_desc("relative L2 error outside the emitters")
        .x_labels(40)
        .y_labels(40)
        .light_line_style(WHITE)
        .bold_line_style(RGBColor(0xd8, 0xd8, 0xd8))
        .x_label_formatter(&tick)
        .y_label_formatter(&tick)
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())?;
    let pipelines = PipelineName::ALL;
    for (k, pipeline) in pipelines.iter().enumerate() {
        let colour = COLOURS[k];
        let points: Vec<(f64, f64)> = report
            .entries
            .iter()
            .filter(|e| e.pipeline == pipeline.name())
            .map(|e| (e.seconds, measure(e)))
            .filter(|(x, y)| *x > 0.0 && *y > 0.0 && y.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(points.clone(), colour.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        markers!(
            |series| chart.draw_series(series).map(|_| ()),
            k,
            points.into_iter(),
            colour
        )
        .map_err(|e| e.to_string())?;
    }
    // The legend: its own panel, a line and the marker per pipeline, and the ones not rendered.
    let text = ("sans-serif", 15).into_font();
    for (k, pipeline) in pipelines.iter().enumerate() {
        let y = 70 + 28 * k as i32;
        let colour = COLOURS[k];
        let failed = report
            .failures
            .iter()
            .any(|f| f.pipeline == pipeline.name())
            && !report.entries.iter().any(|e| e.pipeline == pipeline.name());
        let name = if failed {
            format!("{pipeline} (not rendered)")
        } else {
            pipeline.to_string()
        };
        legend_area
            .draw(&PathElement::new(
                vec![(8, y), (40, y)],
                colour.stroke_width(2),
            ))
            .and_then(|()| {
                markers!(
                    |series| draw_each(&legend_area, series),
                    k,
                    std::iter::once((24, y)),
                    colour
                )
            })
            .and_then(|()| legend_area.draw(&Text::new(name, (48, y - 8), text.clone())))
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_whole_decades_around_the_data() {
        let r = log_range([0.0337, 0.57, -1.0, f64::NAN].into_iter());
        assert!(
            (r.start - 0.01).abs() < 1e-9 && (r.end - 1.0).abs() < 1e-12,
            "{r:?}"
        );
        let r = log_range([0.002, 43.6].into_iter());
        assert!(
            (r.start - 0.001).abs() < 1e-9 && (r.end - 100.0).abs() < 1e-9,
            "{r:?}"
        );
    }

    #[test]
    fn ticks_print_one_two_three_and_five_per_decade() {
        assert_eq!(tick(&0.03), "0.03");
        assert_eq!(tick(&0.5), "0.5");
        assert_eq!(tick(&20.0), "20");
        assert_eq!(tick(&1.0), "1");
        assert_eq!(tick(&0.001), "0.001");
        assert_eq!(tick(&0.7), "");
        assert_eq!(tick(&400.0), "");
    }
}
