//! `flexbase inspect`: kinematics and dynamics of a model at one configuration.

use std::fmt::Write as _;

use flexbase::{
    forward_kinematics, frame_jacobian, gravity_torques, kinetic_energy, mass_matrix,
    nonlinear_effects, potential_energy, Data, JointKind, Model,
};
use serde::Serialize;

use crate::failure::Failure;
use crate::model_arg::{joint_vector, ModelArgs};

/// Arguments of `flexbase inspect`.
#[derive(clap::Args, Debug)]
pub struct InspectArgs {
    #[command(flatten)]
    model: ModelArgs,
    /// The frame whose pose and Jacobian are reported (default: the model's tool frame).
    #[arg(long, value_name = "NAME")]
    frame: Option<String>,
    /// Joint positions q, comma-separated in DoF order (rad or m); default zeros.
    #[arg(long, value_name = "V1,V2,…", allow_hyphen_values = true)]
    q: Option<String>,
    /// Joint velocities v, comma-separated in DoF order (rad/s or m/s); default zeros.
    #[arg(long, value_name = "V1,V2,…", allow_hyphen_values = true)]
    v: Option<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// What `inspect` prints; with `--json` exactly these keys, SI units, angles in rad.
#[derive(Serialize, Debug)]
struct Report {
    /// Number of DoF.
    dof: usize,
    /// Joint names in DoF order.
    joints: Vec<String>,
    /// Number of elastic base DoF (the leading ones).
    base_dof: usize,
    /// The reported frame's world pose.
    frame: FrameReport,
    /// 6×dof frame Jacobian, linear rows (m/s) then angular (rad/s), world-aligned at the
    /// frame origin.
    jacobian: Vec<Vec<f64>>,
    /// Gravity torques g(q) (N·m or N).
    gravity: Vec<f64>,
    /// Gravity potential energy (J).
    potential_energy: f64,
    /// Mass matrix M(q), dof×dof.
    mass_matrix: Vec<Vec<f64>>,
    /// Nonlinear effects h(q, v) = C(q, v) v + g(q) (N·m or N).
    nonlinear_effects: Vec<f64>,
    /// Kinetic energy ½ vᵀ M v (J).
    kinetic_energy: f64,
}

/// A frame's world pose.
#[derive(Serialize, Debug)]
struct FrameReport {
    name: String,
    /// Origin in world coordinates (m).
    position: [f64; 3],
    /// Rotation frame → world, row-major.
    rotation: [[f64; 3]; 3],
}

impl Report {
    fn numbers(&self) -> impl Iterator<Item = f64> + '_ {
        let f = &self.frame;
        f.position
            .iter()
            .chain(f.rotation.iter().flatten())
            .chain(self.jacobian.iter().flatten())
            .chain(&self.gravity)
            .chain(std::iter::once(&self.potential_energy))
            .chain(self.mass_matrix.iter().flatten())
            .chain(&self.nonlinear_effects)
            .chain(std::iter::once(&self.kinetic_energy))
            .copied()
    }
}

/// Runs `flexbase inspect`.
pub fn run(args: &InspectArgs) -> Result<(), Failure> {
    let model = args.model.load()?;
    let frame = frame_index(&model, args.frame.as_deref())?;
    let q = joint_vector("--q", args.q.as_deref(), model.dof())?;
    let v = joint_vector("--v", args.v.as_deref(), model.dof())?;

    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &q);
    let position = data.frame_positions()[frame];
    let rotation = data.frame_rotations()[frame];
    let jacobian = frame_jacobian(&model, &mut data, frame).clone();
    let gravity = gravity_torques(&model, &mut data).clone();
    let potential = potential_energy(&model, &mut data);
    let mass = mass_matrix(&model, &mut data, &q).clone();
    let kinetic = kinetic_energy(&model, &mut data, &v);
    let nonlinear = nonlinear_effects(&model, &mut data, &q, &v).clone();

    let n = model.dof();
    let report = Report {
        dof: n,
        joints: model.joints().iter().map(|j| j.name.clone()).collect(),
        base_dof: model.base_dof(),
        frame: FrameReport {
            name: model.frames()[frame].name.clone(),
            position: position.into(),
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| rotation[(i, j)])),
        },
        jacobian: (0..6).map(|i| (0..n).map(|j| jacobian[(i, j)]).collect()).collect(),
        gravity: gravity.iter().copied().collect(),
        potential_energy: potential,
        mass_matrix: (0..n).map(|i| (0..n).map(|j| mass[(i, j)]).collect()).collect(),
        nonlinear_effects: nonlinear.iter().copied().collect(),
        kinetic_energy: kinetic,
    };
    // JSON has no NaN or ∞ (serde_json would print null); neither prints one.
    if report.numbers().any(|x| !x.is_finite()) {
        return Err(Failure::input(
            "the model gives a non-finite number at this configuration (--q, --v): its \
             masses, inertias or lengths, or the configuration, are too large; nothing printed",
        ));
    }
    let out = if args.json {
        serde_json::to_string_pretty(&report).map_err(anyhow::Error::from)? + "\n"
    } else {
        text(&model, &report, &q, &v)
    };
    print!("{out}");
    Ok(())
}

/// The frame named `name`, or the model's tool frame.
fn frame_index(model: &Model, name: Option<&str>) -> Result<usize, Failure> {
    let available =
        || model.frames().iter().map(|f| f.name.as_str()).collect::<Vec<_>>().join(", ");
    match name {
        Some(name) => model.frame_index(name).ok_or_else(|| {
            Failure::input(format!("unknown frame `{name}`; available frames: {}", available()))
        }),
        None => model.tool_frame().ok_or_else(|| {
            Failure::input(format!(
                "model `{}` declares no tool frame; choose one with --frame (available: {})",
                model.name(),
                available()
            ))
        }),
    }
}

const LABEL: usize = 34;

/// One labelled row of numbers in columns `width` wide.
fn row(out: &mut String, width: usize, label: &str, values: impl IntoIterator<Item = f64>) {
    let _ = write!(out, "{label:<LABEL$}");
    for x in values {
        let _ = write!(out, " {x:>width$.6}");
    }
    out.push('\n');
}

/// The readable form of `report`: one quantity per block, units in the labels.
fn text(
    model: &Model,
    report: &Report,
    q: &nalgebra::DVector<f64>,
    v: &nalgebra::DVector<f64>,
) -> String {
    let mut out = String::new();
    let unit = |revolute: &'static str, prismatic: &'static str| -> Vec<&'static str> {
        let kind = |j: &flexbase::Joint| match j.kind {
            JointKind::Revolute => revolute,
            JointKind::Prismatic => prismatic,
        };
        model.joints().iter().map(kind).collect()
    };
    let (coord, rate, effort) = (unit("rad", "m"), unit("rad/s", "m/s"), unit("N·m", "N"));
    // The distinct units of a vector, in order of first appearance.
    let units = |u: &[&str]| {
        let mut distinct: Vec<&str> = Vec::new();
        for &x in u {
            if !distinct.contains(&x) {
                distinct.push(x);
            }
        }
        distinct.join(" | ")
    };
    let _ = writeln!(out, "{:<LABEL$} {}", "model", model.name());
    let _ = writeln!(
        out,
        "{:<LABEL$} {} ({} elastic base + {} arm)",
        "dof",
        report.dof,
        report.base_dof,
        report.dof - report.base_dof
    );
    let headers: Vec<String> =
        report.joints.iter().zip(&coord).map(|(name, unit)| format!("{name} [{unit}]")).collect();
    let width = headers.iter().map(|h| h.chars().count()).max().unwrap_or(0).max(13);
    let _ = write!(out, "{:<LABEL$}", "joints");
    for h in &headers {
        let _ = write!(out, " {h:>width$}");
    }
    out.push('\n');
    row(&mut out, width, &format!("q ({})", units(&coord)), q.iter().copied());
    row(&mut out, width, &format!("v ({})", units(&rate)), v.iter().copied());
    out.push('\n');
    let f = &report.frame;
    let _ = writeln!(out, "{:<LABEL$} {}", "frame", f.name);
    row(&mut out, width, "  position (m, world)", f.position);
    for (i, r) in f.rotation.iter().enumerate() {
        let label = if i == 0 { "  rotation (frame → world)" } else { "" };
        row(&mut out, width, label, *r);
    }
    out.push('\n');
    let _ = writeln!(out, "jacobian (world-aligned at the frame origin, per unit joint rate)");
    for (i, r) in report.jacobian.iter().enumerate() {
        let label = [
            "  vx (m/s)",
            "  vy (m/s)",
            "  vz (m/s)",
            "  ωx (rad/s)",
            "  ωy (rad/s)",
            "  ωz (rad/s)",
        ][i];
        row(&mut out, width, label, r.iter().copied());
    }
    out.push('\n');
    row(
        &mut out,
        width,
        &format!("gravity torques g ({})", units(&effort)),
        report.gravity.iter().copied(),
    );
    row(&mut out, width, "potential energy (J)", [report.potential_energy]);
    out.push('\n');
    let _ = writeln!(out, "mass matrix M (kg·m² | kg·m | kg)");
    for (name, r) in report.joints.iter().zip(&report.mass_matrix) {
        row(&mut out, width, &format!("  {name}"), r.iter().copied());
    }
    out.push('\n');
    row(
        &mut out,
        width,
        &format!("nonlinear effects h ({})", units(&effort)),
        report.nonlinear_effects.iter().copied(),
    );
    row(&mut out, width, "kinetic energy (J)", [report.kinetic_energy]);
    out
}
