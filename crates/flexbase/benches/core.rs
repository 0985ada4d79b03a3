//! Benchmarks of the rigid-body kernels on the two benchmark chains, loaded from
//! `models/bench_*.urdf` with their overlays; seeded inputs, two configurations in turn.
//!
//! ```sh
//! cargo bench -p flexbase --bench core            # criterion wall-clock times
//! cargo build --release --example kernel_calls    # instructions per call, as below:
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out \
//!     --toggle-collect='kernel_calls::call_*' \
//!     target/release/examples/kernel_calls bench_6p7 rnea 1000
//! grep -E '^(summary|totals):' /tmp/cg.out        # Ir of 1000 calls; divide by 1000
//! ```
//!
//! Kernels: `forward_kinematics`, `frame_jacobian`, `gravity`, `rnea`, `crba`, `aba`,
//! `estimate` on `bench_1p3` and `bench_6p7`. Each call is one `#[inline(never)]` function
//! doing what the Pinocchio function beside it does (its own kinematics pass included).
//!
//! ## Instructions per call (valgrind 3.19 callgrind, release profile, x86-64 baseline)
//!
//! | kernel (flexbase work per call)              | ours 1+3 | Pin. 1+3 | ours 6+7 | Pin. 6+7 |
//! |----------------------------------------------|---------:|---------:|---------:|---------:|
//! | forward kinematics (joints + every frame)    |    1,112 |    1,617 |    2,892 |    4,893 |
//! | FK + frame Jacobian                          |    1,415 |    2,326 |    3,588 |    6,729 |
//! | FK + gravity torques                         |    1,757 |    2,631 |    4,610 |    7,995 |
//! | RNEA (incl. joint kinematics)                |    3,392 |    3,927 |    9,668 |   12,290 |
//! | CRBA (incl. joint kinematics)                |    2,621 |    3,284 |    9,174 |   15,861 |
//! | forward dynamics by ABA (`aba`) vs ABA       |  1,986 ᵖ |    8,841 |   10,155 |   30,578 |
//! | forward dynamics by RNEA+CRBA+LLᵀ            |    5,531 |          |   22,557 |          |
//! | estimate iteration (FK + Jacobian + gravity) |    2,052 |    6,725 |    5,298 |   19,768 |
//!
//! Measured 2026-12-13 (second session) on the commit "ABA: runtime-dispatched AVX2 build
//! of the recursion"; every kernel is at or below Pinocchio 4.1.0's count
//! (`shared/models/README.md`, generic x86-64 wheel, same machine). `aba` runs its three
//! passes in an AVX2 build when the CPU has it (bit-identical results, tested); the
//! baseline x86-64 build counts 4,466 and 12,353. ᵖ bench_1p3 is planar, so `aba` runs the
//! planar recursion (`dynamics/planar_aba.rs`, 3-D planar vectors, AVX2-built likewise):
//! 1,955 against 3,769 for the 6-D path on the same tree (paper model: 1,976 against
//! 3,623); bench_6p7 is not planar (10,278, was 10,160: code layout). Re-measured on
//! 2026-12-14 at the end of the third session: 1,986 (bench_1p3), 1,926 (paper), 10,155
//! (bench_6p7). Forward kinematics
//! places joints and frames only; the bodies' world inertias and motion subspaces are
//! derived on demand by the kernels that need them (gravity: first moments; RNEA, CRBA,
//! kinetic energy: everything), and RNEA/CRBA skip the named frames, as Pinocchio's do.
//! The joint sines and cosines come from a short Cody–Waite + Taylor `sin_cos` (within
//! 1 ulp of libm's, tested), which took FK from 1,370 / 3,551.
//! History: before any tuning FK 3,717 / 10,138, RNEA 5,455 / 15,593, CRBA 4,840 /
//! 16,986, forward dynamics 7,857 / 31,002; after the first tuning (model hints, raw-slice
//! fills) FK 2,504 / 6,393, RNEA 4,239 / 11,863, CRBA 3,414 / 11,207; first session's end
//! FK 1,370 / 3,551, CRBA + LLᵀ forward dynamics 5,837 / 23,273.
//!
//! ## Criterion medians (2-core machine shared with parallel builds: ±20 %)
//!
//! | kernel                          | bench_1p3 | bench_6p7 |
//! |---------------------------------|----------:|----------:|
//! | forward_kinematics              |    309 ns |    799 ns |
//! | frame_jacobian (after FK)       |     33 ns |     81 ns |
//! | gravity_torques (FK + gravity)  |    358 ns |  1,292 ns |
//! | rnea                            |    522 ns |  2,636 ns |
//! | mass_matrix (CRBA incl. FK)     |    633 ns |  3,706 ns |
//! | forward_dynamics                |    888 ns |  6,485 ns |

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs)]

#[path = "support/bench_models.rs"]
mod bench_models;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use flexbase::{
    aba, forward_dynamics, forward_kinematics, frame_jacobian, gravity_torques, mass_matrix, rnea,
    Data, Model,
};
use nalgebra::DVector;

/// Seeded inputs: SplitMix64, uniform in [-1, 1).
fn seeded(n: usize, seed: u64) -> DVector<f64> {
    let mut s = seed;
    DVector::from_fn(n, |_, _| {
        s = s.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^= z >> 31;
        2.0 * ((z >> 11) as f64 / (1u64 << 53) as f64) - 1.0
    })
}

fn bench_model(c: &mut Criterion, model: &Model) {
    let n = model.dof();
    // Two configurations in turn: forward kinematics reuses a joint's sin/cos when its
    // angle is unchanged, and a real step never sees the same q twice.
    let qs = [seeded(n, 1), seeded(n, 5)];
    let (v, a, tau) = (seeded(n, 2), seeded(n, 3), seeded(n, 4) * 10.0);
    let tool = model.tool_frame().expect("the bench models have a tool frame");
    let mut data = Data::new(model);
    let mut k = 0;
    let mut next = || {
        k ^= 1;
        black_box(&qs[k])
    };
    let mut group = c.benchmark_group(model.name());
    group.bench_function("forward_kinematics", |b| {
        b.iter(|| forward_kinematics(model, &mut data, next()))
    });
    forward_kinematics(model, &mut data, &qs[0]);
    group.bench_function("frame_jacobian (after FK)", |b| {
        b.iter(|| {
            frame_jacobian(model, &mut data, black_box(tool));
        })
    });
    group.bench_function("gravity_torques (FK + gravity)", |b| {
        b.iter(|| {
            forward_kinematics(model, &mut data, next());
            gravity_torques(model, &mut data);
        })
    });
    group.bench_function("rnea", |b| {
        b.iter(|| {
            rnea(model, &mut data, next(), black_box(&v), black_box(&a));
        })
    });
    group.bench_function("mass_matrix (CRBA incl. FK)", |b| {
        b.iter(|| {
            mass_matrix(model, &mut data, next());
        })
    });
    group.bench_function("forward_dynamics", |b| {
        b.iter(|| {
            forward_dynamics(model, &mut data, next(), black_box(&v), black_box(&tau)).unwrap();
        })
    });
    group.bench_function("aba", |b| {
        b.iter(|| {
            aba(model, &mut data, next(), black_box(&v), black_box(&tau)).unwrap();
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_model(c, &bench_models::bench_1p3());
    bench_model(c, &bench_models::bench_6p7());
}

criterion_group! {
    name = core;
    // Short runs: each kernel is sub-microsecond, so 3 s gives millions of samples.
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = benches
}
criterion_main!(core);
