//! Proofs of the controller (issue: the paper's controller): equilibria (21)–(22), the
//! potential identity (17), the contraction inequality, the pointwise energy identity
//! (23) with its corrections (fixed point and Newton), N = 0 = reference, the error decay
//! per iteration, a too-soft base, and golden torques from the Pinocchio script.

use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
use flexbase::controller::energy::storage_function;
use flexbase::controller::{
    Controller, ControllerSettings, EstimateStatus, Estimator, Iterations, Task, TaskPotential,
    Variant,
};
use flexbase::{forward_dynamics, forward_kinematics, frame_jacobian, Data, Model};
use nalgebra::{DMatrix, DVector};
use serde_json::Value;

use crate::common::Rng;

fn paper_controller(variant: Variant, iterations: Iterations) -> Controller {
    paper_controller_with(variant, iterations, Estimator::FixedPoint)
}

fn paper_controller_with(
    variant: Variant,
    iterations: Iterations,
    estimator: Estimator,
) -> Controller {
    let model = builtin::paper_model();
    let task = Task::Planar(builtin::paper_task(&model));
    let settings = ControllerSettings { variant, iterations, estimator, ..Default::default() };
    Controller::new(model, task, settings).unwrap()
}

fn converged() -> Iterations {
    Iterations::Tolerance { tolerance: 1e-14, max_iterations: 200 }
}

fn theta0() -> DVector<f64> {
    DVector::from_row_slice(&PAPER_INITIAL_POSTURE)
}

fn random_theta(rng: &mut Rng) -> DVector<f64> {
    theta0() + rng.vector(3, -0.4, 0.4)
}

fn random_target(c: &mut Controller, rng: &mut Rng) -> Vec<f64> {
    let mut t = c.target_at(&theta0());
    t[0] += rng.uniform(-0.2, 0.2);
    t[1] += rng.uniform(-0.2, 0.2);
    t[2] += rng.uniform(-0.3, 0.3);
    t
}

fn k_norm(k: &DMatrix<f64>, v: &DVector<f64>) -> f64 {
    (v.transpose() * k * v)[(0, 0)].sqrt()
}

#[test]
fn converged_estimate_is_a_base_equilibrium_and_matches_the_ideal_controller() {
    let mut rng = Rng::new(21);
    let mut proposed = paper_controller(Variant::Proposed, converged());
    let mut ideal = paper_controller(Variant::Ideal, Iterations::Fixed(0));
    let zero = DVector::zeros(3);
    for _ in 0..20 {
        let theta = random_theta(&mut rng);
        let target = random_target(&mut proposed, &mut rng);
        let p = proposed.step(&theta, &zero, &target, None).unwrap().clone();
        assert!(p.diagnostics.converged, "{:?}", p.diagnostics);
        // (7): K_b x + g_b − ∂V_c/∂x_b = K_b (x − T(x)) = 0.
        let kb = proposed.model().base_stiffness().clone();
        let residual = &kb * (&p.base_estimate - &p.base_next);
        assert!(residual.amax() < 1e-10, "base equilibrium residual {:e} N·m", residual.amax());
        let i = ideal.step(&theta, &zero, &target, Some(&p.base_estimate)).unwrap();
        assert!((&i.tau - &p.tau).amax() < 1e-10, "ideal {:?} vs proposed {:?}", i.tau, p.tau);
    }
}

#[test]
fn gravity_plus_stiffness_torque_is_the_gradient_of_the_controller_potential() {
    // (17): τ_g + τ_c = dV_0(x̄_b(θ), θ)/dθ for the exact fixed point.
    let mut rng = Rng::new(17);
    let mut c = paper_controller(Variant::Proposed, converged());
    let zero = DVector::zeros(3);
    for _ in 0..10 {
        let theta = random_theta(&mut rng);
        let target = random_target(&mut c, &mut rng);
        let out = c.step(&theta, &zero, &target, None).unwrap().clone();
        let h = 1e-6;
        for j in 0..3 {
            let mut tp = theta.clone();
            tp[j] += h;
            let vp = c.step(&tp, &zero, &target, None).unwrap().potential_v0;
            tp[j] -= 2.0 * h;
            let vm = c.step(&tp, &zero, &target, None).unwrap().potential_v0;
            let fd = (vp - vm) / (2.0 * h);
            let tau = out.tau_gravity[j] + out.tau_stiffness[j];
            // Central differences of V_0 ~ 10³ J: rounding ~1e-13·10³/1e-6 ≈ 1e-7 N·m.
            assert!((fd - tau).abs() < 1e-6 * tau.abs().max(1.0), "joint {j}: fd {fd} vs {tau}");
        }
    }
}

#[test]
fn fixed_point_map_contracts_with_the_assumption_bound() {
    let mut rng = Rng::new(8);
    let mut c = paper_controller(Variant::Proposed, Iterations::Fixed(3));
    let kb = c.model().base_stiffness().clone();
    // α_g + α_c of the paper model (see `flexbase check paper`: about 0.12 + 0.03); use a
    // safe upper bound measured over the same region by the assumption checker.
    let region = flexbase::controller::assumptions::SampleRegion {
        samples: 200,
        base_box: vec![0.05],
        arm_ranges: Some(vec![(-1.0, 0.0), (1.3, 2.2), (1.4, 2.4)]),
        targets: vec![c.target_at(&theta0())],
        seed: 1,
    };
    let report = flexbase::controller::assumptions::check_assumptions(&c, &region);
    assert!(report.assumption1 && report.assumption2, "{report:?}");
    let bound = report.contraction_bound;
    let target = c.target_at(&theta0());
    let (mut t1, mut t2) = (DVector::zeros(1), DVector::zeros(1));
    for _ in 0..50 {
        let theta = theta0() + rng.vector(3, -0.2, 0.2);
        let x1 = rng.vector(1, -0.02, 0.02);
        let x2 = rng.vector(1, -0.02, 0.02);
        c.fixed_point_map(&x1, &theta, &target, &mut t1);
        c.fixed_point_map(&x2, &theta, &target, &mut t2);
        let lhs = k_norm(&kb, &(&t1 - &t2));
        let rhs = bound * k_norm(&kb, &(&x1 - &x2));
        assert!(lhs <= rhs * 1.05 + 1e-12, "‖T(x1) − T(x2)‖_K = {lhs:e} > {rhs:e}");
    }
}

#[test]
fn zero_iterations_is_the_reference_controller_exactly() {
    let mut rng = Rng::new(0);
    let mut n0 = paper_controller(Variant::Proposed, Iterations::Fixed(0));
    let mut reference = paper_controller(Variant::Reference, Iterations::Fixed(3));
    for _ in 0..10 {
        let theta = random_theta(&mut rng);
        let theta_dot = rng.vector(3, -1.0, 1.0);
        let target = random_target(&mut n0, &mut rng);
        let a = n0.step(&theta, &theta_dot, &target, None).unwrap().tau.clone();
        let b = reference.step(&theta, &theta_dot, &target, None).unwrap().tau.clone();
        assert_eq!(a, b, "N = 0 must equal the reference controller bit for bit");
    }
}

#[test]
fn estimate_error_shrinks_by_the_contraction_factor_per_iteration() {
    let mut exact = paper_controller(Variant::Proposed, converged());
    let theta = theta0() + DVector::from_row_slice(&[0.1, -0.1, 0.2]);
    let mut target = exact.target_at(&theta0());
    target[0] += 0.3;
    let zero = DVector::zeros(3);
    let xbar = exact.step(&theta, &zero, &target, None).unwrap().base_estimate[0];
    let mut errors = Vec::new();
    let mut rho = 0.0;
    for n in 0..6 {
        let mut c = paper_controller(Variant::Proposed, Iterations::Fixed(n));
        let out = c.step(&theta, &zero, &target, None).unwrap();
        errors.push((out.base_estimate[0] - xbar).abs());
        if let Some(r) = out.diagnostics.contraction_estimate {
            rho = r;
        }
    }
    assert!(rho > 0.05 && rho < 0.3, "contraction estimate {rho}");
    for n in 1..6 {
        let ratio = errors[n] / errors[n - 1];
        assert!((ratio - rho).abs() < 0.3 * rho, "N = {n}: error ratio {ratio} vs ρ ≈ {rho}");
    }
}

#[test]
fn too_soft_base_is_reported_and_torques_stay_finite() {
    let model = builtin::paper_model();
    let soft =
        model.with_base(DMatrix::from_element(1, 1, 200.0), model.base_damping().clone()).unwrap();
    let task = Task::Planar(builtin::paper_task(&soft));
    let mut c = Controller::new(
        soft,
        task,
        ControllerSettings { iterations: Iterations::Fixed(5), ..Default::default() },
    )
    .unwrap();
    let target = c.target_at(&theta0());
    let theta = theta0() + DVector::from_row_slice(&[0.2, 0.0, 0.0]);
    let out = c.step(&theta, &DVector::zeros(3), &target, None).unwrap();
    assert_eq!(out.diagnostics.status, EstimateStatus::NotContracting, "{:?}", out.diagnostics);
    assert!(!out.diagnostics.converged);
    assert!(out.tau.iter().all(|t| t.is_finite() && t.abs() < 1e3), "{:?}", out.tau);
    // It fell back to the reference law.
    assert!(out.base_estimate.iter().all(|x| *x == 0.0));
}

#[test]
fn bad_inputs_give_typed_errors_and_zero_torque() {
    let mut c = paper_controller(Variant::Proposed, Iterations::Fixed(3));
    let target = c.target_at(&theta0());
    let mut bad = theta0();
    bad[1] = f64::NAN;
    assert!(c.step(&bad, &DVector::zeros(3), &target, None).is_err());
    assert!(c.output().tau.iter().all(|t| *t == 0.0));
    assert!(c.step(&DVector::zeros(2), &DVector::zeros(3), &target, None).is_err());
    assert!(c.step(&theta0(), &DVector::zeros(3), &target[..2], None).is_err());
    let mut ideal = paper_controller(Variant::Ideal, Iterations::Fixed(0));
    assert!(ideal.step(&theta0(), &DVector::zeros(3), &target, None).is_err());
}

/// The closed-loop vector field of NOTES §1 at (q, q̇, t): returns q̈.
struct Loop {
    plant: Model,
    data: Data,
    controller: Controller,
    wrench: [f64; 6],
}

impl Loop {
    fn target(&self, t0: &[f64], t: f64, moving: bool) -> (Vec<f64>, Vec<f64>) {
        if !moving {
            return (t0.to_vec(), vec![0.0; 3]);
        }
        // A smooth target motion: x₀ + 0.1 sin t, y₀ + 0.05 t, angle + 0.2 sin 2t.
        (
            vec![t0[0] + 0.1 * t.sin(), t0[1] + 0.05 * t, t0[2] + 0.2 * (2.0 * t).sin()],
            vec![0.1 * t.cos(), 0.05, 0.4 * (2.0 * t).cos()],
        )
    }

    /// Storage V and q̈ at a state.
    fn eval(
        &mut self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        target: &[f64],
    ) -> (f64, DVector<f64>, DVector<f64>) {
        let m = 1;
        let theta = q.rows(m, 3).into_owned();
        let theta_dot = v.rows(m, 3).into_owned();
        let xb = q.rows(0, m).into_owned();
        let out = self.controller.step(&theta, &theta_dot, target, Some(&xb)).unwrap().clone();
        let storage = storage_function(&self.plant, &mut self.data, q, v, &out);
        forward_kinematics(&self.plant, &mut self.data, q);
        let frame = self.plant.tool_frame().unwrap();
        let jac = frame_jacobian(&self.plant, &mut self.data, frame).clone();
        let tau_ext = jac.transpose() * DVector::from_row_slice(&self.wrench);
        let mut tau = tau_ext.clone();
        let kb = self.plant.base_stiffness()[(0, 0)];
        let db = self.plant.base_damping()[(0, 0)];
        tau[0] += -kb * q[0] - db * v[0];
        for i in 0..3 {
            tau[m + i] += out.tau[i];
        }
        let a = forward_dynamics(&self.plant, &mut self.data, q, v, &tau).unwrap().clone();
        (storage, a, tau_ext)
    }
}

#[test]
fn storage_function_rate_equals_the_sum_of_the_power_terms() {
    let mut rng = Rng::new(23);
    let fixed = Estimator::FixedPoint;
    let cases = [
        (Variant::Proposed, Iterations::Fixed(1), fixed),
        (Variant::Proposed, Iterations::Fixed(3), fixed),
        (Variant::Proposed, Iterations::Fixed(5), fixed),
        (Variant::Proposed, converged(), fixed),
        (Variant::Reference, Iterations::Fixed(0), fixed),
        (Variant::Proposed, Iterations::Fixed(3), Estimator::Newton { steps: 1 }),
        (Variant::Proposed, Iterations::Fixed(3), Estimator::Newton { steps: 2 }),
    ];
    for (variant, iterations, estimator) in cases {
        for moving in [false, true] {
            for wrench in [[0.0; 6], [3.0, -2.0, 0.0, 0.0, 0.0, 1.5]] {
                let plant = builtin::paper_model();
                let mut lp = Loop {
                    data: Data::new(&plant),
                    controller: paper_controller_with(variant, iterations, estimator),
                    plant,
                    wrench,
                };
                let t0 = lp.controller.target_at(&theta0());
                let mut q = DVector::zeros(4);
                q[0] = rng.uniform(-0.005, 0.005);
                q.rows_mut(1, 3).copy_from(&random_theta(&mut rng));
                let v = rng.vector(4, -0.8, 0.8);
                let t = rng.uniform(0.0, 2.0);
                let (target, rate) = lp.target(&t0, t, moving);
                let (_, a, tau_ext) = lp.eval(&q, &v, &target);
                // The power terms, right after the step at the same state.
                let mut scratch = DVector::zeros(1);
                let plant = lp.plant.clone();
                lp.controller
                    .step(
                        &q.rows(1, 3).into_owned(),
                        &v.rows(1, 3).into_owned(),
                        &target,
                        Some(&q.rows(0, 1).into_owned()),
                    )
                    .unwrap();
                let p = lp.controller.power_terms(
                    &plant,
                    &q,
                    &v,
                    &tau_ext,
                    &target,
                    &rate,
                    &mut scratch,
                );
                // dV/dt along the vector field by central differences in time.
                let h = 1e-5;
                let mut vdot = 0.0;
                for (sign, w) in [(1.0, 0.5 / h), (-1.0, -0.5 / h)] {
                    let qs = &q + &v * (sign * h);
                    let vs = &v + &a * (sign * h);
                    let (ts, _) = lp.target(&t0, t + sign * h, moving);
                    vdot += w * lp.eval(&qs, &vs, &ts).0;
                }
                let scale = p.arm_damping.abs()
                    + p.base_damping.abs()
                    + p.port.abs()
                    + p.moving_target.abs()
                    + p.finite_n.abs();
                let err = (vdot - p.total()).abs();
                assert!(
                    err <= 1e-7 * scale.max(1e-3),
                    "{variant:?} {iterations:?} {estimator:?} moving={moving} wrench={wrench:?}: V̇ = {vdot:e}, ΣP = {:e} ({p:?}), error {err:e}",
                    p.total()
                );
                if variant == Variant::Reference {
                    assert_eq!(p.finite_n, 0.0);
                }
            }
        }
    }
}

#[test]
fn torques_match_the_pinocchio_control_law() {
    let doc: Value = serde_json::from_str(include_str!("../golden/controller_paper.json")).unwrap();
    let v = |x: &Value| {
        DVector::from_vec(x.as_array().unwrap().iter().map(|y| y.as_f64().unwrap()).collect())
    };
    for (k, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let variant = Variant::from_name(case["variant"].as_str().unwrap()).unwrap();
        let n = case["iterations"].as_u64().unwrap() as usize;
        let mut c = paper_controller(variant, Iterations::Fixed(n));
        let target: Vec<f64> = v(&case["target"]).iter().copied().collect();
        let xb = v(&case["true_base_deflection"]);
        let out = c
            .step(
                &v(&case["theta"]),
                &v(&case["theta_dot"]),
                &target,
                if xb.len() == 1 { Some(&xb) } else { None },
            )
            .unwrap();
        for (name, ours) in [
            ("tau", &out.tau),
            ("tau_gravity", &out.tau_gravity),
            ("tau_stiffness", &out.tau_stiffness),
            ("tau_damping", &out.tau_damping),
            ("base_estimate", &out.base_estimate),
            ("task_error", &out.task_error),
        ] {
            let gold = v(&case[name]);
            for i in 0..gold.len() {
                let tol = 1e-10 * gold[i].abs().max(1.0);
                assert!(
                    (ours[i] - gold[i]).abs() <= tol,
                    "case {k} ({variant:?}, N = {n}) {name}[{i}]: {} vs {}",
                    ours[i],
                    gold[i]
                );
            }
        }
    }
}

#[test]
fn spatial_pose_gradient_matches_finite_differences_of_the_potential() {
    // The pose task's gradient (∂V_c/∂q)ᵀ against central differences of V_c, on the
    // 6+7 benchmark chain.
    let model = flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_6p7.urdf"),
        Some(include_str!("../../../../models/bench_6p7.overlay.toml")),
    )
    .unwrap();
    let frame = model.frame_index("tool").unwrap();
    let task = flexbase::controller::SpatialPoseTask {
        frame,
        translational_stiffness: nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
            1000.0, 800.0, 1200.0,
        )),
        rotational_stiffness: nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
            100.0, 60.0, 80.0,
        )),
        damping: DMatrix::identity(6, 6) * 10.0,
    };
    let mut data = Data::new(&model);
    let mut eval = flexbase::controller::TaskEvaluation::new(6, model.dof());
    let mut rng = Rng::new(66);
    for _ in 0..5 {
        let q0 = rng.vector(model.dof(), -1.0, 1.0).map(|x| x * 0.5);
        // A target near the current pose (errors up to ~1 rad).
        forward_kinematics(&model, &mut data, &(&q0 + rng.vector(model.dof(), -0.3, 0.3)));
        let mut target = vec![0.0; 7];
        task.target_at(&data, &mut target);
        let potential =
            |q: &DVector<f64>, data: &mut Data, eval: &mut flexbase::controller::TaskEvaluation| {
                forward_kinematics(&model, data, q);
                frame_jacobian(&model, data, frame);
                task.evaluate(data, &target, eval);
                eval.potential
            };
        potential(&q0, &mut data, &mut eval);
        let grad = eval.gradient.clone();
        let h = 1e-6;
        for j in 0..model.dof() {
            let mut qp = q0.clone();
            qp[j] += h;
            let vp = potential(&qp, &mut data, &mut eval);
            qp[j] -= 2.0 * h;
            let vm = potential(&qp, &mut data, &mut eval);
            let fd = (vp - vm) / (2.0 * h);
            assert!(
                (fd - grad[j]).abs() < 1e-6 * grad[j].abs().max(1.0),
                "dof {j}: fd {fd} vs {}",
                grad[j]
            );
        }
    }
}

#[test]
fn estimate_passes_by_the_rigid_arm_shortcut_equal_the_direct_map() {
    // The estimate's passes after the first move the arm and task frame with the last
    // base body instead of placing every joint again (`rigid_arm::RigidArm`). Its N-step estimate and
    // the torques must equal N applications of the direct map `fixed_point_map` to
    // rounding: on the planar paper model, the Panda on its 6-DoF base with a pose task,
    // and a random branching tree on a 3-DoF base with a position task, at random states.
    use crate::common::{panda_mobile_6dof, random_tree_13};
    use flexbase::controller::{PositionTask, SpatialPoseTask};
    use nalgebra::Matrix3;
    let mut rng = Rng::new(77);
    let pose_task = |model: &Model| {
        Task::Pose(SpatialPoseTask {
            frame: model.tool_frame().unwrap(),
            translational_stiffness: Matrix3::new(
                900.0, 50.0, 0.0, 50.0, 700.0, 0.0, 0.0, 0.0, 800.0,
            ),
            rotational_stiffness: Matrix3::from_diagonal_element(60.0),
            damping: DMatrix::identity(6, 6) * 20.0,
        })
    };
    let position_task = |model: &Model| {
        Task::Position(PositionTask {
            frame: model.tool_frame().unwrap(),
            stiffness: DMatrix::from_diagonal_element(3, 3, 500.0),
            damping: DMatrix::identity(3, 3) * 10.0,
        })
    };
    let paper = builtin::paper_model();
    let panda = panda_mobile_6dof();
    // Stiffened so that the iteration contracts (its random K_b is too soft for its masses).
    let tree = random_tree_13();
    let tree = tree.with_base(tree.base_stiffness() * 1e3, tree.base_damping().clone()).unwrap();
    let cases: Vec<(Model, Task)> = vec![
        (paper.clone(), Task::Planar(builtin::paper_task(&paper))),
        (panda.clone(), pose_task(&panda)),
        (tree.clone(), position_task(&tree)),
    ];
    for (model, task) in cases {
        let (m, n) = (model.base_dof(), model.arm_dof());
        for iterations in [1, 3, 5] {
            let settings = ControllerSettings {
                iterations: Iterations::Fixed(iterations),
                ..Default::default()
            };
            let mut c = Controller::new(model.clone(), task.clone(), settings).unwrap();
            for _ in 0..3 {
                let theta = DVector::from_iterator(
                    n,
                    (0..n)
                        .map(|i| if model.name() == "paper_planar" { theta0()[i] } else { 0.3 })
                        .map(|v| v + rng.uniform(-0.3, 0.3)),
                );
                let mut q = DVector::zeros(m + n);
                q.rows_mut(m, n).copy_from(&theta);
                let mut data = Data::new(&model);
                forward_kinematics(&model, &mut data, &q);
                let mut target = vec![0.0; task.target_len()];
                task.target_at(&data, &mut target);
                // Away from the target, so the task force pulls on the base too.
                for (i, t) in target.iter_mut().take(3).enumerate() {
                    *t += 0.05 * (i as f64 + 1.0);
                }
                let theta_dot = rng.vector(n, -0.5, 0.5);
                let out = c.step(&theta, &theta_dot, &target, None).unwrap().clone();
                let (mut x, mut next) = (DVector::zeros(m), DVector::zeros(m));
                for _ in 0..iterations {
                    c.fixed_point_map(&x, &theta, &target, &mut next);
                    x.copy_from(&next);
                }
                let scale = x.amax().max(1e-6);
                let err = (&out.base_estimate - &x).amax();
                assert!(
                    err <= 1e-12 * scale,
                    "{} N = {iterations}: shortcut x̄ {} vs direct {} (|Δ| = {err:e})",
                    model.name(),
                    out.base_estimate,
                    x
                );
                // The law at x̄ by a fresh reference-free evaluation: the ideal variant.
                let ideal_settings =
                    ControllerSettings { variant: Variant::Ideal, ..Default::default() };
                let mut ideal =
                    Controller::new(model.clone(), task.clone(), ideal_settings).unwrap();
                let direct = ideal.step(&theta, &theta_dot, &target, Some(&x)).unwrap();
                let tau_err = (&out.tau - &direct.tau).amax();
                assert!(
                    tau_err <= 1e-10 * direct.tau.amax().max(1.0),
                    "{} N = {iterations}: τ differs by {tau_err:e}",
                    model.name()
                );
            }
        }
    }
}

/// Regression (issue 15): asked for 300 iterations, the estimate stopped after 9–26 once the
/// iterate reached the rounding level. A fixed N is exactly N; early stopping is tolerance
/// mode's.
#[test]
fn a_fixed_iteration_count_runs_exactly_that_many_iterations() {
    for n in [1, 3, 50, 300] {
        let mut c = paper_controller(Variant::Proposed, Iterations::Fixed(n));
        let target = c.target_at(&theta0());
        let out = c.step(&theta0(), &DVector::zeros(3), &target, None).unwrap();
        assert_eq!(out.diagnostics.iterations, n);
    }
    let mut c = paper_controller(
        Variant::Proposed,
        Iterations::Tolerance { tolerance: 1e-300, max_iterations: 300 },
    );
    let target = c.target_at(&theta0());
    let out = c.step(&theta0(), &DVector::zeros(3), &target, None).unwrap();
    assert!(out.diagnostics.iterations < 300, "tolerance mode stops at the rounding level");
}
