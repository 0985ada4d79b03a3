//! The Newton base estimate (issue 5): the analytic Hessians against differences of the
//! analytic gradients, quadratic convergence to the fixed point of the paper's iteration,
//! the fallback on a too-soft base, and the scenario keys.

#[path = "../../benches/support/control_setups.rs"]
mod control_setups;

use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
use flexbase::controller::{
    Controller, ControllerSettings, EstimateStatus, Estimator, NewtonFallback, PositionTask, Task,
    TaskEvaluation, TaskPotential,
};
use flexbase::gravity::gravity_hessian;
use flexbase::{forward_kinematics, frame_jacobian, gravity_torques, Data, Model};
use nalgebra::{DMatrix, DVector};

use crate::common::bench_models::{bench_1p3, bench_6p7};
use crate::common::{random_q, random_tree_13, Rng};

/// The bench set-up `name` (`paper`, `bench_1p3`, `bench_6p7`) with `estimator`: the
/// controller, a state and a target (the bench files' own).
fn setup(name: &str, estimator: Estimator) -> control_setups::ControlSetup {
    let model = match name {
        "paper" => builtin::paper_model(),
        "bench_1p3" => bench_1p3(),
        _ => bench_6p7(),
    };
    let mut s = control_setups::control_setup(name, model, 3);
    s.controller = with_settings(
        &s.controller,
        ControllerSettings { estimator, ..s.controller.settings().clone() },
    );
    s
}

fn with_settings(c: &Controller, settings: ControllerSettings) -> Controller {
    Controller::new(c.model().clone(), c.task().clone(), settings).unwrap()
}

fn k_norm(k: &DMatrix<f64>, v: &DVector<f64>) -> f64 {
    (v.transpose() * k * v)[(0, 0)].max(0.0).sqrt()
}

/// The fixed point of the paper's map to machine precision: 300 plain iterations of T
/// from 0 (no stopping rule).
fn converged_fixed_point(c: &mut Controller, theta: &DVector<f64>, target: &[f64]) -> DVector<f64> {
    let m = c.model().base_dof();
    let (mut x, mut next) = (DVector::zeros(m), DVector::zeros(m));
    for _ in 0..300 {
        c.fixed_point_map(&x, theta, target, &mut next);
        x.copy_from(&next);
    }
    x
}

#[test]
fn gravity_hessian_is_the_derivative_of_the_gravity_torques() {
    // Every DoF of a branching random tree and of the 6+7 chain (prismatic and revolute).
    let mut rng = Rng::new(55);
    for model in [random_tree_13(), bench_6p7(), builtin::paper_model()] {
        let nv = model.dof();
        let mut data = Data::new(&model);
        let mut hessian = DMatrix::zeros(nv, nv);
        for _ in 0..3 {
            let q = random_q(&mut rng, &model);
            forward_kinematics(&model, &mut data, &q);
            gravity_torques(&model, &mut data);
            gravity_hessian(&model, &data, nv, &mut hessian);
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            for j in 0..nv {
                let mut qp = q.clone();
                qp[j] += h;
                forward_kinematics(&model, &mut data, &qp);
                let gp = gravity_torques(&model, &mut data).clone();
                qp[j] -= 2.0 * h;
                forward_kinematics(&model, &mut data, &qp);
                let gm = gravity_torques(&model, &mut data).clone();
                let fd = (gp - gm) / (2.0 * h);
                worst = worst.max((fd - hessian.column(j)).amax());
            }
            let scale = hessian.amax().max(1.0);
            assert!(
                worst < 1e-7 * scale,
                "{}: |H_g − fd| = {worst:e} (|H_g| {scale:e})",
                model.name()
            );
        }
    }
}

/// `(∂V_c/∂q)ᵀ` over all DoF at `q`.
fn task_gradient(
    model: &Model,
    task: &Task,
    data: &mut Data,
    eval: &mut TaskEvaluation,
    q: &DVector<f64>,
    target: &[f64],
) -> DVector<f64> {
    forward_kinematics(model, data, q);
    frame_jacobian(model, data, task.frame());
    task.evaluate(data, target, eval);
    eval.gradient.clone()
}

#[test]
fn task_hessians_are_the_derivatives_of_the_task_gradients() {
    // All three task potentials, over all DoF, far from their targets (errors of ~0.1 m
    // and up to ~1 rad), so the second-order terms Σ (K e)ᵢ ∂²eᵢ matter.
    let mut rng = Rng::new(56);
    let model_6p7 = bench_6p7();
    let frame = model_6p7.tool_frame().unwrap();
    let cases: Vec<(Model, Task)> = vec![
        (builtin::paper_model(), Task::Planar(builtin::paper_task(&builtin::paper_model()))),
        (bench_1p3(), setup("bench_1p3", Estimator::FixedPoint).controller.task().clone()),
        (bench_6p7(), setup("bench_6p7", Estimator::FixedPoint).controller.task().clone()),
        (
            bench_6p7(),
            Task::Position(PositionTask {
                frame,
                stiffness: DMatrix::from_row_slice(
                    3,
                    3,
                    &[800.0, 100.0, 0.0, 100.0, 600.0, 50.0, 0.0, 50.0, 1000.0],
                ),
                damping: DMatrix::identity(3, 3) * 10.0,
            }),
        ),
    ];
    for (model, task) in cases {
        let nv = model.dof();
        let mut data = Data::new(&model);
        let mut eval = TaskEvaluation::new(task.dim(), nv);
        let mut hessian = DMatrix::zeros(nv, nv);
        for _ in 0..3 {
            let q = random_q(&mut rng, &model).map(|v| 0.5 * v);
            forward_kinematics(&model, &mut data, &(&q + rng.vector(nv, -0.3, 0.3)));
            let mut target = vec![0.0; task.target_len()];
            task.target_at(&data, &mut target);
            task_gradient(&model, &task, &mut data, &mut eval, &q, &target);
            task.potential_hessian(&data, &target, &eval, nv, &mut hessian);
            let h = 1e-6;
            let mut worst: f64 = 0.0;
            for j in 0..nv {
                let mut qp = q.clone();
                qp[j] += h;
                let gp = task_gradient(&model, &task, &mut data, &mut eval, &qp, &target);
                qp[j] -= 2.0 * h;
                let gm = task_gradient(&model, &task, &mut data, &mut eval, &qp, &target);
                let fd = (gp - gm) / (2.0 * h);
                worst = worst.max((fd - hessian.column(j)).amax());
            }
            let scale = hessian.amax().max(1.0);
            assert!(
                worst < 1e-7 * scale,
                "{} {} task: |H_c − fd| = {worst:e} (|H_c| {scale:e})",
                model.name(),
                task.kind_name()
            );
        }
    }
}

#[test]
fn base_hessian_is_the_derivative_of_the_base_residual() {
    // H_0 = K_b + H_g − H_c against central differences of r(x) = K_b x + g_b − ∂V_c/∂x_b,
    // and r = K_b(x − T(x)) with the paper's map.
    let mut rng = Rng::new(57);
    for name in ["paper", "bench_1p3", "bench_6p7"] {
        let mut s = setup(name, Estimator::Newton { steps: 2 });
        let c = &mut s.controller;
        let m = c.model().base_dof();
        let kb = c.model().base_stiffness().clone();
        let (mut r, mut rp, mut rm, mut t) =
            (DVector::zeros(m), DVector::zeros(m), DVector::zeros(m), DVector::zeros(m));
        let mut hessian = DMatrix::zeros(m, m);
        for _ in 0..5 {
            let theta = &s.theta + rng.vector(s.theta.len(), -0.2, 0.2);
            let x = rng.vector(m, -0.02, 0.02);
            c.base_residual(&x, &theta, &s.target, &mut r);
            c.fixed_point_map(&x, &theta, &s.target, &mut t);
            let via_map = &kb * (&x - &t);
            assert!(
                (&r - &via_map).amax() < 1e-9 * kb.amax(),
                "{name}: r {r} vs K_b(x − T) {via_map}"
            );
            c.base_hessian(&x, &theta, &s.target, &mut hessian);
            assert_eq!(hessian, hessian.transpose(), "{name}: H_0 is not symmetric");
            let h = 1e-7;
            for j in 0..m {
                let mut xp = x.clone();
                xp[j] += h;
                c.base_residual(&xp, &theta, &s.target, &mut rp);
                xp[j] -= 2.0 * h;
                c.base_residual(&xp, &theta, &s.target, &mut rm);
                let fd = (&rp - &rm) / (2.0 * h);
                let err = (&fd - hessian.column(j)).amax();
                assert!(err < 1e-6 * kb.amax(), "{name}: column {j}: |H_0 − fd| = {err:e}");
            }
        }
    }
}

#[test]
fn newton_converges_quadratically_to_the_fixed_point() {
    for name in ["paper", "bench_1p3", "bench_6p7"] {
        let mut s = setup(name, Estimator::FixedPoint);
        let kb = s.controller.model().base_stiffness().clone();
        // A target far from the tool (large x̄ and e), so that several Newton steps stay
        // above the rounding level and their ratios are measurable.
        let mut target = s.target.clone();
        let far = if name == "paper" { 2.0 } else { 1.0 };
        target[0] += 0.2 * far;
        target[1] -= 0.1 * far;
        let exact = converged_fixed_point(&mut s.controller, &s.theta, &target);
        let scale = k_norm(&kb, &exact);
        let mut errors = vec![scale];
        for steps in 1..=4 {
            let mut c = setup(name, Estimator::Newton { steps }).controller;
            let out = c.step(&s.theta, &s.theta_dot, &target, None).unwrap();
            let d = out.diagnostics;
            assert_eq!(d.newton_fallback, None, "{name}, {steps} steps: {d:?}");
            errors.push(k_norm(&kb, &(&out.base_estimate - &exact)));
            if steps >= 2 {
                assert_eq!(d.status, EstimateStatus::Converged, "{name}, {steps} steps: {d:?}");
            }
            // The error estimate (the next Newton step) is the error to first order.
            let bound = d.error_bound.unwrap();
            assert!(
                (bound - errors[steps]).abs() <= 0.05 * errors[steps] + 1e-15 * scale,
                "{name}, {steps} steps: estimate {bound:e} vs error {:e}",
                errors[steps]
            );
        }
        // e_{k+1} / e_k² bounded: the ratios of the errors above rounding (10⁻¹⁴ of
        // ‖x̄‖_K, about 100 ulps) agree within a factor 2; a linear rate would make them
        // grow like 1/e_k (by ~10⁵ here).
        let ratios: Vec<f64> = (0..4)
            .filter(|&k| errors[k + 1] > 1e-14 * scale)
            .map(|k| errors[k + 1] / (errors[k] * errors[k]))
            .collect();
        assert!(ratios.len() >= 2, "{name}: errors {errors:?}");
        let (lo, hi) =
            ratios.iter().fold((f64::INFINITY, 0.0_f64), |(l, h), r| (l.min(*r), h.max(*r)));
        assert!(hi <= 2.0 * lo, "{name}: e_k+1/e_k² ratios {ratios:?} (errors {errors:?})");
        let mut out = setup(name, Estimator::Newton { steps: 3 }).controller;
        let x3 = out.step(&s.theta, &s.theta_dot, &target, None).unwrap().base_estimate.clone();
        let abs = (&x3 - &exact).amax();
        assert!(abs < 1e-14, "{name}: 3 Newton steps leave {abs:e}");
    }
}

#[test]
fn newton_on_a_too_soft_base_falls_back_without_nan() {
    // scenarios/paper_soft_base.toml: K_b = 200 N·m/rad, Assumption 1 fails (α_g ≈ 6).
    // H_0 = K_b + H_g − H_c is indefinite at x = 0 (the column would fall over), Newton
    // falls back to the fixed point, which does not contract either: x̄ = 0.
    let text = include_str!("../../../../scenarios/paper_soft_base.toml")
        .replace("iterations = 3", "iterations = 5\nestimator = \"newton\"\nnewton_steps = 2");
    let spec = flexbase::scenario::ScenarioSpec::from_toml_str(&text).unwrap();
    let mut c = spec.build(builtin::paper_model()).unwrap().controller;
    assert_eq!(c.settings().estimator, Estimator::Newton { steps: 2 });
    let theta0 = DVector::from_row_slice(&PAPER_INITIAL_POSTURE);
    let target = c.target_at(&theta0);
    let mut rng = Rng::new(58);
    for _ in 0..10 {
        let theta = &theta0 + rng.vector(3, -0.3, 0.3);
        let out = c.step(&theta, &rng.vector(3, -1.0, 1.0), &target, None).unwrap();
        let d = out.diagnostics;
        assert_eq!(d.newton_fallback, Some(NewtonFallback::IndefiniteHessian), "{d:?}");
        assert_eq!(d.status, EstimateStatus::NotContracting, "{d:?}");
        assert!(!d.converged);
        assert!(out.base_estimate.iter().all(|x| *x == 0.0));
        assert!(out.tau.iter().all(|t| t.is_finite() && t.abs() < 1e3), "{:?}", out.tau);
        assert!(out.potential_v0.is_finite() && d.residual.is_finite());
    }
}

#[test]
fn newton_with_zero_steps_is_the_reference_controller_and_warm_start_converges_at_once() {
    let mut s = setup("paper", Estimator::Newton { steps: 0 });
    let mut reference = with_settings(
        &s.controller,
        ControllerSettings {
            variant: flexbase::controller::Variant::Reference,
            ..s.controller.settings().clone()
        },
    );
    let a = s.controller.step(&s.theta, &s.theta_dot, &s.target, None).unwrap().tau.clone();
    let b = reference.step(&s.theta, &s.theta_dot, &s.target, None).unwrap().tau.clone();
    assert_eq!(a, b, "0 Newton steps must equal the reference controller bit for bit");
    // Warm-started from a converged estimate at the same θ, the first residual is at the
    // rounding level: one step, converged.
    let mut warm = with_settings(
        &s.controller,
        ControllerSettings {
            estimator: Estimator::Newton { steps: 3 },
            warm_start: true,
            ..s.controller.settings().clone()
        },
    );
    let first = warm.step(&s.theta, &s.theta_dot, &s.target, None).unwrap().clone();
    let second = warm.step(&s.theta, &s.theta_dot, &s.target, None).unwrap();
    assert_eq!(second.diagnostics.status, EstimateStatus::Converged);
    assert_eq!(second.diagnostics.iterations, 1, "{:?}", second.diagnostics);
    assert!((&second.base_estimate - &first.base_estimate).amax() < 1e-17);
}

#[test]
fn newton_scenario_keys_are_parsed_and_checked() {
    use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
    let build = |extra: &str| {
        let text = PAPER_SIM1.replace("iterations = 3", &format!("iterations = 3\n{extra}"));
        ScenarioSpec::from_toml_str(&text)
            .unwrap()
            .build(builtin::paper_model())
            .map(|s| s.controller.settings().estimator)
            .map_err(|e| e.to_string())
    };
    assert_eq!(build(""), Ok(Estimator::FixedPoint));
    assert_eq!(build("estimator = \"fixed_point\""), Ok(Estimator::FixedPoint));
    assert_eq!(build("estimator = \"newton\""), Ok(Estimator::Newton { steps: 2 }));
    assert_eq!(
        build("estimator = \"newton\"\nnewton_steps = 3"),
        Ok(Estimator::Newton { steps: 3 })
    );
    let e = build("estimator = \"gauss\"").unwrap_err();
    assert!(e.contains("controller.estimator") && e.contains("gauss"), "{e}");
    let e = build("newton_steps = 2").unwrap_err();
    assert!(e.contains("controller.newton_steps"), "{e}");
    let e = build("estimator = \"newton\"\nnewton_steps = 101").unwrap_err();
    assert!(e.contains("newton_steps"), "{e}");
}

#[test]
fn newton_closed_loop_energy_balance_closes() {
    // 3 s of the paper's simulation 1 (RK4 at 1 ms, control at every stage) with Newton:
    // the storage function against the integrated power, finite-N term included (with
    // one step the residual x̄ − T(x̄) is ~10⁻⁶ relative and the term matters).
    use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
    use flexbase::sim::Simulation;
    for steps in [1, 2] {
        let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
        spec.simulation.duration = Some(3.0);
        spec.controller.estimator = Some("newton".into());
        spec.controller.newton_steps = Some(steps);
        let s = spec.build(builtin::paper_model()).unwrap();
        let mut sim =
            Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
        sim.run(|_, _| {}).unwrap();
        let trace = sim.into_trace();
        let residual = trace.max_abs("energy_residual").unwrap();
        let finite_n = trace.max_abs("energy_finite_n").unwrap_or(f64::NAN);
        assert!(residual < 1e-9, "Newton {steps}: energy residual {residual:e} J");
        if steps == 1 {
            // The balance closes because the finite-N term is in it, not because it is 0.
            assert!(finite_n > 100.0 * residual, "finite-N energy {finite_n:e} J");
        } else {
            assert!(finite_n < 1e-12, "two steps are exact: finite-N energy {finite_n:e} J");
        }
    }
}

#[test]
fn every_newton_fallback_is_the_fixed_point_result_exactly() {
    // Random bases (K_b 10²…10⁷), gains (10⁻³…10⁶), postures and targets: Newton either
    // succeeds or its fallback reports why and returns exactly what the fixed-point
    // controller returns (bit for bit), never NaN. The seeded set reaches all the
    // failure paths but NonFinite (about 0.5 % of the cases do not descend, a quarter
    // have an indefinite Hessian).
    let mut rng = Rng::new(99);
    let (mut no_descent, mut indefinite, mut converged) = (0, 0, 0);
    for _ in 0..3000 {
        let kb = 10f64.powf(rng.uniform(2.0, 7.0));
        let model = builtin::paper_model()
            .with_base(DMatrix::from_element(1, 1, kb), DMatrix::from_element(1, 1, 100.0))
            .unwrap();
        let g = 10f64.powf(rng.uniform(-3.0, 6.0));
        let task = Task::Planar(flexbase::controller::PlanarPoseTask {
            stiffness: DMatrix::from_diagonal(&DVector::from_vec(vec![g, 0.7 * g, 0.3 * g])),
            ..builtin::paper_task(&model)
        });
        let newton =
            ControllerSettings { estimator: Estimator::Newton { steps: 3 }, ..Default::default() };
        let mut c = Controller::new(model, task, newton).unwrap();
        let mut fixed = with_settings(&c, ControllerSettings::default());
        let theta = rng.vector(3, -3.0, 3.0);
        let theta_dot = rng.vector(3, -1.0, 1.0);
        let target: Vec<f64> = rng.vector(3, -3.0, 3.0).iter().copied().collect();
        let out = c.step(&theta, &theta_dot, &target, None).unwrap();
        assert!(out.tau.iter().chain(&out.base_estimate).all(|v| v.is_finite()));
        let d = out.diagnostics;
        match d.newton_fallback {
            None => converged += usize::from(d.converged),
            Some(why) => {
                no_descent += usize::from(why == NewtonFallback::NoDescent);
                indefinite += usize::from(why == NewtonFallback::IndefiniteHessian);
                let f = fixed.step(&theta, &theta_dot, &target, None).unwrap();
                assert_eq!(out.tau, f.tau, "{why:?}");
                assert_eq!(out.base_estimate, f.base_estimate);
                assert_eq!(d.status, f.diagnostics.status);
            }
        }
    }
    assert!(
        no_descent > 0 && indefinite > 0 && converged > 1000,
        "{no_descent} {indefinite} {converged}"
    );
}
