//! Gain and target changes between steps ([`Controller::set_target`],
//! [`Controller::set_task_stiffness`], [`Controller::set_task_damping`],
//! [`Controller::set_nullspace`], [`Controller::set_nullspace_projection`]): validated in place (sizes, finite, SPD), nothing changed
//! on an error, and optionally reached over a blend time by a C¹ smoothstep, advanced once
//! per step. Allocation-free (scratch sized in [`Controller::new`]).

use nalgebra::DVector;

use super::task::Task;
use super::{ControlError, Controller, ControllerConfigError, TaskPotential};

/// A blend of a value from `from` to `goal` over `duration` seconds.
#[derive(Clone, Debug)]
pub(super) struct Blend {
    from: Vec<f64>,
    goal: Vec<f64>,
    elapsed: f64,
    duration: f64,
    pub(super) active: bool,
}

impl Blend {
    pub(super) fn new(len: usize) -> Self {
        Self {
            from: vec![0.0; len],
            goal: vec![0.0; len],
            elapsed: 0.0,
            duration: 0.0,
            active: false,
        }
    }

    /// Starts a blend from `current` to `goal` (both of the blend's length).
    pub(super) fn start(&mut self, current: &[f64], goal: &[f64], duration: f64) {
        self.from.copy_from_slice(current);
        self.goal.copy_from_slice(goal);
        self.elapsed = 0.0;
        self.duration = duration;
        self.active = duration > 0.0;
    }

    /// Advances by `dt` and returns the blend fraction in [0, 1] (C¹ smoothstep); ends the
    /// blend at 1.
    pub(super) fn advance(&mut self, dt: f64) -> f64 {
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
    pub(super) fn mix(&self, s: f64, out: &mut [f64]) {
        for ((o, a), b) in out.iter_mut().zip(&self.from).zip(&self.goal) {
            *o = if s >= 1.0 { *b } else { (1.0 - s) * a + s * b };
        }
    }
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
    /// A wrong length, a non-finite value or a quaternion further than
    /// [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE) from unit (`target`;
    /// closer ones are normalised), a blend
    /// time that is not finite and non-negative (`blend_time`), or a target stream attached
    /// ([`ControlError::Streaming`]: the stream owns the target); nothing is changed then.
    pub fn set_target(&mut self, target: &[f64], blend_time: f64) -> Result<(), ControlError> {
        if self.stream.is_some() {
            return Err(ControlError::Streaming);
        }
        let normalise = self.check_target(target)?;
        let len = target.len();
        if !(blend_time.is_finite() && blend_time >= 0.0) {
            return Err(ControlError::InvalidBlendTime { blend_time });
        }
        let mut normalised = [0.0; super::MAX_TARGET_LEN];
        let target = if normalise {
            // A near-unit quaternion (QUATERNION_NORM_TOLERANCE), normalised.
            normalised[..len].copy_from_slice(target);
            normalize_quaternion(&mut normalised[3..7]);
            &normalised[..len]
        } else {
            target
        };
        if !self.rt.has_target || blend_time == 0.0 {
            self.rt.target.copy_from_slice(target);
            self.rt.has_target = true;
            self.rt.target_blend.active = false;
            return Ok(());
        }
        let rt = &mut self.rt;
        let mut goal = [0.0; super::MAX_TARGET_LEN];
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

    /// Sets how the target moves, for the feed-forward of
    /// [`ControllerSettings::feedforward`](super::ControllerSettings::feedforward): `rate`
    /// and `acceleration` are the first and second time derivatives of the target
    /// coordinates (`target_len` each: m/s and rad/s for the planar and position tasks;
    /// for the pose task m/s then the quaternion's derivative, 1/s; and per second
    /// squared). They hold for every step until set again (zeros: a target at rest, the
    /// default). With no feed-forward configured they are stored and unused. The pose task
    /// turns them into the world twist `(ṗ, ω₀ = 2 vec(q̇₀ ⊗ q₀*))` the damping acts on,
    /// at each step's target. Allocation-free.
    ///
    /// # Errors
    /// A wrong length or a non-finite value (`target_rate`, `target_acceleration`); nothing
    /// changes.
    pub fn set_target_rate(
        &mut self,
        rate: &[f64],
        acceleration: Option<&[f64]>,
    ) -> Result<(), ControlError> {
        let len = self.task.target_len();
        for (input, v) in [("target_rate", Some(rate)), ("target_acceleration", acceleration)] {
            let Some(v) = v else { continue };
            if v.len() != len {
                return Err(ControlError::WrongLength { input, expected: len, got: v.len() });
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(ControlError::NonFiniteInput { input });
            }
        }
        self.target_rate.copy_from_slice(rate);
        match acceleration {
            Some(a) => self.target_acceleration.copy_from_slice(a),
            None => self.target_acceleration.fill(0.0),
        }
        Ok(())
    }

    /// Starts streaming targets ([`super::stream`]): returns the sending side, which any
    /// thread may use to [`TargetStream::send`](super::TargetStream::send) timestamped
    /// samples; every step without an explicit target then follows them with the filter of
    /// `settings`, writing the target, and its rate and acceleration for the feed-forward
    /// ([`ControllerSettings::feedforward`](super::ControllerSettings::feedforward)). The
    /// reference starts at rest at the stored target, if there is one, else at the first
    /// sample (until which a step without a target reports `NoTarget`). Calling it again
    /// replaces the stream (the old sender's samples are no longer read). Set-up: allocates.
    ///
    /// # Errors
    /// A setting out of range, naming it ([`ControllerConfigError::InvalidSetting`]).
    pub fn target_stream(
        &mut self,
        settings: super::StreamSettings,
    ) -> Result<super::TargetStream, ControllerConfigError> {
        let len = self.task.target_len();
        if let Some((setting, reason)) = settings.problem(len) {
            return Err(ControllerConfigError::InvalidStream { setting, reason });
        }
        let (mut receiver, sender) = super::stream::StreamReceiver::new(&self.task, settings);
        if self.rt.has_target {
            receiver.start_at(&self.rt.target);
        }
        self.stream = Some(Box::new(receiver));
        Ok(sender)
    }

    /// Stops streaming: later steps use the stored target (the stream's last reference) at
    /// rest. Allocation-free (the receiver is dropped: call it outside the real-time loop,
    /// or accept one deallocation).
    pub fn stop_stream(&mut self) {
        self.stream = None;
        self.target_rate.fill(0.0);
        self.target_acceleration.fill(0.0);
    }

    /// The target's rate and acceleration the feed-forward reads (target_len each): the
    /// last [`Controller::set_target_rate`], or the stream's reference.
    pub fn target_rate(&self) -> &[f64] {
        &self.target_rate
    }

    /// What the stream did in the last step, or `None` when not streaming.
    pub fn stream_status(&self) -> Option<super::StreamStatus> {
        self.stream.as_ref().map(|s| s.status)
    }

    /// Sets the task stiffness `K_d` (r×r column-major; N/m, N·m/rad; planar and position
    /// tasks 3×3, the pose task 6×6 block-diagonal translational then rotational), reached
    /// over `blend_time` (s) by a smoothstep blend (a convex combination of SPD matrices stays
    /// SPD). Validated in place: symmetric positive definite and finite. Allocation-free.
    /// A blend makes the controller's potential time-varying: the passivity storage and the
    /// simulator's energy audit do not account for it.
    ///
    /// # Errors
    /// The wrong size, not SPD, or a bad blend time; a custom task, which owns its gains
    /// ([`ControllerConfigError::CustomTaskGains`]); nothing is changed then.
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
    /// The wrong size, not SPD, or a bad blend time; a custom task, which owns its gains
    /// ([`ControllerConfigError::CustomTaskGains`]); nothing is changed then.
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

    /// Sets how the null-space term reaches the joints ([`super::NullSpaceProjection`]) and
    /// the projector's regularisation threshold `singular_value_threshold` (a singular-value
    /// ratio in (0, 1); [`super::nullspace::DEFAULT_SINGULAR_VALUE_THRESHOLD`] is 0.01),
    /// from the next step on. Without a null-space term it is kept for the next
    /// [`Controller::set_nullspace`]. Not blended: switching between projections under
    /// way changes τ by the projected-away part at once (a step of up to `|K_n(θ − θ_n)|`);
    /// switch at rest near `θ_n`, or blend `K_n` to zero first. Allocation-free.
    ///
    /// # Errors
    /// The threshold not in (0, 1) ([`ControllerConfigError::InvalidSetting`]); nothing
    /// changes.
    pub fn set_nullspace_projection(
        &mut self,
        projection: super::NullSpaceProjection,
        singular_value_threshold: f64,
    ) -> Result<(), ControllerConfigError> {
        if !(singular_value_threshold > 0.0 && singular_value_threshold < 1.0) {
            return Err(ControllerConfigError::InvalidSetting {
                setting: "nullspace singular_value_threshold",
                value: singular_value_threshold,
                reason: "must be in (0, 1)",
            });
        }
        let ns = match self.settings.nullspace.as_mut() {
            Some(ns) => ns,
            None => &mut self.nullspace_spare,
        };
        ns.projection = projection;
        ns.singular_value_threshold = singular_value_threshold;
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
        super::check_gain_magnitude(what, a)?;
        if !super::is_spd_in_place(a, r, semi, &mut self.rt.check) {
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

    /// Ends every gain and target blend at its goal ([`Controller::reset`]).
    pub(super) fn finish_blends(&mut self) {
        if self.rt.gain_blending() {
            self.advance_active_gain_blends(f64::INFINITY);
        }
        if self.rt.target_blend.active {
            let s = self.rt.target_blend.advance(f64::INFINITY);
            let rt = &mut self.rt;
            rt.target_blend.mix(s, &mut rt.target);
            if let Task::Pose(_) = self.task {
                normalize_quaternion(&mut self.rt.target[3..7]);
            }
        }
    }

    /// Stores the target that holds the arm where it is at rest at angles `theta` (rad, m;
    /// n): the tool pose at the estimated deflection, `t = f(x̄_b(θ, t), θ)`, iterated to its
    /// fixed point (with zero task error the estimate is the sag under gravity alone; the
    /// map contracts as the estimate does, and 50 passes reach rounding for any base the
    /// estimate handles). [`Controller::target_at`] is the pose at zero deflection instead,
    /// which on a mobile base is off by the sag (about 1 cm). Allocation-free; the passes
    /// run the law, so the warm start and the fall-back are forgotten afterwards, but not
    /// the rate limit's previous command, the fault history or the blends.
    ///
    /// # Errors
    /// A wrong length or non-finite `theta`, a target stream attached
    /// ([`ControlError::Streaming`]), or a non-finite law; the stored target is then
    /// unchanged.
    pub fn set_target_at_rest(&mut self, theta: &[f64]) -> Result<(), ControlError> {
        if self.stream.is_some() {
            return Err(ControlError::Streaming);
        }
        self.store_target_at_rest(theta)
    }

    /// [`Controller::set_target_at_rest`] without the stream check (activation restarts a
    /// stream at the result).
    pub(super) fn store_target_at_rest(&mut self, theta: &[f64]) -> Result<(), ControlError> {
        let (m, n) = (self.model.base_dof(), self.model.arm_dof());
        super::check_vector("theta", theta, n)?;
        let len = self.task.target_len();
        let mut target = [0.0; super::MAX_TARGET_LEN];
        let mut next = [0.0; super::MAX_TARGET_LEN];
        // The pose at zero deflection starts the iteration.
        self.q.fill(0.0);
        self.q.as_mut_slice()[m..m + n].copy_from_slice(theta);
        crate::forward_kinematics(&self.model, &mut self.data, &self.q);
        self.task.target_at(&self.data, &mut target[..len]);
        // At rest: θ̇ = 0 (the differenced-rate scratch, zeroed and moved out for the law);
        // the ideal variant is evaluated at zero deflection (the scratch of length m).
        self.rt.rate.estimate.fill(0.0);
        let zeros = std::mem::take(&mut self.rt.rate.estimate);
        let base = std::mem::take(&mut self.rt.zero_base);
        let ideal = self.settings.variant == super::Variant::Ideal;
        let dt = self.settings.control_period;
        let center = match &self.task {
            Task::Planar(t) => t.angle_center,
            _ => 0.0,
        };
        let mut result = Ok(());
        for _ in 0..50 {
            let b = ideal.then_some(&base[..]);
            if let Err(e) = self.law_step(dt, theta, &zeros, &target[..len], b) {
                result = Err(e);
                break;
            }
            self.q.as_mut_slice()[..m].copy_from_slice(self.output.base_estimate.as_slice());
            self.q.as_mut_slice()[m..m + n].copy_from_slice(theta);
            crate::forward_kinematics(&self.model, &mut self.data, &self.q);
            self.task.target_at(&self.data, &mut next[..len]);
            let done = target[..len]
                .iter()
                .zip(&next[..len])
                .all(|(a, b)| (a - b).abs() <= 1e-15 * (1.0 + a.abs()));
            target[..len].copy_from_slice(&next[..len]);
            if done {
                break;
            }
        }
        self.rt.rate.estimate = zeros;
        self.rt.zero_base = base;
        // What the passes moved: the warm start, the fall-back, the planar winding. The rate
        // limit, the fault history and the blends are untouched (none of the passes sent
        // anything).
        self.warm.fill(0.0);
        self.rt.fallback.reset();
        if let Task::Planar(t) = &mut self.task {
            t.angle_center = center;
        }
        result?;
        self.rt.target[..len].copy_from_slice(&target[..len]);
        self.rt.has_target = true;
        self.rt.target_blend.active = false;
        Ok(())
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
        projection: super::NullSpaceProjection::Unprojected,
        singular_value_threshold: super::nullspace::DEFAULT_SINGULAR_VALUE_THRESHOLD,
    }
}

pub(super) fn normalize_quaternion(q: &mut [f64]) {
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
