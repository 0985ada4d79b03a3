//! The real-time API (issue 13): `step_into` against `step`, the fault policy (hold, ramp,
//! gravity, zero, recovery), overruns, the continuous fall-back near the contraction
//! threshold, the fixed-base-gravity output convention, and the in-place setters with their
//! blends.

use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
use flexbase::controller::{
    ControlError, Controller, ControllerConfigError, ControllerSettings, FaultAction, FaultPolicy,
    Iterations, Task, TorqueOutput,
};
use flexbase::scenario::ScenarioSpec;
use flexbase::{forward_kinematics, gravity_torques, Data, Model};
use nalgebra::{DMatrix, DVector};

use crate::common::{bench_models, panda_mobile_6dof, Rng};

const PANDA6_REACH: &str = include_str!("../../../../scenarios/panda6_reach_proposed.toml");
const DT: f64 = 1e-3;

fn paper(settings: ControllerSettings) -> Controller {
    let model = builtin::paper_model();
    let task = Task::Planar(builtin::paper_task(&model));
    Controller::new(model, task, settings).unwrap()
}

/// The Panda on its 6-DoF base with the panda6 reach scenario's pose task and `settings`.
fn panda6(settings: ControllerSettings) -> Controller {
    let s = ScenarioSpec::from_toml_str(PANDA6_REACH).unwrap().build(panda_mobile_6dof()).unwrap();
    let c = &s.controller;
    let settings = ControllerSettings { nullspace: c.settings().nullspace.clone(), ..settings };
    Controller::new(c.model().clone(), c.task().clone(), settings).unwrap()
}

fn theta0() -> DVector<f64> {
    DVector::from_row_slice(&PAPER_INITIAL_POSTURE)
}

fn panda_ready() -> DVector<f64> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    DVector::from_row_slice(&[0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4])
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0_f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn step_into_equals_step_bit_for_bit() {
    let mut rng = Rng::new(1301);
    for (mut a, mut b, posture) in [
        (paper(Default::default()), paper(Default::default()), theta0()),
        (panda6(Default::default()), panda6(Default::default()), panda_ready()),
    ] {
        let n = posture.len();
        let target = a.target_at(&posture);
        let mut tau = vec![0.0; n];
        for k in 0..40 {
            let theta = &posture + rng.vector(n, -0.2, 0.2);
            let theta_dot = rng.vector(n, -0.5, 0.5);
            let reference = a.step(&theta, &theta_dot, &target, None).unwrap().tau.clone();
            // Every other step from the stored target (set by the step before).
            let given = (k % 2 == 0).then_some(&target[..]);
            let info = b
                .step_into(DT, theta.as_slice(), theta_dot.as_slice(), given, None, &mut tau)
                .unwrap();
            assert_eq!(info.fault_action, FaultAction::None);
            assert!(!info.overrun && info.fallback_weight == 0.0 && !info.blending);
            for (x, y) in reference.iter().zip(&tau) {
                assert_eq!(x.to_bits(), y.to_bits(), "step {k}: step_into differs from step");
            }
        }
    }
}

/// Good steps along a moving posture, then faults: the last good torque is held for
/// `hold_cycles`, ramps linearly to the last good gravity compensation over `ramp_time`,
/// and stays there; when samples return the command blends back to the law over
/// `recovery_time`, with a bounded change per cycle, and ends on the law's torque.
#[test]
fn fault_policy_holds_then_ramps_to_gravity_and_recovers_without_a_jump() {
    let (hold, ramp, recovery) = (5, 0.010, 0.020);
    let settings = ControllerSettings {
        fault_policy: FaultPolicy::HoldThenGravity { hold_cycles: hold, ramp_time: ramp },
        recovery_time: recovery,
        ..Default::default()
    };
    let mut c = paper(settings.clone());
    let mut law = paper(settings);
    let target = c.target_at(&theta0());
    let theta_dot = DVector::from_row_slice(&[0.05, -0.1, 0.2]);
    let mut tau = [0.0; 3];
    let mut theta = theta0();
    for k in 0..10 {
        theta[0] = PAPER_INITIAL_POSTURE[0] + 1e-3 * k as f64;
        c.step_into(DT, theta.as_slice(), theta_dot.as_slice(), Some(&target), None, &mut tau)
            .unwrap();
    }
    let good_tau = tau;
    let good_gravity: Vec<f64> = c.output().tau_gravity.iter().copied().collect();
    assert!(max_abs_diff(&good_tau, &good_gravity) > 1.0, "the test needs a visible ramp");
    let nan = [f64::NAN, 0.0, 0.0];
    let ramp_cycles = (ramp / DT).round() as u32;
    let mut previous = good_tau;
    for cycle in 1..=40u32 {
        // Alternate a NaN sample and a missing one: both are faults.
        let e = if cycle % 2 == 0 {
            c.step_into(DT, &nan, theta_dot.as_slice(), Some(&target), None, &mut tau).unwrap_err()
        } else {
            c.step_without_sample(DT, &mut tau).unwrap_err()
        };
        assert_eq!(e.info.fault_cycles, cycle);
        assert!(tau.iter().all(|t| t.is_finite()));
        if cycle <= hold {
            assert_eq!(e.info.fault_action, FaultAction::Hold, "cycle {cycle}");
            assert_eq!(tau, good_tau);
        } else if cycle < hold + ramp_cycles {
            assert_eq!(e.info.fault_action, FaultAction::RampToGravity, "cycle {cycle}");
            let s = (cycle - hold) as f64 * DT / ramp;
            for i in 0..3 {
                let expected = (1.0 - s) * good_tau[i] + s * good_gravity[i];
                assert!((tau[i] - expected).abs() < 1e-9, "cycle {cycle}: {tau:?}");
            }
        } else {
            assert_eq!(e.info.fault_action, FaultAction::Gravity, "cycle {cycle}");
            assert_eq!(&tau[..], &good_gravity[..]);
        }
        // The ramp's change per cycle is its slope.
        let bound = max_abs_diff(&good_tau, &good_gravity) * DT / ramp * (1.0 + 1e-9);
        assert!(max_abs_diff(&tau, &previous) <= bound, "cycle {cycle}");
        previous = tau;
    }
    // Recovery: a convex blend from the gravity torque to the law's.
    let fault_tau = tau;
    let mut law_tau = [0.0; 3];
    let recovery_cycles = (recovery / DT).round() as usize;
    for k in 1..=recovery_cycles + 2 {
        let info = c
            .step_into(DT, theta.as_slice(), theta_dot.as_slice(), Some(&target), None, &mut tau)
            .unwrap();
        law.step_into(
            DT,
            theta.as_slice(),
            theta_dot.as_slice(),
            Some(&target),
            None,
            &mut law_tau,
        )
        .unwrap();
        if k < recovery_cycles {
            assert_eq!(info.fault_action, FaultAction::Recovering, "recovery cycle {k}");
            let s = k as f64 * DT / recovery;
            for i in 0..3 {
                let expected = (1.0 - s) * fault_tau[i] + s * law_tau[i];
                assert!((tau[i] - expected).abs() < 1e-9, "recovery cycle {k}");
            }
        } else if k > recovery_cycles {
            assert_eq!(info.fault_action, FaultAction::None, "recovery cycle {k}");
            assert_eq!(tau, law_tau);
        }
        let bound = max_abs_diff(&fault_tau, &law_tau) * DT / recovery * (1.0 + 1e-9);
        assert!(max_abs_diff(&tau, &previous) <= bound, "recovery cycle {k}");
        previous = tau;
    }
}

#[test]
fn the_zero_policy_and_a_fault_before_any_good_cycle_command_zero() {
    let zero = ControllerSettings { fault_policy: FaultPolicy::Zero, ..Default::default() };
    for (mut c, good_first) in [(paper(zero), true), (paper(Default::default()), false)] {
        let target = c.target_at(&theta0());
        let mut tau = [0.0; 3];
        if good_first {
            c.step_into(DT, theta0().as_slice(), &[0.0; 3], Some(&target), None, &mut tau).unwrap();
            assert!(tau.iter().any(|t| *t != 0.0));
        }
        let e = c.step_without_sample(DT, &mut tau).unwrap_err();
        assert_eq!(e.error, ControlError::NoSample);
        assert_eq!(e.info.fault_action, FaultAction::Zero);
        assert_eq!(tau, [0.0; 3]);
    }
    // A step without a target before any was given is a fault too, named as such.
    let mut c = paper(Default::default());
    let mut tau = [1.0; 3];
    let e = c.step_into(DT, theta0().as_slice(), &[0.0; 3], None, None, &mut tau).unwrap_err();
    assert_eq!(e.error, ControlError::NoTarget);
    assert_eq!(tau, [0.0; 3]);
    // A `tau_out` of the wrong length is a caller bug: reported, nothing written.
    let mut short = [7.0; 2];
    let e = c.step_into(DT, theta0().as_slice(), &[0.0; 3], None, None, &mut short).unwrap_err();
    assert!(matches!(e.error, ControlError::WrongLength { input: "tau_out", .. }), "{e}");
    assert_eq!(short, [7.0; 2]);
}

#[test]
fn an_overrun_is_reported_and_the_rate_limit_is_per_command() {
    let rate = 100.0;
    let mut c = paper(ControllerSettings {
        torque_rate_limits: Some(vec![rate; 3]),
        overrun_factor: 2.5,
        ..Default::default()
    });
    let mut target = c.target_at(&theta0());
    let theta = theta0();
    let mut tau = [0.0; 3];
    c.step_into(DT, theta.as_slice(), &[0.0; 3], Some(&target), None, &mut tau).unwrap();
    target[0] += 0.3;
    // As libfranka's limiter: per command of one control period, whatever the measured dt
    // (a late command may not jump further than an on-time one).
    for (dt, overrun, allowed) in
        [(2e-3, false, 1e-3), (0.1, true, 1e-3), (f64::NAN, true, 1e-3), (-1.0, true, 1e-3)]
    {
        let before = tau;
        let info = match c.step_into(dt, theta.as_slice(), &[0.0; 3], Some(&target), None, &mut tau)
        {
            Ok(info) => info,
            // Not a period: the law ran with the nominal one and says so.
            Err(e) => {
                assert!(dt.is_nan() || dt <= 0.0, "dt = {dt}: {e}");
                assert!(matches!(e.error, ControlError::InvalidPeriod { .. }), "{e}");
                assert_eq!(e.info.fault_action, FaultAction::None);
                e.info
            }
        };
        assert_eq!(info.overrun, overrun, "dt = {dt}");
        assert!(info.saturated);
        let change = max_abs_diff(&tau, &before);
        assert!((change - rate * allowed).abs() < 1e-9, "dt = {dt}: changed by {change}");
    }
}

/// The arm's gravity torque at zero base deflection, computed on its own.
fn fixed_base_gravity(model: &Model, theta: &DVector<f64>) -> DVector<f64> {
    let m = model.base_dof();
    let mut q = DVector::zeros(model.dof());
    q.rows_mut(m, theta.len()).copy_from(theta);
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    gravity_torques(model, &mut data);
    data.gravity_torques().rows(m, theta.len()).into_owned()
}

#[test]
fn without_fixed_base_gravity_the_output_plus_the_robots_own_term_is_the_command() {
    let mut total = panda6(Default::default());
    let mut without = panda6(ControllerSettings {
        torque_output: TorqueOutput::WithoutFixedBaseGravity,
        ..Default::default()
    });
    let target = total.target_at(&panda_ready());
    let mut rng = Rng::new(1302);
    let (mut a, mut b) = ([0.0; 7], [0.0; 7]);
    for _ in 0..10 {
        let theta = panda_ready() + rng.vector(7, -0.3, 0.3);
        let theta_dot = rng.vector(7, -0.3, 0.3);
        total
            .step_into(DT, theta.as_slice(), theta_dot.as_slice(), Some(&target), None, &mut a)
            .unwrap();
        without
            .step_into(DT, theta.as_slice(), theta_dot.as_slice(), Some(&target), None, &mut b)
            .unwrap();
        let g0 = fixed_base_gravity(total.model(), &theta);
        // The arm's weight is tens of N·m: the convention matters.
        assert!(g0.amax() > 10.0);
        for i in 0..7 {
            assert!(
                (b[i] + g0[i] - a[i]).abs() < 1e-10,
                "joint {i}: {} + {} ≠ {}",
                b[i],
                g0[i],
                a[i]
            );
        }
        assert_eq!(without.output().tau_fixed_base_gravity, g0);
    }
    // A fault holds the same convention: the held output is the last one.
    let held = b;
    let e = without.step_without_sample(DT, &mut b).unwrap_err();
    assert_eq!(e.info.fault_action, FaultAction::Hold);
    assert_eq!(b, held);
}

/// The posture at path parameter `u`: the initial posture with the elbow and wrist turned
/// by `0.6·u` rad.
fn fallback_posture(u: f64) -> DVector<f64> {
    let mut t = theta0();
    t[1] += 0.6 * u;
    t[2] -= 0.6 * u;
    t
}

/// Near the contraction threshold: the posture swings slowly back and forth across the
/// point where the contraction factor ρ reaches `divergence_ratio` (set there). The instant
/// switch (blend time 0, no hysteresis) jumps by about |τ(x̄) − τ(0)| at every crossing; the
/// continuous fall-back changes τ per cycle by at most the smooth change of the law plus
/// `dt / fallback_blend_time` of that difference, and with a hysteresis wider than the
/// swing of ρ it switches once instead of at every crossing.
#[test]
fn the_fall_back_near_the_contraction_threshold_is_continuous_and_does_not_chatter() {
    let mut probe = paper(ControllerSettings { divergence_ratio: 0.999, ..Default::default() });
    let target = probe.target_at(&theta0());
    let mut rho = |u: f64| {
        let out = probe.step(&fallback_posture(u), &DVector::zeros(3), &target, None).unwrap();
        out.diagnostics.contraction_estimate.unwrap()
    };
    let (rho_start, rho_end) = (rho(0.0), rho(1.0));
    assert!((rho_end - rho_start).abs() > 1e-3, "ρ must vary along the path");
    let threshold = 0.5 * (rho_start + rho_end);
    // The crossing, by bisection on u.
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if (rho(mid) < threshold) == (rho_start < threshold) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let crossing = 0.5 * (lo + hi);
    let path: Vec<DVector<f64>> = (0..1500)
        .map(|k| {
            fallback_posture(crossing + 0.05 * (std::f64::consts::TAU * k as f64 / 500.0).sin())
        })
        .collect();
    let swing = path.iter().fold(0.0_f64, |s, t| {
        let u = (t[1] - theta0()[1]) / 0.6;
        s.max((rho(u) - threshold).abs())
    });
    // The smooth change of the law along the path, and the gap between its two branches.
    let mut estimate = paper(ControllerSettings { divergence_ratio: 0.999, ..Default::default() });
    let mut reference =
        paper(ControllerSettings { iterations: Iterations::Fixed(0), ..Default::default() });
    let (mut smooth, mut gap) = (0.0_f64, 0.0_f64);
    let mut previous: Option<(DVector<f64>, DVector<f64>)> = None;
    for theta in &path {
        let p = estimate.step(theta, &DVector::zeros(3), &target, None).unwrap().tau.clone();
        let r = reference.step(theta, &DVector::zeros(3), &target, None).unwrap().tau.clone();
        gap = gap.max((&p - &r).amax());
        if let Some((pp, rp)) = &previous {
            smooth = smooth.max((&p - pp).amax()).max((&r - rp).amax());
        }
        previous = Some((p, r));
    }
    let run = |blend: f64, hysteresis: f64| {
        let mut c = paper(ControllerSettings {
            divergence_ratio: threshold,
            fallback_blend_time: blend,
            fallback_hysteresis: hysteresis,
            ..Default::default()
        });
        let (mut tau, mut last) = ([0.0; 3], None::<[f64; 3]>);
        let (mut jump, mut switches, mut was) = (0.0_f64, 0, false);
        for theta in &path {
            let info = c
                .step_into(DT, theta.as_slice(), &[0.0; 3], Some(&target), None, &mut tau)
                .unwrap();
            let now = info.in_fallback;
            if let Some(l) = last {
                jump = jump.max(max_abs_diff(&tau, &l));
            }
            switches += usize::from(now != was);
            (last, was) = (Some(tau), now);
        }
        (jump, switches)
    };
    let (instant_jump, instant_switches) = run(0.0, 0.0);
    let (blended_jump, _) = run(0.05, 0.0);
    assert!(gap > 10.0 * smooth, "gap {gap} N·m against smooth changes of {smooth}");
    let bound = smooth + gap * DT / 0.05;
    assert!(blended_jump <= bound * 1.01, "blended |Δτ| {blended_jump} > {bound}");
    assert!(instant_jump > 0.5 * gap, "the instant switch should jump: {instant_jump}");
    assert!(instant_switches >= 5, "ρ crosses 6 times: {instant_switches} switches");
    // With a hysteresis wider than the swing the fall-back is entered once and not left.
    let (_, held_switches) = run(0.05, 2.5 * swing);
    assert_eq!(held_switches, 1, "hysteresis {} against a swing of {swing}", 2.5 * swing);
}

#[test]
fn bad_gains_are_refused_in_place_and_change_nothing() {
    let mut c = paper(Default::default());
    let target = c.target_at(&theta0());
    let theta_dot = [0.1, 0.2, -0.1];
    let mut before = [0.0; 3];
    c.step_into(DT, theta0().as_slice(), &theta_dot, Some(&target), None, &mut before).unwrap();
    let good = DMatrix::<f64>::identity(3, 3) * 500.0;
    let mut asym = good.clone();
    asym[(0, 1)] = 1.0;
    let mut indefinite = good.clone();
    indefinite[(2, 2)] = -1.0;
    let mut nan = good.clone();
    nan[(1, 1)] = f64::NAN;
    for (k, blend) in [
        (asym.as_slice(), 0.0),
        (indefinite.as_slice(), 0.0),
        (nan.as_slice(), 0.0),
        (&good.as_slice()[..4], 0.0),
        (good.as_slice(), -1.0),
        (good.as_slice(), f64::INFINITY),
    ] {
        assert!(c.set_task_stiffness(k, blend).is_err());
        assert!(c.set_task_damping(k, blend).is_err());
    }
    assert!(matches!(
        c.set_task_stiffness(indefinite.as_slice(), 0.0),
        Err(ControllerConfigError::NotPositiveDefinite { what: "task stiffness" })
    ));
    assert!(c.set_target(&[f64::NAN, 0.0, 0.0], 0.1).is_err());
    assert!(c.set_target(&target[..2], 0.1).is_err());
    assert!(c.set_nullspace(good.as_slice(), good.as_slice(), &[0.0; 2], 0.0).is_err());
    let mut after = [0.0; 3];
    c.step_into(DT, theta0().as_slice(), &theta_dot, Some(&target), None, &mut after).unwrap();
    assert_eq!(before, after);
    // The pose task's stiffness is block-diagonal.
    let mut p = panda6(Default::default());
    let mut coupled = DMatrix::<f64>::identity(6, 6) * 100.0;
    coupled[(0, 4)] = 1.0;
    coupled[(4, 0)] = 1.0;
    assert!(matches!(
        p.set_task_stiffness(coupled.as_slice(), 0.0),
        Err(ControllerConfigError::InvalidSetting { setting: "task stiffness", .. })
    ));
}

/// Runs `c` at a fixed sample for `cycles` cycles from the stored target; returns the
/// largest change of τ per cycle (from `start`) and the last τ.
fn hold_still(
    c: &mut Controller,
    theta: &[f64],
    theta_dot: &[f64],
    cycles: usize,
    start: &[f64],
) -> (f64, Vec<f64>) {
    let mut tau = vec![0.0; theta.len()];
    let mut last = start.to_vec();
    let mut jump: f64 = 0.0;
    for _ in 0..cycles {
        c.step_into(DT, theta, theta_dot, None, None, &mut tau).unwrap();
        jump = jump.max(max_abs_diff(&tau, &last));
        last.clone_from(&tau);
    }
    (jump, last)
}

/// A gain, damping, null-space or target change over a blend time: the change per cycle is
/// at most the smoothstep's steepest slope (1.5/T) times the whole change (with 25 % for the
/// nonlinearity: τ is affine in the gains at a fixed x̄, but x̄ and the pose error are not),
/// and the end equals a controller built with the new values.
#[test]
fn blended_changes_are_continuous_and_end_at_the_new_values() {
    let blend = 0.1;
    let cycles = (blend / DT) as usize + 5;
    let bound = |whole: f64| 1.25 * 1.5 * DT / blend * whole + 1e-12;
    let theta = (panda_ready() + DVector::from_element(7, 0.05)).as_slice().to_vec();
    let theta_dot = [0.1, -0.1, 0.2, 0.1, -0.2, 0.1, 0.3];
    let mut c = panda6(Default::default());
    let target = c.target_at(&panda_ready());
    let mut start = vec![0.0; 7];
    c.step_into(DT, &theta, &theta_dot, Some(&target), None, &mut start).unwrap();

    // Stiffness: 6×6 block-diagonal.
    let mut k = DMatrix::<f64>::zeros(6, 6);
    k.view_mut((0, 0), (3, 3)).copy_from(&(DMatrix::identity(3, 3) * 2500.0));
    k.view_mut((3, 3), (3, 3)).copy_from(&(DMatrix::identity(3, 3) * 40.0));
    k[(0, 1)] = 100.0;
    k[(1, 0)] = 100.0;
    c.set_task_stiffness(k.as_slice(), blend).unwrap();
    let (jump, end) = hold_still(&mut c, &theta, &theta_dot, cycles, &start);
    let mut fresh = panda6(Default::default());
    fresh.set_task_stiffness(k.as_slice(), 0.0).unwrap();
    let mut expected = vec![0.0; 7];
    fresh.step_into(DT, &theta, &theta_dot, Some(&target), None, &mut expected).unwrap();
    assert_eq!(end, expected, "stiffness: the end is not the new gains' torque");
    assert!(max_abs_diff(&end, &start) > 1.0, "stiffness: the change must be visible");
    assert!(jump <= bound(max_abs_diff(&end, &start)), "stiffness: |Δτ| {jump}");

    // Damping.
    let d = DMatrix::<f64>::identity(6, 6) * 300.0;
    c.set_task_damping(d.as_slice(), blend).unwrap();
    let (jump, end2) = hold_still(&mut c, &theta, &theta_dot, cycles, &end);
    fresh.set_task_damping(d.as_slice(), 0.0).unwrap();
    fresh.step_into(DT, &theta, &theta_dot, Some(&target), None, &mut expected).unwrap();
    assert_eq!(end2, expected, "damping");
    assert!(jump <= bound(max_abs_diff(&end2, &end)), "damping: |Δτ| {jump}");

    // Null space, replacing the scenario's.
    let kn = DMatrix::<f64>::identity(7, 7) * 20.0;
    let dn = DMatrix::<f64>::identity(7, 7) * 2.0;
    let posture = panda_ready();
    c.set_nullspace(kn.as_slice(), dn.as_slice(), posture.as_slice(), blend).unwrap();
    let (jump, end3) = hold_still(&mut c, &theta, &theta_dot, cycles, &end2);
    fresh.set_nullspace(kn.as_slice(), dn.as_slice(), posture.as_slice(), 0.0).unwrap();
    fresh.step_into(DT, &theta, &theta_dot, Some(&target), None, &mut expected).unwrap();
    assert_eq!(end3, expected, "nullspace");
    assert!(jump <= bound(max_abs_diff(&end3, &end2)), "nullspace: |Δτ| {jump}");

    // Target: 5 cm and a turn about z, the quaternion given with the opposite sign.
    let mut goal = target.clone();
    goal[0] += 0.05;
    let (half, w, z) = (0.1_f64, target[3], target[6]);
    let (qw, qz) = (w * half.cos() - z * half.sin(), z * half.cos() + w * half.sin());
    let (qx, qy) = (
        target[4] * half.cos() + target[5] * half.sin(),
        target[5] * half.cos() - target[4] * half.sin(),
    );
    goal[3..7].copy_from_slice(&[-qw, -qx, -qy, -qz]);
    c.set_target(&goal, blend).unwrap();
    let (jump, end4) = hold_still(&mut c, &theta, &theta_dot, cycles, &end3);
    fresh.step_into(DT, &theta, &theta_dot, Some(&goal), None, &mut expected).unwrap();
    assert!(max_abs_diff(&end4, &expected) < 1e-9, "target: {end4:?} vs {expected:?}");
    assert!(max_abs_diff(&end4, &end3) > 1.0);
    assert!(jump <= bound(max_abs_diff(&end4, &end3)), "target: |Δτ| {jump}");
}

/// A controller built without a null-space potential gets one from the setter (blended in
/// from zero gains), equal at the end to one built with it.
#[test]
fn set_nullspace_on_a_controller_without_one() {
    let model = bench_models::bench_6p7();
    let s =
        ScenarioSpec::from_toml_str(include_str!("../../../../scenarios/bench_6p7_nullspace.toml"))
            .unwrap()
            .build(model)
            .unwrap();
    let with = s.controller.settings().nullspace.clone().unwrap();
    let (model, task) = (s.controller.model().clone(), s.controller.task().clone());
    let mut bare =
        Controller::new(model.clone(), task.clone(), ControllerSettings::default()).unwrap();
    let mut built = Controller::new(
        model,
        task,
        ControllerSettings { nullspace: Some(with.clone()), ..Default::default() },
    )
    .unwrap();
    let theta = DVector::from_element(7, 0.3);
    let target = built.target_at(&theta);
    let theta = (theta + DVector::from_element(7, 0.05)).as_slice().to_vec();
    let mut start = vec![0.0; 7];
    bare.step_into(DT, &theta, &[0.1; 7], Some(&target), None, &mut start).unwrap();
    bare.set_nullspace(
        with.stiffness.as_slice(),
        with.damping.as_slice(),
        with.posture.as_slice(),
        0.05,
    )
    .unwrap();
    let (_, end) = hold_still(&mut bare, &theta, &[0.1; 7], 60, &start);
    let mut expected = vec![0.0; 7];
    built.step_into(DT, &theta, &[0.1; 7], Some(&target), None, &mut expected).unwrap();
    assert_eq!(end, expected);
}

/// Hostile inputs: random lengths, NaN, ±∞, huge values and periods; never a panic, and the
/// written torque is always finite.
#[test]
fn step_into_never_panics_and_never_writes_a_non_finite_torque() {
    let mut rng = Rng::new(1304);
    let mut c = paper(Default::default());
    let target = c.target_at(&theta0());
    let specials = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1e300, 0.0, 1e-300];
    let pick = |rng: &mut Rng| -> f64 {
        if rng.uniform(0.0, 1.0) < 0.2 {
            specials[(rng.next_u64() % specials.len() as u64) as usize]
        } else {
            rng.uniform(-3.0, 3.0)
        }
    };
    let mut tau = [0.0; 3];
    for _ in 0..3000 {
        let len = |rng: &mut Rng| {
            if rng.uniform(0.0, 1.0) < 0.1 {
                (rng.next_u64() % 5) as usize
            } else {
                3
            }
        };
        let (lt, ld, lg) = (len(&mut rng), len(&mut rng), len(&mut rng));
        let theta: Vec<f64> = (0..lt).map(|_| pick(&mut rng)).collect();
        let theta_dot: Vec<f64> = (0..ld).map(|_| pick(&mut rng)).collect();
        let mut goal: Vec<f64> = target.iter().take(lg).copied().collect();
        if rng.uniform(0.0, 1.0) < 0.1 && !goal.is_empty() {
            goal[0] = pick(&mut rng);
        }
        let dt = pick(&mut rng);
        let given = (rng.uniform(0.0, 1.0) < 0.8).then_some(&goal[..]);
        let _ = c.step_into(dt, &theta, &theta_dot, given, None, &mut tau);
        assert!(tau.iter().all(|t| t.is_finite()), "{tau:?}");
        if rng.uniform(0.0, 1.0) < 0.05 {
            let _ = c.set_task_stiffness(
                &[pick(&mut rng), 0.0, 0.0, 0.0, 300.0, 0.0, 0.0, 0.0, 50.0],
                0.01,
            );
        }
    }
}

#[test]
fn realtime_scenario_keys_set_the_settings_and_bad_values_name_their_key() {
    use flexbase::scenario::PAPER_SIM1;
    let with = |section: &str| format!("{PAPER_SIM1}\n[controller.realtime]\n{section}\n");
    let text = with(
        "fault_policy = \"hold_then_gravity\"\nhold_cycles = 7\nramp_time = 0.2\n\
         recovery_time = 0.1\noverrun_factor = 3.0\nfallback_blend_time = 0.02\n\
         fallback_hysteresis = 0.1\ntorque_output = \"without_fixed_base_gravity\"",
    );
    let s = ScenarioSpec::from_toml_str(&text).unwrap().build(builtin::paper_model()).unwrap();
    let settings = s.controller.settings();
    assert_eq!(
        settings.fault_policy,
        FaultPolicy::HoldThenGravity { hold_cycles: 7, ramp_time: 0.2 }
    );
    assert_eq!(
        (settings.recovery_time, settings.overrun_factor, settings.fallback_blend_time),
        (0.1, 3.0, 0.02)
    );
    assert_eq!(settings.fallback_hysteresis, 0.1);
    assert_eq!(settings.torque_output, TorqueOutput::WithoutFixedBaseGravity);
    let zero = ScenarioSpec::from_toml_str(&with("fault_policy = \"zero\"")).unwrap();
    let s = zero.build(builtin::paper_model()).unwrap();
    assert_eq!(s.controller.settings().fault_policy, FaultPolicy::Zero);
    // Without the section, the defaults.
    let s = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap().build(builtin::paper_model()).unwrap();
    assert_eq!(s.controller.settings().fault_policy, FaultPolicy::default());
    for (section, key) in [
        ("fault_policy = \"brake\"", "controller.realtime.fault_policy"),
        ("fault_policy = \"zero\"\nhold_cycles = 3", "controller.realtime.hold_cycles"),
        ("ramp_time = -1.0", "controller.realtime.ramp_time"),
        ("recovery_time = nan", "controller.realtime.recovery_time"),
        ("overrun_factor = 0.5", "controller.realtime.overrun_factor"),
        ("fallback_blend_time = inf", "controller.realtime.fallback_blend_time"),
        ("fallback_hysteresis = 0.99", "controller.realtime.fallback_hysteresis"),
        ("torque_output = \"net\"", "controller.realtime.torque_output"),
    ] {
        let result = ScenarioSpec::from_toml_str(&with(section))
            .and_then(|spec| spec.build(builtin::paper_model()).map(|_| ()));
        let Err(e) = result else { panic!("{section}: accepted") };
        assert!(e.to_string().contains(key), "{section}: {e}");
    }
    assert!(ScenarioSpec::from_toml_str(&with("hold = 3")).is_err(), "unknown keys are refused");
}
