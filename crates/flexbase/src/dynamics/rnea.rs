//! Recursive Newton–Euler inverse dynamics.

use nalgebra::DVector;

use crate::data::Data;
use crate::kinematics::joint_kinematics;
use crate::model::Model;
use crate::spatial::Motion;

/// Inverse dynamics `τ = M(q) q̈ + C(q, q̇) q̇ + g(q)` (N·m, N) by the recursive
/// Newton–Euler algorithm; gravity enters as an upward acceleration of the world, and each
/// joint's rotor inertia adds `armature_i · q̈_i` ([`crate::Joint::armature`]). Runs
/// the joint placements of [`crate::forward_kinematics`] itself (not the named frames).
/// Result in [`Data::tau`].
///
/// ```
/// use flexbase::{builtin, Data, rnea};
/// use nalgebra::DVector;
/// let model = builtin::paper_model();
/// let mut data = Data::new(&model);
/// let q = DVector::from_vec(vec![0.0, -0.49, 1.74, 1.90]);
/// let zero = DVector::zeros(4);
/// let tau = rnea(&model, &mut data, &q, &zero, &zero).clone();
/// // At rest, inverse dynamics is the gravity torque.
/// let g = flexbase::gravity_torques(&model, &mut data).clone();
/// assert!((tau - g).norm() < 1e-12);
/// ```
///
/// # Panics
/// If a vector's length is not `model.dof()` (a caller bug).
#[track_caller]
pub fn rnea<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    a: &DVector<f64>,
) -> &'d DVector<f64> {
    let nv = model.dof();
    assert_eq!(v.len(), nv, "v has {} entries, the model has {nv} DoF", v.len());
    assert_eq!(a.len(), nv, "a has {} entries, the model has {nv} DoF", a.len());
    joint_kinematics(model, data, q);
    rnea_after_kinematics(model, data, v, a);
    &data.tau
}

/// RNEA reusing the placements of the last [`crate::forward_kinematics`] at the same `q`.
pub(crate) fn rnea_after_kinematics(
    model: &Model,
    data: &mut Data,
    v: &DVector<f64>,
    a: &DVector<f64>,
) {
    crate::kinematics::ensure_dynamics_quantities(model, data);
    let nv = model.dof();
    let world_acc = Motion { angular: Default::default(), linear: -model.gravity() };
    for i in 0..nv {
        let s = data.motion_subspaces[i];
        let (vp, ap) = match model.joints()[i].parent {
            Some(p) => (data.velocities[p], data.accelerations[p]),
            None => (Motion::zero(), world_acc),
        };
        let vj = Motion { angular: s.angular * v[i], linear: s.linear * v[i] };
        let vi = Motion { angular: vp.angular + vj.angular, linear: vp.linear + vj.linear };
        let ai = ap.add_scaled(&s, a[i]).add_scaled(&vp.cross_motion(&vj), 1.0);
        let inertia = &data.body_inertias[i];
        let mut f = inertia.mul_motion(&ai);
        f += vi.cross_force(&inertia.mul_motion(&vi));
        data.velocities[i] = vi;
        data.accelerations[i] = ai;
        data.forces[i] = f;
    }
    for i in (0..nv).rev() {
        let f = data.forces[i];
        let armature = model.joints()[i].armature;
        let tau = data.motion_subspaces[i].dot(&f);
        data.tau[i] = if armature != 0.0 { tau + armature * a[i] } else { tau };
        if let Some(p) = model.joints()[i].parent {
            data.forces[p] += f;
        }
    }
}

/// The nonlinear effects `h(q, q̇) = C(q, q̇) q̇ + g(q)` (N·m, N): RNEA with q̈ = 0.
/// Result in [`Data::nonlinear_effects`].
#[track_caller]
pub fn nonlinear_effects<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
) -> &'d DVector<f64> {
    let zero = std::mem::take(&mut data.zero_dof);
    rnea(model, data, q, v, &zero);
    data.zero_dof = zero;
    data.nonlinear_effects.as_mut_slice().copy_from_slice(data.tau.as_slice());
    &data.nonlinear_effects
}
