//! Hardening of the control step (issue 6): torque magnitude and rate limits (applied
//! last, flags, bit-identical within limits, validated settings, scenario keys) and the
//! documented safe output (the fault policy's torque, never NaN) on bad inputs.

use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
use flexbase::controller::{
    ControlError, Controller, ControllerConfigError, ControllerSettings, FaultPolicy, Iterations,
    Task,
};
use flexbase::scenario::{ScenarioError, ScenarioSpec, PAPER_SIM1};
use nalgebra::DVector;

use crate::common::Rng;

fn controller(settings: ControllerSettings) -> Result<Controller, ControllerConfigError> {
    let model = builtin::paper_model();
    let task = Task::Planar(builtin::paper_task(&model));
    Controller::new(model, task, settings)
}

fn theta0() -> DVector<f64> {
    DVector::from_row_slice(&PAPER_INITIAL_POSTURE)
}

/// Seeded random arm states and targets near the initial posture.
fn random_inputs(c: &mut Controller, rng: &mut Rng) -> (DVector<f64>, DVector<f64>, Vec<f64>) {
    let theta = theta0() + rng.vector(3, -0.4, 0.4);
    let theta_dot = rng.vector(3, -1.0, 1.0);
    let mut target = c.target_at(&theta0());
    target[0] += rng.uniform(-0.3, 0.3);
    target[1] += rng.uniform(-0.3, 0.3);
    target[2] += rng.uniform(-0.5, 0.5);
    (theta, theta_dot, target)
}

#[test]
fn torques_within_the_limits_pass_bit_identical() {
    let mut free = controller(ControllerSettings::default()).unwrap();
    let mut limited = controller(ControllerSettings {
        torque_limits: Some(vec![1e4; 3]),
        torque_rate_limits: Some(vec![1e9; 3]),
        ..Default::default()
    })
    .unwrap();
    let mut rng = Rng::new(61);
    for _ in 0..50 {
        let (theta, theta_dot, target) = random_inputs(&mut free, &mut rng);
        let a = free.step(&theta, &theta_dot, &target, None).unwrap().clone();
        let b = limited.step(&theta, &theta_dot, &target, None).unwrap();
        assert!(!b.saturated && b.torque_limited.iter().chain(&b.rate_limited).all(|f| !f));
        for (x, y) in a.tau.iter().zip(b.tau.iter()) {
            assert_eq!(x.to_bits(), y.to_bits(), "a torque within its limits changed");
        }
    }
}

#[test]
fn magnitude_limits_clamp_tau_only_and_flag_the_joints() {
    let limits = vec![2.0, 1.0, 0.5];
    let mut c = controller(ControllerSettings {
        torque_limits: Some(limits.clone()),
        ..Default::default()
    })
    .unwrap();
    let mut rng = Rng::new(62);
    let mut any = false;
    for _ in 0..50 {
        let (theta, theta_dot, target) = random_inputs(&mut c, &mut rng);
        let o = c.step(&theta, &theta_dot, &target, None).unwrap();
        for i in 0..3 {
            let raw = o.tau_gravity[i] + o.tau_stiffness[i] + o.tau_damping[i];
            let expected = raw.clamp(-limits[i], limits[i]);
            assert_eq!(o.tau[i].to_bits(), expected.to_bits(), "joint {i}");
            assert_eq!(o.torque_limited[i], raw.abs() > limits[i], "joint {i}");
            assert!(!o.rate_limited[i]);
        }
        assert_eq!(o.saturated, o.torque_limited.iter().any(|f| *f));
        any |= o.saturated;
    }
    assert!(any, "gravity alone exceeds these limits: some step must saturate");
}

#[test]
fn rate_limits_bound_the_change_per_period_from_the_previous_output() {
    let (rate, period) = (100.0, 1e-3); // at most 0.1 N·m per step
    let mut c = controller(ControllerSettings {
        torque_rate_limits: Some(vec![rate; 3]),
        control_period: period,
        ..Default::default()
    })
    .unwrap();
    let theta = theta0();
    let zero = DVector::zeros(3);
    let mut target = c.target_at(&theta);
    // The first step has no previous output: not rate-limited.
    let first = c.step(&theta, &zero, &target, None).unwrap().tau.clone();
    assert!(!c.output().saturated);
    target[0] += 0.3; // 30 N at the tool: a jump of several N·m
    let mut previous = first;
    for k in 0..5 {
        let o = c.step(&theta, &zero, &target, None).unwrap();
        assert!(o.saturated && o.rate_limited.iter().any(|f| *f), "step {k}");
        for i in 0..3 {
            assert!((o.tau[i] - previous[i]).abs() <= rate * period * (1.0 + 1e-12));
        }
        previous = o.tau.clone();
    }
    // After reset the next step jumps straight to the unsaturated command.
    c.reset();
    let o = c.step(&theta, &zero, &target, None).unwrap();
    assert!(!o.saturated);
    // After a failed step the default policy held the last torque, and the command goes on
    // from it within the rate limit.
    let held = o.tau.clone();
    let nan = DVector::from_element(3, f64::NAN);
    assert!(c.step(&nan, &zero, &target, None).is_err());
    assert_eq!(c.output().tau, held);
    let o = c.step(&theta, &zero, &target, None).unwrap();
    for i in 0..3 {
        assert!((o.tau[i] - held[i]).abs() <= rate * period * (1.0 + 1e-12));
    }
    // The zero policy obeys the rate limit too (libfranka refuses a jump to zero as it
    // refuses any other): the failed steps ramp the command down to zero, and good ones
    // ramp it up from there.
    let mut c = controller(ControllerSettings {
        torque_rate_limits: Some(vec![rate; 3]),
        control_period: period,
        fault_policy: FaultPolicy::Zero,
        ..Default::default()
    })
    .unwrap();
    let mut previous = c.step(&theta, &zero, &target, None).unwrap().tau.clone();
    let cycles = (previous.amax() / (rate * period)).ceil() as usize;
    for k in 0..=cycles {
        assert!(c.step(&nan, &zero, &target, None).is_err());
        let tau = c.output().tau.clone();
        for i in 0..3 {
            assert!((tau[i] - previous[i]).abs() <= rate * period * (1.0 + 1e-12), "cycle {k}");
            assert!(tau[i].abs() <= previous[i].abs(), "cycle {k}: towards zero");
        }
        previous = tau;
    }
    assert!(c.output().tau.iter().all(|t| *t == 0.0));
    let o = c.step(&theta, &zero, &target, None).unwrap();
    assert!(o.tau.iter().all(|t| t.abs() <= rate * period * (1.0 + 1e-12)));
}

#[test]
fn bad_limit_settings_are_typed_errors_naming_the_setting() {
    for (setting, limits, good_len) in [
        ("torque_limits", vec![1.0, 2.0], false),
        ("torque_limits", vec![1.0, -2.0, 3.0], true),
        ("torque_limits", vec![1.0, 0.0, 3.0], true),
        ("torque_limits", vec![f64::NAN, 1.0, 1.0], true),
        ("torque_rate_limits", vec![1.0, 1.0, f64::INFINITY], true),
        ("torque_rate_limits", vec![1.0; 4], false),
    ] {
        let mut settings = ControllerSettings::default();
        if setting == "torque_limits" {
            settings.torque_limits = Some(limits.clone());
        } else {
            settings.torque_rate_limits = Some(limits.clone());
        }
        let e = controller(settings).unwrap_err();
        match &e {
            ControllerConfigError::WrongLimitLength { setting: s, expected: 3, got } => {
                assert!(!good_len && *s == setting && *got == limits.len())
            }
            ControllerConfigError::InvalidLimit { setting: s, .. } => {
                assert!(good_len && *s == setting)
            }
            other => panic!("{setting} {limits:?}: unexpected {other:?}"),
        }
        assert!(e.to_string().contains(setting), "{e}");
    }
    for period in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        let e = controller(ControllerSettings { control_period: period, ..Default::default() })
            .unwrap_err();
        assert!(e.to_string().contains("control_period"), "{e}");
    }
}

#[test]
fn scenario_keys_set_the_limits_and_bad_values_name_them() {
    let with =
        |extra: &str| PAPER_SIM1.replace("iterations = 3\n", &format!("iterations = 3\n{extra}\n"));
    let text = with("torque_limits = [50.0, 40.0, 30.0]\ntorque_rate_limits = [1e3, 1e3, 1e3]");
    let spec = ScenarioSpec::from_toml_str(&text).unwrap();
    let s = spec.build(builtin::paper_model()).unwrap();
    let settings = s.controller.settings();
    assert_eq!(settings.torque_limits.as_deref(), Some(&[50.0, 40.0, 30.0][..]));
    assert_eq!(settings.torque_rate_limits.as_deref(), Some(&[1e3; 3][..]));
    assert_eq!(settings.control_period, 1e-3);
    for (extra, fragment) in [
        ("torque_limits = [50.0, -1.0, 30.0]", "torque_limits[1]"),
        ("torque_limits = [50.0, nan, 30.0]", "torque_limits[1]"),
        ("torque_rate_limits = [1.0, 2.0]", "torque_rate_limits"),
        ("control_period = 0.0", "control_period"),
    ] {
        let spec = ScenarioSpec::from_toml_str(&with(extra)).unwrap();
        let Err(e) = spec.build(builtin::paper_model()) else { panic!("{extra}: accepted") };
        assert!(matches!(e, ScenarioError::Controller(_)), "{extra}: {e}");
        assert!(e.to_string().contains(fragment), "{extra}: {e}");
    }
}

/// Which input is bad, then θ, θ̇ and the target.
type Case = (&'static str, DVector<f64>, DVector<f64>, Vec<f64>);

/// The documented safe output: every bad θ, θ̇ or target gives a typed error and the fault
/// policy's torque (never NaN), right after a good step with non-zero torques: the held
/// last torque by default, exactly zero with [`FaultPolicy::Zero`]; the law's parts are zero.
#[test]
fn bad_inputs_give_a_typed_error_and_the_fault_policy_torque() {
    bad_inputs_with(FaultPolicy::default());
    bad_inputs_with(FaultPolicy::Zero);
}

fn bad_inputs_with(fault_policy: FaultPolicy) {
    let mut c = controller(ControllerSettings {
        iterations: Iterations::Fixed(3),
        torque_limits: Some(vec![100.0; 3]),
        fault_policy,
        ..Default::default()
    })
    .unwrap();
    let theta = theta0();
    let theta_dot = DVector::from_row_slice(&[0.1, -0.2, 0.3]);
    let target = c.target_at(&theta);
    let bad_values = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY];
    let mut cases: Vec<Case> = Vec::new();
    for &bad in &bad_values {
        for i in 0..3 {
            let mut t = theta.clone();
            t[i] = bad;
            cases.push(("theta", t, theta_dot.clone(), target.clone()));
            let mut td = theta_dot.clone();
            td[i] = bad;
            cases.push(("theta_dot", theta.clone(), td, target.clone()));
            let mut g = target.clone();
            g[i] = bad;
            cases.push(("target", theta.clone(), theta_dot.clone(), g));
        }
    }
    for len in [0, 2, 4] {
        let v = DVector::from_element(len, 0.1);
        cases.push(("theta", v.clone(), theta_dot.clone(), target.clone()));
        cases.push(("theta_dot", theta.clone(), v.clone(), target.clone()));
        cases.push(("target", theta.clone(), theta_dot.clone(), v.as_slice().to_vec()));
    }
    for (input, t, td, g) in &cases {
        c.reset();
        let good = c.step(&theta, &theta_dot, &target, None).unwrap().tau.clone();
        assert!(good.iter().any(|v| *v != 0.0));
        let e = c.step(t, td, g, None).unwrap_err();
        match e {
            ControlError::WrongLength { input: i, .. }
            | ControlError::NonFiniteInput { input: i } => {
                assert_eq!(i, *input, "{e}")
            }
            other => panic!("{input}: unexpected {other:?}"),
        }
        let o = c.output();
        for v in [&o.tau_gravity, &o.tau_stiffness, &o.tau_damping] {
            assert!(v.iter().all(|x| *x == 0.0), "{input}: law parts not zero after {e}");
        }
        match fault_policy {
            FaultPolicy::Zero => {
                assert!(o.tau.iter().all(|x| *x == 0.0), "{input}: not zero after {e}")
            }
            _ => assert_eq!(o.tau, good, "{input}: the last good torque is not held after {e}"),
        }
        assert!(!o.saturated);
    }
}

// ---------------------------------------------------------------------------------------
// Near-singular task Jacobians (issue 6).
//
// The law τ = g_m(x̄, θ) − J_mᵀ F − J_mᵀ D_d J_m θ̇ (F the task force, (∂V_c/∂θ)ᵀ = J_mᵀ F)
// uses J_mᵀ only, never a (pseudo-)inverse, so with σ = σ_max(J_m):
//
//   |τ| ≤ |g| + σ (|F| + ‖D_d‖ σ |θ̇|),
//
// with |F| = |K_d e| for the planar task and |F| ≤ √((‖K_t‖|Δp|)² + (√2 ‖K_o‖ |2ε|)²) for
// the pose task (the moment is 2(ηK_oε + ε × K_oε) and η + |ε| ≤ √2). σ is bounded by
// the arm's reach, so the torque stays bounded through a singular posture, where the
// margin (smallest pivot of J_m J_mᵀ over its largest diagonal entry) goes to 0.

use flexbase::controller::{TaskEvaluation, TaskPotential};
use flexbase::{forward_kinematics, frame_jacobian, Data};
use nalgebra::DMatrix;

fn spectral_norm(a: &DMatrix<f64>) -> f64 {
    a.clone().singular_values().max()
}

/// The right-hand side of the torque bound at the controller's last step, and σ_max(J_m).
fn law_bound(
    c: &Controller,
    theta: &DVector<f64>,
    theta_dot: &DVector<f64>,
    target: &[f64],
) -> (f64, f64) {
    let model = c.model();
    let (m, n) = (model.base_dof(), model.arm_dof());
    let out = c.output();
    let mut q = DVector::zeros(m + n);
    q.rows_mut(0, m).copy_from(&out.base_estimate);
    q.rows_mut(m, n).copy_from(theta);
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    frame_jacobian(model, &mut data, c.task_frame());
    let mut eval = TaskEvaluation::new(c.task().dim(), m + n);
    c.task().evaluate(&data, target, &mut eval);
    let sigma = spectral_norm(&eval.jacobian.columns(m, n).clone_owned());
    let k = c.task().stiffness_matrix();
    let e = &out.task_error;
    let force = match c.task() {
        Task::Pose(_) => {
            let kt = spectral_norm(&k.view((0, 0), (3, 3)).clone_owned());
            let ko = spectral_norm(&k.view((3, 3), (3, 3)).clone_owned());
            (kt * e.rows(0, 3).norm()).hypot(std::f64::consts::SQRT_2 * ko * e.rows(3, 3).norm())
        }
        _ => (&k * e).norm(),
    };
    let damping = spectral_norm(c.task().damping());
    (out.tau_gravity.norm() + sigma * (force + damping * sigma * theta_dot.norm()), sigma)
}

/// One step at (θ, θ̇): the torque is finite and within the bound, the estimate finite.
/// Returns (margin, singular flag, |τ|, bound).
#[track_caller]
fn step_within_bound(
    c: &mut Controller,
    theta: &DVector<f64>,
    theta_dot: &DVector<f64>,
    target: &[f64],
) -> (f64, bool, f64, f64) {
    let out = c.step(theta, theta_dot, target, None).unwrap();
    let (tau, d) = (out.tau.norm(), out.diagnostics);
    assert!(out.tau.iter().chain(out.base_estimate.iter()).all(|v| v.is_finite()));
    let (bound, _) = law_bound(c, theta, theta_dot, target);
    assert!(
        tau <= bound * (1.0 + 1e-12) + 1e-12,
        "|τ| = {tau} above the bound {bound} at θ = {theta:?}"
    );
    (d.jacobian_margin, d.singular_jacobian, tau, bound)
}

/// The planar arm through the stretched posture θ₂ = θ₃ = 0 (det J_m = l₁l₂ sin θ₂): the
/// margin falls as θ₂² to 0 (flagged), and the torque stays within its bound.
#[test]
fn planar_arm_through_the_stretched_singularity_keeps_torques_bounded() {
    let mut c = controller(ControllerSettings::default()).unwrap();
    let theta_dot = DVector::from_row_slice(&[0.3, -0.8, 0.5]);
    let at = |t2: f64| DVector::from_row_slice(&[-0.6, t2, 0.0]);
    // A target near the stretched posture, with an error, so the stiffness term acts.
    let mut target = c.target_at(&at(0.3));
    target[0] += 0.1;
    target[1] -= 0.05;
    let mut margins = Vec::new();
    let mut bounds = Vec::new();
    for k in -20..=20 {
        let t2 = 0.02 * k as f64;
        let (margin, singular, tau, bound) =
            step_within_bound(&mut c, &at(t2), &theta_dot, &target);
        margins.push((t2, margin, singular));
        bounds.push((tau, bound));
    }
    let (_, m0, flagged) = margins[20];
    assert!(m0 < 1e-14 && flagged, "θ₂ = 0: margin {m0:e}, flagged {flagged}");
    for &(t2, margin, singular) in &margins {
        if t2.abs() >= 0.02 {
            assert!(!singular, "θ₂ = {t2}: flagged with margin {margin:e}");
            assert!(margin > 1e-6, "θ₂ = {t2}: margin {margin:e}");
        }
    }
    // margin ∝ θ₂² near the singularity, falling monotonically towards it.
    let (m1, m2) = (margins[21].1, margins[22].1);
    assert!((m2 / m1 - 4.0).abs() < 0.2, "margin ratio θ₂ = 0.04 vs 0.02: {}", m2 / m1);
    for k in 20..40 {
        assert!(margins[k].1 < margins[k + 1].1, "margin not monotone at θ₂ = {}", margins[k].0);
        assert!(margins[20 - (k - 20)].1 < margins[20 - (k - 20) - 1].1);
    }
    // Nothing peaks at the singularity: the bound there is no larger than at the path's
    // ends (it is a smooth function of the state), and so is the torque.
    let ends = bounds[0].1.max(bounds[40].1);
    assert!(bounds[20].1 <= 1.2 * ends, "bound {} at θ₂ = 0 vs {ends} at the ends", bounds[20].1);
    assert!(bounds[20].0 <= ends, "|τ| {} at θ₂ = 0", bounds[20].0);
}

/// A closed loop pulled into the singularity: the target is out of reach (1.6 m along +x
/// from the arm's shoulder, reach 1.2 m), so the arm stretches towards it and θ₂ goes to
/// 0 and through it. Torques stay within the bound at every step, the base estimate stays
/// finite and within the plant's deflection, and the margin reaches ~0 (4.7e-9 measured;
/// flagged with a threshold of 1e-4).
#[test]
fn a_closed_loop_stretched_towards_an_unreachable_target_stays_bounded() {
    use flexbase::sim::{Inputs, Shape, Signal, Simulation, SimulationSettings};
    let model = builtin::paper_model();
    let settings = ControllerSettings { singularity_threshold: 1e-4, ..Default::default() };
    let mut c = controller(settings).unwrap();
    let start = c.target_at(&theta0());
    let goal = [1.6, 1.0, 0.0]; // x, y (m), angle (rad): the arm pointing along +x
    let inputs = Inputs {
        target: Signal {
            offset: start.clone(),
            amplitude: goal.iter().zip(&start).map(|(g, s)| g - s).collect(),
            shape: Shape::Ramp { start: 0.0, duration: 1.0 },
            quadrature: Vec::new(),
            waypoints: Vec::new(),
        },
        wrench: Signal::constant(vec![0.0; 6]),
        wrench_frame: model.tool_frame().unwrap(),
    };
    let sim_settings =
        SimulationSettings { duration: 4.0, record_every: 1000, ..Default::default() };
    let mut q0 = DVector::zeros(4);
    q0.rows_mut(1, 3).copy_from(&theta0());
    let mut sim =
        Simulation::new(model, c.clone(), inputs.clone(), sim_settings, q0, DVector::zeros(4))
            .unwrap();
    let (mut margin_min, mut flagged, mut theta2_signs) = (f64::INFINITY, 0usize, (false, false));
    let mut target = vec![0.0; 3];
    let mut rate = vec![0.0; 3];
    let (mut estimate_max, mut base_max, mut final_gap) = (0.0_f64, 0.0_f64, 0.0);
    while sim.steps_done() < sim.total_steps() {
        sim.step().unwrap();
        let (q, q_dot) = (sim.q().clone(), sim.q_dot().clone());
        let theta = q.rows(1, 3).clone_owned();
        let theta_dot = q_dot.rows(1, 3).clone_owned();
        inputs.target.eval(sim.time(), &mut target, &mut rate);
        // The same controller state at the same inputs (continuous control is memoryless).
        let (margin, singular, _, _) = step_within_bound(&mut c, &theta, &theta_dot, &target);
        let out = sim.controller().output();
        assert_eq!(out.tau, c.output().tau, "the replayed step equals the simulation's");
        assert!(out.base_estimate[0].is_finite());
        estimate_max = estimate_max.max(out.base_estimate[0].abs());
        base_max = base_max.max(q[0].abs());
        final_gap = (out.base_estimate[0] - q[0]).abs();
        margin_min = margin_min.min(margin);
        flagged += usize::from(singular);
        theta2_signs.0 |= theta[1] > 0.0;
        theta2_signs.1 |= theta[1] < 0.0;
    }
    assert!(margin_min < 1e-5, "the arm reaches the stretched posture: margin {margin_min:e}");
    assert!(flagged > 0, "the singularity is flagged (threshold 1e-4)");
    assert!(theta2_signs.0 && theta2_signs.1, "θ₂ passes through 0: {theta2_signs:?}");
    // The quasi-static estimate never runs away near the singularity: it stays within the
    // deflection the plant really reached (measured: 7.1e-3 vs 1.7e-2 rad; the arm is
    // still creeping towards the stretched equilibrium at 4 s, gap 4.5e-3 rad).
    assert!(estimate_max <= base_max, "estimate {estimate_max:e} vs plant {base_max:e}");
    assert!(final_gap < 1e-2, "{final_gap:e}");
}

/// bench_6p7 through a wrist-type singularity: with θ₄ = θ₆ = 0 the axes of joints 3, 5
/// and 7 line up (three equal Jacobian columns, rank 5 < 6 for the pose task).
#[test]
fn bench_6p7_through_a_wrist_singularity_keeps_torques_bounded() {
    use flexbase::controller::SpatialPoseTask;
    use nalgebra::Matrix3;
    let model = crate::common::bench_models::bench_6p7();
    let task = Task::Pose(SpatialPoseTask {
        frame: model.tool_frame().unwrap(),
        translational_stiffness: Matrix3::from_diagonal_element(1000.0),
        rotational_stiffness: Matrix3::from_diagonal_element(100.0),
        damping: DMatrix::from_diagonal(&DVector::from_row_slice(&[
            60.0, 60.0, 60.0, 6.0, 6.0, 6.0,
        ])),
    });
    let settings = ControllerSettings { iterations: Iterations::Fixed(5), ..Default::default() };
    let mut c = Controller::new(model, task, settings).unwrap();
    let regular = [0.3, 0.8, 0.1, -0.7, -0.5, 0.5, 0.7];
    let at = |s: f64| {
        let mut t = DVector::from_row_slice(&regular);
        t[3] = s;
        t[5] = s;
        t
    };
    let mut target = c.target_at(&at(0.4));
    target[0] += 0.05;
    target[2] -= 0.03;
    let theta_dot = DVector::from_row_slice(&[0.2, -0.1, 0.3, 0.5, -0.2, 0.5, 0.1]);
    let mut margins = Vec::new();
    for k in -10..=10 {
        let s = 0.04 * k as f64;
        let (margin, singular, _, _) = step_within_bound(&mut c, &at(s), &theta_dot, &target);
        margins.push((s, margin, singular));
    }
    let (_, m0, flagged) = margins[10];
    assert!(m0 < 1e-14 && flagged, "θ₄ = θ₆ = 0: margin {m0:e}, flagged {flagged}");
    for &(s, margin, singular) in &margins {
        if s.abs() > 0.03 {
            assert!(!singular && margin > 1e-8, "s = {s}: margin {margin:e}, flagged {singular}");
        }
    }
    assert!(margins[11].1 < margins[12].1 && margins[9].1 < margins[8].1);
    // The fully stretched arm (θ = 0: all z axes on one line) is far more singular, still
    // with bounded torques.
    let (margin, singular, _, _) =
        step_within_bound(&mut c, &DVector::zeros(7), &theta_dot, &target);
    assert!(margin < 1e-14 && singular);
}

// ---- Issue 15 (hardening, round two): crashes, hangs, blow-ups and silent accepts ----

/// `PAPER_SIM1` with `from` replaced by `to` (which must occur).
fn sim1_with(from: &str, to: &str) -> String {
    assert!(PAPER_SIM1.contains(from), "`{from}` not in paper_sim1");
    PAPER_SIM1.replacen(from, to, 1)
}

/// The build error of a scenario text, as `(key path, message)`.
#[track_caller]
fn scenario_error(text: &str) -> (String, String) {
    let spec = ScenarioSpec::from_toml_str(text).expect("parses");
    match spec.build(builtin::paper_model()) {
        Err(ScenarioError::Invalid { path, message }) => (path, message),
        Err(ScenarioError::Model { path, cause }) => (path, cause.to_string()),
        Err(other) => panic!("expected an invalid key, got {other:?}"),
        Ok(_) => panic!("accepted"),
    }
}

/// A TOML chain model: `world` and `links` links after it, each joint fixed except the
/// first `movable`.
fn chain_model(links: usize, movable: usize) -> String {
    let mut s = String::from("name = \"chain\"\n[[links]]\nname = \"world\"\n");
    for i in 0..links {
        s += &format!("[[links]]\nname = \"l{i}\"\nmass = 0.1\ncom = [0.01, 0.0, 0.0]\n");
    }
    for i in 0..links {
        let parent = if i == 0 { "world".to_string() } else { format!("l{}", i - 1) };
        let kind = if i < movable { "revolute" } else { "fixed" };
        s += &format!(
            "[[joints]]\nname = \"j{i}\"\ntype = \"{kind}\"\nparent = \"{parent}\"\nchild = \
             \"l{i}\"\norigin = {{ xyz = [0.01, 0.0, 0.0] }}\n"
        );
        if i < movable {
            s += "axis = [0.0, 0.0, 1.0]\n";
        }
    }
    s
}

#[test]
fn a_10000_link_chain_does_not_overflow_the_stack() {
    // The recursive walk overflowed the main thread's stack here (abort, exit 134).
    let model = flexbase::io::model_from_toml_str(&chain_model(10_000, 3)).unwrap();
    assert_eq!(model.dof(), 3);
    // The whole chain's mass ends in the last movable body: 9,998 links of 0.1 kg.
    let mass: f64 = model.bodies().iter().map(|b| b.mass).sum();
    assert!((mass - 1000.0).abs() < 1e-9, "{mass}");
    // The last link's frame sits 10,000 × 1 cm out along the chain (all angles zero).
    let mut data = flexbase::data::Data::new(&model);
    let q = DVector::zeros(3);
    flexbase::kinematics::forward_kinematics(&model, &mut data, &q);
    let last = model.frame_index("l9999").unwrap();
    let p = data.frame_positions()[last];
    assert!((p.x - 100.0).abs() < 1e-9 && p.y.abs() < 1e-9, "{p}");
}

#[test]
fn a_model_with_more_than_1000_dof_is_refused() {
    let err = flexbase::io::model_from_toml_str(&chain_model(1001, 1001)).unwrap_err();
    assert_eq!(
        err.to_string(),
        "the model has 1001 revolute or prismatic joints; at most 1000 are accepted"
    );
}

#[test]
fn urdf_with_20000_nested_elements_is_an_error_not_a_stack_overflow() {
    let d = 20_000;
    let urdf = format!("<robot name=\"r\">{}{}</robot>", "<a>".repeat(d), "</a>".repeat(d));
    let err = flexbase::io::spec_from_urdf_str(&urdf).unwrap_err().to_string();
    assert!(err.contains("nested 20001 deep") && err.contains("at most 100"), "{err}");
}

#[test]
fn urdf_nesting_depth_skips_comments_declarations_and_quoted_brackets() {
    use flexbase::io::urdf::xml_nesting_depth;
    let xml = "<?xml version=\"1.0\"?><!-- <a><b><c> --><!DOCTYPE r><r a=\"x>y\"><l/>\
               <m><![CDATA[<x><y>]]></m></r>";
    assert_eq!(xml_nesting_depth(xml), 2);
    assert_eq!(xml_nesting_depth("<a><b></b><c><d/></c></a>"), 2);
}

#[test]
fn urdf_mimic_joint_is_refused_by_name() {
    let urdf = r#"<robot name="r"><link name="world"/>
      <joint name="a" type="revolute"><parent link="world"/><child link="l1"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="l1"><inertial><mass value="1"/>
        <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
      <joint name="b" type="revolute"><parent link="l1"/><child link="l2"/><mimic joint="a"/>
        <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <link name="l2"><inertial><mass value="1"/>
        <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
    </robot>"#;
    let err = flexbase::io::spec_from_urdf_str(urdf).unwrap_err().to_string();
    assert!(err.contains("joint[b].mimic") && err.contains("mimics joint `a`"), "{err}");
    // Without the mimic element the same file loads, with both joints.
    let plain = urdf.replace("<mimic joint=\"a\"/>", "");
    assert_eq!(flexbase::io::model_from_urdf_str(&plain, None).unwrap().dof(), 2);
}

#[test]
fn sweep_value_with_50000_nested_brackets_is_refused() {
    let value = format!("{}1{}", "[".repeat(50_000), "]".repeat(50_000));
    let err = flexbase::sweep::parse_value(&value).unwrap_err();
    assert_eq!(err, "brackets nested 50000 deep; at most 8 levels are accepted");
    let deep_ok = format!("{}1{}", "[".repeat(8), "]".repeat(8));
    assert!(flexbase::sweep::parse_value(&deep_ok).is_ok());
}

#[test]
fn a_1000_by_1000_sweep_grid_is_refused_before_anything_is_built() {
    use flexbase::sweep::{Sweep, SweepAxis, SweepError};
    let values = (0..1000).map(|i| i.to_string()).collect::<Vec<_>>().join(",");
    let axes = vec![
        SweepAxis::parse(&format!("plant.base_stiffness_scale={values}")).unwrap(),
        SweepAxis::parse(&format!("simulation.duration={values}")).unwrap(),
    ];
    let err = Sweep::new(PAPER_SIM1, axes).unwrap_err();
    assert_eq!(err, SweepError::TooManyPoints { points: 1_000_000, limit: 10_000 });
    // 70 axes of 2 values: the product overflows u64 and is reported saturated.
    let axes = (0..70)
        .map(|i| SweepAxis { key: format!("k{i}"), values: vec![1.into(), 2.into()] })
        .collect();
    assert!(matches!(
        Sweep::new(PAPER_SIM1, axes),
        Err(SweepError::TooManyPoints { points, .. }) if points == 1u128 << 70
    ));
}

#[test]
fn a_duration_of_49999_s_is_refused_before_reserving_13_gb() {
    let (path, message) = scenario_error(&sim1_with("duration = 30.0", "duration = 49999.0"));
    assert_eq!(path, "simulation.duration");
    assert!(
        message.contains("49999001 rows × 37 columns") && message.contains("1 GiB"),
        "{message}"
    );
    // Recording every 100th step fits.
    let text = sim1_with("duration = 30.0", "duration = 49999.0\nrecord_every = 100");
    assert!(ScenarioSpec::from_toml_str(&text).unwrap().build(builtin::paper_model()).is_ok());
}

#[test]
fn control_rate_above_one_sample_per_step_is_refused() {
    for rate in ["1e308", "1001.0"] {
        let text = sim1_with(
            "control = \"continuous\"",
            &format!("control = \"sampled\"\ncontrol_rate = {rate}"),
        );
        let (path, message) = scenario_error(&text);
        assert_eq!(path, "simulation.control_rate");
        assert!(message.contains("faster than one sample per integrator step"), "{message}");
    }
    // Exactly one sample per 1 ms step, and slower, are accepted.
    for rate in ["1000.0", "250.0"] {
        let text = sim1_with(
            "control = \"continuous\"",
            &format!("control = \"sampled\"\ncontrol_rate = {rate}"),
        );
        assert!(ScenarioSpec::from_toml_str(&text).unwrap().build(builtin::paper_model()).is_ok());
    }
    // The library refuses it too, for callers that build settings themselves.
    let s = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap().build(builtin::paper_model()).unwrap();
    let mut settings = s.settings.clone();
    settings.control = flexbase::sim::ControlMode::Sampled { rate: 1e308 };
    let err =
        flexbase::sim::Simulation::new(s.plant, s.controller, s.inputs, settings, s.q0, s.q_dot0)
            .err()
            .expect("refused");
    assert!(err.to_string().contains("control rate: 1e308 Hz"), "{err}");
}

#[test]
fn an_oscillation_period_of_1e_300_is_refused() {
    let text =
        sim1_with("shape = \"prefiltered_step\"", "shape = \"oscillation\"\nperiod = 1e-300");
    let (path, message) = scenario_error(&text);
    assert_eq!(path, "target.period");
    assert!(message.contains("shorter than two integrator steps"), "{message}");
}

#[test]
fn settings_that_another_setting_switches_off_are_refused() {
    let cases = [
        ("iterations = 3", "iterations = 3\nmax_iterations = 10", "controller.max_iterations"),
        (
            "control = \"continuous\"",
            "control = \"continuous\"\ncontrol_rate = 500.0",
            "simulation.control_rate",
        ),
        (
            "task = \"planar\"",
            "task = \"position\"\nplane = { u = [1.0, 0.0, 0.0] }",
            "controller.plane",
        ),
        ("shape = \"prefiltered_step\"", "shape = \"constant\"", "target.start"),
        (
            "shape = \"prefiltered_step\"",
            "shape = \"prefiltered_step\"\nduration = 2.0",
            "target.duration",
        ),
    ];
    for (from, to, key) in cases {
        let (path, message) = scenario_error(&sim1_with(from, to));
        assert_eq!(path, key, "{message}");
        assert!(
            message.contains("needs") || message.contains("only") || message.contains("no "),
            "{message}"
        );
    }
}

#[test]
fn masses_beyond_1e9_kg_are_refused_by_link() {
    let model = include_str!("../../../../models/paper_planar.toml").replacen(
        "mass = 5.0",
        "mass = 1e308",
        1,
    );
    let err = flexbase::io::model_from_toml_str(&model).unwrap_err().to_string();
    assert_eq!(err, "the mass of link `link1` (kg) is 1e308, beyond the accepted magnitude 1e9");
    let (path, message) = scenario_error(&sim1_with(
        "[initial]",
        "[plant]\narm_masses = [1e308, 5.0, 2.5]\n\n[initial]",
    ));
    assert_eq!(path, "plant.arm_masses");
    assert!(message.contains("joint `joint1`") && message.contains("1e308"), "{message}");
}

#[test]
fn zero_arm_masses_are_refused_naming_the_key_and_the_joint() {
    let (path, message) = scenario_error(&sim1_with(
        "[initial]",
        "[plant]\narm_masses = [0.0, 0.0, 0.0]\n\n[initial]",
    ));
    assert_eq!(path, "plant.arm_masses");
    assert!(message.contains("singular at joint `joint1`"), "{message}");
}

#[test]
fn a_target_of_1e154_is_refused_by_key() {
    let (path, message) =
        scenario_error(&sim1_with("amplitude = [0.5, 0.0, 0.0]", "amplitude = [1e154, 0.0, 0.0]"));
    assert_eq!(path, "target.amplitude");
    assert!(message.contains("1e154") && message.contains("1e6"), "{message}");
}

#[test]
fn a_toml_error_in_a_non_toml_file_quotes_nothing_of_it() {
    let mut spec = flexbase::builtin::paper_spec();
    let secret = "root:x:0:0:root:/root:/bin/bash";
    let err = flexbase::io::apply_overlay(&mut spec, secret).unwrap_err().to_string();
    assert!(!err.contains("/root"), "{err}");
    assert!(err.contains("not valid TOML at line 1, column 32"), "{err}");
    // A TOML file with a schema error keeps its quote, cut at 120 characters.
    let long = format!("gravity = [0.0, 0.0, -9.81]\nbogus = \"{}\"", "x".repeat(500));
    let err = flexbase::io::apply_overlay(&mut spec, &long).unwrap_err().to_string();
    assert!(err.contains("unknown field `bogus`"), "{err}");
    let quote = err.lines().find(|l| l.starts_with("2 | ")).expect("the line is quoted");
    assert_eq!(quote.chars().count(), flexbase::io::MAX_QUOTED_CHARS + 1, "{quote}");
    assert!(quote.ends_with('…'), "{quote}");
}
