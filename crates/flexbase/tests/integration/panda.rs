//! The Panda on a compliant mobile platform (`models/panda_mobile_*`, `scenarios/panda*`):
//! the URDF against the Panda's published Denavit-Hartenberg table, the two base variants
//! sharing one arm, the scenario families, and the spatial claim at an equilibrium: the
//! proposed controller leaves orders of magnitude less static pose error than the
//! reference. (The kernel identities run on these models in `identities.rs`.)

use flexbase::controller::assumptions::{check_assumptions, SampleRegion};
use flexbase::controller::{Controller, ControllerSettings, Iterations, TaskPotential, Variant};
use flexbase::scenario::{Scenario, ScenarioSpec};
use flexbase::sim::{Inputs, Signal, Simulation};
use flexbase::{forward_kinematics, gravity_torques, mass_matrix, Data, Model};
use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::common::{panda_mobile_3dof, panda_mobile_6dof, Rng};

/// The Panda's modified (Craig) DH table, franka_description / Gaz et al. 2019:
/// `(a_{i−1} (m), d_i (m), α_{i−1} (rad))` for joints 1..7.
const DH: [(f64, f64, f64); 7] = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.316, std::f64::consts::FRAC_PI_2),
    (0.0825, 0.0, std::f64::consts::FRAC_PI_2),
    (-0.0825, 0.384, -std::f64::consts::FRAC_PI_2),
    (0.0, 0.0, std::f64::consts::FRAC_PI_2),
    (0.088, 0.0, std::f64::consts::FRAC_PI_2),
];
/// Flange offset along joint 7's axis (m).
const FLANGE: f64 = 0.107;
/// Where the URDF mounts `panda_link0` on the platform (m, platform frame, at x_b = 0).
const MOUNT: [f64; 3] = [0.2, 0.0, 0.5];

const PANDA3_REACH: &str = include_str!("../../../../scenarios/panda3_reach_proposed.toml");
const PANDA6_REACH: &str = include_str!("../../../../scenarios/panda6_reach_proposed.toml");

/// The ready posture θ = (0, −π/4, 0, −3π/4, 0, π/2, π/4) (rad).
fn ready() -> DVector<f64> {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    DVector::from_row_slice(&[0.0, -FRAC_PI_4, 0.0, -3.0 * FRAC_PI_4, 0.0, FRAC_PI_2, FRAC_PI_4])
}

/// A random arm posture inside the joint limits (rad).
fn random_theta(model: &Model, rng: &mut Rng) -> DVector<f64> {
    let arm = &model.joints()[model.base_dof()..];
    DVector::from_iterator(
        arm.len(),
        arm.iter().map(|j| rng.uniform(j.limits.lower.unwrap(), j.limits.upper.unwrap())),
    )
}

/// (x_b, θ) stacked.
fn stack(xb: &DVector<f64>, theta: &DVector<f64>) -> DVector<f64> {
    DVector::from_iterator(xb.len() + theta.len(), xb.iter().chain(theta.iter()).copied())
}

#[test]
fn urdf_kinematics_match_the_modified_dh_table() {
    // The flange pose from the URDF chain (at x_b = 0) against the product of the DH
    // transforms Rx(α_{i−1}) Tx(a_{i−1}) Rz(θ_i) Tz(d_i), at random postures in the limits.
    for model in [panda_mobile_3dof(), panda_mobile_6dof()] {
        let flange = model.frame_index("panda_link8").unwrap();
        let mut data = Data::new(&model);
        let mut rng = Rng::new(2019);
        for k in 0..20 {
            let theta = if k == 0 { ready() } else { random_theta(&model, &mut rng) };
            let xb = DVector::zeros(model.base_dof());
            forward_kinematics(&model, &mut data, &stack(&xb, &theta));
            let mut t = Isometry3::from_parts(
                Translation3::from(Vector3::from(MOUNT)),
                UnitQuaternion::identity(),
            );
            for (i, &(a, d, alpha)) in DH.iter().enumerate() {
                t *= Isometry3::from_parts(
                    Translation3::new(a, 0.0, 0.0),
                    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), alpha),
                );
                t *= Isometry3::from_parts(
                    Translation3::new(0.0, 0.0, d),
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta[i]),
                );
            }
            t *= Translation3::new(0.0, 0.0, FLANGE);
            let dp = (data.frame_positions()[flange] - t.translation.vector).amax();
            let dr = (data.frame_rotations()[flange]
                - t.rotation.to_rotation_matrix().into_inner())
            .amax();
            assert!(
                dp < 1e-12 && dr < 1e-12,
                "{} θ = {theta}: Δp {dp:e} m, ΔR {dr:e}",
                model.name()
            );
        }
    }
}

#[test]
fn every_arm_joint_has_limits_and_the_ready_posture_is_inside() {
    for model in [panda_mobile_3dof(), panda_mobile_6dof()] {
        let theta = ready();
        for (i, j) in model.joints()[model.base_dof()..].iter().enumerate() {
            let l = &j.limits;
            let (lo, hi) = (l.lower.unwrap(), l.upper.unwrap());
            assert!(
                lo < theta[i] && theta[i] < hi,
                "{}: {} = {} outside",
                model.name(),
                j.name,
                theta[i]
            );
            assert!(l.velocity.unwrap() > 0.0 && l.effort.unwrap() > 0.0, "{}", j.name);
        }
    }
}

#[test]
fn both_bases_carry_the_same_platform_and_arm() {
    // Textually: everything from the platform on is one block in both files.
    let tail = |s: &'static str| &s[s.find("<!-- ASSUMPTION (the platform)").unwrap()..];
    assert_eq!(
        tail(include_str!("../../../../models/panda_mobile_3dof.urdf")),
        tail(include_str!("../../../../models/panda_mobile_6dof.urdf")),
        "the platform and arm blocks of the two URDFs differ"
    );
    // Dynamically: at x_b = 0 the 6-DoF base's heave, roll and pitch joints (indices 2, 3,
    // 4) are the 3-DoF base's, so M and g agree on those and the arm.
    let (m3, m6) = (panda_mobile_3dof(), panda_mobile_6dof());
    let (mut d3, mut d6) = (Data::new(&m3), Data::new(&m6));
    let map: Vec<usize> = [2, 3, 4].into_iter().chain(6..13).collect();
    let mut rng = Rng::new(36);
    for _ in 0..5 {
        let theta = random_theta(&m3, &mut rng);
        let q3 = stack(&DVector::zeros(3), &theta);
        let q6 = stack(&DVector::zeros(6), &theta);
        let a = mass_matrix(&m3, &mut d3, &q3).clone();
        let b = mass_matrix(&m6, &mut d6, &q6).clone();
        forward_kinematics(&m3, &mut d3, &q3);
        forward_kinematics(&m6, &mut d6, &q6);
        let (ga, gb) =
            (gravity_torques(&m3, &mut d3).clone(), gravity_torques(&m6, &mut d6).clone());
        for (i, &p) in map.iter().enumerate() {
            assert!((ga[i] - gb[p]).abs() < 1e-10, "g[{i}] {} vs {}", ga[i], gb[p]);
            for (j, &r) in map.iter().enumerate() {
                assert!(
                    (a[(i, j)] - b[(p, r)]).abs() < 1e-12,
                    "M[{i},{j}] {} vs {}",
                    a[(i, j)],
                    b[(p, r)]
                );
            }
        }
    }
}

#[test]
fn heave_inertia_is_the_total_mass_of_platform_and_published_arm() {
    // A vertical prismatic root joint carries everything: M_zz = Σ m_i, which must be the
    // 80 kg platform plus Gaz et al.'s link masses (16.062132 kg).
    for (model, z) in [(panda_mobile_3dof(), 0), (panda_mobile_6dof(), 2)] {
        let total: f64 = model.bodies().iter().map(|b| b.mass).sum();
        let mut data = Data::new(&model);
        let q = stack(&DVector::zeros(model.base_dof()), &ready());
        let m = mass_matrix(&model, &mut data, &q);
        assert!(
            (m[(z, z)] - total).abs() < 1e-12,
            "{}: M_zz {} vs Σm {total}",
            model.name(),
            m[(z, z)]
        );
        assert!((total - 96.062132).abs() < 1e-9, "{}: total mass {total} kg", model.name());
    }
}

#[test]
fn scenario_families_differ_only_in_name_description_and_variant() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios");
    for family in ["panda3_reach", "panda6_reach", "panda3_wrench", "panda6_wrench"] {
        let strip = |variant: &str| -> String {
            let text = std::fs::read_to_string(format!("{dir}/{family}_{variant}.toml")).unwrap();
            let spec = ScenarioSpec::from_toml_str(&text).unwrap();
            assert_eq!(spec.name, format!("{family}_{variant}"));
            assert_eq!(spec.controller.variant.as_deref(), Some(variant));
            text.lines()
                .filter(|l| {
                    !["name =", "description =", "variant ="].iter().any(|k| l.starts_with(k))
                })
                .collect::<Vec<_>>()
                .join("\n")
        };
        let proposed = strip("proposed");
        for variant in ["reference", "ideal"] {
            assert_eq!(strip(variant), proposed, "{family}_{variant} differs beyond its variant");
        }
    }
    // The reach is 0.3 m.
    for text in [PANDA3_REACH, PANDA6_REACH] {
        let a = ScenarioSpec::from_toml_str(text).unwrap().target.amplitude.unwrap();
        assert!((Vector3::new(a[0], a[1], a[2]).norm() - 0.3).abs() < 1e-12);
    }
}

/// A scenario built on its model, with `variant` and `iterations` swapped in.
fn scenario_with(text: &str, model: Model, variant: Variant, iterations: Iterations) -> Scenario {
    let mut s = ScenarioSpec::from_toml_str(text).unwrap().build(model).unwrap();
    let c = &s.controller;
    let settings = ControllerSettings { variant, iterations, ..c.settings().clone() };
    s.controller = Controller::new(c.model().clone(), c.task().clone(), settings).unwrap();
    s
}

/// The plant's static base deflection at arm posture θ with no task force:
/// K_b x + g_b(x, θ) = 0, by the contraction x ← −K_b⁻¹ g_b(x, θ) (factor α_g < 1).
fn base_equilibrium(plant: &Model, theta: &DVector<f64>) -> DVector<f64> {
    let m = plant.base_dof();
    let kb = plant.base_stiffness().clone().cholesky().unwrap();
    let mut data = Data::new(plant);
    let mut x = DVector::zeros(m);
    for _ in 0..100 {
        forward_kinematics(plant, &mut data, &stack(&x, theta));
        let g = gravity_torques(plant, &mut data).rows(0, m).into_owned();
        let next = -kb.solve(&g);
        let done = (&next - &x).amax() < 1e-16;
        x = next;
        if done {
            break;
        }
    }
    x
}

fn k_norm(k: &DMatrix<f64>, v: &DVector<f64>) -> f64 {
    (v.transpose() * k * v)[(0, 0)].sqrt()
}

/// An asymmetric posture, so that roll, pitch and heave (and on the 6-DoF base sway,
/// surge and yaw) all deflect.
fn posture() -> DVector<f64> {
    DVector::from_row_slice(&[0.4, -0.5, -0.3, -2.0, 0.3, 1.8, 0.5])
}

/// The ideal equilibrium at `posture()`: the plant's base at rest under the arm and
/// payload, and the target exactly at the real tool pose, so e(x_b, θ) = 0.
fn ideal_equilibrium(text: &str, model: &Model) -> (DVector<f64>, Vec<f64>) {
    let s = scenario_with(text, model.clone(), Variant::Ideal, Iterations::Fixed(0));
    let theta = posture();
    let xb = base_equilibrium(&s.plant, &theta);
    let mut data = Data::new(&s.plant);
    forward_kinematics(&s.plant, &mut data, &stack(&xb, &theta));
    let mut target = vec![0.0; 7];
    s.controller.task().target_at(&data, &mut target);
    (xb, target)
}

#[test]
fn proposed_estimate_removes_the_static_pose_error_at_the_ideal_equilibrium() {
    for (text, model) in [(PANDA3_REACH, panda_mobile_3dof()), (PANDA6_REACH, panda_mobile_6dof())]
    {
        let (xb, target) = ideal_equilibrium(text, &model);
        let theta = posture();
        let zero = DVector::zeros(7);
        let run = |variant, iterations| {
            let mut s = scenario_with(text, model.clone(), variant, iterations);
            let out = s.controller.step(&theta, &zero, &target, Some(&xb)).unwrap().clone();
            (s, out)
        };
        let (s, ideal) = run(Variant::Ideal, Iterations::Fixed(0));
        let kb = s.plant.base_stiffness().clone();
        let name = s.plant.name().to_string();
        // The ideal controller is at rest here: it commands exactly the plant's arm gravity
        // and sees no error (a closed-loop equilibrium of the full dynamics).
        let mut data = Data::new(&s.plant);
        forward_kinematics(&s.plant, &mut data, &stack(&xb, &theta));
        let g_arm = gravity_torques(&s.plant, &mut data).rows(xb.len(), 7).into_owned();
        assert!(
            (&ideal.tau - &g_arm).amax() < 1e-10,
            "{name}: ideal τ {} vs g_m {g_arm}",
            ideal.tau
        );
        assert!(ideal.task_error.amax() < 1e-12, "{name}: ideal error {}", ideal.task_error);
        // The converged estimate finds the same base deflection (the paper's (17)).
        let tol = Iterations::Tolerance { tolerance: 1e-12, max_iterations: 200 };
        let (_, converged) = run(Variant::Proposed, tol);
        let dx = k_norm(&kb, &(&converged.base_estimate - &xb));
        assert!(dx < 1e-10 * k_norm(&kb, &xb), "{name}: converged ‖x̄ − x_b‖_K = {dx:e}");
        assert!((&converged.tau - &ideal.tau).amax() < 1e-8, "{name}: converged τ ≠ ideal τ");
        // N = 5 from x⁽⁰⁾ = 0 obeys the a-priori bound ρ⁵‖x_b‖_K with the sampled
        // contraction bound ρ = α_g + α_c of `flexbase check`.
        let (s5, n5) = run(Variant::Proposed, Iterations::Fixed(5));
        let region = SampleRegion {
            samples: 100,
            base_box: vec![0.05; xb.len()],
            arm_ranges: None,
            targets: vec![target.clone()],
            seed: 2006,
        };
        let report = check_assumptions(&s5.controller, &region);
        assert!(report.assumption1 && report.assumption2, "{name}: {report:?}");
        let rho = report.contraction_bound;
        let d5 = k_norm(&kb, &(&n5.base_estimate - &xb));
        assert!(d5 <= rho.powi(5) * k_norm(&kb, &xb), "{name}: ‖x⁽⁵⁾ − x_b‖_K = {d5:e}, ρ = {rho}");
        // The pose error each controller sees, and so drives the real tool away by, at
        // its equilibrium (to first order): the reference's is millimetres and
        // milliradians, N = 5 leaves orders of magnitude less.
        let (_, reference) = run(Variant::Reference, Iterations::Fixed(0));
        let split = |e: &DVector<f64>| (e.rows(0, 3).norm(), e.rows(3, 3).norm());
        let (p_ref, r_ref) = split(&reference.task_error);
        let (p5, r5) = split(&n5.task_error);
        eprintln!("{name}: seen error reference {p_ref:.2e} m {r_ref:.2e} rad, N = 5 {p5:.2e} m {r5:.2e} rad");
        assert!(p_ref > 1e-3 && r_ref > 1e-3, "{name}: reference {p_ref:e} m, {r_ref:e} rad");
        assert!(p5 < 1e-2 * p_ref && r5 < 1e-2 * r_ref, "{name}: N = 5 {p5:e} m, {r5:e} rad");
    }
}

#[test]
fn from_the_ideal_equilibrium_only_the_reference_moves_the_tool() {
    // 1 s of the closed loop (RK4 at 1 ms, continuous control) from the ideal equilibrium
    // at rest: the ideal and the converged controllers hold it; the reference walks the
    // real tool off by millimetres (towards its own equilibrium), N = 5 by far less.
    for (text, model) in [(PANDA3_REACH, panda_mobile_3dof()), (PANDA6_REACH, panda_mobile_6dof())]
    {
        let (xb, target) = ideal_equilibrium(text, &model);
        let q_star = stack(&xb, &posture());
        let go = |variant, iterations| {
            let s = scenario_with(text, model.clone(), variant, iterations);
            let mut settings = s.settings.clone();
            settings.duration = 1.0;
            let inputs = Inputs {
                target: Signal::constant(target.clone()),
                wrench: Signal::constant(vec![0.0; 6]),
                wrench_frame: s.inputs.wrench_frame,
            };
            let zero = DVector::zeros(q_star.len());
            let mut sim =
                Simulation::new(s.plant, s.controller, inputs, settings, q_star.clone(), zero)
                    .unwrap();
            sim.run(|_, _| {}).unwrap();
            let moved = (sim.q() - &q_star).amax();
            let trace = sim.into_trace();
            let residual = trace.max_abs("energy_residual").unwrap();
            // RK4's error grows with the energy a transient moves: the reference starts
            // with a 14 N jump of its spring force and dissipates 0.14 J (measured
            // residual 2e-6 of that); the others barely move (residual ≤ 4e-12 J).
            let moved_energy = trace.max_abs("energy_arm_damping").unwrap()
                + trace.max_abs("energy_base_damping").unwrap();
            assert!(
                residual < 1e-10 + 1e-5 * moved_energy,
                "{variant:?}: energy residual {residual:e} J ({moved_energy:e} J dissipated)"
            );
            (trace.last("e_t").unwrap(), trace.last("e_r").unwrap(), moved)
        };
        let name = model.name();
        let tol = Iterations::Tolerance { tolerance: 1e-12, max_iterations: 200 };
        for (variant, iterations) in
            [(Variant::Ideal, Iterations::Fixed(0)), (Variant::Proposed, tol)]
        {
            let (e_t, e_r, moved) = go(variant, iterations);
            assert!(
                e_t < 1e-9 && e_r < 1e-9 && moved < 1e-9,
                "{name} {variant:?}: e_t {e_t:e} m, e_r {e_r:e} rad, |q − q*| {moved:e}"
            );
        }
        let (t_ref, r_ref, _) = go(Variant::Reference, Iterations::Fixed(0));
        let (t5, r5, _) = go(Variant::Proposed, Iterations::Fixed(5));
        eprintln!("{name} after 1 s: reference {t_ref:.2e} m {r_ref:.2e} rad, N = 5 {t5:.2e} m {r5:.2e} rad");
        assert!(
            t_ref > 1e-3 && r_ref > 1e-4,
            "{name}: reference e_t {t_ref:e} m, e_r {r_ref:e} rad"
        );
        assert!(
            t5 < 1e-2 * t_ref && r5 < 1e-2 * r_ref,
            "{name}: N = 5 e_t {t5:e} m, e_r {r5:e} rad"
        );
    }
}
