//! numpy conversions: library vectors and matrices to arrays, array-likes to vectors.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, PyArray1, PyArray2, PyArrayLike1};
use pyo3::prelude::*;

/// A 1-D float64 array-like accepted as a vector (numpy array, list, tuple; converted to
/// float64 if needed).
pub type VectorArg<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;

/// A 1-D array copied from `values`.
pub fn array1<'py>(py: Python<'py>, values: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, values)
}

/// A 1-D array copied from a vector.
pub fn vector<'py>(py: Python<'py>, v: &DVector<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// A 1-D array of a 3-vector.
pub fn vector3<'py>(py: Python<'py>, v: &Vector3<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v.as_slice())
}

/// A 2-D (row-major) array copied from a matrix.
pub fn matrix<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    PyArray2::from_owned_array(py, Array2::from_shape_fn(m.shape(), |(i, j)| m[(i, j)]))
}

/// A 3×3 array copied from a rotation matrix.
pub fn matrix3<'py>(py: Python<'py>, m: &Matrix3<f64>) -> Bound<'py, PyArray2<f64>> {
    PyArray2::from_owned_array(py, Array2::from_shape_fn((3, 3), |(i, j)| m[(i, j)]))
}

/// Copies an array-like into `out` when the lengths agree (no allocation), else returns a
/// new vector of the given length, so that the library can report the wrong length.
pub fn copy_into(arg: &VectorArg<'_>, out: &mut DVector<f64>) -> Option<DVector<f64>> {
    let a = arg.as_array();
    if a.len() == out.len() {
        for (o, v) in out.iter_mut().zip(a.iter()) {
            *o = *v;
        }
        None
    } else {
        Some(DVector::from_iterator(a.len(), a.iter().copied()))
    }
}

/// An array-like as a new vector.
pub fn to_vector(arg: &VectorArg<'_>) -> DVector<f64> {
    let a = arg.as_array();
    DVector::from_iterator(a.len(), a.iter().copied())
}

/// An array-like as a `Vec`.
pub fn to_vec(arg: &VectorArg<'_>) -> Vec<f64> {
    arg.as_array().iter().copied().collect()
}
