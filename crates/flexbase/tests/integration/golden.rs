//! Golden tests against Pinocchio: fixtures written by `tools/golden/pinocchio.py`.

use flexbase::{
    forward_dynamics, forward_kinematics, frame_jacobian, gravity_torques, kinetic_energy,
    mass_matrix, nonlinear_effects, potential_energy, rnea, Data, Model,
};
use nalgebra::DVector;
use serde_json::Value;

use crate::common::assert_close;

const TOL: f64 = 1e-10;

fn vec_of(v: &Value) -> DVector<f64> {
    DVector::from_vec(v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect())
}

fn check_model(model: &Model, fixture: &str) {
    let doc: Value = serde_json::from_str(fixture).unwrap();
    let names: Vec<&str> =
        doc["joints"].as_array().unwrap().iter().map(|j| j.as_str().unwrap()).collect();
    let ours: Vec<&str> = model.joints().iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ours, "DoF order");
    let frame = model.frame_index(doc["frame"].as_str().unwrap()).unwrap();
    let mut data = Data::new(model);
    for (c, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let (q, v, a, tau) =
            (vec_of(&case["q"]), vec_of(&case["v"]), vec_of(&case["a"]), vec_of(&case["tau"]));
        let n = model.dof();
        forward_kinematics(model, &mut data, &q);
        let p = data.frame_positions()[frame];
        let r = data.frame_rotations()[frame];
        for i in 0..3 {
            assert_close(
                &format!("case {c} frame position {i}"),
                p[i],
                case["frame_position"][i].as_f64().unwrap(),
                TOL,
            );
            for j in 0..3 {
                assert_close(
                    &format!("case {c} frame rotation {i}{j}"),
                    r[(i, j)],
                    case["frame_rotation"][i][j].as_f64().unwrap(),
                    TOL,
                );
            }
        }
        for (k, jp) in case["joint_positions"].as_array().unwrap().iter().enumerate() {
            for i in 0..3 {
                assert_close(
                    &format!("case {c} joint {k} position"),
                    data.joint_positions()[k][i],
                    jp[i].as_f64().unwrap(),
                    TOL,
                );
            }
        }
        let jac = frame_jacobian(model, &mut data, frame).clone();
        for i in 0..6 {
            for j in 0..n {
                assert_close(
                    &format!("case {c} J[{i},{j}]"),
                    jac[(i, j)],
                    case["jacobian"][i][j].as_f64().unwrap(),
                    TOL,
                );
            }
        }
        let g = gravity_torques(model, &mut data).clone();
        let pe = potential_energy(model, &mut data);
        assert_close(
            &format!("case {c} potential energy"),
            pe,
            case["potential_energy"].as_f64().unwrap(),
            TOL,
        );
        let ke = kinetic_energy(model, &mut data, &v);
        assert_close(
            &format!("case {c} kinetic energy"),
            ke,
            case["kinetic_energy"].as_f64().unwrap(),
            TOL,
        );
        let gold_g = vec_of(&case["gravity"]);
        for i in 0..n {
            assert_close(&format!("case {c} gravity {i}"), g[i], gold_g[i], TOL);
        }
        let m = mass_matrix(model, &mut data, &q).clone();
        for i in 0..n {
            for j in 0..n {
                assert_close(
                    &format!("case {c} M[{i},{j}]"),
                    m[(i, j)],
                    case["mass_matrix"][i][j].as_f64().unwrap(),
                    TOL,
                );
            }
        }
        let h = nonlinear_effects(model, &mut data, &q, &v).clone();
        let gold_h = vec_of(&case["nonlinear_effects"]);
        let t = rnea(model, &mut data, &q, &v, &a).clone();
        let gold_t = vec_of(&case["rnea"]);
        let ddq = forward_dynamics(model, &mut data, &q, &v, &tau).unwrap().clone();
        let gold_ddq = vec_of(&case["forward_dynamics"]);
        // Pinocchio's value is its ABA; ours by both routes.
        let ddq_aba = flexbase::aba(model, &mut data, &q, &v, &tau).unwrap().clone();
        for i in 0..n {
            assert_close(&format!("case {c} aba ddq {i}"), ddq_aba[i], gold_ddq[i], TOL);
            assert_close(&format!("case {c} h {i}"), h[i], gold_h[i], TOL);
            assert_close(&format!("case {c} rnea {i}"), t[i], gold_t[i], TOL);
            assert_close(&format!("case {c} ddq {i}"), ddq[i], gold_ddq[i], TOL);
        }
    }
}

#[test]
fn paper_model_matches_pinocchio() {
    check_model(&flexbase::builtin::paper_model(), include_str!("../golden/paper.json"));
}

#[test]
fn paper_model_file_matches_pinocchio() {
    let model =
        flexbase::io::model_from_toml_str(include_str!("../../../../models/paper_planar.toml"))
            .unwrap();
    check_model(&model, include_str!("../golden/paper.json"));
}

#[test]
fn bench_1p3_urdf_matches_pinocchio() {
    let model = flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_1p3.urdf"),
        Some(include_str!("../../../../models/bench_1p3.overlay.toml")),
    )
    .unwrap();
    assert_eq!((model.dof(), model.base_dof()), (4, 1));
    check_model(&model, include_str!("../golden/bench_1p3.json"));
}

#[test]
fn bench_6p7_urdf_matches_pinocchio() {
    let model = flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_6p7.urdf"),
        Some(include_str!("../../../../models/bench_6p7.overlay.toml")),
    )
    .unwrap();
    assert_eq!((model.dof(), model.base_dof()), (13, 6));
    check_model(&model, include_str!("../golden/bench_6p7.json"));
}

/// Rotor inertias (armature) against Pinocchio's `model.armature`: the mass matrix, RNEA,
/// ABA and the kinetic energy of bench_6p7 with FR3-like values on the arm joints, given
/// to flexbase through the overlay's `[armature]` table.
#[test]
fn bench_6p7_with_armature_matches_pinocchio() {
    let fixture = include_str!("../golden/bench_6p7_armature.json");
    let doc: Value = serde_json::from_str(fixture).unwrap();
    let mut overlay = include_str!("../../../../models/bench_6p7.overlay.toml").to_string();
    overlay.push_str("\n[armature]\n");
    for (joint, value) in doc["armature"].as_object().unwrap() {
        overlay.push_str(&format!("{joint} = {}\n", value.as_f64().unwrap()));
    }
    let model = flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_6p7.urdf"),
        Some(&overlay),
    )
    .unwrap();
    let armature = model.arm_armature();
    assert_eq!(armature, [0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074]);
    check_model(&model, fixture);
}
