//! The rigid-arm shortcut of an estimate pass ([`super::BasePass::RigidArm3d`]).
//!
//! Within a cycle every pass has the same θ; only x_b changes. When the base joints form
//! a chain from the root whose last body carries the whole arm and the task frame, a
//! change of x_b moves that body and everything on it as one rigid body, so a pass after
//! the cycle's first needs only the base chain's kinematics ([`RigidArm`]).

use nalgebra::{Matrix3, Vector3};

use super::pass::Evaluation;
use super::task::TaskPotential;
use super::Controller;
use crate::kinematics::joint_kinematics_prefix;
use crate::model::{JointKind, Model};

/// What an estimate pass at a new base deflection reuses from the first pass of the same
/// cycle (the same θ).
///
/// When the base joints form a chain from the root whose last body carries the whole arm
/// and the task frame, changing x_b moves that body and everything on it as one rigid
/// body, by `ΔT = T_b(x) T_b(x_ref)⁻¹` with `T_b` the world placement of the last base
/// body. A pass then needs only the base chain's kinematics: the task frame is moved by
/// ΔT, and the carried mass's world first moment by `ΔR h + M Δp`, instead of placing
/// every arm joint again. On bench_6p7 a pass drops from about 6,600 to 4,300
/// instructions (on the paper's model, in 3-D, from 2,400 to 1,500; a planar model with a
/// planar task takes the in-plane version of [`super::planar`] instead); the result
/// equals the direct evaluation to rounding (the tests compare both to 1e-12). Newton's
/// passes after its first use it too (every pass goes through [`Controller::base_forces`]).
#[derive(Clone, Debug)]
pub(crate) struct RigidArm {
    /// The model has that structure (and at least one base joint).
    applies: bool,
    /// The last base body (joint index m − 1).
    body: usize,
    /// World rotation and position (m) of the last base body at x_ref.
    rotation: Matrix3<f64>,
    position: Vector3<f64>,
    /// World rotation and position (m) of the task frame at x_ref.
    tool_rotation: Matrix3<f64>,
    tool_position: Vector3<f64>,
    /// Mass (kg) and world first moment `Σ mᵢcᵢ` (kg·m) at x_ref of the last base body
    /// and everything it carries.
    mass: f64,
    moment: Vector3<f64>,
    /// The arm columns of the task frame's Jacobian at x_ref (6 per arm DoF, linear rows
    /// first, world axes): they turn with ΔR.
    arm_jacobian: Vec<f64>,
    /// Per arm joint, `v` with `g_j = −gᵀv` at x_ref (`a × (h − pM)` over its subtree for
    /// revolute joints, `M a` for prismatic; kg·m², kg·m): at x, `g_j = −(ΔRᵀg)ᵀv`.
    arm_gravity: Vec<Vector3<f64>>,
}

impl RigidArm {
    /// Whether the model has the structure (and at least one base joint).
    pub(crate) fn applies(&self) -> bool {
        self.applies
    }

    /// The shortcut's buffers for `model` with the task frame `frame` (set-up; allocates).
    pub(crate) fn new(model: &Model, frame: usize) -> Self {
        let (m, nv) = (model.base_dof(), model.dof());
        let joints = model.joints();
        let chain = m >= 1
            && joints[0].parent.is_none()
            && (1..m).all(|i| joints[i].parent == Some(i - 1))
            && model.supports(m - 1, nv - 1);
        let carried = model.frames().get(frame).and_then(|f| f.parent).is_some_and(|b| b + 1 >= m);
        Self {
            applies: chain && carried,
            body: m.saturating_sub(1),
            rotation: Matrix3::identity(),
            position: Vector3::zeros(),
            tool_rotation: Matrix3::identity(),
            tool_position: Vector3::zeros(),
            mass: 0.0,
            moment: Vector3::zeros(),
            arm_jacobian: vec![0.0; 6 * (nv - m)],
            arm_gravity: vec![Vector3::zeros(); nv - m],
        }
    }
}

impl Controller {
    /// Records, after a direct pass that placed every joint, computed the gravity torques
    /// and every column of the frame Jacobian at the current `self.x`, what
    /// [`Controller::rigid_arm_forces`] reuses.
    pub(super) fn capture_rigid_arm(&mut self) {
        let (mv, d, f) = (&mut self.rigid_arm, &self.data, self.task.frame());
        let b = mv.body;
        mv.rotation = d.joint_rotations[b];
        mv.position = d.joint_positions[b];
        mv.tool_rotation = d.frame_rotations[f];
        mv.tool_position = d.frame_positions[f];
        mv.mass = d.subtree_masses[b];
        mv.moment = d.subtree_moments[b];
        let (m, nv) = (self.model.base_dof(), self.model.dof());
        for (j, v) in (m..nv).zip(mv.arm_gravity.iter_mut()) {
            let (mass, a) = (d.subtree_masses[j], d.joint_axes[j]);
            *v = match self.model.joints()[j].kind {
                JointKind::Revolute => {
                    a.cross(&(d.subtree_moments[j] - d.joint_positions[j] * mass))
                }
                JointKind::Prismatic => a * mass,
            };
        }
        mv.arm_jacobian.copy_from_slice(&d.jacobian.as_slice()[6 * m..6 * nv]);
    }

    /// A later pass of a cycle at `self.x` (in `self.q`) by the rigid-arm shortcut (needs
    /// [`Controller::capture_rigid_arm`] at the same θ): leaves `K_b T(x)` in `self.x_new`,
    /// and the base joints' subtree masses and first moments in `self.data` (what
    /// [`crate::gravity::gravity_hessian`] reads, for Newton). The law's pass is the law's
    /// evaluation too: the arm columns of the Jacobian, the arm's gravity torques and the
    /// gravity potential. Places only the base joints: the arm joints' placements and the
    /// bodies' first moments in `self.data` are left stale (the next cycle's first pass
    /// places everything again).
    pub(super) fn rigid_arm_forces(&mut self, target: &[f64], evaluation: Evaluation) {
        let law = evaluation == Evaluation::Law;
        let m = self.model.base_dof();
        joint_kinematics_prefix(&self.model, &mut self.data, &self.q, m);
        let (mv, d) = (&self.rigid_arm, &mut self.data);
        let b = mv.body;
        let delta_r = d.joint_rotations[b] * mv.rotation.transpose();
        let delta_p = d.joint_positions[b] - delta_r * mv.position;
        let f = self.task.frame();
        d.frame_rotations[f] = delta_r * mv.tool_rotation;
        d.frame_positions[f] = delta_r * mv.tool_position + delta_p;
        // g_b down the chain: the carried mass, then each lighter base body's own.
        let g = self.model.gravity();
        let (joints, bodies) = (self.model.joints(), self.model.bodies());
        let mut mass = mv.mass;
        let mut moment = delta_r * mv.moment + delta_p * mv.mass;
        for i in (0..m).rev() {
            let (r, p, a) = (d.joint_rotations[i], d.joint_positions[i], d.joint_axes[i]);
            if i < b {
                mass += bodies[i].mass;
                moment += (p + r * bodies[i].center_of_mass) * bodies[i].mass;
            }
            d.gravity_torques[i] = match joints[i].kind {
                JointKind::Revolute => -g.dot(&a.cross(&(moment - p * mass))),
                JointKind::Prismatic => -mass * g.dot(&a),
            };
            d.subtree_masses[i] = mass;
            d.subtree_moments[i] = moment;
        }
        // The base columns: every base joint carries the task frame (the chain ends in the
        // body that carries it), so each column is the joint's own, with no walk.
        let origin = d.frame_positions[f];
        let base_columns = d.jacobian.as_mut_slice()[..6 * m].chunks_exact_mut(6);
        for (i, col) in base_columns.enumerate() {
            let a = d.joint_axes[i];
            let lin = match joints[i].kind {
                JointKind::Revolute => a.cross(&(origin - d.joint_positions[i])),
                JointKind::Prismatic => a,
            };
            let ang = if joints[i].kind == JointKind::Revolute { a } else { Vector3::zeros() };
            col.copy_from_slice(&[lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]);
        }
        let nv = self.model.dof();
        if law {
            // The arm's columns and gravity torques turn with ΔR; V_g = −gᵀΣmc.
            let columns = d.jacobian.as_mut_slice()[6 * m..6 * nv].chunks_exact_mut(6);
            for (col, reference) in columns.zip(mv.arm_jacobian.chunks_exact(6)) {
                let lin = delta_r * Vector3::new(reference[0], reference[1], reference[2]);
                let ang = delta_r * Vector3::new(reference[3], reference[4], reference[5]);
                col.copy_from_slice(&[lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]);
            }
            let g_ref = delta_r.transpose() * g;
            for (t, v) in d.gravity_torques.as_mut_slice()[m..nv].iter_mut().zip(&mv.arm_gravity) {
                *t = -g_ref.dot(v);
            }
            self.gravity_potential = -g.dot(&moment);
        }
        let columns = if law { nv } else { m };
        self.task.evaluate_columns(&self.data, target, &mut self.eval, columns);
        for i in 0..m {
            self.x_new[i] = self.eval.gradient[i] - self.data.gravity_torques[i];
        }
    }
}
