//! The free-decay (ring-down) fit: `D_b`, and a check of `K_b`, from the base's motion
//! after a push at one held posture.
//!
//! With the arm locked at θ, small base motions about the static equilibrium `x_eq` obey
//! the linearised base dynamics
//!
//! ```text
//! M_bb δẍ + D_b δẋ + (K_b + H_g) δx = 0,       y(t) = x_eq + δx(t) + noise
//! ```
//!
//! (`M_bb`: the base block of the mass matrix at `(x_eq, θ)`, `H_g`: the gravity Hessian;
//! both from the model). The fit is output-error, so noise on `y` does not bias it: the
//! unknowns — the entries of `D_b`, optionally of `K_b`, the initial state `(δx₀, δẋ₀)`
//! and `x_eq` itself — are fitted by Levenberg–Marquardt to the samples, the model
//! response being `δs_k = e^{A·kΔt} δs₀` with `A = [[0, I], [−M⁻¹(K_b + H_g), −M⁻¹D_b]]`
//! (exact for the linear model, no integration error). Derivatives by central
//! differences (a few dozen unknowns at most). The modal frequencies and damping ratios
//! are the eigenvalues of `A` at the fit; the fitted `K_b` checks the static one against
//! `M_bb ω²`.

use nalgebra::{DMatrix, DVector, Vector6};
use serde::Serialize;

use super::equilibrium::StaticEquilibrium;
use super::levenberg;
use super::parameters::StiffnessParameters;
use super::uncertainty::{self, Covariance, Estimate, DEFAULT_MAX_RELATIVE_STD};
use super::IdentifyError;
use crate::{mass_matrix, Data, Model};

/// Settings of [`fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct DecaySettings {
    /// Sensor noise per base coordinate (m, rad; one standard deviation).
    pub noise: Vec<f64>,
    /// Also fit `K_b` (a check against the static fit); else it is the model's.
    pub fit_stiffness: bool,
    /// Largest relative standard deviation of a reported direction of `D_b` (and `K_b`).
    pub max_relative_std: f64,
    /// Levenberg–Marquardt iterations at most.
    pub max_iterations: usize,
}

impl Default for DecaySettings {
    fn default() -> Self {
        Self {
            noise: Vec::new(),
            fit_stiffness: true,
            max_relative_std: DEFAULT_MAX_RELATIVE_STD,
            max_iterations: 200,
        }
    }
}

/// One mode of the linearised base.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Mode {
    /// Undamped natural frequency (Hz).
    pub frequency_hz: f64,
    /// Damping ratio ζ (1).
    pub damping_ratio: f64,
}

/// The result of [`fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct DecayFit {
    /// The identified `D_b` (m×m; N·s/m, N·m·s/rad).
    pub damping: DMatrix<f64>,
    /// The `K_b` of the ring-down (the model's when not fitted).
    pub stiffness: DMatrix<f64>,
    /// The estimated entries: `D_b`'s, then `K_b`'s if fitted.
    pub estimates: Vec<Estimate>,
    /// The fitted equilibrium `x_eq` (m, rad).
    pub equilibrium: DVector<f64>,
    /// The modes at the fit, by frequency.
    pub modes: Vec<Mode>,
    /// The model's response at the samples (m, rad).
    pub predicted: Vec<DVector<f64>>,
    /// The measured samples (m, rad).
    pub measured: Vec<DVector<f64>>,
    /// Covariance of all unknowns (damping, stiffness, initial state, equilibrium).
    pub covariance: Covariance,
    /// Root-mean-square whitened residual.
    pub residual_rms: f64,
    /// Iterations taken.
    pub iterations: usize,
}

/// `e^A` by scaling and squaring with a Taylor series.
fn expm(a: &DMatrix<f64>) -> DMatrix<f64> {
    let norm = a.abs().row_sum().max();
    let squarings = if norm > 0.5 { (norm / 0.5).log2().ceil() as i32 } else { 0 };
    let scaled = a / 2f64.powi(squarings);
    let n = a.nrows();
    let mut sum = DMatrix::identity(n, n);
    let mut term = DMatrix::identity(n, n);
    for k in 1..=20 {
        term = &term * &scaled / k as f64;
        sum += &term;
    }
    for _ in 0..squarings {
        sum = &sum * &sum;
    }
    sum
}

struct Problem<'a> {
    damping: StiffnessParameters,
    stiffness: StiffnessParameters,
    fit_stiffness: bool,
    mass_inverse: DMatrix<f64>,
    gravity_hessian: DMatrix<f64>,
    dt: f64,
    samples: &'a [DVector<f64>],
    noise: &'a [f64],
}

impl Problem<'_> {
    fn split(&self, u: &DVector<f64>) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, DVector<f64>) {
        let m = self.mass_inverse.nrows();
        let nd = self.damping.len();
        let d = self.damping.matrix(&u.rows(0, nd).into_owned());
        let mut at = nd;
        let k = if self.fit_stiffness {
            let ns = self.stiffness.len();
            at += ns;
            self.stiffness.matrix(&u.rows(nd, ns).into_owned())
        } else {
            self.stiffness.nominal().clone()
        };
        let s0 = u.rows(at, 2 * m).into_owned();
        let eq = u.rows(at + 2 * m, m).into_owned();
        (d, k, s0, eq)
    }

    fn system(&self, d: &DMatrix<f64>, k: &DMatrix<f64>) -> DMatrix<f64> {
        let m = self.mass_inverse.nrows();
        let mut a = DMatrix::zeros(2 * m, 2 * m);
        a.view_mut((0, m), (m, m)).fill_with_identity();
        a.view_mut((m, 0), (m, m)).copy_from(&(-&self.mass_inverse * (k + &self.gravity_hessian)));
        a.view_mut((m, m), (m, m)).copy_from(&(-&self.mass_inverse * d));
        a
    }

    fn response(&self, u: &DVector<f64>) -> Vec<DVector<f64>> {
        let m = self.mass_inverse.nrows();
        let (d, k, s0, eq) = self.split(u);
        let phi = expm(&(self.system(&d, &k) * self.dt));
        let mut s = s0;
        let mut out = Vec::with_capacity(self.samples.len());
        for _ in self.samples {
            out.push(&eq + s.rows(0, m));
            s = &phi * s;
        }
        out
    }

    fn residual(&self, u: &DVector<f64>) -> DVector<f64> {
        let m = self.mass_inverse.nrows();
        let y = self.response(u);
        DVector::from_iterator(
            m * y.len(),
            y.iter()
                .zip(self.samples)
                .flat_map(|(p, s)| (0..m).map(move |j| (s[j] - p[j]) / self.noise[j])),
        )
    }

    fn jacobian(&self, u: &DVector<f64>, scales: &[f64]) -> DMatrix<f64> {
        let n = self.samples.len() * self.mass_inverse.nrows();
        let mut jac = DMatrix::zeros(n, u.len());
        for c in 0..u.len() {
            let h = 1e-6 * scales[c];
            let (mut up, mut dn) = (u.clone(), u.clone());
            up[c] += h;
            dn[c] -= h;
            jac.set_column(c, &((self.residual(&up) - self.residual(&dn)) / (2.0 * h)));
        }
        jac
    }
}

/// Fits `D_b` (and, with `fit_stiffness`, `K_b`) to a ring-down of the base at arm angles
/// `theta`, sampled every `dt` seconds (`samples[k]` at `k·dt`, m and rad), on `model`
/// (its `K_b` the static fit's, its `D_b` the starting guess; `damping` and `stiffness`
/// say which entries are estimated, from [`StiffnessParameters::damping`] and
/// [`StiffnessParameters::new`]).
///
/// # Errors
/// Lengths and non-finite values, fewer than 10 samples, no static equilibrium at `theta`,
/// and the fit's [`IdentifyError`]s (too few samples, rank-deficient or unobservable
/// damping, a fitted `D_b` that is not positive definite, no convergence).
pub fn fit(
    model: &Model,
    theta: &DVector<f64>,
    dt: f64,
    samples: &[DVector<f64>],
    damping: &StiffnessParameters,
    stiffness: &StiffnessParameters,
    settings: &DecaySettings,
) -> Result<DecayFit, IdentifyError> {
    let m = model.base_dof();
    if theta.len() != model.arm_dof() {
        return Err(IdentifyError::WrongLength {
            what: "ring-down posture".into(),
            expected: model.arm_dof(),
            got: theta.len(),
        });
    }
    if settings.noise.len() != m {
        return Err(IdentifyError::WrongLength {
            what: "noise (one per base coordinate)".into(),
            expected: m,
            got: settings.noise.len(),
        });
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(IdentifyError::InvalidSetting {
            setting: "dt",
            value: dt,
            reason: "must be finite and positive",
        });
    }
    if samples.len() < 10 {
        return Err(IdentifyError::TooFewPostures {
            postures: samples.len(),
            equations: samples.len() * m,
            parameters: 10,
        });
    }
    for (k, y) in samples.iter().enumerate() {
        if y.len() != m {
            return Err(IdentifyError::WrongLength {
                what: format!("sample {k}"),
                expected: m,
                got: y.len(),
            });
        }
        if y.iter().any(|v| !v.is_finite()) {
            return Err(IdentifyError::NonFinite { posture: k, what: "a ring-down sample".into() });
        }
    }
    let frame = model.tool_frame().unwrap_or(model.frames().len() - 1);
    let mut eq = StaticEquilibrium::new(model, frame);
    let x_eq = eq
        .solve(model.base_stiffness(), theta, &Vector6::zeros())
        .map_err(|reason| IdentifyError::NoEquilibrium { posture: 0, reason })?;
    let gravity_hessian = -eq.load_derivative(&x_eq, theta, &Vector6::zeros());
    let mut data = Data::new(model);
    let mut q = DVector::zeros(model.dof());
    q.rows_mut(0, m).copy_from(&x_eq);
    q.rows_mut(m, model.arm_dof()).copy_from(theta);
    let mbb = mass_matrix(model, &mut data, &q).view((0, 0), (m, m)).into_owned();
    let mass_inverse = mbb.clone().try_inverse().ok_or(IdentifyError::NoEquilibrium {
        posture: 0,
        reason: "the base block of the mass matrix is singular".into(),
    })?;
    let problem = Problem {
        damping: damping.clone(),
        stiffness: stiffness.clone(),
        fit_stiffness: settings.fit_stiffness,
        mass_inverse,
        gravity_hessian,
        dt,
        samples,
        noise: &settings.noise,
    };
    // Start: the model's D_b and K_b, the mean of the last fifth as the equilibrium, the
    // first sample and difference as the initial state.
    let tail = &samples[samples.len() * 4 / 5..];
    let mean = tail.iter().fold(DVector::zeros(m), |a, y| a + y) / tail.len() as f64;
    let x0 = &samples[0] - &mean;
    let v0 = (&samples[1] - &samples[0]) / dt;
    let mut u = Vec::new();
    u.extend(damping.values(model.base_damping()).iter());
    if settings.fit_stiffness {
        u.extend(stiffness.values(model.base_stiffness()).iter());
    }
    u.extend(x0.iter());
    u.extend(v0.iter());
    u.extend(mean.iter());
    let mut u = DVector::from_vec(u);
    // Scales: a damping entry's critical value 2·sqrt(K M), a stiffness entry's own, the
    // motion's amplitude and rate for the initial state and equilibrium.
    let mut scales = Vec::new();
    let mut names = Vec::new();
    for k in 0..damping.len() {
        let (i, j) = damping.entry(k);
        let crit =
            |a: usize| 2.0 * (model.base_stiffness()[(a, a)].abs() * mbb[(a, a)].abs()).sqrt();
        scales.push((crit(i) * crit(j)).sqrt().max(1e-12));
        names.push(damping.name(k));
    }
    if settings.fit_stiffness {
        for k in 0..stiffness.len() {
            scales.push(stiffness.scale(k));
            names.push(stiffness.name(k));
        }
    }
    let joints = stiffness.joint_names();
    for (what, factor) in [("initial_deflection", 1.0), ("initial_rate", 0.0), ("equilibrium", 1.0)]
    {
        for j in 0..m {
            let amp = samples
                .iter()
                .map(|y| (y[j] - mean[j]).abs())
                .fold(0.0, f64::max)
                .max(settings.noise[j]);
            let omega = (model.base_stiffness()[(j, j)].abs() / mbb[(j, j)].abs()).sqrt();
            scales.push(if factor == 0.0 { amp * omega } else { amp });
            names.push(format!("{what}[{}]", joints[j]));
        }
    }
    let judged = damping.len() + if settings.fit_stiffness { stiffness.len() } else { 0 };
    let hints = vec![None; u.len()];
    let scale = DVector::from_column_slice(&scales);
    let mut res = problem.residual(&u);
    let mut cost = res.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    loop {
        if iterations == settings.max_iterations {
            return Err(IdentifyError::NoConvergence { what: "ring-down", iterations });
        }
        iterations += 1;
        let jac = problem.jacobian(&u, &scales);
        let step = levenberg::damped_step(&u, cost, &mut lambda, &jac, &res, &scale, |trial| {
            let r = problem.residual(trial);
            Some((r.norm_squared(), r))
        });
        let Some(step) = step else { break };
        let converged = (cost - step.cost) <= 1e-12 * cost;
        (u, res, cost) = (step.u, step.extra, step.cost);
        if converged {
            break;
        }
    }
    let jac = problem.jacobian(&u, &scales);
    let s2 = uncertainty::reduced_chi2(&res, u.len());
    let covariance = uncertainty::analyze(
        &jac,
        s2,
        &scales,
        &names,
        &hints,
        settings.max_relative_std,
        judged,
        1,
    )?;
    let (d, k, _, equilibrium) = problem.split(&u);
    super::check_positive_definite(&d, joints).map_err(|e| match e {
        IdentifyError::NotPositiveDefinite { min_eigenvalue, direction } => {
            IdentifyError::NotPositiveDefinite {
                min_eigenvalue,
                direction: format!("{direction} (of D_b)"),
            }
        }
        other => other,
    })?;
    if settings.fit_stiffness {
        super::check_positive_definite(&k, joints)?;
    }
    let mut estimates: Vec<Estimate> = (0..damping.len())
        .map(|c| covariance.estimate(c, names[c].clone(), damping.unit(c), u[c]))
        .collect();
    if settings.fit_stiffness {
        let nd = damping.len();
        estimates.extend((0..stiffness.len()).map(|c| {
            covariance.estimate(nd + c, names[nd + c].clone(), stiffness.unit(c), u[nd + c])
        }));
    }
    let a = problem.system(&d, &k);
    let eig = a.complex_eigenvalues();
    let mode = |w: f64, zeta: f64| Mode {
        frequency_hz: w / (2.0 * std::f64::consts::PI),
        damping_ratio: zeta,
    };
    let mut modes: Vec<Mode> = eig
        .iter()
        .filter(|l| l.im > 1e-9 * l.norm())
        .map(|l| mode(l.norm(), if l.norm() > 0.0 { -l.re / l.norm() } else { 0.0 }))
        .collect();
    // Overdamped modes: two real poles λ₁, λ₂ per mode, ω = sqrt(λ₁λ₂), ζ = −(λ₁+λ₂)/2ω.
    let mut real: Vec<f64> =
        eig.iter().filter(|l| l.im.abs() <= 1e-9 * l.norm()).map(|l| l.re).collect();
    real.sort_by(f64::total_cmp);
    for pair in real.chunks(2) {
        if let [a, b] = pair {
            let w = (a * b).abs().sqrt();
            modes.push(mode(w, if w > 0.0 { -(a + b) / (2.0 * w) } else { 0.0 }));
        }
    }
    modes.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
    Ok(DecayFit {
        predicted: problem.response(&u),
        measured: samples.to_vec(),
        damping: d,
        stiffness: k,
        estimates,
        equilibrium,
        modes,
        covariance,
        residual_rms: (res.norm_squared() / res.len() as f64).sqrt(),
        iterations,
    })
}
