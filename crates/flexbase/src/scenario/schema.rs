//! The scenario file's schema: the raw tables TOML deserializes into (unknown keys
//! rejected), before any value is checked against a model.

use nalgebra::{DMatrix, DVector};
use serde::Deserialize;

use super::{invalid, ScenarioError};

/// A matrix given as a diagonal list or as rows.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
#[non_exhaustive]
pub enum RawMatrix {
    /// Diagonal entries.
    Diagonal(Vec<f64>),
    /// Full rows.
    Rows(Vec<Vec<f64>>),
}

impl RawMatrix {
    pub(super) fn to_matrix(&self, path: &str, n: usize) -> Result<DMatrix<f64>, ScenarioError> {
        let m = match self {
            RawMatrix::Diagonal(d) => {
                if d.len() != n {
                    return Err(invalid(
                        path,
                        format!("expected {n} diagonal entries, got {}", d.len()),
                    ));
                }
                DMatrix::from_diagonal(&DVector::from_column_slice(d))
            }
            RawMatrix::Rows(rows) => {
                if rows.len() != n || rows.iter().any(|r| r.len() != n) {
                    return Err(invalid(path, format!("expected a {n}×{n} matrix")));
                }
                DMatrix::from_fn(n, n, |i, j| rows[i][j])
            }
        };
        if let Some(v) = m.iter().find(|v| !v.is_finite()) {
            return Err(invalid(path, format!("non-finite entry {v}")));
        }
        Ok(m)
    }
}

/// `[model]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawModelRef {
    /// Built-in model name.
    pub builtin: Option<String>,
    /// Model file path (relative to the scenario file).
    pub file: Option<String>,
    /// URDF overlay path.
    pub overlay: Option<String>,
}

/// Model overrides (`[plant]` and `[controller.model]`): for mismatch studies.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawOverrides {
    /// Replaces K_b (N/m, N·m/rad).
    pub base_stiffness: Option<RawMatrix>,
    /// Replaces D_b.
    pub base_damping: Option<RawMatrix>,
    /// Scales K_b (after replacement), e.g. 1.3 for a 30 % stiffer assumption.
    pub base_stiffness_scale: Option<f64>,
    /// Scales every body's mass and rotational inertia (e.g. a heavier arm), arm only.
    pub payload: Option<RawPayload>,
    /// Arm link masses (kg), replacing each arm body's mass (point masses keep their
    /// place; rotational inertia is scaled by the same ratio).
    pub arm_masses: Option<Vec<f64>>,
    /// Rotor inertias of the arm joints (kg·m², kg; one per arm joint), replacing the
    /// model's ([`crate::Joint::armature`]): what the plant has, or what the controller
    /// assumes.
    pub armature: Option<Vec<f64>>,
}

/// A point payload attached to a frame.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawPayload {
    /// Mass (kg).
    pub mass: f64,
    /// Frame it is attached to (default: the tool frame).
    pub frame: Option<String>,
    /// Position in that frame (m).
    #[serde(default)]
    pub position: [f64; 3],
}

/// `[controller]`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawController {
    /// `proposed` (default), `reference` or `ideal`.
    pub variant: Option<String>,
    /// `planar` (default for planar models), `pose` or `position`.
    pub task: Option<String>,
    /// Task frame (default: the model's tool frame).
    pub frame: Option<String>,
    /// K_d (diagonal or rows; pose: 6 entries K_t then K_o).
    pub stiffness: RawMatrix,
    /// D_d.
    pub damping: RawMatrix,
    /// Fixed iteration count N (default 3).
    pub iterations: Option<usize>,
    /// Tolerance mode: stop when the a-posteriori bound is below this (√J).
    pub tolerance: Option<f64>,
    /// Iteration cap in tolerance mode (default 50).
    pub max_iterations: Option<usize>,
    /// Warm start from the previous cycle (makes the controller dynamic).
    #[serde(default)]
    pub warm_start: bool,
    /// The base estimator: `fixed_point` (default, the paper's iteration; `iterations` or
    /// `tolerance`) or `newton` (`newton_steps`; the iteration settings then configure
    /// its fallback).
    pub estimator: Option<String>,
    /// Newton steps with `estimator = "newton"` (default 2, at most 100).
    pub newton_steps: Option<usize>,
    /// Planar task: the in-plane axes u, w (world) and the tool's in-plane axis.
    pub plane: Option<RawPlane>,
    /// Per-arm-joint torque magnitude limits (N·m, N), applied last to τ.
    pub torque_limits: Option<Vec<f64>>,
    /// Per-arm-joint torque rate limits (N·m/s, N/s), per command of `control_period`.
    pub torque_rate_limits: Option<Vec<f64>>,
    /// The most evaluation passes a step may spend ([`crate::controller::ControllerSettings::pass_budget`]).
    pub pass_budget: Option<usize>,
    /// The period (s) the rate limit assumes; default `1/simulation.control_rate` for
    /// sampled control, else 10⁻³ s.
    pub control_period: Option<f64>,
    /// Overrides of the controller's own model (mismatch).
    pub model: Option<RawOverrides>,
    /// `[controller.nullspace]`: a joint-space potential for a redundant arm.
    pub nullspace: Option<RawNullSpace>,
    /// `[controller.realtime]`: the fault policy, fall-back and output convention of the
    /// real-time step ([`crate::controller::realtime`]).
    pub realtime: Option<RawRealtime>,
    /// The feed-forward of a moving target: `none` (default, the paper's law), `velocity`
    /// (the damping acts on `J_m θ̇ − ẋ_d`) or `acceleration` (and `Λ ẍ_d`)
    /// ([`crate::controller::TargetFeedforward`]); the simulator hands the controller the
    /// target signal's derivatives.
    pub feedforward: Option<String>,
}

/// `[controller.realtime]`: how the real-time step behaves on faults and at the contraction
/// threshold, and which torque it writes ([`crate::controller::realtime`]). Every key is
/// optional; the defaults are [`ControllerSettings::default`](crate::controller::ControllerSettings::default)'s.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawRealtime {
    /// `hold_then_gravity` (default) or `zero` (only for a robot with brakes).
    pub fault_policy: Option<String>,
    /// Faulty cycles the last good torque is held (default 20; `hold_then_gravity` only).
    pub hold_cycles: Option<u32>,
    /// The ramp to gravity compensation (s, default 0.5; `hold_then_gravity` only).
    pub ramp_time: Option<f64>,
    /// The blend back to the law after faults (s, default 0.05).
    pub recovery_time: Option<f64>,
    /// A period above this many control periods is an overrun (default 2.5, ≥ 1).
    pub overrun_factor: Option<f64>,
    /// The cross-fade to and from the x̄ = 0 fall-back (s, default 0.05; 0 = instant).
    pub fallback_blend_time: Option<f64>,
    /// Leave the fall-back below `divergence ratio − this` (default 0.05).
    pub fallback_hysteresis: Option<f64>,
    /// `total` (default) or `without_fixed_base_gravity` (τ − g_m(0, θ), for firmware that
    /// adds the fixed-base arm's gravity itself, such as libfranka).
    pub torque_output: Option<String>,
}

/// `[controller.nullspace]`: `V_n = ½(θ − θ_n)ᵀK_n(θ − θ_n)` and joint damping `D_n`
/// ([`crate::controller::nullspace`]).
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawNullSpace {
    /// K_n (N·m/rad; diagonal or rows, n×n, SPD).
    pub stiffness: RawMatrix,
    /// D_n (N·m·s/rad; diagonal or rows, n×n, PSD); default zero.
    pub damping: Option<RawMatrix>,
    /// θ_n (rad, m; n values); default `initial.theta`.
    pub posture: Option<Vec<f64>>,
    /// `unprojected` (default: the potential added to the controller's), `static` or
    /// `dynamically_consistent` ([`crate::controller::NullSpaceProjection`]).
    pub projection: Option<String>,
    /// The projector's regularisation threshold, a singular-value ratio in (0, 1)
    /// (default 0.01).
    pub singular_value_threshold: Option<f64>,
}

/// Planar task axes.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawPlane {
    /// First in-plane axis (world), default x.
    pub u: Option<[f64; 3]>,
    /// Second in-plane axis (world), default y.
    pub w: Option<[f64; 3]>,
    /// The tool's in-plane reference axis (tool frame), default x.
    pub tool_axis: Option<[f64; 3]>,
}

/// `[initial]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawInitial {
    /// Arm angles θ (rad, m).
    pub theta: Option<Vec<f64>>,
    /// Arm rates θ̇.
    pub theta_dot: Option<Vec<f64>>,
    /// Base deflection x_b.
    pub base_deflection: Option<Vec<f64>>,
    /// Base rate ẋ_b.
    pub base_rate: Option<Vec<f64>>,
    /// Start from the final state of this scenario (a built-in name or a path).
    pub from_scenario: Option<String>,
}

/// `[simulation]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawSimulation {
    /// Duration (s), default 10.
    pub duration: Option<f64>,
    /// Integrator step (s), default 0.001.
    pub step: Option<f64>,
    /// `rk4` (default) or `semi_implicit_euler`.
    pub integrator: Option<String>,
    /// `sampled` (default) or `continuous`.
    pub control: Option<String>,
    /// Control rate (Hz) when sampled, default 1000.
    pub control_rate: Option<f64>,
    /// Record every k-th step, default 1.
    pub record_every: Option<usize>,
    /// Integrate the energy audit, default true.
    pub energy_audit: Option<bool>,
}

/// A signal table (`[target]`, `[wrench]`).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawSignal {
    /// Value before the shape starts (target: default the tool pose at the initial posture
    /// with zero base deflection; wrench: zero).
    pub offset: Option<Vec<f64>>,
    /// Change scaled by the shape (default zero).
    pub amplitude: Option<Vec<f64>>,
    /// Target only: take the default offset as the tool pose at these arm angles (rad)
    /// with zero base deflection, instead of at `initial.theta`.
    pub offset_at_theta: Option<Vec<f64>>,
    /// Target only: added to the default offset (task coordinates).
    pub offset_shift: Option<Vec<f64>>,
    /// `constant` (default), `ramp`, `prefiltered_step`, `oscillation` or `sinusoid`.
    pub shape: Option<String>,
    /// Start time (s), default 0.
    pub start: Option<f64>,
    /// Ramp rise time (s).
    pub duration: Option<f64>,
    /// Oscillation period (s), default 10: `offset + amplitude·½(1 − cos(2π(t − start)/period))`;
    /// the sinusoid's period (s), default 10.
    pub period: Option<f64>,
    /// Sinusoid only: the change scaled by its quadrature part `w(τ)(1 − cos(2πτ/period))`
    /// (default zero; an `amplitude` on x and a `quadrature` on y trace a circle).
    pub quadrature: Option<Vec<f64>>,
    /// Sinusoid only: the fade-in time (s) of its envelope, default one period.
    pub ramp: Option<f64>,
    /// Target only: a path of waypoints, rows `[time (s), displacement…]` (the displacement
    /// from the offset, one value per target coordinate; for a pose keep the quaternion's
    /// zero), times increasing from > 0; a quintic smoothstep between consecutive ones, at
    /// rest at each ([`crate::sim::Signal::waypoints`]). At most 64.
    pub waypoints: Option<Vec<Vec<f64>>>,
    /// Wrench only: the frame it acts at (default: the tool frame).
    pub frame: Option<String>,
}

/// `[output]`.
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RawOutput {
    /// Write `trace.csv` (default true).
    pub trace: Option<bool>,
    /// Write figures (default true).
    pub figures: Option<bool>,
}

/// A scenario file, parsed but not yet validated against its model.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSpec {
    /// Scenario name.
    pub name: String,
    /// What it shows.
    pub description: Option<String>,
    /// The model.
    pub model: RawModelRef,
    /// Plant-side overrides.
    pub plant: Option<RawOverrides>,
    /// The controller.
    pub controller: RawController,
    /// Initial state.
    #[serde(default)]
    pub initial: RawInitial,
    /// Simulation settings.
    #[serde(default)]
    pub simulation: RawSimulation,
    /// Target signal.
    #[serde(default)]
    pub target: RawSignal,
    /// External wrench signal.
    #[serde(default)]
    pub wrench: RawSignal,
    /// Outputs.
    #[serde(default)]
    pub output: RawOutput,
}
