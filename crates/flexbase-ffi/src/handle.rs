//! The object behind the C handle: a [`Controller`] with every buffer the C calls need,
//! the stored target, scenario data for simulations and the last-error message.

use std::ffi::c_char;
use std::fmt::Display;
use std::path::{Path, PathBuf};

use flexbase::controller::{ControlError, Controller, EstimateStatus, TaskPotential};
use flexbase::scenario::{
    ModelRef, RawController, RawModelRef, Scenario, ScenarioError, ScenarioSpec,
};
use flexbase::sim::Signal;
use flexbase::{builtin, io, Model};
use nalgebra::DVector;

use crate::error_buffer::MessageBuffer;
use crate::{FlexbaseEstimateStatus, FlexbaseFaultAction, FlexbaseStatus, FlexbaseStepInfo};

/// The sizes of a handle's arrays.
#[derive(Clone, Copy, Debug)]
pub struct Dims {
    /// Arm joints n.
    pub arm_dof: usize,
    /// Base DoF m.
    pub base_dof: usize,
    /// Task dimension r.
    pub task_dim: usize,
    /// Target length.
    pub target_len: usize,
}

/// What a scenario adds to a controller: its initial state and target signal.
#[derive(Debug)]
struct ScenarioData {
    /// Initial `(q0, q̇0)`, or `None` when the scenario starts `from_scenario`.
    initial: Option<(Vec<f64>, Vec<f64>)>,
    target: Signal,
    /// Scratch for the signal's rate (not returned).
    target_rate: Vec<f64>,
}

/// An opaque controller handle (C: `FlexbaseController*`), created by
/// `flexbase_controller_new_*` and freed by `flexbase_controller_free`.
#[derive(Debug)]
pub struct FlexbaseController {
    controller: Controller,
    dims: Dims,
    theta: DVector<f64>,
    theta_dot: DVector<f64>,
    base: DVector<f64>,
    /// The stored target (task coordinates).
    target: Vec<f64>,
    /// The last torque written to a caller (held on a caught panic).
    last_tau: Vec<f64>,
    scenario: Option<ScenarioData>,
    error: MessageBuffer,
    poisoned: bool,
}

type Creation = Result<FlexbaseController, (FlexbaseStatus, String)>;

fn config_error(e: impl Display) -> (FlexbaseStatus, String) {
    (FlexbaseStatus::InvalidConfig, e.to_string())
}

fn read_file(path: &Path, what: &str) -> Result<String, (FlexbaseStatus, String)> {
    std::fs::read_to_string(path).map_err(|e| {
        (FlexbaseStatus::InvalidText, format!("cannot read {what} file `{}`: {e}", path.display()))
    })
}

/// Loads the scenario's model, resolving relative paths against `dir`.
fn load_model(spec: &ScenarioSpec, dir: Option<&str>) -> Result<Model, (FlexbaseStatus, String)> {
    let rel = |p: &str| match dir {
        Some(d) => Path::new(d).join(p),
        None => PathBuf::from(p),
    };
    match spec.model_ref().map_err(config_error)? {
        ModelRef::Builtin(name) => builtin::model(&name).ok_or_else(|| {
            config_error(format!(
                "`model.builtin`: unknown built-in model `{name}` (expected one of {})",
                builtin::BUILTIN_MODELS.join(", ")
            ))
        }),
        ModelRef::File { path, overlay } => {
            let model_path = rel(&path);
            let text = read_file(&model_path, "model")?;
            let overlay_text = match &overlay {
                Some(o) => Some(read_file(&rel(o), "overlay")?),
                None => None,
            };
            let label = model_path.display();
            if path.to_ascii_lowercase().ends_with(".urdf") {
                io::model_from_urdf_str(&text, overlay_text.as_deref())
                    .map_err(|e| config_error(format!("URDF file `{label}`: {e}")))
            } else if overlay.is_some() {
                Err(config_error("`model.overlay`: an overlay needs a `.urdf` model file"))
            } else {
                io::model_from_toml_str(&text)
                    .map_err(|e| config_error(format!("model file `{label}`: {e}")))
            }
        }
    }
}

/// Validates `spec`, loading its model relative to `dir`.
pub(crate) fn build_scenario(
    spec: &ScenarioSpec,
    dir: Option<&str>,
) -> Result<Scenario, (FlexbaseStatus, String)> {
    let model = load_model(spec, dir)?;
    spec.build(model).map_err(scenario_error)
}

/// A controller from URDF and overlay text and a `[controller]` table's text.
pub(crate) fn controller_from_urdf(
    urdf: &str,
    overlay: Option<&str>,
    controller_toml: &str,
) -> Result<Controller, (FlexbaseStatus, String)> {
    let model =
        io::model_from_urdf_str(urdf, overlay).map_err(|e| config_error(format!("URDF: {e}")))?;
    let raw: RawController = toml::from_str(controller_toml)
        .map_err(|e| config_error(format!("controller settings: {e}")))?;
    let spec = ScenarioSpec {
        name: "flexbase-ffi".into(),
        description: None,
        model: RawModelRef { builtin: None, file: None, overlay: None },
        plant: None,
        controller: raw,
        initial: Default::default(),
        simulation: Default::default(),
        target: Default::default(),
        wrench: Default::default(),
        output: Default::default(),
    };
    let scenario =
        spec.build(model).map_err(|e| config_error(format!("controller settings: {e}")))?;
    Ok(scenario.controller)
}

fn scenario_error(e: ScenarioError) -> (FlexbaseStatus, String) {
    config_error(format!("scenario: {e}"))
}

impl FlexbaseController {
    /// From a scenario file's text; `dir` resolves its relative model paths.
    pub fn from_scenario(text: &str, dir: Option<&str>) -> Creation {
        let spec = ScenarioSpec::from_toml_str(text).map_err(scenario_error)?;
        let scenario = build_scenario(&spec, dir)?;
        let initial = match scenario.from_scenario {
            Some(_) => None,
            None => Some((scenario.q0.as_slice().to_vec(), scenario.q_dot0.as_slice().to_vec())),
        };
        let target = scenario.inputs.target;
        let mut stored = vec![0.0; target.len()];
        let mut rate = vec![0.0; target.len()];
        target.eval(0.0, &mut stored, &mut rate);
        let data = ScenarioData { initial, target, target_rate: rate };
        Ok(Self::with(scenario.controller, stored, Some(data)))
    }

    /// From URDF and overlay text and a `[controller]` table's text.
    pub fn from_urdf(urdf: &str, overlay: Option<&str>, controller_toml: &str) -> Creation {
        let mut controller = controller_from_urdf(urdf, overlay, controller_toml)?;
        let n = controller.model().arm_dof();
        let stored = controller.target_at(&DVector::zeros(n));
        Ok(Self::with(controller, stored, None))
    }

    fn with(controller: Controller, target: Vec<f64>, scenario: Option<ScenarioData>) -> Self {
        let model = controller.model();
        let (n, m) = (model.arm_dof(), model.base_dof());
        let task = controller.task();
        let dims =
            Dims { arm_dof: n, base_dof: m, task_dim: task.dim(), target_len: task.target_len() };
        Self {
            dims,
            theta: DVector::zeros(n),
            theta_dot: DVector::zeros(n),
            base: DVector::zeros(m),
            target,
            last_tau: vec![0.0; n],
            scenario,
            error: MessageBuffer::default(),
            poisoned: false,
            controller,
        }
    }

    /// The array sizes.
    pub fn dims(&self) -> Dims {
        self.dims
    }

    /// The last error as a C string.
    pub fn last_error_ptr(&self) -> *const c_char {
        self.error.as_ptr()
    }

    /// Whether a panic was caught on this handle.
    pub fn poisoned(&self) -> bool {
        self.poisoned
    }

    /// Marks the handle unusable after a caught panic.
    pub fn poison(&mut self) {
        self.poisoned = true;
        self.error.set(format_args!(
            "flexbase panicked (a bug): this handle is poisoned; free it and create a new one"
        ));
    }

    /// Records a null-pointer error.
    pub fn fail_null(&mut self, message: &str) -> FlexbaseStatus {
        self.error.set(format_args!("{message}"));
        FlexbaseStatus::NullPointer
    }

    fn fail(&mut self, status: FlexbaseStatus, message: impl Display) -> FlexbaseStatus {
        self.error.set(format_args!("{message}"));
        status
    }

    fn check_len(&mut self, name: &str, got: usize, expected: usize) -> Result<(), FlexbaseStatus> {
        if got == expected {
            return Ok(());
        }
        Err(self.fail(
            FlexbaseStatus::WrongLength,
            format_args!("`{name}` has {got} entries, expected {expected}"),
        ))
    }

    /// One cycle with a sample.
    pub fn step(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_dot: &[f64],
        target: Option<&[f64]>,
        base: Option<&[f64]>,
        tau: &mut [f64],
    ) -> (FlexbaseStatus, FlexbaseStepInfo) {
        let mut info = FlexbaseStepInfo::default();
        let d = self.dims;
        if let Err(s) = self.check_len("tau_out", tau.len(), d.arm_dof) {
            return (s, info);
        }
        // `dt` is unused until the real-time API lands.
        let _ = dt;
        let lengths = self
            .check_len("theta", theta.len(), d.arm_dof)
            .and_then(|_| self.check_len("theta_dot", theta_dot.len(), d.arm_dof))
            .and_then(|_| match target {
                Some(t) => self.check_len("target", t.len(), d.target_len),
                None => Ok(()),
            })
            .and_then(|_| match base {
                Some(b) => self.check_len("base_deflection", b.len(), d.base_dof),
                None => Ok(()),
            });
        if let Err(s) = lengths {
            tau.copy_from_slice(&self.last_tau);
            return (s, info);
        }
        self.theta.copy_from_slice(theta);
        self.theta_dot.copy_from_slice(theta_dot);
        if let Some(t) = target {
            self.target.copy_from_slice(t);
        }
        if let Some(b) = base {
            self.base.copy_from_slice(b);
        }
        let base = base.map(|_| &self.base);
        let result =
            self.controller.step(&self.theta, &self.theta_dot, &self.target, base).map(|_| ());
        let out = self.controller.output();
        tau.copy_from_slice(out.tau.as_slice());
        self.last_tau.copy_from_slice(tau);
        let diag = &out.diagnostics;
        info.estimate_status = estimate_status(diag.status) as u8;
        info.iterations = diag.iterations.min(u32::MAX as usize) as u32;
        info.converged = diag.converged;
        info.saturated = out.saturated;
        match result {
            Ok(_) => {
                self.error.clear();
                info.fault_action = FlexbaseFaultAction::None as u8;
                (FlexbaseStatus::Ok, info)
            }
            Err(e) => {
                info.fault_action = FlexbaseFaultAction::Zero as u8;
                info.fault_cycles = 1;
                (self.control_error(&e), info)
            }
        }
    }

    fn control_error(&mut self, e: &ControlError) -> FlexbaseStatus {
        let status = match e {
            ControlError::WrongLength { .. } => FlexbaseStatus::WrongLength,
            ControlError::NonFiniteInput { .. } => FlexbaseStatus::NonFiniteInput,
            ControlError::MissingBaseDeflection => FlexbaseStatus::MissingBaseDeflection,
            _ => FlexbaseStatus::NonFiniteOutput,
        };
        self.fail(status, e)
    }

    /// A cycle without a sample.
    pub fn step_without_sample(
        &mut self,
        dt: f64,
        tau: &mut [f64],
    ) -> (FlexbaseStatus, FlexbaseStepInfo) {
        let _ = dt;
        let info = FlexbaseStepInfo::default();
        if let Err(s) = self.check_len("tau_out", tau.len(), self.dims.arm_dof) {
            return (s, info);
        }
        tau.copy_from_slice(&self.last_tau);
        (self.fail(FlexbaseStatus::Unsupported, "step_without_sample: not yet available"), info)
    }

    /// Sets the stored target.
    pub fn set_target(&mut self, target: &[f64], blend_time: f64) -> FlexbaseStatus {
        let _ = blend_time;
        if let Err(s) = self.check_len("target", target.len(), self.dims.target_len) {
            return s;
        }
        if target.iter().any(|v| !v.is_finite()) || !self.controller.task().target_is_valid(target)
        {
            return self.fail(
                FlexbaseStatus::NonFiniteInput,
                "target is not finite (or not a valid target)",
            );
        }
        self.target.copy_from_slice(target);
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// Sets K_d.
    pub fn set_task_stiffness(&mut self, stiffness: &[f64], blend_time: f64) -> FlexbaseStatus {
        let _ = (stiffness, blend_time);
        self.fail(FlexbaseStatus::Unsupported, "set_task_stiffness: not yet available")
    }

    /// Sets D_d.
    pub fn set_task_damping(&mut self, damping: &[f64], blend_time: f64) -> FlexbaseStatus {
        let _ = (damping, blend_time);
        self.fail(FlexbaseStatus::Unsupported, "set_task_damping: not yet available")
    }

    /// Sets the null-space potential.
    pub fn set_nullspace(
        &mut self,
        stiffness: &[f64],
        damping: &[f64],
        posture: &[f64],
        blend_time: f64,
    ) -> FlexbaseStatus {
        let _ = (stiffness, damping, posture, blend_time);
        self.fail(FlexbaseStatus::Unsupported, "set_nullspace: not yet available")
    }

    /// Forgets the dynamic state.
    pub fn reset(&mut self) {
        self.controller.reset();
        self.error.clear();
    }

    /// The zero-error target at `theta` (allocates).
    pub fn target_at(&mut self, theta: &[f64], out: &mut [f64]) -> FlexbaseStatus {
        let d = self.dims;
        if let Err(s) = self
            .check_len("theta", theta.len(), d.arm_dof)
            .and_then(|_| self.check_len("target_out", out.len(), d.target_len))
        {
            return s;
        }
        if theta.iter().any(|v| !v.is_finite()) {
            return self.fail(FlexbaseStatus::NonFiniteInput, "theta is not finite");
        }
        let target = self.controller.target_at(&DVector::from_column_slice(theta));
        out.copy_from_slice(&target);
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// The last step's base deflection.
    pub fn base_estimate(&mut self, out: &mut [f64]) -> FlexbaseStatus {
        if let Err(s) = self.check_len("out", out.len(), self.dims.base_dof) {
            return s;
        }
        out.copy_from_slice(self.controller.output().base_estimate.as_slice());
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// The scenario's initial state.
    pub fn scenario_initial_state(&mut self, q: &mut [f64], q_dot: &mut [f64]) -> FlexbaseStatus {
        let nv = self.dims.arm_dof + self.dims.base_dof;
        if let Err(s) =
            self.check_len("q", q.len(), nv).and_then(|_| self.check_len("q_dot", q_dot.len(), nv))
        {
            return s;
        }
        match self.scenario.as_ref().map(|s| s.initial.as_ref()) {
            None => {
                self.fail(FlexbaseStatus::Unsupported, "the handle was not made from a scenario")
            }
            Some(None) => self.fail(
                FlexbaseStatus::Unsupported,
                "the scenario starts `from_scenario`: its initial state is another run's end",
            ),
            Some(Some((q0, q_dot0))) => {
                q.copy_from_slice(q0);
                q_dot.copy_from_slice(q_dot0);
                self.error.clear();
                FlexbaseStatus::Ok
            }
        }
    }

    /// The scenario's target at `t`.
    pub fn scenario_target(&mut self, t: f64, out: &mut [f64]) -> FlexbaseStatus {
        if let Err(s) = self.check_len("target_out", out.len(), self.dims.target_len) {
            return s;
        }
        if !t.is_finite() {
            return self
                .fail(FlexbaseStatus::NonFiniteInput, format_args!("t = {t} is not finite"));
        }
        match self.scenario.as_mut() {
            None => {
                self.fail(FlexbaseStatus::Unsupported, "the handle was not made from a scenario")
            }
            Some(s) => {
                s.target.eval(t, out, &mut s.target_rate);
                self.error.clear();
                FlexbaseStatus::Ok
            }
        }
    }
}

fn estimate_status(s: EstimateStatus) -> FlexbaseEstimateStatus {
    match s {
        EstimateStatus::Converged => FlexbaseEstimateStatus::Converged,
        EstimateStatus::IterationLimit => FlexbaseEstimateStatus::IterationLimit,
        EstimateStatus::NotContracting => FlexbaseEstimateStatus::NotContracting,
        EstimateStatus::NonFinite => FlexbaseEstimateStatus::NonFinite,
        _ => FlexbaseEstimateStatus::NotEstimated,
    }
}
