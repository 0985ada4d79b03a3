//! The frame Jacobian: world-aligned, at the frame origin.

use crate::data::{Data, Jacobian};
use crate::model::{JointKind, Model};

/// Fills `data.jacobian` (6×nv) with the Jacobian of frame `frame`: rows 0–2 map q̇ to the
/// linear velocity of the frame origin (m/s), rows 3–5 to the angular velocity (rad/s),
/// both in world axes. Reads the placements of the last [`crate::forward_kinematics`].
///
/// # Panics
/// If `frame` is not a frame index of `model` (a caller bug).
#[track_caller]
pub fn frame_jacobian<'d>(model: &Model, data: &'d mut Data, frame: usize) -> &'d Jacobian {
    assert!(frame < model.frames().len(), "frame index {frame} out of range");
    let origin = data.frame_positions[frame];
    let body = model.frames()[frame].parent;
    data.jacobian.fill(0.0);
    let Some(body) = body else { return &data.jacobian };
    // Walk from the frame's body to the root: exactly the supporting joints.
    let mut j = Some(body);
    while let Some(i) = j {
        let a = data.joint_axes[i];
        let mut col = data.jacobian.column_mut(i);
        match model.joints()[i].kind {
            JointKind::Revolute => {
                let lin = a.cross(&(origin - data.joint_positions[i]));
                col[0] = lin.x;
                col[1] = lin.y;
                col[2] = lin.z;
                col[3] = a.x;
                col[4] = a.y;
                col[5] = a.z;
            }
            JointKind::Prismatic => {
                col[0] = a.x;
                col[1] = a.y;
                col[2] = a.z;
            }
        }
        j = model.joints()[i].parent;
    }
    &data.jacobian
}
