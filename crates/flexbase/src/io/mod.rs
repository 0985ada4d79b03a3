//! Reading models from text: TOML model files, URDF files and TOML overlays.
//!
//! The library never touches the file system: every function takes the file's contents
//! as `&str`, and the caller (the `flexbase` command) reads the file and names it in its
//! messages. Each reader parses in two stages, as ripgrep does: the text deserializes into
//! raw structs that reject unknown keys, then the raw values are validated into a
//! [`ModelSpec`] with messages naming the key path and the bad value
//! ([`LoadError::Invalid`]); finally [`ModelSpec::build`] checks the model itself
//! ([`LoadError::Model`]).
//!
//! - [`model_from_toml_str`] / [`spec_from_toml_str`]: flexbase's own model format.
//! - [`model_from_urdf_str`] / [`spec_from_urdf_str`]: a URDF robot, completed by an
//!   optional overlay (gravity, elastic base, tool frame, extra frames).
//! - [`apply_overlay`]: the overlay alone, on any [`ModelSpec`].
//!
//! ```
//! let text = r#"
//! name = "pendulum"
//! [[links]]
//! name = "world"
//! [[links]]
//! name = "rod"
//! mass = 1.0
//! com = [0.0, 0.0, -1.0]
//! [[joints]]
//! name = "hinge"
//! type = "revolute"
//! parent = "world"
//! child = "rod"
//! axis = [0, 1, 0]
//! "#;
//! let model = flexbase::io::model_from_toml_str(text).unwrap();
//! assert_eq!(model.dof(), 1);
//! assert_eq!(model.gravity().z, -9.81);
//! ```
//!
//! [`ModelSpec`]: crate::ModelSpec
//! [`ModelSpec::build`]: crate::ModelSpec::build
//! [`LoadError::Invalid`]: crate::LoadError::Invalid
//! [`LoadError::Model`]: crate::LoadError::Model

pub mod toml_model;
pub mod urdf;

pub use toml_model::{apply_overlay, model_from_toml_str, spec_from_toml_str};
pub use urdf::{model_from_urdf_str, spec_from_urdf_str};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::LoadError;

/// Default gravity of model files and URDF (m/s², world frame): 9.81 along −z.
pub const DEFAULT_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

/// The most characters of a source line a TOML error message quotes.
pub const MAX_QUOTED_CHARS: usize = 120;

/// The message of a TOML error in `text`, safe to show whatever file `text` came from.
///
/// A text that is not TOML at all (a syntax error: `/etc/passwd`, a URDF given as an
/// overlay) is not quoted: the message gives the line, the column and the parser's
/// complaint only. A text that is TOML but does not fit the schema (unknown key, wrong
/// type) keeps the parser's quote of the offending line, cut at [`MAX_QUOTED_CHARS`]
/// characters; control characters are escaped everywhere.
pub fn toml_error_message(text: &str, error: &toml::de::Error) -> String {
    if toml::from_str::<toml::Table>(text).is_err() {
        let at = error.span().map(|span| {
            let before = &text.as_bytes()[..span.start.min(text.len())];
            let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
            let line_start = before.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
            let column = String::from_utf8_lossy(&before[line_start..]).chars().count() + 1;
            format!(" at line {line}, column {column}")
        });
        let message = error.message().trim_end();
        return format!(
            "not valid TOML{}: {}",
            at.unwrap_or_default(),
            escape_line(message, usize::MAX)
        );
    }
    let quote = |line: &str| {
        // The parser quotes source lines as `12 | text`; its own lines are not cut.
        let number = line.trim_start().split(" | ").next().unwrap_or("");
        let is_source = !number.is_empty() && number.bytes().all(|b| b.is_ascii_digit());
        if is_source {
            escape_line(line, MAX_QUOTED_CHARS)
        } else {
            escape_line(line, usize::MAX)
        }
    };
    error.to_string().trim_end().lines().map(quote).collect::<Vec<_>>().join("\n")
}

/// One line with control characters escaped, cut at `max` characters.
fn escape_line(line: &str, max: usize) -> String {
    let mut out = String::new();
    for (i, c) in line.chars().enumerate() {
        if i == max {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.extend(c.escape_unicode());
        } else {
            out.push(c);
        }
    }
    out
}

/// A [`LoadError::Invalid`] at `path`.
pub(crate) fn invalid(path: impl Into<String>, message: impl Into<String>) -> LoadError {
    LoadError::Invalid { path: path.into(), message: message.into() }
}

/// Rejects NaN and ±∞ (TOML accepts `nan` and `inf`; URDF readers parse them too).
pub(crate) fn finite(path: &str, value: f64) -> Result<f64, LoadError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(invalid(path, format!("must be a finite number, got {value}")))
    }
}

/// A finite 3-vector from a list that must have exactly three entries.
pub(crate) fn vector3(path: &str, values: &[f64]) -> Result<Vector3<f64>, LoadError> {
    if values.len() != 3 {
        return Err(invalid(
            path,
            format!("must have 3 entries, got {} ({values:?})", values.len()),
        ));
    }
    let mut v = Vector3::zeros();
    for (i, &x) in values.iter().enumerate() {
        v[i] = finite(&format!("{path}[{i}]"), x)?;
    }
    Ok(v)
}

/// The placement `xyz` (m), `rpy` (rad) in URDF's convention: fixed-axis roll, pitch,
/// yaw, `R = Rz(yaw) Ry(pitch) Rx(roll)`.
pub(crate) fn placement(xyz: Vector3<f64>, rpy: Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(xyz),
        UnitQuaternion::from_euler_angles(rpy.x, rpy.y, rpy.z),
    )
}

/// Prefixes the key path of an [`LoadError::Invalid`] (and the message of a syntax error)
/// with `prefix`, e.g. `overlay`.
pub(crate) fn in_file(prefix: &str, err: LoadError) -> LoadError {
    match err {
        LoadError::Invalid { path, message } => {
            LoadError::Invalid { path: format!("{prefix}: {path}"), message }
        }
        LoadError::Toml(message) => LoadError::Toml(format!("{prefix}: {message}")),
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rpy_is_fixed_axis_roll_pitch_yaw() {
        let (r, p, y) = (0.3, -0.7, 1.1);
        let iso = placement(Vector3::zeros(), Vector3::new(r, p, y));
        let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), y);
        let ry = nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), p);
        let rx = nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), r);
        let expected = (rz * ry * rx).into_inner();
        let got = iso.rotation.to_rotation_matrix().into_inner();
        assert!((got - expected).abs().max() < 1e-14);
    }

    #[test]
    fn vector3_names_length_and_non_finite_entries() {
        let e = vector3("joints[0].axis", &[0.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("joints[0].axis") && e.to_string().contains("got 2"));
        let e = vector3("links[1].com", &[0.0, f64::NAN, 1.0]).unwrap_err();
        assert!(e.to_string().contains("links[1].com[1]") && e.to_string().contains("NaN"));
    }
}
