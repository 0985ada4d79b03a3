//! Streamed targets: a planner, a teleoperator or a learned policy sends target samples at
//! 10–100 Hz from its own thread; the 1 kHz real-time step turns them into a smooth target
//! with bounded velocity and acceleration, and hands its rate to the feed-forward.
//!
//! - **Hand-off** ([`TargetStream`], from [`Controller::target_stream`]): a sequence lock of
//!   atomics (no mutex, no allocation, no `unsafe`). [`TargetStream::send`] is wait-free
//!   for one writer and lock-free for several (they take turns; one preempted mid-write
//!   stalls the others, never the step); the step reads the newest sample, never a torn one,
//!   and never waits: if a write is under way it keeps the previous sample for this cycle.
//! - **Samples** carry the sender's timestamp (s, any monotonic clock of the sender's). A
//!   sample whose timestamp is not later than the last one sent is refused by `send`
//!   (out-of-order or repeated; counted in [`StreamStatus::rejected`]). A sample that fails
//!   the target check (length, finite, unit quaternion) is refused by `send`.
//! - **The reference** follows the stream by a critically damped second-order filter with
//!   saturation, run once per step with its period `dt`:
//!
//!   ```text
//!   x_s = x_k + v_k·min(τ, T_k)          (the newest sample, extrapolated at its rate v_k,
//!                                         at most one sample interval T_k ahead)
//!   e = x_s − x_r,   v_c = clamp(v_k + sign(e)·min(ω|e|/2, √(a_max |e|)), ±v_max)
//!   a = clamp(2ω(v_c − v_r), ±a_max),   v_r ← clamp(v_r + a·dt, ±v_max),  x_r ← x_r + v_r·dt
//!   ```
//!
//!   Near the sample this is the critically damped `a = ω²e + 2ω(v_k − v_r)`; far from it
//!   the commanded speed never exceeds the one from which half of `a_max` brakes the
//!   reference onto the sample (the other half is left for the sample's own change of
//!   rate), so a jump is covered at `v_max` without overshoot (a plain saturated
//!   second-order filter overshoots by about `v_max²/(2a_max)` there).
//!
//!   per target coordinate (position, the planar angle), with `τ` the controller time since
//!   the sample arrived and `v_k = (x_k − x_{k−1})/(t_k − t_{k−1})` from the sender's
//!   timestamps. For a pose the orientation is filtered on SO(3): `x_s − x_r` is the rotation
//!   vector of `q_s ⊗ q_r*`, `v` the world angular velocity, and `q_r ← exp(v_r dt) ⊗ q_r`.
//!   The reference is C¹ (its velocity is continuous, its acceleration bounded by `a_max`),
//!   so a jump in the stream becomes a bounded motion. Its acceleration still jumps when a
//!   sample arrives; the acceleration handed to the feed-forward passes a first-order
//!   low-pass of time constant `2/ω` first, so `Λ ẍ_d` has no step either. The samples'
//!   rate is clamped to `v_max`; the planar task's angle is unwrapped against the previous
//!   sample (a stream crossing ±π turns the short way).
//! - **Stale**: once `τ` exceeds [`StreamSettings::stale_after`] the stream is stale: the
//!   reference stops extrapolating and comes to rest at the newest sample
//!   ([`StreamStatus::stale`]); a fresh sample resumes it.
//!
//! The reference advances in every step that has a sample (also one whose θ or θ̇ then fails
//! its check); [`Controller::step_without_sample`](super::Controller::step_without_sample)
//! freezes it, and after a fault it catches up within its bounds. A step given an explicit
//! target uses it and restarts the reference there at rest; `set_target` is refused while
//! streaming (the stream owns the target). A target stored after the stream was attached
//! (by an explicit step target) is where the reference starts.
//!
//! [`Controller::target_stream`]: super::Controller::target_stream

use std::sync::atomic::{fence, AtomicU64, Ordering};
use std::sync::Arc;

use super::task::MAX_TARGET_LEN;

/// How the reference follows the stream (module docs). Every field is per target
/// coordinate where that applies; the orientation of a pose uses the rotational entries
/// (`max_velocity[3]`, `max_acceleration[3]`) for the angular velocity's norm.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamSettings {
    /// The filter's natural frequency ω (rad/s, > 0): the reference settles on a still
    /// target within about 6/ω (critically damped). Default 40 rad/s (0.15 s), well above
    /// a 10 Hz stream's content and below a 1 kHz loop's.
    pub natural_frequency: f64,
    /// `v_max` per target coordinate (target units per second, > 0; for a pose: m/s for
    /// x, y, z, then rad/s for the angular velocity in entry 3; entries 4–6 unused).
    pub max_velocity: Vec<f64>,
    /// `a_max` per target coordinate (per second squared, > 0; the pose's as for
    /// `max_velocity`).
    pub max_acceleration: Vec<f64>,
    /// A sample older than this (s of controller time since it arrived, > 0) makes the
    /// stream stale. Default 0.2 s (two samples lost at 10 Hz).
    pub stale_after: f64,
}

impl StreamSettings {
    /// Settings for a target of `target_len` coordinates: ω = 40 rad/s, `v_max` = 1 (m/s,
    /// rad/s), `a_max` = 10 (m/s², rad/s²), stale after 0.2 s.
    pub fn new(target_len: usize) -> Self {
        Self {
            natural_frequency: 40.0,
            max_velocity: vec![1.0; target_len],
            max_acceleration: vec![10.0; target_len],
            stale_after: 0.2,
        }
    }

    /// The first setting that is not usable for `target_len` coordinates: its name and why.
    pub(crate) fn problem(&self, target_len: usize) -> Option<(&'static str, String)> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.natural_frequency) {
            let w = self.natural_frequency;
            return Some(("natural_frequency", format!("must be finite and positive, got {w}")));
        }
        if !positive(self.stale_after) {
            let s = self.stale_after;
            return Some(("stale_after", format!("must be finite and positive, got {s}")));
        }
        for (what, v) in
            [("max_velocity", &self.max_velocity), ("max_acceleration", &self.max_acceleration)]
        {
            if v.len() != target_len {
                return Some((what, format!("needs {target_len} values, got {}", v.len())));
            }
            if let Some(x) = v.iter().find(|x| !positive(**x)) {
                return Some((what, format!("entries must be finite and positive, got {x}")));
            }
        }
        None
    }
}

/// The shared mailbox: a sequence lock over the newest sample.
#[derive(Debug)]
struct Mailbox {
    /// Even: stable; odd: a write under way.
    sequence: AtomicU64,
    /// The sample's timestamp (f64 bits) and its coordinates.
    time: AtomicU64,
    values: [AtomicU64; MAX_TARGET_LEN],
    len: usize,
    /// Whether a sample was ever written, and how many `send` refused as out of order.
    written: std::sync::atomic::AtomicBool,
    rejected: AtomicU64,
}

/// The sending side of a target stream ([`super::Controller::target_stream`]): cheap to
/// clone, `Send + Sync`, usable from any thread. Dropping every clone just stops the samples
/// (the stream goes stale).
#[derive(Clone, Debug)]
pub struct TargetStream {
    mailbox: Arc<Mailbox>,
    task: super::Task,
}

/// Why [`TargetStream::send`] refused a sample.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum StreamError {
    /// The timestamp is not finite.
    #[error("stream sample: the timestamp must be finite, got {0}")]
    BadTime(f64),
    /// The target is not valid for the task.
    #[error("stream sample: {0}")]
    BadTarget(super::ControlError),
    /// The timestamp is not later than the last sample's (out of order, or repeated): the
    /// sample is dropped and counted ([`StreamStatus::rejected`]).
    #[error("stream sample: timestamp {time} s is not later than the last sample's {last} s")]
    OutOfOrder {
        /// This sample's timestamp (s).
        time: f64,
        /// The last accepted sample's (s).
        last: f64,
    },
}

impl TargetStream {
    /// Sends the target `target` (task coordinates, as [`super::Controller::set_target`]
    /// takes them) stamped `time` (s, the sender's monotonic clock). Never blocks the
    /// real-time step; wait-free for one sender (concurrent senders take turns). The
    /// mailbox holds the newest sample: one the step has not read yet is replaced.
    /// Allocation-free.
    ///
    /// # Errors
    /// A non-finite timestamp, a timestamp not later than the last sample's
    /// ([`StreamError::OutOfOrder`], counted), or a target of the wrong length, non-finite
    /// or with a quaternion further than
    /// [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE) from unit (closer
    /// ones are normalised); the mailbox keeps the previous sample.
    pub fn send(&self, time: f64, target: &[f64]) -> Result<(), StreamError> {
        if !time.is_finite() {
            return Err(StreamError::BadTime(time));
        }
        let normalise =
            super::check_target_for(&self.task, target).map_err(StreamError::BadTarget)?;
        let mut normalised = [0.0; super::MAX_TARGET_LEN];
        let target = if normalise {
            // A near-unit quaternion (QUATERNION_NORM_TOLERANCE), normalised.
            normalised[..target.len()].copy_from_slice(target);
            super::setters::normalize_quaternion(&mut normalised[3..7]);
            &normalised[..target.len()]
        } else {
            target
        };
        let m = &self.mailbox;
        // Take the lock: even → odd (another sender holding it: spin, it is a few stores).
        let mut s = m.sequence.load(Ordering::Relaxed);
        loop {
            if s % 2 == 1 {
                std::hint::spin_loop();
                s = m.sequence.load(Ordering::Relaxed);
                continue;
            }
            match m.sequence.compare_exchange_weak(s, s + 1, Ordering::Acquire, Ordering::Relaxed) {
                Ok(_) => break,
                Err(now) => s = now,
            }
        }
        // Out of order against the last written sample (checked under the lock, so two
        // senders cannot interleave around it).
        let last = f64::from_bits(m.time.load(Ordering::Relaxed));
        if m.written.load(Ordering::Relaxed) && time <= last {
            m.rejected.fetch_add(1, Ordering::Relaxed);
            m.sequence.store(s, Ordering::Release);
            return Err(StreamError::OutOfOrder { time, last });
        }
        fence(Ordering::Release);
        m.time.store(time.to_bits(), Ordering::Relaxed);
        m.written.store(true, Ordering::Relaxed);
        for (slot, v) in m.values.iter().zip(target) {
            slot.store(v.to_bits(), Ordering::Relaxed);
        }
        m.sequence.store(s + 2, Ordering::Release);
        Ok(())
    }
}

/// What the stream did in the last step ([`super::Controller::stream_status`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StreamStatus {
    /// Samples accepted so far.
    pub accepted: u64,
    /// Samples dropped for a timestamp not later than the last accepted one.
    pub rejected: u64,
    /// The newest sample is older than `stale_after`: the reference rests at it.
    pub stale: bool,
    /// The reference's acceleration or velocity was clamped in this step.
    pub limited: bool,
    /// Controller time since the newest sample arrived (s).
    pub age: f64,
}

/// The receiving side, owned by the controller: the mailbox, the last two accepted samples
/// and the filter's state. Allocation-free after construction.
#[derive(Clone, Debug)]
pub(crate) struct StreamReceiver {
    mailbox: Arc<Mailbox>,
    settings: StreamSettings,
    pose: bool,
    /// The planar task's angle coordinate (unwrapped against the previous sample).
    angle: Option<usize>,
    /// The mailbox sequence last read.
    sequence: u64,
    /// Newest and previous accepted samples: time stamps and values.
    newest: [f64; MAX_TARGET_LEN],
    newest_time: f64,
    previous: [f64; MAX_TARGET_LEN],
    previous_time: f64,
    samples: u64,
    /// The newest sample's rate `v_k` (per coordinate; the pose's world angular velocity
    /// in 3..6) and the interval it was measured over (s).
    sample_rate: [f64; MAX_TARGET_LEN],
    interval: f64,
    /// The reference: value, rate (pose: angular velocity in 3..6), acceleration.
    value: [f64; MAX_TARGET_LEN],
    rate: [f64; MAX_TARGET_LEN],
    acceleration: [f64; MAX_TARGET_LEN],
    /// The acceleration handed to the feed-forward: `acceleration` through a first-order
    /// low-pass of time constant 2/ω (the reference's acceleration jumps when a sample
    /// arrives; Λ ẍ_d would turn that into a torque step).
    smoothed: [f64; MAX_TARGET_LEN],
    started: bool,
    /// Samples the receiver dropped as not later than the last it accepted.
    stale_reads: u64,
    pub(crate) status: StreamStatus,
}

impl StreamReceiver {
    /// A receiver and its sending side for `task` (set-up; allocates).
    pub(crate) fn new(task: &super::Task, settings: StreamSettings) -> (Self, TargetStream) {
        use super::TaskPotential;
        let len = task.target_len();
        let mailbox = Arc::new(Mailbox {
            sequence: AtomicU64::new(0),
            time: AtomicU64::new(0),
            values: std::array::from_fn(|_| AtomicU64::new(0)),
            len,
            written: std::sync::atomic::AtomicBool::new(false),
            rejected: AtomicU64::new(0),
        });
        let receiver = Self {
            mailbox: Arc::clone(&mailbox),
            settings,
            pose: matches!(task, super::Task::Pose(_)),
            angle: matches!(task, super::Task::Planar(_)).then_some(2),
            sequence: 0,
            newest: [0.0; MAX_TARGET_LEN],
            newest_time: 0.0,
            previous: [0.0; MAX_TARGET_LEN],
            previous_time: 0.0,
            samples: 0,
            sample_rate: [0.0; MAX_TARGET_LEN],
            interval: 0.0,
            value: [0.0; MAX_TARGET_LEN],
            rate: [0.0; MAX_TARGET_LEN],
            acceleration: [0.0; MAX_TARGET_LEN],
            smoothed: [0.0; MAX_TARGET_LEN],
            started: false,
            stale_reads: 0,
            status: StreamStatus::default(),
        };
        (receiver, TargetStream { mailbox, task: task.clone() })
    }

    /// Starts the reference at rest at `target` (the stored target when streaming starts).
    pub(crate) fn start_at(&mut self, target: &[f64]) {
        let len = self.mailbox.len;
        self.value[..len].copy_from_slice(&target[..len]);
        self.rate = [0.0; MAX_TARGET_LEN];
        self.acceleration = [0.0; MAX_TARGET_LEN];
        self.smoothed = [0.0; MAX_TARGET_LEN];
        self.started = true;
    }

    /// Reads the mailbox: a new, later sample is accepted. Never waits.
    fn poll(&mut self) {
        let m = &self.mailbox;
        self.status.rejected = m.rejected.load(Ordering::Relaxed) + self.stale_reads;
        let s1 = m.sequence.load(Ordering::Acquire);
        if s1 == self.sequence || s1 % 2 == 1 {
            return;
        }
        let mut sample = [0.0; MAX_TARGET_LEN];
        let time = f64::from_bits(m.time.load(Ordering::Relaxed));
        for (v, slot) in sample.iter_mut().zip(&m.values[..m.len]) {
            *v = f64::from_bits(slot.load(Ordering::Relaxed));
        }
        fence(Ordering::Acquire);
        if m.sequence.load(Ordering::Relaxed) != s1 {
            return; // torn: a write came in between; the next cycle reads it
        }
        self.sequence = s1;
        if let Some(i) = self.angle {
            // The planar angle is a number on a circle: take the sample's turn nearest the
            // previous sample's (or the reference's), so that a stream crossing ±π moves
            // the short way.
            let near = if self.samples > 0 {
                self.newest[i]
            } else if self.started {
                self.value[i]
            } else {
                sample[i]
            };
            let tau = std::f64::consts::TAU;
            sample[i] = near + (sample[i] - near - tau * ((sample[i] - near) / tau).round());
        }
        if self.samples > 0 && time <= self.newest_time {
            // Only after a sender's clock went back between two reads (the mailbox refuses
            // older samples): dropped, counted.
            self.stale_reads += 1;
            return;
        }
        self.previous = self.newest;
        self.previous_time = self.newest_time;
        self.newest = sample;
        self.newest_time = time;
        self.samples += 1;
        self.status.accepted = self.samples;
        self.status.age = 0.0;
        let len = m.len;
        if !self.started {
            self.start_at(&sample[..len]);
        }
        self.sample_rate = [0.0; MAX_TARGET_LEN];
        self.interval = 0.0;
        // The samples' rate, from their timestamps, clamped to the reference's speed bounds
        // (a burst of samples microseconds apart must not give an infinite rate).
        if self.samples >= 2 {
            let dt = self.newest_time - self.previous_time;
            self.interval = dt;
            let st = &self.settings;
            for i in 0..len {
                let v = (self.newest[i] - self.previous[i]) / dt;
                let v_max = st.max_velocity[i];
                self.sample_rate[i] = if v.is_finite() { v.clamp(-v_max, v_max) } else { 0.0 };
            }
            if self.pose {
                let w = rotation_vector(&self.newest[3..7], &self.previous[3..7]);
                let mut omega = [w[0] / dt, w[1] / dt, w[2] / dt];
                if omega.iter().any(|x| !x.is_finite()) {
                    omega = [0.0; 3];
                }
                scale_to(&mut omega, st.max_velocity[3]);
                self.sample_rate[3..6].copy_from_slice(&omega);
                self.sample_rate[6] = 0.0;
            }
        }
    }

    /// Advances the reference by `dt` (s) and writes it: the target (target_len), its rate
    /// and its acceleration (the target coordinates' derivatives: for a pose the
    /// quaternion's). Returns false before the first sample (nothing written).
    pub(crate) fn advance(
        &mut self,
        dt: f64,
        has_target: bool,
        target: &mut [f64],
        target_rate: &mut [f64],
        target_acceleration: &mut [f64],
    ) -> bool {
        if !self.started && has_target {
            // A target stored after the stream was attached: start there, not at the first
            // sample.
            self.start_at(target);
        }
        self.poll();
        if !self.started {
            return false;
        }
        let len = self.mailbox.len;
        let st = &self.settings;
        let (w, stale_after) = (st.natural_frequency, st.stale_after);
        self.status.age += dt;
        let stale = self.samples == 0 || self.status.age > stale_after;
        self.status.stale = stale;
        // The extrapolated sample and its rate.
        let ahead = if stale { 0.0 } else { self.status.age.min(self.interval) };
        let mut limited = false;
        let linear = if self.pose { 3 } else { len };
        for i in 0..linear {
            let (vs, xs) = if self.samples == 0 {
                (0.0, self.value[i])
            } else if stale {
                (0.0, self.newest[i])
            } else {
                (self.sample_rate[i], self.newest[i] + self.sample_rate[i] * ahead)
            };
            let (a_max, v_max) = (st.max_acceleration[i], st.max_velocity[i]);
            let (a, a_c) = approach(xs - self.value[i], vs, self.rate[i], w, v_max, a_max);
            let v = (self.rate[i] + a_c * dt).clamp(-v_max, v_max);
            limited |= a_c != a || v != self.rate[i] + a_c * dt;
            self.acceleration[i] = (v - self.rate[i]) / dt;
            self.rate[i] = v;
            self.value[i] += v * dt;
        }
        if self.pose && self.samples > 0 {
            limited |= self.advance_orientation(dt, stale, ahead);
        }
        self.status.limited = limited;
        if self.value[..len].iter().chain(&self.rate[..len]).any(|x| !x.is_finite()) {
            // Cannot happen with finite samples and bounds; if it does, rest at the newest
            // sample rather than hand a NaN on.
            let newest = self.newest;
            self.start_at(&newest[..len]);
        }
        let k = dt / (2.0 / w + dt);
        for i in 0..len {
            self.smoothed[i] += k * (self.acceleration[i] - self.smoothed[i]);
        }
        target[..len].copy_from_slice(&self.value[..len]);
        target_rate[..len].copy_from_slice(&self.rate[..len]);
        target_acceleration[..len].copy_from_slice(&self.smoothed[..len]);
        if self.pose {
            // q̇ = ½ ω ⊗ q,  q̈ = ½ (ω̇ ⊗ q + ω ⊗ q̇).
            let q = quat(&self.value[3..7]);
            let omega = nalgebra::Quaternion::new(0.0, self.rate[3], self.rate[4], self.rate[5]);
            let alpha = nalgebra::Quaternion::new(
                0.0,
                self.smoothed[3],
                self.smoothed[4],
                self.smoothed[5],
            );
            let dq = omega * q * 0.5;
            let ddq = (alpha * q + omega * dq) * 0.5;
            target[3..7].copy_from_slice(&self.value[3..7]);
            target_rate[3..7].copy_from_slice(&[dq.w, dq.i, dq.j, dq.k]);
            target_acceleration[3..7].copy_from_slice(&[ddq.w, ddq.i, ddq.j, ddq.k]);
        }
        true
    }

    /// The pose's orientation on SO(3): the angular velocity (world) follows the
    /// extrapolated sample's; `|ω|` and `|ω̇|` bounded by entry 3 of the limits. Whether a
    /// bound acted.
    fn advance_orientation(&mut self, dt: f64, stale: bool, ahead: f64) -> bool {
        let st = &self.settings;
        let w = st.natural_frequency;
        let (v_max, a_max) = (st.max_velocity[3], st.max_acceleration[3]);
        let sample_omega = if stale {
            [0.0; 3]
        } else {
            [self.sample_rate[3], self.sample_rate[4], self.sample_rate[5]]
        };
        // q_s = exp(ω_k · ahead) ⊗ q_k.
        let qk = quat(&self.newest[3..7]);
        let qs = exp_rotation(&sample_omega.map(|x| x * ahead)) * qk;
        let qr = quat(&self.value[3..7]);
        let e = rotation_vector(&[qs.w, qs.i, qs.j, qs.k], &[qr.w, qr.i, qr.j, qr.k]);
        // The approach law along the error's direction (module docs), in 3-D.
        let e_norm = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
        let speed = approach_speed(e_norm, w, a_max);
        let mut v_cmd = [0.0; 3];
        for i in 0..3 {
            let dir = if e_norm > 0.0 { e[i] / e_norm } else { 0.0 };
            v_cmd[i] = sample_omega[i] + dir * speed;
        }
        let mut limited = scale_to(&mut v_cmd, v_max);
        let mut a = [0.0; 3];
        for i in 0..3 {
            a[i] = 2.0 * w * (v_cmd[i] - self.rate[3 + i]);
        }
        limited |= scale_to(&mut a, a_max);
        let mut v = [0.0; 3];
        for i in 0..3 {
            v[i] = self.rate[3 + i] + a[i] * dt;
        }
        limited |= scale_to(&mut v, v_max);
        for i in 0..3 {
            self.acceleration[3 + i] = (v[i] - self.rate[3 + i]) / dt;
            self.rate[3 + i] = v[i];
        }
        self.acceleration[6] = 0.0;
        self.rate[6] = 0.0;
        let q = (exp_rotation(&v.map(|x| x * dt)) * qr).normalize();
        // Keep the hemisphere of the samples (q and −q are one orientation).
        let sign = if q.coords.dot(&qk.coords) < 0.0 { -1.0 } else { 1.0 };
        self.value[3..7].copy_from_slice(&[sign * q.w, sign * q.i, sign * q.j, sign * q.k]);
        limited
    }
}

/// The speed at which the reference closes a distance `e` (≥ 0): `ω/2·e` near the sample
/// (so that the law is the critically damped `ω²e + 2ω(v_s − v)` there) and never more than
/// `√(a_max e)`, the speed from which half of `a_max` stops it within `e` (the other half
/// is left for the sample's own change of rate: with all of it the reference overshot a
/// jump by 24 mm in the test's model).
fn approach_speed(e: f64, w: f64, a_max: f64) -> f64 {
    (0.5 * w * e).min((a_max * e).sqrt())
}

/// The approach law for one coordinate: the commanded velocity `v_s + sign(e)·speed(|e|)`
/// (clamped to `±v_max`), reached at the rate `2ω`; returns the acceleration before and
/// after its clamp to `±a_max`.
fn approach(e: f64, vs: f64, v: f64, w: f64, v_max: f64, a_max: f64) -> (f64, f64) {
    let v_cmd = (vs + e.signum() * approach_speed(e.abs(), w, a_max)).clamp(-v_max, v_max);
    let a = 2.0 * w * (v_cmd - v);
    (a, a.clamp(-a_max, a_max))
}

fn quat(v: &[f64]) -> nalgebra::Quaternion<f64> {
    nalgebra::Quaternion::new(v[0], v[1], v[2], v[3])
}

/// The rotation vector (rad, world axes) of `a ⊗ b*` for unit quaternions `(w, x, y, z)`:
/// the rotation that takes b to a, the shorter way. By `atan2` of the vector part's norm
/// and the scalar: nalgebra's `scaled_axis` takes the angle as `2 acos(|w|)`, which loses
/// angles below about 10⁻⁸ rad, the filter's error near the sample.
fn rotation_vector(a: &[f64], b: &[f64]) -> [f64; 3] {
    let mut d = quat(a) * quat(b).conjugate();
    if d.w < 0.0 {
        d = -d;
    }
    let s = (d.i * d.i + d.j * d.j + d.k * d.k).sqrt();
    if s < 1e-12 {
        return [2.0 * d.i, 2.0 * d.j, 2.0 * d.k];
    }
    let angle = 2.0 * s.atan2(d.w);
    [d.i / s * angle, d.j / s * angle, d.k / s * angle]
}

/// The unit quaternion of the rotation vector `v` (rad).
fn exp_rotation(v: &[f64; 3]) -> nalgebra::Quaternion<f64> {
    nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::new(v[0], v[1], v[2]))
        .into_inner()
}

/// Scales `v` to norm at most `max`; whether it did.
fn scale_to(v: &mut [f64; 3], max: f64) -> bool {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if n > max {
        v.iter_mut().for_each(|x| *x *= max / n);
        true
    } else {
        false
    }
}
