//! One evaluation of the fixed-point map `T(x, θ)` at a base deflection — a *pass* — and
//! the one place that decides how a pass is computed.
//!
//! A pass at `x` (in the controller's `x`, with θ already in its `q`) leaves
//! `K_b T(x) = (∂V_c/∂x_b)ᵀ − g_b` (N·m, N) in `x_new`, the task evaluation in `eval` and
//! the gravity torques in `data`; [`Controller::base_map`] then solves with `K_b` for
//! `T(x)` itself. What a pass computes is an [`Evaluation`] (what `T` needs, or the law's
//! full evaluation); where it stands in the cycle is a [`Cycle`] (the first pass at a
//! new θ records what the later ones reuse). *How* it is computed is the controller's
//! [`BasePass`], chosen once in [`Controller::new`] from the model's structure and the
//! task: the general 3-D evaluation, the rigid-arm shortcut ([`super::rigid_arm`]) and
//! their in-plane versions ([`super::planar`]). They agree to rounding: the shadow test
//! (`tests/integration/shadow.rs`) compares each with [`BasePass::Direct3d`] at random
//! states of every shipped model, and a debug build can check every pass of a whole
//! simulation the same way ([`Controller::enable_shadow_check`]).

use super::task::{Task, TaskEvaluation, TaskPotential};
use super::{Controller, ControllerConfigError};
use crate::data::Data;
use crate::gravity::{gravity_torques, potential_energy};
use crate::jacobian::frame_jacobian_columns;
use crate::kinematics::{joint_kinematics, update_frame_placement};
use crate::model::Model;
use nalgebra::DVector;

/// How a controller evaluates `T(x, θ)`: chosen once, at construction, as the fastest
/// that applies to the model and task; [`Controller::set_base_pass`] picks another (for
/// comparison or testing). All give the same torques to rounding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum BasePass {
    /// The general evaluation: every pass places every joint in 3-D, computes the frame
    /// Jacobian, the gravity torques and the task potential. Applies to every model.
    Direct3d,
    /// The first pass of a cycle direct, the later ones by the rigid-arm shortcut: only
    /// the base joints are placed and the arm, carried by the last base body, is moved
    /// as one rigid body. Needs the base joints to form a chain from the root whose last
    /// body carries the arm and the task frame.
    RigidArm3d,
    /// Every pass in the plane, from in-plane placements (one `sin_cos` per revolute
    /// joint, no 3×3 products). Needs a planar model and a planar task in its plane.
    Planar,
    /// In the plane, with the rigid-arm shortcut after a cycle's first pass. Needs both.
    PlanarRigidArm,
}

impl BasePass {
    /// Every pass, in the order of [`BasePass::name`].
    pub const ALL: [BasePass; 4] =
        [BasePass::Direct3d, BasePass::RigidArm3d, BasePass::Planar, BasePass::PlanarRigidArm];

    /// `direct_3d`, `rigid_arm_3d`, `planar` or `planar_rigid_arm`.
    pub fn name(&self) -> &'static str {
        match self {
            BasePass::Direct3d => "direct_3d",
            BasePass::RigidArm3d => "rigid_arm_3d",
            BasePass::Planar => "planar",
            BasePass::PlanarRigidArm => "planar_rigid_arm",
        }
    }

    /// The pass named `name` ([`BasePass::name`]), or `None`.
    pub fn from_name(name: &str) -> Option<Self> {
        BasePass::ALL.into_iter().find(|p| p.name() == name)
    }

    /// [`BasePass::from_name`] with an error that lists the names, for front ends.
    pub fn parse(name: &str) -> Result<Self, UnknownBasePass> {
        BasePass::from_name(name).ok_or_else(|| UnknownBasePass { name: name.to_string() })
    }

    /// Whether the pass works in the model's plane (Newton's Hessian then takes the
    /// in-plane formulas too).
    pub fn in_plane(&self) -> bool {
        matches!(self, BasePass::Planar | BasePass::PlanarRigidArm)
    }
}

/// A name that is no [`BasePass`] ([`BasePass::parse`]); the message lists the names.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("`{name}` is not {}", pass_names())]
pub struct UnknownBasePass {
    /// The name given.
    pub name: String,
}

/// `direct_3d, rigid_arm_3d, planar or planar_rigid_arm`, from [`BasePass::ALL`].
fn pass_names() -> String {
    let names = BasePass::ALL.map(|p| p.name());
    let (last, rest) = names.split_last().unwrap_or((&"", &[]));
    format!("{} or {last}", rest.join(", "))
}

/// What a pass computes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Evaluation {
    /// What `T(x)` needs: the base columns of the task Jacobian and gradient and the base
    /// joints' gravity torques (an estimate pass).
    Estimate,
    /// The law's evaluation: every column, every gravity torque and `V_g`.
    Law,
}

/// Where a pass stands in its cycle (one θ).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Cycle {
    /// A pass on its own (a re-evaluation at a point, a public map): computed directly,
    /// recording nothing.
    Alone,
    /// The first pass at a new θ: computed directly, recording what later passes reuse.
    First,
    /// A later pass at the same θ: by the rigid-arm shortcut when the pass has one.
    Later,
}

/// The direct 3-D pass on its own parts: places the joints at `q`, the task frame, its
/// Jacobian (every column when `all_columns`, else those `evaluation` needs), the gravity
/// torques and the task; writes `K_b T(x)` (N·m, N) into `forces` (m) and returns `V_g`
/// (J) for the law's evaluation (0 otherwise).
#[allow(clippy::too_many_arguments)]
pub(super) fn direct_pass(
    model: &Model,
    data: &mut Data,
    task: &Task,
    q: &DVector<f64>,
    target: &[f64],
    eval: &mut TaskEvaluation,
    evaluation: Evaluation,
    all_columns: bool,
    forces: &mut [f64],
) -> f64 {
    let m = model.base_dof();
    let columns = if evaluation == Evaluation::Law { model.dof() } else { m };
    joint_kinematics(model, data, q);
    let frame = task.frame();
    update_frame_placement(model, data, frame);
    frame_jacobian_columns(model, data, frame, if all_columns { model.dof() } else { columns });
    gravity_torques(model, data);
    task.evaluate_columns(data, target, eval, columns);
    for i in 0..m {
        forces[i] = eval.gradient[i] - data.gravity_torques[i];
    }
    if evaluation == Evaluation::Law {
        potential_energy(model, data)
    } else {
        0.0
    }
}

impl Controller {
    /// The pass `self.pass` at `self.x`: leaves `K_b T(x)` in `self.x_new` (the one
    /// dispatch site of the evaluation strategies).
    pub(super) fn base_forces(&mut self, target: &[f64], evaluation: Evaluation, cycle: Cycle) {
        let m = self.model.base_dof();
        self.q.rows_mut(0, m).copy_from(&self.x);
        let law = evaluation == Evaluation::Law;
        match (self.pass, cycle) {
            (BasePass::Direct3d, _) | (BasePass::RigidArm3d, Cycle::Alone) => {
                self.direct_forces(target, evaluation, Cycle::Alone)
            }
            (BasePass::RigidArm3d, Cycle::First) => {
                self.direct_forces(target, evaluation, Cycle::First);
                self.capture_rigid_arm();
            }
            (BasePass::RigidArm3d, Cycle::Later) => self.rigid_arm_forces(target, evaluation),
            (BasePass::Planar, _) | (BasePass::PlanarRigidArm, Cycle::Alone) => {
                self.planar_forces(target, evaluation, Cycle::Alone)
            }
            (BasePass::PlanarRigidArm, Cycle::First) => {
                self.planar_forces(target, evaluation, Cycle::First)
            }
            (BasePass::PlanarRigidArm, Cycle::Later) => {
                self.planar_rigid_arm_forces(target, evaluation)
            }
        }
        self.law_evaluated = law;
        #[cfg(debug_assertions)]
        self.shadow_check(target, evaluation);
    }

    /// [`Controller::base_forces`], then the solve with `K_b`: `T(x)` in `self.x_new`.
    pub(super) fn base_map(&mut self, target: &[f64], evaluation: Evaluation, cycle: Cycle) {
        self.base_forces(target, evaluation, cycle);
        self.solve_base_stiffness();
    }

    /// The direct pass into the controller's own buffers; the first of a cycle computes
    /// every Jacobian column (what the rigid-arm shortcut records).
    pub(super) fn direct_forces(&mut self, target: &[f64], evaluation: Evaluation, cycle: Cycle) {
        let m = self.model.base_dof();
        let potential = direct_pass(
            &self.model,
            &mut self.data,
            &self.task,
            &self.q,
            target,
            &mut self.eval,
            evaluation,
            cycle == Cycle::First,
            &mut self.x_new.as_mut_slice()[..m],
        );
        if evaluation == Evaluation::Law {
            self.gravity_potential = potential;
        }
    }

    /// `self.x_new ← K_b⁻¹ self.x_new`.
    pub(super) fn solve_base_stiffness(&mut self) {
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

    /// The evaluation strategy in use.
    pub fn base_pass(&self) -> BasePass {
        self.pass
    }

    /// Evaluates with `pass` from now on (the default is the fastest that applies, chosen
    /// in [`Controller::new`]); the torques agree to rounding. Set-up use (it allocates the
    /// list of applicable passes): call it between cycles (every cycle's first pass records afresh what its later passes reuse).
    ///
    /// # Errors
    /// [`ControllerConfigError::PassDoesNotApply`] when `pass` does not apply to this model
    /// and task (see each [`BasePass`] variant; [`Controller::applicable_passes`]);
    /// [`BasePass::Direct3d`] always applies.
    pub fn set_base_pass(&mut self, pass: BasePass) -> Result<(), ControllerConfigError> {
        let applicable = self.applicable_passes();
        if !applicable.contains(&pass) {
            let names: Vec<&str> = applicable.iter().map(BasePass::name).collect();
            return Err(ControllerConfigError::PassDoesNotApply {
                pass: pass.name(),
                applicable: names.join(", "),
            });
        }
        self.pass = pass;
        Ok(())
    }

    /// The passes that apply to this model and task, [`BasePass::Direct3d`] first and the
    /// default ([`Controller::new`]'s choice) last (allocates: set-up use).
    pub fn applicable_passes(&self) -> Vec<BasePass> {
        let mut passes = vec![BasePass::Direct3d];
        if self.rigid_arm.applies() {
            passes.push(BasePass::RigidArm3d);
        }
        if self.planar.applies {
            passes.push(BasePass::Planar);
            if self.planar.moved_applies {
                passes.push(BasePass::PlanarRigidArm);
            }
        }
        passes
    }

    /// Whether the shadow check runs on this controller's passes
    /// ([`Controller::enable_shadow_check`], or [`SHADOW_CHECK_VARIABLE`] at construction in
    /// a debug build); always `false` in a release build.
    pub fn shadow_check_enabled(&self) -> bool {
        #[cfg(debug_assertions)]
        return self.shadow.is_some();
        #[cfg(not(debug_assertions))]
        false
    }

    /// Turns on the shadow check (a testing aid that panics inside the step on a
    /// disagreement — the one exception to the step's no-panic rule): every later pass
    /// that is not [`BasePass::Direct3d`] is
    /// repeated by the direct pass on a separate [`Data`], and the two must agree
    /// (`K_b T(x)`, and for the law's pass the task error, potential, Jacobian, gradient,
    /// gravity torques and `V_g`) to `1e-9` relative to each quantity's size (and to the
    /// angles' size beyond 1 rad), else the step panics with both values and q. A testing aid: it doubles a pass's cost. Setting the
    /// environment variable `FLEXBASE_SHADOW_CHECK=1` turns it on for every controller a
    /// debug-build process constructs (the simulator's, the CLI's).
    ///
    /// # Errors
    /// [`ControllerConfigError::ShadowCheckNeedsDebugBuild`] in a release build, where the
    /// check is compiled out.
    pub fn enable_shadow_check(&mut self) -> Result<(), ControllerConfigError> {
        #[cfg(debug_assertions)]
        {
            self.shadow = Some(Box::new(Shadow::new(&self.model, self.task.dim())));
            Ok(())
        }
        #[cfg(not(debug_assertions))]
        Err(ControllerConfigError::ShadowCheckNeedsDebugBuild)
    }
}

/// The direct pass's own buffers for the shadow check (debug builds).
#[cfg(debug_assertions)]
#[derive(Clone, Debug)]
pub(super) struct Shadow {
    data: Data,
    eval: TaskEvaluation,
    forces: Vec<f64>,
}

#[cfg(debug_assertions)]
impl Shadow {
    pub(super) fn new(model: &Model, r: usize) -> Self {
        Self {
            data: Data::new(model),
            eval: TaskEvaluation::new(r, model.dof()),
            forces: vec![0.0; model.base_dof()],
        }
    }

    /// Whether the environment asks for the check (read at construction).
    pub(super) fn requested() -> bool {
        shadow_check_requested()
    }
}

/// The environment variable that turns the shadow check on
/// ([`Controller::enable_shadow_check`]) for every controller a debug-build process
/// constructs, when set to `1`.
pub const SHADOW_CHECK_VARIABLE: &str = "FLEXBASE_SHADOW_CHECK";

/// Whether this build of the library compiles the shadow check (debug assertions on in
/// this crate, whatever the caller's profile). Without it [`SHADOW_CHECK_VARIABLE`] is
/// ignored: a front end that must not run unchecked when asked (the CLI) refuses it.
pub const SHADOW_CHECK_COMPILED: bool = cfg!(debug_assertions);

/// Whether the environment asks for the shadow check ([`SHADOW_CHECK_VARIABLE`] `= 1`), in
/// any build; it takes effect only where [`SHADOW_CHECK_COMPILED`].
pub fn shadow_check_requested() -> bool {
    std::env::var_os(SHADOW_CHECK_VARIABLE).is_some_and(|v| v == "1")
}

/// Panics when `a` and `b` differ by more than `1e-9` of their size (min 1) times the
/// size of the angles, `max(1, |q|∞)`: the in-plane passes add a chain's joint angles
/// before one sine, the 3-D pass composes one rotation per joint, so at angles of size
/// |q| they differ by about `ε|q|` (at θ = 10³⁰⁰ rad, a finite but meaningless input,
/// entirely).
#[cfg(debug_assertions)]
#[track_caller]
fn agree(pass: BasePass, q: &DVector<f64>, what: &str, a: &[f64], b: &[f64]) {
    // The size of the finite values; a non-finite value must be matched exactly (NaN by
    // NaN, ±∞ by the same ±∞), else it is a disagreement (f64::max would skip a NaN).
    let scale = a.iter().chain(b).filter(|v| v.is_finite()).fold(1.0_f64, |s, v| s.max(v.abs()));
    let angles = q.iter().fold(1.0_f64, |s, v| s.max(v.abs()));
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| match (x.is_finite(), y.is_finite()) {
            (true, true) => (x - y).abs(),
            (false, false) if x == y || (x.is_nan() && y.is_nan()) => 0.0,
            _ => f64::INFINITY,
        })
        .fold(0.0, f64::max);
    assert!(
        worst <= 1e-9 * scale * angles,
        "shadow check: the {} pass's {what} differs from the direct pass's by {worst:e} \
         (scale {scale:e}) at q = {:?}:\n  {}: {a:?}\n  direct_3d: {b:?}",
        pass.name(),
        q.as_slice(),
        pass.name()
    );
}

#[cfg(debug_assertions)]
impl Controller {
    /// The shadow check after a pass (see [`Controller::enable_shadow_check`]).
    fn shadow_check(&mut self, target: &[f64], evaluation: Evaluation) {
        let Some(shadow) = self.shadow.as_deref_mut() else { return };
        if self.pass == BasePass::Direct3d {
            return;
        }
        let (m, nv, r) = (self.model.base_dof(), self.model.dof(), self.task.dim());
        let potential = direct_pass(
            &self.model,
            &mut shadow.data,
            &self.task,
            &self.q,
            target,
            &mut shadow.eval,
            evaluation,
            false,
            &mut shadow.forces,
        );
        let pass = self.pass;
        agree(pass, &self.q, "K_b T(x)", &self.x_new.as_slice()[..m], &shadow.forces);
        let columns = if evaluation == Evaluation::Law { nv } else { m };
        let (ours, theirs) = (&self.eval, &shadow.eval);
        agree(pass, &self.q, "task error", ours.error.as_slice(), theirs.error.as_slice());
        agree(
            pass,
            &self.q,
            "task Jacobian",
            &ours.jacobian.as_slice()[..r * columns],
            &theirs.jacobian.as_slice()[..r * columns],
        );
        agree(
            pass,
            &self.q,
            "task gradient",
            &ours.gradient.as_slice()[..columns],
            &theirs.gradient.as_slice()[..columns],
        );
        agree(
            pass,
            &self.q,
            "gravity torques",
            &self.data.gravity_torques.as_slice()[..columns],
            &shadow.data.gravity_torques.as_slice()[..columns],
        );
        if evaluation == Evaluation::Law {
            agree(pass, &self.q, "task potential", &[ours.potential], &[theirs.potential]);
            agree(pass, &self.q, "V_g", &[self.gravity_potential], &[potential]);
        }
    }
}
