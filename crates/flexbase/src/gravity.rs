//! Gravity: the potential energy V_g(q) and the gravity torques g(q) = (∂V_g/∂q)ᵀ.

use nalgebra::DVector;

use crate::data::Data;
use crate::kinematics::ensure_first_moments;
use crate::model::{JointKind, Model};

/// The gravity potential energy `V_g = −Σ m_k gᵀ c_k` (J), zero with every centre of mass
/// at the world origin. Reads the last [`crate::forward_kinematics`]; also stored in
/// [`Data::potential_energy`].
pub fn potential_energy(model: &Model, data: &mut Data) -> f64 {
    ensure_first_moments(model, data);
    let g = model.gravity();
    let v: f64 = data.body_inertias.iter().map(|b| -g.dot(&b.first_moment)).sum();
    data.potential_energy = v;
    v
}

/// The gravity torques `g(q) = (∂V_g/∂q)ᵀ` (N·m, N): the joint torques that hold the
/// chain still against gravity. Reads the last [`crate::forward_kinematics`]; written to
/// [`Data::gravity_torques`].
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

/// The leading `dof`×`dof` block of the gravity Hessian `H_g = ∂²V_g/∂q²` (N·m/rad²,
/// N/m, N/rad), written to `out` (at least `dof`×`dof`; the rest is left as it was).
/// Reads the last [`gravity_torques`] (its subtree masses and first moments) at the same
/// configuration. Allocation-free; O(dof² · depth).
///
/// For joints a ⪯ b (a is b or an ancestor of it) `H_g[a, b] = ∂g_b/∂q_a`: a prismatic
/// joint a moves nothing that g_b depends on, so the entry is 0; a revolute a rotates b's
/// axis and subtree rigidly about its own world axis a_a, so with the notation of
/// [`gravity_torques`] (d_b = H_b − M_b p_b)
///
/// ```text
/// revolute b:   H_g[a, b] = −gᵀ(a_a × (a_b × d_b))
/// prismatic b:  H_g[a, b] = −M_b gᵀ(a_a × a_b)
/// ```
///
/// and joints on different branches give 0. The controller's Newton estimate uses the base
/// block `∂²V_g/∂x_b²`.
///
/// # Panics
/// If `dof` exceeds the model's DoF or `out` is smaller than `dof`×`dof` (a caller bug).
#[track_caller]
pub fn gravity_hessian(model: &Model, data: &Data, dof: usize, out: &mut nalgebra::DMatrix<f64>) {
    assert!(dof <= model.dof(), "dof {dof} exceeds the model's {} DoF", model.dof());
    assert!(out.nrows() >= dof && out.ncols() >= dof, "out is smaller than {dof}×{dof}");
    let g = model.gravity();
    let joints = &model.joints()[..dof];
    let axes = &data.joint_axes[..dof];
    let rows = out.nrows();
    let out = out.as_mut_slice();
    for b in 0..dof {
        let m = data.subtree_masses[b];
        // v = a_b × d_b (revolute) or M_b a_b (prismatic), whose rotation by q_a changes
        // g_b: ∂g_b/∂q_a = −gᵀ(a_a × v) = a_a·(g × v).
        let v = match joints[b].kind {
            JointKind::Revolute => {
                axes[b].cross(&(data.subtree_moments[b] - data.joint_positions[b] * m))
            }
            JointKind::Prismatic => axes[b] * m,
        };
        let g_v = g.cross(&v);
        let column = &mut out[rows * b..rows * b + b + 1];
        for (a, ((h, joint), axis)) in column.iter_mut().zip(joints).zip(axes).enumerate() {
            let moves = joint.kind == JointKind::Revolute && model.supports(a, b);
            *h = if moves { axis.dot(&g_v) } else { 0.0 };
        }
        // The mirror into row b (strided).
        for a in 0..b {
            out[b + rows * a] = out[a + rows * b];
        }
    }
}
