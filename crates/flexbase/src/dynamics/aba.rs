//! Forward dynamics by the articulated-body algorithm (ABA), in world-aligned spatial
//! algebra.
//!
//! Every spatial quantity is referred to the world origin (see [`crate::spatial`]), so an
//! articulated inertia passes to its parent as a plain sum: the 6×6 congruence
//! `Xᵀ I X` that a body-frame ABA pays at every joint does not exist here. Per body the
//! cost is one rank-1 update of a symmetric 6×6 and a few 6×6 products, O(n) overall, where
//! the CRBA route ([`crate::forward_dynamics`]) is O(n²) to build M and O(n³) to factor it.
//!
//! The recursion (Featherstone, *Rigid Body Dynamics Algorithms*, §7.3, written in
//! absolute coordinates):
//! 1. outwards: `vᵢ = v_λ + Sᵢ q̇ᵢ`, `cᵢ = v_λ × Sᵢ q̇ᵢ`, `Iᴬᵢ = Iᵢ`,
//!    `pᴬᵢ = vᵢ ×* Iᵢ vᵢ`;
//! 2. inwards: `Uᵢ = Iᴬᵢ Sᵢ`, `Dᵢ = Sᵢᵀ Uᵢ + rᵢ` (`rᵢ` the rotor inertia,
//!    [`crate::Joint::armature`]), `uᵢ = τᵢ − Sᵢᵀ pᴬᵢ`, and the parent gains
//!    `Iᴬᵢ − Uᵢ Uᵢᵀ / Dᵢ` and `pᴬᵢ + (Iᴬᵢ − Uᵢ Uᵢᵀ/Dᵢ) cᵢ + Uᵢ uᵢ / Dᵢ`;
//! 3. outwards: `aᵢ = a_λ + cᵢ`, `q̈ᵢ = (uᵢ − Uᵢᵀ aᵢ) / Dᵢ`, `aᵢ += Sᵢ q̈ᵢ`, from the
//!    world's acceleration `a₀ = (0, −g)` (gravity as an upward acceleration of the world).
//!
//! On x86-64 CPUs with AVX2 the passes run in a build for that instruction set, chosen at
//! run time (the one `unsafe` call of the crate, guarded by the feature check): the 6×6
//! products and updates go four lanes wide, about 18 % fewer instructions. Vectorisation
//! only widens independent lanes and reorders no sum, so the result is bit-identical to
//! the baseline build's (a unit test checks it).
//!
//! A planar model ([`Model::plane_normal`]) is dispatched to the planar recursion of
//! [`crate::dynamics::planar_aba`] instead: the same algorithm on 3-D planar vectors,
//! exact for such models and about a third of the instructions. `aba_general` (hidden)
//! keeps the 6-D path callable for tests.

use nalgebra::{DVector, Matrix3, Matrix6, Vector3, Vector6};

use crate::data::Data;
use crate::dynamics::forward::DynamicsError;
#[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
use crate::dynamics::planar_aba::planar_recursion_avx2;
use crate::dynamics::planar_aba::{planar_recursion, PlanarAbaWork};
use crate::kinematics::{ensure_dynamics_quantities, joint_kinematics};
use crate::model::{BodyHint, JointKind, Model};
use crate::spatial::{Motion, SpatialInertia};

/// Joint accelerations `q̈ = M(q)⁻¹ (τ − h(q, q̇))` (rad/s², m/s²) for joint torques `tau`
/// (N·m, N) by the articulated-body algorithm; the same result as
/// [`crate::forward_dynamics`] to round-off, without forming M. Runs the joint placements
/// of [`crate::forward_kinematics`] itself (not the named frames). Result in [`Data::ddq`];
/// [`Data::velocities`] and [`Data::accelerations`] hold the bodies' spatial velocities and
/// accelerations (gravity included as a base acceleration) on return. A planar model
/// ([`Model::plane_normal`]) runs the planar recursion of [`crate::dynamics::planar_aba`],
/// with the same results to round-off (its work buffers are internal to [`Data`]).
///
/// ```
/// use flexbase::{aba, builtin, forward_dynamics, Data};
/// use nalgebra::DVector;
/// let model = builtin::paper_model();
/// let mut data = Data::new(&model);
/// let q = DVector::from_vec(vec![0.01, -0.49, 1.74, 1.90]);
/// let v = DVector::from_vec(vec![0.1, -0.2, 0.3, 0.4]);
/// let tau = DVector::from_vec(vec![-100.0, 20.0, 5.0, 1.0]);
/// let by_aba = aba(&model, &mut data, &q, &v, &tau).unwrap().clone();
/// let by_crba = forward_dynamics(&model, &mut data, &q, &v, &tau).unwrap();
/// assert!((by_aba - by_crba).amax() < 1e-9);
/// ```
///
/// # Errors
/// [`DynamicsError::SingularMassMatrix`] if an articulated joint inertia `Dᵢ` is not
/// positive (a massless subtree) or the state is not finite; `pivot` is the joint.
///
/// # Panics
/// If a vector's length is not `model.dof()` (a caller bug).
#[track_caller]
pub fn aba<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    joint_kinematics(model, data, q);
    aba_after_kinematics(model, data, v, tau)
}

/// [`aba`] reusing the placements of the last [`crate::forward_kinematics`] at the same
/// `q` (for callers that already ran it, such as the simulator).
///
/// # Errors
/// As [`aba`].
///
/// # Panics
/// If a vector's length is not `model.dof()` (a caller bug).
#[track_caller]
pub fn aba_after_kinematics<'d>(
    model: &Model,
    data: &'d mut Data,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    check_lengths(model, &[("v", v), ("tau", tau)]);
    match &model.hints().plane {
        Some(plane) => planar(model, plane, data, None, v, tau),
        None => general(model, data, v, tau),
    }
}

/// The planar recursion, in its AVX2 build when the CPU has one; placements from the last
/// joint kinematics (`q` none) or computed in the plane from `q`.
fn planar<'d>(
    model: &Model,
    plane: &crate::model::PlaneHint,
    data: &'d mut Data,
    q: Option<&DVector<f64>>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    #[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
    #[allow(unsafe_code)]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { planar_recursion_avx2(model, plane, data, q, v, tau)? };
            return Ok(&data.ddq);
        }
    }
    planar_recursion(model, plane, data, q, v, tau)?;
    Ok(&data.ddq)
}

/// [`aba`] when only the accelerations are wanted: [`Data::ddq`] as [`aba`] leaves it, but
/// for a planar model ([`Model::plane_normal`]) the joint placements are computed in the
/// plane from `q` alone — one `sin_cos` per revolute joint and 2-D offsets, no 3×3
/// products — and **neither the 3-D placements in `data` (`joint_rotations`,
/// `joint_positions`, `joint_axes`) nor the 6-D body velocities and accelerations
/// ([`Data::velocities`], [`Data::accelerations`]) are updated**. Other models run [`aba`],
/// which updates them all. The simulator's intermediate RK4 stages use it; results equal
/// [`aba`]'s to round-off.
///
/// # Errors
/// As [`aba`].
///
/// # Panics
/// If a vector's length is not `model.dof()` (a caller bug).
#[track_caller]
pub fn aba_accelerations<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    let Some(plane) = &model.hints().plane else {
        return aba(model, data, q, v, tau);
    };
    check_lengths(model, &[("q", q), ("v", v), ("tau", tau)]);
    planar(model, plane, data, Some(q), v, tau)
}

/// [`aba`] by the world-frame 6-D recursion even for a planar model (the reference the
/// planar path is tested against).
///
/// # Errors
/// As [`aba`].
///
/// # Panics
/// If a vector's length is not `model.dof()` (a caller bug).
#[doc(hidden)]
#[track_caller]
pub fn aba_general<'d>(
    model: &Model,
    data: &'d mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    joint_kinematics(model, data, q);
    check_lengths(model, &[("v", v), ("tau", tau)]);
    general(model, data, v, tau)
}

/// Panics (at the caller) unless every named vector has `model.dof()` entries.
#[track_caller]
fn check_lengths(model: &Model, vectors: &[(&str, &DVector<f64>)]) {
    let nv = model.dof();
    for (name, x) in vectors {
        assert_eq!(x.len(), nv, "{name} has {} entries, the model has {nv} DoF", x.len());
    }
}

/// The world-frame 6-D path, after the shapes are checked.
fn general<'d>(
    model: &Model,
    data: &'d mut Data,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<&'d DVector<f64>, DynamicsError> {
    ensure_dynamics_quantities(model, data);
    #[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
    #[allow(unsafe_code)]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { recursion_avx2(model, data, v, tau)? };
            return Ok(&data.ddq);
        }
    }
    recursion(model, data, v, tau)?;
    Ok(&data.ddq)
}

/// [`recursion`] compiled for AVX2 (4-wide vectors for the 6×6 products and updates).
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn recursion_avx2(
    model: &Model,
    data: &mut Data,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<(), DynamicsError> {
    recursion(model, data, v, tau)
}

/// The three passes, after the shapes are checked and the body quantities are current.
#[inline(always)]
fn recursion(
    model: &Model,
    data: &mut Data,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<(), DynamicsError> {
    let nv = model.dof();
    let joints = &model.joints()[..nv];
    let body_hints = &model.hints().bodies[..nv];
    let v = &v.as_slice()[..nv];
    let tau = &tau.as_slice()[..nv];
    let subspaces = &data.motion_subspaces[..nv];
    let inertias = &data.body_inertias[..nv];
    let velocities = &mut data.velocities[..nv];
    let accelerations = &mut data.accelerations[..nv];
    let work = &mut data.aba;
    let articulated = &mut work.articulated[..nv];
    let bias = &mut work.bias[..nv];
    let bias_acc = &mut work.bias_acceleration[..nv];
    let u_col = &mut work.u[..nv];
    let d_inv = &mut work.d_inv[..nv];
    let u_scalar = &mut work.u_scalar[..nv];
    let c_zero = &mut work.c_zero[..nv];
    let filled = &mut work.filled[..nv];

    // Pass 1, outwards: velocities, velocity-product accelerations, rigid-body inertias
    // and bias forces.
    for i in 0..nv {
        let s = &subspaces[i];
        let vj = Motion { angular: s.angular * v[i], linear: s.linear * v[i] };
        let (vi, c, zero) = match joints[i].parent {
            Some(p) => {
                let vp = velocities[p];
                let vi = Motion { angular: vp.angular + vj.angular, linear: vp.linear + vj.linear };
                // A prismatic joint on a parent that does not rotate has c = 0 exactly.
                let translating = joints[i].kind == JointKind::Prismatic
                    && vp.angular.x == 0.0
                    && vp.angular.y == 0.0
                    && vp.angular.z == 0.0;
                if translating {
                    (vi, Vector6::zeros(), true)
                } else {
                    (vi, to_vec6(&vp.cross_motion(&vj)), false)
                }
            }
            None => (vj, Vector6::zeros(), true),
        };
        velocities[i] = vi;
        bias_acc[i] = c;
        c_zero[i] = zero;
        if body_hints[i] == BodyHint::Massless {
            // Iᴬ and pᴬ start at zero: the first child's contribution is assigned, not
            // added (see pass 2), which spares zeroing 42 numbers per massless body.
            filled[i] = false;
        } else {
            filled[i] = true;
            let inertia = &inertias[i];
            let p = vi.cross_force(&inertia.mul_motion(&vi));
            bias[i] = Vector6::new(
                p.angular.x,
                p.angular.y,
                p.angular.z,
                p.linear.x,
                p.linear.y,
                p.linear.z,
            );
            articulated[i] = to_matrix6(inertia);
        }
    }

    // Pass 2, inwards: articulated inertias and bias forces.
    for i in (0..nv).rev() {
        let s = to_vec6(&subspaces[i]);
        if !filled[i] {
            // A massless leaf: no articulated inertia at all.
            return Err(DynamicsError::SingularMassMatrix { pivot: i, value: 0.0 });
        }
        let ia = &articulated[i];
        let u = match joints[i].kind {
            // S = (0, a): only the linear columns of Iᴬ are needed.
            JointKind::Prismatic => ia.fixed_columns::<3>(3) * subspaces[i].linear,
            JointKind::Revolute => ia * s,
        };
        // Dᵢ = Sᵢᵀ Iᴬᵢ Sᵢ plus the rotor's inertia (it turns with the joint rate only).
        let armature = joints[i].armature;
        let d = if armature != 0.0 { s.dot(&u) + armature } else { s.dot(&u) };
        if !(d > 0.0 && d.is_finite()) {
            return Err(DynamicsError::SingularMassMatrix { pivot: i, value: d });
        }
        let di = 1.0 / d;
        let ui = tau[i] - s.dot(&bias[i]);
        u_col[i] = u;
        d_inv[i] = di;
        u_scalar[i] = ui;
        if let Some(p) = joints[i].parent {
            // The parent gains Iᴬ − U Uᵀ/D and pᴬ + (Iᴬ − U Uᵀ/D) c + U u/D; written as
            // pᴬ + Iᴬ c + U (u − Uᵀc)/D so the reduced inertia is never formed.
            let c = bias_acc[i];
            let pa = if c_zero[i] {
                bias[i] + u * (ui * di)
            } else {
                bias[i] + ia * c + u * ((ui - u.dot(&c)) * di)
            };
            let (child, parent) = split_pair(articulated, i, p);
            let uk = u * di;
            let (src, dst) = (child.as_slice(), parent.as_mut_slice());
            if filled[p] {
                for col in 0..6 {
                    let k = uk[col];
                    for r in 0..6 {
                        dst[6 * col + r] += src[6 * col + r] - u[r] * k;
                    }
                }
                bias[p] += pa;
            } else {
                for col in 0..6 {
                    let k = uk[col];
                    for r in 0..6 {
                        dst[6 * col + r] = src[6 * col + r] - u[r] * k;
                    }
                }
                bias[p] = pa;
                filled[p] = true;
            }
        }
    }

    // Pass 3, outwards: accelerations.
    let world =
        Vector6::new(0.0, 0.0, 0.0, -model.gravity().x, -model.gravity().y, -model.gravity().z);
    let ddq = data.ddq.as_mut_slice();
    for i in 0..nv {
        let ap = match joints[i].parent {
            Some(p) => to_vec6(&accelerations[p]),
            None => world,
        };
        let a = ap + bias_acc[i];
        let qdd = (u_scalar[i] - u_col[i].dot(&a)) * d_inv[i];
        ddq[i] = qdd;
        let a = a + to_vec6(&subspaces[i]) * qdd;
        accelerations[i] = Motion {
            angular: Vector3::new(a[0], a[1], a[2]),
            linear: Vector3::new(a[3], a[4], a[5]),
        };
    }
    Ok(())
}

/// Work buffers of [`aba`], one entry per joint, sized by [`Data::new`].
#[derive(Clone, Debug)]
pub(crate) struct AbaWork {
    /// Articulated-body inertia `Iᴬᵢ` about the world origin, world axes, rows and columns
    /// ordered (angular, linear) as [`Motion`] (kg·m², kg·m, kg).
    pub(crate) articulated: Vec<Matrix6<f64>>,
    /// Articulated bias force `pᴬᵢ` (N·m about the world origin, N).
    pub(crate) bias: Vec<Vector6<f64>>,
    /// Velocity-product acceleration `cᵢ = v_λ × Sᵢ q̇ᵢ` (rad/s², m/s²).
    pub(crate) bias_acceleration: Vec<Vector6<f64>>,
    /// `Uᵢ = Iᴬᵢ Sᵢ`.
    pub(crate) u: Vec<Vector6<f64>>,
    /// `1 / Dᵢ`, `Dᵢ = Sᵢᵀ Iᴬᵢ Sᵢ` the articulated joint inertia.
    pub(crate) d_inv: Vec<f64>,
    /// `uᵢ = τᵢ − Sᵢᵀ pᴬᵢ` (N·m, N).
    pub(crate) u_scalar: Vec<f64>,
    /// Whether `cᵢ` is exactly zero (a root joint, or a prismatic joint on a parent that
    /// does not rotate), so that `Iᴬᵢ cᵢ` is skipped.
    pub(crate) c_zero: Vec<bool>,
    /// Whether `Iᴬᵢ` and `pᴬᵢ` hold a value yet in this call (a massive body, or a
    /// massless one after its first child).
    pub(crate) filled: Vec<bool>,
    /// Buffers of the planar path, used instead of the above for a planar model.
    pub(crate) planar: PlanarAbaWork,
}

impl AbaWork {
    /// Buffers for `nv` joints.
    pub(crate) fn new(nv: usize) -> Self {
        Self {
            articulated: vec![Matrix6::zeros(); nv],
            bias: vec![Vector6::zeros(); nv],
            bias_acceleration: vec![Vector6::zeros(); nv],
            u: vec![Vector6::zeros(); nv],
            d_inv: vec![0.0; nv],
            u_scalar: vec![0.0; nv],
            c_zero: vec![true; nv],
            filled: vec![false; nv],
            planar: PlanarAbaWork::new(nv),
        }
    }
}

#[inline]
fn to_vec6(m: &Motion) -> Vector6<f64> {
    Vector6::new(m.angular.x, m.angular.y, m.angular.z, m.linear.x, m.linear.y, m.linear.z)
}

/// The 6×6 matrix of `inertia`, acting on (ω, v_O) and giving (n_O, f):
/// `[[I_O, [h]×], [[h]×ᵀ, m·1]]`.
#[inline]
fn to_matrix6(inertia: &SpatialInertia) -> Matrix6<f64> {
    let h = &inertia.first_moment;
    let hx = Matrix3::new(0.0, -h.z, h.y, h.z, 0.0, -h.x, -h.y, h.x, 0.0);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&inertia.rotational);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
    let mass = inertia.mass;
    m[(3, 3)] = mass;
    m[(4, 4)] = mass;
    m[(5, 5)] = mass;
    m
}

/// `(&v[i], &mut v[p])` for a parent `p < i`.
#[inline]
fn split_pair<T>(v: &mut [T], i: usize, p: usize) -> (&T, &mut T) {
    debug_assert!(p < i, "parents precede their children");
    let (head, tail) = v.split_at_mut(i);
    (&tail[0], &mut head[p])
}

#[cfg(all(test, target_arch = "x86_64", feature = "fast-kernels"))]
mod tests {
    use super::*;

    /// The AVX2 build of the recursion gives bit-identical accelerations to the baseline
    /// build (vectorisation here only widens independent lanes; it reorders no sum), so
    /// results do not depend on the CPU a run happens on.
    #[test]
    #[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
    #[allow(unsafe_code)]
    fn avx2_and_baseline_builds_agree_bit_for_bit() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let bench = crate::io::model_from_urdf_str(
            include_str!("../../../../models/bench_6p7.urdf"),
            Some(include_str!("../../../../models/bench_6p7.overlay.toml")),
        )
        .unwrap();
        for model in [crate::builtin::paper_model(), bench] {
            agree(&model);
        }
    }

    #[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
    #[allow(unsafe_code)]
    fn agree(model: &Model) {
        let n = model.dof();
        let mut data = Data::new(model);
        let mut next = crate::math::test_uniforms(0x2545_F491_4F6C_DD1D_u64);
        for _ in 0..200 {
            let q = DVector::from_fn(n, |_, _| 3.0 * next());
            let v = DVector::from_fn(n, |_, _| 2.0 * next());
            let tau = DVector::from_fn(n, |_, _| 50.0 * next());
            joint_kinematics(model, &mut data, &q);
            ensure_dynamics_quantities(model, &mut data);
            recursion(model, &mut data, &v, &tau).unwrap();
            let baseline = data.ddq.clone();
            // SAFETY: AVX2 is present (the caller checked).
            unsafe { recursion_avx2(model, &mut data, &v, &tau).unwrap() };
            for i in 0..n {
                assert_eq!(baseline[i].to_bits(), data.ddq[i].to_bits(), "q̈[{i}]");
            }
        }
    }
}
