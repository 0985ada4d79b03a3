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
//! No 3-D joint kinematics, no 3×3 products: a pass on the paper's model costs about a
//! quarter of the 3-D one. The results equal the 3-D evaluation to round-off (the tests
//! compare both on random planar chains and trees to 1e-12). The estimate and the law
//! take this path; Newton's passes, whose Hessian reads the 3-D placements, do not.

use nalgebra::{DVector, Vector2, Vector3};

use crate::controller::task::{quadratic_potential_and_gradient, PlanarPoseTask, Task};
use crate::data::Data;
use crate::kinematics::forward_kinematics;
use crate::model::Model;

/// Tolerance on `|uᵀn|`, `|wᵀn|` for the task's axes to be taken as in the model's plane
/// (the planarity test's own tolerance).
const IN_PLANE_TOLERANCE: f64 = crate::model::PLANAR_TOLERANCE;

/// What the in-plane evaluation needs beyond the model's [`crate::model::PlaneHint`].
#[derive(Clone, Debug)]
pub(crate) struct PlanarPath {
    /// The model is planar and the task is planar in its plane (else the rest is unused).
    pub(crate) applies: bool,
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
}

impl PlanarPath {
    /// The path for `model` and `task` (set-up; allocates).
    pub(crate) fn new(model: &Model, task: &Task) -> Self {
        let nv = model.dof();
        let mut path = Self {
            applies: false,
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
        path.applies = true;
        path
    }
}

/// `(cos φ, sin φ)` turning `v` by φ.
#[inline(always)]
fn rotate(turn: Vector2<f64>, v: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(turn.x * v.x - turn.y * v.y, turn.y * v.x + turn.x * v.y)
}

impl super::Controller {
    /// An estimate pass (or with `full` the law's evaluation) at `self.x` in the plane
    /// ([`PlanarPath`]; needs `self.planar.applies`): leaves `K_b T(x)` in `self.x_new`,
    /// the task evaluation in `self.eval` (Jacobian and gradient columns of the base, or
    /// of every DoF with `full`), the gravity torques of the same DoF in
    /// `self.data.gravity_torques` and, with `full`, `V_g` in `self.gravity_potential`.
    /// The 3-D placements in `self.data` are left as they were.
    pub(super) fn evaluate_planar_forces(&mut self, target: &[f64], full: bool) {
        let (m, nv) = (self.model.base_dof(), self.model.dof());
        self.q.rows_mut(0, m).copy_from(&self.x);
        let Some(plane) = self.model.hints().plane.as_ref() else {
            unreachable!("the planar path applies only to a planar model");
        };
        crate::dynamics::planar_aba::place_in_plane(plane, &mut self.data, &self.q);
        let Task::Planar(task) = &self.task else {
            unreachable!("the planar path applies only to a planar task");
        };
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
        let columns = if full { nv } else { m };
        let g = path.gravity;
        let torques = &mut self.data.gravity_torques.as_mut_slice()[..columns];
        for (i, t) in torques.iter_mut().enumerate() {
            let w = &work[i];
            *t = if joints[i].revolute {
                let v = moments[i] - w.position * masses[i];
                -joints[i].axis_sign * (v.x * g.y - v.y * g.x)
            } else {
                -masses[i] * g.dot(&w.slide)
            };
        }
        // The task frame, its error (as PlanarPoseTask::evaluate_columns) and Jacobian.
        let carrier = &work[path.body];
        let tool = carrier.position + rotate(carrier.turn, &path.offset);
        let r = rotate(carrier.turn, &path.axis);
        let [tu, tw] = path.task;
        let (a, b) = (tu.dot(&r), tw.dot(&r));
        let tau = std::f64::consts::TAU;
        let d = crate::math::atan2(b, a) - target[2];
        let mut angle = d - tau * (d / tau).round();
        if angle <= -std::f64::consts::PI {
            angle += tau;
        }
        let eval = &mut self.eval;
        let error = eval.error.as_mut_slice();
        error[0] = tu.dot(&tool) - target[0];
        error[1] = tw.dot(&tool) - target[1];
        error[2] = angle;
        let jacobian = &mut eval.jacobian.as_mut_slice()[..3 * columns];
        for (c, col) in jacobian.chunks_exact_mut(3).enumerate() {
            let (lin, ang) = if !path.supports[c] {
                (Vector2::zeros(), 0.0)
            } else if joints[c].revolute {
                let s = joints[c].axis_sign;
                let d = tool - work[c].position;
                (Vector2::new(-d.y, d.x) * s, path.turn_sign * s)
            } else {
                (work[c].slide, 0.0)
            };
            col[0] = tu.dot(&lin);
            col[1] = tw.dot(&lin);
            col[2] = ang;
        }
        quadratic_potential_and_gradient(&task.stiffness, eval, columns);
        if full {
            self.gravity_potential = -g.dot(&total) + path.potential_offset;
        }
        self.full_evaluation = full;
        for i in 0..m {
            self.x_new[i] = self.eval.gradient[i] - self.data.gravity_torques[i];
        }
    }
}
