//! The summary of a finished run: the `runs[]` object of the CLI's `summary.json` (less
//! its timing), built once here so that the command line, the sweeps and the Python
//! bindings report the same keys and values.

use nalgebra::DVector;
use serde::Serialize;

use crate::controller::{ControllerSettings, Estimator, Iterations, Variant};
use crate::sim::{ControlMode, SimulationSettings, Trace};

/// A finished run's summary. Serialises to the `summary.json` run object without
/// `wall_time_s` and `real_time_factor`, which the caller measures. Non-finite values are
/// `None` (JSON null), never NaN.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunSummary {
    /// Run name (e.g. `sim1_proposed_n3`, or the scenario's name).
    pub name: String,
    /// `proposed`, `reference` or `ideal`.
    pub controller: &'static str,
    /// Estimate iterations N (the cap in tolerance mode); 0 for reference and ideal.
    pub iterations: usize,
    /// The a-posteriori tolerance (√J) in tolerance mode, else `None`.
    pub tolerance: Option<f64>,
    /// `fixed_point` or `newton` (`fixed_point` for reference and ideal).
    pub estimator: &'static str,
    /// Newton steps with the Newton estimator, else `None`.
    pub newton_steps: Option<usize>,
    /// Values at the end of the run.
    pub steady_state: SteadyState,
    /// The largest |V(t) − V(0) − ∫ΣP dt| over the run (J).
    pub energy_residual_max: Option<f64>,
    /// The simulation settings.
    pub settings: RunSettings,
}

/// The end of a run, of the real tool (plant state).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SteadyState {
    /// Translational tool error (m): planar √(e_x² + e_y²), spatial |Δp|.
    pub e_t: Option<f64>,
    /// Orientation error (rad): planar signed angle, spatial rotation angle.
    pub e_r: Option<f64>,
    /// The plant's true base deflection x_b (m, rad).
    pub x_b: Vec<f64>,
    /// The controller's estimate x̄_b (m, rad).
    pub x_b_estimate: Vec<f64>,
}

/// How the run was simulated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunSettings {
    /// Simulated time (s).
    pub duration: f64,
    /// Integrator step (s).
    pub step: f64,
    /// `rk4` or `semi_implicit_euler`.
    pub integrator: &'static str,
    /// `continuous`, or `sampled at R Hz`.
    pub control: String,
}

/// `(N, tolerance)` as reported: N the fixed count or the tolerance mode's cap, and 0
/// for the reference and ideal variants, which do not iterate.
pub fn reported_iterations(controller: &ControllerSettings) -> (usize, Option<f64>) {
    let (n, tolerance) = match controller.iterations {
        Iterations::Fixed(n) => (n, None),
        Iterations::Tolerance { tolerance, max_iterations } => (max_iterations, Some(tolerance)),
    };
    (if controller.variant == Variant::Proposed { n } else { 0 }, tolerance)
}

impl RunSummary {
    /// The summary of run `name` with `controller` settings, simulated with `settings`,
    /// that recorded `trace` and ended at plant configuration `q_final`.
    pub fn new(
        name: &str,
        controller: &ControllerSettings,
        settings: &SimulationSettings,
        trace: &Trace,
        q_final: &DVector<f64>,
    ) -> Self {
        let finite = |x: Option<f64>| x.filter(|v| v.is_finite());
        let (iterations, tolerance) = reported_iterations(controller);
        let estimator = match controller.variant {
            Variant::Proposed => controller.estimator,
            _ => Estimator::FixedPoint,
        };
        let (_, m, _, _) = trace.dims();
        let x_b_estimate = trace
            .columns
            .iter()
            .filter(|c| c.name.starts_with("base_estimate_"))
            .map(|c| c.values.last().copied().unwrap_or(0.0))
            .collect();
        Self {
            name: name.to_string(),
            controller: controller.variant.name(),
            iterations,
            tolerance,
            estimator: estimator.name(),
            newton_steps: match estimator {
                Estimator::Newton { steps } => Some(steps),
                Estimator::FixedPoint => None,
            },
            steady_state: SteadyState {
                e_t: finite(trace.last("e_t")),
                e_r: finite(trace.last("e_r")),
                x_b: q_final.iter().take(m).copied().collect(),
                x_b_estimate,
            },
            energy_residual_max: finite(trace.max_abs("energy_residual")),
            settings: RunSettings {
                duration: settings.duration,
                step: settings.step,
                integrator: settings.integrator.name(),
                control: match settings.control {
                    ControlMode::Continuous => "continuous".to_string(),
                    ControlMode::Sampled { rate } => format!("sampled at {rate} Hz"),
                },
            },
        }
    }
}
