//! [`Data`]: every buffer the algorithms write into, sized once for a [`Model`].

use nalgebra::{DMatrix, DVector, Dyn, Matrix3, OMatrix, Vector3, U6};

use crate::model::Model;
use crate::spatial::{Force, Motion, SpatialInertia};

/// A 6×nv Jacobian: linear rows (m/s per unit joint rate) then angular rows (rad/s).
pub type Jacobian = OMatrix<f64, U6, Dyn>;

/// Work buffers and results for one [`Model`]. Create with [`Data::new`]; no algorithm
/// allocates afterwards. The accessors return the results of the last call of the
/// algorithm that documents them; reading one before that call gives stale or zero values.
///
/// The buffers are private: their lengths (per joint, per frame, `nv`, `6×nv`, `nv×nv`)
/// are invariants every algorithm relies on, so they are written only by the algorithms
/// and read through the accessors (slices, vectors and matrices by reference).
#[derive(Clone, Debug)]
pub struct Data {
    /// World rotation of each joint frame, after [`crate::forward_kinematics`].
    pub(crate) joint_rotations: Vec<Matrix3<f64>>,
    /// World position of each joint frame origin (m), after forward kinematics.
    pub(crate) joint_positions: Vec<Vector3<f64>>,
    /// World direction of each joint axis (unit), after forward kinematics.
    pub(crate) joint_axes: Vec<Vector3<f64>>,
    /// World rotation of each frame, after forward kinematics.
    pub(crate) frame_rotations: Vec<Matrix3<f64>>,
    /// World position of each frame origin (m), after forward kinematics.
    pub(crate) frame_positions: Vec<Vector3<f64>>,
    /// Motion subspace (joint column) of each joint, world origin, after an algorithm that
    /// needs it (RNEA, CRBA, kinetic energy, forward dynamics).
    pub(crate) motion_subspaces: Vec<Motion>,
    /// Spatial inertia of each body about the world origin: mass and first moment after
    /// gravity or potential energy, everything after RNEA, CRBA, kinetic energy or
    /// forward dynamics (derived from the last forward kinematics on demand).
    pub(crate) body_inertias: Vec<SpatialInertia>,
    /// Spatial velocity of each body, after [`crate::rnea`] or [`crate::kinetic_energy`].
    pub(crate) velocities: Vec<Motion>,
    /// Spatial acceleration of each body (gravity included as a base acceleration), after RNEA.
    pub(crate) accelerations: Vec<Motion>,
    /// Spatial force transmitted by each joint, after RNEA.
    pub(crate) forces: Vec<Force>,
    /// Composite (subtree) inertia of each body, after [`crate::mass_matrix`].
    pub(crate) composite_inertias: Vec<SpatialInertia>,
    /// Subtree mass of each body (kg), after [`crate::gravity_torques`].
    pub(crate) subtree_masses: Vec<f64>,
    /// Subtree first moment Σ m·c of each body (kg·m), after gravity torques.
    pub(crate) subtree_moments: Vec<Vector3<f64>>,
    /// Frame Jacobian, after [`crate::frame_jacobian`].
    pub(crate) jacobian: Jacobian,
    /// Gravity torques g(q) (N·m, N), after gravity torques.
    pub(crate) gravity_torques: DVector<f64>,
    /// Joint torques of the last RNEA call (N·m, N).
    pub(crate) tau: DVector<f64>,
    /// Nonlinear effects h(q, q̇) = C q̇ + g (N·m, N), after [`crate::nonlinear_effects`].
    pub(crate) nonlinear_effects: DVector<f64>,
    /// Mass matrix M(q), full symmetric, after [`crate::mass_matrix`].
    pub(crate) mass_matrix: DMatrix<f64>,
    /// Lower Cholesky factor L of M (M = L Lᵀ), after [`crate::forward_dynamics`].
    pub(crate) mass_factor: DMatrix<f64>,
    /// Joint accelerations q̈ (rad/s², m/s²), after forward dynamics.
    pub(crate) ddq: DVector<f64>,
    /// Gravity potential energy V_g (J), after [`crate::potential_energy`].
    pub(crate) potential_energy: f64,
    /// Kinetic energy (J), after [`crate::kinetic_energy`].
    pub(crate) kinetic_energy: f64,
    /// Work buffers of the articulated-body algorithm [`crate::aba`] (internal scratch).
    pub(crate) aba: crate::dynamics::aba::AbaWork,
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

    /// World rotation of each joint frame (one per joint, DoF order), after
    /// [`crate::forward_kinematics`] (or an algorithm that takes `q` and runs the joint
    /// placements itself: RNEA, CRBA, forward dynamics, ABA).
    #[inline]
    pub fn joint_rotations(&self) -> &[Matrix3<f64>] {
        &self.joint_rotations
    }

    /// World position of each joint frame origin (m, world axes; one per joint), after
    /// [`crate::forward_kinematics`].
    #[inline]
    pub fn joint_positions(&self) -> &[Vector3<f64>] {
        &self.joint_positions
    }

    /// World direction of each joint axis (unit, world axes; one per joint), after
    /// [`crate::forward_kinematics`].
    #[inline]
    pub fn joint_axes(&self) -> &[Vector3<f64>] {
        &self.joint_axes
    }

    /// World rotation of each named frame (one per [`Model::frames`] entry), after
    /// [`crate::forward_kinematics`].
    #[inline]
    pub fn frame_rotations(&self) -> &[Matrix3<f64>] {
        &self.frame_rotations
    }

    /// World position of each named frame origin (m, world axes; one per
    /// [`Model::frames`] entry), after [`crate::forward_kinematics`].
    #[inline]
    pub fn frame_positions(&self) -> &[Vector3<f64>] {
        &self.frame_positions
    }

    /// Motion subspace (joint column) of each joint, world-aligned at the world origin
    /// (rad/s and m/s per unit joint rate), after an algorithm that needs it
    /// ([`crate::rnea`], [`crate::mass_matrix`], [`crate::kinetic_energy`],
    /// [`crate::forward_dynamics`], [`crate::aba`]).
    #[inline]
    pub fn motion_subspaces(&self) -> &[Motion] {
        &self.motion_subspaces
    }

    /// Spatial inertia of each body about the world origin, world axes (kg, kg·m, kg·m²):
    /// mass and first moment after [`crate::gravity_torques`] or
    /// [`crate::potential_energy`], everything after RNEA, CRBA, kinetic energy or
    /// forward dynamics (derived from the last forward kinematics on demand).
    #[inline]
    pub fn body_inertias(&self) -> &[SpatialInertia] {
        &self.body_inertias
    }

    /// Spatial velocity of each body (rad/s, m/s of the body point at the world origin;
    /// world axes), after [`crate::rnea`], [`crate::kinetic_energy`] or [`crate::aba`].
    #[inline]
    pub fn velocities(&self) -> &[Motion] {
        &self.velocities
    }

    /// Spatial acceleration of each body (rad/s², m/s² at the world origin; world axes;
    /// gravity included as a base acceleration), after [`crate::rnea`] or [`crate::aba`].
    #[inline]
    pub fn accelerations(&self) -> &[Motion] {
        &self.accelerations
    }

    /// Spatial force transmitted by each joint (N·m about the world origin, N; world
    /// axes), after [`crate::rnea`].
    #[inline]
    pub fn forces(&self) -> &[Force] {
        &self.forces
    }

    /// Composite (subtree) inertia of each body about the world origin, world axes (kg,
    /// kg·m, kg·m²), after [`crate::mass_matrix`].
    #[inline]
    pub fn composite_inertias(&self) -> &[SpatialInertia] {
        &self.composite_inertias
    }

    /// Subtree mass of each body (kg), after [`crate::gravity_torques`].
    #[inline]
    pub fn subtree_masses(&self) -> &[f64] {
        &self.subtree_masses
    }

    /// Subtree first moment Σ m·c of each body (kg·m, world axes about the world origin),
    /// after [`crate::gravity_torques`].
    #[inline]
    pub fn subtree_moments(&self) -> &[Vector3<f64>] {
        &self.subtree_moments
    }

    /// Frame Jacobian (6×nv; rows 0–2 linear velocity of the frame origin in m/s, rows 3–5
    /// angular velocity in rad/s, both world axes), after [`crate::frame_jacobian`].
    #[inline]
    pub fn jacobian(&self) -> &Jacobian {
        &self.jacobian
    }

    /// Gravity torques g(q) (N·m, N; length nv), after [`crate::gravity_torques`].
    #[inline]
    pub fn gravity_torques(&self) -> &DVector<f64> {
        &self.gravity_torques
    }

    /// Joint torques of the last [`crate::rnea`] call (N·m, N; length nv).
    #[inline]
    pub fn tau(&self) -> &DVector<f64> {
        &self.tau
    }

    /// Nonlinear effects h(q, q̇) = C q̇ + g (N·m, N; length nv), after
    /// [`crate::nonlinear_effects`] or [`crate::forward_dynamics`].
    #[inline]
    pub fn nonlinear_effects(&self) -> &DVector<f64> {
        &self.nonlinear_effects
    }

    /// Mass matrix M(q) (nv×nv, full symmetric; kg·m², kg·m, kg), after
    /// [`crate::mass_matrix`] or [`crate::forward_dynamics`].
    #[inline]
    pub fn mass_matrix(&self) -> &DMatrix<f64> {
        &self.mass_matrix
    }

    /// Lower Cholesky factor L of M (M = L Lᵀ; nv×nv, strict upper triangle zero), after
    /// [`crate::forward_dynamics`].
    #[inline]
    pub fn mass_factor(&self) -> &DMatrix<f64> {
        &self.mass_factor
    }

    /// Joint accelerations q̈ (rad/s², m/s²; length nv), after [`crate::forward_dynamics`]
    /// or [`crate::aba`].
    #[inline]
    pub fn ddq(&self) -> &DVector<f64> {
        &self.ddq
    }

    /// Gravity potential energy V_g (J), after [`crate::potential_energy`].
    #[inline]
    pub fn potential_energy(&self) -> f64 {
        self.potential_energy
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ (J), after [`crate::kinetic_energy`].
    #[inline]
    pub fn kinetic_energy(&self) -> f64 {
        self.kinetic_energy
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
