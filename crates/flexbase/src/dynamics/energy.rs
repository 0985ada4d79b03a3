//! Kinetic energy.

use nalgebra::DVector;

use crate::data::Data;
use crate::model::Model;
use crate::spatial::Motion;

/// The kinetic energy `½ q̇ᵀ M(q) q̇` (J), from the bodies' spatial velocities and the
/// rotors' `½ armature_i q̇_i²` ([`crate::Joint::armature`]). Reads the
/// last [`crate::forward_kinematics`]; writes [`Data::velocities`] and
/// [`Data::kinetic_energy`].
#[track_caller]
pub fn kinetic_energy(model: &Model, data: &mut Data, v: &DVector<f64>) -> f64 {
    crate::kinematics::ensure_dynamics_quantities(model, data);
    assert_eq!(
        v.len(),
        model.dof(),
        "v has {} entries, the model has {} DoF",
        v.len(),
        model.dof()
    );
    let mut twice = 0.0;
    for i in 0..model.dof() {
        let s = data.motion_subspaces[i];
        let vp = match model.joints()[i].parent {
            Some(p) => data.velocities[p],
            None => Motion::zero(),
        };
        let vi = vp.add_scaled(&s, v[i]);
        data.velocities[i] = vi;
        twice += vi.dot(&data.body_inertias[i].mul_motion(&vi));
        let armature = model.joints()[i].armature;
        if armature != 0.0 {
            twice += armature * v[i] * v[i];
        }
    }
    data.kinetic_energy = 0.5 * twice;
    data.kinetic_energy
}
