//! [`Data`]: every buffer the algorithms write into, sized once for a [`Model`].

use nalgebra::{DMatrix, DVector, Dyn, Matrix3, OMatrix, Vector3, U6};

use crate::model::Model;
use crate::spatial::{Force, Motion, SpatialInertia};

/// A 6×nv Jacobian: linear rows (m/s per unit joint rate) then angular rows (rad/s).
pub type Jacobian = OMatrix<f64, U6, Dyn>;

/// Work buffers and results for one [`Model`]. Create with [`Data::new`]; no algorithm
/// allocates afterwards. Fields are results of the last call of the algorithm that
/// documents them; reading one before that call gives stale or zero values.
#[derive(Clone, Debug)]
pub struct Data {
    /// World rotation of each joint frame, after [`crate::forward_kinematics`].
    pub joint_rotations: Vec<Matrix3<f64>>,
    /// World position of each joint frame origin (m), after forward kinematics.
    pub joint_positions: Vec<Vector3<f64>>,
    /// World direction of each joint axis (unit), after forward kinematics.
    pub joint_axes: Vec<Vector3<f64>>,
    /// World rotation of each frame, after forward kinematics.
    pub frame_rotations: Vec<Matrix3<f64>>,
    /// World position of each frame origin (m), after forward kinematics.
    pub frame_positions: Vec<Vector3<f64>>,
    /// Motion subspace (joint column) of each joint, world origin, after an algorithm that
    /// needs it (RNEA, CRBA, kinetic energy, forward dynamics).
    pub motion_subspaces: Vec<Motion>,
    /// Spatial inertia of each body about the world origin: mass and first moment after
    /// gravity or potential energy, everything after RNEA, CRBA, kinetic energy or
    /// forward dynamics (derived from the last forward kinematics on demand).
    pub body_inertias: Vec<SpatialInertia>,
    /// Spatial velocity of each body, after [`crate::rnea`] or [`crate::kinetic_energy`].
    pub velocities: Vec<Motion>,
    /// Spatial acceleration of each body (gravity included as a base acceleration), after RNEA.
    pub accelerations: Vec<Motion>,
    /// Spatial force transmitted by each joint, after RNEA.
    pub forces: Vec<Force>,
    /// Composite (subtree) inertia of each body, after [`crate::mass_matrix`].
    pub composite_inertias: Vec<SpatialInertia>,
    /// Subtree mass of each body (kg), after [`crate::gravity_torques`].
    pub subtree_masses: Vec<f64>,
    /// Subtree first moment Σ m·c of each body (kg·m), after gravity torques.
    pub subtree_moments: Vec<Vector3<f64>>,
    /// Frame Jacobian, after [`crate::frame_jacobian`].
    pub jacobian: Jacobian,
    /// Gravity torques g(q) (N·m, N), after gravity torques.
    pub gravity_torques: DVector<f64>,
    /// Joint torques of the last RNEA call (N·m, N).
    pub tau: DVector<f64>,
    /// Nonlinear effects h(q, q̇) = C q̇ + g (N·m, N), after [`crate::nonlinear_effects`].
    pub nonlinear_effects: DVector<f64>,
    /// Mass matrix M(q), full symmetric, after [`crate::mass_matrix`].
    pub mass_matrix: DMatrix<f64>,
    /// Lower Cholesky factor L of M (M = L Lᵀ), after [`crate::forward_dynamics`].
    pub mass_factor: DMatrix<f64>,
    /// Joint accelerations q̈ (rad/s², m/s²), after forward dynamics.
    pub ddq: DVector<f64>,
    /// Gravity potential energy V_g (J), after [`crate::potential_energy`].
    pub potential_energy: f64,
    /// Kinetic energy (J), after [`crate::kinetic_energy`].
    pub kinetic_energy: f64,
    /// Work buffers of the articulated-body algorithm, after [`crate::aba`].
    pub aba: crate::dynamics::aba::AbaWork,
    pub(crate) zero_dof: DVector<f64>,
    /// Per joint `[q, sin q, cos q]` of the last forward kinematics (NaN: none yet).
    pub(crate) joint_sin_cos: Vec<[f64; 3]>,
    /// How much of `body_inertias` and `motion_subspaces` matches the joint placements.
    pub(crate) body_state: BodyState,
}

/// Which derived body quantities are current for the last joint placements.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BodyState {
    /// Neither: only placements and axes.
    Stale,
    /// Masses and first moments (gravity).
    FirstMoments,
    /// Full spatial inertias and motion subspaces (dynamics).
    Full,
}

impl Data {
    /// Buffers sized for `model`.
    pub fn new(model: &Model) -> Self {
        let nv = model.dof();
        let nf = model.frames().len();
        Self {
            joint_rotations: vec![Matrix3::identity(); nv],
            joint_positions: vec![Vector3::zeros(); nv],
            joint_axes: vec![Vector3::zeros(); nv],
            frame_rotations: vec![Matrix3::identity(); nf],
            frame_positions: vec![Vector3::zeros(); nf],
            motion_subspaces: vec![Motion::zero(); nv],
            body_inertias: vec![SpatialInertia::zero(); nv],
            velocities: vec![Motion::zero(); nv],
            accelerations: vec![Motion::zero(); nv],
            forces: vec![Force::zero(); nv],
            composite_inertias: vec![SpatialInertia::zero(); nv],
            subtree_masses: vec![0.0; nv],
            subtree_moments: vec![Vector3::zeros(); nv],
            jacobian: Jacobian::zeros(nv),
            gravity_torques: DVector::zeros(nv),
            tau: DVector::zeros(nv),
            nonlinear_effects: DVector::zeros(nv),
            mass_matrix: DMatrix::zeros(nv, nv),
            mass_factor: DMatrix::zeros(nv, nv),
            ddq: DVector::zeros(nv),
            potential_energy: 0.0,
            kinetic_energy: 0.0,
            aba: crate::dynamics::aba::AbaWork::new(nv),
            zero_dof: DVector::zeros(nv),
            joint_sin_cos: vec![[f64::NAN; 3]; nv],
            body_state: BodyState::Stale,
        }
    }

    /// World placement of frame `frame` after forward kinematics, as an isometry.
    pub fn frame_placement(&self, frame: usize) -> nalgebra::Isometry3<f64> {
        let r = nalgebra::Rotation3::from_matrix_unchecked(self.frame_rotations[frame]);
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(self.frame_positions[frame]),
            nalgebra::UnitQuaternion::from_rotation_matrix(&r),
        )
    }
}
