//! Line plots of signals against time (or anything else), written as PNG and SVG.

use std::path::Path;

use anyhow::{ensure, Context};
use plotters::coord::ranged1d::ValueFormatter;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use flexbase::sim::Trace;

use super::{
    color, ensure_font, finite_bounds, linear_ticks, pad_range, scientific_tick, split_caption,
    FONT,
};

/// One curve of a [`line_plot`]: `y` against `x` (equal lengths), solid or dashed.
#[derive(Clone, Debug)]
pub struct Series<'a> {
    /// Legend entry.
    pub label: String,
    /// Abscissae (e.g. time in s).
    pub x: &'a [f64],
    /// Ordinates, in the unit of the plot's y label.
    pub y: &'a [f64],
    /// Dashed instead of solid.
    pub dashed: bool,
}

/// Column `column` of `trace` against its `time` column (s), or `None` if the trace has no
/// such column.
pub fn time_series<'a>(
    trace: &'a Trace,
    column: &str,
    label: &str,
    dashed: bool,
) -> Option<Series<'a>> {
    Some(Series {
        label: label.to_string(),
        x: trace.column("time")?,
        y: trace.column(column)?,
        dashed,
    })
}

/// Pixel size of a line plot's PNG (and SVG canvas).
const SIZE: (u32, u32) = (1000, 600);

/// On a log axis, values are drawn as `max(|y|, LOG_FLOOR)`.
const LOG_FLOOR: f64 = 1e-16;

/// Writes `<stem>.png` (1000×600 px) and `<stem>.svg`: `title` above, `x_label` and
/// `y_label` (with units) on the axes, a legend of the series' labels, and `caption`
/// (e.g. "Fig. 5: translational error e_t, proposed (N = 3) vs reference controller")
/// in a strip under the plot.
///
/// Robust to awkward data: non-finite samples are skipped (the line breaks there), a flat
/// signal gets a padded range, and with `log_y` the magnitude `|y|` is drawn, floored at
/// 10⁻¹⁶, which the y label then says.
///
/// # Errors
/// A series whose `x` and `y` lengths differ; a file that cannot be written.
pub fn line_plot(
    stem: &Path,
    title: &str,
    caption: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    log_y: bool,
) -> anyhow::Result<()> {
    ensure_font()?;
    for s in series {
        ensure!(
            s.x.len() == s.y.len(),
            "series `{}` has {} x values but {} y values",
            s.label,
            s.x.len(),
            s.y.len()
        );
    }
    let plot = Prepared::new(title, caption, x_label, y_label, series, log_y);
    let png = stem.with_extension("png");
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        plot.draw(&root).with_context(|| format!("drawing {}", png.display()))?;
        root.present().with_context(|| format!("writing {}", png.display()))?;
    }
    let svg = stem.with_extension("svg");
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        plot.draw(&root).with_context(|| format!("drawing {}", svg.display()))?;
        root.present().with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok(())
}

/// A line plot with its data cleaned up and its ranges chosen, ready to draw on any
/// backend.
struct Prepared<'s> {
    title: &'s str,
    caption: &'s str,
    x_label: &'s str,
    y_label: String,
    curves: Vec<Curve<'s>>,
    x_range: (f64, f64),
    /// In data units (also for a log axis).
    y_range: (f64, f64),
    log_y: bool,
    /// No series has a finite point.
    empty: bool,
}

/// One series, cleaned up.
struct Curve<'s> {
    label: &'s str,
    dashed: bool,
    /// The runs of consecutive finite points (the line breaks between them).
    stretches: Vec<Vec<(f64, f64)>>,
}

/// At most this many points per stretch are drawn; longer ones keep, per bucket of
/// consecutive samples, the first, the smallest and the largest value, so spikes and
/// envelopes survive on a 1000 px wide plot while PNG and SVG stay small and fast.
const MAX_POINTS: usize = 4000;

fn decimate(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let buckets = MAX_POINTS / 3;
    let size = points.len().div_ceil(buckets);
    let mut out = Vec::with_capacity(3 * buckets + 1);
    for chunk in points.chunks(size) {
        let (mut lo, mut hi) = (0, 0);
        for (k, p) in chunk.iter().enumerate() {
            if p.1 < chunk[lo].1 {
                lo = k;
            }
            if p.1 > chunk[hi].1 {
                hi = k;
            }
        }
        let mut keep = [0, lo.min(hi), lo.max(hi)];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last {
                out.push(chunk[k]);
                last = k;
            }
        }
    }
    if let Some(&end) = points.last() {
        if out.last() != Some(&end) {
            out.push(end);
        }
    }
    out
}

impl<'s> Prepared<'s> {
    fn new(
        title: &'s str,
        caption: &'s str,
        x_label: &'s str,
        y_label: &'s str,
        series: &'s [Series],
        log_y: bool,
    ) -> Self {
        let mut clamped = false;
        let curves: Vec<_> = series
            .iter()
            .map(|s| {
                let mut stretches = vec![Vec::new()];
                for (&x, &y) in s.x.iter().zip(s.y) {
                    let y = if log_y && y.is_finite() {
                        clamped |= y.abs() < LOG_FLOOR;
                        y.abs().max(LOG_FLOOR)
                    } else {
                        y
                    };
                    if x.is_finite() && y.is_finite() {
                        stretches.last_mut().expect("never empty").push((x, y));
                    } else if !stretches.last().expect("never empty").is_empty() {
                        stretches.push(Vec::new());
                    }
                }
                stretches.retain(|s| !s.is_empty());
                let stretches = stretches.into_iter().map(decimate).collect();
                Curve { label: s.label.as_str(), dashed: s.dashed, stretches }
            })
            .collect();
        let points = || curves.iter().flat_map(|c| c.stretches.iter().flatten());
        let x_bounds = finite_bounds(points().map(|p| p.0));
        let y_bounds = finite_bounds(points().map(|p| p.1));
        let empty = x_bounds.is_none();
        let x_range = match x_bounds {
            Some((lo, hi)) if hi > lo => (lo, hi),
            Some((lo, hi)) => pad_range(lo, hi),
            None => (0.0, 1.0),
        };
        let y_range = match (y_bounds, log_y) {
            (None, false) => (0.0, 1.0),
            (None, true) => (1e-3, 1.0),
            (Some((lo, hi)), false) => pad_range(lo, hi),
            (Some((lo, hi)), true) => {
                // Pad in decades: 5 % of the span, or half a decade around a flat line.
                let (llo, lhi) = (lo.log10(), hi.log10());
                let pad = if lhi - llo < 1e-9 { 0.5 } else { 0.05 * (lhi - llo) };
                (10f64.powf(llo - pad), 10f64.powf(lhi + pad))
            }
        };
        let y_label = if log_y && clamped {
            format!("{y_label}  (|value|, floored at 1e-16)")
        } else if log_y {
            format!("{y_label}  (|value|)")
        } else {
            y_label.to_string()
        };
        Prepared { title, caption, x_label, y_label, curves, x_range, y_range, log_y, empty }
    }

    /// The corner of the plot whose legend-sized box covers the fewest data points
    /// (upper right when tied).
    fn legend_corner(&self) -> SeriesLabelPosition {
        let scale = |v: f64, (lo, hi): (f64, f64), log: bool| {
            if log {
                (v.log10() - lo.log10()) / (hi.log10() - lo.log10())
            } else {
                (v - lo) / (hi - lo)
            }
        };
        // The legend's share of the plot: about 30 % of the width, 5 % of the height a row.
        let (w, h) = (0.3, 0.05 + 0.05 * self.curves.len() as f64);
        let corners = [
            (SeriesLabelPosition::UpperRight, true, true),
            (SeriesLabelPosition::UpperLeft, false, true),
            (SeriesLabelPosition::LowerRight, true, false),
            (SeriesLabelPosition::LowerLeft, false, false),
        ];
        let covered = |right: bool, upper: bool| {
            let points = self.curves.iter().flat_map(|c| c.stretches.iter().flatten());
            points
                .filter(|&&(x, y)| {
                    let (u, v) =
                        (scale(x, self.x_range, false), scale(y, self.y_range, self.log_y));
                    let in_x = if right { u >= 1.0 - w } else { u <= w };
                    let in_y = if upper { v >= 1.0 - h } else { v <= h };
                    in_x && in_y
                })
                .count()
        };
        corners
            .into_iter()
            .min_by_key(|&(_, right, upper)| covered(right, upper))
            .map_or(SeriesLabelPosition::UpperRight, |c| c.0)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)?;
        let area = split_caption(root, self.caption)?;
        let mut builder = ChartBuilder::on(&area);
        builder
            .caption(self.title, (FONT, 24))
            .margin(14)
            .x_label_area_size(56)
            .y_label_area_size(92);
        let (x0, x1) = self.x_range;
        let (y0, y1) = self.y_range;
        if self.log_y {
            let chart = builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
            self.draw_chart(chart, |v| scientific_tick(*v))
        } else {
            let chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
            self.draw_chart(chart, linear_ticks(self.y_range))
        }
    }

    fn draw_chart<'a, DB, Y>(
        &self,
        mut chart: ChartContext<'a, DB, Cartesian2d<RangedCoordf64, Y>>,
        y_tick: impl Fn(&f64) -> String,
    ) -> anyhow::Result<()>
    where
        DB: DrawingBackend + 'a,
        DB::ErrorType: 'static,
        Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
    {
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label.as_str())
            .axis_desc_style((FONT, 18))
            .label_style((FONT, 15))
            .y_label_formatter(&y_tick)
            .x_label_formatter(&linear_ticks(self.x_range))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(205, 205, 205))
            .draw()?;
        for (k, Curve { label, dashed, stretches }) in self.curves.iter().enumerate() {
            let style = ShapeStyle::from(color(k)).stroke_width(2);
            let first = stretches.first().map_or(&[][..], |s| s.as_slice());
            // The first stretch carries the legend entry (an empty one if the series has no
            // finite point, so it is still listed).
            let anno = if *dashed {
                chart.draw_series(DashedLineSeries::new(first.iter().copied(), 10, 6, style))?
            } else {
                chart.draw_series(LineSeries::new(first.iter().copied(), style))?
            };
            let legend_style = style;
            if *dashed {
                anno.label(*label).legend(move |(x, y)| {
                    plotters::element::DashedPathElement::new(
                        vec![(x, y), (x + 28, y)],
                        7,
                        4,
                        legend_style,
                    )
                });
            } else {
                anno.label(*label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 28, y)], legend_style)
                });
            }
            for stretch in stretches.iter().skip(1) {
                if *dashed {
                    chart.draw_series(DashedLineSeries::new(
                        stretch.iter().copied(),
                        10,
                        6,
                        style,
                    ))?;
                } else {
                    chart.draw_series(LineSeries::new(stretch.iter().copied(), style))?;
                }
            }
        }
        if self.empty {
            let area = chart.plotting_area();
            let (w, h) = area.dim_in_pixel();
            let style = TextStyle::from((FONT, 20).into_font())
                .color(&RGBColor(120, 120, 120))
                .pos(Pos::new(HPos::Center, VPos::Center));
            area.strip_coord_spec().draw(&Text::new(
                "no finite data",
                ((w / 2) as i32, (h / 2) as i32),
                style,
            ))?;
        }
        if !self.curves.is_empty() {
            chart
                .configure_series_labels()
                .position(self.legend_corner())
                .label_font((FONT, 16))
                .legend_area_size(42)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .margin(10)
                .draw()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{assert_file, short_run, TempDir};
    use super::*;
    use flexbase::controller::Variant;

    #[test]
    fn time_series_reads_a_trace_column_against_time() {
        let trace = short_run(Variant::Proposed, 0.1);
        let s = time_series(&trace, "e_t", "e_t, proposed", true).unwrap();
        assert_eq!(s.x, trace.column("time").unwrap());
        assert_eq!(s.y.len(), s.x.len());
        assert!(s.dashed && s.label == "e_t, proposed");
        assert!(time_series(&trace, "no_such_column", "x", false).is_none());
    }

    #[test]
    fn line_plot_writes_png_and_svg() {
        let dir = TempDir::new("line");
        let t: Vec<f64> = (0..500).map(|i| i as f64 * 0.01).collect();
        let a: Vec<f64> = t.iter().map(|t| 0.5 * (1.0 - (1.0 + t) * (-t).exp())).collect();
        let mut b: Vec<f64> = t.iter().map(|t| 0.5 * (1.0 - (-1.3 * t).exp())).collect();
        b[200] = f64::NAN; // a gap
        b[201] = f64::INFINITY;
        let stem = dir.path().join("fig4_position");
        line_plot(
            &stem,
            "Desired and actual tool position x",
            "Fig. 4: desired (dashed) and actual tool x position, proposed controller (N = 3); \
             a long caption to check that it wraps onto a second line under the plot area",
            "time t (s)",
            "x (m)",
            &[
                Series { label: "desired x_0".into(), x: &t, y: &a, dashed: true },
                Series { label: "actual x".into(), x: &t, y: &b, dashed: false },
            ],
            false,
        )
        .unwrap();
        assert_file(&stem.with_extension("png"), 20_000);
        assert_file(&stem.with_extension("svg"), 5_000);
    }

    #[test]
    fn log_plot_with_zeros_negatives_and_flat_series() {
        let dir = TempDir::new("log");
        let t: Vec<f64> = (0..300).map(|i| i as f64 * 0.02).collect();
        let e: Vec<f64> = t.iter().map(|t| 0.1 * (-2.0 * t).exp() * (3.0 * t).cos()).collect();
        let zeros = vec![0.0; t.len()];
        let flat = vec![1.8e-5; t.len()];
        let stem = dir.path().join("log");
        line_plot(
            &stem,
            "Translational error",
            "Fig. 5: translational error e_t",
            "time t (s)",
            "e_t (m)",
            &[
                Series { label: "signed, oscillating".into(), x: &t, y: &e, dashed: false },
                Series { label: "zero".into(), x: &t, y: &zeros, dashed: true },
                Series { label: "1.8e-5 bound".into(), x: &t, y: &flat, dashed: true },
            ],
            true,
        )
        .unwrap();
        assert_file(&stem.with_extension("png"), 20_000);
        // A flat series alone, linear, and one with no finite data.
        let nan = vec![f64::NAN; t.len()];
        for (name, y, log_y) in
            [("flat", &flat, false), ("flat_log", &flat, true), ("nan", &nan, true)]
        {
            let stem = dir.path().join(name);
            let series = [Series { label: name.into(), x: &t, y, dashed: false }];
            line_plot(&stem, name, "caption", "t (s)", "y (m)", &series, log_y).unwrap();
            assert_file(&stem.with_extension("png"), 10_000);
        }
    }

    #[test]
    fn mismatched_lengths_are_an_error() {
        let dir = TempDir::new("mismatch");
        let series = [Series { label: "bad".into(), x: &[0.0, 1.0], y: &[0.0], dashed: false }];
        let err =
            line_plot(&dir.path().join("bad"), "t", "c", "x", "y", &series, false).unwrap_err();
        assert!(err.to_string().contains("bad"), "{err}");
    }
}
