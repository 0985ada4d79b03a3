//! `Controller`: the paper's compliance controller, one step at a time from Python, with
//! its output (`StepResult`) and the estimate's diagnostics (`Diagnostics`).

use std::time::Instant;

use flexbase::controller::{
    BasePass, ControlError, ControlOutput, Controller, EstimatorDiagnostics, Iterations,
    NullSpaceProjection, TargetFeedforward, TaskPotential, Variant,
};
use nalgebra::DVector;
use numpy::{PyArray1, PyArray2};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::convert::{self, VectorArg};
use crate::errors;
use crate::model::PyModel;
use crate::scenario::{controller_with, load_arg, settings_with, PyScenario};

/// The compliance controller of Ott et al. (2006): each step it sees the arm angles θ (rad)
/// and rates θ̇ (rad/s), estimates the base deflection x̄_b(θ) with N iterations of the
/// contraction (8) from 0, and commands
/// `τ = g_m(x̄, θ) − (∂V_c/∂θ)ᵀ(x̄, θ) − J_mᵀ D_d J_m θ̇` (N·m, N).
///
/// `Controller(scenario="paper", *, variant=None, iterations=None, tolerance=None,
/// max_iterations=None, warm_start=None)` takes the controller of a `Scenario` (or a
/// scenario name or `.toml` path), with optional overrides. Its default target is the
/// scenario's initial target (the tool pose at the initial posture with x_b = 0).
#[pyclass(name = "Controller", module = "flexbase")]
pub struct PyController {
    inner: Controller,
    default_target: Vec<f64>,
    // Input buffers, sized once: a step from numpy copies into them without allocating.
    theta: DVector<f64>,
    theta_dot: DVector<f64>,
    base: DVector<f64>,
    target: Vec<f64>,
    /// The real-time step's torque (n).
    tau: Vec<f64>,
}

/// The output of one control step. Arrays are new copies on every attribute access.
#[pyclass(name = "StepResult", module = "flexbase", frozen)]
pub struct PyStepResult {
    output: ControlOutput,
    variant: Variant,
    estimator: flexbase::controller::Estimator,
    base_pass: BasePass,
    /// The null-space term's projection, `None` without a null-space term.
    nullspace_projection: Option<NullSpaceProjection>,
    /// The moving target's feed-forward.
    feedforward: TargetFeedforward,
}

/// The base estimate's diagnostics of one control step.
#[pyclass(name = "Diagnostics", module = "flexbase", frozen)]
#[derive(Clone)]
pub struct PyDiagnostics {
    inner: EstimatorDiagnostics,
    variant: Variant,
}

fn py_bool(b: bool) -> &'static str {
    if b {
        "True"
    } else {
        "False"
    }
}

fn py_option(x: Option<f64>) -> String {
    x.map_or_else(|| "None".to_string(), |v| format!("{v}"))
}

fn control_error(e: ControlError) -> PyErr {
    match e {
        ControlError::NonFiniteOutput => errors::run(format!("control step: {e}")),
        other => errors::input("control step", other),
    }
}

impl PyController {
    /// Wraps a library controller with `default_target`.
    pub fn wrap(inner: Controller, default_target: Vec<f64>) -> Self {
        let (m, n) = (inner.model().base_dof(), inner.model().arm_dof());
        let tl = inner.task().target_len();
        Self {
            inner,
            default_target,
            theta: DVector::zeros(n),
            theta_dot: DVector::zeros(n),
            base: DVector::zeros(m),
            target: vec![0.0; tl],
            tau: vec![0.0; n],
        }
    }

    /// Copies the inputs into the buffers and steps; a wrong length is passed through as a
    /// fresh vector so that the library names it.
    fn step_inner(
        &mut self,
        theta: &VectorArg<'_>,
        theta_dot: Option<&VectorArg<'_>>,
        target: Option<&VectorArg<'_>>,
        base_deflection: Option<&VectorArg<'_>>,
    ) -> PyResult<&ControlOutput> {
        let theta_other = convert::copy_into(theta, &mut self.theta);
        let theta_dot_other = match theta_dot {
            Some(v) => convert::copy_into(v, &mut self.theta_dot),
            None => {
                self.theta_dot.fill(0.0);
                None
            }
        };
        let base_other = match base_deflection {
            Some(v) => convert::copy_into(v, &mut self.base),
            None => {
                self.base.fill(0.0);
                None
            }
        };
        let target_other = match target {
            Some(t) => {
                let a = t.as_array();
                if a.len() == self.target.len() {
                    for (o, v) in self.target.iter_mut().zip(a.iter()) {
                        *o = *v;
                    }
                    None
                } else {
                    Some(a.iter().copied().collect::<Vec<f64>>())
                }
            }
            None => {
                self.target.copy_from_slice(&self.default_target);
                None
            }
        };
        let ideal_without_base =
            base_deflection.is_none() && self.inner.settings().variant == Variant::Ideal;
        let base =
            if ideal_without_base { None } else { Some(base_other.as_ref().unwrap_or(&self.base)) };
        self.inner
            .step(
                theta_other.as_ref().unwrap_or(&self.theta),
                theta_dot_other.as_ref().unwrap_or(&self.theta_dot),
                target_other.as_deref().unwrap_or(&self.target),
                base,
            )
            .map_err(control_error)
    }
}

#[pymethods]
impl PyController {
    #[new]
    #[pyo3(signature = (scenario=None, *, variant=None, iterations=None, tolerance=None,
        max_iterations=None, warm_start=None, torque_output=None, fault_policy=None,
        torque_rate_limits=None, torque_limits=None, control_period=None))]
    fn new(
        scenario: Option<&Bound<'_, PyAny>>,
        variant: Option<&str>,
        iterations: Option<usize>,
        tolerance: Option<f64>,
        max_iterations: Option<usize>,
        warm_start: Option<bool>,
        torque_output: Option<&str>,
        fault_policy: Option<&str>,
        torque_rate_limits: Option<Vec<f64>>,
        torque_limits: Option<Vec<f64>>,
        control_period: Option<f64>,
    ) -> PyResult<Self> {
        let s: PyScenario = match scenario {
            None => load_arg("paper")?,
            Some(obj) => {
                if let Ok(s) = obj.cast::<PyScenario>() {
                    s.get().clone()
                } else {
                    let path: std::path::PathBuf = obj.extract().map_err(|_| {
                        pyo3::exceptions::PyTypeError::new_err(
                            "scenario must be a Scenario, a built-in scenario name or a path",
                        )
                    })?;
                    load_arg(&path.to_string_lossy())?
                }
            }
        };
        let c = &s.inner.controller;
        let mut settings = settings_with(
            c.settings(),
            variant,
            iterations,
            tolerance,
            max_iterations,
            warm_start,
        )?;
        crate::realtime::realtime_overrides(
            &mut settings,
            torque_output,
            fault_policy,
            torque_rate_limits,
            torque_limits,
            control_period,
        )?;
        let inner = controller_with(c, settings)?;
        Ok(Self::wrap(inner, s.inner.inputs.target.offset.clone()))
    }

    /// One control step. `theta` (n,) arm angles (rad, m); `theta_dot` (n,) rates (rad/s,
    /// m/s; default zeros); `target` in task coordinates (planar: x m, y m, angle rad;
    /// pose: x, y, z m, qw, qx, qy, qz; position: x, y, z m; default `default_target`);
    /// `base_deflection` (m,) the true x_b (rad, m), used only by the ideal variant.
    ///
    /// Raises `ValueError` for a wrong length or a non-finite input (with the library's
    /// message), `RunError` if the law produced a non-finite torque.
    #[pyo3(signature = (theta, theta_dot=None, target=None, base_deflection=None))]
    fn step(
        &mut self,
        theta: VectorArg<'_>,
        theta_dot: Option<VectorArg<'_>>,
        target: Option<VectorArg<'_>>,
        base_deflection: Option<VectorArg<'_>>,
    ) -> PyResult<PyStepResult> {
        let variant = self.inner.settings().variant;
        let estimator = self.inner.settings().estimator;
        let base_pass = self.inner.base_pass();
        let nullspace_projection = self.inner.settings().nullspace.as_ref().map(|ns| ns.projection);
        let feedforward = self.inner.settings().feedforward;
        let out =
            self.step_inner(&theta, theta_dot.as_ref(), target.as_ref(), base_deflection.as_ref())?;
        Ok(PyStepResult {
            output: out.clone(),
            variant,
            estimator,
            base_pass,
            nullspace_projection,
            feedforward,
        })
    }

    /// One real-time cycle, as on the robot (`Controller::step_into` of the library): the
    /// law at the sample, graded by what is valid, the fault policy when nothing is, and
    /// the rate and magnitude limits on every command. `dt` (s) is the measured period;
    /// `theta`, `theta_dot` (n,) the arm's angles and rates; `target` (task coordinates)
    /// replaces the stored target (`None`: the stored one, see `set_target`); a bad target
    /// keeps the stored one. `fixed_base_gravity` (n,) is the firmware's own gravity vector
    /// for this step (with `torque_output="without_fixed_base_gravity"`, so that the two
    /// cancel exactly). Never raises for a bad sample: the returned `RealtimeStep.tau` is
    /// always the command to send, and `.error` says what was wrong.
    ///
    /// Raises `ValueError` only for a `fixed_base_gravity` that cannot be used.
    #[pyo3(signature = (dt, theta, theta_dot=None, target=None, base_deflection=None, *,
        fixed_base_gravity=None))]
    fn step_realtime(
        &mut self,
        dt: f64,
        theta: VectorArg<'_>,
        theta_dot: Option<VectorArg<'_>>,
        target: Option<VectorArg<'_>>,
        base_deflection: Option<VectorArg<'_>>,
        fixed_base_gravity: Option<VectorArg<'_>>,
    ) -> PyResult<crate::realtime::PyRealtimeStep> {
        if let Some(g) = fixed_base_gravity {
            let g = convert::to_vec(&g);
            self.inner.set_fixed_base_gravity(&g).map_err(control_error)?;
        }
        // Into the input buffers, as `step` (a wrong length passes through as a fresh vector,
        // so that the library grades and names it).
        let theta_other = convert::copy_into(&theta, &mut self.theta);
        let theta_dot_other = match &theta_dot {
            Some(v) => convert::copy_into(v, &mut self.theta_dot),
            None => {
                self.theta_dot.fill(0.0);
                None
            }
        };
        let base_other =
            base_deflection.as_ref().and_then(|v| convert::copy_into(v, &mut self.base));
        let target_other = target.as_ref().and_then(|t| {
            let a = t.as_array();
            if a.len() == self.target.len() {
                self.target.iter_mut().zip(a.iter()).for_each(|(o, v)| *o = *v);
                None
            } else {
                Some(a.iter().copied().collect::<Vec<f64>>())
            }
        });
        let Self { inner, theta: th, theta_dot: thd, base: b, target: tg, tau, .. } = self;
        let target = target.is_some().then(|| target_other.as_deref().unwrap_or(tg));
        let base = base_deflection.is_some().then(|| base_other.as_ref().unwrap_or(b).as_slice());
        let result = inner.step_into(
            dt,
            theta_other.as_ref().unwrap_or(th).as_slice(),
            theta_dot_other.as_ref().unwrap_or(thd).as_slice(),
            target,
            base,
            tau,
        );
        Ok(crate::realtime::PyRealtimeStep::from_result(result, tau))
    }

    /// A real-time cycle without a fresh sample (a lost or stale one): the fault policy's
    /// command, limited. `dt` (s) as in `step_realtime`.
    fn step_without_sample(&mut self, dt: f64) -> crate::realtime::PyRealtimeStep {
        let result = self.inner.step_without_sample(dt, &mut self.tau);
        crate::realtime::PyRealtimeStep::from_result(result, &self.tau)
    }

    /// Takes over the arm at angles `theta` (n,): resets, stores the target that holds the
    /// arm where it is at rest when none is stored, seeds the fault policy with the law at
    /// `theta`, and takes `previous_command` (n,; default zeros, where libfranka's torque
    /// control starts) as the last command sent, so the first one obeys the rate limit.
    ///
    /// Raises `ValueError` for a wrong length or a non-finite input.
    #[pyo3(signature = (theta, previous_command=None))]
    fn activate(
        &mut self,
        theta: VectorArg<'_>,
        previous_command: Option<VectorArg<'_>>,
    ) -> PyResult<()> {
        let theta = convert::to_vec(&theta);
        let previous = previous_command.map(|p| convert::to_vec(&p));
        self.inner.activate(&theta, previous.as_deref()).map_err(control_error)
    }

    /// Sets the stored target (task coordinates) that `step_realtime` without a target
    /// uses, reached over `blend_time` (s) by a smooth blend (0: at once). A quaternion within
    /// 1e-3 of unit norm is normalised.
    ///
    /// Raises `ValueError` for a bad target or blend time (nothing changes).
    #[pyo3(signature = (target, blend_time=0.0))]
    fn set_target(&mut self, target: VectorArg<'_>, blend_time: f64) -> PyResult<()> {
        let t = convert::to_vec(&target);
        self.inner.set_target(&t, blend_time).map_err(control_error)
    }

    /// Stores the target that holds the arm where it is at rest at angles `theta` (n,): the
    /// tool pose at the estimated base sag (`target_at` is the pose at zero deflection).
    /// Resets the dynamic state.
    fn set_target_at_rest(&mut self, theta: VectorArg<'_>) -> PyResult<()> {
        let t = convert::to_vec(&theta);
        self.inner.set_target_at_rest(&t).map_err(control_error)
    }

    /// The stored target (task coordinates), or `None` before any.
    #[getter]
    fn stored_target<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.stored_target().map(|t| convert::array1(py, t))
    }

    /// Sets the task stiffness K_d (r×r, SPD) over `blend_time` (s). Raises `ValueError`
    /// for a matrix that is not SPD or of the wrong size (nothing changes).
    #[pyo3(signature = (stiffness, blend_time=0.0))]
    fn set_task_stiffness(
        &mut self,
        stiffness: numpy::PyReadonlyArray2<'_, f64>,
        blend_time: f64,
    ) -> PyResult<()> {
        let k = column_major(&stiffness);
        self.inner
            .set_task_stiffness(&k, blend_time)
            .map_err(|e| errors::value(format!("set_task_stiffness: {e}")))
    }

    /// Sets the task damping D_d (r×r, symmetric PSD) over `blend_time` (s). Raises
    /// `ValueError` for a bad matrix (nothing changes).
    #[pyo3(signature = (damping, blend_time=0.0))]
    fn set_task_damping(
        &mut self,
        damping: numpy::PyReadonlyArray2<'_, f64>,
        blend_time: f64,
    ) -> PyResult<()> {
        let d = column_major(&damping);
        self.inner
            .set_task_damping(&d, blend_time)
            .map_err(|e| errors::value(format!("set_task_damping: {e}")))
    }

    /// The torque-output convention of `step_realtime`: `total`, or
    /// `without_fixed_base_gravity` (for firmware that adds the fixed-base gravity itself,
    /// as libfranka does).
    #[getter]
    fn torque_output(&self) -> &'static str {
        crate::realtime::torque_output_name(&self.inner)
    }

    /// The full output of the last step (law parts, base estimate, task error), as
    /// `StepResult`.
    fn last_output(&self) -> PyStepResult {
        let s = self.inner.settings();
        PyStepResult {
            output: self.inner.output().clone(),
            variant: s.variant,
            estimator: s.estimator,
            base_pass: self.inner.base_pass(),
            nullspace_projection: s.nullspace.as_ref().map(|ns| ns.projection),
            feedforward: s.feedforward,
        }
    }

    /// The commanded torques τ (n,) alone (N·m, N): `step(...).tau` without building the
    /// result object, for tight loops.
    #[pyo3(signature = (theta, theta_dot=None, target=None, base_deflection=None))]
    fn torque<'py>(
        &mut self,
        py: Python<'py>,
        theta: VectorArg<'py>,
        theta_dot: Option<VectorArg<'py>>,
        target: Option<VectorArg<'py>>,
        base_deflection: Option<VectorArg<'py>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let out =
            self.step_inner(&theta, theta_dot.as_ref(), target.as_ref(), base_deflection.as_ref())?;
        Ok(convert::vector(py, &out.tau))
    }

    /// Mean wall time (s) of one control step measured in Rust: `n` calls of the library's
    /// step with fixed inputs (as for `step`), after `warmup` calls (default `n // 10 + 1`),
    /// with the GIL released; no Python object is touched inside the loop. The reference
    /// for the Python overhead of `step` (time it from Python with `time.thread_time()` on
    /// a loaded machine).
    #[pyo3(signature = (n, theta, theta_dot=None, target=None, base_deflection=None, *,
        warmup=None))]
    fn benchmark_step(
        &mut self,
        py: Python<'_>,
        n: usize,
        theta: VectorArg<'_>,
        theta_dot: Option<VectorArg<'_>>,
        target: Option<VectorArg<'_>>,
        base_deflection: Option<VectorArg<'_>>,
        warmup: Option<usize>,
    ) -> PyResult<f64> {
        if n == 0 {
            return Err(errors::value("n must be at least 1"));
        }
        // Validate once (and fill the buffers).
        self.step_inner(&theta, theta_dot.as_ref(), target.as_ref(), base_deflection.as_ref())?;
        let ideal = self.inner.settings().variant == Variant::Ideal;
        let Self { inner, theta, theta_dot, base, target, .. } = self;
        py.detach(|| {
            let base = if ideal { Some(&*base) } else { None };
            let mut run = |k: usize| -> Result<(), ControlError> {
                for _ in 0..k {
                    let out = inner.step(theta, theta_dot, target, base)?;
                    std::hint::black_box(out.tau[0]);
                }
                Ok(())
            };
            run(warmup.unwrap_or(n / 10 + 1)).map_err(control_error)?;
            let start = Instant::now();
            run(n).map_err(control_error)?;
            Ok(start.elapsed().as_secs_f64() / n as f64)
        })
    }

    /// The target that has zero task error at arm angles `theta` (rad) with x_b = 0, in
    /// task coordinates.
    fn target_at<'py>(
        &mut self,
        py: Python<'py>,
        theta: VectorArg<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let theta = convert::to_vector(&theta);
        if theta.len() != self.inner.model().arm_dof() {
            return Err(errors::value(format!(
                "theta has {} entries, expected {}",
                theta.len(),
                self.inner.model().arm_dof()
            )));
        }
        Ok(convert::array1(py, &self.inner.target_at(&theta)))
    }

    /// The task error e(x_b, θ) = f(x_b, θ) − f₀ at a given base deflection `base_deflection`
    /// (e.g. the plant's true x_b: the true tool error, where `StepResult.task_error` is
    /// the controller's error at its estimate x̄_b). Planar: (e_x m, e_y m, e_angle rad).
    #[pyo3(signature = (theta, base_deflection, target=None))]
    fn task_error_at<'py>(
        &self,
        py: Python<'py>,
        theta: VectorArg<'py>,
        base_deflection: VectorArg<'py>,
        target: Option<VectorArg<'py>>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let mut settings = self.inner.settings().clone();
        settings.variant = Variant::Ideal;
        let c = controller_with(&self.inner, settings)?;
        let mut probe = Self::wrap(c, self.default_target.clone());
        let out = probe.step_inner(&theta, None, target.as_ref(), Some(&base_deflection))?;
        Ok(convert::vector(py, &out.task_error))
    }

    /// Sets how the target moves, for a scenario with `feedforward = "velocity"` or
    /// `"acceleration"`: `rate` and `acceleration` (default zeros) are the first and second
    /// time derivatives of the target coordinates (target_len values each; pose: m/s, then
    /// the quaternion's derivative), held for every step until set again. ValueError on a
    /// wrong length or a non-finite value.
    #[pyo3(signature = (rate, acceleration=None))]
    fn set_target_rate(
        &mut self,
        rate: VectorArg<'_>,
        acceleration: Option<VectorArg<'_>>,
    ) -> PyResult<()> {
        let rate = convert::to_vec(&rate);
        let acceleration = acceleration.as_ref().map(convert::to_vec);
        self.inner.set_target_rate(&rate, acceleration.as_deref()).map_err(control_error)
    }
    /// The moving target's feed-forward: "none", "velocity" or "acceleration".
    #[getter]
    fn feedforward(&self) -> &'static str {
        self.inner.settings().feedforward.name()
    }

    /// Forgets the warm-start state (the next step starts the estimate from 0), the rate
    /// limit's previous command and the fault history; finishes blends at their goals.
    fn reset(&mut self) {
        self.inner.reset();
    }

    /// The evaluation strategy: "direct_3d", "rigid_arm_3d", "planar" or
    /// "planar_rigid_arm" (default the fastest that applies; the torques agree to rounding).
    #[getter]
    fn base_pass(&self) -> &'static str {
        self.inner.base_pass().name()
    }
    /// Picks the evaluation strategy by name; ValueError when unknown or when it does not
    /// apply to this model and task (the message names those that do).
    #[setter]
    fn set_base_pass(&mut self, name: &str) -> PyResult<()> {
        let pass =
            BasePass::parse(name).map_err(|e| PyValueError::new_err(format!("base_pass: {e}")))?;
        self.inner.set_base_pass(pass).map_err(|e| PyValueError::new_err(format!("base_pass: {e}")))
    }
    /// How the null-space term reaches the joints: "unprojected", "static" or
    /// "dynamically_consistent" (docs/nullspace.md); None without a null-space term (set
    /// one in the scenario's `[controller.nullspace]`).
    #[getter]
    fn nullspace_projection(&self) -> Option<&'static str> {
        self.inner.settings().nullspace.as_ref().map(|ns| ns.projection.name())
    }
    /// Sets the projection by name, keeping the regularisation threshold; ValueError when
    /// the name is unknown or there is no null-space term. Not blended: switch at rest.
    #[setter]
    fn set_nullspace_projection(&mut self, name: &str) -> PyResult<()> {
        let Some(threshold) =
            self.inner.settings().nullspace.as_ref().map(|ns| ns.singular_value_threshold)
        else {
            return Err(PyValueError::new_err(
                "nullspace_projection: this controller has no null-space term \
                 (add [controller.nullspace] to its scenario)",
            ));
        };
        let projection = NullSpaceProjection::parse(name).ok_or_else(|| {
            PyValueError::new_err(format!(
                "nullspace_projection: `{name}` is not one of {}",
                NullSpaceProjection::names()
            ))
        })?;
        self.inner
            .set_nullspace_projection(projection, threshold)
            .map_err(|e| PyValueError::new_err(format!("nullspace_projection: {e}")))
    }
    /// The evaluation strategies that apply to this model and task.
    #[getter]
    fn applicable_passes(&self) -> Vec<&'static str> {
        self.inner.applicable_passes().iter().map(BasePass::name).collect()
    }
    /// "proposed", "reference" or "ideal".
    #[getter]
    fn variant(&self) -> &'static str {
        self.inner.settings().variant.name()
    }
    /// Estimate iterations N (the cap in tolerance mode).
    #[getter]
    fn iterations(&self) -> usize {
        self.inner.settings().iterations.cap()
    }
    /// The estimate tolerance (√J) in tolerance mode, else None.
    #[getter]
    fn tolerance(&self) -> Option<f64> {
        match self.inner.settings().iterations {
            Iterations::Tolerance { tolerance, .. } => Some(tolerance),
            Iterations::Fixed(_) => None,
        }
    }
    /// Whether each estimate starts from the previous one (makes the controller dynamic).
    #[getter]
    fn warm_start(&self) -> bool {
        self.inner.settings().warm_start
    }
    /// The controller's own (nominal) model.
    #[getter]
    fn model(&self) -> PyModel {
        PyModel { inner: self.inner.model().clone() }
    }
    /// The task kind: "planar", "pose" or "position".
    #[getter]
    fn task(&self) -> &'static str {
        self.inner.task().kind_name()
    }
    /// The task frame's name.
    #[getter]
    fn frame(&self) -> String {
        self.inner.model().frames()[self.inner.task_frame()].name.clone()
    }
    /// Length of a target vector (planar 3, pose 7, position 3).
    #[getter]
    fn target_len(&self) -> usize {
        self.inner.task().target_len()
    }
    /// The default target (task coordinates), used when `step` gets none.
    #[getter]
    fn default_target<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::array1(py, &self.default_target)
    }
    /// Task stiffness K_d (planar: N/m, N/m, N·m/rad on the diagonal), shape (r, r).
    #[getter]
    fn stiffness<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, &self.inner.task().stiffness_matrix())
    }
    /// Task damping D_d (planar: N·s/m, N·s/m, N·m·s/rad on the diagonal), shape (r, r).
    #[getter]
    fn damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, self.inner.task().damping())
    }

    fn __repr__(&self) -> String {
        let s = self.inner.settings();
        format!(
            "Controller(variant={:?}, iterations={}, tolerance={}, task={:?}, frame={:?})",
            s.variant.name(),
            s.iterations.cap(),
            py_option(self.tolerance()),
            self.inner.task().kind_name(),
            self.frame()
        )
    }
}

#[pymethods]
impl PyStepResult {
    /// Commanded arm torques τ = τ_g + τ_c + τ_d (n,) (N·m, N).
    #[getter]
    fn tau<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.tau)
    }
    /// Gravity compensation g_m(x̄, θ) (11) (n,) (N·m, N).
    #[getter]
    fn tau_gravity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.tau_gravity)
    }
    /// Stiffness term −(∂V_c/∂θ)ᵀ(x̄, θ) (12) (n,) (N·m, N).
    #[getter]
    fn tau_stiffness<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.tau_stiffness)
    }
    /// Damping term −J_mᵀ D_d J_m θ̇ (13), (14) (n,) (N·m, N).
    #[getter]
    fn tau_damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.tau_damping)
    }
    /// The base deflection the law was evaluated at (m,) (rad, m): x̄_b for proposed,
    /// zeros for reference, the given true x_b for ideal.
    #[getter]
    fn base_estimate<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.base_estimate)
    }
    /// One more iterate T(x̄) (m,) (rad, m).
    #[getter]
    fn base_next<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.base_next)
    }
    /// Task error e(x̄, θ) (r,) at the estimate (planar: e_x m, e_y m, e_angle rad).
    #[getter]
    fn task_error<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector(py, &self.output.task_error)
    }
    /// The controller's potential V_0(x̄, θ) (J), (15).
    #[getter]
    fn potential_v0(&self) -> f64 {
        self.output.potential_v0
    }
    /// Task potential V_c(x̄, θ) (J).
    #[getter]
    fn task_potential(&self) -> f64 {
        self.output.task_potential
    }
    /// Whether a torque limit or torque-rate limit of the scenario's controller changed τ
    /// (then `tau` is the saturated command and the three parts sum to the unsaturated one).
    #[getter]
    fn saturated(&self) -> bool {
        self.output.saturated
    }
    /// Per arm joint (n,): the magnitude limit was active.
    #[getter]
    fn torque_limited<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.output.torque_limited)
    }
    /// Per arm joint (n,): the rate limit was active.
    #[getter]
    fn rate_limited<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        PyArray1::from_slice(py, &self.output.rate_limited)
    }
    /// The estimate's diagnostics.
    #[getter]
    fn diagnostics(&self) -> PyDiagnostics {
        PyDiagnostics { inner: self.output.diagnostics, variant: self.variant }
    }
    /// "proposed", "reference" or "ideal".
    #[getter]
    fn variant(&self) -> &'static str {
        self.variant.name()
    }

    /// The keys and values of `flexbase torque ... --json`: variant, tau, tau_gravity,
    /// tau_stiffness, tau_damping, base_estimate, iterations, converged, residual,
    /// contraction_estimate, task_error, status, error_bound, singular_jacobian, saturated,
    /// torque_limited, rate_limited, tau_nullspace, nullspace_potential,
    /// nullspace_projection, tau_nullspace_projection, nullspace_regularised, feedforward,
    /// tau_feedforward, estimator, base_pass, newton_fallback.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let o = &self.output;
        let diag = self.diagnostics();
        d.set_item("variant", self.variant.name())?;
        d.set_item("tau", convert::vector(py, &o.tau))?;
        d.set_item("tau_gravity", convert::vector(py, &o.tau_gravity))?;
        d.set_item("tau_stiffness", convert::vector(py, &o.tau_stiffness))?;
        d.set_item("tau_damping", convert::vector(py, &o.tau_damping))?;
        d.set_item("base_estimate", convert::vector(py, &o.base_estimate))?;
        d.set_item("iterations", diag.iterations())?;
        d.set_item("converged", diag.inner.converged)?;
        d.set_item("residual", diag.inner.residual)?;
        d.set_item("contraction_estimate", diag.inner.contraction_estimate)?;
        d.set_item("task_error", convert::vector(py, &o.task_error))?;
        d.set_item("status", diag.inner.status.name())?;
        d.set_item("error_bound", diag.inner.error_bound)?;
        d.set_item("singular_jacobian", diag.inner.singular_jacobian)?;
        d.set_item("saturated", o.saturated)?;
        d.set_item("torque_limited", self.torque_limited(py))?;
        d.set_item("rate_limited", self.rate_limited(py))?;
        d.set_item("tau_nullspace", convert::vector(py, &o.tau_nullspace))?;
        d.set_item("nullspace_potential", o.nullspace_potential)?;
        d.set_item("nullspace_projection", self.nullspace_projection.map(|p| p.name()))?;
        d.set_item("tau_nullspace_projection", convert::vector(py, &o.tau_nullspace_projection))?;
        d.set_item("nullspace_regularised", o.nullspace_regularised)?;
        d.set_item("feedforward", self.feedforward.name())?;
        d.set_item("tau_feedforward", convert::vector(py, &o.tau_feedforward))?;
        d.set_item("estimator", self.estimator.name())?;
        d.set_item("base_pass", self.base_pass.name())?;
        d.set_item("newton_fallback", o.diagnostics.newton_fallback.map(|f| f.name()))?;
        Ok(d)
    }

    fn __repr__(&self) -> String {
        format!(
            "StepResult(variant={:?}, tau=[{}], status={:?})",
            self.variant.name(),
            self.output.tau.iter().map(|t| format!("{t:e}")).collect::<Vec<_>>().join(", "),
            self.output.diagnostics.status.name()
        )
    }
}

#[pymethods]
impl PyDiagnostics {
    /// Estimate iterations used N (0 for the reference and ideal variants).
    #[getter]
    fn iterations(&self) -> usize {
        if self.variant == Variant::Proposed {
            self.inner.iterations
        } else {
            0
        }
    }
    /// Whether the a-posteriori error bound is within the tolerance.
    #[getter]
    fn converged(&self) -> bool {
        self.inner.converged
    }
    /// Fixed-point residual ‖T(x̄) − x̄‖_K (√J, the K_b metric).
    #[getter]
    fn residual(&self) -> f64 {
        self.inner.residual
    }
    /// The last step ‖x⁽ᴺ⁾ − x⁽ᴺ⁻¹⁾‖_K (√J); 0 for N = 0.
    #[getter]
    fn last_step(&self) -> f64 {
        self.inner.last_step
    }
    /// Ratio of the last two steps, an estimate of the contraction factor ρ (None for
    /// N < 1 or at rounding level).
    #[getter]
    fn contraction_estimate(&self) -> Option<f64> {
        self.inner.contraction_estimate
    }
    /// A-posteriori bound on ‖x̄ − x_exact‖_K (√J), when ρ is known and below 1.
    #[getter]
    fn error_bound(&self) -> Option<f64> {
        self.inner.error_bound
    }
    /// "converged", "iteration_limit", "not_contracting", "non_finite" or "not_estimated".
    #[getter]
    fn status(&self) -> &'static str {
        self.inner.status.name()
    }
    /// Whether the task Jacobian is (numerically) singular.
    #[getter]
    fn singular_jacobian(&self) -> bool {
        self.inner.singular_jacobian
    }
    /// Smallest Cholesky pivot of J_m J_mᵀ over its largest diagonal entry (0: singular).
    #[getter]
    fn jacobian_margin(&self) -> f64 {
        self.inner.jacobian_margin
    }

    fn __repr__(&self) -> String {
        format!(
            "Diagnostics(iterations={}, converged={}, residual={:e}, contraction_estimate={}, \
             status={:?})",
            self.iterations(),
            py_bool(self.inner.converged),
            self.inner.residual,
            py_option(self.inner.contraction_estimate),
            self.inner.status.name()
        )
    }
}

/// A 2-D array as a column-major vector (the library's matrix setters take that order).
fn column_major(a: &numpy::PyReadonlyArray2<'_, f64>) -> Vec<f64> {
    let a = a.as_array();
    let (rows, cols) = a.dim();
    let mut out = Vec::with_capacity(rows * cols);
    for j in 0..cols {
        for i in 0..rows {
            out.push(a[(i, j)]);
        }
    }
    out
}
