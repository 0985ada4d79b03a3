//! `flexbase identify`: find the base's `K_b` (and `D_b`) from measurements.
//!
//! - `identify synth MODEL --out LOG.csv …`: a synthetic static log from a plant whose
//!   `K_b` the identifier is not told (`--perturb SEED` or `--plant-overlay FILE`), with
//!   sensor noise; the plant's truth goes to `LOG.plant.toml`.
//! - `identify fit MODEL --log LOG.csv --out DIR …`: fits `K_b`; writes `identify.json`,
//!   `identify.md`, `identify.overlay.toml` (an overlay with the identified `[base]`,
//!   ready for `--overlay`) and figures of measured against predicted per posture.
//!
//! Bad data (too few postures, NaN cells, a rank-deficient design, unidentifiable
//! directions, a fitted `K_b` that is not positive definite) exits 2 with the library's
//! message; nothing is written then.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use flexbase::identify::base_fit::{self, BaseFitSettings};
use flexbase::identify::free_decay::{self, DecayFit, DecaySettings};
use flexbase::identify::log::{self, StaticLog};
use flexbase::identify::parameters::{StiffnessParameters, StiffnessStructure};
use flexbase::identify::synth::{self, PostureSampling};
use flexbase::identify::tool_fit::{self, ToolFitSettings};
use flexbase::identify::{StaticPosture, StiffnessFit};
use flexbase::{io, Model};
use nalgebra::{DMatrix, DVector};
use serde_json::json;

use crate::failure::{Failure, InputContext};
use crate::figures::{self, Series};
use crate::model_arg::ModelArgs;
use crate::simulate::write_json;

/// Arguments of `flexbase identify`.
#[derive(clap::Args, Debug)]
pub struct IdentifyArgs {
    #[command(subcommand)]
    command: IdentifyCommand,
}

#[derive(clap::Subcommand, Debug)]
enum IdentifyCommand {
    /// Fit K_b to a static log; write identify.json, identify.md, identify.overlay.toml
    /// and figures.
    Fit(FitArgs),
    /// Write a synthetic static log from a plant the fit is not told.
    Synth(SynthArgs),
    /// Propose N postures (D-optimal over random candidates within the joint limits, away
    /// from singularities) for the chosen measurement; write them as a CSV to fill in.
    Plan(PlanArgs),
}

#[derive(clap::Args, Debug)]
struct PlanArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The plan to write (CSV: `theta_<joint>` and wrench columns, one row per posture).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// The measurement the postures are for.
    #[arg(long, value_enum, default_value = "base")]
    measure: Measure,
    /// Postures to propose.
    #[arg(long, default_value_t = 20, value_name = "N")]
    postures: usize,
    /// Random candidates to choose from.
    #[arg(long, default_value_t = 300, value_name = "N")]
    candidates: usize,
    /// Seed of the candidates.
    #[arg(long, default_value_t = 1, value_name = "SEED")]
    seed: u64,
    /// Sensor noise (m, rad), one standard deviation per coordinate.
    #[arg(long, default_value_t = 1e-4, value_name = "SIGMA")]
    noise: f64,
    /// Tool measurement: the orientation is measured too.
    #[arg(long)]
    rotation: bool,
    /// The estimated K_b: `full` or `diagonal`.
    #[arg(long, default_value = "full", value_name = "full|diagonal")]
    structure: String,
    /// Base joints held at the model's stiffness, comma-separated.
    #[arg(long, value_name = "J1,J2,…")]
    fix: Option<String>,
    /// Known vertical pulls at the tool (N), in turn over the candidates.
    #[arg(long, value_name = "F1,F2,…")]
    vertical_forces: Option<String>,
}

/// Which measurement a static log's fit uses.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum Measure {
    /// The base deflection (`base_<joint>` columns): linear least squares.
    Base,
    /// The tool pose (`tool_*` columns): Levenberg–Marquardt through the equilibrium.
    Tool,
}

impl Measure {
    fn name(self) -> &'static str {
        match self {
            Measure::Base => "base",
            Measure::Tool => "tool",
        }
    }
}

#[derive(clap::Args, Debug)]
struct FitArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The static log (CSV, `name [unit]` header; schema in docs/identify.md).
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The measurement to fit (default: `base` if the log has base columns, else `tool`).
    #[arg(long, value_enum)]
    measure: Option<Measure>,
    /// The estimated K_b: `full` (couplings too) or `diagonal`.
    #[arg(long, default_value = "full", value_name = "full|diagonal")]
    structure: String,
    /// Base joints held at the model's stiffness (their rows and columns), comma-separated.
    #[arg(long, value_name = "J1,J2,…")]
    fix: Option<String>,
    /// Base joints whose sensor zero is unknown (base measurement), comma-separated.
    #[arg(long, value_name = "J1,J2,…")]
    offsets: Option<String>,
    /// Sensor noise, one standard deviation: base measurement, one value or one per base
    /// joint (m, rad); tool measurement, the position noise (m). Default 1e-4.
    #[arg(long, value_name = "SIGMA[,…]")]
    noise: Option<String>,
    /// Tool measurement: the rotation noise (rad), default 1e-4.
    #[arg(long, value_name = "SIGMA")]
    rotation_noise: Option<f64>,
    /// Tool measurement: fit an unknown constant position offset of the tracker.
    #[arg(long)]
    tracker_offset: bool,
    /// Largest relative standard deviation of a reported stiffness direction.
    #[arg(long, default_value_t = flexbase::identify::uncertainty::DEFAULT_MAX_RELATIVE_STD, value_name = "R")]
    max_relative_std: f64,
    /// A ring-down log (CSV: `time`, `base_<joint>`, `theta_<joint>`): fit D_b (with the
    /// identified K_b) and check K_b against the modes.
    #[arg(long, value_name = "FILE")]
    decay: Option<PathBuf>,
    /// Ring-down sensor noise, one value or one per base joint (m, rad); default 1e-4.
    #[arg(long, value_name = "SIGMA[,…]")]
    decay_noise: Option<String>,
    /// What the uncertainty costs at the tool: run this scenario (built-in name or
    /// `.toml`, on the same model) with plants drawn from the fit's covariance and the
    /// controller given the identified K_b; report the final e_t.
    #[arg(long, value_name = "SCENARIO")]
    scenario: Option<String>,
    /// Draws for `--scenario`.
    #[arg(long, default_value_t = 20, value_name = "N")]
    samples: usize,
}

#[derive(clap::Args, Debug)]
struct SynthArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The log to write (CSV); the plant's base goes to `<stem>.plant.toml` beside it.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// What the log measures.
    #[arg(long, value_enum, default_value = "base")]
    measure: Measure,
    /// Number of postures.
    #[arg(long, default_value_t = 20, value_name = "N")]
    postures: usize,
    /// Seed of the postures and the noise.
    #[arg(long, default_value_t = 1, value_name = "SEED")]
    seed: u64,
    /// The plant's K_b: the model's, each diagonal entry off by 10–40 % and couplings
    /// up to `--coupling`, drawn from this seed.
    #[arg(long, value_name = "SEED", conflicts_with = "plant_overlay")]
    perturb: Option<u64>,
    /// Largest off-diagonal coupling c of `--perturb` (K_ij = c·sqrt(K_ii K_jj)).
    #[arg(long, default_value_t = 0.2, value_name = "C")]
    coupling: f64,
    /// The plant's base from an overlay file (its `[base]`), instead of `--perturb`.
    #[arg(long, value_name = "FILE")]
    plant_overlay: Option<PathBuf>,
    /// Sensor noise (m and rad; one standard deviation per coordinate).
    #[arg(long, default_value_t = 1e-4, value_name = "SIGMA")]
    noise: f64,
    /// Tool measurement: include the tool orientation.
    #[arg(long)]
    rotation: bool,
    /// Base measurement: a sensor zero offset, `JOINT=VALUE` (m, rad); repeatable.
    #[arg(long, value_name = "JOINT=VALUE")]
    offset: Vec<String>,
    /// Known vertical pulls at the tool (N, downwards), used in turn over the postures.
    #[arg(long, value_name = "F1,F2,…")]
    vertical_forces: Option<String>,
    /// Also write a ring-down log `<stem>.decay.csv` at these arm angles (rad, m;
    /// comma-separated), the base pushed to the rates `--push`.
    #[arg(long, value_name = "T1,T2,…", allow_hyphen_values = true)]
    decay_theta: Option<String>,
    /// The push of the ring-down: base rates (m/s, rad/s), one per base joint.
    #[arg(long, value_name = "V1,V2,…", allow_hyphen_values = true)]
    push: Option<String>,
    /// The plant's D_b as the model's times this factor (ring-down).
    #[arg(long, default_value_t = 1.0, value_name = "F")]
    damping_scale: f64,
}

/// Runs `flexbase identify`.
pub fn run(args: &IdentifyArgs) -> Result<(), Failure> {
    match &args.command {
        IdentifyCommand::Fit(a) => fit(a),
        IdentifyCommand::Synth(a) => synth_log(a),
        IdentifyCommand::Plan(a) => plan(a),
    }
}

/// Base joint indices of a comma-separated list of names, for `flag`.
fn base_joints(model: &Model, flag: &str, text: Option<&str>) -> Result<Vec<usize>, Failure> {
    let Some(text) = text else { return Ok(Vec::new()) };
    let m = model.base_dof();
    text.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|name| {
            let name = name.trim();
            match model.joint_index(name) {
                Some(j) if j < m => Ok(j),
                _ => Err(Failure::input(format!(
                    "{flag}: `{name}` is not a base joint (base joints: {})",
                    model.joints()[..m]
                        .iter()
                        .map(|j| j.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))),
            }
        })
        .collect()
}

fn numbers(flag: &str, text: &str) -> Result<Vec<f64>, Failure> {
    text.split(',')
        .map(|s| {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| Failure::input(format!("{flag}: `{}` is not a number", s.trim())))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(Failure::input(format!("{flag}: {v} is not finite")))
            }
        })
        .collect()
}

fn read(path: &Path, what: &str) -> Result<String, Failure> {
    std::fs::read_to_string(path)
        .input_context(|| format!("cannot read {what} `{}`", path.display()))
}

fn write(path: &Path, text: &str) -> Result<(), Failure> {
    std::fs::write(path, text)
        .map_err(|e| Failure::run(format!("cannot write `{}`: {e}", path.display())))
}

fn fit(args: &FitArgs) -> Result<(), Failure> {
    let model = args.model.load()?;
    let text = read(&args.log, "log")?;
    let log = log::parse_static_log(&model, &text)
        .input_context(|| format!("log `{}`", args.log.display()))?;
    let measure = match args.measure {
        Some(m) => m,
        None if log.base.is_some() => Measure::Base,
        None => Measure::Tool,
    };
    let structure = StiffnessStructure::from_name(&args.structure).ok_or_else(|| {
        Failure::input(format!("--structure: `{}`, expected `full` or `diagonal`", args.structure))
    })?;
    let fixed = base_joints(&model, "--fix", args.fix.as_deref())?;
    let offsets = base_joints(&model, "--offsets", args.offsets.as_deref())?;
    let params = StiffnessParameters::new(&model, structure, &fixed);
    if params.is_empty() {
        return Err(Failure::input("--fix: every base joint is fixed; nothing to identify"));
    }
    let m = model.base_dof();
    let noise = match &args.noise {
        None => vec![1e-4],
        Some(t) => numbers("--noise", t)?,
    };
    let result = match measure {
        Measure::Base => {
            let Some(measured) = &log.base else {
                return Err(Failure::input(format!(
                    "--measure base: the log `{}` has no `base_<joint>` columns",
                    args.log.display()
                )));
            };
            let noise = flexbase::identify::per_base_joint(noise, m)
                .map_err(|e| Failure::input(format!("--noise: {e}")))?;
            let settings = BaseFitSettings {
                noise,
                offsets: offsets.clone(),
                max_relative_std: args.max_relative_std,
                ..Default::default()
            };
            base_fit::fit(&model, &params, &log.postures, measured, &settings)
        }
        Measure::Tool => {
            let Some(measured) = &log.tool else {
                return Err(Failure::input(format!(
                    "--measure tool: the log `{}` has no `tool_x, tool_y, tool_z` columns",
                    args.log.display()
                )));
            };
            if !offsets.is_empty() {
                return Err(Failure::input(
                    "--offsets applies to the base measurement; use --tracker-offset for the tool",
                ));
            }
            if noise.len() != 1 {
                return Err(Failure::input(
                    "--noise: the tool measurement takes one position noise (m)",
                ));
            }
            let settings = ToolFitSettings {
                position_noise: noise[0],
                rotation_noise: args.rotation_noise.unwrap_or(1e-4),
                tracker_offset: args.tracker_offset,
                max_relative_std: args.max_relative_std,
                ..Default::default()
            };
            tool_fit::fit(&model, &params, &log.postures, measured, &settings)
        }
    };
    let fit = result.input_context(|| format!("identifying K_b from `{}`", args.log.display()))?;
    let decay = match &args.decay {
        None => None,
        Some(path) => Some(decay_fit(args, &model, &fit, structure, &fixed, path)?),
    };
    std::fs::create_dir_all(&args.out)
        .map_err(|e| Failure::input(format!("cannot create `{}`: {e}", args.out.display())))?;
    let mut report = json_report(&model, &params, measure, &fit, &args.log);
    let mut md = markdown_report(&model, &params, measure, &fit, &args.log);
    let damping = match &decay {
        None => model.base_damping().clone(),
        Some((d, path, time)) => {
            report["damping"] = json!(matrix_rows(&d.damping));
            report["damping_source"] = json!(format!("ring-down `{}`", path.display()));
            report["decay"] = json!({
                "log": path.display().to_string(),
                "estimates": d.estimates,
                "stiffness": matrix_rows(&d.stiffness),
                "equilibrium": d.equilibrium.as_slice(),
                "modes": d.modes,
                "reduced_chi2": d.covariance.reduced_chi2,
                "residual_rms": d.residual_rms,
                "iterations": d.iterations,
            });
            let _ = writeln!(md, "\n## Ring-down `{}`\n", path.display());
            let _ = writeln!(
                md,
                "Reduced χ² {:.3}. Modes at the posture:\n",
                d.covariance.reduced_chi2
            );
            for mo in &d.modes {
                let _ = writeln!(
                    md,
                    "- {:.3} Hz, damping ratio {:.3}",
                    mo.frequency_hz, mo.damping_ratio
                );
            }
            let _ = writeln!(
                md,
                "\n| quantity | estimate | std | 95 % interval | unit |\n|---|---|---|---|---|"
            );
            for e in &d.estimates {
                let _ = writeln!(
                    md,
                    "| `{}` | {:.6e} | {:.2e} | {:.6e} … {:.6e} | {} |",
                    e.name, e.value, e.std, e.lower_95, e.upper_95, e.unit
                );
            }
            let _ = writeln!(md, "\nThe `K` entries of the ring-down are a check of the static fit (M_bb ω²); the overlay keeps the static K_b and takes D_b from here.");
            ring_down_figure(&args.out, &model, time, d)?;
            d.damping.clone()
        }
    };
    if let Some(name) = &args.scenario {
        let mut loaded = crate::scenario_arg::load(name)?;
        crate::scenario_arg::resolve_initial(&mut loaded.scenario, loaded.dir.as_deref(), 0)?;
        let sc = &loaded.scenario;
        if sc.plant.base_dof() != m || sc.plant.arm_dof() != model.arm_dof() {
            return Err(Failure::input(format!(
                "--scenario `{name}`: its model has {} base and {} arm DoF, the fit's {m} and {}",
                sc.plant.base_dof(),
                sc.plant.arm_dof(),
                model.arm_dof()
            )));
        }
        let cost = flexbase::identify::tool_cost::sampled_tool_error(
            sc,
            &params,
            &fit.stiffness,
            &fit.stiffness_covariance(),
            args.samples,
            1,
        )
        .map_err(|e| Failure::Run(anyhow::Error::new(e).context(format!("running `{name}`"))))?;
        report["tool_cost"] = json!({
            "scenario": name,
            "samples": args.samples,
            "e_t_at_estimate": cost.at_estimate,
            "e_t_mean": cost.mean,
            "e_t_p95": cost.p95,
            "e_t_draws": cost.draws,
        });
        let _ = writeln!(
            md,
            "\n## What it costs at the tool\n\n`{name}` with the controller given the identified K_b and {} plants drawn from the fit's covariance: final e_t {:.2e} m on average, {:.2e} m at the 95th percentile ({:.2e} m if the plant were exactly the estimate).",
            args.samples, cost.mean, cost.p95, cost.at_estimate
        );
        println!(
            "  tool cost on `{name}`: e_t mean {:.2e} m, 95th percentile {:.2e} m over {} draws",
            cost.mean, cost.p95, args.samples
        );
    }
    write_json(&args.out.join("identify.json"), &report)?;
    write(&args.out.join("identify.md"), &md)?;
    write(
        &args.out.join("identify.overlay.toml"),
        &overlay_fragment(&model, &fit.stiffness, &damping, &args.log),
    )?;
    posture_figures(&args.out, &model, measure, &fit)?;
    println!(
        "identified K_b from {} postures ({} measurement): {} entries, whitened residual rms {:.3}; wrote {}",
        log.postures.len(),
        measure.name(),
        fit.parameters.len(),
        fit.residual_rms,
        args.out.display()
    );
    for e in &fit.parameters {
        println!(
            "  {} = {:.6e} ± {:.2e} {} (95 %: {:.6e} … {:.6e})",
            e.name, e.value, e.std, e.unit, e.lower_95, e.upper_95
        );
    }
    Ok(())
}

/// The ring-down fit at the identified K_b: the fit, the log's path and its times.
fn decay_fit(
    args: &FitArgs,
    model: &Model,
    fit: &StiffnessFit,
    structure: StiffnessStructure,
    fixed: &[usize],
    path: &Path,
) -> Result<(DecayFit, PathBuf, Vec<f64>), Failure> {
    let m = model.base_dof();
    let text = read(path, "ring-down log")?;
    let log = log::parse_decay_log(model, &text)
        .input_context(|| format!("ring-down log `{}`", path.display()))?;
    let Some(theta) = &log.theta else {
        return Err(Failure::input(format!(
            "ring-down log `{}`: needs the posture's `theta_<joint>` columns",
            path.display()
        )));
    };
    let noise = match &args.decay_noise {
        None => vec![1e-4; m],
        Some(t) => flexbase::identify::per_base_joint(numbers("--decay-noise", t)?, m)
            .map_err(|e| Failure::input(format!("--decay-noise: {e}")))?,
    };
    let told = model
        .with_base(fit.stiffness.clone(), model.base_damping().clone())
        .input_context(|| "the identified K_b")?;
    let dp = StiffnessParameters::damping(&told, structure, fixed);
    let kp = StiffnessParameters::new(&told, structure, fixed);
    let dt = (log.time[log.time.len() - 1] - log.time[0]) / (log.time.len() - 1) as f64;
    let settings = DecaySettings { noise, ..Default::default() };
    let d = free_decay::fit(&told, theta, dt, &log.base, &dp, &kp, &settings)
        .input_context(|| format!("fitting the ring-down `{}`", path.display()))?;
    Ok((d, path.to_path_buf(), log.time))
}

/// The ring-down, measured (dashed) and fitted (solid), per base joint.
fn ring_down_figure(out: &Path, model: &Model, time: &[f64], d: &DecayFit) -> Result<(), Failure> {
    let m = model.base_dof();
    for j in 0..m {
        let joint = &model.joints()[j];
        let unit = flexbase::identify::parameters::coordinate_unit(joint.kind);
        let predicted: Vec<f64> = d.predicted.iter().map(|y| y[j]).collect();
        let measured = d.measured.iter().map(|y| y[j]).collect::<Vec<f64>>();
        figures::line_plot(
            &out.join(format!("ring_down_{}", joint.name)),
            &format!("{}: ring-down of {}", model.name(), joint.name),
            "the measured base deflection (dashed) and the fitted linearised response (solid)",
            "time [s]",
            &format!("{} [{unit}]", joint.name),
            &[
                Series { label: "measured".into(), x: time, y: &measured, dashed: true },
                Series { label: "fitted".into(), x: time, y: &predicted, dashed: false },
            ],
            false,
        )
        .map_err(|e| Failure::Run(e.context("writing the ring-down figure")))?;
    }
    Ok(())
}

/// A matrix as JSON rows.
pub(crate) fn matrix_rows(k: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..k.nrows()).map(|i| k.row(i).iter().copied().collect()).collect()
}

fn json_report(
    model: &Model,
    params: &StiffnessParameters,
    measure: Measure,
    fit: &StiffnessFit,
    log: &Path,
) -> serde_json::Value {
    let postures: Vec<_> = (0..fit.measured.len())
        .map(|i| {
            json!({
                "index": i,
                "measured": fit.measured[i].as_slice(),
                "predicted": fit.predicted[i].as_slice(),
                "base_deflection": fit.deflection[i].as_slice(),
            })
        })
        .collect();
    json!({
        "model": model.name(),
        "log": log.display().to_string(),
        "measurement": measure.name(),
        "base_joints": params.joint_names(),
        "stiffness": matrix_rows(&fit.stiffness),
        "damping": matrix_rows(model.base_damping()),
        "damping_source": "model (not identified: no ring-down given)",
        "parameters": fit.parameters,
        "offsets": fit.offsets,
        "covariance": matrix_rows(&fit.covariance.matrix),
        "reduced_chi2": fit.covariance.reduced_chi2,
        "dof": fit.covariance.dof,
        "t_factor_95": fit.covariance.t_factor,
        "residual_rms": fit.residual_rms,
        "iterations": fit.iterations,
        "postures": postures,
    })
}

fn markdown_report(
    model: &Model,
    params: &StiffnessParameters,
    measure: Measure,
    fit: &StiffnessFit,
    log: &Path,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Base identification: {}\n", model.name());
    let _ = writeln!(
        s,
        "Log `{}`, {} postures, measurement: {}. Reduced χ² {:.3} over {} degrees of freedom (≈ 1 when the stated sensor noise is right; the intervals are scaled by it), t factor {:.3}.\n",
        log.display(),
        fit.measured.len(),
        match measure {
            Measure::Base => "base deflection (weighted linear least squares)",
            Measure::Tool => "tool pose (Levenberg–Marquardt through the static equilibrium)",
        },
        fit.covariance.reduced_chi2,
        fit.covariance.dof,
        fit.covariance.t_factor
    );
    let _ =
        writeln!(s, "| quantity | estimate | std | 95 % interval | unit |\n|---|---|---|---|---|");
    for e in fit.parameters.iter().chain(&fit.offsets) {
        let _ = writeln!(
            s,
            "| `{}` | {:.6e} | {:.2e} | {:.6e} … {:.6e} | {} |",
            e.name, e.value, e.std, e.lower_95, e.upper_95, e.unit
        );
    }
    let _ = writeln!(s, "\nIdentified K_b (rows; joints {}):\n", params.joint_names().join(", "));
    for row in matrix_rows(&fit.stiffness) {
        let _ = writeln!(
            s,
            "    {}",
            row.iter().map(|v| format!("{v:.6e}")).collect::<Vec<_>>().join("  ")
        );
    }
    let _ = writeln!(s, "\nNominal K_b (the model's):\n");
    for row in matrix_rows(params.nominal()) {
        let _ = writeln!(
            s,
            "    {}",
            row.iter().map(|v| format!("{v:.6e}")).collect::<Vec<_>>().join("  ")
        );
    }
    let _ = writeln!(
        s,
        "\nD_b is the model's (no ring-down was fitted). Entries not listed above were held at the model's values. Use `identify.overlay.toml` as `--overlay`."
    );
    s
}

/// An overlay with the model's gravity and tool frame and the identified `[base]`: ready
/// for `--overlay` with the same MODEL (a URDF's own `[[frames]]` from its old overlay
/// are not carried over).
fn overlay_fragment(model: &Model, k: &DMatrix<f64>, d: &DMatrix<f64>, log: &Path) -> String {
    let m = model.base_dof();
    let rows = |a: &DMatrix<f64>| {
        let r: Vec<String> = (0..m)
            .map(|i| {
                format!(
                    "[{}]",
                    a.row(i).iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(", ")
                )
            })
            .collect();
        format!("[{}]", r.join(", "))
    };
    let g = model.gravity();
    let mut s =
        format!("# Identified by `flexbase identify fit` from `{}`. Units SI.\n", log.display());
    let _ = writeln!(s, "gravity = [{:?}, {:?}, {:?}]", g.x, g.y, g.z);
    if let Some(f) = model.tool_frame() {
        let _ = writeln!(s, "tool_frame = \"{}\"", model.frames()[f].name);
    }
    let _ = writeln!(s, "\n[base]");
    let names: Vec<String> =
        model.joints()[..m].iter().map(|j| format!("\"{}\"", j.name)).collect();
    let _ = writeln!(s, "joints = [{}]", names.join(", "));
    let _ = writeln!(s, "# K_b (rows): N/m, N·m/rad, N/rad between the two kinds");
    let _ = writeln!(s, "stiffness = {}", rows(k));
    let _ = writeln!(s, "# D_b (rows): N·s/m, N·m·s/rad");
    let _ = writeln!(s, "damping = {}", rows(d));
    s
}

/// One figure: its file stem, the (component, label) pairs drawn, the unit.
type FigureGroup = (String, Vec<(usize, String)>, &'static str);

/// Measured (dashed) against predicted (solid) per posture: one figure per base joint, or
/// the tool position (and rotation vector).
fn posture_figures(
    out: &Path,
    model: &Model,
    measure: Measure,
    fit: &StiffnessFit,
) -> Result<(), Failure> {
    let n = fit.measured.len();
    let index: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let column = |v: &[DVector<f64>], c: usize| -> Vec<f64> { v.iter().map(|x| x[c]).collect() };
    let fig = |e: anyhow::Error| Failure::Run(e.context("writing figures"));
    let groups: Vec<FigureGroup> = match measure {
        Measure::Base => model.joints()[..model.base_dof()]
            .iter()
            .enumerate()
            .map(|(j, joint)| {
                let unit = flexbase::identify::parameters::coordinate_unit(joint.kind);
                (
                    format!("measured_vs_predicted_{}", joint.name),
                    vec![(j, joint.name.clone())],
                    unit,
                )
            })
            .collect(),
        Measure::Tool => {
            let mut g = vec![(
                "measured_vs_predicted_position".to_string(),
                vec![(0, "x".into()), (1, "y".into()), (2, "z".into())],
                "m",
            )];
            if fit.measured.first().is_some_and(|y| y.len() == 6) {
                g.push((
                    "measured_vs_predicted_rotation".into(),
                    vec![(3, "rx".into()), (4, "ry".into()), (5, "rz".into())],
                    "rad",
                ));
            }
            g
        }
    };
    for (stem, comps, unit) in groups {
        let data: Vec<(String, Vec<f64>, Vec<f64>)> = comps
            .iter()
            .map(|(c, name)| (name.clone(), column(&fit.measured, *c), column(&fit.predicted, *c)))
            .collect();
        let mut series = Vec::new();
        for (name, measured, predicted) in &data {
            series.push(Series {
                label: format!("{name} measured"),
                x: &index,
                y: measured,
                dashed: true,
            });
            series.push(Series {
                label: format!("{name} predicted"),
                x: &index,
                y: predicted,
                dashed: false,
            });
        }
        figures::line_plot(
            &out.join(&stem),
            &format!("{}: measured vs predicted", model.name()),
            "per posture: the measurement (dashed) and the identified model's static equilibrium (solid)",
            "posture",
            &format!("[{unit}]"),
            &series,
            false,
        )
        .map_err(fig)?;
    }
    Ok(())
}

fn synth_log(args: &SynthArgs) -> Result<(), Failure> {
    let model = args.model.load()?;
    let m = model.base_dof();
    if args.postures == 0 {
        return Err(Failure::input("--postures: must be at least 1"));
    }
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        return Err(Failure::input(format!(
            "--noise: {} must be finite and non-negative",
            args.noise
        )));
    }
    let plant = match (&args.plant_overlay, args.perturb) {
        (Some(path), _) => {
            let text = read(path, "plant overlay")?;
            let mut spec = flexbase::ModelSpec::clone(&spec_of(&args.model)?);
            io::apply_overlay(&mut spec, &text)
                .input_context(|| format!("plant overlay `{}`", path.display()))?;
            let with =
                spec.build().input_context(|| format!("plant overlay `{}`", path.display()))?;
            model
                .with_base(with.base_stiffness().clone(), with.base_damping().clone())
                .input_context(|| format!("plant overlay `{}`", path.display()))?
        }
        (None, Some(seed)) => {
            let k = synth::perturbed_stiffness(model.base_stiffness(), seed, args.coupling);
            model.with_base(k, model.base_damping().clone()).input_context(|| "--perturb")?
        }
        (None, None) => {
            return Err(Failure::input("give the plant: --perturb SEED or --plant-overlay FILE"))
        }
    };
    let mut postures: Vec<StaticPosture> =
        synth::random_postures(&model, args.postures, args.seed, &PostureSampling::default());
    if postures.len() < args.postures {
        return Err(Failure::run(format!(
            "found only {} postures away from singularities",
            postures.len()
        )));
    }
    if let Some(text) = &args.vertical_forces {
        add_vertical_forces(&model, &mut postures, text)?;
    }
    let mut offset = DVector::zeros(m);
    for item in &args.offset {
        let Some((name, value)) = item.split_once('=') else {
            return Err(Failure::input(format!("--offset: `{item}`, expected JOINT=VALUE")));
        };
        let j = base_joints(&model, "--offset", Some(name))?[0];
        offset[j] = numbers("--offset", value)?[0];
    }
    let log = match args.measure {
        Measure::Base => {
            let y = synth::base_deflections(
                &plant,
                &postures,
                &vec![args.noise; m],
                &offset,
                args.seed ^ 0xABCD,
            )
            .map_err(|(i, e)| {
                Failure::run(format!("posture {i}: the plant has no equilibrium: {e}"))
            })?;
            StaticLog { postures, base: Some(y), tool: None }
        }
        Measure::Tool => {
            let rot = args.rotation.then_some(args.noise);
            let y = synth::tool_poses(&plant, &postures, args.noise, rot, args.seed ^ 0xABCD)
                .map_err(|(i, e)| {
                    Failure::run(format!("posture {i}: the plant has no equilibrium: {e}"))
                })?;
            StaticLog { postures, base: None, tool: Some(y) }
        }
    };
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::input(format!("cannot create `{}`: {e}", dir.display())))?;
    }
    write(&args.out, &log::write_static_log(&model, &log))?;
    let truth = args.out.with_extension("plant.toml");
    write(
        &truth,
        &overlay_fragment(&model, plant.base_stiffness(), plant.base_damping(), &args.out).replace(
            "# Identified by `flexbase identify fit` from",
            "# The synthetic plant's base (the truth the fit is not told) for",
        ),
    )?;
    println!(
        "wrote {} ({} postures) and the plant's base {}",
        args.out.display(),
        log.postures.len(),
        truth.display()
    );
    if let Some(text) = &args.decay_theta {
        let theta = DVector::from_vec(numbers("--decay-theta", text)?);
        if theta.len() != model.arm_dof() {
            return Err(Failure::input(format!(
                "--decay-theta: {} values, the arm has {}",
                theta.len(),
                model.arm_dof()
            )));
        }
        let push = match &args.push {
            Some(t) => DVector::from_vec(numbers("--push", t)?),
            None => DVector::from_element(m, 0.01),
        };
        if push.len() != m {
            return Err(Failure::input(format!("--push: {} values, the base has {m}", push.len())));
        }
        if !(args.damping_scale.is_finite() && args.damping_scale > 0.0) {
            return Err(Failure::input(format!(
                "--damping-scale: {} must be positive",
                args.damping_scale
            )));
        }
        let plant = plant
            .with_base(plant.base_stiffness().clone(), plant.base_damping() * args.damping_scale)
            .input_context(|| "--damping-scale")?;
        let (time, base) = synth::free_decay(
            &plant,
            &theta,
            &push,
            3.0,
            0.002,
            &vec![args.noise; m],
            args.seed ^ 0x5EED,
        )
        .map_err(|e| Failure::run(format!("the ring-down: {e}")))?;
        let path = args.out.with_extension("decay.csv");
        write(
            &path,
            &log::write_decay_log(&model, &log::DecayLog { time, base, theta: Some(theta) }),
        )?;
        write(
            &truth,
            &overlay_fragment(&model, plant.base_stiffness(), plant.base_damping(), &args.out)
                .replace(
                    "# Identified by `flexbase identify fit` from",
                    "# The synthetic plant's base (the truth the fit is not told) for",
                ),
        )?;
        println!("wrote the ring-down {} (3 s at 500 Hz)", path.display());
    }
    Ok(())
}

fn spec_of(args: &ModelArgs) -> Result<flexbase::ModelSpec, Failure> {
    args.spec_with_overlay()
}

/// Adds the downward pulls `text` (N) in turn to the postures' wrenches.
fn add_vertical_forces(
    model: &Model,
    postures: &mut [StaticPosture],
    text: &str,
) -> Result<(), Failure> {
    let forces = numbers("--vertical-forces", text)?;
    synth::add_vertical_pulls(model, postures, &forces);
    Ok(())
}

fn plan(args: &PlanArgs) -> Result<(), Failure> {
    use flexbase::identify::design::{self, Measurement};
    let model = args.model.load()?;
    let m = model.base_dof();
    if args.postures == 0 || args.candidates < args.postures {
        return Err(Failure::input(format!(
            "--postures {} and --candidates {}: need 1 ≤ postures ≤ candidates",
            args.postures, args.candidates
        )));
    }
    if !(args.noise.is_finite() && args.noise > 0.0) {
        return Err(Failure::input(format!("--noise: {} must be positive", args.noise)));
    }
    let structure = StiffnessStructure::from_name(&args.structure).ok_or_else(|| {
        Failure::input(format!("--structure: `{}`, expected `full` or `diagonal`", args.structure))
    })?;
    let fixed = base_joints(&model, "--fix", args.fix.as_deref())?;
    let params = StiffnessParameters::new(&model, structure, &fixed);
    let mut candidates =
        synth::random_postures(&model, args.candidates, args.seed, &PostureSampling::default());
    if let Some(text) = &args.vertical_forces {
        add_vertical_forces(&model, &mut candidates, text)?;
    }
    let measurement = match args.measure {
        Measure::Base => Measurement::Base { noise: vec![args.noise; m] },
        Measure::Tool => Measurement::Tool {
            position_noise: args.noise,
            rotation_noise: args.rotation.then_some(args.noise),
        },
    };
    let rows = design::information_rows(&model, &params, &candidates, &measurement)
        .input_context(|| "the candidates")?;
    let chosen = design::plan(&rows, args.postures).input_context(|| "the plan")?;
    let random: Vec<usize> = (0..args.postures).collect();
    let np = params.len();
    let info =
        random.iter().fold(DMatrix::zeros(np, np), |a, &i| a + rows[i].transpose() * &rows[i]);
    let random_std: Vec<f64> = match info.cholesky() {
        Some(c) => {
            let inv = c.inverse();
            (0..np).map(|k| inv[(k, k)].sqrt()).collect()
        }
        None => vec![f64::INFINITY; np],
    };
    let postures: Vec<StaticPosture> =
        chosen.chosen.iter().map(|&i| candidates[i].clone()).collect();
    let text = log::write_static_log(&model, &StaticLog { postures, base: None, tool: None });
    write(&args.out, &text)?;
    println!(
        "{} postures chosen from {} candidates for the {} measurement (noise {:e}); predicted relative standard deviation, plan vs {} random postures:",
        args.postures,
        args.candidates,
        args.measure.name(),
        args.noise,
        args.postures
    );
    for k in 0..np {
        println!("  {:<28} {:.2e}   {:.2e}", params.name(k), chosen.relative_std[k], random_std[k]);
    }
    println!("wrote {} (add the measurement columns, then `identify fit`)", args.out.display());
    Ok(())
}
