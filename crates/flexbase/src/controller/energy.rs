//! The storage function and the power terms of the closed-loop energy balance (NOTES §5).
//!
//! ```text
//! V = ½ q̇ᵀ M q̇ + V_k(x_b) + V_g(x_b, θ) − V_0(x̄, θ)
//! V̇ = P_arm + P_base + P_port + P_target + P_estimate + P_hold + P_ns + P_ff
//! ```
//!
//! with `P_arm = θ̇ᵀτ_d = −θ̇ᵀJ_mᵀD_dJ_mθ̇`, `P_base = −ẋ_bᵀD_bẋ_b`, `P_port = q̇ᵀτ_ext`,
//! `P_target = ∂V_c/∂f₀ · ḟ₀` (for the planar task `−ḟ₀ᵀK_d e`) and the estimate term
//! `P_estimate = −(x̄ − T(x̄))ᵀ K_b dx̄/dt` (the finite-N correction; zero for an exact
//! fixed point and for the reference variant), and `P_hold = θ̇ᵀ(τ_applied − τ_law)` when the
//! applied torque is not the law's at the same instant (zero-order hold, torque limits), and
//! `P_ns = θ̇ᵀ(Nᵀ − I)(−K_n(θ − θ_n))` for a projected null-space stiffness ([`super::nullspace`];
//! `V_n` is in `V_0`, the projected damping in `P_arm`), and `P_ff = θ̇ᵀτ_ff` for a moving
//! target's feed-forward ([`super::TargetFeedforward`]). The identity is exact along any trajectory
//! when the controller's model equals the plant's, for the fixed point and for the Newton
//! estimate alike: both give x̄ as a smooth function of θ and f₀, and `∂V_0/∂x_b =
//! (K_b(x̄ − T(x̄)))ᵀ` whatever produced x̄.

use nalgebra::DVector;

use super::base_estimate::EstimateFor;
use super::{
    ControlOutput, Controller, EstimateStatus, Estimator, Iterations, TaskPotential, Variant,
};
use crate::data::Data;
use crate::dynamics::energy::kinetic_energy;
use crate::gravity::potential_energy;
use crate::kinematics::forward_kinematics;
use crate::model::Model;

/// The power terms of the energy balance at one instant (W).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PowerTerms {
    /// Arm damping `θ̇ᵀτ_d` (≤ 0).
    pub arm_damping: f64,
    /// Base damping `−ẋ_bᵀD_bẋ_b` (≤ 0).
    pub base_damping: f64,
    /// External port power `q̇ᵀτ_ext`.
    pub port: f64,
    /// Moving-target term `∂V_c/∂f₀ · ḟ₀`.
    pub moving_target: f64,
    /// Finite-N (estimate) correction `−(x̄ − T(x̄))ᵀK_b dx̄/dt`.
    pub finite_n: f64,
    /// Hold and limiter power `θ̇ᵀ(τ_applied − τ_law)`: what the applied torque differs from
    /// the law's unlimited `τ_g + τ_c + τ_d + τ_ff` at the same instant (the zero-order hold of
    /// sampled control, torque rate and magnitude limits). Exactly 0 in continuous control
    /// without limits.
    pub hold: f64,
    /// The projected null-space stiffness's power `θ̇ᵀ(Nᵀ − I)(−K_n(θ − θ_n))`
    /// ([`ControlOutput::tau_nullspace_projection`]; [`super::nullspace`]): what the
    /// projection adds to the potential `V_n`'s power; it vanishes with the task velocity
    /// `J_m θ̇`. Exactly 0 unprojected or without a null-space term.
    pub nullspace_projection: f64,
    /// The moving target's feed-forward power `θ̇ᵀτ_ff`
    /// ([`ControlOutput::tau_feedforward`]; [`super::TargetFeedforward`]): the damping's
    /// `(J_mθ̇)ᵀD_dẋ_d` and the inertial `(J_mθ̇)ᵀΛẍ_d`, energy the target's motion feeds in.
    /// Exactly 0 without a feed-forward.
    pub feedforward: f64,
}

impl PowerTerms {
    /// The sum of all terms (W): the rate of the storage function.
    pub fn total(&self) -> f64 {
        self.arm_damping
            + self.base_damping
            + self.port
            + self.moving_target
            + self.finite_n
            + self.hold
            + self.nullspace_projection
            + self.feedforward
    }
}

/// The hold and limiter power `θ̇ᵀ(τ_applied − (τ_g + τ_c + τ_d + τ_ff))` (W) for arm rates
/// `theta_dot` (rad/s, m/s), the applied arm torques and the law's output at the same state
/// ([`PowerTerms::hold`]).
pub fn hold_power(theta_dot: &[f64], applied: &[f64], law: &ControlOutput) -> f64 {
    let (g, c, d) =
        (law.tau_gravity.as_slice(), law.tau_stiffness.as_slice(), law.tau_damping.as_slice());
    let ff = law.tau_feedforward.as_slice();
    let mut p = 0.0;
    for i in 0..theta_dot.len() {
        // Summed as the law sums τ, so that an unlimited τ gives exactly 0.
        p += theta_dot[i] * (applied[i] - (g[i] + c[i] + d[i] + ff[i]));
    }
    p
}

/// The storage function `V` (J) of the closed loop at plant state `(q, q̇)`, with the
/// controller's last output `output` at the same θ (for `V_0(x̄, θ)`). `plant` is the
/// plant's model (its K_b, masses); `data` is scratch for it.
pub fn storage_function(
    plant: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    q_dot: &DVector<f64>,
    output: &ControlOutput,
) -> f64 {
    forward_kinematics(plant, data, q);
    storage_function_after_kinematics(plant, data, q, q_dot, output)
}

/// [`storage_function`] reusing the plant's last [`forward_kinematics`] at the same `q`.
pub fn storage_function_after_kinematics(
    plant: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    q_dot: &DVector<f64>,
    output: &ControlOutput,
) -> f64 {
    let kinetic = kinetic_energy(plant, data, q_dot);
    let gravity = potential_energy(plant, data);
    let k = plant.base_stiffness();
    let mut spring = 0.0;
    for i in 0..plant.base_dof() {
        for j in 0..plant.base_dof() {
            spring += 0.5 * q[i] * k[(i, j)] * q[j];
        }
    }
    kinetic + spring + gravity - output.potential_v0
}

impl Controller {
    /// `dx̄/dt` along arm rate `theta_dot` and target rate `target_rate` (m/s, rad/s), by
    /// a forward difference from the last [`Controller::step`]'s estimate at the same θ (the estimate is a smooth function of θ and f₀
    /// for fixed N). Zero for the reference variant; for the ideal variant the caller
    /// knows the true rate. Overwrites the controller's internal buffers but not its last
    /// output. Allocation-free.
    pub fn estimate_rate(
        &mut self,
        theta: &[f64],
        theta_dot: &[f64],
        target: &[f64],
        target_rate: &[f64],
        rate: &mut DVector<f64>,
    ) {
        rate.fill(0.0);
        if self.settings.variant != Variant::Proposed || self.model.base_dof() == 0 {
            return;
        }
        let amax = |v: &[f64]| v.iter().fold(0.0_f64, |a, x| a.max(x.abs()));
        let scale = amax(theta_dot).max(amax(target_rate));
        if scale == 0.0 {
            return;
        }
        // One-sided difference from the estimate of the last step (x̄ is in the output):
        // h ≈ √ε balances truncation and rounding; the term it feeds is itself small (it
        // is proportional to the fixed-point residual), so ~1e-8 relative is ample.
        let h = 1e-8 / scale.max(1.0);
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let len = target.len();
        let mut shifted = [0.0; super::MAX_TARGET_LEN];
        for i in 0..n {
            self.q[m + i] = theta[i] + h * theta_dot[i];
        }
        for i in 0..len {
            shifted[i] = target[i] + h * target_rate[i];
        }
        // A fixed-N estimate is the N-step map from 0: differentiate exactly that. A
        // tolerance-mode estimate is the fixed point to within the tolerance whatever the
        // start, so the shifted one starts at x̄ and needs only a few iterations. A Newton
        // estimate is the `steps`-step Newton map from the step's start: differentiate
        // that (a fallback then runs the fixed point from the same start too).
        let tolerance_mode = self.settings.estimator == Estimator::FixedPoint
            && matches!(self.settings.iterations, Iterations::Tolerance { .. });
        let purpose =
            if tolerance_mode { EstimateFor::RateFromLastEstimate } else { EstimateFor::Rate };
        let d = self.estimate(&shifted[..len], purpose);
        let failed = matches!(d.status, EstimateStatus::NotContracting | EstimateStatus::NonFinite);
        for i in 0..m {
            // A failed estimate falls back to x̄ = 0, which is not the smooth branch.
            rate[i] = if failed { 0.0 } else { (self.x[i] - self.output.base_estimate[i]) / h };
        }
        for i in 0..n {
            self.q[m + i] = theta[i];
        }
    }

    /// The power terms at plant state `(q, q̇)` right after [`Controller::step`] at the
    /// same θ, θ̇ and target: `tau_ext` are the external joint torques `Jᵀ F_ext` (all
    /// DoF), `target_rate` the target's time derivative. For the ideal variant the
    /// estimate's rate is the true `ẋ_b`. `rate` is scratch of length m (it returns
    /// `dx̄/dt`). Allocation-free.
    pub fn power_terms(
        &mut self,
        plant: &Model,
        q: &DVector<f64>,
        q_dot: &DVector<f64>,
        tau_ext: &DVector<f64>,
        target: &[f64],
        target_rate: &[f64],
        rate: &mut DVector<f64>,
    ) -> PowerTerms {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let mut p = PowerTerms::default();
        for i in 0..n {
            p.arm_damping += q_dot[m + i] * self.output.tau_damping[i];
            p.nullspace_projection += q_dot[m + i] * self.output.tau_nullspace_projection[i];
            p.feedforward += q_dot[m + i] * self.output.tau_feedforward[i];
        }
        let db = plant.base_damping();
        for i in 0..m {
            for j in 0..m {
                p.base_damping -= q_dot[i] * db[(i, j)] * q_dot[j];
            }
        }
        p.port = q_dot.dot(tau_ext);
        // The task evaluation buffer holds the last pass at x̄ only right after `step`.
        p.moving_target = self.task.target_power(&self.eval, target, target_rate);
        match self.settings.variant {
            Variant::Reference => {}
            Variant::Ideal => {
                rate.copy_from(&q_dot.rows(0, m));
                p.finite_n = self.estimate_term(rate);
            }
            Variant::Proposed => {
                let (theta, theta_dot) = (&q.as_slice()[m..], &q_dot.as_slice()[m..]);
                self.estimate_rate(theta, theta_dot, target, target_rate, rate);
                p.finite_n = self.estimate_term(rate);
            }
        }
        p
    }

    fn estimate_term(&self, rate: &DVector<f64>) -> f64 {
        let k = self.model.base_stiffness();
        let o = &self.output;
        let m = rate.len();
        let mut s = 0.0;
        for i in 0..m {
            for j in 0..m {
                s -= (o.base_estimate[i] - o.base_next[i]) * k[(i, j)] * rate[j];
            }
        }
        s
    }
}
