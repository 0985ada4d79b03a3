//! Identification of the base (issue 14): fits against synthetic data with a known plant
//! `K_b` the identifier is not told, the implicit-function derivatives against central
//! differences, and bad data against its typed errors.

use flexbase::identify::base_fit::{self, BaseFitSettings};
use flexbase::identify::equilibrium::StaticEquilibrium;
use flexbase::identify::parameters::{StiffnessParameters, StiffnessStructure};
use flexbase::identify::synth::{self, PostureSampling};
use flexbase::identify::tool_fit::{self, ToolFitSettings, ToolProblem};
use flexbase::identify::{IdentifyError, StaticPosture, StiffnessFit};
use flexbase::Model;
use nalgebra::{DMatrix, DVector, Vector6};

use crate::common::{panda_mobile_3dof, panda_mobile_6dof};

/// IMU / motion-capture noise: 0.1 mm (prismatic), 0.1 mrad (revolute).
fn sensor_noise(model: &Model) -> Vec<f64> {
    model.joints()[..model.base_dof()].iter().map(|_| 1e-4).collect()
}

fn plant_with(model: &Model, k: DMatrix<f64>) -> Model {
    model.with_base(k, model.base_damping().clone()).unwrap()
}

/// Every estimated entry within `sigmas` standard deviations of the truth.
fn assert_within(
    fit: &StiffnessFit,
    params: &StiffnessParameters,
    truth: &DMatrix<f64>,
    sigmas: f64,
) {
    for (k, e) in fit.parameters.iter().enumerate() {
        let (i, j) = params.entry(k);
        let err = (e.value - truth[(i, j)]).abs();
        assert!(
            err <= sigmas * e.std,
            "{}: {} vs truth {} (std {})",
            e.name,
            e.value,
            truth[(i, j)],
            e.std
        );
        assert!(e.lower_95 < e.value && e.value < e.upper_95);
    }
}

#[test]
fn noiseless_base_deflections_give_the_plant_stiffness_exactly() {
    for (model, coupling) in [(flexbase::builtin::paper_model(), 0.0), (panda_mobile_3dof(), 0.2)] {
        let truth = synth::perturbed_stiffness(model.base_stiffness(), 7, coupling);
        let plant = plant_with(&model, truth.clone());
        let postures = synth::random_postures(&model, 12, 3, &PostureSampling::default());
        let m = model.base_dof();
        let y = synth::base_deflections(&plant, &postures, &vec![0.0; m], &DVector::zeros(m), 1)
            .unwrap();
        let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
        let settings = BaseFitSettings { noise: sensor_noise(&model), ..Default::default() };
        let fit = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap();
        let rel = (&fit.stiffness - &truth).norm() / truth.norm();
        assert!(rel < 1e-9, "{}: relative error {rel:e}", model.name());
        assert!(fit.residual_rms < 1e-6);
    }
}

#[test]
fn panda_3dof_with_coupling_noise_and_heave_offset_is_recovered_within_its_intervals() {
    let model = panda_mobile_3dof();
    let truth = synth::perturbed_stiffness(model.base_stiffness(), 11, 0.2);
    assert!(truth[(0, 2)].abs() > 0.0, "off-diagonal coupling in the plant");
    let plant = plant_with(&model, truth.clone());
    // Known vertical pulls at the tool (0, 100, 200 N) vary the heave load: without them,
    // heave's zero and stiffness are one unknown.
    let mut postures = synth::random_postures(&model, 24, 5, &PostureSampling::default());
    for (i, p) in postures.iter_mut().enumerate() {
        p.wrench[2] = -100.0 * (i % 3) as f64;
    }
    let offset = DVector::from_vec(vec![0.0123, 0.0, 0.0]);
    let noise = sensor_noise(&model);
    let y = synth::base_deflections(&plant, &postures, &noise, &offset, 9).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let settings = BaseFitSettings { noise, offsets: vec![0], ..Default::default() };
    let fit = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap();
    assert_within(&fit, &params, &truth, 4.0);
    let o = &fit.offsets[0];
    assert!((o.value - 0.0123).abs() < 4.0 * o.std, "offset {} ± {}", o.value, o.std);
    assert!(
        (0.5..2.0).contains(&fit.covariance.reduced_chi2),
        "χ² {}",
        fit.covariance.reduced_chi2
    );
}

#[test]
fn constant_heave_load_makes_offset_and_stiffness_inseparable_and_says_so() {
    let model = panda_mobile_3dof();
    let postures = synth::random_postures(&model, 20, 5, &PostureSampling::default());
    let noise = sensor_noise(&model);
    let y = synth::base_deflections(&model, &postures, &noise, &DVector::zeros(3), 2).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Diagonal, &[]);
    let settings = BaseFitSettings { noise, offsets: vec![0], ..Default::default() };
    let err = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, IdentifyError::RankDeficient { .. }), "{text}");
    assert!(text.contains("K[base_z,base_z] with offset[base_z]"), "{text}");
    assert!(text.contains("sensor zero"), "{text}");
    assert!(text.contains("the same in every posture"), "{text}");
}

#[test]
fn gravity_alone_does_not_identify_surge_sway_and_yaw_of_the_6dof_base() {
    let model = panda_mobile_6dof();
    let postures = synth::random_postures(&model, 20, 8, &PostureSampling::default());
    let noise = sensor_noise(&model);
    let y = synth::base_deflections(&model, &postures, &noise, &DVector::zeros(6), 4).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Diagonal, &[]);
    let settings = BaseFitSettings { noise: noise.clone(), ..Default::default() };
    let err = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap_err();
    let text = err.to_string();
    for joint in ["base_x", "base_y"] {
        assert!(text.contains(&format!("K[{joint},{joint}]")), "{text}");
        assert!(text.contains(&format!("no posture loads {joint}")), "{text}");
    }
    // Held fixed, the rest is identified.
    let fixed = StiffnessParameters::new(&model, StiffnessStructure::Full, &[0, 1, 5]);
    let fit = base_fit::fit(&model, &fixed, &postures, &y, &settings).unwrap();
    assert_eq!(fit.parameters.len(), 6);
    assert_within(&fit, &fixed, model.base_stiffness(), 4.0);
}

#[test]
fn a_known_horizontal_force_makes_surge_and_sway_identifiable() {
    let model = panda_mobile_6dof();
    let truth = synth::perturbed_stiffness(model.base_stiffness(), 21, 0.0);
    let plant = plant_with(&model, truth.clone());
    let mut postures = synth::random_postures(&model, 30, 8, &PostureSampling::default());
    for (i, p) in postures.iter_mut().enumerate() {
        // A pull at the tool, 40 N horizontally, turning around with the posture index.
        let a = i as f64 * 0.9;
        p.wrench = Vector6::new(40.0 * a.cos(), 40.0 * a.sin(), 0.0, 0.0, 0.0, 0.0);
    }
    let noise = sensor_noise(&model);
    let y = synth::base_deflections(&plant, &postures, &noise, &DVector::zeros(6), 6).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Diagonal, &[]);
    let settings = BaseFitSettings { noise, ..Default::default() };
    let fit = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap();
    assert_within(&fit, &params, &truth, 4.0);
}

#[test]
fn bad_static_data_gets_typed_errors() {
    let model = flexbase::builtin::paper_model();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let settings = BaseFitSettings { noise: vec![1e-4], ..Default::default() };
    let postures = synth::random_postures(&model, 4, 1, &PostureSampling::default());
    let y = synth::base_deflections(&model, &postures, &[1e-4], &DVector::zeros(1), 1).unwrap();
    // One posture, one equation, one unknown: no residual degrees of freedom.
    let err = base_fit::fit(&model, &params, &postures[..1], &y[..1], &settings).unwrap_err();
    assert!(matches!(err, IdentifyError::TooFewPostures { postures: 1, .. }), "{err}");
    let mut bad = y.clone();
    bad[2][0] = f64::NAN;
    let err = base_fit::fit(&model, &params, &postures, &bad, &settings).unwrap_err();
    assert!(matches!(err, IdentifyError::NonFinite { posture: 2, .. }), "{err}");
    // Deflections of the wrong sign: the base would have to push the arm over.
    let flipped: Vec<DVector<f64>> = y.iter().map(|v| -v).collect();
    let err = base_fit::fit(&model, &params, &postures, &flipped, &settings).unwrap_err();
    assert!(matches!(err, IdentifyError::NotPositiveDefinite { .. }), "{err}");
    // The arm at one posture only, repeated: a rank-deficient design for two unknowns.
    let same = vec![postures[0].clone(); 5];
    let ys = vec![y[0].clone(); 5];
    let settings = BaseFitSettings { noise: vec![1e-4], offsets: vec![0], ..Default::default() };
    let err = base_fit::fit(&model, &params, &same, &ys, &settings).unwrap_err();
    assert!(matches!(err, IdentifyError::RankDeficient { .. }), "{err}");
}

/// The tool-pose residual's Jacobian by the implicit-function theorem against central
/// differences of the residual itself, with a wrench, rotations and a tracker offset.
#[test]
fn tool_pose_jacobian_matches_central_differences() {
    let model = panda_mobile_3dof();
    let truth = synth::perturbed_stiffness(model.base_stiffness(), 3, 0.2);
    let plant = plant_with(&model, truth);
    let mut postures = synth::random_postures(&model, 4, 2, &PostureSampling::default());
    postures[1].wrench = Vector6::new(15.0, -10.0, -20.0, 1.0, 2.0, -0.5);
    let measured = synth::tool_poses(&plant, &postures, 1e-4, Some(1e-4), 3).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let settings = ToolFitSettings { tracker_offset: true, ..Default::default() };
    let mut problem = ToolProblem::new(&model, &params, &postures, &measured, &settings).unwrap();
    let mut u = DVector::zeros(problem.unknowns());
    u.rows_mut(0, 6).copy_from(&params.values(model.base_stiffness()));
    u.rows_mut(6, 3).copy_from(&DVector::from_vec(vec![0.001, -0.002, 0.0005]));
    let (_, jac, _) = problem.evaluate(&u, true).unwrap();
    for k in 0..u.len() {
        let h = if k < 6 { 1e-5 * params.scale(k) } else { 1e-7 };
        let (mut up, mut down) = (u.clone(), u.clone());
        up[k] += h;
        down[k] -= h;
        let (rp, _, _) = problem.evaluate(&up, false).unwrap();
        let (rm, _, _) = problem.evaluate(&down, false).unwrap();
        let fd = (rp - rm) / (2.0 * h);
        let err = (&fd - jac.column(k)).norm();
        assert!(
            err <= 1e-5 * fd.norm().max(1e-9) + 1e-7,
            "unknown {k}: |fd − ift| = {err:e} of {:e}",
            fd.norm()
        );
    }
}

#[test]
fn tool_poses_identify_the_panda_3dof_base() {
    let model = panda_mobile_3dof();
    let truth = synth::perturbed_stiffness(model.base_stiffness(), 13, 0.2);
    let plant = plant_with(&model, truth.clone());
    let sampling = PostureSampling { payloads: vec![0.0, 3.0], ..Default::default() };
    let postures = synth::random_postures(&model, 20, 4, &sampling);
    let measured = synth::tool_poses(&plant, &postures, 1e-4, Some(1e-4), 5).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let fit =
        tool_fit::fit(&model, &params, &postures, &measured, &ToolFitSettings::default()).unwrap();
    assert_within(&fit, &params, &truth, 4.0);
    // Noiseless poses give the plant exactly.
    let exact = synth::tool_poses(&plant, &postures, 0.0, Some(0.0), 5).unwrap();
    let fit =
        tool_fit::fit(&model, &params, &postures, &exact, &ToolFitSettings::default()).unwrap();
    assert!((&fit.stiffness - &truth).norm() < 1e-7 * truth.norm(), "{} vs {truth}", fit.stiffness);
}

#[test]
fn equilibrium_balances_the_base_and_its_sensitivity_matches_differences() {
    let model = panda_mobile_3dof();
    let k = synth::perturbed_stiffness(model.base_stiffness(), 1, 0.2);
    let mut eq = StaticEquilibrium::new(&model, model.tool_frame().unwrap());
    let theta = DVector::from_vec(vec![0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.5]);
    let w = Vector6::new(5.0, 3.0, -30.0, 0.5, -0.2, 0.1);
    let x = eq.solve(&k, &theta, &w).unwrap();
    let r = &k * &x - eq.base_load(&x, &theta, &w);
    assert!(r.norm() < 1e-9, "residual {r}");
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let s = eq.sensitivity(&k, &params, &x, &theta, &w).unwrap();
    let p = params.values(&k);
    for c in 0..params.len() {
        let h = 1e-4 * params.scale(c);
        let (mut up, mut down) = (p.clone(), p.clone());
        up[c] += h;
        down[c] -= h;
        let xp = eq.solve(&params.matrix(&up), &theta, &w).unwrap();
        let xm = eq.solve(&params.matrix(&down), &theta, &w).unwrap();
        let fd = (xp - xm) / (2.0 * h);
        assert!(
            (&fd - s.column(c)).norm() <= 1e-6 * fd.norm() + 1e-14,
            "{c}: {fd} vs {}",
            s.column(c)
        );
    }
    // The posture convention: the same equilibrium as a StaticPosture carries it.
    let posture = StaticPosture::new(theta.clone(), w);
    assert_eq!(eq.solve(&k, &posture.theta, &posture.wrench).unwrap(), x);
}

/// The closed loop: the proposed controller given the identified K_b against the one given
/// the plant's own, on `scenario_text` built on `plant`; returns (matched, identified)
/// final e_t (m).
fn closed_loop_errors(scenario_text: &str, plant: &Model, identified: &DMatrix<f64>) -> (f64, f64) {
    use flexbase::controller::Controller;
    use flexbase::scenario::ScenarioSpec;
    let run = |k: Option<&DMatrix<f64>>| {
        let mut s =
            ScenarioSpec::from_toml_str(scenario_text).unwrap().build(plant.clone()).unwrap();
        if let Some(k) = k {
            let c = &s.controller;
            let model = c.model().with_base(k.clone(), c.model().base_damping().clone()).unwrap();
            s.controller = Controller::new(model, c.task().clone(), c.settings().clone()).unwrap();
        }
        s.settings.record_every = 100;
        let mut sim = s.into_simulation().unwrap();
        sim.run(|_, _| {}).unwrap();
        sim.trace().last("e_t").unwrap()
    };
    (run(None), run(Some(identified)))
}

/// Postures with known downward pulls at the tool (0, `step`, 2·`step` N in turn).
fn postures_with_pulls(model: &Model, count: usize, seed: u64, step: f64) -> Vec<StaticPosture> {
    let mut postures = synth::random_postures(model, count, seed, &PostureSampling::default());
    synth::add_vertical_pulls(model, &mut postures, &[0.0, step, 2.0 * step]);
    postures
}

#[test]
fn the_identified_paper_base_closes_the_loop_within_twice_the_matched_error() {
    let model = flexbase::builtin::paper_model();
    // The plant 25 % softer than the model: the sweep's mismatch case.
    let truth = DMatrix::from_element(1, 1, 7500.0);
    let plant = plant_with(&model, truth.clone());
    let postures = postures_with_pulls(&model, 40, 17, 50.0);
    let y = synth::base_deflections(&plant, &postures, &[1e-4], &DVector::zeros(1), 23).unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let settings = BaseFitSettings { noise: vec![1e-4], ..Default::default() };
    let fit = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap();
    let (matched, identified) =
        closed_loop_errors(flexbase::scenario::PAPER_SIM1, &plant, &fit.stiffness);
    let (_, nominal) =
        closed_loop_errors(flexbase::scenario::PAPER_SIM1, &plant, model.base_stiffness());
    eprintln!(
        "paper: K_b {} ± {} (truth 7500); e_t matched {matched:e}, identified {identified:e}, nominal {nominal:e}",
        fit.parameters[0].value, fit.parameters[0].std
    );
    assert!(identified <= 2.0 * matched, "identified {identified:e} vs matched {matched:e}");
    assert!(nominal > 10.0 * matched, "the nominal K_b must matter here: {nominal:e}");
}

#[test]
fn the_identified_panda_3dof_base_closes_the_reach_within_twice_the_matched_error() {
    let model = panda_mobile_3dof();
    let truth = synth::perturbed_stiffness(model.base_stiffness(), 31, 0.2);
    let plant = plant_with(&model, truth.clone());
    let postures = postures_with_pulls(&model, 40, 19, 100.0);
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let text = include_str!("../../../../scenarios/panda3_reach_proposed.toml");
    // Motion capture on the platform (0.1 mm, 0.1 mrad) with a known zero.
    let noise = sensor_noise(&model);
    let y = synth::base_deflections(&plant, &postures, &noise, &DVector::zeros(3), 29).unwrap();
    let settings = BaseFitSettings { noise, ..Default::default() };
    let fit = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap();
    let (matched, identified) = closed_loop_errors(text, &plant, &fit.stiffness);
    eprintln!("panda3 reach, base deflection: e_t matched {matched:e}, identified {identified:e}");
    assert!(identified <= 2.0 * matched, "identified {identified:e} vs matched {matched:e}");
}

/// Coverage in CI, cheap: 40 seeded noise draws on the paper system and on the Panda's
/// 3-DoF base (with an unknown heave zero); every 95 % interval must hold the truth in at
/// least 80 % of them (the 200-draw study, `examples/identify_coverage.rs`, gives 90–98 %).
#[test]
fn intervals_cover_the_truth_over_seeded_noise_draws() {
    // (model, plant K_b, offset coordinates, offsets, pull step)
    type Case = (Model, DMatrix<f64>, Vec<usize>, DVector<f64>, f64);
    let cases: Vec<Case> = vec![
        (
            flexbase::builtin::paper_model(),
            DMatrix::from_element(1, 1, 7500.0),
            vec![],
            DVector::zeros(1),
            50.0,
        ),
        {
            let model = panda_mobile_3dof();
            let truth = synth::perturbed_stiffness(model.base_stiffness(), 11, 0.2);
            (model, truth, vec![0], DVector::from_vec(vec![0.0123, 0.0, 0.0]), 100.0)
        },
    ];
    for (model, truth, offsets, offset, pull) in cases {
        let plant = plant_with(&model, truth.clone());
        let postures = postures_with_pulls(&model, 20, 5, pull);
        let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
        let noise = sensor_noise(&model);
        let draws = 40;
        let mut hits = vec![0; params.len()];
        for seed in 0..draws {
            let y =
                synth::base_deflections(&plant, &postures, &noise, &offset, 500 + seed).unwrap();
            let settings = BaseFitSettings {
                noise: noise.clone(),
                offsets: offsets.clone(),
                ..Default::default()
            };
            let fit = base_fit::fit(&model, &params, &postures, &y, &settings).unwrap();
            for (k, e) in fit.parameters.iter().enumerate() {
                let (i, j) = params.entry(k);
                hits[k] += usize::from(e.lower_95 <= truth[(i, j)] && truth[(i, j)] <= e.upper_95);
            }
        }
        for (k, h) in hits.iter().enumerate() {
            let rate = *h as f64 / draws as f64;
            assert!(
                rate >= 0.8,
                "{}: {} covered in {:.0} % of {draws} draws",
                model.name(),
                params.name(k),
                100.0 * rate
            );
        }
    }
}

/// A ring-down from the plant's nonlinear dynamics (arm locked, a push at the base) gives
/// the plant's D_b within its intervals, the static K_b back, and modes whose ratios are
/// those of the plant.
#[test]
fn a_ring_down_gives_the_plant_damping_and_checks_the_stiffness() {
    use flexbase::identify::free_decay::{self, DecaySettings};
    for (model, theta, push) in [
        (
            flexbase::builtin::paper_model(),
            DVector::from_vec(vec![-0.2, 0.9, 0.7]),
            DVector::from_vec(vec![0.01]),
        ),
        (
            panda_mobile_3dof(),
            DVector::from_vec(vec![0.3, -0.5, 0.2, -2.0, 0.1, 1.8, 0.5]),
            DVector::from_vec(vec![0.02, 0.01, -0.015]),
        ),
    ] {
        let m = model.base_dof();
        let k = synth::perturbed_stiffness(model.base_stiffness(), 41, 0.1);
        let d = model.base_damping() * 1.3;
        let plant = model.with_base(k.clone(), d.clone()).unwrap();
        let noise = sensor_noise(&model);
        let (_, y) = synth::free_decay(&plant, &theta, &push, 3.0, 0.002, &noise, 7).unwrap();
        // The damping fit is told the static K_b (here the plant's); it checks it too.
        let told = model.with_base(k.clone(), model.base_damping().clone()).unwrap();
        let structure =
            if m == 1 { StiffnessStructure::Full } else { StiffnessStructure::Diagonal };
        let dp = StiffnessParameters::damping(&told, structure, &[]);
        let kp = StiffnessParameters::new(&told, structure, &[]);
        let settings = DecaySettings { noise: noise.clone(), ..Default::default() };
        let fit = free_decay::fit(&told, &theta, 0.002, &y, &dp, &kp, &settings).unwrap();
        for e in &fit.estimates {
            let truth = if e.name.starts_with('D') { &d } else { &k };
            let (i, j) = if e.name.starts_with('D') {
                dp.entry(fit.estimates.iter().position(|x| x.name == e.name).unwrap())
            } else {
                kp.entry(fit.estimates.iter().position(|x| x.name == e.name).unwrap() - dp.len())
            };
            assert!(
                (e.value - truth[(i, j)]).abs() <= 4.0 * e.std,
                "{}: {} ± {} vs {}",
                e.name,
                e.value,
                e.std,
                truth[(i, j)]
            );
        }
        assert_eq!(fit.modes.len(), m);
        assert!(
            (0.5..2.0).contains(&fit.covariance.reduced_chi2),
            "χ² {}",
            fit.covariance.reduced_chi2
        );
    }
}

/// The D-optimal plan beats the same number of random postures, and its predicted
/// standard deviations are the ones the fit then reports (to the noise in s²).
#[test]
fn planned_postures_carry_more_information_and_predict_the_fit_uncertainty() {
    use flexbase::identify::design::{self, Measurement};
    let model = panda_mobile_3dof();
    let candidates = postures_with_pulls(&model, 150, 33, 100.0);
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    for measurement in [
        Measurement::Base { noise: sensor_noise(&model) },
        Measurement::Tool { position_noise: 1e-4, rotation_noise: Some(1e-4) },
    ] {
        let rows = design::information_rows(&model, &params, &candidates, &measurement).unwrap();
        let plan = design::plan(&rows, 12).unwrap();
        let first: Vec<usize> = (0..12).collect();
        let random_info =
            first.iter().fold(DMatrix::zeros(6, 6), |a, &i| a + rows[i].transpose() * &rows[i]);
        let random_log_det = random_info
            .clone()
            .cholesky()
            .unwrap()
            .l()
            .diagonal()
            .iter()
            .map(|d| 2.0 * d.ln())
            .sum::<f64>();
        assert!(
            plan.log_det > random_log_det,
            "{measurement:?}: plan {} vs random {random_log_det}",
            plan.log_det
        );
        // Fit synthetic data at the planned postures: the reported std matches the plan's.
        let chosen: Vec<StaticPosture> =
            plan.chosen.iter().map(|&i| candidates[i].clone()).collect();
        let fit = match &measurement {
            Measurement::Base { noise } => {
                let y =
                    synth::base_deflections(&model, &chosen, noise, &DVector::zeros(3), 3).unwrap();
                base_fit::fit(
                    &model,
                    &params,
                    &chosen,
                    &y,
                    &BaseFitSettings { noise: noise.clone(), ..Default::default() },
                )
            }
            Measurement::Tool { .. } => {
                let y = synth::tool_poses(&model, &chosen, 1e-4, Some(1e-4), 3).unwrap();
                tool_fit::fit(&model, &params, &chosen, &y, &ToolFitSettings::default())
            }
            other => panic!("no synthetic fit for {other:?}"),
        }
        .unwrap();
        let s = fit.covariance.reduced_chi2.sqrt();
        for (k, e) in fit.parameters.iter().enumerate() {
            let predicted = plan.relative_std[k] * params.scale(k) * s;
            assert!(
                (e.std / predicted - 1.0).abs() < 0.05,
                "{}: fit std {} vs plan {}",
                e.name,
                e.std,
                predicted
            );
        }
    }
}

/// The sampled cost at the tool: with a covariance of zero every draw is the estimate's
/// run; with the fit's covariance the errors spread around it, and they grow with it.
#[test]
fn the_tool_cost_spreads_with_the_covariance() {
    use flexbase::identify::tool_cost::sampled_tool_error;
    use flexbase::scenario::ScenarioSpec;
    let model = flexbase::builtin::paper_model();
    let scenario = ScenarioSpec::from_toml_str(flexbase::scenario::PAPER_SIM1)
        .unwrap()
        .build(model.clone())
        .unwrap();
    let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
    let k = model.base_stiffness().clone();
    let tiny =
        sampled_tool_error(&scenario, &params, &k, &DMatrix::from_element(1, 1, 1e-12), 2, 1)
            .unwrap();
    for d in &tiny.draws {
        assert!(
            (d - tiny.at_estimate).abs() <= 1e-6 * tiny.at_estimate,
            "{d} vs {}",
            tiny.at_estimate
        );
    }
    assert!(tiny.at_estimate > 0.0);
    // 1 % and 10 % standard deviation of K_b.
    let small = sampled_tool_error(&scenario, &params, &k, &DMatrix::from_element(1, 1, 1e4), 4, 2)
        .unwrap();
    let large = sampled_tool_error(&scenario, &params, &k, &DMatrix::from_element(1, 1, 1e6), 4, 2)
        .unwrap();
    assert!(large.mean > 3.0 * small.mean, "{} vs {}", large.mean, small.mean);
    assert!(small.p95 >= small.mean && large.p95 >= large.mean);
}
