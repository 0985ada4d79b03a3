//! The optional joint-space (null-space) potential of a redundant arm.
//!
//! With more arm joints than task coordinates (n > r) the compliance law leaves the
//! self-motion of the arm (the null space of `J_m`) without stiffness and without damping:
//! `J_mᵀ D_d J_m` is only positive semi-definite, and the equilibrium set is a manifold. A
//! joint-space potential
//!
//! ```text
//! V_n(θ) = ½ (θ − θ_n)ᵀ K_n (θ − θ_n),      τ_n = −K_n (θ − θ_n) − D_n θ̇
//! ```
//!
//! added to the controller's potential (NOTES §8) makes the equilibrium unique and the
//! self-motion damped. It does not depend on `x_b`, so the base estimate and its fixed
//! point are unchanged; passivity carries over with `V_n` in the storage function (it
//! enters `V_0` with the task potential) and `θ̇ᵀ D_n θ̇` in the dissipation, so the energy
//! audit closes as before.
//!
//! Its static cost is stiffness: the arm's joint stiffness at an equilibrium becomes
//! `K_θ = J_mᵀ K_d J_m + K_n` (plus gravity terms), and the Cartesian compliance seen at the
//! tool `C = J_m K_θ⁻¹ J_mᵀ` is below `K_d⁻¹` (the tool is stiffer than commanded) by an
//! amount that vanishes as `K_n → 0`. [`cartesian_stiffness`] computes it.

use nalgebra::{DMatrix, DVector};

/// A joint-space potential with damping, for a redundant arm (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct NullSpacePotential {
    /// `K_n` (n×n, symmetric positive definite; N·m/rad, N/m for prismatic arm joints).
    pub stiffness: DMatrix<f64>,
    /// `D_n` (n×n, symmetric positive semi-definite; N·m·s/rad, N·s/m). Damps the
    /// self-motion; it acts on all joint motion, so it adds to the task damping too.
    pub damping: DMatrix<f64>,
    /// The preferred posture `θ_n` (n; rad, m).
    pub posture: DVector<f64>,
}

impl NullSpacePotential {
    /// Diagonal gains `k` and `d` (one per arm joint) about `posture`.
    pub fn diagonal(k: &[f64], d: &[f64], posture: &[f64]) -> Self {
        Self {
            stiffness: DMatrix::from_diagonal(&DVector::from_column_slice(k)),
            damping: DMatrix::from_diagonal(&DVector::from_column_slice(d)),
            posture: DVector::from_column_slice(posture),
        }
    }

    /// Why these gains are not usable for an arm of `n` joints, or `None`: the field
    /// (`stiffness`, `damping` or `posture`) and what is wrong with it.
    pub(crate) fn problem(&self, n: usize) -> Option<(&'static str, String)> {
        let sizes = [
            ("stiffness", self.stiffness.nrows(), self.stiffness.ncols()),
            ("damping", self.damping.nrows(), self.damping.ncols()),
            ("posture", self.posture.len(), n),
        ];
        for (what, rows, cols) in sizes {
            if rows != n || cols != n {
                return Some((
                    what,
                    format!("must have {n} rows (one per arm joint), got {rows}×{cols}"),
                ));
            }
        }
        if let Some(v) = self.posture.iter().find(|v| !v.is_finite()) {
            return Some(("posture", format!("must be finite, got {v}")));
        }
        if !super::is_spd(&self.stiffness) {
            return Some(("stiffness", "must be symmetric positive definite".into()));
        }
        if !is_psd(&self.damping) {
            return Some(("nullspace damping", "must be symmetric positive semi-definite".into()));
        }
        None
    }

    /// `V_n(θ)` (J), writing `−K_n(θ − θ_n)` into `stiffness_torque` and `−D_n θ̇` into
    /// `damping_torque` (n each). Allocation-free.
    pub(crate) fn evaluate(
        &self,
        theta: &[f64],
        theta_dot: &[f64],
        stiffness_torque: &mut [f64],
        damping_torque: &mut [f64],
    ) -> f64 {
        let n = self.posture.len();
        let mut v = 0.0;
        for i in 0..n {
            let (mut s, mut d) = (0.0, 0.0);
            for j in 0..n {
                s += self.stiffness[(i, j)] * (theta[j] - self.posture[j]);
                d += self.damping[(i, j)] * theta_dot[j];
            }
            v += 0.5 * (theta[i] - self.posture[i]) * s;
            stiffness_torque[i] = -s;
            damping_torque[i] = -d;
        }
        v
    }
}

fn is_psd(m: &DMatrix<f64>) -> bool {
    if m.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let scale = m.abs().max().max(1e-300);
    if (m - m.transpose()).abs().max() > 1e-12 * scale {
        return false;
    }
    m.clone().symmetric_eigen().eigenvalues.iter().all(|&l| l >= -1e-12 * scale)
}

/// The static Cartesian stiffness `(J K_θ⁻¹ Jᵀ)⁻¹` (r×r, the task's units) that a joint
/// stiffness `k_theta` (n×n, SPD) shows at a frame with task Jacobian `jacobian` (r×n, the
/// arm columns). With `K_θ = JᵀK_dJ + K_n` it tends to `K_d` as `K_n → 0`. `None` if a
/// matrix is singular.
pub fn cartesian_stiffness(
    jacobian: &DMatrix<f64>,
    k_theta: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let solve = k_theta.clone().cholesky()?.solve(&jacobian.transpose());
    (jacobian * solve).try_inverse()
}
