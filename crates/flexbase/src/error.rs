//! Typed errors of the library, one enum per concern.

/// A model description that cannot be built into a valid [`crate::Model`].
///
/// Every variant names the culprit (link, joint, frame or matrix) and the bad value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The description has no links.
    #[error("the model has no links")]
    NoLinks,
    /// The description has no movable joints.
    #[error("the model has no revolute or prismatic joint")]
    NoJoints,
    /// Two links, joints or frames share a name.
    #[error("duplicate {kind} name `{name}`")]
    DuplicateName {
        /// "link", "joint" or "frame".
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A joint refers to a link that does not exist.
    #[error("joint `{joint}` refers to unknown link `{link}`")]
    UnknownLink {
        /// Joint name.
        joint: String,
        /// The missing link.
        link: String,
    },
    /// A frame is attached to a link that does not exist.
    #[error("frame `{frame}` is attached to unknown link `{link}`")]
    UnknownFrameLink {
        /// Frame name.
        frame: String,
        /// The missing link.
        link: String,
    },
    /// A named frame does not exist.
    #[error("unknown frame `{frame}`")]
    UnknownFrame {
        /// The missing frame.
        frame: String,
    },
    /// A named joint does not exist.
    #[error("unknown joint `{joint}`")]
    UnknownJoint {
        /// The missing joint.
        joint: String,
    },
    /// A link is the child of two joints (a loop).
    #[error("link `{link}` is the child of two joints, `{}` and `{}` (kinematic loops are not supported)", joints[0], joints[1])]
    MultipleParents {
        /// The link.
        link: String,
        /// The two joints.
        joints: [String; 2],
    },
    /// The links do not form one tree with one root.
    #[error("the links do not form a single tree: root candidates {roots:?} (need exactly one link that is no joint's child, and every link connected to it)")]
    NotATree {
        /// Links that are nobody's child.
        roots: Vec<String>,
    },
    /// Links that are not below the root (they form a loop of their own).
    #[error(
        "links {links:?} are not connected to the root link `{root}` (a detached kinematic loop)"
    )]
    Unreachable {
        /// The root link.
        root: String,
        /// The links not reached from it.
        links: Vec<String>,
    },
    /// A negative or non-finite mass.
    #[error("link `{link}`: mass must be finite and non-negative, got {value}")]
    InvalidMass {
        /// Link name.
        link: String,
        /// The bad mass (kg).
        value: f64,
    },
    /// A negative or non-finite rotor inertia.
    #[error(
        "joint `{joint}`: armature (rotor inertia) must be finite and non-negative, got {value}"
    )]
    InvalidArmature {
        /// Joint name.
        joint: String,
        /// The bad value (kg·m², kg).
        value: f64,
    },
    /// A list of rotor inertias of the wrong length.
    #[error("armature: expected one value per arm joint ({expected}), got {got}")]
    ArmatureLength {
        /// The number of arm joints.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A rotor inertia on a fixed joint (it has no motion to add inertia to).
    #[error("joint `{joint}` is fixed and cannot have an armature (rotor inertia)")]
    ArmatureOnFixedJoint {
        /// Joint name.
        joint: String,
    },
    /// A rotational inertia that no rigid body can have.
    #[error("link `{link}`: rotational inertia is not physical: {reason}")]
    InvalidInertia {
        /// Link name.
        link: String,
        /// What is wrong.
        reason: String,
    },
    /// A NaN or infinite number.
    #[error("{what} contains a non-finite number")]
    NonFinite {
        /// Where.
        what: String,
    },
    /// A revolute or prismatic joint with a zero axis.
    #[error("joint `{joint}` has a zero axis")]
    ZeroAxis {
        /// Joint name.
        joint: String,
    },
    /// A bad limit value.
    #[error("joint `{joint}`: invalid {limit} limit {value}")]
    InvalidLimit {
        /// Joint name.
        joint: String,
        /// "lower", "upper", "velocity" or "effort".
        limit: &'static str,
        /// The bad value.
        value: f64,
    },
    /// An elastic base joint is a fixed joint.
    #[error("base joint `{joint}` is fixed; elastic base joints must be revolute or prismatic")]
    FixedBaseJoint {
        /// Joint name.
        joint: String,
    },
    /// The elastic base joints are not the leading DoF of the chain.
    #[error("base joint `{joint}` is DoF {dof} but must be DoF {expected}: the elastic base must be the first joints of the chain, in order")]
    BaseNotLeading {
        /// Joint name.
        joint: String,
        /// Its DoF index.
        dof: usize,
        /// The index it should have.
        expected: usize,
    },
    /// A base matrix of the wrong size.
    #[error("base {matrix} must be {expected}×{expected}, got {rows}×{cols}")]
    BaseDimension {
        /// "stiffness" or "damping".
        matrix: &'static str,
        /// Number of base joints.
        expected: usize,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// A base matrix that is not symmetric.
    #[error("base {matrix} is not symmetric")]
    BaseNotSymmetric {
        /// "stiffness" or "damping".
        matrix: &'static str,
    },
    /// A base matrix that is not positive (semi-)definite.
    #[error("base {matrix} is not positive definite (smallest eigenvalue {min_eigenvalue:e})")]
    BaseNotPositiveDefinite {
        /// "stiffness" or "damping".
        matrix: &'static str,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// More movable joints than [`crate::model::MAX_DOF`]: the dense matrices of the
    /// dynamics (mass matrix, Jacobians) grow as the square of the DoF.
    #[error("the model has {dof} revolute or prismatic joints; at most {limit} are accepted")]
    TooManyDof {
        /// Movable joints in the description.
        dof: usize,
        /// The limit.
        limit: usize,
    },
    /// A finite value beyond the model's magnitude limits ([`crate::model::MAX_MASS`],
    /// [`crate::model::MAX_INERTIA`], [`crate::model::MAX_LENGTH`]): the dynamics would
    /// overflow to ∞ or NaN at some configuration.
    #[error("{what} is {value:e}, beyond the accepted magnitude {limit:e}")]
    OutOfRange {
        /// What the value is, naming its link, joint or frame.
        what: String,
        /// The value.
        value: f64,
        /// The largest accepted magnitude.
        limit: f64,
    },
    /// A payload cannot be attached to a world-fixed frame.
    #[error("frame `{frame}` is fixed to the world; a payload there has no effect")]
    PayloadOnWorld {
        /// Frame name.
        frame: String,
    },
}

/// A model or overlay file that cannot be read into a [`crate::ModelSpec`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LoadError {
    /// TOML syntax or schema error; the message names the key path.
    #[error("{0}")]
    Toml(String),
    /// URDF (XML) error.
    #[error("URDF: {0}")]
    Urdf(String),
    /// A value that parses but is invalid; names the key path and the value.
    #[error("`{path}`: {message}")]
    Invalid {
        /// Key path, e.g. `joints[2].axis`.
        path: String,
        /// What is wrong, with the value.
        message: String,
    },
    /// The description parsed but does not build into a valid model.
    #[error(transparent)]
    Model(#[from] ModelError),
}
