//! `identify_base(model, log, …)`: the base stiffness K_b from a static log, with its
//! uncertainty, as `flexbase identify fit` computes it (the library's
//! [`flexbase::identify`]); the returned dict has the keys of `identify.json`.
//! `identify_decay(model, log, …)`: the base damping D_b from a ring-down, as `fit --decay`.

use flexbase::identify::base_fit::{self, BaseFitSettings};
use flexbase::identify::free_decay::{self, DecaySettings};
use flexbase::identify::log;
use flexbase::identify::parameters::{StiffnessParameters, StiffnessStructure};
use flexbase::identify::tool_fit::{self, ToolFitSettings};
use flexbase::identify::uncertainty::Estimate;
use flexbase::Model;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::convert;
use crate::errors;
use crate::model::PyModel;

/// Base joint indices from names (`fix`, `offsets`); a name that is not a base joint is a
/// `ValueError` naming the argument and the base joints.
fn base_joints(model: &Model, argument: &str, names: &[String]) -> PyResult<Vec<usize>> {
    let m = model.base_dof();
    names
        .iter()
        .map(|name| match model.joint_index(name) {
            Some(j) if j < m => Ok(j),
            _ => Err(errors::value(format!(
                "{argument}: `{name}` is not a base joint (base joints: {})",
                model.joints()[..m].iter().map(|j| j.name.as_str()).collect::<Vec<_>>().join(", ")
            ))),
        })
        .collect()
}

/// `noise` as one standard deviation per base coordinate: one value for all, or m values.
fn per_base_joint(noise: Vec<f64>, m: usize) -> PyResult<Vec<f64>> {
    flexbase::identify::per_base_joint(noise, m).map_err(|e| errors::value(format!("noise: {e}")))
}

fn estimates<'py>(py: Python<'py>, list: &[Estimate]) -> PyResult<Bound<'py, PyList>> {
    let out = PyList::empty(py);
    for e in list {
        let d = PyDict::new(py);
        d.set_item("name", &e.name)?;
        d.set_item("unit", &e.unit)?;
        d.set_item("value", e.value)?;
        d.set_item("std", e.std)?;
        d.set_item("lower_95", e.lower_95)?;
        d.set_item("upper_95", e.upper_95)?;
        out.append(d)?;
    }
    Ok(out)
}

/// Identifies the base stiffness `K_b` of `model` from a static log (`log`: the CSV text,
/// schema of docs/identify.md: `theta_<joint> [rad]`, optional wrench columns, and
/// `base_<joint>` or `tool_x, tool_y, tool_z[, tool_qw, …]` measurements).
///
/// `measure`: `"base"` (measured base deflection: weighted linear least squares) or
/// `"tool"` (tool poses: Levenberg–Marquardt through the static equilibrium); default the
/// base columns when the log has them. `structure`: `"full"` (symmetric K_b) or
/// `"diagonal"`. `fix`: base joints whose stiffness is not estimated (kept nominal).
/// `offsets`: base joints whose measurement has an unknown zero (base measurement only).
/// `noise`: one standard deviation (m, rad) — one value, or one per base joint for the base
/// measurement; the tool position noise (m) for the tool. `rotation_noise` (rad) and
/// `tracker_offset` (an unknown tracker-to-tool offset) for the tool measurement.
///
/// Returns a dict with the keys of `identify.json`: `measurement`, `base_joints`,
/// `stiffness` (m×m array, N/m and N·m/rad), `parameters` and `offsets` (lists of
/// `{name, unit, value, std, lower_95, upper_95}`), `covariance`, `reduced_chi2`, `dof`,
/// `t_factor_95`, `residual_rms`, `iterations`, and per posture `measured`, `predicted`,
/// `base_deflection` (lists of arrays).
///
/// Raises `ValueError` for bad arguments and bad data (too few postures, NaN cells, a
/// rank-deficient design, directions the data do not determine, a fitted K_b that is not
/// positive definite), with the library's message.
#[pyfunction]
#[pyo3(signature = (model, log, measure=None, structure="full", fix=Vec::new(), offsets=Vec::new(), noise=vec![1e-4], rotation_noise=1e-4, tracker_offset=false))]
#[allow(clippy::too_many_arguments)]
pub fn identify_base<'py>(
    py: Python<'py>,
    model: &PyModel,
    log: &str,
    measure: Option<&str>,
    structure: &str,
    fix: Vec<String>,
    offsets: Vec<String>,
    noise: Vec<f64>,
    rotation_noise: f64,
    tracker_offset: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let model = &model.inner;
    let log = log::parse_static_log(model, log).map_err(|e| errors::input("log", e))?;
    let structure = StiffnessStructure::from_name(structure).ok_or_else(|| {
        errors::value(format!("structure: `{structure}`, expected `full` or `diagonal`"))
    })?;
    let fixed = base_joints(model, "fix", &fix)?;
    let offsets = base_joints(model, "offsets", &offsets)?;
    let params = StiffnessParameters::new(model, structure, &fixed);
    if params.is_empty() {
        return Err(errors::value("fix: every base joint is fixed; nothing to identify"));
    }
    let m = model.base_dof();
    let measure = match measure {
        Some("base") => "base",
        Some("tool") => "tool",
        None if log.base.is_some() => "base",
        None => "tool",
        Some(other) => {
            return Err(errors::value(format!("measure: `{other}`, expected `base` or `tool`")))
        }
    };
    let fit = if measure == "base" {
        let measured = log.base.as_ref().ok_or_else(|| {
            errors::value("measure = \"base\": the log has no `base_<joint>` columns")
        })?;
        let noise = per_base_joint(noise, m)?;
        let settings = BaseFitSettings { noise, offsets, ..Default::default() };
        base_fit::fit(model, &params, &log.postures, measured, &settings)
    } else {
        let measured = log.tool.as_ref().ok_or_else(|| {
            errors::value("measure = \"tool\": the log has no `tool_x, tool_y, tool_z` columns")
        })?;
        if !offsets.is_empty() {
            return Err(errors::value(
                "offsets applies to the base measurement; use tracker_offset for the tool",
            ));
        }
        let [position_noise] = noise[..] else {
            return Err(errors::value("noise: the tool measurement takes one position noise (m)"));
        };
        let settings = ToolFitSettings {
            position_noise,
            rotation_noise,
            tracker_offset,
            ..Default::default()
        };
        tool_fit::fit(model, &params, &log.postures, measured, &settings)
    }
    .map_err(|e| errors::input("identifying K_b", e))?;
    let d = PyDict::new(py);
    d.set_item("measurement", measure)?;
    d.set_item("base_joints", params.joint_names().to_vec())?;
    d.set_item("stiffness", convert::matrix(py, &fit.stiffness))?;
    d.set_item("parameters", estimates(py, &fit.parameters)?)?;
    d.set_item("offsets", estimates(py, &fit.offsets)?)?;
    d.set_item("covariance", convert::matrix(py, &fit.covariance.matrix))?;
    d.set_item("reduced_chi2", fit.covariance.reduced_chi2)?;
    d.set_item("dof", fit.covariance.dof)?;
    d.set_item("t_factor_95", fit.covariance.t_factor)?;
    d.set_item("residual_rms", fit.residual_rms)?;
    d.set_item("iterations", fit.iterations)?;
    let arrays = |v: &[nalgebra::DVector<f64>]| -> Vec<Bound<'py, numpy::PyArray1<f64>>> {
        v.iter().map(|x| convert::vector(py, x)).collect()
    };
    d.set_item("measured", arrays(&fit.measured))?;
    d.set_item("predicted", arrays(&fit.predicted))?;
    d.set_item("base_deflection", arrays(&fit.deflection))?;
    Ok(d)
}

/// Fits the base damping `D_b` (and, with `fit_stiffness`, the default, `K_b` as a check
/// against the static fit, `K_b ≈ M_b ω²`) to a ring-down of the base, as
/// `flexbase identify fit --decay` does.
///
/// `log`: the CSV text of the ring-down (docs/identify.md: `time [s]`, one `base_<joint>`
/// column per base coordinate (m, rad) at a uniform step, and the posture's
/// `theta_<joint>` columns). `stiffness`: the K_b (m×m, N/m and N·m/rad, e.g.
/// `identify_base(...)["stiffness"]`) the linearised base uses; default the model's.
/// `structure` and `fix` as for [`identify_base`], for the damping entries. `noise`: one
/// standard deviation of the base samples (m, rad), one value or one per base joint.
///
/// Returns a dict: `damping` (m×m, N·s/m, N·m·s/rad), `stiffness` (the K_b of the fit),
/// `estimates` (list of `{name, unit, value, std, lower_95, upper_95}`), `equilibrium`
/// (the static base deflection at the posture), `modes` (list of `{frequency_hz,
/// damping_ratio}`), `reduced_chi2`, `residual_rms`, `iterations`, and per sample
/// `measured`, `predicted`.
///
/// Raises `ValueError` for bad arguments and bad data (a K_b that is not m×m or not
/// positive definite, a log without the posture, fewer than 10 samples, a damping the
/// ring-down does not determine, a fitted `D_b` that is not positive definite).
#[pyfunction]
#[pyo3(signature = (model, log, stiffness=None, structure="full", fix=Vec::new(), noise=vec![1e-4], fit_stiffness=true))]
#[allow(clippy::too_many_arguments)]
pub fn identify_decay<'py>(
    py: Python<'py>,
    model: &PyModel,
    log: &str,
    stiffness: Option<numpy::PyReadonlyArray2<'py, f64>>,
    structure: &str,
    fix: Vec<String>,
    noise: Vec<f64>,
    fit_stiffness: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let model = &model.inner;
    let m = model.base_dof();
    let decay = log::parse_decay_log(model, log).map_err(|e| errors::input("log", e))?;
    let theta = decay.theta.as_ref().ok_or_else(|| {
        errors::value("log: the ring-down needs the posture's `theta_<joint>` columns")
    })?;
    let structure = StiffnessStructure::from_name(structure).ok_or_else(|| {
        errors::value(format!("structure: `{structure}`, expected `full` or `diagonal`"))
    })?;
    let fixed = base_joints(model, "fix", &fix)?;
    let stiffness = match stiffness {
        None => model.base_stiffness().clone(),
        Some(k) => {
            let k = k.as_array();
            if k.shape() != [m, m] {
                return Err(errors::value(format!(
                    "stiffness: a {}×{} array, the base has {m} coordinates",
                    k.shape()[0],
                    k.shape()[1]
                )));
            }
            nalgebra::DMatrix::from_fn(m, m, |i, j| k[[i, j]])
        }
    };
    let told = model
        .with_base(stiffness, model.base_damping().clone())
        .map_err(|e| errors::input("stiffness", e))?;
    let noise = per_base_joint(noise, m)?;
    let damping = StiffnessParameters::damping(&told, structure, &fixed);
    let stiffness_parameters = StiffnessParameters::new(&told, structure, &fixed);
    let samples = decay.time.len();
    // parse_decay_log guarantees at least 10 samples at a uniform step.
    let dt = (decay.time[samples - 1] - decay.time[0]) / (samples - 1) as f64;
    let settings = DecaySettings { noise, fit_stiffness, ..Default::default() };
    let d =
        free_decay::fit(&told, theta, dt, &decay.base, &damping, &stiffness_parameters, &settings)
            .map_err(|e| errors::input("fitting the ring-down", e))?;
    let out = PyDict::new(py);
    out.set_item("damping", convert::matrix(py, &d.damping))?;
    out.set_item("stiffness", convert::matrix(py, &d.stiffness))?;
    out.set_item("estimates", estimates(py, &d.estimates)?)?;
    out.set_item("equilibrium", convert::vector(py, &d.equilibrium))?;
    let modes = PyList::empty(py);
    for mode in &d.modes {
        let entry = PyDict::new(py);
        entry.set_item("frequency_hz", mode.frequency_hz)?;
        entry.set_item("damping_ratio", mode.damping_ratio)?;
        modes.append(entry)?;
    }
    out.set_item("modes", modes)?;
    out.set_item("reduced_chi2", d.covariance.reduced_chi2)?;
    out.set_item("residual_rms", d.residual_rms)?;
    out.set_item("iterations", d.iterations)?;
    let arrays = |v: &[nalgebra::DVector<f64>]| -> Vec<Bound<'py, numpy::PyArray1<f64>>> {
        v.iter().map(|x| convert::vector(py, x)).collect()
    };
    out.set_item("measured", arrays(&d.measured))?;
    out.set_item("predicted", arrays(&d.predicted))?;
    Ok(out)
}
