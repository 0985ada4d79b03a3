//! Composite rigid-body algorithm for the joint-space mass matrix.

use nalgebra::{DMatrix, DVector};

use crate::data::Data;
use crate::kinematics::joint_kinematics;
use crate::model::Model;

/// The joint-space mass matrix `M(q)` (kg, kg·m, kg·m²), full and symmetric, by the
/// composite rigid-body algorithm, with each joint's rotor inertia ([`crate::Joint::armature`])
/// on its diagonal. Updates the joint placements of
/// [`crate::forward_kinematics`] itself (not the named frames). Result in
/// [`Data::mass_matrix`].
#[track_caller]
pub fn mass_matrix<'d>(model: &Model, data: &'d mut Data, q: &DVector<f64>) -> &'d DMatrix<f64> {
    joint_kinematics(model, data, q);
    mass_matrix_after_kinematics(model, data);
    &data.mass_matrix
}

/// CRBA reusing the last [`crate::forward_kinematics`] at the same `q`.
pub(crate) fn mass_matrix_after_kinematics(model: &Model, data: &mut Data) {
    crate::kinematics::ensure_dynamics_quantities(model, data);
    let nv = model.dof();
    data.composite_inertias.copy_from_slice(&data.body_inertias);
    for i in (0..nv).rev() {
        if let Some(p) = model.joints()[i].parent {
            let c = data.composite_inertias[i];
            data.composite_inertias[p] += c;
        }
    }
    // Joints off the path to the root couple with zero inertia.
    data.mass_matrix.as_mut_slice().fill(0.0);
    for i in 0..nv {
        let f = data.composite_inertias[i].mul_motion(&data.motion_subspaces[i]);
        let armature = model.joints()[i].armature;
        let mii = data.motion_subspaces[i].dot(&f);
        data.mass_matrix[(i, i)] = if armature != 0.0 { mii + armature } else { mii };
        let mut j = model.joints()[i].parent;
        while let Some(k) = j {
            let mij = data.motion_subspaces[k].dot(&f);
            data.mass_matrix[(i, k)] = mij;
            data.mass_matrix[(k, i)] = mij;
            j = model.joints()[k].parent;
        }
    }
}
