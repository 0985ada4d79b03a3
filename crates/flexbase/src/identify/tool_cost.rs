//! What the identification's uncertainty costs at the tool: the static error of the
//! proposed controller given the identified `K_b`, over the fit's covariance.
//!
//! Sampled runs of the simulator, not a linearised analysis: the static error depends on
//! the estimate's finite iteration count N and on how the base and task interact, which a
//! linearisation about the matched case would miss (matched, the error is the N-iteration
//! residual, not zero), and a scenario run costs milliseconds. Each draw takes a plant
//! `K_b = K̂ + δ`, `δ ~ N(0, C)` (the fit's covariance of the estimated entries; a draw that
//! is not positive definite is redrawn), gives the controller `K̂`, runs the scenario to its
//! end and records the final translational error `e_t`.

use nalgebra::{DMatrix, DVector};

use super::parameters::StiffnessParameters;
use super::synth::NoiseRng;
use super::IdentifyError;
use crate::controller::Controller;
use crate::scenario::Scenario;

/// The distribution of the final tool error over the draws.
#[derive(Clone, Debug, PartialEq)]
pub struct ToolCost {
    /// Final `e_t` (m) with the plant at `K̂` itself.
    pub at_estimate: f64,
    /// Final `e_t` (m) per draw.
    pub draws: Vec<f64>,
    /// Mean over the draws (m).
    pub mean: f64,
    /// The 95th percentile over the draws (m).
    pub p95: f64,
}

/// Final e_t of `scenario` with the plant's `K_b` set to `plant_k` and the controller's to
/// `controller_k` (damping kept).
fn final_error(
    scenario: &Scenario,
    plant_k: &DMatrix<f64>,
    controller_k: &DMatrix<f64>,
) -> Result<f64, String> {
    let mut s = scenario.clone();
    s.plant = s
        .plant
        .with_base(plant_k.clone(), s.plant.base_damping().clone())
        .map_err(|e| e.to_string())?;
    let c = &s.controller;
    let model = c
        .model()
        .with_base(controller_k.clone(), c.model().base_damping().clone())
        .map_err(|e| e.to_string())?;
    s.controller = Controller::new(model, c.task().clone(), c.settings().clone())
        .map_err(|e| e.to_string())?;
    // Every 100th step: the trace stays small and its last row is within 100 steps of the end.
    s.settings.record_every = 100;
    let mut sim = s.into_simulation().map_err(|e| e.to_string())?;
    sim.run(|_, _| {}).map_err(|e| e.to_string())?;
    sim.trace().last("e_t").ok_or_else(|| "the run recorded nothing".to_string())
}

/// Runs `scenario` (its `from_scenario` resolved) `samples` times with plants drawn around
/// the identified `k_hat` with the covariance `covariance` of `params`' entries, the
/// controller given `k_hat`; seeded.
///
/// # Errors
/// [`IdentifyError::InvalidSetting`] for zero samples or a covariance of the wrong size;
/// [`IdentifyError::NoEquilibrium`] (posture = draw) when a run fails.
pub fn sampled_tool_error(
    scenario: &Scenario,
    params: &StiffnessParameters,
    k_hat: &DMatrix<f64>,
    covariance: &DMatrix<f64>,
    samples: usize,
    seed: u64,
) -> Result<ToolCost, IdentifyError> {
    let np = params.len();
    if samples == 0 {
        return Err(IdentifyError::InvalidSetting {
            setting: "samples",
            value: 0.0,
            reason: "at least one",
        });
    }
    if covariance.shape() != (np, np) {
        return Err(IdentifyError::InvalidSetting {
            setting: "covariance",
            value: covariance.nrows() as f64,
            reason: "one row and column per estimated entry",
        });
    }
    let run_err =
        |i: usize| move |reason: String| IdentifyError::NoEquilibrium { posture: i, reason };
    let at_estimate = final_error(scenario, k_hat, k_hat).map_err(run_err(0))?;
    // C = L Lᵀ (a tiny ridge for a semi-definite C).
    let ridge = DMatrix::identity(np, np) * 1e-300;
    let l =
        (covariance + ridge).cholesky().map(|c| c.l()).ok_or(IdentifyError::InvalidSetting {
            setting: "covariance",
            value: f64::NAN,
            reason: "must be positive definite",
        })?;
    let p_hat = params.values(k_hat);
    let mut rng = NoiseRng::new(seed);
    let mut draws = Vec::with_capacity(samples);
    for i in 0..samples {
        let k = loop {
            let z = DVector::from_fn(np, |_, _| rng.gaussian());
            let k = params.matrix(&(&p_hat + &l * z));
            if k.clone().cholesky().is_some() {
                break k;
            }
        };
        draws.push(final_error(scenario, &k, k_hat).map_err(run_err(i + 1))?);
    }
    let mean = draws.iter().sum::<f64>() / samples as f64;
    let mut sorted = draws.clone();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted[((0.95 * samples as f64).ceil() as usize).clamp(1, samples) - 1];
    Ok(ToolCost { at_estimate, draws, mean, p95 })
}
