//! Built-in models: the paper's reconstructed planar system.

use nalgebra::{DMatrix, Isometry3, Vector3};

use crate::model::{
    BaseSpec, FrameSpec, Inertia, JointLimits, JointSpec, JointType, LinkSpec, Model, ModelSpec,
};

/// The arm's initial posture θ₀ of the paper's study (rad), NOTES §7: the total centre of
/// mass is above the base joint, so the base carries no gravity torque.
pub const PAPER_INITIAL_POSTURE: [f64; 3] = [-0.493617, 1.739343, 1.895866];

/// Names of the built-in models accepted wherever a model file is.
pub const BUILTIN_MODELS: &[&str] = &["paper"];

/// The description of the paper's planar system (Ott et al. 2006, Sec. IV).
///
/// **A reconstruction**: the paper's Fig. 2 parameters are lost; these values are the
/// consistent set of NOTES §7. Vertical plane, gravity 9.81 m/s² along −y; the elastic
/// base is a revolute joint `base_tilt` about z at the origin with `K_b = 10000 N·m/rad`,
/// `D_b = 1400 N·m·s/rad`, carrying a rigid massless 1.0 m column with a 100 kg point mass
/// at its top, where the arm is mounted. Arm links 0.5, 0.5, 0.2 m with point masses 5 kg
/// (mid link 1), 5 kg (mid link 2), 2.5 kg (end of link 3). Zero angles point the arm
/// straight up; every link frame's x axis points along the link. Frame `tool` is at the
/// end of link 3, x along the link.
pub fn paper_spec() -> ModelSpec {
    let link = |name: &str, mass: f64, x: f64| LinkSpec {
        name: name.into(),
        inertia: Inertia::point_mass(mass, Vector3::new(x, 0.0, 0.0)),
    };
    let joint = |name: &str, parent: &str, child: &str, placement: Isometry3<f64>| JointSpec {
        name: name.into(),
        joint_type: JointType::Revolute,
        parent: parent.into(),
        child: child.into(),
        placement,
        axis: Vector3::z(),
        limits: JointLimits::default(),
    };
    let along = |x: f64| Isometry3::translation(x, 0.0, 0.0);
    ModelSpec {
        name: "paper_planar".into(),
        links: vec![
            LinkSpec { name: "world".into(), inertia: Inertia::zero() },
            link("column", 100.0, 1.0),
            link("link1", 5.0, 0.25),
            link("link2", 5.0, 0.25),
            link("link3", 2.5, 0.2),
        ],
        joints: vec![
            joint(
                "base_tilt",
                "world",
                "column",
                Isometry3::rotation(Vector3::z() * std::f64::consts::FRAC_PI_2),
            ),
            joint("joint1", "column", "link1", along(1.0)),
            joint("joint2", "link1", "link2", along(0.5)),
            joint("joint3", "link2", "link3", along(0.5)),
        ],
        frames: vec![FrameSpec { name: "tool".into(), link: "link3".into(), placement: along(0.2) }],
        gravity: Vector3::new(0.0, -9.81, 0.0),
        base: Some(BaseSpec {
            joints: vec!["base_tilt".into()],
            stiffness: DMatrix::from_element(1, 1, 10000.0),
            damping: DMatrix::from_element(1, 1, 1400.0),
        }),
        tool_frame: Some("tool".into()),
    }
}

/// The paper's planar model, built (see [`paper_spec`]).
pub fn paper_model() -> Model {
    paper_spec().build().expect("the built-in paper model is valid")
}

/// A built-in model by name (`"paper"`), or `None`.
pub fn model(name: &str) -> Option<Model> {
    match name {
        "paper" => Some(paper_model()),
        _ => None,
    }
}
