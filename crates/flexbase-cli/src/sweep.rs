//! `flexbase sweep SCENARIO --set KEY=V1,V2,… [--set …] --out DIR [--threads N]`: the
//! scenario over the Cartesian product of the values, run in parallel; writes
//! `sweep.csv`, `sweep.json` and a figure of the steady-state error (`sweep_e_t`).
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

use flexbase::scenario::Scenario;
use flexbase::sweep::{self as grid, format_value, Sweep, SweepAxis};
use flexbase::JointKind;
use nalgebra::DVector;
use rayon::prelude::*;
use serde_json::{json, Value};

use crate::failure::Failure;
use crate::figures::{self, HeatMap, Series};
use crate::output::Output;
use crate::run_report;
use crate::scenario_arg;
use crate::simulate::write_json;

/// Arguments of `flexbase sweep`.
#[derive(clap::Args, Debug)]
pub struct SweepArgs {
    /// A built-in scenario (`paper_sim1`, `paper_sim2`) or a `.toml` scenario file.
    #[arg(value_name = "SCENARIO")]
    pub scenario: String,
    /// A dotted scenario key and its values, e.g. `plant.base_stiffness_scale=0.5,1,1.5`;
    /// vectors as `[a;b;c]`, an array element as `key[i]`. Repeat for more keys (the grid
    /// is their Cartesian product; the first key varies slowest).
    #[arg(long = "set", value_name = "KEY=V1,V2,…", required = true)]
    pub set: Vec<String>,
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
    /// Swept key → its value at this point (JSON).
    parameters: serde_json::Map<String, Value>,
    scenario: Scenario,
}

/// The result of one point.
struct Outcome {
    /// The `runs[]` object of `sweep.json`.
    json: Value,
    /// Steady-state e_t (m), e_r (rad); `None` for a failed run.
    e_t: Option<f64>,
    e_r: Option<f64>,
    x_b: Vec<f64>,
    x_b_estimate: Vec<f64>,
    energy_residual_max: Option<f64>,
    controller: &'static str,
    iterations: usize,
    failed: bool,
}

/// Runs `flexbase sweep`.
pub fn run(args: &SweepArgs) -> Result<(), Failure> {
    let threads = match args.threads {
        Some(0) => return Err(Failure::input("--threads: must be at least 1, got 0")),
        Some(n) => n,
        None => std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
    };
    let (text, dir, label) = scenario_arg::read(&args.scenario)?;
    let axes = args
        .set
        .iter()
        .map(|a| SweepAxis::parse(a).map_err(|e| Failure::input(format!("--set {e}"))))
        .collect::<Result<Vec<_>, _>>()?;
    let sweep =
        Sweep::new(&text, axes).map_err(|e| Failure::input(format!("{label}: --set {e}")))?;
    let points = build_points(&sweep, dir.as_deref())?;
    // More threads than points only cost their start-up.
    let threads = threads.min(points.len());
    let name = points[0].scenario.name.clone();
    let base_joints: Vec<(String, &'static str)> = {
        let plant = &points[0].scenario.plant;
        plant.joints()[..plant.base_dof()]
            .iter()
            .map(|j| (j.name.clone(), if j.kind == JointKind::Prismatic { "m" } else { "rad" }))
            .collect()
    };
    let output = Output::prepare(&args.out, args.force)?;
    let out = output.staging();

    let total = points.len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Failure::run(format!("cannot start {threads} threads: {e}")))?;
    let bar = run_report::progress_bar(&format!("sweep {name}"), total as u64);
    let start = Instant::now();
    let outcomes: Vec<Outcome> = pool.install(|| {
        points
            .into_par_iter()
            .map(|p| {
                let outcome = run_point(&name, p);
                bar.inc(1);
                outcome
            })
            .collect()
    });
    bar.finish_and_clear();
    let wall_time = start.elapsed().as_secs_f64();

    write_csv(&out.join("sweep.csv"), &sweep, &base_joints, &outcomes)?;
    let values: serde_json::Map<String, Value> = sweep
        .axes()
        .iter()
        .map(|a| (a.key.clone(), Value::Array(a.values.iter().map(json_value).collect())))
        .collect();
    let doc = json!({
        "scenario": name,
        "keys": sweep.axes().iter().map(|a| a.key.as_str()).collect::<Vec<_>>(),
        "values": values,
        "runs": outcomes.iter().map(|o| o.json.clone()).collect::<Vec<_>>(),
    });
    write_json(&out.join("sweep.json"), &doc)?;
    figure(out, &name, &sweep, &outcomes)?;
    output.commit("sweep.json")?;

    for (i, o) in outcomes.iter().enumerate() {
        let at = describe(&sweep.assignments(i));
        match (o.e_t, o.e_r) {
            (Some(e_t), Some(e_r)) if !o.failed => {
                println!("{at}: e_t = {e_t:.3e} m, e_r = {e_r:.3e} rad")
            }
            _ => println!("{at}: failed"),
        }
    }
    let failed = outcomes.iter().filter(|o| o.failed).count();
    println!(
        "{name}: {total} runs on {threads} thread{} in {wall_time:.2} s; wrote {}",
        if threads == 1 { "" } else { "s" },
        args.out.display()
    );
    if failed > 0 {
        return Err(Failure::run(format!(
            "{failed} of {total} runs failed (status and error in {})",
            args.out.join("sweep.json").display()
        )));
    }
    Ok(())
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

/// Builds every point (bad input exits 2 here, naming the point), resolving
/// `from_scenario` once per distinct prior scenario.
fn build_points(sweep: &Sweep, dir: Option<&std::path::Path>) -> Result<Vec<Point>, Failure> {
    let mut points: Vec<Point> = Vec::with_capacity(sweep.len());
    let mut initial: HashMap<String, (DVector<f64>, DVector<f64>)> = HashMap::new();
    for index in 0..sweep.len() {
        let assignments = sweep.assignments(index);
        let at = describe(&assignments);
        let spec = sweep.spec(index).map_err(|e| Failure::input(format!("--set {e}")))?;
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
        let parameters = sweep
            .indices(index)
            .iter()
            .zip(sweep.axes())
            .map(|(&i, a)| (a.key.clone(), json_value(&a.values[i])))
            .collect();
        points.push(Point { index, parameters, scenario });
    }
    Ok(points)
}

/// Simulates one point; a failed run becomes a row with status `failed`.
fn run_point(scenario_name: &str, point: Point) -> Outcome {
    let Point { index, parameters, scenario } = point;
    let controller = scenario.controller.settings().variant.name();
    let (iterations, tolerance) =
        flexbase::sim::summary::reported_iterations(scenario.controller.settings());
    let m = scenario.plant.base_dof();
    let name = format!("{scenario_name}[{index}]");
    match run_report::simulate(&name, scenario, |_, _| {}) {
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
        },
    }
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

fn write_csv(
    path: &std::path::Path,
    sweep: &Sweep,
    base_joints: &[(String, &'static str)],
    outcomes: &[Outcome],
) -> Result<(), Failure> {
    let mut header: Vec<String> = sweep.axes().iter().map(|a| csv_field(&a.key)).collect();
    header.extend(["controller", "iterations", "e_t [m]", "e_r [rad]"].map(String::from));
    for (prefix, _) in [("x_b", 0), ("x_b_estimate", 1)] {
        header.extend(base_joints.iter().map(|(j, unit)| format!("{prefix}_{j} [{unit}]")));
    }
    header.extend(["energy_residual_max [J]", "status"].map(String::from));
    let mut text = header.join(",") + "\n";
    for (i, o) in outcomes.iter().enumerate() {
        let mut row: Vec<String> = sweep.assignments(i).iter().map(|(_, v)| csv_field(v)).collect();
        row.push(o.controller.to_string());
        row.push(o.iterations.to_string());
        row.push(csv_number(o.e_t));
        row.push(csv_number(o.e_r));
        row.extend(o.x_b.iter().map(|x| csv_number(Some(*x))));
        row.extend(o.x_b_estimate.iter().map(|x| csv_number(Some(*x))));
        row.push(csv_number(o.energy_residual_max));
        row.push(if o.failed { "failed" } else { "ok" }.to_string());
        text += &row.join(",");
        text.push('\n');
    }
    std::fs::write(path, text)
        .map_err(|e| Failure::run(format!("cannot write `{}`: {e}", path.display())))
}

/// `sweep_e_t.png/.svg`: a line plot of e_t over one numeric key, else a heat map over
/// the first two keys (the largest e_t over any further keys).
fn figure(
    out: &std::path::Path,
    name: &str,
    sweep: &Sweep,
    outcomes: &[Outcome],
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
    if axes.len() == 1 {
        if let Some(x) = axes[0].values.iter().map(numeric).collect::<Option<Vec<f64>>>() {
            let y: Vec<f64> = outcomes.iter().map(|o| o.e_t.unwrap_or(f64::NAN)).collect();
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
    for (i, o) in outcomes.iter().enumerate() {
        let idx = sweep.indices(i);
        let (c, r) = (idx[0], if axes.len() > 1 { idx[1] } else { 0 });
        values[r][c] = match (values[r][c], o.e_t) {
            (Some(acc), Some(e)) if !o.failed => Some(acc.max(e)),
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
