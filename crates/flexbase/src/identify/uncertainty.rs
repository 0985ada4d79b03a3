//! Parameter covariance, 95 % intervals, and the directions the data do not determine.
//!
//! For a least-squares fit with whitened residuals `r` (each divided by its standard
//! deviation) and whitened Jacobian `A = ∂r/∂p` at the optimum, the first-order covariance
//! is `C = s² (AᵀA)⁻¹` with `s² = ‖r‖²/(N − P)`, the reduced χ² (≈ 1 when the stated
//! sensor noise is right; it rescales the intervals when it is not). Intervals are
//! `p̂ ± t_{0.975, N−P} · sqrt(C_kk)`.
//!
//! Observability is judged in the parameters' natural scales ([`StiffnessParameters::scale`]
//! for stiffness entries): with `A_s = A S`, the singular values `σ_i` and right singular
//! vectors `v_i` of `A_s` give the directions `v_i` and their relative standard deviation
//! `s/σ_i`. A direction with `σ_i ≤ 10⁻¹⁰ σ_max` is [`IdentifyError::RankDeficient`]; one
//! whose relative standard deviation exceeds the threshold (default 0.1, i.e. the data
//! do not fix it to 10 %) is [`IdentifyError::Unobservable`]. Both are named in words.
//!
//! [`StiffnessParameters::scale`]: super::parameters::StiffnessParameters::scale

use nalgebra::{DMatrix, DVector};
use serde::Serialize;

use super::IdentifyError;

/// Relative singular values below this are an exact rank deficiency.
pub const RANK_TOLERANCE: f64 = 1e-10;

/// Default largest relative standard deviation of a reported direction.
pub const DEFAULT_MAX_RELATIVE_STD: f64 = 0.1;

/// The 97.5 % quantile of Student's t distribution with `dof` degrees of freedom (the
/// half-width factor of a two-sided 95 % interval); the Cornish–Fisher expansion of
/// Abramowitz & Stegun 26.7.5 (error below 10⁻³ for dof ≥ 3; exact values for 1 and 2).
pub fn t_quantile_975(dof: usize) -> f64 {
    match dof {
        0 => f64::INFINITY,
        1 => 12.706_204_736,
        2 => 4.302_652_730,
        _ => {
            let z: f64 = 1.959_963_985;
            let n = dof as f64;
            let g1 = (z.powi(3) + z) / 4.0;
            let g2 = (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / 96.0;
            let g3 = (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z) / 384.0;
            let g4 = (79.0 * z.powi(9) + 776.0 * z.powi(7) + 1482.0 * z.powi(5)
                - 1920.0 * z.powi(3)
                - 945.0 * z)
                / 92160.0;
            z + g1 / n + g2 / n.powi(2) + g3 / n.powi(3) + g4 / n.powi(4)
        }
    }
}

/// One estimated quantity with its uncertainty.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Estimate {
    /// Name, e.g. `K[base_z,base_z]` or `offset[base_z]`.
    pub name: String,
    /// Unit (SI).
    pub unit: String,
    /// The estimate.
    pub value: f64,
    /// Its standard deviation (same unit).
    pub std: f64,
    /// Lower end of the 95 % interval.
    pub lower_95: f64,
    /// Upper end of the 95 % interval.
    pub upper_95: f64,
}

/// What a least-squares fit knows about its unknowns.
#[derive(Clone, Debug, PartialEq)]
pub struct Covariance {
    /// `C = s²(AᵀA)⁻¹` (units of the unknowns, squared).
    pub matrix: DMatrix<f64>,
    /// The reduced χ² `s² = ‖r‖²/(N − P)`.
    pub reduced_chi2: f64,
    /// Degrees of freedom `N − P`.
    pub dof: usize,
    /// The t factor of the 95 % intervals.
    pub t_factor: f64,
}

impl Covariance {
    /// The estimate of unknown `k` with value `value`, name and unit.
    pub fn estimate(&self, k: usize, name: String, unit: &str, value: f64) -> Estimate {
        let std = self.matrix[(k, k)].max(0.0).sqrt();
        let half = self.t_factor * std;
        Estimate {
            name,
            unit: unit.into(),
            value,
            std,
            lower_95: value - half,
            upper_95: value + half,
        }
    }
}

/// Names an unknown-space direction `v` in words: the unknowns with the largest
/// components, signed, e.g. `K[base_z,base_z] (+0.71) with offset[base_z] (−0.70)`.
pub fn describe_direction(v: &DVector<f64>, names: &[String]) -> String {
    let max = v.iter().fold(0.0_f64, |a, b| a.max(b.abs()));
    let mut order: Vec<usize> = (0..v.len()).collect();
    order.sort_by(|&a, &b| v[b].abs().total_cmp(&v[a].abs()));
    let sign = if v[order[0]] < 0.0 { -1.0 } else { 1.0 };
    let parts: Vec<String> = order
        .iter()
        .filter(|&&k| v[k].abs() >= 0.25 * max)
        .map(|&k| format!("{} ({:+.2})", names[k], sign * v[k]))
        .collect();
    if parts.len() == 1 {
        names[order[0]].clone()
    } else {
        parts.join(" with ")
    }
}

/// The reduced χ² `‖r‖²/(N − P)` of whitened residuals `r` for `unknowns` unknowns (∞ when
/// N ≤ P).
pub fn reduced_chi2(residual: &DVector<f64>, unknowns: usize) -> f64 {
    if residual.len() <= unknowns {
        return f64::INFINITY;
    }
    residual.norm_squared() / (residual.len() - unknowns) as f64
}

/// Covariance and observability of a fit with reduced χ² `s2` ([`reduced_chi2`] of the
/// whitened residuals at the optimum, or 1 for the design alone, before a fit: the stated
/// noise taken as right) and whitened Jacobian `jacobian` (N×P); `scales` are the unknowns' natural
/// scales, `names` their names, `hints` an optional physical explanation per unknown
/// (appended when that unknown dominates an undetermined direction), and
/// `max_relative_std` the observability threshold.
///
/// # Errors
/// [`IdentifyError::TooFewPostures`] (N ≤ P), [`IdentifyError::RankDeficient`],
/// [`IdentifyError::Unobservable`].
pub fn analyze(
    jacobian: &DMatrix<f64>,
    s2: f64,
    scales: &[f64],
    names: &[String],
    hints: &[Option<String>],
    max_relative_std: f64,
    judged: usize,
    postures: usize,
) -> Result<Covariance, IdentifyError> {
    let (n, p) = jacobian.shape();
    if n <= p {
        return Err(IdentifyError::TooFewPostures { postures, equations: n, parameters: p });
    }
    let s_mat = DMatrix::from_diagonal(&DVector::from_column_slice(scales));
    let scaled = jacobian * &s_mat;
    let svd = scaled.clone().svd(false, true);
    let v_t = svd.v_t.as_ref().expect("V requested");
    let sigma = &svd.singular_values;
    let sigma_max = sigma.max();
    let dof = n - p;
    let name_of = |v: &DVector<f64>| {
        let mut text = describe_direction(v, names);
        let lead = v.iamax();
        if let Some(Some(h)) = hints.get(lead) {
            text.push_str(&format!(" ({h})"));
        }
        text
    };
    let deficient: Vec<String> = (0..p)
        .filter(|&i| sigma[i].is_nan() || sigma[i] <= RANK_TOLERANCE * sigma_max)
        .map(|i| name_of(&v_t.row(i).transpose()))
        .collect();
    if !deficient.is_empty() {
        return Err(IdentifyError::RankDeficient { directions: deficient });
    }
    // C = S (A_sᵀA_s)⁻¹ S s² = S V Σ⁻² Vᵀ S s².
    let mut inner = DMatrix::zeros(p, p);
    for i in 0..p {
        let v = v_t.row(i).transpose();
        inner += &v * v.transpose() / (sigma[i] * sigma[i]);
    }
    // The judged unknowns' marginal covariance in their scales: its eigenvectors are the
    // directions, the square roots of its eigenvalues their relative standard deviations.
    let judged = judged.min(p);
    if judged > 0 {
        let marginal = inner.view((0, 0), (judged, judged)).into_owned() * s2;
        let eig = marginal.symmetric_eigen();
        let mut weak = Vec::new();
        for i in 0..judged {
            let rel = eig.eigenvalues[i].max(0.0).sqrt();
            if rel.is_nan() || rel > max_relative_std {
                let mut v = DVector::zeros(p);
                v.rows_mut(0, judged).copy_from(&eig.eigenvectors.column(i));
                weak.push(format!("{} (relative uncertainty {rel:.1e})", name_of(&v)));
            }
        }
        if !weak.is_empty() {
            return Err(IdentifyError::Unobservable { directions: weak });
        }
    }
    let matrix = &s_mat * inner * &s_mat * s2;
    Ok(Covariance { matrix, reduced_chi2: s2, dof, t_factor: t_quantile_975(dof) })
}

#[cfg(test)]
mod tests {
    use super::t_quantile_975;

    /// Against tabulated quantiles (two-sided 95 %).
    #[test]
    fn t_quantiles_match_the_tables() {
        for (dof, t) in
            [(3, 3.182446), (5, 2.570582), (10, 2.228139), (30, 2.042272), (1000, 1.962339)]
        {
            assert!(
                (t_quantile_975(dof) - t).abs() < 2e-3 * t,
                "dof {dof}: {}",
                t_quantile_975(dof)
            );
        }
    }
}
