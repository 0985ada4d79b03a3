//! [`ControlOutput`](super::ControlOutput): what one control step returns, in preallocated vectors.

use nalgebra::DVector;

use super::EstimatorDiagnostics;

/// The output of one control step; all vectors preallocated.
#[derive(Clone, Debug)]
pub struct ControlOutput {
    /// Commanded arm torques τ = τ_g + τ_c + τ_d + τ_ff (n; N·m, N), then rate- and
    /// magnitude-limited when [`ControllerSettings`](super::ControllerSettings) has limits. Entries within the limits
    /// are bit-identical to the unsaturated sum.
    pub tau: DVector<f64>,
    /// Whether any joint's torque was limited in this step.
    pub saturated: bool,
    /// Per arm joint: the magnitude limit `torque_limits` was active.
    pub torque_limited: Vec<bool>,
    /// Per arm joint: the rate limit `torque_rate_limits` was active.
    pub rate_limited: Vec<bool>,
    /// Gravity compensation g_m(x̄, θ) (11).
    pub tau_gravity: DVector<f64>,
    /// Stiffness term −(∂V_c/∂θ)ᵀ(x̄, θ) (12), plus the null-space stiffness: −K_n(θ − θ_n)
    /// unprojected, Nᵀ(−K_n(θ − θ_n)) projected.
    pub tau_stiffness: DVector<f64>,
    /// Damping term −J_mᵀ D_d J_m θ̇ (13), (14), plus the null-space damping: −D_n θ̇
    /// unprojected, −Nᵀ D_n N θ̇ projected.
    pub tau_damping: DVector<f64>,
    /// The null-space term's share of `tau_stiffness + tau_damping` (n; N·m, N):
    /// −K_n(θ − θ_n) − D_n θ̇ unprojected, `Nᵀ(−K_n(θ − θ_n)) − Nᵀ D_n N θ̇` projected
    /// ([`super::nullspace`]); zeros without one.
    pub tau_nullspace: DVector<f64>,
    /// What the projection changes in the null-space stiffness torque,
    /// `(Nᵀ − I)(−K_n(θ − θ_n))` (n; N·m, N): the part that is no potential's gradient, whose
    /// power `θ̇ᵀ·this` is the energy audit's
    /// [`nullspace_projection`](super::energy::PowerTerms::nullspace_projection) term. Zeros
    /// unprojected or without a null-space term.
    pub tau_nullspace_projection: DVector<f64>,
    /// The projector's pseudo-inverse was regularised this cycle: the task Jacobian is
    /// within the [`singular_value_threshold`](super::NullSpacePotential::singular_value_threshold)
    /// of a singularity, and the null-space term leaks into the task there. False unprojected
    /// or without a null-space term.
    pub nullspace_regularised: bool,
    /// The moving target's feed-forward `J_mᵀ(D_d ẋ_d [+ Λ ẍ_d])` (n; N·m, N), included in
    /// `tau` ([`TargetFeedforward`](super::TargetFeedforward)); zeros without one.
    pub tau_feedforward: DVector<f64>,
    /// The null-space potential V_n(θ) (J), included in `potential_v0`; 0 without one.
    pub nullspace_potential: f64,
    /// The fixed-base arm's gravity torque `g_m(0, θ)` (n; N·m, N) when the settings ask for
    /// [`TorqueOutput::WithoutFixedBaseGravity`](super::TorqueOutput::WithoutFixedBaseGravity) (that output is `tau` minus this); zeros
    /// otherwise.
    pub tau_fixed_base_gravity: DVector<f64>,
    /// The base deflection the law was evaluated at (m): x̄_b for proposed, zeros for
    /// reference, the given true value for ideal.
    pub base_estimate: DVector<f64>,
    /// One more iterate `T(x̄)` (m), computed for free in the final evaluation; the
    /// residual `x̄ − T(x̄)` enters the finite-N energy term.
    pub base_next: DVector<f64>,
    /// Task error e(x̄, θ) (r).
    pub task_error: DVector<f64>,
    /// The pose task's rotation error exceeds 170° (`η < cos 85°`): the restoring moment
    /// weakens towards 180°, where it vanishes and the direction to turn is undefined (an
    /// unstable equilibrium of the potential). Move the target in smaller steps, or blend it
    /// ([`Controller::set_target`](super::Controller::set_target)). Always false for the planar and position tasks.
    pub target_near_half_turn: bool,
    /// The pose target's quaternion was within
    /// [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE) of unit norm but not
    /// unit, and was normalised for this step.
    pub target_normalised: bool,
    /// The controller's potential `V_0(x̄, θ) = V_k(x̄) + V_g(x̄, θ) − V_c(x̄, θ)` (J), (15),
    /// minus `V_n(θ)` with a null-space potential.
    pub potential_v0: f64,
    /// Task potential V_c(x̄, θ) (J).
    pub task_potential: f64,
    /// Estimator diagnostics.
    pub diagnostics: EstimatorDiagnostics,
}
