//! `flexbase sweep SCENARIO --set KEY=V1,V2,… [--set …] [--sample KEY=DIST … --samples N
//! --seed S] [--shard i/n] --out DIR [--threads N]`: the scenario over the Cartesian
//! product of the values (times N sampled platforms), run in parallel; writes
//! `sweep.csv`, `sweep.json` and a figure of the steady-state error (`sweep_e_t`), and
//! for a sampled study `study.json`, `study.md` and `study_cdf` ([`crate::study`]).
//! `flexbase sweep merge DIR… --out DIR` joins shards ([`crate::study::merge`]).
//!
//! The keys are set on the scenario document and validated by the library
//! ([`flexbase::sweep`]); every point is built (and its `from_scenario` initial state
//! resolved, once per distinct prior scenario) before anything runs, so bad input exits 2
//! at once. Runs are independent and deterministic, and their results are collected in
//! grid order, so the files are byte-identical for any `--threads`. Timing goes to stdout
//! only.

use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use flexbase::controller::assumptions::{check_assumptions, SampleRegion};
use flexbase::controller::Controller;
use flexbase::sampling::{Shard, Study};
use flexbase::scenario::Scenario;
use flexbase::sweep::{self as grid, format_value, SweepAxis};
use flexbase::JointKind;
use nalgebra::DVector;
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::failure::Failure;
use crate::figures::{self, HeatMap, Series};
use crate::output::Output;
use crate::run_report;
use crate::scenario_arg;

/// Arguments of `flexbase sweep`.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// A built-in scenario (`paper_sim1`, `paper_sim2`) or a `.toml` scenario file.
    /// `merge` joins shard directories instead (`flexbase sweep merge DIR… --out DIR`).
    #[arg(value_name = "SCENARIO")]
    pub scenario: String,
    /// With `merge`: the shard directories to join.
    #[arg(value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// A dotted scenario key and its values, e.g. `plant.base_stiffness_scale=0.5,1,1.5`;
    /// vectors as `[a;b;c]`, an array element as `key[i]`. Repeat for more keys (the grid
    /// is their Cartesian product; the first key varies slowest).
    #[arg(long = "set", value_name = "KEY=V1,V2,…")]
    pub set: Vec<String>,
    /// A dotted scenario key drawn from `normal(μ, σ)`, `uniform(a, b)` or
    /// `lognormal(μ, σ)` (of ln X), e.g. `plant.base_stiffness_scale=uniform(0.8, 1.2)`.
    /// Repeat for more keys; each grid point runs the same `--samples` platforms. A matrix
    /// key takes `identify(PATH)`: the multivariate normal of an `identify.json`, e.g.
    /// `plant.base_stiffness=identify(fit/identify.json)` (docs/studies.md).
    #[arg(long = "sample", value_name = "KEY=DIST")]
    pub sample: Vec<String>,
    /// Sampled platforms (with `--sample`).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Seed of the sampled study: sample s draws from a generator seeded by (seed, s).
    #[arg(long, value_name = "S", default_value_t = 1)]
    pub seed: u64,
    /// Run only slice i of n (0-based) into `DIR/shard-i-of-n`; default from
    /// `SLURM_ARRAY_TASK_ID` (minus `SLURM_ARRAY_TASK_MIN`) / `SLURM_ARRAY_TASK_COUNT`.
    #[arg(long, value_name = "i/n")]
    pub shard: Option<String>,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Write into a non-empty DIR that holds no flexbase output.
    #[arg(long)]
    pub force: bool,
    /// Worker threads (default: the number of CPUs; at most the number of points).
    #[arg(long, value_name = "N")]
    pub threads: Option<usize>,
}

/// One grid point, built and ready to run.
struct Point {
    index: usize,
    /// The sample number (`None` in a plain grid).
    sample: Option<usize>,
    /// Swept key → its value at this point (JSON).
    parameters: serde_json::Map<String, Value>,
    scenario: Scenario,
}

/// The result of one point.
pub(crate) struct Outcome {
    /// The `runs[]` object of `sweep.json`.
    pub(crate) json: Value,
    /// Steady-state e_t (m), e_r (rad); `None` for a failed run.
    e_t: Option<f64>,
    e_r: Option<f64>,
    x_b: Vec<f64>,
    x_b_estimate: Vec<f64>,
    energy_residual_max: Option<f64>,
    controller: &'static str,
    iterations: usize,
    failed: bool,
    /// The CSV row (without its line break).
    pub(crate) csv_row: String,
}

/// Runs `flexbase sweep` (or `flexbase sweep merge`); returns the directory it wrote
/// (`--out`, or its `shard-i-of-n` for a shard).
pub fn run(args: &SweepArgs) -> Result<PathBuf, Failure> {
    if args.scenario == "merge" {
        return crate::study::merge(&args.dirs, &args.out, args.force).map(|()| args.out.clone());
    }
    if let Some(extra) = args.dirs.first() {
        return Err(Failure::input(format!(
            "unexpected argument `{}` after the scenario (only `sweep merge` takes directories)",
            extra.display()
        )));
    }
    let threads = match args.threads {
        Some(0) => return Err(Failure::input("--threads: must be at least 1, got 0")),
        Some(n) => n,
        None => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
    };
    let shard = shard_arg(args.shard.as_deref())?;
    let (text, dir, label) = scenario_arg::read(&args.scenario)?;
    let axes = args
        .set
        .iter()
        .map(|a| SweepAxis::parse(a).map_err(|e| Failure::input(format!("--set {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let (sampled, matrix) = crate::study::parse_samples(&args.sample, "--sample")?;
    if args.sample.is_empty() && args.samples.is_some() {
        return Err(Failure::input("--samples needs at least one --sample KEY=DIST"));
    }
    if !args.sample.is_empty() && args.samples.is_none() {
        return Err(Failure::input("--sample needs --samples N"));
    }
    let samples = args.samples.unwrap_or(1);
    let study = Study::with_matrix(&text, axes, sampled, matrix, samples, args.seed)
        .map_err(|e| Failure::input(format!("{label}: {e}")))?;
    let total = study.len();
    let range = shard.range(total);
    if range.len() > flexbase::sampling::MAX_STUDY_POINTS {
        return Err(Failure::input(format!(
            "--samples {samples} × {} grid points = {total} runs{}; one process runs at most {} \
             (each is built before the first starts): split it with --shard i/n (n ≥ {})",
            study.grid_len(),
            if shard.count > 1 {
                format!(", {} in this shard", range.len())
            } else {
                String::new()
            },
            flexbase::sampling::MAX_STUDY_POINTS,
            total.div_ceil(flexbase::sampling::MAX_STUDY_POINTS),
        )));
    }
    let points = build_points(&study, range.clone(), dir.as_deref())?;
    let sampled_plant_stiffness = study.matrix().filter(|m| m.key() == "plant.base_stiffness");
    if let (Some(m), Some(p)) = (sampled_plant_stiffness, points.first()) {
        // Only a K̂ of the controller's own shape can be compared (another key, e.g. a
        // sampled `controller.stiffness`, has another shape).
        let told = p.scenario.controller.model().base_stiffness();
        let comparable = told.shape() == m.mean().shape();
        let gap = if comparable {
            (told - m.mean()).abs().max() / m.mean().abs().max().max(f64::MIN_POSITIVE)
        } else {
            0.0
        };
        if gap > 1e-9 {
            eprintln!(
                "flexbase: note: the controller's K_b differs from the K̂ of `{}` by {:.1} % \
                 (largest entry); plants are drawn around K̂, the controller keeps the \
                 scenario's model (give it the identified overlay to study the identified \
                 controller)",
                m.source(),
                100.0 * gap
            );
        }
    }
    // More threads than points only cost their start-up.
    let threads = threads.min(points.len()).max(1);
    let (name, joints) = first_point(dir.as_deref(), &study)?;
    let out = output_dir(&args.out, shard);
    let output = Output::prepare(&out, args.force)?;
    let header = csv_header(&study, &joints);

    let count = points.len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure::run(format!("cannot start {threads} threads: {e}")))?;
    let bar = run_report::progress_bar(&format!("sweep {name}"), count as u64);
    let start = Instant::now();
    let check = study.is_sampled();
    let outcomes: Vec<Outcome> = pool.install(|| {
        points
            .into_par_iter()
            .map(|p| {
                let outcome = run_point(&name, &study, p, check);
                bar.inc(1);
                outcome
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall_time = start.elapsed().as_secs_f64();

    let rows: Vec<&str> = outcomes.iter().map(|o| o.csv_row.as_str()).collect();
    let runs: Vec<Value> = outcomes.iter().map(|o| o.json.clone()).collect();
    let mut doc = sweep_doc(&name, &study, args, &text, runs);
    if shard.count > 1 {
        doc["shard"] = json!({
            "index": shard.index, "count": shard.count, "total": total,
            "start": range.start, "end": range.end,
        });
    }
    crate::study::write_outputs(output.staging(), &study, &header, &rows, &doc)?;
    output.commit("sweep.json")?;

    if !study.is_sampled() {
        for (o, i) in outcomes.iter().zip(range.clone()) {
            let at = describe(&study.grid_assignments(i));
            match (o.e_t, o.e_r) {
                (Some(e_t), Some(e_r)) if !o.failed => {
                    println!("{at}: e_t = {e_t:.3e} m, e_r = {e_r:.3e} rad")
                }
                _ => println!("{at}: failed"),
            }
        }
    }
    let failed = outcomes.iter().filter(|o| o.failed).count();
    println!(
        "{name}: {count} runs on {threads} thread{} in {wall_time:.2} s; wrote {}",
        if threads == 1 { "" } else { "s" },
        out.display()
    );
    if failed > 0 {
        return Err(Failure::run(format!(
            "{failed} of {count} runs failed (status and error in {})",
            out.join("sweep.json").display()
        )));
    }
    Ok(out)
}

/// The directory a run with `--out out` writes: `out` itself, or `out/shard-i-of-n` for
/// shard i of n > 1.
fn output_dir(out: &std::path::Path, shard: Shard) -> PathBuf {
    if shard.count > 1 {
        out.join(format!("shard-{}-of-{}", shard.index, shard.count))
    } else {
        out.to_path_buf()
    }
}

/// `--shard i/n`, else the Slurm array's task (`SLURM_ARRAY_TASK_ID` minus
/// `SLURM_ARRAY_TASK_MIN` of `SLURM_ARRAY_TASK_COUNT`), else the whole study.
fn shard_arg(flag: Option<&str>) -> Result<Shard, Failure> {
    if let Some(text) = flag {
        return Shard::parse(text).map_err(|e| Failure::input(format!("--shard {e}")));
    }
    let var = |name: &str| std::env::var(name).ok();
    let (Some(id), Some(count)) = (var("SLURM_ARRAY_TASK_ID"), var("SLURM_ARRAY_TASK_COUNT"))
    else {
        return Ok(Shard::WHOLE);
    };
    let number = |name: &str, text: &str| {
        text.trim()
            .parse::<usize>()
            .map_err(|_| Failure::input(format!("{name}=`{text}` is not a non-negative integer")))
    };
    let min = match var("SLURM_ARRAY_TASK_MIN") {
        Some(m) => number("SLURM_ARRAY_TASK_MIN", &m)?,
        None => 0,
    };
    let id = number("SLURM_ARRAY_TASK_ID", &id)?;
    let count = number("SLURM_ARRAY_TASK_COUNT", &count)?;
    let index = id.checked_sub(min).ok_or_else(|| {
        Failure::input(format!("SLURM_ARRAY_TASK_ID={id} is below SLURM_ARRAY_TASK_MIN={min}"))
    })?;
    Shard::new(index, count).map_err(|e| {
        Failure::input(format!("the Slurm array (SLURM_ARRAY_TASK_ID={id}, COUNT={count}): {e}"))
    })
}

/// A base joint's name and the unit of its coordinate (`m` or `rad`).
type BaseJoint = (String, &'static str);

/// The scenario name and the elastic base's joints (name, unit) of the study's first
/// point (the same for every shard).
fn first_point(
    dir: Option<&std::path::Path>,
    study: &Study,
) -> Result<(String, Vec<BaseJoint>), Failure> {
    let spec = study.spec(0).map_err(|e| Failure::input(format!("--set {e}")))?;
    let scenario = scenario_arg::build(&spec, dir)?;
    let plant = &scenario.plant;
    let joints = plant.joints()[..plant.base_dof()]
        .iter()
        .map(|j| (j.name.clone(), if j.kind == JointKind::Prismatic { "m" } else { "rad" }))
        .collect();
    Ok((scenario.name, joints))
}

/// The `sweep.json` document: the study's description and `runs`; `study` records how
/// it was made (merge compares it across shards).
fn sweep_doc(name: &str, study: &Study, args: &SweepArgs, text: &str, runs: Vec<Value>) -> Value {
    let values: serde_json::Map<String, Value> = study
        .axes()
        .iter()
        .map(|a| (a.key.clone(), Value::Array(a.values.iter().map(json_value).collect())))
        .collect();
    let mut doc = json!({
        "scenario": name,
        "keys": study.axes().iter().map(|a| a.key.as_str()).collect::<Vec<_>>(),
        "values": values,
        "runs": runs,
    });
    if study.is_sampled() {
        doc["sampled"] = crate::study::sampled_description(study).into();
        doc["samples"] = json!(study.samples());
        doc["seed"] = json!(study.seed());
    }
    doc["study"] = json!({
        "source": args.scenario,
        "set": args.set,
        "sample": args.sample,
        "scenario_fnv1a": format!("{:016x}", fnv1a(text.as_bytes())),
        "points": study.len(),
    });
    doc
}

/// FNV-1a (64 bit) of the scenario text: shards of different files refuse to merge.
pub(crate) fn fnv1a(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(0xcbf2_9ce4_8422_2325, |h, &b| (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3))
}

/// `key=value, key=value`.
fn describe(assignments: &[(String, String)]) -> String {
    assignments.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ")
}

/// A swept value as JSON: numbers as numbers (non-finite as their label), strings,
/// booleans, vectors as arrays.
fn json_value(value: &grid::Value) -> Value {
    match value {
        grid::Value::Integer(i) => json!(i),
        grid::Value::Float(x) if x.is_finite() => json!(x),
        grid::Value::Boolean(b) => json!(b),
        grid::Value::Array(a) => Value::Array(a.iter().map(json_value).collect()),
        other => json!(format_value(other)),
    }
}

/// Builds the points `range` (bad input exits 2 here, naming the point), resolving
/// `from_scenario` once per distinct prior scenario.
fn build_points(
    study: &Study,
    range: std::ops::Range<usize>,
    dir: Option<&std::path::Path>,
) -> Result<Vec<Point>, Failure> {
    let mut points: Vec<Point> = Vec::with_capacity(range.len());
    let mut initial: HashMap<String, (DVector<f64>, DVector<f64>)> = HashMap::new();
    let sampled = study.is_sampled();
    for index in range {
        let (_, s) = study.split(index);
        let mut parameters: serde_json::Map<String, Value> = study
            .grid_indices(index)
            .iter()
            .zip(study.axes())
            .map(|(&i, a)| (a.key.clone(), json_value(&a.values[i])))
            .collect();
        let mut assignments = study.grid_assignments(index);
        if sampled {
            for (column, x) in study.sample_columns().into_iter().zip(study.sample_values(s)) {
                parameters.insert(column.clone(), json_value(&grid::Value::Float(x)));
                assignments.push((column, x.to_string()));
            }
        }
        let at = describe(&assignments);
        let spec = study.spec(index).map_err(|e| Failure::input(format!("--set {e}")))?;
        let mut scenario = scenario_arg::build(&spec, dir).map_err(|f| match f {
            Failure::Input(e) => Failure::Input(e.context(format!("sweep point {at}"))),
            other => other,
        })?;
        if let Some(from) = scenario.from_scenario.clone() {
            match initial.get(&from) {
                Some((q, q_dot)) if q.len() == scenario.q0.len() => {
                    scenario.q0 = q.clone();
                    scenario.q_dot0 = q_dot.clone();
                    scenario.from_scenario = None;
                }
                _ => {
                    scenario_arg::resolve_initial(&mut scenario, dir, 0)?;
                    initial.insert(from, (scenario.q0.clone(), scenario.q_dot0.clone()));
                }
            }
        }
        if let Some(first) = points.first() {
            let joints = |s: &Scenario| {
                s.plant.joints()[..s.plant.base_dof()]
                    .iter()
                    .map(|j| j.name.clone())
                    .collect::<Vec<_>>()
            };
            let (a, b) = (joints(&first.scenario), joints(&scenario));
            if a != b {
                return Err(Failure::input(format!(
                    "sweep point {at}: the base joints {b:?} differ from the first point's {a:?}; \
                     a sweep must keep the model's elastic base"
                )));
            }
        }
        points.push(Point { index, sample: sampled.then_some(s), parameters, scenario });
    }
    Ok(points)
}

/// Assumptions 1 and 2 on the sampled platform: the controller's task and gains with the
/// plant's own model (true K_b, masses), sampled as `flexbase check` does (100
/// configurations per target, base box ±0.05, seed 2006). `None` when no controller
/// can be built on the plant's model.
fn plant_assumptions(scenario: &Scenario) -> Option<(bool, bool)> {
    let c = &scenario.controller;
    let on_plant =
        Controller::new(scenario.plant.clone(), c.task().clone(), c.settings().clone()).ok()?;
    let target = &scenario.inputs.target;
    let final_target: Vec<f64> =
        target.offset.iter().zip(&target.amplitude).map(|(o, a)| o + a).collect();
    let region = SampleRegion {
        samples: 100,
        base_box: vec![0.05; scenario.plant.base_dof()],
        arm_ranges: None,
        targets: vec![target.offset.clone(), final_target],
        seed: 2006,
    };
    let report = check_assumptions(&on_plant, &region);
    Some((report.assumption1, report.assumption2))
}

/// Simulates one point; a failed run becomes a row with status `failed`.
fn run_point(scenario_name: &str, study: &Study, point: Point, check: bool) -> Outcome {
    let Point { index, sample, parameters, scenario } = point;
    let assumptions = if check { plant_assumptions(&scenario) } else { None };
    let controller = scenario.controller.settings().variant.name();
    let (iterations, tolerance) =
        flexbase::sim::summary::reported_iterations(scenario.controller.settings());
    let m = scenario.plant.base_dof();
    let name = format!("{scenario_name}[{index}]");
    let mut outcome = match run_report::simulate(&name, scenario, |_, _| {}) {
        Ok(run) => {
            let mut json = run.to_json();
            if let Some(object) = json.as_object_mut() {
                // Timing differs between runs and thread counts; it goes to stdout only.
                object.remove("wall_time_s");
                object.remove("real_time_factor");
                object.insert("index".into(), json!(index));
                object.insert("parameters".into(), Value::Object(parameters));
                object.insert("status".into(), json!("ok"));
                object.insert("error".into(), Value::Null);
            }
            let (x_b, x_b_estimate) = run.final_base();
            let (e_t, e_r, energy) = (run.e_t(), run.e_r(), run.energy_residual_max());
            let finite_or_none = |x: f64| x.is_finite().then_some(x);
            Outcome {
                json,
                e_t: finite_or_none(e_t),
                e_r: finite_or_none(e_r),
                x_b,
                x_b_estimate,
                energy_residual_max: finite_or_none(energy),
                controller,
                iterations,
                failed: false,
                csv_row: String::new(),
            }
        }
        Err(failure) => Outcome {
            json: json!({
                "index": index,
                "parameters": parameters,
                "status": "failed",
                "error": format!("{:#}", failure.error()),
                "name": name,
                "controller": controller,
                "iterations": iterations,
                "tolerance": tolerance,
                "steady_state": Value::Null,
                "energy_residual_max": Value::Null,
            }),
            e_t: None,
            e_r: None,
            x_b: vec![f64::NAN; m],
            x_b_estimate: vec![f64::NAN; m],
            energy_residual_max: None,
            controller,
            iterations,
            failed: true,
            csv_row: String::new(),
        },
    };
    if let Some(object) = outcome.json.as_object_mut() {
        if let Some(s) = sample {
            object.insert("sample".into(), json!(s));
        }
        if check {
            object.insert(
                "assumptions_on_plant".into(),
                match assumptions {
                    Some((a1, a2)) => json!({"assumption1": a1, "assumption2": a2}),
                    None => Value::Null,
                },
            );
        }
    }
    outcome.csv_row = csv_row(study, index, &outcome);
    outcome
}

/// A CSV field: quoted when it holds a comma, a quote or a line break.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

/// A number in Rust's shortest round-trip form (scientific outside 10⁻³…10⁷); empty
/// when missing or non-finite.
fn csv_number(x: Option<f64>) -> String {
    match x {
        Some(x) if x == 0.0 || (1e-3..1e7).contains(&x.abs()) => x.to_string(),
        Some(x) if x.is_finite() => format!("{x:e}"),
        _ => String::new(),
    }
}

/// The `sweep.csv` header: grid keys, sampled keys and `sample`, then the results.
fn csv_header(study: &Study, base_joints: &[(String, &'static str)]) -> String {
    let mut header: Vec<String> = study.axes().iter().map(|a| csv_field(&a.key)).collect();
    if study.is_sampled() {
        header.extend(study.sample_columns().iter().map(|c| csv_field(c)));
        header.push("sample".into());
    }
    header.extend(["controller", "iterations", "e_t [m]", "e_r [rad]"].map(String::from));
    for prefix in ["x_b", "x_b_estimate"] {
        header.extend(base_joints.iter().map(|(j, unit)| format!("{prefix}_{j} [{unit}]")));
    }
    header.extend(["energy_residual_max [J]", "status"].map(String::from));
    if study.is_sampled() {
        header.extend(["assumption1", "assumption2"].map(String::from));
    }
    header.join(",")
}

/// The `sweep.csv` row of point `index`.
fn csv_row(study: &Study, index: usize, o: &Outcome) -> String {
    let mut row: Vec<String> =
        study.grid_assignments(index).iter().map(|(_, v)| csv_field(v)).collect();
    let sampled = study.is_sampled();
    if sampled {
        let (_, s) = study.split(index);
        row.extend(study.sample_values(s).iter().map(|x| x.to_string()));
        row.push(s.to_string());
    }
    row.push(o.controller.to_string());
    row.push(o.iterations.to_string());
    row.push(csv_number(o.e_t));
    row.push(csv_number(o.e_r));
    row.extend(o.x_b.iter().map(|x| csv_number(Some(*x))));
    row.extend(o.x_b_estimate.iter().map(|x| csv_number(Some(*x))));
    row.push(csv_number(o.energy_residual_max));
    row.push(if o.failed { "failed" } else { "ok" }.to_string());
    if sampled {
        let flag = |k: &str| match o.json["assumptions_on_plant"][k].as_bool() {
            Some(true) => "holds",
            Some(false) => "fails",
            None => "",
        };
        row.push(flag("assumption1").into());
        row.push(flag("assumption2").into());
    }
    row.join(",")
}

/// `sweep_e_t.png/.svg`: a line plot of e_t over one numeric key, else a heat map over
/// the first two keys (the largest e_t over any further keys).
pub(crate) fn figure(
    out: &std::path::Path,
    name: &str,
    sweep: &Study,
    e_t: &[Option<f64>],
) -> Result<(), Failure> {
    let fig = |e: anyhow::Error| Failure::Run(e.context("writing the sweep figure"));
    let stem = out.join("sweep_e_t");
    let axes = sweep.axes();
    let numeric = |v: &grid::Value| match v {
        grid::Value::Integer(i) => Some(*i as f64),
        grid::Value::Float(x) => Some(*x),
        _ => None,
    };
    let title = format!("{name}: steady-state translational error");
    if axes.len() == 1 && sweep.samples() == 1 {
        if let Some(x) = axes[0].values.iter().map(numeric).collect::<Option<Vec<f64>>>() {
            let y: Vec<f64> = e_t.iter().map(|e| e.unwrap_or(f64::NAN)).collect();
            let caption = format!(
                "e_t at the end of each run against {} (failed runs leave a gap)",
                axes[0].key
            );
            let series = [Series { label: "e_t".into(), x: &x, y: &y, dashed: false }];
            return figures::line_plot(
                &stem,
                &title,
                &caption,
                &axes[0].key,
                "e_t [m]",
                &series,
                true,
            )
            .map_err(fig);
        }
    }
    let columns = axes[0].labels();
    let rows = if axes.len() > 1 { axes[1].labels() } else { vec![String::new()] };
    let mut values: Vec<Vec<Option<f64>>> =
        vec![vec![Some(f64::NEG_INFINITY); columns.len()]; rows.len()];
    for (i, e) in e_t.iter().enumerate() {
        let idx = sweep.grid_indices(i);
        let (c, r) = (idx[0], if axes.len() > 1 { idx[1] } else { 0 });
        values[r][c] = match (values[r][c], e) {
            (Some(acc), Some(e)) => Some(acc.max(*e)),
            _ => None,
        };
    }
    let rest: Vec<&str> =
        axes.iter().skip(2).filter(|a| a.values.len() > 1).map(|a| a.key.as_str()).collect();
    let caption = if !rest.is_empty() {
        format!(
            "e_t at the end of each run; each cell is the largest over {} (grey: a failed run)",
            rest.join(", ")
        )
    } else {
        "e_t at the end of each run (grey: a failed run)".to_string()
    };
    let map = HeatMap {
        title: &title,
        caption: &caption,
        x_label: &axes[0].key,
        y_label: axes.get(1).map_or("", |a| a.key.as_str()),
        value_label: "e_t [m]",
        columns: &columns,
        rows: &rows,
        values: &values,
    };
    figures::heat_map(&stem, &map).map_err(fig)
}
