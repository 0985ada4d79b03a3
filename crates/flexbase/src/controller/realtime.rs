//! The controller as a real-time component: a slice-based step into caller memory
//! ([`Controller::step_into`]), the fault policy that decides what is commanded when a cycle
//! has no usable sample, the continuous fall-back from a non-contracting estimate, and
//! gain and target changes between steps, validated in place and optionally blended.
//!
//! Everything here is allocation-free after [`Controller::new`] (the counting-allocator test
//! `tests/allocations.rs` covers every branch) and panic-free for any input: a bad sample is a
//! value ([`StepError`]) with a safe torque already written.
//!
//! # The fault policy
//!
//! A cycle is faulty when its sample cannot be used: a wrong length, NaN or ±∞ in θ, θ̇, the
//! target or the period, a missing base deflection for the ideal variant, a non-finite law
//! output, or no sample at all ([`Controller::step_without_sample`], for a lost or stale
//! one). For a torque-controlled arm without brakes a zero torque drops the arm, so the
//! default [`FaultPolicy::HoldThenGravity`] holds the last good torque for `hold_cycles`
//! cycles, then ramps linearly over `ramp_time` to the gravity compensation of the last good
//! cycle, `g_m(x̄_b, θ)` at its estimate and angles, and holds that. [`FaultPolicy::Zero`]
//! commands zero torque at once (for robots whose brakes engage). When good samples return,
//! the command blends from the last fault torque to the law over `recovery_time` (s), so τ
//! has no jump. Torque rate and magnitude limits apply to the fault torque too (the `Zero`
//! policy bypasses the rate limit: zero is meant at once).
//!
//! # The continuous fall-back
//!
//! A non-contracting estimate (Assumption 2 violated) used to switch the law to x̄ = 0 at
//! once, so τ jumped by about `g_m(x̄) − g_m(0)` and could chatter at the threshold. Now each
//! switch of mode starts a cross-fade of the base point the law is evaluated at, from where
//! it was at the switch, `x_s`, to the new mode's goal (0 in fall-back, the fresh estimate
//! x̄_b outside it): `x = (1 − c)·x_s + c·goal`, with `c` rising from 0 to 1 by
//! `dt / fallback_blend_time` per cycle. The base point, and so τ, is continuous at every
//! switch, and moves per cycle by at most `dt / fallback_blend_time` of the distance plus the
//! goal's own change. Fall-back is entered when the step ratio reaches `divergence_ratio` and
//! left only when it is below `divergence_ratio − fallback_hysteresis`. Outside fall-back
//! with the cross-fade done the law is the paper's, bit-identical;
//! `fallback_blend_time = 0` restores the instant switch.
//!
//! # Torque output conventions
//!
//! Robots whose firmware adds the gravity torque of the fixed-base arm (libfranka adds
//! `g(θ)` of its own model) must not get it twice: with
//! [`TorqueOutput::WithoutFixedBaseGravity`] the step writes `τ − g_m(0, θ)`, the command
//! minus the arm's gravity torque at zero base deflection (the robot's own term, up to the
//! difference of its model and ours), so that `firmware g(θ) + τ_out = τ`. Limits apply to
//! the total τ, the torque the motors produce.

use nalgebra::DVector;

use super::{ControlError, Controller, ControllerConfigError, EstimateStatus, TaskPotential};
use crate::controller::task::Task;
use crate::data::Data;

/// What the controller commands when a cycle's sample cannot be used (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum FaultPolicy {
    /// Hold the last good torque for `hold_cycles` cycles, then ramp linearly over
    /// `ramp_time` (s) to the last good gravity compensation `g_m(x̄_b, θ)` and hold it. The
    /// default (20 cycles, 0.5 s): safe for a torque-controlled arm without brakes.
    HoldThenGravity {
        /// Faulty cycles during which the last good torque is held (0: ramp at once).
        hold_cycles: u32,
        /// Duration of the ramp to gravity compensation (s, ≥ 0; 0: switch at once).
        ramp_time: f64,
    },
    /// Zero torque at once (only for a robot whose brakes hold the arm).
    Zero,
}

/// The default policy's hold: 20 cycles (20 ms at 1 kHz), long enough to ride out a burst
/// of bad samples unchanged, short enough that an arm that moved is not held long at a stale
/// torque.
pub const DEFAULT_HOLD_CYCLES: u32 = 20;
/// The default policy's ramp to gravity compensation (s): slow against the arm's dynamics,
/// so the change of torque does not excite it.
pub const DEFAULT_RAMP_TIME: f64 = 0.5;

impl Default for FaultPolicy {
    fn default() -> Self {
        FaultPolicy::HoldThenGravity {
            hold_cycles: DEFAULT_HOLD_CYCLES,
            ramp_time: DEFAULT_RAMP_TIME,
        }
    }
}

/// What the fault policy did in a step ([`StepInfo::fault_action`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[repr(u8)]
// Not #[non_exhaustive]: the C ABI mirrors it one to one (FlexbaseFaultAction), and a new
// action must fail to compile there rather than map to an old one.
pub enum FaultAction {
    /// A good sample: the law's torque.
    #[default]
    None = 0,
    /// A faulty cycle: the last good torque held.
    Hold = 1,
    /// A faulty cycle: ramping from the held torque to gravity compensation.
    RampToGravity = 2,
    /// A faulty cycle: the last good gravity compensation.
    Gravity = 3,
    /// A faulty cycle: zero torque ([`FaultPolicy::Zero`], or no good cycle yet).
    Zero = 4,
    /// A good sample after faults: blending from the fault torque back to the law.
    Recovering = 5,
}

impl FaultAction {
    /// A short snake-case name for reports: `none`, `hold`, `ramp_to_gravity`, `gravity`,
    /// `zero`, `recovering`.
    pub fn name(&self) -> &'static str {
        match self {
            FaultAction::None => "none",
            FaultAction::Hold => "hold",
            FaultAction::RampToGravity => "ramp_to_gravity",
            FaultAction::Gravity => "gravity",
            FaultAction::Zero => "zero",
            FaultAction::Recovering => "recovering",
        }
    }
}

/// Which torque [`Controller::step_into`] writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum TorqueOutput {
    /// The whole command τ (N·m, N): for a robot that adds nothing of its own.
    #[default]
    Total,
    /// `τ − g_m(0, θ)`: for firmware that adds the fixed-base arm's gravity torque itself
    /// (libfranka). The sign: the robot's torque is `g_firmware(θ) + τ_out`.
    WithoutFixedBaseGravity,
}

/// What one real-time step did; returned by [`Controller::step_into`] and carried by
/// [`StepError`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct StepInfo {
    /// What the fault policy did.
    pub fault_action: FaultAction,
    /// Consecutive faulty cycles up to and including this one (0 for a good sample).
    pub fault_cycles: u32,
    /// The period `dt` exceeded `overrun_factor · control_period` (or was not a finite
    /// positive number): the rate limit and the blends used the capped period.
    pub overrun: bool,
    /// The estimate's outcome (`NotEstimated` on a faulty cycle).
    pub status: EstimateStatus,
    /// Estimate iterations (or Newton steps) used.
    pub iterations: usize,
    /// Whether the estimate met its tolerance.
    pub converged: bool,
    /// Whether a torque rate or magnitude limit changed τ.
    pub saturated: bool,
    /// The continuous fall-back's progress: in fall-back the cross-fade towards x̄ = 0 (1:
    /// the law at x̄ = 0); leaving it, what remains of the cross-fade back (0: the law at the
    /// estimate x̄_b, the paper's).
    pub fallback_weight: f64,
    /// In fall-back: the last estimate did not contract, or the step ratio has not yet
    /// dropped below `divergence_ratio − fallback_hysteresis`.
    pub in_fallback: bool,
    /// A gain or target blend is in progress.
    pub blending: bool,
    /// The pose task's rotation error exceeds 170° ([`super::ControlOutput::target_near_half_turn`]).
    pub target_near_half_turn: bool,
}

/// A step whose sample could not be used: why, and what was commanded instead (the torque
/// is already written, per the fault policy; never NaN).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("{error} (fault policy: {})", info.fault_action.name())]
pub struct StepError {
    /// Why the sample could not be used.
    pub error: ControlError,
    /// What the step did instead.
    pub info: StepInfo,
}

/// A blend of a value from `from` to `goal` over `duration` seconds.
#[derive(Clone, Debug)]
struct Blend {
    from: Vec<f64>,
    goal: Vec<f64>,
    elapsed: f64,
    duration: f64,
    active: bool,
}

impl Blend {
    fn new(len: usize) -> Self {
        Self {
            from: vec![0.0; len],
            goal: vec![0.0; len],
            elapsed: 0.0,
            duration: 0.0,
            active: false,
        }
    }

    /// Starts a blend from `current` to `goal` (both of the blend's length).
    fn start(&mut self, current: &[f64], goal: &[f64], duration: f64) {
        self.from.copy_from_slice(current);
        self.goal.copy_from_slice(goal);
        self.elapsed = 0.0;
        self.duration = duration;
        self.active = duration > 0.0;
    }

    /// Advances by `dt` and returns the blend fraction in [0, 1] (C¹ smoothstep); ends the
    /// blend at 1.
    fn advance(&mut self, dt: f64) -> f64 {
        if !self.active {
            return 1.0;
        }
        self.elapsed += dt;
        let u = (self.elapsed / self.duration).clamp(0.0, 1.0);
        if u >= 1.0 {
            self.active = false;
            return 1.0;
        }
        u * u * (3.0 - 2.0 * u)
    }

    /// `out = (1 − s)·from + s·goal`.
    fn mix(&self, s: f64, out: &mut [f64]) {
        for ((o, a), b) in out.iter_mut().zip(&self.from).zip(&self.goal) {
            *o = if s >= 1.0 { *b } else { (1.0 - s) * a + s * b };
        }
    }
}

/// The real-time state of a [`Controller`]: fault policy, fall-back, blends, stored target.
/// Sized once in [`Controller::new`].
#[derive(Clone, Debug)]
pub(super) struct RealtimeState {
    /// The stored target (task coordinates), used when a step gets none.
    pub(super) target: Vec<f64>,
    pub(super) has_target: bool,
    target_blend: Blend,
    stiffness_blend: Blend,
    damping_blend: Blend,
    /// Null-space `K_n`, `D_n` (column-major n×n each) and `θ_n`, concatenated.
    nullspace_blend: Blend,
    /// Scratch for validating an r×r or n×n matrix in place (the largest of them).
    check: Vec<f64>,
    /// Scratch for the blended gains (the largest of r·r and 2n² + n), and for a goal.
    mixed: Vec<f64>,
    goal_scratch: Vec<f64>,
    /// The fault policy's memory ([`super::fault::Faults`]).
    pub(super) faults: super::fault::Faults,
    /// The continuous fall-back ([`super::fallback::Fallback`]).
    pub(super) fallback: super::fallback::Fallback,
    /// A second data for g_m(0, θ) (only with `WithoutFixedBaseGravity`).
    pub(super) fixed_data: Option<Box<Data>>,
    pub(super) fixed_q: DVector<f64>,
}

impl RealtimeState {
    pub(super) fn new(
        nv: usize,
        m: usize,
        n: usize,
        r: usize,
        target_len: usize,
        fixed: Option<Data>,
    ) -> Self {
        Self {
            target: vec![0.0; target_len],
            has_target: false,
            target_blend: Blend::new(target_len),
            stiffness_blend: Blend::new(r * r),
            damping_blend: Blend::new(r * r),
            nullspace_blend: Blend::new(2 * n * n + n),
            check: vec![0.0; (r * r).max(n * n)],
            mixed: vec![0.0; (r * r).max(2 * n * n + n)],
            goal_scratch: vec![0.0; 2 * n * n + n],
            faults: super::fault::Faults::new(n),
            fallback: super::fallback::Fallback::new(m),
            fixed_data: fixed.map(Box::new),
            fixed_q: DVector::zeros(nv),
        }
    }

    fn blending(&self) -> bool {
        self.gain_blending() || self.target_blend.active
    }

    fn gain_blending(&self) -> bool {
        self.stiffness_blend.active || self.damping_blend.active || self.nullspace_blend.active
    }

    /// Forgets faults, fall-back and recovery (blends keep going).
    pub(super) fn reset(&mut self) {
        self.faults.reset();
        self.fallback.reset();
    }
}

/// Whether the symmetric `r×r` column-major `a` is positive definite (`semi`: positive
/// semi-definite to `1e-12·max|a|`), by a Cholesky factorisation in `work` (r·r); finite and
/// symmetric to `1e-12·max|a|`. Allocation-free.
fn is_spd_in_place(a: &[f64], r: usize, semi: bool, work: &mut [f64]) -> bool {
    if a.len() != r * r || a.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let scale = a.iter().fold(0.0_f64, |s, v| s.max(v.abs())).max(1e-300);
    for j in 0..r {
        for i in 0..r {
            if (a[j * r + i] - a[i * r + j]).abs() > 1e-12 * scale {
                return false;
            }
        }
    }
    let shift = if semi { 1e-12 * scale } else { 0.0 };
    let w = &mut work[..r * r];
    w.copy_from_slice(a);
    for j in 0..r {
        let mut d = w[j * r + j] + shift;
        for k in 0..j {
            d -= w[k * r + j] * w[k * r + j];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let l = d.sqrt();
        w[j * r + j] = l;
        for i in j + 1..r {
            let mut s = w[j * r + i];
            for k in 0..j {
                s -= w[k * r + i] * w[k * r + j];
            }
            w[j * r + i] = s / l;
        }
    }
    true
}

fn check_blend_time(setting: &'static str, blend_time: f64) -> Result<(), ControllerConfigError> {
    if blend_time.is_finite() && blend_time >= 0.0 {
        Ok(())
    } else {
        Err(ControllerConfigError::InvalidSetting {
            setting,
            value: blend_time,
            reason: "blend time must be finite and non-negative (s)",
        })
    }
}

impl Controller {
    /// The real-time control step: the law at the sample (θ in rad or m, θ̇ in rad/s or
    /// m/s, one entry per arm joint) written into `tau_out` (n; N·m, N) in the
    /// [`TorqueOutput`] convention of the settings. `dt` (s) is the actual period since the
    /// last step; it drives the torque rate limit and the blends, and a `dt` above
    /// `overrun_factor · control_period` is reported as an overrun ([`StepInfo::overrun`])
    /// and capped there. `target` (task coordinates, as [`Controller::step`]) replaces the
    /// stored target and ends a target blend; `None` uses the stored one (see
    /// [`Controller::set_target`]). `base_deflection` (m, rad) is read only by the ideal
    /// variant. The full output stays readable with [`Controller::output`].
    ///
    /// Allocation-free and panic-free; the cost is bounded by the iteration cap.
    ///
    /// # Errors
    /// A sample that cannot be used ([`StepError`]): `tau_out` then holds what the fault
    /// policy commands (never NaN), and the error carries the [`StepInfo`]. Only a `tau_out`
    /// of the wrong length (a caller bug) leaves it unwritten.
    pub fn step_into(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_dot: &[f64],
        target: Option<&[f64]>,
        base_deflection: Option<&[f64]>,
        tau_out: &mut [f64],
    ) -> Result<StepInfo, StepError> {
        self.check_tau_out(tau_out)?;
        let (dt, overrun) = self.effective_period(dt);
        let result = self.sample_step(dt, theta, theta_dot, target, base_deflection);
        let info = match result {
            Ok(()) => {
                self.after_good_step(dt);
                self.good_step_info(overrun)
            }
            Err(error) => {
                let info = self.fault_step(dt, overrun);
                self.write_command(tau_out);
                return Err(StepError { error, info });
            }
        };
        self.write_command(tau_out);
        Ok(info)
    }

    /// `tau_out` must hold n values (a caller bug otherwise, reported without a step).
    #[inline]
    fn check_tau_out(&self, tau_out: &[f64]) -> Result<(), StepError> {
        let n = self.model.arm_dof();
        if tau_out.len() == n {
            return Ok(());
        }
        let error = ControlError::WrongLength { input: "tau_out", expected: n, got: tau_out.len() };
        Err(StepError { error, info: StepInfo::default() })
    }

    /// A cycle without a fresh sample (lost, or stale: the driver repeated an old one):
    /// runs the fault policy and writes its torque into `tau_out` (n; N·m, N) in the
    /// [`TorqueOutput`] convention. `dt` (s) as in [`Controller::step_into`].
    ///
    /// # Errors
    /// Always a [`StepError`] (`NoSample`) carrying what the policy did; a `tau_out` of the
    /// wrong length is left unwritten.
    pub fn step_without_sample(
        &mut self,
        dt: f64,
        tau_out: &mut [f64],
    ) -> Result<StepInfo, StepError> {
        self.check_tau_out(tau_out)?;
        let (dt, overrun) = self.effective_period(dt);
        let info = self.fault_step(dt, overrun);
        self.write_command(tau_out);
        Err(StepError { error: ControlError::NoSample, info })
    }

    /// The period the limits and blends use, and whether `dt` overran: a `dt` that is not
    /// finite and positive counts as the nominal period and an overrun; one above
    /// `overrun_factor · control_period` is capped there.
    pub(super) fn effective_period(&self, dt: f64) -> (f64, bool) {
        let nominal = self.settings.control_period;
        let cap = self.settings.overrun_factor * nominal;
        if !(dt.is_finite() && dt > 0.0) {
            (nominal, true)
        } else if dt > cap {
            (cap, true)
        } else {
            (dt, false)
        }
    }

    /// A target of the task's length, finite, and valid for the task (a unit quaternion).
    fn check_target(&self, target: &[f64]) -> Result<(), ControlError> {
        let len = self.task.target_len();
        if target.len() != len {
            return Err(ControlError::WrongLength {
                input: "target",
                expected: len,
                got: target.len(),
            });
        }
        if target.iter().any(|v| !v.is_finite()) || !self.task.target_is_valid(target) {
            return Err(ControlError::NonFiniteInput { input: "target" });
        }
        Ok(())
    }

    /// The target for this step: the given one (stored, ending a blend) or the stored one
    /// advanced by `dt`. `None` when neither exists (no target was ever given).
    fn resolve_target(&mut self, dt: f64, target: Option<&[f64]>) -> Result<(), ControlError> {
        match target {
            Some(t) => {
                self.check_target(t)?;
                self.rt.target.copy_from_slice(t);
                self.rt.has_target = true;
                self.rt.target_blend.active = false;
            }
            None if !self.rt.has_target => return Err(ControlError::NoTarget),
            None => {
                if self.rt.target_blend.active {
                    let s = self.rt.target_blend.advance(dt);
                    let rt = &mut self.rt;
                    rt.target_blend.mix(s, &mut rt.target);
                    if let Task::Pose(_) = self.task {
                        normalize_quaternion(&mut self.rt.target[3..7]);
                    }
                }
            }
        }
        Ok(())
    }

    /// The law at a sample, into the stored output (τ after limits). On error nothing of
    /// the output is meaningful; the caller runs the fault policy.
    fn sample_step(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_dot: &[f64],
        target: Option<&[f64]>,
        base_deflection: Option<&[f64]>,
    ) -> Result<(), ControlError> {
        self.advance_gain_blends(dt);
        self.resolve_target(dt, target)?;
        // The stored target is moved out for the law's borrow and put back.
        let target = std::mem::take(&mut self.rt.target);
        let result = self.law_step(dt, theta, theta_dot, &target, base_deflection);
        self.rt.target = target;
        result
    }

    /// After a good law step: the recovery blend and the record of the good cycle.
    #[inline]
    pub(super) fn after_good_step(&mut self, dt: f64) {
        let faults = &mut self.rt.faults;
        if faults.recovering() {
            let recovery = self.settings.recovery_time;
            if faults.recover(dt, recovery, self.output.tau.as_mut_slice()) {
                self.limiter.apply_magnitude(&self.settings, &mut self.output);
            }
        }
        let o = &self.output;
        let fixed = (self.settings.torque_output == TorqueOutput::WithoutFixedBaseGravity)
            .then(|| o.tau_fixed_base_gravity.as_slice());
        faults.record_good(o.tau.as_slice(), o.tau_gravity.as_slice(), fixed);
    }

    /// What a good step did (after [`Controller::after_good_step`]).
    fn good_step_info(&self, overrun: bool) -> StepInfo {
        let d = &self.output.diagnostics;
        StepInfo {
            fault_action: if self.rt.faults.recovering() {
                FaultAction::Recovering
            } else {
                FaultAction::None
            },
            fault_cycles: 0,
            overrun,
            status: d.status,
            iterations: d.iterations,
            converged: d.converged,
            saturated: self.output.saturated,
            fallback_weight: self.rt.fallback.weight(),
            in_fallback: self.rt.fallback.active(),
            blending: self.rt.blending(),
            target_near_half_turn: self.output.target_near_half_turn,
        }
    }

    /// A faulty cycle: the policy's command ([`super::fault::Faults::command`]; total) into
    /// the output, limited, the law's parts zeroed.
    pub(super) fn fault_step(&mut self, dt: f64, overrun: bool) -> StepInfo {
        let rt = &mut self.rt;
        let o = &mut self.output;
        o.tau_gravity.fill(0.0);
        o.tau_stiffness.fill(0.0);
        o.tau_damping.fill(0.0);
        o.tau_nullspace.fill(0.0);
        o.tau_fixed_base_gravity.copy_from_slice(rt.faults.good_fixed_gravity());
        o.diagnostics = Default::default();
        let action = rt.faults.command(self.settings.fault_policy, dt, o.tau.as_mut_slice());
        if action == FaultAction::Zero {
            // Zero at once: past the rate limit.
            o.tau_fixed_base_gravity.fill(0.0);
            o.saturated = false;
            o.torque_limited.fill(false);
            o.rate_limited.fill(false);
            self.limiter.record(&o.tau);
        } else {
            self.limiter.apply(&self.settings, dt, &mut self.output);
        }
        let rt = &mut self.rt;
        rt.faults.end_fault(self.output.tau.as_slice());
        StepInfo {
            fault_action: action,
            fault_cycles: rt.faults.fault_cycles(),
            overrun,
            status: EstimateStatus::NotEstimated,
            iterations: 0,
            converged: false,
            saturated: self.output.saturated,
            fallback_weight: rt.fallback.weight(),
            in_fallback: rt.fallback.active(),
            blending: rt.blending(),
            target_near_half_turn: false,
        }
    }

    /// `tau_out = τ` or `τ − g_m(0, θ)` per [`TorqueOutput`].
    fn write_command(&self, tau_out: &mut [f64]) {
        let o = &self.output;
        for i in 0..tau_out.len() {
            tau_out[i] = match self.settings.torque_output {
                TorqueOutput::Total => o.tau[i],
                TorqueOutput::WithoutFixedBaseGravity => o.tau[i] - o.tau_fixed_base_gravity[i],
            };
        }
    }

    /// The stored target (task coordinates): the last one given, or where a
    /// [`Controller::set_target`] blend is now; `None` before any.
    pub fn stored_target(&self) -> Option<&[f64]> {
        self.rt.has_target.then_some(&self.rt.target[..])
    }

    /// Sets the stored target (task coordinates, as [`Controller::step`]) that steps without
    /// a target use, reached over `blend_time` (s) by a C¹ smoothstep from the current stored
    /// target (linear in position and angle, normalised-linear in the quaternion of a pose
    /// target); `blend_time = 0`, or no stored target yet, sets it at once. Allocation-free.
    ///
    /// # Errors
    /// A wrong length, a non-finite value or a non-unit quaternion (`target`), or a blend
    /// time that is not finite and non-negative (`blend_time`); nothing is changed then.
    pub fn set_target(&mut self, target: &[f64], blend_time: f64) -> Result<(), ControlError> {
        self.check_target(target)?;
        let len = target.len();
        if !(blend_time.is_finite() && blend_time >= 0.0) {
            return Err(ControlError::NonFiniteInput { input: "blend_time" });
        }
        if !self.rt.has_target || blend_time == 0.0 {
            self.rt.target.copy_from_slice(target);
            self.rt.has_target = true;
            self.rt.target_blend.active = false;
            return Ok(());
        }
        let rt = &mut self.rt;
        let mut goal = [0.0; 8];
        goal[..len].copy_from_slice(target);
        if let Task::Pose(_) = self.task {
            // The shorter way round: q and −q are the same orientation.
            let dot: f64 = (3..7).map(|i| rt.target[i] * goal[i]).sum();
            if dot < 0.0 {
                goal[3..7].iter_mut().for_each(|v| *v = -*v);
            }
        }
        let current = std::mem::take(&mut rt.target);
        rt.target_blend.start(&current, &goal[..len], blend_time);
        rt.target = current;
        Ok(())
    }

    /// Sets the task stiffness `K_d` (r×r column-major; N/m, N·m/rad; planar and position
    /// tasks 3×3, the pose task 6×6 block-diagonal translational then rotational), reached
    /// over `blend_time` (s) by a smoothstep blend (a convex combination of SPD matrices stays
    /// SPD). Validated in place: symmetric positive definite and finite. Allocation-free.
    /// A blend makes the controller's potential time-varying: the passivity storage and the
    /// simulator's energy audit do not account for it.
    ///
    /// # Errors
    /// The wrong size, not SPD, or a bad blend time; nothing is changed then.
    pub fn set_task_stiffness(
        &mut self,
        stiffness: &[f64],
        blend_time: f64,
    ) -> Result<(), ControllerConfigError> {
        self.check_builtin_gains()?;
        let r = self.task.dim();
        self.check_gain("task stiffness", stiffness, r, false, blend_time)?;
        if let Task::Pose(_) = self.task {
            for j in 0..6 {
                for i in 0..6 {
                    if (i < 3) != (j < 3) && stiffness[j * 6 + i] != 0.0 {
                        return Err(ControllerConfigError::InvalidSetting {
                            setting: "task stiffness",
                            value: stiffness[j * 6 + i],
                            reason: "the pose task's stiffness is block-diagonal (translational, rotational): off-diagonal blocks must be 0",
                        });
                    }
                }
            }
        }
        let rt = &mut self.rt;
        let mut current = std::mem::take(&mut rt.mixed);
        read_task_stiffness(&self.task, &mut current[..r * r]);
        rt.stiffness_blend.start(&current[..r * r], stiffness, blend_time);
        rt.mixed = current;
        if blend_time == 0.0 {
            write_task_stiffness(&mut self.task, stiffness);
        }
        Ok(())
    }

    /// Sets the task damping `D_d` (r×r column-major; N·s/m, N·m·s/rad), over `blend_time`
    /// (s) as [`Controller::set_task_stiffness`]. Validated in place: symmetric positive
    /// definite and finite. Allocation-free.
    ///
    /// # Errors
    /// The wrong size, not SPD, or a bad blend time; nothing is changed then.
    pub fn set_task_damping(
        &mut self,
        damping: &[f64],
        blend_time: f64,
    ) -> Result<(), ControllerConfigError> {
        self.check_builtin_gains()?;
        let r = self.task.dim();
        self.check_gain("task damping", damping, r, false, blend_time)?;
        let rt = &mut self.rt;
        let mut current = std::mem::take(&mut rt.mixed);
        current[..r * r].copy_from_slice(&self.task.damping().as_slice()[..r * r]);
        rt.damping_blend.start(&current[..r * r], damping, blend_time);
        rt.mixed = current;
        if blend_time == 0.0 {
            if let Some(d) = task_damping_mut(&mut self.task) {
                d.as_mut_slice().copy_from_slice(damping);
            }
        }
        Ok(())
    }

    /// Sets the null-space potential ([`super::nullspace`]): `K_n` (n×n column-major, SPD;
    /// N·m/rad), `D_n` (n×n, positive semi-definite; N·m·s/rad) and the posture `θ_n` (n;
    /// rad), over `blend_time` (s) as [`Controller::set_task_stiffness`]. A controller built
    /// without one gets one, blended in from zero gains at the new posture. Allocation-free.
    ///
    /// # Errors
    /// Wrong sizes, `K_n` not SPD, `D_n` not PSD, a non-finite posture or a bad blend time;
    /// nothing is changed then.
    pub fn set_nullspace(
        &mut self,
        stiffness: &[f64],
        damping: &[f64],
        posture: &[f64],
        blend_time: f64,
    ) -> Result<(), ControllerConfigError> {
        let n = self.model.arm_dof();
        self.check_gain("nullspace stiffness", stiffness, n, false, blend_time)?;
        self.check_gain("nullspace damping", damping, n, true, blend_time)?;
        if posture.len() != n {
            return Err(ControllerConfigError::WrongLimitLength {
                setting: "nullspace posture",
                expected: n,
                got: posture.len(),
            });
        }
        if let Some((joint, &value)) = posture.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ControllerConfigError::InvalidLimit {
                setting: "nullspace posture",
                joint,
                value,
            });
        }
        let nn = n * n;
        let len = 2 * nn + n;
        let rt = &mut self.rt;
        let (mut current, mut goal) =
            (std::mem::take(&mut rt.mixed), std::mem::take(&mut rt.goal_scratch));
        match &self.settings.nullspace {
            Some(ns) => {
                current[..nn].copy_from_slice(ns.stiffness.as_slice());
                current[nn..2 * nn].copy_from_slice(ns.damping.as_slice());
                current[2 * nn..len].copy_from_slice(ns.posture.as_slice());
            }
            None => {
                current[..2 * nn].fill(0.0);
                current[2 * nn..len].copy_from_slice(posture);
            }
        }
        goal[..nn].copy_from_slice(stiffness);
        goal[nn..2 * nn].copy_from_slice(damping);
        goal[2 * nn..len].copy_from_slice(posture);
        rt.nullspace_blend.start(&current[..len], &goal[..len], blend_time);
        rt.mixed = current;
        rt.goal_scratch = goal;
        if self.settings.nullspace.is_none() {
            // The spare sized at construction: no allocation here.
            let mut spare = std::mem::replace(&mut self.nullspace_spare, empty_nullspace());
            spare.stiffness.fill(0.0);
            spare.damping.fill(0.0);
            spare.posture.as_mut_slice().copy_from_slice(posture);
            self.settings.nullspace = Some(spare);
        }
        if blend_time == 0.0 {
            self.apply_nullspace_mix(1.0);
        }
        Ok(())
    }

    /// Validates an r×r gain in place (`semi`: PSD instead of SPD) and a blend time.
    fn check_gain(
        &mut self,
        what: &'static str,
        a: &[f64],
        r: usize,
        semi: bool,
        blend_time: f64,
    ) -> Result<(), ControllerConfigError> {
        check_blend_time(what, blend_time)?;
        if a.len() != r * r {
            return Err(ControllerConfigError::WrongSize {
                what,
                expected: r,
                rows: a.len(),
                cols: 1,
            });
        }
        if !is_spd_in_place(a, r, semi, &mut self.rt.check) {
            return Err(ControllerConfigError::NotPositiveDefinite { what });
        }
        Ok(())
    }

    /// A custom task owns its gains: the setters refuse them.
    fn check_builtin_gains(&self) -> Result<(), ControllerConfigError> {
        match &self.task {
            Task::Custom(t) => Err(ControllerConfigError::CustomTaskGains { task: t.name() }),
            _ => Ok(()),
        }
    }

    /// Advances the gain blends by `dt` and writes the blended gains into the task and the
    /// null-space potential.
    #[inline]
    pub(super) fn advance_gain_blends(&mut self, dt: f64) {
        if self.rt.gain_blending() {
            self.advance_active_gain_blends(dt);
        }
    }

    #[inline(never)]
    fn advance_active_gain_blends(&mut self, dt: f64) {
        let r = self.task.dim();
        if self.rt.stiffness_blend.active {
            let s = self.rt.stiffness_blend.advance(dt);
            let mut mixed = std::mem::take(&mut self.rt.mixed);
            self.rt.stiffness_blend.mix(s, &mut mixed[..r * r]);
            write_task_stiffness(&mut self.task, &mixed[..r * r]);
            self.rt.mixed = mixed;
        }
        if self.rt.damping_blend.active {
            let s = self.rt.damping_blend.advance(dt);
            if let Some(d) = task_damping_mut(&mut self.task) {
                self.rt.damping_blend.mix(s, d.as_mut_slice());
            }
        }
        if self.rt.nullspace_blend.active {
            let s = self.rt.nullspace_blend.advance(dt);
            self.apply_nullspace_mix(s);
        }
    }

    fn apply_nullspace_mix(&mut self, s: f64) {
        let Some(ns) = self.settings.nullspace.as_mut() else { return };
        let n = ns.posture.len();
        let nn = n * n;
        let mut mixed = std::mem::take(&mut self.rt.mixed);
        self.rt.nullspace_blend.mix(s, &mut mixed[..2 * nn + n]);
        ns.stiffness.as_mut_slice().copy_from_slice(&mixed[..nn]);
        ns.damping.as_mut_slice().copy_from_slice(&mixed[nn..2 * nn]);
        ns.posture.as_mut_slice().copy_from_slice(&mixed[2 * nn..2 * nn + n]);
        self.rt.mixed = mixed;
        if s >= 1.0 {
            self.rt.nullspace_blend.active = false;
        }
    }
}

/// A null-space potential of no size (no allocation).
pub(super) fn empty_nullspace() -> super::NullSpacePotential {
    super::NullSpacePotential {
        stiffness: nalgebra::DMatrix::zeros(0, 0),
        damping: nalgebra::DMatrix::zeros(0, 0),
        posture: DVector::zeros(0),
    }
}

fn normalize_quaternion(q: &mut [f64]) {
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if norm > 0.0 && norm.is_finite() {
        q.iter_mut().for_each(|v| *v /= norm);
    }
}

/// The task stiffness as r×r column-major into `out`.
fn read_task_stiffness(task: &Task, out: &mut [f64]) {
    match task {
        Task::Custom(_) => {}
        Task::Planar(t) => out.copy_from_slice(t.stiffness.as_slice()),
        Task::Position(t) => out.copy_from_slice(t.stiffness.as_slice()),
        Task::Pose(t) => {
            out.fill(0.0);
            for j in 0..3 {
                for i in 0..3 {
                    out[j * 6 + i] = t.translational_stiffness[(i, j)];
                    out[(j + 3) * 6 + i + 3] = t.rotational_stiffness[(i, j)];
                }
            }
        }
    }
}

/// Writes an r×r column-major stiffness into the task (the pose task's diagonal blocks).
fn write_task_stiffness(task: &mut Task, k: &[f64]) {
    match task {
        Task::Custom(_) => {}
        Task::Planar(t) => t.stiffness.as_mut_slice().copy_from_slice(k),
        Task::Position(t) => t.stiffness.as_mut_slice().copy_from_slice(k),
        Task::Pose(t) => {
            for j in 0..3 {
                for i in 0..3 {
                    t.translational_stiffness[(i, j)] = k[j * 6 + i];
                    t.rotational_stiffness[(i, j)] = k[(j + 3) * 6 + i + 3];
                }
            }
        }
    }
}

/// The built-in task's damping (a custom task owns its gains: `None`).
fn task_damping_mut(task: &mut Task) -> Option<&mut nalgebra::DMatrix<f64>> {
    match task {
        Task::Planar(t) => Some(&mut t.damping),
        Task::Position(t) => Some(&mut t.damping),
        Task::Pose(t) => Some(&mut t.damping),
        _ => None,
    }
}
