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
