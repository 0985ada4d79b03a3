//! Measurement logs as CSV with a `name [unit]` header, as `trace.csv` writes.
//!
//! **Static log**: one row per held posture. Columns, in any order:
//!
//! | column | unit | |
//! |---|---|---|
//! | `theta_<joint>` | `rad` or `m` | every arm joint (required) |
//! | `base_<joint>` | `rad` or `m` | measured base deflection, every base joint (measurement (a)) |
//! | `tool_x`, `tool_y`, `tool_z` | `m` | measured tool position, world (measurement (b)) |
//! | `tool_qw`, `tool_qx`, `tool_qy`, `tool_qz` | `1` | measured tool orientation, world (optional, all four) |
//! | `force_x`, `force_y`, `force_z` | `N` | known force at the tool origin, world (optional) |
//! | `moment_x`, `moment_y`, `moment_z` | `N*m` | known moment, world (optional) |
//! | `payload` | `kg` | known point mass at the tool origin (optional; adds `m·g` to the force) |
//!
//! **Ring-down log**: one row per sample, `time [s]` (increasing, uniform), `base_<joint>`
//! for every base joint, and optionally `theta_<joint>` (constant: the posture).
//!
//! Every error names the line (the header is line 1) and the column. Unknown columns are
//! errors too (a misspelt joint would otherwise be silently dropped).

use nalgebra::{DVector, Matrix3, Quaternion, UnitQuaternion, Vector3, Vector6};

use super::parameters::coordinate_unit;
use super::synth::payload_wrench;
use super::tool_fit::ToolMeasurement;
use super::StaticPosture;
use crate::Model;

/// A log that cannot be read, with where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("line {line}{}: {message}", column.as_ref().map(|c| format!(", column `{c}`")).unwrap_or_default())]
pub struct LogError {
    /// Line of the file (the header is line 1).
    pub line: usize,
    /// The column's header, if the error is in one.
    pub column: Option<String>,
    /// What is wrong.
    pub message: String,
}

/// A parsed static log.
#[derive(Clone, Debug, PartialEq)]
pub struct StaticLog {
    /// The postures with their known wrenches.
    pub postures: Vec<StaticPosture>,
    /// Measured base deflections (m, rad), if the log has `base_*` columns.
    pub base: Option<Vec<DVector<f64>>>,
    /// Measured tool poses, if the log has `tool_*` columns.
    pub tool: Option<Vec<ToolMeasurement>>,
}

/// A parsed ring-down log.
#[derive(Clone, Debug, PartialEq)]
pub struct DecayLog {
    /// Sample times (s), increasing.
    pub time: Vec<f64>,
    /// Measured base deflection per sample (m, rad).
    pub base: Vec<DVector<f64>>,
    /// The posture (rad, m), if the log has `theta_*` columns.
    pub theta: Option<DVector<f64>>,
}

struct Table {
    names: Vec<String>,
    units: Vec<String>,
    headers: Vec<String>,
    rows: Vec<Vec<f64>>,
}

fn err(line: usize, column: Option<&str>, message: impl Into<String>) -> LogError {
    LogError { line, column: column.map(String::from), message: message.into() }
}

fn parse_table(text: &str) -> Result<Table, LogError> {
    let mut lines =
        text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'));
    let Some((h, header)) = lines.next() else {
        return Err(err(1, None, "the log is empty: expected a `name [unit]` header"));
    };
    let mut names = Vec::new();
    let mut units = Vec::new();
    let mut headers = Vec::new();
    for cell in header.split(',') {
        let cell = cell.trim();
        let (name, unit) = match (cell.find('['), cell.ends_with(']')) {
            (Some(i), true) => (cell[..i].trim(), cell[i + 1..cell.len() - 1].trim()),
            _ => return Err(err(h + 1, Some(cell), "a header cell must be `name [unit]`")),
        };
        if names.iter().any(|n| n == name) {
            return Err(err(h + 1, Some(cell), "duplicate column"));
        }
        names.push(name.to_string());
        units.push(unit.to_string());
        headers.push(cell.to_string());
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != names.len() {
            return Err(err(
                i + 1,
                None,
                format!("{} values, the header has {} columns", cells.len(), names.len()),
            ));
        }
        let mut row = Vec::with_capacity(cells.len());
        for (c, cell) in cells.iter().enumerate() {
            let v: f64 = cell.trim().parse().map_err(|_| {
                err(i + 1, Some(&headers[c]), format!("`{}` is not a number", cell.trim()))
            })?;
            if !v.is_finite() {
                return Err(err(i + 1, Some(&headers[c]), format!("{v} is not finite")));
            }
            row.push(v);
        }
        rows.push((i + 1, row));
    }
    // Each row keeps its line number as a last, hidden cell (for messages).
    let rows = rows
        .into_iter()
        .map(|(l, mut r)| {
            r.push(l as f64);
            r
        })
        .collect();
    Ok(Table { names, units, headers, rows })
}

impl Table {
    fn line(&self, row: usize) -> usize {
        *self.rows[row].last().expect("line number appended") as usize
    }
    fn find(&self, name: &str, unit: &str, used: &mut [bool]) -> Result<Option<usize>, LogError> {
        let Some(c) = self.names.iter().position(|n| n == name) else { return Ok(None) };
        used[c] = true;
        if self.units[c] != unit {
            return Err(err(
                1,
                Some(&self.headers[c]),
                format!("unit `{}`, expected `{unit}`", self.units[c]),
            ));
        }
        Ok(Some(c))
    }
    fn require(&self, name: &str, unit: &str, used: &mut [bool]) -> Result<usize, LogError> {
        self.find(name, unit, used)?
            .ok_or_else(|| err(1, None, format!("missing column `{name} [{unit}]`")))
    }
    fn group(
        &self,
        names: &[String],
        units: &[&str],
        used: &mut [bool],
    ) -> Result<Option<Vec<usize>>, LogError> {
        let found: Vec<Option<usize>> = names
            .iter()
            .zip(units)
            .map(|(n, u)| self.find(n, u, used))
            .collect::<Result<_, _>>()?;
        if found.iter().all(Option::is_none) {
            return Ok(None);
        }
        if let Some(k) = found.iter().position(Option::is_none) {
            return Err(err(
                1,
                None,
                format!(
                    "missing column `{} [{}]` (the others of its group are present)",
                    names[k], units[k]
                ),
            ));
        }
        Ok(Some(found.into_iter().flatten().collect()))
    }
    fn unknown(&self, used: &[bool]) -> Result<(), LogError> {
        match used.iter().position(|u| !u) {
            Some(c) => Err(err(
                1,
                Some(&self.headers[c]),
                "unknown column (see the log schema in docs/identify.md)",
            )),
            None => Ok(()),
        }
    }
}

fn joint_columns(model: &Model, prefix: &str, arm: bool) -> (Vec<String>, Vec<&'static str>) {
    let m = model.base_dof();
    let joints = if arm { &model.joints()[m..] } else { &model.joints()[..m] };
    (
        joints.iter().map(|j| format!("{prefix}{}", j.name)).collect(),
        joints.iter().map(|j| coordinate_unit(j.kind)).collect(),
    )
}

fn vector(row: &[f64], cols: &[usize]) -> DVector<f64> {
    DVector::from_iterator(cols.len(), cols.iter().map(|&c| row[c]))
}

/// Parses a static log for `model`.
///
/// # Errors
/// A [`LogError`] naming the line and column: a malformed header, a wrong unit, a missing
/// or unknown column, a cell that is not a finite number, a row of the wrong length, a
/// log with neither `base_*` nor `tool_*` columns, a tool quaternion of zero norm.
pub fn parse_static_log(model: &Model, text: &str) -> Result<StaticLog, LogError> {
    let t = parse_table(text)?;
    let mut used = vec![false; t.names.len()];
    let (arm_names, arm_units) = joint_columns(model, "theta_", true);
    let theta_cols: Vec<usize> = arm_names
        .iter()
        .zip(&arm_units)
        .map(|(n, u)| t.require(n, u, &mut used))
        .collect::<Result<_, _>>()?;
    let (base_names, base_units) = joint_columns(model, "base_", false);
    let base_cols = t.group(&base_names, &base_units, &mut used)?;
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let pos_cols = t.group(&s(&["tool_x", "tool_y", "tool_z"]), &["m"; 3], &mut used)?;
    let quat_cols =
        t.group(&s(&["tool_qw", "tool_qx", "tool_qy", "tool_qz"]), &["1"; 4], &mut used)?;
    let force_cols = t.group(&s(&["force_x", "force_y", "force_z"]), &["N"; 3], &mut used)?;
    let moment_cols = t.group(&s(&["moment_x", "moment_y", "moment_z"]), &["N*m"; 3], &mut used)?;
    let payload_col = t.find("payload", "kg", &mut used)?;
    t.unknown(&used)?;
    if base_cols.is_none() && pos_cols.is_none() {
        return Err(err(1, None, "no measurement: expected `base_<joint>` columns (base deflection) or `tool_x, tool_y, tool_z` (tool position)"));
    }
    if quat_cols.is_some() && pos_cols.is_none() {
        return Err(err(
            1,
            None,
            "tool orientation columns need the tool position columns `tool_x, tool_y, tool_z`",
        ));
    }
    let mut postures = Vec::new();
    let mut base = base_cols.as_ref().map(|_| Vec::new());
    let mut tool = pos_cols.as_ref().map(|_| Vec::new());
    for (r, row) in t.rows.iter().enumerate() {
        let mut wrench = Vector6::zeros();
        if let Some(f) = &force_cols {
            for k in 0..3 {
                wrench[k] = row[f[k]];
            }
        }
        if let Some(mo) = &moment_cols {
            for k in 0..3 {
                wrench[3 + k] = row[mo[k]];
            }
        }
        if let Some(p) = payload_col {
            if row[p] < 0.0 {
                return Err(err(
                    t.line(r),
                    Some(&t.headers[p]),
                    format!("a payload of {} kg is negative", row[p]),
                ));
            }
            wrench += payload_wrench(model, row[p]);
        }
        postures.push(StaticPosture::new(vector(row, &theta_cols), wrench));
        if let (Some(b), Some(cols)) = (base.as_mut(), &base_cols) {
            b.push(vector(row, cols));
        }
        if let (Some(tl), Some(p)) = (tool.as_mut(), &pos_cols) {
            let position = Vector3::new(row[p[0]], row[p[1]], row[p[2]]);
            let rotation = match &quat_cols {
                None => None,
                Some(q) => {
                    let quat = Quaternion::new(row[q[0]], row[q[1]], row[q[2]], row[q[3]]);
                    if quat.norm() < 1e-6 {
                        return Err(err(
                            t.line(r),
                            Some(&t.headers[q[0]]),
                            "the tool quaternion has zero norm",
                        ));
                    }
                    let rot: Matrix3<f64> =
                        UnitQuaternion::from_quaternion(quat).to_rotation_matrix().into_inner();
                    Some(rot)
                }
            };
            tl.push(ToolMeasurement { position, rotation });
        }
    }
    if postures.is_empty() {
        return Err(err(2, None, "the log has a header but no rows"));
    }
    Ok(StaticLog { postures, base, tool })
}

/// Writes a static log for `model` (the inverse of [`parse_static_log`]; the wrench as
/// force and moment columns, numbers in Rust's shortest round-trip form).
///
/// # Panics
/// If the lengths of `log`'s vectors disagree with each other (a caller bug).
pub fn write_static_log(model: &Model, log: &StaticLog) -> String {
    let (arm_names, arm_units) = joint_columns(model, "theta_", true);
    let (base_names, base_units) = joint_columns(model, "base_", false);
    let mut header: Vec<String> =
        arm_names.iter().zip(&arm_units).map(|(n, u)| format!("{n} [{u}]")).collect();
    if log.base.is_some() {
        header.extend(base_names.iter().zip(&base_units).map(|(n, u)| format!("{n} [{u}]")));
    }
    let with_rotation = log.tool.as_ref().is_some_and(|t| t.iter().all(|y| y.rotation.is_some()));
    if log.tool.is_some() {
        header.extend(["tool_x [m]", "tool_y [m]", "tool_z [m]"].map(String::from));
        if with_rotation {
            header.extend(
                ["tool_qw [1]", "tool_qx [1]", "tool_qy [1]", "tool_qz [1]"].map(String::from),
            );
        }
    }
    header.extend(
        [
            "force_x [N]",
            "force_y [N]",
            "force_z [N]",
            "moment_x [N*m]",
            "moment_y [N*m]",
            "moment_z [N*m]",
        ]
        .map(String::from),
    );
    let mut out = header.join(",") + "\n";
    for (i, p) in log.postures.iter().enumerate() {
        let mut cells: Vec<f64> = p.theta.iter().copied().collect();
        if let Some(b) = &log.base {
            cells.extend(b[i].iter());
        }
        if let Some(t) = &log.tool {
            cells.extend(t[i].position.iter());
            if with_rotation {
                let q = UnitQuaternion::from_matrix(&t[i].rotation.expect("checked above"));
                cells.extend([q.w, q.i, q.j, q.k]);
            }
        }
        cells.extend(p.wrench.iter());
        out += &cells.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(",");
        out.push('\n');
    }
    out
}

/// Parses a ring-down log for `model`.
///
/// # Errors
/// A [`LogError`] naming the line and column, as [`parse_static_log`]; also fewer than 10
/// samples, times that do not increase uniformly (to 1 %), a posture that changes.
pub fn parse_decay_log(model: &Model, text: &str) -> Result<DecayLog, LogError> {
    let t = parse_table(text)?;
    let mut used = vec![false; t.names.len()];
    let time_col = t.require("time", "s", &mut used)?;
    let (base_names, base_units) = joint_columns(model, "base_", false);
    let base_cols: Vec<usize> = base_names
        .iter()
        .zip(&base_units)
        .map(|(n, u)| t.require(n, u, &mut used))
        .collect::<Result<_, _>>()?;
    let (arm_names, arm_units) = joint_columns(model, "theta_", true);
    let theta_cols = t.group(&arm_names, &arm_units, &mut used)?;
    t.unknown(&used)?;
    if t.rows.len() < 10 {
        return Err(err(
            t.rows.len() + 1,
            None,
            format!("{} samples: a ring-down needs at least 10", t.rows.len()),
        ));
    }
    let time: Vec<f64> = t.rows.iter().map(|r| r[time_col]).collect();
    let dt = (time[time.len() - 1] - time[0]) / (time.len() - 1) as f64;
    for k in 1..time.len() {
        let step = time[k] - time[k - 1];
        if !(dt > 0.0 && (step - dt).abs() <= 0.01 * dt) {
            return Err(err(
                t.line(k),
                Some(&t.headers[time_col]),
                format!("time step {step} s, expected a uniform {dt} s"),
            ));
        }
    }
    let theta = theta_cols.as_ref().map(|c| vector(&t.rows[0], c));
    if let (Some(th), Some(cols)) = (&theta, &theta_cols) {
        for (r, row) in t.rows.iter().enumerate() {
            for (k, &c) in cols.iter().enumerate() {
                if (row[c] - th[k]).abs() > 1e-6 {
                    return Err(err(
                        t.line(r),
                        Some(&t.headers[c]),
                        "the posture changes during the ring-down",
                    ));
                }
            }
        }
    }
    Ok(DecayLog { time, base: t.rows.iter().map(|r| vector(r, &base_cols)).collect(), theta })
}

/// Writes a ring-down log for `model` (the inverse of [`parse_decay_log`]).
pub fn write_decay_log(model: &Model, log: &DecayLog) -> String {
    let (base_names, base_units) = joint_columns(model, "base_", false);
    let (arm_names, arm_units) = joint_columns(model, "theta_", true);
    let mut header = vec!["time [s]".to_string()];
    header.extend(base_names.iter().zip(&base_units).map(|(n, u)| format!("{n} [{u}]")));
    if log.theta.is_some() {
        header.extend(arm_names.iter().zip(&arm_units).map(|(n, u)| format!("{n} [{u}]")));
    }
    let mut out = header.join(",") + "\n";
    for (k, t) in log.time.iter().enumerate() {
        let mut cells = vec![*t];
        cells.extend(log.base[k].iter());
        if let Some(th) = &log.theta {
            cells.extend(th.iter());
        }
        out += &cells.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(",");
        out.push('\n');
    }
    out
}
