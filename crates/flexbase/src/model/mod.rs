//! The immutable kinematic and inertial model of a robot on a flexible base.
//!
//! A [`Model`] is built once from a [`ModelSpec`] (links, joints, frames, gravity and the
//! elastic base), validated, and never changes. Fixed joints are merged into their movable
//! ancestor, so every joint of a `Model` has exactly one degree of freedom and the DoF
//! order is the joint order. The first [`Model::base_dof`] DoF are the elastic base
//! `x_b`; the remaining [`Model::arm_dof`] are the actuated arm joints `θ`.
//!
//! Files: this one holds the built [`Model`], its joints and frames and the kernels'
//! hints; `spec` the description a model is built from ([`ModelSpec`]); `build` its
//! validation, limits and the tree walk that merges fixed joints ([`ModelSpec::build`]).

use nalgebra::{DMatrix, IsometryMatrix3, Matrix3, Rotation3, Unit, Vector2, Vector3};

use crate::error::ModelError;

mod build;
mod spec;

use build::{validate_base_matrices, within};
pub use build::{MAX_DOF, MAX_INERTIA, MAX_LENGTH, MAX_MASS};
pub use spec::{
    BaseSpec, FrameSpec, Inertia, JointLimits, JointSpec, JointType, LinkSpec, ModelSpec,
};

/// Kind of a one-DoF joint of a [`Model`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis; the coordinate is an angle (rad).
    Revolute,
    /// Translation along the joint axis; the coordinate is a length (m).
    Prismatic,
}

/// A one-DoF joint of a built [`Model`].
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Joint name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Parent joint (whose body carries this joint), or `None` for the fixed world.
    pub parent: Option<usize>,
    /// Placement of this joint's frame in the parent body frame at zero position.
    pub placement: IsometryMatrix3<f64>,
    /// Unit joint axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Limits as declared.
    pub limits: JointLimits,
    /// Rotor inertia reflected through the gear (kg·m², kg), on the joint's diagonal of the
    /// mass matrix ([`JointSpec::armature`]).
    pub armature: f64,
}

/// A named frame of a built [`Model`].
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Frame name.
    pub name: String,
    /// The body (joint index) that carries the frame, or `None` for the fixed world.
    pub parent: Option<usize>,
    /// Placement of the frame in the body frame.
    pub placement: IsometryMatrix3<f64>,
}

/// The immutable, validated model. See the module docs.
#[derive(Clone, Debug)]
pub struct Model {
    name: String,
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    frames: Vec<Frame>,
    gravity: Vector3<f64>,
    base_dof: usize,
    base_stiffness: DMatrix<f64>,
    base_damping: DMatrix<f64>,
    tool_frame: Option<usize>,
    /// For each joint `j`, the last joint of its subtree (DoF order is depth first), so
    /// joint `i` is in the subtree of `j` iff `j <= i <= subtree_end[j]`.
    subtree_end: Vec<usize>,
    /// Work the kernels may skip, derived from `joints`, `bodies` and `frames`.
    hints: KernelHints,
}

/// What forward kinematics may skip for each joint, body and frame: found once when the
/// model is built, as Pinocchio gets it from its joint types, instead of testing matrices
/// in the hot loop.
#[derive(Clone, Debug)]
pub(crate) struct KernelHints {
    /// Per joint: its placement rotation is exactly the identity (a pure translation).
    pub(crate) joint_pure_translation: Vec<bool>,
    /// Per joint: `Some((k, ±1))` if its axis is exactly ± the k-th joint-frame axis.
    pub(crate) joint_aligned_axis: Vec<Option<(usize, f64)>>,
    /// Per body: which parts of its inertia are non-zero.
    pub(crate) bodies: Vec<BodyHint>,
    /// Per frame: how its placement differs from its body frame.
    pub(crate) frames: Vec<FrameHint>,
    /// The plane of motion, if the model is planar (see [`PlaneHint`]).
    pub(crate) plane: Option<PlaneHint>,
}

/// Tolerance of the planarity test of [`PlaneHint::detect`]: the sine of the angle between
/// a revolute axis and the normal, and the cosine of the angle between a prismatic axis
/// and the normal, must not exceed it. Neglecting out-of-plane motion of that size changes
/// the accelerations by about this much relative, far below what the model data resolve.
pub(crate) const PLANAR_TOLERANCE: f64 = 1e-12;

/// A planar model: every revolute joint turns about ±`normal` (world) in every
/// configuration and every prismatic joint slides perpendicular to it, so the bodies move
/// in planes ⊥ `normal` and the articulated-body algorithm can run on 3-D planar vectors
/// ([`crate::dynamics::planar_aba`]).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PlaneHint {
    /// Unit normal of the plane of motion, world axes; exactly a coordinate axis
    /// (`+e_k`) when the joint axes are within [`PLANAR_TOLERANCE`] of one.
    pub(crate) normal: Vector3<f64>,
    /// In-plane unit vectors `(e1, e2)`, world axes, with `e1 × e2 = normal`.
    pub(crate) in_plane: [Vector3<f64>; 2],
    /// `Some(k)` if `normal` is the coordinate axis `e_k` (then `e1 = e_{k+1}`,
    /// `e2 = e_{k+2}`, indices mod 3).
    pub(crate) aligned: Option<usize>,
    /// Per joint, what the planar recursion reads of the joint and its body, in one
    /// compact record.
    pub(crate) joints: Vec<PlanarJoint>,
}

/// One joint and its body as the planar articulated-body algorithm reads them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PlanarJoint {
    /// The parent joint, as [`Joint::parent`].
    pub(crate) parent: Option<usize>,
    /// Revolute (else prismatic).
    pub(crate) revolute: bool,
    /// The sign σ of a revolute world axis, `axis = σ · normal` (1 for prismatic joints).
    pub(crate) axis_sign: f64,
    /// Body mass (kg).
    pub(crate) mass: f64,
    /// The joint's rotor inertia ([`Joint::armature`]; kg·m², kg).
    pub(crate) armature: f64,
    /// Body centre of mass in the joint frame (m).
    pub(crate) center_of_mass: Vector3<f64>,
    /// `nᵀ I_c n`: the body's rotational inertia about its centre of mass about the normal
    /// (kg·m²). Constant, because the body turns only about the normal.
    pub(crate) normal_inertia: f64,
    /// In-plane coordinates `(e1, e2)` (m) of the joint's placement translation, turned
    /// into world axes at q = 0: `Eᵀ R_parent(0) t`. At any q the parent has turned by
    /// its angle φ_parent about the normal, so the joint sits at
    /// `p_parent + Rot(φ_parent) · translation` in the plane.
    pub(crate) translation: Vector2<f64>,
    /// A prismatic joint's axis in the plane at q = 0, `Eᵀ R₀(0) a` (unit); zero for
    /// revolute joints.
    pub(crate) slide: Vector2<f64>,
    /// The body's centre of mass relative to its joint in the plane at q = 0,
    /// `Eᵀ R(0) c` (m).
    pub(crate) center_of_mass_in_plane: Vector2<f64>,
}

impl PlaneHint {
    /// The plane of `joints`, or `None` if they do not keep the bodies in parallel planes.
    ///
    /// The rule, exact for every configuration: pull the normal `n` back into each joint
    /// frame at q = 0 through the placement rotations, `νᵢ = R₀ᵢᵀ n`. A revolute joint
    /// turns about its axis `aᵢ`; if `aᵢ = ±νᵢ` it leaves `νᵢ` fixed, so by induction from
    /// the root `Rᵢ(q) νᵢ = n` for every q, whatever the fixed placement rotations are. A
    /// prismatic joint must have `aᵢ ⊥ νᵢ`. `n` is the first revolute joint's world axis
    /// at q = 0; a model without revolute joints is not given a plane.
    fn detect(joints: &[Joint], bodies: &[Inertia]) -> Option<Self> {
        let mut rotations: Vec<Matrix3<f64>> = Vec::with_capacity(joints.len());
        for j in joints {
            let parent = j.parent.map_or_else(Matrix3::identity, |p| rotations[p]);
            rotations.push(parent * j.placement.rotation.matrix());
        }
        let first = joints.iter().position(|j| j.kind == JointKind::Revolute)?;
        let mut normal = rotations[first] * joints[first].axis.into_inner();
        let aligned =
            (0..3).find(|&k| (0..3).all(|m| m == k || normal[m].abs() <= PLANAR_TOLERANCE));
        let in_plane = match aligned {
            Some(k) => {
                normal = Vector3::ith(k, 1.0);
                [Vector3::ith((k + 1) % 3, 1.0), Vector3::ith((k + 2) % 3, 1.0)]
            }
            None => {
                normal.normalize_mut();
                let k = normal.iamin();
                let e1 = normal.cross(&Vector3::ith(k, 1.0)).normalize();
                [e1, normal.cross(&e1)]
            }
        };
        let mut planar = Vec::with_capacity(joints.len());
        for (i, j) in joints.iter().enumerate() {
            let nu = rotations[i].transpose() * normal;
            let a = j.axis.into_inner();
            let axis_sign = match j.kind {
                JointKind::Revolute => {
                    if a.cross(&nu).norm() > PLANAR_TOLERANCE {
                        return None;
                    }
                    if a.dot(&nu) < 0.0 {
                        -1.0
                    } else {
                        1.0
                    }
                }
                JointKind::Prismatic => {
                    if a.dot(&nu).abs() > PLANAR_TOLERANCE {
                        return None;
                    }
                    1.0
                }
            };
            // The upper triangle is authoritative, as in the general path.
            let r = &bodies[i].rotational;
            let sym = crate::math::symmetric_from_upper(r);
            let project = |w: Vector3<f64>| Vector2::new(in_plane[0].dot(&w), in_plane[1].dot(&w));
            let parent_rotation = j.parent.map_or_else(Matrix3::identity, |p| rotations[p]);
            planar.push(PlanarJoint {
                parent: j.parent,
                revolute: j.kind == JointKind::Revolute,
                axis_sign,
                mass: bodies[i].mass,
                armature: j.armature,
                center_of_mass: bodies[i].center_of_mass,
                normal_inertia: nu.dot(&(sym * nu)),
                translation: project(parent_rotation * j.placement.translation.vector),
                slide: match j.kind {
                    JointKind::Revolute => Vector2::zeros(),
                    JointKind::Prismatic => project(rotations[i] * a),
                },
                center_of_mass_in_plane: project(rotations[i] * bodies[i].center_of_mass),
            });
        }
        Some(Self { normal, in_plane, aligned, joints: planar })
    }
}

/// The shape of a body's inertia, for [`KernelHints`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BodyHint {
    /// No mass and no rotational inertia: the spatial inertia is zero.
    Massless,
    /// Zero rotational inertia about the centre of mass.
    PointMass,
    /// Diagonal rotational inertia in the joint frame.
    Diagonal,
    /// Any symmetric rotational inertia.
    General,
}

/// A frame's placement in its body frame, for [`KernelHints`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum FrameHint {
    /// The identity: the frame is its body frame.
    Coincident,
    /// A pure translation.
    Translated,
    /// Any placement.
    General,
}

impl KernelHints {
    fn new(joints: &[Joint], bodies: &[Inertia], frames: &[Frame]) -> Self {
        let identity = |r: &Rotation3<f64>| *r.matrix() == Matrix3::identity();
        let aligned = |a: &Vector3<f64>| match (a.x, a.y, a.z) {
            (x, 0.0, 0.0) if x.abs() == 1.0 => Some((0, x)),
            (0.0, y, 0.0) if y.abs() == 1.0 => Some((1, y)),
            (0.0, 0.0, z) if z.abs() == 1.0 => Some((2, z)),
            _ => None,
        };
        let body = |b: &Inertia| {
            let i = &b.rotational;
            if *i == Matrix3::zeros() {
                if b.mass == 0.0 {
                    BodyHint::Massless
                } else {
                    BodyHint::PointMass
                }
            } else if i[(0, 1)] == 0.0 && i[(0, 2)] == 0.0 && i[(1, 2)] == 0.0 {
                BodyHint::Diagonal
            } else {
                BodyHint::General
            }
        };
        let frame = |f: &Frame| {
            if !identity(&f.placement.rotation) {
                FrameHint::General
            } else if f.placement.translation.vector == Vector3::zeros() {
                FrameHint::Coincident
            } else {
                FrameHint::Translated
            }
        };
        Self {
            joint_pure_translation: joints
                .iter()
                .map(|j| identity(&j.placement.rotation))
                .collect(),
            joint_aligned_axis: joints.iter().map(|j| aligned(&j.axis.into_inner())).collect(),
            bodies: bodies.iter().map(body).collect(),
            frames: frames.iter().map(frame).collect(),
            plane: PlaneHint::detect(joints, bodies),
        }
    }
}

impl Model {
    /// Model name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Number of degrees of freedom `m + n` (one per joint).
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
    /// Number of elastic base DoF `m` (the first `m` joints).
    pub fn base_dof(&self) -> usize {
        self.base_dof
    }
    /// Number of actuated arm DoF `n = dof − m`.
    pub fn arm_dof(&self) -> usize {
        self.joints.len() - self.base_dof
    }
    /// Joints in DoF order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }
    /// Mass properties of the body carried by each joint, in the joint frame.
    pub fn bodies(&self) -> &[Inertia] {
        &self.bodies
    }
    /// Named frames (every link, plus declared frames).
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }
    /// Gravity acceleration in the world frame (m/s²).
    pub fn gravity(&self) -> Vector3<f64> {
        self.gravity
    }
    /// Base stiffness `K_b` (m×m; N/m, N·m/rad).
    pub fn base_stiffness(&self) -> &DMatrix<f64> {
        &self.base_stiffness
    }
    /// Base damping `D_b` (m×m; N·s/m, N·m·s/rad).
    pub fn base_damping(&self) -> &DMatrix<f64> {
        &self.base_damping
    }
    /// Index of the default tool frame, if the model declares one.
    pub fn tool_frame(&self) -> Option<usize> {
        self.tool_frame
    }
    /// Index of the frame named `name`.
    pub fn frame_index(&self, name: &str) -> Option<usize> {
        self.frames.iter().position(|f| f.name == name)
    }
    /// Index of the joint named `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
    /// What the kernels may skip (see [`KernelHints`]).
    #[inline]
    pub(crate) fn hints(&self) -> &KernelHints {
        &self.hints
    }
    /// The unit normal (world axes) of the plane the bodies move in, if the model is
    /// planar: every revolute joint turns about ± this axis and every prismatic joint
    /// slides perpendicular to it, in every configuration (checked once when the model is
    /// built, to a tolerance of 1e-12). [`crate::aba`] then runs a planar articulated-body
    /// algorithm. The sign is arbitrary (a coordinate axis is returned as `+e_k`).
    ///
    /// ```
    /// let model = flexbase::builtin::paper_model();
    /// assert_eq!(model.plane_normal(), Some(nalgebra::Vector3::z()));
    /// ```
    pub fn plane_normal(&self) -> Option<Vector3<f64>> {
        self.hints.plane.as_ref().map(|p| p.normal)
    }
    /// Whether joint `i` moves the body carried by joint `k` (i is `k` or an ancestor).
    #[inline]
    pub fn supports(&self, i: usize, k: usize) -> bool {
        i <= k && k <= self.subtree_end[i]
    }
    /// Total mass of all moving bodies (kg).
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.mass).sum()
    }
    /// A copy of this model with a different base stiffness and damping (for model
    /// mismatch studies). Validates them like [`ModelSpec::build`].
    pub fn with_base(
        &self,
        stiffness: DMatrix<f64>,
        damping: DMatrix<f64>,
    ) -> Result<Model, ModelError> {
        validate_base_matrices(self.base_dof, &stiffness, &damping)?;
        let mut m = self.clone();
        m.base_stiffness = stiffness;
        m.base_damping = damping;
        Ok(m)
    }
    /// A copy of this model with new masses (kg) for the arm bodies (DoF m..), each body's
    /// rotational inertia scaled by the same ratio and its centre of mass kept (a heavier
    /// or lighter arm).
    pub fn with_arm_masses(&self, masses: &[f64]) -> Result<Model, ModelError> {
        let m0 = self.base_dof;
        let mut out = self.clone();
        for (k, &mass) in masses.iter().enumerate() {
            let body = &mut out.bodies[m0 + k];
            let name = &self.joints[m0 + k].name;
            if !(mass.is_finite() && mass >= 0.0) {
                return Err(ModelError::InvalidMass { link: name.clone(), value: mass });
            }
            within(|| format!("the mass of the body of joint `{name}` (kg)"), mass, MAX_MASS)?;
            if body.mass > 0.0 {
                body.rotational *= mass / body.mass;
            } else if mass > 0.0 {
                return Err(ModelError::InvalidMass { link: name.clone(), value: mass });
            }
            body.mass = mass;
        }
        out.hints = KernelHints::new(&out.joints, &out.bodies, &out.frames);
        Ok(out)
    }

    /// A copy of this model with rotor inertias `armature` (one per arm joint, in DoF order
    /// from `base_dof()`; kg·m² revolute, kg prismatic; finite, ≥ 0) replacing the arm
    /// joints' [`Joint::armature`]. The base joints keep theirs.
    ///
    /// # Errors
    /// [`ModelError::ArmatureLength`] for a wrong count, [`ModelError::InvalidArmature`] for
    /// a negative or non-finite value, [`ModelError::OutOfRange`] beyond [`MAX_INERTIA`].
    pub fn with_armature(&self, armature: &[f64]) -> Result<Model, ModelError> {
        let m0 = self.base_dof;
        if armature.len() != self.arm_dof() {
            return Err(ModelError::ArmatureLength {
                expected: self.arm_dof(),
                got: armature.len(),
            });
        }
        let mut out = self.clone();
        for (k, &a) in armature.iter().enumerate() {
            let joint = &mut out.joints[m0 + k];
            if !(a.is_finite() && a >= 0.0) {
                return Err(ModelError::InvalidArmature { joint: joint.name.clone(), value: a });
            }
            let name = &joint.name;
            within(|| format!("the armature of joint `{name}` (kg·m², kg)"), a, MAX_INERTIA)?;
            joint.armature = a;
        }
        out.hints = KernelHints::new(&out.joints, &out.bodies, &out.frames);
        Ok(out)
    }

    /// The arm joints' rotor inertias ([`Joint::armature`]; kg·m², kg), in DoF order from
    /// `base_dof()` (allocates).
    pub fn arm_armature(&self) -> Vec<f64> {
        self.joints[self.base_dof..].iter().map(|j| j.armature).collect()
    }

    /// A copy of this model with a point mass `mass` (kg) added at `position` (m) in the
    /// frame `frame` (a payload).
    pub fn with_payload(
        &self,
        frame: usize,
        mass: f64,
        position: Vector3<f64>,
    ) -> Result<Model, ModelError> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(ModelError::InvalidMass { link: "payload".into(), value: mass });
        }
        within(|| "the payload mass (kg)".into(), mass, MAX_MASS)?;
        for &v in position.iter() {
            within(|| "a payload position coordinate (m)".into(), v, MAX_LENGTH)?;
        }
        let f = &self.frames[frame];
        let Some(body) = f.parent else {
            return Err(ModelError::PayloadOnWorld { frame: f.name.clone() });
        };
        let at = f.placement.rotation * position + f.placement.translation.vector;
        let payload = Inertia::point_mass(mass, at);
        let mut m = self.clone();
        m.bodies[body] = m.bodies[body].combined(&payload);
        m.hints = KernelHints::new(&m.joints, &m.bodies, &m.frames);
        Ok(m)
    }
}
