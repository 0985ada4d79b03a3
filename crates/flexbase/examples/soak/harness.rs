//! The soak run (issue 6), shared by the `soak` example and its fast test in
//! `tests/allocations.rs` (through `#[path]`, so the code path cannot rot): one long
//! closed-loop simulation of a shipped soak scenario (`scenarios/soak_paper.toml`,
//! `scenarios/soak_bench_6p7.toml`), stepped through the public `Simulation` API, with
//! the run's bounds checked every step.
//!
//! Bounds (a failed one makes [`SoakReport::failures`] non-empty):
//! - the energy-balance residual `|V(t) − V(0) − ∫ΣP dt|` stays below
//!   [`ENERGY_RESIDUAL_BOUND`] (J) — valid because the scenarios use continuous control
//!   and the controller's model is the plant's;
//! - no allocation after the warm-up (counted by the caller's global allocator);
//! - the state and every torque stay finite (the simulation would stop otherwise);
//! - every joint stays within the limits its model gives (URDF `<limit>`: position,
//!   velocity, and effort for the commanded arm torques); the simulator does not enforce
//!   them, so a violation is what a real robot would have hit;
//! - no drift: the peak base deflection ‖x_b‖_K (√J) and the peak arm speed |θ̇|∞ over the
//!   last tenth of the run are at most 5 % above those over the second tenth (checked when
//!   the run spans at least 20 target periods, so both windows are in the periodic
//!   steady state).

#![allow(dead_code)]

use std::time::Instant;

use flexbase::scenario::{Scenario, ScenarioSpec};
use flexbase::sim::{ControlMode, Shape};

/// The largest energy-balance residual a soak run accepts (J).
pub const ENERGY_RESIDUAL_BOUND: f64 = 1e-6;

/// Which shipped soak scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SoakModel {
    /// `scenarios/soak_paper.toml`: the paper's planar model, N = 3.
    Paper,
    /// `scenarios/soak_bench_6p7.toml`: 6-DoF base, 7-DoF arm, pose task, N = 5.
    Bench6p7,
}

impl SoakModel {
    /// `paper` or `bench_6p7`.
    pub fn name(self) -> &'static str {
        match self {
            SoakModel::Paper => "paper",
            SoakModel::Bench6p7 => "bench_6p7",
        }
    }
    /// Parses `paper` or `bench_6p7`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(SoakModel::Paper),
            "bench_6p7" | "6p7" => Some(SoakModel::Bench6p7),
            _ => None,
        }
    }
}

/// What to run.
#[derive(Clone, Debug)]
pub struct SoakConfig {
    /// The scenario.
    pub model: SoakModel,
    /// Simulated time (s); the scenarios' own is 3600.
    pub duration: f64,
    /// Integrator rate (Hz): RK4 step `1/rate`; the controller runs at every stage.
    pub rate: f64,
    /// Steps before allocations are counted (s of simulated time).
    pub warm_up: f64,
}

impl Default for SoakConfig {
    fn default() -> Self {
        Self { model: SoakModel::Paper, duration: 3600.0, rate: 1000.0, warm_up: 1.0 }
    }
}

/// The outcome of a soak run.
#[derive(Clone, Debug)]
pub struct SoakReport {
    /// Scenario name.
    pub scenario: String,
    /// Simulated time (s).
    pub duration: f64,
    /// RK4 steps taken.
    pub steps: usize,
    /// max |V(t) − V(0) − ∫ΣP dt| over every step (J).
    pub energy_residual_max: f64,
    /// The largest |τ_i| commanded (N·m).
    pub tau_max: f64,
    /// Allocations after the warm-up.
    pub allocations: usize,
    /// Peak resident memory VmHWM (KiB), where `/proc/self/status` exists.
    pub peak_memory_kib: Option<u64>,
    /// Smallest and largest value of each q (base, then arm; m or rad).
    pub q_range: Vec<(f64, f64)>,
    /// The largest |q̇_i| (m/s or rad/s) over all joints.
    pub q_dot_max: f64,
    /// The largest |q̇_i| of each joint (m/s or rad/s).
    pub q_dot_max_joint: Vec<f64>,
    /// The largest |τ_i| of each arm joint (N·m or N).
    pub tau_max_joint: Vec<f64>,
    /// Peak ‖x_b‖_K (√J) in the second and the last tenth of the run.
    pub base_peak: (f64, f64),
    /// Peak |θ̇|∞ (rad/s) in the second and the last tenth of the run.
    pub speed_peak: (f64, f64),
    /// Whether the run was long enough for the drift check.
    pub drift_checked: bool,
    /// The joints' names and model limits (base first, then arm).
    pub joints: Vec<(String, flexbase::JointLimits)>,
    /// The first time (s) some joint left its model limits, and how.
    pub first_limit_violation: Option<(f64, LimitViolation)>,
    /// Wall time (s).
    pub wall_time: f64,
    /// Every bound that failed, described.
    pub failures: Vec<String>,
}

/// The shipped soak scenario, with `duration` and step `1/rate`, one trace row a
/// hundredth of the run (the bounds are checked on every step, not on the trace).
pub fn scenario(config: &SoakConfig) -> Result<Scenario, String> {
    let (text, model) = match config.model {
        SoakModel::Paper => (
            include_str!("../../../../scenarios/soak_paper.toml"),
            flexbase::builtin::paper_model(),
        ),
        SoakModel::Bench6p7 => (
            include_str!("../../../../scenarios/soak_bench_6p7.toml"),
            flexbase::io::model_from_urdf_str(
                include_str!("../../../../models/bench_6p7.urdf"),
                Some(include_str!("../../../../models/bench_6p7.overlay.toml")),
            )
            .map_err(|e| format!("models/bench_6p7: {e}"))?,
        ),
    };
    if !(config.rate.is_finite() && config.rate > 0.0) {
        return Err(format!("--rate must be finite and positive, got {}", config.rate));
    }
    let mut spec = ScenarioSpec::from_toml_str(text).map_err(|e| e.to_string())?;
    let step = 1.0 / config.rate;
    let steps = (config.duration / step).round().max(1.0);
    spec.simulation.duration = Some(config.duration);
    spec.simulation.step = Some(step);
    spec.simulation.record_every = Some(((steps / 100.0).floor() as usize).max(1));
    spec.simulation.energy_audit = Some(true);
    let scenario = spec.build(model).map_err(|e| format!("{}: {e}", spec.name))?;
    if scenario.settings.control != ControlMode::Continuous {
        return Err("the soak scenarios must use continuous control".into());
    }
    Ok(scenario)
}

/// Runs the soak. `allocations()` returns the allocator's running count; `progress(t)`
/// is called at every tenth of the run with the simulated time (s), outside the counted
/// stretches, so it may allocate.
pub fn run(
    config: &SoakConfig,
    allocations: fn() -> usize,
    mut progress: impl FnMut(f64, f64),
) -> Result<SoakReport, String> {
    let scenario = scenario(config)?;
    let name = scenario.name.clone();
    let period = match scenario.inputs.target.shape {
        Shape::Oscillation { period, .. } => Some(period),
        _ => None,
    };
    let start = Instant::now();
    let mut sim = scenario.into_simulation().map_err(|e| format!("{name}: {e}"))?;
    let total = sim.total_steps();
    let (m, nv) = (sim.plant().base_dof(), sim.plant().dof());
    let kb = sim.plant().base_stiffness().clone();
    let joints: Vec<(String, flexbase::JointLimits)> =
        sim.plant().joints().iter().map(|j| (j.name.clone(), j.limits)).collect();
    let step = 1.0 / config.rate;
    let warm_up = ((config.warm_up / step).round() as usize).min(total);
    let tenth = (total / 10).max(1);
    let mut report = SoakReport {
        scenario: name.clone(),
        duration: config.duration,
        steps: 0,
        energy_residual_max: sim.energy_residual().abs(),
        tau_max: 0.0,
        allocations: 0,
        peak_memory_kib: None,
        q_range: sim.q().iter().map(|&q| (q, q)).collect(),
        q_dot_max: 0.0,
        q_dot_max_joint: vec![0.0; nv],
        tau_max_joint: vec![0.0; nv - m],
        base_peak: (0.0, 0.0),
        speed_peak: (0.0, 0.0),
        drift_checked: false,
        joints: joints.clone(),
        first_limit_violation: None,
        wall_time: 0.0,
        failures: Vec::new(),
    };
    let mut failure = None;
    while sim.steps_done() < total && failure.is_none() {
        // Step to the next tenth (or the end of the warm-up) with the counter running.
        let done = sim.steps_done();
        let chunk_end = if done < warm_up { warm_up } else { ((done / tenth) + 1) * tenth };
        let chunk_end = chunk_end.min(total);
        let counted = done >= warm_up;
        let before = allocations();
        while sim.steps_done() < chunk_end {
            if let Err(e) = sim.step() {
                failure = Some(e);
                break;
            }
            let k = sim.steps_done();
            report.energy_residual_max =
                report.energy_residual_max.max(sim.energy_residual().abs());
            for (i, &t) in sim.controller().output().tau.iter().enumerate() {
                report.tau_max = report.tau_max.max(t.abs());
                report.tau_max_joint[i] = report.tau_max_joint[i].max(t.abs());
            }
            let (q, q_dot) = (sim.q(), sim.q_dot());
            let mut base = 0.0;
            for i in 0..m {
                for j in 0..m {
                    base += q[i] * kb[(i, j)] * q[j];
                }
            }
            let base = base.max(0.0).sqrt();
            let mut speed = 0.0_f64;
            for i in 0..nv {
                let r = &mut report.q_range[i];
                r.0 = r.0.min(q[i]);
                r.1 = r.1.max(q[i]);
                report.q_dot_max = report.q_dot_max.max(q_dot[i].abs());
                report.q_dot_max_joint[i] = report.q_dot_max_joint[i].max(q_dot[i].abs());
                if i >= m {
                    speed = speed.max(q_dot[i].abs());
                }
            }
            if report.first_limit_violation.is_none() {
                report.first_limit_violation =
                    limit_violation(&joints, q, q_dot, &report.tau_max_joint, m)
                        .map(|what| (sim.time(), what));
            }
            let window = (k - 1) / tenth;
            if window == 1 {
                report.base_peak.0 = report.base_peak.0.max(base);
                report.speed_peak.0 = report.speed_peak.0.max(speed);
            } else if window >= 9 {
                report.base_peak.1 = report.base_peak.1.max(base);
                report.speed_peak.1 = report.speed_peak.1.max(speed);
            }
        }
        if counted {
            report.allocations += allocations() - before;
        }
        progress(sim.time(), report.energy_residual_max);
    }
    report.steps = sim.steps_done();
    report.wall_time = start.elapsed().as_secs_f64();
    report.peak_memory_kib = peak_memory_kib();
    let f = &mut report.failures;
    if let Some(e) = failure {
        f.push(format!("the simulation stopped: {e}"));
    }
    // NaN fails too.
    if report.energy_residual_max.is_nan() || report.energy_residual_max >= ENERGY_RESIDUAL_BOUND {
        f.push(format!(
            "energy residual {:.3e} J is not below {ENERGY_RESIDUAL_BOUND:e} J",
            report.energy_residual_max
        ));
    }
    if report.allocations != 0 {
        f.push(format!("{} allocations after the warm-up", report.allocations));
    }
    if !report.tau_max.is_finite() {
        f.push(format!("a torque became non-finite ({})", report.tau_max));
    }
    for (i, (name, limits)) in joints.iter().enumerate() {
        let (lo, hi) = report.q_range[i];
        let outside = limits.lower.is_some_and(|l| lo < l) || limits.upper.is_some_and(|u| hi > u);
        if outside {
            f.push(format!(
                "joint `{name}` ranged over [{lo:.4}, {hi:.4}], outside its limits [{}, {}]",
                limits.lower.map_or("-inf".into(), |l| l.to_string()),
                limits.upper.map_or("inf".into(), |u| u.to_string())
            ));
        }
    }
    for (i, (name, limits)) in joints.iter().enumerate() {
        if let Some(v) = limits.velocity.filter(|v| report.q_dot_max_joint[i] > *v) {
            f.push(format!(
                "joint `{name}` moved at up to {:.4}, above its velocity limit {v}",
                report.q_dot_max_joint[i]
            ));
        }
        if let Some(e) = limits.effort.filter(|e| i >= m && report.tau_max_joint[i - m] > *e) {
            f.push(format!(
                "joint `{name}` was commanded up to {:.4}, above its effort limit {e}",
                report.tau_max_joint[i - m]
            ));
        }
    }
    if let Some((t, v)) = &report.first_limit_violation {
        f.push(format!("first limit violation at t = {t:.3} s: {}", v.describe(&joints)));
    }
    report.drift_checked = period.is_some_and(|p| config.duration >= 20.0 * p);
    if report.drift_checked {
        let grew = |(early, late): (f64, f64)| late > 1.05 * early + 1e-12;
        if grew(report.base_peak) {
            f.push(format!(
                "base deflection drifts: peak ‖x_b‖_K {:.6e} √J in the last tenth vs {:.6e} √J in the second",
                report.base_peak.1, report.base_peak.0
            ));
        }
        if grew(report.speed_peak) {
            f.push(format!(
                "arm speed drifts: peak |θ̇| {:.6e} rad/s in the last tenth vs {:.6e} rad/s in the second",
                report.speed_peak.1, report.speed_peak.0
            ));
        }
    }
    Ok(report)
}

/// A joint outside one of its model limits (recorded without allocating, described
/// after the run).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimitViolation {
    /// Joint index (base first, then arm).
    pub joint: usize,
    /// Which limit.
    pub kind: LimitKind,
    /// The value that left it (rad or m, rad/s or m/s, N·m or N).
    pub value: f64,
}

/// Which joint limit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitKind {
    /// Position (`lower`, `upper`).
    Position,
    /// Velocity magnitude.
    Velocity,
    /// Effort magnitude of the commanded arm torque.
    Effort,
}

impl LimitViolation {
    /// One line naming the joint, the value and the limit.
    pub fn describe(&self, joints: &[(String, flexbase::JointLimits)]) -> String {
        let (name, l) = &joints[self.joint];
        let v = self.value;
        match self.kind {
            LimitKind::Position => {
                format!("`{name}` at {v:.4}, limits [{:?}, {:?}]", l.lower, l.upper)
            }
            LimitKind::Velocity => format!("`{name}` moving at {v:.4}, limit {:?}", l.velocity),
            LimitKind::Effort => format!("`{name}` commanded {v:.4}, effort limit {:?}", l.effort),
        }
    }
}

/// The first joint outside its position, velocity or (arm) effort limit.
pub fn limit_violation(
    joints: &[(String, flexbase::JointLimits)],
    q: &nalgebra::DVector<f64>,
    q_dot: &nalgebra::DVector<f64>,
    tau_max: &[f64],
    m: usize,
) -> Option<LimitViolation> {
    for (joint, (_, l)) in joints.iter().enumerate() {
        let at = |kind, value| Some(LimitViolation { joint, kind, value });
        if l.lower.is_some_and(|lo| q[joint] < lo) || l.upper.is_some_and(|hi| q[joint] > hi) {
            return at(LimitKind::Position, q[joint]);
        }
        if l.velocity.is_some_and(|v| q_dot[joint].abs() > v) {
            return at(LimitKind::Velocity, q_dot[joint]);
        }
        if joint >= m && l.effort.is_some_and(|e| tau_max[joint - m] > e) {
            return at(LimitKind::Effort, tau_max[joint - m]);
        }
    }
    None
}

/// VmHWM (KiB) from `/proc/self/status`, or `None` off Linux.
pub fn peak_memory_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}
