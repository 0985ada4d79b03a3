//! The controller's errors: [`ControlError`](super::ControlError) (a step that could not use its sample; the
//! fault policy's torque is still written) and [`ControllerConfigError`](super::ControllerConfigError) (a controller
//! that cannot be built or a setting that cannot be changed).

/// A control step that could not use its sample. The safe output: `tau` of the
/// [`ControlOutput`](super::ControlOutput) holds what [`ControllerSettings::fault_policy`](super::ControllerSettings::fault_policy) commands (never NaN; by
/// default the last good torque, then gravity compensation), and its parts `tau_gravity`,
/// `tau_stiffness`, `tau_damping` are zero (no law was evaluated).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// An input vector has the wrong length.
    #[error("{input} has {got} entries, expected {expected}")]
    WrongLength {
        /// `theta`, `theta_dot`, `target` or `base_deflection`.
        input: &'static str,
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// An input contains NaN or infinity.
    #[error("{input} is not finite")]
    NonFiniteInput {
        /// Which input.
        input: &'static str,
    },
    /// A pose target whose quaternion `(qw, qx, qy, qz)` is further than
    /// [`QUATERNION_NORM_TOLERANCE`](super::QUATERNION_NORM_TOLERANCE) from unit norm
    /// (closer ones are normalised and used).
    #[error("target: the quaternion's norm is {norm}, not within 1e-3 of 1")]
    NotUnitQuaternion {
        /// Its norm.
        norm: f64,
    },
    /// A target coordinate beyond [`MAX_TARGET_COORDINATE`](super::MAX_TARGET_COORDINATE)
    /// (10⁶ m or rad): a finite nonsense that would make a finite but absurd torque.
    #[error("target: a coordinate of {value} is beyond 1e6 (m, rad)")]
    TargetOutOfRange {
        /// The coordinate.
        value: f64,
    },
    /// A target that a custom task's potential refuses ([`TaskPotential::target_is_valid`](super::TaskPotential::target_is_valid)).
    #[error("target: refused by the task's potential")]
    InvalidTarget,
    /// [`Controller::set_fixed_base_gravity`](super::Controller::set_fixed_base_gravity) with
    /// the total output, where nothing is subtracted.
    #[error("fixed_base_gravity is used only with torque_output = without_fixed_base_gravity")]
    FixedBaseGravityUnused,
    /// The period given to [`Controller::step_into`](super::Controller::step_into) is not
    /// finite and positive: the step ran with the nominal `control_period` (the torque is
    /// the law's) and reports it.
    #[error("dt = {dt} s is not a period (must be finite and positive); the nominal control period was used")]
    InvalidPeriod {
        /// The period given (s).
        dt: f64,
    },
    /// The worst-case step ([`Controller::measure_worst_case`](super::Controller::measure_worst_case))
    /// does not fit the control period on this machine.
    #[error("the worst case of a step, {passes} passes, takes {step_seconds:.3e} s here, more than the control period {control_period} s: lower the iterations or Newton steps, or set a pass_budget")]
    WorstCaseTooSlow {
        /// The worst-case passes.
        passes: usize,
        /// Their measured time (s).
        step_seconds: f64,
        /// The control period (s).
        control_period: f64,
    },
    /// A setter's blend time that is not finite and non-negative (the gain setters report
    /// theirs as [`ControllerConfigError::InvalidSetting`]).
    #[error("blend time {blend_time} s must be finite and non-negative")]
    InvalidBlendTime {
        /// The blend time given (s).
        blend_time: f64,
    },
    /// The ideal variant needs the true base deflection.
    #[error("the ideal variant needs the true base deflection")]
    MissingBaseDeflection,
    /// The computation produced a non-finite number.
    #[error("the control law produced a non-finite value")]
    NonFiniteOutput,
    /// The cycle had no fresh sample ([`Controller::step_without_sample`](super::Controller::step_without_sample)).
    #[error("no fresh sample this cycle")]
    NoSample,
    /// A step without a target before any target was given or set.
    #[error("no target given and none stored (pass one, or call set_target first)")]
    NoTarget,
    /// [`Controller::set_target`](super::Controller::set_target) while a target stream owns the
    /// target ([`Controller::target_stream`](super::Controller::target_stream)).
    #[error("a target stream owns the target: send it as a sample, or stop_stream first")]
    Streaming,
}

/// A controller that cannot be built from its configuration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ControllerConfigError {
    /// A gain matrix is not symmetric positive definite.
    #[error("{what} must be symmetric positive definite")]
    NotPositiveDefinite {
        /// Which matrix.
        what: &'static str,
    },
    /// A gain matrix has the wrong size.
    #[error("{what} must be {expected}×{expected}, got {rows}×{cols}")]
    WrongSize {
        /// Which matrix.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
    },
    /// The model has no actuated arm joints.
    #[error("the model has no arm joints")]
    NoArm,
    /// The frame index does not exist.
    #[error("task frame index {0} does not exist")]
    UnknownFrame(usize),
    /// A per-joint limit list has the wrong length.
    #[error("setting `{setting}` has {got} entries, expected {expected} (one per arm joint)")]
    WrongLimitLength {
        /// `torque_limits` or `torque_rate_limits`.
        setting: &'static str,
        /// The number of arm joints.
        expected: usize,
        /// Entries given.
        got: usize,
    },
    /// A per-joint limit is not finite and positive.
    #[error("setting `{setting}[{joint}]` = {value} must be finite and positive")]
    InvalidLimit {
        /// `torque_limits` or `torque_rate_limits`.
        setting: &'static str,
        /// Arm joint index (0-based).
        joint: usize,
        /// Its value.
        value: f64,
    },
    /// The null-space potential's gains or posture are unusable.
    #[error("nullspace {setting} {reason}")]
    InvalidNullSpace {
        /// `stiffness`, `damping` or `posture`.
        setting: &'static str,
        /// What is wrong, with the value.
        reason: String,
    },
    /// A [`StreamSettings`](super::StreamSettings) entry is unusable.
    #[error("stream setting `{setting}` {reason}")]
    InvalidStream {
        /// `natural_frequency`, `max_velocity`, `max_acceleration` or `stale_after`.
        setting: &'static str,
        /// What is wrong, with the value.
        reason: String,
    },
    /// [`Controller::set_base_pass`](super::Controller::set_base_pass) with an evaluation
    /// that does not apply to the model and task.
    #[error("base pass `{pass}` does not apply to this model and task (these do: {applicable})")]
    PassDoesNotApply {
        /// The pass asked for ([`super::BasePass::name`]).
        pass: &'static str,
        /// The passes that apply, comma-separated.
        applicable: String,
    },
    /// A gain setter on a controller whose task is a
    /// [`CustomTask`](super::task::CustomTask), which owns its gains.
    #[error("the custom task `{task}` owns its gains: build a new controller to change them")]
    CustomTaskGains {
        /// The custom task's name.
        task: &'static str,
    },
    /// A custom task's dimension or target length is outside what the controller supports.
    #[error("custom task `{task}`: {what} is {value}, must be 1 to {max}")]
    CustomTaskSize {
        /// The custom task's name.
        task: &'static str,
        /// `dim` or `target_len`.
        what: &'static str,
        /// Its value.
        value: usize,
        /// The largest accepted.
        max: usize,
    },
    /// [`Controller::enable_shadow_check`](super::Controller::enable_shadow_check) in a
    /// release build, where the check is compiled out.
    #[error("the shadow check needs a debug build (it is compiled out of release builds)")]
    ShadowCheckNeedsDebugBuild,
    /// A setting is out of range.
    #[error("setting `{setting}` = {value} is out of range: {reason}")]
    InvalidSetting {
        /// Setting name.
        setting: &'static str,
        /// Its value.
        value: f64,
        /// Why.
        reason: &'static str,
    },
}
