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

/// The largest input file (model, overlay, URDF, scenario) the CLI reads: 4 MiB, far above
/// any real robot description without meshes (the shipped Panda URDF is 10 kB), and small
/// enough that parsing it stays within a few hundred MB.
pub const MAX_INPUT_FILE_BYTES: u64 = 4 << 20;

/// Reads an input file as UTF-8 text: only a regular file (after symlinks), of at most
/// [`MAX_INPUT_FILE_BYTES`], so a device (`/dev/zero`), a FIFO or a growing file cannot
/// hang or exhaust memory. `what` names the file's role in messages (`model`, `overlay`).
pub fn read(path: &Path, what: &str) -> Result<String, Failure> {
    use std::io::Read;
    let shown = crate::text::quoted_path(path);
    let meta =
        std::fs::metadata(path).input_context(|| format!("cannot read {what} file {shown}"))?;
    if !meta.is_file() {
        return Err(Failure::input(format!(
            "cannot read {what} file {shown}: not a regular file (devices, FIFOs and \
             directories are refused)"
        )));
    }
    if meta.len() > MAX_INPUT_FILE_BYTES {
        return Err(Failure::input(format!(
            "cannot read {what} file {shown}: {} bytes, more than the limit of \
             {MAX_INPUT_FILE_BYTES} bytes (4 MiB)",
            meta.len()
        )));
    }
    let file =
        std::fs::File::open(path).input_context(|| format!("cannot read {what} file {shown}"))?;
    // `take` bounds the read even if the file grows after the size check.
    let mut bytes = Vec::new();
    file.take(MAX_INPUT_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .input_context(|| format!("cannot read {what} file {shown}"))?;
    if bytes.len() as u64 > MAX_INPUT_FILE_BYTES {
        return Err(Failure::input(format!(
            "cannot read {what} file {shown}: more than the limit of {MAX_INPUT_FILE_BYTES} \
             bytes (4 MiB)"
        )));
    }
    String::from_utf8(bytes).map_err(|_| {
        Failure::input(format!("cannot read {what} file {shown}: it is not UTF-8 text"))
    })
}

/// The largest magnitude of an entry of a vector flag (`--q`, `--theta`, `--target`, …),
/// the same as for a scenario's vectors.
pub use flexbase::scenario::MAX_VECTOR_ENTRY;

/// Parses a comma-separated joint-space vector given as `flag` (e.g. `--q`), which must
/// have `expected` finite entries of magnitude at most [`MAX_VECTOR_ENTRY`], in DoF order.
/// `None` gives zeros.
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
        if x.abs() > MAX_VECTOR_ENTRY {
            return Err(Failure::input(format!(
                "{flag}: entry {i} is {x:e}, beyond the accepted magnitude {MAX_VECTOR_ENTRY:e} \
                 (the dynamics would overflow)"
            )));
        }
        v[i] = x;
    }
    Ok(v)
}
