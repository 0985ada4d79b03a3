//! Calls one rigid-body kernel in a loop, for instruction counting with callgrind.
//!
//! ```sh
//! cargo build --release --example kernel_calls
//! valgrind --tool=callgrind --callgrind-out-file=/tmp/cg.out \
//!     --toggle-collect='kernel_calls::call_*' \
//!     target/release/examples/kernel_calls bench_6p7 rnea 1000
//! # instructions per call = the "summary"/"totals" Ir of /tmp/cg.out divided by 1000
//! ```
//!
//! Usage: `kernel_calls <model> <kernel> <iterations>` with model `paper`, `bench_1p3` or
//! `bench_6p7` and kernel one of [`KERNELS`]. Each call goes through its own
//! `#[inline(never)]` function `call_<kernel>`, which includes the same work as the
//! Pinocchio function it is compared with (e.g. `call_gravity` runs forward kinematics and
//! then the gravity torques, like `computeGeneralizedGravity`).

#[path = "../benches/support/bench_models.rs"]
mod bench_models;

use std::hint::black_box;
use std::process::ExitCode;

use flexbase::{
    aba, forward_dynamics, forward_kinematics, frame_jacobian, gravity_torques, mass_matrix, rnea,
    Data, Model,
};
use nalgebra::DVector;

/// The kernels this harness can call, by command-line name.
const KERNELS: &[&str] = &[
    "forward_kinematics",
    "frame_jacobian",
    "gravity",
    "rnea",
    "crba",
    "aba",
    "crba_fd",
    "estimate",
];

/// A fixed state (deterministic, no zeros, no special angles); `phase` tells two apart.
struct State {
    q: DVector<f64>,
    v: DVector<f64>,
    a: DVector<f64>,
    tau: DVector<f64>,
    frame: usize,
}

impl State {
    fn new(model: &Model, phase: f64) -> Self {
        let n = model.dof();
        let wave =
            |phase: f64, amp: f64| DVector::from_fn(n, |i, _| amp * (1.3 * i as f64 + phase).sin());
        State {
            q: wave(0.4 + phase, 0.8),
            v: wave(1.1, 0.5),
            a: wave(2.3, 0.7),
            tau: wave(0.7, 5.0),
            frame: model.tool_frame().unwrap_or(model.frames().len() - 1),
        }
    }
}

/// Forward kinematics (Pinocchio `forwardKinematics` + `updateFramePlacements`).
#[inline(never)]
fn call_forward_kinematics(model: &Model, data: &mut Data, s: &State) {
    forward_kinematics(model, data, &s.q);
}

/// Kinematics and the tool Jacobian (Pinocchio `computeFrameJacobian`).
#[inline(never)]
fn call_frame_jacobian(model: &Model, data: &mut Data, s: &State) {
    forward_kinematics(model, data, &s.q);
    frame_jacobian(model, data, s.frame);
}

/// Kinematics and gravity torques (Pinocchio `computeGeneralizedGravity`).
#[inline(never)]
fn call_gravity(model: &Model, data: &mut Data, s: &State) {
    forward_kinematics(model, data, &s.q);
    gravity_torques(model, data);
}

/// Inverse dynamics, kinematics included (Pinocchio `rnea`).
#[inline(never)]
fn call_rnea(model: &Model, data: &mut Data, s: &State) {
    rnea(model, data, &s.q, &s.v, &s.a);
}

/// Mass matrix, kinematics included (Pinocchio `crba`).
#[inline(never)]
fn call_crba(model: &Model, data: &mut Data, s: &State) {
    mass_matrix(model, data, &s.q);
}

/// Forward dynamics by the articulated-body algorithm (Pinocchio `aba`).
#[inline(never)]
fn call_aba(model: &Model, data: &mut Data, s: &State) {
    let _ = aba(model, data, &s.q, &s.v, &s.tau);
}

/// Forward dynamics by RNEA + CRBA + Cholesky (no Pinocchio counterpart in the table).
#[inline(never)]
fn call_crba_fd(model: &Model, data: &mut Data, s: &State) {
    let _ = forward_dynamics(model, data, &s.q, &s.v, &s.tau);
}

/// One base-estimate iteration: kinematics, tool Jacobian, gravity torques.
#[inline(never)]
fn call_estimate(model: &Model, data: &mut Data, s: &State) {
    forward_kinematics(model, data, &s.q);
    frame_jacobian(model, data, s.frame);
    gravity_torques(model, data);
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let usage = || {
        eprintln!(
            "usage: kernel_calls <paper|bench_1p3|bench_6p7> <{}> <iterations>",
            KERNELS.join("|")
        );
        ExitCode::from(2)
    };
    let [_, model_name, kernel, iterations] = args.as_slice() else { return usage() };
    let model = match model_name.as_str() {
        "paper" => flexbase::builtin::paper_model(),
        name => match bench_models::bench_model(name) {
            Some(m) => m,
            None => return usage(),
        },
    };
    let Ok(iterations) = iterations.parse::<u64>() else { return usage() };
    let call: fn(&Model, &mut Data, &State) = match kernel.as_str() {
        "forward_kinematics" => call_forward_kinematics,
        "frame_jacobian" => call_frame_jacobian,
        "gravity" => call_gravity,
        "rnea" => call_rnea,
        "crba" => call_crba,
        "aba" => call_aba,
        "crba_fd" => call_crba_fd,
        "estimate" => call_estimate,
        _ => return usage(),
    };
    // Two states in turn: forward kinematics caches each joint's sin/cos for an unchanged
    // angle, and a real step never sees the same q twice.
    let states = [State::new(&model, 0.0), State::new(&model, 0.5)];
    let mut data = Data::new(&model);
    for k in 0..iterations {
        call(black_box(&model), black_box(&mut data), black_box(&states[(k % 2) as usize]));
    }
    // Keep the results observable so nothing is optimised away.
    black_box(&data);
    println!("{model_name} {kernel}: {iterations} calls");
    ExitCode::SUCCESS
}
