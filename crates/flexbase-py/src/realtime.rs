//! The real-time step from Python: `Controller.step_realtime` and
//! `Controller.step_without_sample` return a `RealtimeStep`, the torque as sent (in the
//! controller's torque-output convention, after the limits) with what the step did.
//!
//! Unlike `Controller.step`, these never raise for a bad sample: as on the robot, a cycle
//! always yields a torque to send (never NaN), and `RealtimeStep.error` says what was wrong.

use flexbase::controller::{
    ControlError, Controller, FaultPolicy, StepError, StepInfo, TorqueOutput,
};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;

/// One real-time cycle: the command sent and what the step did.
#[pyclass(name = "RealtimeStep", module = "flexbase", frozen)]
pub struct PyRealtimeStep {
    /// The torque to send (n; N·m, N), in the controller's torque-output convention.
    pub(crate) tau: Vec<f64>,
    pub(crate) info: StepInfo,
    /// Why the sample was not fully usable, or `None`.
    pub(crate) error: Option<String>,
    /// The error's kind (`wrong_length`, `non_finite_input`, …) or `None`.
    pub(crate) error_kind: Option<&'static str>,
}

/// A short snake-case name of a step error.
pub fn error_kind(e: &ControlError) -> &'static str {
    match e {
        ControlError::WrongLength { .. } => "wrong_length",
        ControlError::NonFiniteInput { .. } => "non_finite_input",
        ControlError::NotUnitQuaternion { .. } => "not_unit_quaternion",
        ControlError::InvalidTarget => "invalid_target",
        ControlError::TargetOutOfRange { .. } => "target_out_of_range",
        ControlError::InvalidPeriod { .. } => "invalid_period",
        ControlError::MissingBaseDeflection => "missing_base_deflection",
        ControlError::NonFiniteOutput => "non_finite_output",
        ControlError::NoSample => "no_sample",
        ControlError::NoTarget => "no_target",
        ControlError::Streaming => "streaming",
        ControlError::FixedBaseGravityUnused => "fixed_base_gravity_unused",
        ControlError::WorstCaseTooSlow { .. } => "worst_case_too_slow",
        ControlError::InvalidBlendTime { .. } => "invalid_blend_time",
        _ => "other",
    }
}

impl PyRealtimeStep {
    /// From the result of a library step and the torque it wrote.
    pub fn from_result(result: Result<StepInfo, StepError>, tau: &[f64]) -> Self {
        match result {
            Ok(info) => Self { tau: tau.to_vec(), info, error: None, error_kind: None },
            Err(StepError { error, info }) => Self {
                tau: tau.to_vec(),
                info,
                error: Some(error.to_string()),
                error_kind: Some(error_kind(&error)),
            },
        }
    }
}

#[pymethods]
impl PyRealtimeStep {
    /// The torque to send (n,) (N·m, N), in the controller's torque-output convention,
    /// after the rate and magnitude limits; never NaN.
    #[getter]
    fn tau<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.tau)
    }
    /// Whether the sample was fully usable (`error` is `None`).
    #[getter]
    fn ok(&self) -> bool {
        self.error.is_none()
    }
    /// Why the sample was not fully usable (the library's message), or `None`.
    #[getter]
    fn error(&self) -> Option<String> {
        self.error.clone()
    }
    /// The error's kind: `wrong_length`, `non_finite_input`, `not_unit_quaternion`,
    /// `invalid_target`, `invalid_period`, `missing_base_deflection`, `non_finite_output`,
    /// `no_sample`, `no_target`, or `None`.
    #[getter]
    fn error_kind(&self) -> Option<&'static str> {
        self.error_kind
    }
    /// What was commanded: `none` (the law), `hold`, `ramp_to_gravity`, `gravity`, `zero`,
    /// `recovering`, `target_rejected` (the law on the stored target), `rate_from_position`
    /// (the law with θ̇ differenced from θ).
    #[getter]
    fn fault_action(&self) -> &'static str {
        self.info.fault_action.name()
    }
    /// Consecutive faulty cycles, this one included (0 for a good one).
    #[getter]
    fn fault_cycles(&self) -> u32 {
        self.info.fault_cycles
    }
    /// The period overran `overrun_factor · control_period` (or was not a period).
    #[getter]
    fn overrun(&self) -> bool {
        self.info.overrun
    }
    /// The estimate's status (`converged`, `iteration_limit`, `not_contracting`,
    /// `non_finite`, `not_estimated`).
    #[getter]
    fn status(&self) -> &'static str {
        self.info.status.name()
    }
    /// Estimate iterations run.
    #[getter]
    fn iterations(&self) -> usize {
        self.info.iterations
    }
    /// Whether the estimate met its tolerance.
    #[getter]
    fn converged(&self) -> bool {
        self.info.converged
    }
    /// A rate or magnitude limit changed the command.
    #[getter]
    fn saturated(&self) -> bool {
        self.info.saturated
    }
    /// The continuous fall-back's weight (0: the paper's law; 1: the law at x̄ = 0).
    #[getter]
    fn fallback_weight(&self) -> f64 {
        self.info.fallback_weight
    }
    /// In fall-back from a non-contracting estimate.
    #[getter]
    fn in_fallback(&self) -> bool {
        self.info.in_fallback
    }
    /// A gain or target blend is in progress.
    #[getter]
    fn blending(&self) -> bool {
        self.info.blending
    }
    /// The pose task's rotation error exceeds 170°.
    #[getter]
    fn target_near_half_turn(&self) -> bool {
        self.info.target_near_half_turn
    }
    /// The target's quaternion was within 1e-3 of unit norm and was normalised.
    #[getter]
    fn target_normalised(&self) -> bool {
        self.info.target_normalised
    }
    /// Everything as a dict (for logs and JSON).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("tau", self.tau.clone())?;
        d.set_item("ok", self.error.is_none())?;
        d.set_item("error", self.error.clone())?;
        d.set_item("error_kind", self.error_kind)?;
        d.set_item("fault_action", self.info.fault_action.name())?;
        d.set_item("fault_cycles", self.info.fault_cycles)?;
        d.set_item("overrun", self.info.overrun)?;
        d.set_item("status", self.info.status.name())?;
        d.set_item("iterations", self.info.iterations)?;
        d.set_item("converged", self.info.converged)?;
        d.set_item("saturated", self.info.saturated)?;
        d.set_item("fallback_weight", self.info.fallback_weight)?;
        d.set_item("in_fallback", self.info.in_fallback)?;
        d.set_item("blending", self.info.blending)?;
        d.set_item("target_near_half_turn", self.info.target_near_half_turn)?;
        d.set_item("target_normalised", self.info.target_normalised)?;
        Ok(d)
    }
    fn __repr__(&self) -> String {
        format!(
            "RealtimeStep(fault_action='{}', error={}, tau={:?})",
            self.info.fault_action.name(),
            self.error.as_deref().map_or_else(|| "None".into(), |e| format!("{e:?}")),
            self.tau
        )
    }
}

/// Applies the real-time keyword overrides of `Controller(...)` to `settings`.
pub fn realtime_overrides(
    settings: &mut flexbase::controller::ControllerSettings,
    torque_output: Option<&str>,
    fault_policy: Option<&str>,
    torque_rate_limits: Option<Vec<f64>>,
    torque_limits: Option<Vec<f64>>,
    control_period: Option<f64>,
) -> PyResult<()> {
    if let Some(t) = torque_output {
        settings.torque_output = match t {
            "total" => TorqueOutput::Total,
            "without_fixed_base_gravity" => TorqueOutput::WithoutFixedBaseGravity,
            other => {
                return Err(errors::value(format!(
                    "torque_output: `{other}` is not `total` or `without_fixed_base_gravity`"
                )))
            }
        };
    }
    if let Some(p) = fault_policy {
        settings.fault_policy = match p {
            "hold_then_gravity" => FaultPolicy::default(),
            "zero" => FaultPolicy::Zero,
            other => {
                return Err(errors::value(format!(
                    "fault_policy: `{other}` is not `hold_then_gravity` or `zero`"
                )))
            }
        };
    }
    if let Some(r) = torque_rate_limits {
        settings.torque_rate_limits = Some(r);
    }
    if let Some(l) = torque_limits {
        settings.torque_limits = Some(l);
    }
    if let Some(p) = control_period {
        settings.control_period = p;
    }
    Ok(())
}

/// The torque-output convention's name.
pub fn torque_output_name(c: &Controller) -> &'static str {
    match c.settings().torque_output {
        TorqueOutput::WithoutFixedBaseGravity => "without_fixed_base_gravity",
        _ => "total",
    }
}
