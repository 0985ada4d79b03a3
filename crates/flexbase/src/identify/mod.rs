//! Identification of the elastic base: `K_b` and `D_b` from measurements a user can take,
//! with their uncertainty.
//!
//! The arm is held (by any joint controller) at postures θ_i; at each one the base settles
//! where its spring balances gravity and any known wrench at the tool (NOTES §1 with
//! q̇ = 0, no task potential):
//!
//! ```text
//! K_b x_b,i + g_b(x_b,i, θ_i) = J_bᵀ(x_b,i, θ_i) w_i
//! ```
//!
//! - [`base_fit`]: the base deflection is measured (IMU, motion capture): the equation is
//!   linear in `K_b` — a weighted least-squares fit of its free entries, with unknown
//!   sensor zeros where the sensor cannot see them.
//! - [`tool_fit`]: only the tool pose is measured (laser tracker): `x_b,i` is the
//!   equilibrium [`equilibrium::StaticEquilibrium::solve`] for a candidate `K_b`, and
//!   `K_b` is fitted by Levenberg–Marquardt with derivatives through the equilibrium by
//!   the implicit-function theorem.
//! - [`free_decay`]: a ring-down of the base at one posture gives `D_b` (and a check of
//!   `K_b` against the modal frequencies).
//! - [`uncertainty`]: covariance, 95 % intervals, and the directions of `K_b` the data do
//!   not determine, named in words ([`IdentifyError::Unobservable`]).
//! - [`design`]: D-optimal postures for either measurement.
//! - [`tool_cost`]: what the uncertainty costs at the tool (sampled scenario runs).
//! - [`log`]: the CSV logs (`name [unit]` header, as `trace.csv`); [`synth`]: synthetic
//!   logs from a plant the identifier is not told.
//!
//! Bad data is an [`IdentifyError`], never a silent number.
//!
//! ```
//! use flexbase::identify::{base_fit, parameters::{StiffnessParameters, StiffnessStructure}, StaticPosture};
//! use nalgebra::{DMatrix, DVector, Vector6};
//! let model = flexbase::builtin::paper_model();
//! // The plant is 20 % stiffer than the model says; measure the tilt at five postures.
//! let plant = model.with_base(DMatrix::from_element(1, 1, 12000.0), model.base_damping().clone()).unwrap();
//! let mut eq = flexbase::identify::equilibrium::StaticEquilibrium::new(&plant, plant.tool_frame().unwrap());
//! let postures: Vec<StaticPosture> = (0..5)
//!     .map(|i| StaticPosture::new(DVector::from_vec(vec![0.3 * i as f64 - 0.6, 0.5, 0.4]), Vector6::zeros()))
//!     .collect();
//! let measured: Vec<DVector<f64>> = postures
//!     .iter()
//!     .map(|p| eq.solve(plant.base_stiffness(), &p.theta, &p.wrench).unwrap())
//!     .collect();
//! let params = StiffnessParameters::new(&model, StiffnessStructure::Full, &[]);
//! let settings = base_fit::BaseFitSettings { noise: vec![1e-4], ..Default::default() };
//! let fit = base_fit::fit(&model, &params, &postures, &measured, &settings).unwrap();
//! assert!((fit.stiffness[(0, 0)] - 12000.0).abs() < 1e-6);
//! ```

pub mod base_fit;
pub mod design;
pub mod equilibrium;
pub mod free_decay;
mod levenberg;
pub mod log;
pub mod parameters;
pub mod synth;
pub mod tool_cost;
pub mod tool_fit;
pub mod uncertainty;

use nalgebra::{DVector, Vector6};

/// One static posture: the arm angles and the known wrench at the tool.
#[derive(Clone, Debug, PartialEq)]
pub struct StaticPosture {
    /// Arm angles θ (rad, m; one per arm DoF), held by the joint controller.
    pub theta: DVector<f64>,
    /// Known external wrench at the tool frame origin, world axes: force (N) then moment
    /// (N·m). A payload of mass m at the tool origin is the force `m·g`.
    pub wrench: Vector6<f64>,
}

impl StaticPosture {
    /// A posture with arm angles `theta` (rad, m) and tool wrench `wrench` (N, N·m; world).
    pub fn new(theta: DVector<f64>, wrench: Vector6<f64>) -> Self {
        Self { theta, wrench }
    }
}

/// Why an identification could not give a number.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IdentifyError {
    /// Fewer measured equations than unknowns (or no degrees of freedom left for the
    /// residual's variance).
    #[error("too few postures: {postures} posture(s) give {equations} equations for {parameters} unknowns; need more equations than unknowns")]
    TooFewPostures {
        /// Postures given.
        postures: usize,
        /// Scalar equations they give.
        equations: usize,
        /// Unknowns (stiffness entries, offsets).
        parameters: usize,
    },
    /// A value of a posture or sample is not finite.
    #[error("posture {posture}: {what} is not finite")]
    NonFinite {
        /// Posture (or sample) index, from 0.
        posture: usize,
        /// What is not finite.
        what: String,
    },
    /// A vector has the wrong length (a posture's θ, a measurement, a noise list).
    #[error("{what}: expected {expected} entries, got {got}")]
    WrongLength {
        /// What has the wrong length.
        what: String,
        /// The length needed.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// The design is rank-deficient: some combinations of the unknowns do not change
    /// the predictions at all.
    #[error("rank-deficient design: the data cannot separate {}", directions.join("; "))]
    RankDeficient {
        /// Each undetermined direction, in words.
        directions: Vec<String>,
    },
    /// Some directions of the unknowns are determined too poorly to report a number.
    #[error("not identifiable from these data: {}", directions.join("; "))]
    Unobservable {
        /// Each poorly determined direction, in words, with its relative uncertainty.
        directions: Vec<String>,
    },
    /// The fitted stiffness is not positive definite (the data contradict an elastic
    /// base, or the design is too weak).
    #[error("the fitted K_b is not positive definite: smallest eigenvalue {min_eigenvalue:e} along {direction}")]
    NotPositiveDefinite {
        /// Its smallest eigenvalue (N/m, N·m/rad).
        min_eigenvalue: f64,
        /// The eigenvector, in words.
        direction: String,
    },
    /// The static equilibrium does not exist or was not found for a candidate `K_b`
    /// (the base cannot carry the arm: Assumption 1 fails).
    #[error("posture {posture}: no static base equilibrium for the candidate K_b ({reason})")]
    NoEquilibrium {
        /// Posture index, from 0.
        posture: usize,
        /// Why.
        reason: String,
    },
    /// The iterative fit did not converge.
    #[error("the {what} fit did not converge in {iterations} iterations")]
    NoConvergence {
        /// Which fit.
        what: &'static str,
        /// Iterations run.
        iterations: usize,
    },
    /// A setting is out of range.
    #[error("`{setting}` = {value}: {reason}")]
    InvalidSetting {
        /// The setting.
        setting: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
}

/// The result of a static stiffness fit ([`base_fit::fit`], [`tool_fit::fit`]).
#[derive(Clone, Debug, PartialEq)]
pub struct StiffnessFit {
    /// The identified `K_b` (m×m, symmetric positive definite; N/m, N·m/rad); entries not
    /// estimated keep their nominal value.
    pub stiffness: DMatrix<f64>,
    /// The estimated stiffness entries with their uncertainty, in
    /// [`parameters::StiffnessParameters`] order.
    pub parameters: Vec<uncertainty::Estimate>,
    /// The estimated sensor offsets (unknown zeros), in the fit's order.
    pub offsets: Vec<uncertainty::Estimate>,
    /// The covariance of `[parameters, offsets]`.
    pub covariance: uncertainty::Covariance,
    /// Per posture, the measured quantity as the fitted model predicts it (base deflection
    /// with offsets, in m and rad; or tool position (m) then rotation vector of the
    /// measured from the predicted orientation (rad), world axes).
    pub predicted: Vec<DVector<f64>>,
    /// Per posture, the measured quantity in the same layout as `predicted`.
    pub measured: Vec<DVector<f64>>,
    /// Per posture, the fitted model's base deflection at equilibrium (m, rad).
    pub deflection: Vec<DVector<f64>>,
    /// Root-mean-square whitened residual (≈ 1 when the stated noise is right).
    pub residual_rms: f64,
    /// Gauss–Newton or Levenberg–Marquardt iterations taken.
    pub iterations: usize,
}

impl StiffnessFit {
    /// The covariance of the estimated stiffness entries alone (their block).
    pub fn stiffness_covariance(&self) -> DMatrix<f64> {
        let p = self.parameters.len();
        self.covariance.matrix.view((0, 0), (p, p)).into_owned()
    }
}

use nalgebra::DMatrix;

/// A per-base-coordinate setting (a measurement noise) given as one value for all `m` base
/// coordinates or one per coordinate, broadcast to `m` values; the error says how many
/// were given.
///
/// ```
/// use flexbase::identify::per_base_joint;
/// assert_eq!(per_base_joint(vec![1e-4], 3).unwrap(), vec![1e-4; 3]);
/// assert_eq!(per_base_joint(vec![1.0, 2.0, 3.0], 3).unwrap(), vec![1.0, 2.0, 3.0]);
/// let e = per_base_joint(vec![1.0, 2.0], 3).unwrap_err();
/// assert_eq!(e.to_string(), "2 values; give one, or one per base joint (3)");
/// ```
pub fn per_base_joint(values: Vec<f64>, m: usize) -> Result<Vec<f64>, PerBaseJointCount> {
    match values.len() {
        1 => Ok(vec![values[0]; m]),
        n if n == m => Ok(values),
        given => Err(PerBaseJointCount { given, base_dof: m }),
    }
}

/// [`per_base_joint`]'s error: neither one value nor one per base coordinate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{given} values; give one, or one per base joint ({base_dof})")]
pub struct PerBaseJointCount {
    /// How many values were given.
    pub given: usize,
    /// The number of base coordinates m.
    pub base_dof: usize,
}

/// Checks a fitted `K_b` is positive definite; names the weakest direction otherwise.
pub(crate) fn check_positive_definite(
    k_b: &DMatrix<f64>,
    joints: &[String],
) -> Result<(), IdentifyError> {
    let eig = k_b.clone().symmetric_eigen();
    let i = eig.eigenvalues.imin();
    let min = eig.eigenvalues[i];
    if min > 0.0 && min.is_finite() {
        return Ok(());
    }
    let v = eig.eigenvectors.column(i).into_owned();
    let names: Vec<String> = joints.to_vec();
    Err(IdentifyError::NotPositiveDefinite {
        min_eigenvalue: min,
        direction: uncertainty::describe_direction(&v, &names),
    })
}
