//! Newton's method for the quasi-static base estimate
//! ([`Estimator::Newton`](super::Estimator::Newton)): the
//! minimum of `V_0` over `x_b` as the root of its gradient.
//!
//! ```text
//! r(x)   = K_b x + g_b(x, θ) − (∂V_c/∂x_b)ᵀ(x, θ) = K_b (x − T(x, θ)) = (∂V_0/∂x_b)ᵀ
//! H_0(x) = ∂r/∂x = K_b + H_g − H_c                                        (NOTES §2, §6.4)
//! x ← x − t H_0⁻¹ r(x),   t = 1, ½, ¼, … (at most 4 halvings)
//! ```
//!
//! `H_g` and `H_c` are exact and analytic ([`crate::gravity::gravity_hessian`],
//! [`TaskPotential::potential_hessian`]): they reuse the light estimate pass's subtree
//! moments and base Jacobian columns, so a Newton step costs one light pass plus an m×m
//! assembly and Cholesky factorisation in preallocated buffers; the last step's pass is
//! the law's full evaluation, as in the fixed-point path. The fixed point is Newton with
//! `H_0` replaced by `K_b`; it gains ~0.9 digits per pass on the paper model (ρ ≈ 0.14),
//! Newton doubles the digits per step.
//!
//! Safety, per step: `H_0` must factor (positive definite: `x̄` is a minimum of `V_0`),
//! the step and the residual must be finite, and the residual `‖x − T(x)‖_K` must drop by
//! the Armijo fraction `1 − 10⁻⁴·t` (at the rounding level, 10⁻¹² of `‖T(x)‖_K`, the
//! residual is noise and the step is accepted). Otherwise the estimate falls back to the
//! fixed-point iteration from the same start (which itself falls back to `x̄ = 0` when it
//! does not contract) and reports [`NewtonFallback`]. The cost is bounded by
//! `steps · (1 + 4)` passes plus the fallback's.
//!
//! With `steps` fixed and no fallback, `x̄` is a smooth function of θ and f₀ (warm start
//! off), so the finite-N energy term of [`crate::controller::energy`] applies unchanged:
//! it differentiates exactly this map.

use nalgebra::{DMatrix, DVector};

use super::base_estimate::{EstimatorDiagnostics, NewtonFallback};
use super::{Controller, EstimateStatus, Iterations, TaskPotential};
use crate::dynamics::forward::{cholesky_in_place, cholesky_solve_in_place};
use crate::gravity::gravity_hessian;

/// Line-search halvings per Newton step before the estimate falls back (t ≥ 1/16).
pub const MAX_HALVINGS: usize = 4;

/// Armijo constant: a step of length t must reduce the residual by the fraction `c·t`.
const ARMIJO: f64 = 1e-4;

/// Residuals below this fraction of `‖T(x)‖_K` are at the rounding level (as in the
/// fixed-point path).
const ROUNDING: f64 = 1e-12;

impl Controller {
    /// The residual `r(x) = K_b x + g_b(x, θ) − (∂V_c/∂x_b)ᵀ(x, θ) = (∂V_0/∂x_b)ᵀ`
    /// (N·m, N; one entry per base DoF) at base deflection `x` (m, rad), arm angles
    /// `theta` and `target`, written to `out`. Zero exactly at the quasi-static estimate.
    /// Allocation-free.
    ///
    /// # Panics
    /// If a length is wrong (a caller bug).
    #[track_caller]
    pub fn base_residual(
        &mut self,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        target: &[f64],
        out: &mut DVector<f64>,
    ) {
        self.evaluate_at_base(x, theta, target, out.len());
        self.residual_from_evaluation();
        out.copy_from(&self.base_residual);
    }

    /// The Hessian `H_0(x) = ∂²V_0/∂x_b² = K_b + H_g − H_c` (N·m/rad², N/m, N/rad; m×m,
    /// symmetric) at base deflection `x` (m, rad), arm angles `theta` and `target`,
    /// analytic, written to `out`: the Jacobian of [`Controller::base_residual`] that the
    /// Newton estimate uses. Allocation-free.
    ///
    /// # Panics
    /// If a size is wrong (a caller bug).
    #[track_caller]
    pub fn base_hessian(
        &mut self,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        target: &[f64],
        out: &mut DMatrix<f64>,
    ) {
        let m = self.model.base_dof();
        assert!(out.nrows() == m && out.ncols() == m, "out must be {m}×{m}");
        self.evaluate_at_base(x, theta, target, m);
        self.assemble_base_hessian(target);
        out.copy_from(&self.hessian);
    }

    #[track_caller]
    fn evaluate_at_base(
        &mut self,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        target: &[f64],
        len: usize,
    ) {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        assert!(
            x.len() == m && theta.len() == n && len == m && target.len() == self.task.target_len(),
            "wrong lengths"
        );
        self.q.rows_mut(m, n).copy_from(theta);
        self.x.copy_from(x);
        self.evaluate_at_x(target, false);
    }

    /// `r = K_b x + g_b − (∂V_c/∂x_b)ᵀ` at `self.x` from the last evaluation there, into
    /// `self.base_residual`. Direct, not `K_b(x − T(x))`: no round trip through K_b⁻¹.
    fn residual_from_evaluation(&mut self) {
        let k = self.model.base_stiffness();
        let m = self.x.len();
        for i in 0..m {
            let mut s = self.data.gravity_torques[i] - self.eval.gradient[i];
            for j in 0..m {
                s += k[(i, j)] * self.x[j];
            }
            self.base_residual[i] = s;
        }
    }

    /// `H_0 = K_b + H_g − H_c` at the last evaluation, into `self.hessian` (unfactored).
    fn assemble_base_hessian(&mut self, target: &[f64]) {
        let m = self.model.base_dof();
        gravity_hessian(&self.model, &self.data, m, &mut self.hessian);
        self.task.potential_hessian(&self.data, target, &self.eval, m, &mut self.task_hessian);
        let k = self.model.base_stiffness();
        for j in 0..m {
            for i in 0..m {
                self.hessian[(i, j)] += k[(i, j)] - self.task_hessian[(i, j)];
            }
        }
    }

    /// Assembles and factors `H_0` in place at the last evaluation.
    fn factor_base_hessian(&mut self, target: &[f64]) -> Result<(), NewtonFallback> {
        self.assemble_base_hessian(target);
        if self.hessian.iter().any(|v| !v.is_finite()) {
            return Err(NewtonFallback::NonFinite);
        }
        cholesky_in_place(&mut self.hessian).map_err(|_| NewtonFallback::IndefiniteHessian)
    }

    /// `‖v‖_K = sqrt(vᵀK_b v)` (√J).
    fn k_norm(&self, v: &DVector<f64>) -> f64 {
        let k = self.model.base_stiffness();
        let m = v.len();
        let mut s = 0.0;
        for i in 0..m {
            for j in 0..m {
                s += v[i] * k[(i, j)] * v[j];
            }
        }
        s.max(0.0).sqrt()
    }

    /// The residual norm `‖x − T(x)‖_K` of the last evaluation and its rounding floor, or
    /// `None` when it is not finite.
    fn residual_norm_and_floor(&self) -> Option<(f64, f64)> {
        let res = self.k_distance(&self.x_new, &self.x);
        if !res.is_finite() || self.x_new.iter().any(|v| !v.is_finite()) {
            return None;
        }
        Some((res, ROUNDING * self.k_norm_of_x_new().max(f64::MIN_POSITIVE)))
    }

    /// [`super::Estimator::Newton`] with `steps` steps, with the protocol of
    /// [`Controller::fixed_point_estimate`]: on success the last pass evaluated at
    /// `self.x` = x̄ (fully when `final_pass`) with `T(x̄)` in `self.x_new` and the status is
    /// `Evaluated`; on failure the fixed-point iteration's result, with
    /// `newton_fallback` set.
    pub(super) fn newton_estimate(
        &mut self,
        target: &[f64],
        steps: usize,
        final_pass: bool,
        from_last_estimate: bool,
    ) -> EstimatorDiagnostics {
        let mut d = EstimatorDiagnostics::default();
        self.start_estimate(from_last_estimate);
        let tolerance = match self.settings.iterations {
            Iterations::Fixed(_) => self.settings.convergence_tolerance,
            Iterations::Tolerance { tolerance, .. } => tolerance,
        };
        if steps == 0 {
            // x̄ is the start: the reference controller from 0, as N = 0.
            if !final_pass {
                return d;
            }
            self.evaluate_at_x(target, true);
            let Some((res, floor)) = self.residual_norm_and_floor() else {
                return self.newton_fallback(
                    target,
                    final_pass,
                    from_last_estimate,
                    NewtonFallback::NonFinite,
                );
            };
            d.residual = res;
            d.converged = res <= floor;
            d.status = EstimateStatus::Evaluated;
            return d;
        }
        // x⁽⁰⁾: residual and factored Hessian.
        self.evaluate_at_x(target, false);
        let Some((mut res, mut floor)) = self.residual_norm_and_floor() else {
            return self.newton_fallback(
                target,
                final_pass,
                from_last_estimate,
                NewtonFallback::NonFinite,
            );
        };
        if let Err(why) = self.factor_base_hessian(target) {
            return self.newton_fallback(target, final_pass, from_last_estimate, why);
        }
        let mut k = 0;
        loop {
            // Here self.x = x⁽ᵏ⁾, its evaluation is current and H_0(x⁽ᵏ⁾) is factored.
            let at_rounding = res <= floor;
            let last = k + 1 == steps || at_rounding;
            self.residual_from_evaluation();
            for i in 0..self.x.len() {
                self.newton_step[i] = -self.base_residual[i];
            }
            cholesky_solve_in_place(&self.hessian, &mut self.newton_step);
            if self.newton_step.iter().any(|v| !v.is_finite()) {
                return self.newton_fallback(
                    target,
                    final_pass,
                    from_last_estimate,
                    NewtonFallback::NonFinite,
                );
            }
            self.newton_start.copy_from(&self.x);
            let mut t = 1.0;
            let mut halvings = 0;
            let (new_res, new_floor) = loop {
                for i in 0..self.x.len() {
                    self.x[i] = self.newton_start[i] + t * self.newton_step[i];
                }
                // The last step's pass is the law's (full) one, as in fixed-N mode.
                self.evaluate_at_x(target, last && final_pass);
                let Some((r, f)) = self.residual_norm_and_floor() else {
                    return self.newton_fallback(
                        target,
                        final_pass,
                        from_last_estimate,
                        NewtonFallback::NonFinite,
                    );
                };
                // At the rounding level the residual is noise: the step (itself ~10⁻¹²
                // relative) is taken without the descent test.
                if r <= f || r <= (1.0 - ARMIJO * t) * res || (at_rounding && r <= 10.0 * floor) {
                    break (r, f);
                }
                halvings += 1;
                if halvings > MAX_HALVINGS {
                    return self.newton_fallback(
                        target,
                        final_pass,
                        from_last_estimate,
                        NewtonFallback::NoDescent,
                    );
                }
                t *= 0.5;
            };
            d.last_step = t * self.k_norm(&self.newton_step);
            (res, floor) = (new_res, new_floor);
            k += 1;
            if last {
                break;
            }
            if let Err(why) = self.factor_base_hessian(target) {
                return self.newton_fallback(target, final_pass, from_last_estimate, why);
            }
        }
        // The next Newton step with the last factor (H_0 at x⁽ᵏ⁻¹⁾): the first-order error.
        self.residual_from_evaluation();
        self.newton_step.copy_from(&self.base_residual);
        cholesky_solve_in_place(&self.hessian, &mut self.newton_step);
        let estimate = self.k_norm(&self.newton_step);
        d.iterations = k;
        d.residual = res;
        d.error_bound = estimate.is_finite().then_some(estimate);
        d.converged = res <= floor || d.error_bound.is_some_and(|b| b <= tolerance);
        d.status = EstimateStatus::Evaluated;
        d
    }

    /// The fixed-point estimate from the same start, reporting why Newton gave up.
    fn newton_fallback(
        &mut self,
        target: &[f64],
        final_pass: bool,
        from_last_estimate: bool,
        why: NewtonFallback,
    ) -> EstimatorDiagnostics {
        let mut d = self.fixed_point_estimate(target, final_pass, from_last_estimate);
        d.newton_fallback = Some(why);
        d
    }
}
