//! `simulate(scenario)`: a closed-loop run, its trace as numpy arrays and the run summary
//! (the `runs[]` object of the CLI's `summary.json`).

use std::time::Instant;

use flexbase::sim::{RunSummary, Trace};
use nalgebra::DVector;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert;
use crate::errors;
use crate::scenario::{resolve_initial, PyScenario};

/// A finished run, before conversion to Python.
struct Run {
    summary: RunSummary,
    trace: Trace,
    q_final: DVector<f64>,
    q_dot_final: DVector<f64>,
    wall_time: f64,
}

impl Run {
    /// The library's [`RunSummary`] as a dict, plus the timing keys the CLI adds.
    fn summary<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.summary;
        let steady = PyDict::new(py);
        steady.set_item("e_t", s.steady_state.e_t)?;
        steady.set_item("e_r", s.steady_state.e_r)?;
        steady.set_item("x_b", &s.steady_state.x_b)?;
        steady.set_item("x_b_estimate", &s.steady_state.x_b_estimate)?;
        let settings = PyDict::new(py);
        settings.set_item("duration", s.settings.duration)?;
        settings.set_item("step", s.settings.step)?;
        settings.set_item("integrator", s.settings.integrator)?;
        settings.set_item("control", &s.settings.control)?;
        let d = PyDict::new(py);
        d.set_item("name", &s.name)?;
        d.set_item("controller", s.controller)?;
        d.set_item("iterations", s.iterations)?;
        d.set_item("tolerance", s.tolerance)?;
        d.set_item("estimator", s.estimator)?;
        d.set_item("newton_steps", s.newton_steps)?;
        d.set_item("steady_state", steady)?;
        d.set_item("energy_residual_max", s.energy_residual_max)?;
        d.set_item("settings", settings)?;
        d.set_item("wall_time_s", self.wall_time)?;
        d.set_item("real_time_factor", s.settings.duration / self.wall_time.max(1e-12))?;
        Ok(d)
    }
}

/// Simulates `scenario` (a `Scenario`, or a built-in name or `.toml` path) and returns a
/// dict:
///
/// - `"trace"`: column name → 1-D numpy array, one entry per recorded step (`time` s,
///   `q_<joint>`, `qd_<joint>`, `tau_<arm joint>`, `base_estimate_<base joint>`,
///   `target_*`, `error_*`, `e_t` m, `e_r` rad, `iterations`, `estimate_residual` √J,
///   `contraction`, `storage` J, `energy_<term>` J, `energy_residual` J);
/// - `"units"`: column name → unit string (as in the CLI's `trace.csv` header);
/// - `"summary"`: the CLI's `summary.json` `runs[]` object (`name`, `controller`,
///   `iterations`, `tolerance`, `estimator`, `newton_steps`, `steady_state` {`e_t`, `e_r`,
///   `x_b`, `x_b_estimate`}, `energy_residual_max`, `settings`, `wall_time_s`,
///   `real_time_factor`; the library's `flexbase::sim::RunSummary`);
/// - `"q_final"`, `"q_dot_final"`: the final plant state (all DoF, base first).
///
/// A `from_scenario` initial state is resolved first (that scenario is simulated). The GIL
/// is released while simulating. `name` overrides the run name. Raises `ValueError` for
/// inconsistent inputs and `RunError` for a failed run.
#[pyfunction]
#[pyo3(signature = (scenario, name=None))]
pub fn simulate<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    name: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let mut s: PyScenario = match scenario.cast::<PyScenario>() {
        Ok(s) => s.get().clone(),
        Err(_) => {
            let path: std::path::PathBuf = scenario.extract().map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err(
                    "scenario must be a Scenario, a built-in scenario name or a path",
                )
            })?;
            crate::scenario::load_arg(&path.to_string_lossy())?
        }
    };
    resolve_initial(py, &mut s, 0)?;
    let sc = s.inner;
    let name = name.unwrap_or_else(|| sc.name.clone());
    let run = py.detach(move || -> PyResult<Run> {
        let controller = sc.controller.settings().clone();
        let settings = sc.settings.clone();
        let start = Instant::now();
        let mut sim =
            sc.into_simulation().map_err(|e| errors::value(format!("run `{name}`: {e}")))?;
        sim.run(|_, _| {}).map_err(|e| errors::run(format!("run `{name}`: {e}")))?;
        let wall_time = start.elapsed().as_secs_f64();
        let q_final = sim.q().clone();
        let q_dot_final = sim.q_dot().clone();
        let summary = RunSummary::new(&name, &controller, &settings, sim.trace(), &q_final);
        Ok(Run { summary, trace: sim.into_trace(), q_final, q_dot_final, wall_time })
    })?;
    let trace = PyDict::new(py);
    let units = PyDict::new(py);
    for c in &run.trace.columns {
        trace.set_item(&c.name, convert::array1(py, &c.values))?;
        units.set_item(&c.name, c.unit)?;
    }
    let out = PyDict::new(py);
    out.set_item("trace", trace)?;
    out.set_item("units", units)?;
    out.set_item("summary", run.summary(py)?)?;
    out.set_item("q_final", convert::vector(py, &run.q_final))?;
    out.set_item("q_dot_final", convert::vector(py, &run.q_dot_final))?;
    Ok(out)
}
