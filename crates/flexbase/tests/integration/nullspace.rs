//! The joint-space (null-space) potential for a redundant arm: its torque is the gradient
//! of its potential, it leaves the base estimate alone, it stops the self-motion drift of
//! the 7-DoF arm under a 6-D task, and the energy balance is unaffected.

use flexbase::controller::nullspace::cartesian_stiffness;
use flexbase::controller::Controller;
use flexbase::scenario::ScenarioSpec;
use flexbase::sim::{Simulation, Trace};
use nalgebra::{DMatrix, DVector};

use crate::common::bench_models;

const SCENARIO: &str = include_str!("../../../../scenarios/bench_6p7_nullspace.toml");

fn spec(duration: f64, nullspace: bool) -> ScenarioSpec {
    let mut spec = ScenarioSpec::from_toml_str(SCENARIO).unwrap();
    spec.simulation.duration = Some(duration);
    if !nullspace {
        spec.controller.nullspace = None;
    }
    spec
}

fn controllers() -> (Controller, Controller) {
    let with = spec(1.0, true).build(bench_models::bench_6p7()).unwrap().controller;
    let without = spec(1.0, false).build(bench_models::bench_6p7()).unwrap().controller;
    (with, without)
}

/// τ_n = −∂V_n/∂θ − D_n θ̇ by central differences of the reported potential, the parts
/// add up, V_0 carries −V_n, and x̄_b is bit-identical with and without the potential.
#[test]
fn nullspace_torque_is_the_gradient_of_its_potential_and_leaves_the_estimate_alone() {
    let (mut with, mut without) = controllers();
    let theta = DVector::from_row_slice(&[0.35, 0.6, 0.15, -1.0, -0.25, 0.85, 0.3]);
    let theta_dot = DVector::from_row_slice(&[0.1, -0.2, 0.3, 0.05, -0.1, 0.2, -0.3]);
    let target =
        without.target_at(&DVector::from_row_slice(&[0.3, 0.7, 0.1, -1.1, -0.2, 0.8, 0.4]));
    let a = with.step(&theta, &theta_dot, &target, None).unwrap().clone();
    let b = without.step(&theta, &theta_dot, &target, None).unwrap().clone();
    assert_eq!(a.base_estimate, b.base_estimate, "V_n must not move the base estimate");
    assert!((a.potential_v0 - (b.potential_v0 - a.nullspace_potential)).abs() < 1e-12);
    assert!(a.nullspace_potential > 0.0);
    let ns = with.settings().nullspace.clone().unwrap();
    let damping = -&ns.damping * &theta_dot;
    let h = 1e-6;
    for i in 0..7 {
        let mut vn = [0.0; 2];
        for (k, s) in [(0, 1.0), (1, -1.0)] {
            let mut t = theta.clone();
            t[i] += s * h;
            vn[k] = with.step(&t, &theta_dot, &target, None).unwrap().nullspace_potential;
        }
        let gradient = (vn[0] - vn[1]) / (2.0 * h);
        let expected = -gradient + damping[i];
        assert!(
            (a.tau_nullspace[i] - expected).abs() < 1e-7,
            "joint {i}: τ_n {} vs −∂V_n/∂θ − D_n θ̇ {expected}",
            a.tau_nullspace[i]
        );
        let sum = b.tau[i] + a.tau_nullspace[i];
        assert!((a.tau[i] - sum).abs() < 1e-12 * (1.0 + sum.abs()), "joint {i}: parts");
    }
}

fn run(nullspace: bool, duration: f64) -> Trace {
    let s = spec(duration, nullspace).build(bench_models::bench_6p7()).unwrap();
    let mut sim =
        Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
    sim.run(|_, _| {}).unwrap();
    sim.into_trace()
}

/// The redundancy claim: pushed along the self-motion at 0.5 rad/s, the elbow drifts on
/// without the potential (about 0.25 rad per 0.5 s) and is brought back with it; the tool
/// stays near its target both ways and the energy balance is no worse with the potential.
#[test]
fn nullspace_potential_stops_the_elbow_drift_with_the_energy_balance_intact() {
    let duration = 1.5;
    let (on, off) = (run(true, duration), run(false, duration));
    let deviation = |t: &Trace| {
        let mut sq = 0.0_f64;
        for j in 1..=7 {
            let c = t.column(&format!("q_arm_joint{j}")).unwrap();
            sq += (c[c.len() - 1] - c[0]).powi(2);
        }
        sq.sqrt()
    };
    let (d_on, d_off) = (deviation(&on), deviation(&off));
    eprintln!("elbow deviation after {duration} s: with V_n {d_on:.4} rad, without {d_off:.4} rad");
    assert!(d_off > 0.5, "without V_n the self-motion should drift on: {d_off} rad");
    assert!(d_on < 0.05, "with V_n the elbow should come back: {d_on} rad");
    for t in [&on, &off] {
        let e_t = t.last("e_t").unwrap();
        assert!(e_t < 2e-3, "tool error {e_t} m");
    }
    let (r_on, r_off) =
        (on.max_abs("energy_residual").unwrap(), off.max_abs("energy_residual").unwrap());
    eprintln!("energy residual: with {r_on:e} J, without {r_off:e} J");
    // Both are the RK4 error of this stiff base at 1 ms (they fall as h⁴), not a missing
    // term: a wrong V_n or D_n power would show at the 1e-1 J scale of the push.
    assert!(r_on < 1e-6 && r_on < 2.0 * r_off + 1e-9, "with {r_on:e} J, without {r_off:e} J");
}

/// The static price: the Cartesian stiffness (J K_θ⁻¹ Jᵀ)⁻¹ with K_θ = JᵀK_dJ + K_n is at
/// least K_d (in the K_d metric), tends to K_d as K_n → 0, and its excess grows with K_n.
#[test]
fn nullspace_stiffness_raises_the_cartesian_stiffness_by_a_bounded_amount() {
    let (with, _) = controllers();
    let model = with.model().clone();
    let mut data = flexbase::Data::new(&model);
    let mut q = DVector::zeros(model.dof());
    let theta = [0.3, 0.7, 0.1, -1.1, -0.2, 0.8, 0.4];
    q.rows_mut(6, 7).copy_from_slice(&theta);
    flexbase::forward_kinematics(&model, &mut data, &q);
    let frame = model.tool_frame().unwrap();
    let jac = flexbase::frame_jacobian(&model, &mut data, frame).clone();
    let jm = DMatrix::from_fn(6, 7, |r, c| jac[(r, 6 + c)]);
    let kd = DMatrix::from_diagonal(&DVector::from_row_slice(&[
        1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0,
    ]));
    let kd_inv_sqrt = DMatrix::from_diagonal(&kd.diagonal().map(|v: f64| 1.0 / v.sqrt()));
    let mut last = 1.0;
    for kn in [1e-3, 0.1, 2.0, 10.0] {
        let k_theta = jm.transpose() * &kd * &jm + DMatrix::identity(7, 7) * kn;
        let k = cartesian_stiffness(&jm, &k_theta).unwrap();
        let rel = &kd_inv_sqrt * &k * &kd_inv_sqrt;
        let eig = rel.symmetric_eigen().eigenvalues;
        let (lo, hi) = (eig.min(), eig.max());
        eprintln!("K_n = {kn}: K_eff / K_d in [{lo:.5}, {hi:.5}]");
        assert!(lo > 1.0 - 1e-9, "K_n = {kn}: stiffness below K_d ({lo})");
        assert!(hi >= last - 1e-12, "K_n = {kn}: excess must grow with K_n");
        if kn == 1e-3 {
            assert!(hi - 1.0 < 1e-3, "K_n → 0 must give K_d ({hi})");
        }
        last = hi;
    }
    // The shipped K_n = 2 N·m/rad: documented as at most +31 % in docs/scenarios.md.
    let ns = with.settings().nullspace.clone().unwrap();
    let k_theta = jm.transpose() * &kd * &jm + &ns.stiffness;
    let rel = &kd_inv_sqrt * cartesian_stiffness(&jm, &k_theta).unwrap() * &kd_inv_sqrt;
    let hi = rel.symmetric_eigen().eigenvalues.max();
    assert!((1.25..1.35).contains(&hi), "shipped K_n stiffens by {hi}");
}

// ---- The projected null space (NullSpaceProjection::Static, ::DynamicallyConsistent) ----

use flexbase::controller::NullSpaceProjection;

use crate::common::{panda_mobile_6dof, Rng};

const PANDA6_REACH: &str = include_str!("../../../../scenarios/panda6_reach_nullspace.toml");
const PANDA6_WRENCH: &str = include_str!("../../../../scenarios/panda6_wrench_nullspace.toml");

/// The Panda 6-DoF scenario `text` with the null-space term projected by `projection`
/// (`None`: without a null-space term).
fn panda_spec(text: &str, projection: Option<NullSpaceProjection>, duration: f64) -> ScenarioSpec {
    let mut spec = ScenarioSpec::from_toml_str(text).unwrap();
    spec.simulation.duration = Some(duration);
    match projection {
        None => spec.controller.nullspace = None,
        Some(p) => spec.controller.nullspace.as_mut().unwrap().projection = Some(p.name().into()),
    }
    spec
}

fn panda_controller(projection: Option<NullSpaceProjection>) -> Controller {
    panda_spec(PANDA6_REACH, projection, 1.0).build(panda_mobile_6dof()).unwrap().controller
}

/// The task Jacobian's arm columns `J_m` (6×7, the pose task's world-aligned frame
/// Jacobian) and `W` (I, or the arm block of M⁻¹) of `controller`'s model at `(x̄, θ)`,
/// computed here from the kinematics and CRBA, independently of the law.
fn jacobian_and_weight(
    controller: &Controller,
    xbar: &DVector<f64>,
    theta: &DVector<f64>,
    projection: NullSpaceProjection,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let model = controller.model();
    let (m, n) = (model.base_dof(), model.arm_dof());
    let mut data = flexbase::Data::new(model);
    let mut q = DVector::zeros(m + n);
    q.rows_mut(0, m).copy_from(xbar);
    q.rows_mut(m, n).copy_from(theta);
    flexbase::forward_kinematics(model, &mut data, &q);
    let jac = flexbase::frame_jacobian(model, &mut data, controller.task_frame()).clone();
    let jm = DMatrix::from_fn(6, n, |r, c| jac[(r, m + c)]);
    let w = match projection {
        NullSpaceProjection::DynamicallyConsistent => {
            let inv = flexbase::mass_matrix(model, &mut data, &q).clone().try_inverse().unwrap();
            inv.view((m, m), (n, n)).into_owned()
        }
        _ => DMatrix::identity(n, n),
    };
    (jm, w)
}

/// At random states of the Panda on its 6-DoF base, for both projections: the law's
/// null-space torque equals `Nᵀ(−K_n(θ − θ_n)) − Nᵀ D_n N θ̇` with `Nᵀ = I − J_mᵀ(J_m W
/// J_mᵀ)⁻¹J_m W` formed densely here; it does not act on the task (`J_m W τ_n = 0`); the
/// reported non-conservative part is `(Nᵀ − I)(−K_n(θ − θ_n))`, whose power is
/// `−(J_mθ̇)ᵀ(J_m W J_mᵀ)⁻¹J_m W τ_0` (zero along pure self-motion); the projected damping
/// dissipates; the rest of τ and the base estimate are bit-identical to the controller
/// without a null-space term.
#[test]
fn projected_nullspace_torque_matches_the_dense_projector_and_leaves_the_rest_alone() {
    let mut rng = Rng::new(0x9A11_5EED);
    let mut without = panda_controller(None);
    let ready = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    for projection in [NullSpaceProjection::Static, NullSpaceProjection::DynamicallyConsistent] {
        let mut with = panda_controller(Some(projection));
        let ns = with.settings().nullspace.clone().unwrap();
        let mut worst = 0.0_f64;
        for case in 0..20 {
            let theta = DVector::from_fn(7, |i, _| ready[i] + rng.uniform(-0.4, 0.4));
            let mut theta_dot = rng.vector(7, -0.5, 0.5);
            let goal = DVector::from_fn(7, |i, _| theta[i] + rng.uniform(-0.1, 0.1));
            let target = without.target_at(&goal);
            let b = without.step(&theta, &theta_dot, &target, None).unwrap().clone();
            let (jm, w) = jacobian_and_weight(&with, &b.base_estimate, &theta, projection);
            if case == 0 {
                // Pure self-motion: θ̇ along the kernel of J_m.
                let eig = (jm.transpose() * &jm).symmetric_eigen();
                let k = eig.eigenvalues.imin();
                theta_dot = eig.eigenvectors.column(k).into_owned() * 0.5;
            }
            let b = without.step(&theta, &theta_dot, &target, None).unwrap().clone();
            let a = with.step(&theta, &theta_dot, &target, None).unwrap().clone();
            assert_eq!(a.base_estimate, b.base_estimate, "{projection:?}: the estimate moved");
            let y = &jm * &w;
            let a_inv = (&y * jm.transpose()).try_inverse().unwrap();
            let nt = DMatrix::identity(7, 7) - jm.transpose() * &a_inv * &y;
            let tau0 = -&ns.stiffness * (&theta - &ns.posture);
            let expected = &nt * &tau0 - &nt * &ns.damping * nt.transpose() * &theta_dot;
            let scale = 1.0 + tau0.amax() + theta_dot.amax();
            let err = (&a.tau_nullspace - &expected).amax() / scale;
            worst = worst.max(err);
            assert!(err < 1e-9, "{projection:?} case {case}: τ_n off by {err:e}");
            assert!(!a.nullspace_regularised, "{projection:?}: regularised near the ready pose");
            let leak = (&y * &a.tau_nullspace).amax() / (y.amax() * scale);
            assert!(leak < 1e-10, "{projection:?}: J_m W τ_n = {leak:e}");
            let residual = &nt * &tau0 - &tau0;
            let r_err = (&a.tau_nullspace_projection - &residual).amax() / scale;
            assert!(r_err < 1e-9, "{projection:?}: the projection's part off by {r_err:e}");
            let power = theta_dot.dot(&a.tau_nullspace_projection);
            let formula = -(&jm * &theta_dot).dot(&(&a_inv * &y * &tau0));
            assert!((power - formula).abs() < 1e-9 * scale * scale, "{power} vs {formula}");
            if case == 0 {
                assert!(power.abs() < 1e-9 * scale, "self-motion: P_ns = {power:e} W");
            }
            let damping_power =
                -(nt.transpose() * &theta_dot).dot(&(&ns.damping * nt.transpose() * &theta_dot));
            assert!(damping_power <= 1e-15, "the projected damping must dissipate");
            for i in 0..7 {
                let rest = a.tau[i] - a.tau_nullspace[i];
                assert!((rest - b.tau[i]).abs() < 1e-12 * (1.0 + b.tau[i].abs()), "joint {i}");
            }
            assert_eq!(a.nullspace_potential, 0.5 * (&theta - &ns.posture).dot(&-&tau0));
        }
        eprintln!("{projection:?}: worst relative τ_n error {worst:e}");
    }
}

/// The unit vector of the kernel of J_m at the last state of `trace` (the self-motion
/// direction), from the controller's model at the logged estimate.
fn self_motion_direction(controller: &Controller, trace: &Trace) -> DVector<f64> {
    let theta = arm_angles(trace, None);
    let xbar = DVector::from_fn(6, |i, _| {
        let names = ["x", "y", "z", "roll", "pitch", "yaw"];
        trace.last(&format!("base_estimate_base_{}", names[i])).unwrap()
    });
    let (jm, _) = jacobian_and_weight(controller, &xbar, &theta, NullSpaceProjection::Static);
    let eig = (jm.transpose() * &jm).symmetric_eigen();
    eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned()
}

/// θ at time `t` (the last row for `None`).
fn arm_angles(trace: &Trace, t: Option<f64>) -> DVector<f64> {
    let time = trace.column("time").unwrap();
    let row = match t {
        None => time.len() - 1,
        Some(t) => time.iter().position(|&s| s >= t - 1e-9).unwrap(),
    };
    DVector::from_fn(7, |i, _| trace.column(&format!("q_panda_joint{}", i + 1)).unwrap()[row])
}

fn panda_run(
    text: &str,
    projection: Option<NullSpaceProjection>,
    duration: f64,
) -> (Controller, Trace) {
    let s = panda_spec(text, projection, duration).build(panda_mobile_6dof()).unwrap();
    let controller = s.controller.clone();
    let mut sim =
        Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
    sim.run(|_, _| {}).unwrap();
    (controller, sim.into_trace())
}

/// The redundancy claim on the Panda's 6-DoF base, the 20 s reach and wrench runs: with the
/// projected null-space stiffness the static tool error is that of the run without a
/// null-space term (within 2×; µm), where the unprojected potential leaves millimetres; the
/// elbow is held (its self-motion over the last 10 s of the reach, and over the whole
/// wrench run, ≤ 10⁻³ rad, where without the term it drifts by 10⁻¹ rad); the energy
/// balance, with the projection's named power term, closes below 10⁻⁸ J, and the projected
/// damping only dissipates.
#[test]
fn projected_nullspace_holds_the_elbow_without_moving_the_task_equilibrium() {
    use NullSpaceProjection::{DynamicallyConsistent, Static, Unprojected};
    for (name, text, window) in [("reach", PANDA6_REACH, 10.0), ("wrench", PANDA6_WRENCH, 0.0)] {
        let mut results = Vec::new();
        for projection in [None, Some(Unprojected), Some(Static), Some(DynamicallyConsistent)] {
            let (controller, trace) = panda_run(text, projection, 20.0);
            let (mut e_t, mut e_r) = (trace.last("e_t").unwrap(), trace.last("e_r").unwrap());
            if name == "wrench" {
                // The static error is the deviation from the designed compliance K_t⁻¹F
                // (F = (0, 20, −20) N, K_t = 1500 N/m) in translation; in orientation
                // that from the run without a null-space term (below).
                let designed = [0.0, 20.0 / 1500.0, -20.0 / 1500.0];
                e_t = (0..3)
                    .map(|i| {
                        (trace.last(["error_x", "error_y", "error_z"][i]).unwrap() - designed[i])
                            .powi(2)
                    })
                    .sum::<f64>()
                    .sqrt();
                e_r = f64::NAN;
            }
            let n_hat = self_motion_direction(&controller, &trace);
            let drift =
                n_hat.dot(&(arm_angles(&trace, None) - arm_angles(&trace, Some(window)))).abs();
            let residual = trace.max_abs("energy_residual").unwrap();
            let damping = trace.column("energy_arm_damping").unwrap();
            assert!(
                damping.windows(2).all(|w| w[1] <= w[0] + 1e-12),
                "{name}: arm damping gains energy"
            );
            let ns_energy = trace.last("energy_nullspace_projection").unwrap();
            eprintln!(
                "{name} {projection:?}: e_t {e_t:.3e} m, e_r {e_r:.3e} rad, self-motion {window}–20 s \
                 {drift:.2e} rad, ∫P_ns {ns_energy:.3e} J, energy residual {residual:.2e} J"
            );
            assert!(residual < 1e-8, "{name} {projection:?}: energy residual {residual:e} J");
            if matches!(projection, None | Some(Unprojected)) {
                assert_eq!(ns_energy, 0.0);
            }
            results.push((e_t, e_r, drift));
        }
        let (plain, unprojected) = (results[0], results[1]);
        // Reach: 3.6 mm against 3.7 µm; wrench: 1.2·10⁻⁴ m against 1.8·10⁻⁵ m.
        let fight = if name == "reach" { 100.0 } else { 3.0 };
        assert!(
            unprojected.0 > fight * plain.0,
            "{name}: the unprojected potential should fight the task"
        );
        for (i, r) in results.iter().enumerate().skip(2) {
            assert!(r.0 < 2.0 * plain.0, "{name} run {i}: {r:?} vs {plain:?}");
            assert!(name == "wrench" || r.1 < 2.0 * plain.1, "{name} run {i}: {r:?} vs {plain:?}");
            assert!(r.2 <= 1e-3, "{name} run {i}: the elbow drifted {} rad", r.2);
        }
        if name == "reach" {
            assert!(
                plain.2 > 1e-2,
                "without a null-space term the elbow should drift: {}",
                plain.2
            );
        }
    }
}

/// Through the Panda's stretched singularity (joints 1, 3 and 5 collinear at θ = 0), both
/// projections stay finite and continuous, with no torque spike: the path from the ready
/// pose to θ = 0 in 2000 steps, the target held at the ready pose. The regularisation is
/// reported near the singularity and not at the ready pose.
#[test]
fn projected_nullspace_is_bounded_and_continuous_through_the_stretched_singularity() {
    let ready = DVector::from_row_slice(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]);
    let theta_dot = DVector::from_row_slice(&[0.1, -0.1, 0.2, 0.1, -0.2, 0.1, 0.3]);
    for projection in [NullSpaceProjection::Static, NullSpaceProjection::DynamicallyConsistent] {
        let mut c = panda_controller(Some(projection));
        let target = c.target_at(&ready);
        let steps = 2000;
        let (mut last, mut largest_jump, mut largest) = (None::<DVector<f64>>, 0.0_f64, 0.0_f64);
        let mut regularised_at = None;
        for k in 0..=steps {
            let s = k as f64 / steps as f64;
            let theta = &ready * (1.0 - s);
            let out = c.step(&theta, &theta_dot, &target, None).unwrap();
            assert!(out.tau.iter().all(|t| t.is_finite()), "{projection:?} s = {s}");
            let tau_n = out.tau_nullspace.clone();
            if out.nullspace_regularised && regularised_at.is_none() {
                regularised_at = Some(s);
            }
            largest = largest.max(tau_n.amax());
            if let Some(prev) = &last {
                largest_jump = largest_jump.max((&tau_n - prev).amax());
            }
            last = Some(tau_n);
        }
        let at = regularised_at.expect("the regularisation must engage at the singularity");
        eprintln!(
            "{projection:?}: regularised from s = {at:.4}; largest |τ_n| {largest:.3} N·m, \
             largest change per step {largest_jump:.2e} N·m"
        );
        assert!(at > 0.5, "{projection:?}: regularised already at s = {at}");
        // |K_n (θ − θ_n)| ≤ 2·|ready| ≈ 6 N·m and |D_n θ̇| ≤ 0.3 N·m bound the unprojected
        // term; the regularised pseudo-inverse may amplify it by a bounded factor only.
        assert!(largest < 30.0, "{projection:?}: |τ_n| reached {largest} N·m");
        assert!(largest_jump < 0.1, "{projection:?}: τ_n jumped {largest_jump} N·m in one step");
    }
}

/// A projection name or threshold that is not allowed is refused, naming the key.
#[test]
fn bad_projection_settings_are_refused_naming_the_key() {
    for (key, value, message) in [
        ("projection", "\"sideways\"", "`controller.nullspace.projection`"),
        ("singular_value_threshold", "1.5", "singular_value_threshold"),
        ("singular_value_threshold", "0.0", "singular_value_threshold"),
    ] {
        let line = format!("{key} = {value}");
        let text = if key == "projection" {
            PANDA6_REACH.replace("projection = \"static\"", &line)
        } else {
            PANDA6_REACH
                .replace("projection = \"static\"", &format!("projection = \"static\"\n{line}"))
        };
        let spec = ScenarioSpec::from_toml_str(&text).unwrap();
        let err = match spec.build(panda_mobile_6dof()) {
            Ok(_) => panic!("{key} = {value} was accepted"),
            Err(e) => e.to_string(),
        };
        assert!(err.contains(message), "{key} = {value}: {err}");
    }
}

/// Assumptions 1 and 2 (`flexbase check`) with the null-space term: the term does not depend
/// on x_b, so α_g, α_c and the contraction bound are those of the controller without it,
/// bit for bit, for every projection; both hold on the Panda's 6-DoF base.
#[test]
fn assumptions_are_unchanged_by_the_nullspace_term() {
    use flexbase::controller::assumptions::{check_assumptions, SampleRegion};
    let region = |c: &Controller| SampleRegion {
        samples: 200,
        base_box: vec![0.05; 6],
        arm_ranges: None,
        targets: vec![c
            .clone()
            .target_at(&DVector::from_row_slice(&[0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]))],
        seed: 2306,
    };
    let plain = panda_controller(None);
    let reference = check_assumptions(&plain, &region(&plain));
    assert!(reference.assumption1 && reference.assumption2, "{reference:?}");
    for projection in [
        NullSpaceProjection::Unprojected,
        NullSpaceProjection::Static,
        NullSpaceProjection::DynamicallyConsistent,
    ] {
        let c = panda_controller(Some(projection));
        let report = check_assumptions(&c, &region(&c));
        assert_eq!(report, reference, "{projection:?}");
    }
}
