//! The quasi-static base estimate (8), (9): the contraction `x ← T(x, θ)` from `x⁽⁰⁾ = 0`.
//!
//! `T(x, θ) = K_b⁻¹(−g_b(x, θ) + (∂V_c/∂x_b)ᵀ(x, θ))`, with `K_b` factored once. Since
//! `∂V_0/∂x_b = (K_b(x − T(x)))ᵀ`, the fixed point minimises `V_0` over `x_b`. Distances
//! are measured in the K_b metric `‖v‖_K = sqrt(vᵀK_b v)` (√J), which makes them
//! independent of the units of mixed translational and rotational base coordinates.
//!
//! For a contraction with factor ρ: a priori `‖x⁽ᴺ⁾ − x̄‖_K ≤ ρᴺ‖x̄‖_K` (from 0), a
//! posteriori `‖x⁽ᵏ⁾ − x̄‖_K ≤ ‖x⁽ᵏ⁺¹⁾ − x⁽ᵏ⁾‖_K / (1 − ρ)`.
//!
//! [`Estimator`] selects this iteration (the default) or Newton's method on the same
//! fixed point ([`super::newton`]); both share the diagnostics below.

use super::pass::{Cycle, Evaluation};
use super::{Controller, ControllerConfigError};

/// How many iterations the estimator runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Iterations {
    /// Exactly N iterations (the paper: 3 and 5), even when the iterate stops moving at the
    /// rounding level; N = 0 is the reference controller.
    Fixed(usize),
    /// Iterate until the a-posteriori error bound is at most `tolerance` (√J, K_b metric),
    /// or the step reaches the rounding level, but at most `max_iterations` times.
    Tolerance {
        /// Bound on `‖x̄ − x_exact‖_K` (√J).
        tolerance: f64,
        /// Iteration cap (bounds the step's cost).
        max_iterations: usize,
    },
}

impl Default for Iterations {
    fn default() -> Self {
        Iterations::Fixed(3)
    }
}

/// The largest iteration count accepted (a bound on a control step's cost).
pub const MAX_ITERATIONS: usize = 1000;

impl Iterations {
    /// The iteration cap.
    pub fn cap(&self) -> usize {
        match *self {
            Iterations::Fixed(n) => n,
            Iterations::Tolerance { max_iterations, .. } => max_iterations,
        }
    }
    pub(crate) fn validate(&self) -> Result<(), ControllerConfigError> {
        if self.cap() > MAX_ITERATIONS {
            return Err(ControllerConfigError::InvalidSetting {
                setting: "iterations",
                value: self.cap() as f64,
                reason: "at most 1000 iterations",
            });
        }
        if let Iterations::Tolerance { tolerance, .. } = *self {
            if !(tolerance.is_finite() && tolerance > 0.0) {
                return Err(ControllerConfigError::InvalidSetting {
                    setting: "tolerance",
                    value: tolerance,
                    reason: "must be finite and positive",
                });
            }
        }
        Ok(())
    }
}

/// Which method computes the base estimate x̄_b.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum Estimator {
    /// The paper's contraction (8), (9), run as [`Iterations`] says.
    #[default]
    FixedPoint,
    /// Newton's method on `∂V_0/∂x_b = 0`: `x ← x − H_0⁻¹ K_b(x − T(x))` with the analytic
    /// Hessian `H_0 = K_b + H_g − H_c`, `steps` steps from the same start as the fixed
    /// point (0, or the last estimate with warm start), each with a backtracking line
    /// search on the residual. Quadratically convergent: two steps reach machine
    /// precision on the paper's model. On failure (indefinite Hessian, non-finite values,
    /// no descent) it falls back to the fixed point with [`Iterations`] and reports
    /// [`EstimatorDiagnostics::newton_fallback`]. See [`crate::controller::newton`].
    Newton {
        /// Newton steps (at most [`MAX_NEWTON_STEPS`]); 0 is the reference controller.
        steps: usize,
    },
}

/// The largest Newton step count accepted.
pub const MAX_NEWTON_STEPS: usize = 100;

impl Estimator {
    /// `fixed_point` or `newton`.
    pub fn name(&self) -> &'static str {
        match self {
            Estimator::FixedPoint => "fixed_point",
            Estimator::Newton { .. } => "newton",
        }
    }
    pub(crate) fn validate(&self) -> Result<(), ControllerConfigError> {
        match *self {
            Estimator::Newton { steps } if steps > MAX_NEWTON_STEPS => {
                Err(ControllerConfigError::InvalidSetting {
                    setting: "newton_steps",
                    value: steps as f64,
                    reason: "at most 100 Newton steps",
                })
            }
            _ => Ok(()),
        }
    }
}

/// Why a Newton estimate gave up and fell back to the fixed-point iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum NewtonFallback {
    /// `H_0 = K_b + H_g − H_c` is not positive definite at an iterate: `V_0` has no
    /// minimum there (Assumption 1 or 2 fails, or the start is far from the estimate).
    IndefiniteHessian,
    /// A Hessian, step or residual was not finite.
    NonFinite,
    /// The line search did not reduce the residual within its halvings.
    NoDescent,
}

impl NewtonFallback {
    /// A short snake-case name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            NewtonFallback::IndefiniteHessian => "indefinite_hessian",
            NewtonFallback::NonFinite => "non_finite",
            NewtonFallback::NoDescent => "no_descent",
        }
    }
}

/// Outcome of the base estimate in one cycle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
// Not #[non_exhaustive]: the C ABI mirrors it one to one (FlexbaseEstimateStatus), and a
// new status must fail to compile there rather than map to an old one.
pub enum EstimateStatus {
    /// Converged within the tolerance.
    Converged,
    /// Contracting, but the iteration count ended before the tolerance was met (normal for
    /// the paper's fixed N = 3).
    IterationLimit,
    /// The iteration does not contract (Assumption 2 violated: base too soft for the
    /// gains); the law fell back to x̄ = 0.
    NotContracting,
    /// A non-finite value appeared; the law fell back to x̄ = 0 (or zero torque).
    NonFinite,
    /// No estimate (reference or ideal variant).
    #[default]
    NotEstimated,
}

impl EstimateStatus {
    /// A short snake-case name for reports.
    pub fn name(&self) -> &'static str {
        match self {
            EstimateStatus::Converged => "converged",
            EstimateStatus::IterationLimit => "iteration_limit",
            EstimateStatus::NotContracting => "not_contracting",
            EstimateStatus::NonFinite => "non_finite",
            EstimateStatus::NotEstimated => "not_estimated",
        }
    }

    /// Whether an estimate was computed: [`EstimateStatus::Converged`] or
    /// [`EstimateStatus::IterationLimit`].
    pub fn estimated(&self) -> bool {
        matches!(self, EstimateStatus::Converged | EstimateStatus::IterationLimit)
    }

    /// The status of a computed estimate, by whether it converged.
    pub(super) fn of_estimate(converged: bool) -> Self {
        if converged {
            EstimateStatus::Converged
        } else {
            EstimateStatus::IterationLimit
        }
    }
}

/// Per-cycle diagnostics of the estimate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EstimatorDiagnostics {
    /// Iterations used (N), or Newton steps taken (each one Hessian; line-search retries
    /// not counted).
    pub iterations: usize,
    /// `‖x⁽ᴺ⁾ − x⁽ᴺ⁻¹⁾‖_K` (√J), the last step taken (fixed point: before the last; Newton:
    /// the last Newton step); 0 for N = 0.
    pub last_step: f64,
    /// `‖T(x̄) − x̄‖_K` (√J): the fixed-point residual at the estimate, equal to
    /// `‖K_b⁻¹ ∂V_0/∂x_b‖_K`.
    pub residual: f64,
    /// Ratio of the last two steps, an estimate of the contraction factor ρ (needs N ≥ 1;
    /// fixed point only).
    pub contraction_estimate: Option<f64>,
    /// A-posteriori bound on `‖x̄ − x_exact‖_K` (√J), when ρ is known and below 1. For
    /// Newton: the length of the next Newton step with the last Hessian,
    /// `‖H_0⁻¹K_b(x̄ − T(x̄))‖_K`, the first-order estimate of the error.
    pub error_bound: Option<f64>,
    /// Whether the bound is within the tolerance.
    pub converged: bool,
    /// Outcome.
    pub status: EstimateStatus,
    /// Smallest Cholesky pivot of `J_m J_mᵀ` over its largest diagonal entry (a
    /// singularity proxy; 0 when singular).
    pub jacobian_margin: f64,
    /// Whether the task Jacobian is (numerically) singular.
    pub singular_jacobian: bool,
    /// [`Estimator::Newton`] only: why Newton gave up, when it did; the other fields then
    /// describe the fixed-point iteration that replaced it.
    pub newton_fallback: Option<NewtonFallback>,
}

/// What an estimate is run for: it decides where the estimate starts and whether its
/// last pass is the law's evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum EstimateFor {
    /// The cycle's estimate, from the warm start (or 0): x̄ with `T(x̄)`, the last pass the
    /// law's evaluation where it is known in advance (fixed N, Newton's last step), and a
    /// status.
    Law,
    /// The estimate at a shifted sample, for the estimate's rate: only x̄ = x⁽ᴺ⁾ is
    /// meaningful, the pass at it is skipped, and in fixed-N mode the status stays
    /// `NotEstimated` unless the estimate failed. Starts as [`EstimateFor::Law`] (the
    /// N-step map from the same start is what is differentiated).
    Rate,
    /// [`EstimateFor::Rate`] from the last output's x̄: for a tolerance-mode estimate, whose
    /// value does not depend on the start.
    RateFromLastEstimate,
}

impl Controller {
    /// The map `T(x, θ) = K_b⁻¹(−g_b(x, θ) + (∂V_c/∂x_b)ᵀ(x, θ))` of (8) at base deflection
    /// `x` (m, rad), arm angles `theta` and `target`, written to `out`. Its fixed point is
    /// the quasi-static estimate. Allocation-free.
    ///
    /// # Panics
    /// If a length is wrong (a caller bug).
    #[track_caller]
    pub fn fixed_point_map(
        &mut self,
        x: &nalgebra::DVector<f64>,
        theta: &nalgebra::DVector<f64>,
        target: &[f64],
        out: &mut nalgebra::DVector<f64>,
    ) {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        assert!(x.len() == m && theta.len() == n && out.len() == m, "wrong lengths");
        self.q.rows_mut(m, n).copy_from(theta);
        self.x.copy_from(x);
        self.base_map(target, Evaluation::Estimate, Cycle::Alone);
        out.copy_from(&self.x_new);
    }

    fn k_norm_of_x_new(&self) -> f64 {
        let k = self.model.base_stiffness();
        let m = self.x_new.len();
        let mut s = 0.0;
        for i in 0..m {
            for j in 0..m {
                s += self.x_new[i] * k[(i, j)] * self.x_new[j];
            }
        }
        s.max(0.0).sqrt()
    }

    /// Runs the configured estimator ([`Estimator`]); see [`Controller::fixed_point_estimate`]
    /// for the protocol.
    pub(super) fn estimate(
        &mut self,
        target: &[f64],
        purpose: EstimateFor,
    ) -> super::EstimatorDiagnostics {
        match self.settings.estimator {
            Estimator::FixedPoint => self.fixed_point_estimate(target, purpose),
            Estimator::Newton { steps } => self.newton_estimate(target, steps, purpose),
        }
    }

    /// The start of an estimate: the last output's x̄ ([`EstimateFor::RateFromLastEstimate`]),
    /// else the warm-start value or 0.
    pub(super) fn start_estimate(&mut self, purpose: EstimateFor) {
        if purpose == EstimateFor::RateFromLastEstimate {
            self.x.copy_from(&self.output.base_estimate);
        } else if self.settings.warm_start {
            self.x.copy_from(&self.warm);
        } else {
            self.x.fill(0.0);
        }
    }

    /// Runs the iteration; on success `self.x` = x̄ with `T(x̄)` in `self.x_new`, the
    /// status is [`EstimateStatus::Converged`] or [`EstimateStatus::IterationLimit`], and
    /// `self.law_evaluated` says whether the last pass was the law's (fixed N, for
    /// [`EstimateFor::Law`]). On failure `self.x` is 0 and the status says why. For a rate
    /// ([`EstimateFor::Rate`], [`EstimateFor::RateFromLastEstimate`]) see [`EstimateFor`].
    pub(super) fn fixed_point_estimate(
        &mut self,
        target: &[f64],
        purpose: EstimateFor,
    ) -> super::EstimatorDiagnostics {
        let mut d = EstimatorDiagnostics::default();
        self.start_estimate(purpose);
        let (fixed, cap, tol) = match self.settings.iterations {
            Iterations::Fixed(n) => (true, n, self.settings.convergence_tolerance),
            Iterations::Tolerance { tolerance, max_iterations } => {
                (false, max_iterations, tolerance)
            }
        };
        let mut prev_step = f64::NAN;
        let mut k = 0;
        loop {
            // In fixed-N mode the last pass is known in advance: the law's full evaluation,
            // or skipped when only x⁽ᴺ⁾ is needed; other passes compute only what T needs.
            let last = fixed && k == cap;
            if last && purpose != EstimateFor::Law {
                d.iterations = k;
                return d;
            }
            let evaluation = if last { Evaluation::Law } else { Evaluation::Estimate };
            self.base_map(target, evaluation, if k == 0 { Cycle::First } else { Cycle::Later });
            let step = self.k_distance(&self.x_new, &self.x);
            if !step.is_finite() || self.x_new.iter().any(|v| !v.is_finite()) {
                self.x.fill(0.0);
                d.status = EstimateStatus::NonFinite;
                d.iterations = k;
                return d;
            }
            // Steps near the rounding level of x (1e-12 relative) carry no information about ρ: the iteration
            // has converged to machine precision and further steps change nothing.
            let x_new_norm = self.k_norm_of_x_new();
            let floor = 1e-12 * x_new_norm.max(f64::MIN_POSITIVE);
            let at_rounding = step <= floor;
            let ratio = if k >= 1 && prev_step > floor && !at_rounding {
                Some(step / prev_step)
            } else {
                None
            };
            // Only steps well above rounding can show divergence; a diverging iteration
            // has growing steps, so it is caught there.
            let informative = step > 1e-8 * x_new_norm;
            if let Some(rho) = ratio.filter(|_| informative) {
                if rho >= self.settings.divergence_ratio {
                    self.x.fill(0.0);
                    d.status = EstimateStatus::NotContracting;
                    d.iterations = k;
                    d.contraction_estimate = Some(rho);
                    d.residual = step;
                    return d;
                }
            }
            d.iterations = k;
            d.residual = step;
            d.last_step = if k >= 1 { prev_step } else { 0.0 };
            d.contraction_estimate = ratio;
            d.error_bound = ratio.filter(|r| *r < 1.0).map(|r| step / (1.0 - r));
            // An exact fixed point (zero step) is converged whatever ρ is.
            d.converged = at_rounding || d.error_bound.is_some_and(|b| b <= tol);
            if at_rounding {
                d.error_bound = Some(step);
            }
            // A fixed N means exactly N passes (its cost and its x̄ are then what was asked
            // for, even past the rounding level); stopping early is tolerance mode's.
            let done = if fixed { k == cap } else { d.converged || k == cap };
            if done {
                d.status = EstimateStatus::of_estimate(d.converged);
                return d;
            }
            self.x.copy_from(&self.x_new);
            prev_step = step;
            k += 1;
        }
    }
}
