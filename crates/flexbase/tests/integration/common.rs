//! Shared test helpers: seeded random numbers, models, tolerances.

#![allow(dead_code)]

use flexbase::Model;
use nalgebra::DVector;

/// A small deterministic generator (SplitMix64) so tests need no extra crate.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn vector(&mut self, n: usize, lo: f64, hi: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| self.uniform(lo, hi))
    }
}

/// Relative-or-absolute closeness: |a − b| ≤ tol · max(1, |b|).
pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

#[track_caller]
pub fn assert_close(what: &str, a: f64, b: f64, tol: f64) {
    assert!(close(a, b, tol), "{what}: {a:e} vs {b:e} (diff {:e}, tol {tol:e})", (a - b).abs());
}

/// The shipped models under test: the built-in paper model and the Panda on its 3-DoF and
/// 6-DoF compliant platforms.
pub fn shipped_models() -> Vec<Model> {
    vec![flexbase::builtin::paper_model(), panda_mobile_3dof(), panda_mobile_6dof()]
}

/// `models/panda_mobile_3dof.urdf` with its overlay: the Panda on a heave-roll-pitch base.
pub fn panda_mobile_3dof() -> Model {
    flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/panda_mobile_3dof.urdf"),
        Some(include_str!("../../../../models/panda_mobile_3dof.overlay.toml")),
    )
    .unwrap()
}

/// `models/panda_mobile_6dof.urdf` with its overlay: the Panda on a 6-DoF base.
pub fn panda_mobile_6dof() -> Model {
    flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/panda_mobile_6dof.urdf"),
        Some(include_str!("../../../../models/panda_mobile_6dof.overlay.toml")),
    )
    .unwrap()
}

// ---------------------------------------------------------------------------------------
// Random models: seeded chains and trees with physical, fully general inertias.

use flexbase::{
    BaseSpec, FrameSpec, Inertia, JointLimits, JointSpec, JointType, LinkSpec, ModelSpec,
};
use nalgebra::{DMatrix, Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

#[path = "../../benches/support/bench_models.rs"]
pub mod bench_models;

impl Rng {
    /// A uniformly distributed unit vector (rejection sampling in the unit ball).
    pub fn unit_vector(&mut self) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let n = v.norm();
            if n > 0.1 && n <= 1.0 {
                return v / n;
            }
        }
    }
    /// A random rotation (normalised quaternion from the 4-ball, uniform on SO(3)).
    pub fn rotation(&mut self) -> UnitQuaternion<f64> {
        loop {
            let q = Quaternion::new(
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
                self.uniform(-1.0, 1.0),
            );
            let n = q.norm();
            if n > 0.1 && n <= 1.0 {
                return UnitQuaternion::from_quaternion(q);
            }
        }
    }
    /// A random placement: rotation anywhere, translation in a cube of half-side `reach` (m).
    pub fn placement(&mut self, reach: f64) -> Isometry3<f64> {
        let t = Translation3::new(
            self.uniform(-reach, reach),
            self.uniform(-reach, reach),
            self.uniform(-reach, reach),
        );
        Isometry3::from_parts(t, self.rotation())
    }
    /// A physical random body: mass 0.5–3 kg, centre of mass within 0.2 m, rotational
    /// inertia R diag(a, b, c) Rᵀ whose principal moments satisfy the triangle inequality
    /// strictly (so it is positive definite and no revolute joint is massless).
    pub fn inertia(&mut self) -> Inertia {
        let a = self.uniform(0.005, 0.05);
        let b = self.uniform(0.005, 0.05);
        let (lo, hi) = ((a - b).abs(), a + b);
        let c = lo + self.uniform(0.1, 0.9) * (hi - lo);
        let r = self.rotation().to_rotation_matrix().into_inner();
        let i = r * Matrix3::from_diagonal(&Vector3::new(a, b, c)) * r.transpose();
        Inertia {
            mass: self.uniform(0.5, 3.0),
            center_of_mass: Vector3::new(
                self.uniform(-0.2, 0.2),
                self.uniform(-0.2, 0.2),
                self.uniform(-0.2, 0.2),
            ),
            rotational: (i + i.transpose()) * 0.5,
        }
    }
    /// A random symmetric positive-definite m×m matrix with eigenvalues ≥ `floor`.
    pub fn spd(&mut self, m: usize, scale: f64, floor: f64) -> DMatrix<f64> {
        let a = DMatrix::from_fn(m, m, |_, _| self.uniform(-1.0, 1.0));
        let s = &a * a.transpose() * scale + DMatrix::identity(m, m) * floor;
        (&s + s.transpose()) * 0.5
    }
}

/// The shape of a random model.
#[derive(Clone, Copy, Debug)]
pub struct RandomShape {
    /// Movable (revolute or prismatic) joints, base joints included.
    pub movable: usize,
    /// Fixed joints, interleaved at random (merged away by the model builder).
    pub fixed: usize,
    /// Elastic base DoF: the first `base_dof` movable joints, a chain from the world.
    pub base_dof: usize,
    /// Attach each new arm link to a random earlier link (a tree) instead of the last one.
    pub branching: bool,
}

/// A random model description: a mix of revolute (70 %) and prismatic joints with random,
/// unnormalised axes in any direction, random placements with rotations, random masses,
/// centres of mass and inertias, plus fixed joints and extra frames on random links.
pub fn random_spec(rng: &mut Rng, name: &str, shape: RandomShape) -> ModelSpec {
    let mut links = vec![LinkSpec { name: "world".into(), inertia: Inertia::zero() }];
    let mut joints: Vec<JointSpec> = Vec::new();
    let movable_type = |rng: &mut Rng| {
        if rng.uniform(0.0, 1.0) < 0.7 {
            JointType::Revolute
        } else {
            JointType::Prismatic
        }
    };
    let mut push = |rng: &mut Rng, links: &mut Vec<LinkSpec>, jt: JointType, parent: usize| {
        let k = links.len();
        let child = format!("link{k}");
        joints.push(JointSpec {
            name: format!("joint{k}"),
            joint_type: jt,
            parent: links[parent].name.clone(),
            child: child.clone(),
            placement: rng.placement(0.4),
            axis: rng.unit_vector() * rng.uniform(0.5, 2.0),
            limits: JointLimits::default(),
            armature: 0.0,
        });
        links.push(LinkSpec { name: child, inertia: rng.inertia() });
    };
    // The elastic base: a chain from the world, so its joints are the leading DoF.
    for _ in 0..shape.base_dof {
        let jt = movable_type(rng);
        let parent = links.len() - 1;
        push(rng, &mut links, jt, parent);
    }
    let mut kinds: Vec<JointType> =
        (shape.base_dof..shape.movable).map(|_| movable_type(rng)).collect();
    for _ in 0..shape.fixed {
        let at = (rng.uniform(0.0, 1.0) * (kinds.len() + 1) as f64) as usize;
        kinds.insert(at.min(kinds.len()), JointType::Fixed);
    }
    for jt in kinds {
        let parent = if shape.branching && links.len() > 1 {
            // Any non-world link, so subtrees fork; with a base, only at or past its end.
            let first = shape.base_dof.max(1);
            let n = links.len() - first;
            first + ((rng.uniform(0.0, 1.0) * n as f64) as usize).min(n - 1)
        } else {
            links.len() - 1
        };
        push(rng, &mut links, jt, parent);
    }
    let n_links = links.len();
    let mut frames = Vec::new();
    for k in 0..3 {
        let l = 1 + ((rng.uniform(0.0, 1.0) * (n_links - 1) as f64) as usize).min(n_links - 2);
        frames.push(FrameSpec {
            name: format!("frame{k}"),
            link: links[l].name.clone(),
            placement: rng.placement(0.3),
        });
    }
    frames.push(FrameSpec {
        name: "tool".into(),
        link: links[n_links - 1].name.clone(),
        placement: rng.placement(0.2),
    });
    let base = (shape.base_dof > 0).then(|| BaseSpec {
        joints: joints[..shape.base_dof].iter().map(|j| j.name.clone()).collect(),
        stiffness: rng.spd(shape.base_dof, 1e3, 1e2),
        damping: rng.spd(shape.base_dof, 10.0, 0.0),
    });
    ModelSpec {
        name: name.into(),
        links,
        joints,
        frames,
        gravity: Vector3::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0), -9.81),
        base,
        tool_frame: Some("tool".into()),
    }
}

/// A random chain with a 2-DoF elastic base: 7 DoF, 2 fixed joints.
pub fn random_chain() -> Model {
    let shape = RandomShape { movable: 7, fixed: 2, base_dof: 2, branching: false };
    random_spec(&mut Rng::new(0xC4A1), "random_chain", shape).build().unwrap()
}

/// A random branching tree with no elastic base: 10 DoF, 3 fixed joints.
pub fn random_tree() -> Model {
    let shape = RandomShape { movable: 10, fixed: 3, base_dof: 0, branching: true };
    random_spec(&mut Rng::new(0x7833), "random_tree", shape).build().unwrap()
}

/// A random branching tree with a 3-DoF elastic base: 13 DoF, 3 fixed joints.
pub fn random_tree_13() -> Model {
    let shape = RandomShape { movable: 13, fixed: 3, base_dof: 3, branching: true };
    random_spec(&mut Rng::new(0x1313), "random_tree_13", shape).build().unwrap()
}

/// Whether some joint's parent is not the joint just before it (the model branches).
pub fn is_branching(model: &Model) -> bool {
    model.joints().iter().enumerate().skip(1).any(|(i, j)| j.parent != Some(i - 1))
}

/// Every model the identity tests run on: the shipped ones, the benchmark chains, the
/// random chain and trees, and models derived with a payload or new arm masses.
pub fn identity_models() -> Vec<Model> {
    let mut models = shipped_models();
    models.push(bench_models::bench_1p3());
    models.push(bench_models::bench_6p7());
    models.push(random_chain());
    models.push(random_tree());
    models.push(random_tree_13());
    // Derived models: their bodies change after the build, so the kernels' cached
    // per-body shortcuts must be refreshed (a point mass plus an offset payload is no
    // longer a point mass).
    let paper = flexbase::builtin::paper_model();
    let tool = paper.tool_frame().unwrap();
    models.push(paper.with_payload(tool, 2.0, Vector3::new(0.05, 0.1, 0.0)).unwrap());
    // The Panda scenarios' 2 kg payload at the tool centre point.
    let panda = panda_mobile_3dof();
    let tcp = panda.tool_frame().unwrap();
    models.push(panda.with_payload(tcp, 2.0, Vector3::zeros()).unwrap());
    let chain = random_chain();
    let masses: Vec<f64> = (0..chain.arm_dof()).map(|k| 0.5 + 0.4 * k as f64).collect();
    models.push(chain.with_arm_masses(&masses).unwrap());
    // Rotor inertias (armature): the planar path (paper), a 7-DoF arm on a 6-DoF base with
    // FR3-like values, and a branching tree with prismatic joints.
    let armature = |model: Model, values: &dyn Fn(usize) -> f64| {
        let a: Vec<f64> = (0..model.arm_dof()).map(values).collect();
        model.with_armature(&a).unwrap()
    };
    models.push(armature(flexbase::builtin::paper_model(), &|k| 0.3 + 0.2 * k as f64));
    models.push(armature(panda_mobile_6dof(), &|k| if k < 4 { 0.195 } else { 0.074 }));
    models.push(armature(random_tree(), &|k| 0.05 * (k + 1) as f64));
    models
}

/// A random configuration: angles in ±1.5 rad, lengths in ±0.5 m.
pub fn random_q(rng: &mut Rng, model: &Model) -> DVector<f64> {
    DVector::from_iterator(
        model.dof(),
        model.joints().iter().map(|j| match j.kind {
            flexbase::JointKind::Revolute => rng.uniform(-1.5, 1.5),
            flexbase::JointKind::Prismatic => rng.uniform(-0.5, 0.5),
        }),
    )
}
