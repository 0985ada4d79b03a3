//! The base estimators compared: the error of x̄_b against the converged estimate, per
//! control step, for the paper's fixed point at N = 1…8 and Newton at 1…3 steps, on the
//! set-ups of `benches/control.rs` (the paper model, `bench_1p3`, `bench_6p7` with the pose
//! task; the state and target of `benches/support/control_setups.rs`).
//!
//! ```sh
//! cargo run --release -p flexbase --example estimator_table
//! # with the instructions per control step (callgrind, as examples/control_calls.rs):
//! cargo build --release -p flexbase --example control_calls
//! cargo run --release -p flexbase --example estimator_table -- --callgrind
//! ```
//!
//! The error column is deterministic: `‖x̄ − x*‖_K / ‖x*‖_K` (K_b metric) and the largest
//! `|x̄ − x*|` (m, rad), with x* from 300 plain iterations of the paper's map T (no stopping
//! rule: the fixed point to machine precision). `--callgrind` runs
//! `valgrind --tool=callgrind --toggle-collect='control_calls::call_*'` on
//! `control_calls MODEL control 1000 ESTIMATOR` for every row (about a minute) and
//! divides the collected instructions by 1000.

#[path = "../benches/support/bench_models.rs"]
mod bench_models;
#[path = "../benches/support/control_setups.rs"]
mod control_setups;

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use control_setups::control_setup_with;
use flexbase::controller::{Controller, Estimator};
use flexbase::Model;
use nalgebra::DVector;

const CALLS: usize = 1000;

fn model(name: &str) -> Model {
    match name {
        "paper" => flexbase::builtin::paper_model(),
        other => bench_models::bench_model(other).expect("a bench model"),
    }
}

fn k_norm(c: &Controller, v: &DVector<f64>) -> f64 {
    (v.transpose() * c.model().base_stiffness() * v)[(0, 0)].max(0.0).sqrt()
}

/// Instructions per control step of `control_calls MODEL control CALLS SPEC` under
/// callgrind, or an error message.
fn instructions(control_calls: &Path, model: &str, spec: &str) -> Result<f64, String> {
    let out_file = std::env::temp_dir().join(format!(
        "estimator_table.{model}.{}.{}.cg",
        spec.replace(':', "_"),
        std::process::id()
    ));
    let status = Command::new("valgrind")
        .arg("--tool=callgrind")
        .arg(format!("--callgrind-out-file={}", out_file.display()))
        .arg("--toggle-collect=control_calls::call_*")
        .arg(control_calls)
        .args([model, "control", &CALLS.to_string(), spec])
        .stderr(std::process::Stdio::null())
        .status()
        .map_err(|e| format!("cannot run valgrind: {e}"))?;
    if !status.success() {
        return Err(format!("valgrind on {model} {spec} failed: {status}"));
    }
    let text = std::fs::read_to_string(&out_file).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(&out_file);
    let total = text
        .lines()
        .find_map(|l| l.strip_prefix("totals:").or_else(|| l.strip_prefix("summary:")))
        .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        .ok_or("no totals in the callgrind output")?;
    Ok(total / CALLS as f64)
}

fn main() -> ExitCode {
    let callgrind = std::env::args().any(|a| a == "--callgrind");
    let control_calls: Option<PathBuf> = if callgrind {
        let exe = std::env::current_exe().expect("own path");
        let path = exe.with_file_name("control_calls");
        if !path.exists() {
            eprintln!(
                "{} is missing: cargo build --release -p flexbase --example control_calls",
                path.display()
            );
            return ExitCode::from(2);
        }
        Some(path)
    } else {
        None
    };
    println!("| model | estimator | ‖x̄ − x*‖_K / ‖x*‖_K | max abs error (m, rad) | status | instructions / step |");
    println!("|---|---|---:|---:|---|---:|");
    for name in ["paper", "bench_1p3", "bench_6p7"] {
        let mut exact_setup = control_setup_with(name, model(name), 0, Estimator::FixedPoint);
        let m = exact_setup.controller.model().base_dof();
        let (mut exact, mut next) = (DVector::zeros(m), DVector::zeros(m));
        for _ in 0..300 {
            let s = &mut exact_setup;
            s.controller.fixed_point_map(&exact, &s.theta, &s.target, &mut next);
            exact.copy_from(&next);
        }
        let scale = k_norm(&exact_setup.controller, &exact);
        let rows = (1..=8)
            .map(|n| (n, Estimator::FixedPoint, format!("fixed:{n}")))
            .chain((1..=3).map(|s| (3, Estimator::Newton { steps: s }, format!("newton:{s}"))));
        for (n, estimator, spec) in rows {
            let mut s = control_setup_with(name, model(name), n, estimator);
            let out = match s.controller.step(&s.theta, &s.theta_dot, &s.target, None) {
                Ok(out) => out.clone(),
                Err(e) => {
                    eprintln!("{name} {spec}: {e}");
                    return ExitCode::FAILURE;
                }
            };
            let error = &out.base_estimate - &exact;
            let relative = k_norm(&s.controller, &error) / scale;
            let status = out.diagnostics.status.name();
            let label = match estimator {
                Estimator::FixedPoint => format!("fixed point N = {n}"),
                Estimator::Newton { steps } => {
                    format!("Newton, {steps} step{}", if steps == 1 { "" } else { "s" })
                }
                other => other.name().to_string(),
            };
            let cost = match &control_calls {
                None => "—".to_string(),
                Some(path) => match instructions(path, name, &spec) {
                    Ok(ir) => format!("{ir:.0}"),
                    Err(e) => {
                        eprintln!("{e}");
                        return ExitCode::FAILURE;
                    }
                },
            };
            println!(
                "| {name} | {label} | {relative:.1e} | {:.1e} | {status} | {cost} |",
                error.amax()
            );
        }
    }
    ExitCode::SUCCESS
}
