//! The fault policy as a part of its own ([`FaultPolicy`]; the policy's rationale is in
//! [`super::realtime`]): what is commanded in a cycle without a usable sample, and the
//! blend back to the law when samples return.
//!
//! Inputs: each good cycle's command, gravity compensation `g_m(x̄_b, θ)` and fixed-base
//! gravity `g_m(0, θ)` (N·m, N; [`Faults::record_good`]); the policy and the period (s) of
//! a faulty cycle. Outputs: the faulty cycle's command and the [`FaultAction`] taken
//! ([`Faults::command`]), and the recovery blend of a good cycle's command
//! ([`Faults::recover`]). The limits are applied by the caller, after.

use super::realtime::{FaultAction, FaultPolicy};

/// The fault policy's memory: the last good cycle and the run of faulty ones.
#[derive(Clone, Debug)]
pub(super) struct Faults {
    /// Whether a good cycle has happened since construction or reset.
    has_good: bool,
    /// The last good cycle's command (total, after limits), gravity compensation
    /// `g_m(x̄, θ)` and fixed-base gravity `g_m(0, θ)` (zeros unless recorded).
    good_tau: Vec<f64>,
    good_gravity: Vec<f64>,
    good_fixed_gravity: Vec<f64>,
    /// The command (total) of the last faulty cycle, the start of the recovery blend.
    fault_tau: Vec<f64>,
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
            good_tau: vec![0.0; n],
            good_gravity: vec![0.0; n],
            good_fixed_gravity: vec![0.0; n],
            fault_tau: vec![0.0; n],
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

    /// The last good cycle's fixed-base gravity `g_m(0, θ)` (N·m, N).
    pub(super) fn good_fixed_gravity(&self) -> &[f64] {
        &self.good_fixed_gravity
    }

    /// The recovery blend of a good cycle's command `tau` (in place): from the last fault
    /// command to the law's over `recovery_time` (s), advanced by `dt` (s). Returns whether
    /// it changed `tau` (the caller then limits and records it).
    pub(super) fn recover(&mut self, dt: f64, recovery_time: f64, tau: &mut [f64]) -> bool {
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
        for (t, f) in tau.iter_mut().zip(&self.fault_tau) {
            *t = (1.0 - s) * f + s * *t;
        }
        true
    }

    /// Records a good cycle: its final command, its gravity compensation and (with
    /// [`super::TorqueOutput::WithoutFixedBaseGravity`]) its fixed-base gravity.
    #[inline]
    pub(super) fn record_good(&mut self, tau: &[f64], gravity: &[f64], fixed: Option<&[f64]>) {
        self.has_good = true;
        if self.fault_cycles != 0 {
            self.fault_cycles = 0;
            self.ramp_elapsed = 0.0;
        }
        // A loop on equal-length slices, not copy_from_slice: for a few joints a memcpy
        // call costs more (measured: 5,341 against 5,305 instructions per paper step).
        let n = self.good_tau.len();
        let (tau, gravity) = (&tau[..n], &gravity[..n]);
        let (good_tau, good_gravity) = (&mut self.good_tau[..n], &mut self.good_gravity[..n]);
        #[allow(clippy::manual_memcpy)]
        for i in 0..n {
            good_tau[i] = tau[i];
            good_gravity[i] = gravity[i];
        }
        if let Some(fixed) = fixed {
            self.good_fixed_gravity.copy_from_slice(fixed);
        }
    }

    /// A faulty cycle under `policy`, lasting `dt` (s): the command into `tau` (n; total
    /// N·m, N) and what was done. Before any good cycle, and under [`FaultPolicy::Zero`],
    /// the command is zero.
    pub(super) fn command(&mut self, policy: FaultPolicy, dt: f64, tau: &mut [f64]) -> FaultAction {
        self.fault_cycles = self.fault_cycles.saturating_add(1);
        let action = match policy {
            _ if !self.has_good => FaultAction::Zero,
            FaultPolicy::Zero => FaultAction::Zero,
            FaultPolicy::HoldThenGravity { hold_cycles, ramp_time } => {
                if self.fault_cycles <= hold_cycles {
                    tau.copy_from_slice(&self.good_tau);
                    FaultAction::Hold
                } else {
                    self.ramp_elapsed += dt;
                    let s = if ramp_time > 0.0 {
                        (self.ramp_elapsed / ramp_time).min(1.0)
                    } else {
                        1.0
                    };
                    for ((t, good), gravity) in
                        tau.iter_mut().zip(&self.good_tau).zip(&self.good_gravity)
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
        };
        if action == FaultAction::Zero {
            tau.fill(0.0);
        }
        action
    }

    /// After a faulty cycle's command is limited: it is where the recovery blend starts.
    pub(super) fn end_fault(&mut self, tau: &[f64]) {
        self.fault_tau.copy_from_slice(tau);
        self.recovering = true;
        self.recovery_elapsed = 0.0;
    }
}
