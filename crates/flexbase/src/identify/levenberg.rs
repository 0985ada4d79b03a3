//! The damped step of the Levenberg–Marquardt fits (tool poses, ring-downs): scaled
//! normal equations `(AₛᵀAₛ + λ diag(AₛᵀAₛ)) δz = −Aₛᵀr`, `Aₛ = J S`, `δu = S δz`, with
//! λ raised tenfold until a trial point does not raise the cost and lowered to 0.3 λ
//! (floor 10⁻¹²) once one is accepted. Each fit keeps its own convergence test.

use nalgebra::{DMatrix, DVector};

/// An accepted trial point.
pub(crate) struct Accepted<T> {
    /// The new unknowns `u + δu`.
    pub u: DVector<f64>,
    /// The scaled step `δz` (unitless).
    pub dz: DVector<f64>,
    /// The cost `‖r‖²` at `u`.
    pub cost: f64,
    /// The damping λ the step was taken with (before it is lowered).
    pub lambda: f64,
    /// What the trial evaluation returned besides the cost (the residual, say).
    pub extra: T,
}

/// Tries at most 30 damped steps from `u` (cost `cost`, Jacobian `jac`, residual `res`,
/// column scales `scale`); `trial` evaluates a point to its cost and extra data, or
/// `None` where it cannot be evaluated (counted as a rise). Returns the first point whose
/// cost is finite and at most `cost`, having updated `lambda`; `None` when no step,
/// however short, lowers the cost (a minimum to rounding).
pub(crate) fn damped_step<T>(
    u: &DVector<f64>,
    cost: f64,
    lambda: &mut f64,
    jac: &DMatrix<f64>,
    res: &DVector<f64>,
    scale: &DVector<f64>,
    mut trial: impl FnMut(&DVector<f64>) -> Option<(f64, T)>,
) -> Option<Accepted<T>> {
    let a_s = jac * DMatrix::from_diagonal(scale);
    let g = a_s.transpose() * res;
    let n = a_s.transpose() * &a_s;
    for _ in 0..30 {
        let mut damped = n.clone();
        for d in 0..u.len() {
            damped[(d, d)] += *lambda * n[(d, d)].max(1e-300);
        }
        let Some(chol) = damped.cholesky() else {
            *lambda *= 10.0;
            continue;
        };
        let dz = chol.solve(&(-&g));
        let point = u + dz.component_mul(scale);
        match trial(&point) {
            Some((new_cost, extra)) if new_cost.is_finite() && new_cost <= cost => {
                let used = *lambda;
                *lambda = (*lambda * 0.3).max(1e-12);
                return Some(Accepted { u: point, dz, cost: new_cost, lambda: used, extra });
            }
            _ => *lambda *= 10.0,
        }
    }
    None
}
