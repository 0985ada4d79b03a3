//! The energy audit under sampled control and torque limits (issue 15): with the law
//! evaluated afresh at every stage for the audit and the hold/limiter power
//! `θ̇ᵀ(τ_applied − τ_law)` as a named term, the balance closes by construction: the paper's
//! sampled 1 kHz runs (it reported 9.4 J for N = 3 and 430 J for N = 1) and a run with tight
//! torque rate and magnitude limits close to integration accuracy, and the hold term is what
//! carries the difference.

use flexbase::builtin;
use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};

/// Simulation 1 over `duration` s with `iterations` and the `[simulation]` control line and
/// extra `[controller]` lines replaced; returns (max |residual|, |∫hold| at the end, max |τ|).
fn run(iterations: usize, control: &str, controller_extra: &str, duration: f64) -> (f64, f64) {
    let text = PAPER_SIM1
        .replace("iterations = 3\n", &format!("iterations = {iterations}\n{controller_extra}\n"))
        .replace("control = \"continuous\"", control)
        .replace("duration = 30.0", &format!("duration = {duration}"));
    assert_ne!(text, PAPER_SIM1);
    let spec = ScenarioSpec::from_toml_str(&text).unwrap();
    let mut sim = spec.build(builtin::paper_model()).unwrap().into_simulation().unwrap();
    sim.run(|_, _| {}).unwrap();
    let trace = sim.trace();
    (trace.max_abs("energy_residual").unwrap(), trace.max_abs("energy_hold").unwrap())
}

#[test]
fn the_audit_closes_under_zero_order_hold() {
    let sampled = "control = \"sampled\"\ncontrol_rate = 1000.0";
    for n in [1, 3] {
        let (residual, hold) = run(n, sampled, "", 3.0);
        assert!(residual < 1e-8, "N = {n}: residual {residual:e} J");
        // The hold is a real term, far above the residual.
        assert!(hold > 1e4 * residual && hold > 1e-6, "N = {n}: ∫hold {hold:e} J");
    }
    // Continuous control without limits: the hold term is exactly zero.
    let (residual, hold) = run(3, "control = \"continuous\"", "", 3.0);
    assert!(residual < 1e-9, "continuous: {residual:e} J");
    assert_eq!(hold, 0.0);
}

/// Torque limits: magnitude limits in continuous control, rate and magnitude limits in
/// sampled control (a rate limit between RK4 stages is not a sampled-control limit: it makes
/// the applied torque depend on the order of the stages, and no audit can close on that).
#[test]
fn the_audit_closes_with_tight_torque_limits() {
    let magnitude = "torque_limits = [30.0, 12.0, 4.0]";
    let both = "torque_limits = [30.0, 12.0, 4.0]\ntorque_rate_limits = [200.0, 200.0, 200.0]";
    for (control, limits) in [
        ("control = \"continuous\"", magnitude),
        ("control = \"sampled\"\ncontrol_rate = 1000.0", both),
    ] {
        let (residual, hold) = run(3, control, limits, 3.0);
        assert!(hold > 1.0, "{control}: the limits must be active (∫hold {hold:e} J)");
        // Without the term the residual would be of the order of ∫hold; the clamp's kinks
        // leave the RK4 error of a field that is only continuous there.
        assert!(residual < 1e-6 * hold, "{control}: residual {residual:e} J");
    }
}

/// Rotor inertia in the plant and in the controller's model (issue 21): the audit's storage
/// function has the rotors' ½ r θ̇², and it closes in every control mode as without them.
/// Large rotors (0.5 to 1 kg·m² on the paper's arm) so that the term is not negligible.
#[test]
fn the_audit_closes_with_rotor_inertia_in_every_mode() {
    let armature = "armature = [1.0, 0.7, 0.5]";
    let with_rotors = PAPER_SIM1
        .replace("[controller]", &format!("[plant]\n{armature}\n\n[controller]"))
        .replace(
            "iterations = 3\n",
            &format!("iterations = 3\n\n[controller.model]\n{armature}\n"),
        );
    assert!(with_rotors.contains("[plant]\narmature"), "the scenario has a [plant] table already");
    for control in ["control = \"continuous\"", "control = \"sampled\"\ncontrol_rate = 1000.0"] {
        let text = with_rotors
            .replace("control = \"continuous\"", control)
            .replace("duration = 30.0", "duration = 3.0");
        let spec = ScenarioSpec::from_toml_str(&text).unwrap();
        let scenario = spec.build(builtin::paper_model()).unwrap();
        let arm = scenario.plant.arm_armature();
        assert_eq!(arm, [1.0, 0.7, 0.5]);
        assert_eq!(scenario.controller.model().arm_armature(), arm);
        let mut sim = scenario.into_simulation().unwrap();
        sim.run(|_, _| {}).unwrap();
        let trace = sim.trace();
        let residual = trace.max_abs("energy_residual").unwrap();
        let damping = trace.max_abs("energy_arm_damping").unwrap();
        assert!(residual < 1e-8, "{control}: residual {residual:e} J");
        assert!(damping > 1e-2, "{control}: the run moves ({damping:e} J dissipated)");
    }
}
