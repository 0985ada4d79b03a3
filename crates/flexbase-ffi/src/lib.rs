//! The C ABI of the flexbase compliance controller: an opaque handle, created from a
//! scenario file's text or from URDF + overlay text plus the controller's settings, that a
//! 1 kHz C or C++ loop steps with the measured arm state and that writes the arm torques
//! into caller memory. The header is `include/flexbase.h` (generated from this file by
//! cbindgen; `tests/header.rs` fails when it is stale), the C++17 wrapper
//! `include/flexbase.hpp`.
//!
//! # Contract
//! - **Allocation** happens only in the `flexbase_controller_new_*` functions (and in
//!   [`flexbase_controller_target_at`], a set-up call). `step`, `step_without_sample`,
//!   the setters, `reset` and the accessors allocate nothing: the handle owns every
//!   buffer, and its last-error message is formatted into a fixed buffer.
//! - **Errors** are a [`FlexbaseStatus`]; no function panics across the boundary (each
//!   body runs under `catch_unwind`; a caught panic returns
//!   `FLEXBASE_STATUS_PANIC` and poisons the handle). Null pointers give
//!   `FLEXBASE_STATUS_NULL_POINTER`, wrong lengths `FLEXBASE_STATUS_WRONG_LENGTH`.
//! - **Threads:** one handle per thread. A handle is not synchronised: never call two
//!   functions on the same handle at once. Different handles share nothing and may be
//!   used from different threads concurrently; a handle may move between threads between
//!   calls. [`flexbase_last_error`] is per thread.
//!
//! Units are SI (m, rad, s, N, N·m); arrays are `double`, matrices column-major.

// The C boundary needs raw pointers: this crate overrides the workspace's
// `unsafe_code = "deny"`. Every `unsafe` block is a pointer-to-slice or pointer-to-reference
// conversion of caller memory, behind a null check, with a `// SAFETY:` note.
#![allow(unsafe_code)]

mod error_buffer;
mod handle;
mod stream;

use std::ffi::{c_char, CStr};
use std::panic::{catch_unwind, AssertUnwindSafe};

pub use handle::FlexbaseController;
pub use stream::*;

use error_buffer::{set_thread_error, thread_error_ptr};

/// For Rust callers (the reference runs of `examples/`): validates a parsed scenario
/// file, reading its model files relative to `dir` exactly as
/// [`flexbase_controller_new_from_scenario`] does.
///
/// # Errors
/// The message of an unreadable model file or an invalid scenario.
pub fn build_scenario(
    spec: &flexbase::scenario::ScenarioSpec,
    dir: Option<&str>,
) -> Result<flexbase::scenario::Scenario, String> {
    handle::build_scenario(spec, dir).map_err(|(_, message)| message)
}

/// For Rust callers (the benchmark's Rust side): the controller that
/// [`flexbase_controller_new_from_urdf`] wraps, from the same three texts.
///
/// # Errors
/// The message of invalid URDF, overlay or controller settings.
pub fn controller_from_urdf(
    urdf: &str,
    overlay: Option<&str>,
    controller_toml: &str,
) -> Result<flexbase::controller::Controller, String> {
    handle::controller_from_urdf(urdf, overlay, controller_toml).map_err(|(_, message)| message)
}

/// The result of every fallible call.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlexbaseStatus {
    /// Success.
    Ok = 0,
    /// A required pointer argument was null.
    NullPointer = 1,
    /// An array argument has the wrong length (the message names it and both lengths).
    WrongLength = 2,
    /// A text argument is not valid UTF-8, or a file it names cannot be read.
    InvalidText = 3,
    /// Scenario, model, overlay or controller-settings text is invalid (the message names
    /// the key and the value).
    InvalidConfig = 4,
    /// A sample contains NaN or ±∞: `tau_out` holds what was commanded, by what was still
    /// valid (`fault_action`): the law on the stored target (a bad target), the law with θ̇
    /// differenced from θ (a bad θ̇), or the fault policy (a bad θ).
    NonFiniteInput = 5,
    /// The ideal variant was stepped without the true base deflection.
    MissingBaseDeflection = 6,
    /// The control law produced a non-finite value: the fault policy ran.
    NonFiniteOutput = 7,
    /// A gain matrix is not symmetric positive definite, or a setter's value is out of
    /// range; nothing was changed.
    InvalidGain = 8,
    /// The call does not apply to this handle (e.g. scenario data of a handle made from
    /// URDF).
    Unsupported = 9,
    /// A panic was caught (a bug in flexbase): the handle is poisoned and every later
    /// call on it returns this; free it. `tau_out` holds the last torque written.
    Panic = 10,
    /// A step without a target before any was stored
    /// ([`flexbase_controller_set_target`]): the fault policy's torque is in `tau_out`.
    NoTarget = 11,
    /// Another fault of the sample (the message says which): the fault policy's torque is
    /// in `tau_out`.
    Fault = 12,
    /// A streamed target sample's timestamp is not later than the last one sent: the
    /// sample was dropped (and counted).
    OutOfOrder = 13,
    /// A target that cannot be used: a quaternion further than 1e-3 from unit norm (closer
    /// ones are normalised), or one a custom task refuses. From a step: the law ran on the
    /// stored target (`fault_action` `TARGET_REJECTED`); from a setter: nothing changed.
    InvalidTarget = 14,
    /// The period `dt` given to a step is not finite and positive: the step ran with the
    /// nominal control period (the torque is the law's) and reports it.
    InvalidPeriod = 15,
}

/// The library's major version (`FLEXBASE_VERSION_MAJOR`; the workspace version, a test
/// checks it).
pub const FLEXBASE_VERSION_MAJOR: u32 = 0;
/// The library's minor version.
pub const FLEXBASE_VERSION_MINOR: u32 = 1;
/// The library's patch version.
pub const FLEXBASE_VERSION_PATCH: u32 = 0;
/// The version of this header's ABI: the layout of its structs, the values of its
/// enumerators and the signatures of its functions. It is the number of the shared
/// library's SONAME (`libflexbase_ffi.so.1`), so a binary never loads a library of another
/// ABI; compare it with [`flexbase_abi_version`] to check a library loaded by hand (the C++
/// wrapper does, at construction).
pub const FLEXBASE_ABI_VERSION: u32 = 1;

// The constant (which the header needs as a literal) is the file's (the SONAME's).
const _: () = assert!(FLEXBASE_ABI_VERSION == parse_u32(env!("FLEXBASE_ABI_VERSION")));

/// A decimal integer at compile time.
const fn parse_u32(s: &str) -> u32 {
    let b = s.as_bytes();
    let mut i = 0;
    let mut v = 0u32;
    while i < b.len() {
        v = v * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    v
}

/// The ABI version of the library loaded ([`FLEXBASE_ABI_VERSION`] of the header it was
/// built with). A caller built against another header must not use it.
#[no_mangle]
pub extern "C" fn flexbase_abi_version() -> u32 {
    FLEXBASE_ABI_VERSION
}

/// The version of the library, `MAJOR.MINOR.PATCH` (a static NUL-terminated string; never
/// null, never freed).
#[no_mangle]
pub extern "C" fn flexbase_version() -> *const c_char {
    const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), "\0");
    VERSION.as_ptr().cast()
}

/// The message of the last failed `flexbase_controller_new_*` call on this thread (a
/// NUL-terminated string owned by the library, valid until the next such call on this
/// thread; empty when none failed). Errors of calls on a handle are read with
/// [`flexbase_controller_last_error`].
#[no_mangle]
pub extern "C" fn flexbase_last_error() -> *const c_char {
    thread_error_ptr()
}

/// Runs `f` with panics caught: a panic becomes `FLEXBASE_STATUS_PANIC` with the thread's
/// last error set.
fn guarded(f: impl FnOnce() -> FlexbaseStatus) -> FlexbaseStatus {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(status) => status,
        Err(_) => {
            set_thread_error("flexbase panicked (a bug): the call was abandoned");
            FlexbaseStatus::Panic
        }
    }
}

/// A `&str` from a C string argument, or the status to return (thread error set).
///
/// # Safety
/// `text` must be null or point to a NUL-terminated string that stays valid during the
/// call.
unsafe fn text_arg<'a>(text: *const c_char, name: &str) -> Result<&'a str, FlexbaseStatus> {
    if text.is_null() {
        set_thread_error(&format!("`{name}` is null"));
        return Err(FlexbaseStatus::NullPointer);
    }
    // SAFETY: non-null, NUL-terminated and live for the call (the caller's contract).
    let c = unsafe { CStr::from_ptr(text) };
    c.to_str().map_err(|e| {
        set_thread_error(&format!("`{name}` is not valid UTF-8: {e}"));
        FlexbaseStatus::InvalidText
    })
}

/// Stores a new handle in `*out`, or sets the thread error.
fn create(
    out: *mut *mut FlexbaseController,
    make: impl FnOnce() -> Result<FlexbaseController, (FlexbaseStatus, String)>,
) -> FlexbaseStatus {
    if out.is_null() {
        set_thread_error("`out` is null");
        return FlexbaseStatus::NullPointer;
    }
    guarded(|| match make() {
        Ok(handle) => {
            // SAFETY: `out` is non-null and points to writable storage for one pointer
            // (the caller's contract).
            unsafe { *out = Box::into_raw(Box::new(handle)) };
            set_thread_error("");
            FlexbaseStatus::Ok
        }
        Err((status, message)) => {
            // SAFETY: as above.
            unsafe { *out = std::ptr::null_mut() };
            set_thread_error(&message);
            status
        }
    })
}

/// Creates a controller from the text of a scenario file (the `flexbase simulate` format):
/// its `[model]`, `[controller]` (with `[controller.model]` overrides) and `[initial]`
/// sections make the controller; its `[initial]` state and `[target]` signal stay
/// readable ([`flexbase_controller_scenario_initial_state`],
/// [`flexbase_controller_scenario_target`]) for simulations, and the target at t = 0 is
/// the stored target. `[controller.realtime]` configures the fault policy and the torque
/// output. The simulation and plant sections are validated but unused.
///
/// `base_dir` is the directory the scenario's relative `model.file` and `model.overlay`
/// paths are resolved against (null: the current directory); those files are read here.
/// On success `*out` is a new handle (free it with [`flexbase_controller_free`]); on
/// failure `*out` is null and [`flexbase_last_error`] says why, naming the key and value.
///
/// # Safety
/// `scenario_toml` and `base_dir` (when not null) are NUL-terminated strings; `out` points
/// to storage for one pointer.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_new_from_scenario(
    scenario_toml: *const c_char,
    base_dir: *const c_char,
    out: *mut *mut FlexbaseController,
) -> FlexbaseStatus {
    create(out, || {
        // SAFETY: the caller's contract for both strings.
        let text = unsafe { text_arg(scenario_toml, "scenario_toml") }
            .map_err(|s| (s, thread_message()))?;
        let dir = if base_dir.is_null() {
            None
        } else {
            // SAFETY: as above.
            Some(unsafe { text_arg(base_dir, "base_dir") }.map_err(|s| (s, thread_message()))?)
        };
        FlexbaseController::from_scenario(text, dir)
    })
}

/// Creates a controller from the text of a URDF file, the text of its TOML overlay
/// (gravity, elastic base joints and K_b, D_b, tool frame) and the controller's settings
/// as the TOML text of a scenario's `[controller]` table without its header, e.g.
/// `task = "pose"`, `stiffness = [1500, 1500, 1500, 100, 100, 100]`,
/// `damping = [...]`, `iterations = 5`, optional `[nullspace]`, `[model]` overrides
/// (the payload the controller assumes) and `[realtime]` (fault policy, hold cycles, ramp
/// time, recovery time, overrun factor, fall-back blend and hysteresis, torque output,
/// e.g. `torque_output = "without_fixed_base_gravity"` for libfranka). No file is read.
/// The handle has no stored target: pass one to the first step or call
/// [`flexbase_controller_set_target`] first (else `FLEXBASE_STATUS_NO_TARGET`).
///
/// On success `*out` is a new handle; on failure `*out` is null and
/// [`flexbase_last_error`] says why.
///
/// # Safety
/// The three strings are NUL-terminated (`overlay_toml` may be null: no overlay); `out`
/// points to storage for one pointer.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_new_from_urdf(
    urdf: *const c_char,
    overlay_toml: *const c_char,
    controller_toml: *const c_char,
    out: *mut *mut FlexbaseController,
) -> FlexbaseStatus {
    create(out, || {
        let err = |s| (s, thread_message());
        // SAFETY: the caller's contract for the strings.
        let urdf = unsafe { text_arg(urdf, "urdf") }.map_err(err)?;
        let overlay = if overlay_toml.is_null() {
            None
        } else {
            // SAFETY: as above.
            Some(unsafe { text_arg(overlay_toml, "overlay_toml") }.map_err(err)?)
        };
        // SAFETY: as above.
        let settings = unsafe { text_arg(controller_toml, "controller_toml") }.map_err(err)?;
        FlexbaseController::from_urdf(urdf, overlay, settings)
    })
}

fn thread_message() -> String {
    // SAFETY: the thread error is always a valid NUL-terminated string.
    unsafe { CStr::from_ptr(thread_error_ptr()) }.to_string_lossy().into_owned()
}

/// Frees a handle (null is allowed and does nothing). The handle must not be used again.
///
/// # Safety
/// `controller` is null or a handle from `flexbase_controller_new_*` not yet freed.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_free(controller: *mut FlexbaseController) {
    if controller.is_null() {
        return;
    }
    // A panic in a destructor cannot happen here (plain buffers), but stay guarded.
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the pointer came from Box::into_raw in `create` and is freed once.
        drop(unsafe { Box::from_raw(controller) });
    }));
}

/// The handle's last error message (a NUL-terminated string owned by the handle, valid
/// until the next call on it; empty after a successful call). Null handle: a static
/// message saying so.
///
/// # Safety
/// `controller` is null or a live handle.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_last_error(
    controller: *const FlexbaseController,
) -> *const c_char {
    if controller.is_null() {
        return c"the controller handle is null".as_ptr();
    }
    // SAFETY: a live handle (the caller's contract); only read.
    let handle = unsafe { &*controller };
    catch_unwind(AssertUnwindSafe(|| handle.last_error_ptr()))
        .unwrap_or(c"flexbase panicked reading the error (a bug)".as_ptr())
}

/// Evaluates `f` on the handle behind `controller` with null check and panic guard.
///
/// # Safety
/// `controller` is null or a live handle not used concurrently.
unsafe fn with_handle(
    controller: *mut FlexbaseController,
    f: impl FnOnce(&mut FlexbaseController) -> FlexbaseStatus,
) -> FlexbaseStatus {
    if controller.is_null() {
        return FlexbaseStatus::NullPointer;
    }
    // SAFETY: a live handle with exclusive access for the call (the caller's contract).
    let handle = unsafe { &mut *controller };
    if handle.poisoned() {
        return FlexbaseStatus::Panic;
    }
    match catch_unwind(AssertUnwindSafe(|| f(&mut *handle))) {
        Ok(status) => status,
        Err(_) => {
            handle.poison();
            FlexbaseStatus::Panic
        }
    }
}

/// After a caught panic (or on a poisoned handle), writes the last torque the handle wrote
/// into `tau_out`, so the caller commands a hold rather than a half-written buffer.
///
/// # Safety
/// `controller` is null or a live handle; `tau_out` null or `tau_len` writable doubles.
unsafe fn hold_after_panic(
    status: FlexbaseStatus,
    controller: *mut FlexbaseController,
    tau_out: *mut f64,
    tau_len: usize,
) -> FlexbaseStatus {
    if status == FlexbaseStatus::Panic && !controller.is_null() {
        // SAFETY: the caller's contract for both pointers.
        if let Some(tau) = unsafe { slice_mut(tau_out, tau_len) } {
            // SAFETY: a live handle, exclusively ours for the call.
            let handle = unsafe { &*controller };
            let _ = catch_unwind(AssertUnwindSafe(|| handle.write_last_torque(tau)));
        }
    }
    status
}

/// A read-only slice from a pointer and a length (null with length 0 is the empty slice).
///
/// # Safety
/// When non-null, `ptr` points to `len` readable doubles valid during the call.
unsafe fn slice<'a>(ptr: *const f64, len: usize) -> Option<&'a [f64]> {
    if ptr.is_null() {
        return if len == 0 { Some(&[]) } else { None };
    }
    // SAFETY: `len` readable doubles at `ptr` (the caller's contract).
    Some(unsafe { std::slice::from_raw_parts(ptr, len) })
}

/// A writable slice from a pointer and a length.
///
/// # Safety
/// When non-null, `ptr` points to `len` writable doubles, not aliased during the call.
unsafe fn slice_mut<'a>(ptr: *mut f64, len: usize) -> Option<&'a mut [f64]> {
    if ptr.is_null() {
        return if len == 0 { Some(&mut []) } else { None };
    }
    // SAFETY: `len` writable, unaliased doubles at `ptr` (the caller's contract).
    Some(unsafe { std::slice::from_raw_parts_mut(ptr, len) })
}

/// What one step did, written by the step functions.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FlexbaseStepInfo {
    /// What the fault policy did this cycle ([`FlexbaseFaultAction`] as an integer).
    pub fault_action: u8,
    /// Consecutive faulty cycles up to and including this one (0 on a good cycle).
    pub fault_cycles: u32,
    /// The measured period `dt` exceeded the overrun threshold (see the settings).
    pub overrun: bool,
    /// The base estimate's status ([`FlexbaseEstimateStatus`] as an integer).
    pub estimate_status: u8,
    /// Estimate iterations run this cycle.
    pub iterations: u32,
    /// The estimate met its convergence tolerance.
    pub converged: bool,
    /// A torque magnitude or rate limit was active on some joint.
    pub saturated: bool,
    /// The continuous fall-back's progress: in fall-back the cross-fade towards x̄ = 0
    /// (1: the law at x̄ = 0); leaving it, what remains of the cross-fade back (0: the law
    /// at the estimate x̄_b, the paper's).
    pub fallback_weight: f64,
    /// In fall-back: the estimate did not contract, or its step ratio has not yet dropped
    /// below `divergence_ratio − fallback_hysteresis`.
    pub in_fallback: bool,
    /// A gain or target blend is in progress.
    pub blending: bool,
    /// The pose task's rotation error exceeds 170°: the restoring moment weakens towards
    /// 180°, where the direction to turn is undefined. Move the target in smaller steps or
    /// blend it.
    pub target_near_half_turn: bool,
    /// The pose target's quaternion was within 1e-3 of unit norm but not unit: it was
    /// normalised and used.
    pub target_normalised: bool,
}

/// The fault policy's action in `FlexbaseStepInfo.fault_action`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlexbaseFaultAction {
    /// A good cycle: the control law's torque.
    None = 0,
    /// Faulty: the last good torque is held.
    Hold = 1,
    /// Faulty: ramping from the held torque to gravity compensation at the last good state.
    RampToGravity = 2,
    /// Faulty: gravity compensation at the last good state.
    Gravity = 3,
    /// Faulty: zero torque (the `zero` policy, for robots with brakes).
    Zero = 4,
    /// A good cycle after faults: blending from the fault torque back to the law.
    Recovering = 5,
    /// The target given was unusable (a wrong length, a non-finite value, a quaternion
    /// further than 1e-3 from unit norm): the law ran on the stored target.
    TargetRejected = 6,
    /// θ̇ was unusable but θ was good: the law ran with θ̇ differenced from the angles of
    /// the last cycles (gravity, stiffness and damping go on at the current θ).
    RateFromPosition = 7,
}

/// The base estimate's status in `FlexbaseStepInfo.estimate_status`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlexbaseEstimateStatus {
    /// Converged within the tolerance.
    Converged = 0,
    /// Contracting, stopped by the iteration count (normal for a fixed N).
    IterationLimit = 1,
    /// The iteration does not contract (base too soft for the gains): fall-back to x̄ = 0.
    NotContracting = 2,
    /// A non-finite value appeared.
    NonFinite = 3,
    /// No estimate (reference or ideal variant, or no sample this cycle).
    NotEstimated = 4,
}

/// One control cycle with a fresh sample: writes the arm torques (N·m for revolute, N for
/// prismatic joints) into `tau_out` and, when `info` is not null, what the step did.
///
/// - `dt`: the measured time since the previous step (s); it drives the torque-rate limit
///   and the overrun check (the first step after creation or reset may pass the nominal
///   period).
/// - `theta`, `theta_dot`: measured arm angles (rad, m) and rates (rad/s, m/s), `n` =
///   [`flexbase_controller_arm_dof`] each.
/// - `target`: null to use the stored target (set by [`flexbase_controller_set_target`],
///   possibly blending), or [`flexbase_controller_target_len`] values in task coordinates
///   (planar: x, y, angle; pose: x, y, z, qw, qx, qy, qz; position: x, y, z), which are
///   used and stored. Positions (m) are in the model's root frame (the URDF root, in front
///   of the elastic joints); the planar angle (rad) is `atan2(wᵀr, uᵀr)`, the angle from the
///   plane's first in-plane axis u towards the second w of the tool's in-plane reference
///   axis r (the task's `plane` setting); a quaternion within 1e-3 of unit norm is
///   normalised. A target that cannot be used is refused and the stored one kept.
/// - `base_deflection`: null, or the true base deflection (m, rad;
///   [`flexbase_controller_base_dof`] values) for the ideal variant (comparison only).
/// - `tau_out`: `n` doubles, always written (never NaN) unless the status is
///   `NullPointer` or `WrongLength` for `tau_out` itself.
///
/// A NaN in a sample returns `FLEXBASE_STATUS_NON_FINITE_INPUT` with the fault policy's
/// torque in `tau_out`; keep commanding it. Allocation-free.
///
/// # Safety
/// `controller` is a live handle used by this thread only; every non-null pointer points
/// to the given number of doubles.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_step(
    controller: *mut FlexbaseController,
    dt: f64,
    theta: *const f64,
    theta_len: usize,
    theta_dot: *const f64,
    theta_dot_len: usize,
    target: *const f64,
    target_len: usize,
    base_deflection: *const f64,
    base_deflection_len: usize,
    tau_out: *mut f64,
    tau_len: usize,
    info: *mut FlexbaseStepInfo,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract for the handle.
    let status = unsafe {
        with_handle(controller, |h| {
            // SAFETY: the caller's contract for each pointer and length.
            let Some(tau) = slice_mut(tau_out, tau_len) else {
                return h.fail_null("tau_out is null with a non-zero length: no torque written");
            };
            // A null θ or θ̇ is a sample that cannot be used: graded as an empty one (a null
            // θ runs the fault policy, a null θ̇ the law on the rate differenced from θ), so
            // τ is always written; the status names the argument.
            let (theta_arg, theta_dot_arg) =
                (slice(theta, theta_len), slice(theta_dot, theta_dot_len));
            let null = match (theta_arg.is_none(), theta_dot_arg.is_none()) {
                (true, true) => Some("theta and theta_dot are null"),
                (true, false) => Some("theta is null"),
                (false, true) => Some("theta_dot is null"),
                (false, false) => None,
            };
            let target = if target.is_null() { None } else { slice(target, target_len) };
            let base = if base_deflection.is_null() {
                None
            } else {
                slice(base_deflection, base_deflection_len)
            };
            let (theta, theta_dot) = (theta_arg.unwrap_or(&[]), theta_dot_arg.unwrap_or(&[]));
            let (status, step_info) = h.step(dt, theta, theta_dot, target, base, tau, null);
            if !info.is_null() {
                // SAFETY: non-null, writable `FlexbaseStepInfo` (the caller's contract).
                *info = step_info;
            }
            status
        })
    };
    // SAFETY: as above.
    unsafe { hold_after_panic(status, controller, tau_out, tau_len) }
}

/// A cycle without a fresh sample (lost or stale): runs the fault policy (hold the last
/// good torque, then ramp to gravity compensation at the last good state, by default) and
/// writes its torque into `tau_out` (`n` doubles). Returns `Ok` when a torque was written.
/// Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_step_without_sample(
    controller: *mut FlexbaseController,
    dt: f64,
    tau_out: *mut f64,
    tau_len: usize,
    info: *mut FlexbaseStepInfo,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    let status = unsafe {
        with_handle(controller, |h| {
            // SAFETY: the caller's contract.
            let Some(tau) = slice_mut(tau_out, tau_len) else {
                return h.fail_null("tau_out is null with a non-zero length");
            };
            let (status, step_info) = h.step_without_sample(dt, tau);
            if !info.is_null() {
                // SAFETY: the caller's contract.
                *info = step_info;
            }
            status
        })
    };
    // SAFETY: as above.
    unsafe { hold_after_panic(status, controller, tau_out, tau_len) }
}

/// The stop path, for a handle that can no longer step (poisoned by a caught panic, status
/// `FLEXBASE_STATUS_PANIC`) or that the caller wants to stop: each call is one command
/// (one control period, whatever `dt`) of a linear ramp over 0.5 s from the last torque the
/// handle wrote to the gravity compensation of the last cycle the law ran (in the handle's
/// torque-output convention), within the rate limit, then that held, written into `tau_out`
/// (`arm_dof` values). It reads only the handle's own record and the settings, so it works
/// on a poisoned handle; the next step ends it and is rate-limited from the last stop
/// command. Command its torque until the robot's
/// own stop has taken over (libfranka: end the control loop), then free the handle.
/// Returns `FLEXBASE_STATUS_OK` (also on a poisoned handle), `NULL_POINTER` or
/// `WRONG_LENGTH`. Allocation-free; `dt` (s) not finite and positive counts as 1 ms.
///
/// # Safety
/// `controller` is null or a live handle not used concurrently; `tau_out` null or
/// `tau_len` writable doubles.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_stop_step(
    controller: *mut FlexbaseController,
    dt: f64,
    tau_out: *mut f64,
    tau_len: usize,
) -> FlexbaseStatus {
    if controller.is_null() {
        return FlexbaseStatus::NullPointer;
    }
    // SAFETY: a live handle with exclusive access for the call (the caller's contract).
    let handle = unsafe { &mut *controller };
    // SAFETY: the caller's contract.
    let Some(tau) = (unsafe { slice_mut(tau_out, tau_len) }) else {
        return FlexbaseStatus::NullPointer;
    };
    let written = catch_unwind(AssertUnwindSafe(|| handle.stop_step(dt, tau))).unwrap_or(false);
    if written {
        FlexbaseStatus::Ok
    } else {
        FlexbaseStatus::WrongLength
    }
}

/// Sets the stored task target (`target_len` values in task coordinates, see
/// [`flexbase_controller_step`]), reached by a smooth blend over `blend_time` s (0: at
/// once). Validated (finite, unit quaternion); on error nothing changes. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_target(
    controller: *mut FlexbaseController,
    target: *const f64,
    target_len: usize,
    blend_time: f64,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice(target, target_len) {
            Some(t) => h.set_target(t, blend_time),
            None => h.fail_null("target is null"),
        })
    }
}

/// Takes over the arm at angles `theta` (`arm_dof` values; rad, m): the call for
/// ros2_control's `on_activate` or the first cycle of a libfranka callback. It resets the
/// dynamic state, stores the target that holds the arm where it is at rest when none is
/// stored (see [`flexbase_controller_set_target_at_rest`]), and seeds the fault policy with
/// the law at `theta` at rest, so that a fault in the very next cycle holds the arm and then
/// ramps to its gravity compensation (without it, a fault before any good cycle commands
/// zero). `previous_command` (`arm_dof` values in the handle's torque-output convention, or
/// null for zeros: what libfranka's torque control starts from) is taken as the last
/// command sent, so the first command obeys the rate limit. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`]; `previous_command` may be null (then
/// `previous_len` is ignored).
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_activate(
    controller: *mut FlexbaseController,
    theta: *const f64,
    theta_len: usize,
    previous_command: *const f64,
    previous_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            let Some(theta) = slice(theta, theta_len) else {
                return h.fail_null("theta is null");
            };
            let previous = if previous_command.is_null() {
                None
            } else {
                slice(previous_command, previous_len)
            };
            h.activate(theta, previous)
        })
    }
}

/// Stores the target that holds the arm where it is at rest at angles `theta`
/// (`arm_dof` values): the tool pose at the estimated base deflection, iterated to its fixed
/// point (`flexbase_controller_target_at` is the pose at zero deflection, off by the sag).
/// Allocation-free, so it may run in the real-time thread (ros2_control activates there);
/// resets the dynamic state afterwards. On error the stored target is unchanged.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_target_at_rest(
    controller: *mut FlexbaseController,
    theta: *const f64,
    theta_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice(theta, theta_len) {
            Some(t) => h.set_target_at_rest(t),
            None => h.fail_null("theta is null"),
        })
    }
}

/// The firmware's own fixed-base gravity `g_fb(θ)` (`arm_dof` values; N·m, N) for the next
/// step only, in place of the controller's `g_m(0, θ)`: with
/// `torque_output = "without_fixed_base_gravity"` the step then writes `τ − g_fb`, and the
/// robot, adding `g_fb` itself, produces exactly `τ` (libfranka: `Model::gravity` of the
/// same `RobotState`). `FLEXBASE_STATUS_UNSUPPORTED` with the total output. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_fixed_base_gravity(
    controller: *mut FlexbaseController,
    gravity: *const f64,
    gravity_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice(gravity, gravity_len) {
            Some(g) => h.set_fixed_base_gravity(g),
            None => h.fail_null("fixed_base_gravity is null"),
        })
    }
}

/// Sets how the target moves, for a controller whose settings have a feed-forward
/// (scenario key `feedforward = "velocity"` or `"acceleration"`): `rate` and, optionally,
/// `acceleration` (null: zeros) are the first and second time derivatives of the target
/// coordinates (`target_len` values each: m/s and rad/s; for a pose, m/s then the
/// quaternion's derivative in 1/s), held for every step until set again. Without a
/// feed-forward they are stored and unused. On error nothing changes. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`]; `acceleration` may be null (then `acceleration_len` is
/// ignored).
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_target_rate(
    controller: *mut FlexbaseController,
    rate: *const f64,
    rate_len: usize,
    acceleration: *const f64,
    acceleration_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            let acceleration =
                if acceleration.is_null() { None } else { slice(acceleration, acceleration_len) };
            match slice(rate, rate_len) {
                Some(r) => h.set_target_rate(r, acceleration),
                None => h.fail_null("rate is null"),
            }
        })
    }
}

/// Sets the task stiffness K_d: an r×r column-major matrix, r = [`flexbase_controller_task_dim`]
/// (pose: 6×6 block-diagonal, N/m then N·m/rad; planar and position: 3×3), symmetric
/// positive definite, blended over `blend_time` s. On error nothing changes.
/// Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_task_stiffness(
    controller: *mut FlexbaseController,
    stiffness: *const f64,
    len: usize,
    blend_time: f64,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice(stiffness, len) {
            Some(k) => h.set_task_stiffness(k, blend_time),
            None => h.fail_null("stiffness is null"),
        })
    }
}

/// Sets the task damping D_d (r×r column-major, N·s/m and N·m·s/rad, SPD), blended over
/// `blend_time` s. On error nothing changes. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_task_damping(
    controller: *mut FlexbaseController,
    damping: *const f64,
    len: usize,
    blend_time: f64,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice(damping, len) {
            Some(d) => h.set_task_damping(d, blend_time),
            None => h.fail_null("damping is null"),
        })
    }
}

/// Sets the null-space potential ½(θ − θ_n)ᵀK_n(θ − θ_n) with joint damping D_n: K_n and
/// D_n n×n column-major (N·m/rad, N·m·s/rad; K_n SPD, D_n symmetric positive
/// semidefinite), posture θ_n (n values, rad), blended over `blend_time` s. On error
/// nothing changes. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_nullspace(
    controller: *mut FlexbaseController,
    stiffness: *const f64,
    stiffness_len: usize,
    damping: *const f64,
    damping_len: usize,
    posture: *const f64,
    posture_len: usize,
    blend_time: f64,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            match (
                slice(stiffness, stiffness_len),
                slice(damping, damping_len),
                slice(posture, posture_len),
            ) {
                (Some(k), Some(d), Some(p)) => h.set_nullspace(k, d, p, blend_time),
                _ => h.fail_null("stiffness, damping or posture is null"),
            }
        })
    }
}

/// How the null-space term reaches the joints, for
/// [`flexbase_controller_set_nullspace_projection`] (the Rust `NullSpaceProjection`; the
/// scenario key `nullspace.projection`).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlexbaseNullSpaceProjection {
    /// τ_n = −K_n(θ − θ_n) − D_n θ̇, added as a potential: it fights the task away from θ_n.
    Unprojected = 0,
    /// Nᵀ = I − J_mᵀ(J_m J_mᵀ)⁺J_m applied to the stiffness and, as Nᵀ D_n N, the damping: the
    /// task's static equilibrium is kept.
    Static = 1,
    /// Nᵀ = I − J_mᵀ(J_m W J_mᵀ)⁺J_m W with W the arm block of M⁻¹ at (x̄, θ): also no task
    /// acceleration at the instant (one inertia evaluation per step).
    DynamicallyConsistent = 2,
}

/// Sets how the null-space term reaches the joints and the projector's regularisation
/// threshold (a singular-value ratio in (0, 1); 0.01 is the default), from the next step
/// on; without a null-space term it is kept for the next
/// [`flexbase_controller_set_nullspace`]. Not blended: switch at rest near the posture.
/// A `projection` that is not one of the enumerators gives
/// `FLEXBASE_STATUS_INVALID_GAIN`, as does a threshold out of range; nothing changes.
/// Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_set_nullspace_projection(
    controller: *mut FlexbaseController,
    projection: u32,
    singular_value_threshold: f64,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            h.set_nullspace_projection(projection, singular_value_threshold)
        })
    }
}

/// Forgets the dynamic state: warm start, the rate limit's previous torque, the fault
/// history and any blend in progress (the stored target stays). Call before the first
/// step of a new activation. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_reset(
    controller: *mut FlexbaseController,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            h.reset();
            FlexbaseStatus::Ok
        })
    }
}

/// Writes the target with zero task error at arm angles `theta` with zero base deflection
/// (`target_len` values): the seed for [`flexbase_controller_set_target`] at activation.
/// Not real-time (it allocates once); does not change the stored target.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_target_at(
    controller: *mut FlexbaseController,
    theta: *const f64,
    theta_len: usize,
    target_out: *mut f64,
    target_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            match (slice(theta, theta_len), slice_mut(target_out, target_len)) {
                (Some(theta), Some(out)) => h.target_at(theta, out),
                _ => h.fail_null("theta or target_out is null"),
            }
        })
    }
}

/// Writes the target that holds the arm where it is, at rest, at arm angles `theta`
/// (`target_len` values): the tool pose at the estimated base deflection, `f(x̄_b, θ)`,
/// iterated to its fixed point (with zero task error the estimate is the base's sag under
/// gravity). The seed for [`flexbase_controller_set_target`] at activation: with the
/// proposed controller the zero-deflection pose of [`flexbase_controller_target_at`] would
/// make the tool move by the sag (about 1 cm on the Panda's platform). Not real-time (it
/// allocates a copy of the stored target; [`flexbase_controller_set_target_at_rest`] is the
/// allocation-free call that stores the result); forgets the warm start and the
/// fall-back, keeps the stored target, or stores the result when there was none.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_target_at_rest(
    controller: *mut FlexbaseController,
    theta: *const f64,
    theta_len: usize,
    target_out: *mut f64,
    target_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| {
            match (slice(theta, theta_len), slice_mut(target_out, target_len)) {
                (Some(theta), Some(out)) => h.target_at_rest(theta, out),
                _ => h.fail_null("theta or target_out is null"),
            }
        })
    }
}

/// Writes the base deflection the last step's law was evaluated at (m, rad;
/// [`flexbase_controller_base_dof`] values). Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_base_estimate(
    controller: *mut FlexbaseController,
    out: *mut f64,
    len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice_mut(out, len) {
            Some(out) => h.base_estimate(out),
            None => h.fail_null("out is null"),
        })
    }
}

/// Which vector of the last step's output [`flexbase_controller_output`] writes.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlexbaseOutputVector {
    /// The motor torque τ after the limits (arm_dof; N·m, N): the total, whatever the
    /// torque-output convention (what was sent is `TAU - TAU_FIXED_BASE_GRAVITY`).
    Tau = 0,
    /// Gravity compensation g_m(x̄, θ) (arm_dof).
    TauGravity = 1,
    /// The stiffness term (arm_dof), null-space stiffness included.
    TauStiffness = 2,
    /// The damping term (arm_dof), null-space damping included.
    TauDamping = 3,
    /// The null-space term's share of stiffness and damping (arm_dof).
    TauNullspace = 4,
    /// The moving target's feed-forward (arm_dof).
    TauFeedforward = 5,
    /// The fixed-base gravity subtracted by the firmware convention (arm_dof; zeros for the
    /// total output).
    TauFixedBaseGravity = 6,
    /// The base deflection the law was evaluated at, x̄_b (base_dof; m, rad).
    BaseEstimate = 7,
    /// The task error e(x̄, θ) (task_dim; m, rad; world axes, rotation as the task defines).
    TaskError = 8,
    /// The tool pose at the estimate, f(x̄, θ), in task coordinates (target_len: planar
    /// x, y, angle; pose x, y, z, qw, qx, qy, qz; position x, y, z), in the model's root
    /// frame (the world, in front of the elastic joints).
    ToolPose = 9,
}

/// Writes one vector of the last step's output (`which`, [`FlexbaseOutputVector`] as an
/// integer) into `out`, whose length must be that vector's (see each enumerator). After a
/// faulty cycle the law's parts are zeros. Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_output(
    controller: *mut FlexbaseController,
    which: u32,
    out: *mut f64,
    len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice_mut(out, len) {
            Some(out) => h.output_vector(which, out),
            None => h.fail_null("out is null"),
        })
    }
}

/// The name of arm joint `index` (0-based, in the order of θ, θ̇ and τ: the model's DoF
/// order after the base), a NUL-terminated string owned by the handle (valid until it is
/// freed), or null for an index out of range or a null handle. Map a driver's joint names
/// onto this order once, at configuration.
///
/// # Safety
/// `controller` is null or a live handle.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_joint_name(
    controller: *const FlexbaseController,
    index: usize,
) -> *const c_char {
    if controller.is_null() {
        return std::ptr::null();
    }
    // SAFETY: a live handle (the caller's contract); only read.
    let handle = unsafe { &*controller };
    catch_unwind(AssertUnwindSafe(|| handle.joint_name(index))).unwrap_or(std::ptr::null())
}

/// For a handle made from a scenario: writes the scenario's initial configuration `q0`
/// and velocity `q̇0` (all DoF, base first: [`flexbase_controller_base_dof`] +
/// [`flexbase_controller_arm_dof`] values each). `FLEXBASE_STATUS_UNSUPPORTED` for a
/// handle made from URDF, or when the scenario starts `from_scenario`.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_scenario_initial_state(
    controller: *mut FlexbaseController,
    q: *mut f64,
    q_len: usize,
    q_dot: *mut f64,
    q_dot_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match (slice_mut(q, q_len), slice_mut(q_dot, q_dot_len)) {
            (Some(q), Some(q_dot)) => h.scenario_initial_state(q, q_dot),
            _ => h.fail_null("q or q_dot is null"),
        })
    }
}

/// For a handle made from a scenario: writes the scenario's target signal at time `t` (s)
/// into `target_out` (`target_len` values, task coordinates), as flexbase's simulator
/// samples it. `FLEXBASE_STATUS_UNSUPPORTED` for a handle made from URDF.
/// Allocation-free.
///
/// # Safety
/// As [`flexbase_controller_step`].
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_scenario_target(
    controller: *mut FlexbaseController,
    t: f64,
    target_out: *mut f64,
    target_len: usize,
) -> FlexbaseStatus {
    // SAFETY: the caller's contract.
    unsafe {
        with_handle(controller, |h| match slice_mut(target_out, target_len) {
            Some(out) => h.scenario_target(t, out),
            None => h.fail_null("target_out is null"),
        })
    }
}

/// A dimension of the handle's controller (`pick` from its [`handle::Dims`]); 0 for a null
/// handle.
///
/// # Safety
/// `controller` is null or a live handle.
unsafe fn dimension(
    controller: *const FlexbaseController,
    pick: fn(&handle::Dims) -> usize,
) -> usize {
    if controller.is_null() {
        return 0;
    }
    // SAFETY: a live handle (the caller's contract); only read.
    let handle = unsafe { &*controller };
    catch_unwind(AssertUnwindSafe(|| pick(&handle.dims()))).unwrap_or(0)
}

/// The number of arm joints n (the length of θ, θ̇ and τ); 0 for a null handle.
///
/// # Safety
/// `controller` is null (gives 0) or a live handle.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_arm_dof(
    controller: *const FlexbaseController,
) -> usize {
    // SAFETY: null or a live handle (the caller's contract).
    unsafe { dimension(controller, |d| d.arm_dof) }
}

/// The number of base DoF m (the length of a base deflection); 0 for a null handle.
///
/// # Safety
/// `controller` is null (gives 0) or a live handle.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_base_dof(
    controller: *const FlexbaseController,
) -> usize {
    // SAFETY: null or a live handle (the caller's contract).
    unsafe { dimension(controller, |d| d.base_dof) }
}

/// The task dimension r (K_d and D_d are r×r): 3 planar or position, 6 pose; 0 for a null
/// handle.
///
/// # Safety
/// `controller` is null (gives 0) or a live handle.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_task_dim(
    controller: *const FlexbaseController,
) -> usize {
    // SAFETY: null or a live handle (the caller's contract).
    unsafe { dimension(controller, |d| d.task_dim) }
}

/// The length of a target: 3 planar (x, y, angle) or position (x, y, z), 7 pose
/// (x, y, z, qw, qx, qy, qz); 0 for a null handle.
///
/// # Safety
/// `controller` is null (gives 0) or a live handle.
#[no_mangle]
pub unsafe extern "C" fn flexbase_controller_target_len(
    controller: *const FlexbaseController,
) -> usize {
    // SAFETY: null or a live handle (the caller's contract).
    unsafe { dimension(controller, |d| d.target_len) }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A panic inside a guarded call becomes `Panic` and poisons the handle: every later
    /// call on it returns `Panic` without running.
    #[test]
    fn a_caught_panic_poisons_the_handle() {
        assert_eq!(guarded(|| panic!("test panic")), FlexbaseStatus::Panic);
        let spec = flexbase::scenario::PAPER_SIM1;
        let handle = FlexbaseController::from_scenario(spec, None).unwrap();
        let raw = Box::into_raw(Box::new(handle));
        // SAFETY: a live handle from Box::into_raw, freed below.
        unsafe {
            let s = with_handle(raw, |_| panic!("test panic"));
            assert_eq!(s, FlexbaseStatus::Panic);
            let mut ran = false;
            let s = with_handle(raw, |_| {
                ran = true;
                FlexbaseStatus::Ok
            });
            assert_eq!(s, FlexbaseStatus::Panic);
            assert!(!ran);
            assert!(CStr::from_ptr(flexbase_controller_last_error(raw))
                .to_str()
                .unwrap()
                .contains("poisoned"));
            flexbase_controller_free(raw);
        }
    }

    /// On a poisoned handle a step writes the last torque it wrote (a hold), not nothing.
    #[test]
    fn a_poisoned_step_holds_the_last_torque() {
        let spec = flexbase::scenario::PAPER_SIM1;
        let raw = Box::into_raw(Box::new(FlexbaseController::from_scenario(spec, None).unwrap()));
        let theta = [-0.493617, 1.739343, 1.895866];
        let (mut tau, mut held) = ([0.0; 3], [f64::NAN; 3]);
        let step = |tau: &mut [f64; 3]| {
            // SAFETY: a live handle and slices with their lengths.
            unsafe {
                flexbase_controller_step(
                    raw,
                    1e-3,
                    theta.as_ptr(),
                    3,
                    [0.0; 3].as_ptr(),
                    3,
                    std::ptr::null(),
                    0,
                    std::ptr::null(),
                    0,
                    tau.as_mut_ptr(),
                    3,
                    std::ptr::null_mut(),
                )
            }
        };
        assert_eq!(step(&mut tau), FlexbaseStatus::Ok);
        // SAFETY: a live handle; freed below.
        unsafe {
            assert_eq!(with_handle(raw, |_| panic!("test panic")), FlexbaseStatus::Panic);
            assert_eq!(step(&mut held), FlexbaseStatus::Panic);
            assert_eq!(held, tau);
            flexbase_controller_free(raw);
        }
    }
}
