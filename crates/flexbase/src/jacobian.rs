//! The frame Jacobian: world-aligned, at the frame origin.

use nalgebra::Vector3;

use crate::data::{Data, Jacobian};
use crate::model::{JointKind, Model};

/// Fills [`Data::jacobian`] (6×nv) with the Jacobian of frame `frame`: rows 0–2 map q̇ to the
/// linear velocity of the frame origin (m/s), rows 3–5 to the angular velocity (rad/s),
/// both in world axes. Reads the placements of the last [`crate::forward_kinematics`].
///
/// # Panics
/// If `frame` is not a frame index of `model` (a caller bug).
#[track_caller]
pub fn frame_jacobian<'d>(model: &Model, data: &'d mut Data, frame: usize) -> &'d Jacobian {
    frame_jacobian_columns(model, data, frame, model.dof());
    &data.jacobian
}

/// [`frame_jacobian`] restricted to the first `columns` DoF (the others are left as they
/// were): the controller's estimate passes need only the base columns.
#[track_caller]
pub(crate) fn frame_jacobian_columns(model: &Model, data: &mut Data, frame: usize, columns: usize) {
    assert!(frame < model.frames().len(), "frame index {frame} out of range");
    let origin = data.frame_positions[frame];
    let body = model.frames()[frame].parent;
    // On the raw slice: a memset, where nalgebra's element iterator is ~10× slower.
    data.jacobian.as_mut_slice()[..6 * columns].fill(0.0);
    let Some(body) = body else { return };
    // Walk from the frame's body to the root: exactly the supporting joints.
    let mut j = Some(body);
    let joints = model.joints();
    while let Some(i) = j {
        if i >= columns {
            j = joints[i].parent;
            continue;
        }
        let a = data.joint_axes[i];
        let joint = &joints[i];
        let (lin, ang) = match joint.kind {
            JointKind::Revolute => (a.cross(&(origin - data.joint_positions[i])), a),
            JointKind::Prismatic => (a, Vector3::zeros()),
        };
        let mut col = data.jacobian.fixed_view_mut::<6, 1>(0, i);
        col.fixed_rows_mut::<3>(0).copy_from(&lin);
        col.fixed_rows_mut::<3>(3).copy_from(&ang);
        j = joint.parent;
    }
}
