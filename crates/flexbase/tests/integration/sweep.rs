//! Parameter sweeps (issue 5): keys set on the scenario document, errors naming the key
//! and value, and deterministic replay (issue 6) — a sweep point's run equals a
//! hand-built `Simulation` bit for bit, and serial and parallel sweeps agree bit for bit.

use flexbase::builtin::{self, PAPER_INITIAL_POSTURE};
use flexbase::controller::{Controller, ControllerSettings, Iterations, Task, Variant};
use flexbase::scenario::PAPER_SIM1;
use flexbase::sim::{
    ControlMode, Inputs, Integrator, Shape, Signal, Simulation, SimulationSettings, Trace,
};
use flexbase::sweep::{Sweep, SweepAxis, SweepError};
use nalgebra::DVector;

fn sweep(assignments: &[&str]) -> Result<Sweep, SweepError> {
    let axes = assignments.iter().map(|a| SweepAxis::parse(a)).collect::<Result<Vec<_>, _>>()?;
    Sweep::new(PAPER_SIM1, axes)
}

/// The short sweep the replay tests run: 2 × 2 points of 0.2 s.
fn short_sweep() -> Sweep {
    sweep(&[
        "plant.base_stiffness_scale=0.75,1.25",
        "controller.variant=proposed,reference",
        "simulation.duration=0.2",
    ])
    .unwrap()
}

fn run_point(sweep: &Sweep, index: usize) -> Trace {
    let scenario = sweep.spec(index).unwrap().build(builtin::paper_model()).unwrap();
    let mut sim = scenario.into_simulation().unwrap();
    sim.run(|_, _| {}).unwrap();
    sim.into_trace()
}

#[track_caller]
fn assert_bit_identical(a: &Trace, b: &Trace, what: &str) {
    assert_eq!(a.columns.len(), b.columns.len(), "{what}");
    assert!(a.len() > 100, "{what}: {} rows", a.len());
    for (x, y) in a.columns.iter().zip(&b.columns) {
        assert_eq!(x.name, y.name, "{what}");
        assert_eq!(x.values.len(), y.values.len(), "{what}: column {}", x.name);
        for (k, (p, q)) in x.values.iter().zip(&y.values).enumerate() {
            assert_eq!(
                p.to_bits(),
                q.to_bits(),
                "{what}: column {} row {k}: {p:e} vs {q:e}",
                x.name
            );
        }
    }
}

#[test]
fn points_are_row_major_with_the_first_key_slowest() {
    let s = short_sweep();
    assert_eq!(s.len(), 4);
    let labels: Vec<Vec<(String, String)>> = (0..4).map(|i| s.assignments(i)).collect();
    assert_eq!(labels[1][0].1, "0.75");
    assert_eq!(labels[1][1].1, "reference");
    assert_eq!(labels[2][0].1, "1.25");
    assert_eq!(labels[2][1].1, "proposed");
    assert!(labels.iter().all(|l| l[2] == ("simulation.duration".to_string(), "0.2".to_string())));
    let spec = s.spec(3).unwrap();
    assert_eq!(spec.plant.unwrap().base_stiffness_scale, Some(1.25));
    assert_eq!(spec.controller.variant.as_deref(), Some("reference"));
    assert_eq!(spec.simulation.duration, Some(0.2));
    // Keys the base file does not set are created; the rest of the file is unchanged.
    assert_eq!(spec.controller.iterations, Some(3));
    assert_eq!(spec.name, "paper_sim1");
}

/// Issue 6, deterministic replay: point (K_b × 1.25, reference) of the sweep, built from
/// the edited TOML document, equals the same simulation assembled by hand from library
/// types, bit for bit in every trace column.
#[test]
fn a_sweep_run_equals_a_standalone_simulation_bit_for_bit() {
    let s = short_sweep();
    let from_sweep = run_point(&s, 3);

    let model = builtin::paper_model();
    let plant =
        model.with_base(model.base_stiffness() * 1.25, model.base_damping().clone()).unwrap();
    let settings = ControllerSettings {
        variant: Variant::Reference,
        iterations: Iterations::Fixed(3),
        ..Default::default()
    };
    let mut controller =
        Controller::new(model.clone(), Task::Planar(builtin::paper_task(&model)), settings)
            .unwrap();
    let theta0 = DVector::from_row_slice(&PAPER_INITIAL_POSTURE);
    let inputs = Inputs {
        target: Signal {
            offset: controller.target_at(&theta0),
            amplitude: vec![0.5, 0.0, 0.0],
            shape: Shape::PrefilteredStep { start: 0.0 },
            quadrature: Vec::new(),
            waypoints: Vec::new(),
        },
        wrench: Signal::constant(vec![0.0; 6]),
        wrench_frame: model.tool_frame().unwrap(),
    };
    let sim_settings = SimulationSettings {
        duration: 0.2,
        step: 1e-3,
        integrator: Integrator::Rk4,
        control: ControlMode::Continuous,
        record_every: 1,
        energy_audit: true,
    };
    let mut q0 = DVector::zeros(4);
    q0.rows_mut(1, 3).copy_from(&theta0);
    let mut sim =
        Simulation::new(plant, controller, inputs, sim_settings, q0, DVector::zeros(4)).unwrap();
    sim.run(|_, _| {}).unwrap();
    assert_bit_identical(&from_sweep, sim.trace(), "sweep point 3 vs hand-built simulation");
}

/// Issue 6: the sweep run serially and on two threads (each taking every other point,
/// in the opposite order) gives the same traces bit for bit.
#[test]
fn serial_and_parallel_sweeps_are_bit_identical() {
    let s = short_sweep();
    let serial: Vec<Trace> = (0..s.len()).map(|i| run_point(&s, i)).collect();
    let mut parallel: Vec<Option<Trace>> = vec![None; s.len()];
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2)
            .map(|t| {
                let s = &s;
                scope.spawn(move || {
                    (0..s.len())
                        .rev()
                        .filter(|i| i % 2 == t)
                        .map(|i| (i, run_point(s, i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (i, trace) in h.join().unwrap() {
                parallel[i] = Some(trace);
            }
        }
    });
    for (i, (a, b)) in serial.iter().zip(&parallel).enumerate() {
        assert_bit_identical(a, b.as_ref().unwrap(), &format!("point {i}"));
    }
    // And the points do differ (the sweep changes something).
    assert_ne!(serial[0].last("e_t"), serial[1].last("e_t"));
    assert_ne!(serial[0].last("q_base_tilt"), serial[2].last("q_base_tilt"));
}

#[test]
fn bad_keys_and_values_name_the_key_and_the_value() {
    for (assignment, fragments) in [
        (
            "plant.base_stiffness_scale=1,abc",
            &["`plant.base_stiffness_scale` = `abc`", "expected f64"][..],
        ),
        ("plant.bogus=1", &["`plant.bogus` = `1`", "unknown field `bogus`"]),
        ("controller.iterations=3.5", &["`controller.iterations` = `3.5`", "expected usize"]),
        ("controller.stiffness=[1;2;x]", &["`controller.stiffness` = `[1;2;x]`"]),
        ("controller.stiffness[7]=1", &["controller.stiffness", "out of range"]),
        ("controller.variant.x=1", &["`controller.variant` is a string, not a table"]),
        ("plant.base_stiffness_scale", &["expected KEY=V1,V2"]),
        ("plant..x=1", &["plant..x"]),
    ] {
        let e = sweep(&[assignment])
            .err()
            .unwrap_or_else(|| panic!("{assignment}: accepted"))
            .to_string();
        for f in fragments {
            assert!(e.contains(f), "{assignment}: `{f}` not in: {e}");
        }
        assert!(!e.contains('\n'), "one line: {e}");
    }
    let e = sweep(&["simulation.duration=1", "simulation.duration=2"]).unwrap_err();
    assert_eq!(e, SweepError::DuplicateKey { key: "simulation.duration".into() });
    // An element of an existing array, and a key in a table the file does not have.
    let s = sweep(&["controller.stiffness[0]=200,300", "plant.payload.mass=2"]).unwrap();
    let spec = s.spec(1).unwrap();
    assert_eq!(spec.plant.as_ref().unwrap().payload.as_ref().unwrap().mass, 2.0);
    let scenario = spec.build(builtin::paper_model()).unwrap();
    assert_eq!(scenario.controller.task().stiffness_matrix()[(0, 0)], 300.0);
}
