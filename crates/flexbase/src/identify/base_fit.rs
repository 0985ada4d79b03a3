//! The static fit from measured base deflections (IMU, motion capture): weighted linear
//! least squares in the entries of `K_b`, with unknown sensor zeros.
//!
//! At posture i the measured deflection is `y_i = x_i + o + n_i` (o: the sensor's unknown
//! zero on the coordinates that have one, zero elsewhere; n_i: noise with standard
//! deviations σ). The equilibrium gives one equation per base row:
//!
//! ```text
//! e_i(p, o) = K_b(p) (y_i − o) − b(y_i − o, θ_i, w_i) = 0,   b = J_bᵀw − g_b
//! ```
//!
//! linear in `p` (and exactly so without offsets). The noise enters `e_i` as
//! `H_i n_i` with `H_i = K_b + H_g − ∂(J_bᵀw)/∂x`, so each posture is whitened with
//! `(H_i Σ Hᵢᵀ)^{-1/2}` (at the current estimate): the weighted fit is then the
//! maximum-likelihood fit to first order, and [`super::uncertainty::analyze`] gives its
//! covariance. Gauss–Newton iterates the weights and the offsets (bilinear in `K_b o`) to
//! convergence, 2–5 iterations.
//!
//! Rows of the equation that contain no unknown (a base coordinate held fixed, without an
//! offset) are left out. The fit is not clipped to positive definite: a fitted `K_b` that
//! is not SPD is [`IdentifyError::NotPositiveDefinite`], because clipping would hide that
//! the data contradict the model.

use nalgebra::{DMatrix, DVector};

use super::equilibrium::StaticEquilibrium;
use super::parameters::{coordinate_unit, StiffnessParameters};
use super::uncertainty::{self, DEFAULT_MAX_RELATIVE_STD};
use super::{check_positive_definite, IdentifyError, StaticPosture, StiffnessFit};
use crate::Model;

/// Settings of [`fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct BaseFitSettings {
    /// Standard deviation of the deflection sensor per base coordinate (m, rad).
    pub noise: Vec<f64>,
    /// Base coordinates (indices from 0) whose sensor zero is unknown (e.g. heave from
    /// motion capture): an offset is fitted for each.
    pub offsets: Vec<usize>,
    /// Largest relative standard deviation of a reported direction
    /// ([`super::uncertainty`]).
    pub max_relative_std: f64,
    /// Gauss–Newton iterations at most.
    pub max_iterations: usize,
}

impl Default for BaseFitSettings {
    fn default() -> Self {
        Self {
            noise: Vec::new(),
            offsets: Vec::new(),
            max_relative_std: DEFAULT_MAX_RELATIVE_STD,
            max_iterations: 30,
        }
    }
}

/// Checks postures and measurements: lengths and finiteness.
pub(crate) fn check_postures(
    model: &Model,
    postures: &[StaticPosture],
    measured: &[DVector<f64>],
    measured_len: usize,
    what: &str,
) -> Result<(), IdentifyError> {
    if measured.len() != postures.len() {
        return Err(IdentifyError::WrongLength {
            what: format!("{what} (one per posture)"),
            expected: postures.len(),
            got: measured.len(),
        });
    }
    for (i, (p, y)) in postures.iter().zip(measured).enumerate() {
        if p.theta.len() != model.arm_dof() {
            return Err(IdentifyError::WrongLength {
                what: format!("posture {i}: arm angles"),
                expected: model.arm_dof(),
                got: p.theta.len(),
            });
        }
        if y.len() != measured_len {
            return Err(IdentifyError::WrongLength {
                what: format!("posture {i}: {what}"),
                expected: measured_len,
                got: y.len(),
            });
        }
        if p.theta.iter().any(|v| !v.is_finite()) {
            return Err(IdentifyError::NonFinite { posture: i, what: "an arm angle".into() });
        }
        if p.wrench.iter().any(|v| !v.is_finite()) {
            return Err(IdentifyError::NonFinite { posture: i, what: "the wrench".into() });
        }
        if y.iter().any(|v| !v.is_finite()) {
            return Err(IdentifyError::NonFinite { posture: i, what: format!("the {what}") });
        }
    }
    Ok(())
}

/// Per base coordinate, a physical reason it may be undetermined, from the loads `b_i`:
/// never loaded, or loaded the same in every posture (then its offset and stiffness
/// cannot be told apart).
pub(crate) fn load_hints(
    params: &StiffnessParameters,
    loads: &[DVector<f64>],
) -> (Vec<Option<String>>, Vec<Option<String>>) {
    let m = params.base_dof();
    let k = params.nominal();
    let defl = |b: f64, j: usize| b.abs() / k[(j, j)].abs().max(1e-300);
    let overall = loads
        .iter()
        .flat_map(|b| (0..m).map(move |j| defl(b[j], j)))
        .fold(0.0_f64, f64::max)
        .max(1e-300);
    let names = params.joint_names();
    let mut unloaded = vec![None; m];
    let mut constant = vec![None; m];
    for j in 0..m {
        let max = loads.iter().map(|b| defl(b[j], j)).fold(0.0, f64::max);
        let (lo, hi) = loads
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), b| (lo.min(b[j]), hi.max(b[j])));
        if max <= 1e-6 * overall {
            unloaded[j] = Some(format!(
                "no posture loads {}: gravity alone never does; apply a known force or moment along it, or hold it fixed",
                names[j]
            ));
        } else if defl(hi - lo, j) <= 1e-6 * overall {
            constant[j] = Some(format!(
                "the load on {} is the same in every posture, so its sensor zero and its stiffness cannot be told apart; vary the payload or the applied force",
                names[j]
            ));
        }
    }
    (unloaded, constant)
}

/// Fits the free entries of `K_b` (`params`, built from the nominal `model`) to the
/// measured base deflections `measured[i]` (m, rad; all m coordinates) at `postures`.
///
/// # Errors
/// Lengths and non-finite values; [`IdentifyError::TooFewPostures`],
/// [`IdentifyError::RankDeficient`], [`IdentifyError::Unobservable`],
/// [`IdentifyError::NotPositiveDefinite`], [`IdentifyError::NoConvergence`],
/// [`IdentifyError::NoEquilibrium`] (for the predicted deflections).
pub fn fit(
    model: &Model,
    params: &StiffnessParameters,
    postures: &[StaticPosture],
    measured: &[DVector<f64>],
    settings: &BaseFitSettings,
) -> Result<StiffnessFit, IdentifyError> {
    let m = model.base_dof();
    check_postures(model, postures, measured, m, "measured base deflection")?;
    if settings.noise.len() != m {
        return Err(IdentifyError::WrongLength {
            what: "noise (one standard deviation per base coordinate)".into(),
            expected: m,
            got: settings.noise.len(),
        });
    }
    if let Some(&s) = settings.noise.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
        return Err(IdentifyError::InvalidSetting {
            setting: "noise",
            value: s,
            reason: "must be finite and positive",
        });
    }
    if let Some(&j) = settings.offsets.iter().find(|&&j| j >= m) {
        return Err(IdentifyError::InvalidSetting {
            setting: "offsets",
            value: j as f64,
            reason: "must be base coordinates",
        });
    }
    let frame = model.tool_frame().unwrap_or(model.frames().len() - 1);
    let mut eq = StaticEquilibrium::new(model, frame);
    let offsets = &settings.offsets;
    let (np, no) = (params.len(), offsets.len());
    let rows: Vec<usize> = (0..m).filter(|&j| params.involves(j) || offsets.contains(&j)).collect();
    let joint_names = params.joint_names();
    let mut names: Vec<String> = (0..np).map(|k| params.name(k)).collect();
    names.extend(offsets.iter().map(|&j| format!("offset[{}]", joint_names[j])));
    let mut scales: Vec<f64> = (0..np).map(|k| params.scale(k)).collect();
    for &j in offsets {
        // An offset's natural scale: the size of the measured deflection.
        let rms = (measured.iter().map(|y| y[j] * y[j]).sum::<f64>()
            / measured.len().max(1) as f64)
            .sqrt();
        scales.push(rms.max(settings.noise[j]));
    }
    let mut p = params.values(params.nominal());
    let mut o = DVector::zeros(no);
    let sigma2 =
        DMatrix::from_diagonal(&DVector::from_iterator(m, settings.noise.iter().map(|s| s * s)));
    let mut iterations = 0;
    let mut checked = false;
    let (jac, res, loads) = loop {
        let k_b = params.matrix(&p);
        let (jac, res, loads) =
            assemble(&mut eq, params, postures, measured, offsets, &rows, &k_b, &o, &sigma2)?;
        let hints = hint_lists(params, offsets, &loads);
        if !checked {
            // An offset on a coordinate whose load never changes is exactly inseparable
            // from its stiffness, however many postures: say so before the noise (which
            // makes the columns differ a little) can hide it.
            let (_, constant) = load_hints(params, &loads);
            let stuck: Vec<String> = offsets
                .iter()
                .filter_map(|&j| {
                    constant[j]
                        .as_ref()
                        .map(|h| format!("K[{0},{0}] with offset[{0}] ({h})", joint_names[j]))
                })
                .collect();
            if !stuck.is_empty() {
                return Err(IdentifyError::RankDeficient { directions: stuck });
            }
            // The design alone, before any step, with the stated noise taken as right: a
            // direction it cannot fix is not fitted at all (the fit would wander there).
            uncertainty::analyze(
                &jac,
                1.0,
                &scales,
                &names,
                &hints,
                settings.max_relative_std,
                np,
                postures.len(),
            )?;
            checked = true;
        }
        if iterations == settings.max_iterations {
            return Err(IdentifyError::NoConvergence { what: "base-deflection", iterations });
        }
        let step =
            jac.clone().svd(true, true).solve(&(-&res), 1e-14).map_err(|_| {
                IdentifyError::NoConvergence { what: "base-deflection", iterations }
            })?;
        iterations += 1;
        let mut small = true;
        for k in 0..np {
            p[k] += step[k];
            small &= step[k].abs() <= 1e-10 * scales[k];
        }
        for k in 0..no {
            o[k] += step[np + k];
            small &= step[np + k].abs() <= 1e-10 * scales[np + k];
        }
        if p.iter().chain(o.iter()).any(|v| !v.is_finite()) {
            return Err(IdentifyError::NoConvergence { what: "base-deflection", iterations });
        }
        if small {
            let k_b = params.matrix(&p);
            break assemble(
                &mut eq, params, postures, measured, offsets, &rows, &k_b, &o, &sigma2,
            )?;
        }
    };
    let hints = hint_lists(params, offsets, &loads);
    let s2 = uncertainty::reduced_chi2(&res, np + no);
    let covariance = uncertainty::analyze(
        &jac,
        s2,
        &scales,
        &names,
        &hints,
        settings.max_relative_std,
        np,
        postures.len(),
    )?;
    let stiffness = params.matrix(&p);
    check_positive_definite(&stiffness, joint_names)?;
    let parameters =
        (0..np).map(|k| covariance.estimate(k, names[k].clone(), params.unit(k), p[k])).collect();
    let kinds = params.joint_kinds();
    let offset_estimates = offsets
        .iter()
        .enumerate()
        .map(|(k, &j)| {
            covariance.estimate(np + k, names[np + k].clone(), coordinate_unit(kinds[j]), o[k])
        })
        .collect();
    let mut predicted = Vec::new();
    let mut deflection = Vec::new();
    for (i, pose) in postures.iter().enumerate() {
        let x = eq
            .solve(&stiffness, &pose.theta, &pose.wrench)
            .map_err(|reason| IdentifyError::NoEquilibrium { posture: i, reason })?;
        let mut y = x.clone();
        for (k, &j) in offsets.iter().enumerate() {
            y[j] += o[k];
        }
        predicted.push(y);
        deflection.push(x);
    }
    Ok(StiffnessFit {
        stiffness,
        parameters,
        offsets: offset_estimates,
        covariance,
        predicted,
        measured: measured.to_vec(),
        deflection,
        residual_rms: (res.norm_squared() / res.len() as f64).sqrt(),
        iterations,
    })
}

/// Hints per unknown: the stiffness entries' (from their coordinates' loads), then the
/// offsets'.
fn hint_lists(
    params: &StiffnessParameters,
    offsets: &[usize],
    loads: &[DVector<f64>],
) -> Vec<Option<String>> {
    let (unloaded, constant) = load_hints(params, loads);
    let mut hints: Vec<Option<String>> = (0..params.len())
        .map(|k| {
            let (i, j) = params.entry(k);
            unloaded[i].clone().or_else(|| unloaded[j].clone()).or_else(|| constant[i].clone())
        })
        .collect();
    hints.extend(offsets.iter().map(|&j| constant[j].clone().or_else(|| unloaded[j].clone())));
    hints
}

/// The whitened Jacobian and residual of the equations at `(p, o)`, and the loads.
#[allow(clippy::type_complexity)]
fn assemble(
    eq: &mut StaticEquilibrium,
    params: &StiffnessParameters,
    postures: &[StaticPosture],
    measured: &[DVector<f64>],
    offsets: &[usize],
    rows: &[usize],
    k_b: &DMatrix<f64>,
    o: &DVector<f64>,
    sigma2: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DVector<f64>, Vec<DVector<f64>>), IdentifyError> {
    let (np, no, nr) = (params.len(), offsets.len(), rows.len());
    let mut jac = DMatrix::zeros(nr * postures.len(), np + no);
    let mut res = DVector::zeros(nr * postures.len());
    let mut loads = Vec::with_capacity(postures.len());
    for (i, (pose, y)) in postures.iter().zip(measured).enumerate() {
        let mut x = y.clone();
        for (k, &j) in offsets.iter().enumerate() {
            x[j] -= o[k];
        }
        let b = eq.base_load(&x, &pose.theta, &pose.wrench);
        let h = eq.residual_jacobian(k_b, &x, &pose.theta, &pose.wrench);
        let e = k_b * &x - &b;
        let cov = &h * sigma2 * h.transpose();
        let cov_r = DMatrix::from_fn(nr, nr, |a, c| cov[(rows[a], rows[c])]);
        let Some(chol) = cov_r.cholesky() else {
            return Err(IdentifyError::NoEquilibrium {
                posture: i,
                reason: "the equation's noise covariance is singular (K_b + H_g singular)".into(),
            });
        };
        let l = chol.l();
        let whiten = |v: DVector<f64>| -> DVector<f64> {
            let vr = DVector::from_fn(nr, |a, _| v[rows[a]]);
            l.solve_lower_triangular(&vr).expect("a Cholesky factor is invertible")
        };
        res.rows_mut(i * nr, nr).copy_from(&whiten(e));
        for k in 0..np {
            jac.view_mut((i * nr, k), (nr, 1)).copy_from(&whiten(params.basis_times(k, &x)));
        }
        for (k, &j) in offsets.iter().enumerate() {
            jac.view_mut((i * nr, np + k), (nr, 1)).copy_from(&whiten(-h.column(j).into_owned()));
        }
        loads.push(b);
    }
    Ok((jac, res, loads))
}
