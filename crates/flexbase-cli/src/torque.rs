//! `flexbase torque SCENARIO --theta … [--theta-dot …] [--target …] [--base-deflection …]
//! [--variant …] [--iterations N] [--estimator fixed_point|newton] [--newton-steps N]
//! [--base-pass NAME]
//! [--json]`: one control step of the scenario's controller.

use flexbase::controller::{
    BasePass, Controller, ControllerSettings, Estimator, Iterations, TargetFeedforward,
    TaskPotential, Variant,
};
use nalgebra::DVector;
use serde_json::json;

use crate::failure::{Failure, InputContext};
use crate::model_arg::joint_vector;
use crate::scenario_arg;

/// Arguments of `flexbase torque`.
#[derive(clap::Args, Debug)]
pub struct TorqueArgs {
    /// A built-in scenario (`paper`) or a `.toml` scenario file.
    #[arg(value_name = "SCENARIO")]
    pub scenario: String,
    /// Arm joint angles θ (rad, m), comma-separated, arm DoF only.
    #[arg(long, allow_hyphen_values = true, value_name = "V1,V2,…")]
    pub theta: String,
    /// Arm joint rates θ̇ (rad/s, m/s); default zeros.
    #[arg(long = "theta-dot", allow_hyphen_values = true, value_name = "V1,V2,…")]
    pub theta_dot: Option<String>,
    /// Target in task coordinates (planar: x, y, angle; pose: x, y, z, qw, qx, qy, qz;
    /// position: x, y, z); default the tool pose at the scenario's initial posture with
    /// zero base deflection.
    #[arg(long, allow_hyphen_values = true, value_name = "V1,V2,…")]
    pub target: Option<String>,
    /// The true base deflection x_b (m, rad), used by the ideal variant; default zeros.
    #[arg(long = "base-deflection", allow_hyphen_values = true, value_name = "V1,V2,…")]
    pub base_deflection: Option<String>,
    /// Override the scenario's variant: proposed, reference or ideal.
    #[arg(long)]
    pub variant: Option<String>,
    /// Override the number of estimate iterations N (with `--estimator newton`: of the
    /// fallback iteration).
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Override the base estimator: fixed_point (the paper's iteration) or newton.
    #[arg(long)]
    pub estimator: Option<String>,
    /// Newton steps (needs the Newton estimator: `--estimator newton` or the scenario's
    /// `estimator = "newton"`; default the scenario's, else 2).
    #[arg(long = "newton-steps")]
    pub newton_steps: Option<usize>,
    /// The evaluation strategy instead of the fastest that applies: direct_3d,
    /// rigid_arm_3d, planar or planar_rigid_arm (the torques agree to rounding; for
    /// comparison).
    #[arg(long = "base-pass")]
    pub base_pass: Option<String>,
    /// The target's time derivative (target coordinates per second; pose: m/s, then the
    /// quaternion's derivative), for a scenario with `feedforward`; default zeros.
    #[arg(long = "target-rate", allow_hyphen_values = true, value_name = "V1,V2,…")]
    pub target_rate: Option<String>,
    /// The target's second time derivative, for `feedforward = "acceleration"`; default
    /// zeros.
    #[arg(long = "target-acceleration", allow_hyphen_values = true, value_name = "V1,V2,…")]
    pub target_acceleration: Option<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `flexbase torque`.
pub fn run(args: &TorqueArgs) -> Result<(), Failure> {
    let loaded = scenario_arg::load(&args.scenario)?;
    let scenario = loaded.scenario;
    let base = scenario.controller.clone();
    let mut settings: ControllerSettings = base.settings().clone();
    if let Some(v) = &args.variant {
        settings.variant = Variant::from_name(v).ok_or_else(|| {
            Failure::input(format!("--variant: `{v}` is not proposed, reference or ideal"))
        })?;
    }
    // A flag that would change nothing for this variant is refused, as the scenario parser
    // refuses a setting that another one switches off.
    if settings.variant != Variant::Proposed {
        for (flag, given) in [
            ("--iterations", args.iterations.is_some()),
            ("--estimator", args.estimator.is_some()),
            ("--newton-steps", args.newton_steps.is_some()),
        ] {
            if given {
                return Err(Failure::input(format!(
                    "{flag}: only the proposed variant estimates the base (the variant is `{}`)",
                    settings.variant.name()
                )));
            }
        }
    }
    if args.base_deflection.is_some() && settings.variant != Variant::Ideal {
        return Err(Failure::input(format!(
            "--base-deflection: only the ideal variant reads the true base deflection (the \
             variant is `{}`; add `--variant ideal`)",
            settings.variant.name()
        )));
    }
    if let Some(n) = args.iterations {
        settings.iterations = Iterations::Fixed(n);
    }
    settings.estimator = estimator(args, settings.estimator)?;
    let mut controller = Controller::new(base.model().clone(), base.task().clone(), settings)
        .input_context(|| "controller settings".to_string())?;
    if let Some(name) = &args.base_pass {
        let pass =
            BasePass::parse(name).map_err(|e| Failure::input(format!("--base-pass: {e}")))?;
        controller.set_base_pass(pass).map_err(|e| Failure::input(format!("--base-pass: {e}")))?;
    }
    let model = controller.model().clone();
    let (m, n) = (model.base_dof(), model.arm_dof());
    let theta = joint_vector("--theta", Some(&args.theta), n)?;
    let theta_dot = joint_vector("--theta-dot", args.theta_dot.as_deref(), n)?;
    let base_deflection = joint_vector("--base-deflection", args.base_deflection.as_deref(), m)?;
    let target: Vec<f64> = match &args.target {
        None => scenario.inputs.target.offset.clone(),
        Some(t) => {
            let len = controller.task().target_len();
            if t.split(',').count() != len {
                return Err(Failure::input(format!(
                    "--target: expected {len} comma-separated finite values for the {} task",
                    controller.task().kind_name()
                )));
            }
            joint_vector("--target", Some(t), len)?.as_slice().to_vec()
        }
    };
    let len = controller.task().target_len();
    for (flag, given) in
        [("--target-rate", &args.target_rate), ("--target-acceleration", &args.target_acceleration)]
    {
        if given.is_some() && controller.settings().feedforward == TargetFeedforward::None {
            return Err(Failure::input(format!(
                "{flag}: only a controller with a feed-forward reads the target's motion (add \
                 `feedforward = \"velocity\"` or `\"acceleration\"` to the scenario's [controller])"
            )));
        }
    }
    let target_rate = joint_vector("--target-rate", args.target_rate.as_deref(), len)?;
    let target_acceleration =
        joint_vector("--target-acceleration", args.target_acceleration.as_deref(), len)?;
    controller
        .set_target_rate(target_rate.as_slice(), Some(target_acceleration.as_slice()))
        .input_context(|| "--target-rate and --target-acceleration".to_string())?;
    let out = controller
        .step(&theta, &theta_dot, &target, Some(&base_deflection))
        .input_context(|| {
            "control step at these --theta, --theta-dot, --target and --base-deflection".to_string()
        })?
        .clone();
    let d = &out.diagnostics;
    let variant = controller.settings().variant;
    let iterations = if variant == Variant::Proposed { d.iterations } else { 0 };
    let v = |x: &DVector<f64>| x.iter().copied().collect::<Vec<f64>>();
    if args.json {
        let doc = json!({
            "variant": variant.name(),
            "tau": v(&out.tau),
            "tau_gravity": v(&out.tau_gravity),
            "tau_stiffness": v(&out.tau_stiffness),
            "tau_damping": v(&out.tau_damping),
            "base_estimate": v(&out.base_estimate),
            "iterations": iterations,
            "converged": d.converged,
            "residual": d.residual,
            "contraction_estimate": d.contraction_estimate,
            "task_error": v(&out.task_error),
            "status": d.status.name(),
            "estimator": controller.settings().estimator.name(),
            "base_pass": controller.base_pass().name(),
            "newton_fallback": d.newton_fallback.map(|f| f.name()),
            "error_bound": d.error_bound,
            "singular_jacobian": d.singular_jacobian,
            "saturated": out.saturated,
            "torque_limited": out.torque_limited,
            "rate_limited": out.rate_limited,
            "tau_nullspace": v(&out.tau_nullspace),
            "nullspace_potential": out.nullspace_potential,
            "nullspace_projection": controller.settings().nullspace.as_ref().map(|ns| ns.projection.name()),
            "tau_nullspace_projection": v(&out.tau_nullspace_projection),
            "nullspace_regularised": out.nullspace_regularised,
            "feedforward": controller.settings().feedforward.name(),
            "tau_feedforward": v(&out.tau_feedforward),
        });
        println!("{}", serde_json::to_string_pretty(&doc).map_err(anyhow::Error::from)?);
    } else {
        let fmt =
            |x: &DVector<f64>| x.iter().map(|v| format!("{v:+.9e}")).collect::<Vec<_>>().join("  ");
        println!("variant               {}", variant.name());
        println!("tau [N·m]             {}", fmt(&out.tau));
        println!("  gravity             {}", fmt(&out.tau_gravity));
        println!("  stiffness           {}", fmt(&out.tau_stiffness));
        println!("  damping             {}", fmt(&out.tau_damping));
        if controller.settings().feedforward != TargetFeedforward::None {
            println!("  feed-forward        {}", fmt(&out.tau_feedforward));
        }
        if out.nullspace_potential != 0.0 || out.tau_nullspace.iter().any(|t| *t != 0.0) {
            println!("  of which null space {}", fmt(&out.tau_nullspace));
            if let Some(ns) = controller.settings().nullspace.as_ref() {
                let regularised = if out.nullspace_regularised { ", regularised" } else { "" };
                println!("  null space projection {}{regularised}", ns.projection.name());
            }
        }
        println!("base estimate [rad,m] {}", fmt(&out.base_estimate));
        println!("task error            {}", fmt(&out.task_error));
        if out.saturated {
            println!(
                "saturated joints      {:?}",
                (0..out.tau.len())
                    .filter(|&i| out.torque_limited[i] || out.rate_limited[i])
                    .collect::<Vec<_>>()
            );
        }
        match controller.settings().estimator {
            Estimator::FixedPoint => println!("estimator             fixed point"),
            Estimator::Newton { steps } => println!("estimator             Newton, {steps} steps"),
            other => println!("estimator             {}", other.name()),
        }
        println!("base pass             {}", controller.base_pass().name());
        if let Some(f) = d.newton_fallback {
            println!("newton fallback       {} (fixed point used)", f.name());
        }
        println!("iterations            {iterations}");
        println!("status                {} (converged: {})", d.status.name(), d.converged);
        println!("residual [√J]         {:.3e}", d.residual);
        match d.contraction_estimate {
            Some(r) => println!("contraction estimate  {r:.4}"),
            None => println!("contraction estimate  — (needs N ≥ 1)"),
        }
    }
    Ok(())
}

/// The estimator after `--estimator` and `--newton-steps`, starting from the scenario's.
fn estimator(args: &TorqueArgs, scenario: Estimator) -> Result<Estimator, Failure> {
    let scenario_steps = match scenario {
        Estimator::Newton { steps } => Some(steps),
        _ => None,
    };
    match (args.estimator.as_deref(), args.newton_steps) {
        (None, None) => Ok(scenario),
        (Some("newton"), Some(steps)) => Ok(Estimator::Newton { steps }),
        (None, Some(steps)) if scenario_steps.is_some() => Ok(Estimator::Newton { steps }),
        (None, Some(_)) => Err(Failure::input(
            "--newton-steps: needs `--estimator newton` (the scenario's estimator is fixed_point)",
        )),
        (Some("newton"), None) => Ok(Estimator::Newton { steps: scenario_steps.unwrap_or(2) }),
        (Some("fixed_point"), None) => Ok(Estimator::FixedPoint),
        (Some("fixed_point"), Some(_)) => {
            Err(Failure::input("--newton-steps: needs `--estimator newton`".to_string()))
        }
        (Some(other), _) => {
            Err(Failure::input(format!("--estimator: `{other}` is not fixed_point or newton")))
        }
    }
}
