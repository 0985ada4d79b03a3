//! The object behind the C handle: a [`Controller`] with every buffer the C calls need,
//! the stored target, scenario data for simulations and the last-error message.

use std::ffi::c_char;
use std::fmt::Display;
use std::path::{Path, PathBuf};

use flexbase::controller::realtime::{FaultAction, StepError, StepInfo};
use flexbase::controller::{
    ControlError, Controller, ControllerConfigError, EstimateStatus, TaskPotential,
};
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
    /// The last torque written to a caller (held on a caught panic).
    last_tau: Vec<f64>,
    /// The arm joints' names, in the order of θ (C strings).
    joint_names: Vec<std::ffi::CString>,
    /// The stop path's memory ([`FlexbaseController::stop_step`]): the last good cycle's
    /// gravity compensation as sent, and the time spent stopping (s).
    stop_gravity: Vec<f64>,
    stop_elapsed: f64,
    stop_from: Vec<f64>,
    stopping: bool,
    scenario: Option<ScenarioData>,
    error: MessageBuffer,
    poisoned: bool,
}

type Creation = Result<FlexbaseController, (FlexbaseStatus, String)>;

/// The stop path's ramp from the last torque to gravity compensation (s): the fault
/// policy's default ramp.
pub const STOP_RAMP_TIME: f64 = flexbase::controller::DEFAULT_RAMP_TIME;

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
        // `ModelRef` is non-exhaustive: a way of naming a model this library does not know.
        other => Err(config_error(format!("`model`: unsupported model reference {other:?}"))),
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
        let mut controller = scenario.controller;
        // The scenario's target at t = 0 is the stored target until the caller sets one.
        controller.set_target(&stored, 0.0).map_err(config_error)?;
        let data = ScenarioData { initial, target, target_rate: rate };
        Ok(Self::with(controller, Some(data)))
    }

    /// From URDF and overlay text and a `[controller]` table's text.
    pub fn from_urdf(urdf: &str, overlay: Option<&str>, controller_toml: &str) -> Creation {
        let controller = controller_from_urdf(urdf, overlay, controller_toml)?;
        Ok(Self::with(controller, None))
    }

    fn with(controller: Controller, scenario: Option<ScenarioData>) -> Self {
        let model = controller.model();
        let (n, m) = (model.arm_dof(), model.base_dof());
        let task = controller.task();
        let dims =
            Dims { arm_dof: n, base_dof: m, task_dim: task.dim(), target_len: task.target_len() };
        Self {
            dims,
            last_tau: vec![0.0; n],
            joint_names: model.joints()[m..]
                .iter()
                .map(|j| std::ffi::CString::new(j.name.replace('\0', "?")).expect("no NUL left"))
                .collect(),
            stop_gravity: vec![0.0; n],
            stop_elapsed: 0.0,
            stop_from: vec![0.0; n],
            stopping: false,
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

    /// One cycle of the stop path, which needs nothing of the controller and so works on a
    /// poisoned handle: from the last torque written, a linear ramp over `STOP_RAMP_TIME` to
    /// the last good cycle's gravity compensation (as sent), then that held. `dt` (s; not
    /// finite and positive: 1 ms). `false` for a `tau` of the wrong length (unwritten).
    pub fn stop_step(&mut self, _dt: f64, tau: &mut [f64]) -> bool {
        if tau.len() != self.last_tau.len() {
            return false;
        }
        if !self.stopping {
            self.stopping = true;
            self.stop_elapsed = 0.0;
            self.stop_from.copy_from_slice(&self.last_tau);
        }
        // Per command, as the rate limit: one control period a call, whatever the measured
        // period (a late call may not jump further than an on-time one).
        let settings = self.controller.settings();
        let period = settings.control_period;
        self.stop_elapsed += period;
        let s = (self.stop_elapsed / STOP_RAMP_TIME).min(1.0);
        let rate = settings.torque_rate_limits.as_deref();
        for i in 0..tau.len() {
            let mut t = (1.0 - s) * self.stop_from[i] + s * self.stop_gravity[i];
            if let Some(rate) = rate {
                let (last, step) = (self.last_tau[i], rate[i] * period);
                t = t.clamp(last - step, last + step);
            }
            tau[i] = t;
        }
        self.last_tau.copy_from_slice(tau);
        true
    }

    /// Writes the last torque written to a caller into `tau` (when the lengths match).
    pub fn write_last_torque(&self, tau: &mut [f64]) {
        if tau.len() == self.last_tau.len() {
            tau.copy_from_slice(&self.last_tau);
        }
    }

    /// Records a null-pointer error.
    pub fn fail_null(&mut self, message: impl Display) -> FlexbaseStatus {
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
        null: Option<&str>,
    ) -> (FlexbaseStatus, FlexbaseStepInfo) {
        self.resume_after_stop();
        let result = self.controller.step_into(dt, theta, theta_dot, target, base, tau);
        let action = match &result {
            Ok(info) => info.fault_action,
            Err(e) => e.info.fault_action,
        };
        let (status, info) = self.finish_step(result, tau);
        match null {
            // A null θ or θ̇ (stepped as an empty one): the status names the argument.
            Some(which) => {
                let message = format_args!(
                    "{which} with a non-zero length (fault action: {})",
                    action.name()
                );
                (self.fail_null(message), info)
            }
            None => (status, info),
        }
    }

    /// After the stop path wrote the robot's commands, the next step is rate-limited from
    /// the last of them.
    #[inline]
    fn resume_after_stop(&mut self) {
        if self.stopping {
            let _ = self.controller.set_previous_command(&self.last_tau);
        }
    }

    /// A cycle without a sample: the fault policy (its `NoSample` error is the expected
    /// outcome, `Ok` in C).
    pub fn step_without_sample(
        &mut self,
        dt: f64,
        tau: &mut [f64],
    ) -> (FlexbaseStatus, FlexbaseStepInfo) {
        self.resume_after_stop();
        let result = match self.controller.step_without_sample(dt, tau) {
            Err(StepError { error: ControlError::NoSample, info }) => Ok(info),
            other => other,
        };
        self.finish_step(result, tau)
    }

    fn finish_step(
        &mut self,
        result: Result<StepInfo, StepError>,
        tau: &[f64],
    ) -> (FlexbaseStatus, FlexbaseStepInfo) {
        self.stopping = false;
        match result {
            Ok(info) => {
                self.last_tau.copy_from_slice(tau);
                self.record_stop_gravity();
                self.error.clear();
                (FlexbaseStatus::Ok, step_info(&info))
            }
            Err(StepError { error, info }) => {
                let tau_written =
                    !matches!(error, ControlError::WrongLength { input: "tau_out", .. });
                if tau_written {
                    self.last_tau.copy_from_slice(tau);
                }
                if law_ran(info.fault_action) {
                    // A graded fault: the law ran, its gravity compensation is current.
                    self.record_stop_gravity();
                }
                let status = match error {
                    ControlError::WrongLength { .. } => FlexbaseStatus::WrongLength,
                    ControlError::NonFiniteInput { .. } => FlexbaseStatus::NonFiniteInput,
                    ControlError::MissingBaseDeflection => FlexbaseStatus::MissingBaseDeflection,
                    ControlError::NonFiniteOutput => FlexbaseStatus::NonFiniteOutput,
                    ControlError::NoTarget => FlexbaseStatus::NoTarget,
                    ControlError::NotUnitQuaternion { .. }
                    | ControlError::TargetOutOfRange { .. }
                    | ControlError::InvalidTarget => FlexbaseStatus::InvalidTarget,
                    ControlError::InvalidPeriod { .. } => FlexbaseStatus::InvalidPeriod,
                    _ => FlexbaseStatus::Fault,
                };
                self.error
                    .set(format_args!("{error} (fault policy: {})", info.fault_action.name()));
                (status, step_info(&info))
            }
        }
    }

    /// The gravity compensation of a good cycle, as sent, for the stop path.
    #[inline]
    fn record_stop_gravity(&mut self) {
        let o = self.controller.output();
        for i in 0..self.stop_gravity.len() {
            self.stop_gravity[i] = o.tau_gravity[i] - o.tau_fixed_base_gravity[i];
        }
    }

    /// Sets the stored target.
    pub fn set_target(&mut self, target: &[f64], blend_time: f64) -> FlexbaseStatus {
        let result = self.controller.set_target(target, blend_time);
        self.input_result(result)
    }

    /// The status of a setter's input check: a wrong length, else a non-finite input.
    fn input_result(&mut self, result: Result<(), ControlError>) -> FlexbaseStatus {
        match result {
            Ok(()) => self.ok(),
            Err(e) => {
                let status = match e {
                    // A setter's value out of range, as the gain setters report theirs.
                    ControlError::InvalidBlendTime { .. } => FlexbaseStatus::InvalidGain,
                    ControlError::WrongLength { .. } => FlexbaseStatus::WrongLength,
                    ControlError::Streaming | ControlError::FixedBaseGravityUnused => {
                        FlexbaseStatus::Unsupported
                    }
                    ControlError::NotUnitQuaternion { .. }
                    | ControlError::TargetOutOfRange { .. }
                    | ControlError::InvalidTarget => FlexbaseStatus::InvalidTarget,
                    ControlError::NonFiniteOutput => FlexbaseStatus::NonFiniteOutput,
                    ControlError::NoTarget => FlexbaseStatus::NoTarget,
                    // The configuration cannot meet its period (activate).
                    ControlError::WorstCaseTooSlow { .. } => FlexbaseStatus::InvalidConfig,
                    ControlError::MissingBaseDeflection => FlexbaseStatus::MissingBaseDeflection,
                    _ => FlexbaseStatus::NonFiniteInput,
                };
                self.fail(status, e)
            }
        }
    }

    /// Takes over the arm at `theta` ([`flexbase::controller::Controller::activate`]).
    pub fn activate(&mut self, theta: &[f64], previous: Option<&[f64]>) -> FlexbaseStatus {
        let result = self.controller.activate(theta, previous);
        if result.is_ok() {
            // The stop path's gravity: the law at rest at θ.
            self.record_stop_gravity();
            self.stopping = false;
        }
        self.input_result(result)
    }

    /// Stores the target at rest at `theta`, allocation-free
    /// ([`flexbase::controller::Controller::set_target_at_rest`]).
    pub fn set_target_at_rest(&mut self, theta: &[f64]) -> FlexbaseStatus {
        let result = self.controller.set_target_at_rest(theta);
        self.input_result(result)
    }

    /// The firmware's fixed-base gravity for the next step.
    pub fn set_fixed_base_gravity(&mut self, gravity: &[f64]) -> FlexbaseStatus {
        let result = self.controller.set_fixed_base_gravity(gravity);
        self.input_result(result)
    }

    /// Sets the target's rate and acceleration (the feed-forward's input).
    pub fn set_target_rate(
        &mut self,
        rate: &[f64],
        acceleration: Option<&[f64]>,
    ) -> FlexbaseStatus {
        let result = self.controller.set_target_rate(rate, acceleration);
        self.input_result(result)
    }

    /// Sets K_d.
    pub fn set_task_stiffness(&mut self, stiffness: &[f64], blend_time: f64) -> FlexbaseStatus {
        let result = self.controller.set_task_stiffness(stiffness, blend_time);
        self.config_result(result)
    }

    /// Sets D_d.
    pub fn set_task_damping(&mut self, damping: &[f64], blend_time: f64) -> FlexbaseStatus {
        let result = self.controller.set_task_damping(damping, blend_time);
        self.config_result(result)
    }

    /// Sets the null-space potential.
    pub fn set_nullspace(
        &mut self,
        stiffness: &[f64],
        damping: &[f64],
        posture: &[f64],
        blend_time: f64,
    ) -> FlexbaseStatus {
        let result = self.controller.set_nullspace(stiffness, damping, posture, blend_time);
        self.config_result(result)
    }

    /// Sets the null-space projection (`projection`: a [`crate::FlexbaseNullSpaceProjection`]
    /// value) and its regularisation threshold.
    pub fn set_nullspace_projection(&mut self, projection: u32, threshold: f64) -> FlexbaseStatus {
        use flexbase::controller::NullSpaceProjection as P;
        let projection = match projection {
            0 => P::Unprojected,
            1 => P::Static,
            2 => P::DynamicallyConsistent,
            other => {
                return self.fail(
                    FlexbaseStatus::InvalidGain,
                    format_args!(
                        "nullspace projection {other} is not FLEXBASE_NULL_SPACE_PROJECTION_UNPROJECTED \
                         (0), _STATIC (1) or _DYNAMICALLY_CONSISTENT (2)"
                    ),
                );
            }
        };
        let result = self.controller.set_nullspace_projection(projection, threshold);
        self.config_result(result)
    }

    fn config_result(&mut self, result: Result<(), ControllerConfigError>) -> FlexbaseStatus {
        match result {
            Ok(()) => self.ok(),
            Err(e) => {
                let status = match e {
                    ControllerConfigError::WrongSize { .. }
                    | ControllerConfigError::WrongLimitLength { .. } => FlexbaseStatus::WrongLength,
                    _ => FlexbaseStatus::InvalidGain,
                };
                self.fail(status, e)
            }
        }
    }

    fn ok(&mut self) -> FlexbaseStatus {
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// Starts streaming targets (set-up; allocates): the sender, or the status with the
    /// message set.
    pub fn target_stream(
        &mut self,
        settings: flexbase::controller::StreamSettings,
    ) -> Result<flexbase::controller::TargetStream, FlexbaseStatus> {
        match self.controller.target_stream(settings) {
            Ok(stream) => {
                self.error.clear();
                Ok(stream)
            }
            Err(e) => Err(self.fail(FlexbaseStatus::InvalidGain, e)),
        }
    }

    /// The stream's status of the last step, if streaming.
    pub fn stream_status(&self) -> Option<flexbase::controller::StreamStatus> {
        self.controller.stream_status()
    }

    /// `FLEXBASE_STATUS_UNSUPPORTED` with `message`.
    pub fn fail_unsupported(&mut self, message: &str) -> FlexbaseStatus {
        self.fail(FlexbaseStatus::Unsupported, message)
    }

    /// Forgets the dynamic state.
    pub fn reset(&mut self) {
        self.controller.reset();
        self.error.clear();
    }

    /// `theta` (n, finite) and `target_out` (target_len) for the two target seeds.
    fn check_posture_and_target_out(
        &mut self,
        theta: &[f64],
        out: &[f64],
    ) -> Result<(), FlexbaseStatus> {
        let d = self.dims;
        self.check_len("theta", theta.len(), d.arm_dof)
            .and_then(|_| self.check_len("target_out", out.len(), d.target_len))?;
        if theta.iter().any(|v| !v.is_finite()) {
            return Err(self.fail(FlexbaseStatus::NonFiniteInput, "theta is not finite"));
        }
        Ok(())
    }

    /// The zero-error target at `theta` (allocates).
    pub fn target_at(&mut self, theta: &[f64], out: &mut [f64]) -> FlexbaseStatus {
        if let Err(s) = self.check_posture_and_target_out(theta, out) {
            return s;
        }
        let target = self.controller.target_at(&DVector::from_column_slice(theta));
        out.copy_from_slice(&target);
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// The target that holds the arm where it is at rest: the tool pose at the estimated
    /// deflection, `f(x̄_b, θ)`, iterated to the fixed point `t = f(x̄_b(θ, t), θ)` (with
    /// zero task error the estimate is the sag under gravity alone;
    /// `Controller::set_target_at_rest`). Allocates (a copy of the stored target); keeps
    /// the stored target (or stores the result when there was none).
    pub fn target_at_rest(&mut self, theta: &[f64], out: &mut [f64]) -> FlexbaseStatus {
        if let Err(s) = self.check_posture_and_target_out(theta, out) {
            return s;
        }
        // The library's fixed point (`set_target_at_rest`), read back; the stored target as
        // it was (without one, the result stays: what a caller seeds with).
        let stored = self.controller.stored_target().map(<[f64]>::to_vec);
        if let Err(e) = self.controller.set_target_at_rest(theta) {
            return self.input_result(Err(e));
        }
        out.copy_from_slice(self.controller.stored_target().expect("just stored"));
        if let Some(stored) = stored {
            let _ = self.controller.set_target(&stored, 0.0);
        }
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// One vector of the last step's output ([`crate::FlexbaseOutputVector`] as `which`).
    pub fn output_vector(&mut self, which: u32, out: &mut [f64]) -> FlexbaseStatus {
        let d = self.dims;
        let o = self.controller.output();
        let source: &[f64] = match which {
            0 => o.tau.as_slice(),
            1 => o.tau_gravity.as_slice(),
            2 => o.tau_stiffness.as_slice(),
            3 => o.tau_damping.as_slice(),
            4 => o.tau_nullspace.as_slice(),
            5 => o.tau_feedforward.as_slice(),
            6 => o.tau_fixed_base_gravity.as_slice(),
            7 => o.base_estimate.as_slice(),
            8 => o.task_error.as_slice(),
            9 => {
                if let Err(s) = self.check_len("out", out.len(), d.target_len) {
                    return s;
                }
                self.controller.tool_pose_at_estimate(out);
                self.error.clear();
                return FlexbaseStatus::Ok;
            }
            _ => {
                return self.fail(
                    FlexbaseStatus::Unsupported,
                    format_args!("which = {which} is no FlexbaseOutputVector (0 to 9)"),
                )
            }
        };
        let expected = source.len();
        if out.len() != expected {
            return self.fail(
                FlexbaseStatus::WrongLength,
                format_args!("out has {} entries, output vector {which} has {expected}", out.len()),
            );
        }
        out.copy_from_slice(source);
        self.error.clear();
        FlexbaseStatus::Ok
    }

    /// The name of arm joint `index` as a C string owned by the handle, or null.
    pub fn joint_name(&self, index: usize) -> *const c_char {
        self.joint_names.get(index).map_or(std::ptr::null(), |n| n.as_ptr())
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

fn step_info(i: &StepInfo) -> FlexbaseStepInfo {
    FlexbaseStepInfo {
        fault_action: fault_action(i.fault_action) as u8,
        fault_cycles: i.fault_cycles,
        overrun: i.overrun,
        estimate_status: estimate_status(i.status) as u8,
        iterations: i.iterations.min(u32::MAX as usize) as u32,
        converged: i.converged,
        saturated: i.saturated,
        fallback_weight: i.fallback_weight,
        in_fallback: i.in_fallback,
        blending: i.blending,
        target_near_half_turn: i.target_near_half_turn,
        target_normalised: i.target_normalised,
    }
}

/// Whether the law ran in a step with this fault action (good or graded).
fn law_ran(a: FaultAction) -> bool {
    matches!(
        a,
        FaultAction::None
            | FaultAction::Recovering
            | FaultAction::TargetRejected
            | FaultAction::RateFromPosition
    )
}

fn fault_action(a: FaultAction) -> FlexbaseFaultAction {
    match a {
        FaultAction::None => FlexbaseFaultAction::None,
        FaultAction::Hold => FlexbaseFaultAction::Hold,
        FaultAction::RampToGravity => FlexbaseFaultAction::RampToGravity,
        FaultAction::Gravity => FlexbaseFaultAction::Gravity,
        FaultAction::Zero => FlexbaseFaultAction::Zero,
        FaultAction::Recovering => FlexbaseFaultAction::Recovering,
        FaultAction::TargetRejected => FlexbaseFaultAction::TargetRejected,
        FaultAction::RateFromPosition => FlexbaseFaultAction::RateFromPosition,
    }
}

fn estimate_status(s: EstimateStatus) -> FlexbaseEstimateStatus {
    match s {
        EstimateStatus::Converged => FlexbaseEstimateStatus::Converged,
        EstimateStatus::IterationLimit => FlexbaseEstimateStatus::IterationLimit,
        EstimateStatus::NotContracting => FlexbaseEstimateStatus::NotContracting,
        EstimateStatus::NonFinite => FlexbaseEstimateStatus::NonFinite,
        EstimateStatus::NotEstimated => FlexbaseEstimateStatus::NotEstimated,
    }
}
