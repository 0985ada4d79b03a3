//! Running a scenario and summarising the run: the `runs[]` object of `summary.json`,
//! shared by `simulate` and `paper`.

use std::time::Instant;

use flexbase::controller::Variant;
use flexbase::scenario::Scenario;
use flexbase::sim::{RunSummary, Trace};
use serde_json::{json, Value};

use crate::failure::Failure;

/// A finished run: its summary (the library's [`RunSummary`], the `runs[]` object of
/// `summary.json`) and what figures and claims read.
pub struct Run {
    /// Run name (e.g. `sim1_proposed_n3`).
    pub name: String,
    /// The variant.
    pub variant: Variant,
    /// The summary: iterations, tolerance, steady state, energy residual, settings.
    pub summary: RunSummary,
    /// The trace.
    pub trace: Trace,
    /// Final plant state.
    pub q_final: nalgebra::DVector<f64>,
    /// Final plant velocity.
    pub q_dot_final: nalgebra::DVector<f64>,
    /// Wall time (s).
    pub wall_time: f64,
}

/// Simulates `scenario` (whose initial state is resolved) under the name `name`.
pub fn simulate(
    name: &str,
    scenario: Scenario,
    mut progress: impl FnMut(usize, usize),
) -> Result<Run, Failure> {
    let controller = scenario.controller.settings().clone();
    let settings = scenario.settings.clone();
    let start = Instant::now();
    let mut sim =
        scenario.into_simulation().map_err(|e| Failure::input(format!("run `{name}`: {e}")))?;
    sim.run(&mut progress).map_err(|e| Failure::run(format!("run `{name}`: {e}")))?;
    let wall_time = start.elapsed().as_secs_f64();
    let q_final = sim.q().clone();
    let q_dot_final = sim.q_dot().clone();
    let summary = RunSummary::new(name, &controller, &settings, sim.trace(), &q_final);
    Ok(Run {
        name: name.to_string(),
        variant: controller.variant,
        summary,
        trace: sim.into_trace(),
        q_final,
        q_dot_final,
        wall_time,
    })
}

impl Run {
    /// Base deflection's final values: (true x_b, estimate x̄_b).
    pub fn final_base(&self) -> (Vec<f64>, Vec<f64>) {
        let s = &self.summary.steady_state;
        (s.x_b.clone(), s.x_b_estimate.clone())
    }

    /// Steady-state translational error (m): the final `e_t` (NaN if not finite).
    pub fn e_t(&self) -> f64 {
        self.summary.steady_state.e_t.unwrap_or(f64::NAN)
    }
    /// Steady-state orientation error (rad): the final `e_r` (NaN if not finite).
    pub fn e_r(&self) -> f64 {
        self.summary.steady_state.e_r.unwrap_or(f64::NAN)
    }
    /// The largest |energy-balance residual| over the run (J; NaN if not finite).
    pub fn energy_residual_max(&self) -> f64 {
        self.summary.energy_residual_max.unwrap_or(f64::NAN)
    }

    /// Simulated time over wall time.
    pub fn real_time_factor(&self) -> f64 {
        self.summary.settings.duration / self.wall_time.max(1e-12)
    }

    /// The `runs[]` object of `summary.json`: the summary plus `wall_time_s` and
    /// `real_time_factor`.
    pub fn to_json(&self) -> Value {
        let mut v = serde_json::to_value(&self.summary).unwrap_or(Value::Null);
        if let Some(o) = v.as_object_mut() {
            o.insert("wall_time_s".into(), json!(self.wall_time));
            o.insert("real_time_factor".into(), json!(self.real_time_factor()));
        }
        v
    }
}

/// A progress bar on a terminal, nothing otherwise.
pub fn progress_bar(label: &str, total: u64) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>20} [{bar:40}] {percent:>3}% {elapsed_precise}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    bar
}

/// Writes the trace as CSV.
pub fn write_trace(path: &std::path::Path, trace: &Trace) -> Result<(), Failure> {
    let mut text = String::with_capacity(trace.len() * trace.columns.len() * 12);
    trace.write_csv(&mut text).map_err(|e| Failure::run(format!("formatting CSV: {e}")))?;
    std::fs::write(path, text)
        .map_err(|e| Failure::run(format!("cannot write `{}`: {e}", path.display())))
}
