//! Proof that the C ABI's real-time calls allocate nothing after creation: a counting
//! global allocator wraps the system one, and each call, on every branch (a good sample, a
//! NaN sample, a wrong length, no sample, the setters with good and bad values, reset and
//! the accessors, whose error messages are formatted into the handle's fixed buffer), is
//! counted after a warm-up step.

// A `GlobalAlloc` impl and the C calls are `unsafe`; this test target only forwards to
// `System`, bumps a counter and calls the ABI as C does.
#![allow(unsafe_code)]

use std::ffi::CString;
use std::ptr::{null, null_mut};

use flexbase_ffi::*;

#[path = "../../flexbase/tests/support/counting_allocator.rs"]
mod counting_allocator;

use counting_allocator::count_allocations as allocations_in;

/// One C call on the handle, with the torque and info buffers.
type Call<'a> = dyn Fn(&mut [f64], &mut FlexbaseStepInfo) -> FlexbaseStatus + 'a;

/// Every real-time call on a Panda handle (pose task, 7 joints, 6 base DoF) allocates
/// nothing, on every branch.
#[test]
fn real_time_calls_allocate_nothing() {
    let repo = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let text =
        std::fs::read_to_string(format!("{repo}/scenarios/panda6_reach_proposed.toml")).unwrap();
    let (text, dir) =
        (CString::new(text).unwrap(), CString::new(format!("{repo}/scenarios")).unwrap());
    let mut h = null_mut();
    // SAFETY: valid strings and out pointer.
    let s = unsafe { flexbase_controller_new_from_scenario(text.as_ptr(), dir.as_ptr(), &mut h) };
    assert_eq!(s, FlexbaseStatus::Ok);
    let pi = std::f64::consts::PI;
    let theta = [0.0, -pi / 4.0, 0.0, -3.0 * pi / 4.0, 0.0, pi / 2.0, pi / 4.0];
    let mut nan_theta = theta;
    nan_theta[2] = f64::NAN;
    let theta_dot = [0.01; 7];
    let mut tau = [0.0; 7];
    let mut target = [0.0; 7];
    let mut base = [0.0; 6];
    let mut info = FlexbaseStepInfo::default();
    let mut k = [0.0; 36];
    for i in 0..6 {
        k[i * 7] = if i < 3 { 1200.0 } else { 80.0 };
    }
    let mut not_spd = k;
    not_spd[0] = -1.0;
    let mut kn = [0.0; 49];
    for i in 0..7 {
        kn[i * 8] = 2.0;
    }
    // SAFETY (every call below): a live handle and slices with their lengths.
    let step = |h, th: &[f64], tau: &mut [f64], info: &mut FlexbaseStepInfo| unsafe {
        flexbase_controller_step(
            h,
            1e-3,
            th.as_ptr(),
            th.len(),
            theta_dot.as_ptr(),
            7,
            null(),
            0,
            null(),
            0,
            tau.as_mut_ptr(),
            tau.len(),
            info,
        )
    };
    assert_eq!(step(h, &theta, &mut tau, &mut info), FlexbaseStatus::Ok);
    let calls: Vec<(&str, Box<Call>)> = vec![
        ("step", Box::new(|tau, info| step(h, &theta, tau, info))),
        ("step with a NaN sample", Box::new(|tau, info| step(h, &nan_theta, tau, info))),
        ("step with a wrong length", Box::new(|tau, info| step(h, &theta[..6], tau, info))),
        (
            "step without sample",
            Box::new(|tau, info| unsafe {
                flexbase_controller_step_without_sample(h, 1e-3, tau.as_mut_ptr(), 7, info)
            }),
        ),
        ("step recovering", Box::new(|tau, info| step(h, &theta, tau, info))),
        (
            "set_task_stiffness",
            Box::new(|_, _| unsafe {
                flexbase_controller_set_task_stiffness(h, k.as_ptr(), 36, 0.2)
            }),
        ),
        (
            "set_task_stiffness, not SPD",
            Box::new(|_, _| unsafe {
                flexbase_controller_set_task_stiffness(h, not_spd.as_ptr(), 36, 0.2)
            }),
        ),
        (
            "set_task_damping",
            Box::new(|_, _| unsafe {
                flexbase_controller_set_task_damping(h, k.as_ptr(), 36, 0.0)
            }),
        ),
        (
            "set_nullspace",
            Box::new(|_, _| unsafe {
                flexbase_controller_set_nullspace(
                    h,
                    kn.as_ptr(),
                    49,
                    kn.as_ptr(),
                    49,
                    theta.as_ptr(),
                    7,
                    0.1,
                )
            }),
        ),
        ("step blending", Box::new(|tau, info| step(h, &theta, tau, info))),
        ("reset", Box::new(|_, _| unsafe { flexbase_controller_reset(h) })),
    ];
    for (name, call) in &calls {
        let n = allocations_in(|| {
            let _ = call(&mut tau, &mut info);
        });
        assert_eq!(n, 0, "{name} allocated {n} times");
        assert!(tau.iter().all(|t| t.is_finite()), "{name}: a non-finite torque");
    }
    let n = allocations_in(|| unsafe {
        flexbase_controller_scenario_target(h, 0.5, target.as_mut_ptr(), 7);
        flexbase_controller_set_target(h, target.as_ptr(), 7, 0.1);
        flexbase_controller_base_estimate(h, base.as_mut_ptr(), 6);
        flexbase_controller_last_error(h);
        flexbase_controller_arm_dof(h);
    });
    assert_eq!(n, 0, "the accessors and set_target allocated {n} times");
    // The activation calls, the firmware's gravity, the output accessors and the stop path
    // (warmed up once: the worst-case timing runs at activation).
    let mut out = [0.0; 7];
    let activation = |out: &mut [f64; 7], tau: &mut [f64; 7]| unsafe {
        assert_eq!(
            flexbase_controller_activate(h, theta.as_ptr(), 7, null(), 0),
            FlexbaseStatus::Ok
        );
        flexbase_controller_set_target_at_rest(h, theta.as_ptr(), 7);
        flexbase_controller_set_fixed_base_gravity(h, theta.as_ptr(), 7);
        for which in 0..10u32 {
            let len = match which {
                7 => 6,
                8 => 6,
                _ => 7,
            };
            flexbase_controller_output(h, which, out.as_mut_ptr(), len);
        }
        flexbase_controller_joint_name(h, 3);
        flexbase_controller_stop_step(h, 1e-3, tau.as_mut_ptr(), 7);
    };
    activation(&mut out, &mut tau);
    let n = allocations_in(|| activation(&mut out, &mut tau));
    assert_eq!(n, 0, "activation, the output accessors and the stop path allocated {n} times");
    // The counter counts: `target_at`, a set-up call, allocates.
    let n = allocations_in(|| unsafe {
        flexbase_controller_target_at(h, theta.as_ptr(), 7, target.as_mut_ptr(), 7);
    });
    assert!(n > 0, "the counting allocator saw no allocation in target_at");
    // SAFETY: freed once.
    unsafe { flexbase_controller_free(h) };
}
