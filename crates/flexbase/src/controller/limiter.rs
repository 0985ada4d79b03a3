//! The torque limits, applied after the law (and after the fault policy's command): the
//! rate limit relative to the previous command, then the magnitude limit
//! ([`ControllerSettings::torque_rate_limits`], [`ControllerSettings::torque_limits`]).
//!
//! Input: the command in [`ControlOutput::tau`] (N·m, N) and the period (s) it is held for;
//! output: the limited command in place and the per-joint flags `rate_limited`,
//! `torque_limited` and `saturated`. Entries within both limits are left bit-identical.
//! The limiter's only state is the previous command.

use nalgebra::DVector;

use super::{ControlOutput, ControllerSettings};

/// The rate limit's memory: the previous command (N·m, N), when there is one.
#[derive(Clone, Debug)]
pub(super) struct Limiter {
    last: DVector<f64>,
    has_last: bool,
}

impl Limiter {
    /// For `n` arm joints, with no previous command (set-up; allocates).
    pub(super) fn new(n: usize) -> Self {
        Self { last: DVector::zeros(n), has_last: false }
    }

    /// Forgets the previous command: the next one is not rate-limited.
    pub(super) fn forget(&mut self) {
        self.has_last = false;
    }

    /// Records `tau` as the previous command without limiting it (a command set by other
    /// means: zero torque, a recovery blend).
    pub(super) fn record(&mut self, tau: &DVector<f64>) {
        self.last.copy_from(tau);
        self.has_last = true;
    }

    /// The rate limit over `period` (s), then the magnitude limit, on `out.tau`, with
    /// the flags; records the result as the previous command.
    pub(super) fn apply(
        &mut self,
        settings: &ControllerSettings,
        period: f64,
        out: &mut ControlOutput,
    ) {
        let o = out;
        let rate = settings.torque_rate_limits.as_deref().filter(|_| self.has_last);
        let magnitude = settings.torque_limits.as_deref();
        o.saturated = false;
        if rate.is_none() && magnitude.is_none() {
            // Nothing to limit: the flags stay cleared and τ untouched.
            o.rate_limited.fill(false);
            o.torque_limited.fill(false);
            self.record(&o.tau);
            return;
        }
        for i in 0..o.tau.len() {
            let mut t = o.tau[i];
            o.rate_limited[i] = false;
            o.torque_limited[i] = false;
            if let Some(rate) = rate {
                let (previous, max_change) = (self.last[i], rate[i] * period);
                if t > previous + max_change {
                    t = previous + max_change;
                    o.rate_limited[i] = true;
                } else if t < previous - max_change {
                    t = previous - max_change;
                    o.rate_limited[i] = true;
                }
            }
            if let Some(limit) = magnitude {
                if t > limit[i] {
                    t = limit[i];
                    o.torque_limited[i] = true;
                } else if t < -limit[i] {
                    t = -limit[i];
                    o.torque_limited[i] = true;
                }
            }
            o.tau[i] = t;
            o.saturated |= o.rate_limited[i] || o.torque_limited[i];
        }
        self.record(&o.tau);
    }

    /// The magnitude limit alone on `out.tau` (after a blend of two limited commands,
    /// which is within it except after a limit change; this keeps it exact), with the
    /// flags set where it cut; records the result as the previous command.
    pub(super) fn apply_magnitude(
        &mut self,
        settings: &ControllerSettings,
        out: &mut ControlOutput,
    ) {
        if let Some(limit) = settings.torque_limits.as_deref() {
            let o = &mut *out;
            for i in 0..o.tau.len() {
                let t = o.tau[i].clamp(-limit[i], limit[i]);
                if t != o.tau[i] {
                    o.tau[i] = t;
                    o.torque_limited[i] = true;
                    o.saturated = true;
                }
            }
        }
        self.record(&out.tau);
    }
}
