//! Running a scenario and summarising the run: the `runs[]` object of `summary.json`,
//! shared by `simulate` and `paper`.

use std::time::Instant;

use flexbase::controller::{Estimator, Iterations, Variant};
use flexbase::scenario::Scenario;
use flexbase::sim::{ControlMode, Integrator, Trace};
use serde_json::{json, Value};

use crate::failure::Failure;

/// A finished run.
pub struct Run {
    /// Run name (e.g. `sim1_proposed_n3`).
    pub name: String,
    /// The variant.
    pub variant: Variant,
    /// Estimate iterations (N; the cap in tolerance mode; 0 for reference and ideal).
    pub iterations: usize,
    /// Whether the controller ran in tolerance mode.
    pub tolerance: Option<f64>,
    /// The base estimator (`Estimator::FixedPoint` for reference and ideal too).
    pub estimator: Estimator,
    /// The trace.
    pub trace: Trace,
    /// Final plant state.
    pub q_final: nalgebra::DVector<f64>,
    /// Final plant velocity.
    pub q_dot_final: nalgebra::DVector<f64>,
    /// Wall time (s).
    pub wall_time: f64,
    /// Simulated duration (s).
    pub duration: f64,
    /// Settings description.
    pub settings: Value,
}

/// Simulates `scenario` (whose initial state is resolved) under the name `name`.
pub fn simulate(
    name: &str,
    scenario: Scenario,
    mut progress: impl FnMut(usize, usize),
) -> Result<Run, Failure> {
    let variant = scenario.controller.settings().variant;
    let (iterations, tolerance) = iterations_of(&scenario);
    let estimator = match variant {
        Variant::Proposed => scenario.controller.settings().estimator,
        _ => Estimator::FixedPoint,
    };
    let s = &scenario.settings;
    let settings = json!({
        "duration": s.duration,
        "step": s.step,
        "integrator": match s.integrator { Integrator::Rk4 => "rk4", Integrator::SemiImplicitEuler => "semi_implicit_euler" },
        "control": match s.control { ControlMode::Continuous => "continuous".to_string(), ControlMode::Sampled { rate } => format!("sampled at {rate} Hz") },
    });
    let duration = s.duration;
    let start = Instant::now();
    let mut sim =
        scenario.into_simulation().map_err(|e| Failure::input(format!("run `{name}`: {e}")))?;
    sim.run(&mut progress).map_err(|e| Failure::run(format!("run `{name}`: {e}")))?;
    let wall_time = start.elapsed().as_secs_f64();
    let q_final = sim.q().clone();
    let q_dot_final = sim.q_dot().clone();
    Ok(Run {
        name: name.to_string(),
        variant,
        iterations,
        tolerance,
        estimator,
        trace: sim.into_trace(),
        q_final,
        q_dot_final,
        wall_time,
        duration,
        settings,
    })
}

/// The `iterations` and `tolerance` of a run summary: N (the cap in tolerance mode; 0 for
/// the reference and ideal variants) and the tolerance in tolerance mode.
pub fn iterations_of(scenario: &Scenario) -> (usize, Option<f64>) {
    let settings = scenario.controller.settings();
    let (iterations, tolerance) = match settings.iterations {
        Iterations::Fixed(n) => (n, None),
        Iterations::Tolerance { tolerance, max_iterations } => (max_iterations, Some(tolerance)),
    };
    (if settings.variant == Variant::Proposed { iterations } else { 0 }, tolerance)
}

impl Run {
    /// Base deflection columns' final values: (true x_b, estimate x̄_b).
    pub fn final_base(&self) -> (Vec<f64>, Vec<f64>) {
        let (_, m, _, _) = self.trace.dims();
        let names: Vec<&str> = self
            .trace
            .columns
            .iter()
            .filter(|c| c.name.starts_with("base_estimate_"))
            .map(|c| c.name.as_str())
            .collect();
        let xb = self.q_final.iter().take(m).copied().collect();
        let est = names.iter().map(|n| self.trace.last(n).unwrap_or(0.0)).collect();
        (xb, est)
    }

    /// Steady-state translational error (m): the final `e_t`.
    pub fn e_t(&self) -> f64 {
        self.trace.last("e_t").unwrap_or(f64::NAN)
    }
    /// Steady-state orientation error (rad): the final `e_r`.
    pub fn e_r(&self) -> f64 {
        self.trace.last("e_r").unwrap_or(f64::NAN)
    }
    /// The largest |energy-balance residual| over the run (J).
    pub fn energy_residual_max(&self) -> f64 {
        self.trace.max_abs("energy_residual").unwrap_or(f64::NAN)
    }

    /// The `runs[]` object of `summary.json`.
    pub fn to_json(&self) -> Value {
        let (xb, est) = self.final_base();
        json!({
            "name": self.name,
            "controller": self.variant.name(),
            "iterations": self.iterations,
            "tolerance": self.tolerance,
            "estimator": self.estimator.name(),
            "newton_steps": match self.estimator {
                Estimator::Newton { steps } => Some(steps),
                Estimator::FixedPoint => None,
            },
            "steady_state": {
                "e_t": finite(self.e_t()),
                "e_r": finite(self.e_r()),
                "x_b": xb,
                "x_b_estimate": est,
            },
            "energy_residual_max": finite(self.energy_residual_max()),
            "settings": self.settings,
            "wall_time_s": self.wall_time,
            "real_time_factor": self.duration / self.wall_time.max(1e-12),
        })
    }
}

/// A JSON number, or null for a non-finite value (never printed as NaN).
pub fn finite(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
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
