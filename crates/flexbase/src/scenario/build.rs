//! Building a scenario: [`ScenarioSpec::build`] checks every value against the loaded
//! model (messages name the key path and the value) and builds the plant, the controller
//! and the input signals.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::controller::{
    Controller, ControllerSettings, Estimator, Iterations, NullSpacePotential, NullSpaceProjection,
    PlanarPoseTask, PositionTask, SpatialPoseTask, TargetFeedforward, Task, TaskPotential, Variant,
};
use crate::model::Model;
use crate::sim::{ControlMode, Inputs, Integrator, Shape, Signal, SimulationSettings};

use super::schema::*;
use super::{check_entries, invalid, ModelRef, Scenario, ScenarioError};

impl ScenarioSpec {
    /// Parses a scenario file.
    ///
    /// # Errors
    /// TOML errors, unknown keys, wrong types, with their location.
    pub fn from_toml_str(text: &str) -> Result<Self, ScenarioError> {
        toml::from_str(text)
            .map_err(|e| ScenarioError::Toml(crate::io::toml_error_message(text, &e)))
    }

    /// The model reference.
    ///
    /// # Errors
    /// Neither or both of `builtin` and `file`.
    pub fn model_ref(&self) -> Result<ModelRef, ScenarioError> {
        match (&self.model.builtin, &self.model.file) {
            (Some(b), None) => {
                if self.model.overlay.is_some() {
                    return Err(invalid("model.overlay", "an overlay needs `model.file` (a URDF)"));
                }
                Ok(ModelRef::Builtin(b.clone()))
            }
            (None, Some(f)) => {
                Ok(ModelRef::File { path: f.clone(), overlay: self.model.overlay.clone() })
            }
            _ => Err(invalid("model", "give exactly one of `builtin` or `file`")),
        }
    }

    /// Validates the scenario against `model` (the loaded [`ModelRef`]).
    ///
    /// # Errors
    /// Any invalid value, naming its key path.
    pub fn build(&self, model: Model) -> Result<Scenario, ScenarioError> {
        let plant = match &self.plant {
            Some(o) => apply_overrides(&model, o, "plant")?,
            None => model.clone(),
        };
        let controller_model = match self.controller.model.as_ref() {
            Some(o) => apply_overrides(&model, o, "controller.model")?,
            None => model.clone(),
        };
        let (m, n) = (model.base_dof(), model.arm_dof());
        // The rate limit's period defaults to the sampled control period (validated below).
        let default_period = match self.simulation.control.as_deref() {
            None | Some("sampled") => match self.simulation.control_rate {
                Some(rate) if rate.is_finite() && rate > 0.0 => 1.0 / rate,
                _ => 1e-3,
            },
            _ => 1e-3,
        };
        let controller = build_controller(
            &self.controller,
            controller_model,
            default_period,
            self.initial.theta.as_deref(),
        )?;

        let vec_or =
            |path: &str, v: &Option<Vec<f64>>, len: usize| -> Result<DVector<f64>, ScenarioError> {
                match v {
                    None => Ok(DVector::zeros(len)),
                    Some(v) => {
                        if v.len() != len {
                            return Err(invalid(
                                path,
                                format!("expected {len} values, got {}", v.len()),
                            ));
                        }
                        check_entries(path, v)?;
                        Ok(DVector::from_column_slice(v))
                    }
                }
            };
        let i = &self.initial;
        let theta = vec_or("initial.theta", &i.theta, n)?;
        let mut q0 = DVector::zeros(m + n);
        q0.rows_mut(0, m).copy_from(&vec_or("initial.base_deflection", &i.base_deflection, m)?);
        q0.rows_mut(m, n).copy_from(&theta);
        let mut q_dot0 = DVector::zeros(m + n);
        q_dot0.rows_mut(0, m).copy_from(&vec_or("initial.base_rate", &i.base_rate, m)?);
        q_dot0.rows_mut(m, n).copy_from(&vec_or("initial.theta_dot", &i.theta_dot, n)?);
        if i.from_scenario.is_some() && (i.theta.is_some() || i.base_deflection.is_some()) {
            return Err(invalid(
                "initial.from_scenario",
                "give either `from_scenario` or an explicit state",
            ));
        }

        let s = &self.simulation;
        let positive = |path: &str, v: Option<f64>, default: f64| -> Result<f64, ScenarioError> {
            let v = v.unwrap_or(default);
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(path, format!("must be finite and positive, got {v}")));
            }
            Ok(v)
        };
        let duration = positive("simulation.duration", s.duration, 10.0)?;
        let step = positive("simulation.step", s.step, 1e-3)?;
        if step > duration {
            return Err(invalid(
                "simulation.step",
                format!("{step} s is longer than the duration {duration} s"),
            ));
        }
        if duration / step > 5e7 {
            return Err(invalid(
                "simulation.duration",
                format!("{duration} s at {step} s is more than 5e7 steps"),
            ));
        }
        let integrator = match s.integrator.as_deref().unwrap_or("rk4") {
            "rk4" => Integrator::Rk4,
            "semi_implicit_euler" => Integrator::SemiImplicitEuler,
            other => {
                return Err(invalid(
                    "simulation.integrator",
                    format!("`{other}` is not `rk4` or `semi_implicit_euler`"),
                ))
            }
        };
        let control = match s.control.as_deref().unwrap_or("sampled") {
            "continuous" if s.control_rate.is_some() => {
                return Err(invalid(
                    "simulation.control_rate",
                    "needs `control = \"sampled\"` (continuous control runs at every stage)",
                ))
            }
            "continuous" => ControlMode::Continuous,
            "sampled" => {
                let rate = positive("simulation.control_rate", s.control_rate, 1000.0)?;
                if let Some(message) = crate::sim::control_rate_problem(rate, step) {
                    return Err(invalid("simulation.control_rate", message));
                }
                ControlMode::Sampled { rate }
            }
            other => {
                return Err(invalid(
                    "simulation.control",
                    format!("`{other}` is not `continuous` or `sampled`"),
                ))
            }
        };
        let record_every = s.record_every.unwrap_or(1);
        if record_every == 0 {
            return Err(invalid("simulation.record_every", "must be at least 1"));
        }
        let settings = SimulationSettings {
            duration,
            step,
            integrator,
            control,
            record_every,
            energy_audit: s.energy_audit.unwrap_or(true),
        };
        // An oscillation faster than two steps is aliased away by the integrator, and its
        // rate (amplitude × 2π/period) overflows the energy audit.
        for (key, signal) in [("target", &self.target), ("wrench", &self.wrench)] {
            if let (Some("oscillation" | "sinusoid"), Some(period)) =
                (signal.shape.as_deref(), signal.period)
            {
                if period < 2.0 * step {
                    return Err(invalid(
                        &format!("{key}.period"),
                        format!(
                            "{period:e} s is shorter than two integrator steps (2 × \
                             `simulation.step` = {:e} s)",
                            2.0 * step
                        ),
                    ));
                }
            }
        }
        let rows = ((duration / step).round() as usize) / record_every + 1;
        let columns = crate::sim::Trace::new(&plant, controller.task(), 0).columns.len();
        if let Some(message) = crate::sim::trace_size_problem(rows, columns) {
            return Err(invalid("simulation.duration", message));
        }

        // Target: default offset is the tool pose at the initial posture, zero base.
        let mut c = controller.clone();
        let at = match &self.target.offset_at_theta {
            Some(_) => vec_or("target.offset_at_theta", &self.target.offset_at_theta, n)?,
            None => theta.clone(),
        };
        let mut default_target = c.target_at(&at);
        if let Some(shift) = &self.target.offset_shift {
            if self.target.offset.is_some() {
                return Err(invalid(
                    "target.offset_shift",
                    "give either `offset` or `offset_shift`",
                ));
            }
            let shift = vec_or("target.offset_shift", &Some(shift.clone()), default_target.len())?;
            for (t, s) in default_target.iter_mut().zip(shift.iter()) {
                *t += s;
            }
        }
        let tl = controller.task().target_len();
        let target = build_signal(&self.target, "target", tl, Some(&default_target))?;
        if let Task::Pose(_) = controller.task() {
            if target.amplitude[3..].iter().any(|a| *a != 0.0) {
                return Err(invalid("target.amplitude", "the orientation part of a pose target cannot move; give zeros for qw, qx, qy, qz"));
            }
            if !controller.task().target_is_valid(&target.offset) {
                return Err(invalid(
                    "target.offset",
                    "the quaternion (qw, qx, qy, qz) must have unit norm",
                ));
            }
        }
        let wrench = build_signal(&self.wrench, "wrench", 6, None)?;
        let wrench_frame = match &self.wrench.frame {
            Some(f) => plant
                .frame_index(f)
                .ok_or_else(|| invalid("wrench.frame", format!("unknown frame `{f}`")))?,
            None => controller.task().frame(),
        };
        // A massless arm body makes the plant's mass matrix singular: refuse it here, with
        // the key and the joint, instead of failing the first dynamics step.
        {
            let mut data = crate::data::Data::new(&plant);
            let mut mass = crate::dynamics::crba::mass_matrix(&plant, &mut data, &q0).clone();
            if let Err(crate::dynamics::forward::DynamicsError::SingularMassMatrix {
                pivot, ..
            }) = crate::dynamics::forward::cholesky_in_place(&mut mass)
            {
                let key = if self.plant.as_ref().is_some_and(|p| p.arm_masses.is_some()) {
                    "plant.arm_masses"
                } else {
                    "model"
                };
                return Err(invalid(
                    key,
                    format!(
                        "the plant's mass matrix at the initial state is singular at joint `{}` \
                         (DoF {pivot}): every joint must move some mass or inertia",
                        plant.joints()[pivot].name
                    ),
                ));
            }
        }
        Ok(Scenario {
            name: self.name.clone(),
            description: self.description.clone().unwrap_or_default(),
            plant,
            controller,
            inputs: Inputs { target, wrench, wrench_frame },
            settings,
            q0,
            q_dot0,
            from_scenario: i.from_scenario.clone(),
            write_trace: self.output.trace.unwrap_or(true),
            write_figures: self.output.figures.unwrap_or(true),
        })
    }
}

fn build_signal(
    raw: &RawSignal,
    path: &str,
    len: usize,
    default_offset: Option<&[f64]>,
) -> Result<Signal, ScenarioError> {
    let read =
        |key: &str, v: &Option<Vec<f64>>, default: Vec<f64>| -> Result<Vec<f64>, ScenarioError> {
            let p = format!("{path}.{key}");
            match v {
                None => Ok(default),
                Some(v) if v.len() != len => {
                    Err(invalid(&p, format!("expected {len} values, got {}", v.len())))
                }
                Some(v) => check_entries(&p, v).map(|()| v.clone()),
            }
        };
    let offset =
        read("offset", &raw.offset, default_offset.map(|d| d.to_vec()).unwrap_or(vec![0.0; len]))?;
    let amplitude = read("amplitude", &raw.amplitude, vec![0.0; len])?;
    let start = raw.start.unwrap_or(0.0);
    if !start.is_finite() {
        return Err(invalid(&format!("{path}.start"), format!("non-finite value {start}")));
    }
    let shape = match raw.shape.as_deref().unwrap_or("constant") {
        "constant" => Shape::Constant,
        "prefiltered_step" => Shape::PrefilteredStep { start },
        "ramp" => {
            let d = raw.duration.unwrap_or(1.0);
            if !(d.is_finite() && d > 0.0) {
                return Err(invalid(
                    &format!("{path}.duration"),
                    format!("must be positive, got {d}"),
                ));
            }
            Shape::Ramp { start, duration: d }
        }
        "oscillation" => {
            let period = raw.period.unwrap_or(10.0);
            if !(period.is_finite() && period > 0.0) {
                return Err(invalid(
                    &format!("{path}.period"),
                    format!("must be finite and positive, got {period}"),
                ));
            }
            Shape::Oscillation { start, period }
        }
        "sinusoid" => {
            let period = raw.period.unwrap_or(10.0);
            if !(period.is_finite() && period > 0.0) {
                return Err(invalid(
                    &format!("{path}.period"),
                    format!("must be finite and positive, got {period}"),
                ));
            }
            let ramp = raw.ramp.unwrap_or(period);
            if !(ramp.is_finite() && ramp >= 0.0) {
                return Err(invalid(
                    &format!("{path}.ramp"),
                    format!("must be finite and non-negative, got {ramp}"),
                ));
            }
            Shape::Sinusoid { start, period, ramp }
        }
        other => {
            return Err(invalid(
                &format!("{path}.shape"),
                format!(
                    "`{other}` is not `constant`, `ramp`, `prefiltered_step`, `oscillation` or \
                     `sinusoid`"
                ),
            ))
        }
    };
    let is_sinusoid = matches!(shape, Shape::Sinusoid { .. });
    for (key, given) in [("quadrature", raw.quadrature.is_some()), ("ramp", raw.ramp.is_some())] {
        if given && !is_sinusoid {
            return Err(invalid(&format!("{path}.{key}"), "only the `sinusoid` shape has one"));
        }
    }
    let quadrature = match &raw.quadrature {
        Some(_) => read("quadrature", &raw.quadrature, vec![0.0; len])?,
        None => Vec::new(),
    };
    if raw.duration.is_some() && !matches!(shape, Shape::Ramp { .. }) {
        return Err(invalid(&format!("{path}.duration"), "only the `ramp` shape has a duration"));
    }
    if raw.start.is_some() && matches!(shape, Shape::Constant) {
        return Err(invalid(&format!("{path}.start"), "a `constant` signal has no start time"));
    }
    if raw.period.is_some() && !matches!(shape, Shape::Oscillation { .. } | Shape::Sinusoid { .. })
    {
        return Err(invalid(
            &format!("{path}.period"),
            "only the `oscillation` and `sinusoid` shapes have a period",
        ));
    }
    if path == "wrench" && (raw.offset_at_theta.is_some() || raw.offset_shift.is_some()) {
        return Err(invalid("wrench", "`offset_at_theta` and `offset_shift` are for the target"));
    }
    if raw.frame.is_some() && path != "wrench" {
        return Err(invalid(&format!("{path}.frame"), "only the wrench has a frame"));
    }
    let waypoints = match &raw.waypoints {
        None => Vec::new(),
        Some(_) if path != "target" => {
            return Err(invalid(&format!("{path}.waypoints"), "only the target has waypoints"))
        }
        Some(rows) => read_waypoints(path, rows, len)?,
    };
    Ok(Signal { offset, amplitude, shape, quadrature, waypoints })
}

fn apply_overrides(model: &Model, o: &RawOverrides, path: &str) -> Result<Model, ScenarioError> {
    let m = model.base_dof();
    let mut k = match &o.base_stiffness {
        Some(raw) => raw.to_matrix(&format!("{path}.base_stiffness"), m)?,
        None => model.base_stiffness().clone(),
    };
    let d = match &o.base_damping {
        Some(raw) => raw.to_matrix(&format!("{path}.base_damping"), m)?,
        None => model.base_damping().clone(),
    };
    if let Some(s) = o.base_stiffness_scale {
        if !(s.is_finite() && s > 0.0) {
            return Err(invalid(
                &format!("{path}.base_stiffness_scale"),
                format!("must be positive, got {s}"),
            ));
        }
        k *= s;
    }
    let mut out = model.with_base(k, d).map_err(|source| ScenarioError::Model {
        path: format!("{path}.base_stiffness"),
        cause: source,
    })?;
    // One value per arm joint each: the arm masses (kg), the rotor inertias (kg·m², kg).
    type PerArmJoint = fn(&Model, &[f64]) -> Result<Model, crate::error::ModelError>;
    let per_arm_joint: [(&str, &Option<Vec<f64>>, &str, PerArmJoint); 2] = [
        ("arm_masses", &o.arm_masses, "masses", Model::with_arm_masses),
        ("armature", &o.armature, "values", Model::with_armature),
    ];
    for (key, values, what, apply) in per_arm_joint {
        let Some(values) = values else { continue };
        let p = format!("{path}.{key}");
        if values.len() != model.arm_dof() {
            return Err(invalid(
                &p,
                format!("expected {} {what}, got {}", model.arm_dof(), values.len()),
            ));
        }
        out = apply(&out, values)
            .map_err(|source| ScenarioError::Model { path: p, cause: source })?;
    }
    if let Some(pl) = &o.payload {
        let p = format!("{path}.payload");
        let frame = match &pl.frame {
            Some(f) => out
                .frame_index(f)
                .ok_or_else(|| invalid(&format!("{p}.frame"), format!("unknown frame `{f}`")))?,
            None => out
                .tool_frame()
                .ok_or_else(|| invalid(&format!("{p}.frame"), "the model has no tool frame"))?,
        };
        if pl.position.iter().any(|v| !v.is_finite()) {
            return Err(invalid(&format!("{p}.position"), "non-finite value"));
        }
        out = out
            .with_payload(frame, pl.mass, Vector3::from(pl.position))
            .map_err(|source| ScenarioError::Model { path: p, cause: source })?;
    }
    Ok(out)
}

fn build_controller(
    raw: &RawController,
    model: Model,
    default_period: f64,
    initial_theta: Option<&[f64]>,
) -> Result<Controller, ScenarioError> {
    let variant = match raw.variant.as_deref() {
        None => Variant::Proposed,
        Some(v) => Variant::from_name(v).ok_or_else(|| {
            invalid(
                "controller.variant",
                format!("`{v}` is not `proposed`, `reference` or `ideal`"),
            )
        })?,
    };
    let frame = match &raw.frame {
        Some(f) => model
            .frame_index(f)
            .ok_or_else(|| invalid("controller.frame", format!("unknown frame `{f}`")))?,
        None => model
            .tool_frame()
            .ok_or_else(|| invalid("controller.frame", "the model has no tool frame; name one"))?,
    };
    let kind = raw.task.as_deref().unwrap_or("planar");
    let task = match kind {
        "planar" => {
            let axis = |path: &str,
                        v: Option<[f64; 3]>,
                        d: Vector3<f64>|
             -> Result<Vector3<f64>, ScenarioError> {
                let v = v.map(Vector3::from).unwrap_or(d);
                let norm = v.norm();
                if !(norm.is_finite() && norm > 1e-12) {
                    return Err(invalid(path, "must be a non-zero finite vector"));
                }
                Ok(v / norm)
            };
            let plane = raw.plane.clone().unwrap_or(RawPlane { u: None, w: None, tool_axis: None });
            let u = axis("controller.plane.u", plane.u, Vector3::x())?;
            let w = axis("controller.plane.w", plane.w, Vector3::y())?;
            if u.dot(&w).abs() > 1e-9 {
                return Err(invalid("controller.plane.w", "must be orthogonal to `u`"));
            }
            Task::Planar(PlanarPoseTask {
                frame,
                axis_u: u,
                axis_w: w,
                tool_axis: axis("controller.plane.tool_axis", plane.tool_axis, Vector3::x())?,
                stiffness: raw.stiffness.to_matrix("controller.stiffness", 3)?,
                damping: raw.damping.to_matrix("controller.damping", 3)?,
                angle_center: 0.0,
            })
        }
        "position" => Task::Position(PositionTask {
            frame,
            stiffness: raw.stiffness.to_matrix("controller.stiffness", 3)?,
            damping: raw.damping.to_matrix("controller.damping", 3)?,
        }),
        "pose" => {
            let k = raw.stiffness.to_matrix("controller.stiffness", 6)?;
            if k.view((0, 3), (3, 3)).iter().any(|v| *v != 0.0)
                || k.view((3, 0), (3, 3)).iter().any(|v| *v != 0.0)
            {
                return Err(invalid(
                    "controller.stiffness",
                    "a pose stiffness must be block-diagonal (K_t, K_o)",
                ));
            }
            Task::Pose(SpatialPoseTask {
                frame,
                translational_stiffness: Matrix3::from_fn(|i, j| k[(i, j)]),
                rotational_stiffness: Matrix3::from_fn(|i, j| k[(3 + i, 3 + j)]),
                damping: raw.damping.to_matrix("controller.damping", 6)?,
            })
        }
        other => {
            return Err(invalid(
                "controller.task",
                format!("`{other}` is not `planar`, `pose` or `position`"),
            ))
        }
    };
    // One rule for every setting that another one switches off: giving it is an error that
    // names it and what it needs (as `newton_steps` without Newton below), never silence.
    if raw.plane.is_some() && kind != "planar" {
        return Err(invalid(
            "controller.plane",
            format!("needs `task = \"planar\"` (the task is `{kind}`)"),
        ));
    }
    if raw.max_iterations.is_some() && raw.tolerance.is_none() {
        return Err(invalid(
            "controller.max_iterations",
            "needs `tolerance` (with a fixed `iterations` = N, exactly N are run)",
        ));
    }
    let iterations = match (raw.iterations, raw.tolerance) {
        (Some(_), Some(_)) => {
            return Err(invalid("controller.tolerance", "give either `iterations` or `tolerance`"))
        }
        (_, Some(t)) => {
            Iterations::Tolerance { tolerance: t, max_iterations: raw.max_iterations.unwrap_or(50) }
        }
        (n, None) => Iterations::Fixed(n.unwrap_or(3)),
    };
    let estimator = match (raw.estimator.as_deref(), raw.newton_steps) {
        (None | Some("fixed_point"), None) => Estimator::FixedPoint,
        (None | Some("fixed_point"), Some(_)) => {
            return Err(invalid("controller.newton_steps", "needs `estimator = \"newton\"`"))
        }
        (Some("newton"), steps) => Estimator::Newton { steps: steps.unwrap_or(2) },
        (Some(other), _) => {
            return Err(invalid(
                "controller.estimator",
                format!("`{other}` is not `fixed_point` or `newton`"),
            ))
        }
    };
    let settings = ControllerSettings {
        variant,
        iterations,
        estimator,
        warm_start: raw.warm_start,
        torque_limits: raw.torque_limits.clone(),
        torque_rate_limits: raw.torque_rate_limits.clone(),
        pass_budget: raw.pass_budget,
        control_period: raw.control_period.unwrap_or(default_period),
        nullspace: match &raw.nullspace {
            None => None,
            Some(ns) => Some(build_nullspace(ns, model.arm_dof(), initial_theta)?),
        },
        feedforward: match raw.feedforward.as_deref() {
            None => TargetFeedforward::None,
            Some(name) => TargetFeedforward::parse(name).ok_or_else(|| {
                invalid(
                    "controller.feedforward",
                    format!("`{name}` is not `none`, `velocity` or `acceleration`"),
                )
            })?,
        },
        ..Default::default()
    };
    let settings = match &raw.realtime {
        Some(rt) => with_realtime(settings, rt)?,
        None => settings,
    };
    Ok(Controller::new(model, task, settings)?)
}

/// `[controller.realtime]` into the settings, each value checked with its key path.
fn with_realtime(
    mut settings: ControllerSettings,
    raw: &RawRealtime,
) -> Result<ControllerSettings, ScenarioError> {
    use crate::controller::realtime::{DEFAULT_HOLD_CYCLES, DEFAULT_RAMP_TIME};
    use crate::controller::{FaultPolicy, TorqueOutput};
    let path = "controller.realtime";
    let seconds = |key: &str, value: Option<f64>, default: f64| match value {
        Some(v) if !(v.is_finite() && v >= 0.0) => {
            Err(invalid(&format!("{path}.{key}"), format!("{v} must be finite and ≥ 0 (s)")))
        }
        Some(v) => Ok(v),
        None => Ok(default),
    };
    settings.fault_policy = match raw.fault_policy.as_deref() {
        None | Some("hold_then_gravity") => FaultPolicy::HoldThenGravity {
            hold_cycles: raw.hold_cycles.unwrap_or(DEFAULT_HOLD_CYCLES),
            ramp_time: seconds("ramp_time", raw.ramp_time, DEFAULT_RAMP_TIME)?,
        },
        Some("zero") => {
            for (key, set) in
                [("hold_cycles", raw.hold_cycles.is_some()), ("ramp_time", raw.ramp_time.is_some())]
            {
                if set {
                    return Err(invalid(
                        &format!("{path}.{key}"),
                        "needs `fault_policy = \"hold_then_gravity\"` (the zero policy holds nothing)",
                    ));
                }
            }
            FaultPolicy::Zero
        }
        Some(other) => {
            return Err(invalid(
                &format!("{path}.fault_policy"),
                format!("`{other}` is not `hold_then_gravity` or `zero`"),
            ))
        }
    };
    settings.recovery_time = seconds("recovery_time", raw.recovery_time, settings.recovery_time)?;
    settings.fallback_blend_time =
        seconds("fallback_blend_time", raw.fallback_blend_time, settings.fallback_blend_time)?;
    if let Some(f) = raw.overrun_factor {
        if !(f.is_finite() && f >= 1.0) {
            return Err(invalid(&format!("{path}.overrun_factor"), format!("{f} must be ≥ 1")));
        }
        settings.overrun_factor = f;
    }
    if let Some(h) = raw.fallback_hysteresis {
        if !(h.is_finite() && h >= 0.0 && h < settings.divergence_ratio) {
            return Err(invalid(
                &format!("{path}.fallback_hysteresis"),
                format!("{h} must be in [0, {})", settings.divergence_ratio),
            ));
        }
        settings.fallback_hysteresis = h;
    }
    settings.torque_output = match raw.torque_output.as_deref() {
        None | Some("total") => TorqueOutput::Total,
        Some("without_fixed_base_gravity") => TorqueOutput::WithoutFixedBaseGravity,
        Some(other) => {
            return Err(invalid(
                &format!("{path}.torque_output"),
                format!("`{other}` is not `total` or `without_fixed_base_gravity`"),
            ))
        }
    };
    Ok(settings)
}

/// The target's `waypoints` rows `[time, displacement…]`: at most 64, each of `1 + len`
/// finite values, times strictly increasing from above 0.
fn read_waypoints(
    path: &str,
    rows: &[Vec<f64>],
    len: usize,
) -> Result<Vec<(f64, Vec<f64>)>, ScenarioError> {
    let key = format!("{path}.waypoints");
    if rows.len() > 64 {
        return Err(invalid(&key, format!("{} waypoints, at most 64 are accepted", rows.len())));
    }
    let mut last = 0.0;
    let mut out = Vec::with_capacity(rows.len());
    for (k, row) in rows.iter().enumerate() {
        let at = format!("{key}[{k}]");
        if row.len() != len + 1 {
            return Err(invalid(
                &at,
                format!(
                    "expected {} values (a time, then {len} displacements), got {}",
                    len + 1,
                    row.len()
                ),
            ));
        }
        check_entries(&at, row)?;
        let t = row[0];
        if t <= last {
            return Err(invalid(&at, format!("time {t} s must be later than {last} s")));
        }
        last = t;
        out.push((t, row[1..].to_vec()));
    }
    Ok(out)
}

fn build_nullspace(
    raw: &RawNullSpace,
    n: usize,
    initial_theta: Option<&[f64]>,
) -> Result<NullSpacePotential, ScenarioError> {
    let path = "controller.nullspace";
    let stiffness = raw.stiffness.to_matrix(&format!("{path}.stiffness"), n)?;
    let damping = match &raw.damping {
        Some(d) => d.to_matrix(&format!("{path}.damping"), n)?,
        None => DMatrix::zeros(n, n),
    };
    let posture: &[f64] = match (raw.posture.as_deref(), initial_theta) {
        (Some(p), _) | (None, Some(p)) => p,
        (None, None) => {
            return Err(invalid(
                &format!("{path}.posture"),
                "give a posture (there is no `initial.theta` to default to)",
            ))
        }
    };
    if posture.len() != n {
        return Err(invalid(
            &format!("{path}.posture"),
            format!("expected {n} values (one per arm joint), got {}", posture.len()),
        ));
    }
    let projection = match raw.projection.as_deref() {
        None => NullSpaceProjection::Unprojected,
        Some(name) => NullSpaceProjection::parse(name).ok_or_else(|| {
            invalid(
                &format!("{path}.projection"),
                format!("`{name}` is not one of {}", NullSpaceProjection::names()),
            )
        })?,
    };
    let ns = NullSpacePotential {
        stiffness,
        damping,
        posture: DVector::from_column_slice(posture),
        projection,
        singular_value_threshold: raw
            .singular_value_threshold
            .unwrap_or(crate::controller::nullspace::DEFAULT_SINGULAR_VALUE_THRESHOLD),
    };
    if let Some((field, reason)) = ns.problem(n) {
        return Err(invalid(&format!("{path}.{field}"), reason));
    }
    Ok(ns)
}
