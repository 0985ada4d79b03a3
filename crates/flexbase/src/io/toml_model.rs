//! flexbase's TOML model format, and TOML overlays that complete another model.
//!
//! A model file (units SI, angles rad; every vector is `[x, y, z]`):
//!
//! ```toml
//! name = "paper_planar"
//! gravity = [0.0, -9.81, 0.0]   # m/s², world frame; default [0, 0, -9.81]
//! tool_frame = "tool"            # optional: the default frame of commands
//!
//! [[links]]                      # the one link that is no joint's child is the world
//! name = "world"
//! [[links]]
//! name = "column"
//! mass = 100.0                   # kg; default 0
//! com = [1.0, 0.0, 0.0]          # m, link frame; default 0
//! inertia = { ixx = 0.0, iyy = 0.0, izz = 0.0, ixy = 0.0, ixz = 0.0, iyz = 0.0 }
//!                                # kg·m² about the com, link axes; default 0
//! [[joints]]
//! name = "base_tilt"
//! type = "revolute"              # revolute | prismatic | fixed
//! parent = "world"
//! child = "column"
//! origin = { xyz = [0, 0, 0], rpy = [0, 0, 1.5707963267948966] }
//!                                # joint frame in the parent link frame (m, rad;
//!                                # URDF rpy); default identity
//! axis = [0, 0, 1]               # joint frame; required unless fixed
//! limits = { lower = -3.14, upper = 3.14, velocity = 5.0, effort = 200.0 }
//!                                # optional, each entry optional
//! armature = 0.0                 # rotor inertia through the gear (kg·m², kg); default 0
//! [[frames]]                     # extra named frames (links are frames already)
//! name = "tool"
//! link = "column"
//! origin = { xyz = [0.2, 0, 0] }
//!
//! [base]                         # the elastic base: the leading joints
//! joints = ["base_tilt"]
//! stiffness = [10000.0]          # K_b: a list (diagonal) or a list of rows; N/m, N·m/rad
//! damping = [1400.0]             # D_b, same forms; N·s/m, N·m·s/rad
//! ```
//!
//! An overlay has only `gravity`, `tool_frame`, `[base]`, `[[frames]]` and `[armature]`, all
//! optional, and replaces (gravity, tool frame, base, the named joints' armature) or extends
//! (frames) the model it is applied to. `[armature]` maps joint names to rotor inertias
//! (kg·m² for revolute, kg for prismatic joints; MJCF's `armature`), for a URDF, which has
//! no such element:
//!
//! ```toml
//! [armature]
//! panda_joint1 = 0.195
//! panda_joint7 = 0.074
//! ```

use nalgebra::{DMatrix, Matrix3, Vector3};
use serde::Deserialize;

use super::{finite, in_file, invalid, placement, vector3, DEFAULT_GRAVITY};
use crate::error::LoadError;
use crate::model::{
    BaseSpec, FrameSpec, Inertia, JointLimits, JointSpec, JointType, LinkSpec, Model, ModelSpec,
};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawModel {
    name: String,
    gravity: Option<Vec<f64>>,
    tool_frame: Option<String>,
    #[serde(default)]
    links: Vec<RawLink>,
    #[serde(default)]
    joints: Vec<RawJoint>,
    #[serde(default)]
    frames: Vec<RawFrame>,
    base: Option<RawBase>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLink {
    name: String,
    #[serde(default)]
    mass: f64,
    com: Option<Vec<f64>>,
    inertia: Option<RawInertia>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInertia {
    #[serde(default)]
    ixx: f64,
    #[serde(default)]
    iyy: f64,
    #[serde(default)]
    izz: f64,
    #[serde(default)]
    ixy: f64,
    #[serde(default)]
    ixz: f64,
    #[serde(default)]
    iyz: f64,
}

#[derive(Deserialize, Clone, Copy, PartialEq)]
#[serde(rename_all = "lowercase")]
enum RawJointType {
    Revolute,
    Prismatic,
    Fixed,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    #[serde(rename = "type")]
    joint_type: RawJointType,
    parent: String,
    child: String,
    origin: Option<RawOrigin>,
    axis: Option<Vec<f64>>,
    limits: Option<RawLimits>,
    armature: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOrigin {
    xyz: Option<Vec<f64>>,
    rpy: Option<Vec<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLimits {
    lower: Option<f64>,
    upper: Option<f64>,
    velocity: Option<f64>,
    effort: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFrame {
    name: String,
    link: String,
    origin: Option<RawOrigin>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBase {
    joints: Vec<String>,
    /// A list (the diagonal) or a list of rows; interpreted in [`matrix`].
    stiffness: toml::Value,
    damping: toml::Value,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawOverlay {
    gravity: Option<Vec<f64>>,
    tool_frame: Option<String>,
    base: Option<RawBase>,
    #[serde(default)]
    frames: Vec<RawFrame>,
    /// Rotor inertia by joint name (kg·m², kg).
    armature: Option<std::collections::BTreeMap<String, f64>>,
}

/// Parses a TOML model file (see the module docs) into a [`ModelSpec`], without building
/// it.
///
/// # Errors
/// [`LoadError::Toml`] for syntax and schema errors (unknown key, wrong type; the message
/// has the line and column), [`LoadError::Invalid`] for values that parse but are invalid
/// (wrong vector length, ragged matrix, NaN or ±∞), named by key path such as
/// `links[2].mass`.
pub fn spec_from_toml_str(text: &str) -> Result<ModelSpec, LoadError> {
    let raw: RawModel = parse(text)?;
    let gravity = match &raw.gravity {
        Some(g) => vector3("gravity", g)?,
        None => Vector3::from(DEFAULT_GRAVITY),
    };
    let links = raw
        .links
        .iter()
        .enumerate()
        .map(|(i, l)| link(&format!("links[{i}]"), l))
        .collect::<Result<_, _>>()?;
    let joints = raw
        .joints
        .iter()
        .enumerate()
        .map(|(i, j)| joint(&format!("joints[{i}]"), j))
        .collect::<Result<_, _>>()?;
    let frames = frames(&raw.frames)?;
    let base = raw.base.as_ref().map(base).transpose()?;
    Ok(ModelSpec {
        name: raw.name,
        links,
        joints,
        frames,
        gravity,
        base,
        tool_frame: raw.tool_frame,
    })
}

/// Parses and builds a TOML model file (see the module docs).
///
/// # Errors
/// As [`spec_from_toml_str`], and [`LoadError::Model`] when the description does not build
/// (unknown link, loop, non-positive-definite base stiffness, …).
pub fn model_from_toml_str(text: &str) -> Result<Model, LoadError> {
    Ok(spec_from_toml_str(text)?.build()?)
}

/// Applies a TOML overlay to `spec`: `gravity` and `tool_frame` replace the spec's,
/// `[base]` replaces its elastic base, `[[frames]]` are added to its frames.
///
/// ```
/// let mut spec = flexbase::builtin::paper_spec();
/// flexbase::io::apply_overlay(&mut spec, "gravity = [0.0, 0.0, 0.0]").unwrap();
/// assert_eq!(spec.gravity.norm(), 0.0);
/// ```
///
/// # Errors
/// As [`spec_from_toml_str`], with messages and key paths prefixed by `overlay: `.
/// The result is checked only when the spec is built.
pub fn apply_overlay(spec: &mut ModelSpec, overlay: &str) -> Result<(), LoadError> {
    let wrap = |e| in_file("overlay", e);
    let raw: RawOverlay = parse(overlay).map_err(wrap)?;
    if let Some(g) = &raw.gravity {
        spec.gravity = vector3("gravity", g).map_err(wrap)?;
    }
    if let Some(t) = raw.tool_frame {
        spec.tool_frame = Some(t);
    }
    if let Some(b) = &raw.base {
        spec.base = Some(base(b).map_err(wrap)?);
    }
    spec.frames.extend(frames(&raw.frames).map_err(wrap)?);
    if let Some(armature) = &raw.armature {
        for (name, &value) in armature {
            let path = format!("armature.{name}");
            let value = finite(&path, value).map_err(wrap)?;
            if value < 0.0 {
                let message = format!("must be non-negative (kg·m², kg), got {value}");
                return Err(wrap(invalid(path, message)));
            }
            let Some(joint) = spec.joints.iter_mut().find(|j| &j.name == name) else {
                let message = format!("no joint is named `{name}`");
                return Err(wrap(invalid(path, message)));
            };
            if joint.joint_type == JointType::Fixed {
                return Err(wrap(invalid(path, "a fixed joint has no armature")));
            }
            joint.armature = value;
        }
    }
    Ok(())
}

fn parse<'de, T: Deserialize<'de>>(text: &'de str) -> Result<T, LoadError> {
    toml::from_str(text).map_err(|e| LoadError::Toml(super::toml_error_message(text, &e)))
}

fn link(path: &str, raw: &RawLink) -> Result<LinkSpec, LoadError> {
    let mass = finite(&format!("{path}.mass"), raw.mass)?;
    let com = match &raw.com {
        Some(c) => vector3(&format!("{path}.com"), c)?,
        None => Vector3::zeros(),
    };
    let rotational = match &raw.inertia {
        None => Matrix3::zeros(),
        Some(i) => {
            let e = |name: &str, v: f64| finite(&format!("{path}.inertia.{name}"), v);
            let (ixx, iyy, izz) = (e("ixx", i.ixx)?, e("iyy", i.iyy)?, e("izz", i.izz)?);
            let (ixy, ixz, iyz) = (e("ixy", i.ixy)?, e("ixz", i.ixz)?, e("iyz", i.iyz)?);
            Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
        }
    };
    Ok(LinkSpec {
        name: raw.name.clone(),
        inertia: Inertia { mass, center_of_mass: com, rotational },
    })
}

fn origin(path: &str, raw: Option<&RawOrigin>) -> Result<nalgebra::Isometry3<f64>, LoadError> {
    let Some(o) = raw else { return Ok(nalgebra::Isometry3::identity()) };
    let xyz = match &o.xyz {
        Some(v) => vector3(&format!("{path}.xyz"), v)?,
        None => Vector3::zeros(),
    };
    let rpy = match &o.rpy {
        Some(v) => vector3(&format!("{path}.rpy"), v)?,
        None => Vector3::zeros(),
    };
    Ok(placement(xyz, rpy))
}

fn joint(path: &str, raw: &RawJoint) -> Result<JointSpec, LoadError> {
    let joint_type = match raw.joint_type {
        RawJointType::Revolute => JointType::Revolute,
        RawJointType::Prismatic => JointType::Prismatic,
        RawJointType::Fixed => JointType::Fixed,
    };
    let axis = match (&raw.axis, joint_type) {
        (Some(_), JointType::Fixed) => {
            return Err(invalid(format!("{path}.axis"), "a fixed joint has no axis"))
        }
        (None, JointType::Fixed) => Vector3::x(),
        (Some(a), _) => vector3(&format!("{path}.axis"), a)?,
        (None, _) => {
            return Err(invalid(
                format!("{path}.axis"),
                format!("joint `{}` is revolute or prismatic and needs an axis", raw.name),
            ))
        }
    };
    let armature = match (raw.armature, joint_type) {
        (None, _) => 0.0,
        (Some(_), JointType::Fixed) => {
            return Err(invalid(format!("{path}.armature"), "a fixed joint has no armature"))
        }
        (Some(a), _) => {
            let a = finite(&format!("{path}.armature"), a)?;
            if a < 0.0 {
                let message = format!("must be non-negative (kg·m², kg), got {a}");
                return Err(invalid(format!("{path}.armature"), message));
            }
            a
        }
    };
    let limits = match &raw.limits {
        None => JointLimits::default(),
        Some(_) if joint_type == JointType::Fixed => {
            return Err(invalid(format!("{path}.limits"), "a fixed joint has no limits"))
        }
        Some(l) => {
            let e = |name: &str, v: Option<f64>| {
                v.map(|v| finite(&format!("{path}.limits.{name}"), v)).transpose()
            };
            JointLimits {
                lower: e("lower", l.lower)?,
                upper: e("upper", l.upper)?,
                velocity: e("velocity", l.velocity)?,
                effort: e("effort", l.effort)?,
            }
        }
    };
    Ok(JointSpec {
        name: raw.name.clone(),
        joint_type,
        parent: raw.parent.clone(),
        child: raw.child.clone(),
        placement: origin(&format!("{path}.origin"), raw.origin.as_ref())?,
        axis,
        limits,
        armature,
    })
}

fn frames(raw: &[RawFrame]) -> Result<Vec<FrameSpec>, LoadError> {
    raw.iter()
        .enumerate()
        .map(|(i, f)| {
            Ok(FrameSpec {
                name: f.name.clone(),
                link: f.link.clone(),
                placement: origin(&format!("frames[{i}].origin"), f.origin.as_ref())?,
            })
        })
        .collect()
}

fn base(raw: &RawBase) -> Result<BaseSpec, LoadError> {
    Ok(BaseSpec {
        joints: raw.joints.clone(),
        stiffness: matrix("base.stiffness", &raw.stiffness)?,
        damping: matrix("base.damping", &raw.damping)?,
    })
}

/// A matrix given as a list (its diagonal) or as a list of equally long rows.
fn matrix(path: &str, value: &toml::Value) -> Result<DMatrix<f64>, LoadError> {
    let number = |path: &str, v: &toml::Value| match v {
        toml::Value::Float(x) => finite(path, *x),
        toml::Value::Integer(i) => Ok(*i as f64),
        other => Err(invalid(path, format!("expected a number, got {other}"))),
    };
    const FORMS: &str = "expected a list (the diagonal) or a list of rows";
    let toml::Value::Array(items) = value else {
        return Err(invalid(path, format!("{FORMS}, got {value}")));
    };
    if !items.iter().any(|v| v.is_array()) {
        let diagonal = items
            .iter()
            .enumerate()
            .map(|(i, v)| number(&format!("{path}[{i}]"), v))
            .collect::<Result<Vec<_>, _>>()?;
        return Ok(DMatrix::from_diagonal(&nalgebra::DVector::from_vec(diagonal)));
    }
    let mut rows: Vec<Vec<f64>> = Vec::with_capacity(items.len());
    for (i, row) in items.iter().enumerate() {
        let toml::Value::Array(row) = row else {
            return Err(invalid(format!("{path}[{i}]"), format!("{FORMS}: row {i} is {row}")));
        };
        if let Some(first) = rows.first() {
            if row.len() != first.len() {
                return Err(invalid(
                    format!("{path}[{i}]"),
                    format!(
                        "ragged matrix: row {i} has {} entries, row 0 has {}",
                        row.len(),
                        first.len()
                    ),
                ));
            }
        }
        rows.push(
            row.iter()
                .enumerate()
                .map(|(j, v)| number(&format!("{path}[{i}][{j}]"), v))
                .collect::<Result<_, _>>()?,
        );
    }
    let ncols = rows.first().map_or(0, Vec::len);
    Ok(DMatrix::from_fn(rows.len(), ncols, |i, j| rows[i][j]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ModelError;

    const PENDULUM: &str = r#"
name = "double"
[[links]]
name = "world"
[[links]]
name = "a"
mass = 1.0
com = [0.5, 0.0, 0.0]
[[links]]
name = "b"
mass = 2.0
com = [0.5, 0.0, 0.0]
inertia = { ixx = 0.01, iyy = 0.02, izz = 0.02 }
[[joints]]
name = "base"
type = "revolute"
parent = "world"
child = "a"
axis = [0, 0, 1]
[[joints]]
name = "elbow"
type = "revolute"
parent = "a"
child = "b"
origin = { xyz = [1, 0, 0] }
axis = [0, 0, 1]
limits = { lower = -1.0, upper = 1.0 }
[base]
joints = ["base"]
stiffness = [1000.0]
damping = [10]
"#;

    fn edited(from: &str, to: &str) -> String {
        assert!(PENDULUM.contains(from), "test edit `{from}` not found");
        PENDULUM.replacen(from, to, 1)
    }

    fn invalid_path(text: &str) -> (String, String) {
        match spec_from_toml_str(text) {
            Err(LoadError::Invalid { path, message }) => (path, message),
            other => panic!("expected LoadError::Invalid, got {other:?}"),
        }
    }

    #[test]
    fn a_valid_file_builds() {
        let model = model_from_toml_str(PENDULUM).unwrap();
        assert_eq!(model.dof(), 2);
        assert_eq!(model.base_dof(), 1);
        assert_eq!(model.base_damping()[(0, 0)], 10.0);
        assert_eq!(model.joints()[1].limits.upper, Some(1.0));
        assert_eq!(model.bodies()[1].rotational[(0, 0)], 0.01);
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let text = edited("mass = 2.0", "mass = 2.0\nmas = 3.0");
        let Err(LoadError::Toml(message)) = spec_from_toml_str(&text) else { panic!() };
        assert!(message.contains("unknown field `mas`"), "{message}");
        assert!(message.contains("line 12"), "{message}");
    }

    #[test]
    fn unknown_joint_type_is_a_schema_error() {
        let text = edited("type = \"revolute\"", "type = \"floating\"");
        let Err(LoadError::Toml(message)) = spec_from_toml_str(&text) else { panic!() };
        assert!(message.contains("floating"), "{message}");
    }

    #[test]
    fn nan_mass_is_rejected_with_its_path() {
        let (path, message) = invalid_path(&edited("mass = 2.0", "mass = nan"));
        assert_eq!(path, "links[2].mass");
        assert!(message.contains("NaN"), "{message}");
        let (path, _) = invalid_path(&edited("ixx = 0.01", "ixx = inf"));
        assert_eq!(path, "links[2].inertia.ixx");
    }

    #[test]
    fn wrong_length_axis_is_rejected_with_its_path() {
        let (path, message) = invalid_path(&edited("axis = [0, 0, 1]", "axis = [0, 1]"));
        assert_eq!(path, "joints[0].axis");
        assert!(message.contains("3 entries, got 2"), "{message}");
    }

    #[test]
    fn missing_axis_is_rejected() {
        let (path, _) = invalid_path(&edited("axis = [0, 0, 1]\n", ""));
        assert_eq!(path, "joints[0].axis");
    }

    #[test]
    fn ragged_stiffness_is_rejected_with_its_row() {
        let text = edited(
            "joints = [\"base\"]\nstiffness = [1000.0]",
            "joints = [\"base\"]\nstiffness = [[1000.0, 0.0], [0.0]]",
        );
        let (path, message) = invalid_path(&text);
        assert_eq!(path, "base.stiffness[1]");
        assert!(message.contains("ragged"), "{message}");
    }

    #[test]
    fn full_matrix_form_is_read_row_major() {
        let spec = spec_from_toml_str(&edited(
            "stiffness = [1000.0]",
            "stiffness = [[4.0, 1.0], [2.0, 3.0]]",
        ))
        .unwrap();
        let k = spec.base.unwrap().stiffness;
        assert_eq!((k[(0, 1)], k[(1, 0)]), (1.0, 2.0));
    }

    #[test]
    fn unknown_parent_link_is_a_model_error() {
        let text = edited("parent = \"a\"", "parent = \"nowhere\"");
        assert_eq!(
            model_from_toml_str(&text).unwrap_err(),
            LoadError::Model(ModelError::UnknownLink {
                joint: "elbow".into(),
                link: "nowhere".into()
            })
        );
    }

    #[test]
    fn stiffness_that_is_not_positive_definite_is_a_model_error() {
        let text = edited("stiffness = [1000.0]", "stiffness = [-1000.0]");
        let err = model_from_toml_str(&text).unwrap_err();
        assert!(
            matches!(
                err,
                LoadError::Model(ModelError::BaseNotPositiveDefinite { matrix: "stiffness", .. })
            ),
            "{err:?}"
        );
    }

    #[test]
    fn armature_is_read_from_joints_and_overlays_and_checked() {
        let spec =
            spec_from_toml_str(&edited("name = \"elbow\"", "name = \"elbow\"\narmature = 0.25"))
                .unwrap();
        let elbow = spec.joints.iter().find(|j| j.name == "elbow").unwrap();
        assert_eq!(elbow.armature, 0.25);
        let err =
            spec_from_toml_str(&edited("name = \"elbow\"", "name = \"elbow\"\narmature = -1.0"))
                .unwrap_err();
        assert!(err.to_string().contains("armature") && err.to_string().contains("-1"), "{err}");

        let mut spec = spec_from_toml_str(PENDULUM).unwrap();
        apply_overlay(&mut spec, "[armature]\nelbow = 0.5").unwrap();
        assert_eq!(spec.joints.iter().find(|j| j.name == "elbow").unwrap().armature, 0.5);
        let model = spec.build().unwrap();
        let i = model.joint_index("elbow").unwrap();
        assert_eq!(model.joints()[i].armature, 0.5);
        let err = apply_overlay(&mut spec, "[armature]\nknee = 0.5").unwrap_err().to_string();
        assert!(err.contains("overlay: ") && err.contains("armature.knee"), "{err}");
        assert!(err.contains("no joint is named `knee`"), "{err}");
        let err = apply_overlay(&mut spec, "[armature]\nelbow = nan").unwrap_err().to_string();
        assert!(err.contains("armature.elbow"), "{err}");
    }

    #[test]
    fn overlay_replaces_and_extends() {
        let mut spec = spec_from_toml_str(PENDULUM).unwrap();
        apply_overlay(
            &mut spec,
            "gravity = [0, -9.81, 0]\ntool_frame = \"tip\"\n[[frames]]\nname = \"tip\"\nlink = \"b\"\norigin = { xyz = [1, 0, 0] }\n[base]\njoints = [\"base\"]\nstiffness = [[5.0]]\ndamping = [[1.0]]",
        )
        .unwrap();
        let model = spec.build().unwrap();
        assert_eq!(model.gravity(), Vector3::new(0.0, -9.81, 0.0));
        assert_eq!(model.base_stiffness()[(0, 0)], 5.0);
        let tip = model.tool_frame().unwrap();
        assert_eq!(model.frames()[tip].name, "tip");
    }

    #[test]
    fn overlay_errors_are_named_as_overlay() {
        let mut spec = spec_from_toml_str(PENDULUM).unwrap();
        let err = apply_overlay(&mut spec, "gravity = [0, 0]").unwrap_err();
        assert_eq!(
            err,
            LoadError::Invalid {
                path: "overlay: gravity".into(),
                message: "must have 3 entries, got 2 ([0.0, 0.0])".into()
            }
        );
        let err = apply_overlay(&mut spec, "name = \"x\"").unwrap_err();
        assert!(
            err.to_string().starts_with("overlay: ") && err.to_string().contains("`name`"),
            "{err}"
        );
    }
}
