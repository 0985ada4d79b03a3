//! Heat maps of one value over a grid of two categorical axes (PNG and SVG), for
//! parameter sweeps: a cell per grid point, coloured on a log scale, with its value
//! written in it and a colour bar beside.

use std::path::Path;

use anyhow::{ensure, Context};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{ensure_font, finite_bounds, scientific_tick, split_caption, FONT};

/// A heat map's data: `values[row][column]` over `columns` (x) and `rows` (y) tick
/// labels; `None` is a cell without a value (a failed run), drawn grey.
pub struct HeatMap<'a> {
    /// Title above the plot.
    pub title: &'a str,
    /// Caption under the plot.
    pub caption: &'a str,
    /// x axis label (the first swept key).
    pub x_label: &'a str,
    /// y axis label (the second swept key; empty for one row).
    pub y_label: &'a str,
    /// Colour-bar label with unit, e.g. `e_t [m]`.
    pub value_label: &'a str,
    /// Column tick labels.
    pub columns: &'a [String],
    /// Row tick labels.
    pub rows: &'a [String],
    /// `values[row][column]`, positive for the log colour scale (others are floored at
    /// 10⁻¹⁶).
    pub values: &'a [Vec<Option<f64>>],
}

/// Pixel size of a heat map.
const SIZE: (u32, u32) = (1000, 700);

/// Values are drawn as `max(|v|, FLOOR)` on the log scale.
const FLOOR: f64 = 1e-16;

/// Anchors of the colour map (viridis, dark blue to yellow), evenly spaced.
const VIRIDIS: [(f64, f64, f64); 6] = [
    (68.0, 1.0, 84.0),
    (65.0, 68.0, 135.0),
    (42.0, 120.0, 142.0),
    (34.0, 168.0, 132.0),
    (122.0, 209.0, 81.0),
    (253.0, 231.0, 37.0),
];

/// The colour at `s` ∈ [0, 1] of the colour map.
fn colour(s: f64) -> RGBColor {
    let s = if s.is_finite() { s.clamp(0.0, 1.0) } else { 0.0 };
    let x = s * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |p: f64, q: f64| (p + f * (q - p)).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Writes `<stem>.png` and `<stem>.svg`.
///
/// # Errors
/// `values` not `rows.len()` × `columns.len()`; a file that cannot be written.
pub fn heat_map(stem: &Path, map: &HeatMap) -> anyhow::Result<()> {
    ensure_font()?;
    ensure!(
        map.values.len() == map.rows.len()
            && map.values.iter().all(|r| r.len() == map.columns.len()),
        "heat map values must be {} × {}",
        map.rows.len(),
        map.columns.len()
    );
    ensure!(!map.columns.is_empty() && !map.rows.is_empty(), "heat map without cells");
    let png = stem.with_extension("png");
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        draw(&root, map).with_context(|| format!("drawing {}", png.display()))?;
        root.present().with_context(|| format!("writing {}", png.display()))?;
    }
    let svg = stem.with_extension("svg");
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw(&root, map).with_context(|| format!("drawing {}", svg.display()))?;
        root.present().with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok(())
}

/// The log10 range of the colour scale: the finite values' decades, padded to at least
/// one decade.
fn log_range(map: &HeatMap) -> (f64, f64) {
    let logs = map.values.iter().flatten().flatten().map(|v| v.abs().max(FLOOR).log10());
    match finite_bounds(logs) {
        None => (-1.0, 0.0),
        Some((lo, hi)) if hi - lo < 1.0 => {
            let mid = 0.5 * (lo + hi);
            (mid - 0.5, mid + 0.5)
        }
        Some(range) => range,
    }
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, map: &HeatMap) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let area = split_caption(root, map.caption)?;
    let (width, _) = area.dim_in_pixel();
    let (plot, bar) = area.split_horizontally(width.saturating_sub(150));
    let (lo, hi) = log_range(map);
    let scale = |v: f64| (v.abs().max(FLOOR).log10() - lo) / (hi - lo);
    let (nx, ny) = (map.columns.len() as f64, map.rows.len() as f64);
    let y_area = if map.y_label.is_empty() { 30 } else { 40 + 8 * longest(map.rows) };
    let mut chart = ChartBuilder::on(&plot)
        .caption(map.title, (FONT, 24))
        .margin(14)
        .x_label_area_size(64)
        .y_label_area_size(y_area)
        .build_cartesian_2d(0.0..nx, 0.0..ny)?;
    // Tick labels are drawn by hand at the cell centres (plotters picks its own).
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(0)
        .y_labels(0)
        .x_desc(map.x_label)
        .y_desc(map.y_label)
        .axis_desc_style((FONT, 18))
        .draw()?;
    let (plot_w, _) = chart.plotting_area().dim_in_pixel();
    let label_size = if plot_w as f64 / nx < 70.0 { 11 } else { 15 };
    for (j, row) in map.values.iter().enumerate() {
        for (i, value) in row.iter().enumerate() {
            let (x, y) = (i as f64, j as f64);
            let (fill, text, ink) = match value {
                Some(v) if v.is_finite() => {
                    let s = scale(*v);
                    let ink = if s > 0.6 { BLACK } else { WHITE };
                    (colour(s), scientific_tick(*v), ink)
                }
                _ => (RGBColor(200, 200, 200), "failed".to_string(), BLACK),
            };
            chart.draw_series([
                Rectangle::new([(x, y), (x + 1.0, y + 1.0)], fill.filled()),
                Rectangle::new([(x, y), (x + 1.0, y + 1.0)], WHITE.stroke_width(1)),
            ])?;
            let style = TextStyle::from((FONT, label_size).into_font())
                .color(&ink)
                .pos(Pos::new(HPos::Center, VPos::Center));
            chart.draw_series(std::iter::once(Text::new(text, (x + 0.5, y + 0.5), style)))?;
        }
    }
    let tick = TextStyle::from((FONT, 15).into_font()).color(&BLACK);
    for (i, label) in map.columns.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
        let style = tick.pos(Pos::new(HPos::Center, VPos::Top));
        root.draw(&Text::new(label.as_str(), (px, py + 8), style))?;
    }
    for (j, label) in map.rows.iter().enumerate() {
        let (px, py) = chart.backend_coord(&(0.0, j as f64 + 0.5));
        let style = tick.pos(Pos::new(HPos::Right, VPos::Center));
        root.draw(&Text::new(label.as_str(), (px - 8, py), style))?;
    }
    colour_bar(root, &bar, map.value_label, (lo, hi))
}

/// The longest label (characters).
fn longest(labels: &[String]) -> u32 {
    labels.iter().map(|l| l.chars().count() as u32).max().unwrap_or(0)
}

/// A vertical colour bar over the log10 range `(lo, hi)`, labelled at the decades (and
/// at both ends when the range holds fewer than two decades).
fn colour_bar<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    area: &DrawingArea<DB, Shift>,
    label: &str,
    (lo, hi): (f64, f64),
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let mut chart = ChartBuilder::on(area)
        .margin_top(60)
        .margin_bottom(78)
        .margin_right(80)
        .y_label_area_size(30)
        .build_cartesian_2d(0.0..1.0, lo..hi)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(0)
        .y_desc(label)
        .axis_desc_style((FONT, 16))
        .draw()?;
    let steps = 100;
    chart.draw_series((0..steps).map(|k| {
        let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
        let (y0, y1) = (lo + a * (hi - lo), lo + b * (hi - lo));
        Rectangle::new([(0.0, y0), (1.0, y1)], colour(0.5 * (a + b)).filled())
    }))?;
    let mut ticks: Vec<f64> = (lo.ceil() as i32..=hi.floor() as i32).map(f64::from).collect();
    if ticks.len() < 2 {
        ticks = vec![lo, hi];
    }
    let style = TextStyle::from((FONT, 14).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Left, VPos::Center));
    for t in ticks {
        let (px, py) = chart.backend_coord(&(1.0, t));
        root.draw(&Text::new(scientific_tick(10f64.powf(t)), (px + 6, py), style.clone()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{assert_file, TempDir};
    use super::*;

    #[test]
    fn the_colour_map_runs_from_dark_to_light() {
        assert_eq!(colour(0.0), RGBColor(68, 1, 84));
        assert_eq!(colour(1.0), RGBColor(253, 231, 37));
        assert_eq!(colour(f64::NAN), colour(0.0));
        assert_eq!(colour(2.0), colour(1.0));
    }

    #[test]
    fn heat_map_writes_png_and_svg_with_failed_cells() {
        let dir = TempDir::new("heat");
        let columns: Vec<String> = ["0.5", "0.75", "1", "1.25", "1.5"].map(String::from).into();
        let rows: Vec<String> = ["proposed", "reference"].map(String::from).into();
        let values = vec![
            vec![Some(2e-3), Some(8e-4), Some(2e-5), Some(6e-4), None],
            vec![Some(1e-2), Some(9e-3), Some(8e-3), Some(7e-3), Some(6e-3)],
        ];
        let stem = dir.path().join("sweep");
        let map = HeatMap {
            title: "steady-state e_t",
            caption: "a caption",
            x_label: "plant.base_stiffness_scale",
            y_label: "controller.variant",
            value_label: "e_t [m]",
            columns: &columns,
            rows: &rows,
            values: &values,
        };
        heat_map(&stem, &map).unwrap();
        assert_file(&stem.with_extension("png"), 10_000);
        assert_file(&stem.with_extension("svg"), 5_000);
        let one_row = [vec![Some(1.0)]];
        let flat = HeatMap { columns: &columns[..1], rows: &rows[..1], values: &one_row, ..map };
        heat_map(&dir.path().join("flat"), &flat).unwrap();
        let bad = HeatMap { values: &values[..1], ..flat };
        assert!(heat_map(&dir.path().join("bad"), &bad).is_err());
    }
}
