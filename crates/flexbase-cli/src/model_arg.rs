//! The MODEL argument shared by every subcommand that takes a model, and joint-space
//! vectors given on the command line.
//!
//! MODEL is a built-in name (`paper`), a path ending in `.toml` (a flexbase model file)
//! or a path ending in `.urdf`; `--overlay FILE` completes it (gravity, elastic base, tool
//! frame, extra frames). Files are read here; the library parses their contents.

use std::path::{Path, PathBuf};

use flexbase::{builtin, io, Model, ModelSpec};
use nalgebra::DVector;

use crate::failure::{Failure, InputContext};

/// MODEL and `--overlay`, flattened into a subcommand's arguments.
#[derive(clap::Args, Debug)]
pub struct ModelArgs {
    /// A built-in model (`paper`), a `.toml` model file or a `.urdf` file.
    #[arg(value_name = "MODEL")]
    pub model: String,
    /// A TOML overlay applied to MODEL: `gravity`, `tool_frame`, `[base]` (joints,
    /// stiffness, damping) and `[[frames]]`.
    #[arg(long, value_name = "FILE")]
    pub overlay: Option<PathBuf>,
}

impl ModelArgs {
    /// Reads, parses, overlays and builds the model; every error is bad input and names
    /// the file.
    pub fn load(&self) -> Result<Model, Failure> {
        let spec = self.spec_with_overlay()?;
        spec.build().input_context(|| match &self.overlay {
            None => format!("model `{}`", self.model),
            Some(o) => format!("model `{}` with overlay `{}`", self.model, o.display()),
        })
    }

    /// The model's description with the overlay applied, not yet built.
    pub fn spec_with_overlay(&self) -> Result<ModelSpec, Failure> {
        let mut spec = self.spec()?;
        if let Some(path) = &self.overlay {
            let text = read(path, "overlay")?;
            io::apply_overlay(&mut spec, &text)
                .input_context(|| format!("overlay file `{}`", path.display()))?;
        }
        Ok(spec)
    }

    fn spec(&self) -> Result<ModelSpec, Failure> {
        if let Some(spec) = builtin::spec(&self.model) {
            return Ok(spec);
        }
        let path = Path::new(&self.model);
        let extension = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match extension.as_deref() {
            Some("toml") => {
                let text = read(path, "model")?;
                io::spec_from_toml_str(&text)
                    .input_context(|| format!("model file `{}`", path.display()))
            }
            Some("urdf") => {
                let text = read(path, "URDF")?;
                io::spec_from_urdf_str(&text)
                    .input_context(|| format!("URDF file `{}`", path.display()))
            }
            _ => Err(Failure::input(format!(
                "unknown model `{}`: expected a built-in model ({}), a `.toml` model file or a \
                 `.urdf` file",
                self.model,
                builtin::BUILTIN_MODELS.join(", ")
            ))),
        }
    }
}

fn read(path: &Path, what: &str) -> Result<String, Failure> {
    std::fs::read_to_string(path)
        .input_context(|| format!("cannot read {what} file `{}`", path.display()))
}

/// Parses a comma-separated joint-space vector given as `flag` (e.g. `--q`), which must
/// have `expected` finite entries, in DoF order. `None` gives zeros.
pub fn joint_vector(
    flag: &str,
    text: Option<&str>,
    expected: usize,
) -> Result<DVector<f64>, Failure> {
    let Some(text) = text else { return Ok(DVector::zeros(expected)) };
    let entries: Vec<&str> =
        if text.trim().is_empty() { Vec::new() } else { text.split(',').collect() };
    if entries.len() != expected {
        return Err(Failure::input(format!(
            "{flag}: expected {expected} comma-separated values (one per DoF), got {}",
            entries.len()
        )));
    }
    let mut v = DVector::zeros(expected);
    for (i, entry) in entries.iter().enumerate() {
        let x: f64 = entry.trim().parse().map_err(|_| {
            Failure::input(format!("{flag}: entry {i} `{}` is not a number", entry.trim()))
        })?;
        if !x.is_finite() {
            return Err(Failure::input(format!("{flag}: entry {i} must be finite, got {x}")));
        }
        v[i] = x;
    }
    Ok(v)
}
