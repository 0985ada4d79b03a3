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
//! the step must be finite, and the residual must be finite and drop by the Armijo
//! fraction `1 − 10⁻⁴·t` (measured as `‖r‖_D`, `D = diag(K_b)⁻¹`, which needs no solve and
//! is the K_b metric's `‖x − T(x)‖_K` for a diagonal K_b; at the rounding level, 10⁻¹²
//! of `‖K_b T(x)‖_D`, the residual is noise and the step is accepted). Otherwise the
//! estimate falls back to the fixed-point iteration from the same start (which itself
//! falls back to `x̄ = 0` when it does not contract) and reports [`NewtonFallback`]. The
//! cost is bounded by `1 + 5·steps` passes plus the fallback's.
//!
//! With `steps` fixed and no fallback, `x̄` is a smooth function of θ and f₀ (warm start
//! off), so the finite-N energy term of [`crate::controller::energy`] applies unchanged:
//! it differentiates exactly this map.

use nalgebra::{DMatrix, DVector};

use super::base_estimate::{EstimateFor, EstimatorDiagnostics, NewtonFallback};
use super::pass::{Cycle, Evaluation};
use super::{Controller, EstimateStatus, Iterations, TaskPotential};
use crate::dynamics::forward::{cholesky_in_place, cholesky_solve_in_place, DynamicsError};
use crate::gravity::gravity_hessian;

/// Line-search halvings per Newton step before the estimate falls back (t ≥ 1/16).
pub const MAX_HALVINGS: usize = 4;

/// Armijo constant: a step of length t must reduce the residual by the fraction `c·t`.
const ARMIJO: f64 = 1e-4;

/// Residuals below this fraction of `‖T(x)‖_K` are at the rounding level (as in the
/// fixed-point path).
const ROUNDING: f64 = 1e-12;

/// Newton's own buffers (all m or m×m, sized at construction).
#[derive(Clone, Debug)]
pub(super) struct NewtonWork {
    /// `H_0` (m×m), then its Cholesky factor.
    pub(super) hessian: DMatrix<f64>,
    /// `H_c` (m×m) during assembly.
    task_hessian: DMatrix<f64>,
    /// The residual `K_b x + g_b − (∂V_c/∂x_b)ᵀ` (N·m, N).
    residual: DVector<f64>,
    /// The step `−H_0⁻¹ r` (m, rad).
    step: DVector<f64>,
    /// The iterate the line search starts from (m, rad).
    start: DVector<f64>,
    /// `1 / K_b[i, i]`: the line-search metric `diag(K_b)⁻¹`.
    stiffness_inverse_diagonal: DVector<f64>,
}

impl NewtonWork {
    /// The buffers for base stiffness `k_b` (m×m; set-up, allocates).
    pub(super) fn new(k_b: &DMatrix<f64>) -> Self {
        let m = k_b.nrows();
        Self {
            hessian: DMatrix::zeros(m, m),
            task_hessian: DMatrix::zeros(m, m),
            residual: DVector::zeros(m),
            step: DVector::zeros(m),
            start: DVector::zeros(m),
            stiffness_inverse_diagonal: k_b.diagonal().map(|k| 1.0 / k),
        }
    }
}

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
        self.residual_from_base_forces();
        out.copy_from(&self.newton.residual);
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
        out.copy_from(&self.newton.hessian);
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
        self.base_forces(target, Evaluation::Estimate, Cycle::Alone);
    }

    /// With `self.x_new` = `K_b T(x)` = `(∂V_c/∂x_b)ᵀ − g_b` (after
    /// [`Controller::base_forces`]): the residual `r = K_b x − K_b T(x)` into
    /// `self.newton.residual`, and the line-search measures `(‖r‖_D, 10⁻¹² ‖K_b T(x)‖_D)`
    /// with `D = diag(K_b)⁻¹` (√J; the K_b metric's norm `‖x − T(x)‖_K` for a diagonal
    /// K_b, without a solve), or `None` when they are not finite.
    fn residual_from_base_forces(&mut self) -> Option<(f64, f64)> {
        let m = self.x.len();
        // Zipped slices: no bounds checks (checked (i, j) indexing doubles these loops).
        let k = &self.model.base_stiffness().as_slice()[..m * m];
        let forces = &self.x_new.as_slice()[..m];
        let r = &mut self.newton.residual.as_mut_slice()[..m];
        for (r, f) in r.iter_mut().zip(forces) {
            *r = -f;
        }
        for (col, xj) in k.chunks_exact(m).zip(self.x.as_slice()) {
            for (r, kij) in r.iter_mut().zip(col) {
                *r += kij * xj;
            }
        }
        let (mut res2, mut scale2) = (0.0, 0.0);
        for ((r, f), w) in
            r.iter().zip(forces).zip(self.newton.stiffness_inverse_diagonal.as_slice())
        {
            res2 += r * r * w;
            scale2 += f * f * w;
        }
        let ok = res2.is_finite() && scale2.is_finite();
        ok.then(|| (res2.sqrt(), ROUNDING * scale2.sqrt().max(f64::MIN_POSITIVE)))
    }

    /// `H_0 = K_b + H_g − H_c` at the last evaluation, into `self.newton.hessian`
    /// (unfactored): by the in-plane formulas after an in-plane pass, else from the 3-D
    /// placements.
    fn assemble_base_hessian(&mut self, target: &[f64]) {
        if self.pass.in_plane() {
            self.planar_base_hessian();
            return;
        }
        let m = self.model.base_dof();
        let w = &mut self.newton;
        gravity_hessian(&self.model, &self.data, m, &mut w.hessian);
        self.task.potential_hessian(&self.data, target, &self.eval, m, &mut w.task_hessian);
        let k = &self.model.base_stiffness().as_slice()[..m * m];
        let hc = &w.task_hessian.as_slice()[..m * m];
        for (h, (k, hc)) in w.hessian.as_mut_slice()[..m * m].iter_mut().zip(k.iter().zip(hc)) {
            *h += k - hc;
        }
    }

    /// Assembles and factors `H_0` in place at the last evaluation.
    fn factor_base_hessian(&mut self, target: &[f64]) -> Result<(), NewtonFallback> {
        self.assemble_base_hessian(target);
        // Every lower-triangle entry feeds a pivot, so a non-finite entry shows as a
        // non-finite pivot (H_0 is symmetric by construction).
        cholesky_in_place(&mut self.newton.hessian).map_err(|e| match e {
            DynamicsError::SingularMassMatrix { value, .. } if !value.is_finite() => {
                NewtonFallback::NonFinite
            }
            _ => NewtonFallback::IndefiniteHessian,
        })
    }

    /// `‖v‖_K = sqrt(vᵀK_b v)` (√J).
    fn k_norm(&self, v: &DVector<f64>) -> f64 {
        let m = v.len();
        let k = &self.model.base_stiffness().as_slice()[..m * m];
        let mut s = 0.0;
        for (col, vj) in k.chunks_exact(m).zip(v.as_slice()) {
            let mut kv = 0.0;
            for (kij, vi) in col.iter().zip(v.as_slice()) {
                kv += kij * vi;
            }
            s += kv * vj;
        }
        s.max(0.0).sqrt()
    }

    /// [`super::Estimator::Newton`] with `steps` steps, with the protocol of
    /// [`Controller::fixed_point_estimate`]: on success the last pass evaluated at
    /// `self.x` = x̄ (the law's evaluation for [`EstimateFor::Law`]) with `T(x̄)` in `self.x_new`
    /// and the status is [`EstimateStatus::Converged`] or [`EstimateStatus::IterationLimit`]
    /// (for a rate only x̄ is meaningful, and the status stays `NotEstimated`
    /// unless the estimate failed); on failure the fixed-point iteration's result, with
    /// `newton_fallback` set.
    pub(super) fn newton_estimate(
        &mut self,
        target: &[f64],
        steps: usize,
        purpose: EstimateFor,
    ) -> EstimatorDiagnostics {
        let mut d = EstimatorDiagnostics::default();
        self.start_estimate(purpose);
        let tolerance = match self.settings.iterations {
            Iterations::Fixed(_) => self.settings.convergence_tolerance,
            Iterations::Tolerance { tolerance, .. } => tolerance,
        };
        if steps == 0 {
            // x̄ is the start: the reference controller from 0, as N = 0.
            if purpose != EstimateFor::Law {
                // Only x̄ is needed (the estimate's rate): as the fixed point's, no status.
                return d;
            }
            self.base_map(target, Evaluation::Law, Cycle::Alone);
            let res = self.k_distance(&self.x_new, &self.x);
            if !res.is_finite() || self.x_new.iter().any(|v| !v.is_finite()) {
                return self.newton_fallback(target, purpose, NewtonFallback::NonFinite);
            }
            d.residual = res;
            d.converged = res <= ROUNDING * self.k_norm(&self.x_new);
            d.status = EstimateStatus::of_estimate(d.converged);
            return d;
        }
        // x⁽⁰⁾: residual and factored Hessian. The passes before the last need only the
        // base forces K_b T(x) (no solve with K_b); the last is the law's full one. After
        // the first, passes take the rigid-arm shortcut when the model allows it.
        self.base_forces(target, Evaluation::Estimate, Cycle::First);
        let Some((mut res, mut floor)) = self.residual_from_base_forces() else {
            return self.newton_fallback(target, purpose, NewtonFallback::NonFinite);
        };
        if let Err(why) = self.factor_base_hessian(target) {
            return self.newton_fallback(target, purpose, why);
        }
        let mut k = 0;
        let mut t;
        loop {
            // Here self.x = x⁽ᵏ⁾, its residual is in newton.residual, H_0(x⁽ᵏ⁾) is factored.
            let at_rounding = res <= floor;
            let last = k + 1 == steps || at_rounding;
            let w = &mut self.newton;
            for i in 0..self.x.len() {
                w.step[i] = -w.residual[i];
            }
            cholesky_solve_in_place(&w.hessian, &mut w.step);
            if w.step.iter().any(|v| !v.is_finite()) {
                return self.newton_fallback(target, purpose, NewtonFallback::NonFinite);
            }
            self.newton.start.copy_from(&self.x);
            t = 1.0;
            let mut halvings = 0;
            // The last step's pass is the law's evaluation, as in fixed-N mode.
            let evaluation = if last && purpose == EstimateFor::Law {
                Evaluation::Law
            } else {
                Evaluation::Estimate
            };
            let (new_res, new_floor) = loop {
                for i in 0..self.x.len() {
                    self.x[i] = self.newton.start[i] + t * self.newton.step[i];
                }
                self.base_forces(target, evaluation, Cycle::Later);
                // A non-finite trial (a step into a singular configuration) is shortened
                // like one that does not descend.
                let trial = self.residual_from_base_forces();
                if let Some((r, f)) = trial {
                    // At the rounding level the residual is noise: the step (itself
                    // ~10⁻¹² relative) is taken without the descent test.
                    let descends = r <= (1.0 - ARMIJO * t) * res;
                    if r <= f || descends || (at_rounding && r <= 10.0 * floor) {
                        break (r, f);
                    }
                }
                halvings += 1;
                if halvings > MAX_HALVINGS {
                    let why = match trial {
                        None => NewtonFallback::NonFinite,
                        Some(_) => NewtonFallback::NoDescent,
                    };
                    return self.newton_fallback(target, purpose, why);
                }
                t *= 0.5;
            };
            (res, floor) = (new_res, new_floor);
            k += 1;
            if last {
                break;
            }
            if let Err(why) = self.factor_base_hessian(target) {
                return self.newton_fallback(target, purpose, why);
            }
        }
        d.iterations = k;
        d.last_step = t * self.k_norm(&self.newton.step);
        if purpose != EstimateFor::Law {
            // Only x̄ is needed (the estimate's rate): as the fixed point's, no status.
            return d;
        }
        // T(x̄) for the law's output, and the fixed point's residual ‖x̄ − T(x̄)‖_K =
        // sqrt((x̄ − T(x̄))ᵀ r) with r = K_b(x̄ − T(x̄)).
        cholesky_solve_in_place(&self.stiffness_factor, &mut self.x_new);
        let mut res2 = 0.0;
        for i in 0..self.x.len() {
            res2 += (self.x[i] - self.x_new[i]) * self.newton.residual[i];
        }
        d.residual = res2.max(0.0).sqrt();
        if self.x_new.iter().any(|v| !v.is_finite()) || !d.residual.is_finite() {
            return self.newton_fallback(target, purpose, NewtonFallback::NonFinite);
        }
        // The next Newton step with the last factor (H_0 at x⁽ᵏ⁻¹⁾): the first-order error.
        let w = &mut self.newton;
        w.step.copy_from(&w.residual);
        cholesky_solve_in_place(&w.hessian, &mut w.step);
        let estimate = self.k_norm(&self.newton.step);
        d.error_bound = estimate.is_finite().then_some(estimate);
        d.converged = res <= floor || d.error_bound.is_some_and(|b| b <= tolerance);
        d.status = EstimateStatus::of_estimate(d.converged);
        d
    }

    /// The fixed-point estimate from the same start, reporting why Newton gave up.
    fn newton_fallback(
        &mut self,
        target: &[f64],
        purpose: EstimateFor,
        why: NewtonFallback,
    ) -> EstimatorDiagnostics {
        let mut d = self.fixed_point_estimate(target, purpose);
        d.newton_fallback = Some(why);
        d
    }
}
