//! Benchmarks of the rigid-body kernels on the two benchmark chains of `models/`.
//!
//! RESULTS — filled in below by hand; see the table after the commands.

// `criterion_group!` generates an undocumented `pub fn`.
#![allow(missing_docs)]

#[path = "support/bench_models.rs"]
mod bench_models;

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use flexbase::{
    forward_dynamics, forward_kinematics, frame_jacobian, gravity_torques, mass_matrix, rnea, Data,
    Model,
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
    let (q, v, a, tau) = (seeded(n, 1), seeded(n, 2), seeded(n, 3), seeded(n, 4) * 10.0);
    let tool = model.tool_frame().expect("the bench models have a tool frame");
    let mut data = Data::new(model);
    let mut group = c.benchmark_group(model.name());
    group.bench_function("forward_kinematics", |b| {
        b.iter(|| forward_kinematics(model, &mut data, black_box(&q)))
    });
    forward_kinematics(model, &mut data, &q);
    group.bench_function("frame_jacobian (after FK)", |b| {
        b.iter(|| {
            frame_jacobian(model, &mut data, black_box(tool));
        })
    });
    group.bench_function("gravity_torques (FK + gravity)", |b| {
        b.iter(|| {
            forward_kinematics(model, &mut data, black_box(&q));
            gravity_torques(model, &mut data);
        })
    });
    group.bench_function("rnea", |b| {
        b.iter(|| {
            rnea(model, &mut data, black_box(&q), black_box(&v), black_box(&a));
        })
    });
    group.bench_function("mass_matrix (CRBA incl. FK)", |b| {
        b.iter(|| {
            mass_matrix(model, &mut data, black_box(&q));
        })
    });
    group.bench_function("forward_dynamics", |b| {
        b.iter(|| {
            forward_dynamics(model, &mut data, black_box(&q), black_box(&v), black_box(&tau))
                .unwrap();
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
