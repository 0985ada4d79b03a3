//! `flexbase paper [--out DIR]`: the paper's Section IV reproduced on the reconstructed
//! model (NOTES §7) — simulation 1 with the proposed (N = 3), reference and ideal
//! controllers (and a converged estimate), simulation 2 from the final state of the
//! proposed controller's simulation 1 with N = 3 and N = 5; the paper's figures, an
//! energy-balance figure, an animation, `summary.json`, `summary.md` and the claims
//! checked one by one.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use flexbase::controller::assumptions::rigid_base_posture;
use flexbase::scenario::{Scenario, ScenarioSpec};
use nalgebra::DVector;
use serde_json::{json, Value};

use crate::failure::Failure;
use crate::figures::{self, time_series, Series};
use crate::output::Output;
use crate::run_report::{self, Run};
use crate::scenario_arg;
use crate::simulate::write_json;

/// Arguments of `flexbase paper`.
#[derive(clap::Args, Debug)]
pub struct PaperArgs {
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "results/paper")]
    pub out: PathBuf,
    /// Write into a non-empty DIR that holds no flexbase output.
    #[arg(long)]
    pub force: bool,
    /// Skip the animation (GIF), the slowest figure.
    #[arg(long)]
    pub no_animation: bool,
}

/// One run to make: name, scenario (with its variant and iterations set), and optionally
/// the job whose final state is its initial state.
pub(crate) struct Job {
    pub(crate) name: String,
    pub(crate) scenario: Scenario,
    pub(crate) after: Option<usize>,
}

fn variant_of(
    spec: &ScenarioSpec,
    variant: &str,
    iterations: Option<usize>,
    tolerance: Option<f64>,
) -> ScenarioSpec {
    let mut s = spec.clone();
    s.controller.variant = Some(variant.to_string());
    s.controller.iterations = iterations;
    s.controller.tolerance = tolerance;
    if tolerance.is_some() {
        s.controller.max_iterations = Some(60);
        // Warm-started from the last x̄: within the tolerance of the same fixed point as a
        // cold start (the bound is a posteriori), in ~2 iterations instead of ~15.
        s.controller.warm_start = true;
    }
    s
}

/// Runs jobs on all cores; results in job order, bit-identical to a serial run.
/// Runs jobs on all cores, each as soon as the job it starts from has finished; results in
/// job order. Every run is deterministic, so the results equal a serial run's bit for bit.
/// A job may only depend on an earlier one (so the one it waits for is running or done).
pub(crate) fn run_parallel(jobs: Vec<Job>) -> Result<Vec<Run>, Failure> {
    let n = jobs.len();
    let jobs: Vec<Mutex<Option<Job>>> = jobs.into_iter().map(|j| Mutex::new(Some(j))).collect();
    let results: Vec<Mutex<Option<Result<Run, Failure>>>> =
        (0..n).map(|_| Mutex::new(None)).collect();
    let finished = std::sync::Condvar::new();
    let next = AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map(|p| p.get()).unwrap_or(1).min(n).max(1);
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::SeqCst);
                if i >= n {
                    break;
                }
                let mut job = jobs[i].lock().expect("job lock").take().expect("each job runs once");
                let mut start_failed = false;
                if let Some(k) = job.after {
                    assert!(k < i, "a job depends only on an earlier one");
                    let mut done = results[k].lock().expect("result lock");
                    while done.is_none() {
                        done = finished.wait(done).expect("result lock");
                    }
                    match done.as_ref().expect("finished") {
                        Ok(prior) => {
                            job.scenario.q0 = prior.q_final.clone();
                            job.scenario.q_dot0 = prior.q_dot_final.clone();
                        }
                        Err(_) => start_failed = true,
                    }
                }
                let result = if start_failed {
                    Err(Failure::run(format!(
                        "`{}` could not start: its initial run failed",
                        job.name
                    )))
                } else {
                    run_report::simulate(&job.name, job.scenario, |_, _| {})
                };
                *results[i].lock().expect("result lock") = Some(result);
                finished.notify_all();
            });
        }
    });
    results
        .into_iter()
        .map(|r| r.into_inner().expect("result lock").expect("every job ran"))
        .collect()
}

struct Claim {
    claim: String,
    paper: String,
    measured: String,
    reproduced: bool,
}

/// Runs `flexbase paper`.
pub fn run(args: &PaperArgs) -> Result<(), Failure> {
    let start = Instant::now();
    let output = Output::prepare(&args.out, args.force)?;
    let out = output.staging();
    let sim1 = scenario_arg::load("paper_sim1")?;
    let sim2 = scenario_arg::load("paper_sim2")?;
    let build = |spec: ScenarioSpec| scenario_arg::build(&spec, None);

    eprintln!(
        "flexbase paper: simulation 1 (proposed N = 3, reference, ideal, converged) and \
         simulation 2 (N = 3, 5) from the final state of sim1_proposed_n3, 30 s each ..."
    );
    let sim2_job = |name: &'static str, n: usize| -> Result<Job, Failure> {
        let mut spec = variant_of(&sim2.spec, "proposed", Some(n), None);
        spec.initial.from_scenario = None;
        Ok(Job { name: name.into(), scenario: build(spec)?, after: Some(1) })
    };
    // The longest run first; simulation 2 starts as soon as its initial state is ready.
    let jobs = vec![
        Job {
            name: "sim1_proposed_converged".into(),
            scenario: build(variant_of(&sim1.spec, "proposed", None, Some(1e-12)))?,
            after: None,
        },
        Job {
            name: "sim1_proposed_n3".into(),
            scenario: build(variant_of(&sim1.spec, "proposed", Some(3), None))?,
            after: None,
        },
        sim2_job("sim2_proposed_n3", 3)?,
        sim2_job("sim2_proposed_n5", 5)?,
        Job {
            name: "sim1_reference".into(),
            scenario: build(variant_of(&sim1.spec, "reference", None, None))?,
            after: None,
        },
        Job {
            name: "sim1_ideal".into(),
            scenario: build(variant_of(&sim1.spec, "ideal", None, None))?,
            after: None,
        },
    ];
    let mut runs = run_parallel(jobs)?;
    // Report order: simulation 1 (proposed, reference, ideal, converged), then 2.
    let mut runs1 = Vec::new();
    for name in ["sim1_proposed_n3", "sim1_reference", "sim1_ideal", "sim1_proposed_converged"] {
        let k = runs.iter().position(|r| r.name == name).expect("run exists");
        runs1.push(runs.remove(k));
    }
    let runs2 = runs;
    let sim_time = start.elapsed().as_secs_f64();

    let model = sim1.scenario.plant.clone();
    let tool = sim1.scenario.controller.task_frame();
    eprintln!("flexbase paper: figures ...");
    paper_figures(out, &sim1.scenario, &runs1, &runs2, &model, tool, !args.no_animation)?;
    let claims = claims(&runs1, &runs2);
    let all: Vec<&Run> = runs1.iter().chain(runs2.iter()).collect();
    let summary = json!({
        "model": "paper (reconstructed planar model, NOTES §7; the paper's Fig. 2 parameters are lost)",
        "runs": all.iter().map(|r| r.to_json()).collect::<Vec<Value>>(),
        "claims": claims.iter().map(|c| json!({
            "claim": c.claim, "paper": c.paper, "measured": c.measured, "reproduced": c.reproduced,
        })).collect::<Vec<Value>>(),
        "simulation_wall_time_s": sim_time,
    });
    write_json(&out.join("summary.json"), &summary)?;
    let md = summary_markdown(&all, &claims);
    std::fs::write(out.join("summary.md"), &md)
        .map_err(|e| Failure::run(format!("cannot write summary.md: {e}")))?;
    output.commit("summary.json")?;
    println!("{md}");
    println!("wrote {} in {:.2} s", args.out.display(), start.elapsed().as_secs_f64());
    Ok(())
}

fn fmt_vec(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.4e}")).collect::<Vec<_>>().join(", ")
}

fn summary_markdown(runs: &[&Run], claims: &[Claim]) -> String {
    let mut s = String::new();
    s.push_str("# flexbase paper — Ott, Albu-Schäffer, Hirzinger (IROS 2006), Sec. IV\n\n");
    s.push_str("On the reconstructed planar model (NOTES §7; the paper's parameters are lost). RK4 at 1 ms, controller at every stage, 30 s per run; steady state read at t = 30 s.\n\n");
    s.push_str("| run | controller | N | e_t [m] | e_r [rad] | x_b [rad] | x̄_b [rad] | max energy residual [J] | real time × |\n|---|---|---|---|---|---|---|---|---|\n");
    for r in runs {
        let (xb, est) = r.final_base();
        s.push_str(&format!(
            "| {} | {} | {} | {:.3e} | {:.3e} | {} | {} | {:.1e} | {:.0} |\n",
            r.name,
            r.variant.name(),
            if r.summary.tolerance.is_some() {
                "conv.".to_string()
            } else {
                r.summary.iterations.to_string()
            },
            r.e_t(),
            r.e_r(),
            fmt_vec(&xb),
            fmt_vec(&est),
            r.energy_residual_max(),
            r.real_time_factor()
        ));
    }
    s.push_str(
        "\n## The paper's claims\n\n| claim | paper | measured | reproduced |\n|---|---|---|---|\n",
    );
    for c in claims {
        s.push_str(&format!(
            "| {} | {} | {} | {} |\n",
            c.claim,
            c.paper,
            c.measured,
            if c.reproduced { "yes" } else { "**no**" }
        ));
    }
    s
}

fn find<'a>(runs: &'a [Run], name: &str) -> &'a Run {
    runs.iter().find(|r| r.name == name).expect("run exists")
}

fn claims(runs1: &[Run], runs2: &[Run]) -> Vec<Claim> {
    let p3 = find(runs1, "sim1_proposed_n3");
    let rf = find(runs1, "sim1_reference");
    let id = find(runs1, "sim1_ideal");
    let cv = find(runs1, "sim1_proposed_converged");
    let s3 = find(runs2, "sim2_proposed_n3");
    let s5 = find(runs2, "sim2_proposed_n5");
    let mut c = Vec::new();
    // Reference: millimetres, mostly from the base tilt.
    let (xb_ref, _) = rf.final_base();
    let tilt_share = {
        // The tool error a rigid rotation of the whole arm by x_b about the base joint
        // would cause: |x_b| · distance of the tool from the base axis.
        let x = rf.trace.last("target_u").unwrap_or(0.0);
        let y = rf.trace.last("target_w").unwrap_or(0.0);
        xb_ref[0].abs() * (x * x + y * y).sqrt() / rf.e_t().max(1e-300)
    };
    c.push(Claim {
        claim: "the reference controller leaves a static error of millimetres, mostly from the base tilt".into(),
        paper: "considerable static error (Fig. 5)".into(),
        measured: format!("e_t = {:.3e} m; base tilt x_b = {:.3e} rad would displace the tool by {:.0} % of it", rf.e_t(), xb_ref[0], 100.0 * tilt_share),
        reproduced: (1e-4..1e-2).contains(&rf.e_t()) && tilt_share > 0.5,
    });
    c.push(Claim {
        claim: "the proposed controller with N = 3 leaves about 2·10⁻⁵ m, over 100× less than the reference".into(),
        paper: "residual below 1.8e-5 m with 3 iterations".into(),
        measured: format!("e_t = {:.3e} m ({:.0}× less than the reference)", p3.e_t(), rf.e_t() / p3.e_t()),
        reproduced: (1e-5..3e-5).contains(&p3.e_t()) && p3.e_t() * 100.0 < rf.e_t(),
    });
    c.push(Claim {
        claim: "the paper's bound for N = 3: below 1.8·10⁻⁵ m (on the reconstructed model, whose parameters are not the paper's)".into(),
        paper: "< 1.8e-5 m".into(),
        measured: format!("e_t = {:.3e} m ({:+.0} % of the bound)", p3.e_t(), 100.0 * (p3.e_t() / 1.8e-5 - 1.0)),
        reproduced: p3.e_t() < 1.8e-5,
    });
    c.push(Claim {
        claim: "with a converged estimate the residual error is below 10⁻⁹ m".into(),
        paper: "smaller with more iterations".into(),
        measured: format!(
            "e_t = {:.3e} m (tolerance 1e-12 √J, warm-started); ideal controller e_t = {:.3e} m",
            cv.e_t(),
            id.e_t()
        ),
        reproduced: cv.e_t() < 1e-9,
    });
    // Transients similar: the largest difference of the two tool error paths, against the
    // transient's peak error (it is bounded below by the reference's static error).
    let diff =
        max_diff(&p3.trace, &rf.trace, "error_u").max(max_diff(&p3.trace, &rf.trace, "error_w"));
    let peak = p3
        .trace
        .max_abs("e_t")
        .unwrap_or(f64::NAN)
        .max(rf.trace.max_abs("e_t").unwrap_or(f64::NAN));
    c.push(Claim {
        claim: "transients of the proposed and the reference controller are similar".into(),
        paper: "similar transients (Figs. 4–6)".into(),
        measured: format!(
            "largest difference of the tool error paths {diff:.3e} m = {:.0} % of the peak transient error {peak:.3e} m (the reference's static error is {:.3e} m)",
            100.0 * diff / peak,
            rf.e_t()
        ),
        reproduced: diff < 0.25 * peak,
    });
    let (xb, est) = p3.final_base();
    let track = (xb[0] - est[0]).abs() / xb[0].abs().max(1e-300);
    c.push(Claim {
        claim: "the estimate x̄_b tracks x_b in steady state".into(),
        paper: "Fig. 7".into(),
        measured: format!(
            "x_b = {:.5e} rad, x̄_b = {:.5e} rad (relative difference {:.2e})",
            xb[0], est[0], track
        ),
        reproduced: track < 1e-2,
    });
    for r in [s3, s5] {
        c.push(Claim {
            claim: format!(
                "simulation 2 ({}): e_r settles at 5/50 = 0.1 rad within 10⁻³ rad",
                r.name
            ),
            paper: "0.1 rad (Fig. 8)".into(),
            measured: format!("e_r = {:.6} rad", r.e_r()),
            reproduced: (r.e_r() - 0.1).abs() < 1e-3,
        });
    }
    c.push(Claim {
        claim: "simulation 2: e_t is smaller with N = 5 than with N = 3".into(),
        paper: "Fig. 9".into(),
        measured: format!("N = 3: {:.3e} m, N = 5: {:.3e} m", s3.e_t(), s5.e_t()),
        reproduced: s5.e_t() < s3.e_t(),
    });
    let worst = runs1.iter().chain(runs2).map(|r| r.energy_residual_max()).fold(0.0, f64::max);
    c.push(Claim {
        claim: "the energy balance (storage function and power terms) closes over every run".into(),
        paper: "passivity, (23)".into(),
        measured: format!("largest |residual| {:.2e} J", worst),
        reproduced: worst < 1e-8,
    });
    c
}

fn max_diff(a: &flexbase::sim::Trace, b: &flexbase::sim::Trace, col: &str) -> f64 {
    match (a.column(col), b.column(col)) {
        (Some(x), Some(y)) => x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max),
        _ => f64::NAN,
    }
}

/// All figures; the animation (the slowest) is drawn on a second thread meanwhile.
fn paper_figures(
    out: &Path,
    sim1: &Scenario,
    runs1: &[Run],
    runs2: &[Run],
    model: &flexbase::Model,
    tool: usize,
    animate: bool,
) -> Result<(), Failure> {
    let p3 = find(runs1, "sim1_proposed_n3");
    let rf = find(runs1, "sim1_reference");
    std::thread::scope(|scope| {
        let gif = scope.spawn(|| {
            if !animate {
                return Ok(());
            }
            figures::animation(
                &out.join("sim1_animation.gif"),
                model,
                tool,
                &[("proposed, N = 3".to_string(), &p3.trace), ("reference".to_string(), &rf.trace)],
                50.0,
                4.0,
            )
            .map_err(|e| Failure::Run(e.context("writing the animation")))
        });
        let plots = line_figures(out, sim1, runs1, runs2, model, tool);
        let gif = gif.join().unwrap_or_else(|_| Err(Failure::run("the animation thread panicked")));
        plots.and(gif)
    })
}

/// Figs. 3–9 and the energy-balance figure.
fn line_figures(
    out: &Path,
    sim1: &Scenario,
    runs1: &[Run],
    runs2: &[Run],
    model: &flexbase::Model,
    tool: usize,
) -> Result<(), Failure> {
    let fig = |e: anyhow::Error| Failure::Run(e.context("writing figures"));
    let p3 = find(runs1, "sim1_proposed_n3");
    let rf = find(runs1, "sim1_reference");
    let id = find(runs1, "sim1_ideal");
    let s3 = find(runs2, "sim2_proposed_n3");
    let s5 = find(runs2, "sim2_proposed_n5");
    fn ts<'a>(r: &'a Run, col: &str, label: &str, dashed: bool) -> Option<Series<'a>> {
        time_series(&r.trace, col, label, dashed)
    }
    // Fig. 3: initial posture (dashed) and the rigid-base posture of the final target.
    let m = model.base_dof();
    let theta0 = DVector::from_iterator(model.arm_dof(), sim1.q0.iter().skip(m).copied());
    let final_target: Vec<f64> = sim1
        .inputs
        .target
        .offset
        .iter()
        .zip(&sim1.inputs.target.amplitude)
        .map(|(o, a)| o + a)
        .collect();
    let mut postures = vec![("initial posture".to_string(), sim1.q0.clone(), true)];
    if let Some(theta) = rigid_base_posture(&sim1.controller, &final_target, &theta0) {
        let mut q = DVector::zeros(model.dof());
        q.rows_mut(m, model.arm_dof()).copy_from(&theta);
        postures.push(("final target reached, base rigid".to_string(), q, false));
    }
    figures::arm_figure(&out.join("fig3_postures"), "Fig. 3: the planar arm on its elastic column", "Fig. 3: initial posture (dashed) and the posture reaching the final target with a rigid base (solid), computed by inverse kinematics", model, tool, &postures).map_err(fig)?;
    let plot = |stem: &str,
                title: &str,
                caption: &str,
                y: &str,
                series: Vec<Option<Series<'_>>>,
                log: bool| {
        let s: Vec<Series<'_>> = series.into_iter().flatten().collect();
        figures::line_plot(&out.join(stem), title, caption, "time [s]", y, &s, log).map_err(fig)
    };
    let actual: Vec<Vec<f64>> = [p3, rf].iter().map(|r| actual_x(r)).collect();
    let time = p3.trace.column("time").unwrap_or(&[]);
    let time_ref = rf.trace.column("time").unwrap_or(&[]);
    plot(
        "fig4_position_x",
        "Fig. 4: desired and actual x",
        "Fig. 4: simulation 1, desired (virtual equilibrium x_0) and actual tool x, proposed (N = 3) and reference controllers",
        "x [m]",
        vec![
            ts(p3, "target_u", "desired x_0", true),
            Some(Series { label: "actual x, proposed".into(), x: time, y: &actual[0], dashed: false }),
            Some(Series { label: "actual x, reference".into(), x: time_ref, y: &actual[1], dashed: false }),
        ],
        false,
    )?;
    plot("fig5_translational_error", "Fig. 5: translational error e_t", "Fig. 5: simulation 1, e_t = √(e_x² + e_y²), proposed (N = 3) vs reference controller (log scale)", "e_t [m]", vec![ts(p3, "e_t", "proposed, N = 3", false), ts(rf, "e_t", "reference", true)], true)?;
    plot(
        "fig6_orientation_error",
        "Fig. 6: orientation error e_r",
        "Fig. 6: simulation 1, orientation error e_r, proposed (N = 3) vs reference",
        "e_r [rad]",
        vec![ts(p3, "e_r", "proposed, N = 3", false), ts(rf, "e_r", "reference", true)],
        false,
    )?;
    plot("fig7_base_deflection", "Fig. 7: base deflection", "Fig. 7: simulation 1, base deflection x_b with the proposed and the reference controller, and the estimate x̄_b", "x_b [rad]", vec![ts(p3, "q_base_tilt", "x_b, proposed", false), ts(rf, "q_base_tilt", "x_b, reference", false), ts(p3, "base_estimate_base_tilt", "estimate x̄_b", true), ts(id, "q_base_tilt", "x_b, ideal", true)], false)?;
    plot(
        "fig8_sim2_orientation_error",
        "Fig. 8: orientation error, simulation 2",
        "Fig. 8: simulation 2 (5 N·m at the tool), e_r → 5/50 = 0.1 rad",
        "e_r [rad]",
        vec![ts(s3, "e_r", "N = 3", false), ts(s5, "e_r", "N = 5", true)],
        false,
    )?;
    plot(
        "fig9_sim2_translational_error",
        "Fig. 9: translational error, simulation 2",
        "Fig. 9: simulation 2, e_t with N = 3 vs N = 5 (log scale)",
        "e_t [m]",
        vec![ts(s3, "e_t", "N = 3", false), ts(s5, "e_t", "N = 5", true)],
        true,
    )?;
    // The running maximum of |residual| per run: the largest imbalance up to t, which is
    // what the claim is about; the residual itself is round-off that changes sign every
    // few steps, and thousands of such spikes on a log axis hide every run behind the rest.
    let envelopes: Vec<(&Run, Vec<f64>)> = runs1
        .iter()
        .chain(runs2)
        .map(|r| (r, running_max_abs(r.trace.column("energy_residual").unwrap_or(&[]))))
        .collect();
    let energy: Vec<Option<Series<'_>>> = envelopes
        .iter()
        .map(|(r, y)| {
            let x = r.trace.column("time").unwrap_or(&[]);
            (x.len() == y.len() && !y.is_empty()).then(|| Series {
                label: r.name.clone(),
                x,
                y,
                dashed: false,
            })
        })
        .collect();
    plot("energy_balance", "Energy balance of every run", "max over [0, t] of |V − V(0) − ∫ΣP dt| per run: the storage function against the integrated power terms (damping, port, moving target, finite N, hold)", "running max |residual| [J]", energy, true)?;
    Ok(())
}

/// `max_{k ≤ i} |v_k|` for every i (NaN entries skipped).
fn running_max_abs(v: &[f64]) -> Vec<f64> {
    let mut peak = 0.0_f64;
    v.iter()
        .map(|x| {
            if x.is_finite() {
                peak = peak.max(x.abs());
            }
            peak
        })
        .collect()
}

/// Actual tool x = desired + error (planar u coordinate).
fn actual_x(r: &Run) -> Vec<f64> {
    let t = r.trace.column("target_u").unwrap_or(&[]);
    let e = r.trace.column("error_u").unwrap_or(&[]);
    t.iter().zip(e).map(|(a, b)| a + b).collect()
}
