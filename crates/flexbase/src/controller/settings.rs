//! The controller's settings: the variant (which base deflection the law is evaluated at)
//! and [`ControllerSettings`](super::ControllerSettings) (estimator, limits, null space, the real-time step's fault
//! policy and output convention), with their defaults and checks.

use super::{
    ControllerConfigError, Estimator, FaultPolicy, Iterations, NullSpacePotential, TorqueOutput,
};

/// Which base deflection the control law is evaluated at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
// Not #[non_exhaustive]: the paper's three controllers, a closed set that callers match.
pub enum Variant {
    /// The paper's controller: the quasi-static estimate x̄_b(θ).
    #[default]
    Proposed,
    /// The base ignored: x̄ ≡ 0.
    Reference,
    /// The true deflection, handed in (not measurable on a real robot; comparison only).
    Ideal,
}

impl Variant {
    /// `proposed`, `reference` or `ideal`.
    pub fn name(&self) -> &'static str {
        match self {
            Variant::Proposed => "proposed",
            Variant::Reference => "reference",
            Variant::Ideal => "ideal",
        }
    }
    /// Parses `proposed`, `reference` or `ideal`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "proposed" => Some(Variant::Proposed),
            "reference" => Some(Variant::Reference),
            "ideal" => Some(Variant::Ideal),
            _ => None,
        }
    }
}

/// What the law adds for a moving target ([`Controller::set_target_rate`](super::Controller::set_target_rate)):
/// the paper regulates to a fixed pose; a target that moves needs its velocity in the
/// damping, and optionally its acceleration through the task inertia, or the tool lags.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum TargetFeedforward {
    /// None (the paper's law): the damping acts on `J_m θ̇`.
    #[default]
    None,
    /// The damping acts on the error velocity `J_m θ̇ − ẋ_d`: `τ_ff = J_mᵀ D_d ẋ_d`.
    Velocity,
    /// And the task inertia accelerates the tool with the target:
    /// `τ_ff = J_mᵀ (D_d ẋ_d + Λ ẍ_d)`, `Λ = (J_m W J_mᵀ)⁻¹` with `W = (M⁻¹)_θθ` at
    /// `(x̄, θ)` (regularised near singularities as the null-space projector is). The
    /// Coriolis term `μ(q, q̇) ẋ_d` of the task dynamics is left out.
    Acceleration,
}

impl TargetFeedforward {
    /// Every option, in the order of their names.
    pub const ALL: [Self; 3] = [Self::None, Self::Velocity, Self::Acceleration];
    /// `none`, `velocity` or `acceleration` (scenario key `controller.feedforward`).
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Velocity => "velocity",
            Self::Acceleration => "acceleration",
        }
    }
    /// The option called `name`, or `None`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }
}

/// Controller settings; every field has a default (the paper's N = 3, from zero).
#[derive(Clone, Debug, PartialEq)]
pub struct ControllerSettings {
    /// Which variant.
    pub variant: Variant,
    /// How many estimate iterations (fixed N, or a tolerance with a cap). With
    /// [`Estimator::Newton`](super::Estimator::Newton) this configures the fallback iteration, and a tolerance here
    /// is the one Newton's `converged` flag uses.
    pub iterations: Iterations,
    /// Which estimator: the paper's fixed point (default) or Newton's method.
    pub estimator: Estimator,
    /// Start each cycle from the previous cycle's estimate instead of 0. More accurate, but
    /// makes the controller dynamic (x̄ is no longer a function of θ alone) and voids the
    /// passivity proof's storage function.
    pub warm_start: bool,
    /// The estimate is reported converged when its a-posteriori error bound
    /// `ρ/(1−ρ)·‖x⁽ᴺ⁺¹⁾ − x⁽ᴺ⁾‖_K` is at most this (√J, the K_b metric).
    pub convergence_tolerance: f64,
    /// An iteration whose step ratio reaches this is reported non-contracting
    /// (Assumption 2 violated) and the controller falls back to x̄ = 0.
    pub divergence_ratio: f64,
    /// A task Jacobian whose smallest Cholesky pivot of `J_m J_mᵀ`, relative to its
    /// largest diagonal entry, is below this is reported singular.
    pub singularity_threshold: f64,
    /// Optional per-joint torque magnitude limits `|τ_i| ≤ limit_i` (N·m for revolute, N
    /// for prismatic arm joints; one entry per arm joint, finite and positive). Applied
    /// last, to [`ControlOutput::tau`](super::ControlOutput::tau) only: the parts `tau_gravity`, `tau_stiffness` and
    /// `tau_damping` stay unsaturated, so their sum is the unsaturated command.
    pub torque_limits: Option<Vec<f64>>,
    /// Optional per-joint torque rate limits (N·m/s, N/s; one entry per arm joint, finite
    /// and positive): each command **sent** (in the [`TorqueOutput`] convention) differs from
    /// the previous one by at most `rate_i · control_period`, whatever the measured period,
    /// as libfranka's `limitRate` measures it (its `kMaxTorqueRate` is 1000 N·m/s per 1 ms
    /// command). Applied after the magnitude limit, to every command: the law's, the fault
    /// policy's (zero included) and the recovery blend's. The first step after
    /// [`Controller::new`](super::Controller::new) or [`Controller::reset`](super::Controller::reset) has no previous command and is not
    /// rate-limited; [`Controller::activate`](super::Controller::activate) gives it one.
    pub torque_rate_limits: Option<Vec<f64>>,
    /// The control period (s) the rate limit assumes between two calls of
    /// [`Controller::step`](super::Controller::step); finite and positive, default 10⁻³ s (1 kHz). Rate limits are a
    /// sampled-control notion: with continuous control in a simulation (a step per
    /// integrator stage) use them only if the stage spacing is what you mean.
    pub control_period: f64,
    /// Optional joint-space potential `½(θ − θ_n)ᵀK_n(θ − θ_n)` with joint damping `D_n`
    /// for a redundant arm ([`nullspace`](super::nullspace)): its torque is part of `tau_stiffness` and
    /// `tau_damping`, its potential part of `V_0`. Default none (the paper's law).
    pub nullspace: Option<NullSpacePotential>,
    /// What a cycle without a usable sample commands ([`realtime`](super::realtime)); default: hold the last
    /// good torque for 20 cycles, then ramp over 0.5 s to gravity compensation.
    pub fault_policy: FaultPolicy,
    /// After faulty cycles, the time (s, ≥ 0) over which the command blends from the fault
    /// torque back to the law; default 0.05 s.
    pub recovery_time: f64,
    /// A period `dt` above `overrun_factor · control_period` is an overrun
    /// ([`StepInfo::overrun`](super::StepInfo::overrun)) and is capped there for the rate limit and the blends;
    /// finite and ≥ 1, default 2.5.
    pub overrun_factor: f64,
    /// The continuous fall-back from a non-contracting estimate to x̄ = 0 takes this long
    /// (s, ≥ 0; 0: the instant switch); default 0.05 s ([`realtime`](super::realtime)).
    pub fallback_blend_time: f64,
    /// The fall-back is left only when the step ratio is below `divergence_ratio −
    /// fallback_hysteresis` (in [0, divergence_ratio)); default 0.05.
    pub fallback_hysteresis: f64,
    /// Which torque [`Controller::step_into`](super::Controller::step_into) writes: the total (default) or without the
    /// fixed-base gravity torque that some firmware adds itself.
    pub torque_output: TorqueOutput,
    /// The feed-forward of a moving target (default none, the paper's law); the target's
    /// rate comes from [`Controller::set_target_rate`](super::Controller::set_target_rate).
    pub feedforward: TargetFeedforward,
    /// The most evaluation passes one step may spend (the estimate's iterations, Newton's
    /// steps with their line search and fall-back, and the law's own pass): a bound on the
    /// step's time, `pass_budget × (cost of a pass)`. In tolerance mode it lowers the
    /// iteration cap to fit; a fixed N or a Newton configuration whose worst case exceeds
    /// it is refused at construction ([`Controller::worst_case_passes`](super::Controller::worst_case_passes)). `None` (default): the
    /// iteration caps alone.
    pub pass_budget: Option<usize>,
}

impl ControllerSettings {
    /// Checks the real-time settings: `recovery_time`, `fallback_blend_time` and a fault
    /// policy's `ramp_time` finite and ≥ 0, `overrun_factor` finite and ≥ 1,
    /// `fallback_hysteresis` in `[0, divergence_ratio)`.
    pub(super) fn check_realtime(&self) -> Result<(), ControllerConfigError> {
        let ramp = match self.fault_policy {
            FaultPolicy::HoldThenGravity { ramp_time, .. } => ramp_time,
            FaultPolicy::Zero => 0.0,
        };
        for (setting, value) in [
            ("recovery_time", self.recovery_time),
            ("fallback_blend_time", self.fallback_blend_time),
            ("fault_policy.ramp_time", ramp),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControllerConfigError::InvalidSetting {
                    setting,
                    value,
                    reason: "must be finite and non-negative (s)",
                });
            }
        }
        if !(self.overrun_factor.is_finite() && self.overrun_factor >= 1.0) {
            return Err(ControllerConfigError::InvalidSetting {
                setting: "overrun_factor",
                value: self.overrun_factor,
                reason: "must be finite and at least 1",
            });
        }
        let h = self.fallback_hysteresis;
        if !(h.is_finite() && h >= 0.0 && h < self.divergence_ratio) {
            return Err(ControllerConfigError::InvalidSetting {
                setting: "fallback_hysteresis",
                value: h,
                reason: "must be in [0, divergence_ratio)",
            });
        }
        Ok(())
    }
}

impl Default for ControllerSettings {
    fn default() -> Self {
        Self {
            variant: Variant::Proposed,
            iterations: Iterations::Fixed(3),
            estimator: Estimator::FixedPoint,
            warm_start: false,
            convergence_tolerance: 1e-6,
            divergence_ratio: 0.95,
            singularity_threshold: 1e-10,
            torque_limits: None,
            torque_rate_limits: None,
            control_period: 1e-3,
            nullspace: None,
            fault_policy: FaultPolicy::default(),
            recovery_time: 0.05,
            overrun_factor: 2.5,
            fallback_blend_time: 0.05,
            fallback_hysteresis: 0.05,
            torque_output: TorqueOutput::Total,
            feedforward: TargetFeedforward::None,
            pass_budget: None,
        }
    }
}
