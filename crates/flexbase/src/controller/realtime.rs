//! The controller as a real-time component: a slice-based step into caller memory
//! ([`Controller::step_into`]), the fault policy that decides what is commanded when a cycle
//! has no usable sample, the continuous fall-back from a non-contracting estimate, and
//! gain and target changes between steps, validated in place and optionally blended.
//!
//! This file holds the step and the types a caller sees ([`StepInfo`], [`StepError`],
//! [`FaultPolicy`], [`FaultAction`], [`TorqueOutput`]) and the rationale below; the parts
//! are `fault.rs` (the policy's memory and command), `fallback.rs` (the cross-fade) and
//! `setters.rs` (the validated setters and their blends).
//!
//! Everything here is allocation-free after [`Controller::new`] (the counting-allocator test
//! `tests/allocations.rs` covers every branch, with built-in and custom tasks and every
//! evaluation pass) and panic-free for any input: a bad sample is a value ([`StepError`])
//! with a safe torque already written. Two exceptions, both outside normal operation: a
//! custom task that breaks its contract by resizing its buffers makes that cycle allocate
//! (it becomes a fault, [`super::task::CustomTask`]), and the debug-build shadow check
//! ([`Controller::enable_shadow_check`]) panics on a disagreement, by design.
//!
//! # The fault policy
//!
//! Faults are graded by what of the sample is still valid:
//! - a **bad target** (a wrong length, a non-finite value, a quaternion further than
//!   [`QUATERNION_NORM_TOLERANCE`] from unit) is refused and the stored one kept: the law
//!   runs on it ([`FaultAction::TargetRejected`]). A quaternion within the tolerance is
//!   normalised and used ([`StepInfo::target_normalised`]);
//! - a **bad θ̇** with a good θ runs the law with θ̇ differenced from the angles of the last
//!   cycles ([`FaultAction::RateFromPosition`]; zero when none is recent): gravity and
//!   stiffness act at the current θ and the arm stays damped;
//! - a **bad θ** (a wrong length, NaN or ±∞), a missing base deflection for the ideal
//!   variant, a non-finite law output, or no sample at all
//!   ([`Controller::step_without_sample`], for a lost or stale one) leave nothing to run
//!   the law on: the policy commands.
//!
//! For a torque-controlled arm without brakes a zero torque drops the arm, so the default
//! [`FaultPolicy::HoldThenGravity`] holds the last good command for `hold_cycles` cycles,
//! then ramps linearly over `ramp_time` to the gravity compensation of the last good cycle,
//! `g_m(x̄_b, θ)` at its estimate and angles, and holds that. [`FaultPolicy::Zero`]
//! commands zero motor torque (for robots whose brakes engage). When good samples return,
//! the command blends from the last fault command to the law over `recovery_time` (s).
//! All of it is formed in the output convention (below), as sent: a robot that adds its
//! own gravity goes on adding it at its current posture, and nothing jumps when the arm
//! moved during the fault. [`Controller::activate`] seeds the policy with the law at the
//! arm's posture, so a fault in the first cycle holds the arm (before any good cycle and
//! without it, the command sent is zero). The limits apply to every command, the policy's
//! too: no transition, fault, recovery or zero, jumps past the rate limit.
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
//! difference of its model and ours), so that `firmware g(θ) + τ_out = τ`; with the
//! firmware's own vector ([`Controller::set_fixed_base_gravity`]) the two cancel exactly.
//! The rate limit applies to the torque sent, per command (as libfranka's limiter, which
//! divides by its fixed 1 ms); the magnitude limit to the motor torque τ
//! (`limiter.rs`).

use nalgebra::DVector;

use super::setters::{normalize_quaternion, Blend};
use super::task::Task;
use super::{ControlError, Controller, EstimateStatus, TaskPotential};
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
    /// The target given was unusable (a wrong length, a non-finite value, a quaternion
    /// further than [`QUATERNION_NORM_TOLERANCE`] from unit): the law ran on the stored one.
    TargetRejected = 6,
    /// θ̇ was unusable but θ was good: the law ran with θ̇ differenced from the angles of
    /// the last cycles (zero when none is recent), so gravity compensation and stiffness act
    /// at the current θ and the damping goes on.
    RateFromPosition = 7,
}

impl FaultAction {
    /// A short snake-case name for reports: `none`, `hold`, `ramp_to_gravity`, `gravity`,
    /// `zero`, `recovering`, `target_rejected`, `rate_from_position`.
    pub fn name(&self) -> &'static str {
        match self {
            FaultAction::None => "none",
            FaultAction::Hold => "hold",
            FaultAction::RampToGravity => "ramp_to_gravity",
            FaultAction::Gravity => "gravity",
            FaultAction::Zero => "zero",
            FaultAction::Recovering => "recovering",
            FaultAction::TargetRejected => "target_rejected",
            FaultAction::RateFromPosition => "rate_from_position",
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
    /// The given pose target's quaternion was within [`QUATERNION_NORM_TOLERANCE`] of unit
    /// norm but not unit: it was normalised and used.
    pub target_normalised: bool,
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

/// The real-time state of a [`Controller`]: fault policy, fall-back, blends, stored target.
/// Sized once in [`Controller::new`].
#[derive(Clone, Debug)]
pub(super) struct RealtimeState {
    /// The stored target (task coordinates), used when a step gets none.
    pub(super) target: Vec<f64>,
    pub(super) has_target: bool,
    pub(super) target_blend: Blend,
    pub(super) stiffness_blend: Blend,
    pub(super) damping_blend: Blend,
    /// Null-space `K_n`, `D_n` (column-major n×n each) and `θ_n`, concatenated.
    pub(super) nullspace_blend: Blend,
    /// Scratch for validating an r×r or n×n matrix in place (the largest of them).
    pub(super) check: Vec<f64>,
    /// Scratch for the blended gains (the largest of r·r and 2n² + n), and for a goal.
    pub(super) mixed: Vec<f64>,
    pub(super) goal_scratch: Vec<f64>,
    /// The fault policy's memory ([`super::fault::Faults`]).
    pub(super) faults: super::fault::Faults,
    /// The continuous fall-back ([`super::fallback::Fallback`]).
    pub(super) fallback: super::fallback::Fallback,
    /// A second data for g_m(0, θ) (only with `WithoutFixedBaseGravity`).
    pub(super) fixed_data: Option<Box<Data>>,
    pub(super) fixed_q: DVector<f64>,
    /// The firmware's fixed-base gravity for the next step
    /// ([`Controller::set_fixed_base_gravity`]), when given.
    pub(super) given_fixed_gravity: Vec<f64>,
    pub(super) has_given_fixed_gravity: bool,
    /// A command as sent (n): the fault policy's, or the recovery blend's.
    pub(super) command: Vec<f64>,
    /// The rate differenced from the angles, for a cycle whose θ̇ is unusable.
    pub(super) rate: RateFromPosition,
    /// Zeros (m): the ideal variant's base deflection at rest (activation).
    pub(super) zero_base: Vec<f64>,
}

/// θ̇ differenced from the angles of the last cycles with usable ones: what the law damps
/// with when a cycle's θ̇ is unusable but its θ is good ([`FaultAction::RateFromPosition`]).
#[derive(Clone, Debug)]
pub(super) struct RateFromPosition {
    /// The last usable angles (rad, m) and the time since them (s).
    last: Vec<f64>,
    elapsed: f64,
    has_last: bool,
    /// The differenced rate (rad/s, m/s), written by [`RateFromPosition::estimate`].
    pub(super) estimate: Vec<f64>,
}

/// Angles older than this (s) are not differenced: the rate is taken as zero instead (the
/// law then keeps stiffness and gravity and only the damping is lost).
const RATE_FROM_POSITION_MAX_AGE: f64 = 0.05;

impl RateFromPosition {
    fn new(n: usize) -> Self {
        Self { last: vec![0.0; n], elapsed: 0.0, has_last: false, estimate: vec![0.0; n] }
    }

    /// A cycle of `dt` (s) passed; `theta` (when usable) becomes the last angles.
    #[inline]
    fn advance(&mut self, dt: f64, theta: Option<&[f64]>) {
        match theta {
            Some(theta) => {
                self.last.copy_from_slice(theta);
                self.elapsed = 0.0;
                self.has_last = true;
            }
            None => self.elapsed += dt,
        }
    }

    /// `(θ − θ_last) / (elapsed + dt)` into [`RateFromPosition::estimate`], or zeros without
    /// recent angles.
    fn estimate(&mut self, dt: f64, theta: &[f64]) {
        let span = self.elapsed + dt;
        if self.has_last && span > 0.0 && span <= RATE_FROM_POSITION_MAX_AGE {
            for ((e, t), l) in self.estimate.iter_mut().zip(theta).zip(&self.last) {
                *e = (t - l) / span;
            }
        } else {
            self.estimate.fill(0.0);
        }
    }

    fn reset(&mut self) {
        self.has_last = false;
        self.elapsed = 0.0;
    }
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
            given_fixed_gravity: vec![0.0; n],
            has_given_fixed_gravity: false,
            command: vec![0.0; n],
            rate: RateFromPosition::new(n),
            zero_base: vec![0.0; m],
        }
    }

    pub(super) fn blending(&self) -> bool {
        self.gain_blending() || self.target_blend.active
    }

    pub(super) fn gain_blending(&self) -> bool {
        self.stiffness_blend.active || self.damping_blend.active || self.nullspace_blend.active
    }

    /// Forgets faults, fall-back, recovery, the differenced rate and a given fixed-base
    /// gravity (the blends are finished by the caller).
    pub(super) fn reset(&mut self) {
        self.faults.reset();
        self.fallback.reset();
        self.rate.reset();
        self.has_given_fixed_gravity = false;
    }
}

/// The worst-case step time of a controller on this machine
/// ([`Controller::measure_worst_case`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorstCase {
    /// The most evaluation passes a step can take ([`Controller::worst_case_passes`]).
    pub passes: usize,
    /// The time of one full pass (s): the fastest of 9 timed.
    pub pass_seconds: f64,
    /// `(passes + 1) · pass_seconds` (s): the step's worst case.
    pub step_seconds: f64,
    /// The control period it must fit (s).
    pub control_period: f64,
}

/// What a cycle's sample allows ([`Controller::step_into`]): the law on all of it, the law
/// with a part replaced (a graded fault), or nothing (the fault policy).
enum Graded {
    /// The law ran on the sample as given.
    Good,
    /// The law ran, with the stored target or with θ̇ differenced from θ: the error and
    /// what was done.
    Degraded(ControlError, FaultAction),
}

/// Pose targets whose quaternion norm is within this of 1 are normalised and used
/// ([`StepInfo::target_normalised`]): a quaternion typed to 4 decimals is off by up to about
/// 1e-4. Beyond it the target is refused ([`ControlError::NotUnitQuaternion`]). The law's
/// own check is 1e-6 (the pose task); normalising changes no direction.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

impl Controller {
    /// The real-time control step: the law at the sample (θ in rad or m, θ̇ in rad/s or
    /// m/s, one entry per arm joint) written into `tau_out` (n; N·m, N) in the
    /// [`TorqueOutput`] convention of the settings. `dt` (s) is the actual period since the
    /// last step; it drives the blends and the fault policy's timing, and a `dt` above
    /// `overrun_factor · control_period` is reported as an overrun ([`StepInfo::overrun`])
    /// and capped there (a `dt` that is not finite and positive is an overrun too, runs with
    /// the nominal period, and is reported as [`ControlError::InvalidPeriod`]) (the rate limit is per command, [`ControllerSettings::torque_rate_limits`](super::ControllerSettings::torque_rate_limits)). `target`
    /// (task coordinates, as [`Controller::step`]) replaces the stored target and ends a
    /// target blend; `None` uses the stored one (see [`Controller::set_target`]).
    /// `base_deflection` (m, rad) is read only by the ideal variant. The full output stays
    /// readable with [`Controller::output`].
    ///
    /// Faults are graded by what is still valid: a bad `target` keeps the stored one and
    /// the law runs ([`FaultAction::TargetRejected`]); a bad θ̇ with good θ runs the law with
    /// θ̇ differenced from θ ([`FaultAction::RateFromPosition`]); a bad θ (or base
    /// deflection, or a non-finite result) runs the fault policy.
    ///
    /// Allocation-free and panic-free; the cost is bounded by the iteration cap.
    ///
    /// # Errors
    /// A sample that was not fully usable ([`StepError`]): `tau_out` then holds what was
    /// commanded (the graded law's torque or the fault policy's; never NaN), and the error
    /// carries the [`StepInfo`]. Only a `tau_out` of the wrong length (a caller bug) leaves
    /// it unwritten.
    pub fn step_into(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_dot: &[f64],
        target: Option<&[f64]>,
        base_deflection: Option<&[f64]>,
        tau_out: &mut [f64],
    ) -> Result<StepInfo, StepError> {
        if let Err(e) = self.check_tau_out(tau_out) {
            self.rt.has_given_fixed_gravity = false;
            return Err(e);
        }
        let period_ok = dt.is_finite() && dt > 0.0;
        let given_dt = dt;
        let (dt, overrun) = self.effective_period(dt);
        // Whether θ is usable decides the grading and the differenced rate's memory.
        let n = self.model.arm_dof();
        let theta_ok = theta.len() == n && theta.iter().all(|t| t.is_finite());
        let result = self.sample_step(dt, theta, theta_ok, theta_dot, target, base_deflection);
        self.rt.rate.advance(dt, theta_ok.then_some(theta));
        let outcome = match result {
            Ok(graded) => {
                self.after_good_step(dt);
                let mut info = self.good_step_info(overrun);
                match graded {
                    // A period that is no period: the law ran with the nominal one, and
                    // the caller hears of it.
                    Graded::Good if !period_ok => {
                        Err(StepError { error: ControlError::InvalidPeriod { dt: given_dt }, info })
                    }
                    Graded::Good => Ok(info),
                    Graded::Degraded(error, action) => {
                        info.fault_action = action;
                        Err(StepError { error, info })
                    }
                }
            }
            Err(error) => {
                let info = self.fault_step(dt, overrun);
                Err(StepError { error, info })
            }
        };
        self.rt.has_given_fixed_gravity = false;
        self.write_command(tau_out);
        outcome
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
        if let Err(e) = self.check_tau_out(tau_out) {
            self.rt.has_given_fixed_gravity = false;
            return Err(e);
        }
        let (dt, overrun) = self.effective_period(dt);
        let info = self.fault_step(dt, overrun);
        self.rt.rate.advance(dt, None);
        self.rt.has_given_fixed_gravity = false;
        self.write_command(tau_out);
        Err(StepError { error: ControlError::NoSample, info })
    }

    /// Takes over the arm at angles `theta` (rad, m; n): the point a real-time loop starts
    /// from (ros2_control's `on_activate`, the first cycle of a libfranka callback).
    /// Allocation-free. It
    /// - forgets the dynamic state ([`Controller::reset`]);
    /// - without a stored target, stores the one that holds the arm where it is at rest
    ///   ([`Controller::set_target_at_rest`]);
    /// - evaluates the law at `theta` at rest and records it as the last good cycle, so
    ///   that a fault in the very next cycle holds that torque and then ramps to the gravity
    ///   compensation at `theta` (without it, a fault before any good cycle commands zero);
    /// - takes `previous_command` (n, in the output convention; `None`: zeros, what
    ///   libfranka's torque control starts from) as the last command sent, so the first
    ///   command obeys the rate limit.
    ///
    /// It also measures the worst-case step time ([`Controller::measure_worst_case`]) and
    /// refuses a controller that cannot meet its control period in the worst case.
    ///
    /// # Errors
    /// A wrong length or non-finite `theta` or `previous_command`, no target and none can be
    /// found, a non-finite law, or [`ControlError::WorstCaseTooSlow`]; the controller is
    /// then reset and nothing is recorded.
    pub fn activate(
        &mut self,
        theta: &[f64],
        previous_command: Option<&[f64]>,
    ) -> Result<(), ControlError> {
        let n = self.model.arm_dof();
        super::check_vector("theta", theta, n)?;
        if let Some(p) = previous_command {
            super::check_vector("previous_command", p, n)?;
        }
        // A firmware gravity given for this cycle survives the reset.
        let given = self.rt.has_given_fixed_gravity;
        self.reset();
        self.rt.has_given_fixed_gravity = given;
        if !self.rt.has_target {
            self.store_target_at_rest(theta)?;
            if let Some(stream) = self.stream.as_deref_mut() {
                // A stream attached before its first sample starts at rest here.
                stream.start_at(&self.rt.target);
            }
        }
        let dt = self.settings.control_period;
        // At rest: θ̇ = 0; the ideal variant at zero deflection.
        self.rt.rate.estimate.fill(0.0);
        let zeros = std::mem::take(&mut self.rt.rate.estimate);
        let target = std::mem::take(&mut self.rt.target);
        let base = std::mem::take(&mut self.rt.zero_base);
        let b = (self.settings.variant == super::Variant::Ideal).then_some(&base[..]);
        let result = self.law_step(dt, theta, &zeros, &target, b);
        self.rt.zero_base = base;
        self.rt.target = target;
        self.rt.rate.estimate = zeros;
        if let Err(e) = result {
            self.reset();
            return Err(e);
        }
        // The law's command at rest, within the magnitude limit, is the good cycle a fault
        // holds; the rate limit starts from what the robot was sent.
        self.limiter.forget();
        self.limiter.apply(&self.settings, &mut self.output);
        self.record_good_cycle();
        match previous_command {
            Some(p) => self.limiter.seed(p),
            None => {
                self.rt.command.fill(0.0);
                let rt = &self.rt;
                self.limiter.seed(&rt.command);
            }
        }
        self.rt.rate.advance(dt, Some(theta));
        // The worst case must fit the period, measured here on this machine.
        let worst = self.measure_worst_case();
        if worst.step_seconds > self.settings.control_period {
            self.reset();
            return Err(ControlError::WorstCaseTooSlow {
                passes: worst.passes,
                step_seconds: worst.step_seconds,
                control_period: self.settings.control_period,
            });
        }
        Ok(())
    }

    /// The most evaluation passes one step can take under the settings (the estimate's
    /// iterations, Newton's steps with line search and fall-back, the law's pass), after
    /// [`ControllerSettings::pass_budget`](super::ControllerSettings::pass_budget).
    pub fn worst_case_passes(&self) -> usize {
        super::worst_case_passes_of(&self.settings)
    }

    /// The worst-case step time on this machine: [`Controller::worst_case_passes`] (plus
    /// one for the law's own evaluation) times the cost of a full pass, the fastest of 9
    /// timed at the last step's posture and target (the fastest: a preempted run says
    /// nothing of the code). Allocation-free; run at set-up ([`Controller::activate`]
    /// refuses a controller whose worst case exceeds the control period). Leaves the last
    /// output as it was, but not the warm start.
    pub fn measure_worst_case(&mut self) -> WorstCase {
        let passes = self.worst_case_passes();
        let len = self.task.target_len();
        let mut target = [0.0; super::MAX_TARGET_LEN];
        target[..len].copy_from_slice(&self.rt.target[..len]);
        let mut fastest = f64::INFINITY;
        for _ in 0..9 {
            let start = std::time::Instant::now();
            self.base_map(&target[..len], super::pass::Evaluation::Law, super::pass::Cycle::Alone);
            fastest = fastest.min(start.elapsed().as_secs_f64());
        }
        // The pass overwrote x_new; the law's state is re-evaluated on the next step.
        self.law_evaluated = false;
        WorstCase {
            passes,
            pass_seconds: fastest,
            step_seconds: (passes + 1) as f64 * fastest,
            control_period: self.settings.control_period,
        }
    }

    /// Takes `sent` (n; N·m, N, in the [`TorqueOutput`] convention) as the last command the
    /// robot was sent, so that the next command is rate-limited from it: for a caller that
    /// commanded the robot itself in between (a stop ramp, another controller). Allocation-
    /// free.
    ///
    /// # Errors
    /// A wrong length or a non-finite entry (`previous_command`); nothing changes.
    pub fn set_previous_command(&mut self, sent: &[f64]) -> Result<(), ControlError> {
        super::check_vector("previous_command", sent, self.model.arm_dof())?;
        self.limiter.seed(sent);
        Ok(())
    }

    /// The firmware's own fixed-base gravity `g_fb(θ)` (n; N·m, N) for the next step, in
    /// place of the controller's `g_m(0, θ)`: with
    /// [`TorqueOutput::WithoutFixedBaseGravity`] the step then writes `τ − g_fb`, and the
    /// robot, adding `g_fb`, produces exactly `τ` (libfranka: `Model::gravity` of the
    /// same robot state). Used by the next [`Controller::step_into`] or
    /// [`Controller::step_without_sample`] only. Allocation-free.
    ///
    /// # Errors
    /// A wrong length or a non-finite entry (`fixed_base_gravity`), or
    /// [`ControlError::FixedBaseGravityUnused`] with the total output (nothing is subtracted
    /// there); nothing is stored then.
    pub fn set_fixed_base_gravity(&mut self, gravity: &[f64]) -> Result<(), ControlError> {
        super::check_vector("fixed_base_gravity", gravity, self.model.arm_dof())?;
        if self.settings.torque_output != TorqueOutput::WithoutFixedBaseGravity {
            return Err(ControlError::FixedBaseGravityUnused);
        }
        self.rt.given_fixed_gravity.copy_from_slice(gravity);
        self.rt.has_given_fixed_gravity = true;
        Ok(())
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
    /// `Ok(true)`: a pose target whose quaternion norm is within
    /// [`QUATERNION_NORM_TOLERANCE`] of 1 but not within the law's 1e-6, to be normalised.
    pub(super) fn check_target(&self, target: &[f64]) -> Result<bool, ControlError> {
        super::check_target_for(&self.task, target)
    }

    /// The target for this step: the given one (stored, ending a blend) or the stored one
    /// advanced by `dt`. `None` when neither exists (no target was ever given).
    fn resolve_target(&mut self, dt: f64, target: Option<&[f64]>) -> Result<(), ControlError> {
        match target {
            Some(t) => {
                let normalise = self.check_target(t)?;
                self.rt.target.copy_from_slice(t);
                if normalise {
                    normalize_quaternion(&mut self.rt.target[3..7]);
                }
                self.output.target_normalised = normalise;
                self.rt.has_target = true;
                self.rt.target_blend.active = false;
                if let Some(stream) = self.stream.as_deref_mut() {
                    // An explicit target while streaming: the stream's reference restarts
                    // at rest there (so a later step without a target does not jump back),
                    // and its rates no longer apply.
                    stream.start_at(&self.rt.target);
                    self.target_rate.fill(0.0);
                    self.target_acceleration.fill(0.0);
                }
            }
            None if self.stream.is_some() => {
                let stream = self.stream.as_deref_mut().expect("checked");
                let len = self.task.target_len();
                let written = stream.advance(
                    dt,
                    self.rt.has_target,
                    &mut self.rt.target[..len],
                    &mut self.target_rate,
                    &mut self.target_acceleration,
                );
                if written {
                    self.rt.has_target = true;
                    self.rt.target_blend.active = false;
                } else if !self.rt.has_target {
                    return Err(ControlError::NoTarget);
                }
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

    /// The law at a sample, into the stored output (τ before limits), graded: a bad target
    /// falls back to the stored one, a bad θ̇ with good θ (`theta_ok`: n finite entries) to
    /// the rate differenced from θ.
    /// On error nothing of the output is meaningful; the caller runs the fault policy.
    fn sample_step(
        &mut self,
        dt: f64,
        theta: &[f64],
        theta_ok: bool,
        theta_dot: &[f64],
        target: Option<&[f64]>,
        base_deflection: Option<&[f64]>,
    ) -> Result<Graded, ControlError> {
        self.advance_gain_blends(dt);
        self.output.target_normalised = false;
        let mut graded = Graded::Good;
        if let Err(e) = self.resolve_target(dt, target) {
            // A given target that cannot be used: keep the stored one, if any.
            if target.is_none() || !self.rt.has_target {
                return Err(e);
            }
            graded = Graded::Degraded(e, FaultAction::TargetRejected);
            if self.rt.target_blend.active {
                self.resolve_target(dt, None)?;
            }
        }
        let n = self.model.arm_dof();
        let rate_ok = theta_dot.len() == n && theta_dot.iter().all(|t| t.is_finite());
        // The stored target (and a differenced rate) are moved out for the law's borrow and
        // put back.
        let target = std::mem::take(&mut self.rt.target);
        let result = if theta_ok && !rate_ok {
            let error = if theta_dot.len() != n {
                ControlError::WrongLength { input: "theta_dot", expected: n, got: theta_dot.len() }
            } else {
                ControlError::NonFiniteInput { input: "theta_dot" }
            };
            if matches!(graded, Graded::Good) {
                graded = Graded::Degraded(error, FaultAction::RateFromPosition);
            }
            self.rt.rate.estimate(dt, theta);
            let rate = std::mem::take(&mut self.rt.rate.estimate);
            let result = self.law_step(dt, theta, &rate, &target, base_deflection);
            self.rt.rate.estimate = rate;
            result
        } else {
            self.law_step(dt, theta, theta_dot, &target, base_deflection)
        };
        self.rt.target = target;
        result.map(|()| graded)
    }

    /// After a good law step: the recovery blend, the limits and the record of the good
    /// cycle.
    #[inline]
    pub(super) fn after_good_step(&mut self, dt: f64) {
        let faults = &mut self.rt.faults;
        if faults.recovering() {
            // The blend is formed as sent: from the last fault command to the law's.
            let o = &self.output;
            let command = &mut self.rt.command;
            for i in 0..command.len() {
                command[i] = o.tau[i] - o.tau_fixed_base_gravity[i];
            }
            let recovery = self.settings.recovery_time;
            if faults.recover(dt, recovery, command) {
                self.limiter.apply_sent(&self.settings, &self.rt.command, &mut self.output);
            } else {
                self.limiter.apply(&self.settings, &mut self.output);
            }
        } else {
            self.limiter.apply(&self.settings, &mut self.output);
        }
        self.record_good_cycle();
    }

    /// The fault policy's record of this good cycle: what was sent, its gravity
    /// compensation and the output convention's offset.
    #[inline]
    fn record_good_cycle(&mut self) {
        let o = &self.output;
        self.rt.faults.record_good(
            self.limiter.sent(),
            o.tau_gravity.as_slice(),
            o.tau_fixed_base_gravity.as_slice(),
        );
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
            target_normalised: self.output.target_normalised,
        }
    }

    /// A faulty cycle: the policy's command ([`super::fault::Faults::command`], as sent)
    /// limited into the output (`tau` is it plus the last good offset), the law's parts
    /// zeroed.
    pub(super) fn fault_step(&mut self, dt: f64, overrun: bool) -> StepInfo {
        let rt = &mut self.rt;
        let o = &mut self.output;
        o.tau_gravity.fill(0.0);
        o.tau_stiffness.fill(0.0);
        o.tau_damping.fill(0.0);
        o.tau_nullspace.fill(0.0);
        o.tau_nullspace_projection.fill(0.0);
        o.nullspace_regularised = false;
        o.tau_feedforward.fill(0.0);
        o.target_normalised = false;
        o.target_near_half_turn = false;
        // The robot adds its own gravity at its current posture; the last good one is the
        // best this cycle knows (or the firmware's, when given).
        if rt.has_given_fixed_gravity {
            o.tau_fixed_base_gravity.as_mut_slice().copy_from_slice(&rt.given_fixed_gravity);
        } else {
            o.tau_fixed_base_gravity.as_mut_slice().copy_from_slice(rt.faults.good_offset());
        }
        o.diagnostics = Default::default();
        let offset = o.tau_fixed_base_gravity.as_slice();
        let action = rt.faults.command(self.settings.fault_policy, dt, offset, &mut rt.command);
        self.limiter.apply_sent(&self.settings, &self.rt.command, &mut self.output);
        let rt = &mut self.rt;
        rt.faults.end_fault(self.limiter.sent());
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
            target_normalised: false,
        }
    }

    /// `tau_out` = the command sent: `τ` or `τ − g_fb` per [`TorqueOutput`], after the
    /// limits ([`super::limiter::Limiter::sent`]).
    fn write_command(&self, tau_out: &mut [f64]) {
        tau_out.copy_from_slice(self.limiter.sent());
    }
}
