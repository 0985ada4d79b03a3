//! Preallocated simulation traces: one column per signal, with units.

use nalgebra::DVector;

use crate::controller::{ControlOutput, Task, TaskPotential, Variant};
use crate::model::{JointKind, Model};

/// One column of a [`Trace`].
#[derive(Clone, Debug)]
pub struct Column {
    /// Signal name, e.g. `q_joint1`.
    pub name: String,
    /// Unit, e.g. `rad`.
    pub unit: &'static str,
    /// Samples (one per recorded step).
    pub values: Vec<f64>,
}

/// All recorded signals of a run, column-wise. Capacity is reserved up front, so
/// recording allocates nothing.
#[derive(Clone, Debug)]
pub struct Trace {
    /// The columns, in a fixed order (see [`Trace::new`]).
    pub columns: Vec<Column>,
    nv: usize,
    m: usize,
    n: usize,
    r: usize,
    target_len: usize,
    planar: bool,
    /// Whether the task is the spatial pose (then `e_r` is the rotation angle); a position
    /// or custom task's `e_t` is the norm of its error, `e_r` 0.
    pose: bool,
}

/// One row to record.
pub(crate) struct Row<'a> {
    pub time: f64,
    pub q: &'a DVector<f64>,
    pub q_dot: &'a DVector<f64>,
    pub output: &'a ControlOutput,
    pub target: &'a [f64],
    pub true_error: &'a DVector<f64>,
    pub storage: f64,
    pub energy: &'a [f64; super::POWER_TERMS],
    pub residual: f64,
    pub variant: Variant,
}

impl Trace {
    /// An empty trace for `plant` and `task` with room for `rows` rows. Columns: `time`,
    /// `q_*`, `qd_*` (per joint), `tau_*` (arm), `base_estimate_*`, `target_*`,
    /// `error_*` (the task error at the plant's true state, e(x_b, θ)), `controller_error_*`
    /// (the error the controller sees at its estimate, e(x̄_b, θ)), `e_t`, `e_r` (from the
    /// true error), `iterations`, `estimate_residual`, `contraction`,
    /// `storage`, `energy_<term>` (6 integrals), `energy_residual`.
    pub fn new(plant: &Model, task: &Task, rows: usize) -> Self {
        let (nv, m, n, r) = (plant.dof(), plant.base_dof(), plant.arm_dof(), task.dim());
        let mut columns = Vec::new();
        let mut col = |name: String, unit: &'static str| {
            columns.push(Column { name, unit, values: Vec::with_capacity(rows) })
        };
        col("time".into(), "s");
        let units = |k: JointKind| match k {
            JointKind::Revolute => ("rad", "rad/s", "N*m"),
            JointKind::Prismatic => ("m", "m/s", "N"),
        };
        for j in plant.joints() {
            col(format!("q_{}", j.name), units(j.kind).0);
        }
        for j in plant.joints() {
            col(format!("qd_{}", j.name), units(j.kind).1);
        }
        for j in &plant.joints()[m..] {
            col(format!("tau_{}", j.name), units(j.kind).2);
        }
        for j in &plant.joints()[..m] {
            col(format!("base_estimate_{}", j.name), units(j.kind).0);
        }
        // A custom task's coordinates are numbered, in its own units ("1").
        let numbered = |len: usize| (0..len).map(|i| i.to_string()).collect::<Vec<_>>();
        let named = |names: &[&str]| names.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let (target_names, error_names) = match task {
            Task::Planar(_) => (named(&["u", "w", "angle"]), named(&["u", "w", "angle"])),
            Task::Pose(_) => (
                named(&["x", "y", "z", "qw", "qx", "qy", "qz"]),
                named(&["x", "y", "z", "rx", "ry", "rz"]),
            ),
            Task::Position(_) => (named(&["x", "y", "z"]), named(&["x", "y", "z"])),
            Task::Custom(_) => (numbered(task.target_len()), numbered(r)),
        };
        let custom = matches!(task, Task::Custom(_));
        let target_unit = |s: &str| match s {
            "angle" | "rx" | "ry" | "rz" => "rad",
            "qw" | "qx" | "qy" | "qz" => "1",
            _ if custom => "1",
            _ => "m",
        };
        for s in &target_names {
            col(format!("target_{s}"), target_unit(s));
        }
        for s in &error_names {
            col(format!("error_{s}"), target_unit(s));
        }
        for s in &error_names {
            col(format!("controller_error_{s}"), target_unit(s));
        }
        // A custom task's error is in its own units.
        col("e_t".into(), if custom { "1" } else { "m" });
        col("e_r".into(), "rad");
        col("iterations".into(), "1");
        col("estimate_residual".into(), "sqrt(J)");
        col("contraction".into(), "1");
        col("storage".into(), "J");
        for name in super::POWER_TERM_NAMES {
            col(format!("energy_{name}"), "J");
        }
        col("energy_residual".into(), "J");
        let _ = n;
        Trace {
            columns,
            nv,
            m,
            n: plant.arm_dof(),
            r,
            target_len: task.target_len(),
            planar: matches!(task, Task::Planar(_)),
            pose: matches!(task, Task::Pose(_)),
        }
    }

    /// Number of recorded rows.
    pub fn len(&self) -> usize {
        self.columns[0].values.len()
    }
    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The column named `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns.iter().find(|c| c.name == name).map(|c| c.values.as_slice())
    }
    /// Whether the task is planar (then `e_r` is the signed angle error).
    pub fn is_planar(&self) -> bool {
        self.planar
    }
    /// Numbers of DoF: (all, base, arm, task).
    pub fn dims(&self) -> (usize, usize, usize, usize) {
        (self.nv, self.m, self.n, self.r)
    }

    pub(crate) fn push(&mut self, row: &Row<'_>) {
        // The columns in order, one value each (an iterator: no index to check per value).
        let mut columns = self.columns.iter_mut();
        let mut put = |v: f64| {
            if let Some(column) = columns.next() {
                column.values.push(v);
            }
        };
        put(row.time);
        for v in row.q.as_slice() {
            put(*v);
        }
        for v in row.q_dot.as_slice() {
            put(*v);
        }
        for v in row.output.tau.as_slice() {
            put(*v);
        }
        for v in row.output.base_estimate.as_slice() {
            put(*v);
        }
        for v in &row.target[..self.target_len] {
            put(*v);
        }
        let e = row.true_error;
        for v in e.as_slice() {
            put(*v);
        }
        for v in row.output.task_error.as_slice() {
            put(*v);
        }
        let (e_t, e_r) = if self.planar {
            ((e[0] * e[0] + e[1] * e[1]).sqrt(), e[2])
        } else if self.pose {
            (
                (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt(),
                // 2ε ≈ ϑ for small angles; the exact angle is 2 asin(|ε|).
                2.0 * (0.5 * (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]).sqrt()).min(1.0).asin(),
            )
        } else {
            (e.norm(), 0.0)
        };
        put(e_t);
        put(e_r);
        let d = &row.output.diagnostics;
        let estimated = row.variant == Variant::Proposed;
        put(if estimated { d.iterations as f64 } else { 0.0 });
        put(d.residual);
        put(d.contraction_estimate.unwrap_or(0.0));
        put(row.storage);
        for v in row.energy {
            put(*v);
        }
        put(row.residual);
    }

    /// The last value of column `name`.
    pub fn last(&self, name: &str) -> Option<f64> {
        self.column(name).and_then(|c| c.last().copied())
    }

    /// The largest absolute value of column `name`.
    pub fn max_abs(&self, name: &str) -> Option<f64> {
        self.column(name).map(|c| c.iter().fold(0.0_f64, |a, v| a.max(v.abs())))
    }

    /// Writes the trace as CSV: a header of `name [unit]`, then one row per sample, with
    /// numbers in Rust's shortest round-trip form.
    pub fn write_csv(&self, out: &mut impl std::fmt::Write) -> std::fmt::Result {
        for (i, c) in self.columns.iter().enumerate() {
            if i > 0 {
                out.write_char(',')?;
            }
            write!(out, "{} [{}]", c.name, c.unit)?;
        }
        out.write_char('\n')?;
        for row in 0..self.len() {
            for (i, c) in self.columns.iter().enumerate() {
                if i > 0 {
                    out.write_char(',')?;
                }
                write!(out, "{}", c.values[row])?;
            }
            out.write_char('\n')?;
        }
        Ok(())
    }
}
