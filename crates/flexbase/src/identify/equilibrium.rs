//! The static base equilibrium under a held arm, its tool pose, and its derivatives.
//!
//! ```text
//! r(x) = K_b x − b(x, θ, w) = 0,   b = J_bᵀ(x, θ) w − g_b(x, θ)   (the load on the base)
//! H    = ∂r/∂x = K_b + H_g − ∂(J_bᵀw)/∂x
//! ∂x*/∂p_k = −H⁻¹ E_k x*                        (implicit-function theorem)
//! ```
//!
//! This is the controller's fixed point (8) with the task potential replaced by the known
//! tool wrench: the arm is held by a joint controller, so nothing but gravity and `w`
//! loads the base. The gravity Hessian `H_g` is analytic ([`crate::gravity_hessian`]); the
//! wrench term, present only when `w ≠ 0`, by central differences of `J_bᵀw` (a constant
//! world wrench is not a potential in general, so there is no Hessian routine for it).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};

use super::parameters::StiffnessParameters;
use crate::{forward_kinematics, frame_jacobian, gravity_hessian, gravity_torques, Data, Model};

/// Solves `H s = r` for the equilibrium's Jacobian `H` (not symmetric when a wrench acts:
/// a constant world moment is not a potential force). The equilibrium is stable only when
/// the symmetric part of `H` is positive definite; otherwise the reason.
fn stable_solve(h: &DMatrix<f64>, r: &DVector<f64>) -> Result<DVector<f64>, String> {
    let sym = (h + h.transpose()) * 0.5;
    if sym.cholesky().is_none() {
        return Err("K_b + H_g is not positive definite: the base cannot carry the arm".into());
    }
    h.clone().lu().solve(r).ok_or_else(|| "the equilibrium's Jacobian is singular".to_string())
}

/// Newton iterations before [`StaticEquilibrium::solve`] gives up.
pub const MAX_NEWTON_ITERATIONS: usize = 60;

/// A workspace for static equilibria of one model (its kinematics and masses; `K_b` is
/// passed in, so one workspace serves every candidate stiffness).
#[derive(Clone, Debug)]
pub struct StaticEquilibrium {
    model: Model,
    data: Data,
    q: DVector<f64>,
    frame: usize,
}

impl StaticEquilibrium {
    /// A workspace for `model` with the tool (measurement and wrench) frame `frame`.
    ///
    /// # Panics
    /// If `frame` is not a frame of `model` (a caller bug).
    #[track_caller]
    pub fn new(model: &Model, frame: usize) -> Self {
        assert!(frame < model.frames().len(), "frame {frame} is not a frame of the model");
        Self { data: Data::new(model), q: DVector::zeros(model.dof()), model: model.clone(), frame }
    }

    /// The model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The tool frame index.
    pub fn frame(&self) -> usize {
        self.frame
    }

    #[track_caller]
    fn place(&mut self, x: &DVector<f64>, theta: &DVector<f64>) {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        assert!(x.len() == m && theta.len() == n, "x needs {m} and θ {n} entries");
        self.q.rows_mut(0, m).copy_from(x);
        self.q.rows_mut(m, n).copy_from(theta);
        forward_kinematics(&self.model, &mut self.data, &self.q);
    }

    /// `J_bᵀ w` after [`Self::place`] (N, N·m per base DoF).
    fn wrench_load(&mut self, wrench: &Vector6<f64>) -> DVector<f64> {
        let m = self.model.base_dof();
        let j = frame_jacobian(&self.model, &mut self.data, self.frame);
        DVector::from_iterator(m, (0..m).map(|c| j.column(c).dot(wrench)))
    }

    /// The load on the base `b = J_bᵀw − g_b` (N, N·m; one per base DoF) at base deflection
    /// `x` (m, rad), arm angles `theta` and tool wrench `wrench` (world: N, N·m).
    pub fn base_load(
        &mut self,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        wrench: &Vector6<f64>,
    ) -> DVector<f64> {
        self.place(x, theta);
        let m = self.model.base_dof();
        let g = gravity_torques(&self.model, &mut self.data).rows(0, m).into_owned();
        self.wrench_load(wrench) - g
    }

    /// `∂b/∂x = ∂(J_bᵀw)/∂x − H_g` (m×m) at `x`, `theta`, `wrench`.
    pub fn load_derivative(
        &mut self,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        wrench: &Vector6<f64>,
    ) -> DMatrix<f64> {
        let m = self.model.base_dof();
        self.place(x, theta);
        gravity_torques(&self.model, &mut self.data);
        let mut hg = DMatrix::zeros(m, m);
        gravity_hessian(&self.model, &self.data, m, &mut hg);
        let hg = (&hg + hg.transpose()) * 0.5;
        let mut out = -hg;
        if wrench.iter().any(|v| *v != 0.0) {
            let mut xp = x.clone();
            for c in 0..m {
                let h = 1e-6 * (1.0 + x[c].abs());
                xp[c] = x[c] + h;
                self.place(&xp, theta);
                let plus = self.wrench_load(wrench);
                xp[c] = x[c] - h;
                self.place(&xp, theta);
                let minus = self.wrench_load(wrench);
                xp[c] = x[c];
                out.column_mut(c).axpy(0.5 / h, &(plus - minus), 1.0);
            }
        }
        out
    }

    /// `H = K_b − ∂b/∂x`, the Jacobian of the equilibrium residual (symmetric without a
    /// wrench; a constant world moment makes it not).
    pub fn residual_jacobian(
        &mut self,
        k_b: &DMatrix<f64>,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        wrench: &Vector6<f64>,
    ) -> DMatrix<f64> {
        k_b - self.load_derivative(x, theta, wrench)
    }

    /// The equilibrium `x*` (m, rad) with `K_b x* = b(x*, θ, w)`, by Newton's method from
    /// `x = 0` with a backtracking line search.
    ///
    /// # Errors
    /// A reason when `H` is not positive definite (the base cannot carry the arm there),
    /// a value is not finite, or Newton does not converge.
    pub fn solve(
        &mut self,
        k_b: &DMatrix<f64>,
        theta: &DVector<f64>,
        wrench: &Vector6<f64>,
    ) -> Result<DVector<f64>, String> {
        let m = self.model.base_dof();
        let scale = DVector::from_iterator(m, (0..m).map(|i| 1.0 / k_b[(i, i)].abs().max(1e-300)));
        let norm = |r: &DVector<f64>| {
            r.iter().zip(scale.iter()).map(|(a, w)| a * a * w).sum::<f64>().sqrt()
        };
        let mut x = DVector::zeros(m);
        let mut b = self.base_load(&x, theta, wrench);
        let mut r = k_b * &x - &b;
        let mut res = norm(&r);
        for _ in 0..MAX_NEWTON_ITERATIONS {
            let floor = 1e-13 * norm(&b).max(1e-300);
            if !res.is_finite() {
                return Err("a non-finite base load".into());
            }
            if res <= floor {
                return Ok(x);
            }
            let h = self.residual_jacobian(k_b, &x, theta, wrench);
            let step = stable_solve(&h, &(-&r))?;
            let mut t = 1.0;
            loop {
                let trial = &x + &step * t;
                let b_trial = self.base_load(&trial, theta, wrench);
                let r_trial = k_b * &trial - &b_trial;
                let res_trial = norm(&r_trial);
                if res_trial.is_finite()
                    && (res_trial <= (1.0 - 1e-4 * t) * res || res_trial <= 10.0 * floor)
                {
                    (x, b, r, res) = (trial, b_trial, r_trial, res_trial);
                    break;
                }
                t *= 0.5;
                if t < 1e-3 {
                    if res <= 1e3 * floor {
                        return Ok(x);
                    }
                    return Err("Newton's line search found no descent".into());
                }
            }
        }
        if res <= 1e3 * 1e-13 * norm(&b).max(1e-300) {
            return Ok(x);
        }
        Err(format!("Newton did not converge in {MAX_NEWTON_ITERATIONS} iterations"))
    }

    /// `∂x*/∂p` (m × parameters): `−H⁻¹ E_k x*` per parameter, at the equilibrium `x`.
    ///
    /// # Errors
    /// `H` not positive definite.
    pub fn sensitivity(
        &mut self,
        k_b: &DMatrix<f64>,
        params: &StiffnessParameters,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        wrench: &Vector6<f64>,
    ) -> Result<DMatrix<f64>, String> {
        let h = self.residual_jacobian(k_b, x, theta, wrench);
        let mut out = DMatrix::zeros(x.len(), params.len());
        for k in 0..params.len() {
            out.set_column(k, &(-stable_solve(&h, &params.basis_times(k, x))?));
        }
        Ok(out)
    }

    /// The tool frame's world position (m) and rotation at `x`, `theta`.
    pub fn tool_pose(
        &mut self,
        x: &DVector<f64>,
        theta: &DVector<f64>,
    ) -> (Vector3<f64>, Matrix3<f64>) {
        self.place(x, theta);
        (self.data.frame_positions[self.frame], self.data.frame_rotations[self.frame])
    }

    /// The base columns of the tool Jacobian (6×m; linear rows then angular, world axes,
    /// at the tool origin) at `x`, `theta`.
    pub fn tool_base_jacobian(&mut self, x: &DVector<f64>, theta: &DVector<f64>) -> DMatrix<f64> {
        self.place(x, theta);
        let m = self.model.base_dof();
        let j = frame_jacobian(&self.model, &mut self.data, self.frame);
        DMatrix::from_fn(6, m, |r, c| j[(r, c)])
    }

    /// The arm columns of the tool Jacobian (6×n) at `x`, `theta`.
    pub fn tool_arm_jacobian(&mut self, x: &DVector<f64>, theta: &DVector<f64>) -> DMatrix<f64> {
        self.place(x, theta);
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let j = frame_jacobian(&self.model, &mut self.data, self.frame);
        DMatrix::from_fn(6, n, |r, c| j[(r, m + c)])
    }
}
