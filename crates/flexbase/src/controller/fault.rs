//! The fault policy as a part of its own ([`FaultPolicy`]; the policy's rationale is in
//! [`super::realtime`]): what is commanded in a cycle without a usable sample, and the
//! blend back to the law when samples return.
//!
//! Everything here is in the output convention, the torque **sent**
//! ([`super::TorqueOutput`]): the held command is what was sent, the gravity compensation
//! is `g_m(x̄_b, θ) − g_fb(θ)` with `g_fb` the fixed-base gravity the firmware adds (zero for
//! [`super::TorqueOutput::Total`]). A robot that adds its own gravity at its current
//! posture then keeps doing so through the fault, and the command has no jump when the
//! posture moved during it.
//!
//! Inputs: each good cycle's command as sent, its gravity compensation and the offset
//! `g_fb` (N·m, N; [`Faults::record_good`]); the policy and the period (s) of a faulty
//! cycle. Outputs: the faulty cycle's command and the [`FaultAction`] taken
//! ([`Faults::command`]), and the recovery blend of a good cycle's command
//! ([`Faults::recover`]). The limits are applied by the caller, after.

use super::realtime::{FaultAction, FaultPolicy};

/// The fault policy's memory: the last good cycle and the run of faulty ones.
#[derive(Clone, Debug)]
pub(super) struct Faults {
    /// Whether a good cycle has happened since construction or reset.
    has_good: bool,
    /// The last good cycle's command as sent (after limits), its gravity compensation as
    /// sent, `g_m(x̄, θ) − g_fb(θ)`, and the offset `g_fb(θ)` (zeros for the total output).
    good_sent: Vec<f64>,
    good_gravity: Vec<f64>,
    good_offset: Vec<f64>,
    /// The command (as sent) of the last faulty cycle, the start of the recovery blend.
    fault_sent: Vec<f64>,
    /// Consecutive faulty cycles, and the time spent in the ramp (s).
    fault_cycles: u32,
    ramp_elapsed: f64,
    /// Recovery blend: time since good samples returned (s), and whether it is running.
    recovery_elapsed: f64,
    recovering: bool,
}

impl Faults {
    /// For `n` arm joints, with no good cycle yet (set-up; allocates).
    pub(super) fn new(n: usize) -> Self {
        Self {
            has_good: false,
            good_sent: vec![0.0; n],
            good_gravity: vec![0.0; n],
            good_offset: vec![0.0; n],
            fault_sent: vec![0.0; n],
            fault_cycles: 0,
            ramp_elapsed: 0.0,
            recovery_elapsed: 0.0,
            recovering: false,
        }
    }

    /// Forgets the good cycle, the fault run and any recovery.
    pub(super) fn reset(&mut self) {
        self.has_good = false;
        self.fault_cycles = 0;
        self.ramp_elapsed = 0.0;
        self.recovering = false;
    }

    /// Whether the recovery blend is running (the last good cycles followed faults).
    pub(super) fn recovering(&self) -> bool {
        self.recovering
    }

    /// Consecutive faulty cycles, this one included.
    pub(super) fn fault_cycles(&self) -> u32 {
        self.fault_cycles
    }

    /// The last good cycle's offset `g_fb(θ)` (N·m, N; zeros for the total output).
    pub(super) fn good_offset(&self) -> &[f64] {
        &self.good_offset
    }

    /// The recovery blend of a good cycle's command `sent` (in place, as sent): from the
    /// last fault command to the law's over `recovery_time` (s), advanced by `dt` (s).
    /// Returns whether it changed `sent` (the caller then limits and records it).
    pub(super) fn recover(&mut self, dt: f64, recovery_time: f64, sent: &mut [f64]) -> bool {
        if !self.recovering {
            return false;
        }
        self.recovery_elapsed += dt;
        let s = if recovery_time > 0.0 {
            (self.recovery_elapsed / recovery_time).min(1.0)
        } else {
            1.0
        };
        if s >= 1.0 {
            self.recovering = false;
            return false;
        }
        for (t, f) in sent.iter_mut().zip(&self.fault_sent) {
            *t = (1.0 - s) * f + s * *t;
        }
        true
    }

    /// Records a good cycle: its final command as sent, its gravity compensation
    /// `g_m(x̄, θ)` (total) and the offset `g_fb(θ)` of the output convention.
    #[inline]
    pub(super) fn record_good(&mut self, sent: &[f64], gravity: &[f64], offset: &[f64]) {
        self.has_good = true;
        if self.fault_cycles != 0 {
            self.fault_cycles = 0;
            self.ramp_elapsed = 0.0;
        }
        // A loop on equal-length slices, not copy_from_slice: for a few joints a memcpy
        // call costs more (measured: 5,341 against 5,305 instructions per paper step).
        let n = self.good_sent.len();
        let (sent, gravity, offset) = (&sent[..n], &gravity[..n], &offset[..n]);
        let good_sent = &mut self.good_sent[..n];
        let good_gravity = &mut self.good_gravity[..n];
        let good_offset = &mut self.good_offset[..n];
        #[allow(clippy::manual_memcpy)]
        for i in 0..n {
            good_sent[i] = sent[i];
            good_gravity[i] = gravity[i] - offset[i];
            good_offset[i] = offset[i];
        }
    }

    /// A faulty cycle under `policy`, lasting `dt` (s): the command as sent into `sent` (n;
    /// N·m, N) and what was done. Under [`FaultPolicy::Zero`] the motor torque is zero
    /// (sent: `−offset`, what the robot adds this cycle); before any good cycle (and without
    /// [`super::Controller::activate`]) the command sent is zero: no torque for the total
    /// output, the firmware's own gravity compensation for the output without it.
    pub(super) fn command(
        &mut self,
        policy: FaultPolicy,
        dt: f64,
        offset: &[f64],
        sent: &mut [f64],
    ) -> FaultAction {
        self.fault_cycles = self.fault_cycles.saturating_add(1);
        match policy {
            _ if !self.has_good => {
                sent.fill(0.0);
                FaultAction::Zero
            }
            FaultPolicy::Zero => {
                // Zero motor torque: minus what the robot adds this cycle (`offset`, the
                // firmware's gravity when given, else the last good cycle's).
                for (s, o) in sent.iter_mut().zip(offset) {
                    *s = -o;
                }
                FaultAction::Zero
            }
            FaultPolicy::HoldThenGravity { hold_cycles, ramp_time } => {
                if self.fault_cycles <= hold_cycles {
                    sent.copy_from_slice(&self.good_sent);
                    FaultAction::Hold
                } else {
                    self.ramp_elapsed += dt;
                    let s = if ramp_time > 0.0 {
                        (self.ramp_elapsed / ramp_time).min(1.0)
                    } else {
                        1.0
                    };
                    for ((t, good), gravity) in
                        sent.iter_mut().zip(&self.good_sent).zip(&self.good_gravity)
                    {
                        *t = (1.0 - s) * good + s * gravity;
                    }
                    if s >= 1.0 {
                        FaultAction::Gravity
                    } else {
                        FaultAction::RampToGravity
                    }
                }
            }
        }
    }

    /// After a faulty cycle's command is limited (`sent`, as sent): it is where the recovery
    /// blend starts.
    pub(super) fn end_fault(&mut self, sent: &[f64]) {
        self.fault_sent.copy_from_slice(sent);
        self.recovering = true;
        self.recovery_elapsed = 0.0;
    }
}
