//! Hardening of the control step (issue 6): torque magnitude and rate limits (applied
//! last, flags, bit-identical within limits, validated settings, scenario keys) and the
//! documented safe output (zero torque, never NaN) on bad inputs.

use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
use flexbase::controller::{
    ControlError, Controller, ControllerConfigError, ControllerSettings, Iterations, Task,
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
    // After a failed step the output was zero, and the command ramps up from zero.
    let nan = DVector::from_element(3, f64::NAN);
    assert!(c.step(&nan, &zero, &target, None).is_err());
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

/// The documented safe output: every bad θ, θ̇ or target gives a typed error and exactly
/// zero torques (never NaN), even right after a good step with non-zero torques.
#[test]
fn bad_inputs_give_a_typed_error_and_zero_torque() {
    let mut c = controller(ControllerSettings {
        iterations: Iterations::Fixed(3),
        torque_limits: Some(vec![100.0; 3]),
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
        let good = c.step(&theta, &theta_dot, &target, None).unwrap();
        assert!(good.tau.iter().any(|v| *v != 0.0));
        let e = c.step(t, td, g, None).unwrap_err();
        match e {
            ControlError::WrongLength { input: i, .. }
            | ControlError::NonFiniteInput { input: i } => {
                assert_eq!(i, *input, "{e}")
            }
            other => panic!("{input}: unexpected {other:?}"),
        }
        let o = c.output();
        for v in [&o.tau, &o.tau_gravity, &o.tau_stiffness, &o.tau_damping] {
            assert!(v.iter().all(|x| *x == 0.0), "{input}: torques not zero after {e}");
        }
        assert!(!o.saturated);
    }
}
