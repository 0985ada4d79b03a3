//! Animated GIFs of simulation runs side by side: the arm moving, its base deflection
//! magnified, with the task target.

use std::path::Path;

use anyhow::{anyhow, ensure, Context};
use nalgebra::DVector;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use flexbase::sim::Trace;
use flexbase::{Data, Model};

use super::arm::{
    arm_ranges, draw_arm, draw_ground, ArmPicture, Point, MARGIN, X_LABEL_AREA, Y_LABEL_AREA,
};
use super::{color, ensure_font, format_factor, linear_ticks, FONT};

/// At most this many frames; longer runs are subsampled.
const MAX_FRAMES: usize = 400;
/// Pixel size of one panel (one run).
const PANEL: (u32, u32) = (500, 540);

/// Writes an animated GIF to `path`: one panel per run `(label, trace)`, side by side and
/// titled with the label, each frame drawing the arm of `model` up to frame `tool_frame`
/// at that time from the trace's `q_<joint name>` columns (the plant's true q), the base
/// DoF multiplied by `magnify` before forward kinematics (the title says so, "base
/// deflection ×50"), the target point (columns `target_u`, `target_w`, when present, read
/// as world x and y as in the paper's planar task) as a cross, the tool's path so far, and
/// the time in the corner.
///
/// Frames are `1/fps` s of simulated time apart and play in real time; a run longer than
/// 400 frames is subsampled (frames further apart, still real time). A run that ends
/// before another holds its last sample.
///
/// # Errors
/// No runs, a non-positive `fps`, a non-finite `magnify`, an unknown `tool_frame`, a trace
/// without `time` or a `q_<joint>` column of `model`, a file that cannot be written.
pub fn animation(
    path: &Path,
    model: &Model,
    tool_frame: usize,
    runs: &[(String, &Trace)],
    magnify: f64,
    fps: f64,
) -> anyhow::Result<()> {
    ensure_font()?;
    let scene = Scene::new(model, tool_frame, runs, magnify, fps)?;
    let size = (PANEL.0 * runs.len() as u32, PANEL.1);
    let delay_ms = (scene.frame_step * 1000.0).round().max(20.0) as u32;
    // Frames are drawn into an RGB buffer and mapped onto a fixed 6×6×6 colour cube, then
    // LZW-encoded by the `gif` crate: plotters' own GIF backend re-quantises every frame
    // (NeuQuant), which costs ~100 ms a frame; the fixed palette costs ~1 ms.
    let (w, h) = (size.0 as usize, size.1 as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let mut indices = vec![0u8; w * h];
    let palette: Vec<u8> = (0..216u32)
        .flat_map(|i| [(i / 36) as u8 * 51, ((i / 6) % 6) as u8 * 51, (i % 6) as u8 * 51])
        .collect();
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut encoder =
        gif::Encoder::new(std::io::BufWriter::new(file), size.0 as u16, size.1 as u16, &palette)
            .with_context(|| format!("writing {}", path.display()))?;
    encoder
        .set_repeat(gif::Repeat::Infinite)
        .with_context(|| format!("writing {}", path.display()))?;
    for frame in 0..scene.times.len() {
        {
            let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
            scene.draw_frame(&root, frame).with_context(|| format!("drawing frame {frame}"))?;
            root.present().with_context(|| format!("drawing frame {frame}"))?;
        }
        let level = |c: u8| ((c as u16 * 5 + 127) / 255) as u8;
        for (k, px) in rgb.chunks_exact(3).enumerate() {
            indices[k] = level(px[0]) * 36 + level(px[1]) * 6 + level(px[2]);
        }
        let mut f = gif::Frame::from_indexed_pixels(size.0 as u16, size.1 as u16, &indices, None);
        f.delay = (delay_ms / 10).max(2) as u16;
        encoder.write_frame(&f).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Everything an animation draws, precomputed: frame times, and per run and frame the arm
/// geometry and the target.
struct Scene {
    /// Frame times (s).
    times: Vec<f64>,
    /// Simulated time between frames (s).
    frame_step: f64,
    panels: Vec<Panel>,
    /// Every point drawn in any frame (for fixed axis ranges).
    bounds: Vec<Point>,
}

struct Panel {
    title: String,
    color: RGBColor,
    /// Per frame.
    pictures: Vec<ArmPicture>,
    /// Per frame, if the trace has the target columns.
    targets: Vec<Option<Point>>,
}

impl Scene {
    fn new(
        model: &Model,
        tool_frame: usize,
        runs: &[(String, &Trace)],
        magnify: f64,
        fps: f64,
    ) -> anyhow::Result<Self> {
        ensure!(!runs.is_empty(), "an animation needs at least one run");
        ensure!(fps.is_finite() && fps > 0.0, "frames per second {fps} must be positive");
        ensure!(magnify.is_finite(), "base magnification {magnify} must be finite");
        ensure!(
            tool_frame < model.frames().len(),
            "tool frame {tool_frame} does not exist ({} frames)",
            model.frames().len()
        );
        struct Columns<'t> {
            time: &'t [f64],
            q: Vec<&'t [f64]>,
            target: Option<(&'t [f64], &'t [f64])>,
        }
        let mut columns = Vec::with_capacity(runs.len());
        for (label, trace) in runs {
            let time =
                trace.column("time").ok_or_else(|| anyhow!("run `{label}` has no time column"))?;
            ensure!(!time.is_empty(), "run `{label}` recorded no samples");
            let q = model
                .joints()
                .iter()
                .map(|j| {
                    trace
                        .column(&format!("q_{}", j.name))
                        .ok_or_else(|| anyhow!("run `{label}` has no column q_{}", j.name))
                })
                .collect::<anyhow::Result<Vec<_>>>()?;
            let target = trace.column("target_u").zip(trace.column("target_w"));
            columns.push(Columns { time, q, target });
        }
        let start = columns.iter().map(|c| c.time[0]).fold(f64::INFINITY, f64::min);
        let end =
            columns.iter().map(|c| c.time[c.time.len() - 1]).fold(f64::NEG_INFINITY, f64::max);
        let duration = (end - start).max(0.0);
        let frame_step = (1.0 / fps).max(duration / (MAX_FRAMES - 1) as f64);
        let count = ((duration / frame_step + 1e-9).floor() as usize + 1).min(MAX_FRAMES);
        let times: Vec<f64> = (0..count).map(|k| start + k as f64 * frame_step).collect();

        let m = model.base_dof();
        let mut data = Data::new(model);
        let mut q = DVector::zeros(model.dof());
        let mut bounds = vec![(0.0, 0.0)];
        let mut panels = Vec::with_capacity(runs.len());
        for (k, ((label, _), c)) in runs.iter().zip(&columns).enumerate() {
            let mut pictures = Vec::with_capacity(count);
            let mut targets = Vec::with_capacity(count);
            for &t in &times {
                // The last sample at or before t (the first before the run starts).
                let row = c.time.partition_point(|&s| s <= t + 1e-9).saturating_sub(1);
                for (i, column) in c.q.iter().enumerate() {
                    q[i] = if i < m { magnify * column[row] } else { column[row] };
                }
                ensure!(
                    q.iter().all(|v| v.is_finite()),
                    "run `{label}` has a non-finite q at t = {} s",
                    c.time[row]
                );
                let picture = ArmPicture::new(model, &mut data, &q, tool_frame);
                bounds.extend(picture.points());
                pictures.push(picture);
                let target = c
                    .target
                    .map(|(u, w)| (u[row], w[row]))
                    .filter(|p| p.0.is_finite() && p.1.is_finite());
                bounds.extend(target);
                targets.push(target);
            }
            panels.push(Panel {
                title: format!("{label} — base deflection ×{}", format_factor(magnify)),
                color: color(k),
                pictures,
                targets,
            });
        }
        Ok(Scene { times, frame_step, panels, bounds })
    }

    /// Draws frame number `frame` of every panel on `root`.
    fn draw_frame<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        frame: usize,
    ) -> anyhow::Result<()>
    where
        DB::ErrorType: 'static,
    {
        ensure_font()?;
        root.fill(&WHITE)?;
        let areas = root.split_evenly((1, self.panels.len()));
        for (panel, area) in self.panels.iter().zip(&areas) {
            let area = area.titled(&panel.title, (FONT, 19))?;
            let (x, y) = arm_ranges(self.bounds.iter().copied(), area.dim_in_pixel());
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
                .axis_desc_style((FONT, 16))
                .label_style((FONT, 13))
                .x_labels(6)
                .y_labels(8)
                .light_line_style(RGBColor(242, 242, 242))
                .bold_line_style(RGBColor(218, 218, 218))
                .draw()?;
            draw_ground(&mut chart, 0.3)?;
            let path_style = ShapeStyle::from(panel.color.mix(0.45)).stroke_width(2);
            let tool_path: Vec<Point> = panel.pictures[..=frame].iter().map(|p| p.tool).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(tool_path, path_style)))?
                .label("tool path")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], path_style));
            draw_arm(&mut chart, &panel.pictures[frame], panel.color, false)?;
            let cross_style = ShapeStyle::from(BLACK).stroke_width(2);
            if let Some(target) = panel.targets[frame] {
                chart
                    .draw_series(std::iter::once(Cross::new(target, 7, cross_style)))?
                    .label("target (u, w)")
                    .legend(move |(x, y)| Cross::new((x + 12, y), 6, cross_style));
            }
            let corner = (x.0 + 0.03 * (x.1 - x.0), y.1 - 0.03 * (y.1 - y.0));
            let time_style =
                TextStyle::from((FONT, 18).into_font()).pos(Pos::new(HPos::Left, VPos::Top));
            chart.draw_series(std::iter::once(Text::new(
                format!("t = {:.2} s", self.times[frame]),
                corner,
                time_style,
            )))?;
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .label_font((FONT, 14))
                .legend_area_size(36)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .draw()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{assert_file, short_run, TempDir};
    use super::*;
    use flexbase::builtin;
    use flexbase::controller::Variant;

    #[test]
    fn animation_of_two_runs_writes_a_gif() {
        let dir = TempDir::new("animation");
        let model = builtin::paper_model();
        let tool = model.tool_frame().unwrap();
        let proposed = short_run(Variant::Proposed, 0.6);
        let reference = short_run(Variant::Reference, 0.6);
        let runs =
            [("proposed (N = 3)".to_string(), &proposed), ("reference".to_string(), &reference)];
        let gif = dir.path().join("sim1.gif");
        animation(&gif, &model, tool, &runs, 50.0, 20.0).unwrap();
        assert_file(&gif, 30_000);
        let bytes = std::fs::read(&gif).unwrap();
        assert_eq!(&bytes[..6], b"GIF89a");

        // A still of the last frame, to look at.
        let scene = Scene::new(&model, tool, &runs, 50.0, 20.0).unwrap();
        assert_eq!(scene.times.len(), 13, "0.6 s at 20 frames/s");
        let png = dir.path().join("sim1_last_frame.png");
        {
            let root = BitMapBackend::new(&png, (PANEL.0 * 2, PANEL.1)).into_drawing_area();
            scene.draw_frame(&root, scene.times.len() - 1).unwrap();
            root.present().unwrap();
        }
        assert_file(&png, 20_000);
    }

    #[test]
    fn long_runs_are_subsampled_and_bad_input_is_rejected() {
        let model = builtin::paper_model();
        let tool = model.tool_frame().unwrap();
        let run = short_run(Variant::Proposed, 0.2);
        let runs = [("run".to_string(), &run)];
        // 0.2 s at 10 kHz would be 2001 frames.
        let scene = Scene::new(&model, tool, &runs, 1.0, 10_000.0).unwrap();
        assert!(scene.times.len() <= MAX_FRAMES, "{}", scene.times.len());
        assert!((scene.times.last().unwrap() - 0.2).abs() < 1e-6);
        assert!(Scene::new(&model, tool, &runs, 1.0, 0.0).is_err());
        assert!(Scene::new(&model, tool, &[], 1.0, 20.0).is_err());
        assert!(Scene::new(&model, 99, &runs, 1.0, 20.0).is_err());
    }
}
