//! A model's description before it is built: links, joints, frames, gravity and the
//! elastic base, in the units stated on each field.

use nalgebra::{DMatrix, Isometry3, IsometryMatrix3, Matrix3, Vector3};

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
    /// Rotor inertia reflected through the gear (kg·m² for a revolute joint, kg for a
    /// prismatic one; ≥ 0, default 0): added to the joint's diagonal of the mass matrix, as
    /// MJCF's `armature`. A motor of inertia `J_r` behind a gear of ratio `k` gives
    /// `k² J_r`. The gyroscopic coupling of a spinning rotor with the link (Spong's
    /// "reduced" model neglects it, as MuJoCo does) is not modelled.
    pub armature: f64,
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

/// Everything needed to build a [`Model`](super::Model); the common target of the TOML and URDF readers.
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
