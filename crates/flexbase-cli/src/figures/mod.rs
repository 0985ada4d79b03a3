//! Figures for reports and the paper's reproduction: line plots (PNG and SVG), drawings of
//! the planar arm, and animated GIFs of simulation runs side by side.
//!
//! Drawn with `plotters` and labelled with DejaVu Sans, which is embedded in the binary
//! (`assets/fonts/DejaVuSans.ttf`, licence beside it) and registered with plotters'
//! `ab_glyph` text renderer: a machine without any system font draws the same figures.
//!
//! - [`line_plot`]: a titled plot of [`Series`] with axis labels, legend and caption;
//!   [`time_series`] takes one from a [`flexbase::sim::Trace`] column.
//! - [`arm_figure`]: postures of the arm projected on the world xy plane.
//! - [`animation`]: runs side by side, the arm moving with the base deflection magnified.
//! - [`heat_map`]: one value over a grid of two swept keys, log colour scale.

mod animation;
mod arm;
mod heat_map;
mod line_plot;

use std::sync::OnceLock;

use anyhow::anyhow;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

pub use animation::animation;
pub use arm::arm_figure;
pub use heat_map::{heat_map, HeatMap};
pub use line_plot::{line_plot, time_series, Series};

/// The font family every figure uses; the embedded font is registered under this name.
const FONT: &str = "sans-serif";

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/fonts/LICENSE`).
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded font with plotters once; every figure calls this first.
fn ensure_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("the embedded font DejaVuSans.ttf could not be parsed"))
    }
}

/// Line colours, in the order series and postures use them (colour-blind-safe set of
/// Okabe and Ito, darkened for thin lines on white).
const COLORS: [RGBColor; 7] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermilion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(230, 159, 0),   // orange
    RGBColor(0, 0, 0),       // black
];

/// The colour of series number `i`.
fn color(i: usize) -> RGBColor {
    COLORS[i % COLORS.len()]
}

/// Splits `text` into lines that fit `width` pixels in `style` on `area`, breaking at
/// spaces; a single word wider than `width` stays on its own line.
fn wrap_text<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    text: &str,
    style: &TextStyle,
    width: u32,
) -> anyhow::Result<Vec<String>>
where
    DB::ErrorType: 'static,
{
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        let candidate = if line.is_empty() { word.to_string() } else { format!("{line} {word}") };
        if !line.is_empty() && area.estimate_text_size(&candidate, style)?.0 > width {
            lines.push(std::mem::replace(&mut line, word.to_string()));
        } else {
            line = candidate;
        }
    }
    if !line.is_empty() {
        lines.push(line);
    }
    Ok(lines)
}

/// Caption text size (px).
const CAPTION_SIZE: f64 = 16.0;

/// Reserves a strip at the bottom of `root` for `caption` (wrapped to the width), draws it
/// centred there, and returns the area above.
fn split_caption<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    caption: &str,
) -> anyhow::Result<DrawingArea<DB, Shift>>
where
    DB::ErrorType: 'static,
{
    let style = TextStyle::from((FONT, CAPTION_SIZE).into_font()).color(&BLACK);
    let (width, height) = root.dim_in_pixel();
    let lines = wrap_text(root, caption, &style, width.saturating_sub(40))?;
    if lines.is_empty() {
        return Ok(root.clone());
    }
    let line_height = (CAPTION_SIZE * 1.35) as u32;
    let strip = line_height * lines.len() as u32 + 12;
    let (upper, lower) = root.split_vertically(height.saturating_sub(strip));
    let centred = style.pos(Pos::new(HPos::Center, VPos::Top));
    for (k, line) in lines.iter().enumerate() {
        lower.draw(&Text::new(
            line.as_str(),
            ((width / 2) as i32, (4 + k as u32 * line_height) as i32),
            centred.clone(),
        ))?;
    }
    Ok(upper)
}

/// `factor` for a title, without trailing zeros: 50 → "50", 2.5 → "2.5".
fn format_factor(factor: f64) -> String {
    if factor.fract() == 0.0 && factor.abs() < 1e15 {
        format!("{}", factor as i64)
    } else {
        format!("{factor}")
    }
}

/// Tick labels for a linear axis spanning `range`: plain decimals for ordinary
/// magnitudes, scientific notation when the axis is very small or large; float noise
/// around zero prints as 0.
fn linear_ticks(range: (f64, f64)) -> impl Fn(&f64) -> String {
    let scale = range.0.abs().max(range.1.abs());
    let scientific = !(1e-3..1e5).contains(&scale);
    move |v: &f64| {
        if v.abs() <= 1e-9 * scale {
            "0".into()
        } else if scientific {
            scientific_tick(*v)
        } else {
            let s = format!("{v:.6}");
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        }
    }
}

/// `v` in scientific notation with a short mantissa: 2.5e-5, 1e-8.
fn scientific_tick(v: f64) -> String {
    let s = format!("{v:.2e}");
    let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
    let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
    format!("{mantissa}e{exponent}")
}

/// Pads the range `(lo, hi)` by 5 % on each side; a range of (nearly) one value becomes
/// ±10 % of it (±1 around zero), so a flat line sits mid-plot.
fn pad_range(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    let scale = lo.abs().max(hi.abs());
    if span.is_nan() || span <= 1e-12 * scale {
        let pad = if scale > 0.0 { 0.1 * scale } else { 1.0 };
        (lo - pad, hi + pad)
    } else {
        (lo - 0.05 * span, hi + 0.05 * span)
    }
}

/// The largest magnitude a figure's axis spans: beyond it, padding a range or spacing its
/// ticks overflows to ∞ (and the plotting library then never finishes).
pub const MAX_PLOTTED_MAGNITUDE: f64 = 1e100;

/// The smallest and largest of `values` (finite ones of magnitude at most
/// [`MAX_PLOTTED_MAGNITUDE`] only), or `None` if there is none.
fn finite_bounds(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    let plotted = |v: &f64| v.is_finite() && v.abs() <= MAX_PLOTTED_MAGNITUDE;
    values.into_iter().filter(plotted).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// Widens one of the ranges so that a metre is as long on both axes of a plotting area of
/// `pixels` (width, height); both stay centred.
fn equal_aspect(x: (f64, f64), y: (f64, f64), pixels: (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (f64::from(pixels.0.max(1)), f64::from(pixels.1.max(1)));
    let (sx, sy) = ((x.1 - x.0) / w, (y.1 - y.0) / h);
    let widen = |r: (f64, f64), len: f64| {
        let c = 0.5 * (r.0 + r.1);
        (c - 0.5 * len, c + 0.5 * len)
    };
    if sx < sy {
        (widen(x, sy * w), y)
    } else {
        (x, widen(y, sx * h))
    }
}

#[cfg(test)]
mod test_support {
    use std::path::{Path, PathBuf};

    use flexbase::builtin;
    use flexbase::controller::{Controller, ControllerSettings, Task, Variant};
    use flexbase::sim::{Inputs, Shape, Signal, Simulation, SimulationSettings, Trace};
    use nalgebra::DVector;

    /// A fresh directory under the system temp dir, removed on drop unless
    /// `FLEXBASE_KEEP_FIGURES` is set (to look at the figures).
    pub struct TempDir(PathBuf);

    impl TempDir {
        pub fn new(name: &str) -> Self {
            let dir = std::env::temp_dir()
                .join(format!("flexbase-figures-{}-{name}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).expect("create temp dir");
            TempDir(dir)
        }
        pub fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            if std::env::var_os("FLEXBASE_KEEP_FIGURES").is_none() {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    /// A short run of the paper's simulation 1 (0.5 m target step in x) with `variant`.
    pub fn short_run(variant: Variant, duration: f64) -> Trace {
        let model = builtin::paper_model();
        let task = Task::Planar(builtin::paper_task(&model));
        let settings = ControllerSettings { variant, ..ControllerSettings::default() };
        let mut controller = Controller::new(model.clone(), task, settings).unwrap();
        let theta0 = DVector::from_row_slice(&builtin::PAPER_INITIAL_POSTURE);
        let target0 = controller.target_at(&theta0);
        let inputs = Inputs {
            target: Signal {
                offset: target0,
                amplitude: vec![0.5, 0.0, 0.0],
                shape: Shape::PrefilteredStep { start: 0.0 },
                quadrature: Vec::new(),
                waypoints: Vec::new(),
            },
            wrench: Signal::constant(vec![0.0; 6]),
            wrench_frame: model.tool_frame().unwrap(),
        };
        // One control sample per 2 ms step (a faster rate is refused).
        let sim_settings = SimulationSettings {
            duration,
            step: 2e-3,
            record_every: 5,
            control: flexbase::sim::ControlMode::Sampled { rate: 500.0 },
            ..Default::default()
        };
        let mut q0 = DVector::zeros(model.dof());
        q0.rows_mut(1, 3).copy_from(&theta0);
        let qd0 = DVector::zeros(model.dof());
        let mut sim = Simulation::new(model, controller, inputs, sim_settings, q0, qd0).unwrap();
        sim.run(|_, _| {}).unwrap();
        sim.into_trace()
    }

    /// Asserts that `path` exists and has at least `min_bytes`.
    #[track_caller]
    pub fn assert_file(path: &Path, min_bytes: u64) {
        let len =
            std::fs::metadata(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).len();
        assert!(
            len >= min_bytes,
            "{} has {len} bytes, expected at least {min_bytes}",
            path.display()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pad_range_handles_flat_and_zero_data() {
        assert_eq!(pad_range(0.0, 0.0), (-1.0, 1.0));
        let (lo, hi) = pad_range(2.0, 2.0);
        assert!((lo - 1.8).abs() < 1e-12 && (hi - 2.2).abs() < 1e-12);
        let (lo, hi) = pad_range(0.0, 10.0);
        assert!((lo + 0.5).abs() < 1e-12 && (hi - 10.5).abs() < 1e-12);
    }

    #[test]
    fn tick_labels_are_short() {
        let unit = linear_ticks((-1.0, 1.0));
        assert_eq!(unit(&0.0), "0");
        assert_eq!(unit(&1e-17), "0");
        assert_eq!(unit(&0.25), "0.25");
        assert_eq!(unit(&(0.1 + 0.2)), "0.3");
        assert_eq!(unit(&1500.0), "1500");
        let small = linear_ticks((0.0, 4e-5));
        assert_eq!(small(&2.5e-5), "2.5e-5");
        assert_eq!(small(&-1e-5), "-1e-5");
        assert_eq!(scientific_tick(1.5e-5), "1.5e-5");
        assert_eq!(scientific_tick(10f64.powi(-8) * (1.0 + f64::EPSILON)), "1e-8");
    }

    #[test]
    fn equal_aspect_widens_the_short_axis() {
        let (x, y) = equal_aspect((0.0, 1.0), (0.0, 1.0), (200, 100));
        assert_eq!(y, (0.0, 1.0));
        assert!((x.0 + 0.5).abs() < 1e-12 && (x.1 - 1.5).abs() < 1e-12);
    }

    #[test]
    fn finite_bounds_skips_non_finite_values() {
        assert_eq!(finite_bounds([f64::NAN, 1.0, f64::INFINITY, -2.0]), Some((-2.0, 1.0)));
        assert_eq!(finite_bounds([f64::NAN]), None);
    }

    #[test]
    fn the_embedded_font_registers() {
        ensure_font().unwrap();
        ensure_font().unwrap();
    }
}
