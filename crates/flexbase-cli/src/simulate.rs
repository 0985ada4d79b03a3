//! `flexbase simulate SCENARIO --out DIR`: one scenario; writes `trace.csv`,
//! `summary.json` and figures.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::failure::Failure;
use crate::figures::{self, time_series};
use crate::output::Output;
use crate::run_report::{self, Run};
use crate::scenario_arg;

/// Arguments of `flexbase simulate`.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// A built-in scenario (`paper_sim1`, `paper_sim2`) or a `.toml` scenario file.
    #[arg(value_name = "SCENARIO")]
    pub scenario: String,
    /// Output directory (created if missing; a previous run's files in it are replaced).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Write into a non-empty DIR that holds no flexbase output.
    #[arg(long)]
    pub force: bool,
}

/// Runs `flexbase simulate`.
pub fn run(args: &SimulateArgs) -> Result<(), Failure> {
    let mut loaded = scenario_arg::load(&args.scenario)?;
    scenario_arg::resolve_initial(&mut loaded.scenario, loaded.dir.as_deref(), 0)?;
    let scenario = loaded.scenario;
    let (write_trace, write_figures) = (scenario.write_trace, scenario.write_figures);
    let name = scenario.name.clone();
    let output = Output::prepare(&args.out, args.force)?;
    let out = output.staging();
    let model = scenario.plant.clone();
    let tool = scenario.controller.task_frame();
    let bar = run_report::progress_bar(&name, 1);
    let run = run_report::simulate(&name, scenario, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    if write_trace {
        run_report::write_trace(&out.join("trace.csv"), &run.trace)?;
    }
    let summary = json!({ "scenario": name, "runs": [run.to_json()] });
    write_json(&out.join("summary.json"), &summary)?;
    if write_figures {
        run_figures(out, &run, &model, tool)?;
    }
    output.commit("summary.json")?;
    println!(
        "{name}: e_t = {:.3e} m, e_r = {:.3e} rad, energy residual max {:.2e} J, {:.0}× real time; wrote {}",
        run.e_t(),
        run.e_r(),
        run.energy_residual_max(),
        run.real_time_factor(),
        args.out.display()
    );
    Ok(())
}

/// Writes pretty JSON.
pub fn write_json(path: &Path, value: &serde_json::Value) -> Result<(), Failure> {
    let text = serde_json::to_string_pretty(value).map_err(anyhow::Error::from)?;
    std::fs::write(path, text + "\n")
        .map_err(|e| Failure::run(format!("cannot write `{}`: {e}", path.display())))
}

/// The standard figures of one run: errors, base deflection, torques, energy balance.
pub fn run_figures(
    out: &Path,
    run: &Run,
    model: &flexbase::Model,
    tool: usize,
) -> Result<(), Failure> {
    let t = &run.trace;
    let fig = |e: anyhow::Error| Failure::Run(e.context("writing figures"));
    fn some(s: Option<figures::Series<'_>>) -> Vec<figures::Series<'_>> {
        s.into_iter().collect()
    }
    figures::line_plot(
        &out.join("error_translation"),
        &format!("{}: translational error", run.name),
        "translational task error e_t = |(e_x, e_y)| (planar) or |Δp| (spatial)",
        "time [s]",
        "e_t [m]",
        &some(time_series(t, "e_t", "e_t", false)),
        true,
    )
    .map_err(fig)?;
    figures::line_plot(
        &out.join("error_orientation"),
        &format!("{}: orientation error", run.name),
        "orientation error e_r (planar: signed angle; spatial: rotation angle)",
        "time [s]",
        "e_r [rad]",
        &some(time_series(t, "e_r", "e_r", false)),
        false,
    )
    .map_err(fig)?;
    let (_, m, _, _) = t.dims();
    let mut base = Vec::new();
    for j in &model.joints()[..m] {
        base.extend(time_series(
            t,
            &format!("q_{}", j.name),
            &format!("x_b {} (true)", j.name),
            false,
        ));
        base.extend(time_series(
            t,
            &format!("base_estimate_{}", j.name),
            &format!("x̄_b {} (estimate)", j.name),
            true,
        ));
    }
    figures::line_plot(
        &out.join("base_deflection"),
        &format!("{}: base deflection", run.name),
        "true base deflection x_b and the controller's estimate x̄_b",
        "time [s]",
        "x_b [rad or m]",
        &base,
        false,
    )
    .map_err(fig)?;
    let taus: Vec<_> = model.joints()[m..]
        .iter()
        .filter_map(|j| time_series(t, &format!("tau_{}", j.name), &j.name, false))
        .collect();
    figures::line_plot(
        &out.join("torques"),
        &format!("{}: arm torques", run.name),
        "commanded arm torques τ",
        "time [s]",
        "τ [N·m or N]",
        &taus,
        false,
    )
    .map_err(fig)?;
    energy_figure(out, run)?;
    let _ = tool;
    Ok(())
}

/// The energy-balance figure: |residual| of V(t) − V(0) − ∫ΣP over time.
pub fn energy_figure(out: &Path, run: &Run) -> Result<(), Failure> {
    let t = &run.trace;
    figures::line_plot(
        &out.join("energy_balance"),
        &format!("{}: energy balance", run.name),
        "|V(t) − V(0) − ∫(P_arm + P_base + P_port + P_target + P_finite-N) dt|: zero up to integration error",
        "time [s]",
        "|residual| [J]",
        &time_series(t, "energy_residual", "balance residual", false).into_iter().collect::<Vec<_>>(),
        true,
    )
    .map_err(|e| Failure::Run(e.context("writing the energy figure")))
}
