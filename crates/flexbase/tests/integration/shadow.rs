//! The shadow test (issue 16): every evaluation strategy ([`BasePass`]) against the general
//! 3-D one, [`BasePass::Direct3d`], at random states of every shipped model, with targets
//! near and far from the tool, the planar angle across ±π and near a half turn, the pose
//! near 180° and singular postures; the whole step (estimate, law, diagnostics) must agree
//! to 1e-12 of the torques' size. And the debug build's shadow check, which repeats every
//! pass of a run by the direct one.

use flexbase::controller::{
    BasePass, Controller, ControllerConfigError, ControllerSettings, Estimator, Iterations,
    PositionTask, SpatialPoseTask, Task,
};
use flexbase::scenario::{ScenarioSpec, PAPER_SIM1};
use flexbase::sim::Simulation;
use flexbase::{builtin, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Unit, UnitQuaternion, Vector3};

use crate::common::{bench_models, panda_mobile_3dof, panda_mobile_6dof, Rng};

/// Relative agreement asked of every fast path (of the largest torque, at least 1 N·m).
const TOLERANCE: f64 = 1e-12;

fn tool(model: &Model) -> usize {
    model
        .frame_index("tool")
        .or_else(|| model.frame_index("panda_hand_tcp"))
        .unwrap_or_else(|| model.frames().len() - 1)
}

fn planar_task(model: &Model) -> Task {
    let mut task = builtin::paper_task(model);
    task.frame = tool(model);
    Task::Planar(task)
}

fn position_task(model: &Model) -> Task {
    Task::Position(PositionTask {
        frame: tool(model),
        stiffness: DMatrix::from_diagonal(&DVector::from_vec(vec![900.0, 700.0, 1100.0])),
        damping: DMatrix::identity(3, 3) * 30.0,
    })
}

fn pose_task(model: &Model) -> Task {
    Task::Pose(SpatialPoseTask {
        frame: tool(model),
        translational_stiffness: Matrix3::from_diagonal(&Vector3::new(1000.0, 800.0, 1200.0)),
        rotational_stiffness: Matrix3::from_diagonal(&Vector3::new(100.0, 60.0, 80.0)),
        damping: DMatrix::identity(6, 6) * 10.0,
    })
}

/// The estimators under test: the paper's fixed N, tolerance mode, Newton.
fn estimators() -> Vec<(&'static str, ControllerSettings)> {
    let fixed = ControllerSettings { iterations: Iterations::Fixed(5), ..Default::default() };
    let tolerance = ControllerSettings {
        iterations: Iterations::Tolerance { tolerance: 1e-14, max_iterations: 60 },
        ..Default::default()
    };
    let newton = ControllerSettings {
        estimator: Estimator::Newton { steps: 2 },
        iterations: Iterations::Fixed(5),
        ..Default::default()
    };
    vec![("fixed N = 5", fixed), ("tolerance", tolerance), ("Newton 2", newton)]
}

/// A target for the task at `theta`: where the tool is, moved by `offset` (m) and turned
/// by `turn` (rad; planar: the angle, pose: about `axis`).
fn target(
    c: &mut Controller,
    theta: &DVector<f64>,
    offset: Vector3<f64>,
    turn: f64,
    axis: Vector3<f64>,
) -> Vec<f64> {
    let mut t = c.target_at(theta);
    match c.task() {
        Task::Planar(_) => {
            t[0] += offset.x;
            t[1] += offset.y;
            t[2] += turn;
        }
        Task::Position(_) => {
            for i in 0..3 {
                t[i] += offset[i];
            }
        }
        Task::Pose(_) => {
            for i in 0..3 {
                t[i] += offset[i];
            }
            let r =
                UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(t[3], t[4], t[5], t[6]));
            let turned = r * UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), turn);
            let q = turned.into_inner();
            t[3..7].copy_from_slice(&[q.w, q.i, q.j, q.k]);
        }
        _ => unreachable!("the shadow test builds only the shipped tasks"),
    }
    t
}

/// One state: arm angles (rad), rates (rad/s), the target's offset (m) and turn (rad).
type Case = (DVector<f64>, DVector<f64>, Vector3<f64>, f64);

/// The states of one model: random postures, the stretched (singular) one, with targets
/// near, far, turned near ±π and across the angle's branch cut.
fn cases(model: &Model, rng: &mut Rng) -> Vec<Case> {
    let n = model.arm_dof();
    let mut out = Vec::new();
    for k in 0..12 {
        let theta = rng.vector(n, -2.5, 2.5);
        let rate = rng.vector(n, -1.0, 1.0);
        let (offset, turn) = match k % 4 {
            0 => (rng.vector(3, -0.02, 0.02), rng.uniform(-0.1, 0.1)),
            1 => (rng.vector(3, -1.0, 1.0), rng.uniform(-3.0, 3.0)),
            2 => (rng.vector(3, -0.05, 0.05), std::f64::consts::PI - 1e-6),
            _ => (rng.vector(3, -0.05, 0.05), -std::f64::consts::PI + 1e-6),
        };
        out.push((theta, rate, Vector3::new(offset[0], offset[1], offset[2]), turn));
    }
    // Singular: every arm joint at 0 (the paper's arm stretched upwards, the Panda's
    // joints 1, 3, 5 and 7 aligned).
    out.push((DVector::zeros(n), rng.vector(n, -1.0, 1.0), Vector3::new(0.01, 0.02, -0.01), 0.05));
    out
}

/// Every applicable pass against [`BasePass::Direct3d`] on `model` with `task`: a few
/// cycles per state (warm start on), and the worst relative torque difference.
fn shadow(name: &str, model: &Model, task: Task, rng: &mut Rng) -> f64 {
    let mut worst = 0.0_f64;
    for (estimator, settings) in estimators() {
        let settings = ControllerSettings { warm_start: true, ..settings };
        let mut direct = Controller::new(model.clone(), task.clone(), settings.clone()).unwrap();
        let passes = direct.applicable_passes();
        assert_eq!(passes[0], BasePass::Direct3d);
        direct.set_base_pass(BasePass::Direct3d).unwrap();
        for &pass in &passes[1..] {
            let mut fast = Controller::new(model.clone(), task.clone(), settings.clone()).unwrap();
            fast.set_base_pass(pass).unwrap();
            direct.reset();
            for (case, (theta, rate, offset, turn)) in cases(model, rng).into_iter().enumerate() {
                let axis = Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), 1.0);
                let goal = target(&mut direct, &theta, offset, turn, axis);
                for cycle in 0..3 {
                    // The arm moves a little between cycles: the warm start and the planar
                    // winding carry over.
                    let th = &theta + &rate * (1e-3 * cycle as f64);
                    let a = direct.step(&th, &rate, &goal, None).cloned();
                    let b = fast.step(&th, &rate, &goal, None).cloned();
                    let what = format!(
                        "{name}, {} task, {estimator}, {} vs direct_3d, case {case}, cycle {cycle}",
                        task.kind_name(),
                        pass.name()
                    );
                    let (a, b) = match (a, b) {
                        (Ok(a), Ok(b)) => (a, b),
                        (a, b) => panic!("{what}: {a:?} vs {b:?}"),
                    };
                    let scale = a.tau.amax().max(1.0);
                    let diff = (&a.tau - &b.tau).amax() / scale;
                    worst = worst.max(diff);
                    assert!(diff <= TOLERANCE, "{what}: τ differs by {diff:e} of {scale:e}");
                    for (part, x, y) in [
                        ("τ_gravity", &a.tau_gravity, &b.tau_gravity),
                        ("τ_stiffness", &a.tau_stiffness, &b.tau_stiffness),
                        ("τ_damping", &a.tau_damping, &b.tau_damping),
                        ("task error", &a.task_error, &b.task_error),
                    ] {
                        let d = (x - y).amax();
                        assert!(d <= TOLERANCE * scale, "{what}: {part} differs by {d:e}");
                    }
                    let dx = (&a.base_estimate - &b.base_estimate).amax();
                    assert!(
                        dx <= TOLERANCE * (1.0 + a.base_estimate.amax()),
                        "{what}: x̄ differs by {dx:e}"
                    );
                    let dv = (a.potential_v0 - b.potential_v0).abs();
                    assert!(
                        dv <= TOLERANCE * (1.0 + a.potential_v0.abs()),
                        "{what}: V_0 differs by {dv:e}"
                    );
                    assert_eq!(a.diagnostics.status, b.diagnostics.status, "{what}");
                    assert_eq!(a.diagnostics.iterations, b.diagnostics.iterations, "{what}");
                    assert_eq!(
                        a.diagnostics.singular_jacobian, b.diagnostics.singular_jacobian,
                        "{what}"
                    );
                }
            }
        }
    }
    worst
}

/// The paper's model has all four passes for its planar task and the two 3-D ones for 3-D
/// tasks; the Panda's and the bench chains' the 3-D ones; each agrees with the direct one.
#[test]
fn every_fast_path_equals_the_direct_pass_on_every_shipped_model() {
    let mut rng = Rng::new(0x5AD0);
    let paper = builtin::paper_model();
    let bench_1p3 = bench_models::bench_1p3();
    let mut worst = Vec::new();
    for (name, model, tasks) in [
        ("paper", &paper, vec![planar_task(&paper), position_task(&paper), pose_task(&paper)]),
        ("bench_1p3", &bench_1p3, vec![planar_task(&bench_1p3), pose_task(&bench_1p3)]),
        ("bench_6p7", &bench_models::bench_6p7(), vec![pose_task(&bench_models::bench_6p7())]),
        ("panda_3dof", &panda_mobile_3dof(), vec![pose_task(&panda_mobile_3dof())]),
        ("panda_6dof", &panda_mobile_6dof(), vec![pose_task(&panda_mobile_6dof())]),
    ] {
        for task in tasks {
            let kind = task.kind_name();
            worst.push((name, kind, shadow(name, model, task, &mut rng)));
        }
    }
    eprintln!("worst relative torque difference per model and task: {worst:?}");
}

/// The default is the fastest pass that applies, and a pass that does not apply is refused
/// by name, with the ones that do.
#[test]
fn the_default_pass_is_the_fastest_that_applies_and_others_are_refused_by_name() {
    let paper = builtin::paper_model();
    let planar = Controller::new(paper.clone(), planar_task(&paper), Default::default()).unwrap();
    assert_eq!(planar.base_pass(), BasePass::PlanarRigidArm);
    assert_eq!(planar.applicable_passes(), BasePass::ALL.to_vec());
    let spatial = Controller::new(paper.clone(), pose_task(&paper), Default::default()).unwrap();
    assert_eq!(spatial.base_pass(), BasePass::RigidArm3d);
    let panda = panda_mobile_6dof();
    let mut c = Controller::new(panda.clone(), pose_task(&panda), Default::default()).unwrap();
    assert_eq!(c.applicable_passes(), vec![BasePass::Direct3d, BasePass::RigidArm3d]);
    let err = c.set_base_pass(BasePass::Planar).unwrap_err();
    assert!(matches!(err, ControllerConfigError::PassDoesNotApply { pass: "planar", .. }));
    let message = err.to_string();
    assert!(
        message.contains("`planar`") && message.contains("direct_3d, rigid_arm_3d"),
        "{message}"
    );
    assert_eq!(c.base_pass(), BasePass::RigidArm3d, "a refused pass changes nothing");
}

/// The debug build's shadow check runs whole closed-loop simulations (the paper's
/// simulation 1 on its planar pass and the Panda on its 6-DoF base on the rigid-arm pass,
/// with the audit controller cloned from it) with every pass repeated by the direct one:
/// it would panic on a disagreement. A release build refuses it by name.
#[test]
fn the_shadow_check_runs_whole_simulations_in_a_debug_build() {
    let paper = ScenarioSpec::from_toml_str(PAPER_SIM1).unwrap();
    let panda_text = include_str!("../../../../scenarios/panda6_reach_proposed.toml");
    let panda = ScenarioSpec::from_toml_str(panda_text).unwrap();
    for (name, mut spec, model) in [
        ("paper simulation 1", paper, builtin::paper_model()),
        ("panda6_reach_proposed", panda, panda_mobile_6dof()),
    ] {
        spec.initial.from_scenario = None;
        spec.simulation.duration = Some(0.1);
        let s = spec.build(model).unwrap();
        let mut controller = s.controller.clone();
        let result = controller.enable_shadow_check();
        if !cfg!(debug_assertions) {
            assert_eq!(result.unwrap_err(), ControllerConfigError::ShadowCheckNeedsDebugBuild);
            return;
        }
        result.unwrap();
        assert_ne!(controller.base_pass(), BasePass::Direct3d, "{name}");
        let mut sim =
            Simulation::new(s.plant, controller, s.inputs, s.settings, s.q0, s.q_dot0).unwrap();
        sim.run(|_, _| {}).unwrap();
        assert!(sim.steps_done() >= 100, "{name}: {} steps", sim.steps_done());
    }
}
