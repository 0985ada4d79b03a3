//! Drawings of the arm on its base, projected on the world xy plane.

use std::path::Path;

use anyhow::{ensure, Context};
use nalgebra::DVector;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use flexbase::{forward_kinematics, Data, Model};

use super::{color, ensure_font, equal_aspect, linear_ticks, split_caption, FONT};

/// A point of the world xy plane (m).
pub(super) type Point = (f64, f64);

/// One posture's geometry in the world xy plane (m), from forward kinematics.
#[derive(Clone, Debug)]
pub(super) struct ArmPicture {
    /// Segments of the base (the world origin to the first arm joint), drawn thick.
    pub column: Vec<[Point; 2]>,
    /// Segments of the arm links, the last one ending at the tool frame.
    pub links: Vec<[Point; 2]>,
    /// Arm joint positions.
    pub joints: Vec<Point>,
    /// Tool frame position.
    pub tool: Point,
}

impl ArmPicture {
    /// The geometry of `model` at `q` (all DoF, base first): one segment from each joint's
    /// parent joint (or the world origin) to the joint, and one from the tool frame's body
    /// to the tool frame. Segments that end at a base joint or at an arm joint carried by
    /// the base make up the column.
    pub fn new(model: &Model, data: &mut Data, q: &DVector<f64>, tool_frame: usize) -> Self {
        forward_kinematics(model, data, q);
        let xy = |p: &nalgebra::Vector3<f64>| (p.x, p.y);
        let m = model.base_dof();
        let origin = (0.0, 0.0);
        let mut picture =
            ArmPicture { column: Vec::new(), links: Vec::new(), joints: Vec::new(), tool: origin };
        for (i, joint) in model.joints().iter().enumerate() {
            let start = joint.parent.map_or(origin, |p| xy(&data.joint_positions()[p]));
            let end = xy(&data.joint_positions()[i]);
            let on_base = i < m || joint.parent.map_or(true, |p| p < m);
            if on_base {
                picture.column.push([start, end]);
            } else {
                picture.links.push([start, end]);
            }
            if i >= m {
                picture.joints.push(end);
            }
        }
        let frame = &model.frames()[tool_frame];
        let start = frame.parent.map_or(origin, |p| xy(&data.joint_positions()[p]));
        picture.tool = xy(&data.frame_positions()[tool_frame]);
        picture.links.push([start, picture.tool]);
        picture
    }

    /// Every point of the drawing (for the axis ranges).
    pub fn points(&self) -> impl Iterator<Item = Point> + '_ {
        self.column.iter().chain(&self.links).flatten().copied().chain([self.tool])
    }
}

/// Line widths (px) of the column and the links.
const COLUMN_WIDTH: u32 = 8;
const LINK_WIDTH: u32 = 3;

/// Draws `picture` in `color`, dashed or solid: the column thick, the links, hollow joint
/// circles and a filled tool dot.
pub(super) fn draw_arm<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    picture: &ArmPicture,
    color: RGBColor,
    dashed: bool,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let segments = |chart: &mut ChartContext<DB, _>, segments: &[[Point; 2]], width: u32| {
        let style = ShapeStyle::from(color).stroke_width(width);
        if dashed {
            let size = 4 * width.max(3);
            chart.draw_series(
                segments.iter().map(|s| DashedPathElement::new(s.to_vec(), size, size / 2, style)),
            )?;
        } else {
            chart.draw_series(segments.iter().map(|s| PathElement::new(s.to_vec(), style)))?;
        }
        anyhow::Ok(())
    };
    // Lighter column so the links and joints stay readable on top of it.
    let column_color = color.mix(0.55);
    if dashed {
        let style = ShapeStyle::from(column_color).stroke_width(COLUMN_WIDTH);
        chart.draw_series(
            picture.column.iter().map(|s| DashedPathElement::new(s.to_vec(), 24, 12, style)),
        )?;
    } else {
        // A filled band: plotters rasterises wide, slanted lines with visible steps.
        let (w, _) = chart.plotting_area().dim_in_pixel();
        let x = chart.x_range();
        let half_width = 0.5 * f64::from(COLUMN_WIDTH) * (x.end - x.start) / f64::from(w.max(1));
        chart.draw_series(
            picture
                .column
                .iter()
                .filter_map(|s| band(s, half_width))
                .map(|corners| Polygon::new(corners, column_color.filled())),
        )?;
    }
    segments(chart, &picture.links, LINK_WIDTH)?;
    chart.draw_series(picture.joints.iter().map(|&p| Circle::new(p, 6, WHITE.filled())))?;
    chart.draw_series(
        picture.joints.iter().map(|&p| Circle::new(p, 6, ShapeStyle::from(color).stroke_width(2))),
    )?;
    chart.draw_series(std::iter::once(Circle::new(picture.tool, 4, color.filled())))?;
    Ok(())
}

/// The corners of a band of `half_width` (m) either side of `segment`, or `None` for a
/// segment of zero length.
fn band(segment: &[Point; 2], half_width: f64) -> Option<Vec<Point>> {
    let [(x0, y0), (x1, y1)] = *segment;
    let length = (x1 - x0).hypot(y1 - y0);
    if length.is_nan() || length <= 0.0 {
        return None;
    }
    let (nx, ny) = (-(y1 - y0) / length * half_width, (x1 - x0) / length * half_width);
    Some(vec![(x0 + nx, y0 + ny), (x1 + nx, y1 + ny), (x1 - nx, y1 - ny), (x0 - nx, y0 - ny)])
}

/// Draws the ground at the world origin: a line with hatching below, `width` (m) wide.
pub(super) fn draw_ground<DB: DrawingBackend>(
    chart: &mut ChartContext<DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    width: f64,
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let style = ShapeStyle::from(RGBColor(90, 90, 90)).stroke_width(2);
    let half = 0.5 * width;
    chart.draw_series(std::iter::once(PathElement::new(vec![(-half, 0.0), (half, 0.0)], style)))?;
    let hatch = width / 8.0;
    let thin = ShapeStyle::from(RGBColor(90, 90, 90)).stroke_width(1);
    chart.draw_series((0..8).map(|k| {
        let x = -half + (k as f64 + 1.0) * hatch;
        PathElement::new(vec![(x, 0.0), (x - hatch, -hatch)], thin)
    }))?;
    Ok(())
}

/// Pixel size of an arm figure.
const SIZE: (u32, u32) = (800, 800);
/// Chart layout (px), also used to predict the plotting area for equal axis scaling.
pub(super) const MARGIN: u32 = 14;
pub(super) const X_LABEL_AREA: u32 = 50;
pub(super) const Y_LABEL_AREA: u32 = 70;

/// Axis ranges (m) that contain `points` with a margin and scale both axes equally on a
/// chart area of `pixels` laid out with [`MARGIN`], [`X_LABEL_AREA`], [`Y_LABEL_AREA`].
pub(super) fn arm_ranges(
    points: impl IntoIterator<Item = Point>,
    pixels: (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let (mut x, mut y) = ((0.0_f64, 0.0_f64), (0.0_f64, 0.0_f64));
    for (px, py) in points.into_iter().filter(|p| p.0.is_finite() && p.1.is_finite()) {
        x = (x.0.min(px), x.1.max(px));
        y = (y.0.min(py), y.1.max(py));
    }
    let pad = 0.12 * (x.1 - x.0).max(y.1 - y.0).max(0.1);
    let x = (x.0 - pad, x.1 + pad);
    let y = (y.0 - pad, y.1 + pad);
    let plot = (
        pixels.0.saturating_sub(2 * MARGIN + Y_LABEL_AREA),
        pixels.1.saturating_sub(2 * MARGIN + X_LABEL_AREA),
    );
    equal_aspect(x, y, plot)
}

/// Writes `<stem>.png` (800×800 px) and `<stem>.svg`: each posture `(label, q, dashed)`
/// of `model` (q over all DoF, base first) drawn in the world xy plane as the chain from
/// the world origin through every joint to frame `tool_frame`, the column (the base link
/// up to the first arm joint) thick, joints as circles; equal axis scaling, `title`
/// above, a legend of the labels, `caption` below.
///
/// # Errors
/// A `q` of the wrong length, an unknown `tool_frame`, a file that cannot be written.
pub fn arm_figure(
    stem: &Path,
    title: &str,
    caption: &str,
    model: &Model,
    tool_frame: usize,
    postures: &[(String, DVector<f64>, bool)],
) -> anyhow::Result<()> {
    ensure_font()?;
    ensure!(
        tool_frame < model.frames().len(),
        "tool frame {tool_frame} does not exist ({} frames)",
        model.frames().len()
    );
    let mut data = Data::new(model);
    let mut pictures = Vec::with_capacity(postures.len());
    for (label, q, dashed) in postures {
        ensure!(
            q.len() == model.dof(),
            "posture `{label}` has {} values, the model has {} DoF",
            q.len(),
            model.dof()
        );
        ensure!(q.iter().all(|v| v.is_finite()), "posture `{label}` is not finite");
        pictures.push((label.as_str(), ArmPicture::new(model, &mut data, q, tool_frame), *dashed));
    }
    let png = stem.with_extension("png");
    {
        let root = BitMapBackend::new(&png, SIZE).into_drawing_area();
        draw_arm_figure(&root, title, caption, &pictures)
            .with_context(|| format!("drawing {}", png.display()))?;
        root.present().with_context(|| format!("writing {}", png.display()))?;
    }
    let svg = stem.with_extension("svg");
    {
        let root = SVGBackend::new(&svg, SIZE).into_drawing_area();
        draw_arm_figure(&root, title, caption, &pictures)
            .with_context(|| format!("drawing {}", svg.display()))?;
        root.present().with_context(|| format!("writing {}", svg.display()))?;
    }
    Ok(())
}

fn draw_arm_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    caption: &str,
    pictures: &[(&str, ArmPicture, bool)],
) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let area = split_caption(root, caption)?;
    let area = area.titled(title, (FONT, 24))?;
    let (x, y) = arm_ranges(pictures.iter().flat_map(|p| p.1.points()), area.dim_in_pixel());
    let mut chart = ChartBuilder::on(&area)
        .margin(MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x.0..x.1, y.0..y.1)?;
    chart
        .configure_mesh()
        .x_label_formatter(&linear_ticks(x))
        .y_label_formatter(&linear_ticks(y))
        .x_desc("world x (m)")
        .y_desc("world y (m)")
        .axis_desc_style((FONT, 18))
        .label_style((FONT, 15))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    draw_ground(&mut chart, 0.3)?;
    for (k, (label, picture, dashed)) in pictures.iter().enumerate() {
        let c = color(k);
        draw_arm(&mut chart, picture, c, *dashed)?;
        // The legend entry, from an empty series in the posture's style.
        let style = ShapeStyle::from(c).stroke_width(LINK_WIDTH);
        let anno = chart.draw_series(std::iter::empty::<PathElement<Point>>())?.label(*label);
        if *dashed {
            anno.legend(move |(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + 32, y)], 9, 5, style)
            });
        } else {
            anno.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 32, y)], style));
        }
    }
    if !pictures.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 16))
            .legend_area_size(44)
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .margin(10)
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{assert_file, TempDir};
    use super::*;
    use flexbase::builtin;

    fn paper_q(base: f64) -> DVector<f64> {
        let t = builtin::PAPER_INITIAL_POSTURE;
        DVector::from_vec(vec![base, t[0], t[1], t[2]])
    }

    #[test]
    fn arm_picture_of_the_paper_model_ends_at_the_tool() {
        let model = builtin::paper_model();
        let tool = model.tool_frame().unwrap();
        let mut data = Data::new(&model);
        let p = ArmPicture::new(&model, &mut data, &paper_q(0.0), tool);
        // The column runs from the origin to the column top B at (0, 1) m.
        let top = p.column.last().unwrap()[1];
        assert!(top.0.abs() < 1e-12 && (top.1 - 1.0).abs() < 1e-12, "{top:?}");
        assert_eq!(p.joints.len(), 3);
        assert!((p.tool.0 + 0.2369).abs() < 1e-4 && (p.tool.1 - 1.4).abs() < 1e-4, "{:?}", p.tool);
        assert_eq!(p.links.last().unwrap()[1], p.tool);
    }

    #[test]
    fn arm_figure_writes_png_and_svg() {
        let dir = TempDir::new("arm");
        let model = builtin::paper_model();
        let tool = model.tool_frame().unwrap();
        let stem = dir.path().join("arm");
        let mut moved = paper_q(0.02);
        moved[1] += 0.3;
        arm_figure(
            &stem,
            "Paper model: initial and displaced postures",
            "Fig. 3: the planar arm on its elastic base, initial posture θ₀ (solid) and a \
             displaced one with 0.02 rad base tilt (dashed)",
            &model,
            tool,
            &[("initial θ₀".into(), paper_q(0.0), false), ("displaced".into(), moved, true)],
        )
        .unwrap();
        assert_file(&stem.with_extension("png"), 15_000);
        assert_file(&stem.with_extension("svg"), 3_000);
        let bad = [("short".to_string(), DVector::zeros(2), false)];
        assert!(arm_figure(&stem, "t", "c", &model, tool, &bad).is_err());
    }
}
