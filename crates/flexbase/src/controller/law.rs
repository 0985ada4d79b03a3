//! The law (10)–(14) at an evaluated point, into a [`ControlOutput`]:
//!
//! ```text
//! τ = g_m(x̄, θ) − (∂V_c/∂θ)ᵀ(x̄, θ) − J_mᵀ D_d J_m θ̇  [+ τ_n]
//! V_0 = ½ x̄ᵀK_b x̄ + V_g(x̄, θ) − V_c(x̄, θ)  [− V_n(θ)]
//! ```
//!
//! with the null-space term `τ_n = −K_n(θ − θ_n) − D_n θ̇` unprojected, or
//! `Nᵀ(−K_n(θ − θ_n)) − Nᵀ D_n N θ̇` projected ([`super::nullspace`]), and for a moving
//! target the feed-forward `τ_ff = J_mᵀ(D_d ẋ_d [+ Λ ẍ_d])` ([`super::TargetFeedforward`]).
//!
//! Its input is a [`LawPoint`]: what the last pass left at `x̄` (task evaluation, gravity
//! torques and `V_g`), the gains and the arm's state. It reads nothing else of the
//! controller; the estimate before it and the limiter after it are separate parts.

use nalgebra::{DMatrix, DVector};

use super::nullspace::{NullSpaceProjection, Projector, DEFAULT_SINGULAR_VALUE_THRESHOLD};
use super::settings::TargetFeedforward;
use super::task::TaskEvaluation;
use super::{ControlOutput, NullSpacePotential, NEAR_HALF_TURN_SCALAR};
use crate::data::Data;
use crate::dynamics::crba::mass_matrix;
use crate::dynamics::forward::{cholesky_slice_in_place, cholesky_solve_slice_in_place};
use crate::model::Model;

/// What the law reads: the evaluation at the base estimate and the arm's state.
pub(super) struct LawPoint<'a> {
    /// x̄ (m, rad; m entries) and `T(x̄)`.
    pub(super) base_estimate: &'a [f64],
    pub(super) base_next: &'a [f64],
    /// `K_b` (m×m; N/m, N·m/rad).
    pub(super) base_stiffness: &'a DMatrix<f64>,
    /// The task evaluation of the law's pass at x̄ (every column).
    pub(super) eval: &'a TaskEvaluation,
    /// `g_m(x̄, θ)`, the arm joints' gravity torques (N·m, N; n entries).
    pub(super) gravity_torques: &'a [f64],
    /// `V_g(x̄, θ)` (J).
    pub(super) gravity_potential: f64,
    /// `D_d` (r×r; task units).
    pub(super) damping: &'a DMatrix<f64>,
    /// θ (rad, m) and θ̇ (rad/s, m/s), n entries each.
    pub(super) theta: &'a [f64],
    pub(super) theta_dot: &'a [f64],
    /// The null-space potential, if any.
    pub(super) nullspace: Option<&'a NullSpacePotential>,
    /// The controller's model (for the dynamically consistent projection's inertia).
    pub(super) model: &'a Model,
    /// The moving target's feed-forward, and the target's task velocity `ẋ_d` and
    /// acceleration `ẍ_d` (r each; read only with a feed-forward).
    pub(super) feedforward: TargetFeedforward,
    pub(super) target_velocity: &'a [f64],
    pub(super) target_acceleration: &'a [f64],
}

/// The law's scratch (n each: the null-space stiffness and damping torques; the projected
/// null space's weighted Jacobian and, for the dynamically consistent one, the inertia).
#[derive(Clone, Debug)]
pub(super) struct Law {
    nullspace_stiffness: Vec<f64>,
    nullspace_damping: Vec<f64>,
    /// `N θ̇` (n).
    projected_rates: Vec<f64>,
    /// `Y = J_m W` (r×n column-major, at most [`MAX_TASK_DIM`] rows).
    weighted: Vec<f64>,
    /// The inertia of the dynamically consistent projection and the task inertia: its own
    /// kinematics and mass matrix at `(x̄, θ)` (so the passes' data stay as they were; the
    /// mass matrix is factored in place), q and a right-hand side (nv).
    inertia: Box<InertiaWork>,
}

#[derive(Clone, Debug)]
struct InertiaWork {
    data: Data,
    q: DVector<f64>,
    rhs: Vec<f64>,
}

/// The largest task dimension (a pose: 6).
pub const MAX_TASK_DIM: usize = 6;

impl Law {
    /// Scratch for `model`'s arm (set-up; allocates).
    pub(super) fn new(model: &Model) -> Self {
        let (nv, n) = (model.dof(), model.arm_dof());
        Self {
            nullspace_stiffness: vec![0.0; n],
            nullspace_damping: vec![0.0; n],
            projected_rates: vec![0.0; n],
            weighted: vec![0.0; MAX_TASK_DIM * n],
            inertia: Box::new(InertiaWork {
                data: Data::new(model),
                q: DVector::zeros(nv),
                rhs: vec![0.0; nv],
            }),
        }
    }

    /// τ and its parts, `V_0`, the task error and the estimate into `out`; returns the
    /// singularity proxy, the smallest Cholesky pivot of `J_m J_mᵀ` over its largest
    /// diagonal entry (0 when singular).
    pub(super) fn evaluate(&mut self, p: &LawPoint<'_>, out: &mut ControlOutput) -> f64 {
        // The task dimension as a constant: the small r-sized loops unroll.
        match p.eval.error.len() {
            1 => self.evaluate_with::<1>(p, out),
            2 => self.evaluate_with::<2>(p, out),
            3 => self.evaluate_with::<3>(p, out),
            4 => self.evaluate_with::<4>(p, out),
            5 => self.evaluate_with::<5>(p, out),
            _ => self.evaluate_with::<6>(p, out),
        }
    }

    /// [`Law::evaluate`] for task dimension `R`.
    fn evaluate_with<const R: usize>(&mut self, p: &LawPoint<'_>, out: &mut ControlOutput) -> f64 {
        let (m, n) = (p.base_estimate.len(), p.theta.len());
        let (o, eval, x) = (out, p.eval, p.base_estimate);
        o.base_estimate.as_mut_slice().copy_from_slice(x);
        o.base_next.as_mut_slice().copy_from_slice(p.base_next);
        o.task_error.copy_from(&eval.error);
        o.target_near_half_turn = eval.orientation_scalar < NEAR_HALF_TURN_SCALAR;
        o.task_potential = eval.potential;
        // V_0 = ½ xᵀK_b x + V_g(x, θ) − V_c(x, θ)
        let k = p.base_stiffness;
        let mut vk = 0.0;
        for i in 0..m {
            for j in 0..m {
                vk += 0.5 * x[i] * k[(i, j)] * x[j];
            }
        }
        o.potential_v0 = vk + p.gravity_potential - eval.potential;
        // Task velocity J_m θ̇, then the task force D_d J_m θ̇, then −J_mᵀ times it; on raw
        // column-major slices (nalgebra's checked indexing costs as much as the products).
        let jac = &eval.jacobian.as_slice()[..R * (m + n)];
        let arm = &jac[R * m..];
        let rates = &p.theta_dot[..n];
        let mut velocity = [0.0; R];
        for (col, td) in arm.chunks_exact(R).zip(rates) {
            for i in 0..R {
                velocity[i] += col[i] * td;
            }
        }
        let dd = &p.damping.as_slice()[..R * R];
        let mut force = [0.0; R];
        for (col, v) in dd.chunks_exact(R).zip(velocity) {
            for i in 0..R {
                force[i] += col[i] * v;
            }
        }
        let gravity = &p.gravity_torques[..n];
        let gradient = &eval.gradient.as_slice()[m..m + n];
        for (c, col) in arm.chunks_exact(R).enumerate() {
            let mut s = 0.0;
            for i in 0..R {
                s += col[i] * force[i];
            }
            o.tau_damping[c] = -s;
            o.tau_gravity[c] = gravity[c];
            o.tau_stiffness[c] = -gradient[c];
        }
        o.nullspace_regularised = false;
        // The weighted Jacobian `J_m W`, `W = (M⁻¹)_θθ` at (x̄, θ), once per cycle for
        // whichever needs it.
        let dynamic = p
            .nullspace
            .is_some_and(|ns| ns.projection == NullSpaceProjection::DynamicallyConsistent);
        let accelerate = p.feedforward == TargetFeedforward::Acceleration;
        // Its `(J_m W J_mᵀ)⁺` serves both (Λ is that inverse), regularised with the
        // null-space term's threshold (the default 0.01 without one).
        let threshold =
            p.nullspace.map_or(DEFAULT_SINGULAR_VALUE_THRESHOLD, |ns| ns.singular_value_threshold);
        let inertial = if dynamic || accelerate {
            let y = &mut self.weighted[..R * n];
            self.inertia.weighted_jacobian::<R>(p.model, x, p.theta, arm, y);
            Some(Projector::<R>::new(arm, &self.weighted[..R * n], threshold))
        } else {
            None
        };
        if let Some(ns) = p.nullspace {
            let ks = &mut self.nullspace_stiffness[..n];
            let ds = &mut self.nullspace_damping[..n];
            let projector = match ns.projection {
                NullSpaceProjection::Unprojected => None,
                NullSpaceProjection::Static => Some(Projector::<R>::new(arm, arm, threshold)),
                NullSpaceProjection::DynamicallyConsistent => inertial,
            };
            match projector {
                None => {
                    // τ_n = −K_n(θ − θ_n) − D_n θ̇, into the stiffness and damping parts.
                    o.nullspace_potential = ns.evaluate(p.theta, p.theta_dot, ks, ds);
                    o.tau_nullspace_projection.fill(0.0);
                }
                Some(projector) => {
                    // τ_n = Nᵀ(−K_n(θ − θ_n)) − Nᵀ D_n N θ̇.
                    let z = &mut self.projected_rates[..n];
                    z.copy_from_slice(rates);
                    projector.apply(z);
                    o.nullspace_potential = ns.evaluate(p.theta, z, ks, ds);
                    for c in 0..n {
                        o.tau_nullspace_projection[c] = ks[c];
                    }
                    projector.transpose_apply(ks);
                    projector.transpose_apply(ds);
                    for c in 0..n {
                        o.tau_nullspace_projection[c] = ks[c] - o.tau_nullspace_projection[c];
                    }
                    o.nullspace_regularised = projector.regularised;
                }
            }
            o.potential_v0 -= o.nullspace_potential;
            for c in 0..n {
                o.tau_stiffness[c] += ks[c];
                o.tau_damping[c] += ds[c];
                o.tau_nullspace[c] = ks[c] + ds[c];
            }
        }
        for c in 0..n {
            o.tau[c] = o.tau_gravity[c] + o.tau_stiffness[c] + o.tau_damping[c];
        }
        // The moving target's feed-forward: τ_ff = J_mᵀ(D_d ẋ_d [+ Λ ẍ_d]), added last (so
        // that τ sums as the audit's hold power does). Without one `tau_feedforward` stays
        // the zeros it was built with (the feed-forward is fixed at construction; a fault
        // zeroes it too).
        if p.feedforward != TargetFeedforward::None {
            let mut f = [0.0; R];
            for (col, v) in dd.chunks_exact(R).zip(&p.target_velocity[..R]) {
                for i in 0..R {
                    f[i] += col[i] * v;
                }
            }
            if let (true, Some(inertia)) = (accelerate, &inertial) {
                // Λ ẍ_d with Λ = (J_m W J_mᵀ)⁻¹ (regularised). A non-finite inertia gives a
                // NaN feed-forward, which the step reports, rather than a silent zero.
                let mut a = [0.0; R];
                a.copy_from_slice(&p.target_acceleration[..R]);
                let la = inertia.inverse_apply(&a);
                for i in 0..R {
                    f[i] += if inertia.finite { la[i] } else { f64::NAN };
                }
            }
            for (c, col) in arm.chunks_exact(R).enumerate() {
                let mut s = 0.0;
                for i in 0..R {
                    s += col[i] * f[i];
                }
                o.tau_feedforward[c] = s;
                o.tau[c] += s;
            }
        }
        // Singularity proxy: smallest Cholesky pivot of J_m J_mᵀ relative to its diagonal.
        let mut jjt = [[0.0; R]; R];
        for col in arm.chunks_exact(R) {
            for j in 0..R {
                for i in j..R {
                    jjt[j][i] += col[i] * col[j];
                }
            }
        }
        let mut scale = 1e-300_f64;
        for (j, column) in jjt.iter().enumerate() {
            scale = scale.max(column[j]);
        }
        smallest_pivot(&mut jjt) / scale
    }
}

impl InertiaWork {
    /// `Y = J_m W` with `W = (M⁻¹)_θθ`, the arm block of the inverse inertia of `model` at
    /// `(x, θ)`, into `y` (R×n column-major): row i of Y solves `M z = (0, J_m row i)` and
    /// keeps z's arm part. A mass matrix that is not positive definite (a NaN state) gives
    /// NaN, which the step reports as a non-finite output. Allocation-free.
    fn weighted_jacobian<const R: usize>(
        &mut self,
        model: &Model,
        x: &[f64],
        theta: &[f64],
        arm: &[f64],
        y: &mut [f64],
    ) {
        let (m, n) = (x.len(), theta.len());
        let nv = m + n;
        self.q.as_mut_slice()[..m].copy_from_slice(x);
        self.q.as_mut_slice()[m..nv].copy_from_slice(theta);
        mass_matrix(model, &mut self.data, &self.q);
        // The data are this work's own: factor M in place.
        let factor = self.data.mass_matrix.as_mut_slice();
        if cholesky_slice_in_place(factor, nv).is_err() {
            y.fill(f64::NAN);
            return;
        }
        let factor = &factor[..nv * nv];
        for i in 0..R {
            let b = &mut self.rhs[..nv];
            b[..m].fill(0.0);
            for c in 0..n {
                b[m + c] = arm[R * c + i];
            }
            cholesky_solve_slice_in_place(factor, nv, b);
            for c in 0..n {
                y[R * c + i] = b[m + c];
            }
        }
    }
}

/// The smallest pivot `d_j` of the symmetric `R×R` matrix whose lower triangle is
/// `a[j][i]` (column j, row i ≥ j; overwritten), from the square-root-free factorisation
/// `L D Lᵀ`: the squares of the Cholesky factor's diagonal, without the square roots. 0
/// when the matrix is not positive definite (a pivot is not positive and finite).
fn smallest_pivot<const R: usize>(a: &mut [[f64; R]; R]) -> f64 {
    let mut smallest = f64::INFINITY;
    for j in 0..R {
        // L below the diagonal (l_ij at a[j][i]), D on it.
        let mut d = a[j][j];
        for k in 0..j {
            let l = a[k][j];
            d -= l * l * a[k][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return 0.0;
        }
        a[j][j] = d;
        smallest = smallest.min(d);
        let inv = 1.0 / d;
        for i in j + 1..R {
            let mut s = a[j][i];
            for k in 0..j {
                s -= a[k][i] * a[k][j] * a[k][k];
            }
            a[j][i] = s * inv;
        }
    }
    smallest
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::forward::cholesky_in_place;
    use nalgebra::DMatrix;

    /// The square-root-free pivots equal the squared diagonal of the Cholesky factor, and a
    /// matrix that is not positive definite gives 0.
    /// `smallest_pivot` against the squared diagonal of `cholesky_in_place`, for `R`×`R`
    /// random SPD matrices, and 0 for indefinite and NaN ones.
    fn check_smallest_pivot<const R: usize>(next: &mut impl FnMut() -> f64) {
        for _ in 0..20 {
            let b = DMatrix::from_fn(R, R + 1, |_, _| next());
            let a = &b * b.transpose();
            let mut factor = a.clone();
            cholesky_in_place(&mut factor).unwrap();
            let expected = (0..R).map(|i| factor[(i, i)].powi(2)).fold(f64::INFINITY, f64::min);
            let mut work = [[0.0; R]; R];
            for (j, column) in work.iter_mut().enumerate() {
                for (i, v) in column.iter_mut().enumerate() {
                    *v = a[(i, j)];
                }
            }
            let got = smallest_pivot(&mut work);
            assert!((got - expected).abs() <= 1e-12 * a.amax(), "R = {R}: {got} vs {expected}");
        }
        let mut indefinite = [[0.0; R]; R];
        for (j, column) in indefinite.iter_mut().enumerate() {
            column[j] = if j + 1 == R { -1.0 } else { 1.0 };
        }
        assert_eq!(smallest_pivot(&mut indefinite), 0.0);
        let mut nan = [[0.0; R]; R];
        for (j, column) in nan.iter_mut().enumerate() {
            column[j] = if j == 0 { f64::NAN } else { 1.0 };
        }
        assert_eq!(smallest_pivot(&mut nan), 0.0);
    }

    /// The square-root-free pivots equal the squared diagonal of the Cholesky factor, and a
    /// matrix that is not positive definite gives 0.
    #[test]
    fn smallest_pivot_is_the_smallest_squared_cholesky_diagonal() {
        let mut next = crate::math::test_uniforms(0x9E37_79B9_7F4A_7C15_u64);
        check_smallest_pivot::<1>(&mut next);
        check_smallest_pivot::<2>(&mut next);
        check_smallest_pivot::<3>(&mut next);
        check_smallest_pivot::<6>(&mut next);
    }
}
