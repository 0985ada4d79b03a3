//! Which entries of `K_b` a fit estimates: the parameter vector `p`, its names and units,
//! and the map `p ↦ K_b(p)`.
//!
//! `K_b(p) = K_nom + Σ_k (p_k − p_k,nom) E_k`, with `E_k` the symmetric unit matrix of entry
//! (i, j) (ones at (i, j) and (j, i)). Entries not in `p` stay at the nominal value: the
//! rows and columns of [`StiffnessParameters::new`]'s `fixed` joints, and the
//! off-diagonal entries for [`StiffnessStructure::Diagonal`].

use nalgebra::{DMatrix, DVector};

use crate::model::{JointKind, Model};

/// The shape of the estimated `K_b`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum StiffnessStructure {
    /// Every entry of the symmetric matrix (m(m+1)/2 unknowns): couplings included.
    #[default]
    Full,
    /// The diagonal only (m unknowns); off-diagonal entries stay nominal.
    Diagonal,
}

impl StiffnessStructure {
    /// `full` or `diagonal`.
    pub fn name(&self) -> &'static str {
        match self {
            StiffnessStructure::Full => "full",
            StiffnessStructure::Diagonal => "diagonal",
        }
    }
    /// Parses `full` or `diagonal`.
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "full" => Some(StiffnessStructure::Full),
            "diagonal" => Some(StiffnessStructure::Diagonal),
            _ => None,
        }
    }
}

/// The estimated entries of `K_b` for one model.
#[derive(Clone, Debug, PartialEq)]
pub struct StiffnessParameters {
    /// Base DoF m.
    m: usize,
    /// (row, column) of each parameter, row ≤ column.
    entries: Vec<(usize, usize)>,
    /// The nominal `K_b` (the model's): the value of every entry not estimated, and the
    /// scale of each parameter.
    nominal: DMatrix<f64>,
    /// Base joint names.
    joints: Vec<String>,
    /// Base joint kinds (for units).
    kinds: Vec<JointKind>,
    /// `K` for stiffness, `D` for damping (names and units).
    symbol: char,
}

/// The unit of a stiffness entry between base coordinates of kinds `a` and `b`.
pub fn stiffness_unit(a: JointKind, b: JointKind) -> &'static str {
    match (a, b) {
        (JointKind::Prismatic, JointKind::Prismatic) => "N/m",
        (JointKind::Revolute, JointKind::Revolute) => "N*m/rad",
        _ => "N/rad",
    }
}

/// The unit of a base coordinate of kind `k`: `m` or `rad`.
pub fn coordinate_unit(k: JointKind) -> &'static str {
    match k {
        JointKind::Prismatic => "m",
        JointKind::Revolute => "rad",
    }
}

impl StiffnessParameters {
    /// The parameters of `model`'s base with `structure`; the rows and columns of the base
    /// joints `fixed` (indices from 0, < m) are held at the model's values.
    ///
    /// # Panics
    /// If a fixed index is not a base joint (a caller bug).
    #[track_caller]
    pub fn new(model: &Model, structure: StiffnessStructure, fixed: &[usize]) -> Self {
        let m = model.base_dof();
        assert!(fixed.iter().all(|&j| j < m), "fixed joints must be base joints");
        let mut entries = Vec::new();
        for i in 0..m {
            for j in i..m {
                let free = !fixed.contains(&i) && !fixed.contains(&j);
                let shaped = i == j || structure == StiffnessStructure::Full;
                if free && shaped {
                    entries.push((i, j));
                }
            }
        }
        let joints = model.joints()[..m].iter().map(|j| j.name.clone()).collect();
        let kinds = model.joints()[..m].iter().map(|j| j.kind).collect();
        Self { m, entries, nominal: model.base_stiffness().clone(), joints, kinds, symbol: 'K' }
    }

    /// The same entries of the base damping `D_b` instead (nominal: the model's `D_b`),
    /// named `D[a,b]` with units N·s/m, N·m·s/rad, N·s/rad.
    #[track_caller]
    pub fn damping(model: &Model, structure: StiffnessStructure, fixed: &[usize]) -> Self {
        let mut p = Self::new(model, structure, fixed);
        p.nominal = model.base_damping().clone();
        p.symbol = 'D';
        p
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether no entry is estimated.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Base DoF m.
    pub fn base_dof(&self) -> usize {
        self.m
    }

    /// (row, column) of parameter `k` (row ≤ column).
    pub fn entry(&self, k: usize) -> (usize, usize) {
        self.entries[k]
    }

    /// The base joint names, in DoF order.
    pub fn joint_names(&self) -> &[String] {
        &self.joints
    }

    /// The base joint kinds, in DoF order.
    pub fn joint_kinds(&self) -> &[JointKind] {
        &self.kinds
    }

    /// The nominal `K_b` (N/m, N·m/rad).
    pub fn nominal(&self) -> &DMatrix<f64> {
        &self.nominal
    }

    /// `K[a,b]`, the name of parameter `k`.
    pub fn name(&self, k: usize) -> String {
        let (i, j) = self.entries[k];
        format!("{}[{},{}]", self.symbol, self.joints[i], self.joints[j])
    }

    /// The unit of parameter `k` (`N/m`, `N*m/rad` or `N/rad`).
    pub fn unit(&self, k: usize) -> &'static str {
        let (i, j) = self.entries[k];
        let unit = stiffness_unit(self.kinds[i], self.kinds[j]);
        if self.symbol == 'D' {
            match unit {
                "N/m" => "N*s/m",
                "N*m/rad" => "N*m*s/rad",
                _ => "N*s/rad",
            }
        } else {
            unit
        }
    }

    /// The parameter vector of the symmetric matrix `k_b`.
    pub fn values(&self, k_b: &DMatrix<f64>) -> DVector<f64> {
        entry_values(k_b, &self.entries)
    }

    /// `K_b(p)`: the nominal matrix with the parameters' entries set (symmetric).
    #[track_caller]
    pub fn matrix(&self, p: &DVector<f64>) -> DMatrix<f64> {
        assert_eq!(p.len(), self.len(), "one value per parameter");
        with_symmetric_entries(&self.nominal, &self.entries, p)
    }

    /// `E_k x`: the derivative of `K_b(p) x` with respect to parameter `k`.
    pub fn basis_times(&self, k: usize, x: &DVector<f64>) -> DVector<f64> {
        let (i, j) = self.entries[k];
        let mut out = DVector::zeros(self.m);
        out[i] += x[j];
        if i != j {
            out[j] += x[i];
        }
        out
    }

    /// The natural scale of parameter `k`: `sqrt(K_nom[i,i]·K_nom[j,j])` (its unit; 1 when
    /// the nominal diagonal is zero). Relative
    /// uncertainties and observability are judged in these units.
    pub fn scale(&self, k: usize) -> f64 {
        let (i, j) = self.entries[k];
        let s = (self.nominal[(i, i)].abs() * self.nominal[(j, j)].abs()).sqrt();
        if s > 0.0 {
            s
        } else {
            1.0
        }
    }

    /// Whether base coordinate `j` appears in some parameter.
    pub fn involves(&self, j: usize) -> bool {
        self.entries.iter().any(|&(a, b)| a == j || b == j)
    }
}

/// The entries `(i, j)` of `k` as a vector, in the order of `entries`.
pub(crate) fn entry_values(k: &DMatrix<f64>, entries: &[(usize, usize)]) -> DVector<f64> {
    DVector::from_iterator(entries.len(), entries.iter().map(|&(i, j)| k[(i, j)]))
}

/// `nominal` with entry `(i, j)` and `(j, i)` set to `values[k]` for the k-th of `entries`.
pub(crate) fn with_symmetric_entries(
    nominal: &DMatrix<f64>,
    entries: &[(usize, usize)],
    values: &DVector<f64>,
) -> DMatrix<f64> {
    let mut k = nominal.clone();
    for (&(i, j), &v) in entries.iter().zip(values.iter()) {
        k[(i, j)] = v;
        k[(j, i)] = v;
    }
    k
}
