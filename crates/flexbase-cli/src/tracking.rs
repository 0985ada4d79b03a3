//! `flexbase tracking SCENARIO [--frequency F1,F2,…] [--out DIR] [--force]`: the tracking
//! study of docs/tracking.md. The scenario's `sinusoid` target is run at each frequency
//! (its period and fade-in set to 1/f, four periods long, the last two measured) with the
//! reference, proposed and ideal controllers, each without feed-forward, with the velocity
//! and with the acceleration feed-forward; it writes `tracking.csv`, `summary.json`,
//! `summary.md` and, per frequency, figures of the tool error and of the base deflection
//! against its estimate, and the rms error against the frequency.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use flexbase::scenario::{Scenario, ScenarioSpec};
use flexbase::sim::Trace;
use flexbase::Model;
use nalgebra::DMatrix;
use serde_json::json;

use crate::failure::Failure;
use crate::figures::{self, Series};
use crate::output::Output;
use crate::paper::{run_parallel, Job};
use crate::run_report::Run;
use crate::scenario_arg;
use crate::simulate::write_json;

/// Arguments of `flexbase tracking`.
#[derive(clap::Args, Debug)]
pub struct TrackingArgs {
    /// A scenario whose target has `shape = "sinusoid"`: the built-in `paper_sinusoid`, or
    /// a `.toml` file such as scenarios/panda6_circle.toml.
    #[arg(value_name = "SCENARIO")]
    pub scenario: String,
    /// Frequencies of the target's motion (Hz, 0.01 to 10), comma-separated; default the
    /// scenario's own.
    #[arg(long, value_name = "F1,F2,…")]
    pub frequency: Option<String>,
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "results/tracking")]
    pub out: PathBuf,
    /// Write into a non-empty DIR that holds no flexbase output.
    #[arg(long)]
    pub force: bool,
}

const VARIANTS: [&str; 3] = ["reference", "proposed", "ideal"];
const FEEDFORWARDS: [&str; 3] = ["none", "velocity", "acceleration"];

/// One run's tracking figures over the measured window.
struct Row {
    frequency: f64,
    variant: &'static str,
    feedforward: &'static str,
    e_t_rms: f64,
    e_t_max: f64,
    e_r_rms: f64,
    e_r_max: f64,
    estimate_gap_rms: f64,
    energy_residual_max: f64,
}

fn parse_frequencies(arg: Option<&str>, spec: &ScenarioSpec) -> Result<Vec<f64>, Failure> {
    let Some(text) = arg else {
        let period = spec.target.period.unwrap_or(10.0);
        return Ok(vec![1.0 / period]);
    };
    let mut out = Vec::new();
    for item in text.split(',') {
        let f: f64 = item.trim().parse().map_err(|_| {
            Failure::input(format!("--frequency: `{}` is not a number (Hz)", item.trim()))
        })?;
        if !(f.is_finite() && (0.01..=10.0).contains(&f)) {
            return Err(Failure::input(format!("--frequency: {f} Hz is outside 0.01 to 10 Hz")));
        }
        out.push(f);
    }
    if out.len() > 8 {
        return Err(Failure::input(format!(
            "--frequency: {} frequencies given, at most 8 are accepted (each runs 9 simulations)",
            out.len()
        )));
    }
    Ok(out)
}

/// The base's first natural frequency (Hz) with the arm locked at the plant's initial
/// posture: the smallest `√λ/2π` of `(K_b + H_g) v = λ M_bb v`, or `None` without a base
/// (or if the base is unstable there).
fn first_base_mode(plant: &Model, q0: &nalgebra::DVector<f64>) -> Option<f64> {
    let m = plant.base_dof();
    if m == 0 {
        return None;
    }
    let mut data = flexbase::Data::new(plant);
    flexbase::forward_kinematics(plant, &mut data, q0);
    let mut hg = DMatrix::zeros(m, m);
    flexbase::gravity_hessian(plant, &data, m, &mut hg);
    let mass = flexbase::mass_matrix(plant, &mut data, q0).view((0, 0), (m, m)).into_owned();
    let l = mass.cholesky()?.l();
    let l_inv = l.try_inverse()?;
    let a = &l_inv * (plant.base_stiffness() + hg) * l_inv.transpose();
    let lambda = a.symmetric_eigen().eigenvalues.min();
    (lambda > 0.0).then(|| lambda.sqrt() / std::f64::consts::TAU)
}

/// Runs `flexbase tracking`.
pub fn run(args: &TrackingArgs) -> Result<(), Failure> {
    let start = Instant::now();
    let loaded = scenario_arg::load(&args.scenario)?;
    if loaded.spec.target.shape.as_deref() != Some("sinusoid") {
        return Err(Failure::input(format!(
            "{}: the target's shape must be `sinusoid` (the tracking study varies its period)",
            args.scenario
        )));
    }
    let frequencies = parse_frequencies(args.frequency.as_deref(), &loaded.spec)?;
    let output = Output::prepare(&args.out, args.force)?;
    let out = output.staging();
    let dir = loaded.dir.as_deref();
    let f1 = first_base_mode(&loaded.scenario.plant, &loaded.scenario.q0);
    eprintln!(
        "flexbase tracking: `{}` at {} Hz, reference/proposed/ideal × no/velocity/acceleration \
         feed-forward (4 periods each, the last 2 measured) ...",
        loaded.scenario.name,
        frequencies.iter().map(|f| format!("{f}")).collect::<Vec<_>>().join(", ")
    );
    let mut jobs = Vec::new();
    let mut keys = Vec::new();
    for &f in &frequencies {
        for variant in VARIANTS {
            for ff in FEEDFORWARDS {
                let mut spec = loaded.spec.clone();
                let period = 1.0 / f;
                spec.target.period = Some(period);
                spec.target.ramp = Some(period);
                spec.simulation.duration = Some(4.0 * period);
                spec.controller.variant = Some(variant.into());
                spec.controller.feedforward = Some(ff.into());
                let scenario: Scenario = scenario_arg::build(&spec, dir)?;
                jobs.push(Job { name: format!("{f}Hz_{variant}_{ff}"), scenario, after: None });
                keys.push((f, variant, ff));
            }
        }
    }
    let runs = run_parallel(jobs)?;
    let rows: Vec<Row> =
        keys.iter().zip(&runs).map(|(&(f, v, ff), run)| measure(f, v, ff, run)).collect();
    write_table(out, &loaded.scenario.name, f1, &rows)?;
    write_figures(out, &frequencies, &keys, &runs, &rows, f1)?;
    output.commit("summary.json")?;
    eprintln!(
        "flexbase tracking: {} runs in {:.1} s; wrote {}",
        runs.len(),
        start.elapsed().as_secs_f64(),
        args.out.display()
    );
    Ok(())
}

/// The rms and max of a trace column over t ≥ `from` (NaN if absent or empty).
fn window_stats(trace: &Trace, column: &str, from: f64) -> (f64, f64) {
    let (Some(t), Some(x)) = (trace.column("time"), trace.column(column)) else {
        return (f64::NAN, f64::NAN);
    };
    let (mut sq, mut max, mut n) = (0.0, 0.0_f64, 0usize);
    for (t, x) in t.iter().zip(x) {
        if *t >= from - 1e-9 {
            sq += x * x;
            max = max.max(x.abs());
            n += 1;
        }
    }
    if n == 0 {
        (f64::NAN, f64::NAN)
    } else {
        ((sq / n as f64).sqrt(), max)
    }
}

fn measure(f: f64, variant: &'static str, feedforward: &'static str, run: &Run) -> Row {
    let from = 2.0 / f;
    let trace = &run.trace;
    let (e_t_rms, e_t_max) = window_stats(trace, "e_t", from);
    let (e_r_rms, e_r_max) = window_stats(trace, "e_r", from);
    // |x_b − x̄_b| (the base coordinates' Euclidean norm), rms over the window: every
    // `base_estimate_<name>` column against `q_<name>`.
    let pairs: Vec<(&[f64], &[f64])> = trace
        .columns
        .iter()
        .filter_map(|c| c.name.strip_prefix("base_estimate_"))
        .filter_map(|name| {
            Some((
                trace.column(&format!("q_{name}"))?,
                trace.column(&format!("base_estimate_{name}"))?,
            ))
        })
        .collect();
    let (mut sq, mut n) = (0.0, 0usize);
    if let Some(t) = trace.column("time") {
        for (k, tk) in t.iter().enumerate() {
            if *tk >= from - 1e-9 {
                sq += pairs.iter().map(|(x, e)| (x[k] - e[k]).powi(2)).sum::<f64>();
                n += 1;
            }
        }
    }
    Row {
        frequency: f,
        variant,
        feedforward,
        e_t_rms,
        e_t_max,
        e_r_rms,
        e_r_max,
        estimate_gap_rms: if n > 0 { (sq / n as f64).sqrt() } else { f64::NAN },
        energy_residual_max: run.energy_residual_max(),
    }
}

impl Row {
    /// The measured values with their `tracking.csv` and `summary.json` keys, in column
    /// order (after frequency_hz, frequency_over_first_base_mode, variant, feedforward).
    fn values(&self) -> [(&'static str, f64); 6] {
        [
            ("e_t_rms_m", self.e_t_rms),
            ("e_t_max_m", self.e_t_max),
            ("e_r_rms_rad", self.e_r_rms),
            ("e_r_max_rad", self.e_r_max),
            ("base_estimate_gap_rms", self.estimate_gap_rms),
            ("energy_residual_max_j", self.energy_residual_max),
        ]
    }
}

fn write_table(out: &Path, name: &str, f1: Option<f64>, rows: &[Row]) -> Result<(), Failure> {
    let io = |e: std::io::Error| Failure::run(format!("writing the tracking table: {e}"));
    let ratio = |f: f64| f1.map_or(f64::NAN, |f1| f / f1);
    let Some(first) = rows.first() else { return Ok(()) };
    let mut csv = String::from("frequency_hz,frequency_over_first_base_mode,variant,feedforward");
    for (key, _) in first.values() {
        let _ = write!(csv, ",{key}");
    }
    csv.push('\n');
    for r in rows {
        let _ = write!(
            csv,
            "{},{:.6e},{},{}",
            r.frequency,
            ratio(r.frequency),
            r.variant,
            r.feedforward
        );
        for (_, v) in r.values() {
            let _ = write!(csv, ",{v:.6e}");
        }
        csv.push('\n');
    }
    std::fs::write(out.join("tracking.csv"), csv).map_err(io)?;
    let finite = |x: f64| if x.is_finite() { json!(x) } else { json!(null) };
    let runs: Vec<_> = rows
        .iter()
        .map(|r| {
            let mut o = serde_json::Map::new();
            o.insert("frequency_hz".into(), json!(r.frequency));
            o.insert("frequency_over_first_base_mode".into(), finite(ratio(r.frequency)));
            o.insert("variant".into(), json!(r.variant));
            o.insert("feedforward".into(), json!(r.feedforward));
            for (key, v) in r.values() {
                o.insert(key.into(), finite(v));
            }
            serde_json::Value::Object(o)
        })
        .collect();
    let doc = json!({
        "scenario": name,
        "first_base_mode_hz": f1.map_or(json!(null), |f| json!(f)),
        "window": "the last two of four periods of each run",
        "runs": runs,
    });
    write_json(&out.join("summary.json"), &doc)?;
    let mut md = format!(
        "# Tracking study: `{name}`\n\nThe target's sinusoid at each frequency, 4 periods (the \
         first fades in), measured over the last 2: rms (max) of the tool's translational \
         error e_t and rotation error e_r, the rms of |x_b − estimate of x_b| (base \
         coordinates; 0 for the ideal controller, which is handed x_b; the reference's \
         estimate is 0), and the largest energy residual. First base mode (arm locked, \
         initial posture): {}.\n",
        f1.map_or("none (no base)".to_string(), |f| format!("{f:.3} Hz"))
    );
    let mut last = f64::NAN;
    for r in rows {
        if r.frequency != last {
            last = r.frequency;
            let _ = write!(
                md,
                "\n## {} Hz ({:.2} of the first base mode)\n\n| controller | feed-forward | e_t rms (max) [m] | e_r rms (max) [rad] | \\|x_b − x̄_b\\| rms | energy residual [J] |\n|---|---|---|---|---|---|\n",
                r.frequency,
                ratio(r.frequency)
            );
        }
        let _ = writeln!(
            md,
            "| {} | {} | {:.2e} ({:.2e}) | {:.2e} ({:.2e}) | {:.1e} | {:.1e} |",
            r.variant,
            r.feedforward,
            r.e_t_rms,
            r.e_t_max,
            r.e_r_rms,
            r.e_r_max,
            r.estimate_gap_rms,
            r.energy_residual_max
        );
    }
    std::fs::write(out.join("summary.md"), md).map_err(io)
}

fn write_figures(
    out: &Path,
    frequencies: &[f64],
    keys: &[(f64, &str, &str)],
    runs: &[Run],
    rows: &[Row],
    f1: Option<f64>,
) -> Result<(), Failure> {
    let fig = |e: anyhow::Error| Failure::Run(e.context("writing the tracking figures"));
    let find = |f: f64, v: &str, ff: &str| {
        keys.iter().position(|k| k.0 == f && k.1 == v && k.2 == ff).map(|i| &runs[i])
    };
    for &f in frequencies {
        let stem = format!("{f}Hz").replace('.', "_");
        let mut series = Vec::new();
        for (v, ff, dashed) in [
            ("reference", "acceleration", false),
            ("proposed", "acceleration", false),
            ("ideal", "acceleration", false),
            ("proposed", "none", true),
            ("proposed", "velocity", true),
        ] {
            if let Some(s) = find(f, v, ff).and_then(|r| {
                figures::time_series(&r.trace, "e_t", &format!("{v}, feed-forward {ff}"), dashed)
            }) {
                series.push(s);
            }
        }
        let ratio =
            f1.map_or(String::new(), |f1| format!(" ({:.2} of the first base mode)", f / f1));
        figures::line_plot(
            &out.join(format!("tracking_error_{stem}")),
            &format!("Tool error tracking the target at {f} Hz"),
            &format!("Translational tool error e_t against time, the target's sinusoid at {f} Hz{ratio}: the three controllers with the acceleration feed-forward (solid), the proposed one without and with the velocity feed-forward only (dashed)"),
            "time [s]",
            "e_t [m]",
            &series,
            true,
        )
        .map_err(fig)?;
        // The base coordinate that moves most in the proposed run: true and estimated.
        if let Some(run) = find(f, "proposed", "acceleration") {
            let trace = &run.trace;
            let best = trace
                .columns
                .iter()
                .filter(|c| c.name.starts_with("base_estimate_"))
                .map(|c| c.name["base_estimate_".len()..].to_string())
                .max_by(|a, b| {
                    let spread = |n: &str| {
                        trace
                            .column(&format!("q_{n}"))
                            .map_or(0.0, |x| x.iter().fold(0.0_f64, |m, v| m.max(v.abs())))
                    };
                    spread(a).total_cmp(&spread(b))
                });
            if let Some(name) = best {
                let q = format!("q_{name}");
                let e = format!("base_estimate_{name}");
                let unit = trace.columns.iter().find(|c| c.name == q).map_or("", |c| c.unit);
                let mut series: Vec<Series<'_>> = Vec::new();
                series.extend(figures::time_series(
                    trace,
                    &q,
                    &format!("x_b ({name}), proposed"),
                    false,
                ));
                series.extend(figures::time_series(
                    trace,
                    &e,
                    &format!("estimate of x_b ({name}), proposed"),
                    true,
                ));
                if let Some(r) = find(f, "reference", "acceleration") {
                    series.extend(figures::time_series(
                        &r.trace,
                        &q,
                        &format!("x_b ({name}), reference"),
                        false,
                    ));
                }
                figures::line_plot(
                    &out.join(format!("base_deflection_{stem}")),
                    &format!("Base deflection and its estimate at {f} Hz"),
                    &format!("The base coordinate {name} that moves most: the true deflection and the controller's quasi-static estimate (proposed, acceleration feed-forward), and the true deflection under the reference controller, the target at {f} Hz{ratio}"),
                    "time [s]",
                    &format!("{name} [{unit}]"),
                    &series,
                    false,
                )
                .map_err(fig)?;
            }
        }
    }
    if frequencies.len() >= 2 {
        let mut xs: Vec<Vec<f64>> = Vec::new();
        let mut ys: Vec<Vec<f64>> = Vec::new();
        let mut labels = Vec::new();
        // Without (dashed) and with the acceleration feed-forward (solid); the velocity
        // feed-forward's rows are in the table.
        for v in VARIANTS {
            for ff in ["none", "acceleration"] {
                let pts: Vec<&Row> =
                    rows.iter().filter(|r| r.variant == v && r.feedforward == ff).collect();
                xs.push(pts.iter().map(|r| r.frequency).collect());
                ys.push(pts.iter().map(|r| r.e_t_rms).collect());
                labels.push((format!("{v}, feed-forward {ff}"), ff == "none"));
            }
        }
        let series: Vec<Series<'_>> = labels
            .iter()
            .enumerate()
            .map(|(i, (label, dashed))| Series {
                label: label.clone(),
                x: &xs[i],
                y: &ys[i],
                dashed: *dashed,
            })
            .collect();
        figures::line_plot(
            &out.join("tracking_vs_frequency"),
            "Tracking error against the target's frequency",
            "rms of the translational tool error e_t over the last two periods, against the frequency of the target's sinusoid: three controllers, each without (dashed) and with the acceleration feed-forward (solid)",
            "frequency [Hz]",
            "e_t rms [m]",
            &series,
            true,
        )
        .map_err(fig)?;
    }
    Ok(())
}
