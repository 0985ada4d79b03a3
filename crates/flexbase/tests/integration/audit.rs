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
