//! The `flexbase` command: inspect models, compute controller torques, check, simulate,
//! reproduce the paper, sweep, identify.
//!
//! The binary is glue, as in ripgrep: [`main`] parses the arguments, calls
//! [`flexbase_cli::run`], and maps the outcome to an exit code — 0 success, 2 bad input
//! (arguments, files, models), 1 a run that failed. Each subcommand lives in its own file
//! of the library target (`src/lib.rs`) and returns a [`flexbase_cli::Failure`] that says
//! which of the two it was.

use std::process::ExitCode;

use clap::Parser;

use flexbase_cli::{text, Cli};

fn main() -> ExitCode {
    // Usage errors exit with 2 from clap itself; `--help` and `--version` with 0.
    let cli = Cli::parse();
    match flexbase_cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            let message = text::sanitize_error(&format!("{:#}", failure.error()));
            eprintln!("flexbase: error: {message}");
            ExitCode::from(failure.exit_code())
        }
    }
}
