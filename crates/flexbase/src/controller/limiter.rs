//! The torque limits, applied last in every cycle (after the law, the recovery blend or the
//! fault policy's command): the magnitude limit on the motor torque, then the rate limit on
//! the torque **sent** ([`ControllerSettings::torque_limits`],
//! [`ControllerSettings::torque_rate_limits`]).
//!
//! The torque sent is what [`Controller::step_into`](super::Controller::step_into) writes:
//! `τ` itself ([`TorqueOutput::Total`](super::TorqueOutput::Total)), or `τ − g_fb` for
//! firmware that adds the fixed-base gravity `g_fb` itself
//! ([`TorqueOutput::WithoutFixedBaseGravity`](super::TorqueOutput::WithoutFixedBaseGravity);
//! `g_fb` is [`ControlOutput::tau_fixed_base_gravity`], zeros otherwise). The rate limit
//! acts there, per command, as libfranka's `limitRate` does: two consecutive commands
//! differ by at most `rate_i · control_period`, whatever the measured period (libfranka
//! divides by its fixed 1 ms). The magnitude limit acts on the motor torque `τ = sent + g_fb`;
//! where both cannot hold in one cycle (the limit reached while `g_fb` moves), the rate
//! limit wins, so no command ever jumps.
//!
//! Input: the command (total, in [`ControlOutput::tau`], or already as sent); output: the
//! limited command in `tau` (total), the sent command ([`Limiter::sent`]) and the per-joint
//! flags `rate_limited`, `torque_limited` and `saturated`. Entries within both limits are
//! left bit-identical. The limiter's only state is the previous command sent.

use nalgebra::DVector;

use super::{ControlOutput, ControllerSettings};

/// The rate limit's memory: the previous command sent (N·m, N), when there is one.
#[derive(Clone, Debug)]
pub(super) struct Limiter {
    sent: DVector<f64>,
    has_last: bool,
}

impl Limiter {
    /// For `n` arm joints, with no previous command (set-up; allocates).
    pub(super) fn new(n: usize) -> Self {
        Self { sent: DVector::zeros(n), has_last: false }
    }

    /// Forgets the previous command: the next one is not rate-limited.
    pub(super) fn forget(&mut self) {
        self.has_last = false;
    }

    /// Takes `sent` (n; N·m, N, in the output convention) as the previous command: what the
    /// robot was last sent before this controller took over (zeros after libfranka's
    /// start of torque control).
    pub(super) fn seed(&mut self, sent: &[f64]) {
        self.sent.as_mut_slice().copy_from_slice(sent);
        self.has_last = true;
    }

    /// The command sent this cycle (n; N·m, N, in the output convention).
    #[inline]
    pub(super) fn sent(&self) -> &[f64] {
        self.sent.as_slice()
    }

    /// Limits the total command in `out.tau` (the law's, or a recovery blend's) and records
    /// what is sent: `out.tau − out.tau_fixed_base_gravity`.
    pub(super) fn apply(&mut self, settings: &ControllerSettings, out: &mut ControlOutput) {
        let o = out;
        let rate = settings.torque_rate_limits.as_deref().filter(|_| self.has_last);
        let magnitude = settings.torque_limits.as_deref();
        o.saturated = false;
        let n = o.tau.len();
        if rate.is_none() && magnitude.is_none() {
            // Nothing to limit: the flags stay cleared and τ untouched.
            o.rate_limited.fill(false);
            o.torque_limited.fill(false);
            for i in 0..n {
                self.sent[i] = o.tau[i] - o.tau_fixed_base_gravity[i];
            }
            self.has_last = true;
            return;
        }
        for i in 0..n {
            let offset = o.tau_fixed_base_gravity[i];
            let (t, s) = self.limit_one(settings, rate, magnitude, i, o.tau[i], None, offset, o);
            o.tau[i] = t;
            self.sent[i] = s;
            o.saturated |= o.rate_limited[i] || o.torque_limited[i];
        }
        self.has_last = true;
    }

    /// Limits a command given as sent (`sent`, n; the fault policy's and the recovery
    /// blend's, which are formed in the output convention), writes the total into `out.tau`
    /// (`sent + out.tau_fixed_base_gravity`) and records what is sent.
    pub(super) fn apply_sent(
        &mut self,
        settings: &ControllerSettings,
        sent: &[f64],
        out: &mut ControlOutput,
    ) {
        let o = out;
        let rate = settings.torque_rate_limits.as_deref().filter(|_| self.has_last);
        let magnitude = settings.torque_limits.as_deref();
        o.saturated = false;
        for i in 0..o.tau.len() {
            let offset = o.tau_fixed_base_gravity[i];
            let total = sent[i] + offset;
            let (t, s) =
                self.limit_one(settings, rate, magnitude, i, total, Some(sent[i]), offset, o);
            o.tau[i] = t;
            self.sent[i] = s;
            o.saturated |= o.rate_limited[i] || o.torque_limited[i];
        }
        self.has_last = true;
    }

    /// One joint: the magnitude limit on the total `t`, then the rate limit on the sent
    /// command (`sent` when given, else `t − offset`). Returns the limited (total, sent).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn limit_one(
        &self,
        settings: &ControllerSettings,
        rate: Option<&[f64]>,
        magnitude: Option<&[f64]>,
        i: usize,
        total: f64,
        sent: Option<f64>,
        offset: f64,
        o: &mut ControlOutput,
    ) -> (f64, f64) {
        let mut t = total;
        let mut s = sent.unwrap_or(t - offset);
        o.rate_limited[i] = false;
        o.torque_limited[i] = false;
        if let Some(limit) = magnitude {
            if t > limit[i] || t < -limit[i] {
                t = t.clamp(-limit[i], limit[i]);
                s = t - offset;
                o.torque_limited[i] = true;
            }
        }
        if let Some(rate) = rate {
            let (previous, max_change) = (self.sent[i], rate[i] * settings.control_period);
            if s > previous + max_change || s < previous - max_change {
                s = s.clamp(previous - max_change, previous + max_change);
                t = s + offset;
                o.rate_limited[i] = true;
            }
        }
        (t, s)
    }
}
