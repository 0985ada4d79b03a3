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
//!   sampled at 1 kHz) with the trace recorded every step, the same with the energy audit,
//!   and without the trace (a row at the start and the end only: the plant and the
//!   controller alone); real-time factor = 1 s / time.
//!
//! ## Instructions per call (callgrind, `examples/control_calls.rs`, release profile)
//!
//! `cargo build --release -p flexbase --example control_calls`, then
//! `valgrind --tool=callgrind --toggle-collect='control_calls::call_*'
//! target/release/examples/control_calls <model> <control|plant|closed_loop> 1000 [fixed:N|newton:S]`;
//! total Ir / 1000. Measured 2026-12-14 (fourth session) on its final tree:
//!
//! | call | ours | target | peer |
//! |---|---:|---:|---:|
//! | control step, bench_1p3, planar task, N = 3 | 5,170 | ≤ 13,500 | Pinocchio 4 × 6,725 = 26,900 |
//! | control step, bench_6p7, pose task, N = 5 | 33,330 | ≤ 60,000 | Pinocchio 6 × 19,768 = 118,608 |
//! | control step, Panda on its 6-DoF base (`panda_6dof`), pose task, N = 5 | 33,721 | ≤ 60,000 | |
//! | control step, paper model, N = 3 | 5,167 | | |
//! | control step, bench_6p7, N = 3 | 24,480 | | |
//! | control step, bench_6p7, Newton 2 steps | 30,699 | ≤ N = 3 (24,480): **missed** | |
//! | control step, paper model, Newton 2 steps | 5,930 | ≤ N = 3 (5,167): **missed** | |
//! | plant RK4 step, bench_1p3 (planar) | 7,035 | ≤ 19,296 (⅓ MuJoCo) | MuJoCo 57,887 |
//! | plant RK4 step, bench_6p7 | 46,121 | ≤ 48,348 (⅓ MuJoCo) | MuJoCo 145,045 |
//! | plant RK4 step, panda_6dof | 49,247 | | |
//! | plant RK4 step, paper model (planar) | 7,049 | | |
//! | closed-loop step, paper simulation 1 (`closed_loop`) | 14,037 | | |
//!
//! **Session of 2026-12-16, third (issue 16: one evaluation abstraction, the law, limiter and
//! fault policy as parts, user-defined tasks).** Same commands against a release build of
//! the previous tree (ad64f79) made the same day:
//!
//! | call | before | after |
//! |---|---:|---:|
//! | control step, paper model, N = 3 | 5,328 | 5,457 (+2.4 %) |
//! | control step, bench_1p3, N = 3 | 5,331 | 5,460 (+2.4 %) |
//! | control step, bench_6p7, pose task, N = 5 | 33,629 | 33,185 (−1.3 %) |
//! | control step, panda_6dof, pose task, N = 5 | 34,030 | 33,582 (−1.3 %) |
//! | control step, bench_6p7, N = 3 | 24,741 | 24,373 (−1.5 %) |
//! | control step, bench_6p7, Newton 2 steps | 30,848 | 30,466 (−1.2 %) |
//! | control step, paper model, Newton 2 steps | 6,084 | 6,202 (+1.9 %) |
//! | closed-loop step, paper simulation 1 (`closed_loop`, no audit) | 14,203 | 14,277 (+0.5 %) |
//! | control step, bench_6p7, N = 5, task as a `CustomTask` (`fixed:5+custom`) | | 33,478 (+0.9 % on the built-in) |
//! | control step, panda_6dof, N = 5, `CustomTask` | | 33,881 (+0.9 %) |
//! | control step, bench_6p7, Newton 2 steps, `CustomTask` | | 30,698 (+0.8 %) |
//!
//! Of the paper step's +129, about 70 are the one dispatch site (callgrind: `base_forces`
//! is now a call with a match per pass, four passes a cycle; `#[inline]` did not change
//! it); the rest, and the gains on the pose steps, are inlining and layout (one match
//! per `Task::dim`/`target_len`/`frame` instead of two took 18 off the paper step and 330
//! off bench_6p7), not analysed further. All within the issue's 3 %.
//!
//! **Session of 2026-12-22 (issue 21: rotor inertia, graded faults, the limits on the torque
//! sent).** Same commands, a release build of the tree with the changes against the
//! previous session's final counts (f19a4d8, above):
//!
//! | call | f19a4d8 | now |
//! |---|---:|---:|
//! | control step, paper model, N = 3 | 5,516 | 5,549 (+0.6 %) |
//! | control step, bench_1p3, N = 3 | 5,519 | 5,552 (+0.6 %) |
//! | control step, bench_6p7, pose task, N = 5 | 33,587 | 33,680 (+0.3 %) |
//! | control step, panda_6dof, pose task, N = 5 | 33,957 | 34,071 (+0.3 %) |
//! | control step, bench_6p7, Newton 2 steps | 30,727 | 30,359 (−1.2 %) |
//! | control step, paper model, Newton 2 steps | 6,258 | 6,297 (+0.6 %) |
//! | closed-loop step, paper simulation 1 | 14,509 | 14,748 (+1.6 %) |
//! | plant RK4 step, bench_6p7 | 46,317 | 46,797 (+1.0 %) |
//! | plant RK4 step, panda_6dof | 49,247 (12-14) | 50,006 |
//! | plant RK4 step, paper model (planar) | 7,049 (12-14) | 7,116 |
//! | panda_6dof N = 5, following a target stream (`+stream`, `step_into`) | 35,206 | 35,656 (+1.3 %) |
//!
//! (A first measurement midway, before the review's fixes and the gain and target range
//! checks, gave 5,516 / 33,877 / 33,482 / 14,711 / 46,373 for the paper, Panda, bench_6p7,
//! closed-loop and plant rows: the checks cost 30–200 instructions a step.)
//! The armature adds a branch per joint to CRBA, RNEA, ABA and the kinetic energy (zero
//! armature: the sums are untouched, bit for bit); the real-time step differences θ's
//! memory for a bad θ̇ and writes what it sends from the limiter, which always forms the
//! sent command now. All within the 3 % the bench headers hold.
//!
//! **Session of 2026-12-21 (issue 23: the projected null space, moving targets).** Same
//! commands, a release build of the final tree against the review's counts (953c45d's
//! reviewed tree); the new rows add suffixes to the estimator argument of
//! `examples/control_calls.rs`: `+nullspace:PROJECTION` (K_n = 2, D_n = 1…0.1 about a
//! posture 0.1 rad from θ), `+feedforward:velocity|acceleration` (a constant target rate
//! and acceleration), `+stream` (a target stream, a sample sent every tenth call inside the
//! measured call):
//!
//! | call | review | now |
//! |---|---:|---:|
//! | control step, paper model, N = 3 | 5,451 | 5,516 (+1.2 %) |
//! | control step, bench_1p3, N = 3 | 5,454 | 5,519 (+1.2 %) |
//! | control step, bench_6p7, pose task, N = 5 | 33,327 | 33,587 (+0.8 %) |
//! | control step, panda_6dof, pose task, N = 5 | 33,718 | 33,993 (+0.8 %) |
//! | control step, bench_6p7, Newton 2 steps | 30,498 | 30,727 (+0.8 %) |
//! | control step, paper model, Newton 2 steps | 6,197 | 6,258 (+1.0 %) |
//! | closed-loop step, paper simulation 1 | 14,271 | 14,509 (+1.7 %) |
//! | plant RK4 step, bench_6p7 | 46,225 | 46,317 (+0.2 %) |
//! | panda_6dof N = 5, unprojected null space (`+nullspace:unprojected`) | | 35,460 |
//! | panda_6dof N = 5, static projection (`+nullspace:static`) | | 38,922 |
//! | panda_6dof N = 5, dynamically consistent projection | | 66,776 |
//! | panda_6dof N = 5, dynamically consistent projection and acceleration feed-forward | | 67,448 |
//! | bench_6p7 N = 5, static / dynamically consistent projection | | 38,531 / 65,546 |
//! | panda_6dof N = 5, velocity feed-forward (`+feedforward:velocity`) | | 34,590 |
//! | panda_6dof N = 5, acceleration feed-forward (task inertia: CRBA, Cholesky) | | 64,576 |
//! | panda_6dof N = 5, following a target stream (`+stream`) | | 35,206 |
//! | paper N = 3, velocity / acceleration feed-forward | | 5,717 / 10,077 |
//! | paper N = 3, target stream / stream and acceleration feed-forward | | 6,101 / 10,730 |
//!
//! The plain steps pay for the new branches' checks (a feed-forward and a null-space
//! projection tested per step, two more output fields, the eighth power term in the closed
//! loop's record): all within the issue's 3 %. The first version of the static projection
//! ran a Jacobi eigen-decomposition every step (56,302 on the Panda); the certified
//! Cholesky shortcut took it to 39,371, the final tree measures 38,922 (the null-space and
//! feed-forward rows after the last look: one inertia factorised in place, one
//! `(J_mWJ_mᵀ)⁺` for both; the plain panda step then measured 33,957).
//!
//! **Review of 2026-12-17** (the estimate's purpose as a type, one Cholesky, one
//! symmetric-from-upper): same commands, a release build of 953c45d against the reviewed
//! tree on the same day: paper N = 3 5,444 → 5,451; bench_1p3 5,447 → 5,454; bench_6p7
//! N = 5 33,252 → 33,327; panda_6dof 33,665 → 33,718; bench_6p7 Newton 2 30,563 → 30,498;
//! paper Newton 2 6,189 → 6,197; closed loop 14,264 → 14,271; plant RK4 bench_6p7
//! 46,909 → 46,225 (all within ±0.3 % but the plant's −1.5 %, layout).
//!
//! **Session of 2026-12-16 (issue 13, the real-time API; issue 15, the audit and the
//! law's discontinuities).** The step now records the good cycle for the fault policy,
//! checks the fall-back's cross-fade and the gain blends by flags, and follows the planar
//! task's winding. Re-measured with the same commands against a build of the previous tree
//! (6f913b1) on the same day:
//!
//! | call | before | after |
//! |---|---:|---:|
//! | control step, paper model, N = 3 | 5,176 | 5,328 (+2.9 %) |
//! | control step, bench_1p3, N = 3 | 5,179 | 5,331 (+2.9 %) |
//! | control step, bench_6p7, pose task, N = 5 | 33,374 | 33,649 (+0.8 %) |
//! | control step, panda_6dof, pose task, N = 5 | 33,781 | 34,057 (+0.8 %) |
//! | closed-loop step, paper simulation 1 (`closed_loop`, no audit) | 14,046 | 14,150 (+0.7 %) |
//!
//! The table below is the previous session's. With the energy audit under sampled control
//! the law is now evaluated at every RK4 stage (so that the balance closes), which makes an
//! audited sampled run dearer than before; the benches run without the audit.
//!
//! Where the instructions went this session (closed-loop step 20,258 → 14,037, control
//! step on the paper model 10,078 → 5,167; same commands before and after):
//!
//! - **The controller in the plane** (`controller/planar.rs`): a planar model with a
//!   planar task whose axes span the model's plane (the paper's, bench_1p3) is evaluated
//!   on in-plane placements (each body's angle, 2-D joint origins and centres of mass,
//!   one `sin_cos` per joint; the planar ABA's placements): gravity torques from 2-D
//!   subtree moments, the task Jacobian columns as `σ J (p_t − p_c)` and `±σ`, the error
//!   with the same `atan2` and wrapping. The passes after the first take the rigid-arm
//!   shortcut in the plane (only the base joints placed; the carried task frame, moment,
//!   arm columns and gravity vectors turned by the base body's change of angle), and
//!   Newton's `H_0` is assembled in the plane too. Tested against the 3-D evaluation of the
//!   public functions to 1e-12 on the shipped planar models and random planar chains and
//!   trees (`tests/integration/planar.rs`). Control step 10,078 → 6,098; Newton 2 10,853 →
//!   5,930.
//! - **`finish` with the task dimension as a constant** (3 or 6): the r-sized loops of
//!   the damping, torques and the singularity proxy (`J_m J_mᵀ` on a stack array, its
//!   pivots square-root-free) unroll: paper 6,148 → 5,315, bench_6p7 N = 5 35,773 →
//!   33,318; with one base DoF the K_b solve is a product (paper 5,167).
//! - **The simulator's state in the plane** for a planar plant and task without audit or
//!   wrench (`aba_accelerations` there too, the recorded error from the in-plane
//!   placements, tested against the 3-D error at every row); `aba_accelerations` no
//!   longer lifts the 6-D body motions; θ, θ̇ copied only when the controller runs; the
//!   trace's columns by an iterator.
//!
//! Per closed-loop step now: the control step 5,167, the four plant dynamics evaluations
//! about 5,600, the trace row about 800 (the tool error at the true state, 34 column
//! pushes), signals, stage bookkeeping and RK4 updates the rest.
//!
//! Earlier sessions: the estimate's rigid-arm shortcut in 3-D (`MovedBase`, now `RigidArm`: paper N = 3
//! 13,426 → 10,078, bench_6p7 N = 5 49,663 → 35,596), the planar ABA (an ABA after
//! kinematics 2,680 → ~1,000 on the paper model), `aba_accelerations` for the RK4 stages,
//! a table-driven `atan2`. With the baseline x86-64 build (no AVX2) the 6-D plant steps
//! count 19,292 and 55,558 (before the planar path). With RNEA + CRBA + Cholesky the plant
//! steps were 25,179 and 101,325; before the light estimate passes, cached joint sin/cos
//! and the closed-form quaternion the control steps were 21,102 (1+3) and 122,229 (6+7).
//! Counts move by about ±1 % between builds with code layout alone.
//!
//! ## Estimators: error of x̄_b versus cost (issue 5)
//!
//! `cargo run --release -p flexbase --example estimator_table -- --callgrind` (after
//! building `control_calls`) prints every row; ‖x̄ − x*‖_K/‖x*‖_K against 300 plain
//! iterations of T, instructions per control step:
//!
//! | estimator | paper | instr. | bench_1p3 | instr. | bench_6p7 | instr. |
//! |---|---:|---:|---:|---:|---:|---:|
//! | fixed point N = 1 | 1.4e-1 | 3,745 | 4.8e-2 | 3,748 | 7.5e-3 | 15,638 |
//! | fixed point N = 2 | 1.9e-2 | 4,456 | 2.3e-3 | 4,459 | 2.3e-4 | 20,057 |
//! | fixed point N = 3 | 2.7e-3 | 5,167 | 1.1e-4 | 5,170 | 8.7e-6 | 24,480 |
//! | fixed point N = 4 | 3.8e-4 | 5,878 | 5.2e-6 | 5,881 | 3.4e-7 | 28,907 |
//! | fixed point N = 5 | 5.3e-5 | 6,589 | 2.5e-7 | 6,592 | 1.3e-8 | 33,330 |
//! | fixed point N = 6 | 7.4e-6 | 7,300 | 1.2e-8 | 7,303 | 5.1e-10 | 37,749 |
//! | fixed point N = 7 | 1.0e-6 | 8,011 | 5.7e-10 | 8,010 | 2.0e-11 | 42,168 |
//! | fixed point N = 8 | 1.4e-7 | 8,722 | 2.7e-11 | 8,717 | 7.7e-13 | 46,577 |
//! | Newton, 1 step | 2.8e-7 | 4,686 | 8.2e-5 | 4,689 | 1.5e-5 | 21,753 |
//! | Newton, 2 steps | 1.6e-15 | 5,930 | 5.7e-13 | 5,933 | 1.4e-14 | 30,699 |
//! | Newton, 3 steps | 7.4e-16 | 7,174 | 2.7e-16 | 7,177 | 5.1e-16 | 39,601 |
//!
//! A fixed-point iteration after the first costs ~710 (paper, in the plane) and ~4,420
//! (bench_6p7) instructions and a Newton step ~1,240 and ~8,900 (the Hessian assembly and
//! factor on top), so two Newton steps cost more than the paper's N = 3 (+15 % on the
//! paper model, +25 % on bench_6p7, less than the fixed point's N = 5 there), for 10¹²
//! (paper) and 10⁸ (bench_6p7) times less error.
//!
//! ## Criterion (2026-12-14, three runs 04:50–04:57 UTC on the final tree, the other core idle)
//!
//! `cargo bench -p flexbase --bench control -- "paper_closed_loop|control_step|plant_rk4"`
//!
//! This shared VM's speed drifts by up to 1.8× within an hour (the unchanged
//! `plant_rk4_step bench_1p3` bench measured between 1.05 and 1.86 µs this session), so
//! the ranges below are over the three runs; the instruction counts above are the numbers
//! that compare across sessions.
//!
//! | bench | estimate |
//! |---|---:|
//! | control_step paper N=3 | 0.95–0.97 µs |
//! | control_step bench_1p3 N=3 | 0.83–1.04 µs |
//! | control_step bench_6p7 N=5 | 5.18–5.85 µs |
//! | control_step panda_6dof N=5 | 5.29–5.95 µs (target ≤ 10 µs) |
//! | control_step bench_6p7 N=3 / newton 1 / newton 2 | 4.30–4.45 / 3.61–5.32 / 5.47–6.37 µs |
//! | control_step paper newton 2 | 1.00–1.12 µs |
//! | plant_rk4_step bench_1p3 | 1.51–1.67 µs (MuJoCo: about 7 µs) |
//! | plant_rk4_step bench_6p7 | 8.4–12.4 µs (MuJoCo: about 12 µs) |
//! | paper_closed_loop_1s, sampled 1 kHz (trace every step) | **2.88–3.30 ms (303–348× real time; target ≥ 300×)** |
//! | paper_closed_loop_1s, sampled 1 kHz, no trace | 2.77–3.34 ms (300–361×) |
//! | paper_closed_loop_1s, sampled 1 kHz, audit | 6.77–8.19 ms (122–148×) |
//!
//! Before the last two commits (14,185 instructions a step) seven runs over the preceding
//! half hour gave 3.19–3.31 ms three times and 3.64–4.68 ms four times, the slow ones in
//! stretches where the VM itself was slow (the plant bench at 1.66–1.86 µs, and samples
//! spreading by ±10 % within one run): on this machine the 300× holds in its normal state
//! and can be lost in its slow one. Two sessions ago the closed loop was 173×; at the start
//! of this one 212–245×.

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
    // The trace every step (the default), with the audit, and with a trace row only at
    // the start and the end (the plant and controller alone).
    for (name, audit, record_every) in [
        ("sampled 1 kHz", false, 1),
        ("sampled 1 kHz, audit", true, 1),
        ("sampled 1 kHz, no trace", false, 1000),
    ] {
        let mut spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
        spec.simulation.duration = Some(1.0);
        spec.simulation.control = Some("sampled".into());
        spec.simulation.energy_audit = Some(audit);
        spec.simulation.record_every = Some(record_every);
        let scenario = spec.build(flexbase::builtin::paper_model()).unwrap();
        group.bench_function(name, |b| {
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
