//! `FLEXBASE_SHADOW_CHECK=1` reaches the controllers a process builds (issue 16): its own
//! test binary, because it sets the process's environment.

use flexbase::builtin;
use flexbase::controller::{
    shadow_check_requested, Controller, ControllerSettings, Task, SHADOW_CHECK_COMPILED,
    SHADOW_CHECK_VARIABLE,
};

fn paper_controller() -> Controller {
    let model = builtin::paper_model();
    let task = Task::Planar(builtin::paper_task(&model));
    Controller::new(model, task, ControllerSettings::default()).unwrap()
}

#[test]
fn the_variable_turns_the_check_on_in_a_debug_build_and_is_ignored_in_a_release_build() {
    // The only test of this binary: nothing else reads the environment meanwhile.
    std::env::remove_var(SHADOW_CHECK_VARIABLE);
    assert!(!shadow_check_requested());
    assert!(!paper_controller().shadow_check_enabled());
    std::env::set_var(SHADOW_CHECK_VARIABLE, "0");
    assert!(!shadow_check_requested());
    assert!(!paper_controller().shadow_check_enabled());
    std::env::set_var(SHADOW_CHECK_VARIABLE, "1");
    assert!(shadow_check_requested());
    let mut c = paper_controller();
    assert_eq!(c.shadow_check_enabled(), SHADOW_CHECK_COMPILED);
    assert_eq!(SHADOW_CHECK_COMPILED, cfg!(debug_assertions));
    // A step runs with it (the paper's default pass is not the direct one, so it compares).
    let theta = nalgebra::DVector::from_vec(vec![-0.493617, 1.739343, 1.895866]);
    let target = c.target_at(&theta);
    let zero = nalgebra::DVector::zeros(3);
    assert!(c.step(&theta, &zero, &target, None).is_ok());
    std::env::remove_var(SHADOW_CHECK_VARIABLE);
    // Explicitly: on in a debug build, refused in a release build.
    let mut c = paper_controller();
    assert_eq!(c.enable_shadow_check().is_ok(), SHADOW_CHECK_COMPILED);
    assert_eq!(c.shadow_check_enabled(), SHADOW_CHECK_COMPILED);
}
