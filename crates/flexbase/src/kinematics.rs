//! Forward kinematics: the world placement of every joint, body and frame.

use nalgebra::{DVector, Matrix3, Vector3};

use crate::data::Data;
use crate::model::{axis_rotation, JointKind, Model};
use crate::spatial::{Motion, SpatialInertia};

/// Computes, for configuration `q` (rad, m; DoF order), the world rotation and position of
/// every joint frame and every named frame, the world joint axes and motion subspaces, and
/// the bodies' spatial inertias about the world origin. Every other algorithm except RNEA
/// reads these, so call this first.
///
/// # Panics
/// If `q.len() != model.dof()` (a caller bug).
#[track_caller]
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    assert_eq!(q.len(), model.dof(), "q has {} entries, the model has {} DoF", q.len(), model.dof());
    for (i, joint) in model.joints().iter().enumerate() {
        let (parent_r, parent_p) = match joint.parent {
            Some(p) => (data.joint_rotations[p], data.joint_positions[p]),
            None => (Matrix3::identity(), Vector3::zeros()),
        };
        // Placement of the joint frame before its own motion.
        let r0 = parent_r * joint.placement.rotation.matrix();
        let p0 = parent_p + parent_r * joint.placement.translation.vector;
        let axis_world = r0 * joint.axis.into_inner();
        let (r, p, subspace) = match joint.kind {
            JointKind::Revolute => {
                let r = r0 * axis_rotation(&joint.axis, q[i]).matrix();
                (r, p0, Motion { angular: axis_world, linear: p0.cross(&axis_world) })
            }
            JointKind::Prismatic => {
                let p = p0 + axis_world * q[i];
                (r0, p, Motion { angular: Vector3::zeros(), linear: axis_world })
            }
        };
        data.joint_rotations[i] = r;
        data.joint_positions[i] = p;
        data.joint_axes[i] = axis_world;
        data.motion_subspaces[i] = subspace;
        let body = &model.bodies()[i];
        let com = p + r * body.center_of_mass;
        let about_com = if body.rotational == Matrix3::zeros() {
            Matrix3::zeros()
        } else {
            r * body.rotational * r.transpose()
        };
        data.body_inertias[i] = SpatialInertia::from_com(body.mass, &com, &about_com);
    }
    for (f, frame) in model.frames().iter().enumerate() {
        let (r, p) = match frame.parent {
            Some(b) => (data.joint_rotations[b], data.joint_positions[b]),
            None => (Matrix3::identity(), Vector3::zeros()),
        };
        data.frame_rotations[f] = r * frame.placement.rotation.matrix();
        data.frame_positions[f] = p + r * frame.placement.translation.vector;
    }
}
