//! Benchmarks of the controller and the closed loop.
//!
//! ```sh
//! cargo bench -p flexbase --bench control
//! ```
//!
//! - `control_step`: one full control cycle (N estimate iterations plus the final
//!   evaluation, the law and the diagnostics) on `bench_1p3` (planar task, N = 3),
//!   `bench_6p7` (pose task, N = 5) and the paper model (N = 3).
//! - `plant_rk4_step`: one RK4 step (4 forward-dynamics evaluations with base springs) of
//!   the plant alone, comparable with MuJoCo's `mj_step` (RK4, contacts off).
//! - `paper_closed_loop_1s`: 1 s of the paper's simulation 1 (RK4 at 1 ms, N = 3 controller
//!   sampled at 1 kHz), with and without the energy audit; real-time factor = 1 s / time.
//!
//! ## Instructions per call (callgrind, `examples/control_calls.rs`, release profile)
//!
//! | call | ours | target | peer |
//! |---|---:|---:|---:|
//! | control step, bench_1p3, planar task, N = 3 (3 light + 1 full pass) | 13,368 | ≤ 13,500 | Pinocchio 4 × 6,725 = 26,900 |
//! | control step, bench_6p7, pose task, N = 5 | 50,548 | ≤ 60,000 | Pinocchio 6 × 19,768 = 118,608 |
//! | control step, paper model, N = 3 | 13,599 | | |
//! | plant RK4 step, bench_1p3 | 25,179 | ≤ 19,296 (⅓ MuJoCo) | MuJoCo 57,887 |
//! | plant RK4 step, bench_6p7 | 101,325 | ≤ 48,348 (⅓ MuJoCo) | MuJoCo 145,045 |
//!
//! The control step meets both targets; the plant
//! step is below MuJoCo's count but not at a third of it (4 evaluations of
//! RNEA + CRBA + Cholesky per step; an ABA would not beat that here, see `core.rs`).
//! Before the light estimate passes, cached joint sin/cos and the closed-form quaternion
//! the control steps were 21,102 (1+3) and 122,229 (6+7).
//!
//! ## Criterion medians (2026-12-13, 2-core machine busy with parallel builds: ±30 %,
//! measured one optimisation step before the final counts above)
//!
//! | bench | median |
//! |---|---:|
//! | control_step bench_1p3 N=3 | 3.66 µs |
//! | control_step bench_6p7 N=5 | 13.6 µs |
//! | control_step paper N=3 | 4.24 µs |
//! | plant_rk4_step bench_1p3 | 7.49 µs |
//! | plant_rk4_step bench_6p7 | 28.4 µs |
//! | paper_closed_loop_1s, sampled 1 kHz | 13.0 ms (77× real time) |
//! | paper_closed_loop_1s, sampled 1 kHz, audit | 26.3 ms (38× real time) |

// `criterion_group!` generates undocumented public functions.
#![allow(missing_docs)]

#[path = "support/bench_models.rs"]
mod bench_models;
#[path = "support/control_setups.rs"]
mod control_setups;

use std::hint::black_box;

use control_setups::{control_setup, control_setup_with, PlantRk4};
use criterion::{criterion_group, criterion_main, Criterion};
use flexbase::controller::Estimator;
use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
use flexbase::sim::Simulation;

fn control_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("control_step");
    for (name, model, n) in [
        ("bench_1p3", bench_models::bench_1p3(), 3),
        ("bench_6p7", bench_models::bench_6p7(), 5),
        ("paper", flexbase::builtin::paper_model(), 3),
    ] {
        let mut s = control_setup(name, model, n);
        group.bench_function(format!("{name} N={n}"), |b| {
            b.iter(|| {
                black_box(
                    s.controller.step(black_box(&s.theta), &s.theta_dot, &s.target, None).unwrap(),
                );
            })
        });
    }
    // The Newton estimate (issue 5) beside the paper's N = 3 on the same set-ups.
    for (name, model, steps) in [
        ("bench_6p7", bench_models::bench_6p7(), 1),
        ("bench_6p7", bench_models::bench_6p7(), 2),
        ("paper", flexbase::builtin::paper_model(), 2),
    ] {
        let mut s = control_setup_with(name, model, 3, Estimator::Newton { steps });
        group.bench_function(format!("{name} newton {steps}"), |b| {
            b.iter(|| {
                black_box(
                    s.controller.step(black_box(&s.theta), &s.theta_dot, &s.target, None).unwrap(),
                );
            })
        });
    }
    let mut s = control_setup("bench_6p7", bench_models::bench_6p7(), 3);
    group.bench_function("bench_6p7 N=3", |b| {
        b.iter(|| {
            black_box(
                s.controller.step(black_box(&s.theta), &s.theta_dot, &s.target, None).unwrap(),
            );
        })
    });
    group.finish();
}

fn plant_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("plant_rk4_step");
    for (name, model) in
        [("bench_1p3", bench_models::bench_1p3()), ("bench_6p7", bench_models::bench_6p7())]
    {
        let mut plant = PlantRk4::new(&model);
        group.bench_function(name, |b| b.iter(|| plant.step(&model, 1e-3)));
    }
    group.finish();
}

fn closed_loop(c: &mut Criterion) {
    let mut group = c.benchmark_group("paper_closed_loop_1s");
    group.sample_size(20);
    for audit in [false, true] {
        let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
        spec.simulation.duration = Some(1.0);
        spec.simulation.control = Some("sampled".into());
        spec.simulation.energy_audit = Some(audit);
        let scenario = spec.build(flexbase::builtin::paper_model()).unwrap();
        group.bench_function(if audit { "sampled 1 kHz, audit" } else { "sampled 1 kHz" }, |b| {
            b.iter(|| {
                let s = scenario.clone();
                let mut sim =
                    Simulation::new(s.plant, s.controller, s.inputs, s.settings, s.q0, s.q_dot0)
                        .unwrap();
                sim.run(|_, _| {}).unwrap();
                black_box(sim.q()[0])
            })
        });
    }
    group.finish();
}

criterion_group!(control, control_steps, plant_steps, closed_loop);
criterion_main!(control);
