//! The controller's evaluations in the plane, for a planar model with a planar task in
//! the model's plane.
//!
//! When the model is planar ([`crate::Model::plane_normal`]) and the task is a
//! [`PlanarPoseTask`] whose axes `u`, `w` span the model's plane, everything an estimate
//! pass and the law read is a function of the in-plane placements: each body's angle φ
//! about the normal n, its joint origin and centre of mass in the plane. They come from
//! `q` alone with one `sin_cos` per revolute joint (the placements of the planar ABA,
//! [`crate::dynamics::planar_aba`]), and with them, in plane coordinates `(e1, e2)` and
//! `J (x, y) = (−y, x)` (a quarter turn about n):
//!
//! - gravity torques `g_c = −σ_c (h_c − M_c p_c) × g` for a revolute joint (σ_c its axis
//!   sign, `h_c`, `M_c` its subtree's first moment and mass, `a × b = a₁b₂ − a₂b₁`) and
//!   `−M_c gᵀs_c` for a prismatic one (axis `s_c`): the normal part of gravity does no
//!   work in the plane;
//! - the task frame's Jacobian columns, linear `σ_c J (p_t − p_c)` or `s_c`, and for the
//!   angle row `dφ/dq_c = ±σ_c` (sign `(u × w)ᵀn`): the general formula
//!   `ωᵀ(r × (a w − b u))/(a² + b²)` reduces to it exactly in the plane;
//! - the task error from the frame's position `p_b + Rot(φ_b) o` and reference axis
//!   `Rot(φ_b) r₀`, with the same `atan2` and wrapping as [`PlanarPoseTask`];
//! - `V_g = −gᵀΣmᵢcᵢ`, whose out-of-plane part is a constant.
//!
//! No 3-D joint kinematics, no 3×3 products. When the base joints form a chain from the
//! root whose last body carries the arm and the task frame, the passes after a cycle's
//! first take the rigid-arm shortcut of [`super::rigid_arm::RigidArm`] in the plane:
//! they place only the base joints and turn the carried quantities by the base body's
//! change of angle. On the paper's model an estimate pass costs about 1,200 instructions
//! directly and 300 by the shortcut, against 2,400 and 1,450 in 3-D. The results equal the 3-D evaluation to round-off (the tests
//! compare both on random planar chains and trees to 1e-12). Newton's Hessian has its
//! in-plane version too ([`super::Controller::planar_base_hessian`]).

use nalgebra::{DVector, Vector2, Vector3};

use crate::controller::pass::{Cycle, Evaluation};
use crate::controller::task::{PlanarPoseTask, Task, TaskEvaluation};
use crate::data::Data;
use crate::dynamics::planar_aba::place_in_plane_prefix;
use crate::kinematics::forward_kinematics;
use crate::model::{Model, PlaneHint};

/// Tolerance on `|uᵀn|`, `|wᵀn|` for the task's axes to be taken as in the model's plane
/// (the planarity test's own tolerance).
const IN_PLANE_TOLERANCE: f64 = crate::model::PLANAR_TOLERANCE;

/// What the in-plane evaluation needs beyond the model's [`crate::model::PlaneHint`].
#[derive(Clone, Debug)]
pub(crate) struct PlanarPath {
    /// The model is planar and the task is planar in its plane (else the rest is unused).
    pub(crate) applies: bool,
    /// The passes after a cycle's first may take the rigid-arm shortcut: the base joints
    /// form a chain from the root whose last body carries the arm and the task frame.
    pub(crate) moved_applies: bool,
    /// The body (joint index) that carries the task frame.
    body: usize,
    /// The task frame's origin relative to its body's origin, in the plane at q = 0 (m).
    offset: Vector2<f64>,
    /// The task's reference axis `R a` in the plane at q = 0 (unit if in the plane).
    axis: Vector2<f64>,
    /// The task axes u, w in plane coordinates: task coordinate k of a world vector in
    /// the plane is `task[k]ᵀ(e1ᵀv, e2ᵀv)`.
    task: [Vector2<f64>; 2],
    /// `(u × w)ᵀn` = ±1: the task angle turns by this per unit body angle about n.
    turn_sign: f64,
    /// Per joint: whether it moves the task frame.
    supports: Vec<bool>,
    /// Per joint: the mass of its subtree (kg).
    subtree_masses: Vec<f64>,
    /// Per joint: the first moment `Σ mᵢcᵢ` of its subtree in the plane (kg·m), a work
    /// buffer.
    moments: Vec<Vector2<f64>>,
    /// Gravity in the plane (m/s²).
    gravity: Vector2<f64>,
    /// The constant part of `V_g`: `−(gᵀn) Σ mᵢ nᵀcᵢ` (J).
    potential_offset: f64,
    /// The task frame's origin in the plane at the last pass (m).
    tool: Vector2<f64>,
    /// What the shortcut passes reuse from the cycle's first pass (at `x_ref`).
    reference: MovedReference,
}

/// The first pass's quantities that the shortcut turns with the last base body (all in
/// plane coordinates).
#[derive(Clone, Debug, Default)]
struct MovedReference {
    /// `(cos φ, sin φ)`, angle φ (rad) and origin (m) of the last base body.
    turn: Vector2<f64>,
    angle: f64,
    position: Vector2<f64>,
    /// The task frame's origin (m), its reference axis, and the task angle `atan2` (rad).
    tool: Vector2<f64>,
    axis: Vector2<f64>,
    tool_angle: f64,
    /// First moment (kg·m) of the last base body's subtree.
    moment: Vector2<f64>,
    /// Per arm joint: the linear velocity of the task frame's origin per unit joint rate
    /// (m/rad, 1), and the task angle's (±σ or 0).
    arm_columns: Vec<(Vector2<f64>, f64)>,
    /// Per arm joint: `h − M p` (revolute, kg·m) or `M s` (prismatic, kg), with which
    /// `g_j = −σ (h − M p) × g` or `−gᵀ(M s)`; at x they turn with the base body.
    arm_gravity: Vec<Vector2<f64>>,
}

impl PlanarPath {
    /// The path for `model` and `task` (set-up; allocates).
    pub(crate) fn new(model: &Model, task: &Task) -> Self {
        let (m, nv) = (model.base_dof(), model.dof());
        let mut path = Self {
            applies: false,
            moved_applies: false,
            body: 0,
            offset: Vector2::zeros(),
            axis: Vector2::zeros(),
            task: [Vector2::zeros(); 2],
            turn_sign: 1.0,
            supports: vec![false; nv],
            subtree_masses: vec![0.0; nv],
            moments: vec![Vector2::zeros(); nv],
            gravity: Vector2::zeros(),
            potential_offset: 0.0,
            tool: Vector2::zeros(),
            reference: MovedReference {
                arm_columns: vec![(Vector2::zeros(), 0.0); nv - m],
                arm_gravity: vec![Vector2::zeros(); nv - m],
                ..Default::default()
            },
        };
        let (Some(plane), Task::Planar(planar)) = (model.hints().plane.as_ref(), task) else {
            return path;
        };
        let Some(body) = model.frames().get(planar.frame).and_then(|f| f.parent) else {
            return path;
        };
        let n = plane.normal;
        let PlanarPoseTask { axis_u: u, axis_w: w, .. } = planar;
        if u.dot(&n).abs() > IN_PLANE_TOLERANCE || w.dot(&n).abs() > IN_PLANE_TOLERANCE {
            return path;
        }
        let [e1, e2] = plane.in_plane;
        let project = |v: &Vector3<f64>| Vector2::new(e1.dot(v), e2.dot(v));
        // The placements at q = 0, where every body's angle is 0.
        let mut data = Data::new(model);
        forward_kinematics(model, &mut data, &DVector::zeros(nv));
        let f = planar.frame;
        path.body = body;
        path.offset = project(&(data.frame_positions[f] - data.joint_positions[body]));
        path.axis = project(&(data.frame_rotations[f] * planar.tool_axis));
        path.task = [project(u), project(w)];
        path.turn_sign = u.cross(w).dot(&n).signum();
        let g = model.gravity();
        path.gravity = project(&g);
        let bodies = model.bodies();
        let mut normal_moment = 0.0;
        for i in 0..nv {
            path.supports[i] = model.supports(i, body);
            let c = data.joint_positions[i] + data.joint_rotations[i] * bodies[i].center_of_mass;
            normal_moment += bodies[i].mass * n.dot(&c);
        }
        path.potential_offset = -g.dot(&n) * normal_moment;
        let joints = model.joints();
        for i in (0..nv).rev() {
            path.subtree_masses[i] += bodies[i].mass;
            if let Some(p) = joints[i].parent {
                path.subtree_masses[p] += path.subtree_masses[i];
            }
        }
        path.moved_applies = m >= 1
            && joints[0].parent.is_none()
            && (1..m).all(|i| joints[i].parent == Some(i - 1))
            && model.supports(m - 1, nv - 1)
            && body + 1 >= m;
        path.applies = true;
        path
    }
}

impl PlanarPath {
    /// The task error (m, m, rad) at the in-plane placements in `data.aba.planar` (those
    /// [`crate::aba_accelerations`] leaves for this path's model), as
    /// [`PlanarPoseTask`] computes it from the 3-D placements. Needs `applies`.
    /// `center` is the task's [`PlanarPoseTask::angle_center`].
    pub(crate) fn task_error(&self, data: &Data, target: &[f64], center: f64, error: &mut [f64]) {
        let carrier = &data.aba.planar.joints[self.body];
        let tool = carrier.position + rotate(carrier.turn, &self.offset);
        let r = rotate(carrier.turn, &self.axis);
        let angle = crate::math::atan2(self.task[1].dot(&r), self.task[0].dot(&r));
        write_error(&self.task, &tool, angle, center, target, error);
    }
}

/// The model's plane and the planar task, which [`PlanarPath::applies`] guarantees (both
/// are fixed at construction). `None` cannot happen then; the callers still take the 3-D
/// path on it rather than panic inside a control step.
#[inline(always)]
fn planar_parts<'a>(
    model: &'a Model,
    task: &'a Task,
) -> Option<(&'a PlaneHint, &'a PlanarPoseTask)> {
    match (model.hints().plane.as_ref(), task) {
        (Some(plane), Task::Planar(task)) => Some((plane, task)),
        _ => None,
    }
}

/// `(cos φ, sin φ)` turning `v` by φ.
#[inline(always)]
fn rotate(turn: Vector2<f64>, v: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(turn.x * v.x - turn.y * v.y, turn.y * v.x + turn.x * v.y)
}

/// `a × b = a₁b₂ − a₂b₁`.
#[inline(always)]
fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// The task error `(uᵀp − x₀, wᵀp − y₀, angle − φ₀ wrapped into (c − π, c + π])` of a task
/// frame at `tool` with task angle `angle` and wrap centre `center` (as [`PlanarPoseTask`]
/// computes it).
#[inline(always)]
fn write_error(
    task: &[Vector2<f64>; 2],
    tool: &Vector2<f64>,
    angle: f64,
    center: f64,
    target: &[f64],
    error: &mut [f64],
) {
    error[0] = task[0].dot(tool) - target[0];
    error[1] = task[1].dot(tool) - target[1];
    error[2] = super::task::wrap_angle_about(angle - target[2], center);
}

/// One task Jacobian column (rows u, w, angle) of a plane velocity `lin` and angle rate.
#[inline(always)]
fn write_column(task: &[Vector2<f64>; 2], lin: &Vector2<f64>, ang: f64, col: &mut [f64]) {
    col[0] = task[0].dot(lin);
    col[1] = task[1].dot(lin);
    col[2] = ang;
}

/// For `V_c = ½ eᵀKe` with r = 3: the gradient `JᵀKe` over the first `columns` DoF and,
/// with `full`, the potential (from the same Ke).
#[inline(always)]
fn planar_gradient(k: &[f64], eval: &mut TaskEvaluation, columns: usize, full: bool) {
    let (k, e) = (&k[..9], &eval.error.as_slice()[..3]);
    let ke = [
        k[0] * e[0] + k[3] * e[1] + k[6] * e[2],
        k[1] * e[0] + k[4] * e[1] + k[7] * e[2],
        k[2] * e[0] + k[5] * e[1] + k[8] * e[2],
    ];
    let jac = &eval.jacobian.as_slice()[..3 * columns];
    let gradient = &mut eval.gradient.as_mut_slice()[..columns];
    for (g, col) in gradient.iter_mut().zip(jac.chunks_exact(3)) {
        *g = col[0] * ke[0] + col[1] * ke[1] + col[2] * ke[2];
    }
    if full {
        eval.potential = 0.5 * (e[0] * ke[0] + e[1] * ke[1] + e[2] * ke[2]);
    }
}

impl super::Controller {
    /// A pass ([`super::BasePass::Planar`], and the first of a cycle for
    /// [`super::BasePass::PlanarRigidArm`]) at `self.x` (in `self.q`) in the plane
    /// ([`PlanarPath`]; needs `self.planar.applies`): leaves `K_b T(x)` in `self.x_new`,
    /// the task evaluation in `self.eval` (Jacobian and gradient columns of the base, or
    /// of every DoF for the law's pass), the gravity torques of the same DoF in
    /// `self.data.gravity_torques` and, for the law's pass, `V_g` in
    /// `self.gravity_potential`. The 3-D placements in `self.data` are left as they were.
    /// The first pass of a cycle (needs `moved_applies`) also records what
    /// [`super::Controller::planar_rigid_arm_forces`] reuses.
    pub(super) fn planar_forces(&mut self, target: &[f64], evaluation: Evaluation, cycle: Cycle) {
        let Some((plane, task)) = planar_parts(&self.model, &self.task) else {
            return self.direct_forces(target, evaluation, cycle);
        };
        let (law, capture) = (evaluation == Evaluation::Law, cycle == Cycle::First);
        let (m, nv) = (self.model.base_dof(), self.model.dof());
        place_in_plane_prefix(plane, &mut self.data, &self.q, nv);
        let path = &mut self.planar;
        let joints = &plane.joints[..nv];
        let work = &self.data.aba.planar.joints[..nv];
        let masses = &path.subtree_masses[..nv];
        let moments = &mut path.moments[..nv];
        // Subtree first moments, leaves first (DoF are numbered parents first).
        let mut total = Vector2::zeros();
        for i in 0..nv {
            moments[i] = work[i].center_of_mass * joints[i].mass;
        }
        for i in (0..nv).rev() {
            match joints[i].parent {
                Some(p) => {
                    let h = moments[i];
                    moments[p] += h;
                }
                None => total += moments[i],
            }
        }
        let columns = if law { nv } else { m };
        let g = path.gravity;
        let torques = &mut self.data.gravity_torques.as_mut_slice()[..columns];
        for (i, t) in torques.iter_mut().enumerate() {
            let w = &work[i];
            *t = if joints[i].revolute {
                -joints[i].axis_sign * cross(&(moments[i] - w.position * masses[i]), &g)
            } else {
                -masses[i] * g.dot(&w.slide)
            };
        }
        // The task frame, its angle (as PlanarPoseTask::evaluate_columns) and Jacobian.
        let carrier = &work[path.body];
        let tool = carrier.position + rotate(carrier.turn, &path.offset);
        let r = rotate(carrier.turn, &path.axis);
        let [tu, tw] = path.task;
        let tool_angle = crate::math::atan2(tw.dot(&r), tu.dot(&r));
        path.tool = tool;
        let jacobian = &mut self.eval.jacobian.as_mut_slice()[..3 * nv];
        let wanted = if capture { nv } else { columns };
        for c in 0..wanted {
            let (lin, ang) = if !path.supports[c] {
                (Vector2::zeros(), 0.0)
            } else if joints[c].revolute {
                let s = joints[c].axis_sign;
                let d = tool - work[c].position;
                (Vector2::new(-d.y, d.x) * s, path.turn_sign * s)
            } else {
                (work[c].slide, 0.0)
            };
            if c < columns {
                write_column(&path.task, &lin, ang, &mut jacobian[3 * c..3 * c + 3]);
            }
            if capture && c >= m {
                path.reference.arm_columns[c - m] = (lin, ang);
            }
        }
        if capture {
            let b = m - 1;
            let mv = &mut path.reference;
            (mv.turn, mv.angle, mv.position) = (work[b].turn, work[b].angle, work[b].position);
            (mv.tool, mv.axis, mv.tool_angle) = (tool, r, tool_angle);
            mv.moment = moments[b];
            for (j, v) in (m..nv).zip(mv.arm_gravity.iter_mut()) {
                *v = if joints[j].revolute {
                    moments[j] - work[j].position * masses[j]
                } else {
                    work[j].slide * masses[j]
                };
            }
        }
        let center = task.angle_center;
        write_error(&path.task, &tool, tool_angle, center, target, self.eval.error.as_mut_slice());
        planar_gradient(task.stiffness.as_slice(), &mut self.eval, columns, law);
        if law {
            self.gravity_potential = -g.dot(&total) + path.potential_offset;
        }
        for i in 0..m {
            self.x_new[i] = self.eval.gradient[i] - self.data.gravity_torques[i];
        }
    }

    /// [`super::Controller::planar_forces`] by the rigid-arm shortcut in the plane (a later pass of
    /// [`super::BasePass::PlanarRigidArm`]; needs `moved_applies` and a capturing pass at
    /// the same θ): places only the base joints; the
    /// last base body turns by `Δ = φ_b(x) − φ_b(x_ref)` about its new origin, and the task
    /// frame, the carried first moment, the arm's Jacobian columns and gravity vectors
    /// with it.
    pub(super) fn planar_rigid_arm_forces(&mut self, target: &[f64], evaluation: Evaluation) {
        let Some((plane, task)) = planar_parts(&self.model, &self.task) else {
            return self.direct_forces(target, evaluation, Cycle::Alone);
        };
        let law = evaluation == Evaluation::Law;
        let (m, nv) = (self.model.base_dof(), self.model.dof());
        place_in_plane_prefix(plane, &mut self.data, &self.q, m);
        let path = &mut self.planar;
        let mv = &path.reference;
        let joints = &plane.joints[..nv];
        let work = &self.data.aba.planar.joints[..m];
        let b = m - 1;
        // Δ as (cos, sin): the new turn times the conjugate of the reference one.
        let (t, t0) = (work[b].turn, mv.turn);
        let delta = Vector2::new(t.x * t0.x + t.y * t0.y, t.y * t0.x - t.x * t0.y);
        let shift = work[b].position - rotate(delta, &mv.position);
        let tool = rotate(delta, &mv.tool) + shift;
        let tool_angle = mv.tool_angle + path.turn_sign * (work[b].angle - mv.angle);
        // g_b down the chain: the carried mass, then each lighter base body's own.
        let g = path.gravity;
        let mut mass = path.subtree_masses[b];
        let mut moment = rotate(delta, &mv.moment) + shift * mass;
        let torques = self.data.gravity_torques.as_mut_slice();
        let jacobian = self.eval.jacobian.as_mut_slice();
        for i in (0..m).rev() {
            let w = &work[i];
            if i < b {
                mass += joints[i].mass;
                moment += w.center_of_mass * joints[i].mass;
            }
            // What the planar Newton Hessian reads.
            path.moments[i] = moment;
            // Every base joint carries the task frame (the chain ends in its carrier).
            let (lin, ang) = if joints[i].revolute {
                let s = joints[i].axis_sign;
                torques[i] = -s * cross(&(moment - w.position * mass), &g);
                let d = tool - w.position;
                (Vector2::new(-d.y, d.x) * s, path.turn_sign * s)
            } else {
                torques[i] = -mass * g.dot(&w.slide);
                (w.slide, 0.0)
            };
            write_column(&path.task, &lin, ang, &mut jacobian[3 * i..3 * i + 3]);
        }
        if law {
            // The arm's columns and gravity torques turn with Δ (gravity turned back by it).
            let back = Vector2::new(delta.x, -delta.y);
            let g_back = rotate(back, &g);
            for j in m..nv {
                let (lin, ang) = mv.arm_columns[j - m];
                write_column(
                    &path.task,
                    &rotate(delta, &lin),
                    ang,
                    &mut jacobian[3 * j..3 * j + 3],
                );
                let v = &mv.arm_gravity[j - m];
                torques[j] = if joints[j].revolute {
                    -joints[j].axis_sign * cross(v, &g_back)
                } else {
                    -g_back.dot(v)
                };
            }
            self.gravity_potential = -g.dot(&moment) + path.potential_offset;
        }
        path.tool = tool;
        let columns = if law { nv } else { m };
        let center = task.angle_center;
        write_error(&path.task, &tool, tool_angle, center, target, self.eval.error.as_mut_slice());
        planar_gradient(task.stiffness.as_slice(), &mut self.eval, columns, law);
        for i in 0..m {
            self.x_new[i] = self.eval.gradient[i] - self.data.gravity_torques[i];
        }
    }

    /// Newton's `H_0 = K_b + H_g − H_c` (m×m) in the plane at the last planar pass, into
    /// `self.hessian` (unfactored). For base joints `a ⪯ b` (a supports b), with σ the
    /// axis signs, `h`, `M` the subtree first moment and mass, `s` a prismatic axis and
    /// `J (x, y) = (−y, x)`:
    ///
    /// ```text
    /// H_g[a, b] = σ_a σ_b gᵀ(h_b − M_b p_b)   (both revolute)
    ///           = −σ_a M_b gᵀJ s_b            (a revolute, b prismatic), else 0
    /// H_c[a, b] = J_aᵀ K J_b + Fᵀ ∂²p_t/∂q_a∂q_b,   F = (Ke)_u u + (Ke)_w w in the plane,
    /// ∂²p_t/∂q_a∂q_b = −σ_a σ_b (p_t − p_b)   (both revolute, both moving the task frame)
    ///                = σ_a J s_b               (a revolute, b prismatic), else 0
    /// ```
    ///
    /// (the task angle is linear in the joint angles, so its second derivatives vanish).
    pub(super) fn planar_base_hessian(&mut self) {
        let m = self.model.base_dof();
        let Some((plane, task)) = planar_parts(&self.model, &self.task) else {
            // Unreachable (see `planar_parts`): K_b alone, a positive definite Hessian
            // that keeps Newton's step a descent direction.
            self.newton.hessian.copy_from(self.model.base_stiffness());
            return;
        };
        let path = &self.planar;
        let joints = &plane.joints[..m];
        let work = &self.data.aba.planar.joints[..m];
        let g = path.gravity;
        let k = &task.stiffness.as_slice()[..9];
        let e = &self.eval.error.as_slice()[..3];
        let ke = [k[0] * e[0] + k[3] * e[1] + k[6] * e[2], k[1] * e[0] + k[4] * e[1] + k[7] * e[2]];
        let force = path.task[0] * ke[0] + path.task[1] * ke[1];
        let jac = &self.eval.jacobian.as_slice()[..3 * m];
        let kb = &self.model.base_stiffness().as_slice()[..m * m];
        let h = &mut self.newton.hessian.as_mut_slice()[..m * m];
        for b in 0..m {
            let (wb, jb) = (&work[b], &jac[3 * b..3 * b + 3]);
            // K J_b, for the J_aᵀ K J_b term.
            let kj = [
                k[0] * jb[0] + k[3] * jb[1] + k[6] * jb[2],
                k[1] * jb[0] + k[4] * jb[1] + k[7] * jb[2],
                k[2] * jb[0] + k[5] * jb[1] + k[8] * jb[2],
            ];
            let carried = path.moments[b] - wb.position * path.subtree_masses[b];
            let turned_slide = Vector2::new(-wb.slide.y, wb.slide.x);
            for a in 0..=b {
                let ja = &jac[3 * a..3 * a + 3];
                let mut hc = ja[0] * kj[0] + ja[1] * kj[1] + ja[2] * kj[2];
                let mut hg = 0.0;
                if self.model.supports(a, b) && joints[a].revolute {
                    let sa = joints[a].axis_sign;
                    if joints[b].revolute {
                        let sb = joints[b].axis_sign;
                        hg = sa * sb * g.dot(&carried);
                        if path.supports[b] {
                            hc -= sa * sb * force.dot(&(path.tool - wb.position));
                        }
                    } else {
                        hg = -sa * path.subtree_masses[b] * g.dot(&turned_slide);
                        if path.supports[b] {
                            hc += sa * force.dot(&turned_slide);
                        }
                    }
                }
                let value = kb[b * m + a] + hg - hc;
                h[b * m + a] = value;
                h[a * m + b] = value;
            }
        }
    }
}
