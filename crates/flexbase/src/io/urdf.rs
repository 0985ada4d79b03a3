//! URDF robots, read with `urdf-rs`, completed by an optional TOML overlay.
//!
//! The mapping: every URDF link is a link (and so a frame of the same name), the one link
//! that is no joint's child (usually a massless `world`) is the fixed world; `revolute` and
//! `continuous` joints are revolute, `prismatic` prismatic, `fixed` joints are merged into
//! their parent body when the model is built. `floating`, `planar` and `spherical` joints
//! are rejected. The `<inertial>` origin gives the centre of mass (`xyz`) and the axes of
//! the inertia tensor (`rpy`), which is rotated into the link frame as `R I Rᵀ`. URDF has
//! no gravity, elastic base or tool frame: gravity defaults to 9.81 m/s² along −z and the
//! rest comes from the overlay (see [`super::apply_overlay`]).

use nalgebra::{Matrix3, Vector3};

use super::{apply_overlay, finite, invalid, placement, vector3, DEFAULT_GRAVITY};
use crate::error::LoadError;
use crate::model::{Inertia, JointLimits, JointSpec, JointType, LinkSpec, Model, ModelSpec};

/// Parses a URDF document into a [`ModelSpec`] (no elastic base, no tool frame, default
/// gravity), without building it.
///
/// # Errors
/// [`LoadError::Urdf`] for XML and URDF schema errors; [`LoadError::Invalid`] for an
/// unsupported joint type or a NaN/∞ value, naming the joint or link, e.g.
/// `joint[free]` or `link[arm].inertial.mass`.
pub fn spec_from_urdf_str(urdf: &str) -> Result<ModelSpec, LoadError> {
    // urdf-rs (through its XML deserializer) recurses once per nesting level: bound the
    // depth before handing the text over, so a deeply nested file is an error, not a
    // stack overflow.
    let depth = xml_nesting_depth(urdf);
    if depth > MAX_URDF_DEPTH {
        return Err(LoadError::Urdf(format!(
            "XML elements nested {depth} deep; at most {MAX_URDF_DEPTH} levels are accepted \
             (a URDF needs about 5)"
        )));
    }
    let robot = urdf_rs::read_from_string(urdf).map_err(|e| LoadError::Urdf(e.to_string()))?;
    let links = robot.links.iter().map(link).collect::<Result<_, _>>()?;
    let joints = robot.joints.iter().map(joint).collect::<Result<_, _>>()?;
    Ok(ModelSpec {
        name: robot.name,
        links,
        joints,
        frames: Vec::new(),
        gravity: Vector3::from(DEFAULT_GRAVITY),
        base: None,
        tool_frame: None,
    })
}

/// Parses a URDF document, applies the optional TOML `overlay` (elastic base, gravity,
/// tool frame, extra frames; see [`super::apply_overlay`]) and builds the model.
///
/// ```
/// let urdf = r#"<robot name="arm">
///   <link name="world"/>
///   <joint name="shoulder" type="continuous">
///     <parent link="world"/><child link="upper"/><axis xyz="0 1 0"/>
///   </joint>
///   <link name="upper">
///     <inertial><origin xyz="0 0 -0.5"/><mass value="2"/>
///       <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.01"/></inertial>
///   </link>
/// </robot>"#;
/// let overlay = "[base]\njoints = [\"shoulder\"]\nstiffness = [100.0]\ndamping = [1.0]";
/// let model = flexbase::io::model_from_urdf_str(urdf, Some(overlay)).unwrap();
/// assert_eq!((model.dof(), model.base_dof()), (1, 1));
/// ```
///
/// # Errors
/// As [`spec_from_urdf_str`] and [`super::apply_overlay`], and [`LoadError::Model`] when
/// the result does not build (two root links, unknown base joint, …).
pub fn model_from_urdf_str(urdf: &str, overlay: Option<&str>) -> Result<Model, LoadError> {
    let mut spec = spec_from_urdf_str(urdf)?;
    if let Some(overlay) = overlay {
        apply_overlay(&mut spec, overlay)?;
    }
    Ok(spec.build()?)
}

fn link(l: &urdf_rs::Link) -> Result<LinkSpec, LoadError> {
    let path = format!("link[{}].inertial", l.name);
    let inertial = &l.inertial;
    let mass = finite(&format!("{path}.mass"), inertial.mass.value)?;
    let com = vector3(&format!("{path}.origin.xyz"), &inertial.origin.xyz.0)?;
    let rpy = vector3(&format!("{path}.origin.rpy"), &inertial.origin.rpy.0)?;
    let i = &inertial.inertia;
    let e = |name: &str, v: f64| finite(&format!("{path}.inertia.{name}"), v);
    let (ixx, iyy, izz) = (e("ixx", i.ixx)?, e("iyy", i.iyy)?, e("izz", i.izz)?);
    let (ixy, ixz, iyz) = (e("ixy", i.ixy)?, e("ixz", i.ixz)?, e("iyz", i.iyz)?);
    let in_inertial_axes = Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz);
    // The tensor is given in the inertial frame, rotated by `rpy` from the link frame.
    let r = placement(Vector3::zeros(), rpy).rotation.to_rotation_matrix().into_inner();
    let rotational = r * in_inertial_axes * r.transpose();
    // Rotation leaves round-off asymmetry of order 1e-17; the model requires symmetry.
    let rotational = (rotational + rotational.transpose()) * 0.5;
    Ok(LinkSpec {
        name: l.name.clone(),
        inertia: Inertia { mass, center_of_mass: com, rotational },
    })
}

fn joint(j: &urdf_rs::Joint) -> Result<JointSpec, LoadError> {
    let path = format!("joint[{}]", j.name);
    let joint_type = match j.joint_type {
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointType::Revolute,
        urdf_rs::JointType::Prismatic => JointType::Prismatic,
        urdf_rs::JointType::Fixed => JointType::Fixed,
        urdf_rs::JointType::Floating => return Err(unsupported(&path, &j.name, "floating")),
        urdf_rs::JointType::Planar => return Err(unsupported(&path, &j.name, "planar")),
        urdf_rs::JointType::Spherical => return Err(unsupported(&path, &j.name, "spherical")),
    };
    if let Some(mimic) = &j.mimic {
        // A mimic joint is kinematically coupled to another one; as an independent DoF it
        // would silently change the model's dynamics and the controller's task.
        return Err(invalid(
            format!("{path}.mimic"),
            format!(
                "joint `{}` mimics joint `{}`; mimic joints are not supported (make it fixed, \
                 or model it as an independent joint by removing `<mimic>`)",
                j.name, mimic.joint
            ),
        ));
    }
    let xyz = vector3(&format!("{path}.origin.xyz"), &j.origin.xyz.0)?;
    let rpy = vector3(&format!("{path}.origin.rpy"), &j.origin.rpy.0)?;
    let axis = vector3(&format!("{path}.axis.xyz"), &j.axis.xyz.0)?;
    Ok(JointSpec {
        name: j.name.clone(),
        joint_type,
        parent: j.parent.link.clone(),
        child: j.child.link.clone(),
        placement: placement(xyz, rpy),
        axis,
        limits: limits(&path, j)?,
        armature: 0.0,
    })
}

/// The deepest XML element nesting accepted by [`spec_from_urdf_str`] (a URDF needs about
/// 5: `robot`, `link`, `inertial`, `origin`).
pub const MAX_URDF_DEPTH: usize = 100;

/// The deepest element nesting of an XML text, from a linear scan that needs no parser:
/// `<name …>` opens (unless it ends in `/>`), `</…>` closes; comments, CDATA, processing
/// instructions and declarations are skipped, quoted attribute values may hold `>`. It
/// never fails: malformed XML gets a depth here and its error from the parser.
pub fn xml_nesting_depth(xml: &str) -> usize {
    let bytes = xml.as_bytes();
    let (mut i, mut depth, mut deepest) = (0usize, 0usize, 0usize);
    let skip_past = |from: usize, end: &[u8]| {
        bytes[from..]
            .windows(end.len())
            .position(|w| w == end)
            .map_or(bytes.len(), |k| from + k + end.len())
    };
    while i < bytes.len() {
        if bytes[i] != b'<' {
            i += 1;
            continue;
        }
        let rest = &bytes[i..];
        if rest.starts_with(b"<!--") {
            i = skip_past(i + 4, b"-->");
        } else if rest.starts_with(b"<![CDATA[") {
            i = skip_past(i + 9, b"]]>");
        } else if rest.starts_with(b"<?") {
            i = skip_past(i + 2, b"?>");
        } else if rest.starts_with(b"</") {
            depth = depth.saturating_sub(1);
            i = skip_past(i + 2, b">");
        } else {
            // A start tag (or `<!DOCTYPE …>`): find its `>` outside quotes.
            let (mut j, mut quote) = (i + 1, None);
            while j < bytes.len() {
                match (quote, bytes[j]) {
                    (None, b'"' | b'\'') => quote = Some(bytes[j]),
                    (Some(q), c) if c == q => quote = None,
                    (None, b'>') => break,
                    _ => {}
                }
                j += 1;
            }
            let self_closing = j > i + 1 && j < bytes.len() && bytes[j - 1] == b'/';
            if !self_closing && bytes.get(i + 1) != Some(&b'!') {
                depth += 1;
                deepest = deepest.max(depth);
            }
            i = j + 1;
        }
    }
    deepest
}

fn unsupported(path: &str, joint: &str, kind: &str) -> LoadError {
    invalid(
        format!("{path}.type"),
        format!(
            "joint `{joint}` is {kind}; only revolute, continuous, prismatic and fixed joints \
             are supported (model a free base as six one-DoF joints)"
        ),
    )
}

/// Limits from `<limit>`: infinite values (URDF ≥ 1.2 for omitted entries) mean no limit;
/// a continuous joint has only velocity and effort limits; a missing `<limit>` (all zero
/// in `urdf-rs`) means no limits.
fn limits(path: &str, j: &urdf_rs::Joint) -> Result<JointLimits, LoadError> {
    let l = &j.limit;
    if j.joint_type == urdf_rs::JointType::Fixed
        || [l.lower, l.upper, l.velocity, l.effort].iter().all(|&v| v == 0.0)
    {
        return Ok(JointLimits::default());
    }
    let entry = |name: &str, v: f64| -> Result<Option<f64>, LoadError> {
        if v.is_nan() {
            return Err(invalid(format!("{path}.limit.{name}"), "must be a number, got NaN"));
        }
        Ok(v.is_finite().then_some(v))
    };
    let continuous = j.joint_type == urdf_rs::JointType::Continuous;
    Ok(JointLimits {
        lower: if continuous { None } else { entry("lower", l.lower)? },
        upper: if continuous { None } else { entry("upper", l.upper)? },
        velocity: entry("velocity", l.velocity)?,
        effort: entry("effort", l.effort)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ModelError;

    const ARM: &str = r#"<?xml version="1.0"?>
<robot name="arm">
  <link name="world"/>
  <joint name="shoulder" type="revolute">
    <parent link="world"/><child link="upper"/>
    <origin xyz="0 0 1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/>
  </joint>
  <link name="upper">
    <inertial><origin xyz="0.25 0 0" rpy="0 0 1.5707963267948966"/><mass value="2"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.3"/></inertial>
  </link>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/><origin xyz="0.5 0 0"/><axis xyz="0 1 0"/>
    <limit effort="5" velocity="3"/>
  </joint>
  <link name="fore">
    <inertial><origin xyz="0.25 0 0"/><mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="fore"/><child link="tip"/><origin xyz="0.5 0 0"/>
  </joint>
  <link name="tip"/>
</robot>"#;

    #[test]
    fn joints_links_and_frames_are_mapped() {
        let model = model_from_urdf_str(ARM, Some("tool_frame = \"tip\"")).unwrap();
        assert_eq!(model.dof(), 2);
        assert_eq!(model.joints()[1].name, "elbow");
        assert_eq!(model.joints()[0].limits.upper, Some(1.0));
        assert_eq!(model.joints()[1].limits.lower, None);
        assert_eq!(model.joints()[1].limits.velocity, Some(3.0));
        assert_eq!(model.gravity(), Vector3::new(0.0, 0.0, -9.81));
        for name in ["world", "upper", "fore", "tip"] {
            assert!(model.frame_index(name).is_some(), "frame {name}");
        }
        let tip = &model.frames()[model.tool_frame().unwrap()];
        assert_eq!(tip.parent, Some(1));
        assert!((tip.placement.translation.vector - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn inertia_is_rotated_into_the_link_frame() {
        let model = model_from_urdf_str(ARM, None).unwrap();
        let i = model.bodies()[0].rotational;
        // Yaw by π/2 swaps the x and y principal axes.
        let expected = Matrix3::from_diagonal(&Vector3::new(0.2, 0.1, 0.3));
        assert!((i - expected).abs().max() < 1e-15, "{i}");
        assert_eq!(model.bodies()[0].center_of_mass, Vector3::new(0.25, 0.0, 0.0));
    }

    #[test]
    fn floating_joint_is_rejected_by_name() {
        let urdf =
            ARM.replace(r#"name="shoulder" type="revolute""#, r#"name="shoulder" type="floating""#);
        let err = spec_from_urdf_str(&urdf).unwrap_err();
        let LoadError::Invalid { path, message } = &err else { panic!("{err:?}") };
        assert_eq!(path, "joint[shoulder].type");
        assert!(message.contains("floating"), "{message}");
    }

    #[test]
    fn two_roots_are_a_model_error() {
        let urdf =
            ARM.replace(r#"<link name="tip"/>"#, r#"<link name="tip"/><link name="stray"/>"#);
        let err = model_from_urdf_str(&urdf, None).unwrap_err();
        let LoadError::Model(ModelError::NotATree { roots }) = &err else { panic!("{err:?}") };
        assert_eq!(roots, &["world".to_string(), "stray".to_string()]);
    }

    #[test]
    fn nan_mass_is_rejected_by_link() {
        let urdf = ARM.replace(r#"<mass value="1"/>"#, r#"<mass value="nan"/>"#);
        let err = spec_from_urdf_str(&urdf).unwrap_err();
        assert_eq!(
            err,
            LoadError::Invalid {
                path: "link[fore].inertial.mass".into(),
                message: "must be a finite number, got NaN".into()
            }
        );
    }

    #[test]
    fn malformed_xml_is_a_urdf_error() {
        assert!(matches!(spec_from_urdf_str("<robot name=\"x\"><link"), Err(LoadError::Urdf(_))));
    }

    #[test]
    fn overlay_errors_pass_through() {
        let err = model_from_urdf_str(
            ARM,
            Some("[base]\njoints = [\"elbow\"]\nstiffness = [1.0]\ndamping = [0.0]"),
        )
        .unwrap_err();
        assert!(matches!(err, LoadError::Model(ModelError::BaseNotLeading { .. })), "{err:?}");
    }
}
