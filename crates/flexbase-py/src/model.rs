//! `Model`: the immutable rigid-body model with its elastic base, loaded from a built-in
//! name, a TOML model file or a URDF file with an optional TOML overlay.

use std::path::{Path, PathBuf};

use flexbase::{builtin, io, Data, Model, ModelSpec};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

use crate::convert::{self, VectorArg};
use crate::errors;

/// A frame pose as numpy arrays: position (3,) and rotation (3, 3).
type Pose<'py> = (Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>);

/// A model: joints (the first `base_dof` are the elastic base x_b, the rest the arm θ),
/// point masses and inertias, gravity, base stiffness K_b and damping D_b, named frames.
///
/// Load with `Model.builtin("paper")`, `Model.from_toml(text)`, `Model.from_urdf(text,
/// overlay)` or `Model.load(path_or_name, overlay=None)` (alias `flexbase.load_model`).
#[pyclass(name = "Model", module = "flexbase", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyModel {
    pub(crate) inner: Model,
}

/// Loads MODEL as the CLI does: a built-in name, a `.toml` model file or a `.urdf` file,
/// with an optional TOML overlay file (`gravity`, `tool_frame`, `[base]`, `[[frames]]`).
pub fn load_model_path(model: &str, overlay: Option<&Path>) -> PyResult<Model> {
    let mut spec: ModelSpec = match builtin::spec(model) {
        Some(spec) => spec,
        None => {
            let path = Path::new(model);
            let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
            match ext.as_deref() {
                Some("toml") => {
                    let text = errors::read_text(path, "model")?;
                    io::spec_from_toml_str(&text)
                        .map_err(|e| errors::input(format!("model file `{}`", path.display()), e))?
                }
                Some("urdf") => {
                    let text = errors::read_text(path, "URDF")?;
                    io::spec_from_urdf_str(&text)
                        .map_err(|e| errors::input(format!("URDF file `{}`", path.display()), e))?
                }
                _ => {
                    return Err(errors::value(format!(
                        "unknown model `{model}`: expected a built-in model ({}), a `.toml` \
                         model file or a `.urdf` file",
                        builtin::BUILTIN_MODELS.join(", ")
                    )))
                }
            }
        }
    };
    if let Some(path) = overlay {
        let text = errors::read_text(path, "overlay")?;
        io::apply_overlay(&mut spec, &text)
            .map_err(|e| errors::input(format!("overlay file `{}`", path.display()), e))?;
    }
    spec.build().map_err(|e| match overlay {
        None => errors::input(format!("model `{model}`"), e),
        Some(o) => errors::input(format!("model `{model}` with overlay `{}`", o.display()), e),
    })
}

fn spec_with_overlay(mut spec: ModelSpec, overlay: Option<&str>, what: &str) -> PyResult<Model> {
    if let Some(text) = overlay {
        io::apply_overlay(&mut spec, text).map_err(|e| errors::input("overlay", e))?;
    }
    spec.build().map_err(|e| errors::input(what, e))
}

impl PyModel {
    fn frame_of(&self, frame: Option<&str>) -> PyResult<usize> {
        match frame {
            Some(name) => self
                .inner
                .frame_index(name)
                .ok_or_else(|| errors::value(format!("unknown frame `{name}`"))),
            None => self.inner.tool_frame().ok_or_else(|| {
                errors::value("the model has no tool frame; name one with `frame=`")
            }),
        }
    }

    fn configuration(&self, q: &VectorArg<'_>) -> PyResult<nalgebra::DVector<f64>> {
        let q = convert::to_vector(q);
        if q.len() != self.inner.dof() {
            return Err(errors::value(format!(
                "q has {} entries, the model has {} DoF (base, then arm)",
                q.len(),
                self.inner.dof()
            )));
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(errors::value("q is not finite"));
        }
        Ok(q)
    }
}

#[pymethods]
impl PyModel {
    /// A built-in model by name (`"paper"`: the paper's reconstructed planar system).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<Self> {
        builtin::model(name).map(|inner| Self { inner }).ok_or_else(|| {
            errors::value(format!(
                "unknown built-in model `{name}` (built-in: {})",
                builtin::BUILTIN_MODELS.join(", ")
            ))
        })
    }

    /// A model from the text of a flexbase TOML model file, with an optional overlay text.
    #[staticmethod]
    #[pyo3(signature = (text, overlay=None))]
    fn from_toml(text: &str, overlay: Option<&str>) -> PyResult<Self> {
        let spec = io::spec_from_toml_str(text).map_err(|e| errors::input("model", e))?;
        Ok(Self { inner: spec_with_overlay(spec, overlay, "model")? })
    }

    /// A model from URDF text, completed by an optional TOML overlay text (gravity, the
    /// elastic base joints with K_b and D_b, the tool frame, extra frames).
    #[staticmethod]
    #[pyo3(signature = (text, overlay=None))]
    fn from_urdf(text: &str, overlay: Option<&str>) -> PyResult<Self> {
        let spec = io::spec_from_urdf_str(text).map_err(|e| errors::input("URDF", e))?;
        Ok(Self { inner: spec_with_overlay(spec, overlay, "URDF")? })
    }

    /// A model by name or path, as the CLI's MODEL argument: a built-in name, a `.toml`
    /// model file or a `.urdf` file, with an optional overlay file.
    #[staticmethod]
    #[pyo3(signature = (model, overlay=None))]
    fn load(model: PathBuf, overlay: Option<PathBuf>) -> PyResult<Self> {
        let inner = load_model_path(&model.to_string_lossy(), overlay.as_deref())?;
        Ok(Self { inner })
    }

    /// Model name.
    #[getter]
    fn name(&self) -> String {
        self.inner.name().to_string()
    }
    /// Number of DoF (base + arm).
    #[getter]
    fn dof(&self) -> usize {
        self.inner.dof()
    }
    /// Number of elastic base DoF m (the first m joints, x_b).
    #[getter]
    fn base_dof(&self) -> usize {
        self.inner.base_dof()
    }
    /// Number of actuated arm DoF n (θ).
    #[getter]
    fn arm_dof(&self) -> usize {
        self.inner.arm_dof()
    }
    /// Joint names in DoF order (base first).
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.joints().iter().map(|j| j.name.clone()).collect()
    }
    /// Frame names.
    #[getter]
    fn frame_names(&self) -> Vec<String> {
        self.inner.frames().iter().map(|f| f.name.clone()).collect()
    }
    /// The tool frame's name, or None.
    #[getter]
    fn tool_frame(&self) -> Option<String> {
        self.inner.tool_frame().map(|i| self.inner.frames()[i].name.clone())
    }
    /// Gravity (m/s², world frame), shape (3,).
    #[getter]
    fn gravity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        convert::vector3(py, &self.inner.gravity())
    }
    /// Base stiffness K_b (N/m, N·m/rad), shape (m, m).
    #[getter]
    fn base_stiffness<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, self.inner.base_stiffness())
    }
    /// Base damping D_b (N·s/m, N·m·s/rad), shape (m, m).
    #[getter]
    fn base_damping<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        convert::matrix(py, self.inner.base_damping())
    }
    /// Total mass (kg).
    #[getter]
    fn total_mass(&self) -> f64 {
        self.inner.total_mass()
    }

    /// The pose of `frame` (default: the tool frame) at configuration `q` (all DoF, base
    /// first): `(position (3,) in m, rotation (3, 3))`, both in world axes.
    #[pyo3(signature = (q, frame=None))]
    fn frame_pose<'py>(
        &self,
        py: Python<'py>,
        q: VectorArg<'py>,
        frame: Option<&str>,
    ) -> PyResult<Pose<'py>> {
        let f = self.frame_of(frame)?;
        let q = self.configuration(&q)?;
        let mut data = Data::new(&self.inner);
        flexbase::forward_kinematics(&self.inner, &mut data, &q);
        Ok((
            convert::vector3(py, &data.frame_positions()[f]),
            convert::matrix3(py, &data.frame_rotations()[f]),
        ))
    }

    /// Gravity torques g(q) = (∂V_g/∂q)ᵀ (N·m, N) at configuration `q`, shape (dof,).
    fn gravity_torques<'py>(
        &self,
        py: Python<'py>,
        q: VectorArg<'py>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let q = self.configuration(&q)?;
        let mut data = Data::new(&self.inner);
        flexbase::forward_kinematics(&self.inner, &mut data, &q);
        Ok(convert::vector(py, flexbase::gravity_torques(&self.inner, &mut data)))
    }

    /// Mass matrix M(q) (kg, kg·m), shape (dof, dof).
    fn mass_matrix<'py>(
        &self,
        py: Python<'py>,
        q: VectorArg<'py>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let q = self.configuration(&q)?;
        let mut data = Data::new(&self.inner);
        Ok(convert::matrix(py, flexbase::mass_matrix(&self.inner, &mut data, &q)))
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(name={:?}, base_dof={}, arm_dof={}, tool_frame={:?})",
            self.inner.name(),
            self.inner.base_dof(),
            self.inner.arm_dof(),
            self.tool_frame()
        )
    }
}

/// Loads a model by name or path (see `Model.load`).
#[pyfunction]
#[pyo3(signature = (model, overlay=None))]
pub fn load_model(model: PathBuf, overlay: Option<PathBuf>) -> PyResult<PyModel> {
    PyModel::load(model, overlay)
}
