//! Forward kinematics: the world placement of every joint, body and frame.

use nalgebra::{DVector, Matrix3, Vector3};

use crate::data::{BodyState, Data};
use crate::model::{BodyHint, FrameHint, Inertia, JointKind, Model};
use crate::spatial::{Motion, SpatialInertia};

/// Computes, for configuration `q` (rad, m; DoF order), the world rotation and position of
/// every joint frame and every named frame, the world joint axes and motion subspaces, and
/// the bodies' spatial inertias about the world origin. Every other algorithm except RNEA
/// reads these, so call this first.
///
/// # Panics
/// If `q.len() != model.dof()` (a caller bug).
#[track_caller]
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    joint_kinematics(model, data, q);
    let frames = model.frames();
    let nf = frames.len();
    let hints = &model.hints().frames[..nf];
    let (rotations, positions) = (&data.joint_rotations, &data.joint_positions);
    let frame_rotations = &mut data.frame_rotations[..nf];
    let frame_positions = &mut data.frame_positions[..nf];
    for f in 0..nf {
        let (r, p) = match frames[f].parent {
            Some(b) => (&rotations[b], &positions[b]),
            None => {
                frame_rotations[f] = frames[f].placement.rotation.into_inner();
                frame_positions[f] = frames[f].placement.translation.vector;
                continue;
            }
        };
        let placement = &frames[f].placement;
        match hints[f] {
            // Link frames are their joint frame: a copy, no products.
            FrameHint::Coincident => {
                frame_rotations[f] = *r;
                frame_positions[f] = *p;
            }
            FrameHint::Translated => {
                frame_rotations[f] = *r;
                frame_positions[f] = p + r * placement.translation.vector;
            }
            FrameHint::General => {
                frame_rotations[f] = r * placement.rotation.matrix();
                frame_positions[f] = p + r * placement.translation.vector;
            }
        }
    }
}

/// The joint part of [`forward_kinematics`]: joint placements and world axes, no named
/// frames. The bodies' world inertias and the motion subspaces are derived from these on
/// demand ([`ensure_first_moments`], [`ensure_dynamics_quantities`]) by the algorithms
/// that need them, so a kinematics-only caller does not pay for them.
#[track_caller]
pub(crate) fn joint_kinematics(model: &Model, data: &mut Data, q: &DVector<f64>) {
    joint_kinematics_prefix(model, data, q, model.dof());
}

/// [`joint_kinematics`] for the first `count` joints only (their parents come first, so
/// this is the placement of the sub-chain they form; the later joints keep what they had).
/// The controller's estimate passes use it for the base joints alone.
#[track_caller]
pub(crate) fn joint_kinematics_prefix(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    count: usize,
) {
    assert_eq!(
        q.len(),
        model.dof(),
        "q has {} entries, the model has {} DoF",
        q.len(),
        model.dof()
    );
    assert!(count <= model.dof(), "{count} joints of {}", model.dof());
    let nv = count;
    let hints = model.hints();
    // Slices of one known length let the compiler drop most bounds checks in the loop.
    let q = &q.as_slice()[..nv];
    let joints = &model.joints()[..nv];
    let pure_translation = &hints.joint_pure_translation[..nv];
    let aligned_axis = &hints.joint_aligned_axis[..nv];
    let rotations = &mut data.joint_rotations[..nv];
    let positions = &mut data.joint_positions[..nv];
    let axes = &mut data.joint_axes[..nv];
    let sincos = &mut data.joint_sin_cos[..nv];
    for i in 0..nv {
        let joint = &joints[i];
        // Placement of the joint frame before its own motion (a root joint's is its
        // placement in the world: no product with the identity).
        let (r0, p0) = match joint.parent {
            Some(p) => {
                let (parent_r, parent_p) = (rotations[p], positions[p]);
                let r0 = if pure_translation[i] {
                    parent_r
                } else {
                    parent_r * joint.placement.rotation.matrix()
                };
                (r0, parent_p + parent_r * joint.placement.translation.vector)
            }
            None => (*joint.placement.rotation.matrix(), joint.placement.translation.vector),
        };
        let axis_world = match aligned_axis[i] {
            Some((k, sign)) => r0.column(k) * sign,
            None => r0 * joint.axis.into_inner(),
        };
        let (r, p) = match joint.kind {
            JointKind::Revolute => {
                let r = match aligned_axis[i] {
                    // About a joint-frame axis: only the other two columns of r0 turn.
                    Some((k, sign)) => {
                        let (s, c) = cached_sin_cos(&mut sincos[i], q[i]);
                        let s = sign * s;
                        match k {
                            0 => turn::<1, 2>(&r0, s, c),
                            1 => turn::<2, 0>(&r0, s, c),
                            _ => turn::<0, 1>(&r0, s, c),
                        }
                    }
                    None => {
                        let (s, c) = cached_sin_cos(&mut sincos[i], q[i]);
                        r0 * rodrigues(&joint.axis, s, c)
                    }
                };
                (r, p0)
            }
            JointKind::Prismatic => (r0, p0 + axis_world * q[i]),
        };
        rotations[i] = r;
        positions[i] = p;
        axes[i] = axis_world;
    }
    data.body_state = BodyState::Stale;
}

/// Makes the bodies' masses and world first moments `m·c` current (enough for gravity).
#[inline]
pub(crate) fn ensure_first_moments(model: &Model, data: &mut Data) {
    if data.body_state != BodyState::Stale {
        return;
    }
    let nv = model.dof();
    let bodies = &model.bodies()[..nv];
    let inertias = &mut data.body_inertias[..nv];
    for i in 0..nv {
        let (r, p, b) = (&data.joint_rotations[i], &data.joint_positions[i], &bodies[i]);
        inertias[i].mass = b.mass;
        inertias[i].first_moment = (p + r * b.center_of_mass) * b.mass;
    }
    data.body_state = BodyState::FirstMoments;
}

/// Makes the bodies' full world spatial inertias and the joints' motion subspaces current
/// (what RNEA, CRBA and the kinetic energy need).
#[inline]
pub(crate) fn ensure_dynamics_quantities(model: &Model, data: &mut Data) {
    if data.body_state == BodyState::Full {
        return;
    }
    let nv = model.dof();
    let hints = &model.hints().bodies[..nv];
    let bodies = &model.bodies()[..nv];
    let joints = &model.joints()[..nv];
    for i in 0..nv {
        let (r, p, a) = (&data.joint_rotations[i], &data.joint_positions[i], &data.joint_axes[i]);
        data.motion_subspaces[i] = match joints[i].kind {
            JointKind::Revolute => Motion { angular: *a, linear: p.cross(a) },
            JointKind::Prismatic => Motion { angular: Vector3::zeros(), linear: *a },
        };
        data.body_inertias[i] = world_inertia(&bodies[i], hints[i], r, p);
    }
    data.body_state = BodyState::Full;
}

/// Updates the world placement of frame `f` from the joint placements of the last
/// [`joint_kinematics`].
#[inline]
pub(crate) fn update_frame_placement(model: &Model, data: &mut Data, f: usize) {
    let frame = &model.frames()[f];
    let hint = model.hints().frames[f];
    {
        let (r, p) = match frame.parent {
            Some(b) => (data.joint_rotations[b], data.joint_positions[b]),
            None => (Matrix3::identity(), Vector3::zeros()),
        };
        let placement = &frame.placement;
        let (fr, fp) = match hint {
            // Link frames are their joint frame: a copy, no products.
            FrameHint::Coincident => (r, p),
            FrameHint::Translated => (r, p + r * placement.translation.vector),
            FrameHint::General => {
                (r * placement.rotation.matrix(), p + r * placement.translation.vector)
            }
        };
        data.frame_rotations[f] = fr;
        data.frame_positions[f] = fp;
    }
}

/// `(sin q, cos q)`, reused from `cache` when `q` is the angle it was computed for: the
/// controller's estimate passes change only the base joints, so the arm's are reused.
#[inline]
fn cached_sin_cos(cache: &mut [f64; 3], q: f64) -> (f64, f64) {
    if cache[0].to_bits() != q.to_bits() {
        let (s, c) = crate::math::sin_cos(q);
        *cache = [q, s, c];
    }
    (cache[1], cache[2])
}

/// The rotation by the angle with sine `s` and cosine `c` about the unit `axis`:
/// `1 + s[a]× + (1 − c)[a]×²` (Rodrigues).
#[inline]
fn rodrigues(axis: &nalgebra::Unit<Vector3<f64>>, s: f64, c: f64) -> Matrix3<f64> {
    let a = axis.as_ref();
    let k = Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0);
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// `r0 · R_k(θ)` for a rotation by θ (sin `s`, cos `c`) about frame axis k, where
/// (k, K1, K2) is a cyclic permutation of (0, 1, 2): only columns K1 and K2 turn.
#[inline]
fn turn<const K1: usize, const K2: usize>(r0: &Matrix3<f64>, s: f64, c: f64) -> Matrix3<f64> {
    let (c1, c2) = (r0.fixed_columns::<1>(K1).into_owned(), r0.fixed_columns::<1>(K2).into_owned());
    let mut r = *r0;
    r.set_column(K1, &(c1 * c + c2 * s));
    r.set_column(K2, &(c2 * c - c1 * s));
    r
}

/// The spatial inertia about the world origin of `body` (given in its joint frame) when
/// that frame is at rotation `r`, position `p`.
#[inline]
fn world_inertia(
    body: &Inertia,
    hint: BodyHint,
    r: &Matrix3<f64>,
    p: &Vector3<f64>,
) -> SpatialInertia {
    let i = &body.rotational;
    let about_com = match hint {
        BodyHint::Massless => return SpatialInertia::zero(),
        BodyHint::PointMass => Matrix3::zeros(),
        BodyHint::Diagonal => {
            // r · diag(d) · rᵀ: scale the columns of r, then the six distinct entries.
            let mut t = *r;
            t.column_mut(0).scale_mut(i[(0, 0)]);
            t.column_mut(1).scale_mut(i[(1, 1)]);
            t.column_mut(2).scale_mut(i[(2, 2)]);
            congruence_upper(&t, r)
        }
        BodyHint::General => {
            // The upper triangle is authoritative (validated symmetric to 1e-9).
            let sym = crate::math::symmetric_from_upper(i);
            congruence_upper(&(r * sym), r)
        }
    };
    let com = p + r * body.center_of_mass;
    SpatialInertia::from_com(body.mass, &com, &about_com)
}

/// The symmetric `t · rᵀ` (with `t = r · i`, `i` symmetric), from its six distinct entries.
#[inline]
fn congruence_upper(t: &Matrix3<f64>, r: &Matrix3<f64>) -> Matrix3<f64> {
    let e =
        |a: usize, b: usize| t[(a, 0)] * r[(b, 0)] + t[(a, 1)] * r[(b, 1)] + t[(a, 2)] * r[(b, 2)];
    let (m00, m01, m02, m11, m12, m22) = (e(0, 0), e(0, 1), e(0, 2), e(1, 1), e(1, 2), e(2, 2));
    Matrix3::new(m00, m01, m02, m01, m11, m12, m02, m12, m22)
}
