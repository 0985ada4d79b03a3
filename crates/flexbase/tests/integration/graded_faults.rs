//! Graded faults and the limits on the torque sent (issue 21): a bad target keeps the
//! stored one, a bad θ̇ runs the law on θ̇ differenced from θ, near-unit quaternions are
//! normalised, `activate` seeds the fault policy, the firmware's gravity cancels exactly,
//! and the rate limit holds on every command sent, per command, through faults and
//! recoveries, in both output conventions.

use flexbase::controller::{
    ControlError, Controller, ControllerSettings, FaultAction, FaultPolicy, Task, TorqueOutput,
    QUATERNION_NORM_TOLERANCE,
};
use flexbase::scenario::ScenarioSpec;
use nalgebra::DVector;

use crate::common::{panda_mobile_6dof, Rng};

const PANDA6_REACH: &str = include_str!("../../../../scenarios/panda6_reach_proposed.toml");
const DT: f64 = 1e-3;

fn panda6(settings: ControllerSettings) -> Controller {
    let s = ScenarioSpec::from_toml_str(PANDA6_REACH).unwrap().build(panda_mobile_6dof()).unwrap();
    let c = &s.controller;
    Controller::new(c.model().clone(), c.task().clone(), settings).unwrap()
}

fn ready() -> DVector<f64> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    DVector::from_row_slice(&[0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4])
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}

/// The law alone at (θ, θ̇, target), from a fresh controller (no limits, no history).
fn law(
    settings: &ControllerSettings,
    theta: &[f64],
    theta_dot: &[f64],
    target: &[f64],
) -> Vec<f64> {
    let mut c = panda6(settings.clone());
    let mut tau = vec![0.0; 7];
    c.step_into(DT, theta, theta_dot, Some(target), None, &mut tau).unwrap();
    tau
}

#[test]
fn a_bad_target_keeps_the_stored_one_and_the_law_runs() {
    let settings = ControllerSettings::default();
    let mut c = panda6(settings.clone());
    let theta = ready();
    let target = c.target_at(&theta);
    let theta_dot = [0.1, -0.05, 0.02, 0.1, 0.0, -0.1, 0.05];
    let mut tau = [0.0; 7];
    c.step_into(DT, theta.as_slice(), &theta_dot, Some(&target), None, &mut tau).unwrap();
    let expected = law(&settings, theta.as_slice(), &theta_dot, &target);
    for (bad, error) in [
        (vec![f64::NAN; 7], ControlError::NonFiniteInput { input: "target" }),
        (target[..6].to_vec(), ControlError::WrongLength { input: "target", expected: 7, got: 6 }),
    ] {
        let e =
            c.step_into(DT, theta.as_slice(), &theta_dot, Some(&bad), None, &mut tau).unwrap_err();
        assert_eq!(e.error, error);
        assert_eq!(e.info.fault_action, FaultAction::TargetRejected);
        assert_eq!(c.stored_target().unwrap(), &target[..], "the stored target is kept");
        // The law's torque on the stored target, not a hold: gravity, stiffness and damping.
        assert!(max_abs_diff(&tau, &expected) < 1e-12, "{tau:?} vs {expected:?}");
    }
    // A quaternion 1 % off unit is refused, by name and norm.
    let mut off = target.clone();
    off[3..7].iter_mut().for_each(|v| *v *= 1.01);
    let e = c.step_into(DT, theta.as_slice(), &theta_dot, Some(&off), None, &mut tau).unwrap_err();
    assert!(
        matches!(e.error, ControlError::NotUnitQuaternion { norm } if (norm - 1.01).abs() < 1e-12)
    );
    assert_eq!(e.info.fault_action, FaultAction::TargetRejected);
    assert!(e.to_string().contains("1.01"), "{e}");
    // Before any target is stored, a bad one leaves nothing to run on: the policy commands.
    let mut fresh = panda6(settings);
    let e =
        fresh.step_into(DT, theta.as_slice(), &theta_dot, Some(&off), None, &mut tau).unwrap_err();
    assert_eq!(e.info.fault_action, FaultAction::Zero);
}

#[test]
fn a_quaternion_typed_to_four_decimals_is_normalised_and_used() {
    let settings = ControllerSettings::default();
    let theta = ready() + DVector::from_row_slice(&[0.3, 0.1, -0.2, 0.15, 0.4, -0.1, 0.25]);
    let mut c = panda6(settings.clone());
    let exact = c.target_at(&theta);
    let typed: Vec<f64> = exact.iter().map(|v| (v * 1e4).round() / 1e4).collect();
    let norm = typed[3..7].iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((norm - 1.0).abs() > 1e-6 && (norm - 1.0).abs() < QUATERNION_NORM_TOLERANCE, "{norm}");
    let mut unit = typed.clone();
    unit[3..7].iter_mut().for_each(|v| *v /= norm);
    let zero = [0.0; 7];
    let mut tau = [0.0; 7];
    let info = c.step_into(DT, theta.as_slice(), &zero, Some(&typed), None, &mut tau).unwrap();
    assert!(info.target_normalised && info.fault_action == FaultAction::None);
    assert_eq!(law(&settings, theta.as_slice(), &zero, &unit), tau.to_vec());
    let q: f64 = c.stored_target().unwrap()[3..7].iter().map(|v| v * v).sum();
    assert!((q.sqrt() - 1.0).abs() < 1e-15, "the stored target is unit");
    // The setters and `step` accept it as well, normalised.
    c.set_target(&typed, 0.0).unwrap();
    assert_eq!(c.stored_target().unwrap(), &unit[..]);
    let out = c.step(&theta, &DVector::zeros(7), &typed, None).unwrap();
    assert!(out.target_normalised);
}

#[test]
fn a_bad_rate_runs_the_law_on_the_rate_differenced_from_the_angles() {
    let settings = ControllerSettings::default();
    let mut c = panda6(settings.clone());
    let target = c.target_at(&ready());
    let mut tau = [0.0; 7];
    let rate = [0.2, -0.1, 0.05, 0.3, -0.2, 0.1, 0.4];
    let mut theta = ready();
    for _ in 0..5 {
        c.step_into(DT, theta.as_slice(), &rate, Some(&target), None, &mut tau).unwrap();
        for i in 0..7 {
            theta[i] += rate[i] * DT;
        }
    }
    let nan = [f64::NAN; 7];
    let e = c.step_into(DT, theta.as_slice(), &nan, Some(&target), None, &mut tau).unwrap_err();
    assert_eq!(e.error, ControlError::NonFiniteInput { input: "theta_dot" });
    assert_eq!(e.info.fault_action, FaultAction::RateFromPosition);
    // The angles moved by rate·dt since the last cycle: the law damps that rate.
    let expected = law(&settings, theta.as_slice(), &rate, &target);
    assert!(max_abs_diff(&tau, &expected) < 1e-9, "{tau:?} vs {expected:?}");
    let damping = c.output().tau_damping.clone();
    assert!(damping.amax() > 0.1, "the damping goes on: {damping}");
    // Repeated: the estimate uses the angles of the last cycle with usable ones.
    for i in 0..7 {
        theta[i] += 2.0 * rate[i] * DT;
    }
    c.step_into(DT, theta.as_slice(), &nan, Some(&target), None, &mut tau).unwrap_err();
    let doubled: Vec<f64> = rate.iter().map(|r| 2.0 * r).collect();
    let expected = law(&settings, theta.as_slice(), &doubled, &target);
    assert!(max_abs_diff(&tau, &expected) < 1e-9);
    // A bad θ is not graded: the policy holds.
    let e = c.step_into(DT, &nan, &rate, Some(&target), None, &mut tau).unwrap_err();
    assert_eq!(e.info.fault_action, FaultAction::Hold);
}

#[test]
fn activate_seeds_the_fault_policy_and_the_rate_limit() {
    for output in [TorqueOutput::Total, TorqueOutput::WithoutFixedBaseGravity] {
        let settings = ControllerSettings {
            torque_output: output,
            torque_rate_limits: Some(vec![1000.0; 7]),
            fault_policy: FaultPolicy::HoldThenGravity { hold_cycles: 2, ramp_time: 0.01 },
            ..Default::default()
        };
        let theta = ready();
        // Without activation a fault after reset commands zero (as sent).
        let mut c = panda6(settings.clone());
        let mut tau = [1.0; 7];
        let e = c.step_without_sample(DT, &mut tau).unwrap_err();
        assert_eq!(e.info.fault_action, FaultAction::Zero);
        assert_eq!(tau, [0.0; 7]);
        // With it: the target at rest is stored, a fault holds the law at rest, then ramps
        // to gravity compensation at θ, never dropping the arm.
        let mut c = panda6(settings.clone());
        c.activate(theta.as_slice(), None).unwrap();
        assert!(c.stored_target().is_some());
        let gravity = c.output().tau_gravity.clone();
        let offset = c.output().tau_fixed_base_gravity.clone();
        assert!(gravity.amax() > 10.0);
        // (The rate limit, from the zero command libfranka starts with, takes its time.)
        for k in 0..200 {
            let e = c.step_without_sample(DT, &mut tau).unwrap_err();
            assert_ne!(e.info.fault_action, FaultAction::Zero, "cycle {k}");
        }
        let held = c.output().tau.clone();
        assert!((&held - &gravity).amax() < 1e-6, "{output:?}: {held} vs {gravity}");
        let sent_gravity = &gravity - &offset;
        assert!(max_abs_diff(&tau, sent_gravity.as_slice()) < 1e-6);
        // The first command after activation is rate-limited from the previous one given.
        let mut c = panda6(settings);
        let previous = [5.0; 7];
        c.activate(theta.as_slice(), Some(&previous)).unwrap();
        c.step_into(DT, theta.as_slice(), &[0.0; 7], None, None, &mut tau).unwrap();
        assert!(max_abs_diff(&tau, &previous) <= 1.0 + 1e-12, "{tau:?}");
    }
}

#[test]
fn the_firmware_gravity_cancels_exactly() {
    let settings = ControllerSettings {
        torque_output: TorqueOutput::WithoutFixedBaseGravity,
        ..Default::default()
    };
    let mut c = panda6(settings);
    let theta = ready();
    let target = c.target_at(&theta);
    let firmware: Vec<f64> = (0..7).map(|i| 3.0 + i as f64).collect();
    c.set_fixed_base_gravity(&firmware).unwrap();
    let mut tau = [0.0; 7];
    c.step_into(DT, theta.as_slice(), &[0.0; 7], Some(&target), None, &mut tau).unwrap();
    let total = c.output().tau.clone();
    for i in 0..7 {
        assert_eq!(tau[i], total[i] - firmware[i], "joint {i}");
    }
    // One step only: the next one computes g_m(0, θ) again.
    c.step_into(DT, theta.as_slice(), &[0.0; 7], Some(&target), None, &mut tau).unwrap();
    let computed = c.output().tau_fixed_base_gravity.clone();
    assert!(computed.amax() > 1.0 && computed.as_slice() != &firmware[..], "{computed}");
    // Refused by name: wrong length, NaN, and with the total output.
    assert!(matches!(
        c.set_fixed_base_gravity(&firmware[..6]),
        Err(ControlError::WrongLength { input: "fixed_base_gravity", .. })
    ));
    let mut nan = firmware.clone();
    nan[2] = f64::NAN;
    assert!(c.set_fixed_base_gravity(&nan).is_err());
    let mut total_output = panda6(Default::default());
    assert_eq!(
        total_output.set_fixed_base_gravity(&firmware),
        Err(ControlError::FixedBaseGravityUnused)
    );
}

/// A reach with random faults of every kind: NaN rates, NaN angles, missing samples, bad
/// targets, late periods. In both conventions every command sent differs from the one
/// before by at most rate · control_period, measured on what was written, per command.
#[test]
fn the_rate_limit_holds_on_every_command_sent_through_faults_and_recoveries() {
    for (output, policy) in [
        (TorqueOutput::WithoutFixedBaseGravity, FaultPolicy::default()),
        (TorqueOutput::Total, FaultPolicy::default()),
        (TorqueOutput::WithoutFixedBaseGravity, FaultPolicy::Zero),
    ] {
        let rate = 1000.0;
        let settings = ControllerSettings {
            torque_output: output,
            fault_policy: policy,
            torque_rate_limits: Some(vec![rate; 7]),
            recovery_time: 0.01,
            ..Default::default()
        };
        let mut c = panda6(settings);
        let mut rng = Rng::new(2101);
        let mut theta = ready();
        c.activate(theta.as_slice(), None).unwrap();
        let start = c.stored_target().unwrap().to_vec();
        let mut previous = [0.0; 7];
        let mut tau = [0.0; 7];
        let (mut faults, mut worst) = (0, 0.0_f64);
        for k in 0..3000 {
            // The target moves 10 cm in x over 1 s; the arm follows roughly.
            let mut target = start.clone();
            target[0] += 0.1 * (k as f64 / 1000.0).min(1.0);
            let theta_dot = rng.vector(7, -0.3, 0.3);
            theta += &theta_dot * DT;
            let dt = if rng.uniform(0.0, 1.0) < 0.02 { 4e-3 } else { DT };
            let roll = rng.uniform(0.0, 1.0);
            let nan = [f64::NAN; 7];
            let bad_target = [f64::NAN; 7];
            let result = if roll < 0.02 {
                c.step_into(dt, theta.as_slice(), &nan, Some(&target), None, &mut tau)
            } else if roll < 0.04 {
                c.step_into(dt, &nan, theta_dot.as_slice(), Some(&target), None, &mut tau)
            } else if roll < 0.06 {
                c.step_without_sample(dt, &mut tau)
            } else if roll < 0.07 {
                c.step_into(
                    dt,
                    theta.as_slice(),
                    theta_dot.as_slice(),
                    Some(&bad_target),
                    None,
                    &mut tau,
                )
            } else if (300..340).contains(&k) {
                // A long stall: the policy holds, ramps, and recovers.
                c.step_without_sample(dt, &mut tau)
            } else {
                c.step_into(
                    dt,
                    theta.as_slice(),
                    theta_dot.as_slice(),
                    Some(&target),
                    None,
                    &mut tau,
                )
            };
            faults += usize::from(result.is_err());
            assert!(tau.iter().all(|t| t.is_finite()));
            if k > 0 {
                let change = max_abs_diff(&tau, &previous);
                worst = worst.max(change / DT);
                assert!(
                    change <= rate * DT * (1.0 + 1e-12),
                    "{output:?} {policy:?} cycle {k}: {change}"
                );
            }
            previous = tau;
        }
        assert!(faults > 150, "{faults}");
        eprintln!("{output:?} {policy:?}: {faults} faulty cycles, largest rate {worst:.1} N·m/s");
    }
}

#[test]
fn reset_finishes_the_blends() {
    let mut c = panda6(Default::default());
    let theta = ready();
    let target = c.target_at(&theta);
    c.set_target(&target, 0.0).unwrap();
    let mut goal = target.clone();
    goal[0] += 0.05;
    c.set_target(&goal, 1.0).unwrap();
    let stiffness: Vec<f64> = (0..36).map(|k| if k % 7 == 0 { 800.0 } else { 0.0 }).collect();
    c.set_task_stiffness(&stiffness, 1.0).unwrap();
    c.reset();
    assert_eq!(c.stored_target().unwrap(), &goal[..]);
    assert!(matches!(c.task(), Task::Pose(_)));
    assert_eq!(c.task().stiffness_matrix()[(0, 0)], 800.0);
}

/// The worst case of a step: passes counted from the settings, a pass budget that fits the
/// tolerance mode's cap and refuses a fixed configuration beyond it, and activation that
/// refuses a controller whose measured worst case exceeds its control period.
#[test]
fn the_worst_case_is_bounded_by_the_pass_budget_and_checked_at_activation() {
    use flexbase::controller::{ControllerConfigError, Estimator, Iterations};
    let c = panda6(ControllerSettings::default());
    assert_eq!(c.worst_case_passes(), 4, "N = 3 and the law's pass");
    let newton = panda6(ControllerSettings {
        estimator: Estimator::Newton { steps: 2 },
        ..Default::default()
    });
    assert_eq!(newton.worst_case_passes(), 1 + 5 * 2 + 4);
    // In tolerance mode the budget lowers the cap.
    let tolerant = panda6(ControllerSettings {
        iterations: Iterations::Tolerance { tolerance: 1e-9, max_iterations: 500 },
        pass_budget: Some(20),
        ..Default::default()
    });
    assert_eq!(tolerant.worst_case_passes(), 20);
    // A fixed N beyond the budget is refused by name.
    let s = PANDA6_REACH;
    let spec = ScenarioSpec::from_toml_str(s).unwrap().build(panda_mobile_6dof()).unwrap();
    let e = Controller::new(
        spec.controller.model().clone(),
        spec.controller.task().clone(),
        ControllerSettings {
            iterations: Iterations::Fixed(30),
            pass_budget: Some(10),
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(
        matches!(e, ControllerConfigError::InvalidSetting { setting: "pass_budget", .. }),
        "{e}"
    );
    // 1000 iterations at a period of 10 µs cannot be met: activation says so.
    let mut slow = panda6(ControllerSettings {
        iterations: Iterations::Fixed(1000),
        control_period: 1e-5,
        ..Default::default()
    });
    let e = slow.activate(ready().as_slice(), None).unwrap_err();
    assert!(matches!(e, ControlError::WorstCaseTooSlow { passes: 1001, .. }), "{e}");
    assert!(e.to_string().contains("pass_budget"), "{e}");
    let mut c = panda6(ControllerSettings::default());
    c.activate(ready().as_slice(), None).unwrap();
    let worst = c.measure_worst_case();
    assert!(worst.step_seconds < 1e-3 && worst.pass_seconds > 0.0, "{worst:?}");
    eprintln!("default Panda controller, worst case here: {worst:?}");
}

/// The review's findings, fixed: the target at rest keeps the rate limit, the fault history
/// and the blends; Zero with the firmware's gravity is zero motor torque; activation works
/// with a target stream attached and for the ideal variant; `step` does not carry a
/// normalised flag over.
#[test]
fn activation_and_the_target_at_rest_keep_what_they_should() {
    use flexbase::controller::{StreamSettings, Variant};
    let rate = 1000.0;
    let settings = ControllerSettings {
        torque_output: TorqueOutput::WithoutFixedBaseGravity,
        torque_rate_limits: Some(vec![rate; 7]),
        ..Default::default()
    };
    let theta = ready();
    let mut c = panda6(settings.clone());
    c.activate(theta.as_slice(), None).unwrap();
    let mut tau = [0.0; 7];
    let moved = &theta + DVector::from_element(7, 0.05);
    for _ in 0..300 {
        c.step_into(DT, moved.as_slice(), &[0.0; 7], None, None, &mut tau).unwrap();
    }
    let before = tau;
    // A new target at rest mid-run: the next command is still within one rate step.
    c.set_target_at_rest(theta.as_slice()).unwrap();
    c.step_into(DT, moved.as_slice(), &[0.0; 7], None, None, &mut tau).unwrap();
    assert!(max_abs_diff(&tau, &before) <= rate * DT * (1.0 + 1e-12));
    // Zero with the firmware's gravity: the sent command is −g_fw once the ramp is done.
    let mut z = panda6(ControllerSettings {
        torque_output: TorqueOutput::WithoutFixedBaseGravity,
        fault_policy: FaultPolicy::Zero,
        ..Default::default()
    });
    z.activate(theta.as_slice(), None).unwrap();
    let g_fw: Vec<f64> = (0..7).map(|i| 2.0 + i as f64).collect();
    z.set_fixed_base_gravity(&g_fw).unwrap();
    let e = z.step_without_sample(DT, &mut tau).unwrap_err();
    assert_eq!(e.info.fault_action, FaultAction::Zero);
    for i in 0..7 {
        assert_eq!(tau[i], -g_fw[i], "joint {i}: zero motor torque");
    }
    // Activation with a stream attached before its first sample, and for the ideal variant.
    let mut s = panda6(Default::default());
    let _stream = s.target_stream(StreamSettings::new(7)).unwrap();
    s.activate(theta.as_slice(), None).unwrap();
    s.step_into(DT, theta.as_slice(), &[0.0; 7], None, None, &mut tau).unwrap();
    let mut ideal = panda6(ControllerSettings { variant: Variant::Ideal, ..Default::default() });
    ideal.activate(theta.as_slice(), None).unwrap();
    // `step` clears the normalised flag of an earlier step.
    let mut c = panda6(ControllerSettings::default());
    let exact = c.target_at(&(&theta + DVector::from_element(7, 0.1)));
    let typed: Vec<f64> = exact.iter().map(|v| (v * 1e4).round() / 1e4).collect();
    assert!(c.step(&theta, &DVector::zeros(7), &typed, None).unwrap().target_normalised);
    assert!(!c.step(&theta, &DVector::zeros(7), &exact, None).unwrap().target_normalised);
}

/// Finite nonsense is refused where it enters (issue 26's classes, for the setters of this
/// issue): a gain entry beyond 1e9 and a target coordinate beyond 1e6, by the setters, the
/// step (the stored target kept) and construction.
#[test]
fn absurd_gains_and_targets_are_refused_not_stepped() {
    use flexbase::controller::{ControllerConfigError, MAX_GAIN, MAX_TARGET_COORDINATE};
    let mut c = panda6(ControllerSettings::default());
    let theta = ready();
    let target = c.target_at(&theta);
    let mut k = vec![0.0; 36];
    for i in 0..6 {
        k[i * 7] = if i == 0 { 1e300 } else { 100.0 };
    }
    let e = c.set_task_stiffness(&k, 0.0).unwrap_err();
    assert!(
        matches!(e, ControllerConfigError::InvalidSetting { value, .. } if value == 1e300),
        "{e}"
    );
    assert!(c.set_task_damping(&k, 0.0).is_err());
    let mut far = target.clone();
    far[0] = 1e300;
    assert_eq!(c.set_target(&far, 0.0), Err(ControlError::TargetOutOfRange { value: 1e300 }));
    c.set_target(&target, 0.0).unwrap();
    let mut tau = [0.0; 7];
    let e = c.step_into(DT, theta.as_slice(), &[0.0; 7], Some(&far), None, &mut tau).unwrap_err();
    assert_eq!(e.info.fault_action, FaultAction::TargetRejected);
    assert!(tau.iter().all(|t| t.abs() < 1e3), "{tau:?}");
    const { assert!(MAX_GAIN == 1e9 && MAX_TARGET_COORDINATE == 1e6) };
}
