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
//! | call | ours | target | peer |
//! |---|---:|---:|---:|
//! | control step, bench_1p3, planar task, N = 3 (3 light + 1 full pass) | 13,176 | ≤ 13,500 | Pinocchio 4 × 6,725 = 26,900 |
//! | control step, bench_6p7, pose task, N = 5 | 49,663 | ≤ 60,000 | Pinocchio 6 × 19,768 = 118,608 |
//! | control step, Panda on its 6-DoF base (`panda_6dof`), pose task, N = 5 | 52,067 | ≤ 60,000 | |
//! | control step, paper model, N = 3 | 13,045 | | |
//! | control step, bench_6p7, Newton 2 steps | 39,629 | ≤ N = 3 (36,339) | |
//! | control step, paper model, Newton 2 steps | 13,129 | ≤ N = 3 (13,426) | |
//! | plant RK4 step, bench_1p3 (planar ABA) | 9,233 | ≤ 19,296 (⅓ MuJoCo) | MuJoCo 57,887 |
//! | plant RK4 step, bench_6p7 | 47,202 | ≤ 48,348 (⅓ MuJoCo) | MuJoCo 145,045 |
//! | plant RK4 step, panda_6dof | 50,782 | | |
//! | plant RK4 step, paper model (planar ABA) | 9,335 | | |
//! | closed-loop step, paper simulation 1 (`closed_loop`) | 27,395 | | |
//!
//! Both control steps and both plant steps meet their targets. The plant's forward dynamics
//! is the world-frame articulated-body algorithm (`flexbase::aba`), whose three passes run
//! in an AVX2 build when the CPU has one (runtime detection, bit-identical results; MuJoCo's
//! wheel is an AVX build too); with the baseline x86-64 build the plant steps count 19,292
//! and 55,558 (before the planar path). The paper model and bench_1p3 are planar
//! (`Model::plane_normal`), so `aba` dispatches them to the planar recursion
//! (`dynamics/planar_aba.rs`, 3-D planar vectors, also AVX2-built): an ABA after
//! kinematics went from 2,680 to 1,016 instructions on the paper model, its plant step from
//! 15,923 to 9,335, bench_1p3's from 16,489 to 9,233 and the paper's closed-loop step from
//! 33,906 to 27,395 (measured before and after on the same tree; what remains of a plant
//! step is mostly the four joint-kinematics passes, ~920 each). The 6-D models'
//! rows moved by about +1 % with code layout alone (unchanged source). History: with RNEA + CRBA + Cholesky they were 25,179 and 101,325; before
//! the light estimate passes, cached joint sin/cos and the closed-form quaternion the
//! control steps were 21,102 (1+3) and 122,229 (6+7).
//! Newton meets its cost target on the paper model (and bench_1p3) but not on bench_6p7
//! (+9 %, see below; +7 % after the Cholesky kernels moved to raw slices: Newton 2 39,195
//! against N = 3 36,546 on bench_6p7, paper Newton 2 12,933). Counts move by about ±1 %
//! between builds with code layout alone (the same source measured 13,189 and 13,176).
//! The two paper-model rows were re-measured after the planar pose task's angle moved from
//! glibc's `atan2` (about 140 instructions) to `math::atan2` (about 60): 13,275 → 13,045 and
//! 12,879 → 12,706, measured back to back; the estimator table below predates that.
//!
//! ## Estimators: error of x̄_b versus cost (issue 5)
//!
//! `cargo run --release -p flexbase --example estimator_table -- --callgrind` (after
//! building `control_calls`) prints every row; ‖x̄ − x*‖_K/‖x*‖_K against 300 plain
//! iterations of T, instructions per control step:
//!
//! | estimator | paper | instr. | bench_1p3 | instr. | bench_6p7 | instr. |
//! |---|---:|---:|---:|---:|---:|---:|
//! | fixed point N = 1 | 1.4e-1 | 8,354 | 4.8e-2 | 8,228 | 7.5e-3 | 23,015 |
//! | fixed point N = 2 | 1.9e-2 | 10,890 | 2.3e-3 | 10,702 | 2.3e-4 | 29,677 |
//! | fixed point N = 3 | 2.7e-3 | 13,426 | 1.1e-4 | 13,176 | 8.7e-6 | 36,339 |
//! | fixed point N = 4 | 3.8e-4 | 15,962 | 5.2e-6 | 15,650 | 3.4e-7 | 43,001 |
//! | fixed point N = 5 | 5.3e-5 | 18,498 | 2.5e-7 | 18,124 | 1.3e-8 | 49,663 |
//! | fixed point N = 6 | 7.4e-6 | 21,034 | 1.2e-8 | 20,598 | 5.1e-10 | 56,321 |
//! | fixed point N = 7 | 1.0e-6 | 23,570 | 5.7e-10 | 23,068 | 2.0e-11 | 62,979 |
//! | fixed point N = 8 | 1.4e-7 | 26,106 | 2.7e-11 | 25,538 | 7.7e-13 | 69,631 |
//! | Newton, 1 step | 2.8e-7 | 9,634 | 8.2e-5 | 9,508 | 1.5e-5 | 28,559 |
//! | Newton, 2 steps | 2.1e-15 | 13,129 | 5.7e-13 | 12,941 | 1.4e-14 | 39,629 |
//! | Newton, 3 steps | 0.0e0 | 16,624 | 2.7e-16 | 16,374 | 8.8e-17 | 50,645 |
//!
//! Two Newton steps beat the paper's N = 3 in cost on the two 1-DoF bases and miss it by
//! 9 % on the 6-DoF base (the 6×6 Hessian assembly, ~3,000 instructions per step, and
//! the shared `cholesky_in_place` factor + solve, ~1,900), for 10⁸ times less error.
//!
//! Criterion medians of the same run (2026-12-13, the 2-core machine shared with parallel
//! builds, load ≈ 3: ±30 % between runs, compare within a run): control_step bench_1p3
//! N=3 2.06 µs, bench_6p7 N=5 6.96 µs, paper N=3 2.10 µs, bench_6p7 N=3 6.02 µs,
//! bench_6p7 newton 1 4.37 µs, bench_6p7 newton 2 6.26 µs, paper newton 2 2.15 µs.
//!
//! ## Criterion medians (2026-12-14 00:09 UTC, the other core idle, load ≈ 1; this
//! shared VM still swings ±40 % between sessions, so compare within one run)
//!
//! `cargo bench -p flexbase --bench control -- "paper_closed_loop|control_step|plant_rk4"`
//!
//! | bench | median |
//! |---|---:|
//! | control_step bench_1p3 N=3 | 2.40 µs |
//! | control_step bench_6p7 N=5 | 9.12 µs |
//! | control_step panda_6dof N=5 | 9.22 µs (target ≤ 10 µs) |
//! | control_step paper N=3 | 2.45 µs |
//! | plant_rk4_step bench_1p3 | 2.92 µs (MuJoCo: about 7 µs) |
//! | plant_rk4_step bench_6p7 | 7.55 µs (MuJoCo: about 12 µs) |
//! | paper_closed_loop_1s, sampled 1 kHz | 5.77 ms (173× real time; target ≥ 300×) |
//! | paper_closed_loop_1s, sampled 1 kHz, audit | 13.3 ms (75× real time) |
//!
//! The closed loop misses its target. Per 1 ms step it costs about 34,000 instructions
//! (callgrind over `flexbase simulate` of a 1 s sampled paper_sim1): the N = 3 control step
//! 11,900, four ABA evaluations 10,700 (2,700 each on the 4-body paper model, whose planar
//! structure the general 6-D recursion does not exploit), joint placements 2,000, the
//! stage bookkeeping and signals about 6,000, the trace row 1,300. At this machine's
//! ~6 instructions/ns that is ~5.8 µs; 300× needs 3.3 µs. Earlier: 13.0 ms (77×) with
//! RNEA + CRBA + Cholesky under load.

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
