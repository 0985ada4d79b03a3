//! The pose task near a half turn (issue 15): with the rotation error at π ± 10⁻⁶ rad the
//! potential's gradient and Hessian match central differences, the quaternion scalar η keeps
//! its relative precision, and the controller flags a target near 180°.

use flexbase::controller::{
    Controller, ControllerSettings, SpatialPoseTask, Task, TaskEvaluation, TaskPotential,
};
use flexbase::{forward_kinematics, frame_jacobian, Data, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Unit, UnitQuaternion, Vector3};

use crate::common::Rng;

fn bench_6p7() -> Model {
    flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_6p7.urdf"),
        Some(include_str!("../../../../models/bench_6p7.overlay.toml")),
    )
    .unwrap()
}

fn pose_task(model: &Model) -> SpatialPoseTask {
    SpatialPoseTask {
        frame: model.frame_index("tool").unwrap(),
        translational_stiffness: Matrix3::from_diagonal(&Vector3::new(1000.0, 800.0, 1200.0)),
        // Anisotropic, so that the moment ε × K_o ε does not vanish at the half turn.
        rotational_stiffness: Matrix3::from_diagonal(&Vector3::new(100.0, 60.0, 80.0)),
        damping: DMatrix::identity(6, 6) * 10.0,
    }
}

/// A target 5 cm from the tool at `q`, turned so that the tool's rotation relative to it is
/// `angle` about `axis`.
fn target_turned(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    axis: Vector3<f64>,
    angle: f64,
) -> Vec<f64> {
    let frame = model.frame_index("tool").unwrap();
    forward_kinematics(model, data, q);
    let tool = data.frame_placement(frame);
    let relative = UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle);
    let r0 = tool.rotation * relative.inverse();
    let p = tool.translation.vector + Vector3::new(0.03, -0.02, 0.04);
    let q0 = r0.into_inner();
    vec![p[0], p[1], p[2], q0.w, q0.i, q0.j, q0.k]
}

fn evaluate(
    model: &Model,
    task: &SpatialPoseTask,
    data: &mut Data,
    eval: &mut TaskEvaluation,
    q: &DVector<f64>,
    target: &[f64],
) -> f64 {
    forward_kinematics(model, data, q);
    frame_jacobian(model, data, task.frame);
    task.evaluate(data, target, eval);
    eval.potential
}

#[test]
fn near_a_half_turn_gradient_hessian_and_eta_are_accurate() {
    let model = bench_6p7();
    let task = pose_task(&model);
    let nv = model.dof();
    let mut data = Data::new(&model);
    let mut eval = TaskEvaluation::new(6, nv);
    let mut rng = Rng::new(1501);
    for (k, delta) in [-1e-6, 1e-6, 0.0, -1e-6, 1e-6].into_iter().enumerate() {
        let q0 = rng.vector(nv, -0.5, 0.5);
        let axis = rng.unit_vector();
        let angle = std::f64::consts::PI + delta;
        let target = target_turned(&model, &mut data, &q0, axis, angle);
        evaluate(&model, &task, &mut data, &mut eval, &q0, &target);
        // η = |cos(ϑ/2)| to its relative precision (the rebuilt √(1 − |ε|²) is off by ~5·10⁻⁴
        // of itself here).
        let eta = (angle / 2.0).cos().abs();
        if delta != 0.0 {
            let rel = (eval.orientation_scalar - eta).abs() / eta;
            assert!(rel < 1e-8, "case {k}: η {} vs {eta} ({rel:e})", eval.orientation_scalar);
        } else {
            assert!(eval.orientation_scalar < 1e-12);
        }
        let gradient = eval.gradient.clone();
        let mut hessian = DMatrix::zeros(nv, nv);
        task.potential_hessian(&data, &target, &eval, nv, &mut hessian);
        let h = 1e-6;
        for j in 0..nv {
            let mut qp = q0.clone();
            qp[j] += h;
            let vp = evaluate(&model, &task, &mut data, &mut eval, &qp, &target);
            let gp = eval.gradient.clone();
            qp[j] -= 2.0 * h;
            let vm = evaluate(&model, &task, &mut data, &mut eval, &qp, &target);
            let gm = eval.gradient.clone();
            let fd = (vp - vm) / (2.0 * h);
            let scale = gradient.amax().max(1.0);
            assert!(
                (fd - gradient[j]).abs() < 1e-6 * scale,
                "case {k}, dof {j}: gradient {} vs {fd}",
                gradient[j]
            );
            let column = (gp - gm) / (2.0 * h);
            let hscale = hessian.amax().max(1.0);
            for i in 0..nv {
                assert!(
                    (column[i] - hessian[(i, j)]).abs() < 1e-5 * hscale,
                    "case {k}: H[{i},{j}] {} vs {}",
                    hessian[(i, j)],
                    column[i]
                );
            }
        }
    }
}

#[test]
fn a_target_near_a_half_turn_is_flagged() {
    let model = bench_6p7();
    let task = Task::Pose(pose_task(&model));
    let mut c = Controller::new(model.clone(), task, ControllerSettings::default()).unwrap();
    let mut data = Data::new(&model);
    let theta = DVector::from_element(7, 0.3);
    let mut q = DVector::zeros(model.dof());
    q.rows_mut(model.base_dof(), 7).copy_from(&theta);
    for (degrees, flagged) in
        [(0.0, false), (90.0, false), (169.0, false), (172.0, true), (180.0, true)]
    {
        let target = target_turned(
            &model,
            &mut data,
            &q,
            Vector3::new(0.3, -1.0, 0.5),
            f64::to_radians(degrees),
        );
        let out = c.step(&theta, &DVector::zeros(7), &target, None).unwrap();
        assert_eq!(out.target_near_half_turn, flagged, "{degrees}°");
        let mut tau = [0.0; 7];
        let info =
            c.step_into(1e-3, theta.as_slice(), &[0.0; 7], Some(&target), None, &mut tau).unwrap();
        assert_eq!(info.target_near_half_turn, flagged, "{degrees}°");
    }
}

/// The planar task through an angle error of ±π (issue 15): wrapped into (−π, π] the error
/// jumped by 2π there and τ by about 2π·K_φ. The controller follows the winding, so across
/// π − 10⁻⁹ → π + 10⁻⁹ the error and τ are continuous; the planar fast path and the 3-D
/// evaluation give the same error and gradient there; `reset` forgets the winding.
#[test]
fn the_planar_angle_error_is_continuous_through_pi_on_both_paths() {
    use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
    let model = builtin::paper_model();
    let task = builtin::paper_task(&model);
    let k_angle = task.stiffness[(2, 2)];
    let mut c =
        Controller::new(model.clone(), Task::Planar(task), ControllerSettings::default()).unwrap();
    let theta = DVector::from_row_slice(&PAPER_INITIAL_POSTURE);
    let zero = DVector::zeros(3);
    let at_rest = c.target_at(&theta);
    let pi = std::f64::consts::PI;
    // The target angle for a wanted error (the base sags a little, so the error is close).
    let target_for = |error: f64| vec![at_rest[0], at_rest[1], at_rest[2] - error];
    let mut previous: Option<(f64, DVector<f64>)> = None;
    for wanted in
        [pi - 0.3, pi - 0.1, pi - 1e-3, pi - 1e-9, pi + 1e-9, pi + 1e-3, pi + 0.1, pi + 0.3]
    {
        let target = target_for(wanted);
        let out = c.step(&theta, &zero, &target, None).unwrap().clone();
        let e = out.task_error[2];
        assert!((e - wanted).abs() < 0.02, "wanted {wanted}, error {e}");
        // The 3-D evaluation with the same wrap centre, at the controller's x̄.
        let Task::Planar(planar) = c.task() else { unreachable!() };
        let mut q = DVector::zeros(model.dof());
        q[0] = out.base_estimate[0];
        q.rows_mut(1, 3).copy_from(&theta);
        let mut data = Data::new(&model);
        forward_kinematics(&model, &mut data, &q);
        frame_jacobian(&model, &mut data, planar.frame);
        let mut eval = TaskEvaluation::new(3, model.dof());
        let mut shifted = planar.clone();
        // The centre the step used is the one before this step's update.
        shifted.angle_center =
            previous.as_ref().map_or(0.0, |(e, _)| if e.abs() > pi / 2.0 { *e } else { 0.0 });
        shifted.evaluate(&data, &target, &mut eval);
        assert!((eval.error[2] - e).abs() < 1e-12, "3-D error {} vs {e}", eval.error[2]);
        for j in 1..4 {
            let fast = -out.tau_stiffness[j - 1];
            assert!(
                (eval.gradient[j] - fast).abs() < 1e-10,
                "gradient {j}: {} vs {fast}",
                eval.gradient[j]
            );
        }
        if let Some((e_prev, tau_prev)) = &previous {
            // Continuous: the change is that of the wanted error, never 2π.
            assert!((e - e_prev).abs() < 0.25, "{e_prev} → {e}");
            let step = (wanted - e_prev).abs().max(1e-9);
            assert!(
                (&out.tau - tau_prev).amax() < 2.0 * k_angle * step + 1e-6,
                "τ jumped at {wanted}"
            );
        }
        previous = Some((e, out.tau.clone()));
    }
    // Without the winding (a reset before the step) the error past π is wrapped to −π + …:
    // the 2π·K_φ jump that the winding removes.
    let tau_wound = previous.unwrap().1;
    c.reset();
    let out = c.step(&theta, &zero, &target_for(pi + 0.3), None).unwrap();
    assert!(out.task_error[2] < -pi + 0.4, "{}", out.task_error[2]);
    assert!((&out.tau - &tau_wound).amax() > k_angle * 5.0);
}
