//! The `extern "C"` functions, called as C calls them.

use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};

use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
use flexbase_ffi::*;

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");

fn text(s: &str) -> CString {
    CString::new(s).unwrap()
}

fn message(p: *const c_char) -> String {
    // SAFETY: the library returns NUL-terminated strings.
    unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
}

/// A handle from scenario text, or the failure's status and thread message.
fn from_scenario(
    toml: &str,
    dir: Option<&str>,
) -> Result<*mut FlexbaseController, (FlexbaseStatus, String)> {
    let (t, d) = (text(toml), dir.map(text));
    let mut out = null_mut();
    // SAFETY: valid strings and out pointer.
    let s = unsafe {
        flexbase_controller_new_from_scenario(
            t.as_ptr(),
            d.as_ref().map_or(null(), |d| d.as_ptr()),
            &mut out,
        )
    };
    if s == FlexbaseStatus::Ok {
        assert!(!out.is_null());
        Ok(out)
    } else {
        assert!(out.is_null());
        Err((s, message(flexbase_last_error())))
    }
}

fn step(
    h: *mut FlexbaseController,
    theta: &[f64],
    theta_dot: &[f64],
    target: Option<&[f64]>,
    tau: &mut [f64],
) -> (FlexbaseStatus, FlexbaseStepInfo) {
    let mut info = FlexbaseStepInfo::default();
    let (tp, tl) = target.map_or((null(), 0), |t| (t.as_ptr(), t.len()));
    // SAFETY: live handle, slices with their lengths.
    let s = unsafe {
        flexbase_controller_step(
            h,
            1e-3,
            theta.as_ptr(),
            theta.len(),
            theta_dot.as_ptr(),
            theta_dot.len(),
            tp,
            tl,
            null(),
            0,
            tau.as_mut_ptr(),
            tau.len(),
            &mut info,
        )
    };
    (s, info)
}

fn last_error(h: *mut FlexbaseController) -> String {
    // SAFETY: live handle.
    message(unsafe { flexbase_controller_last_error(h) })
}

const THETA0: [f64; 3] = [-0.493617, 1.739343, 1.895866];

/// `flexbase_version` is the crate's version, and the CMake package's version file says
/// the same.
#[test]
fn version_matches_cargo_and_cmake() {
    assert_eq!(message(flexbase_version()), env!("CARGO_PKG_VERSION"));
    let cmake = std::fs::read_to_string(format!("{REPO}/cmake/flexbaseConfigVersion.cmake"))
        .expect("cmake/flexbaseConfigVersion.cmake");
    let wanted = format!("set(PACKAGE_VERSION \"{}\")", env!("CARGO_PKG_VERSION"));
    assert!(cmake.contains(&wanted), "cmake/flexbaseConfigVersion.cmake must contain {wanted}");
    // The header's version macros, and the ABI version the library reports.
    let parts: Vec<u32> =
        env!("CARGO_PKG_VERSION").split('.').map(|p| p.parse().unwrap()).collect();
    assert_eq!([FLEXBASE_VERSION_MAJOR, FLEXBASE_VERSION_MINOR, FLEXBASE_VERSION_PATCH], parts[..]);
    assert_eq!(flexbase_abi_version(), FLEXBASE_ABI_VERSION);
    let header = std::fs::read_to_string(format!("{REPO}/include/flexbase.h")).unwrap();
    assert!(header.contains(&format!("#define FLEXBASE_ABI_VERSION {FLEXBASE_ABI_VERSION}")));
}

/// On Linux the shared library's SONAME carries the ABI version (`readelf -d`, when the
/// release library has been built and readelf is there).
#[test]
fn the_shared_library_names_its_abi_in_its_soname() {
    let lib = format!("{REPO}/target/release/libflexbase_ffi.so");
    let Ok(out) = std::process::Command::new("readelf").args(["-d", &lib]).output() else {
        eprintln!("readelf not found: skipped");
        return;
    };
    if !out.status.success() {
        eprintln!("{lib} not built: skipped");
        return;
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let wanted = format!("[libflexbase_ffi.so.{FLEXBASE_ABI_VERSION}]");
    assert!(text.contains("SONAME") && text.contains(&wanted), "{text}");
}

/// Through the C ABI a step writes exactly the torque of `Controller::step_into` on the
/// same controller (bit-identical), over a sequence of states and a target change.
#[test]
fn c_step_equals_the_rust_step() {
    let h = from_scenario(PAPER_SIM1, None).unwrap();
    let spec = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
    let scenario = build_scenario(&spec, None).unwrap();
    let mut rust = scenario.controller;
    let mut target = [0.0; 3];
    // SAFETY: live handle, 3 doubles.
    assert_eq!(
        unsafe { flexbase_controller_scenario_target(h, 0.0, target.as_mut_ptr(), 3) },
        FlexbaseStatus::Ok
    );
    rust.set_target(&target, 0.0).unwrap();
    let (mut tau_c, mut tau_rust) = ([0.0; 3], [0.0; 3]);
    for k in 0..50 {
        let s = k as f64 * 0.01;
        let theta = [THETA0[0] + 0.1 * s, THETA0[1] - 0.05 * s.sin(), THETA0[2] + 0.02 * s];
        let theta_dot = [0.3 * s.cos(), -0.2, 0.1 * s];
        // From cycle 20 on, a target passed with the step (stored on both sides).
        let given = (k >= 20).then_some([target[0] + 0.1, target[1], target[2]]);
        let (status, info) =
            step(h, &theta, &theta_dot, given.as_ref().map(|t| &t[..]), &mut tau_c);
        let rust_info = rust
            .step_into(
                1e-3,
                &theta,
                &theta_dot,
                given.as_ref().map(|t| &t[..]),
                None,
                &mut tau_rust,
            )
            .unwrap();
        assert_eq!(status, FlexbaseStatus::Ok, "{}", last_error(h));
        assert_eq!(tau_c, tau_rust, "cycle {k}");
        assert_eq!(info.iterations as usize, rust_info.iterations);
        assert_eq!(info.converged, rust_info.converged);
        assert_eq!(info.fault_action, FlexbaseFaultAction::None as u8);
    }
    let mut estimate = [f64::NAN];
    // SAFETY: live handle, 1 double.
    assert_eq!(
        unsafe { flexbase_controller_base_estimate(h, estimate.as_mut_ptr(), 1) },
        FlexbaseStatus::Ok
    );
    assert_eq!(estimate[0], rust.output().base_estimate[0]);
    // SAFETY: a handle from `new`, freed once.
    unsafe { flexbase_controller_free(h) };
}

/// Creation failures: a status, no handle, and a thread message naming the culprit.
#[test]
fn creation_failures_are_statuses_with_messages() {
    let bad = PAPER_SIM1.replace("stiffness = [100.0, 100.0, 50.0]", "stiffness = [100.0, 100.0]");
    let (s, m) = from_scenario(&bad, None).unwrap_err();
    assert_eq!(s, FlexbaseStatus::InvalidConfig);
    assert!(m.contains("controller.stiffness") && m.contains("got 2"), "{m}");
    let (s, m) = from_scenario("name = ", None).unwrap_err();
    assert_eq!(s, FlexbaseStatus::InvalidConfig, "{m}");
    // A scenario with a model file: found relative to base_dir, not without it.
    let panda =
        std::fs::read_to_string(format!("{REPO}/scenarios/panda6_reach_proposed.toml")).unwrap();
    let (s, m) = from_scenario(&panda, Some("/nonexistent")).unwrap_err();
    assert_eq!(s, FlexbaseStatus::InvalidText);
    assert!(m.contains("cannot read model file") && m.contains("panda_mobile_6dof.urdf"), "{m}");
    let h = from_scenario(&panda, Some(&format!("{REPO}/scenarios"))).unwrap();
    // SAFETY: live handle.
    unsafe {
        assert_eq!(flexbase_controller_arm_dof(h), 7);
        assert_eq!(flexbase_controller_base_dof(h), 6);
        assert_eq!(flexbase_controller_task_dim(h), 6);
        assert_eq!(flexbase_controller_target_len(h), 7);
        flexbase_controller_free(h);
    }
    // Null pointers and invalid UTF-8.
    let mut out = null_mut();
    // SAFETY: null is what is being tested; out is valid.
    let s = unsafe { flexbase_controller_new_from_scenario(null(), null(), &mut out) };
    assert_eq!(s, FlexbaseStatus::NullPointer);
    assert!(message(flexbase_last_error()).contains("scenario_toml"));
    let t = text(PAPER_SIM1);
    // SAFETY: a null out pointer is refused before any write.
    let s = unsafe { flexbase_controller_new_from_scenario(t.as_ptr(), null(), null_mut()) };
    assert_eq!(s, FlexbaseStatus::NullPointer);
    let invalid = [b'n', 0xff, 0xfe, 0];
    // SAFETY: a NUL-terminated byte string.
    let s =
        unsafe { flexbase_controller_new_from_scenario(invalid.as_ptr().cast(), null(), &mut out) };
    assert_eq!(s, FlexbaseStatus::InvalidText);
    assert!(message(flexbase_last_error()).contains("UTF-8"));
}

/// A handle from URDF text: the controller settings are checked, a step before any target
/// is `NoTarget` with a finite (zero, no good cycle yet) torque, and `target_at` seeds it.
#[test]
fn urdf_handle_needs_a_target() {
    let read = |p: &str| std::fs::read_to_string(format!("{REPO}/{p}")).unwrap();
    let (urdf, overlay) =
        (text(&read("models/bench_6p7.urdf")), text(&read("models/bench_6p7.overlay.toml")));
    let mut h = null_mut();
    let bad = text("task = \"pose\"\nstiffness = [1.0]\ndamping = [1.0, 1, 1, 1, 1, 1]\n");
    // SAFETY: valid strings and out pointer.
    let s = unsafe {
        flexbase_controller_new_from_urdf(urdf.as_ptr(), overlay.as_ptr(), bad.as_ptr(), &mut h)
    };
    assert_eq!(s, FlexbaseStatus::InvalidConfig);
    assert!(message(flexbase_last_error()).contains("controller.stiffness"));
    let good = text(
        "task = \"pose\"\nstiffness = [1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0]\n\
         damping = [60.0, 60.0, 60.0, 6.0, 6.0, 6.0]\niterations = 5\n\
         [realtime]\ntorque_output = \"without_fixed_base_gravity\"\n",
    );
    // SAFETY: as above.
    let s = unsafe {
        flexbase_controller_new_from_urdf(urdf.as_ptr(), overlay.as_ptr(), good.as_ptr(), &mut h)
    };
    assert_eq!(s, FlexbaseStatus::Ok, "{}", message(flexbase_last_error()));
    let theta = [0.3, 0.7, 0.1, -1.1, -0.2, 0.8, 0.4];
    let mut tau = [f64::NAN; 7];
    let (s, info) = step(h, &theta, &[0.0; 7], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::NoTarget);
    assert_eq!(info.fault_action, FlexbaseFaultAction::Zero as u8);
    assert!(tau.iter().all(|t| t.is_finite()));
    assert!(last_error(h).contains("no target"), "{}", last_error(h));
    let mut target = [0.0; 7];
    // SAFETY: live handle, slices with their lengths.
    unsafe {
        assert_eq!(
            flexbase_controller_target_at(h, theta.as_ptr(), 7, target.as_mut_ptr(), 7),
            FlexbaseStatus::Ok
        );
        assert_eq!(flexbase_controller_set_target(h, target.as_ptr(), 7, 0.0), FlexbaseStatus::Ok);
    }
    let (s, _) = step(h, &theta, &[0.0; 7], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok, "{}", last_error(h));
    assert!(last_error(h).is_empty());
    // SAFETY: a handle made from URDF has no scenario data.
    let s = unsafe { flexbase_controller_scenario_target(h, 0.0, target.as_mut_ptr(), 7) };
    assert_eq!(s, FlexbaseStatus::Unsupported);
    // SAFETY: freed once.
    unsafe { flexbase_controller_free(h) };
}

/// Bad samples and bad setter values: statuses with messages naming the input, the fault
/// policy's finite torque in `tau_out`, and a rejected gain changes nothing.
#[test]
fn bad_inputs_are_statuses_and_never_nan() {
    let h = from_scenario(PAPER_SIM1, None).unwrap();
    let mut tau = [0.0; 3];
    let (s, _) = step(h, &THETA0, &[0.0; 3], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok);
    let good = tau;
    // A NaN sample: the last good torque is held.
    let (s, info) = step(h, &[THETA0[0], f64::NAN, THETA0[2]], &[0.0; 3], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::NonFiniteInput);
    assert_eq!(info.fault_action, FlexbaseFaultAction::Hold as u8);
    assert_eq!(info.fault_cycles, 1);
    assert_eq!(tau, good);
    assert!(last_error(h).contains("theta"), "{}", last_error(h));
    // No sample: Ok, still holding.
    let mut info = FlexbaseStepInfo::default();
    // SAFETY: live handle, 3 doubles.
    let s =
        unsafe { flexbase_controller_step_without_sample(h, 1e-3, tau.as_mut_ptr(), 3, &mut info) };
    assert_eq!(s, FlexbaseStatus::Ok);
    assert_eq!((info.fault_action, info.fault_cycles), (FlexbaseFaultAction::Hold as u8, 2));
    assert_eq!(tau, good);
    // Wrong lengths name the input; a wrong tau_out length leaves it unwritten.
    let (s, _) = step(h, &THETA0[..2], &[0.0; 3], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::WrongLength);
    assert!(last_error(h).contains("theta has 2 entries, expected 3"), "{}", last_error(h));
    let mut short = [7.0; 2];
    let (s, _) = step(h, &THETA0, &[0.0; 3], None, &mut short);
    assert_eq!(s, FlexbaseStatus::WrongLength);
    assert_eq!(short, [7.0; 2]);
    // Null pointers.
    let mut info = FlexbaseStepInfo::default();
    // SAFETY: nulls are what is tested; the lengths say they should not be.
    let s = unsafe {
        flexbase_controller_step(
            h,
            1e-3,
            null(),
            3,
            THETA0.as_ptr(),
            3,
            null(),
            0,
            null(),
            0,
            tau.as_mut_ptr(),
            3,
            &mut info,
        )
    };
    assert_eq!(s, FlexbaseStatus::NullPointer);
    // SAFETY: a null handle is refused.
    unsafe {
        assert_eq!(flexbase_controller_reset(null_mut()), FlexbaseStatus::NullPointer);
        assert_eq!(flexbase_controller_arm_dof(null()), 0);
        assert!(message(flexbase_controller_last_error(null())).contains("null"));
        flexbase_controller_free(null_mut());
    }
    // A stiffness that is not SPD is refused and changes nothing.
    let not_spd = [100.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 50.0];
    let wrong_size = [100.0; 4];
    // SAFETY: live handle, slices with their lengths.
    unsafe {
        assert_eq!(
            flexbase_controller_set_task_stiffness(h, not_spd.as_ptr(), 9, 0.0),
            FlexbaseStatus::InvalidGain
        );
        assert!(last_error(h).contains("positive definite"), "{}", last_error(h));
        assert_eq!(
            flexbase_controller_set_task_damping(h, wrong_size.as_ptr(), 4, 0.0),
            FlexbaseStatus::WrongLength
        );
        let bad_target = [f64::NAN, 0.0, 0.0];
        assert_eq!(
            flexbase_controller_set_target(h, bad_target.as_ptr(), 3, 0.0),
            FlexbaseStatus::NonFiniteInput
        );
        assert_eq!(flexbase_controller_reset(h), FlexbaseStatus::Ok);
    }
    let (s, _) = step(h, &THETA0, &[0.0; 3], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok);
    assert_eq!(tau, good, "rejected setter values changed the controller");
    // A valid stiffness, blended: the next step reports the blend.
    let stiffer = [200.0, 0.0, 0.0, 0.0, 200.0, 0.0, 0.0, 0.0, 80.0];
    // SAFETY: live handle, 9 doubles.
    let s = unsafe { flexbase_controller_set_task_stiffness(h, stiffer.as_ptr(), 9, 0.5) };
    assert_eq!(s, FlexbaseStatus::Ok);
    let (s, info) = step(h, &THETA0, &[0.0; 3], None, &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok);
    assert!(info.blending);
    // SAFETY: freed once.
    unsafe { flexbase_controller_free(h) };
}

/// `target_at_rest` is the fixed point `t = f(x̄_b(θ, t), θ)`: a step at that target and θ
/// estimates a deflection at which the tool pose is the target again (1e-12), and it differs
/// from the zero-deflection `target_at` by the platform's sag (more than a millimetre).
#[test]
fn target_at_rest_is_the_pose_at_the_estimate() {
    use flexbase::controller::TaskPotential;
    let path = format!("{REPO}/scenarios/panda6_reach_proposed.toml");
    let toml = std::fs::read_to_string(&path).unwrap();
    let dir = format!("{REPO}/scenarios");
    let h = from_scenario(&toml, Some(&dir)).unwrap();
    let pi = std::f64::consts::PI;
    let theta = [0.1, -pi / 4.0, 0.05, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0];
    let (mut at_rest, mut at_zero) = ([0.0; 7], [0.0; 7]);
    // SAFETY: live handle, slices with their lengths.
    unsafe {
        assert_eq!(
            flexbase_controller_target_at_rest(h, theta.as_ptr(), 7, at_rest.as_mut_ptr(), 7),
            FlexbaseStatus::Ok,
            "{}",
            last_error(h)
        );
        assert_eq!(
            flexbase_controller_target_at(h, theta.as_ptr(), 7, at_zero.as_mut_ptr(), 7),
            FlexbaseStatus::Ok
        );
    }
    let sag = ((0..3).map(|i| (at_rest[i] - at_zero[i]).powi(2)).sum::<f64>()).sqrt();
    assert!(sag > 1e-3, "the sag moved the tool only {sag} m");
    let mut tau = [0.0; 7];
    let (s, _) = step(h, &theta, &[0.0; 7], Some(&at_rest), &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok);
    let mut x = [0.0; 6];
    // SAFETY: live handle, 6 doubles.
    unsafe { flexbase_controller_base_estimate(h, x.as_mut_ptr(), 6) };
    let spec = ScenarioSpec::from_toml_str(&toml).unwrap();
    let scenario = build_scenario(&spec, Some(&dir)).unwrap();
    let model = scenario.controller.model().clone();
    let mut data = flexbase::Data::new(&model);
    let q: Vec<f64> = x.iter().chain(theta.iter()).copied().collect();
    flexbase::forward_kinematics(&model, &mut data, &nalgebra::DVector::from_vec(q));
    let mut pose = [0.0; 7];
    scenario.controller.task().target_at(&data, &mut pose);
    for i in 0..7 {
        assert!((pose[i] - at_rest[i]).abs() < 1e-12, "{i}: {} vs {}", pose[i], at_rest[i]);
    }
    // SAFETY: freed once.
    unsafe { flexbase_controller_free(h) };
}

/// The projected null space through the C ABI: the scenario's `projection = "static"`, then
/// `flexbase_controller_set_nullspace_projection` to the dynamically consistent one, step
/// for step bit-identical to the Rust controller set the same way; an enumerator or a
/// threshold out of range is refused with a message and changes nothing.
#[test]
fn nullspace_projection_through_the_c_abi_equals_the_rust_controller() {
    use flexbase::controller::NullSpaceProjection;
    let path = format!("{REPO}/scenarios/panda6_reach_nullspace.toml");
    let toml = std::fs::read_to_string(&path).unwrap();
    let dir = format!("{REPO}/scenarios");
    let h = from_scenario(&toml, Some(&dir)).unwrap();
    let spec = ScenarioSpec::from_toml_str(&toml).unwrap();
    let mut rust = build_scenario(&spec, Some(&dir)).unwrap().controller;
    let pi = std::f64::consts::PI;
    let theta0 = [0.1, -pi / 4.0, 0.05, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0];
    let target = rust.target_at(&nalgebra::DVector::from_row_slice(&theta0));
    let (mut tau_c, mut tau_rust) = ([0.0; 7], [0.0; 7]);
    for k in 0..40 {
        if k == 20 {
            let dc = FlexbaseNullSpaceProjection::DynamicallyConsistent as u32;
            // SAFETY: live handle.
            unsafe {
                assert_eq!(
                    flexbase_controller_set_nullspace_projection(h, 7, 0.01),
                    FlexbaseStatus::InvalidGain
                );
                assert!(last_error(h).contains("nullspace projection 7"), "{}", last_error(h));
                assert_eq!(
                    flexbase_controller_set_nullspace_projection(h, dc, 1.0),
                    FlexbaseStatus::InvalidGain
                );
                assert!(last_error(h).contains("singular_value_threshold"), "{}", last_error(h));
                assert_eq!(
                    flexbase_controller_set_nullspace_projection(h, dc, 0.02),
                    FlexbaseStatus::Ok
                );
            }
            rust.set_nullspace_projection(NullSpaceProjection::DynamicallyConsistent, 0.02)
                .unwrap();
        }
        let s = k as f64 * 0.01;
        let theta: Vec<f64> =
            theta0.iter().enumerate().map(|(i, t)| t + 0.05 * s * (i as f64 - 3.0)).collect();
        let theta_dot = [0.2, -0.1, 0.3, 0.1, -0.2, 0.1, 0.25];
        let (status, _) = step(h, &theta, &theta_dot, Some(&target), &mut tau_c);
        rust.step_into(1e-3, &theta, &theta_dot, Some(&target), None, &mut tau_rust).unwrap();
        assert_eq!(status, FlexbaseStatus::Ok, "{}", last_error(h));
        assert_eq!(tau_c, tau_rust, "cycle {k}");
        let ns = rust.output().tau_nullspace.amax();
        assert!(ns > 1e-3, "cycle {k}: the null-space term should act ({ns} N·m)");
    }
    // SAFETY: freed once.
    unsafe { flexbase_controller_free(h) };
}

/// The moving target's feed-forward through the C ABI: `flexbase_controller_set_target_rate`
/// on the circle scenario's handle (`feedforward = "acceleration"`) gives the Rust
/// controller's torques bit for bit; a null acceleration means zeros; a wrong length or a
/// NaN is refused with a message.
#[test]
fn target_rate_through_the_c_abi_equals_the_rust_controller() {
    let path = format!("{REPO}/scenarios/panda6_circle.toml");
    let toml = std::fs::read_to_string(&path).unwrap();
    let dir = format!("{REPO}/scenarios");
    let h = from_scenario(&toml, Some(&dir)).unwrap();
    let spec = ScenarioSpec::from_toml_str(&toml).unwrap();
    let mut rust = build_scenario(&spec, Some(&dir)).unwrap().controller;
    let pi = std::f64::consts::PI;
    let theta = [0.1, -pi / 4.0, 0.05, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0];
    let target = rust.target_at(&nalgebra::DVector::from_row_slice(&theta));
    let rate = [0.1, -0.05, 0.0, 0.0, 0.01, -0.02, 0.0];
    let acceleration = [0.5, 0.2, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (mut tau_c, mut tau_rust) = ([0.0; 7], [0.0; 7]);
    for (k, acc) in [Some(&acceleration), None].into_iter().enumerate() {
        // SAFETY: live handle, slices with their lengths (or null).
        let s = unsafe {
            flexbase_controller_set_target_rate(
                h,
                rate.as_ptr(),
                7,
                acc.map_or(null(), |a| a.as_ptr()),
                acc.map_or(0, |a| a.len()),
            )
        };
        assert_eq!(s, FlexbaseStatus::Ok, "{}", last_error(h));
        rust.set_target_rate(&rate, acc.map(|a| &a[..])).unwrap();
        let (status, _) = step(h, &theta, &[0.1; 7], Some(&target), &mut tau_c);
        rust.step_into(1e-3, &theta, &[0.1; 7], Some(&target), None, &mut tau_rust).unwrap();
        assert_eq!(status, FlexbaseStatus::Ok, "{}", last_error(h));
        assert_eq!(tau_c, tau_rust, "case {k}");
        assert!(rust.output().tau_feedforward.amax() > 1e-3, "case {k}: no feed-forward");
    }
    let nan = [f64::NAN; 7];
    // SAFETY: live handle, slices with their lengths.
    unsafe {
        assert_eq!(
            flexbase_controller_set_target_rate(h, rate.as_ptr(), 6, null(), 0),
            FlexbaseStatus::WrongLength
        );
        assert!(last_error(h).contains("target_rate"), "{}", last_error(h));
        assert_eq!(
            flexbase_controller_set_target_rate(h, rate.as_ptr(), 7, nan.as_ptr(), 7),
            FlexbaseStatus::NonFiniteInput
        );
        assert!(last_error(h).contains("target_acceleration"), "{}", last_error(h));
        assert_eq!(
            flexbase_controller_set_target_rate(h, null(), 7, null(), 0),
            FlexbaseStatus::NullPointer
        );
        flexbase_controller_free(h);
    }
}

/// Streamed targets through the C ABI: a sender thread sends 10 Hz samples while the loop
/// steps without a target; the status counts them; out-of-order, wrong-length and NaN
/// samples get their statuses and messages on the sending thread; bad settings are refused
/// naming the setting; a handle that is not streaming says so.
#[test]
fn streamed_targets_through_the_c_abi() {
    let h = from_scenario(PAPER_SIM1, None).unwrap();
    let mut status = FlexbaseStreamStatus::default();
    // SAFETY: live handle, out pointer.
    assert_eq!(
        unsafe { flexbase_controller_stream_status(h, &mut status) },
        FlexbaseStatus::Unsupported
    );
    let (v, a) = ([0.5, 0.5, 1.0], [2.0, 2.0, 5.0]);
    let mut stream = std::ptr::null_mut();
    // SAFETY: live handle, 3 doubles each, out pointer.
    unsafe {
        assert_eq!(
            flexbase_controller_target_stream(h, -1.0, v.as_ptr(), a.as_ptr(), 3, 0.2, &mut stream),
            FlexbaseStatus::InvalidGain
        );
        assert!(
            stream.is_null() && last_error(h).contains("natural_frequency"),
            "{}",
            last_error(h)
        );
        assert_eq!(
            flexbase_controller_target_stream(h, 40.0, v.as_ptr(), a.as_ptr(), 3, 0.2, &mut stream),
            FlexbaseStatus::Ok
        );
    }
    let mut target = [0.0; 3];
    // SAFETY: live handle, 3 doubles.
    unsafe { flexbase_controller_scenario_target(h, 0.0, target.as_mut_ptr(), 3) };
    struct Sender(*mut FlexbaseTargetStream);
    // SAFETY: a FlexbaseTargetStream is documented as usable from any thread.
    unsafe impl Send for Sender {}
    let sender = Sender(stream);
    let base = target;
    let thread = std::thread::spawn(move || {
        let sender = sender;
        for k in 0..5 {
            let sample = [base[0] + 0.01 * k as f64, base[1], base[2]];
            // SAFETY: a live stream, 3 doubles.
            let s = unsafe {
                flexbase_target_stream_send(sender.0, 0.1 * k as f64, sample.as_ptr(), 3)
            };
            assert_eq!(s, FlexbaseStatus::Ok);
        }
        // SAFETY: as above.
        unsafe {
            let s = flexbase_target_stream_send(sender.0, 0.1, base.as_ptr(), 3);
            assert_eq!(s, FlexbaseStatus::OutOfOrder);
            assert!(message(flexbase_last_error()).contains("not later than"));
            assert_eq!(
                flexbase_target_stream_send(sender.0, 1.0, base.as_ptr(), 2),
                FlexbaseStatus::WrongLength
            );
            let nan = [f64::NAN; 3];
            assert_eq!(
                flexbase_target_stream_send(sender.0, 1.0, nan.as_ptr(), 3),
                FlexbaseStatus::NonFiniteInput
            );
            assert_eq!(
                flexbase_target_stream_send(std::ptr::null(), 1.0, base.as_ptr(), 3),
                FlexbaseStatus::NullPointer
            );
        }
        sender
    });
    let sender = thread.join().unwrap();
    let mut tau = [0.0; 3];
    for _ in 0..500 {
        let (s, _) = step(h, &THETA0, &[0.0; 3], None, &mut tau);
        assert_eq!(s, FlexbaseStatus::Ok, "{}", last_error(h));
    }
    // SAFETY: live handle, out pointer; then both freed once.
    unsafe {
        assert_eq!(flexbase_controller_stream_status(h, &mut status), FlexbaseStatus::Ok);
        flexbase_target_stream_free(sender.0);
        flexbase_controller_free(h);
    }
    // The loop read only the newest sample (all five were sent before it started).
    assert_eq!((status.accepted, status.rejected), (1, 1), "{status:?}");
    assert!(status.stale, "{status:?}");
}

/// Issue 21's C ABI fixes: a null θ still writes τ (the fault policy's) and the message
/// names the argument; a null θ̇ runs the law on the differenced rate; a bad period is a
/// status; a bad blend time is the same status from every setter; activation seeds the
/// policy; the stop path works on any handle; the header speaks C, not Rust paths.
#[test]
fn null_samples_periods_blend_times_activation_and_the_stop_path() {
    let h = from_scenario(PAPER_SIM1, None).unwrap();
    let mut target = [0.0; 3];
    // SAFETY: live handle, 3 doubles each.
    unsafe {
        assert_eq!(
            flexbase_controller_activate(h, THETA0.as_ptr(), 3, null(), 0),
            FlexbaseStatus::Ok
        );
        assert_eq!(
            flexbase_controller_scenario_target(h, 0.0, target.as_mut_ptr(), 3),
            FlexbaseStatus::Ok
        );
    }
    let mut tau = [f64::NAN; 3];
    let (s, _) = step(h, &THETA0, &[0.0; 3], Some(&target), &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok);
    let good = tau;
    let mut info = FlexbaseStepInfo::default();
    tau = [f64::NAN; 3];
    // SAFETY: live handle; θ null with a length (the bug under test), others valid.
    let s = unsafe {
        flexbase_controller_step(
            h,
            1e-3,
            null(),
            3,
            [0.0; 3].as_ptr(),
            3,
            null(),
            0,
            null(),
            0,
            tau.as_mut_ptr(),
            3,
            &mut info,
        )
    };
    assert_eq!(s, FlexbaseStatus::NullPointer);
    assert!(last_error(h).contains("theta is null"), "{}", last_error(h));
    assert_eq!(info.fault_action, FlexbaseFaultAction::Hold as u8);
    assert_eq!(tau, good, "the held torque is written");
    // SAFETY: as above, θ̇ null.
    let s = unsafe {
        flexbase_controller_step(
            h,
            1e-3,
            THETA0.as_ptr(),
            3,
            null(),
            3,
            null(),
            0,
            null(),
            0,
            tau.as_mut_ptr(),
            3,
            &mut info,
        )
    };
    assert_eq!(s, FlexbaseStatus::NullPointer);
    assert!(last_error(h).contains("theta_dot is null"));
    assert_eq!(info.fault_action, FlexbaseFaultAction::RateFromPosition as u8);
    assert!(tau.iter().all(|t| t.is_finite()));
    // SAFETY: live handle, valid slices; dt NaN.
    let s = unsafe {
        flexbase_controller_step(
            h,
            f64::NAN,
            THETA0.as_ptr(),
            3,
            [0.0; 3].as_ptr(),
            3,
            null(),
            0,
            null(),
            0,
            tau.as_mut_ptr(),
            3,
            &mut info,
        )
    };
    assert_eq!(s, FlexbaseStatus::InvalidPeriod);
    assert!(last_error(h).contains("dt = NaN"), "{}", last_error(h));
    assert!(info.overrun && tau.iter().all(|t| t.is_finite()));
    // The same bad blend time, the same status from the target and the gain setters.
    let k = [800.0, 0.0, 0.0, 0.0, 800.0, 0.0, 0.0, 0.0, 50.0];
    // SAFETY: live handle, valid slices.
    unsafe {
        assert_eq!(
            flexbase_controller_set_target(h, target.as_ptr(), 3, -1.0),
            FlexbaseStatus::InvalidGain
        );
        assert_eq!(
            flexbase_controller_set_task_stiffness(h, k.as_ptr(), 9, -1.0),
            FlexbaseStatus::InvalidGain
        );
    }
    // The stop path: from the last torque to gravity compensation over 0.5 s, one control
    // period a call whatever the dt given (a late call jumps no further).
    let mut gravity = [0.0; 3];
    // SAFETY: live handle, 3 doubles.
    unsafe {
        flexbase_controller_output(
            h,
            FlexbaseOutputVector::TauGravity as u32,
            gravity.as_mut_ptr(),
            3,
        )
    };
    let last = tau;
    let mut stop = [0.0; 3];
    // SAFETY: live handle, 3 doubles.
    assert_eq!(
        unsafe { flexbase_controller_stop_step(h, 1.0, stop.as_mut_ptr(), 3) },
        FlexbaseStatus::Ok
    );
    for i in 0..3 {
        let expected = last[i] + (gravity[i] - last[i]) * (1e-3 / 0.5);
        assert!((stop[i] - expected).abs() < 1e-12, "joint {i}: {} vs {expected}", stop[i]);
    }
    for _ in 0..600 {
        // SAFETY: live handle, 3 doubles.
        assert_eq!(
            unsafe { flexbase_controller_stop_step(h, 1e-3, stop.as_mut_ptr(), 3) },
            FlexbaseStatus::Ok
        );
    }
    assert!(stop.iter().all(|t| t.is_finite()));
    for i in 0..3 {
        assert!((stop[i] - gravity[i]).abs() < 1e-12, "the ramp ends at gravity compensation");
    }
    // SAFETY: live handle; a wrong length is refused.
    assert_eq!(
        unsafe { flexbase_controller_stop_step(h, 1e-3, stop.as_mut_ptr(), 2) },
        FlexbaseStatus::WrongLength
    );
    // SAFETY: the handle is live and freed once.
    unsafe { flexbase_controller_free(h) };
    let header = std::fs::read_to_string(format!("{REPO}/include/flexbase.h")).unwrap();
    for rust in ["FlexbaseStatus::", "FlexbaseStepInfo::", "crate::"] {
        assert!(!header.contains(rust), "the header's comments name `{rust}`");
    }
}

/// The output accessors: every vector of the last step's output by its enumerator, the tool
/// pose at the estimate, and the arm joints' names in the order of θ.
#[test]
fn output_vectors_and_joint_names_through_the_c_abi() {
    let h = from_scenario(PAPER_SIM1, None).unwrap();
    let mut target = [0.0; 3];
    let mut tau = [0.0; 3];
    // SAFETY: live handle, 3 doubles.
    unsafe { flexbase_controller_scenario_target(h, 0.0, target.as_mut_ptr(), 3) };
    let (s, _) = step(h, &THETA0, &[0.1, 0.0, -0.1], Some(&target), &mut tau);
    assert_eq!(s, FlexbaseStatus::Ok);
    let read = |which: FlexbaseOutputVector, len: usize| {
        let mut out = vec![f64::NAN; len];
        // SAFETY: live handle, `len` doubles.
        let s = unsafe { flexbase_controller_output(h, which as u32, out.as_mut_ptr(), len) };
        (s, out)
    };
    let (_, total) = read(FlexbaseOutputVector::Tau, 3);
    assert_eq!(total, tau, "the total output: the sent torque here");
    let parts: Vec<Vec<f64>> = [
        FlexbaseOutputVector::TauGravity,
        FlexbaseOutputVector::TauStiffness,
        FlexbaseOutputVector::TauDamping,
    ]
    .iter()
    .map(|w| read(*w, 3).1)
    .collect();
    for i in 0..3 {
        let sum = parts[0][i] + parts[1][i] + parts[2][i];
        assert!((sum - tau[i]).abs() < 1e-9, "τ = g + stiffness + damping");
    }
    let (s, x) = read(FlexbaseOutputVector::BaseEstimate, 1);
    assert_eq!(s, FlexbaseStatus::Ok);
    assert!(x[0].is_finite(), "{x:?}");
    let (_, e) = read(FlexbaseOutputVector::TaskError, 3);
    let (_, pose) = read(FlexbaseOutputVector::ToolPose, 3);
    for i in 0..3 {
        assert!((pose[i] - target[i] - e[i]).abs() < 1e-12, "f(x̄, θ) − target = e");
    }
    assert_eq!(read(FlexbaseOutputVector::TaskError, 2).0, FlexbaseStatus::WrongLength);
    let mut out = [0.0; 3];
    // SAFETY: live handle, 3 doubles; 42 is no enumerator.
    assert_eq!(
        unsafe { flexbase_controller_output(h, 42, out.as_mut_ptr(), 3) },
        FlexbaseStatus::Unsupported
    );
    // SAFETY: live handle.
    let names: Vec<String> = (0..4)
        .map(|i| unsafe { flexbase_controller_joint_name(h, i) })
        .take_while(|p| !p.is_null())
        .map(message)
        .collect();
    assert_eq!(names, ["joint1", "joint2", "joint3"]);
    // SAFETY: the handle is live and freed once.
    unsafe { flexbase_controller_free(h) };
}
