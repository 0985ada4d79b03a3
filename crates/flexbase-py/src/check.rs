//! `check(scenario)`: Assumptions 1 and 2, the local contraction factor, the Hessian of
//! V_0 and the stability condition, as `flexbase check --json`.

use flexbase::controller::assumptions::{
    check_assumptions, local_report, rigid_base_posture, LocalReport, SampleRegion,
};
use flexbase::controller::TaskPotential;
use nalgebra::DVector;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors;
use crate::scenario::{load_arg, PyScenario};

fn local<'py>(
    py: Python<'py>,
    r: &Option<LocalReport>,
    rho: f64,
) -> PyResult<Option<Bound<'py, PyDict>>> {
    let Some(r) = r else { return Ok(None) };
    let d = PyDict::new(py);
    d.set_item("theta", r.theta.as_slice().to_vec())?;
    d.set_item("base_estimate", r.base_estimate.as_slice().to_vec())?;
    d.set_item("contraction_factor", r.contraction_factor)?;
    d.set_item("gravity_hessian_norm", r.gravity_hessian_norm)?;
    d.set_item("task_hessian_norm", r.task_hessian_norm)?;
    d.set_item("h0_min_eigenvalue", r.h0_min_eigenvalue)?;
    d.set_item("stability_determinant", r.stability_determinant)?;
    d.set_item("stability_margin", r.stability_margin)?;
    d.set_item("iterations_for_1e-6", r.iterations_for(1e-6, r.contraction_factor))?;
    d.set_item("iterations_for_1e-9", r.iterations_for(1e-9, r.contraction_factor))?;
    d.set_item("a_priori_iterations_for_1e-6", r.iterations_for(1e-6, rho))?;
    Ok(Some(d))
}

/// Checks the paper's assumptions for `scenario` (a `Scenario`, or a built-in name or
/// `.toml` path) over `samples` random arm configurations per target (joint limits or ±π),
/// a box of base deflections of half-width `base_box` (rad, m) and the scenario's initial
/// and final targets, with a fixed seed. Returns the keys of `flexbase check --json`
/// (`alpha_g`, `alpha_c`, `contraction_bound`, `assumption1`, `assumption2`,
/// `alpha_g_at`, `alpha_c_at`, `local_initial`, `local_final_target`, ...) plus `ok`
/// (both assumptions hold). Does not raise when an assumption fails.
#[pyfunction]
#[pyo3(signature = (scenario, samples=300, base_box=0.05))]
pub fn check<'py>(
    py: Python<'py>,
    scenario: &Bound<'py, PyAny>,
    samples: usize,
    base_box: f64,
) -> PyResult<Bound<'py, PyDict>> {
    if samples == 0 || !(base_box.is_finite() && base_box >= 0.0) {
        return Err(errors::value("samples must be ≥ 1 and base_box finite and ≥ 0"));
    }
    let s: PyScenario = match scenario.cast::<PyScenario>() {
        Ok(s) => s.get().clone(),
        Err(_) => {
            let path: std::path::PathBuf = scenario.extract().map_err(|_| {
                pyo3::exceptions::PyTypeError::new_err(
                    "scenario must be a Scenario, a built-in scenario name or a path",
                )
            })?;
            load_arg(&path.to_string_lossy())?
        }
    };
    let sc = &s.inner;
    let (report, at_initial, at_final) = py.detach(|| {
        let c = &sc.controller;
        let (m, n) = (c.model().base_dof(), c.model().arm_dof());
        let target = &sc.inputs.target;
        let initial_target = target.offset.clone();
        let final_target: Vec<f64> =
            target.offset.iter().zip(&target.amplitude).map(|(o, a)| o + a).collect();
        let region = SampleRegion {
            samples,
            base_box: vec![base_box; m],
            arm_ranges: None,
            targets: vec![initial_target.clone(), final_target.clone()],
            seed: 2006,
        };
        let report = check_assumptions(c, &region);
        let theta0 = DVector::from_iterator(n, sc.q0.iter().skip(m).copied());
        let at_initial = local_report(c, &theta0, &initial_target);
        let posture =
            if c.task().dim() == n { rigid_base_posture(c, &final_target, &theta0) } else { None };
        let at_final = posture.as_ref().and_then(|t| local_report(c, t, &final_target));
        (report, at_initial, at_final)
    });
    let d = PyDict::new(py);
    d.set_item("scenario", &sc.name)?;
    d.set_item("samples", report.samples)?;
    d.set_item("alpha_g", report.alpha_g)?;
    d.set_item("alpha_c", report.alpha_c)?;
    d.set_item("contraction_bound", report.contraction_bound)?;
    d.set_item("assumption1", report.assumption1)?;
    d.set_item("assumption2", report.assumption2)?;
    d.set_item("alpha_g_at", report.alpha_g_at.as_slice().to_vec())?;
    d.set_item("alpha_c_at", report.alpha_c_at.as_slice().to_vec())?;
    d.set_item("local_initial", local(py, &at_initial, report.contraction_bound)?)?;
    d.set_item("local_final_target", local(py, &at_final, report.contraction_bound)?)?;
    d.set_item("ok", report.assumption1 && report.assumption2)?;
    Ok(d)
}
