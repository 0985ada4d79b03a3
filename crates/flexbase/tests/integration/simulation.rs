//! The paper's claims on the reconstructed model, from the shipped scenarios, and the
//! simulator's repeatability. Full 30 s runs (the test profile is optimised).

use flexbase::controller::{Controller, ControllerSettings, Iterations, Variant};
use flexbase::scenario::{ScenarioSpec, PAPER_SIM1, PAPER_SIM2};
use flexbase::sim::{Simulation, Trace};
use nalgebra::DVector;

fn run(
    text: &str,
    variant: Variant,
    n: usize,
    initial: Option<(DVector<f64>, DVector<f64>)>,
) -> (Trace, DVector<f64>, DVector<f64>) {
    let mut spec = ScenarioSpec::from_toml_str(text).unwrap();
    spec.initial.from_scenario = None;
    let s = spec.build(flexbase::builtin::paper_model()).unwrap();
    let c = s.controller.clone();
    let settings =
        ControllerSettings { variant, iterations: Iterations::Fixed(n), ..c.settings().clone() };
    let controller = Controller::new(c.model().clone(), c.task().clone(), settings).unwrap();
    let (q0, qd0) = initial.unwrap_or((s.q0.clone(), s.q_dot0.clone()));
    let mut sim = Simulation::new(s.plant, controller, s.inputs, s.settings, q0, qd0).unwrap();
    sim.run(|_, _| {}).unwrap();
    let (q, qd) = (sim.q().clone(), sim.q_dot().clone());
    (sim.into_trace(), q, qd)
}

#[test]
fn paper_claims_hold_on_the_reconstructed_model() {
    let (prop, q, qd) = run(PAPER_SIM1, Variant::Proposed, 3, None);
    let (reference, _, _) = run(PAPER_SIM1, Variant::Reference, 0, None);
    let e_ref = reference.last("e_t").unwrap();
    let e_prop = prop.last("e_t").unwrap();
    assert!((1e-4..1e-2).contains(&e_ref), "reference static error {e_ref:e} m is not millimetres");
    // The issue's expectation on the reconstructed model: about 2e-5 m (the paper's own
    // model gave < 1.8e-5 m; its parameters are lost).
    assert!((1e-5..3e-5).contains(&e_prop), "proposed N = 3 static error {e_prop:e} m");
    assert!(e_prop * 100.0 < e_ref, "proposed {e_prop:e} vs reference {e_ref:e}");
    let (xb, est) =
        (prop.last("q_base_tilt").unwrap(), prop.last("base_estimate_base_tilt").unwrap());
    assert!((xb - est).abs() < 1e-2 * xb.abs(), "x̄_b {est:e} does not track x_b {xb:e}");
    for t in [&prop, &reference] {
        let r = t.max_abs("energy_residual").unwrap();
        assert!(r < 1e-8, "energy balance residual {r:e} J");
    }
    let (s3, _, _) = run(PAPER_SIM2, Variant::Proposed, 3, Some((q.clone(), qd.clone())));
    let (s5, _, _) = run(PAPER_SIM2, Variant::Proposed, 5, Some((q, qd)));
    for t in [&s3, &s5] {
        let e_r = t.last("e_r").unwrap();
        assert!((e_r - 0.1).abs() < 1e-3, "simulation 2 e_r = {e_r}");
        assert!(t.max_abs("energy_residual").unwrap() < 1e-8);
    }
    assert!(s5.last("e_t").unwrap() < s3.last("e_t").unwrap());
}

#[test]
fn runs_are_bit_for_bit_repeatable() {
    let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
    spec.simulation.duration = Some(1.0);
    spec.simulation.control = Some("sampled".into());
    let go = || {
        let s = spec.build(flexbase::builtin::paper_model()).unwrap();
        let mut sim =
            Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
        sim.run(|_, _| {}).unwrap();
        sim.into_trace()
    };
    let (a, b) = (go(), go());
    for (x, y) in a.columns.iter().zip(&b.columns) {
        assert_eq!(x.name, y.name);
        assert!(
            x.values.iter().zip(&y.values).all(|(p, q)| p.to_bits() == q.to_bits()),
            "column {} differs",
            x.name
        );
    }
}

#[test]
fn shipped_scenarios_parse_and_build() {
    for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenarios")).unwrap()
    {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let spec = ScenarioSpec::from_toml_str(&text)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let model = match spec.model_ref().unwrap() {
            flexbase::scenario::ModelRef::Builtin(name) => flexbase::builtin::model(&name).unwrap(),
            // Model files are relative to the scenario file.
            flexbase::scenario::ModelRef::File { path: file, overlay } => {
                let read =
                    |p: &str| std::fs::read_to_string(path.parent().unwrap().join(p)).unwrap();
                let text = read(&file);
                if file.ends_with(".urdf") {
                    flexbase::io::model_from_urdf_str(&text, overlay.map(|o| read(&o)).as_deref())
                } else {
                    flexbase::io::model_from_toml_str(&text)
                }
                .unwrap_or_else(|e| panic!("{}: {file}: {e}", path.display()))
            }
            other => panic!("{}: unsupported model reference {other:?}", path.display()),
        };
        spec.build(model).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
}

/// The message of building the paper's simulation 1 with `from` replaced by `to`.
fn build_error(from: &str, to: &str) -> String {
    let spec = ScenarioSpec::from_toml_str(&PAPER_SIM1.replace(from, to)).unwrap();
    spec.build(flexbase::builtin::paper_model()).err().unwrap().to_string()
}

#[test]
fn scenario_errors_name_the_key_path() {
    let bad = PAPER_SIM1.replace("iterations = 3", "iterations = 3\nbogus = 1");
    let e = ScenarioSpec::from_toml_str(&bad).unwrap_err().to_string();
    assert!(e.contains("bogus"), "{e}");
    let e = build_error("stiffness = [100.0, 100.0, 50.0]", "stiffness = [100.0, 100.0]");
    assert!(e.contains("controller.stiffness"), "{e}");
    let e = build_error("step = 0.001", "step = nan");
    assert!(e.contains("simulation.step"), "{e}");
}

/// The `oscillation` target shape (soak runs): starts at rest, swings between 0 and 1 with
/// its period, and its rate is the derivative of its value (the energy audit's moving-
/// target power uses the rate).
#[test]
fn oscillation_shape_rate_is_its_derivative_and_bad_periods_name_the_key() {
    use flexbase::sim::Shape;
    let shape = Shape::Oscillation { start: 1.0, period: 4.0 };
    assert_eq!(shape.value_and_rate(0.5), (0.0, 0.0));
    let (v, r) = shape.value_and_rate(3.0);
    assert!((v - 1.0).abs() < 1e-15 && r.abs() < 1e-15, "half a period in: ({v}, {r})");
    let h = 1e-6;
    for t in [1.001, 1.7, 2.9, 4.2, 8.8] {
        let (_, rate) = shape.value_and_rate(t);
        let fd = (shape.value_and_rate(t + h).0 - shape.value_and_rate(t - h).0) / (2.0 * h);
        assert!((rate - fd).abs() < 1e-8, "t = {t}: rate {rate} vs {fd}");
    }
    let with = |shape: &str| PAPER_SIM1.replace("shape = \"prefiltered_step\"", shape);
    let spec = ScenarioSpec::from_toml_str(&with("shape = \"oscillation\"\nperiod = 5.0")).unwrap();
    let s = spec.build(flexbase::builtin::paper_model()).unwrap();
    assert_eq!(s.inputs.target.shape, Shape::Oscillation { start: 0.0, period: 5.0 });
    for (text, key) in [
        ("shape = \"oscillation\"\nperiod = 0.0", "target.period"),
        ("shape = \"oscillation\"\nperiod = nan", "target.period"),
        ("shape = \"ramp\"\nperiod = 2.0", "target.period"),
    ] {
        let spec = ScenarioSpec::from_toml_str(&with(text)).unwrap();
        let e = spec.build(flexbase::builtin::paper_model()).err().unwrap().to_string();
        assert!(e.contains(key), "{text}: {e}");
    }
}

/// The run summary reads the end of the run: x_b from the final state, x̄_b and the errors
/// from the trace's last row, the largest |energy residual| over every row; N is 0 for the
/// reference variant and the cap in tolerance mode; a Newton run names its steps.
#[test]
fn run_summary_reports_the_end_of_the_run_and_the_iteration_rules() {
    use flexbase::controller::Estimator;
    use flexbase::sim::RunSummary;
    let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
    spec.simulation.duration = Some(0.3);
    let s = spec.build(flexbase::builtin::paper_model()).unwrap();
    let (controller, settings) = (s.controller.settings().clone(), s.settings.clone());
    let mut sim =
        Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
    sim.run(|_, _| {}).unwrap();
    let summary = RunSummary::new("short", &controller, &settings, sim.trace(), sim.q());
    let trace = sim.trace();
    assert_eq!(summary.controller, "proposed");
    assert_eq!((summary.iterations, summary.tolerance), (3, None));
    assert_eq!((summary.estimator, summary.newton_steps), ("fixed_point", None));
    assert_eq!(summary.steady_state.x_b, vec![sim.q()[0]]);
    assert_eq!(
        summary.steady_state.x_b_estimate,
        vec![trace.last("base_estimate_base_tilt").unwrap()]
    );
    assert_eq!(summary.steady_state.e_t, trace.last("e_t"));
    assert_eq!(summary.energy_residual_max, trace.max_abs("energy_residual"));
    assert_eq!(
        (summary.settings.integrator, summary.settings.control.as_str()),
        ("rk4", "continuous")
    );
    let reference = ControllerSettings { variant: Variant::Reference, ..controller.clone() };
    let r = RunSummary::new("r", &reference, &settings, trace, sim.q());
    assert_eq!((r.controller, r.iterations), ("reference", 0));
    let tolerance = ControllerSettings {
        iterations: Iterations::Tolerance { tolerance: 1e-9, max_iterations: 40 },
        ..controller.clone()
    };
    let t = RunSummary::new("t", &tolerance, &settings, trace, sim.q());
    assert_eq!((t.iterations, t.tolerance), (40, Some(1e-9)));
    let newton = ControllerSettings { estimator: Estimator::Newton { steps: 2 }, ..controller };
    let n = RunSummary::new("n", &newton, &settings, trace, sim.q());
    assert_eq!((n.estimator, n.newton_steps), ("newton", Some(2)));
}

#[test]
fn recorded_task_error_equals_the_3d_evaluation_at_the_recorded_state() {
    // Without audit or wrench a planar plant and task is evaluated in the plane at the
    // state too (no 3-D kinematics): the recorded error must still be the 3-D task error
    // at the recorded q and target; with the audit the state takes the 3-D path.
    use flexbase::controller::{TaskEvaluation, TaskPotential};
    use flexbase::{forward_kinematics, Data};
    for audit in [false, true] {
        let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
        spec.simulation.duration = Some(0.5);
        spec.simulation.control = Some("sampled".into());
        spec.simulation.energy_audit = Some(audit);
        let s = spec.build(flexbase::builtin::paper_model()).unwrap();
        let (plant, task) = (s.plant.clone(), s.controller.task().clone());
        let mut sim =
            Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
        sim.run(|_, _| {}).unwrap();
        let trace = sim.into_trace();
        let column = |name: &str| {
            &trace
                .columns
                .iter()
                .find(|c| c.name == name)
                .unwrap_or_else(|| panic!("{name}"))
                .values
        };
        let q_names: Vec<String> = plant.joints().iter().map(|j| format!("q_{}", j.name)).collect();
        let (mut data, mut eval) = (Data::new(&plant), TaskEvaluation::new(3, plant.dof()));
        let rows = column("time").len();
        assert!(rows > 400);
        for row in 0..rows {
            let q = DVector::from_iterator(plant.dof(), q_names.iter().map(|n| column(n)[row]));
            let target: Vec<f64> =
                ["target_u", "target_w", "target_angle"].iter().map(|n| column(n)[row]).collect();
            forward_kinematics(&plant, &mut data, &q);
            task.evaluate_columns(&data, &target, &mut eval, 0);
            for (k, name) in ["error_u", "error_w", "error_angle"].iter().enumerate() {
                let err = (column(name)[row] - eval.error[k]).abs();
                assert!(err <= 1e-13, "audit {audit}, row {row}: {name} differs by {err:e}");
            }
        }
    }
}
