//! The static fit from tool poses only (laser tracker, motion capture on the flange):
//! Levenberg–Marquardt on the tool-pose residuals, with derivatives through the
//! equilibrium by the implicit-function theorem.
//!
//! For a candidate `K_b(p)` the base deflection at posture i is the equilibrium
//! `x_i(p)` ([`StaticEquilibrium::solve`]) and the tool pose is `f(x_i, θ_i)`. Residuals,
//! whitened by the tracker's noise (σ_p in m, σ_r in rad):
//!
//! ```text
//! r_pos,i = (y_pos,i − c − p_tool(x_i, θ_i)) / σ_p          (c: unknown tracker offset, optional)
//! r_rot,i = log(R_meas,i R_tool(x_i, θ_i)ᵀ) / σ_r           (world rotation vector)
//! ∂x_i/∂p_k = −H_i⁻¹ E_k x_i                               (implicit-function theorem)
//! ∂r_pos/∂p = −J_lin,b ∂x_i/∂p / σ_p
//! ∂r_rot/∂p = −J_r⁻¹(r) J_ang,b ∂x_i/∂p / σ_r                (J_r: right Jacobian of SO(3))
//! ```
//!
//! The tests check these derivatives against central differences of the residual. The
//! covariance and observability are [`super::uncertainty::analyze`]'s.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

use super::base_fit::check_postures;
use super::equilibrium::StaticEquilibrium;
use super::levenberg;
use super::parameters::StiffnessParameters;
use super::uncertainty::{self, DEFAULT_MAX_RELATIVE_STD};
use super::{check_positive_definite, IdentifyError, StaticPosture, StiffnessFit};
use crate::Model;

/// One measured tool pose (world frame).
#[derive(Clone, Debug, PartialEq)]
pub struct ToolMeasurement {
    /// Tool frame origin (m, world).
    pub position: Vector3<f64>,
    /// Tool frame orientation (world), if the sensor measures it.
    pub rotation: Option<Matrix3<f64>>,
}

/// Settings of [`fit`].
#[derive(Clone, Debug, PartialEq)]
pub struct ToolFitSettings {
    /// Standard deviation of each measured position coordinate (m).
    pub position_noise: f64,
    /// Standard deviation of each measured rotation-vector coordinate (rad).
    pub rotation_noise: f64,
    /// Fit an unknown constant position offset of the tracker (3 unknowns, m, world).
    pub tracker_offset: bool,
    /// Largest relative standard deviation of a reported direction.
    pub max_relative_std: f64,
    /// Levenberg–Marquardt iterations at most.
    pub max_iterations: usize,
}

impl Default for ToolFitSettings {
    fn default() -> Self {
        Self {
            position_noise: 1e-4,
            rotation_noise: 1e-4,
            tracker_offset: false,
            max_relative_std: DEFAULT_MAX_RELATIVE_STD,
            max_iterations: 100,
        }
    }
}

/// `J_r⁻¹(r)`, the inverse right Jacobian of SO(3) at rotation vector `r`.
fn inverse_right_jacobian(r: &Vector3<f64>) -> Matrix3<f64> {
    let theta = r.norm();
    let k = r.cross_matrix();
    let c = if theta < 1e-6 {
        1.0 / 12.0
    } else {
        1.0 / (theta * theta) - (1.0 + theta.cos()) / (2.0 * theta * theta.sin())
    };
    Matrix3::identity() + 0.5 * k + c * k * k
}

/// The rotation vector of the rotation matrix `r` (rad), accurate for small angles too
/// (an `acos` of the trace loses half the digits near the identity: a 10⁻⁸ rad noise floor
/// that would stall the fit).
pub(crate) fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) * 0.5;
    let s = v.norm();
    let c = 0.5 * (r.trace() - 1.0);
    if s < 1e-300 {
        return if c > 0.0 {
            Vector3::zeros()
        } else {
            Rotation3::from_matrix_unchecked(*r).scaled_axis()
        };
    }
    let theta = s.atan2(c);
    if c < -0.9 {
        // Near π the skew part is small: nalgebra's eigen-based axis is the stable one.
        return Rotation3::from_matrix_unchecked(*r).scaled_axis();
    }
    v * (theta / s)
}

/// The residual problem: model, data and the layout of the unknowns.
pub struct ToolProblem<'a> {
    eq: StaticEquilibrium,
    params: &'a StiffnessParameters,
    postures: &'a [StaticPosture],
    measured: &'a [ToolMeasurement],
    settings: &'a ToolFitSettings,
}

impl<'a> ToolProblem<'a> {
    /// The problem for `model` (its tool frame measured), `params`, `postures` and
    /// `measured` poses.
    ///
    /// # Errors
    /// Lengths, non-finite values, a model without a tool frame, bad noise.
    pub fn new(
        model: &Model,
        params: &'a StiffnessParameters,
        postures: &'a [StaticPosture],
        measured: &'a [ToolMeasurement],
        settings: &'a ToolFitSettings,
    ) -> Result<Self, IdentifyError> {
        let flat: Vec<DVector<f64>> = measured.iter().map(flatten).collect();
        if measured.len() == postures.len() {
            for (i, y) in flat.iter().enumerate() {
                if y.iter().any(|v| !v.is_finite()) {
                    return Err(IdentifyError::NonFinite {
                        posture: i,
                        what: "the measured tool pose".into(),
                    });
                }
            }
        }
        let dummy: Vec<DVector<f64>> = flat.iter().map(|_| DVector::zeros(0)).collect();
        check_postures(model, postures, &dummy, 0, "measured tool pose")?;
        for (setting, value) in [
            ("position_noise", settings.position_noise),
            ("rotation_noise", settings.rotation_noise),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(IdentifyError::InvalidSetting {
                    setting,
                    value,
                    reason: "must be finite and positive",
                });
            }
        }
        let frame = model.tool_frame().ok_or(IdentifyError::InvalidSetting {
            setting: "tool_frame",
            value: f64::NAN,
            reason: "the model declares no tool frame to measure",
        })?;
        Ok(Self { eq: StaticEquilibrium::new(model, frame), params, postures, measured, settings })
    }

    /// Number of unknowns: stiffness entries, then 3 tracker offsets if fitted.
    pub fn unknowns(&self) -> usize {
        self.params.len() + if self.settings.tracker_offset { 3 } else { 0 }
    }

    /// Number of scalar residuals.
    pub fn residuals(&self) -> usize {
        self.measured.iter().map(|y| if y.rotation.is_some() { 6 } else { 3 }).sum()
    }

    /// The whitened residual at unknowns `u`, with (when `jacobian`) its Jacobian by the
    /// implicit-function theorem, and the equilibria.
    ///
    /// # Errors
    /// No equilibrium at some posture.
    #[allow(clippy::type_complexity)]
    pub fn evaluate(
        &mut self,
        u: &DVector<f64>,
        jacobian: bool,
    ) -> Result<(DVector<f64>, DMatrix<f64>, Vec<DVector<f64>>), IdentifyError> {
        let np = self.params.len();
        let k_b = self.params.matrix(&u.rows(0, np).into_owned());
        let offset = if self.settings.tracker_offset {
            Vector3::new(u[np], u[np + 1], u[np + 2])
        } else {
            Vector3::zeros()
        };
        let (sp, sr) = (self.settings.position_noise, self.settings.rotation_noise);
        let mut res = DVector::zeros(self.residuals());
        let mut jac = DMatrix::zeros(if jacobian { self.residuals() } else { 0 }, self.unknowns());
        let mut xs = Vec::with_capacity(self.postures.len());
        let mut row = 0;
        for (i, (pose, y)) in self.postures.iter().zip(self.measured).enumerate() {
            let x = self
                .eq
                .solve(&k_b, &pose.theta, &pose.wrench)
                .map_err(|reason| IdentifyError::NoEquilibrium { posture: i, reason })?;
            let (p_tool, r_tool) = self.eq.tool_pose(&x, &pose.theta);
            let r_pos = (y.position - offset - p_tool) / sp;
            res.rows_mut(row, 3).copy_from(&r_pos);
            let rot = y.rotation.map(|r_meas| rotation_vector(&(r_meas * r_tool.transpose())));
            if let Some(r) = rot {
                res.rows_mut(row + 3, 3).copy_from(&(r / sr));
            }
            if jacobian {
                let s = self
                    .eq
                    .sensitivity(&k_b, self.params, &x, &pose.theta, &pose.wrench)
                    .map_err(|reason| IdentifyError::NoEquilibrium { posture: i, reason })?;
                let jb = self.eq.tool_base_jacobian(&x, &pose.theta);
                let dp = -(jb.rows(0, 3) * &s) / sp;
                jac.view_mut((row, 0), (3, np)).copy_from(&dp);
                if self.settings.tracker_offset {
                    jac.view_mut((row, np), (3, 3)).copy_from(&(-Matrix3::identity() / sp));
                }
                if let Some(r) = rot {
                    let jr = inverse_right_jacobian(&r);
                    let dr = -(jr * jb.rows(3, 3) * &s) / sr;
                    jac.view_mut((row + 3, 0), (3, np)).copy_from(&dr);
                }
            }
            row += if rot.is_some() { 6 } else { 3 };
            xs.push(x);
        }
        Ok((res, jac, xs))
    }
}

/// A measurement as a vector: position (m), then the rotation vector (rad) if measured.
fn flatten(y: &ToolMeasurement) -> DVector<f64> {
    let mut v = y.position.as_slice().to_vec();
    if let Some(r) = y.rotation {
        v.extend(rotation_vector(&r).iter());
    }
    DVector::from_vec(v)
}

/// Fits the free entries of `K_b` (`params`, from the nominal `model`) to the measured
/// tool poses at `postures`, starting from the nominal `K_b`.
///
/// # Errors
/// As [`ToolProblem::new`]; [`IdentifyError::NoEquilibrium`] at the start,
/// [`IdentifyError::TooFewPostures`], [`IdentifyError::RankDeficient`],
/// [`IdentifyError::Unobservable`], [`IdentifyError::NotPositiveDefinite`],
/// [`IdentifyError::NoConvergence`].
pub fn fit(
    model: &Model,
    params: &StiffnessParameters,
    postures: &[StaticPosture],
    measured: &[ToolMeasurement],
    settings: &ToolFitSettings,
) -> Result<StiffnessFit, IdentifyError> {
    let mut problem = ToolProblem::new(model, params, postures, measured, settings)?;
    let np = params.len();
    let nu = problem.unknowns();
    let mut names: Vec<String> = (0..np).map(|k| params.name(k)).collect();
    let mut scales: Vec<f64> = (0..np).map(|k| params.scale(k)).collect();
    if settings.tracker_offset {
        names.extend(
            ["tracker_offset[x]", "tracker_offset[y]", "tracker_offset[z]"].map(String::from),
        );
        // An offset's scale: the reach of the arm, 1 m.
        scales.extend([1.0; 3]);
    }
    let mut u = DVector::zeros(nu);
    u.rows_mut(0, np).copy_from(&params.values(params.nominal()));
    if settings.tracker_offset {
        // Start the offset at the mean residual of the nominal model.
        let (r, _, _) = problem.evaluate(&u, false)?;
        let mut c = Vector3::zeros();
        for i in 0..measured.len() {
            let row: usize =
                measured[..i].iter().map(|y| if y.rotation.is_some() { 6 } else { 3 }).sum();
            c += Vector3::new(r[row], r[row + 1], r[row + 2]) * settings.position_noise;
        }
        let c = c / measured.len().max(1) as f64;
        u.rows_mut(np, 3).copy_from(&c);
    }
    let hints: Vec<Option<String>> = vec![None; nu];
    let scale = DVector::from_column_slice(&scales);
    let (mut res, mut jac, _) = problem.evaluate(&u, true)?;
    // The design alone at the nominal K_b, the stated noise taken as right.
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
    let mut cost = res.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    loop {
        if iterations == settings.max_iterations {
            return Err(IdentifyError::NoConvergence { what: "tool-pose", iterations });
        }
        iterations += 1;
        let step = levenberg::damped_step(&u, cost, &mut lambda, &jac, &res, &scale, |trial| {
            problem.evaluate(trial, false).ok().map(|(r, _, _)| (r.norm_squared(), ()))
        });
        // None: no step, however short, reduces the cost; a minimum to rounding.
        let Some(step) = step else { break };
        // Converged when the cost stops falling, or a nearly undamped step no longer moves
        // the unknowns.
        let tiny = step.dz.norm() <= 1e-10 * (1.0 + u.component_div(&scale).norm());
        let converged = (cost - step.cost) <= 1e-12 * cost || (step.lambda <= 1e-2 && tiny);
        (u, cost) = (step.u, step.cost);
        (res, jac, _) = problem.evaluate(&u, true)?;
        if converged {
            break;
        }
    }
    let (res, jac, xs) = problem.evaluate(&u, true)?;
    let s2 = uncertainty::reduced_chi2(&res, nu);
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
    let p = u.rows(0, np).into_owned();
    let stiffness = params.matrix(&p);
    check_positive_definite(&stiffness, params.joint_names())?;
    let parameters =
        (0..np).map(|k| covariance.estimate(k, names[k].clone(), params.unit(k), p[k])).collect();
    let offsets = (0..nu - np)
        .map(|k| covariance.estimate(np + k, names[np + k].clone(), "m", u[np + k]))
        .collect();
    let offset = if settings.tracker_offset {
        Vector3::new(u[np], u[np + 1], u[np + 2])
    } else {
        Vector3::zeros()
    };
    let mut predicted = Vec::new();
    for (pose, (x, y)) in postures.iter().zip(xs.iter().zip(measured)) {
        let (p_tool, r_tool) = problem.eq.tool_pose(x, &pose.theta);
        predicted.push(flatten(&ToolMeasurement {
            position: p_tool + offset,
            rotation: y.rotation.map(|_| r_tool),
        }));
    }
    Ok(StiffnessFit {
        stiffness,
        parameters,
        offsets,
        covariance,
        predicted,
        measured: measured.iter().map(flatten).collect(),
        deflection: xs,
        residual_rms: (res.norm_squared() / res.len() as f64).sqrt(),
        iterations,
    })
}
