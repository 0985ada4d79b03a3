//! The SCENARIO argument: a built-in scenario name (`paper`, `paper_sim1`, `paper_sim2`)
//! or a `.toml` scenario file. Files are read here; model paths in a scenario are relative
//! to the scenario file. A `from_scenario` initial state is produced by simulating that
//! scenario first.

use std::path::{Path, PathBuf};

use flexbase::scenario::{self, ModelRef, Scenario, ScenarioSpec};
use flexbase::sim::SimulationError;

use crate::failure::{Failure, InputContext};
use crate::model_arg::ModelArgs;

/// A scenario and where it came from.
pub struct Loaded {
    /// The validated scenario.
    pub scenario: Scenario,
    /// The parsed file (for re-building variants).
    pub spec: ScenarioSpec,
    /// The directory model paths are relative to (`None` for built-ins).
    pub dir: Option<PathBuf>,
}

/// The text of SCENARIO, the directory its paths are relative to, and a label for
/// messages (`built-in scenario `paper``, `scenario file `x.toml``).
pub fn read(arg: &str) -> Result<(String, Option<PathBuf>, String), Failure> {
    Ok(match scenario::builtin(arg) {
        Some(text) => (text.to_string(), None, format!("built-in scenario `{arg}`")),
        None => {
            let path = Path::new(arg);
            if path.extension().and_then(|e| e.to_str()) != Some("toml") {
                return Err(Failure::input(format!(
                    "unknown scenario `{arg}`: expected a built-in scenario (paper, paper_sim1, \
                     paper_sim2) or a `.toml` scenario file"
                )));
            }
            let text = crate::model_arg::read(path, "scenario")?;
            (text, path.parent().map(Path::to_path_buf), format!("scenario file `{arg}`"))
        }
    })
}

/// Loads SCENARIO, resolving its model; does not resolve `from_scenario`.
pub fn load(arg: &str) -> Result<Loaded, Failure> {
    let (text, dir, label) = read(arg)?;
    let spec = ScenarioSpec::from_toml_str(&text).input_context(|| label.clone())?;
    let scenario = build(&spec, dir.as_deref()).map_err(|f| match f {
        Failure::Input(e) => Failure::Input(e.context(label.clone())),
        other => other,
    })?;
    Ok(Loaded { scenario, spec, dir })
}

/// Builds `spec`, loading its model relative to `dir`.
pub fn build(spec: &ScenarioSpec, dir: Option<&Path>) -> Result<Scenario, Failure> {
    let model_ref = spec.model_ref().input_context(|| "model".to_string())?;
    let model = match model_ref {
        ModelRef::Builtin(name) => ModelArgs { model: name, overlay: None }.load()?,
        ModelRef::File { path, overlay } => {
            let rel = |p: &str| match dir {
                Some(d) => d.join(p),
                None => PathBuf::from(p),
            };
            ModelArgs {
                model: rel(&path).to_string_lossy().into_owned(),
                overlay: overlay.map(|o| rel(&o)),
            }
            .load()?
        }
        // `ModelRef` is non-exhaustive: a way of naming a model this CLI does not know.
        other => {
            return Err(Failure::input(format!("`model`: unsupported model reference {other:?}")))
        }
    };
    spec.build(model).input_context(|| "scenario".to_string())
}

/// Replaces the initial state by the final state of `from_scenario`, recursively (at
/// most 8 deep). Returns the scenarios simulated on the way.
pub fn resolve_initial(
    scenario: &mut Scenario,
    dir: Option<&Path>,
    depth: usize,
) -> Result<(), Failure> {
    let Some(from) = scenario.from_scenario.clone() else { return Ok(()) };
    if depth > 8 {
        return Err(Failure::input(format!("`initial.from_scenario` chain too deep at `{from}`")));
    }
    let arg = match (scenario::builtin(&from), dir) {
        (None, Some(d)) => d.join(&from).to_string_lossy().into_owned(),
        _ => from.clone(),
    };
    let mut prior = load(&arg)?;
    resolve_initial(&mut prior.scenario, prior.dir.as_deref(), depth + 1)?;
    let (q, qd) = final_state(prior.scenario)?;
    if q.len() != scenario.q0.len() {
        return Err(Failure::input(format!(
            "`initial.from_scenario` = `{from}` has {} DoF, this scenario {}",
            q.len(),
            scenario.q0.len()
        )));
    }
    scenario.q0 = q;
    scenario.q_dot0 = qd;
    scenario.from_scenario = None;
    Ok(())
}

/// Simulates `scenario` to its end and returns the final `(q, q̇)`.
pub fn final_state(
    scenario: Scenario,
) -> Result<(nalgebra::DVector<f64>, nalgebra::DVector<f64>), Failure> {
    let name = scenario.name.clone();
    scenario.final_state().map_err(|e| match e {
        SimulationError::Invalid(_) => Failure::input(format!("scenario `{name}`: {e}")),
        _ => Failure::run(format!("scenario `{name}`: {e}")),
    })
}
