//! Forward dynamics `q̈ = M(q)⁻¹ (τ − h(q, q̇))` by an in-place Cholesky factorisation.

use nalgebra::{DMatrix, DVector};

use crate::data::Data;
use crate::dynamics::crba::mass_matrix_after_kinematics;
use crate::dynamics::rnea::rnea_after_kinematics;
use crate::kinematics::joint_kinematics;
use crate::model::Model;

/// Why forward dynamics failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DynamicsError {
    /// The mass matrix is not positive definite (a massless subchain, or non-finite state).
    #[error("the mass matrix is not positive definite (pivot {pivot} is {value:e})")]
    SingularMassMatrix {
        /// DoF index of the failing pivot.
        pivot: usize,
        /// The pivot value.
        value: f64,
    },
}

/// Joint accelerations `q̈ = M⁻¹(τ − h)` (rad/s², m/s²) for joint torques `tau`. Computes
/// M by CRBA and h by RNEA with one shared forward-kinematics pass, factors M in place
/// ([`Data::mass_factor`]) and solves. Result in [`Data::ddq`].
///
/// # Errors
/// [`DynamicsError::SingularMassMatrix`] if M is not numerically positive definite.
#[track_caller]
pub fn forward_dynamics<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    // Shapes are checked by `forward_dynamics_after_kinematics` and the kinematics.
    joint_kinematics(model, data, q);
    forward_dynamics_after_kinematics(model, data, v, tau)
}

/// [`forward_dynamics`] reusing the placements of the last [`crate::forward_kinematics`] at the
/// same `q` (for callers that already ran it, such as the simulator).
///
/// # Errors
/// [`DynamicsError::SingularMassMatrix`] if M is not numerically positive definite.
#[track_caller]
pub fn forward_dynamics_after_kinematics<'d>(
    model: &Model,
    data: &'d mut Data,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    assert_eq!(
        tau.len(),
        model.dof(),
        "tau has {} entries, the model has {} DoF",
        tau.len(),
        model.dof()
    );
    let zero = std::mem::take(&mut data.zero_dof);
    rnea_after_kinematics(model, data, v, &zero);
    data.zero_dof = zero;
    data.nonlinear_effects.as_mut_slice().copy_from_slice(data.tau.as_slice());
    mass_matrix_after_kinematics(model, data);
    data.mass_factor.as_mut_slice().copy_from_slice(data.mass_matrix.as_slice());
    cholesky_in_place(&mut data.mass_factor)?;
    for i in 0..model.dof() {
        data.ddq[i] = tau[i] - data.nonlinear_effects[i];
    }
    cholesky_solve_in_place(&data.mass_factor, &mut data.ddq);
    Ok(&data.ddq)
}

/// Overwrites the lower triangle of the symmetric positive-definite `a` with its Cholesky
/// factor L (`a = L Lᵀ`); the strict upper triangle is zeroed.
///
/// # Errors
/// The first non-positive (or non-finite) pivot.
///
/// # Panics
/// If `a` is not square (a caller bug).
pub fn cholesky_in_place(a: &mut DMatrix<f64>) -> Result<(), DynamicsError> {
    let n = a.nrows();
    assert_eq!(a.ncols(), n, "cholesky_in_place needs a square matrix");
    cholesky_slice_in_place(a.as_mut_slice(), n)
}

/// [`cholesky_in_place`] on the first n² entries of a column-major slice (scratch that is
/// not a `DMatrix`, e.g. the real-time setters' work buffer).
///
/// # Panics
/// If `m` holds fewer than n² entries (a caller bug).
#[inline]
pub(crate) fn cholesky_slice_in_place(m: &mut [f64], n: usize) -> Result<(), DynamicsError> {
    // Column-major: entry (i, j) is at j·n + i. Row j of L is read along a stride, so the
    // products below run over columns k < j of rows i and j.
    let m = &mut m[..n * n];
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            let l = m[k * n + j];
            d -= l * l;
        }
        if !(d > 0.0 && d.is_finite()) {
            return Err(DynamicsError::SingularMassMatrix { pivot: j, value: d });
        }
        let l = d.sqrt();
        m[j * n + j] = l;
        let inv = 1.0 / l;
        for i in j + 1..n {
            let mut s = m[j * n + i];
            for k in 0..j {
                s -= m[k * n + i] * m[k * n + j];
            }
            m[j * n + i] = s * inv;
            m[i * n + j] = 0.0;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` in place for a factor from [`cholesky_in_place`].
///
/// # Panics
/// If the sizes differ (a caller bug).
pub fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DVector<f64>) {
    let n = l.nrows();
    assert_eq!(b.len(), n, "cholesky_solve_in_place: b has {} entries, L is {n}×{n}", b.len());
    cholesky_solve_slice_in_place(l.as_slice(), n, b.as_mut_slice());
}

/// [`cholesky_solve_in_place`] on slices: `l` the column-major factor from
/// [`cholesky_slice_in_place`] (at least n² entries), `b` (at least n) overwritten by x.
///
/// # Panics
/// If a slice is too short (a caller bug).
#[inline]
pub(crate) fn cholesky_solve_slice_in_place(l: &[f64], n: usize, b: &mut [f64]) {
    let m = &l[..n * n];
    let x = &mut b[..n];
    // L y = b: forward, column by column (axpy on the rows below).
    for j in 0..n {
        let y = x[j] / m[j * n + j];
        x[j] = y;
        for i in j + 1..n {
            x[i] -= m[j * n + i] * y;
        }
    }
    // Lᵀ x = y: backward, a dot product with column i of L below the diagonal.
    for i in (0..n).rev() {
        let mut s = x[i];
        for k in i + 1..n {
            s -= m[i * n + k] * x[k];
        }
        x[i] = s / m[i * n + i];
    }
}
