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
//! One cycle, part by part (each in its own file, with typed inputs and outputs):
//!
//! 1. the **estimate** ([`base_estimate`]: the fixed point; [`newton`]: Newton, which owns
//!    its buffers) calls *passes*, evaluations of `T(x, θ)` at one base deflection;
//! 2. a **pass** is computed the way the controller's [`BasePass`] says, chosen once in
//!    [`Controller::new`] and dispatched in one place (`pass.rs`): the general 3-D
//!    evaluation, the rigid-arm shortcut (`rigid_arm.rs`) or their in-plane versions
//!    (`planar.rs`); what a pass computes and where it stands in its cycle are typed
//!    (estimate or law; alone, first or later), not flags;
//! 3. the **law** (`law.rs`) turns the evaluation at x̄ into τ and its parts;
//! 4. the **limiter** (`limiter.rs`) applies the rate and magnitude limits;
//! 5. on a cycle without a usable sample the **fault policy** (`fault.rs`) commands instead;
//!    a non-contracting estimate cross-fades the law to x̄ = 0 (the **fall-back**,
//!    `fallback.rs`).
//!
//! This file holds [`Controller`], its construction and the step that runs the parts;
//! `settings` ([`ControllerSettings`], [`Variant`]), `error` ([`ControlError`],
//! [`ControllerConfigError`]) and `output` ([`ControlOutput`]) its types; [`task`] the task
//! potentials (built-in, or a user's own: [`Task::Custom`]), [`nullspace`], [`energy`] (the
//! audit's power terms), [`realtime`] (the slice step, its types, and the rationale of the
//! fault policy and the fall-back), `setters.rs` (the validated gain and target setters
//! and their blends) and [`assumptions`] (Assumptions 1 and 2). `docs/controller.md`
//! walks through the design.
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
mod fallback;
mod fault;
mod law;
mod limiter;
pub mod newton;
pub mod nullspace;
mod output;
mod pass;
pub(crate) mod planar;
pub mod realtime;
mod rigid_arm;
mod setters;
mod settings;
pub mod stream;
pub mod task;

use nalgebra::{DMatrix, DVector};

pub use base_estimate::{
    EstimateStatus, Estimator, EstimatorDiagnostics, Iterations, NewtonFallback, MAX_NEWTON_STEPS,
};
pub use error::{ControlError, ControllerConfigError};
pub use law::MAX_TASK_DIM;
pub use nullspace::{NullSpacePotential, NullSpaceProjection};
pub use output::ControlOutput;
pub use pass::{shadow_check_requested, BasePass, SHADOW_CHECK_COMPILED, SHADOW_CHECK_VARIABLE};
pub use realtime::{
    FaultAction, FaultPolicy, StepError, StepInfo, TorqueOutput, WorstCase, DEFAULT_HOLD_CYCLES,
    DEFAULT_RAMP_TIME, QUATERNION_NORM_TOLERANCE,
};
pub use settings::{ControllerSettings, TargetFeedforward, Variant};
pub use stream::{StreamError, StreamSettings, StreamStatus, TargetStream};
pub use task::{
    CustomTask, PlanarPoseTask, PositionTask, SpatialPoseTask, Task, TaskEvaluation, TaskPotential,
    MAX_TARGET_LEN,
};

use crate::data::Data;
use crate::dynamics::forward::{cholesky_in_place, cholesky_slice_in_place};
use crate::gravity::gravity_torques;
use crate::kinematics::{forward_kinematics, joint_kinematics};
use crate::model::Model;
use base_estimate::EstimateFor;
use pass::{Cycle, Evaluation};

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
    /// The plant coordinates the passes evaluate at: x (the current pass's base
    /// deflection) then θ (this cycle's arm angles).
    q: DVector<f64>,
    /// The base deflection of the current pass (m, rad), and the pass's result: `K_b T(x)`
    /// after [`Controller::base_forces`], `T(x)` after [`Controller::base_map`].
    x: DVector<f64>,
    x_new: DVector<f64>,
    /// The warm start (the last estimate, when `warm_start`).
    warm: DVector<f64>,
    /// Newton's buffers ([`newton`]).
    newton: newton::NewtonWork,
    /// How a pass is evaluated ([`BasePass`]; chosen in [`Controller::new`]).
    pass: BasePass,
    eval: TaskEvaluation,
    /// The law's scratch ([`law::Law`]).
    law: law::Law,
    /// Whether the last pass was the law's evaluation ([`pass::Evaluation::Law`]).
    law_evaluated: bool,
    /// The gravity potential V_g(x, θ) (J) of the last law evaluation.
    gravity_potential: f64,
    /// The rigid-arm shortcut's record ([`rigid_arm::RigidArm`]).
    rigid_arm: rigid_arm::RigidArm,
    /// The in-plane evaluation of a planar model and task ([`planar::PlanarPath`]).
    planar: planar::PlanarPath,
    /// The torque limits' state ([`limiter::Limiter`]).
    limiter: limiter::Limiter,
    output: ControlOutput,
    /// Fault policy, fall-back, blends and the stored target ([`realtime`]).
    rt: realtime::RealtimeState,
    /// A null-space potential sized at construction, for [`Controller::set_nullspace`] on a
    /// controller built without one.
    nullspace_spare: NullSpacePotential,
    /// The target's first and second time derivatives ([`Controller::set_target_rate`];
    /// `target_len` each, zeros until set) and the task velocity and acceleration they give
    /// at this cycle's target (r each).
    target_rate: Vec<f64>,
    target_acceleration: Vec<f64>,
    target_task_velocity: [f64; MAX_TASK_DIM],
    target_task_acceleration: [f64; MAX_TASK_DIM],
    /// The streamed target's receiver ([`Controller::target_stream`]), if streaming.
    stream: Option<Box<stream::StreamReceiver>>,
    /// The shadow check ([`Controller::enable_shadow_check`]; debug builds).
    #[cfg(debug_assertions)]
    shadow: Option<Box<pass::Shadow>>,
}

/// The largest magnitude of a gain entry (task and null-space stiffness and damping; N/m,
/// N·m/rad, N·s/m, N·m·s/rad): 10⁹, six orders above a stiff industrial impedance, far
/// below where a torque overflows. A finite 10³⁰⁰ would pass the fault policy as a finite
/// torque of 10²⁹⁷ N·m.
pub const MAX_GAIN: f64 = 1e9;

/// The largest magnitude of a target coordinate (m for positions, rad for the planar
/// angle): 10⁶, as the model's lengths ([`crate::model::MAX_LENGTH`]).
pub const MAX_TARGET_COORDINATE: f64 = 1e6;

/// Every entry of a gain within [`MAX_GAIN`].
pub(super) fn check_gain_magnitude(
    what: &'static str,
    a: &[f64],
) -> Result<(), ControllerConfigError> {
    match a.iter().find(|v| v.abs() > MAX_GAIN) {
        Some(&value) => Err(ControllerConfigError::InvalidSetting {
            setting: what,
            value,
            reason: "a gain entry beyond 1e9 (N/m, N·m/rad, N·s/m, N·m·s/rad)",
        }),
        None => Ok(()),
    }
}

/// A task gain (`what`) must be r×r, within [`MAX_GAIN`] and symmetric positive definite.
fn check_task_gain(
    what: &'static str,
    k: &DMatrix<f64>,
    r: usize,
) -> Result<(), ControllerConfigError> {
    if k.nrows() != r || k.ncols() != r {
        let (rows, cols) = k.shape();
        return Err(ControllerConfigError::WrongSize { what, expected: r, rows, cols });
    }
    check_gain_magnitude(what, k.as_slice())?;
    if !is_spd(k) {
        return Err(ControllerConfigError::NotPositiveDefinite { what });
    }
    Ok(())
}

/// [`is_spd_in_place`] for a set-up matrix (allocates its work).
fn is_spd(m: &DMatrix<f64>) -> bool {
    let n = m.nrows();
    m.ncols() == n && is_spd_in_place(m.as_slice(), n, false, &mut vec![0.0; n * n])
}

/// Whether the symmetric `r×r` column-major `a` is positive definite (`semi`: positive
/// semi-definite to `1e-12·max|a|`), by a Cholesky factorisation in `work` (r·r); finite and
/// symmetric to `1e-12·max|a|`. Allocation-free (the real-time setters' check).
pub(super) fn is_spd_in_place(a: &[f64], r: usize, semi: bool, work: &mut [f64]) -> bool {
    if a.len() != r * r || a.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let scale = a.iter().fold(0.0_f64, |s, v| s.max(v.abs())).max(1e-300);
    for j in 0..r {
        for i in 0..r {
            if (a[j * r + i] - a[i * r + j]).abs() > 1e-12 * scale {
                return false;
            }
        }
    }
    let w = &mut work[..r * r];
    w.copy_from_slice(a);
    if semi {
        for j in 0..r {
            w[j * r + j] += 1e-12 * scale;
        }
    }
    cholesky_slice_in_place(w, r).is_ok()
}

/// A target of `task`'s length, finite, and valid for the task (a unit quaternion within
/// the task's tolerance).
/// An input vector of `expected` finite entries, named `input` in the error.
pub(super) fn check_vector(
    input: &'static str,
    v: &[f64],
    expected: usize,
) -> Result<(), ControlError> {
    if v.len() != expected {
        return Err(ControlError::WrongLength { input, expected, got: v.len() });
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(ControlError::NonFiniteInput { input });
    }
    Ok(())
}

/// The worst-case evaluation passes of one step under `settings` (the law's pass included):
/// the fixed point's cap plus one; Newton's `1 + (1 + MAX_HALVINGS)·steps` plus its
/// fall-back's.
pub(crate) fn worst_case_passes_of(settings: &ControllerSettings) -> usize {
    // Fixed N: N passes and the law's; tolerance mode: up to cap + 1 estimate passes, then
    // the law's own.
    let fixed_point = match settings.iterations {
        Iterations::Fixed(n) => n + 1,
        Iterations::Tolerance { max_iterations, .. } => max_iterations + 2,
    };
    match settings.estimator {
        Estimator::FixedPoint => fixed_point,
        Estimator::Newton { steps } => 1 + (1 + newton::MAX_HALVINGS) * steps + fixed_point,
    }
}

/// Fits the tolerance mode's cap into `pass_budget`, and refuses a fixed configuration
/// whose worst case exceeds it.
fn with_pass_budget(
    mut settings: ControllerSettings,
) -> Result<ControllerSettings, ControllerConfigError> {
    let Some(budget) = settings.pass_budget else { return Ok(settings) };
    let newton = match settings.estimator {
        Estimator::Newton { steps } => 1 + (1 + newton::MAX_HALVINGS) * steps,
        Estimator::FixedPoint => 0,
    };
    if let Iterations::Tolerance { max_iterations, .. } = &mut settings.iterations {
        // The iterations and the law's pass (and Newton's, before its fall-back).
        *max_iterations = (*max_iterations).min(budget.saturating_sub(newton + 2));
    }
    let worst = worst_case_passes_of(&settings);
    if worst > budget {
        return Err(ControllerConfigError::InvalidSetting {
            setting: "pass_budget",
            value: budget as f64,
            reason: "below the worst case of the iterations and Newton steps: lower them, or use \
                     tolerance mode (its cap is fitted to the budget)",
        });
    }
    Ok(settings)
}

/// Checks a target for `task`. `Ok(true)`: a pose target whose quaternion is within
/// [`QUATERNION_NORM_TOLERANCE`] of unit norm but not within the task's own 1e-6, to be
/// normalised before use.
pub(crate) fn check_target_for(task: &Task, target: &[f64]) -> Result<bool, ControlError> {
    let len = task.target_len();
    if target.len() != len {
        return Err(ControlError::WrongLength {
            input: "target",
            expected: len,
            got: target.len(),
        });
    }
    if target.iter().any(|v| !v.is_finite()) {
        return Err(ControlError::NonFiniteInput { input: "target" });
    }
    if let Some(&value) = target.iter().find(|v| v.abs() > MAX_TARGET_COORDINATE) {
        return Err(ControlError::TargetOutOfRange { value });
    }
    if task.target_is_valid(target) {
        return Ok(false);
    }
    if let Task::Pose(_) = task {
        let norm = target[3..7].iter().map(|v| v * v).sum::<f64>().sqrt();
        if (norm - 1.0).abs() <= QUATERNION_NORM_TOLERANCE {
            return Ok(true);
        }
        return Err(ControlError::NotUnitQuaternion { norm });
    }
    Err(ControlError::InvalidTarget)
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
        if let Task::Custom(custom) = &task {
            for (what, value, max) in
                [("dim", r, MAX_TASK_DIM), ("target_len", task.target_len(), MAX_TARGET_LEN)]
            {
                if value == 0 || value > max {
                    let task = custom.name();
                    return Err(ControllerConfigError::CustomTaskSize { task, what, value, max });
                }
            }
        }
        if let Some(k) = task.stiffness() {
            check_task_gain("task stiffness", &k, r)?;
        }
        check_task_gain("task damping", task.damping(), r)?;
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
        let settings = with_pass_budget(settings)?;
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
        let rigid_arm = rigid_arm::RigidArm::new(&model, task.frame());
        let planar = planar::PlanarPath::new(&model, &task);
        // The fastest evaluation that applies (the in-plane ones are the cheapest).
        let pass = match (planar.applies, planar.moved_applies, rigid_arm.applies()) {
            (true, true, _) => BasePass::PlanarRigidArm,
            (true, false, _) => BasePass::Planar,
            (false, _, true) => BasePass::RigidArm3d,
            (false, _, false) => BasePass::Direct3d,
        };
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
            newton: newton::NewtonWork::new(model.base_stiffness()),
            eval: TaskEvaluation::new(r, nv),
            law: law::Law::new(&model),
            law_evaluated: false,
            gravity_potential: 0.0,
            rigid_arm,
            planar,
            limiter: limiter::Limiter::new(n),
            pass,
            rt: realtime::RealtimeState::new(
                nv,
                m,
                n,
                r,
                task.target_len(),
                (settings.torque_output == TorqueOutput::WithoutFixedBaseGravity)
                    .then(|| Data::new(&model)),
            ),
            nullspace_spare: NullSpacePotential::diagonal(
                &vec![0.0; n],
                &vec![0.0; n],
                &vec![0.0; n],
            ),
            target_rate: vec![0.0; task.target_len()],
            target_acceleration: vec![0.0; task.target_len()],
            target_task_velocity: [0.0; MAX_TASK_DIM],
            target_task_acceleration: [0.0; MAX_TASK_DIM],
            stream: None,
            output: ControlOutput {
                tau: DVector::zeros(n),
                saturated: false,
                torque_limited: vec![false; n],
                rate_limited: vec![false; n],
                tau_gravity: DVector::zeros(n),
                tau_stiffness: DVector::zeros(n),
                tau_damping: DVector::zeros(n),
                tau_nullspace: DVector::zeros(n),
                tau_nullspace_projection: DVector::zeros(n),
                nullspace_regularised: false,
                tau_feedforward: DVector::zeros(n),
                nullspace_potential: 0.0,
                tau_fixed_base_gravity: DVector::zeros(n),
                base_estimate: DVector::zeros(m),
                base_next: DVector::zeros(m),
                task_error: DVector::zeros(r),
                target_near_half_turn: false,
                target_normalised: false,
                potential_v0: 0.0,
                task_potential: 0.0,
                diagnostics: EstimatorDiagnostics::default(),
            },
            #[cfg(debug_assertions)]
            shadow: pass::Shadow::requested()
                .then(|| Box::new(pass::Shadow::new(&model, task.dim()))),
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
    /// Also forgets the fault history (the next faulty cycle before a good one commands
    /// zero in the output convention; [`Controller::activate`] seeds it instead), the
    /// planar task's winding (its angle error is wrapped into (−π, π] again; see
    /// [`PlanarPoseTask`]), the fall-back state, any recovery blend, the rate differenced
    /// from the angles and a fixed-base gravity given for the next step. Gain and target
    /// blends in progress are finished: their goals take effect at once. The stored target
    /// stays. Allocation-free.
    pub fn reset(&mut self) {
        if let Task::Planar(task) = &mut self.task {
            task.angle_center = 0.0;
        }
        self.finish_blends();
        self.warm.fill(0.0);
        self.limiter.forget();
        self.rt.reset();
    }

    /// The tool pose at the last step's base point and angles, `f(x̄, θ)`, in task
    /// coordinates (`target_len` values, into `out`; planar x, y, angle; pose x, y, z, qw,
    /// qx, qy, qz; position x, y, z), in the model's root frame. Allocation-free (one
    /// forward kinematics).
    ///
    /// # Panics
    /// If `out` does not hold `target_len` values (a caller bug).
    pub fn tool_pose_at_estimate(&mut self, out: &mut [f64]) {
        let m = self.model.base_dof();
        let x = self.output.base_estimate.as_slice();
        self.q.as_mut_slice()[..m].copy_from_slice(x);
        forward_kinematics(&self.model, &mut self.data, &self.q);
        self.task.target_at(&self.data, out);
        self.law_evaluated = false;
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
        self.output.target_normalised = false;
        let base = base_deflection.map(|b| b.as_slice());
        let result = match self.law_step(dt, theta.as_slice(), theta_dot.as_slice(), target, base) {
            Ok(()) => {
                self.after_good_step(dt);
                Ok(())
            }
            Err(e) => {
                self.fault_step(dt, false);
                Err(e)
            }
        };
        self.rt.has_given_fixed_gravity = false;
        result.map(|()| &self.output)
    }

    /// The law at one sample into the stored output (before the limits, which the caller
    /// applies with the recovery blend). On error the output is not meaningful: the caller
    /// runs the fault policy.
    fn law_step(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_dot: &[f64],
        target: &[f64],
        base_deflection: Option<&[f64]>,
    ) -> Result<(), ControlError> {
        let normalise = self.check_inputs(theta, theta_dot, target, base_deflection)?;
        let mut normalised = [0.0; MAX_TARGET_LEN];
        let target = if normalise {
            // A near-unit quaternion (QUATERNION_NORM_TOLERANCE), normalised on the stack.
            let len = target.len();
            normalised[..len].copy_from_slice(target);
            setters::normalize_quaternion(&mut normalised[3..7]);
            self.output.target_normalised = true;
            &normalised[..len]
        } else {
            target
        };
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        self.q.as_mut_slice()[m..m + n].copy_from_slice(theta);
        let mut diag = EstimatorDiagnostics::default();
        // Whether the last evaluation is already the law's, at `self.x`.
        let mut evaluated = false;
        match (self.settings.variant, base_deflection) {
            (Variant::Reference, _) | (Variant::Ideal, None) => self.x.fill(0.0),
            (Variant::Ideal, Some(b)) => self.x.as_mut_slice().copy_from_slice(b),
            (Variant::Proposed, _) => {
                diag = self.estimate(target, EstimateFor::Law);
                evaluated = diag.status.estimated() && self.law_evaluated;
                if self.update_fallback(&diag, dt) {
                    evaluated = false;
                }
            }
        }
        if !evaluated {
            // Keep T(x̄) from the estimate: a re-evaluation at the same x gives the same.
            self.base_map(target, Evaluation::Law, Cycle::Alone);
            if self.settings.variant != Variant::Proposed {
                let step = self.k_distance(&self.x_new, &self.x);
                diag.residual = step;
                diag.status = EstimateStatus::NotEstimated;
                diag.converged = self.settings.variant == Variant::Ideal || m == 0;
            }
        }
        self.finish(theta_dot, target, &mut diag);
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
        if self.settings.torque_output == TorqueOutput::WithoutFixedBaseGravity {
            self.fixed_base_gravity(theta);
        }
        if self.settings.warm_start && self.settings.variant == Variant::Proposed {
            self.warm.copy_from(&self.output.base_estimate);
        }
        Ok(())
    }

    /// The continuous fall-back ([`fallback`]) after this cycle's estimate: whether it
    /// moved `self.x` away from the fresh estimate.
    #[inline]
    fn update_fallback(&mut self, diag: &EstimatorDiagnostics, dt: f64) -> bool {
        let failed =
            matches!(diag.status, EstimateStatus::NotContracting | EstimateStatus::NonFinite);
        if self.rt.fallback.idle(failed) {
            return false;
        }
        let settings = fallback::FallbackSettings {
            divergence_ratio: self.settings.divergence_ratio,
            hysteresis: self.settings.fallback_hysteresis,
            blend_time: self.settings.fallback_blend_time,
        };
        let last = &self.output.base_estimate;
        let contraction = diag.contraction_estimate;
        self.rt.fallback.update(&settings, failed, contraction, last, dt, &mut self.x)
    }

    /// `g_m(0, θ)`, the fixed-base arm's gravity torque, into the output (a pass on its own
    /// data, so the law's evaluation is untouched).
    fn fixed_base_gravity(&mut self, theta: &[f64]) {
        if self.rt.has_given_fixed_gravity {
            // The firmware's own (Controller::set_fixed_base_gravity).
            let o = self.output.tau_fixed_base_gravity.as_mut_slice();
            o.copy_from_slice(&self.rt.given_fixed_gravity);
            return;
        }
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
    ) -> Result<bool, ControlError> {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let check = check_vector;
        check("theta", theta, n)?;
        check("theta_dot", theta_dot, n)?;
        let normalise = self.check_target(target)?;
        if self.settings.variant == Variant::Ideal {
            let b = base_deflection.ok_or(ControlError::MissingBaseDeflection)?;
            check("base_deflection", b, m)?;
        }
        Ok(normalise)
    }

    /// The law at the last evaluation (at `self.x`, with `T(x)` in `x_new`) into the
    /// output, and the Jacobian's singularity proxy into `diag`.
    fn finish(&mut self, theta_dot: &[f64], target: &[f64], diag: &mut EstimatorDiagnostics) {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        let r = self.task.dim();
        if self.settings.feedforward != TargetFeedforward::None {
            self.task.target_velocity(
                target,
                &self.target_rate,
                &self.target_acceleration,
                &mut self.target_task_velocity[..r],
                &mut self.target_task_acceleration[..r],
            );
        }
        let point = law::LawPoint {
            base_estimate: self.x.as_slice(),
            base_next: self.x_new.as_slice(),
            base_stiffness: self.model.base_stiffness(),
            eval: &self.eval,
            gravity_torques: &self.data.gravity_torques.as_slice()[m..m + n],
            gravity_potential: self.gravity_potential,
            damping: self.task.damping(),
            theta: &self.q.as_slice()[m..m + n],
            theta_dot,
            nullspace: self.settings.nullspace.as_ref(),
            model: &self.model,
            feedforward: self.settings.feedforward,
            target_velocity: &self.target_task_velocity[..r],
            target_acceleration: &self.target_task_acceleration[..r],
        };
        let margin = self.law.evaluate(&point, &mut self.output);
        diag.jacobian_margin = margin;
        diag.singular_jacobian = r <= n && margin < self.settings.singularity_threshold;
    }
}
