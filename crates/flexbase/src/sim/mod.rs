//! The closed-loop simulator: the plant of NOTES §1 (the model's rigid-body dynamics plus
//! base springs and dampers), a [`Controller`] on the arm, an external wrench at the tool,
//! and an energy audit integrated alongside the state.
//!
//! ```text
//! M(q)q̈ + C(q,q̇)q̇ + g(q) + [K_b x_b + D_b ẋ_b ; 0] = [0 ; τ] + J(q)ᵀ F_ext
//! ```
//!
//! The plant and the controller each own their model, so a model mismatch (a wrong base
//! stiffness or payload in the controller) is two different models. Runs are bit-for-bit
//! repeatable, and a step allocates nothing after [`Simulation::new`].

pub mod signal;
pub mod summary;
pub mod trace;

use nalgebra::DVector;

use crate::controller::energy::{hold_power, storage_function_after_kinematics, PowerTerms};
use crate::controller::planar::PlanarPath;
use crate::controller::{ControlError, Controller, TaskPotential};
use crate::data::Data;
use crate::dynamics::aba::{aba_accelerations, aba_after_kinematics};
use crate::dynamics::forward::DynamicsError;
use crate::jacobian::frame_jacobian;
use crate::kinematics::{forward_kinematics, joint_kinematics, update_frame_placement};
use crate::model::Model;
pub use signal::{Shape, Signal};
pub use summary::RunSummary;
pub use trace::Trace;

/// Fixed-step integrator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Integrator {
    /// Classic 4th-order Runge–Kutta.
    #[default]
    Rk4,
    /// Semi-implicit (symplectic) Euler: velocity first, then position.
    SemiImplicitEuler,
}

impl Integrator {
    /// The name of the scenario file's `simulation.integrator`: `rk4` or
    /// `semi_implicit_euler` (as in [`RunSummary`]).
    pub fn name(&self) -> &'static str {
        match self {
            Integrator::Rk4 => "rk4",
            Integrator::SemiImplicitEuler => "semi_implicit_euler",
        }
    }
}

/// When the controller is evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ControlMode {
    /// At every integrator stage (continuous time, as the paper's analysis assumes). The
    /// energy audit closes to integration accuracy.
    Continuous,
    /// Sampled at `rate` (Hz) with zero-order hold, as on a real robot. The audit then
    /// evaluates the law afresh at every stage (a copy of the controller, never applied)
    /// and integrates the hold power `θ̇ᵀ(τ_held − τ_law)`, so it closes as well.
    Sampled {
        /// Control rate (Hz).
        rate: f64,
    },
}

impl Default for ControlMode {
    fn default() -> Self {
        ControlMode::Sampled { rate: 1000.0 }
    }
}

/// Simulation settings; defaults: 10 s, 1 ms, RK4, 1 kHz sampled control.
#[derive(Clone, Debug, PartialEq)]
pub struct SimulationSettings {
    /// Duration (s).
    pub duration: f64,
    /// Integrator step (s).
    pub step: f64,
    /// Integrator.
    pub integrator: Integrator,
    /// Controller timing.
    pub control: ControlMode,
    /// Record every k-th step in the trace (1 = every step).
    pub record_every: usize,
    /// Integrate the energy audit (storage function and power terms) with the state. Off,
    /// a step costs about half as much and the energy columns are zero.
    pub energy_audit: bool,
}

impl Default for SimulationSettings {
    fn default() -> Self {
        Self {
            duration: 10.0,
            step: 1e-3,
            integrator: Integrator::Rk4,
            control: ControlMode::default(),
            record_every: 1,
            energy_audit: true,
        }
    }
}

/// Why a simulation stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SimulationError {
    /// The controller rejected its input.
    #[error("controller failed at t = {time} s: {source}")]
    Control {
        /// Time (s).
        time: f64,
        /// Cause.
        source: ControlError,
    },
    /// The plant's dynamics failed.
    #[error("plant dynamics failed at t = {time} s: {source}")]
    Dynamics {
        /// Time (s).
        time: f64,
        /// Cause.
        source: DynamicsError,
    },
    /// The state became non-finite.
    #[error("the state became non-finite at t = {time} s")]
    NonFinite {
        /// Time (s).
        time: f64,
    },
    /// A bad setting or input.
    #[error("invalid simulation input: {0}")]
    Invalid(String),
}

/// The largest trace a run may reserve (bytes): 1 GiB, about an hour at 1 ms on the
/// paper model (34 columns) with every step recorded. The trace is reserved up front, so
/// a run that would need more is refused before it starts.
pub const MAX_TRACE_BYTES: u64 = 1 << 30;

/// Why `rows` trace rows of `columns` signals cannot be reserved, or `None` if they fit in
/// [`MAX_TRACE_BYTES`]. The message names the scenario keys that set the size.
pub fn trace_size_problem(rows: usize, columns: usize) -> Option<String> {
    let bytes = (rows as u128) * (columns as u128) * 8;
    (bytes > u128::from(MAX_TRACE_BYTES)).then(|| {
        format!(
            "the trace would take {:.3e} bytes ({rows} rows × {columns} columns × 8 bytes), \
             more than the limit of {MAX_TRACE_BYTES} bytes (1 GiB): shorten \
             `simulation.duration` or raise `simulation.record_every`",
            bytes as f64
        )
    })
}

/// Why sampled control at `rate` (Hz) does not fit an integrator step of `step` (s), or
/// `None`: a rate above 1/step would take several samples within one step, of which only
/// the last is held, so the rate would silently be capped at 1/step.
pub fn control_rate_problem(rate: f64, step: f64) -> Option<String> {
    // A relative tolerance of 1e-9 keeps rate = 1/step (1 kHz at 1 ms) in.
    (rate * step > 1.0 + 1e-9).then(|| {
        format!(
            "{rate:e} Hz is faster than one sample per integrator step (1/step = {:e} Hz); \
             lower the rate or the step",
            1.0 / step
        )
    })
}

/// What the simulator needs besides the plant and the controller.
#[derive(Clone, Debug)]
pub struct Inputs {
    /// Task target `f₀(t)` in task coordinates.
    pub target: Signal,
    /// External wrench at the tool frame origin, world axes: force (N) then moment (N·m).
    pub wrench: Signal,
    /// The frame the wrench acts at (plant frame index).
    pub wrench_frame: usize,
}

/// A closed-loop simulation with its state, energy integrals and trace.
pub struct Simulation {
    plant: Model,
    plant_data: Data,
    controller: Controller,
    inputs: Inputs,
    settings: SimulationSettings,
    /// Time (s).
    time: f64,
    q: DVector<f64>,
    q_dot: DVector<f64>,
    /// ∫ power terms dt (J), integrated with the state.
    energy: [f64; POWER_TERMS],
    /// Storage function at t = 0 (J).
    storage_initial: f64,
    // Scratch.
    stage_q: DVector<f64>,
    stage_v: DVector<f64>,
    k_q: [DVector<f64>; 4],
    k_v: [DVector<f64>; 4],
    k_e: [[f64; POWER_TERMS]; 4],
    tau_full: DVector<f64>,
    tau_ext: DVector<f64>,
    theta: DVector<f64>,
    theta_dot: DVector<f64>,
    base_true: DVector<f64>,
    rate_scratch: DVector<f64>,
    target: [f64; crate::controller::MAX_TARGET_LEN],
    target_rate: [f64; crate::controller::MAX_TARGET_LEN],
    /// The target signal's acceleration, for a feed-forward.
    target_acceleration: [f64; crate::controller::MAX_TARGET_LEN],

    wrench: [f64; 8],
    wrench_rate: [f64; 8],
    held_tau: DVector<f64>,
    /// The wrench signal is zero at all times.
    wrench_is_zero: bool,
    next_sample: usize,
    steps_done: usize,
    /// The last stage-1 evaluation (at the current state): storage and powers.
    last_storage: f64,
    last_powers: PowerTerms,
    /// The task error at the plant's true state, e(x_b, θ), for the trace.
    true_error: crate::controller::TaskEvaluation,
    /// The in-plane evaluation of the task on the plant (a planar plant and task): then a
    /// state without audit or wrench is evaluated in the plane too.
    plant_in_plane: PlanarPath,
    /// The last evaluation at the state placed the plant in the plane only (the recorded
    /// error is then read from the in-plane placements).
    state_in_plane: bool,
    trace: Trace,
    /// Sampled control with the audit: a copy of the controller that evaluates the law at
    /// every stage for the audit only (never applied); `None` otherwise.
    audit_controller: Option<Box<Controller>>,
}

/// The quantities of one evaluation of the closed-loop vector field.
#[derive(Clone, Copy, Debug, Default)]
pub struct FieldSample {
    /// Storage function V (J).
    pub storage: f64,
    /// Power terms (W).
    pub powers: PowerTerms,
}

impl Simulation {
    /// Sets up a simulation from initial state `(q0, q_dot0)` (all DoF). Allocates the
    /// trace for the whole run.
    ///
    /// # Errors
    /// Inconsistent sizes or settings.
    pub fn new(
        plant: Model,
        controller: Controller,
        inputs: Inputs,
        settings: SimulationSettings,
        q0: DVector<f64>,
        q_dot0: DVector<f64>,
    ) -> Result<Self, SimulationError> {
        let nv = plant.dof();
        let (m, n) = (plant.base_dof(), plant.arm_dof());
        let c = controller.model();
        if c.base_dof() != m || c.arm_dof() != n {
            return Err(SimulationError::Invalid(format!(
                "plant has {m} base + {n} arm DoF, controller model {} + {}",
                c.base_dof(),
                c.arm_dof()
            )));
        }
        if q0.len() != nv || q_dot0.len() != nv {
            return Err(SimulationError::Invalid(format!(
                "initial state must have {nv} entries, got {} and {}",
                q0.len(),
                q_dot0.len()
            )));
        }
        if q0.iter().chain(q_dot0.iter()).any(|v| !v.is_finite()) {
            return Err(SimulationError::Invalid("initial state is not finite".into()));
        }
        if inputs.target.len() != controller.task().target_len() {
            return Err(SimulationError::Invalid(format!(
                "target signal has {} components, the {} task needs {}",
                inputs.target.len(),
                controller.task().kind_name(),
                controller.task().target_len()
            )));
        }
        if inputs.wrench.len() != 6 {
            return Err(SimulationError::Invalid(format!(
                "wrench signal must have 6 components (force, moment), got {}",
                inputs.wrench.len()
            )));
        }
        if inputs.wrench_frame >= plant.frames().len() {
            return Err(SimulationError::Invalid("wrench frame does not exist".into()));
        }
        let s = &settings;
        if !(s.step.is_finite() && s.step > 0.0 && s.duration.is_finite() && s.duration >= 0.0) {
            return Err(SimulationError::Invalid(format!(
                "step {} s and duration {} s must be positive and finite",
                s.step, s.duration
            )));
        }
        if let ControlMode::Sampled { rate } = s.control {
            if !(rate.is_finite() && rate > 0.0) {
                return Err(SimulationError::Invalid(format!(
                    "control rate {rate} Hz must be positive"
                )));
            }
            if let Some(message) = control_rate_problem(rate, s.step) {
                return Err(SimulationError::Invalid(format!("control rate: {message}")));
            }
        }
        if s.record_every == 0 {
            return Err(SimulationError::Invalid("record_every must be at least 1".into()));
        }
        let steps = (s.duration / s.step).round() as usize;
        if steps > 50_000_000 {
            return Err(SimulationError::Invalid(format!("{steps} steps is too many")));
        }
        let rows = steps / s.record_every + 1;
        let columns = Trace::new(&plant, controller.task(), 0).columns.len();
        if let Some(message) = trace_size_problem(rows, columns) {
            return Err(SimulationError::Invalid(message));
        }
        let trace = Trace::new(&plant, controller.task(), rows);
        let z = || DVector::zeros(nv);
        let wrench = &inputs.wrench;
        let wrench_is_zero = wrench.offset.iter().chain(&wrench.amplitude).all(|w| *w == 0.0);
        let mut sim = Self {
            plant_data: Data::new(&plant),
            inputs,
            time: 0.0,
            energy: [0.0; POWER_TERMS],
            storage_initial: 0.0,
            stage_q: z(),
            stage_v: z(),
            k_q: [z(), z(), z(), z()],
            k_v: [z(), z(), z(), z()],
            k_e: [[0.0; POWER_TERMS]; 4],
            tau_full: z(),
            tau_ext: z(),
            theta: DVector::zeros(n),
            theta_dot: DVector::zeros(n),
            base_true: DVector::zeros(m),
            rate_scratch: DVector::zeros(m),
            target: [0.0; crate::controller::MAX_TARGET_LEN],
            target_rate: [0.0; crate::controller::MAX_TARGET_LEN],
            target_acceleration: [0.0; crate::controller::MAX_TARGET_LEN],
            wrench: [0.0; 8],
            wrench_rate: [0.0; 8],
            held_tau: DVector::zeros(n),
            wrench_is_zero,
            next_sample: 0,
            steps_done: 0,
            last_storage: 0.0,
            last_powers: PowerTerms::default(),
            true_error: crate::controller::TaskEvaluation::new(controller.task().dim(), nv),
            plant_in_plane: PlanarPath::new(&plant, controller.task()),
            state_in_plane: false,
            trace,
            q: q0,
            q_dot: q_dot0,
            plant,
            // Sampled control with the audit: the law is evaluated afresh at every stage by
            // a copy, so that the storage function and the power terms belong to the stage's
            // state while the applied torque stays the held one (see `field`).
            audit_controller: (settings.energy_audit
                && matches!(settings.control, ControlMode::Sampled { .. }))
            .then(|| Box::new(controller.clone())),
            controller,
            settings,
        };
        // Evaluate at the initial state: storage at t = 0 and the first trace row.
        sim.evaluate_field_at_state()?;
        sim.storage_initial = sim.last_storage;
        sim.record();
        Ok(sim)
    }

    /// Time (s).
    pub fn time(&self) -> f64 {
        self.time
    }
    /// Plant configuration q (base, then arm).
    pub fn q(&self) -> &DVector<f64> {
        &self.q
    }
    /// Plant velocity q̇.
    pub fn q_dot(&self) -> &DVector<f64> {
        &self.q_dot
    }
    /// The controller.
    pub fn controller(&self) -> &Controller {
        &self.controller
    }
    /// The plant model.
    pub fn plant(&self) -> &Model {
        &self.plant
    }
    /// The recorded trace.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }
    /// Consumes the simulation, returning its trace.
    pub fn into_trace(self) -> Trace {
        self.trace
    }
    /// Energy-balance residual now: `V(t) − V(0) − ∫ΣP dt` (J).
    pub fn energy_residual(&self) -> f64 {
        self.last_storage - self.storage_initial - self.energy.iter().sum::<f64>()
    }
    /// Total number of steps of the run.
    pub fn total_steps(&self) -> usize {
        (self.settings.duration / self.settings.step).round() as usize
    }
    /// Steps taken so far.
    pub fn steps_done(&self) -> usize {
        self.steps_done
    }

    /// The closed-loop vector field at (t, q, q̇): writes q̈ into `plant_data.ddq` and
    /// returns storage and powers. With `control` false the held torque is used.
    fn field(
        &mut self,
        t: f64,
        which: Which,
        control: bool,
        audit: bool,
    ) -> Result<FieldSample, SimulationError> {
        let (m, n) = (self.plant.base_dof(), self.plant.arm_dof());
        let (q, v) = match which {
            Which::State => (&self.q, &self.q_dot),
            Which::Stage => (&self.stage_q, &self.stage_v),
        };
        let tl = self.inputs.target.len();
        let at_state = matches!(which, Which::State);
        // The target enters the law, the audit and (at the state) the recorded error; a
        // sampled run's intermediate stages need none of them.
        if control || audit || at_state {
            self.inputs.target.eval(t, &mut self.target[..tl], &mut self.target_rate[..tl]);
        }
        // A feed-forward reads the target's motion: its rate and acceleration, exact from
        // the signal, handed to the controller (and the audit's copy) with the target.
        let feedforward =
            self.controller.settings().feedforward != crate::controller::TargetFeedforward::None;
        if feedforward && (control || audit) {
            self.inputs.target.eval_acceleration(t, &mut self.target_acceleration[..tl]);
            let (rate, acceleration) =
                (&self.target_rate[..tl], Some(&self.target_acceleration[..tl]));
            let set = |c: &mut Controller| c.set_target_rate(rate, acceleration);
            set(&mut self.controller)
                .and_then(|()| self.audit_controller.as_deref_mut().map_or(Ok(()), set))
                .map_err(|source| SimulationError::Control { time: t, source })?;
        }
        // A wrench signal that is zero at all times (offset and amplitude) stays the zeros
        // the buffers start with.
        if !self.wrench_is_zero {
            self.inputs.wrench.eval(t, &mut self.wrench[..6], &mut self.wrench_rate[..6]);
        }
        if control {
            self.theta.as_mut_slice().copy_from_slice(&q.as_slice()[m..m + n]);
            self.theta_dot.as_mut_slice().copy_from_slice(&v.as_slice()[m..m + n]);
            self.base_true.as_mut_slice().copy_from_slice(&q.as_slice()[..m]);
            let out = self
                .controller
                .step(&self.theta, &self.theta_dot, &self.target[..tl], Some(&self.base_true))
                .map_err(|source| SimulationError::Control { time: t, source })?;
            self.held_tau.copy_from(&out.tau);
        }
        // One kinematics pass serves the wrench Jacobian, the storage function, the
        // recorded tool error (at the state) and the dynamics. The audit places every
        // frame; otherwise only the wrench frame (with a wrench) and, at the state, the
        // task frame are placed; an intermediate stage with neither needs only the joints.
        // External joint torques τ_ext = Jᵀ F.
        let wrench_on = self.wrench[..6].iter().any(|w| *w != 0.0);
        // A stage that needs only q̈ leaves the placements to the dynamics, which for a
        // planar model computes them in the plane (`aba_accelerations`).
        // At the state the recorded error needs the task frame: from the 3-D placements,
        // or for a planar plant and task from the in-plane ones the dynamics computes.
        let in_plane = self.plant_in_plane.applies && !(audit || wrench_on);
        let accelerations_only = !(audit || wrench_on || (at_state && !in_plane));
        if at_state {
            self.state_in_plane = accelerations_only;
        }
        if audit {
            forward_kinematics(&self.plant, &mut self.plant_data, q);
        } else if !accelerations_only {
            joint_kinematics(&self.plant, &mut self.plant_data, q);
            if wrench_on {
                update_frame_placement(&self.plant, &mut self.plant_data, self.inputs.wrench_frame);
            }
            if at_state {
                let frame = self.controller.task().frame();
                update_frame_placement(&self.plant, &mut self.plant_data, frame);
            }
        }
        if wrench_on {
            let jac = frame_jacobian(&self.plant, &mut self.plant_data, self.inputs.wrench_frame);
            for c in 0..m + n {
                let mut s = 0.0;
                for r in 0..6 {
                    s += jac[(r, c)] * self.wrench[r];
                }
                self.tau_ext[c] = s;
            }
        } else {
            self.tau_ext.fill(0.0);
        }
        // τ = [−K_b x_b − D_b ẋ_b ; τ_held] + τ_ext, on raw column-major slices.
        let kb = &self.plant.base_stiffness().as_slice()[..m * m];
        let db = &self.plant.base_damping().as_slice()[..m * m];
        let (qs, vs) = (&q.as_slice()[..m + n], &v.as_slice()[..m + n]);
        let tau_ext = &self.tau_ext.as_slice()[..m + n];
        let tau = &mut self.tau_full.as_mut_slice()[..m + n];
        for i in 0..m {
            let mut s = 0.0;
            for j in 0..m {
                s += kb[j * m + i] * qs[j] + db[j * m + i] * vs[j];
            }
            tau[i] = -s + tau_ext[i];
        }
        for ((t, held), ext) in tau[m..].iter_mut().zip(self.held_tau.as_slice()).zip(&tau_ext[m..])
        {
            *t = held + ext;
        }
        let mut sample = FieldSample::default();
        if audit {
            // The law at this instant: the controller's own evaluation in continuous control;
            // under sampled control a fresh one by the audit copy (the applied torque is the
            // held one). The storage function and the power terms are then those of this
            // state, and `hold` carries the applied torque's difference from the law.
            let law = match self.audit_controller.as_deref_mut() {
                Some(audit_controller) => {
                    self.theta.as_mut_slice().copy_from_slice(&q.as_slice()[m..m + n]);
                    self.theta_dot.as_mut_slice().copy_from_slice(&v.as_slice()[m..m + n]);
                    self.base_true.as_mut_slice().copy_from_slice(&q.as_slice()[..m]);
                    audit_controller
                        .step(
                            &self.theta,
                            &self.theta_dot,
                            &self.target[..tl],
                            Some(&self.base_true),
                        )
                        .map_err(|source| SimulationError::Control { time: t, source })?;
                    audit_controller
                }
                None => &mut self.controller,
            };
            sample.storage = storage_function_after_kinematics(
                &self.plant,
                &mut self.plant_data,
                q,
                v,
                law.output(),
            );
            sample.powers = law.power_terms(
                &self.plant,
                q,
                v,
                &self.tau_ext,
                &self.target[..tl],
                &self.target_rate[..tl],
                &mut self.rate_scratch,
            );
            sample.powers.hold =
                hold_power(&v.as_slice()[m..m + n], self.held_tau.as_slice(), law.output());
        }
        if accelerations_only {
            aba_accelerations(&self.plant, &mut self.plant_data, q, v, &self.tau_full)
        } else {
            aba_after_kinematics(&self.plant, &mut self.plant_data, v, &self.tau_full)
        }
        .map_err(|source| SimulationError::Dynamics { time: t, source })?;
        Ok(sample)
    }

    fn evaluate_field_at_state(&mut self) -> Result<(), SimulationError> {
        let control = self.control_due();
        let s = self.field(self.time, Which::State, control, self.settings.energy_audit)?;
        self.last_storage = s.storage;
        self.last_powers = s.powers;
        self.k_q[0].copy_from(&self.q_dot);
        self.k_v[0].copy_from(&self.plant_data.ddq);
        self.k_e[0] = powers_array(&s.powers);
        Ok(())
    }

    fn control_due(&mut self) -> bool {
        match self.settings.control {
            ControlMode::Continuous => true,
            ControlMode::Sampled { rate } => {
                // Sample k happens at t = k / rate; compare step counts to stay exact.
                let t_sample = self.next_sample as f64 / rate;
                if self.time + 0.5 * self.settings.step >= t_sample {
                    self.next_sample += 1;
                    while (self.next_sample as f64 / rate) <= self.time {
                        self.next_sample += 1;
                    }
                    true
                } else {
                    false
                }
            }
        }
    }

    /// Advances one integrator step. The first stage reuses the evaluation made at the end
    /// of the previous step.
    ///
    /// # Errors
    /// A controller or dynamics failure, or a non-finite state.
    pub fn step(&mut self) -> Result<(), SimulationError> {
        let h = self.settings.step;
        let t = self.time;
        let continuous = matches!(self.settings.control, ControlMode::Continuous);
        let nv = self.plant.dof();
        match self.settings.integrator {
            Integrator::Rk4 => {
                let coefficients = [0.5, 0.5, 1.0];
                for stage in 1..4 {
                    let c = coefficients[stage - 1];
                    let (kq, kv) = (
                        &self.k_q[stage - 1].as_slice()[..nv],
                        &self.k_v[stage - 1].as_slice()[..nv],
                    );
                    let (q, v) = (&self.q.as_slice()[..nv], &self.q_dot.as_slice()[..nv]);
                    let stage_q = &mut self.stage_q.as_mut_slice()[..nv];
                    let stage_v = &mut self.stage_v.as_mut_slice()[..nv];
                    for i in 0..nv {
                        stage_q[i] = q[i] + c * h * kq[i];
                        stage_v[i] = v[i] + c * h * kv[i];
                    }
                    let audit = self.settings.energy_audit;
                    let s = self.field(t + c * h, Which::Stage, continuous, audit)?;
                    self.k_q[stage].copy_from(&self.stage_v);
                    self.k_v[stage].copy_from(&self.plant_data.ddq);
                    self.k_e[stage] = powers_array(&s.powers);
                }
                let [k0, k1, k2, k3] = &self.k_q;
                let (k0, k1, k2, k3) = (
                    &k0.as_slice()[..nv],
                    &k1.as_slice()[..nv],
                    &k2.as_slice()[..nv],
                    &k3.as_slice()[..nv],
                );
                for (i, q) in self.q.as_mut_slice()[..nv].iter_mut().enumerate() {
                    *q += h / 6.0 * (k0[i] + 2.0 * k1[i] + 2.0 * k2[i] + k3[i]);
                }
                let [k0, k1, k2, k3] = &self.k_v;
                let (k0, k1, k2, k3) = (
                    &k0.as_slice()[..nv],
                    &k1.as_slice()[..nv],
                    &k2.as_slice()[..nv],
                    &k3.as_slice()[..nv],
                );
                for (i, v) in self.q_dot.as_mut_slice()[..nv].iter_mut().enumerate() {
                    *v += h / 6.0 * (k0[i] + 2.0 * k1[i] + 2.0 * k2[i] + k3[i]);
                }
                for j in 0..POWER_TERMS {
                    self.energy[j] += h / 6.0
                        * (self.k_e[0][j]
                            + 2.0 * self.k_e[1][j]
                            + 2.0 * self.k_e[2][j]
                            + self.k_e[3][j]);
                }
            }
            Integrator::SemiImplicitEuler => {
                for i in 0..nv {
                    self.q_dot[i] += h * self.k_v[0][i];
                    self.q[i] += h * self.q_dot[i];
                }
                for j in 0..POWER_TERMS {
                    self.energy[j] += h * self.k_e[0][j];
                }
            }
        }
        self.steps_done += 1;
        self.time = self.steps_done as f64 * h;
        if self.q.iter().chain(self.q_dot.iter()).any(|v| !v.is_finite()) {
            return Err(SimulationError::NonFinite { time: self.time });
        }
        self.evaluate_field_at_state()?;
        if self.steps_done % self.settings.record_every == 0 {
            self.record();
        }
        Ok(())
    }

    /// Runs to the end, calling `progress(steps_done, total)` every 1000 steps.
    ///
    /// # Errors
    /// As [`Simulation::step`].
    pub fn run(&mut self, mut progress: impl FnMut(usize, usize)) -> Result<(), SimulationError> {
        let total = self.total_steps();
        while self.steps_done < total {
            self.step()?;
            if self.steps_done % 1000 == 0 {
                progress(self.steps_done, total);
            }
        }
        progress(total, total);
        Ok(())
    }

    fn record(&mut self) {
        let tl = self.inputs.target.len();
        // The plant's placements are those of the current state (the last field
        // evaluation was at it); the task error there is what a tool tracker would measure.
        if self.state_in_plane {
            let error = self.true_error.error.as_mut_slice();
            let center = match self.controller.task() {
                crate::controller::Task::Planar(t) => t.angle_center,
                _ => 0.0,
            };
            self.plant_in_plane.task_error(&self.plant_data, &self.target[..tl], center, error);
        } else {
            self.controller.task().evaluate_columns(
                &self.plant_data,
                &self.target[..tl],
                &mut self.true_error,
                0,
            );
        }
        let out = self.controller.output();
        self.trace.push(&trace::Row {
            time: self.time,
            q: &self.q,
            q_dot: &self.q_dot,
            output: out,
            target: &self.target[..tl],
            true_error: &self.true_error.error,
            storage: self.last_storage,
            energy: &self.energy,
            residual: self.energy_residual(),
            variant: self.controller.settings().variant,
        });
    }
}

#[derive(Clone, Copy)]
enum Which {
    State,
    Stage,
}

fn powers_array(p: &PowerTerms) -> [f64; POWER_TERMS] {
    [
        p.arm_damping,
        p.base_damping,
        p.port,
        p.moving_target,
        p.finite_n,
        p.hold,
        p.nullspace_projection,
        p.feedforward,
    ]
}

/// How many power terms the audit integrates.
pub const POWER_TERMS: usize = 8;

/// Names of the power terms, in the order of the energy integrals (`hold`: the zero-order
/// hold's and the torque limiter's power, [`PowerTerms::hold`]; `nullspace_projection`:
/// the projected null-space stiffness's, [`PowerTerms::nullspace_projection`];
/// `feedforward`: a moving target's, [`PowerTerms::feedforward`]).
pub const POWER_TERM_NAMES: [&str; POWER_TERMS] = [
    "arm_damping",
    "base_damping",
    "port",
    "moving_target",
    "finite_n",
    "hold",
    "nullspace_projection",
    "feedforward",
];
