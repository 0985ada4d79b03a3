//! flexbase's own simulator on a scenario with the control held over each 1 ms step
//! (`[simulation] control = "sampled"`, `control_rate = 1000`): the reference the C++
//! closed loop on MuJoCo (examples/cpp/closed_loop.cpp) is compared with.
//!
//! Usage: `reference_run LABEL SCENARIO.toml DURATION [LABEL SCENARIO.toml DURATION ...]`.
//! Prints, per run, lines `LABEL.q …` (final configuration, all DoF, base first; m, rad),
//! `LABEL.q_dot …` and `LABEL.tool x y z` (the plant's tool frame origin, world, m), each
//! value with 17 significant digits.

use std::path::Path;

use anyhow::{bail, Context, Result};
use flexbase::scenario::ScenarioSpec;
use flexbase::{forward_kinematics, Data};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.is_empty() || args.len() % 3 != 0 {
        bail!(
            "usage: reference_run LABEL SCENARIO.toml DURATION [LABEL SCENARIO.toml DURATION ...]"
        );
    }
    for run in args.chunks(3) {
        let (label, path, duration) = (&run[0], Path::new(&run[1]), &run[2]);
        let duration: f64 =
            duration.parse().with_context(|| format!("DURATION `{duration}` is not a number"))?;
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read scenario file `{}`", path.display()))?;
        let mut spec = ScenarioSpec::from_toml_str(&text)
            .with_context(|| format!("scenario file `{}`", path.display()))?;
        spec.simulation.duration = Some(duration);
        spec.simulation.control = Some("sampled".into());
        spec.simulation.control_rate = Some(1000.0);
        spec.simulation.energy_audit = Some(false);
        spec.simulation.record_every = Some(usize::MAX / 2);
        let dir = path.parent().and_then(|d| d.to_str());
        let scenario = flexbase_ffi::build_scenario(&spec, dir)
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("scenario file `{}`", path.display()))?;
        let plant = scenario.plant.clone();
        let tool = plant.tool_frame().context("the plant has no tool frame")?;
        let mut sim = scenario.into_simulation()?;
        sim.run(|_, _| {})?;
        let mut data = Data::new(&plant);
        forward_kinematics(&plant, &mut data, sim.q());
        let line = |name: &str, values: &[f64]| {
            let v: Vec<String> = values.iter().map(|x| format!("{x:.16e}")).collect();
            println!("{label}.{name} {}", v.join(" "));
        };
        line("q", sim.q().as_slice());
        line("q_dot", sim.q_dot().as_slice());
        line("tool", data.frame_positions()[tool].as_slice());
    }
    Ok(())
}
