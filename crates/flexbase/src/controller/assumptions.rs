//! Numerical checks of the paper's assumptions and stability condition (NOTES §2).
//!
//! - Assumption 1: `α_g = sup ‖H_g‖_K < 1`, `H_g = ∂²V_g/∂x_b²` (the base carries the arm).
//! - Assumption 2: `α_c = sup ‖H_c‖_K < 1 − α_g`, `H_c = ∂²V_c/∂x_b²`; then `T` is a
//!   contraction with factor ≤ α_g + α_c.
//! - Stability (r = n): `det(de(x̄_b(θ), θ)/dθ) ≠ 0`.
//!
//! The suprema are estimated over a sampled region (arm joint limits, a box of base
//! deflections, a set of targets); Hessians are central differences of the analytic
//! gradients `g_b` and `∂V_c/∂x_b`. `‖A‖_K = ‖L⁻¹ A L⁻ᵀ‖₂` with `K_b = L Lᵀ`.
//! These are offline checks: they allocate.

use nalgebra::{DMatrix, DVector};

use super::{Controller, Estimator, Iterations, TaskPotential, Variant};
use crate::gravity::gravity_torques;
use crate::jacobian::frame_jacobian;
use crate::kinematics::forward_kinematics;

/// Where to sample the suprema.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleRegion {
    /// Number of random configurations (per target).
    pub samples: usize,
    /// Half-width of the box of base deflections per base DoF (m or rad).
    pub base_box: Vec<f64>,
    /// Arm joint ranges `(lower, upper)`; `None` uses each joint's limits, or ±π.
    pub arm_ranges: Option<Vec<(f64, f64)>>,
    /// Targets (task coordinates) for α_c.
    pub targets: Vec<Vec<f64>>,
    /// Seed of the sampler (runs are reproducible).
    pub seed: u64,
}

/// The report of [`check_assumptions`].
#[derive(Clone, Debug, PartialEq)]
pub struct AssumptionReport {
    /// α_g, the sampled sup of ‖H_g‖_K.
    pub alpha_g: f64,
    /// α_c, the sampled sup of ‖H_c‖_K over the targets.
    pub alpha_c: f64,
    /// The contraction bound α_g + α_c.
    pub contraction_bound: f64,
    /// Assumption 1 holds on the samples (α_g < 1).
    pub assumption1: bool,
    /// Assumption 2 holds on the samples (α_c < 1 − α_g).
    pub assumption2: bool,
    /// Configuration (all DoF) where α_g was attained.
    pub alpha_g_at: DVector<f64>,
    /// Configuration where α_c was attained.
    pub alpha_c_at: DVector<f64>,
    /// Number of configurations evaluated.
    pub samples: usize,
}

/// The local report at one posture and target.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalReport {
    /// Arm angles θ (rad, m).
    pub theta: DVector<f64>,
    /// The converged estimate x̄_b(θ).
    pub base_estimate: DVector<f64>,
    /// `‖∂T/∂x‖_K = ‖L⁻¹(H_c − H_g)L⁻ᵀ‖₂` at the estimate: the local contraction factor.
    pub contraction_factor: f64,
    /// ‖H_g‖_K there.
    pub gravity_hessian_norm: f64,
    /// ‖H_c‖_K there.
    pub task_hessian_norm: f64,
    /// Smallest eigenvalue of `L⁻¹H_0L⁻ᵀ`, `H_0 = K_b + H_g − H_c` (> 0: x̄ minimises V_0).
    pub h0_min_eigenvalue: f64,
    /// `det(de(x̄_b(θ), θ)/dθ)` for r = n, else `None`.
    pub stability_determinant: Option<f64>,
    /// Smallest singular value of `de(x̄_b(θ), θ)/dθ` (the stability margin), r = n only.
    pub stability_margin: Option<f64>,
    /// ‖x̄_b‖_K (√J).
    pub estimate_norm: f64,
}

impl LocalReport {
    /// A-priori iterations from 0 for `‖x⁽ᴺ⁾ − x̄‖_K ≤ accuracy` with factor `rho`
    /// (`ρᴺ‖x̄‖_K ≤ accuracy`); `None` when ρ ≥ 1.
    pub fn iterations_for(&self, accuracy: f64, rho: f64) -> Option<usize> {
        if !(0.0..1.0).contains(&rho) || accuracy <= 0.0 {
            return None;
        }
        if self.estimate_norm <= accuracy || rho == 0.0 {
            return Some(if self.estimate_norm <= accuracy { 0 } else { 1 });
        }
        Some(((accuracy / self.estimate_norm).ln() / rho.ln()).ceil().max(0.0) as usize)
    }
}

/// `(g_b, ∂V_c/∂x_b)` at configuration `q` for `target`, from the controller's model.
fn base_terms(
    c: &mut Controller,
    q: &DVector<f64>,
    target: &[f64],
) -> (DVector<f64>, DVector<f64>) {
    let m = c.model.base_dof();
    forward_kinematics(&c.model, &mut c.data, q);
    frame_jacobian(&c.model, &mut c.data, c.task.frame());
    gravity_torques(&c.model, &mut c.data);
    c.task.evaluate(&c.data, target, &mut c.eval);
    (c.data.gravity_torques.rows(0, m).into_owned(), c.eval.gradient.rows(0, m).into_owned())
}

/// `(H_g, H_c)` at `q` by central differences of the analytic gradients (step 1e-6).
fn hessians(c: &mut Controller, q: &DVector<f64>, target: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
    let m = c.model.base_dof();
    let h = 1e-6;
    let mut hg = DMatrix::zeros(m, m);
    let mut hc = DMatrix::zeros(m, m);
    for j in 0..m {
        let mut qp = q.clone();
        qp[j] += h;
        let (gp, cp) = base_terms(c, &qp, target);
        qp[j] -= 2.0 * h;
        let (gm, cm) = base_terms(c, &qp, target);
        hg.set_column(j, &((gp - gm) / (2.0 * h)));
        hc.set_column(j, &((cp - cm) / (2.0 * h)));
    }
    // Symmetrise the difference quotients (exact Hessians are symmetric).
    ((&hg + hg.transpose()) * 0.5, (&hc + hc.transpose()) * 0.5)
}

/// `L⁻¹ A L⁻ᵀ` for the controller's K_b factor L.
fn in_metric(c: &Controller, a: &DMatrix<f64>) -> DMatrix<f64> {
    let l = &c.stiffness_factor;
    let x = l.solve_lower_triangular(a).expect("K_b factor is nonsingular");
    let y = l.solve_lower_triangular(&x.transpose()).expect("K_b factor is nonsingular");
    (&y + y.transpose()) * 0.5
}

fn spectral_norm_symmetric(a: &DMatrix<f64>) -> f64 {
    if a.nrows() == 0 {
        return 0.0;
    }
    a.clone().symmetric_eigen().eigenvalues.iter().fold(0.0_f64, |s, v| s.max(v.abs()))
}

struct SplitMix(u64);
impl SplitMix {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        lo + (hi - lo) * ((z >> 11) as f64 / (1u64 << 53) as f64)
    }
}

/// Estimates α_g and α_c over `region` with the controller's model, task and gains.
pub fn check_assumptions(controller: &Controller, region: &SampleRegion) -> AssumptionReport {
    let mut c = controller.clone();
    let (m, n, nv) = (c.model.base_dof(), c.model.arm_dof(), c.model.dof());
    let ranges: Vec<(f64, f64)> = match &region.arm_ranges {
        Some(r) => r.clone(),
        None => c.model.joints()[m..]
            .iter()
            .map(|j| {
                let pi = std::f64::consts::PI;
                (j.limits.lower.unwrap_or(-pi), j.limits.upper.unwrap_or(pi))
            })
            .collect(),
    };
    let mut rng = SplitMix(region.seed);
    let mut report = AssumptionReport {
        alpha_g: 0.0,
        alpha_c: 0.0,
        contraction_bound: 0.0,
        assumption1: true,
        assumption2: true,
        alpha_g_at: DVector::zeros(nv),
        alpha_c_at: DVector::zeros(nv),
        samples: 0,
    };
    let default_target = vec![vec![0.0; c.task.target_len()]];
    let targets = if region.targets.is_empty() { &default_target } else { &region.targets };
    for target in targets {
        for _ in 0..region.samples.max(1) {
            let mut q = DVector::zeros(nv);
            for i in 0..m {
                let w = region.base_box.get(i).copied().unwrap_or(0.0);
                q[i] = rng.uniform(-w, w);
            }
            for i in 0..n {
                q[m + i] = rng.uniform(ranges[i].0, ranges[i].1);
            }
            let (hg, hc) = hessians(&mut c, &q, target);
            let ng = spectral_norm_symmetric(&in_metric(&c, &hg));
            let nc = spectral_norm_symmetric(&in_metric(&c, &hc));
            if ng > report.alpha_g {
                report.alpha_g = ng;
                report.alpha_g_at = q.clone();
            }
            if nc > report.alpha_c {
                report.alpha_c = nc;
                report.alpha_c_at = q.clone();
            }
            report.samples += 1;
        }
    }
    report.contraction_bound = report.alpha_g + report.alpha_c;
    report.assumption1 = report.alpha_g < 1.0;
    report.assumption2 = report.alpha_c < 1.0 - report.alpha_g;
    report
}

/// The local contraction factor, Hessian of V_0 and stability condition at arm angles
/// `theta` and `target`, with a converged estimate (tolerance 1e-13 √J, ≤ 200
/// iterations). `None` if the estimate does not converge there.
pub fn local_report(
    controller: &Controller,
    theta: &DVector<f64>,
    target: &[f64],
) -> Option<LocalReport> {
    let mut c = controller.clone();
    c.settings.variant = Variant::Proposed;
    c.settings.warm_start = false;
    c.settings.estimator = Estimator::FixedPoint;
    c.settings.iterations = Iterations::Tolerance { tolerance: 1e-13, max_iterations: 200 };
    let (m, n, r) = (c.model.base_dof(), c.model.arm_dof(), c.task.dim());
    let zero = DVector::zeros(n);
    let out = c.step(theta, &zero, target, None).ok()?;
    if !out.diagnostics.converged {
        return None;
    }
    let xbar = out.base_estimate.clone();
    let mut q = DVector::zeros(m + n);
    q.rows_mut(0, m).copy_from(&xbar);
    q.rows_mut(m, n).copy_from(theta);
    let (hg, hc) = hessians(&mut c, &q, target);
    let gm = in_metric(&c, &hg);
    let cm = in_metric(&c, &hc);
    let contraction = spectral_norm_symmetric(&(&cm - &gm));
    let h0 = DMatrix::identity(m, m) + &gm - &cm;
    let h0_min = if m > 0 { h0.symmetric_eigen().eigenvalues.min() } else { 1.0 };
    let kb = c.model.base_stiffness().clone();
    let estimate_norm = (xbar.transpose() * &kb * &xbar)[(0, 0)].max(0.0).sqrt();
    let (det, margin) = if r == n {
        let h = 1e-6;
        let mut d = DMatrix::zeros(r, n);
        for j in 0..n {
            let mut tp = theta.clone();
            tp[j] += h;
            let ep = c.step(&tp, &zero, target, None).ok()?.task_error.clone();
            tp[j] -= 2.0 * h;
            let em = c.step(&tp, &zero, target, None).ok()?.task_error.clone();
            d.set_column(j, &((ep - em) / (2.0 * h)));
        }
        let sv = d.clone().singular_values();
        (Some(d.determinant()), Some(sv.min()))
    } else {
        (None, None)
    };
    Some(LocalReport {
        theta: theta.clone(),
        base_estimate: xbar,
        contraction_factor: contraction,
        gravity_hessian_norm: spectral_norm_symmetric(&gm),
        task_hessian_norm: spectral_norm_symmetric(&cm),
        h0_min_eigenvalue: h0_min,
        stability_determinant: det,
        stability_margin: margin,
        estimate_norm,
    })
}

/// Arm angles θ that put the task at `target` with the base taken as rigid (x_b = 0), by
/// Newton's method on `e(0, θ)` from `theta_guess` (r = n only; finite-difference
/// Jacobian). `None` if it does not converge to 1e-12 within 50 steps.
pub fn rigid_base_posture(
    controller: &Controller,
    target: &[f64],
    theta_guess: &DVector<f64>,
) -> Option<DVector<f64>> {
    let mut c = controller.clone();
    c.settings.variant = Variant::Reference;
    let n = c.model.arm_dof();
    if c.task.dim() != n {
        return None;
    }
    let zero = DVector::zeros(n);
    let mut theta = theta_guess.clone();
    for _ in 0..50 {
        let e = c.step(&theta, &zero, target, None).ok()?.task_error.clone();
        if e.amax() < 1e-12 {
            return Some(theta);
        }
        let h = 1e-7;
        let mut j = DMatrix::zeros(n, n);
        for k in 0..n {
            let mut tp = theta.clone();
            tp[k] += h;
            let ep = c.step(&tp, &zero, target, None).ok()?.task_error.clone();
            tp[k] -= 2.0 * h;
            let em = c.step(&tp, &zero, target, None).ok()?.task_error.clone();
            j.set_column(k, &((ep - em) / (2.0 * h)));
        }
        let dx = j.lu().solve(&e)?;
        theta -= dx;
    }
    None
}
