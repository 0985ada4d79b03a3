//! Step latency of the controller through the Rust API (`Controller::step_into`), the baseline of the C ABI's
//! (examples/cpp/bench_step.cpp): the same two controllers, the same 1000 cycling samples
//! θ_k = θ0 + 0.01 sin(0.001 k (i + 1)), θ̇_k = 0.1 cos(0.001 k (i + 1)), the same
//! zero-error target at θ0, 10⁴ warm-up calls, then 10⁶ calls each timed with
//! `Instant::now()` (clock_gettime(CLOCK_MONOTONIC), as the C++ side).
//!
//! `cargo bench -p flexbase-ffi --bench step_latency [-- --calls N]`
//!
//! Measured (2026-12-16, three alternating runs with the C++ side on this shared 2-core
//! VM; docs/realtime.md, "Step latency", has the whole table), median / p99 ns:
//!
//! | system | Rust API | C ABI |
//! |---|---|---|
//! | bench_6p7 | 3,667–3,818 / 4,689–4,859 | 3,687–3,807 / 4,598–4,839 |
//! | panda_6dof | 3,696–3,877 / 4,689–4,989 | 3,767–3,827 / 4,809–4,979 |
//!
//! The C ABI's overhead on the median: −2.8 % to +3.5 % run by run (goal ≤ 5 %); p99.9
//! and max (15 µs–0.7 ms, 9–56 ms on both sides) are this non-RT VM's preemptions.

use std::time::Instant;

use flexbase::controller::Controller;
use flexbase::scenario::ScenarioSpec;
use nalgebra::DVector;

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn bench(name: &str, controller: &mut Controller, theta0: &[f64], calls: usize) {
    let n = theta0.len();
    let samples: Vec<(Vec<f64>, Vec<f64>)> = (0..1000)
        .map(|k| {
            let phase = |i: usize| 0.001 * k as f64 * (i + 1) as f64;
            (
                (0..n).map(|i| theta0[i] + 0.01 * phase(i).sin()).collect(),
                (0..n).map(|i| 0.1 * phase(i).cos()).collect(),
            )
        })
        .collect();
    let target = controller.target_at(&DVector::from_column_slice(theta0));
    controller.set_target(&target, 0.0).expect("the target");
    let mut tau = vec![0.0; n];
    for k in 0..10_000 {
        let (theta, theta_dot) = &samples[k % 1000];
        controller.step_into(1e-3, theta, theta_dot, None, None, &mut tau).expect("a warm-up step");
    }
    let mut ns = vec![0u64; calls];
    for (k, slot) in ns.iter_mut().enumerate() {
        let (theta, theta_dot) = &samples[k % 1000];
        let t0 = Instant::now();
        let ok = controller.step_into(1e-3, theta, theta_dot, None, None, &mut tau).is_ok();
        *slot = t0.elapsed().as_nanos() as u64;
        assert!(ok, "{name}: a step failed");
    }
    ns.sort_unstable();
    let at = |p: f64| ns[((p * calls as f64) as usize).min(calls - 1)];
    println!(
        "{name}: median {} p99 {} p99.9 {} max {} ns ({calls} calls, Rust API)",
        at(0.5),
        at(0.99),
        at(0.999),
        ns[calls - 1]
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let calls = args
        .iter()
        .position(|a| a == "--calls")
        .and_then(|i| args.get(i + 1))
        .map(|v| v.parse().expect("--calls N"))
        .unwrap_or(1_000_000);
    let read = |p: &str| std::fs::read_to_string(format!("{REPO}/{p}")).expect(p);
    let mut bench_6p7 = flexbase_ffi::controller_from_urdf(
        &read("models/bench_6p7.urdf"),
        Some(&read("models/bench_6p7.overlay.toml")),
        "task = \"pose\"\nstiffness = [1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0]\n\
         damping = [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]\niterations = 5\n",
    )
    .expect("bench_6p7 controller");
    let spec = ScenarioSpec::from_toml_str(&read("scenarios/panda6_reach_proposed.toml"))
        .expect("panda scenario");
    let mut panda = flexbase_ffi::build_scenario(&spec, Some(&format!("{REPO}/scenarios")))
        .expect("panda scenario")
        .controller;
    bench("bench_6p7", &mut bench_6p7, &[0.3, 0.7, 0.1, -1.1, -0.2, 0.8, 0.4], calls);
    let pi = std::f64::consts::PI;
    bench(
        "panda_6dof",
        &mut panda,
        &[0.0, -pi / 4.0, 0.0, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0],
        calls,
    );
}
