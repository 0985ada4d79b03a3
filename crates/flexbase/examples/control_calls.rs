//! Calls a control step or a plant RK4 step in a loop, for instruction counting.
//!
//! ```sh
//! cargo build --release -p flexbase --example control_calls
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out \
//!     --toggle-collect='control_calls::call_*' \
//!     target/release/examples/control_calls bench_6p7 control 1000
//! callgrind_annotate /tmp/cg.out | head   # total Ir / 1000 = instructions per call
//! ```
//!
//! Usage: `control_calls <paper|bench_1p3|bench_6p7|panda_6dof> <control|plant|closed_loop> <iterations>
//! [ESTIMATOR]`; the control step uses N = 3 (N = 5 on bench_6p7 and panda_6dof, with the pose task), or
//! ESTIMATOR: `fixed:N` (the paper's iteration with N) or `newton:S` (S Newton steps); a
//! `+custom` suffix (e.g. `fixed:5+custom`) wraps the built-in task in a [`CustomTask`],
//! which measures what the indirection of a user-defined task costs; a
//! `+nullspace:PROJECTION` suffix (`unprojected`, `static`, `dynamically_consistent`; e.g.
//! `fixed:5+nullspace:static`) adds the null-space term of `scenarios/panda6_*_nullspace.toml`
//! (K_n = 2 N·m/rad, D_n = 1…0.1 N·m·s/rad) about a posture 0.1 rad from θ; a
//! `+feedforward:velocity` or `+feedforward:acceleration` suffix adds the moving target's
//! feed-forward with a constant target rate, and `+stream` follows a target stream (one
//! sample every 10 steps, sent inside the measured call).
//! `examples/estimator_table.rs --callgrind` runs this for every row of its table.

#[path = "../benches/support/bench_models.rs"]
mod bench_models;
#[path = "../benches/support/control_setups.rs"]
mod control_setups;

use std::hint::black_box;
use std::process::ExitCode;

use control_setups::{control_setup_with, ControlSetup, PlantRk4};
use flexbase::controller::{
    Controller, ControllerSettings, CustomTask, Estimator, NullSpacePotential, NullSpaceProjection,
    StreamSettings, TargetFeedforward, TargetStream, Task,
};
use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
use flexbase::sim::Simulation;
use flexbase::Model;

#[inline(never)]
fn call_control(s: &mut ControlSetup) {
    black_box(s.controller.step(&s.theta, &s.theta_dot, &s.target, None).unwrap());
}

/// One real-time step following a target stream; every tenth call sends a sample first.
#[inline(never)]
fn call_stream(
    s: &mut ControlSetup,
    stream: &TargetStream,
    k: usize,
    target: &mut [f64],
    tau: &mut [f64],
) {
    if k % 10 == 0 {
        target[0] += 1e-4;
        stream.send(k as f64 * 1e-3, target).unwrap();
    }
    let (theta, theta_dot) = (s.theta.as_slice(), s.theta_dot.as_slice());
    black_box(s.controller.step_into(1e-3, theta, theta_dot, None, None, tau).unwrap());
}

#[inline(never)]
fn call_sim_step(sim: &mut Simulation) {
    sim.step().unwrap();
}

#[inline(never)]
fn call_plant(p: &mut PlantRk4, model: &Model) {
    p.step(model, 1e-3);
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    if !(4..=5).contains(&args.len()) {
        eprintln!(
            "usage: control_calls <paper|bench_1p3|bench_6p7|panda_6dof> <control|plant> <iterations> \
             [fixed:N|newton:S]"
        );
        return ExitCode::from(2);
    }
    let model = match args[1].as_str() {
        "paper" => flexbase::builtin::paper_model(),
        other => match bench_models::bench_model(other) {
            Some(m) => m,
            None => {
                eprintln!("unknown model `{other}`");
                return ExitCode::from(2);
            }
        },
    };
    let Ok(iterations) = args[3].parse::<usize>() else {
        eprintln!("iterations must be a number");
        return ExitCode::from(2);
    };
    match args[2].as_str() {
        "control" => {
            let default_n =
                if args[1].contains("6p7") || args[1].contains("panda") { 5 } else { 3 };
            let spec = args.get(4).map(String::as_str).unwrap_or("");
            let (spec, streamed) = match spec.strip_suffix("+stream") {
                Some(spec) => (spec, true),
                None => (spec, false),
            };
            let (spec, feedforward) = match spec.split_once("+feedforward:") {
                Some((spec, name)) => match TargetFeedforward::parse(name) {
                    Some(f) => (spec, f),
                    None => {
                        eprintln!("unknown feed-forward `{name}`: none, velocity or acceleration");
                        return ExitCode::from(2);
                    }
                },
                None => (spec, TargetFeedforward::None),
            };
            let (spec, nullspace) = match spec.split_once("+nullspace:") {
                Some((spec, name)) => match NullSpaceProjection::parse(name) {
                    Some(p) => (spec, Some(p)),
                    None => {
                        eprintln!("unknown projection `{name}`: {}", NullSpaceProjection::names());
                        return ExitCode::from(2);
                    }
                },
                None => (spec, None),
            };
            let (spec, custom) = match spec.strip_suffix("+custom") {
                Some(spec) => (spec, true),
                None => (spec, false),
            };
            let number = |prefix: &str| spec.strip_prefix(prefix).and_then(|v| v.parse().ok());
            let (n, estimator) = if spec.is_empty() {
                (default_n, Estimator::FixedPoint)
            } else if let Some(n) = number("fixed:") {
                (n, Estimator::FixedPoint)
            } else if let Some(steps) = number("newton:") {
                (default_n, Estimator::Newton { steps })
            } else {
                eprintln!("estimator must be fixed:N or newton:S, not `{spec}`");
                return ExitCode::from(2);
            };
            let mut s = control_setup_with(&args[1], model, n, estimator);
            if custom {
                let c = &s.controller;
                // The built-in task behind the custom indirection (a Task is a TaskPotential).
                let task = Task::Custom(CustomTask::new("delegate", c.task().clone()));
                let settings = c.settings().clone();
                s.controller = Controller::new(c.model().clone(), task, settings).unwrap();
            }
            if let Some(projection) = nullspace {
                let n = s.theta.len();
                let k = vec![2.0; n];
                let d: Vec<f64> =
                    (0..n).map(|i| [1.0, 1.0, 0.5, 0.5, 0.3, 0.3, 0.1][i % 7]).collect();
                let posture: Vec<f64> = s.theta.iter().map(|t| t + 0.1).collect();
                let ns = NullSpacePotential::diagonal(&k, &d, &posture).projected(projection);
                let c = &s.controller;
                let settings = ControllerSettings { nullspace: Some(ns), ..c.settings().clone() };
                s.controller =
                    Controller::new(c.model().clone(), c.task().clone(), settings).unwrap();
            }
            if feedforward != TargetFeedforward::None {
                let c = &s.controller;
                let settings = ControllerSettings { feedforward, ..c.settings().clone() };
                s.controller =
                    Controller::new(c.model().clone(), c.task().clone(), settings).unwrap();
                let len = s.target.len();
                let rate: Vec<f64> = (0..len).map(|i| if i < 3 { 0.1 } else { 0.0 }).collect();
                let acceleration: Vec<f64> =
                    (0..len).map(|i| if i < 3 { 0.5 } else { 0.0 }).collect();
                s.controller.set_target_rate(&rate, Some(&acceleration)).unwrap();
            }
            if streamed {
                let len = s.target.len();
                let stream = s.controller.target_stream(StreamSettings::new(len)).unwrap();
                let n = s.theta.len();
                let mut tau = vec![0.0; n];
                let mut target = s.target.clone();
                for k in 0..iterations {
                    call_stream(&mut s, &stream, k, &mut target, &mut tau);
                }
                return ExitCode::SUCCESS;
            }
            for _ in 0..iterations {
                call_control(&mut s);
            }
        }
        "plant" => {
            let mut p = PlantRk4::new(&model);
            for _ in 0..iterations {
                call_plant(&mut p, &model);
            }
        }
        "closed_loop" => {
            // The paper's simulation 1 as `benches/control.rs` runs it: RK4 at 1 ms, N = 3
            // sampled at 1 kHz, no energy audit (the model argument must be `paper`).
            if args[1] != "paper" {
                eprintln!("closed_loop runs the paper's simulation 1: use the model `paper`");
                return ExitCode::from(2);
            }
            let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
            spec.simulation.duration = Some(iterations as f64 * 1e-3);
            spec.simulation.control = Some("sampled".into());
            spec.simulation.energy_audit = Some(false);
            let s = spec.build(model).unwrap();
            let mut sim =
                Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0)
                    .unwrap();
            for _ in 0..iterations {
                call_sim_step(&mut sim);
            }
            black_box(sim.q()[0]);
        }
        other => {
            eprintln!("unknown call `{other}`");
            return ExitCode::from(2);
        }
    }
    ExitCode::SUCCESS
}
