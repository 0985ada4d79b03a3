//! `Scenario`: a validated scenario file (model, plant overrides, controller, initial
//! state, simulation settings, target and wrench signals), and `from_scenario` resolution
//! (simulate the earlier scenario, take its final state), as the CLI does.

use std::path::{Path, PathBuf};

use flexbase::controller::{Controller, ControllerSettings, Iterations, Variant};
use flexbase::scenario::{self, ModelRef, Scenario, ScenarioSpec};
use flexbase::sim::{ControlMode, Integrator};
use nalgebra::DVector;
use numpy::PyArray1;
use pyo3::prelude::*;

use crate::convert::{self, VectorArg};
use crate::errors;
use crate::model::{load_model_path, PyModel};

/// Names of the built-in scenarios.
pub const BUILTIN_SCENARIOS: &[&str] = &["paper", "paper_sim1", "paper_sim2"];

/// A validated scenario: the plant, the controller, the initial state, the simulation
/// settings and the input signals.
///
/// Load with `Scenario.builtin("paper_sim1")`, `Scenario.from_toml(text, base_dir=None)` or
/// `Scenario.load(name_or_path)` (alias `flexbase.load_scenario`). Derive variants with
/// `replace(...)`; scenarios are values (every method returns a new one).
#[pyclass(name = "Scenario", module = "flexbase", frozen)]
#[derive(Clone)]
pub struct PyScenario {
    pub(crate) inner: Scenario,
    /// The directory model paths and `from_scenario` paths are relative to.
    pub(crate) dir: Option<PathBuf>,
}

/// Builds `spec`, loading its model relative to `dir`.
fn build(spec: &ScenarioSpec, dir: Option<&Path>) -> PyResult<Scenario> {
    let model_ref = spec.model_ref().map_err(|e| errors::input("model", e))?;
    let model = match model_ref {
        ModelRef::Builtin(name) => load_model_path(&name, None)?,
        ModelRef::File { path, overlay } => {
            let rel = |p: &str| match dir {
                Some(d) => d.join(p),
                None => PathBuf::from(p),
            };
            let overlay = overlay.map(|o| rel(&o));
            load_model_path(&rel(&path).to_string_lossy(), overlay.as_deref())?
        }
        // `ModelRef` is non-exhaustive: a way of naming a model these bindings do not know.
        other => {
            return Err(errors::input("model", format!("unsupported model reference {other:?}")))
        }
    };
    spec.build(model).map_err(|e| errors::input("scenario", e))
}

/// Loads SCENARIO as the CLI does: a built-in name or a `.toml` scenario file.
pub fn load_arg(arg: &str) -> PyResult<PyScenario> {
    let (text, dir, label) = match scenario::builtin(arg) {
        Some(text) => (text.to_string(), None, format!("built-in scenario `{arg}`")),
        None => {
            let path = Path::new(arg);
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                return Err(errors::value(format!(
                    "unknown scenario `{arg}`: expected a built-in scenario ({}) or a `.toml` \
                     scenario file",
                    BUILTIN_SCENARIOS.join(", ")
                )));
            }
            let text = errors::read_text(path, "scenario")?;
            (text, path.parent().map(Path::to_path_buf), format!("scenario file `{arg}`"))
        }
    };
    from_text(&text, dir, &label)
}

fn from_text(text: &str, dir: Option<PathBuf>, label: &str) -> PyResult<PyScenario> {
    let spec = ScenarioSpec::from_toml_str(text).map_err(|e| errors::input(label, e))?;
    let inner = build(&spec, dir.as_deref()).map_err(|e| prefix(e, label))?;
    Ok(PyScenario { inner, dir })
}

/// Prefixes a `ValueError`'s message with `label` (other errors pass through).
fn prefix(e: PyErr, label: &str) -> PyErr {
    Python::attach(|py| {
        if e.is_instance_of::<pyo3::exceptions::PyValueError>(py) {
            errors::value(format!("{label}: {}", e.value(py)))
        } else {
            e
        }
    })
}

/// Simulates `scenario` to its end and returns the final `(q, q̇)` (no trace kept).
pub fn final_state(scenario: Scenario) -> PyResult<(DVector<f64>, DVector<f64>)> {
    let name = scenario.name.clone();
    scenario.final_state().map_err(|e| match e {
        flexbase::sim::SimulationError::Invalid(_) => {
            errors::value(format!("scenario `{name}`: {e}"))
        }
        _ => errors::run(format!("scenario `{name}`: {e}")),
    })
}

/// Replaces the initial state by the final state of `from_scenario`, recursively (at most
/// 8 deep), as the CLI's `simulate` does. Runs without the GIL.
pub fn resolve_initial(py: Python<'_>, s: &mut PyScenario, depth: usize) -> PyResult<()> {
    let Some(from) = s.inner.from_scenario.clone() else { return Ok(()) };
    if depth > 8 {
        return Err(errors::value(format!("`initial.from_scenario` chain too deep at `{from}`")));
    }
    let arg = match (scenario::builtin(&from), &s.dir) {
        (None, Some(d)) => d.join(&from).to_string_lossy().into_owned(),
        _ => from.clone(),
    };
    let mut prior = load_arg(&arg)?;
    resolve_initial(py, &mut prior, depth + 1)?;
    let (q, qd) = py.detach(move || final_state(prior.inner))?;
    if q.len() != s.inner.q0.len() {
        return Err(errors::value(format!(
            "`initial.from_scenario` = `{from}` has {} DoF, this scenario {}",
            q.len(),
            s.inner.q0.len()
        )));
    }
    s.inner.q0 = q;
    s.inner.q_dot0 = qd;
    s.inner.from_scenario = None;
    Ok(())
}

/// Controller settings with the given overrides (the CLI's `--variant` / `--iterations`,
/// and the scenario file's `tolerance` + `max_iterations`).
pub fn settings_with(
    base: &ControllerSettings,
    variant: Option<&str>,
    iterations: Option<usize>,
    tolerance: Option<f64>,
    max_iterations: Option<usize>,
    warm_start: Option<bool>,
) -> PyResult<ControllerSettings> {
    let mut s = base.clone();
    if let Some(v) = variant {
        s.variant = Variant::from_name(v).ok_or_else(|| {
            errors::value(format!("variant: `{v}` is not `proposed`, `reference` or `ideal`"))
        })?;
    }
    match (iterations, tolerance) {
        (Some(_), Some(_)) => {
            return Err(errors::value("give either `iterations` or `tolerance`, not both"))
        }
        (Some(n), None) => {
            if max_iterations.is_some() {
                return Err(errors::value("`max_iterations` goes with `tolerance`"));
            }
            s.iterations = Iterations::Fixed(n)
        }
        (None, Some(t)) => {
            s.iterations =
                Iterations::Tolerance { tolerance: t, max_iterations: max_iterations.unwrap_or(50) }
        }
        (None, None) => {
            if let Some(cap) = max_iterations {
                match &mut s.iterations {
                    Iterations::Tolerance { max_iterations, .. } => *max_iterations = cap,
                    Iterations::Fixed(_) => {
                        return Err(errors::value("`max_iterations` goes with `tolerance`"))
                    }
                }
            }
        }
    }
    if let Some(w) = warm_start {
        s.warm_start = w;
    }
    Ok(s)
}

/// A copy of `c` with new settings (validated by the library).
pub fn controller_with(c: &Controller, settings: ControllerSettings) -> PyResult<Controller> {
    Controller::new(c.model().clone(), c.task().clone(), settings)
        .map_err(|e| errors::input("controller settings", e))
}

fn state_vector(name: &str, v: &VectorArg<'_>, len: usize) -> PyResult<DVector<f64>> {
    let v = convert::to_vector(v);
    if v.len() != len {
        return Err(errors::value(format!("{name}: expected {len} values, got {}", v.len())));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(errors::value(format!("{name}: not finite")));
    }
    Ok(v)
}

#[pymethods]
impl PyScenario {
    /// A built-in scenario: `paper` (= `paper_sim1`), `paper_sim1`, `paper_sim2`.
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        if scenario::builtin(name).is_none() {
            return Err(errors::value(format!(
                "unknown built-in scenario `{name}` (built-in: {})",
                BUILTIN_SCENARIOS.join(", ")
            )));
        }
        load_arg(name)
    }

    /// A scenario from the text of a TOML scenario file. Model files and `from_scenario`
    /// paths in it are relative to `base_dir` (default: the working directory).
    #[staticmethod]
    #[pyo3(signature = (text, base_dir=None))]
    fn from_toml(text: &str, base_dir: Option<PathBuf>) -> PyResult<Self> {
        from_text(text, base_dir, "scenario")
    }

    /// A scenario by name or path, as the CLI's SCENARIO argument: a built-in name or a
    /// `.toml` scenario file (model paths relative to it).
    #[staticmethod]
    fn load(scenario: PathBuf) -> PyResult<Self> {
        load_arg(&scenario.to_string_lossy())
    }

    /// A copy with changes: the controller (`variant` = "proposed" | "reference" |
    /// "ideal", `iterations` N, or `tolerance` (√J) with `max_iterations`, `warm_start`),
    /// the simulation (`duration` s, `step` s, `control` = "continuous" | "sampled",
    /// `control_rate` Hz, `integrator` = "rk4" | "semi_implicit_euler", `record_every`,
    /// `energy_audit`) and the initial state (`q0`, `q_dot0`, all DoF, base first; giving
    /// either drops `from_scenario`).
    #[pyo3(signature = (*, variant=None, iterations=None, tolerance=None, max_iterations=None,
        warm_start=None, duration=None, step=None, control=None, control_rate=None,
        integrator=None, record_every=None, energy_audit=None, q0=None, q_dot0=None))]
    fn replace(
        &self,
        variant: Option<&str>,
        iterations: Option<usize>,
        tolerance: Option<f64>,
        max_iterations: Option<usize>,
        warm_start: Option<bool>,
        duration: Option<f64>,
        step: Option<f64>,
        control: Option<&str>,
        control_rate: Option<f64>,
        integrator: Option<&str>,
        record_every: Option<usize>,
        energy_audit: Option<bool>,
        q0: Option<VectorArg<'_>>,
        q_dot0: Option<VectorArg<'_>>,
    ) -> PyResult<Self> {
        let mut out = self.clone();
        let s = &mut out.inner;
        if variant.is_some()
            || iterations.is_some()
            || tolerance.is_some()
            || max_iterations.is_some()
            || warm_start.is_some()
        {
            let settings = settings_with(
                s.controller.settings(),
                variant,
                iterations,
                tolerance,
                max_iterations,
                warm_start,
            )?;
            s.controller = controller_with(&s.controller, settings)?;
        }
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(errors::value(format!("{name} must be positive and finite, got {v}")))
            }
        };
        if let Some(d) = duration {
            if !(d.is_finite() && d >= 0.0) {
                return Err(errors::value(format!("duration must be finite and ≥ 0, got {d}")));
            }
            s.settings.duration = d;
        }
        if let Some(h) = step {
            s.settings.step = positive("step", h)?;
        }
        let rate = match control_rate {
            Some(r) => Some(positive("control_rate", r)?),
            None => None,
        };
        match control {
            Some("continuous") => {
                if rate.is_some() {
                    return Err(errors::value("control_rate goes with control = \"sampled\""));
                }
                s.settings.control = ControlMode::Continuous;
            }
            Some("sampled") => {
                s.settings.control = ControlMode::Sampled { rate: rate.unwrap_or(1000.0) }
            }
            Some(other) => {
                return Err(errors::value(format!(
                    "control: `{other}` is not `continuous` or `sampled`"
                )))
            }
            None => {
                if let Some(r) = rate {
                    match &mut s.settings.control {
                        ControlMode::Sampled { rate } => *rate = r,
                        ControlMode::Continuous => {
                            return Err(errors::value(
                                "control_rate goes with control = \"sampled\"",
                            ))
                        }
                    }
                }
            }
        }
        match integrator {
            Some("rk4") => s.settings.integrator = Integrator::Rk4,
            Some("semi_implicit_euler") => s.settings.integrator = Integrator::SemiImplicitEuler,
            Some(other) => {
                return Err(errors::value(format!(
                    "integrator: `{other}` is not `rk4` or `semi_implicit_euler`"
                )))
            }
            None => {}
        }
        if let Some(k) = record_every {
            if k == 0 {
                return Err(errors::value("record_every must be at least 1"));
            }
            s.settings.record_every = k;
        }
        if let Some(a) = energy_audit {
            s.settings.energy_audit = a;
        }
        let nv = s.plant.dof();
        if let Some(q) = &q0 {
            s.q0 = state_vector("q0", q, nv)?;
            s.from_scenario = None;
        }
        if let Some(v) = &q_dot0 {
            s.q_dot0 = state_vector("q_dot0", v, nv)?;
            s.from_scenario = None;
        }
        Ok(out)
    }

    /// A copy whose initial state is the final state of its `from_scenario` (simulated
    /// now, recursively); the scenario itself if it has none.
    fn resolved(&self, py: Python<'_>) -> PyResult<Self> {
        let mut out = self.clone();
        resolve_initial(py, &mut out, 0)?;
        Ok(out)
    }

    /// Scenario name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name.clone()
    }
    /// What it shows.
    #[getter]
    fn description(&self) -> String {
        self.inner.description.clone()
    }
    /// The plant's model (with the `[plant]` overrides).
    #[getter]
    fn plant(&self) -> PyModel {
        PyModel { inner: self.inner.plant.clone() }
    }
    /// The controller's own (nominal) model (with the `[controller.model]` overrides).
    #[getter]
    fn controller_model(&self) -> PyModel {
        PyModel { inner: self.inner.controller.model().clone() }
    }
    /// Initial configuration q0 (all DoF, base first; rad, m), shape (dof,).
    #[getter]
    fn q0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.inner.q0)
    }
    /// Initial velocity q̇0 (rad/s, m/s), shape (dof,).
    #[getter]
    fn q_dot0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.inner.q_dot0)
    }
    /// The scenario whose final state is the initial state (unresolved), or None.
    #[getter(from_scenario)]
    fn initial_from_scenario(&self) -> Option<String> {
        self.inner.from_scenario.clone()
    }
    /// The controller variant: "proposed", "reference" or "ideal".
    #[getter]
    fn variant(&self) -> &'static str {
        self.inner.controller.settings().variant.name()
    }
    /// Estimate iterations N (the cap in tolerance mode).
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.controller.settings().iterations.cap()
    }
    /// The estimate tolerance (√J) in tolerance mode, else None.
    #[getter]
    fn tolerance(&self) -> Option<f64> {
        match self.inner.controller.settings().iterations {
            Iterations::Tolerance { tolerance, .. } => Some(tolerance),
            Iterations::Fixed(_) => None,
        }
    }
    /// The task kind: "planar", "pose" or "position".
    #[getter]
    fn task(&self) -> &'static str {
        self.inner.controller.task().kind_name()
    }
    /// Simulated duration (s).
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.settings.duration
    }
    /// Integrator step (s).
    #[getter]
    fn step(&self) -> f64 {
        self.inner.settings.step
    }
    /// "continuous" (controller at every integrator stage) or "sampled".
    #[getter]
    fn control(&self) -> &'static str {
        match self.inner.settings.control {
            ControlMode::Continuous => "continuous",
            ControlMode::Sampled { .. } => "sampled",
        }
    }
    /// Control rate (Hz) when sampled, else None.
    #[getter]
    fn control_rate(&self) -> Option<f64> {
        match self.inner.settings.control {
            ControlMode::Continuous => None,
            ControlMode::Sampled { rate } => Some(rate),
        }
    }
    /// "rk4" or "semi_implicit_euler".
    #[getter]
    fn integrator(&self) -> &'static str {
        self.inner.settings.integrator.name()
    }
    /// The frame the external wrench acts at (plant frame name).
    #[getter]
    fn wrench_frame(&self) -> String {
        self.inner.plant.frames()[self.inner.inputs.wrench_frame].name.clone()
    }

    /// The target f₀(t) in task coordinates (planar: x m, y m, angle rad) and its rate,
    /// `(value, rate)` at time `t` (s).
    fn target<'py>(
        &self,
        py: Python<'py>,
        t: f64,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let n = self.inner.inputs.target.len();
        let (mut v, mut r) = (vec![0.0; n], vec![0.0; n]);
        self.inner.inputs.target.eval(t, &mut v, &mut r);
        (convert::array1(py, &v), convert::array1(py, &r))
    }

    /// The external wrench at `wrench_frame`, world axes, force (N) then moment (N·m),
    /// and its rate: `(value (6,), rate (6,))` at time `t` (s).
    fn wrench<'py>(
        &self,
        py: Python<'py>,
        t: f64,
    ) -> (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>) {
        let (mut v, mut r) = (vec![0.0; 6], vec![0.0; 6]);
        self.inner.inputs.wrench.eval(t, &mut v, &mut r);
        (convert::array1(py, &v), convert::array1(py, &r))
    }

    fn __repr__(&self) -> String {
        let s = &self.inner;
        format!(
            "Scenario(name={:?}, variant={:?}, iterations={}, task={:?}, duration={}, \
             control={:?}, from_scenario={:?})",
            s.name,
            s.controller.settings().variant.name(),
            s.controller.settings().iterations.cap(),
            s.controller.task().kind_name(),
            s.settings.duration,
            self.control(),
            s.from_scenario
        )
    }
}

/// Loads a scenario by name or path (see `Scenario.load`).
#[pyfunction]
pub fn load_scenario(scenario: PathBuf) -> PyResult<PyScenario> {
    PyScenario::load(scenario)
}
