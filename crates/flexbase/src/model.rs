//! The immutable kinematic and inertial model of a robot on a flexible base.
//!
//! A [`Model`] is built once from a [`ModelSpec`] (links, joints, frames, gravity and the
//! elastic base), validated, and never changes. Fixed joints are merged into their movable
//! ancestor, so every joint of a `Model` has exactly one degree of freedom and the DoF
//! order is the joint order. The first [`Model::base_dof`] DoF are the elastic base
//! `x_b`; the remaining [`Model::arm_dof`] are the actuated arm joints `θ`.

use nalgebra::{DMatrix, Isometry3, IsometryMatrix3, Matrix3, Rotation3, Unit, Vector2, Vector3};

use crate::error::ModelError;

/// Kind of a one-DoF joint of a [`Model`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the joint axis; the coordinate is an angle (rad).
    Revolute,
    /// Translation along the joint axis; the coordinate is a length (m).
    Prismatic,
}

/// Kind of a joint in a [`ModelSpec`]; fixed joints are merged away when the model is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointType {
    /// Rotation about the axis (rad).
    Revolute,
    /// Translation along the axis (m).
    Prismatic,
    /// No motion: the child link is rigidly attached to the parent.
    Fixed,
}

/// Optional joint limits, in the joint's units (rad or m, rad/s or m/s, N·m or N).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (rad or m).
    pub lower: Option<f64>,
    /// Upper position limit (rad or m).
    pub upper: Option<f64>,
    /// Velocity magnitude limit (rad/s or m/s).
    pub velocity: Option<f64>,
    /// Effort magnitude limit (N·m or N).
    pub effort: Option<f64>,
}

/// Mass properties of a rigid body, expressed in the body's own frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    /// Mass (kg). Zero for a massless link.
    pub mass: f64,
    /// Centre of mass in the body frame (m).
    pub center_of_mass: Vector3<f64>,
    /// Rotational inertia about the centre of mass, body-frame axes (kg·m²).
    pub rotational: Matrix3<f64>,
}

impl Inertia {
    /// A massless body.
    pub fn zero() -> Self {
        Self { mass: 0.0, center_of_mass: Vector3::zeros(), rotational: Matrix3::zeros() }
    }

    /// A point mass `mass` (kg) at `position` (m, body frame).
    pub fn point_mass(mass: f64, position: Vector3<f64>) -> Self {
        Self { mass, center_of_mass: position, rotational: Matrix3::zeros() }
    }

    /// This inertia seen from another frame: `placement` maps this body's frame into the
    /// other one (`p_other = placement * p_this`).
    pub fn transformed(&self, placement: &IsometryMatrix3<f64>) -> Self {
        let r = placement.rotation.matrix();
        Self {
            mass: self.mass,
            center_of_mass: placement.rotation * self.center_of_mass + placement.translation.vector,
            rotational: r * self.rotational * r.transpose(),
        }
    }

    /// The sum of two inertias expressed in the same frame (parallel-axis theorem).
    pub fn combined(&self, other: &Inertia) -> Self {
        let mass = self.mass + other.mass;
        if mass == 0.0 {
            return Self::zero();
        }
        let com = (self.center_of_mass * self.mass + other.center_of_mass * other.mass) / mass;
        let shift = |m: f64, c: Vector3<f64>| {
            let d = c - com;
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * m
        };
        Self {
            mass,
            center_of_mass: com,
            rotational: self.rotational
                + other.rotational
                + shift(self.mass, self.center_of_mass)
                + shift(other.mass, other.center_of_mass),
        }
    }
}

/// A link of a [`ModelSpec`]: a name and its mass properties in the link frame.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkSpec {
    /// Unique link name.
    pub name: String,
    /// Mass properties in the link frame.
    pub inertia: Inertia,
}

/// A joint of a [`ModelSpec`], connecting a parent link to a child link.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    /// Unique joint name.
    pub name: String,
    /// Revolute, prismatic or fixed.
    pub joint_type: JointType,
    /// Name of the parent link.
    pub parent: String,
    /// Name of the child link.
    pub child: String,
    /// Placement of the joint frame in the parent link frame at zero joint position.
    pub placement: Isometry3<f64>,
    /// Joint axis in the joint frame (need not be normalised; must be non-zero for
    /// revolute and prismatic joints).
    pub axis: Vector3<f64>,
    /// Optional limits.
    pub limits: JointLimits,
}

/// A named frame (tool, sensor) rigidly attached to a link.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameSpec {
    /// Unique frame name (links are frames too, under their own names).
    pub name: String,
    /// Name of the link the frame is attached to.
    pub link: String,
    /// Placement of the frame in the link frame.
    pub placement: Isometry3<f64>,
}

/// The elastic base: joints that are springs and dampers instead of actuators.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseSpec {
    /// Names of the elastic joints; they must be the first DoF of the chain, in order.
    pub joints: Vec<String>,
    /// Base stiffness `K_b` (m×m, symmetric positive definite; N/m, N·m/rad).
    pub stiffness: DMatrix<f64>,
    /// Base damping `D_b` (m×m, symmetric positive semi-definite; N·s/m, N·m·s/rad).
    pub damping: DMatrix<f64>,
}

/// Everything needed to build a [`Model`]; the common target of the TOML and URDF readers.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelSpec {
    /// Model name.
    pub name: String,
    /// Links; the one link that is nobody's child is the fixed world (root).
    pub links: Vec<LinkSpec>,
    /// Joints, each connecting two links.
    pub joints: Vec<JointSpec>,
    /// Extra named frames.
    pub frames: Vec<FrameSpec>,
    /// Gravity acceleration in the world frame (m/s²), e.g. `(0, 0, -9.81)`.
    pub gravity: Vector3<f64>,
    /// The elastic base, if any.
    pub base: Option<BaseSpec>,
    /// Name of the frame used as the tool by default.
    pub tool_frame: Option<String>,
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
            let sym = Matrix3::new(
                r[(0, 0)],
                r[(0, 1)],
                r[(0, 2)],
                r[(0, 1)],
                r[(1, 1)],
                r[(1, 2)],
                r[(0, 2)],
                r[(1, 2)],
                r[(2, 2)],
            );
            let project = |w: Vector3<f64>| Vector2::new(in_plane[0].dot(&w), in_plane[1].dot(&w));
            let parent_rotation = j.parent.map_or_else(Matrix3::identity, |p| rotations[p]);
            planar.push(PlanarJoint {
                parent: j.parent,
                revolute: j.kind == JointKind::Revolute,
                axis_sign,
                mass: bodies[i].mass,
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

/// The largest mass of a link, payload or arm-mass override (kg). Far above any robot,
/// far below where the mass matrix (mass × length²) or gravity torques overflow.
pub const MAX_MASS: f64 = 1e9;

/// The largest magnitude of a rotational inertia entry (kg·m²).
pub const MAX_INERTIA: f64 = 1e12;

/// The largest magnitude of a length: a joint or frame origin, a centre of mass (m).
pub const MAX_LENGTH: f64 = 1e6;

/// An [`ModelError::OutOfRange`] if `value` is beyond `limit` in magnitude.
fn within(what: impl FnOnce() -> String, value: f64, limit: f64) -> Result<(), ModelError> {
    if value.abs() > limit {
        return Err(ModelError::OutOfRange { what: what(), value, limit });
    }
    Ok(())
}

/// Checks a joint or frame origin's translation against [`MAX_LENGTH`].
fn origin_within(what: &str, iso: &Isometry3<f64>) -> Result<(), ModelError> {
    for &v in iso.translation.vector.iter() {
        within(|| format!("a coordinate of the origin of {what}"), v, MAX_LENGTH)?;
    }
    Ok(())
}

fn finite_iso(iso: &Isometry3<f64>) -> bool {
    iso.translation.vector.iter().all(|v| v.is_finite())
        && iso.rotation.coords.iter().all(|v| v.is_finite())
}

fn to_matrix_iso(iso: &Isometry3<f64>) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(iso.translation, iso.rotation.to_rotation_matrix())
}

/// Checks that an inertia is physical; `what` names the link.
pub(crate) fn validate_inertia(link: &str, inertia: &Inertia) -> Result<(), ModelError> {
    let m = inertia.mass;
    if !m.is_finite() || m < 0.0 {
        return Err(ModelError::InvalidMass { link: link.into(), value: m });
    }
    if inertia.center_of_mass.iter().any(|v| !v.is_finite())
        || inertia.rotational.iter().any(|v| !v.is_finite())
    {
        return Err(ModelError::NonFinite { what: format!("inertia of link `{link}`") });
    }
    within(|| format!("the mass of link `{link}` (kg)"), m, MAX_MASS)?;
    for &v in inertia.center_of_mass.iter() {
        within(|| format!("a centre-of-mass coordinate of link `{link}` (m)"), v, MAX_LENGTH)?;
    }
    for &v in inertia.rotational.iter() {
        within(|| format!("a rotational inertia entry of link `{link}` (kg·m²)"), v, MAX_INERTIA)?;
    }
    let i = &inertia.rotational;
    let asym = (i - i.transpose()).abs().max();
    let scale = i.abs().max().max(1e-300);
    if asym > 1e-9 * scale {
        return Err(ModelError::InvalidInertia {
            link: link.into(),
            reason: format!("not symmetric (asymmetry {asym:e})"),
        });
    }
    let eig = i.symmetric_eigen().eigenvalues;
    let tol = 1e-12 * scale;
    if eig.iter().any(|&l| l < -tol) {
        return Err(ModelError::InvalidInertia {
            link: link.into(),
            reason: format!("not positive semi-definite (eigenvalues {:?})", eig.as_slice()),
        });
    }
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    if a + b < c - tol || a + c < b - tol || b + c < a - tol {
        return Err(ModelError::InvalidInertia {
            link: link.into(),
            reason: format!(
                "principal moments {a:e}, {b:e}, {c:e} violate the triangle inequality"
            ),
        });
    }
    Ok(())
}

fn validate_base_matrices(
    m: usize,
    stiffness: &DMatrix<f64>,
    damping: &DMatrix<f64>,
) -> Result<(), ModelError> {
    for (name, mat) in [("stiffness", stiffness), ("damping", damping)] {
        if mat.nrows() != m || mat.ncols() != m {
            return Err(ModelError::BaseDimension {
                matrix: name,
                expected: m,
                rows: mat.nrows(),
                cols: mat.ncols(),
            });
        }
        if mat.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NonFinite { what: format!("base {name}") });
        }
        let scale = mat.abs().max().max(1e-300);
        if (mat - mat.transpose()).abs().max() > 1e-12 * scale {
            return Err(ModelError::BaseNotSymmetric { matrix: name });
        }
    }
    if m > 0 {
        let eig = stiffness.clone().symmetric_eigen().eigenvalues;
        let min = eig.min();
        if min <= 0.0 {
            return Err(ModelError::BaseNotPositiveDefinite {
                matrix: "stiffness",
                min_eigenvalue: min,
            });
        }
        let eig = damping.clone().symmetric_eigen().eigenvalues;
        let min = eig.min();
        if min < -1e-12 * damping.abs().max() {
            return Err(ModelError::BaseNotPositiveDefinite {
                matrix: "damping",
                min_eigenvalue: min,
            });
        }
    }
    Ok(())
}

impl ModelSpec {
    /// Validates the description and builds the [`Model`]: fixed joints are merged into
    /// their movable ancestor, links become frames, and the elastic base is checked to be
    /// the first DoF with a symmetric positive-definite stiffness.
    pub fn build(&self) -> Result<Model, ModelError> {
        if !self.gravity.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { what: "gravity".into() });
        }
        // Links by name.
        let mut link_index = std::collections::HashMap::new();
        for (i, l) in self.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(ModelError::DuplicateName { kind: "link", name: l.name.clone() });
            }
            validate_inertia(&l.name, &l.inertia)?;
        }
        if self.links.is_empty() {
            return Err(ModelError::NoLinks);
        }
        let dof = self.joints.iter().filter(|j| j.joint_type != JointType::Fixed).count();
        if dof > MAX_DOF {
            return Err(ModelError::TooManyDof { dof, limit: MAX_DOF });
        }
        let mut joint_names = std::collections::HashSet::new();
        let mut parent_of: Vec<Option<usize>> = vec![None; self.links.len()]; // joint index
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); self.links.len()];
        for (j, js) in self.joints.iter().enumerate() {
            if !joint_names.insert(js.name.as_str()) {
                return Err(ModelError::DuplicateName { kind: "joint", name: js.name.clone() });
            }
            let p = *link_index.get(js.parent.as_str()).ok_or_else(|| ModelError::UnknownLink {
                joint: js.name.clone(),
                link: js.parent.clone(),
            })?;
            let c = *link_index.get(js.child.as_str()).ok_or_else(|| ModelError::UnknownLink {
                joint: js.name.clone(),
                link: js.child.clone(),
            })?;
            if let Some(other) = parent_of[c] {
                return Err(ModelError::MultipleParents {
                    link: js.child.clone(),
                    joints: [self.joints[other].name.clone(), js.name.clone()],
                });
            }
            parent_of[c] = Some(j);
            children[p].push(j);
            if !finite_iso(&js.placement) {
                return Err(ModelError::NonFinite {
                    what: format!("origin of joint `{}`", js.name),
                });
            }
            origin_within(&format!("joint `{}` (m)", js.name), &js.placement)?;
            if js.joint_type != JointType::Fixed {
                if !js.axis.iter().all(|v| v.is_finite()) {
                    return Err(ModelError::NonFinite {
                        what: format!("axis of joint `{}`", js.name),
                    });
                }
                if js.axis.norm() < 1e-12 {
                    return Err(ModelError::ZeroAxis { joint: js.name.clone() });
                }
            }
            let l = &js.limits;
            for (what, v) in [
                ("lower", l.lower),
                ("upper", l.upper),
                ("velocity", l.velocity),
                ("effort", l.effort),
            ] {
                if let Some(v) = v {
                    if !v.is_finite() {
                        return Err(ModelError::InvalidLimit {
                            joint: js.name.clone(),
                            limit: what,
                            value: v,
                        });
                    }
                }
            }
            if let (Some(lo), Some(hi)) = (l.lower, l.upper) {
                if lo > hi {
                    return Err(ModelError::InvalidLimit {
                        joint: js.name.clone(),
                        limit: "lower",
                        value: lo,
                    });
                }
            }
            for (what, v) in [("velocity", l.velocity), ("effort", l.effort)] {
                if let Some(v) = v {
                    if v < 0.0 {
                        return Err(ModelError::InvalidLimit {
                            joint: js.name.clone(),
                            limit: what,
                            value: v,
                        });
                    }
                }
            }
        }
        let roots: Vec<usize> = (0..self.links.len()).filter(|&l| parent_of[l].is_none()).collect();
        if roots.len() != 1 {
            return Err(ModelError::NotATree {
                roots: roots.iter().map(|&l| self.links[l].name.clone()).collect(),
            });
        }
        let root = roots[0];

        // Depth-first walk from the root assigns DoF indices (parents before children,
        // subtrees contiguous) and merges fixed joints into their movable ancestor.
        let mut walk = Walk {
            spec: self,
            link_index: &link_index,
            children: &children,
            owner: vec![None; self.links.len()],
            joints: Vec::new(),
            bodies: Vec::new(),
            subtree_end: Vec::new(),
            visited: 0,
        };
        walk.visit(root);
        if walk.visited != self.links.len() {
            // Every link has a parent but some are not below the root: a detached loop.
            let links = (0..self.links.len())
                .filter(|&l| walk.owner[l].is_none())
                .map(|l| self.links[l].name.clone())
                .collect();
            return Err(ModelError::Unreachable { root: self.links[root].name.clone(), links });
        }
        let Walk { owner, joints, bodies, subtree_end, .. } = walk;

        // Frames: every link, then declared frames.
        let mut frames: Vec<Frame> = Vec::new();
        for (l, link) in self.links.iter().enumerate() {
            let (body, placement) = owner[l].expect("all links visited");
            frames.push(Frame { name: link.name.clone(), parent: body, placement });
        }
        for fs in &self.frames {
            if frames.iter().any(|f| f.name == fs.name) {
                return Err(ModelError::DuplicateName { kind: "frame", name: fs.name.clone() });
            }
            let l = *link_index.get(fs.link.as_str()).ok_or_else(|| {
                ModelError::UnknownFrameLink { frame: fs.name.clone(), link: fs.link.clone() }
            })?;
            if !finite_iso(&fs.placement) {
                return Err(ModelError::NonFinite {
                    what: format!("origin of frame `{}`", fs.name),
                });
            }
            origin_within(&format!("frame `{}` (m)", fs.name), &fs.placement)?;
            let (body, placement) = owner[l].expect("all links visited");
            frames.push(Frame {
                name: fs.name.clone(),
                parent: body,
                placement: placement * to_matrix_iso(&fs.placement),
            });
        }
        let tool_frame = match &self.tool_frame {
            None => None,
            Some(name) => Some(
                frames
                    .iter()
                    .position(|f| &f.name == name)
                    .ok_or_else(|| ModelError::UnknownFrame { frame: name.clone() })?,
            ),
        };

        // The elastic base.
        let (base_dof, base_stiffness, base_damping) = match &self.base {
            None => (0, DMatrix::zeros(0, 0), DMatrix::zeros(0, 0)),
            Some(b) => {
                for (k, name) in b.joints.iter().enumerate() {
                    match joints.iter().position(|j| &j.name == name) {
                        None => {
                            if self.joints.iter().any(|j| &j.name == name) {
                                return Err(ModelError::FixedBaseJoint { joint: name.clone() });
                            }
                            return Err(ModelError::UnknownJoint { joint: name.clone() });
                        }
                        Some(i) if i != k => {
                            return Err(ModelError::BaseNotLeading {
                                joint: name.clone(),
                                dof: i,
                                expected: k,
                            })
                        }
                        Some(_) => {}
                    }
                }
                let m = b.joints.len();
                validate_base_matrices(m, &b.stiffness, &b.damping)?;
                (m, b.stiffness.clone(), b.damping.clone())
            }
        };
        if joints.is_empty() {
            return Err(ModelError::NoJoints);
        }
        let hints = KernelHints::new(&joints, &bodies, &frames);
        Ok(Model {
            hints,
            name: self.name.clone(),
            joints,
            bodies,
            frames,
            gravity: self.gravity,
            base_dof,
            base_stiffness,
            base_damping,
            tool_frame,
            subtree_end,
        })
    }
}

struct Walk<'a> {
    spec: &'a ModelSpec,
    link_index: &'a std::collections::HashMap<&'a str, usize>,
    children: &'a [Vec<usize>],
    /// For each link: the body (built joint index, `None` = world) it belongs to and its
    /// placement in that body's frame.
    owner: Vec<Option<(Option<usize>, IsometryMatrix3<f64>)>>,
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    subtree_end: Vec<usize>,
    visited: usize,
}

/// The most movable (revolute or prismatic) joints a model may have: its mass matrix is
/// then 8 MB, and a step stays well below a second. Fixed joints are not counted (they are
/// merged into their parent body), and a tree of any depth is walked without recursion.
pub const MAX_DOF: usize = 1000;

/// One pending step of the depth-first walk (an explicit stack instead of recursion, so a
/// chain of any length cannot overflow the thread's stack).
enum WalkStep {
    /// Visit a link: record its owner body and merge its inertia.
    Link { link: usize, body: Option<usize>, link_in_body: IsometryMatrix3<f64> },
    /// Take joint `joint` out of a link owned by `body`, placed at `link_in_body` in it.
    Joint { joint: usize, body: Option<usize>, link_in_body: IsometryMatrix3<f64> },
    /// The subtree of built joint `idx` is complete.
    Close { idx: usize },
}

impl Walk<'_> {
    /// Walks the tree below `root` in depth-first order (children in declaration order):
    /// the same DoF order and inertia merging as a recursive walk, without recursion.
    fn visit(&mut self, root: usize) {
        let mut stack = vec![WalkStep::Link {
            link: root,
            body: None,
            link_in_body: IsometryMatrix3::identity(),
        }];
        while let Some(step) = stack.pop() {
            match step {
                WalkStep::Link { link, body, link_in_body } => {
                    self.visited += 1;
                    self.owner[link] = Some((body, link_in_body));
                    // Mass fixed to the world does not enter the dynamics.
                    if let Some(b) = body {
                        let inertia = self.spec.links[link].inertia.transformed(&link_in_body);
                        self.bodies[b] = self.bodies[b].combined(&inertia);
                    }
                    // Reversed, so the first child is popped (and numbered) first.
                    for &j in self.children[link].iter().rev() {
                        stack.push(WalkStep::Joint { joint: j, body, link_in_body });
                    }
                }
                WalkStep::Joint { joint, body, link_in_body } => {
                    let js = &self.spec.joints[joint];
                    let child = self.link_index[js.child.as_str()];
                    let placement = link_in_body * to_matrix_iso(&js.placement);
                    let kind = match js.joint_type {
                        JointType::Fixed => {
                            stack.push(WalkStep::Link {
                                link: child,
                                body,
                                link_in_body: placement,
                            });
                            continue;
                        }
                        JointType::Revolute => JointKind::Revolute,
                        JointType::Prismatic => JointKind::Prismatic,
                    };
                    let idx = self.joints.len();
                    self.joints.push(Joint {
                        name: js.name.clone(),
                        kind,
                        parent: body,
                        placement,
                        axis: Unit::new_normalize(js.axis),
                        limits: js.limits,
                    });
                    self.bodies.push(Inertia::zero());
                    self.subtree_end.push(idx);
                    stack.push(WalkStep::Close { idx });
                    stack.push(WalkStep::Link {
                        link: child,
                        body: Some(idx),
                        link_in_body: IsometryMatrix3::identity(),
                    });
                }
                WalkStep::Close { idx } => self.subtree_end[idx] = self.joints.len() - 1,
            }
        }
    }
}
