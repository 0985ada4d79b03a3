//! Proof that the warmed-up kernels allocate nothing: a counting global allocator wraps
//! the system one, and each kernel call is counted after `Data::new` and one warm-up call.
//!
//! To cover a new hot path (the controller step, the simulator step), add a `#[test]` that
//! builds its state, then calls [`assert_allocation_free`] with a closure doing one step.

// A `GlobalAlloc` impl is `unsafe` by definition. This file only forwards to `System` and
// bumps a counter, and it is a test target: the library itself stays `unsafe`-free.
#![allow(unsafe_code)]

#[path = "integration/common.rs"]
mod common;
#[path = "support/counting_allocator.rs"]
mod counting_allocator;

use std::hint::black_box;

use flexbase::{
    forward_dynamics, forward_kinematics, frame_jacobian, gravity_torques, kinetic_energy,
    mass_matrix, nonlinear_effects, potential_energy, rnea, Data, Model,
};
use nalgebra::DVector;

use common::{random_q, Rng};
use counting_allocator::{count_allocations, thread_allocations};

/// Calls `step` once to warm up, then asserts that a second call allocates nothing.
#[track_caller]
fn assert_allocation_free(what: &str, mut step: impl FnMut()) {
    step();
    let n = count_allocations(&mut step);
    assert_eq!(n, 0, "{what} allocated {n} times after warm-up");
}

#[test]
fn the_counter_sees_allocations() {
    assert_eq!(count_allocations(|| drop(black_box(vec![1u8; 16]))), 1);
    assert_eq!(count_allocations(|| {}), 0);
}

/// Every rigid-body kernel, one call each, on seeded random states.
fn check_kernels(model: &Model) {
    let n = model.dof();
    let mut rng = Rng::new(2024);
    let q = random_q(&mut rng, model);
    let v = rng.vector(n, -1.0, 1.0);
    let a = rng.vector(n, -1.0, 1.0);
    let tau = rng.vector(n, -10.0, 10.0);
    let tool = model.tool_frame().unwrap_or(model.frames().len() - 1);
    let mut data = Data::new(model);
    let d = &mut data;
    let name = model.name();
    assert_allocation_free(&format!("{name}: forward_kinematics"), || {
        forward_kinematics(model, d, black_box(&q));
    });
    assert_allocation_free(&format!("{name}: frame_jacobian"), || {
        black_box(frame_jacobian(model, d, black_box(tool)));
    });
    assert_allocation_free(&format!("{name}: gravity_torques"), || {
        black_box(gravity_torques(model, d));
    });
    assert_allocation_free(&format!("{name}: potential_energy"), || {
        black_box(potential_energy(model, d));
    });
    assert_allocation_free(&format!("{name}: kinetic_energy"), || {
        black_box(kinetic_energy(model, d, black_box(&v)));
    });
    assert_allocation_free(&format!("{name}: rnea"), || {
        black_box(rnea(model, d, black_box(&q), &v, &a));
    });
    assert_allocation_free(&format!("{name}: nonlinear_effects"), || {
        black_box(nonlinear_effects(model, d, black_box(&q), &v));
    });
    assert_allocation_free(&format!("{name}: mass_matrix"), || {
        black_box(mass_matrix(model, d, black_box(&q)));
    });
    assert_allocation_free(&format!("{name}: forward_dynamics"), || {
        black_box(forward_dynamics(model, d, black_box(&q), &v, &tau).unwrap());
    });
    // The articulated-body algorithm: the planar path on the paper model, the 6-D one on
    // the random tree.
    assert_allocation_free(&format!("{name}: aba"), || {
        black_box(flexbase::aba(model, d, black_box(&q), &v, &tau).unwrap());
    });
    // A different state through the same warmed-up Data must not allocate either.
    let q2: DVector<f64> = random_q(&mut rng, model);
    let n_alloc = count_allocations(|| {
        forward_dynamics(model, d, black_box(&q2), &a, &v).unwrap();
        forward_kinematics(model, d, &q2);
        frame_jacobian(model, d, tool);
        gravity_torques(model, d);
    });
    assert_eq!(n_alloc, 0, "{name}: kernels at a second state allocated {n_alloc} times");
}

#[test]
fn rigid_body_kernels_do_not_allocate_on_the_paper_model() {
    check_kernels(&flexbase::builtin::paper_model());
}

#[test]
fn rigid_body_kernels_do_not_allocate_on_a_random_13_dof_tree() {
    let model = common::random_tree_13();
    assert_eq!(model.dof(), 13);
    assert!(common::is_branching(&model));
    check_kernels(&model);
}

#[test]
fn warmed_up_control_steps_do_not_allocate() {
    use flexbase::controller::{
        Controller, ControllerSettings, Estimator, Iterations, Task, Variant,
    };
    let model = flexbase::builtin::paper_model();
    let theta = DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE);
    let theta_dot = DVector::from_row_slice(&[0.1, -0.2, 0.3]);
    let base = DVector::from_row_slice(&[0.003]);
    let (fixed, newton) = (Estimator::FixedPoint, Estimator::Newton { steps: 2 });
    for (variant, iterations, estimator) in [
        (Variant::Proposed, Iterations::Fixed(3), fixed),
        (Variant::Proposed, Iterations::Tolerance { tolerance: 1e-12, max_iterations: 50 }, fixed),
        (Variant::Reference, Iterations::Fixed(0), fixed),
        (Variant::Ideal, Iterations::Fixed(0), fixed),
        (Variant::Proposed, Iterations::Fixed(3), newton),
        (Variant::Proposed, Iterations::Fixed(3), Estimator::Newton { steps: 3 }),
    ] {
        let task = Task::Planar(flexbase::builtin::paper_task(&model));
        let settings = ControllerSettings { variant, iterations, estimator, ..Default::default() };
        let mut c = Controller::new(model.clone(), task, settings).unwrap();
        let mut target = c.target_at(&theta);
        target[0] += 0.2;
        let (q, qd) = (
            DVector::from_row_slice(&[0.003, -0.4, 1.7, 1.9]),
            DVector::from_row_slice(&[0.01, 0.1, -0.2, 0.3]),
        );
        let tau_ext = DVector::zeros(4);
        let rate = [0.1, 0.0, 0.0];
        let mut scratch = DVector::zeros(1);
        let plant = model.clone();
        assert_allocation_free(&format!("{variant:?} {estimator:?} control step"), || {
            black_box(c.step(&theta, &theta_dot, &target, Some(&base)).unwrap());
            black_box(c.power_terms(&plant, &q, &qd, &tau_ext, &target, &rate, &mut scratch));
        });
    }
}

/// Every evaluation pass that applies (issue 16), and a user-defined task of every
/// dimension the law unrolls for (a built-in task behind the custom indirection, and a
/// 1- and 2-row slice of a position task), with the fixed point and Newton.
#[test]
fn every_pass_and_custom_tasks_step_without_allocating() {
    use flexbase::controller::{
        Controller, ControllerSettings, CustomTask, Estimator, Iterations, PositionTask, Task,
        TaskEvaluation, TaskPotential,
    };
    use nalgebra::DMatrix;
    /// The first `rows` rows of a position task (x; x, y): r = 1 and 2.
    struct Rows(PositionTask, usize, DMatrix<f64>);
    impl TaskPotential for Rows {
        fn dim(&self) -> usize {
            self.1
        }
        fn target_len(&self) -> usize {
            3
        }
        fn frame(&self) -> usize {
            self.0.frame
        }
        fn target_at(&self, data: &Data, out: &mut [f64]) {
            self.0.target_at(data, out)
        }
        fn evaluate_columns(&self, d: &Data, t: &[f64], e: &mut TaskEvaluation, c: usize) {
            let p = d.frame_positions()[self.0.frame];
            e.potential = 0.0;
            for i in 0..self.1 {
                e.error[i] = p[i] - t[i];
                e.potential += 0.5 * 100.0 * e.error[i] * e.error[i];
            }
            for col in 0..c {
                e.gradient[col] = 0.0;
                for i in 0..self.1 {
                    e.jacobian[(i, col)] = d.jacobian()[(i, col)];
                    e.gradient[col] += 100.0 * e.error[i] * d.jacobian()[(i, col)];
                }
            }
        }
        fn target_power(&self, _: &TaskEvaluation, _: &[f64], _: &[f64]) -> f64 {
            0.0
        }
        fn potential_hessian(
            &self,
            _: &Data,
            _: &[f64],
            _: &TaskEvaluation,
            dof: usize,
            out: &mut DMatrix<f64>,
        ) {
            // Only the Gauss–Newton part would do for Newton; this test counts allocations.
            out.view_mut((0, 0), (dof, dof)).fill_with_identity();
        }
        fn damping(&self) -> &DMatrix<f64> {
            &self.2
        }
    }
    let model = flexbase::builtin::paper_model();
    let theta = DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE);
    let theta_dot = DVector::from_row_slice(&[0.1, -0.2, 0.3]);
    let frame = model.frame_index("tool").unwrap();
    let position = PositionTask {
        frame,
        stiffness: DMatrix::identity(3, 3) * 100.0,
        damping: DMatrix::identity(3, 3) * 10.0,
    };
    let tasks = [
        Task::Planar(flexbase::builtin::paper_task(&model)),
        Task::Custom(CustomTask::new(
            "planar_behind",
            Task::Planar(flexbase::builtin::paper_task(&model)),
        )),
        Task::Custom(CustomTask::new("x", Rows(position.clone(), 1, DMatrix::identity(1, 1)))),
        Task::Custom(CustomTask::new("xy", Rows(position, 2, DMatrix::identity(2, 2)))),
    ];
    for task in tasks {
        for estimator in [Estimator::FixedPoint, Estimator::Newton { steps: 2 }] {
            let settings = ControllerSettings {
                iterations: Iterations::Fixed(3),
                estimator,
                ..Default::default()
            };
            let mut c = Controller::new(model.clone(), task.clone(), settings).unwrap();
            let mut target = c.target_at(&theta);
            target[0] += 0.05;
            for pass in c.applicable_passes() {
                c.set_base_pass(pass).unwrap();
                let what =
                    format!("{} task, {estimator:?}, {} pass", task.kind_name(), pass.name());
                assert_allocation_free(&what, || {
                    black_box(c.step(&theta, &theta_dot, &target, None).unwrap());
                });
            }
        }
    }
}

#[test]
fn warmed_up_control_steps_with_torque_limits_do_not_allocate() {
    use flexbase::controller::{Controller, ControllerSettings, Task};
    let model = flexbase::builtin::paper_model();
    let theta = DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE);
    let theta_dot = DVector::from_row_slice(&[0.1, -0.2, 0.3]);
    let task = Task::Planar(flexbase::builtin::paper_task(&model));
    // Tight limits, so both limits are active in the counted step.
    let settings = ControllerSettings {
        torque_limits: Some(vec![1.0, 1.0, 0.5]),
        torque_rate_limits: Some(vec![10.0; 3]),
        ..Default::default()
    };
    let mut c = Controller::new(model, task, settings).unwrap();
    let mut target = c.target_at(&theta);
    target[0] += 0.2;
    let mut saturated = false;
    assert_allocation_free("control step with torque limits", || {
        target[0] = -target[0];
        saturated = black_box(c.step(&theta, &theta_dot, &target, None).unwrap()).saturated;
    });
    assert!(saturated);
    let bad = DVector::from_element(3, f64::NAN);
    assert_allocation_free("a rejected control step", || {
        black_box(c.step(&bad, &theta_dot, &target, None).unwrap_err());
    });
}

#[test]
fn warmed_up_simulation_steps_do_not_allocate() {
    use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
    use flexbase::sim::Simulation;
    for control in ["continuous", "sampled"] {
        let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
        spec.simulation.control = Some(control.into());
        let s = spec.build(flexbase::builtin::paper_model()).unwrap();
        let mut sim =
            Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
        assert_allocation_free(&format!("{control} simulation step"), || {
            sim.step().unwrap();
        });
    }
}

#[test]
fn warmed_up_newton_steps_do_not_allocate_on_six_base_dof_or_in_the_fallback() {
    use flexbase::controller::{
        Controller, ControllerSettings, Estimator, NewtonFallback, SpatialPoseTask, Task,
    };
    use nalgebra::{DMatrix, Matrix3};
    // The 6-DoF base with the pose task (6×6 Hessian), with warm start.
    let model = common::bench_models::bench_6p7();
    let task = Task::Pose(SpatialPoseTask {
        frame: model.tool_frame().unwrap(),
        translational_stiffness: Matrix3::from_diagonal_element(1000.0),
        rotational_stiffness: Matrix3::from_diagonal_element(100.0),
        damping: DMatrix::identity(6, 6) * 10.0,
    });
    for warm_start in [false, true] {
        let settings = ControllerSettings {
            estimator: Estimator::Newton { steps: 2 },
            warm_start,
            ..Default::default()
        };
        let mut c = Controller::new(model.clone(), task.clone(), settings).unwrap();
        let theta = DVector::from_fn(7, |i, _| 0.8 * (1.3 * i as f64 + 0.4).sin());
        let theta_dot = DVector::from_element(7, 0.1);
        let mut target = c.target_at(&theta);
        target[0] += 0.05;
        assert_allocation_free(&format!("bench_6p7 Newton step (warm start {warm_start})"), || {
            black_box(c.step(&theta, &theta_dot, &target, None).unwrap());
        });
    }
    // The soft base: Newton falls back (indefinite Hessian) to the fixed point.
    let paper = flexbase::builtin::paper_model();
    let soft = paper.with_base(DMatrix::from_element(1, 1, 200.0), paper.base_damping().clone());
    let soft = soft.unwrap();
    let task = Task::Planar(flexbase::builtin::paper_task(&soft));
    let settings =
        ControllerSettings { estimator: Estimator::Newton { steps: 2 }, ..Default::default() };
    let mut c = Controller::new(soft, task, settings).unwrap();
    let theta = DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE);
    let target = c.target_at(&theta);
    let mut fallback = None;
    assert_allocation_free("Newton fallback step", || {
        let out = c.step(&theta, &theta, &target, None).unwrap();
        fallback = out.diagnostics.newton_fallback;
    });
    assert_eq!(fallback, Some(NewtonFallback::IndefiniteHessian));
}

#[path = "../examples/soak/harness.rs"]
mod soak;

/// The soak example's code path (`examples/soak`), for 2 simulated seconds on both
/// scenarios: every bound holds, nothing allocates after the warm-up, and the run does
/// move (the target oscillates).
#[test]
fn soak_harness_runs_both_scenarios_within_its_bounds() {
    for model in [soak::SoakModel::Paper, soak::SoakModel::Bench6p7] {
        let config = soak::SoakConfig { model, duration: 2.0, rate: 1000.0, warm_up: 0.2 };
        let mut calls = 0;
        let report = soak::run(&config, thread_allocations, |_, _| calls += 1).unwrap();
        assert!(report.failures.is_empty(), "{}: {:?}", model.name(), report.failures);
        assert_eq!(report.steps, 2000);
        assert_eq!(report.allocations, 0);
        assert!(calls >= 10, "progress at every tenth: {calls}");
        // Measured: 9e-13 J (paper), 1.3e-9 J (bench_6p7, from its first 0.1 s).
        assert!(report.energy_residual_max < 1e-8, "{}", report.energy_residual_max);
        assert!(report.tau_max.is_finite() && report.tau_max > 0.0);
        assert!(report.q_dot_max > 1e-3, "{}: the target moves the arm", model.name());
        assert!(!report.drift_checked, "2 s is too short for the drift check");
    }
    let bad = soak::SoakConfig { rate: 0.0, ..Default::default() };
    assert!(soak::run(&bad, thread_allocations, |_, _| {}).unwrap_err().contains("--rate"));
}

/// The soak's joint-limit bound: the first joint outside its position, velocity or effort
/// limit is found and named (the simulator does not enforce limits; the soak reports them).
#[test]
fn soak_limit_check_finds_and_names_the_first_violation() {
    use flexbase::JointLimits;
    use soak::{limit_violation, LimitKind};
    let limits =
        JointLimits { lower: Some(-1.0), upper: Some(1.0), velocity: Some(2.0), effort: Some(5.0) };
    let joints = vec![("base".to_string(), JointLimits::default()), ("elbow".to_string(), limits)];
    let (q, q_dot) = (DVector::from_row_slice(&[9.0, 0.5]), DVector::from_row_slice(&[9.0, 1.0]));
    assert_eq!(limit_violation(&joints, &q, &q_dot, &[4.0], 1), None, "the base has no limits");
    let v = limit_violation(&joints, &q, &q_dot, &[6.0], 1).unwrap();
    assert_eq!((v.joint, v.kind, v.value), (1, LimitKind::Effort, 6.0));
    let v =
        limit_violation(&joints, &q, &DVector::from_row_slice(&[0.0, -3.0]), &[0.0], 1).unwrap();
    assert_eq!((v.kind, v.value), (LimitKind::Velocity, -3.0));
    let v =
        limit_violation(&joints, &DVector::from_row_slice(&[0.0, 1.5]), &q_dot, &[0.0], 1).unwrap();
    assert_eq!(v.kind, LimitKind::Position);
    assert!(v.describe(&joints).contains("`elbow` at 1.5000"), "{}", v.describe(&joints));
}

/// The real-time API (issue 13) allocates nothing in any branch: good steps from a given
/// and from the stored target, every fault action (hold, ramp, gravity, zero, no sample,
/// recovery), overruns, the fixed-base-gravity output, the continuous fall-back of a
/// too-soft base, and the setters with their blends (a null-space potential added to a
/// controller built without one included). The script runs once to warm up, then is counted.
#[test]
fn the_realtime_api_allocates_nothing_in_any_branch() {
    use flexbase::controller::{Controller, ControllerSettings, FaultPolicy, Task, TorqueOutput};
    use nalgebra::DMatrix;
    let model = flexbase::builtin::paper_model();
    let soft =
        model.with_base(DMatrix::from_element(1, 1, 200.0), model.base_damping().clone()).unwrap();
    let hold = FaultPolicy::HoldThenGravity { hold_cycles: 3, ramp_time: 0.004 };
    let cases = [
        (model.clone(), ControllerSettings { fault_policy: hold, ..Default::default() }),
        (
            model.clone(),
            ControllerSettings { fault_policy: FaultPolicy::Zero, ..Default::default() },
        ),
        (
            model.clone(),
            ControllerSettings {
                fault_policy: hold,
                torque_output: TorqueOutput::WithoutFixedBaseGravity,
                torque_limits: Some(vec![5.0; 3]),
                torque_rate_limits: Some(vec![100.0; 3]),
                ..Default::default()
            },
        ),
        (soft, ControllerSettings { fault_policy: hold, ..Default::default() }),
    ];
    let theta0 = DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE);
    for (k, (model, settings)) in cases.into_iter().enumerate() {
        let task = Task::Planar(flexbase::builtin::paper_task(&model));
        let mut c = Controller::new(model, task, settings).unwrap();
        let target = c.target_at(&theta0);
        let mut goal = target.clone();
        goal[0] += 0.05;
        let stiffness = DMatrix::<f64>::identity(3, 3) * 800.0;
        let damping = DMatrix::<f64>::identity(3, 3) * 60.0;
        let kn = DMatrix::<f64>::identity(3, 3) * 2.0;
        let mut tau = [0.0; 3];
        let nan = [f64::NAN, 0.0, 0.0];
        // Bit a of `seen`: the fault action with discriminant a happened; bit 8: fall-back.
        let mut seen = 0u32;
        let mut script = || {
            c.reset();
            for i in 0..60 {
                // The soft base's estimate does not contract away from the initial posture.
                let theta = [theta0[0] + 0.004 * i as f64, theta0[1], theta0[2]];
                let given = (i % 3 == 0).then_some(&target[..]);
                let r = c.step_into(1e-3, &theta, &[0.1, 0.0, -0.1], given, None, &mut tau);
                if r.is_ok_and(|info| info.in_fallback) {
                    seen |= 1 << 8;
                }
            }
            c.set_task_stiffness(stiffness.as_slice(), 0.01).unwrap();
            c.set_task_damping(damping.as_slice(), 0.01).unwrap();
            c.set_nullspace(kn.as_slice(), kn.as_slice(), theta0.as_slice(), 0.01).unwrap();
            c.set_target(&goal, 0.01).unwrap();
            let still = theta0.as_slice();
            for i in 0..30 {
                let dt = if i == 5 { 0.05 } else { 1e-3 };
                black_box(c.step_into(dt, still, &[0.0; 3], None, None, &mut tau).unwrap());
            }
            for i in 0..15 {
                let r = if i % 2 == 0 {
                    c.step_without_sample(1e-3, &mut tau)
                } else {
                    c.step_into(1e-3, &nan, &[0.0; 3], None, None, &mut tau)
                };
                seen |= 1 << r.unwrap_err().info.fault_action as u32;
            }
            for _ in 0..80 {
                let r = c.step_into(1e-3, still, &[0.0; 3], None, None, &mut tau);
                seen |= 1 << r.unwrap().fault_action as u32;
            }
            assert!(c.set_task_stiffness(&[1.0, 2.0, 3.0], 0.0).is_err());
            assert!(c.set_target(&nan, 0.0).is_err());
            // The graded faults: a bad target (the law on the stored one), a bad rate (the
            // law on the differenced rate), a bad period; activation, the target at rest
            // and the firmware's gravity.
            for i in 0..6 {
                let r = match i % 3 {
                    0 => c.step_into(1e-3, still, &[0.0; 3], Some(&nan), None, &mut tau),
                    1 => c.step_into(1e-3, still, &nan, None, None, &mut tau),
                    _ => c.step_into(f64::NAN, still, &[0.0; 3], None, None, &mut tau),
                };
                seen |= 1 << r.unwrap_err().info.fault_action as u32;
            }
            c.activate(still, None).unwrap();
            c.activate(still, Some(&[0.5, 0.5, 0.5])).unwrap();
            c.set_target_at_rest(still).unwrap();
            let _ = c.set_fixed_base_gravity(&[1.0, 2.0, 3.0]);
            black_box(c.step_into(1e-3, still, &[0.0; 3], None, None, &mut tau).unwrap());
        };
        script();
        let n = count_allocations(&mut script);
        assert_eq!(n, 0, "case {k}: the real-time script allocated {n} times after warm-up");
        // none, recovering, and hold, ramp, gravity (or zero); target rejected and rate from
        // position; the soft base's fall-back.
        let graded = 1 << 6 | 1 << 7;
        let expected = if k == 1 { 0b10_0001 | 1 << 4 | graded } else { 0b10_1111 | graded };
        let expected = if k == 3 { expected | 1 << 8 } else { expected };
        assert_eq!(seen & expected, expected, "case {k}: branches seen {seen:#b}");
    }
}

/// The Panda's ready posture (rad), to three decimals.
const PANDA_READY: [f64; 7] = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];

/// The controller of a Panda 6-DoF scenario's text.
fn panda6_controller(text: &str) -> flexbase::controller::Controller {
    flexbase::scenario::ScenarioSpec::from_toml_str(text)
        .unwrap()
        .build(common::panda_mobile_6dof())
        .unwrap()
        .controller
}

/// The projected null space on the Panda's 6-DoF base (both projections, the regularised
/// branch at the stretched singularity, and switching projection between steps) steps
/// without allocating.
#[test]
fn projected_nullspace_steps_do_not_allocate() {
    use flexbase::controller::NullSpaceProjection;
    let mut c = panda6_controller(include_str!("../../../scenarios/panda6_reach_nullspace.toml"));
    let ready = PANDA_READY;
    let target = c.target_at(&DVector::from_row_slice(&ready));
    let rates = [0.1, -0.1, 0.2, 0.1, -0.2, 0.1, 0.3];
    let mut tau = [0.0; 7];
    let mut regularised = false;
    let mut script = || {
        for projection in [NullSpaceProjection::Static, NullSpaceProjection::DynamicallyConsistent]
        {
            c.set_nullspace_projection(projection, 0.01).unwrap();
            for s in [0.0, 0.5, 0.9, 1.0] {
                let theta = ready.map(|t| t * (1.0 - s));
                black_box(
                    c.step_into(1e-3, &theta, &rates, Some(&target), None, &mut tau).unwrap(),
                );
                regularised |= c.output().nullspace_regularised;
            }
        }
    };
    script();
    let n = count_allocations(&mut script);
    assert_eq!(n, 0, "projected null-space steps allocated {n} times after warm-up");
    assert!(regularised, "the singular posture must take the regularised branch");
}

/// Streamed targets: sending a sample and the real-time step that follows the stream (with
/// the acceleration feed-forward of panda6_circle, a pose target on the Panda) allocate
/// nothing.
#[test]
fn streamed_target_steps_do_not_allocate() {
    use flexbase::controller::StreamSettings;
    let mut c = panda6_controller(include_str!("../../../scenarios/panda6_circle.toml"));
    let ready = PANDA_READY;
    let mut target = c.target_at(&DVector::from_row_slice(&ready));
    let stream = c.target_stream(StreamSettings::new(7)).unwrap();
    let mut tau = [0.0; 7];
    let mut time = 0.0;
    let mut script = || {
        for k in 0..200 {
            if k % 10 == 0 {
                time += 0.01;
                target[0] += 0.001;
                stream.send(time, &target).unwrap();
            }
            black_box(c.step_into(1e-3, &ready, &[0.0; 7], None, None, &mut tau).unwrap());
        }
        black_box(c.stream_status());
    };
    script();
    let n = count_allocations(&mut script);
    assert_eq!(n, 0, "streamed steps allocated {n} times after warm-up");
}
