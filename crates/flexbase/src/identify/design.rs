//! Experiment design: which postures to measure so the fit learns most about `K_b`.
//!
//! For each candidate posture i the whitened Jacobian rows `A_i` of the chosen measurement
//! at the nominal `K_b` (in the parameters' natural scales) give its information
//! `A_iᵀA_i`; a D-optimal design maximises `log det Σ_{i∈S} A_iᵀA_i` over sets S of N
//! candidates. The greedy choice adds, one at a time, the candidate with the largest gain
//! `log det(I + A_i F⁻¹ A_iᵀ)` (F: the information so far, started with a ridge of 10⁻⁹
//! of its trace per unknown so the first picks are defined). Greedy selection attains at
//! least `1 − 1/e` of the optimal gain for this submodular criterion; a single exchange
//! pass then swaps any chosen posture for a better unchosen one.
//!
//! The predicted relative standard deviations `sqrt(diag F⁻¹)` (at the stated noise) say
//! before any measurement how well each entry will be known.

use nalgebra::{DMatrix, DVector};

use super::equilibrium::StaticEquilibrium;
use super::parameters::StiffnessParameters;
use super::synth;
use super::tool_fit::{ToolFitSettings, ToolProblem};
use super::{IdentifyError, StaticPosture};
use crate::Model;

/// The measurement a design is for.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Measurement {
    /// Base deflection, with the noise per base coordinate (m, rad).
    Base {
        /// One standard deviation per base coordinate.
        noise: Vec<f64>,
    },
    /// Tool pose: position noise (m) and, if orientation is measured, rotation noise (rad).
    Tool {
        /// Position noise per coordinate.
        position_noise: f64,
        /// Rotation noise per coordinate, if measured.
        rotation_noise: Option<f64>,
    },
}

/// A chosen design.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Indices of the chosen candidates, in the order chosen.
    pub chosen: Vec<usize>,
    /// `log det` of the information of the chosen set (scaled units).
    pub log_det: f64,
    /// Predicted relative standard deviation of each parameter (of its natural scale).
    pub relative_std: Vec<f64>,
}

/// The whitened, scaled information rows of each candidate (rows × parameters).
///
/// # Errors
/// A candidate without equilibrium at the nominal `K_b`, a wrong noise length.
pub fn information_rows(
    model: &Model,
    params: &StiffnessParameters,
    candidates: &[StaticPosture],
    measurement: &Measurement,
) -> Result<Vec<DMatrix<f64>>, IdentifyError> {
    let k = params.nominal().clone();
    let np = params.len();
    let scale =
        DMatrix::from_diagonal(&DVector::from_iterator(np, (0..np).map(|c| params.scale(c))));
    match measurement {
        Measurement::Base { noise } => {
            let m = model.base_dof();
            if noise.len() != m {
                return Err(IdentifyError::WrongLength {
                    what: "noise".into(),
                    expected: m,
                    got: noise.len(),
                });
            }
            let frame = model.tool_frame().unwrap_or(model.frames().len() - 1);
            let mut eq = StaticEquilibrium::new(model, frame);
            let sigma2 =
                DMatrix::from_diagonal(&DVector::from_iterator(m, noise.iter().map(|s| s * s)));
            let rows: Vec<usize> = (0..m).filter(|&j| params.involves(j)).collect();
            candidates
                .iter()
                .enumerate()
                .map(|(i, p)| {
                    let x = eq
                        .solve(&k, &p.theta, &p.wrench)
                        .map_err(|reason| IdentifyError::NoEquilibrium { posture: i, reason })?;
                    let h = eq.residual_jacobian(&k, &x, &p.theta, &p.wrench);
                    let cov = &h * &sigma2 * h.transpose();
                    let cov_r =
                        DMatrix::from_fn(rows.len(), rows.len(), |a, c| cov[(rows[a], rows[c])]);
                    let l = cov_r.cholesky().ok_or(IdentifyError::NoEquilibrium {
                        posture: i,
                        reason: "singular noise covariance".into(),
                    })?;
                    let mut a = DMatrix::zeros(rows.len(), np);
                    for c in 0..np {
                        let e = params.basis_times(c, &x);
                        a.set_column(c, &DVector::from_fn(rows.len(), |r, _| e[rows[r]]));
                    }
                    let white =
                        l.l().solve_lower_triangular(&a).expect("a Cholesky factor is invertible");
                    Ok(white * &scale)
                })
                .collect()
        }
        Measurement::Tool { position_noise, rotation_noise } => {
            let measured =
                synth::tool_poses(model, candidates, 0.0, rotation_noise.map(|_| 0.0), 0)
                    .map_err(|(i, reason)| IdentifyError::NoEquilibrium { posture: i, reason })?;
            let settings = ToolFitSettings {
                position_noise: *position_noise,
                rotation_noise: rotation_noise.unwrap_or(1.0),
                ..Default::default()
            };
            let u = params.values(&k);
            (0..candidates.len())
                .map(|i| {
                    let mut problem = ToolProblem::new(
                        model,
                        params,
                        &candidates[i..=i],
                        &measured[i..=i],
                        &settings,
                    )?;
                    let (_, jac, _) = problem.evaluate(&u, true)?;
                    Ok(jac * &scale)
                })
                .collect()
        }
    }
}

fn log_det(f: &DMatrix<f64>) -> f64 {
    match f.clone().cholesky() {
        Some(c) => 2.0 * c.l().diagonal().iter().map(|d| d.ln()).sum::<f64>(),
        None => f64::NEG_INFINITY,
    }
}

/// Chooses `count` of the candidates' information `rows` ([`information_rows`]) by the
/// greedy D-optimal rule with one exchange pass.
///
/// # Errors
/// [`IdentifyError::TooFewPostures`] when `count` exceeds the candidates or the chosen
/// rows cannot determine every parameter (then no design of that size can).
pub fn plan(rows: &[DMatrix<f64>], count: usize) -> Result<Plan, IdentifyError> {
    let np = rows.first().map_or(0, |r| r.ncols());
    let equations: usize = rows.iter().take(count).map(|r| r.nrows()).sum();
    if count > rows.len() || count == 0 {
        return Err(IdentifyError::TooFewPostures {
            postures: rows.len(),
            equations,
            parameters: np,
        });
    }
    let infos: Vec<DMatrix<f64>> = rows.iter().map(|a| a.transpose() * a).collect();
    let total = infos.iter().fold(DMatrix::zeros(np, np), |acc, f| acc + f);
    let ridge = DMatrix::identity(np, np) * (1e-9 * total.trace() / np as f64).max(1e-300);
    let sum = |set: &[usize]| set.iter().fold(ridge.clone(), |acc, &i| acc + &infos[i]);
    let mut chosen: Vec<usize> = Vec::with_capacity(count);
    for _ in 0..count {
        let base = sum(&chosen);
        let best = (0..rows.len())
            .filter(|i| !chosen.contains(i))
            .map(|i| (i, log_det(&(&base + &infos[i]))))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("count ≤ candidates");
        chosen.push(best.0);
    }
    // One exchange pass: replace each chosen posture by the best unchosen one if better.
    for slot in 0..count {
        let current = log_det(&sum(&chosen));
        let mut best = (chosen[slot], current);
        for i in (0..rows.len()).filter(|i| !chosen.contains(i)) {
            let mut trial = chosen.clone();
            trial[slot] = i;
            let v = log_det(&sum(&trial));
            if v > best.1 {
                best = (i, v);
            }
        }
        chosen[slot] = best.0;
    }
    let f = chosen.iter().fold(DMatrix::zeros(np, np), |acc, &i| acc + &infos[i]);
    let equations: usize = chosen.iter().map(|&i| rows[i].nrows()).sum();
    let inverse = f
        .clone()
        .cholesky()
        .map(|c| c.inverse())
        .ok_or(IdentifyError::TooFewPostures { postures: count, equations, parameters: np })?;
    Ok(Plan {
        log_det: log_det(&f),
        relative_std: (0..np).map(|k| inverse[(k, k)].max(0.0).sqrt()).collect(),
        chosen,
    })
}
