//! The optional null-space term of a redundant arm: a joint-space potential, applied
//! directly or projected into the null space of the task.
//!
//! With more arm joints than task coordinates (n > r) the compliance law leaves the
//! self-motion of the arm (the null space of `J_m`) without stiffness and without damping:
//! `J_mᵀ D_d J_m` is only positive semi-definite, and the equilibrium set is a manifold. A
//! joint-space potential with damping about a posture `θ_n`,
//!
//! ```text
//! V_n(θ) = ½ (θ − θ_n)ᵀ K_n (θ − θ_n),      τ_0 = −K_n (θ − θ_n),
//! ```
//!
//! holds it. How it reaches the joints is the [`NullSpaceProjection`]:
//!
//! - [`NullSpaceProjection::Unprojected`] (the default): `τ_n = τ_0 − D_n θ̇`, added to the
//!   controller's potential. The equilibrium is unique and passivity is the paper's with `V_n`
//!   in the storage function, but the potential fights the task wherever `θ_n` is not on the
//!   self-motion manifold of the target: the tool settles off the target (millimetres on the
//!   Panda after a 0.3 m reach). Its static cost is also stiffness: `K_θ = J_mᵀ K_d J_m + K_n`,
//!   and the Cartesian compliance at the tool [`cartesian_stiffness`] is below `K_d⁻¹`.
//! - [`NullSpaceProjection::Static`] and [`NullSpaceProjection::DynamicallyConsistent`]:
//!
//!   ```text
//!   τ_n = Nᵀ τ_0 − Nᵀ D_n N θ̇,    Nᵀ = I − J_mᵀ (J_m W J_mᵀ)⁺ J_m W
//!   ```
//!
//!   with `W = I` (static: `Nᵀ = I − J_mᵀ J_m^{T+}`, symmetric, as franka_ros2 uses) or
//!   `W = (M⁻¹)_θθ`, the arm block of the inverse inertia of the controller's model at
//!   `(x̄, θ)` (dynamically consistent: `J_m W τ_n = 0`, the term does not accelerate the
//!   task at the instant, up to the base coupling below). Both have `Nᵀ J_mᵀ = 0`, so the
//!   kernel of `Nᵀ` is the range of `J_mᵀ`: **at an equilibrium the task error is zero**
//!   (`J_m W` applied to `J_mᵀ K_d e = Nᵀ τ_0` gives `(J_m W J_mᵀ) K_d e = 0`) and the
//!   posture rests where `K_n (θ − θ_n)` lies in the range of `J_mᵀ`: the stationary points of
//!   `V_n` on the self-motion manifold at the estimate x̄. The same point for both projectors.
//!
//! **What the flexible base changes** (docs/nullspace.md has the derivation): `J_m` and `W`
//! are taken at the estimate `(x̄, θ)`; `V_n` does not depend on `x_b` and the projected
//! torque is no gradient, so neither enters the base estimate: its fixed point `x̄(θ)` is
//! the rigid-joint one. The self-motion manifold of the closed loop is where
//! `f(x̄(θ), θ) = f_0`, whose tangent is the kernel of `J_m + J_b ∂x̄/∂θ`, not of `J_m`: the
//! projector uses `J_m` alone (no `∂x̄/∂θ` per cycle), which moves where on the manifold the
//! elbow settles, never the task equilibrium (`e = 0` needs only `Nᵀ J_mᵀ = 0`).
//!
//! **Power.** With `V_n` in the storage function, the projected stiffness adds the power
//! `P_ns = θ̇ᵀ (Nᵀ − I) τ_0 = −(J_m θ̇)ᵀ (J_m W J_mᵀ)⁺ J_m W τ_0`
//! ([`crate::controller::energy::PowerTerms::nullspace_projection`]): it is not a
//! potential's, and vanishes with the task velocity `J_m θ̇` (bounded by
//! `‖J_m θ̇‖·‖(J_m W J_mᵀ)⁺ J_m W K_n (θ − θ_n)‖`); the projected damping is dissipative,
//! `θ̇ᵀ(−Nᵀ D_n N θ̇) = −(Nθ̇)ᵀ D_n (Nθ̇) ≤ 0`.
//!
//! **Near singularities** the pseudo-inverse is regularised per direction: with the
//! eigenvalues `μ_i` of `A = J_m W J_mᵀ` (by a bounded Jacobi iteration) and
//! `μ_floor = s² μ_max` (`s`: [`NullSpacePotential::singular_value_threshold`], a ratio of
//! the singular values of `J_m W^{1/2}`), an eigenvalue below the floor is replaced by
//! `μ + μ_floor (1 − μ/μ_floor)²` (C¹ at the floor, ≥ ¾ μ_floor), so `A⁺` stays bounded by
//! `4/(3 μ_floor)` and the torque continuous through a singularity; above the floor `A⁺` is
//! exact. In a regularised direction `J_m Nᵀ ≠ 0` (the term leaks into the task by
//! `(μ' − μ)/μ'` of its size there) and [`ControlOutput::nullspace_regularised`] is set.
//!
//! [`ControlOutput::nullspace_regularised`]: super::ControlOutput::nullspace_regularised

use nalgebra::{DMatrix, DVector};

/// How the null-space term reaches the joints (module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum NullSpaceProjection {
    /// `τ_n = −K_n (θ − θ_n) − D_n θ̇`: a potential added to the controller's; it fights the
    /// task away from `θ_n`.
    #[default]
    Unprojected,
    /// `Nᵀ = I − J_mᵀ (J_m J_mᵀ)⁺ J_m` (symmetric; the task's static equilibrium kept).
    Static,
    /// `Nᵀ = I − J_mᵀ (J_m W J_mᵀ)⁺ J_m W`, `W = (M⁻¹)_θθ` at `(x̄, θ)`: also no task
    /// acceleration at the instant. One inertia evaluation per cycle (CRBA and a Cholesky
    /// factorisation of the controller's model).
    DynamicallyConsistent,
}

impl NullSpaceProjection {
    /// Every projection, in the order of their names.
    pub const ALL: [Self; 3] = [Self::Unprojected, Self::Static, Self::DynamicallyConsistent];

    /// The name in scenario files, the CLI and Python: `unprojected`, `static`,
    /// `dynamically_consistent`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Unprojected => "unprojected",
            Self::Static => "static",
            Self::DynamicallyConsistent => "dynamically_consistent",
        }
    }

    /// The projection called `name` ([`NullSpaceProjection::name`]), or `None`.
    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The names of [`NullSpaceProjection::ALL`], quoted and comma-separated, for messages.
    pub fn names() -> String {
        Self::ALL.iter().map(|p| format!("`{}`", p.name())).collect::<Vec<_>>().join(", ")
    }
}

/// The default [`NullSpacePotential::singular_value_threshold`]: the projector's
/// pseudo-inverse is regularised in directions whose singular value of `J_m W^{1/2}` is
/// below 1 % of the largest (condition number above 100).
pub const DEFAULT_SINGULAR_VALUE_THRESHOLD: f64 = 1e-2;

/// A joint-space potential with damping, for a redundant arm (see the module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct NullSpacePotential {
    /// `K_n` (n×n, symmetric positive definite; N·m/rad, N/m for prismatic arm joints).
    pub stiffness: DMatrix<f64>,
    /// `D_n` (n×n, symmetric positive semi-definite; N·m·s/rad, N·s/m). Damps the
    /// self-motion; unprojected, it acts on all joint motion, so it adds to the task damping
    /// too; projected, it acts on `N θ̇` only.
    pub damping: DMatrix<f64>,
    /// The preferred posture `θ_n` (n; rad, m).
    pub posture: DVector<f64>,
    /// How the term reaches the joints (default [`NullSpaceProjection::Unprojected`]).
    pub projection: NullSpaceProjection,
    /// The regularisation threshold `s` of a projection (dimensionless, in (0, 1); default
    /// [`DEFAULT_SINGULAR_VALUE_THRESHOLD`]): singular values of `J_m W^{1/2}` below
    /// `s·σ_max` are damped (module docs). Singular values depend on the task's units (m
    /// and rad mixed in a pose task).
    pub singular_value_threshold: f64,
}

impl NullSpacePotential {
    /// Diagonal gains `k` and `d` (one per arm joint) about `posture`, unprojected.
    pub fn diagonal(k: &[f64], d: &[f64], posture: &[f64]) -> Self {
        Self {
            stiffness: DMatrix::from_diagonal(&DVector::from_column_slice(k)),
            damping: DMatrix::from_diagonal(&DVector::from_column_slice(d)),
            posture: DVector::from_column_slice(posture),
            projection: NullSpaceProjection::Unprojected,
            singular_value_threshold: DEFAULT_SINGULAR_VALUE_THRESHOLD,
        }
    }

    /// The same gains with `projection`.
    #[must_use]
    pub fn projected(mut self, projection: NullSpaceProjection) -> Self {
        self.projection = projection;
        self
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
        for (what, m) in [("stiffness", &self.stiffness), ("damping", &self.damping)] {
            if let Some(v) = m.iter().find(|v| v.abs() > super::MAX_GAIN) {
                return Some((what, format!("has an entry {v} beyond 1e9 (N·m/rad, N·m·s/rad)")));
            }
        }
        if !super::is_spd(&self.stiffness) {
            return Some(("stiffness", "must be symmetric positive definite".into()));
        }
        if !is_psd(&self.damping) {
            return Some(("nullspace damping", "must be symmetric positive semi-definite".into()));
        }
        let s = self.singular_value_threshold;
        if !(s > 0.0 && s < 1.0) {
            return Some(("singular_value_threshold", format!("must be in (0, 1), got {s}")));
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

/// The most Jacobi sweeps [`symmetric_eigen`] runs: each sweep is 15 rotations at r = 6 and
/// the iteration converges quadratically (4–6 sweeps to rounding at r = 6), so the cap bounds
/// the step's time without being reached in practice.
const MAX_JACOBI_SWEEPS: usize = 12;

/// The eigenvalues (diagonal of `a` on return) and eigenvectors (columns of `v`: `v[k][i]`
/// is entry k of vector i) of the symmetric `R×R` `a` (`a[i][j]`, both triangles), by
/// cyclic Jacobi rotations: at most [`MAX_JACOBI_SWEEPS`] sweeps, allocation-free, no
/// panic. A non-finite entry leaves non-finite eigenvalues (the caller checks).
pub(crate) fn symmetric_eigen<const R: usize>(a: &mut [[f64; R]; R], v: &mut [[f64; R]; R]) {
    for (k, row) in v.iter_mut().enumerate() {
        for (i, x) in row.iter_mut().enumerate() {
            *x = if i == k { 1.0 } else { 0.0 };
        }
    }
    for _ in 0..MAX_JACOBI_SWEEPS {
        let (mut off, mut diag) = (0.0, 0.0);
        for p in 0..R {
            diag += a[p][p] * a[p][p];
            for q in p + 1..R {
                off += a[p][q] * a[p][q];
            }
        }
        // Converged to rounding (or not finite: stop, the caller sees it).
        if off.is_nan() || off <= 1e-32 * diag {
            return;
        }
        for p in 0..R {
            for q in p + 1..R {
                let apq = a[p][q];
                if apq == 0.0 {
                    continue;
                }
                // The rotation that zeroes a[p][q]: t = tan φ, the smaller root of
                // t² + 2ϑt − 1 = 0 with ϑ = (a_qq − a_pp)/(2 a_pq).
                let theta = (a[q][q] - a[p][p]) / (2.0 * apq);
                let t = if theta.abs() > 1e150 {
                    0.5 / theta
                } else {
                    theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
                };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
                for k in 0..R {
                    let (x, y) = (a[p][k], a[q][k]);
                    a[p][k] = c * x - s * y;
                    a[q][k] = s * x + c * y;
                }
                a[p][q] = 0.0;
                a[q][p] = 0.0;
                for row in v.iter_mut() {
                    let (x, y) = (row[p], row[q]);
                    row[p] = c * x - s * y;
                    row[q] = s * x + c * y;
                }
            }
        }
    }
}

/// `A⁻¹` by a Cholesky factorisation when it is certified that no eigenvalue of the
/// symmetric `A` is below the regularisation floor `s² μ_max`, else `None` (the caller takes
/// the eigen-decomposition). The certificate: `μ_min ≥ 1/tr(A⁻¹)` and `μ_max ≤ tr(A)` for a
/// positive definite `A`, so `tr(A)·tr(A⁻¹) ≤ 1/s²` implies `μ_min ≥ s² μ_max`; then the
/// filtered inverse is `A⁻¹` exactly and both ways agree to rounding (the switch is
/// continuous). About a tenth of the Jacobi iteration's cost at r = 6; taken away from
/// singularities (condition number of `A` below about `1/(r² s²)`).
fn certified_inverse<const R: usize>(a: &[[f64; R]; R], threshold: f64) -> Option<[[f64; R]; R]> {
    // L Lᵀ = A (lower triangle of l), then L⁻¹ in place of it, then A⁻¹ = L⁻ᵀ L⁻¹.
    let mut l = [[0.0; R]; R];
    let mut trace = 0.0;
    for j in 0..R {
        trace += a[j][j];
        let mut d = a[j][j];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let djj = d.sqrt();
        l[j][j] = djj;
        for i in j + 1..R {
            let mut s = a[i][j];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s / djj;
        }
    }
    let mut inv_l = [[0.0; R]; R];
    let mut trace_inverse = 0.0;
    for j in 0..R {
        inv_l[j][j] = 1.0 / l[j][j];
        for i in j + 1..R {
            let mut s = 0.0;
            for k in j..i {
                s -= l[i][k] * inv_l[k][j];
            }
            inv_l[i][j] = s / l[i][i];
        }
        for i in j..R {
            trace_inverse += inv_l[i][j] * inv_l[i][j];
        }
    }
    let product = trace * trace_inverse * threshold * threshold;
    if product.is_nan() || product > 1.0 {
        return None;
    }
    let mut inverse = [[0.0; R]; R];
    for i in 0..R {
        for j in 0..=i {
            let mut s = 0.0;
            for k in i..R {
                s += inv_l[k][i] * inv_l[k][j];
            }
            inverse[i][j] = s;
            inverse[j][i] = s;
        }
    }
    Some(inverse)
}

/// The projector `Nᵀ = I − Jᵀ A⁺ Y` of one cycle, with `Y = J W` and `A = J W Jᵀ` (module
/// docs): built from the task Jacobian's arm columns and `Y`, applied to joint vectors.
/// Allocation-free; `R` is the task dimension.
#[derive(Clone, Copy)]
pub(crate) struct Projector<'a, const R: usize> {
    /// `J_m` (R×n, column-major: column c is `jacobian[R·c..R·c + R]`).
    jacobian: &'a [f64],
    /// `Y = J_m W` (R×n, the same layout).
    weighted: &'a [f64],
    /// The regularised `A⁺` (R×R, symmetric).
    inverse: [[f64; R]; R],
    /// Whether a direction was regularised.
    pub(crate) regularised: bool,
    /// Whether `A` was finite (a NaN inertia makes it not: the caller must not use `A⁺`).
    pub(crate) finite: bool,
}

impl<'a, const R: usize> Projector<'a, R> {
    /// The projector for `jacobian` and `weighted` (R×n each, column-major), with the
    /// regularisation threshold `threshold` (a singular-value ratio, in (0, 1)). A task
    /// Jacobian that is zero (or so small that the floor underflows) gives `A⁺ = 0` (no
    /// projection: `Nᵀ = I`) and counts as regularised; a non-finite one gives `A⁺ = 0` with
    /// `finite` false, and the projected torque is NaN (the step reports it).
    pub(crate) fn new(jacobian: &'a [f64], weighted: &'a [f64], threshold: f64) -> Self {
        let mut a = [[0.0; R]; R];
        for (jc, yc) in jacobian.chunks_exact(R).zip(weighted.chunks_exact(R)) {
            for i in 0..R {
                for j in 0..R {
                    a[i][j] += yc[i] * jc[j];
                }
            }
        }
        // Symmetrise (W's rounding, and the products above in another order).
        for i in 0..R {
            for j in i + 1..R {
                let s = 0.5 * (a[i][j] + a[j][i]);
                a[i][j] = s;
                a[j][i] = s;
            }
        }
        if let Some(inverse) = certified_inverse(&a, threshold) {
            return Self { jacobian, weighted, inverse, regularised: false, finite: true };
        }
        let mut v = [[0.0; R]; R];
        symmetric_eigen(&mut a, &mut v);
        let mut mu_max = 0.0_f64;
        let mut finite = true;
        for (i, row) in a.iter().enumerate() {
            finite &= row[i].is_finite();
            mu_max = mu_max.max(row[i]);
        }
        let mut inverse = [[0.0; R]; R];
        let floor = threshold * threshold * mu_max;
        let finite = finite && mu_max.is_finite();
        if !(finite && floor.is_normal()) {
            return Self { jacobian, weighted, inverse, regularised: true, finite };
        }
        let mut regularised = false;
        for i in 0..R {
            let mu = a[i][i].max(0.0);
            let filtered = if mu < floor {
                regularised = true;
                let r = 1.0 - mu / floor;
                mu + floor * r * r
            } else {
                mu
            };
            let w = 1.0 / filtered;
            for k in 0..R {
                for l in 0..R {
                    inverse[k][l] += v[k][i] * w * v[l][i];
                }
            }
        }
        Self { jacobian, weighted, inverse, regularised, finite: true }
    }

    /// `A⁺ v` (r entries): with `W = (M⁻¹)_θθ`, `A⁺ = Λ` is the task inertia.
    pub(crate) fn inverse_apply(&self, v: &[f64; R]) -> [f64; R] {
        let mut out = [0.0; R];
        for i in 0..R {
            for j in 0..R {
                out[i] += self.inverse[i][j] * v[j];
            }
        }
        out
    }

    /// `u ← Nᵀ u = u − Jᵀ A⁺ (Y u)` (n entries; N·m, N).
    pub(crate) fn transpose_apply(&self, u: &mut [f64]) {
        Self::remove(self.weighted, self.jacobian, &self.inverse, u);
    }

    /// `u ← N u = u − Yᵀ A⁺ (J u)` (n entries; rad/s, m/s).
    pub(crate) fn apply(&self, u: &mut [f64]) {
        Self::remove(self.jacobian, self.weighted, &self.inverse, u);
    }

    /// `u ← u − Bᵀ A⁺ (C u)` for R×n `c` and `b`.
    fn remove(c: &[f64], b: &[f64], inverse: &[[f64; R]; R], u: &mut [f64]) {
        let mut cu = [0.0; R];
        for (col, x) in c.chunks_exact(R).zip(u.iter()) {
            for i in 0..R {
                cu[i] += col[i] * x;
            }
        }
        let mut w = [0.0; R];
        for i in 0..R {
            for j in 0..R {
                w[i] += inverse[i][j] * cu[j];
            }
        }
        for (col, x) in b.chunks_exact(R).zip(u.iter_mut()) {
            let mut s = 0.0;
            for i in 0..R {
                s += col[i] * w[i];
            }
            *x -= s;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_matrix(next: &mut impl FnMut() -> f64, rows: usize, cols: usize) -> DMatrix<f64> {
        DMatrix::from_fn(rows, cols, |_, _| 2.0 * next() - 1.0)
    }

    /// Jacobi's eigenvalues equal nalgebra's, and `V diag(μ) Vᵀ` rebuilds the matrix, for
    /// random symmetric matrices (definite, semi-definite and indefinite).
    fn check_eigen<const R: usize>(next: &mut impl FnMut() -> f64) {
        for case in 0..30 {
            let b = random_matrix(next, R, R + 1 - (case % 3).min(R));
            let mut m = &b * b.transpose();
            if case % 5 == 4 {
                m -= DMatrix::identity(R, R) * 0.5;
            }
            let mut a = [[0.0; R]; R];
            for i in 0..R {
                for j in 0..R {
                    a[i][j] = m[(i, j)];
                }
            }
            let mut v = [[0.0; R]; R];
            symmetric_eigen(&mut a, &mut v);
            let mut ours: Vec<f64> = (0..R).map(|i| a[i][i]).collect();
            ours.sort_by(f64::total_cmp);
            let mut theirs: Vec<f64> =
                m.clone().symmetric_eigen().eigenvalues.iter().copied().collect();
            theirs.sort_by(f64::total_cmp);
            let scale = m.amax().max(1.0);
            for (x, y) in ours.iter().zip(&theirs) {
                assert!((x - y).abs() < 1e-13 * scale, "R = {R}: {ours:?} vs {theirs:?}");
            }
            let rebuilt =
                DMatrix::from_fn(R, R, |k, l| (0..R).map(|i| v[k][i] * a[i][i] * v[l][i]).sum());
            assert!((rebuilt - &m).amax() < 1e-13 * scale, "R = {R}: V diag Vᵀ ≠ A");
        }
    }

    #[test]
    fn jacobi_eigen_matches_nalgebra_and_rebuilds_the_matrix() {
        let mut next = crate::math::test_uniforms(0x5EED_0FEE_u64);
        check_eigen::<1>(&mut next);
        check_eigen::<2>(&mut next);
        check_eigen::<3>(&mut next);
        check_eigen::<6>(&mut next);
    }

    /// The projector's identities, for a random r×n Jacobian and SPD weight: `J W Nᵀ = 0`,
    /// `Nᵀ Jᵀ = 0`, `N` idempotent, and `Nᵀ` the transpose of `N`; against the dense formula.
    #[test]
    fn projector_identities_against_the_dense_formula() {
        let mut next = crate::math::test_uniforms(0x0A11_0CA7_u64);
        const R: usize = 6;
        let n = 7;
        for _ in 0..20 {
            let j = random_matrix(&mut next, R, n);
            let b = random_matrix(&mut next, n, n);
            let w = &b * b.transpose() + DMatrix::identity(n, n) * 0.1;
            let y = &j * &w;
            let p = Projector::<R>::new(j.as_slice(), y.as_slice(), 1e-6);
            assert!(!p.regularised);
            let a_inv = (&y * j.transpose()).try_inverse().unwrap();
            let nt = DMatrix::identity(n, n) - j.transpose() * &a_inv * &y;
            // Column by column: Nᵀ e_c and N e_c.
            let mut ours_nt = DMatrix::zeros(n, n);
            let mut ours_n = DMatrix::zeros(n, n);
            for c in 0..n {
                let mut u = vec![0.0; n];
                u[c] = 1.0;
                p.transpose_apply(&mut u);
                ours_nt.set_column(c, &DVector::from_column_slice(&u));
                let mut u = vec![0.0; n];
                u[c] = 1.0;
                p.apply(&mut u);
                ours_n.set_column(c, &DVector::from_column_slice(&u));
            }
            assert!((&ours_nt - &nt).amax() < 1e-10, "Nᵀ against the dense formula");
            assert!((&ours_n - nt.transpose()).amax() < 1e-10, "N is the transpose");
            let leak = (&y * &ours_nt).amax();
            assert!(leak < 1e-10 * y.amax() * nt.amax(), "J W Nᵀ = 0: {leak:e}");
            assert!((&ours_nt * j.transpose()).amax() < 1e-10, "Nᵀ Jᵀ = 0");
            assert!((&ours_n * &ours_n - &ours_n).amax() < 1e-10, "N N = N");
        }
    }

    /// The Cholesky shortcut equals the eigen-decomposition's inverse where it is taken,
    /// and is declined near the floor.
    #[test]
    fn certified_inverse_equals_the_eigen_inverse_and_declines_near_the_floor() {
        const R: usize = 6;
        let mut next = crate::math::test_uniforms(0x0CE7_71F1_u64);
        let (mut taken, mut declined) = (0, 0);
        for case in 0..200 {
            let b = random_matrix(&mut next, R, R);
            let shift = [1.0, 1e-2, 1e-4, 1e-6][case % 4];
            let m = &b * b.transpose() + DMatrix::identity(R, R) * shift;
            let mut a = [[0.0; R]; R];
            for i in 0..R {
                for j in 0..R {
                    a[i][j] = m[(i, j)];
                }
            }
            let threshold = 1e-2;
            match certified_inverse(&a, threshold) {
                Some(inv) => {
                    taken += 1;
                    let exact = m.clone().try_inverse().unwrap();
                    for i in 0..R {
                        for j in 0..R {
                            assert!((inv[i][j] - exact[(i, j)]).abs() < 1e-9 * exact.amax());
                        }
                    }
                    let eig = m.clone().symmetric_eigen().eigenvalues;
                    assert!(
                        eig.min() >= threshold * threshold * eig.max(),
                        "certified below the floor"
                    );
                }
                None => declined += 1,
            }
        }
        assert!(taken > 20 && declined > 5, "taken {taken}, declined {declined}");
    }

    /// Through a singularity (one row of J shrinking to zero and past it) the regularised
    /// projector stays bounded and continuous: no NaN, no spike; exact above the threshold.
    #[test]
    fn projector_is_bounded_and_continuous_through_a_singularity() {
        const R: usize = 2;
        let n = 3;
        let base = [1.0, 0.0, 0.3, 0.7, -0.4, 0.2];
        let tau = [1.0, -2.0, 0.5];
        let mut last: Option<Vec<f64>> = None;
        let mut largest = 0.0_f64;
        let steps = 2001;
        for k in 0..steps {
            // The second row scaled by ε from 0.05 through 0 to −0.05.
            let eps = 0.05 - 0.1 * k as f64 / (steps - 1) as f64;
            let mut j = base;
            for c in 0..n {
                j[R * c + 1] *= eps;
            }
            let p = Projector::<R>::new(&j, &j, 1e-2);
            let mut u = tau.to_vec();
            p.transpose_apply(&mut u);
            assert!(u.iter().all(|x| x.is_finite()));
            largest = largest.max(u.iter().fold(0.0_f64, |a, x| a.max(x.abs())));
            if let Some(prev) = &last {
                let jump = prev.iter().zip(&u).fold(0.0_f64, |a, (x, y)| a.max((x - y).abs()));
                assert!(jump < 0.05, "ε = {eps}: the projected torque jumps by {jump}");
            }
            last = Some(u);
        }
        // |Nᵀ τ| ≤ |τ| for the static projector (an orthogonal projection) plus the leak.
        assert!(largest < 3.0, "largest projected torque {largest}");
        // Exactly singular: finite, regularised.
        let mut j = base;
        for c in 0..n {
            j[R * c + 1] = 0.0;
        }
        let p = Projector::<R>::new(&j, &j, 1e-2);
        assert!(p.regularised);
        // Zero Jacobian: no projection at all.
        let zero = [0.0; 6];
        let p = Projector::<R>::new(&zero, &zero, 1e-2);
        let mut u = tau.to_vec();
        p.transpose_apply(&mut u);
        assert_eq!(u, tau.to_vec());
    }
}
