//! The paper's Cartesian compliance controller for an arm on a flexible base
//! (Ott, Albu-Schäffer, Hirzinger 2006, (8)–(14); NOTES §3–§4).
//!
//! Every control cycle the controller sees only the arm angles θ (rad) and rates θ̇
//! (rad/s). It estimates the base deflection quasi-statically with the contraction
//!
//! ```text
//! x⁽⁰⁾ = 0,  x⁽ᵏ⁺¹⁾ = T(x⁽ᵏ⁾, θ) = K_b⁻¹ (−g_b(x⁽ᵏ⁾, θ) + (∂V_c/∂x_b)ᵀ),  x̄_b = x⁽ᴺ⁾   (8), (9)
//! ```
//!
//! and commands, at `x̄ = x̄_b(θ)`,
//!
//! ```text
//! τ = g_m(x̄, θ) − (∂V_c/∂θ)ᵀ(x̄, θ) − J_mᵀ D_d J_m θ̇                                 (10)–(14)
//! ```
//!
//! [`Estimator::Newton`] replaces the contraction by Newton's method on the same fixed
//! point (module [`newton`]): machine precision in two steps on the paper's model.
//!
//! The [`Variant::Reference`] controller ignores the base (`x̄ ≡ 0`, identical to N = 0);
//! the [`Variant::Ideal`] one is handed the true deflection (for comparison only).
//!
//! Files: this one holds [`Controller`] and its step; `settings` ([`ControllerSettings`],
//! [`Variant`]), `error` ([`ControlError`], [`ControllerConfigError`]) and `output`
//! ([`ControlOutput`]) its types; [`base_estimate`] and [`newton`] the estimators, `planar`
//! the in-plane evaluation, [`task`] the task potentials, [`nullspace`], [`energy`] (the
//! audit's power terms), [`realtime`] (the slice step, setters and fault policy) and
//! [`assumptions`] (Assumptions 1 and 2).
//!
//! ```
//! use flexbase::builtin;
//! use flexbase::controller::{Controller, ControllerSettings, Task};
//! use nalgebra::DVector;
//! let model = builtin::paper_model();
//! let task = Task::Planar(builtin::paper_task(&model));
//! let mut controller = Controller::new(model, task, ControllerSettings::default()).unwrap();
//! let theta = DVector::from_row_slice(&builtin::PAPER_INITIAL_POSTURE);
//! let target = controller.target_at(&theta);
//! let out = controller.step(&theta, &DVector::zeros(3), &target, None).unwrap();
//! assert!(out.diagnostics.converged && out.tau.iter().all(|t| t.is_finite()));
//! ```

pub mod assumptions;
pub mod base_estimate;
pub mod energy;
mod error;
pub mod newton;
pub mod nullspace;
mod output;
pub(crate) mod planar;
pub mod realtime;
mod settings;
pub mod task;

use nalgebra::{DMatrix, DVector};

pub use base_estimate::{
    EstimateStatus, Estimator, EstimatorDiagnostics, Iterations, NewtonFallback, MAX_NEWTON_STEPS,
};
pub use error::{ControlError, ControllerConfigError};
pub use nullspace::NullSpacePotential;
pub use output::ControlOutput;
pub use realtime::{FaultAction, FaultPolicy, StepError, StepInfo, TorqueOutput};
pub use settings::{ControllerSettings, Variant};
pub use task::{
    PlanarPoseTask, PositionTask, SpatialPoseTask, Task, TaskEvaluation, TaskPotential,
};

use crate::data::Data;
use crate::dynamics::forward::cholesky_in_place;
use crate::gravity::{gravity_torques, potential_energy};
use crate::jacobian::frame_jacobian_columns;
use crate::kinematics::{forward_kinematics, joint_kinematics, update_frame_placement};
use crate::model::Model;

/// `cos 85°`: a pose error whose quaternion scalar is below this turns by more than 170°
/// ([`ControlOutput::target_near_half_turn`]).
pub const NEAR_HALF_TURN_SCALAR: f64 = 0.087_155_742_747_658_14;

/// The compliance controller: owns its (nominal) model and all buffers. See the module
/// docs for the law.
///
/// Built once (all allocation there), then stepped in the control loop: the paper's
/// controller on the reconstructed planar model, holding the arm where it is with the
/// real-time step ([`Controller::step_into`]: slices in, torque into caller memory).
///
/// ```
/// use flexbase::builtin;
/// use flexbase::controller::{Controller, ControllerSettings, Task};
/// use nalgebra::DVector;
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let model = builtin::paper_model();
/// // Tool (x, y) and the absolute angle of link 3; K_d = diag(100, 100, 50) N/m, N·m/rad.
/// let task = Task::Planar(builtin::paper_task(&model));
/// let mut controller = Controller::new(model, task, ControllerSettings::default())?; // N = 3
/// let theta = [-0.493617, 1.739343, 1.895866]; // arm angles θ (rad)
/// let target = controller.target_at(&DVector::from_column_slice(&theta));
/// controller.set_target(&target, 0.0)?;
/// let mut tau = [0.0; 3]; // N·m
/// let info = controller.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau)?;
/// assert!(info.converged && tau.iter().all(|t| t.is_finite()));
/// # Ok(())
/// # }
/// ```
#[derive(Clone, Debug)]
pub struct Controller {
    model: Model,
    data: Data,
    task: Task,
    settings: ControllerSettings,
    /// Lower Cholesky factor of K_b.
    stiffness_factor: DMatrix<f64>,
    /// K_b⁻¹ (column-major m×m), from the factor: a pass's solve is one product.
    stiffness_inverse: Vec<f64>,
    /// Scratch of length m.
    scratch_m: Vec<f64>,
    q: DVector<f64>,
    x: DVector<f64>,
    x_new: DVector<f64>,
    warm: DVector<f64>,
    /// Newton: `H_0` (m×m), then its Cholesky factor.
    hessian: DMatrix<f64>,
    /// Newton: `H_c` (m×m) during assembly.
    task_hessian: DMatrix<f64>,
    /// Newton: the residual `K_b x + g_b − (∂V_c/∂x_b)ᵀ` (m).
    base_residual: DVector<f64>,
    /// Newton: the step `−H_0⁻¹ r` (m).
    newton_step: DVector<f64>,
    /// Newton: the iterate the line search starts from (m).
    newton_start: DVector<f64>,
    /// Newton: `1 / K_b[i, i]` (the line-search metric `diag(K_b)⁻¹`; m).
    stiffness_inverse_diagonal: DVector<f64>,
    eval: TaskEvaluation,
    /// Scratch of length n (null-space torques).
    scratch_n: Vec<f64>,
    scratch_n2: Vec<f64>,
    /// Whether the last evaluation was a full one (all columns).
    full_evaluation: bool,
    /// The gravity potential V_g(x, θ) (J) of the last full evaluation.
    gravity_potential: f64,
    /// The rigid-arm shortcut of the estimate passes ([`base_estimate::MovedBase`]).
    moved: base_estimate::MovedBase,
    /// The in-plane evaluation of a planar model and task ([`planar::PlanarPath`]).
    planar: planar::PlanarPath,
    /// The previous output torque, for the rate limit (valid when `has_last_tau`).
    last_tau: DVector<f64>,
    has_last_tau: bool,
    output: ControlOutput,
    /// Fault policy, fall-back, blends and the stored target ([`realtime`]).
    rt: realtime::RealtimeState,
    /// A null-space potential sized at construction, for [`Controller::set_nullspace`] on a
    /// controller built without one.
    nullspace_spare: NullSpacePotential,
}

fn is_spd(m: &DMatrix<f64>) -> bool {
    let n = m.nrows();
    if m.ncols() != n || m.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let scale = m.abs().max().max(1e-300);
    if (m - m.transpose()).abs().max() > 1e-12 * scale {
        return false;
    }
    let mut c = m.clone();
    cholesky_in_place(&mut c).is_ok()
}

impl Controller {
    /// A controller for `model` (its own copy: the nominal model, which may differ from the
    /// plant's) with task potential `task` and `settings`.
    ///
    /// # Errors
    /// Gains not SPD or of the wrong size, a bad frame, bad settings.
    pub fn new(
        model: Model,
        task: Task,
        settings: ControllerSettings,
    ) -> Result<Self, ControllerConfigError> {
        let (nv, m, r) = (model.dof(), model.base_dof(), task.dim());
        if model.arm_dof() == 0 {
            return Err(ControllerConfigError::NoArm);
        }
        if task.frame() >= model.frames().len() {
            return Err(ControllerConfigError::UnknownFrame(task.frame()));
        }
        let k = task.stiffness_matrix();
        if !is_spd(&k) {
            return Err(ControllerConfigError::NotPositiveDefinite { what: "task stiffness" });
        }
        let d = task.damping();
        if d.nrows() != r || d.ncols() != r {
            return Err(ControllerConfigError::WrongSize {
                what: "task damping",
                expected: r,
                rows: d.nrows(),
                cols: d.ncols(),
            });
        }
        if !is_spd(d) {
            return Err(ControllerConfigError::NotPositiveDefinite { what: "task damping" });
        }
        if let Task::Planar(p) = &task {
            let ok = (p.axis_u.norm() - 1.0).abs() < 1e-9
                && (p.axis_w.norm() - 1.0).abs() < 1e-9
                && p.axis_u.dot(&p.axis_w).abs() < 1e-9
                && (p.tool_axis.norm() - 1.0).abs() < 1e-9;
            if !ok {
                return Err(ControllerConfigError::InvalidSetting {
                    setting: "planar axes",
                    value: p.axis_u.dot(&p.axis_w),
                    reason: "plane axes and tool axis must be orthonormal unit vectors",
                });
            }
        }
        settings.iterations.validate()?;
        settings.estimator.validate()?;
        for (setting, value) in [
            ("convergence_tolerance", settings.convergence_tolerance),
            ("divergence_ratio", settings.divergence_ratio),
            ("singularity_threshold", settings.singularity_threshold),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControllerConfigError::InvalidSetting {
                    setting,
                    value,
                    reason: "must be finite and positive",
                });
            }
        }
        if !(settings.control_period.is_finite() && settings.control_period > 0.0) {
            return Err(ControllerConfigError::InvalidSetting {
                setting: "control_period",
                value: settings.control_period,
                reason: "must be finite and positive",
            });
        }
        for (setting, limits) in [
            ("torque_limits", &settings.torque_limits),
            ("torque_rate_limits", &settings.torque_rate_limits),
        ] {
            let Some(limits) = limits else { continue };
            if limits.len() != model.arm_dof() {
                return Err(ControllerConfigError::WrongLimitLength {
                    setting,
                    expected: model.arm_dof(),
                    got: limits.len(),
                });
            }
            if let Some((joint, &value)) =
                limits.iter().enumerate().find(|(_, v)| !(v.is_finite() && **v > 0.0))
            {
                return Err(ControllerConfigError::InvalidLimit { setting, joint, value });
            }
        }
        settings.check_realtime()?;
        if let Some((setting, reason)) =
            settings.nullspace.as_ref().and_then(|ns| ns.problem(model.arm_dof()))
        {
            return Err(ControllerConfigError::InvalidNullSpace { setting, reason });
        }
        let mut stiffness_factor = model.base_stiffness().clone();
        cholesky_in_place(&mut stiffness_factor)
            .map_err(|_| ControllerConfigError::NotPositiveDefinite { what: "base stiffness" })?;
        let n = model.arm_dof();
        let data = Data::new(&model);
        let mut stiffness_inverse = vec![0.0; m * m];
        for j in 0..m {
            let mut e = DVector::zeros(m);
            e[j] = 1.0;
            crate::dynamics::forward::cholesky_solve_in_place(&stiffness_factor, &mut e);
            stiffness_inverse[j * m..(j + 1) * m].copy_from_slice(e.as_slice());
        }
        Ok(Self {
            data,
            stiffness_factor,
            stiffness_inverse,
            scratch_m: vec![0.0; m],
            q: DVector::zeros(nv),
            x: DVector::zeros(m),
            x_new: DVector::zeros(m),
            warm: DVector::zeros(m),
            hessian: DMatrix::zeros(m, m),
            task_hessian: DMatrix::zeros(m, m),
            base_residual: DVector::zeros(m),
            newton_step: DVector::zeros(m),
            newton_start: DVector::zeros(m),
            stiffness_inverse_diagonal: model.base_stiffness().diagonal().map(|k| 1.0 / k),
            eval: TaskEvaluation::new(r, nv),
            scratch_n: vec![0.0; n],
            scratch_n2: vec![0.0; n],
            full_evaluation: false,
            gravity_potential: 0.0,
            moved: base_estimate::MovedBase::new(&model, task.frame()),
            planar: planar::PlanarPath::new(&model, &task),
            last_tau: DVector::zeros(n),
            has_last_tau: false,
            rt: realtime::RealtimeState::new(
                nv,
                m,
                n,
                r,
                task.target_len(),
                (settings.torque_output == TorqueOutput::WithoutFixedBaseGravity)
                    .then(|| Data::new(&model)),
            ),
            nullspace_spare: NullSpacePotential {
                stiffness: DMatrix::zeros(n, n),
                damping: DMatrix::zeros(n, n),
                posture: DVector::zeros(n),
            },
            output: ControlOutput {
                tau: DVector::zeros(n),
                saturated: false,
                torque_limited: vec![false; n],
                rate_limited: vec![false; n],
                tau_gravity: DVector::zeros(n),
                tau_stiffness: DVector::zeros(n),
                tau_damping: DVector::zeros(n),
                tau_nullspace: DVector::zeros(n),
                nullspace_potential: 0.0,
                tau_fixed_base_gravity: DVector::zeros(n),
                base_estimate: DVector::zeros(m),
                base_next: DVector::zeros(m),
                task_error: DVector::zeros(r),
                target_near_half_turn: false,
                potential_v0: 0.0,
                task_potential: 0.0,
                diagnostics: EstimatorDiagnostics::default(),
            },
            model,
            task,
            settings,
        })
    }

    /// The controller's (nominal) model.
    pub fn model(&self) -> &Model {
        &self.model
    }
    /// The task potential.
    pub fn task(&self) -> &Task {
        &self.task
    }
    /// The task's frame index.
    pub fn task_frame(&self) -> usize {
        self.task.frame()
    }
    /// The settings.
    pub fn settings(&self) -> &ControllerSettings {
        &self.settings
    }
    /// The last output.
    pub fn output(&self) -> &ControlOutput {
        &self.output
    }
    /// The lower Cholesky factor L of K_b (K_b = L Lᵀ; the K_b metric's R is Lᵀ).
    pub fn stiffness_factor(&self) -> &DMatrix<f64> {
        &self.stiffness_factor
    }

    /// The task target that has zero error at arm angles `theta` with zero base deflection
    /// (allocates; set-up use).
    #[must_use]
    pub fn target_at(&mut self, theta: &DVector<f64>) -> Vec<f64> {
        let m = self.model.base_dof();
        self.q.fill(0.0);
        self.q.rows_mut(m, theta.len()).copy_from(theta);
        forward_kinematics(&self.model, &mut self.data, &self.q);
        let mut out = vec![0.0; self.task.target_len()];
        self.task.target_at(&self.data, &mut out);
        out
    }

    /// Forgets the warm-start state (the next cycle starts from 0) and the previous torque
    /// of the rate limit (the next cycle is not rate-limited).
    ///
    /// Also forgets the fault history, the planar task's winding (its angle error is
    /// wrapped into (−π, π] again; see [`PlanarPoseTask`]) (the next faulty cycle before a good one commands
    /// zero torque), the fall-back state and any recovery blend; gain and target blends in
    /// progress keep going, and the stored target stays.
    pub fn reset(&mut self) {
        if let Task::Planar(task) = &mut self.task {
            task.angle_center = 0.0;
        }
        self.warm.fill(0.0);
        self.has_last_tau = false;
        self.rt.reset();
    }

    /// One evaluation at base deflection `self.x`: kinematics, Jacobian, gravity, task.
    /// Leaves `T(x)` in `self.x_new`. With `full` false only what `T` needs is computed
    /// (the base columns of the Jacobian and gradient, no rotational inertias): an
    /// intermediate estimate pass. The law needs a full pass.
    fn evaluate_at_x(&mut self, target: &[f64], full: bool) {
        self.evaluate_base_forces_at_x(target, full);
        self.solve_base_stiffness();
    }

    /// `self.x_new ← K_b⁻¹ self.x_new`.
    fn solve_base_stiffness(&mut self) {
        let m = self.scratch_m.len();
        if m == 1 {
            // One base DoF (the paper's): a product, without the general loops.
            self.x_new[0] *= self.stiffness_inverse[0];
            return;
        }
        let (inverse, b) = (&self.stiffness_inverse[..m * m], &mut self.scratch_m[..m]);
        b.copy_from_slice(&self.x_new.as_slice()[..m]);
        let x = &mut self.x_new.as_mut_slice()[..m];
        for i in 0..m {
            let mut s = 0.0;
            for j in 0..m {
                s += inverse[j * m + i] * b[j];
            }
            x[i] = s;
        }
    }

    /// [`Controller::evaluate_at_x`] without the final solve: leaves `K_b T(x) =
    /// (∂V_c/∂x_b)ᵀ − g_b` (N·m, N) in `self.x_new` (the Newton passes need only that).
    fn evaluate_base_forces_at_x(&mut self, target: &[f64], full: bool) {
        if self.planar.applies {
            self.evaluate_planar_forces(target, full, false);
        } else {
            self.evaluate_direct(target, full, full);
        }
    }

    /// The direct evaluation behind [`Controller::evaluate_base_forces_at_x`]; with
    /// `all_jacobian_columns` the frame Jacobian gets every column even when `full` is
    /// false (the first pass of an estimate by the rigid-arm shortcut).
    pub(super) fn evaluate_direct(
        &mut self,
        target: &[f64],
        full: bool,
        all_jacobian_columns: bool,
    ) {
        let m = self.model.base_dof();
        let columns = if full { self.model.dof() } else { m };
        self.q.rows_mut(0, m).copy_from(&self.x);
        joint_kinematics(&self.model, &mut self.data, &self.q);
        let frame = self.task.frame();
        update_frame_placement(&self.model, &mut self.data, frame);
        let jacobian_columns = if all_jacobian_columns { self.model.dof() } else { columns };
        frame_jacobian_columns(&self.model, &mut self.data, frame, jacobian_columns);
        gravity_torques(&self.model, &mut self.data);
        self.task.evaluate_columns(&self.data, target, &mut self.eval, columns);
        self.full_evaluation = full;
        if full {
            self.gravity_potential = potential_energy(&self.model, &mut self.data);
        }
        for i in 0..m {
            self.x_new[i] = self.eval.gradient[i] - self.data.gravity_torques[i];
        }
    }

    /// `‖a − b‖_K = sqrt((a−b)ᵀ K_b (a−b))` (√J) without allocation.
    fn k_distance(&self, a: &DVector<f64>, b: &DVector<f64>) -> f64 {
        let k = self.model.base_stiffness();
        let m = a.len();
        let mut s = 0.0;
        for i in 0..m {
            for j in 0..m {
                s += (a[i] - b[i]) * k[(i, j)] * (a[j] - b[j]);
            }
        }
        s.max(0.0).sqrt()
    }

    /// One control cycle: estimate the base, then evaluate the law. `target` is in task
    /// coordinates (planar: x, y, angle; pose: x, y, z, qw, qx, qy, qz; position: x, y,
    /// z). `base_deflection` is used only by the ideal variant. Allocation-free; the cost
    /// is bounded by the iteration cap. The period is the nominal `control_period`; the
    /// slice-based [`Controller::step_into`] takes the actual one and writes into caller
    /// memory.
    ///
    /// A non-contracting estimate (Assumption 2 violated) is reported in the diagnostics
    /// and the law cross-fades to x̄ = 0 (the passive reference controller) over
    /// `fallback_blend_time` ([`realtime`]), so torques stay finite, bounded and without a
    /// jump. A failed Newton estimate ([`Estimator::Newton`]) falls back to the
    /// fixed-point iteration first ([`EstimatorDiagnostics::newton_fallback`]). Torque rate
    /// and magnitude limits (see [`ControllerSettings`]) are applied last, to `tau` only,
    /// with flags in [`ControlOutput`].
    ///
    /// # Errors
    /// Wrong lengths or non-finite inputs (NaN, ±∞, a non-unit target quaternion), a
    /// missing base deflection for the ideal variant, or a non-finite result
    /// ([`ControlError`]). **Safe output:** on every error the stored output's `tau` is what
    /// the fault policy commands ([`ControllerSettings::fault_policy`]; by default the last
    /// good torque held, then gravity compensation; never NaN), its parts are zero; read it
    /// with [`Controller::output`].
    pub fn step(
        &mut self,
        theta: &DVector<f64>,
        theta_dot: &DVector<f64>,
        target: &[f64],
        base_deflection: Option<&DVector<f64>>,
    ) -> Result<&ControlOutput, ControlError> {
        let dt = self.settings.control_period;
        self.advance_gain_blends(dt);
        let base = base_deflection.map(|b| b.as_slice());
        match self.law_step(dt, theta.as_slice(), theta_dot.as_slice(), target, base) {
            Ok(()) => {
                self.after_good_step(dt);
                Ok(&self.output)
            }
            Err(e) => {
                self.fault_step(dt, false);
                Err(e)
            }
        }
    }

    /// The law at one sample into the stored output, with the limits over period `dt` (s).
    /// On error the output is not meaningful: the caller runs the fault policy.
    fn law_step(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_dot: &[f64],
        target: &[f64],
        base_deflection: Option<&[f64]>,
    ) -> Result<(), ControlError> {
        self.check_inputs(theta, theta_dot, target, base_deflection)?;
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        self.q.as_mut_slice()[m..m + n].copy_from_slice(theta);
        let mut diag = EstimatorDiagnostics::default();
        // Whether the last evaluation is already the law's, at `self.x`.
        let mut evaluated = false;
        match (self.settings.variant, base_deflection) {
            (Variant::Reference, _) | (Variant::Ideal, None) => self.x.fill(0.0),
            (Variant::Ideal, Some(b)) => self.x.as_mut_slice().copy_from_slice(b),
            (Variant::Proposed, _) => {
                diag = self.estimate(target, true, false);
                evaluated = diag.status == EstimateStatus::Evaluated && self.full_evaluation;
                if self.update_fallback(&diag, dt) {
                    evaluated = false;
                }
            }
        }
        if !evaluated {
            // Keep T(x̄) from the estimate: a re-evaluation at the same x gives the same.
            self.evaluate_at_x(target, true);
            if self.settings.variant != Variant::Proposed {
                let step = self.k_distance(&self.x_new, &self.x);
                diag.residual = step;
                diag.status = EstimateStatus::NotEstimated;
                diag.converged = self.settings.variant == Variant::Ideal || m == 0;
            }
        }
        if diag.status == EstimateStatus::Evaluated {
            diag.status = if diag.converged {
                EstimateStatus::Converged
            } else {
                EstimateStatus::IterationLimit
            };
        }
        self.finish(theta_dot, &mut diag);
        self.output.diagnostics = diag;
        if self.output.tau.iter().any(|t| !t.is_finite()) || !self.output.potential_v0.is_finite() {
            return Err(ControlError::NonFiniteOutput);
        }
        if let Task::Planar(task) = &mut self.task {
            // Follow the winding: the next cycle wraps its angle error about this one once
            // it leaves (−π/2, π/2), so the law is continuous through ±π ([`PlanarPoseTask`]).
            let e = self.output.task_error[2];
            task.angle_center = if e.abs() > std::f64::consts::FRAC_PI_2 { e } else { 0.0 };
        }
        self.apply_limits(dt);
        if self.settings.torque_output == TorqueOutput::WithoutFixedBaseGravity {
            self.fixed_base_gravity(theta);
        }
        if self.settings.warm_start && self.settings.variant == Variant::Proposed {
            self.warm.copy_from(&self.output.base_estimate);
        }
        Ok(())
    }

    /// The continuous fall-back ([`realtime`]): updates its state from this cycle's
    /// estimate and, during a cross-fade, sets `self.x` between the law's point when the
    /// mode last switched and this mode's goal (the fresh estimate, or 0 in fall-back).
    /// Returns whether `self.x` was changed (the law must then be evaluated there).
    fn update_fallback(&mut self, diag: &EstimatorDiagnostics, dt: f64) -> bool {
        let failed =
            matches!(diag.status, EstimateStatus::NotContracting | EstimateStatus::NonFinite);
        let rt = &mut self.rt;
        if !failed && !rt.fallback_active && rt.fallback_fade >= 1.0 {
            // The paper's law at the fresh estimate (the common case).
            return false;
        }
        let leave = self.settings.divergence_ratio - self.settings.fallback_hysteresis;
        let switch = if failed {
            !rt.fallback_active
        } else {
            rt.fallback_active && !matches!(diag.contraction_estimate, Some(rho) if rho >= leave)
        };
        if switch {
            rt.fallback_active = !rt.fallback_active;
            // The last cycle's law point (the output is not yet overwritten).
            rt.fallback_from.copy_from(&self.output.base_estimate);
            rt.fallback_fade = 0.0;
        }
        let blend = self.settings.fallback_blend_time;
        let change = if blend > 0.0 { dt / blend } else { 1.0 };
        rt.fallback_fade = (rt.fallback_fade + change).min(1.0);
        let c = rt.fallback_fade;
        let changed = if rt.fallback_active {
            // Towards x̄ = 0 (the estimate is not usable).
            for i in 0..self.x.len() {
                self.x[i] = if c >= 1.0 { 0.0 } else { (1.0 - c) * rt.fallback_from[i] };
            }
            true
        } else if c < 1.0 {
            for i in 0..self.x.len() {
                self.x[i] = (1.0 - c) * rt.fallback_from[i] + c * self.x[i];
            }
            true
        } else {
            false
        };
        rt.fallback_weight = match (rt.fallback_active, c >= 1.0) {
            (true, _) => c,
            (false, false) => 1.0 - c,
            (false, true) => 0.0,
        };
        changed
    }

    /// `g_m(0, θ)`, the fixed-base arm's gravity torque, into the output (a pass on its own
    /// data, so the law's evaluation is untouched).
    fn fixed_base_gravity(&mut self, theta: &[f64]) {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let Some(data) = self.rt.fixed_data.as_deref_mut() else { return };
        let q = &mut self.rt.fixed_q;
        q.as_mut_slice()[m..m + n].copy_from_slice(theta);
        joint_kinematics(&self.model, data, q);
        gravity_torques(&self.model, data);
        self.output
            .tau_fixed_base_gravity
            .as_mut_slice()
            .copy_from_slice(&data.gravity_torques.as_slice()[m..m + n]);
    }

    fn check_inputs(
        &self,
        theta: &[f64],
        theta_dot: &[f64],
        target: &[f64],
        base_deflection: Option<&[f64]>,
    ) -> Result<(), ControlError> {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let check = |input: &'static str, v: &[f64], expected: usize| {
            if v.len() != expected {
                return Err(ControlError::WrongLength { input, expected, got: v.len() });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(ControlError::NonFiniteInput { input });
            }
            Ok(())
        };
        check("theta", theta, n)?;
        check("theta_dot", theta_dot, n)?;
        check("target", target, self.task.target_len())?;
        if !self.task.target_is_valid(target) {
            return Err(ControlError::NonFiniteInput { input: "target" });
        }
        if self.settings.variant == Variant::Ideal {
            let b = base_deflection.ok_or(ControlError::MissingBaseDeflection)?;
            check("base_deflection", b, m)?;
        }
        Ok(())
    }

    /// The rate limit (relative to the previous output), then the magnitude limit, on
    /// `tau`; entries within both limits are left untouched (bit-identical).
    fn apply_limits(&mut self, period: f64) {
        let o = &mut self.output;
        let rate = self.settings.torque_rate_limits.as_deref().filter(|_| self.has_last_tau);
        let magnitude = self.settings.torque_limits.as_deref();
        o.saturated = false;
        if rate.is_none() && magnitude.is_none() {
            // Nothing to limit: the flags stay cleared and τ untouched.
            o.rate_limited.fill(false);
            o.torque_limited.fill(false);
            self.last_tau.copy_from(&o.tau);
            self.has_last_tau = true;
            return;
        }
        for i in 0..o.tau.len() {
            let mut t = o.tau[i];
            o.rate_limited[i] = false;
            o.torque_limited[i] = false;
            if let Some(rate) = rate {
                let (previous, max_change) = (self.last_tau[i], rate[i] * period);
                if t > previous + max_change {
                    t = previous + max_change;
                    o.rate_limited[i] = true;
                } else if t < previous - max_change {
                    t = previous - max_change;
                    o.rate_limited[i] = true;
                }
            }
            if let Some(limit) = magnitude {
                if t > limit[i] {
                    t = limit[i];
                    o.torque_limited[i] = true;
                } else if t < -limit[i] {
                    t = -limit[i];
                    o.torque_limited[i] = true;
                }
            }
            o.tau[i] = t;
            o.saturated |= o.rate_limited[i] || o.torque_limited[i];
        }
        self.last_tau.copy_from(&o.tau);
        self.has_last_tau = true;
    }

    /// Torques from the last evaluation (at `self.x`, with `T(x)` in `x_new`).
    fn finish(&mut self, theta_dot: &[f64], diag: &mut EstimatorDiagnostics) {
        // The task dimension is 3 (planar, position) or 6 (pose): as a constant the small
        // r-sized loops unroll.
        if self.task.dim() == 3 {
            self.finish_with::<3>(theta_dot, diag);
        } else {
            self.finish_with::<6>(theta_dot, diag);
        }
    }

    /// [`Controller::finish`] for task dimension `R`.
    fn finish_with<const R: usize>(&mut self, theta_dot: &[f64], diag: &mut EstimatorDiagnostics) {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let o = &mut self.output;
        o.base_estimate.copy_from(&self.x);
        o.base_next.copy_from(&self.x_new);
        o.task_error.copy_from(&self.eval.error);
        o.target_near_half_turn = self.eval.orientation_scalar < NEAR_HALF_TURN_SCALAR;
        o.task_potential = self.eval.potential;
        // V_0 = ½ xᵀK_b x + V_g(x, θ) − V_c(x, θ)
        let k = self.model.base_stiffness();
        let mut vk = 0.0;
        for i in 0..m {
            for j in 0..m {
                vk += 0.5 * self.x[i] * k[(i, j)] * self.x[j];
            }
        }
        o.potential_v0 = vk + self.gravity_potential - self.eval.potential;
        // Task velocity J_m θ̇, then the task force D_d J_m θ̇, then −J_mᵀ times it; on raw
        // column-major slices (nalgebra's checked indexing costs as much as the products).
        let jac = &self.eval.jacobian.as_slice()[..R * (m + n)];
        let arm = &jac[R * m..];
        let rates = &theta_dot[..n];
        let mut velocity = [0.0; R];
        for (col, td) in arm.chunks_exact(R).zip(rates) {
            for i in 0..R {
                velocity[i] += col[i] * td;
            }
        }
        let dd = &self.task.damping().as_slice()[..R * R];
        let mut force = [0.0; R];
        for (col, v) in dd.chunks_exact(R).zip(velocity) {
            for i in 0..R {
                force[i] += col[i] * v;
            }
        }
        let gravity = &self.data.gravity_torques.as_slice()[m..m + n];
        let gradient = &self.eval.gradient.as_slice()[m..m + n];
        for (c, col) in arm.chunks_exact(R).enumerate() {
            let mut s = 0.0;
            for i in 0..R {
                s += col[i] * force[i];
            }
            o.tau_damping[c] = -s;
            o.tau_gravity[c] = gravity[c];
            o.tau_stiffness[c] = -gradient[c];
        }
        if let Some(ns) = &self.settings.nullspace {
            // τ_n = −K_n(θ − θ_n) − D_n θ̇, into the stiffness and damping parts.
            let theta = &self.q.as_slice()[m..m + n];
            let (ks, ds) = (&mut self.scratch_n[..n], &mut self.scratch_n2[..n]);
            let vn = ns.evaluate(theta, theta_dot, ks, ds);
            o.nullspace_potential = vn;
            o.potential_v0 -= vn;
            for c in 0..n {
                o.tau_stiffness[c] += ks[c];
                o.tau_damping[c] += ds[c];
                o.tau_nullspace[c] = ks[c] + ds[c];
            }
        }
        for c in 0..n {
            o.tau[c] = o.tau_gravity[c] + o.tau_stiffness[c] + o.tau_damping[c];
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
        diag.jacobian_margin = smallest_pivot(&mut jjt) / scale;
        diag.singular_jacobian =
            R <= n && diag.jacobian_margin < self.settings.singularity_threshold;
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
