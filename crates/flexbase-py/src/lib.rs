//! Python bindings of flexbase: the module `flexbase` (built by maturin, see pyproject.toml).
//!
//! The bindings are glue, as the CLI is: Python values are validated into the library's
//! types, the library computes, and its errors become Python exceptions that carry its
//! messages (`ValueError` for bad input, [`RunError`] for a failed run, `OSError` for files).
//! Vectors cross the boundary as 1-D `float64` numpy arrays, matrices as 2-D ones; units are
//! SI (m, kg, s, rad, N, N·m) as in the library.
//!
//! One concept per file: [`model`] (`Model`), [`scenario`] (`Scenario`, loading and
//! `from_scenario`), [`controller`] (`Controller`, `StepResult`, `Diagnostics`),
//! [`realtime`] (`RealtimeStep`, the real-time step's result), [`simulate`] (`simulate`, the run summary), [`check`] (the assumption check),
//! [`identify`] (`identify_base`, K_b from a static log; `identify_decay`, D_b from a
//! ring-down), [`sweep`] (`sweep` and `sweep_merge`: `flexbase sweep` and its merge,
//! through the CLI's library target),
//! [`convert`] (numpy conversions) and [`errors`].

pub mod check;
pub mod controller;
pub mod convert;
pub mod errors;
pub mod identify;
pub mod model;
pub mod realtime;
pub mod scenario;
pub mod simulate;
pub mod sweep;

use pyo3::prelude::*;

pub use errors::RunError;

/// Cartesian compliance control of a robot arm on an elastic base (Ott, Albu-Schäffer,
/// Hirzinger, IROS 2006): models, scenarios, the controller and the closed-loop simulator.
///
/// Units are SI throughout (m, kg, s, rad, N, N·m). The first `base_dof` DoF of a model
/// are the unmeasured elastic base deflection x_b, the rest the arm angles θ.
#[pymodule]
#[pyo3(name = "flexbase")]
fn flexbase_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    // `sweep` writes files and returns their contents; the command's stdout lines are off.
    flexbase_cli::text::set_quiet(true);
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("RunError", py.get_type::<RunError>())?;
    m.add("PAPER_INITIAL_POSTURE", flexbase::builtin::PAPER_INITIAL_POSTURE.to_vec())?;
    m.add("BUILTIN_MODELS", flexbase::builtin::BUILTIN_MODELS.to_vec())?;
    m.add("BUILTIN_SCENARIOS", scenario::BUILTIN_SCENARIOS.to_vec())?;
    m.add_class::<model::PyModel>()?;
    m.add_class::<scenario::PyScenario>()?;
    m.add_class::<controller::PyController>()?;
    m.add_class::<controller::PyStepResult>()?;
    m.add_class::<controller::PyDiagnostics>()?;
    m.add_class::<realtime::PyRealtimeStep>()?;
    m.add_function(wrap_pyfunction!(model::load_model, m)?)?;
    m.add_function(wrap_pyfunction!(scenario::load_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(simulate::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(check::check, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identify_base, m)?)?;
    m.add_function(wrap_pyfunction!(identify::identify_decay, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep, m)?)?;
    m.add_function(wrap_pyfunction!(sweep::sweep_merge, m)?)?;
    Ok(())
}
