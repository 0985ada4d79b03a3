//! Streamed targets through the C ABI: a sender handle that another thread (a planner, a
//! teleoperation or policy node at 10–100 Hz) uses to send timestamped targets, which the
//! controller's 1 kHz step follows with bounded velocity and acceleration
//! (`flexbase::controller::stream`; docs/tracking.md).
//!
//! Unlike a controller handle, a [`FlexbaseTargetStream`] **is** safe to use from another
//! thread than the controller's, concurrently with its steps (that is its purpose); several
//! threads may send on one stream (they take turns). Sending allocates nothing and never
//! blocks the step. Errors of `send` go to the calling thread's [`crate::flexbase_last_error`].

use std::panic::{catch_unwind, AssertUnwindSafe};

use flexbase::controller::{StreamError, StreamSettings, TargetStream};

use crate::error_buffer::set_thread_error_fmt;
use crate::{slice, with_handle, FlexbaseController, FlexbaseStatus};

/// The sending side of a target stream (opaque; from
/// [`flexbase_controller_target_stream`], freed with [`flexbase_target_stream_free`]).
#[derive(Debug)]
pub struct FlexbaseTargetStream {
    inner: TargetStream,
}

/// What the stream did in the last step ([`flexbase_controller_stream_status`]).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlexbaseStreamStatus {
    /// Samples accepted so far.
    pub accepted: u64,
    /// Samples refused as out of order or repeated.
    pub rejected: u64,
    /// Controller time since the newest sample arrived (s).
    pub age: f64,
    /// The newest sample is older than the stale time: the reference rests at it.
    pub stale: bool,
    /// The reference's velocity or acceleration bound acted in the last step.
    pub limited: bool,
}

/// Starts streaming targets on `controller` and writes the sender to `*out` (set-up:
/// allocates; call it before the real-time loop). `natural_frequency` is the reference
/// filter's ω (rad/s; 40 follows a 10 Hz stream within about 0.15 s), `max_velocity` and
/// `max_acceleration` its bounds per target coordinate (`len` = the target length each;
/// for a pose m/s and m/s² for x, y, z, then rad/s and rad/s² for the angular velocity in
/// entry 3, entries 4–6 unused), `stale_after` (s) the age at which the stream counts as
/// stale and the reference comes to rest at the newest sample. From then on every step
/// given no target follows the stream. On error `*out` is null and the handle's message
/// names the setting.
///
/// # Safety
/// `controller` a live handle; `max_velocity` and `max_acceleration` point to `len`
/// doubles; `out` to storage for one pointer.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_target_stream(
    controller: *mut FlexbaseController,
    natural_frequency: f64,
    max_velocity: *const f64,
    max_acceleration: *const f64,
    len: usize,
    stale_after: f64,
    out: *mut *mut FlexbaseTargetStream,
) -> FlexbaseStatus {
    if out.is_null() {
        return FlexbaseStatus::NullPointer;
    }
    // SAFETY: `out` is non-null and writable (the caller's contract).
    unsafe { *out = std::ptr::null_mut() };
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            let (Some(v), Some(a)) = (slice(max_velocity, len), slice(max_acceleration, len))
            else {
                return h.fail_null("max_velocity or max_acceleration is null");
            };
            let settings = StreamSettings {
                natural_frequency,
                max_velocity: v.to_vec(),
                max_acceleration: a.to_vec(),
                stale_after,
            };
            match h.target_stream(settings) {
                Ok(inner) => {
                    // SAFETY: as above.
                    *out = Box::into_raw(Box::new(FlexbaseTargetStream { inner }));
                    FlexbaseStatus::Ok
                }
                Err(status) => status,
            }
        })
    }
}

/// Sends a target sample (`len` = the target length, task coordinates as for
/// `flexbase_controller_set_target`) stamped `time` (s, the sender's monotonic
/// clock). Thread-safe, allocation-free, never blocks the controller's step. A timestamp
/// not later than the last sample's gives `FLEXBASE_STATUS_OUT_OF_ORDER`; a non-finite
/// time or value, or a non-unit quaternion, `FLEXBASE_STATUS_NON_FINITE_INPUT`; a wrong
/// length `FLEXBASE_STATUS_WRONG_LENGTH` (the calling thread's message says which).
///
/// # Safety
/// `stream` null or a live stream; `target` points to `len` doubles.
#[no_mangle]
pub unsafe extern "C" fn flexbase_target_stream_send(
    stream: *const FlexbaseTargetStream,
    time: f64,
    target: *const f64,
    len: usize,
) -> FlexbaseStatus {
    if stream.is_null() {
        set_thread_error_fmt(format_args!("stream is null"));
        return FlexbaseStatus::NullPointer;
    }
    // SAFETY: a live stream (the caller's contract); `send` takes `&self`.
    let stream = unsafe { &*stream };
    // SAFETY: the caller's contract.
    let Some(target) = (unsafe { slice(target, len) }) else {
        set_thread_error_fmt(format_args!("target is null"));
        return FlexbaseStatus::NullPointer;
    };
    let result = catch_unwind(AssertUnwindSafe(|| stream.inner.send(time, target)));
    match result {
        Ok(Ok(())) => {
            set_thread_error_fmt(format_args!(""));
            FlexbaseStatus::Ok
        }
        Ok(Err(e)) => {
            set_thread_error_fmt(format_args!("{e}"));
            match e {
                StreamError::OutOfOrder { .. } => FlexbaseStatus::OutOfOrder,
                StreamError::BadTarget(flexbase::controller::ControlError::WrongLength {
                    ..
                }) => FlexbaseStatus::WrongLength,
                StreamError::BadTarget(
                    flexbase::controller::ControlError::NotUnitQuaternion { .. }
                    | flexbase::controller::ControlError::TargetOutOfRange { .. }
                    | flexbase::controller::ControlError::InvalidTarget,
                ) => FlexbaseStatus::InvalidTarget,
                _ => FlexbaseStatus::NonFiniteInput,
            }
        }
        Err(_) => {
            set_thread_error_fmt(format_args!(
                "flexbase panicked (a bug): the sample was not sent"
            ));
            FlexbaseStatus::Panic
        }
    }
}

/// Frees a stream sender (null is allowed). The controller keeps following the samples it
/// has; with no sender left the stream goes stale.
///
/// # Safety
/// `stream` null or from [`flexbase_controller_target_stream`], not yet freed.
#[no_mangle]
pub unsafe extern "C" fn flexbase_target_stream_free(stream: *mut FlexbaseTargetStream) {
    if stream.is_null() {
        return;
    }
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: from Box::into_raw in `flexbase_controller_target_stream`, freed once.
        drop(unsafe { Box::from_raw(stream) });
    }));
}

/// The stream's status after the last step into `*out`; `FLEXBASE_STATUS_UNSUPPORTED`
/// when the handle is not streaming. Allocation-free.
///
/// # Safety
/// As `flexbase_controller_step`; `out` points to one `FlexbaseStreamStatus`.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_stream_status(
    controller: *mut FlexbaseController,
    out: *mut FlexbaseStreamStatus,
) -> FlexbaseStatus {
    if out.is_null() {
        return FlexbaseStatus::NullPointer;
    }
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match h.stream_status() {
            Some(s) => {
                *out = FlexbaseStreamStatus {
                    accepted: s.accepted,
                    rejected: s.rejected,
                    age: s.age,
                    stale: s.stale,
                    limited: s.limited,
                };
                FlexbaseStatus::Ok
            }
            None => h.fail_unsupported("the handle is not streaming targets"),
        })
    }
}
