//! Gravity: the potential energy V_g(q) and the gravity torques g(q) = (∂V_g/∂q)ᵀ.

use nalgebra::DVector;

use crate::data::Data;
use crate::kinematics::ensure_first_moments;
use crate::model::{JointKind, Model};

/// The gravity potential energy `V_g = −Σ m_k gᵀ c_k` (J), zero with every centre of mass
/// at the world origin. Reads the last [`crate::forward_kinematics`]; also stored in
/// `data.potential_energy`.
pub fn potential_energy(model: &Model, data: &mut Data) -> f64 {
    ensure_first_moments(model, data);
    let g = model.gravity();
    let v: f64 = data.body_inertias.iter().map(|b| -g.dot(&b.first_moment)).sum();
    data.potential_energy = v;
    v
}

/// The gravity torques `g(q) = (∂V_g/∂q)ᵀ` (N·m, N): the joint torques that hold the
/// chain still against gravity. Reads the last [`crate::forward_kinematics`]; written to
/// `data.gravity_torques`.
///
/// For joint j with world axis a_j through p_j, and M_j, H_j the mass and first moment
/// of its subtree: revolute `g_j = −gᵀ(a_j × (H_j − M_j p_j))`, prismatic `g_j = −M_j gᵀa_j`.
pub fn gravity_torques<'d>(model: &Model, data: &'d mut Data) -> &'d DVector<f64> {
    ensure_first_moments(model, data);
    let g = model.gravity();
    let nv = model.dof();
    for i in 0..nv {
        data.subtree_masses[i] = data.body_inertias[i].mass;
        data.subtree_moments[i] = data.body_inertias[i].first_moment;
    }
    for i in (0..nv).rev() {
        let joint = &model.joints()[i];
        let a = data.joint_axes[i];
        let (m, h) = (data.subtree_masses[i], data.subtree_moments[i]);
        data.gravity_torques[i] = match joint.kind {
            JointKind::Revolute => -g.dot(&a.cross(&(h - data.joint_positions[i] * m))),
            JointKind::Prismatic => -m * g.dot(&a),
        };
        if let Some(p) = joint.parent {
            data.subtree_masses[p] += m;
            data.subtree_moments[p] += h;
        }
    }
    &data.gravity_torques
}
