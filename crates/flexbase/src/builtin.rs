//! Built-in models: the paper's reconstructed planar system.

use nalgebra::{DMatrix, Vector3};

use crate::model::{Model, ModelSpec};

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
///
/// Parsed from the shipped model file `data/paper_planar.toml` (the repository's `models/paper_planar.toml` links to it) ([`PAPER_TOML`]), the one
/// source of these numbers.
pub fn paper_spec() -> ModelSpec {
    crate::io::spec_from_toml_str(PAPER_TOML).expect("the built-in paper model file is valid")
}

/// The shipped model file `data/paper_planar.toml` (linked from `models/`), the one source of [`paper_spec`].
pub const PAPER_TOML: &str = include_str!("../data/paper_planar.toml");

/// The paper's planar model, built (see [`paper_spec`]).
pub fn paper_model() -> Model {
    paper_spec().build().expect("the built-in paper model is valid")
}

/// The description of a built-in model by name (`"paper"`), or `None`; for applying an
/// overlay before building.
pub fn spec(name: &str) -> Option<ModelSpec> {
    match name {
        "paper" => Some(paper_spec()),
        _ => None,
    }
}

/// A built-in model by name (`"paper"`), or `None`.
pub fn model(name: &str) -> Option<Model> {
    match name {
        "paper" => Some(paper_model()),
        _ => None,
    }
}

/// The paper's planar task on [`paper_model`]: tool (x, y) and the absolute angle of
/// link 3 in the vertical xy plane, `K_d = diag(100 N/m, 100 N/m, 50 N·m/rad)`,
/// `D_d = diag(20 N·s/m, 20 N·s/m, 10 N·m·s/rad)`.
pub fn paper_task(model: &Model) -> crate::controller::PlanarPoseTask {
    crate::controller::PlanarPoseTask {
        frame: model.frame_index("tool").expect("paper model has a tool frame"),
        axis_u: Vector3::x(),
        axis_w: Vector3::y(),
        tool_axis: Vector3::x(),
        stiffness: DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![100.0, 100.0, 50.0])),
        damping: DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![20.0, 20.0, 10.0])),
        angle_center: 0.0,
    }
}
