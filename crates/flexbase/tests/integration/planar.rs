//! The planar articulated-body algorithm: which models are detected as planar, and its
//! agreement with the general 6-D recursion and with RNEA on planar models of every kind
//! (chains and trees, revolute and in-plane prismatic joints, arbitrary fixed rotations,
//! full inertias with products and centre-of-mass offsets along the normal, gravity out of
//! the plane, normals along z, y and tilted).

use flexbase::dynamics::aba::aba_general;
use flexbase::{
    aba, aba_accelerations, rnea, Data, DynamicsError, FrameSpec, Inertia, JointKind, JointLimits,
    JointSpec, JointType, LinkSpec, Model, ModelSpec,
};
use nalgebra::{DVector, Isometry3, Translation3, UnitQuaternion, Vector3};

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
                (planar.velocities[i].angular, general.velocities[i].angular),
                (planar.velocities[i].linear, general.velocities[i].linear),
                (planar.accelerations[i].angular, general.accelerations[i].angular),
                (planar.accelerations[i].linear, general.accelerations[i].linear),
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
