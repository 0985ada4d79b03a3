//! Benchmarks of the controller and the closed loop.
//!
//! ```sh
//! cargo bench -p flexbase --bench control
//! ```
//!
//! - `control_step`: one full control cycle (N estimate iterations plus the final
//!   evaluation, the law and the diagnostics) on `bench_1p3` (planar task, N = 3),
//!   `bench_6p7` (pose task, N = 5) and the paper model (N = 3); and the Newton estimate
//!   (`bench_6p7 newton 1/2`, `paper newton 2`) beside `bench_6p7 N=3`.
//! - `plant_rk4_step`: one RK4 step (4 ABA evaluations with base springs) of
//!   the plant alone, comparable with MuJoCo's `mj_step` (RK4, contacts off).
//! - `paper_closed_loop_1s`: 1 s of the paper's simulation 1 (RK4 at 1 ms, N = 3 controller
//!   sampled at 1 kHz), with and without the energy audit; real-time factor = 1 s / time.
//!
//! ## Instructions per call (callgrind, `examples/control_calls.rs`, release profile)
//!
//! `cargo build --release -p flexbase --example control_calls`, then
//! `valgrind --tool=callgrind --toggle-collect='control_calls::call_*'
//! target/release/examples/control_calls <model> <control|plant|closed_loop> 1000 [fixed:N|newton:S]`;
//! total Ir / 1000. Measured 2026-12-14 on the final tree of the session:
//!
//! | call | ours | target | peer |
//! |---|---:|---:|---:|
//! | control step, bench_1p3, planar task, N = 3 | 10,085 | ≤ 13,500 | Pinocchio 4 × 6,725 = 26,900 |
//! | control step, bench_6p7, pose task, N = 5 | 35,596 | ≤ 60,000 | Pinocchio 6 × 19,768 = 118,608 |
//! | control step, Panda on its 6-DoF base (`panda_6dof`), pose task, N = 5 | 35,985 | ≤ 60,000 | |
//! | control step, paper model, N = 3 | 10,078 | | |
//! | control step, bench_6p7, N = 3 | 26,840 | | |
//! | control step, bench_6p7, Newton 2 steps | 33,118 | ≤ N = 3 (26,840): **missed** | |
//! | control step, paper model, Newton 2 steps | 10,853 | ≤ N = 3 (10,078): **missed** | |
//! | plant RK4 step, bench_1p3 (planar) | 7,127 | ≤ 19,296 (⅓ MuJoCo) | MuJoCo 57,887 |
//! | plant RK4 step, bench_6p7 | 46,541 | ≤ 48,348 (⅓ MuJoCo) | MuJoCo 145,045 |
//! | plant RK4 step, panda_6dof | 49,751 | | |
//! | plant RK4 step, paper model (planar) | 7,081 | | |
//! | closed-loop step, paper simulation 1 (`closed_loop`) | 20,258 | ≈ 17,000 for 300× here | |
//!
//! The control-step and plant-step targets are met. Where the instructions went this
//! session (paper closed-loop step 33,906 → 20,258, same commands before and after):
//!
//! - **The estimate's passes after the first** (`controller/base_estimate.rs`,
//!   `MovedBase`): when the base joints form a chain from the root whose last body carries
//!   the arm and the task frame, a new x_b moves all of that rigidly by
//!   `ΔT = T_b(x) T_b(x_ref)⁻¹`. Those passes place only the base joints, move the task
//!   frame and the carried first moment by ΔT and write the base Jacobian columns
//!   directly; the final pass also turns the arm's Jacobian columns and gravity vectors by
//!   ΔR. Tested against the direct map to 1e-12 (paper, Panda on 6 DoF, a random tree on 3).
//!   Paper N = 3 13,426 → 10,078; bench_6p7 N = 5 49,663 → 35,596; Panda 52,067 → 35,985.
//!   Newton's passes after its first take it too (the shortcut pass then also writes the
//!   base subtree moments its Hessian reads): Newton 2 on bench_6p7 35,808 → 33,118.
//! - **The planar ABA** (`dynamics/planar_aba.rs`): planar models (`Model::plane_normal`;
//!   the paper model and bench_1p3) run the recursion on 3-D planar vectors (AVX2 build as
//!   the 6-D one, bit-identical to the baseline build): an ABA after kinematics 2,680 →
//!   ~1,000 on the paper model.
//! - **`aba_accelerations`**: the simulator's intermediate RK4 stages (no wrench, no audit)
//!   and the plant bench compute a planar model's placements in the plane from q (one
//!   sin_cos per revolute joint and 2-D offsets) instead of the 3-D joint kinematics.
//! - **A table-driven `atan2`** (`math.rs`, within 1 ulp of std, ~62 instructions) for the
//!   planar task; K_b⁻¹ applied as one product; `finish`, the field and RK4 updates on raw
//!   slices; a sampled run's intermediate stages skip the target signal and a zero wrench
//!   signal is not evaluated; without the audit only the needed frames are placed.
//!
//! With the baseline x86-64 build (no AVX2) the 6-D plant steps count 19,292 and 55,558
//! (before the planar path). History: with RNEA + CRBA + Cholesky the plant steps were
//! 25,179 and 101,325; before the light estimate passes, cached joint sin/cos and the
//! closed-form quaternion the control steps were 21,102 (1+3) and 122,229 (6+7). Counts
//! move by about ±1 % between builds with code layout alone.
//!
//! ## Estimators: error of x̄_b versus cost (issue 5)
//!
//! `cargo run --release -p flexbase --example estimator_table -- --callgrind` (after
//! building `control_calls`) prints every row; ‖x̄ − x*‖_K/‖x*‖_K against 300 plain
//! iterations of T, instructions per control step:
//!
//! | estimator | paper | instr. | bench_1p3 | instr. | bench_6p7 | instr. |
//! |---|---:|---:|---:|---:|---:|---:|
//! | fixed point N = 1 | 1.4e-1 | 7,006 | 4.8e-2 | 7,005 | 7.5e-3 | 18,084 |
//! | fixed point N = 2 | 1.9e-2 | 8,542 | 2.3e-3 | 8,542 | 2.3e-4 | 22,462 |
//! | fixed point N = 3 | 2.7e-3 | 10,078 | 1.1e-4 | 10,079 | 8.7e-6 | 26,840 |
//! | fixed point N = 4 | 3.8e-4 | 11,614 | 5.2e-6 | 11,616 | 3.4e-7 | 31,218 |
//! | fixed point N = 5 | 5.3e-5 | 13,150 | 2.5e-7 | 13,153 | 1.3e-8 | 35,596 |
//! | fixed point N = 6 | 7.4e-6 | 14,686 | 1.2e-8 | 14,690 | 5.1e-10 | 39,970 |
//! | fixed point N = 7 | 1.0e-6 | 16,222 | 5.7e-10 | 16,223 | 2.0e-11 | 44,334 |
//! | fixed point N = 8 | 1.4e-7 | 17,758 | 2.7e-11 | 17,756 | 7.7e-13 | 48,702 |
//! | Newton, 1 step | 2.8e-7 | 8,349 | 8.2e-5 | 8,354 | 1.5e-5 | 24,187 |
//! | Newton, 2 steps | 1.3e-15 | 10,853 | 5.7e-13 | 10,853 | 1.4e-14 | 33,118 |
//! | Newton, 3 steps | 2.7e-15 | 13,357 | 4.1e-16 | 13,364 | 5.1e-16 | 42,013 |
//!
//! With the rigid-arm shortcut a fixed-point iteration after the first costs ~1,540
//! (paper) and ~4,380 (bench_6p7) instructions and a Newton step ~2,500 and ~8,900 (the
//! Hessian assembly and factor on top), so two Newton steps cost more than the paper's
//! N = 3 (+8 % on the paper model, +23 % on bench_6p7, less than the fixed point's N = 5
//! there), for 10⁸ times less error.
//!
//! ## Criterion medians (2026-12-14 02:44 UTC, the other core idle, load ≈ 1; this
//! shared VM swings ±25 % within a session and more between sessions: the same build
//! measured the closed loop at 4.08, 4.30 and 4.71 ms within one hour)
//!
//! `cargo bench -p flexbase --bench control -- "paper_closed_loop|control_step|plant_rk4"`
//!
//! | bench | median |
//! |---|---:|
//! | control_step bench_1p3 N=3 | 2.13 µs |
//! | control_step bench_6p7 N=5 | 6.77 µs |
//! | control_step panda_6dof N=5 | 6.87 µs (target ≤ 10 µs) |
//! | control_step paper N=3 | 2.12 µs |
//! | control_step bench_6p7 N=3 / newton 1 / newton 2 | 5.19 / 4.99 / 6.97 µs |
//! | control_step paper newton 2 | 2.42 µs |
//! | plant_rk4_step bench_1p3 | 1.70 µs (MuJoCo: about 7 µs) |
//! | plant_rk4_step bench_6p7 | 9.40 µs (MuJoCo: about 12 µs) |
//! | paper_closed_loop_1s, sampled 1 kHz | 4.30 ms (233× real time; target ≥ 300×) |
//! | paper_closed_loop_1s, sampled 1 kHz, audit | 12.5 ms (80× real time) |
//!
//! **The closed loop still misses its target** (173× at the start of the session). Per
//! 1 ms step, 20,258 instructions: the N = 3 control step 10,078; the plant's four dynamics
//! evaluations about 5,300 (three in-plane `aba_accelerations` and one ABA after the
//! state's 3-D kinematics, which the trace's tool error needs); the state's kinematics
//! ~800; the trace row ~1,000 (the tool error at the true state, then 40 column pushes);
//! signals, stage bookkeeping and the RK4 updates the rest. This machine ran 4.7–5.2
//! instructions/ns today, so 300× (3.33 µs per step) needs about 17,000. Next candidates:
//! a planar path for the controller's direct pass (its 3-D kinematics, gravity and Jacobian
//! are ~2,200 of the 10,000).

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
        ("panda_6dof", bench_models::panda_6dof(), 5),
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
