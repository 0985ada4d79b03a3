//! Building a [`Model`] from a [`ModelSpec`]: validation (finite, within the limits, a
//! tree), the iterative walk that merges fixed joints into their movable ancestor, and
//! the kernels' hints.

use nalgebra::{DMatrix, Isometry3, IsometryMatrix3, Unit};

use crate::error::ModelError;

use super::{Frame, Inertia, Joint, JointKind, JointType, KernelHints, Model, ModelSpec};

/// The largest mass of a link, payload or arm-mass override (kg). Far above any robot,
/// far below where the mass matrix (mass × length²) or gravity torques overflow.
pub const MAX_MASS: f64 = 1e9;

/// The largest magnitude of a rotational inertia entry (kg·m²).
pub const MAX_INERTIA: f64 = 1e12;

/// The largest magnitude of a length: a joint or frame origin, a centre of mass (m).
pub const MAX_LENGTH: f64 = 1e6;

/// An [`ModelError::OutOfRange`] if `value` is beyond `limit` in magnitude.
pub(super) fn within(
    what: impl FnOnce() -> String,
    value: f64,
    limit: f64,
) -> Result<(), ModelError> {
    if value.abs() > limit {
        return Err(ModelError::OutOfRange { what: what(), value, limit });
    }
    Ok(())
}

/// Checks a joint or frame origin's translation against [`MAX_LENGTH`].
fn origin_within(what: &str, iso: &Isometry3<f64>) -> Result<(), ModelError> {
    for &v in iso.translation.vector.iter() {
        within(|| format!("a coordinate of the origin of {what}"), v, MAX_LENGTH)?;
    }
    Ok(())
}

fn finite_iso(iso: &Isometry3<f64>) -> bool {
    iso.translation.vector.iter().all(|v| v.is_finite())
        && iso.rotation.coords.iter().all(|v| v.is_finite())
}

fn to_matrix_iso(iso: &Isometry3<f64>) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(iso.translation, iso.rotation.to_rotation_matrix())
}

/// Checks that an inertia is physical; `what` names the link.
pub(crate) fn validate_inertia(link: &str, inertia: &Inertia) -> Result<(), ModelError> {
    let m = inertia.mass;
    if !m.is_finite() || m < 0.0 {
        return Err(ModelError::InvalidMass { link: link.into(), value: m });
    }
    if inertia.center_of_mass.iter().any(|v| !v.is_finite())
        || inertia.rotational.iter().any(|v| !v.is_finite())
    {
        return Err(ModelError::NonFinite { what: format!("inertia of link `{link}`") });
    }
    within(|| format!("the mass of link `{link}` (kg)"), m, MAX_MASS)?;
    for &v in inertia.center_of_mass.iter() {
        within(|| format!("a centre-of-mass coordinate of link `{link}` (m)"), v, MAX_LENGTH)?;
    }
    for &v in inertia.rotational.iter() {
        within(|| format!("a rotational inertia entry of link `{link}` (kg·m²)"), v, MAX_INERTIA)?;
    }
    let i = &inertia.rotational;
    let asym = (i - i.transpose()).abs().max();
    let scale = i.abs().max().max(1e-300);
    if asym > 1e-9 * scale {
        return Err(ModelError::InvalidInertia {
            link: link.into(),
            reason: format!("not symmetric (asymmetry {asym:e})"),
        });
    }
    let eig = i.symmetric_eigen().eigenvalues;
    let tol = 1e-12 * scale;
    if eig.iter().any(|&l| l < -tol) {
        return Err(ModelError::InvalidInertia {
            link: link.into(),
            reason: format!("not positive semi-definite (eigenvalues {:?})", eig.as_slice()),
        });
    }
    let (a, b, c) = (eig[0], eig[1], eig[2]);
    if a + b < c - tol || a + c < b - tol || b + c < a - tol {
        return Err(ModelError::InvalidInertia {
            link: link.into(),
            reason: format!(
                "principal moments {a:e}, {b:e}, {c:e} violate the triangle inequality"
            ),
        });
    }
    Ok(())
}

pub(super) fn validate_base_matrices(
    m: usize,
    stiffness: &DMatrix<f64>,
    damping: &DMatrix<f64>,
) -> Result<(), ModelError> {
    for (name, mat) in [("stiffness", stiffness), ("damping", damping)] {
        if mat.nrows() != m || mat.ncols() != m {
            return Err(ModelError::BaseDimension {
                matrix: name,
                expected: m,
                rows: mat.nrows(),
                cols: mat.ncols(),
            });
        }
        if mat.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::NonFinite { what: format!("base {name}") });
        }
        let scale = mat.abs().max().max(1e-300);
        if (mat - mat.transpose()).abs().max() > 1e-12 * scale {
            return Err(ModelError::BaseNotSymmetric { matrix: name });
        }
    }
    if m > 0 {
        let eig = stiffness.clone().symmetric_eigen().eigenvalues;
        let min = eig.min();
        if min <= 0.0 {
            return Err(ModelError::BaseNotPositiveDefinite {
                matrix: "stiffness",
                min_eigenvalue: min,
            });
        }
        let eig = damping.clone().symmetric_eigen().eigenvalues;
        let min = eig.min();
        if min < -1e-12 * damping.abs().max() {
            return Err(ModelError::BaseNotPositiveDefinite {
                matrix: "damping",
                min_eigenvalue: min,
            });
        }
    }
    Ok(())
}

impl ModelSpec {
    /// Validates the description and builds the [`Model`]: fixed joints are merged into
    /// their movable ancestor, links become frames, and the elastic base is checked to be
    /// the first DoF with a symmetric positive-definite stiffness.
    pub fn build(&self) -> Result<Model, ModelError> {
        if !self.gravity.iter().all(|v| v.is_finite()) {
            return Err(ModelError::NonFinite { what: "gravity".into() });
        }
        // Links by name.
        let mut link_index = std::collections::HashMap::new();
        for (i, l) in self.links.iter().enumerate() {
            if link_index.insert(l.name.as_str(), i).is_some() {
                return Err(ModelError::DuplicateName { kind: "link", name: l.name.clone() });
            }
            validate_inertia(&l.name, &l.inertia)?;
        }
        if self.links.is_empty() {
            return Err(ModelError::NoLinks);
        }
        let dof = self.joints.iter().filter(|j| j.joint_type != JointType::Fixed).count();
        if dof > MAX_DOF {
            return Err(ModelError::TooManyDof { dof, limit: MAX_DOF });
        }
        let mut joint_names = std::collections::HashSet::new();
        let mut parent_of: Vec<Option<usize>> = vec![None; self.links.len()]; // joint index
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); self.links.len()];
        for (j, js) in self.joints.iter().enumerate() {
            if !joint_names.insert(js.name.as_str()) {
                return Err(ModelError::DuplicateName { kind: "joint", name: js.name.clone() });
            }
            let p = *link_index.get(js.parent.as_str()).ok_or_else(|| ModelError::UnknownLink {
                joint: js.name.clone(),
                link: js.parent.clone(),
            })?;
            let c = *link_index.get(js.child.as_str()).ok_or_else(|| ModelError::UnknownLink {
                joint: js.name.clone(),
                link: js.child.clone(),
            })?;
            if let Some(other) = parent_of[c] {
                return Err(ModelError::MultipleParents {
                    link: js.child.clone(),
                    joints: [self.joints[other].name.clone(), js.name.clone()],
                });
            }
            parent_of[c] = Some(j);
            children[p].push(j);
            if !finite_iso(&js.placement) {
                return Err(ModelError::NonFinite {
                    what: format!("origin of joint `{}`", js.name),
                });
            }
            origin_within(&format!("joint `{}` (m)", js.name), &js.placement)?;
            if js.joint_type != JointType::Fixed {
                if !js.axis.iter().all(|v| v.is_finite()) {
                    return Err(ModelError::NonFinite {
                        what: format!("axis of joint `{}`", js.name),
                    });
                }
                if js.axis.norm() < 1e-12 {
                    return Err(ModelError::ZeroAxis { joint: js.name.clone() });
                }
            }
            if !(js.armature.is_finite() && js.armature >= 0.0) {
                return Err(ModelError::InvalidArmature {
                    joint: js.name.clone(),
                    value: js.armature,
                });
            }
            if js.joint_type == JointType::Fixed && js.armature != 0.0 {
                return Err(ModelError::ArmatureOnFixedJoint { joint: js.name.clone() });
            }
            let what = || format!("the armature of joint `{}` (kg·m², kg)", js.name);
            within(what, js.armature, MAX_INERTIA)?;
            let l = &js.limits;
            for (what, v) in [
                ("lower", l.lower),
                ("upper", l.upper),
                ("velocity", l.velocity),
                ("effort", l.effort),
            ] {
                if let Some(v) = v {
                    if !v.is_finite() {
                        return Err(ModelError::InvalidLimit {
                            joint: js.name.clone(),
                            limit: what,
                            value: v,
                        });
                    }
                }
            }
            if let (Some(lo), Some(hi)) = (l.lower, l.upper) {
                if lo > hi {
                    return Err(ModelError::InvalidLimit {
                        joint: js.name.clone(),
                        limit: "lower",
                        value: lo,
                    });
                }
            }
            for (what, v) in [("velocity", l.velocity), ("effort", l.effort)] {
                if let Some(v) = v {
                    if v < 0.0 {
                        return Err(ModelError::InvalidLimit {
                            joint: js.name.clone(),
                            limit: what,
                            value: v,
                        });
                    }
                }
            }
        }
        let roots: Vec<usize> = (0..self.links.len()).filter(|&l| parent_of[l].is_none()).collect();
        if roots.len() != 1 {
            return Err(ModelError::NotATree {
                roots: roots.iter().map(|&l| self.links[l].name.clone()).collect(),
            });
        }
        let root = roots[0];

        // Depth-first walk from the root assigns DoF indices (parents before children,
        // subtrees contiguous) and merges fixed joints into their movable ancestor.
        let mut walk = Walk {
            spec: self,
            link_index: &link_index,
            children: &children,
            owner: vec![None; self.links.len()],
            joints: Vec::new(),
            bodies: Vec::new(),
            subtree_end: Vec::new(),
            visited: 0,
        };
        walk.visit(root);
        if walk.visited != self.links.len() {
            // Every link has a parent but some are not below the root: a detached loop.
            let links = (0..self.links.len())
                .filter(|&l| walk.owner[l].is_none())
                .map(|l| self.links[l].name.clone())
                .collect();
            return Err(ModelError::Unreachable { root: self.links[root].name.clone(), links });
        }
        let Walk { owner, joints, bodies, subtree_end, .. } = walk;

        // Frames: every link, then declared frames.
        let mut frames: Vec<Frame> = Vec::new();
        for (l, link) in self.links.iter().enumerate() {
            let (body, placement) = owner[l].expect("all links visited");
            frames.push(Frame { name: link.name.clone(), parent: body, placement });
        }
        for fs in &self.frames {
            if frames.iter().any(|f| f.name == fs.name) {
                return Err(ModelError::DuplicateName { kind: "frame", name: fs.name.clone() });
            }
            let l = *link_index.get(fs.link.as_str()).ok_or_else(|| {
                ModelError::UnknownFrameLink { frame: fs.name.clone(), link: fs.link.clone() }
            })?;
            if !finite_iso(&fs.placement) {
                return Err(ModelError::NonFinite {
                    what: format!("origin of frame `{}`", fs.name),
                });
            }
            origin_within(&format!("frame `{}` (m)", fs.name), &fs.placement)?;
            let (body, placement) = owner[l].expect("all links visited");
            frames.push(Frame {
                name: fs.name.clone(),
                parent: body,
                placement: placement * to_matrix_iso(&fs.placement),
            });
        }
        let tool_frame = match &self.tool_frame {
            None => None,
            Some(name) => Some(
                frames
                    .iter()
                    .position(|f| &f.name == name)
                    .ok_or_else(|| ModelError::UnknownFrame { frame: name.clone() })?,
            ),
        };

        // The elastic base.
        let (base_dof, base_stiffness, base_damping) = match &self.base {
            None => (0, DMatrix::zeros(0, 0), DMatrix::zeros(0, 0)),
            Some(b) => {
                for (k, name) in b.joints.iter().enumerate() {
                    match joints.iter().position(|j| &j.name == name) {
                        None => {
                            if self.joints.iter().any(|j| &j.name == name) {
                                return Err(ModelError::FixedBaseJoint { joint: name.clone() });
                            }
                            return Err(ModelError::UnknownJoint { joint: name.clone() });
                        }
                        Some(i) if i != k => {
                            return Err(ModelError::BaseNotLeading {
                                joint: name.clone(),
                                dof: i,
                                expected: k,
                            })
                        }
                        Some(_) => {}
                    }
                }
                let m = b.joints.len();
                validate_base_matrices(m, &b.stiffness, &b.damping)?;
                (m, b.stiffness.clone(), b.damping.clone())
            }
        };
        if joints.is_empty() {
            return Err(ModelError::NoJoints);
        }
        let hints = KernelHints::new(&joints, &bodies, &frames);
        Ok(Model {
            hints,
            name: self.name.clone(),
            joints,
            bodies,
            frames,
            gravity: self.gravity,
            base_dof,
            base_stiffness,
            base_damping,
            tool_frame,
            subtree_end,
        })
    }
}

struct Walk<'a> {
    spec: &'a ModelSpec,
    link_index: &'a std::collections::HashMap<&'a str, usize>,
    children: &'a [Vec<usize>],
    /// For each link: the body (built joint index, `None` = world) it belongs to and its
    /// placement in that body's frame.
    owner: Vec<Option<(Option<usize>, IsometryMatrix3<f64>)>>,
    joints: Vec<Joint>,
    bodies: Vec<Inertia>,
    subtree_end: Vec<usize>,
    visited: usize,
}

/// The most movable (revolute or prismatic) joints a model may have: its mass matrix is
/// then 8 MB, and a step stays well below a second. Fixed joints are not counted (they are
/// merged into their parent body), and a tree of any depth is walked without recursion.
pub const MAX_DOF: usize = 1000;

/// One pending step of the depth-first walk (an explicit stack instead of recursion, so a
/// chain of any length cannot overflow the thread's stack).
enum WalkStep {
    /// Visit a link: record its owner body and merge its inertia.
    Link { link: usize, body: Option<usize>, link_in_body: IsometryMatrix3<f64> },
    /// Take joint `joint` out of a link owned by `body`, placed at `link_in_body` in it.
    Joint { joint: usize, body: Option<usize>, link_in_body: IsometryMatrix3<f64> },
    /// The subtree of built joint `idx` is complete.
    Close { idx: usize },
}

impl Walk<'_> {
    /// Walks the tree below `root` in depth-first order (children in declaration order):
    /// the same DoF order and inertia merging as a recursive walk, without recursion.
    fn visit(&mut self, root: usize) {
        let mut stack = vec![WalkStep::Link {
            link: root,
            body: None,
            link_in_body: IsometryMatrix3::identity(),
        }];
        while let Some(step) = stack.pop() {
            match step {
                WalkStep::Link { link, body, link_in_body } => {
                    self.visited += 1;
                    self.owner[link] = Some((body, link_in_body));
                    // Mass fixed to the world does not enter the dynamics.
                    if let Some(b) = body {
                        let inertia = self.spec.links[link].inertia.transformed(&link_in_body);
                        self.bodies[b] = self.bodies[b].combined(&inertia);
                    }
                    // Reversed, so the first child is popped (and numbered) first.
                    for &j in self.children[link].iter().rev() {
                        stack.push(WalkStep::Joint { joint: j, body, link_in_body });
                    }
                }
                WalkStep::Joint { joint, body, link_in_body } => {
                    let js = &self.spec.joints[joint];
                    let child = self.link_index[js.child.as_str()];
                    let placement = link_in_body * to_matrix_iso(&js.placement);
                    let kind = match js.joint_type {
                        JointType::Fixed => {
                            stack.push(WalkStep::Link {
                                link: child,
                                body,
                                link_in_body: placement,
                            });
                            continue;
                        }
                        JointType::Revolute => JointKind::Revolute,
                        JointType::Prismatic => JointKind::Prismatic,
                    };
                    let idx = self.joints.len();
                    self.joints.push(Joint {
                        name: js.name.clone(),
                        kind,
                        parent: body,
                        placement,
                        axis: Unit::new_normalize(js.axis),
                        limits: js.limits,
                        armature: js.armature,
                    });
                    self.bodies.push(Inertia::zero());
                    self.subtree_end.push(idx);
                    stack.push(WalkStep::Close { idx });
                    stack.push(WalkStep::Link {
                        link: child,
                        body: Some(idx),
                        link_in_body: IsometryMatrix3::identity(),
                    });
                }
                WalkStep::Close { idx } => self.subtree_end[idx] = self.joints.len() - 1,
            }
        }
    }
}
