//! The `flexbase` command as a library: the subcommands, each in its own file, and
//! [`run`], which the binary (`src/main.rs`) calls with the parsed command line.
//!
//! The sweep is public for the Python bindings (`crates/flexbase-py`): [`sweep::run`]
//! takes a [`sweep::SweepArgs`] built field by field and writes exactly what
//! `flexbase sweep` writes, [`study::merge`] what `flexbase sweep merge` writes. Every
//! subcommand returns a [`Failure`] that says whether the input was bad (exit code 2) or
//! the run failed (exit code 1); [`text::sanitize_error`] formats its message as the
//! command prints it. Output lines go through [`text::print_line`], which
//! [`text::set_quiet`] turns off for library callers.

/// `println!` for this crate: every line through [`text::print_line`] (escaped control
/// characters, no panic on a closed pipe). Declared before the modules, so it shadows the
/// standard macro in all of them.
macro_rules! println {
    ($($arg:tt)*) => {
        $crate::text::print_line(&format!($($arg)*))
    };
}

/// `print!` likewise (the text is printed as whole lines: a final line feed is added
/// when missing).
macro_rules! print {
    ($($arg:tt)*) => {
        {
            let text = format!($($arg)*);
            $crate::text::print_line(text.strip_suffix('\n').unwrap_or(&text))
        }
    };
}

mod check;
pub mod failure;
mod figures;
mod identify;
mod inspect;
mod model_arg;
mod output;
mod paper;
mod run_report;
mod scenario_arg;
mod simulate;
pub mod study;
pub mod sweep;
pub mod text;
mod torque;
mod tracking;

use clap::{Parser, Subcommand};

pub use failure::Failure;

/// Cartesian compliance control of a manipulator on a flexible base (Ott et al. 2006).
///
/// Units are SI (m, kg, s, rad, N, N·m); spatial quantities are in world axes.
#[derive(Parser, Debug)]
#[command(name = "flexbase", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands; each has its own file and its own `Args` struct.
#[derive(Subcommand, Debug)]
enum Command {
    /// Evaluate kinematics and dynamics of a model at one configuration.
    Inspect(inspect::InspectArgs),
    /// One control step of a scenario's controller: torques, base estimate, diagnostics.
    Torque(torque::TorqueArgs),
    /// Check the paper's Assumptions 1 and 2 and the stability condition for a scenario.
    Check(check::CheckArgs),
    /// Simulate one scenario; write trace.csv, summary.json and figures.
    Simulate(simulate::SimulateArgs),
    /// Reproduce the paper's Section IV: simulations 1 and 2, figures, claims.
    Paper(paper::PaperArgs),
    /// Run a scenario over a grid of parameter values and/or sampled platforms in
    /// parallel (sharded for a batch engine, `sweep merge DIR…` joins shards); write
    /// sweep.csv, sweep.json, a figure of the steady-state error and a study summary.
    Sweep(sweep::SweepArgs),
    /// Identify the base's K_b from measurements (or make synthetic ones): fit, synth.
    Identify(identify::IdentifyArgs),
    /// Tracking study: a scenario's sinusoid target at several frequencies, the three
    /// controllers with and without feed-forward; tracking.csv, summary, figures.
    Tracking(tracking::TrackingArgs),
}

/// `FLEXBASE_SHADOW_CHECK=1` asks every controller to repeat its fast evaluation passes by
/// the direct one (`Controller::enable_shadow_check`), which only a debug build compiles:
/// a release build refuses the variable rather than run unchecked.
fn shadow_check_available() -> Result<(), Failure> {
    // The library's own build decides (a per-package profile may differ from this crate's).
    use flexbase::controller::{shadow_check_requested, SHADOW_CHECK_COMPILED};
    if shadow_check_requested() && !SHADOW_CHECK_COMPILED {
        return Err(Failure::input(
            "FLEXBASE_SHADOW_CHECK=1: the shadow check is compiled only into debug builds \
             (`cargo run` without `--release`); unset it to run this release build",
        ));
    }
    Ok(())
}

/// Runs one parsed command line.
pub fn run(cli: Cli) -> Result<(), Failure> {
    shadow_check_available()?;
    match cli.command {
        Command::Inspect(args) => inspect::run(&args),
        Command::Torque(args) => torque::run(&args),
        Command::Check(args) => check::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Paper(args) => paper::run(&args),
        Command::Sweep(args) => sweep::run(&args).map(drop),
        Command::Identify(args) => identify::run(&args),
        Command::Tracking(args) => tracking::run(&args),
    }
}
