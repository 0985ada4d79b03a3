//! Scenario files: a model, plant-side overrides, a controller, an initial state, the
//! simulation settings and the input signals, in TOML.
//!
//! Parsing is two-stage: the text deserializes into raw structs that reject unknown keys
//! (`deny_unknown_fields`), then [`ScenarioSpec::build`] validates the values against the
//! loaded model, with messages naming the key path and the bad value. The library never
//! reads files: the caller resolves [`ModelRef`] (a built-in name or a path relative to
//! the scenario file) and a `from_scenario` initial state.
//!
//! ```
//! let spec = flexbase::scenario::ScenarioSpec::from_toml_str(flexbase::scenario::PAPER_SIM1).unwrap();
//! let scenario = spec.build(flexbase::builtin::paper_model()).unwrap();
//! assert_eq!(scenario.name, "paper_sim1");
//! ```
//!
//! Files: this one holds the errors, [`ModelRef`], [`Scenario`] and the built-in texts;
//! `schema` the raw structs the TOML deserializes into ([`ScenarioSpec`] and its tables);
//! `build` the validation against the model and the construction of the controller, the
//! plant and the signals ([`ScenarioSpec::build`]).

mod build;
mod schema;

use nalgebra::DVector;

use crate::controller::{Controller, ControllerConfigError};
use crate::error::ModelError;
use crate::model::Model;
use crate::sim::{Inputs, Simulation, SimulationError, SimulationSettings};

pub use schema::{
    RawController, RawInitial, RawMatrix, RawModelRef, RawNullSpace, RawOutput, RawOverrides,
    RawPayload, RawPlane, RawRealtime, RawSignal, RawSimulation, ScenarioSpec,
};

/// The paper's simulation 1 (NOTES §7): a prefiltered 0.5 m step of the target in x.
pub const PAPER_SIM1: &str = include_str!("../../data/paper_sim1.toml");
/// The paper's simulation 2: from the final state of simulation 1, a 5 N·m prefiltered
/// step of the end-effector moment.
pub const PAPER_SIM2: &str = include_str!("../../data/paper_sim2.toml");

/// The paper's planar system tracking a sinusoid (`scenarios/paper_sinusoid.toml`).
pub const PAPER_SINUSOID: &str = include_str!("../../data/paper_sinusoid.toml");

/// Built-in scenarios by name: `paper` (= `paper_sim1`), `paper_sim1`, `paper_sim2`,
/// `paper_sinusoid`.
pub fn builtin(name: &str) -> Option<&'static str> {
    match name {
        "paper" | "paper_sim1" => Some(PAPER_SIM1),
        "paper_sim2" => Some(PAPER_SIM2),
        "paper_sinusoid" => Some(PAPER_SINUSOID),
        _ => None,
    }
}

/// A scenario that cannot be read or built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// TOML syntax or schema error (unknown key, wrong type), with its location.
    #[error("{0}")]
    Toml(String),
    /// A value that parses but is invalid.
    #[error("`{path}`: {message}")]
    Invalid {
        /// Key path, e.g. `controller.stiffness`.
        path: String,
        /// What is wrong, with the value.
        message: String,
    },
    /// A model override is invalid.
    #[error("`{path}`: {cause}")]
    Model {
        /// Key path of the override.
        path: String,
        /// Cause.
        cause: ModelError,
    },
    /// The controller cannot be built.
    #[error("`controller`: {0}")]
    Controller(ControllerConfigError),
}

// By hand, not `#[from]`: the message already contains the cause, and a `source` would
// make error-chain printers (anyhow's `{:#}`) repeat it.
impl From<ControllerConfigError> for ScenarioError {
    fn from(e: ControllerConfigError) -> Self {
        ScenarioError::Controller(e)
    }
}

/// The largest magnitude of an entry of a scenario vector (initial state, target and
/// wrench offsets and amplitudes; m, rad, m/s, rad/s, N, N·m): far beyond any robot, and
/// far below where a square (an energy, a norm) overflows.
pub const MAX_VECTOR_ENTRY: f64 = 1e6;

/// An error for the first entry of `v` (at key `path`) that is not finite or beyond
/// [`MAX_VECTOR_ENTRY`].
pub(super) fn check_entries(path: &str, v: &[f64]) -> Result<(), ScenarioError> {
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(invalid(path, format!("non-finite value {x}")));
    }
    if let Some((i, x)) = v.iter().enumerate().find(|(_, x)| x.abs() > MAX_VECTOR_ENTRY) {
        return Err(invalid(
            path,
            format!("entry {i} is {x:e}, beyond the accepted magnitude {MAX_VECTOR_ENTRY:e}"),
        ));
    }
    Ok(())
}

pub(super) fn invalid(path: &str, message: impl Into<String>) -> ScenarioError {
    ScenarioError::Invalid { path: path.into(), message: message.into() }
}

/// Where the scenario's model comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum ModelRef {
    /// A built-in model name (`paper`).
    Builtin(String),
    /// A model file (`.toml` or `.urdf`), relative to the scenario file, with an optional
    /// overlay for URDF.
    File {
        /// Path of the model file.
        path: String,
        /// Path of the overlay.
        overlay: Option<String>,
    },
}

/// A validated scenario, ready to simulate.
#[derive(Clone)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Description.
    pub description: String,
    /// The plant's model (with `[plant]` overrides).
    pub plant: Model,
    /// The controller (its own model, with `[controller.model]` overrides).
    pub controller: Controller,
    /// Input signals.
    pub inputs: Inputs,
    /// Simulation settings.
    pub settings: SimulationSettings,
    /// Initial configuration (all DoF).
    pub q0: DVector<f64>,
    /// Initial velocity (all DoF).
    pub q_dot0: DVector<f64>,
    /// If set, the caller must replace `q0`, `q_dot0` by the final state of this scenario.
    pub from_scenario: Option<String>,
    /// Write the trace.
    pub write_trace: bool,
    /// Write figures.
    pub write_figures: bool,
}

impl Scenario {
    /// A simulation of this scenario from its initial state (`from_scenario` must have been
    /// resolved by the caller).
    ///
    /// # Errors
    /// As [`Simulation::new`].
    pub fn into_simulation(self) -> Result<Simulation, SimulationError> {
        Simulation::new(
            self.plant,
            self.controller,
            self.inputs,
            self.settings,
            self.q0,
            self.q_dot0,
        )
    }

    /// Simulates to the end without keeping a trace and returns the final `(q, q̇)`: the
    /// initial state of a scenario that names this one in `from_scenario`.
    ///
    /// # Errors
    /// As [`Simulation::new`] and [`Simulation::run`].
    pub fn final_state(mut self) -> Result<(DVector<f64>, DVector<f64>), SimulationError> {
        self.settings.record_every = usize::MAX / 2;
        let mut sim = self.into_simulation()?;
        sim.run(|_, _| {})?;
        Ok((sim.q().clone(), sim.q_dot().clone()))
    }
}
