//! `flexbase check SCENARIO [--json]`: the assumption report (NOTES §2). Exits 1 when
//! Assumption 1 or 2 fails on the samples.

use flexbase::controller::assumptions::{
    check_assumptions, local_report, rigid_base_posture, LocalReport, SampleRegion,
};
use flexbase::controller::TaskPotential;
use flexbase::JointKind;
use nalgebra::DVector;
use serde_json::json;

use crate::failure::Failure;
use crate::scenario_arg;

/// The most `--samples` accepted: each costs a few Hessian evaluations per target, so
/// 10⁵ take minutes on the paper model.
pub const MAX_SAMPLES: usize = 100_000;

/// The widest `--base-box` for a revolute base joint (rad): ±π covers every deflection.
pub const MAX_BASE_BOX_RAD: f64 = std::f64::consts::PI;

/// The widest `--base-box` for a prismatic base joint (m).
pub const MAX_BASE_BOX_M: f64 = 10.0;

/// Arguments of `flexbase check`.
#[derive(clap::Args, Debug)]
pub struct CheckArgs {
    /// A built-in scenario (`paper`) or a `.toml` scenario file.
    #[arg(value_name = "SCENARIO")]
    pub scenario: String,
    /// Random configurations sampled per target (1 to 100000).
    #[arg(long, default_value_t = 300)]
    pub samples: usize,
    /// Half-width of the sampled box of base deflections (m or rad, every base DoF; at most
    /// π rad for a revolute and 10 m for a prismatic base joint).
    #[arg(long = "base-box", default_value_t = 0.05)]
    pub base_box: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
}

fn local_json(r: &Option<LocalReport>, rho: f64) -> serde_json::Value {
    match r {
        None => serde_json::Value::Null,
        Some(r) => json!({
            "theta": r.theta.as_slice(),
            "base_estimate": r.base_estimate.as_slice(),
            "contraction_factor": r.contraction_factor,
            "gravity_hessian_norm": r.gravity_hessian_norm,
            "task_hessian_norm": r.task_hessian_norm,
            "h0_min_eigenvalue": r.h0_min_eigenvalue,
            "stability_determinant": r.stability_determinant,
            "stability_margin": r.stability_margin,
            "iterations_for_1e-6": r.iterations_for(1e-6, r.contraction_factor),
            "iterations_for_1e-9": r.iterations_for(1e-9, r.contraction_factor),
            "a_priori_iterations_for_1e-6": r.iterations_for(1e-6, rho),
        }),
    }
}

/// Runs `flexbase check`.
pub fn run(args: &CheckArgs) -> Result<(), Failure> {
    if args.samples == 0 || args.samples > MAX_SAMPLES {
        return Err(Failure::input(format!(
            "--samples: must be between 1 and {MAX_SAMPLES}, got {}",
            args.samples
        )));
    }
    if !(args.base_box.is_finite() && args.base_box >= 0.0) {
        return Err(Failure::input(format!(
            "--base-box: must be finite and ≥ 0, got {}",
            args.base_box
        )));
    }
    let mut loaded = scenario_arg::load(&args.scenario)?;
    // The local reports start from the initial state, so a `from_scenario` is resolved
    // (and refused when it cannot be) as `simulate` does.
    scenario_arg::resolve_initial(&mut loaded.scenario, loaded.dir.as_deref(), 0)?;
    let s = &loaded.scenario;
    let c = &s.controller;
    let m = c.model().base_dof();
    for joint in &c.model().joints()[..m] {
        let (limit, unit) = match joint.kind {
            JointKind::Revolute => (MAX_BASE_BOX_RAD, "rad"),
            JointKind::Prismatic => (MAX_BASE_BOX_M, "m"),
        };
        if args.base_box > limit {
            return Err(Failure::input(format!(
                "--base-box: {:e} is more than {limit:.4} {unit}, the most accepted for base \
                 joint `{}` (the assumptions are about an elastic base near its rest position)",
                args.base_box, joint.name
            )));
        }
    }
    let n = c.model().arm_dof();
    let initial_target = s.inputs.target.offset.clone();
    let final_target: Vec<f64> =
        s.inputs.target.offset.iter().zip(&s.inputs.target.amplitude).map(|(o, a)| o + a).collect();
    let region = SampleRegion {
        samples: args.samples,
        base_box: vec![args.base_box; m],
        arm_ranges: None,
        targets: vec![initial_target.clone(), final_target.clone()],
        seed: 2006,
    };
    let report = check_assumptions(c, &region);
    if !(report.alpha_g.is_finite() && report.alpha_c.is_finite()) {
        return Err(Failure::run(format!(
            "the sampled Hessians are not finite (α_g = {}, α_c = {}); the assumptions cannot \
             be checked on these samples",
            report.alpha_g, report.alpha_c
        )));
    }
    let theta0 = DVector::from_iterator(n, s.q0.iter().skip(m).copied());
    let at_initial = local_report(c, &theta0, &initial_target);
    let final_posture =
        if c.task().dim() == n { rigid_base_posture(c, &final_target, &theta0) } else { None };
    let at_final = final_posture.as_ref().and_then(|t| local_report(c, t, &final_target));
    let ok = report.assumption1 && report.assumption2;
    if args.json {
        let doc = json!({
            "scenario": s.name,
            "samples": report.samples,
            "alpha_g": report.alpha_g,
            "alpha_c": report.alpha_c,
            "contraction_bound": report.contraction_bound,
            "assumption1": report.assumption1,
            "assumption2": report.assumption2,
            "alpha_g_at": report.alpha_g_at.as_slice(),
            "alpha_c_at": report.alpha_c_at.as_slice(),
            "local_initial": local_json(&at_initial, report.contraction_bound),
            "local_final_target": local_json(&at_final, report.contraction_bound),
        });
        println!("{}", serde_json::to_string_pretty(&doc).map_err(anyhow::Error::from)?);
    } else {
        println!("scenario `{}`: {} sampled configurations (arm limits or ±π, base box ±{}, initial and final target)", s.name, report.samples, args.base_box);
        println!(
            "Assumption 1  α_g = sup ‖H_g‖_K = {:.4}  (< 1: {})",
            report.alpha_g,
            yes(report.assumption1)
        );
        println!(
            "Assumption 2  α_c = sup ‖H_c‖_K = {:.4}  (< 1 − α_g = {:.4}: {})",
            report.alpha_c,
            1.0 - report.alpha_g,
            yes(report.assumption2)
        );
        println!("contraction bound α_g + α_c = {:.4}", report.contraction_bound);
        for (label, r) in [
            ("at the initial posture", &at_initial),
            ("at the rigid-base posture of the final target", &at_final),
        ] {
            match r {
                None => println!("{label}: estimate did not converge (or not r = n)"),
                Some(r) => {
                    println!("{label}:");
                    println!("  x̄_b = {:?}", r.base_estimate.as_slice());
                    println!("  local contraction factor ‖∂T/∂x‖_K = {:.4}", r.contraction_factor);
                    println!(
                        "  λ_min(H_0) in the K_b metric = {:.4} (> 0: x̄_b minimises V_0)",
                        r.h0_min_eigenvalue
                    );
                    if let (Some(d), Some(mg)) = (r.stability_determinant, r.stability_margin) {
                        println!(
                            "  stability: det(de/dθ) = {d:.4e}, smallest singular value {mg:.4e}"
                        );
                    }
                    if let Some(k) = r.iterations_for(1e-6, r.contraction_factor) {
                        println!("  iterations for 1e-6 √J (local factor): {k}");
                    }
                }
            }
        }
        println!(
            "{}",
            if ok {
                "assumptions hold on the samples"
            } else {
                "ASSUMPTIONS FAIL: the estimate may not contract"
            }
        );
    }
    if ok {
        Ok(())
    } else {
        Err(Failure::run(format!(
            "assumption {} fails (α_g = {:.4}, α_c = {:.4})",
            if report.assumption1 { "2" } else { "1" },
            report.alpha_g,
            report.alpha_c
        )))
    }
}

fn yes(b: bool) -> &'static str {
    if b {
        "holds"
    } else {
        "FAILS"
    }
}
