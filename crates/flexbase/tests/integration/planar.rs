//! The planar articulated-body algorithm: which models are detected as planar, and its
//! agreement with the general 6-D recursion and with RNEA on planar models of every kind
//! (chains and trees, revolute and in-plane prismatic joints, arbitrary fixed rotations,
//! full inertias with products and centre-of-mass offsets along the normal, gravity out of
//! the plane, normals along z, y and tilted).

use flexbase::controller::{
    Controller, ControllerSettings, Estimator, Iterations, PlanarPoseTask, Task, TaskEvaluation,
    TaskPotential, Variant,
};
use flexbase::dynamics::aba::aba_general;
use flexbase::{
    aba, aba_accelerations, forward_kinematics, frame_jacobian, gravity_hessian, gravity_torques,
    potential_energy, rnea, BaseSpec, Data, DynamicsError, FrameSpec, Inertia, JointKind,
    JointLimits, JointSpec, JointType, LinkSpec, Model, ModelSpec,
};
use nalgebra::{DMatrix, DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::common::{
    bench_models, is_branching, panda_mobile_3dof, panda_mobile_6dof, random_chain, random_q,
    random_tree, random_tree_13, Rng,
};

/// Tolerance of planar against general accelerations, relative to max(1, |q̈|∞).
const TOL: f64 = 1e-12;

/// |a − b|∞ relative to max(1, |b|∞).
fn rel_err(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1.0)
}

/// ABA by dispatch (planar) against the general 6-D recursion and against RNEA, at random
/// states; returns the largest relative difference to the general recursion.
#[track_caller]
fn check_planar(model: &Model, seed: u64) -> f64 {
    assert!(model.plane_normal().is_some(), "{} is not detected as planar", model.name());
    let mut rng = Rng::new(seed);
    let n = model.dof();
    let (mut planar, mut general) = (Data::new(model), Data::new(model));
    let mut worst = 0.0_f64;
    for _ in 0..20 {
        let q = random_q(&mut rng, model);
        let v = rng.vector(n, -2.0, 2.0);
        let tau = rng.vector(n, -30.0, 30.0);
        let a = aba(model, &mut planar, &q, &v, &tau).unwrap().clone();
        let b = aba_general(model, &mut general, &q, &v, &tau).unwrap().clone();
        let err = rel_err(&a, &b);
        assert!(err <= TOL, "{}: |q̈_planar − q̈_general| = {err:e}", model.name());
        worst = worst.max(err);
        // With the placements computed in the plane from q alone (the simulator's
        // intermediate stages), from a Data whose 3-D placements are stale.
        let c = aba_accelerations(model, &mut general, &q, &v, &tau).unwrap().clone();
        let err = rel_err(&c, &b);
        assert!(err <= TOL, "{}: |q̈_in_plane − q̈_general| = {err:e}", model.name());
        worst = worst.max(err);
        // The 6-D body velocities and accelerations the general path leaves.
        for i in 0..n {
            for (x, y) in [
                (planar.velocities()[i].angular, general.velocities()[i].angular),
                (planar.velocities()[i].linear, general.velocities()[i].linear),
                (planar.accelerations()[i].angular, general.accelerations()[i].angular),
                (planar.accelerations()[i].linear, general.accelerations()[i].linear),
            ] {
                let e = (x - y).amax() / y.amax().max(1.0);
                assert!(e <= 1e-11, "{}: body {i} motion differs by {e:e}", model.name());
            }
        }
        // ABA ∘ RNEA = identity.
        let acc = rng.vector(n, -3.0, 3.0);
        let tau = rnea(model, &mut planar, &q, &v, &acc).clone();
        let back = aba(model, &mut planar, &q, &v, &tau).unwrap().clone();
        let err = rel_err(&back, &acc);
        assert!(err <= 1e-10, "{}: |aba(rnea(a)) − a| = {err:e}", model.name());
        // No memory of earlier calls.
        let mut fresh = Data::new(model);
        let again = aba(model, &mut fresh, &q, &v, &tau).unwrap();
        assert_eq!(again, &back, "{}: planar ABA depends on earlier calls", model.name());
    }
    worst
}

#[test]
fn shipped_planar_models_match_the_general_recursion() {
    let paper = flexbase::builtin::paper_model();
    assert_eq!(paper.plane_normal(), Some(Vector3::z()));
    let b13 = bench_models::bench_1p3();
    assert_eq!(b13.plane_normal(), Some(Vector3::y()));
    let tool = paper.tool_frame().unwrap();
    // A payload off the plane (z = 0.3 m) keeps the model planar.
    let loaded = paper.with_payload(tool, 2.0, Vector3::new(0.05, 0.1, 0.3)).unwrap();
    let heavier = paper.with_arm_masses(&[6.0, 4.0, 3.0]).unwrap();
    for (k, model) in [paper, b13, loaded, heavier].iter().enumerate() {
        let worst = check_planar(model, 10 + k as u64);
        eprintln!("{}: largest |q̈_planar − q̈_general| {worst:e}", model.name());
    }
}

#[test]
fn non_planar_models_are_not_given_a_plane() {
    for model in [
        bench_models::bench_6p7(),
        panda_mobile_3dof(),
        panda_mobile_6dof(),
        bench_models::panda_6dof(),
        random_chain(),
        random_tree(),
        random_tree_13(),
    ] {
        assert_eq!(model.plane_normal(), None, "{}", model.name());
    }
    // One axis tilted by 1e-6 rad, or one prismatic axis along the normal, breaks planarity.
    let mut rng = Rng::new(7);
    let normal = Vector3::z();
    let spec = planar_spec(&mut rng, "tilted", Shape::chain(5), UnitQuaternion::identity());
    assert!(spec.build().unwrap().plane_normal().is_some());
    let j =
        (1..spec.joints.len()).find(|&j| spec.joints[j].joint_type == JointType::Revolute).unwrap();
    let nudged = |angle: f64| {
        let mut s = spec.clone();
        s.joints[j].axis =
            UnitQuaternion::from_scaled_axis(Vector3::x() * angle) * s.joints[j].axis;
        s.build().unwrap().plane_normal()
    };
    assert_eq!(nudged(1e-6), None);
    // Within the tolerance (1e-12), a nudge is round-off.
    assert!(nudged(1e-14).is_some());
    let mut spec = planar_spec(&mut rng, "lifting", Shape::chain(5), UnitQuaternion::identity());
    let link_rotation = spec_rotation(&spec, 2);
    spec.joints[2].joint_type = JointType::Prismatic;
    spec.joints[2].axis = link_rotation.inverse() * normal;
    assert_eq!(spec.build().unwrap().plane_normal(), None);
}

#[test]
fn random_planar_chains_and_trees_match_the_general_recursion() {
    let tilt = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.7, 0.2));
    let about_y = UnitQuaternion::from_scaled_axis(Vector3::x() * -std::f64::consts::FRAC_PI_2);
    let cases = [
        ("chain_z", Shape::chain(6), UnitQuaternion::identity()),
        ("tree_z", Shape::tree(9), UnitQuaternion::identity()),
        ("chain_y", Shape::chain(5), about_y),
        ("tree_tilted", Shape::tree(8), tilt),
        ("chain_tilted", Shape::chain(7), tilt),
        ("single_joint", Shape::chain(1), tilt),
    ];
    for (k, (name, shape, root)) in cases.into_iter().enumerate() {
        let mut rng = Rng::new(0x9A1A + k as u64);
        let model = planar_spec(&mut rng, name, shape, root).build().unwrap();
        if shape.branching {
            assert!(is_branching(&model), "{name} should branch");
        }
        if shape.movable > 4 {
            let prismatic = model.joints().iter().any(|j| j.kind == JointKind::Prismatic);
            assert!(prismatic, "{name} should have a prismatic joint");
        }
        let normal = model.plane_normal().expect("planar");
        let expected = root * Vector3::z();
        assert!(normal.cross(&expected).norm() < 1e-12, "{name}: normal {normal:?}");
        let worst = check_planar(&model, 100 + k as u64);
        eprintln!("{name}: largest |q̈_planar − q̈_general| {worst:e}");
    }
    // The normal along y snaps to exactly +e_y.
    let mut rng = Rng::new(3);
    let model = planar_spec(&mut rng, "y", Shape::chain(3), about_y).build().unwrap();
    assert_eq!(model.plane_normal(), Some(Vector3::y()));
}

/// A state that is not finite, and a massless leaf, give the general path's typed error.
#[test]
fn planar_path_reports_the_general_paths_errors() {
    let model = flexbase::builtin::paper_model();
    let n = model.dof();
    let (mut planar, mut general) = (Data::new(&model), Data::new(&model));
    let zero = DVector::zeros(n);
    for k in 0..n {
        let mut q = zero.clone();
        q[k] = f64::NAN;
        let a = aba(&model, &mut planar, &q, &zero, &zero).unwrap_err();
        let b = aba_general(&model, &mut general, &q, &zero, &zero).unwrap_err();
        let pivot = |e: &DynamicsError| match e {
            DynamicsError::SingularMassMatrix { pivot, .. } => *pivot,
            other => panic!("unexpected error {other}"),
        };
        assert_eq!(pivot(&a), pivot(&b), "NaN in q[{k}]");
    }
    let mut rng = Rng::new(5);
    let mut spec =
        planar_spec(&mut rng, "massless_leaf", Shape::chain(4), UnitQuaternion::identity());
    let last = spec.links.len() - 1;
    spec.links[last].inertia = Inertia::zero();
    let model = spec.build().unwrap();
    assert!(model.plane_normal().is_some());
    let (mut planar, mut general) = (Data::new(&model), Data::new(&model));
    let q = random_q(&mut rng, &model);
    let zero = DVector::zeros(model.dof());
    let a = aba(&model, &mut planar, &q, &zero, &zero).unwrap_err();
    let b = aba_general(&model, &mut general, &q, &zero, &zero).unwrap_err();
    assert_eq!(a.to_string(), b.to_string());
}

/// Tree or chain, and how many movable joints.
#[derive(Clone, Copy)]
struct Shape {
    movable: usize,
    branching: bool,
}

impl Shape {
    fn chain(movable: usize) -> Self {
        Self { movable, branching: false }
    }
    fn tree(movable: usize) -> Self {
        Self { movable, branching: true }
    }
}

/// The world rotation at q = 0 of the child link of joint `j` of `spec` (joints listed
/// parents first, as `planar_spec` writes them).
fn spec_rotation(spec: &ModelSpec, j: usize) -> UnitQuaternion<f64> {
    let mut r = spec.joints[j].placement.rotation;
    let mut link = spec.joints[j].parent.clone();
    while let Some(p) = spec.joints.iter().find(|js| js.child == link) {
        r = p.placement.rotation * r;
        link = p.parent.clone();
    }
    r
}

/// A random planar model whose plane normal is `root * z`: random placements with any
/// rotation (the joint axes are then chosen along, or for prismatic joints across, the
/// normal pulled back into each joint frame), fixed joints with rotations in between, full
/// random inertias with centre-of-mass offsets in every direction, and gravity with a
/// component along the normal.
fn planar_spec(rng: &mut Rng, name: &str, shape: Shape, root: UnitQuaternion<f64>) -> ModelSpec {
    let normal = root * Vector3::z();
    let mut links = vec![LinkSpec { name: "world".into(), inertia: Inertia::zero() }];
    // World rotation of each link at q = 0.
    let mut rotations = vec![UnitQuaternion::identity()];
    let mut joints: Vec<JointSpec> = Vec::new();
    let mut movable = 0;
    while movable < shape.movable {
        let parent = if shape.branching && links.len() > 1 {
            1 + ((rng.uniform(0.0, 1.0) * (links.len() - 1) as f64) as usize).min(links.len() - 2)
        } else {
            links.len() - 1
        };
        // Every fourth joint fixed; of the movable ones every third prismatic.
        let joint_type = if joints.len() % 4 == 3 {
            JointType::Fixed
        } else if movable % 3 == 2 {
            JointType::Prismatic
        } else {
            JointType::Revolute
        };
        let rotation = if joints.is_empty() { root * rng.rotation() } else { rng.rotation() };
        let translation = Translation3::new(
            rng.uniform(-0.4, 0.4),
            rng.uniform(-0.4, 0.4),
            rng.uniform(-0.4, 0.4),
        );
        let world = rotations[parent] * rotation;
        let nu = world.inverse() * normal;
        let axis = match joint_type {
            JointType::Revolute => nu * if rng.uniform(0.0, 1.0) < 0.5 { -1.3 } else { 0.8 },
            JointType::Prismatic => nu.cross(&rng.unit_vector()).normalize() * 1.7,
            JointType::Fixed => Vector3::x(),
        };
        if joint_type != JointType::Fixed {
            movable += 1;
        }
        let k = links.len();
        let child = format!("link{k}");
        joints.push(JointSpec {
            name: format!("joint{k}"),
            joint_type,
            parent: links[parent].name.clone(),
            child: child.clone(),
            placement: Isometry3::from_parts(translation, rotation),
            axis,
            limits: JointLimits::default(),
            armature: 0.0,
        });
        links.push(LinkSpec { name: child, inertia: rng.inertia() });
        rotations.push(world);
    }
    let last = links.len() - 1;
    ModelSpec {
        name: name.into(),
        frames: vec![FrameSpec {
            name: "tool".into(),
            link: links[last].name.clone(),
            placement: Isometry3::identity(),
        }],
        links,
        joints,
        gravity: Vector3::new(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0), -9.81),
        base: None,
        tool_frame: Some("tool".into()),
    }
}

/// The 3-D evaluation the controller's in-plane path must equal, from the library's
/// public kinematics, Jacobian, gravity and task functions: `K_b T(x) = (∂V_c/∂x_b)ᵀ − g_b`
/// at `q = (x, θ)`, with the Data and task evaluation left at that configuration.
struct Reference {
    data: Data,
    eval: TaskEvaluation,
}

impl Reference {
    fn new(model: &Model, task: &Task) -> Self {
        Self { data: Data::new(model), eval: TaskEvaluation::new(task.dim(), model.dof()) }
    }
    /// `T(x)` (m, rad) at base deflection `x` and arm angles `theta`.
    fn map(
        &mut self,
        model: &Model,
        task: &Task,
        x: &DVector<f64>,
        theta: &DVector<f64>,
        target: &[f64],
    ) -> DVector<f64> {
        let m = model.base_dof();
        let q = DVector::from_iterator(m + theta.len(), x.iter().chain(theta.iter()).copied());
        forward_kinematics(model, &mut self.data, &q);
        frame_jacobian(model, &mut self.data, task.frame());
        gravity_torques(model, &mut self.data);
        task.evaluate(&self.data, target, &mut self.eval);
        let forces = self.eval.gradient.rows(0, m) - self.data.gravity_torques().rows(0, m);
        model.base_stiffness().clone().cholesky().unwrap().solve(&forces)
    }
    /// `H_0 = K_b + H_g − H_c` (m×m) at the configuration of the last [`Reference::map`].
    fn hessian(&self, model: &Model, task: &Task, target: &[f64]) -> DMatrix<f64> {
        let m = model.base_dof();
        let (mut hg, mut hc) = (DMatrix::zeros(m, m), DMatrix::zeros(m, m));
        gravity_hessian(model, &self.data, m, &mut hg);
        task.potential_hessian(&self.data, target, &self.eval, m, &mut hc);
        model.base_stiffness() + hg - hc
    }
}

/// A random planar model (`planar_spec`) with its first `m` DoF an elastic base, a random
/// task-frame placement, and a planar task whose axes span the model's plane (turned
/// in it by a random angle, `w = ±n × u`) with a tool axis that may leave the plane.
fn planar_controller_case(
    seed: u64,
    shape: Shape,
    root: UnitQuaternion<f64>,
    m: usize,
) -> (Model, Task) {
    let mut rng = Rng::new(seed);
    let mut spec = planar_spec(&mut rng, "planar_controller", shape, root);
    spec.frames[0].placement = rng.placement(0.3);
    let names: Vec<String> = spec
        .joints
        .iter()
        .filter(|j| j.joint_type != JointType::Fixed)
        .take(m)
        .map(|j| j.name.clone())
        .collect();
    let stiffness = rng.spd(m, 2e4, 1e4);
    spec.base =
        Some(BaseSpec { joints: names, stiffness, damping: DMatrix::identity(m, m) * 50.0 });
    let model = spec.build().unwrap();
    let n = model.plane_normal().expect("planar");
    let e1 = n
        .cross(&Vector3::x())
        .try_normalize(1e-6)
        .unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
    let turn =
        UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(n), rng.uniform(-3.0, 3.0));
    let u = turn * e1;
    let w = n.cross(&u) * if seed % 2 == 0 { 1.0 } else { -1.0 };
    let frame = model.tool_frame().unwrap();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &DVector::zeros(model.dof()));
    // A tool axis whose world direction at q = 0 has at least half its length in the plane.
    let tool_axis = loop {
        let a = rng.unit_vector();
        let r = data.frame_rotations()[frame] * a;
        if (r - n * n.dot(&r)).norm() > 0.5 {
            break a;
        }
    };
    let task = Task::Planar(PlanarPoseTask {
        frame,
        axis_u: u,
        axis_w: w,
        tool_axis,
        stiffness: DMatrix::from_row_slice(
            3,
            3,
            &[300.0, 40.0, 5.0, 40.0, 200.0, -3.0, 5.0, -3.0, 30.0],
        ),
        damping: DMatrix::from_row_slice(3, 3, &[20.0, 2.0, 0.0, 2.0, 15.0, 1.0, 0.0, 1.0, 4.0]),
        angle_center: 0.0,
    });
    (model, task)
}

/// The controller evaluates a planar model with a planar task in its plane in the plane
/// (`controller/planar.rs`): the map T, the N-step estimate and the law's torques, error and
/// potential must equal the 3-D evaluation to round-off, on the shipped planar models and
/// on random planar chains and trees (tilted planes, prismatic joints, fixed rotations,
/// 1- to 3-DoF bases, one with a prismatic joint, task axes of either handedness, tool
/// axes out of the plane). Chains take the rigid-arm shortcut after the first pass.
/// Random arm angles, and a target 0.1 (m, rad) or less from the task frame's pose there
/// with the base undeflected.
fn random_arm_and_target(rng: &mut Rng, model: &Model, task: &Task) -> (DVector<f64>, Vec<f64>) {
    let (m, n) = (model.base_dof(), model.arm_dof());
    let mut q = random_q(rng, model);
    q.rows_mut(0, m).fill(0.0);
    let mut data = Data::new(model);
    forward_kinematics(model, &mut data, &q);
    let mut target = vec![0.0; task.target_len()];
    task.target_at(&data, &mut target);
    for t in target.iter_mut() {
        *t += rng.uniform(-0.1, 0.1);
    }
    (q.rows(m, n).into_owned(), target)
}

/// The shipped planar models with their planar tasks, and random planar models.
fn planar_controller_cases() -> Vec<(Task, Model)> {
    let tilt = UnitQuaternion::from_scaled_axis(Vector3::new(0.3, -0.7, 0.2));
    let about_y = UnitQuaternion::from_scaled_axis(Vector3::x() * -std::f64::consts::FRAC_PI_2);
    let paper = flexbase::builtin::paper_model();
    let b13 = bench_models::bench_1p3();
    let b13_task = Task::Planar(PlanarPoseTask {
        frame: b13.tool_frame().unwrap(),
        axis_u: Vector3::z(),
        axis_w: Vector3::x(),
        tool_axis: Vector3::x(),
        stiffness: DMatrix::from_diagonal(&DVector::from_vec(vec![400.0, 400.0, 40.0])),
        damping: DMatrix::identity(3, 3) * 10.0,
        angle_center: 0.0,
    });
    let mut cases =
        vec![(Task::Planar(flexbase::builtin::paper_task(&paper)), paper), (b13_task, b13)];
    for (k, (shape, root, m)) in [
        (Shape::chain(5), UnitQuaternion::identity(), 1),
        (Shape::chain(6), tilt, 2),
        (Shape::tree(8), tilt, 1),
        (Shape::tree(7), about_y, 2),
        (Shape::chain(4), about_y, 1),
        // The third movable joint is prismatic: a base with a sliding joint.
        (Shape::chain(7), tilt, 3),
    ]
    .into_iter()
    .enumerate()
    {
        let (model, task) = planar_controller_case(40 + k as u64, shape, root, m);
        cases.push((task, model));
    }
    cases
}

#[test]
fn the_controllers_in_plane_evaluation_equals_the_3d_one() {
    let mut rng = Rng::new(2024);
    for (task, model) in planar_controller_cases() {
        let (m, n) = (model.base_dof(), model.arm_dof());
        let name = model.name().to_string();
        let mut reference = Reference::new(&model, &task);
        for iterations in [1, 3, 5] {
            for variant in [Variant::Proposed, Variant::Reference, Variant::Ideal] {
                let settings = ControllerSettings {
                    variant,
                    iterations: Iterations::Fixed(iterations),
                    ..Default::default()
                };
                let mut c = Controller::new(model.clone(), task.clone(), settings).unwrap();
                for _ in 0..3 {
                    let (theta, target) = random_arm_and_target(&mut rng, &model, &task);
                    let theta_dot = rng.vector(n, -0.5, 0.5);
                    // The map at a random x.
                    let x = rng.vector(m, -0.01, 0.01);
                    let mut out = DVector::zeros(m);
                    c.fixed_point_map(&x, &theta, &target, &mut out);
                    let expected = reference.map(&model, &task, &x, &theta, &target);
                    let err = (&out - &expected).amax();
                    assert!(
                        err <= 1e-12 * expected.amax().max(1e-6),
                        "{name}: T(x) differs by {err:e}"
                    );
                    // The estimate the variant uses, then the law there.
                    let truth = rng.vector(m, -0.01, 0.01);
                    let mut x = DVector::zeros(m);
                    match variant {
                        Variant::Proposed => {
                            for _ in 0..iterations {
                                x = reference.map(&model, &task, &x, &theta, &target);
                            }
                        }
                        Variant::Ideal => x.copy_from(&truth),
                        Variant::Reference => {}
                    }
                    let got = c.step(&theta, &theta_dot, &target, Some(&truth)).unwrap().clone();
                    let err = (&got.base_estimate - &x).amax();
                    assert!(
                        err <= 1e-12 * x.amax().max(1e-6),
                        "{name} {variant:?} N = {iterations}: x̄ differs by {err:e}"
                    );
                    let next = reference.map(&model, &task, &x, &theta, &target);
                    let (data, eval) = (&mut reference.data, &reference.eval);
                    let jm = eval.jacobian.columns(m, n);
                    let expected_tau = data.gravity_torques().rows(m, n)
                        - eval.gradient.rows(m, n)
                        - jm.transpose() * (task.damping() * (jm * &theta_dot));
                    let scale = expected_tau.amax().max(1.0);
                    let err = (&got.tau - &expected_tau).amax();
                    assert!(
                        err <= 1e-11 * scale,
                        "{name} {variant:?} N = {iterations}: τ differs by {err:e}"
                    );
                    let err = (&got.task_error - &eval.error).amax();
                    assert!(err <= 1e-12, "{name} {variant:?}: task error differs by {err:e}");
                    let err = (&got.base_next - &next).amax();
                    assert!(
                        err <= 1e-12 * next.amax().max(1e-6),
                        "{name} {variant:?}: T(x̄) differs by {err:e}"
                    );
                    let v0 = 0.5 * (x.transpose() * model.base_stiffness() * &x)[0]
                        + potential_energy(&model, data)
                        - eval.potential;
                    let err = (got.potential_v0 - v0).abs();
                    assert!(
                        err <= 1e-11 * v0.abs().max(1.0),
                        "{name} {variant:?}: V_0 {} vs {v0} ({err:e})",
                        got.potential_v0
                    );
                    let err = (got.task_potential - eval.potential).abs();
                    assert!(
                        err <= 1e-12 * eval.potential.max(1.0),
                        "{name}: V_c differs by {err:e}"
                    );
                }
            }
        }
    }
}

/// Newton's residual and Hessian in the plane (`Controller::planar_base_hessian`) equal
/// the 3-D ones (`gravity_hessian`, `potential_hessian`) on the same planar models, and
/// Newton's estimate in the plane converges to the 3-D fixed point.
#[test]
fn newtons_in_plane_hessian_equals_the_3d_one() {
    let mut rng = Rng::new(99);
    for (task, model) in planar_controller_cases() {
        let (m, n) = (model.base_dof(), model.arm_dof());
        let name = model.name().to_string();
        let mut reference = Reference::new(&model, &task);
        let settings =
            ControllerSettings { estimator: Estimator::Newton { steps: 3 }, ..Default::default() };
        let mut c = Controller::new(model.clone(), task.clone(), settings).unwrap();
        for _ in 0..4 {
            let (theta, target) = random_arm_and_target(&mut rng, &model, &task);
            let x = rng.vector(m, -0.01, 0.01);
            let mut h = DMatrix::zeros(m, m);
            c.base_hessian(&x, &theta, &target, &mut h);
            reference.map(&model, &task, &x, &theta, &target);
            let expected = reference.hessian(&model, &task, &target);
            let err = (&h - &expected).amax();
            assert!(
                err <= 1e-12 * expected.amax(),
                "{name}: H_0 differs by {err:e}\n{h}\n{expected}"
            );
            let mut r = DVector::zeros(m);
            c.base_residual(&x, &theta, &target, &mut r);
            let tx = reference.map(&model, &task, &x, &theta, &target);
            let expected = model.base_stiffness() * (&x - &tx);
            let err = (&r - &expected).amax();
            assert!(
                err <= 1e-12 * expected.amax().max(1e-6),
                "{name}: residual differs by {err:e}"
            );
            // Three Newton steps from 0 reach the 3-D fixed point.
            let mut fixed = DVector::zeros(m);
            for _ in 0..300 {
                fixed = reference.map(&model, &task, &fixed, &theta, &target);
            }
            let out = c.step(&theta, &DVector::zeros(n), &target, None).unwrap();
            assert!(out.diagnostics.newton_fallback.is_none(), "{name}: Newton fell back");
            let err = (&out.base_estimate - &fixed).amax();
            assert!(err <= 1e-12 * fixed.amax().max(1e-6), "{name}: Newton x̄ differs by {err:e}");
        }
    }
}
