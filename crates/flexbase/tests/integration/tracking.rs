//! Moving targets: the feed-forward of the target's motion (`TargetFeedforward`), the pose
//! task's target twist, the sinusoid target shape, and the tracking claims on the Panda's
//! 6-DoF base and the paper's planar system (docs/tracking.md).

use flexbase::controller::{Controller, TargetFeedforward, TaskPotential};
use flexbase::scenario::ScenarioSpec;
use flexbase::sim::{Shape, Signal, Simulation, Trace};
use nalgebra::{DMatrix, DVector};

use crate::common::{panda_mobile_6dof, Rng};

const CIRCLE: &str = include_str!("../../../../scenarios/panda6_circle.toml");
const SINE: &str = include_str!("../../../../scenarios/paper_sinusoid.toml");

/// The sinusoid's value, rate and acceleration are each other's derivatives (central
/// differences), through the fade-in, its end and after; the quadrature part too; and the
/// signal starts at rest (value, rate and acceleration 0 at the start).
#[test]
fn sinusoid_shape_derivatives_are_consistent_and_it_starts_at_rest() {
    let shape = Shape::Sinusoid { start: 0.5, period: 1.3, ramp: 2.0 };
    let h = 1e-5;
    for k in 0..400 {
        let t = 0.5 + 0.01 * k as f64 + 1e-3;
        for part in [Shape::value_rate_acceleration, Shape::quadrature] {
            let (_, ds, dds) = part(&shape, t);
            let (sp, dsp, _) = part(&shape, t + h);
            let (sm, dsm, _) = part(&shape, t - h);
            assert!(((sp - sm) / (2.0 * h) - ds).abs() < 1e-7, "t = {t}: rate");
            assert!(((dsp - dsm) / (2.0 * h) - dds).abs() < 1e-5, "t = {t}: acceleration");
        }
    }
    for part in [Shape::value_rate_acceleration, Shape::quadrature] {
        assert_eq!(part(&shape, 0.5), (0.0, 0.0, 0.0));
        let (s, ds, dds) = part(&shape, 0.5 + 1e-4);
        assert!(s.abs() < 1e-10 && ds.abs() < 1e-6 && dds.abs() < 1e-2, "{s} {ds} {dds}");
    }
    // A signal with an amplitude and a quadrature is their sum, and eval_acceleration matches.
    let signal = Signal {
        offset: vec![1.0, 2.0],
        amplitude: vec![0.1, 0.0],
        shape,
        quadrature: vec![0.0, 0.2],
        waypoints: Vec::new(),
    };
    let (mut v, mut r, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
    signal.eval(3.0, &mut v, &mut r);
    signal.eval_acceleration(3.0, &mut a);
    let (s, ds, dds) = shape.value_rate_acceleration(3.0);
    let (c, dc, ddc) = shape.quadrature(3.0);
    assert_eq!(v, [1.0 + 0.1 * s, 2.0 + 0.2 * c]);
    assert_eq!(r, [0.1 * ds, 0.2 * dc]);
    assert_eq!(a, [0.1 * dds, 0.2 * ddc]);
}

/// The pose task's target velocity is the tool twist: a target that moves with the tool
/// along a joint path θ(t) (x_b = 0) has `ẋ_d = J_m θ̇`, and `ẍ_d` is the derivative of
/// `ẋ_d` along the path (central differences of the quaternion and of the twist).
#[test]
fn pose_target_velocity_is_the_tool_twist_of_a_target_riding_on_the_tool() {
    let mut c = circle_spec(Some("velocity")).build(panda_mobile_6dof()).unwrap().controller;
    let mut rng = Rng::new(0x7A26_E7ED);
    let ready = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    for _ in 0..10 {
        let theta0 = DVector::from_fn(7, |i, _| ready[i] + rng.uniform(-0.4, 0.4));
        let rate = rng.vector(7, -0.5, 0.5);
        let path = |t: f64| &theta0 + &rate * t + &rate * (0.3 * t * t);
        let h = 1e-5;
        let target = |c: &mut Controller, t: f64| c.target_at(&path(t));
        let (tp, t0, tm) = (target(&mut c, h), target(&mut c, 0.0), target(&mut c, -h));
        let d_target: Vec<f64> = (0..7).map(|i| (tp[i] - tm[i]) / (2.0 * h)).collect();
        let dd_target: Vec<f64> = (0..7).map(|i| (tp[i] - 2.0 * t0[i] + tm[i]) / (h * h)).collect();
        let (mut v, mut a) = ([0.0; 6], [0.0; 6]);
        c.task().target_velocity(&t0, &d_target, &dd_target, &mut v, &mut a);
        // J_m θ̇ at x_b = 0, θ(0), θ̇(0) = rate.
        let model = c.model().clone();
        let mut data = flexbase::Data::new(&model);
        let mut q = DVector::zeros(13);
        q.rows_mut(6, 7).copy_from(&path(0.0));
        flexbase::forward_kinematics(&model, &mut data, &q);
        let jac = flexbase::frame_jacobian(&model, &mut data, c.task_frame()).clone();
        let twist = DMatrix::from_fn(6, 7, |r, k| jac[(r, 6 + k)]) * &rate;
        for i in 0..6 {
            assert!((v[i] - twist[i]).abs() < 1e-8, "twist {i}: {} vs {}", v[i], twist[i]);
        }
        // ẍ_d against the central difference of ẋ_d along the path.
        let velocity_at = |c: &mut Controller, t: f64| {
            let (p, m) = (target(c, t + h), target(c, t - h));
            let x = target(c, t);
            let d: Vec<f64> = (0..7).map(|i| (p[i] - m[i]) / (2.0 * h)).collect();
            let (mut v, mut a) = ([0.0; 6], [0.0; 6]);
            c.task().target_velocity(&x, &d, &[0.0; 7], &mut v, &mut a);
            v
        };
        let h2 = 1e-3;
        let (vp, vm) = (velocity_at(&mut c, h2), velocity_at(&mut c, -h2));
        for i in 0..6 {
            let fd = (vp[i] - vm[i]) / (2.0 * h2);
            assert!((a[i] - fd).abs() < 1e-3 * (1.0 + fd.abs()), "ẍ_d {i}: {} vs {fd}", a[i]);
        }
    }
}

/// The feed-forward torque is `J_mᵀ(D_d ẋ_d + Λ ẍ_d)` with `Λ = (J_m W J_mᵀ)⁻¹`, `W` the
/// arm block of M⁻¹ at (x̄, θ), formed densely here; the velocity feed-forward alone is
/// `J_mᵀD_dẋ_d`; the rest of τ is the law without feed-forward, bit for bit.
#[test]
fn feedforward_torque_matches_the_dense_task_inertia() {
    let mut rng = Rng::new(0x0FEE_DF0D);
    let mut plain = circle_spec(Some("none")).build(panda_mobile_6dof()).unwrap().controller;
    let mut vel = circle_spec(Some("velocity")).build(panda_mobile_6dof()).unwrap().controller;
    let mut acc = circle_spec(Some("acceleration")).build(panda_mobile_6dof()).unwrap().controller;
    let ready = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    for _ in 0..10 {
        let theta = DVector::from_fn(7, |i, _| ready[i] + rng.uniform(-0.3, 0.3));
        let theta_dot = rng.vector(7, -0.5, 0.5);
        let target =
            plain.target_at(&DVector::from_fn(7, |i, _| theta[i] + rng.uniform(-0.05, 0.05)));
        // A target rate: translation, and a quaternion rate tangent to the unit sphere.
        let w = rng.vector(3, -1.0, 1.0);
        let q0 = nalgebra::Quaternion::new(target[3], target[4], target[5], target[6]);
        let dq = nalgebra::Quaternion::new(0.0, w[0], w[1], w[2]) * q0 * 0.5;
        let rate = [0.1, -0.2, 0.05, dq.w, dq.i, dq.j, dq.k];
        let accel: Vec<f64> = (0..7).map(|_| rng.uniform(-0.5, 0.5)).collect();
        for c in [&mut vel, &mut acc] {
            c.set_target_rate(&rate, Some(&accel)).unwrap();
        }
        let p = plain.step(&theta, &theta_dot, &target, None).unwrap().clone();
        let v = vel.step(&theta, &theta_dot, &target, None).unwrap().clone();
        let a = acc.step(&theta, &theta_dot, &target, None).unwrap().clone();
        // Independent J_m and W at (x̄, θ).
        let model = acc.model().clone();
        let mut data = flexbase::Data::new(&model);
        let mut q = DVector::zeros(13);
        q.rows_mut(0, 6).copy_from(&p.base_estimate);
        q.rows_mut(6, 7).copy_from(&theta);
        flexbase::forward_kinematics(&model, &mut data, &q);
        let jac = flexbase::frame_jacobian(&model, &mut data, acc.task_frame()).clone();
        let jm = DMatrix::from_fn(6, 7, |r, k| jac[(r, 6 + k)]);
        let inv = flexbase::mass_matrix(&model, &mut data, &q).clone().try_inverse().unwrap();
        let wm = inv.view((6, 6), (7, 7)).into_owned();
        let lambda = (&jm * &wm * jm.transpose()).try_inverse().unwrap();
        let (mut xd, mut xdd) = ([0.0; 6], [0.0; 6]);
        acc.task().target_velocity(&target, &rate, &accel, &mut xd, &mut xdd);
        let (xd, xdd) = (DVector::from_row_slice(&xd), DVector::from_row_slice(&xdd));
        let d = acc.task().damping().clone();
        let expected_v = jm.transpose() * &d * &xd;
        let expected_a = &expected_v + jm.transpose() * &lambda * &xdd;
        let scale = 1.0 + expected_a.amax();
        assert!((&v.tau_feedforward - &expected_v).amax() < 1e-9 * scale, "velocity feed-forward");
        assert!(
            (&a.tau_feedforward - &expected_a).amax() < 1e-9 * scale,
            "acceleration feed-forward"
        );
        for out in [&v, &a] {
            for i in 0..7 {
                let rest = out.tau[i] - out.tau_feedforward[i];
                assert!((rest - p.tau[i]).abs() < 1e-12 * (1.0 + p.tau[i].abs()), "joint {i}");
            }
            assert_eq!(out.base_estimate, p.base_estimate);
        }
        assert!(p.tau_feedforward.iter().all(|t| *t == 0.0));
    }
}

fn circle_spec(feedforward: Option<&str>) -> ScenarioSpec {
    let mut spec = ScenarioSpec::from_toml_str(CIRCLE).unwrap();
    spec.controller.feedforward = feedforward.map(str::to_owned);
    spec
}

fn run(spec: ScenarioSpec, model: flexbase::Model) -> Trace {
    let s = spec.build(model).unwrap();
    let mut sim =
        Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
    sim.run(|_, _| {}).unwrap();
    sim.into_trace()
}

/// The rms of column `name` over t ≥ `from`.
fn rms_from(trace: &Trace, name: &str, from: f64) -> f64 {
    let (t, x) = (trace.column("time").unwrap(), trace.column(name).unwrap());
    let window: Vec<f64> = t.iter().zip(x).filter(|(t, _)| **t >= from).map(|(_, x)| *x).collect();
    (window.iter().map(|x| x * x).sum::<f64>() / window.len() as f64).sqrt()
}

/// The tracking claim on the Panda's 6-DoF base, the 0.1 m circle at 0.5 Hz (8 s: the fade-in
/// and three turns, the last two measured): the velocity feed-forward divides the proposed
/// controller's rms tool error by more than 3, the acceleration feed-forward by more than 5
/// (measured 25.7 → 6.8 → 3.9 mm); the proposed controller with it stays within 1.5× of the
/// ideal one and at most ⅓ of the reference's; the energy balance closes below 10⁻⁸ J with
/// the feed-forward's named power term, which is not zero.
#[test]
fn feedforward_tracks_the_panda_circle_and_the_energy_balance_closes() {
    let mut rms = Vec::new();
    for (variant, ff) in [
        ("proposed", "none"),
        ("proposed", "velocity"),
        ("proposed", "acceleration"),
        ("ideal", "acceleration"),
        ("reference", "acceleration"),
    ] {
        let mut spec = circle_spec(Some(ff));
        spec.controller.variant = Some(variant.into());
        spec.simulation.duration = Some(8.0);
        let trace = run(spec, panda_mobile_6dof());
        let e = rms_from(&trace, "e_t", 4.0);
        let residual = trace.max_abs("energy_residual").unwrap();
        let ff_energy = trace.max_abs("energy_feedforward").unwrap();
        eprintln!("{variant} {ff}: e_t rms {e:.3e} m, ∫P_ff up to {ff_energy:.3e} J, residual {residual:.2e} J");
        assert!(residual < 1e-8, "{variant} {ff}: energy residual {residual:e} J");
        assert_eq!(ff_energy == 0.0, ff == "none", "{variant} {ff}: feed-forward power");
        rms.push(e);
    }
    assert!(rms[1] < rms[0] / 3.0, "velocity feed-forward: {rms:?}");
    assert!(rms[2] < rms[0] / 5.0, "acceleration feed-forward: {rms:?}");
    assert!(rms[2] < 1.5 * rms[3], "proposed against ideal: {rms:?}");
    assert!(rms[2] < rms[4] / 3.0, "proposed against reference: {rms:?}");
}

/// The paper's planar system tracking its sinusoid (0.25 Hz, ±0.1 m): the acceleration
/// feed-forward divides the rms error by more than 5 (measured 30.9 → 3.7 mm) and the energy
/// balance closes below 10⁻¹⁰ J.
#[test]
fn feedforward_tracks_the_paper_sinusoid() {
    let mut rms = Vec::new();
    for ff in ["none", "acceleration"] {
        let mut spec = ScenarioSpec::from_toml_str(SINE).unwrap();
        spec.controller.feedforward = Some(ff.into());
        let trace = run(spec, flexbase::builtin::paper_model());
        let residual = trace.max_abs("energy_residual").unwrap();
        assert!(residual < 1e-10, "{ff}: energy residual {residual:e} J");
        rms.push(rms_from(&trace, "e_t", 8.0));
    }
    eprintln!("paper sinusoid: e_t rms without {:.3e} m, with {:.3e} m", rms[0], rms[1]);
    assert!(rms[1] < rms[0] / 5.0, "{rms:?}");
}

/// Bad feed-forward settings and target rates are refused, naming the key or input.
#[test]
fn bad_feedforward_inputs_are_refused_naming_them() {
    let mut spec = circle_spec(Some("jerk"));
    let err = spec.clone().build(panda_mobile_6dof()).err().unwrap().to_string();
    assert!(err.contains("controller.feedforward") && err.contains("`jerk`"), "{err}");
    spec.controller.feedforward = Some("velocity".into());
    let text = CIRCLE.replace("shape = \"sinusoid\"", "shape = \"ramp\"");
    let err = ScenarioSpec::from_toml_str(&text)
        .unwrap()
        .build(panda_mobile_6dof())
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("target.quadrature") || err.contains("target.period"), "{err}");
    let mut c = spec.build(panda_mobile_6dof()).unwrap().controller;
    let e = c.set_target_rate(&[0.0; 6], None).unwrap_err().to_string();
    assert!(e.contains("target_rate"), "{e}");
    let e = c.set_target_rate(&[0.0; 7], Some(&[f64::NAN; 7])).unwrap_err().to_string();
    assert!(e.contains("target_acceleration"), "{e}");
    assert_eq!(c.settings().feedforward, TargetFeedforward::Velocity);
}

/// Whether the damping should see the base's motion: along the Panda circle (proposed,
/// acceleration feed-forward; 0.5 and 1 Hz, the last two turns) the rms of the true
/// tool-velocity error `|J_m θ̇ + J_b ẋ_b − ẋ_d|`, of the base's share `|J_b ẋ_b|` (which the
/// damping on `J_m θ̇ − ẋ_d` does not see), and of what the quasi-static estimate's rate
/// would add, `|J_b dx̄/dt|` (the estimate differentiated along θ̇ and ḟ₀). Printed for
/// docs/tracking.md; asserted only as far as the numbers carry: the base's share is a
/// fraction of the velocity error, and the estimate's rate follows the true base rate
/// (their difference below the base's share itself).
#[test]
fn the_base_rate_in_the_damping_measured_on_the_panda_circle() {
    for hz in [0.5, 1.0] {
        let mut spec = circle_spec(Some("acceleration"));
        let period = 1.0 / hz;
        spec.target.period = Some(period);
        spec.target.ramp = Some(period);
        spec.simulation.duration = Some(4.0 * period);
        let s = spec.build(panda_mobile_6dof()).unwrap();
        let (plant, target_signal) = (s.plant.clone(), s.inputs.target.clone());
        let mut probe = s.controller.clone();
        let mut sim =
            Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
        let mut data = flexbase::Data::new(&plant);
        let (mut err, mut base, mut estimate, mut miss) = (0.0, 0.0, 0.0, 0.0);
        let mut count = 0usize;
        let mut rate = DVector::zeros(6);
        while sim.time() < 4.0 * period - 1e-9 {
            sim.step().unwrap();
            if sim.time() < 2.0 * period || sim.time() % 0.01 > 1e-3 {
                continue;
            }
            let (q, v) = (sim.q().clone(), sim.q_dot().clone());
            let (mut target, mut target_rate, mut target_acc) = ([0.0; 7], [0.0; 7], [0.0; 7]);
            target_signal.eval(sim.time(), &mut target, &mut target_rate);
            target_signal.eval_acceleration(sim.time(), &mut target_acc);
            let (mut xd, mut xdd) = ([0.0; 6], [0.0; 6]);
            probe.task().target_velocity(&target, &target_rate, &target_acc, &mut xd, &mut xdd);
            flexbase::forward_kinematics(&plant, &mut data, &q);
            let jac = flexbase::frame_jacobian(&plant, &mut data, probe.task_frame()).clone();
            let jb = DMatrix::from_fn(6, 6, |r, k| jac[(r, k)]);
            let jm = DMatrix::from_fn(6, 7, |r, k| jac[(r, 6 + k)]);
            let (xb_dot, theta, theta_dot) =
                (v.rows(0, 6).into_owned(), q.rows(6, 7).into_owned(), v.rows(6, 7).into_owned());
            let base_share = &jb * &xb_dot;
            let twist_error = &jm * &theta_dot + &base_share - DVector::from_row_slice(&xd);
            probe.set_target_rate(&target_rate, Some(&target_acc)).unwrap();
            probe.step(&theta, &theta_dot, &target, None).unwrap();
            probe.estimate_rate(
                theta.as_slice(),
                theta_dot.as_slice(),
                &target,
                &target_rate,
                &mut rate,
            );
            let estimated_share = &jb * &rate;
            err += twist_error.rows(0, 3).norm_squared();
            base += base_share.rows(0, 3).norm_squared();
            estimate += estimated_share.rows(0, 3).norm_squared();
            miss += (&estimated_share - &base_share).rows(0, 3).norm_squared();
            count += 1;
        }
        let rms = |x: f64| (x / count as f64).sqrt();
        let (err, base, estimate, miss) = (rms(err), rms(base), rms(estimate), rms(miss));
        eprintln!(
            "circle {hz} Hz: rms tool velocity error {err:.3e} m/s; base share |J_b ẋ_b| {base:.3e}; \
             estimate's rate |J_b dx̄/dt| {estimate:.3e}; their difference {miss:.3e} m/s"
        );
        assert!(base < err, "{hz} Hz: the base's share {base} exceeds the velocity error {err}");
        assert!(miss < base, "{hz} Hz: the estimate's rate misses the base rate by {miss}");
    }
}

// ---- Streamed targets (controller::stream) ----

use flexbase::controller::{ControllerSettings, StreamSettings, Task};

/// The paper's controller with the velocity feed-forward, held at its initial posture.
fn paper_controller() -> (Controller, Vec<f64>) {
    let model = flexbase::builtin::paper_model();
    let task = Task::Planar(flexbase::builtin::paper_task(&model));
    let settings =
        ControllerSettings { feedforward: TargetFeedforward::Velocity, ..Default::default() };
    let mut c = Controller::new(model, task, settings).unwrap();
    let theta0 = DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE);
    let target = c.target_at(&theta0);
    (c, target)
}

/// A 10 Hz stream of a moving target (x along a sine, with one 0.2 m jump), followed at
/// 1 kHz: the reference stays within its velocity and acceleration bounds (C¹), follows the
/// stream within a bounded lag, does not overshoot the jump, the jump costs no torque
/// step (the largest change per cycle, 0.036 N·m, is that of the bounded acceleration), and
/// repeated or out-of-order samples are refused and counted.
#[test]
fn a_10_hz_stream_becomes_a_bounded_c1_reference_without_torque_steps() {
    let (mut c, start) = paper_controller();
    let theta = flexbase::builtin::PAPER_INITIAL_POSTURE;
    c.set_target(&start, 0.0).unwrap();
    let mut settings = StreamSettings::new(3);
    settings.max_velocity = vec![0.5, 0.5, 1.0];
    settings.max_acceleration = vec![2.0, 2.0, 5.0];
    let stream = c.target_stream(settings).unwrap();
    let dt = 1e-3;
    let (mut tau, mut last_tau) = ([0.0; 3], None::<[f64; 3]>);
    let (mut last_x, mut last_v) = (start[0], 0.0);
    let (mut max_jump, mut max_lag) = (0.0_f64, 0.0_f64);
    let desired = |t: f64| {
        start[0] + 0.05 * (std::f64::consts::TAU * 0.5 * t).sin() + if t >= 2.0 { 0.2 } else { 0.0 }
    };
    for k in 0..4000 {
        let t = k as f64 * dt;
        if k % 100 == 0 {
            stream.send(t, &[desired(t), start[1], start[2]]).unwrap();
            if k == 1500 {
                // A repeated and an older sample: both refused and counted.
                for time in [t, t - 0.05] {
                    let e = stream.send(time, &[0.0, 0.0, 0.0]).unwrap_err();
                    assert!(e.to_string().contains("not later than"), "{e}");
                }
            }
        }
        c.step_into(dt, &theta, &[0.0; 3], None, None, &mut tau).unwrap();
        let target = c.stored_target().unwrap().to_vec();
        let (x, v) = (target[0], (target[0] - last_x) / dt);
        assert!(v.abs() <= 0.5 + 1e-9, "t = {t}: |v| = {v}");
        if k > 0 {
            assert!(
                ((v - last_v) / dt).abs() <= 2.0 + 1e-6,
                "t = {t}: |a| = {}",
                (v - last_v) / dt
            );
        }
        (last_x, last_v) = (x, v);
        if let Some(prev) = last_tau {
            for i in 0..3 {
                max_jump = max_jump.max((tau[i] - prev[i]).abs());
            }
        }
        last_tau = Some(tau);
        if (1.0..2.0).contains(&t) || t > 3.0 {
            max_lag = max_lag.max((x - desired(t)).abs());
        }
        // No overshoot of the 0.2 m jump: the stream never exceeds x₀ + 0.25 m (a plain
        // saturated second-order filter overshot the jump by 35 mm).
        assert!(x <= start[0] + 0.25 + 1e-4, "t = {t}: the reference overshoots to {x}");
    }
    let status = c.stream_status().unwrap();
    eprintln!("stream: {status:?}; lag {max_lag:.2e} m, largest torque change per cycle {max_jump:.3e} N·m");
    assert_eq!((status.accepted, status.rejected), (40, 2));
    assert!(!status.stale);
    // Measured: 6.5 mm (the extrapolation of a 10 Hz sine's samples) and 0.036 N·m.
    assert!(max_lag < 0.009, "the reference lags {max_lag} m behind the stream");
    assert!(max_jump < 0.05, "the torque changed {max_jump} N·m in one cycle");
}

/// A stream that stops goes stale after `stale_after`: the reference comes to rest at the
/// last sample (not extrapolating on), and a new sample resumes it.
#[test]
fn a_stream_that_stops_goes_stale_and_the_reference_rests_at_the_last_sample() {
    let (mut c, start) = paper_controller();
    let theta = flexbase::builtin::PAPER_INITIAL_POSTURE;
    let stream = c.target_stream(StreamSettings::new(3)).unwrap();
    let mut tau = [0.0; 3];
    // No target yet: the step reports it (and the fault policy holds).
    assert!(c.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau).is_err());
    for k in 0..5 {
        stream.send(0.1 * k as f64, &[start[0] + 0.01 * k as f64, start[1], start[2]]).unwrap();
        for _ in 0..100 {
            c.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau).unwrap();
        }
    }
    // Silence for 2 s: stale after 0.2 s, at rest at the last sample (x₀ + 0.04).
    for _ in 0..2000 {
        c.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau).unwrap();
    }
    let status = c.stream_status().unwrap();
    assert!(status.stale && status.age > 1.9, "{status:?}");
    let x = c.stored_target().unwrap()[0];
    assert!((x - (start[0] + 0.04)).abs() < 1e-6, "rests at {x}, not at the last sample");
    stream.send(10.0, &[start[0], start[1], start[2]]).unwrap();
    c.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau).unwrap();
    assert!(!c.stream_status().unwrap().stale);
    // Bad samples are refused by the sender.
    assert!(stream.send(f64::NAN, &start).is_err());
    assert!(stream.send(11.0, &[0.0; 2]).is_err());
    assert!(stream.send(11.0, &[f64::INFINITY, 0.0, 0.0]).is_err());
}

/// A sender thread (a sample every 100 µs or so) and the 1 kHz loop on another: never a torn
/// sample. Every
/// sample has x − x₀ = y − y₀ exactly, the reference starts with that too, and the two
/// coordinates go through the same filter with the same bounds, so the reference keeps it
/// bit for bit unless a read mixed two samples.
#[test]
fn a_sender_thread_never_tears_a_sample() {
    let (mut c, start) = paper_controller();
    let theta = flexbase::builtin::PAPER_INITIAL_POSTURE;
    let stream = c.target_stream(StreamSettings::new(3)).unwrap();
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let (s2, d2, angle) = (stream.clone(), done.clone(), start[2]);
    let sender = std::thread::spawn(move || {
        let mut k = 0u64;
        while !d2.load(std::sync::atomic::Ordering::Relaxed) && k < 1_000_000 {
            let d = 0.05 * ((k as f64) * 0.37).sin();
            s2.send(k as f64 * 0.01, &[d, d, angle]).unwrap();
            k += 1;
            std::thread::sleep(std::time::Duration::from_micros(100));
        }
        k
    });
    let mut tau = [0.0; 3];
    let mut steps = 0u64;
    // Until 300 samples were read (or 10⁷ steps: a bound on a starved sender).
    while c.stream_status().map_or(0, |s| s.accepted) < 300 && steps < 10_000_000 {
        if c.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau).is_ok() {
            let t = c.stored_target().unwrap();
            assert_eq!(t[0], t[1], "step {steps}: a torn sample");
        }
        steps += 1;
    }
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = sender.join().unwrap();
    let status = c.stream_status().unwrap();
    eprintln!("sent {sent}, {steps} steps, {status:?}");
    assert!(status.accepted >= 300, "{status:?}");
    assert_eq!(status.rejected, 0);
}

/// A pose stream turning about the world z axis at 0.5 rad/s (10 Hz samples): the reference
/// quaternion stays unit and follows; its rate is the quaternion derivative of a world
/// angular velocity bounded by `max_velocity[3]`, which the feed-forward turns back into
/// that angular velocity.
#[test]
fn a_pose_stream_is_filtered_on_so3() {
    let mut c = circle_spec(Some("velocity")).build(panda_mobile_6dof()).unwrap().controller;
    let ready = DVector::from_row_slice(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
    let start = c.target_at(&ready);
    c.set_target(&start, 0.0).unwrap();
    let mut settings = StreamSettings::new(7);
    settings.max_velocity[3] = 0.6;
    let stream = c.target_stream(settings).unwrap();
    let q0 = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        start[3], start[4], start[5], start[6],
    ));
    let at = |t: f64| {
        let q =
            nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), 0.5 * t) * q0;
        [start[0], start[1], start[2], q.w, q.i, q.j, q.k]
    };
    let mut tau = [0.0; 7];
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        if k % 100 == 0 {
            stream.send(t, &at(t)).unwrap();
        }
        c.step_into(1e-3, ready.as_slice(), &[0.0; 7], None, None, &mut tau).unwrap();
        let x = c.stored_target().unwrap();
        let norm = (3..7).map(|i| x[i] * x[i]).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-12, "t = {t}: |q| = {norm}");
    }
    // After 3 s the reference turns at the stream's rate, about z, and lags little.
    let x = c.stored_target().unwrap().to_vec();
    let (mut v, mut a) = ([0.0; 6], [0.0; 6]);
    let rate = c.target_rate().to_vec();
    c.task().target_velocity(&x, &rate, &[0.0; 7], &mut v, &mut a);
    assert!((v[5] - 0.5).abs() < 1e-3 && v[3].abs() < 1e-6 && v[4].abs() < 1e-6, "ω = {v:?}");
    let qr = nalgebra::Quaternion::new(x[3], x[4], x[5], x[6]);
    let d = at(3.0 - 1e-3);
    let angle =
        (qr * nalgebra::Quaternion::new(d[3], d[4], d[5], d[6]).conjugate()).vector().norm() * 2.0;
    assert!(angle < 0.02, "the reference lags {angle} rad");
}

/// Pick and place on the Panda (`scenarios/panda6_pick_place.toml`, waypoints): at the end
/// of each dwell (the pick at 2.5 s, the place at 8.5 s) the proposed controller's tool is
/// within 10⁻⁴ m of the target (measured 15–18 µm) where the reference's is millimetres
/// off (12–14 mm, the base's sag); the acceleration feed-forward lowers the largest error
/// in motion (20 → 13.5 mm); the energy balance closes below 10⁻⁸ J.
#[test]
fn pick_and_place_reaches_its_points_to_micrometres() {
    let text = include_str!("../../../../scenarios/panda6_pick_place.toml");
    let at = |trace: &Trace, t: f64| {
        let (time, e) = (trace.column("time").unwrap(), trace.column("e_t").unwrap());
        let k = time.iter().position(|s| *s >= t - 1e-9).unwrap();
        e[k]
    };
    let largest_in_motion = |trace: &Trace| {
        let (time, e) = (trace.column("time").unwrap(), trace.column("e_t").unwrap());
        time.iter().zip(e).filter(|(t, _)| **t <= 12.0).fold(0.0_f64, |m, (_, e)| m.max(*e))
    };
    let mut largest = Vec::new();
    for (variant, ff) in
        [("proposed", "acceleration"), ("proposed", "none"), ("reference", "acceleration")]
    {
        let mut spec = ScenarioSpec::from_toml_str(text).unwrap();
        spec.controller.variant = Some(variant.into());
        spec.controller.feedforward = Some(ff.into());
        spec.simulation.duration = Some(12.0);
        let trace = run(spec, panda_mobile_6dof());
        let (pick, place) = (at(&trace, 2.5), at(&trace, 8.5));
        let residual = trace.max_abs("energy_residual").unwrap();
        eprintln!(
            "pick and place, {variant} {ff}: e_t at the pick {pick:.2e} m, at the place {place:.2e} m, \
             largest in motion {:.2e} m, energy residual {residual:.1e} J",
            largest_in_motion(&trace)
        );
        assert!(residual < 1e-8, "{variant} {ff}: {residual:e} J");
        if variant == "proposed" {
            assert!(pick < 1e-4 && place < 1e-4, "{variant} {ff}: {pick:e}, {place:e}");
        } else {
            assert!(pick > 5e-3 && place > 5e-3, "the reference should sag: {pick:e}, {place:e}");
        }
        largest.push(largest_in_motion(&trace));
    }
    assert!(largest[0] < 0.8 * largest[1], "feed-forward in motion: {largest:?}");
}

/// Waypoints: value, rate and acceleration consistent by central differences, at rest at
/// every waypoint, holding after the last; bad rows refused naming the row.
#[test]
fn waypoint_paths_are_smooth_rest_at_each_point_and_bad_rows_are_refused() {
    let signal = Signal {
        offset: vec![1.0, -1.0],
        amplitude: vec![0.0; 2],
        shape: Shape::Constant,
        quadrature: Vec::new(),
        waypoints: vec![(1.0, vec![0.2, 0.0]), (1.5, vec![0.2, 0.0]), (3.0, vec![-0.1, 0.4])],
    };
    let eval = |t: f64| {
        let (mut v, mut r, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        signal.eval(t, &mut v, &mut r);
        signal.eval_acceleration(t, &mut a);
        (v, r, a)
    };
    let h = 1e-6;
    for k in 1..400 {
        let t = 0.01 * k as f64 + 1e-4;
        let (_, r, a) = eval(t);
        let ((vp, rp, _), (vm, rm, _)) = (eval(t + h), eval(t - h));
        for i in 0..2 {
            assert!(((vp[i] - vm[i]) / (2.0 * h) - r[i]).abs() < 1e-6, "t = {t}: rate");
            assert!(((rp[i] - rm[i]) / (2.0 * h) - a[i]).abs() < 1e-4, "t = {t}: acceleration");
        }
    }
    for (t, expected) in [
        (0.0, [1.0, -1.0]),
        (1.0, [1.2, -1.0]),
        (1.2, [1.2, -1.0]),
        (3.0, [0.9, -0.6]),
        (9.0, [0.9, -0.6]),
    ] {
        let (v, r, _) = eval(t);
        assert!(
            (v[0] - expected[0]).abs() < 1e-12 && (v[1] - expected[1]).abs() < 1e-12,
            "t = {t}: {v:?}"
        );
        assert!(r.iter().all(|x| x.abs() < 1e-12), "t = {t}: at rest, rate {r:?}");
    }
    let text = include_str!("../../../../scenarios/panda6_pick_place.toml");
    for (from, to, needle) in [
        ("[2.5, 0.0, 0.0, -0.1,", "[1.0, 0.0, 0.0, -0.1,", "target.waypoints[1]"),
        ("[4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]", "[4.0, 0.0]", "target.waypoints[2]"),
        ("[1.5, 0.0, 0.0, -0.1,", "[-1.5, 0.0, 0.0, -0.1,", "target.waypoints[0]"),
    ] {
        let bad = text.replacen(from, to, 1);
        assert_ne!(bad, text, "{from}");
        let err = ScenarioSpec::from_toml_str(&bad)
            .unwrap()
            .build(panda_mobile_6dof())
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains(needle), "{needle}: {err}");
    }
}

/// A pose stream with the acceleration feed-forward (the Panda circle's controller, 10 Hz
/// samples of a 0.1 m circle at 0.5 Hz): the feed-forward's acceleration is low-passed, so
/// the torque has no step when a sample arrives (the largest change per 1 ms cycle stays
/// near the smooth motion's); `set_target` is refused while streaming; an explicit target
/// restarts the reference there.
#[test]
fn a_pose_stream_with_the_acceleration_feedforward_has_no_torque_steps() {
    let mut c = circle_spec(Some("acceleration")).build(panda_mobile_6dof()).unwrap().controller;
    let ready = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    let start = c.target_at(&DVector::from_row_slice(&ready));
    c.set_target(&start, 0.0).unwrap();
    let stream = c.target_stream(StreamSettings::new(7)).unwrap();
    assert_eq!(c.set_target(&start, 0.0), Err(flexbase::controller::ControlError::Streaming));
    let circle = |t: f64| {
        let w = std::f64::consts::TAU * 0.5;
        let mut x = start.clone();
        x[0] += 0.1 * (1.0 - (w * t).cos());
        x[1] += 0.1 * (w * t).sin();
        x
    };
    let (mut tau, mut last) = ([0.0; 7], None::<[f64; 7]>);
    let (mut at_samples, mut between) = (0.0_f64, 0.0_f64);
    for k in 0..4000 {
        let t = k as f64 * 1e-3;
        if k % 100 == 0 {
            stream.send(t, &circle(t)).unwrap();
        }
        c.step_into(1e-3, &ready, &[0.0; 7], None, None, &mut tau).unwrap();
        if let (Some(prev), true) = (last, t > 1.0) {
            let jump = (0..7).fold(0.0_f64, |m, i| m.max((tau[i] - prev[i]).abs()));
            if k % 100 == 0 {
                at_samples = at_samples.max(jump);
            } else {
                between = between.max(jump);
            }
        }
        last = Some(tau);
    }
    eprintln!("pose stream, acceleration feed-forward: largest torque change per cycle at a sample {at_samples:.3e} N·m, between samples {between:.3e} N·m");
    assert!(
        at_samples < 3.0 * between.max(1e-3),
        "a step at the samples: {at_samples} vs {between}"
    );
    // An explicit target restarts the reference at rest there.
    let here = circle(4.0);
    c.step_into(1e-3, &ready, &[0.0; 7], Some(&here), None, &mut tau).unwrap();
    c.step_into(1e-3, &ready, &[0.0; 7], None, None, &mut tau).unwrap();
    let x = c.stored_target().unwrap();
    assert!((x[0] - here[0]).abs() < 1e-3, "the reference jumped back: {} vs {}", x[0], here[0]);
}

/// The planar angle crossing ±π in a stream: the reference turns the short way.
#[test]
fn a_planar_stream_crossing_pi_turns_the_short_way() {
    let (mut c, start) = paper_controller();
    let theta = flexbase::builtin::PAPER_INITIAL_POSTURE;
    let stream = c.target_stream(StreamSettings::new(3)).unwrap();
    let pi = std::f64::consts::PI;
    let mut tau = [0.0; 3];
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        if k % 100 == 0 {
            // From π − 0.2 up through π to −π + 0.2 (wrapped as atan2 gives it).
            let a = pi - 0.2 + 0.4 * t / 2.0;
            let wrapped = a - std::f64::consts::TAU * (a / std::f64::consts::TAU).round();
            stream.send(t, &[start[0], start[1], wrapped]).unwrap();
        }
        c.step_into(1e-3, &theta, &[0.0; 3], None, None, &mut tau).unwrap();
        let angle = c.stored_target().unwrap()[2];
        assert!((angle - pi).abs() < 0.3, "t = {t}: the reference angle {angle} went the long way");
    }
}
