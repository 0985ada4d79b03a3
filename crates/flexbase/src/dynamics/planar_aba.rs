//! The articulated-body algorithm of a planar model on 3-D planar spatial vectors.
//!
//! When every revolute axis is ±n and every prismatic axis ⊥ n in every configuration
//! ([`crate::Model::plane_normal`]), the bodies' velocities and accelerations stay in the
//! planar subalgebra: with in-plane unit vectors `e1`, `e2` (`e1 × e2 = n`), a motion is
//! `(ω, v₁, v₂)` (rad/s about n; m/s of the body point at the world origin along e1, e2)
//! and a force `(τ, f₁, f₂)` (N·m about the world origin about n; N). The planar
//! components of `I a` and `v ×* I v` depend only on the planar components of `a`, `v`
//! and of the inertia, which for a body of mass m with world centre of mass projected onto
//! the plane `c = (c₁, c₂)` is
//!
//! ```text
//!        ⎡ nᵀI_c n + m|c|²   −m c₂   m c₁ ⎤
//! I_p =  ⎢     −m c₂           m      0   ⎥
//!        ⎣      m c₁           0      m   ⎦
//! ```
//!
//! so out-of-plane centre-of-mass offsets, products of inertia with n and the
//! out-of-plane part of gravity produce no joint torque: the joint-space dynamics is
//! exactly that of the planar model. The recursion is [`crate::aba`]'s (Featherstone §7.3
//! in absolute coordinates) with 3-vectors and 3×3 matrices instead of 6 and 6×6, and
//! with the body inertias built from the joint placements directly (no 6-D world
//! inertias).
//!
//! With planar spatial vectors the cross products are, for `J (x, y) = (−y, x)` (a quarter
//! turn about n): `m × m' = (0, ω J v' − ω' J v)` and `m ×* f = (v₁ f₂ − v₂ f₁, ω J f)`.

use nalgebra::{DVector, Matrix3, Vector2, Vector3};

use crate::data::Data;
use crate::dynamics::forward::DynamicsError;
use crate::model::{Model, PlaneHint};
use crate::spatial::Motion;

/// Work buffers of the planar articulated-body algorithm, sized by [`Data::new`]. Motions
/// are `(ω, v₁, v₂)` and forces `(τ, f₁, f₂)` in the model's plane (see the
/// [module docs](self)).
#[derive(Clone, Debug)]
pub(crate) struct PlanarAbaWork {
    /// One entry per joint, in DoF order (one array, so a pass reads one place per joint).
    pub(crate) joints: Vec<PlanarJointWork>,
}

/// The planar ABA quantities of one joint and the body it carries.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct PlanarJointWork {
    /// The joint origin in the plane (m, world axes e1, e2).
    pub(crate) position: Vector2<f64>,
    /// The body's centre of mass in the plane (m, world axes e1, e2).
    pub(crate) center_of_mass: Vector2<f64>,
    /// A prismatic joint's axis in the plane (unit, world axes e1, e2); zero if revolute.
    pub(crate) slide: Vector2<f64>,
    /// `(cos φ, sin φ)` of the body's angle φ (rad) about n from its q = 0 orientation
    /// (placements computed in the plane only).
    pub(crate) turn: Vector2<f64>,
    /// That angle φ (rad).
    pub(crate) angle: f64,
    /// Planar motion subspace `Sᵢ` of the joint, world origin.
    pub(crate) subspace: Vector3<f64>,
    /// Planar velocity `vᵢ` of the body (rad/s, m/s at the world origin).
    pub(crate) velocity: Vector3<f64>,
    /// Linear part of the velocity-product acceleration `cᵢ = v_λ × Sᵢ q̇ᵢ` (m/s²; its
    /// angular part is zero in the plane).
    pub(crate) bias_acceleration: Vector2<f64>,
    /// Planar articulated-body inertia `Iᴬᵢ` about the world origin (kg·m², kg·m, kg).
    pub(crate) articulated: Symmetric3,
    /// Planar articulated bias force `pᴬᵢ` (N·m about the world origin, N).
    pub(crate) bias: Vector3<f64>,
    /// `Uᵢ = Iᴬᵢ Sᵢ`.
    pub(crate) u: Vector3<f64>,
    /// `1 / Dᵢ`, `Dᵢ = Sᵢᵀ Iᴬᵢ Sᵢ` the articulated joint inertia.
    pub(crate) d_inv: f64,
    /// `uᵢ = τᵢ − Sᵢᵀ pᴬᵢ` (N·m, N).
    pub(crate) u_scalar: f64,
    /// Planar acceleration of the body, gravity included as a base acceleration (rad/s²,
    /// m/s² at the world origin).
    pub(crate) acceleration: Vector3<f64>,
}

/// A symmetric 3×3 planar inertia acting on a motion `(ω, v₁, v₂)` and giving a force
/// `(τ, f₁, f₂)`, stored as its upper triangle (kg·m², kg·m, kg).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Symmetric3 {
    /// `τ` per `ω` (kg·m²).
    pub(crate) ww: f64,
    /// `τ` per `v₁`, equal to `f₁` per `ω` (kg·m).
    pub(crate) wx: f64,
    /// `τ` per `v₂`, equal to `f₂` per `ω` (kg·m).
    pub(crate) wy: f64,
    /// `f₁` per `v₁` (kg).
    pub(crate) xx: f64,
    /// `f₁` per `v₂`, equal to `f₂` per `v₁` (kg).
    pub(crate) xy: f64,
    /// `f₂` per `v₂` (kg).
    pub(crate) yy: f64,
}

impl Symmetric3 {
    /// The force `I m` of the motion `m`.
    #[inline(always)]
    pub(crate) fn mul(&self, m: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(
            self.ww * m.x + self.wx * m.y + self.wy * m.z,
            self.wx * m.x + self.xx * m.y + self.xy * m.z,
            self.wy * m.x + self.xy * m.y + self.yy * m.z,
        )
    }
    /// The force `I (0, x, y)` of a translation.
    #[inline(always)]
    pub(crate) fn mul_linear(&self, x: f64, y: f64) -> Vector3<f64> {
        Vector3::new(
            self.wx * x + self.wy * y,
            self.xx * x + self.xy * y,
            self.xy * x + self.yy * y,
        )
    }
}

impl PlanarAbaWork {
    /// Buffers for `nv` joints.
    pub(crate) fn new(nv: usize) -> Self {
        Self { joints: vec![PlanarJointWork::default(); nv] }
    }
}

/// The planar ABA on the placements of the last joint kinematics: `data.ddq`, and the
/// 6-D `data.velocities` and `data.accelerations` as [`crate::aba`] leaves them. The
/// caller has checked the shapes. Not inlined, so that the caller's dispatch stays small.
#[inline(never)]
pub(crate) fn planar_recursion(
    model: &Model,
    plane: &PlaneHint,
    data: &mut Data,
    q: Option<&DVector<f64>>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<(), DynamicsError> {
    dispatch(model, plane, data, q, v, tau)
}

/// The recursion for the plane's axes, on the placements of the last joint kinematics
/// (`from_angles` false) or on placements computed in the plane from `q` (true).
#[inline(always)]
fn dispatch(
    model: &Model,
    plane: &PlaneHint,
    data: &mut Data,
    q: Option<&DVector<f64>>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<(), DynamicsError> {
    match plane.aligned {
        Some(0) => placed_recursion(model, plane, AxisPlane::<1, 2, 0>, data, q, v, tau),
        Some(1) => placed_recursion(model, plane, AxisPlane::<2, 0, 1>, data, q, v, tau),
        Some(_) => placed_recursion(model, plane, AxisPlane::<0, 1, 2>, data, q, v, tau),
        None => {
            let [e1, e2] = plane.in_plane;
            let axes = TiltedPlane { e1, e2, n: plane.normal };
            placed_recursion(model, plane, axes, data, q, v, tau)
        }
    }
}

#[inline(always)]
fn placed_recursion<P: PlaneAxes>(
    model: &Model,
    plane: &PlaneHint,
    axes: P,
    data: &mut Data,
    q: Option<&DVector<f64>>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<(), DynamicsError> {
    match q {
        Some(q) => place_in_plane(plane, data, q),
        None => project_placements(model, plane, axes, data),
    }
    // Only the accelerations are wanted when the placements come from q alone.
    recursion(model, plane, axes, data, v, tau, q.is_none())
}

/// The joint origins, centres of mass and prismatic axes of the last joint kinematics,
/// projected onto the plane.
#[inline(always)]
fn project_placements<P: PlaneAxes>(model: &Model, plane: &PlaneHint, axes: P, data: &mut Data) {
    let nv = model.dof();
    let joints = &plane.joints[..nv];
    let rotations = &data.joint_rotations[..nv];
    let positions = &data.joint_positions[..nv];
    let joint_axes = &data.joint_axes[..nv];
    let work = &mut data.aba.planar.joints[..nv];
    for i in 0..nv {
        let w = &mut work[i];
        w.position = axes.project(&positions[i]);
        w.center_of_mass =
            axes.project_placed(&rotations[i], &positions[i], &joints[i].center_of_mass);
        w.slide = if joints[i].revolute { Vector2::zeros() } else { axes.project(&joint_axes[i]) };
    }
}

/// The same placements computed in the plane from `q` alone: each body's angle about n
/// is its parent's plus `σ q` (revolute), and the q = 0 offsets of [`PlaneHint`] turn
/// with the parent's (joint origin, prismatic axis) or the body's angle (centre of mass).
/// One `sin_cos` per revolute joint and no 3×3 products.
#[inline(always)]
fn place_in_plane(plane: &PlaneHint, data: &mut Data, q: &DVector<f64>) {
    place_in_plane_prefix(plane, data, q, plane.joints.len());
}

/// [`place_in_plane`] for the first `count` joints only (parents come first, so their
/// placements need nothing else); the others are left as they were.
#[inline(always)]
pub(crate) fn place_in_plane_prefix(
    plane: &PlaneHint,
    data: &mut Data,
    q: &DVector<f64>,
    count: usize,
) {
    let nv = count;
    let joints = &plane.joints[..nv];
    let q = &q.as_slice()[..nv];
    let work = &mut data.aba.planar.joints[..nv];
    let rotate = |t: Vector2<f64>, v: &Vector2<f64>| {
        Vector2::new(t.x * v.x - t.y * v.y, t.y * v.x + t.x * v.y)
    };
    // The angle of each body is kept in `turn` as (cos, sin); the sum of the angles is
    // carried alongside in `angles` for the next sin_cos (no angle-addition formulas, so
    // no drift).
    for i in 0..nv {
        let joint = &joints[i];
        let (parent_turn, parent_position, parent_angle) = match joint.parent {
            Some(p) => (work[p].turn, work[p].position, work[p].angle),
            None => (Vector2::new(1.0, 0.0), Vector2::zeros(), 0.0),
        };
        let mut position = parent_position + rotate(parent_turn, &joint.translation);
        let (turn, angle, slide) = if joint.revolute {
            let angle = parent_angle + joint.axis_sign * q[i];
            let (s, c) = crate::math::sin_cos(angle);
            (Vector2::new(c, s), angle, Vector2::zeros())
        } else {
            let slide = rotate(parent_turn, &joint.slide);
            position += slide * q[i];
            (parent_turn, parent_angle, slide)
        };
        let w = &mut work[i];
        w.turn = turn;
        w.angle = angle;
        w.position = position;
        w.slide = slide;
        w.center_of_mass = position + rotate(turn, &joint.center_of_mass_in_plane);
    }
}

/// [`planar_recursion`] compiled for AVX2: the same arithmetic in the same order (no
/// fused multiply-add), in three-operand instructions that spare most register copies.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
pub(crate) unsafe fn planar_recursion_avx2(
    model: &Model,
    plane: &PlaneHint,
    data: &mut Data,
    q: Option<&DVector<f64>>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
) -> Result<(), DynamicsError> {
    dispatch(model, plane, data, q, v, tau)
}

/// Coordinates in the plane: projection of world vectors onto `(e1, e2)` and back.
trait PlaneAxes: Copy {
    /// `(e1·w, e2·w)`.
    fn project(&self, w: &Vector3<f64>) -> Vector2<f64>;
    /// `(e1·(p + r c), e2·(p + r c))`.
    fn project_placed(&self, r: &Matrix3<f64>, p: &Vector3<f64>, c: &Vector3<f64>) -> Vector2<f64>;
    /// The 6-D world motion `(ω n, x e1 + y e2 + z n)` of planar `(ω, x, y)`.
    fn lift(&self, m: &Vector3<f64>, z: f64) -> Motion;
}

/// A plane whose normal is the world axis `K`, with `e1`, `e2` the axes `K1`, `K2`.
#[derive(Clone, Copy)]
struct AxisPlane<const K1: usize, const K2: usize, const K: usize>;

impl<const K1: usize, const K2: usize, const K: usize> PlaneAxes for AxisPlane<K1, K2, K> {
    #[inline(always)]
    fn project(&self, w: &Vector3<f64>) -> Vector2<f64> {
        Vector2::new(w[K1], w[K2])
    }
    #[inline(always)]
    fn project_placed(&self, r: &Matrix3<f64>, p: &Vector3<f64>, c: &Vector3<f64>) -> Vector2<f64> {
        let row = |k: usize| r[(k, 0)] * c.x + r[(k, 1)] * c.y + r[(k, 2)] * c.z;
        Vector2::new(p[K1] + row(K1), p[K2] + row(K2))
    }
    #[inline(always)]
    fn lift(&self, m: &Vector3<f64>, z: f64) -> Motion {
        let mut out = Motion::zero();
        out.angular[K] = m.x;
        out.linear[K1] = m.y;
        out.linear[K2] = m.z;
        out.linear[K] = z;
        out
    }
}

/// A plane with any unit normal `n` and in-plane axes `e1`, `e2`.
#[derive(Clone, Copy)]
struct TiltedPlane {
    e1: Vector3<f64>,
    e2: Vector3<f64>,
    n: Vector3<f64>,
}

impl PlaneAxes for TiltedPlane {
    #[inline(always)]
    fn project(&self, w: &Vector3<f64>) -> Vector2<f64> {
        Vector2::new(self.e1.dot(w), self.e2.dot(w))
    }
    #[inline(always)]
    fn project_placed(&self, r: &Matrix3<f64>, p: &Vector3<f64>, c: &Vector3<f64>) -> Vector2<f64> {
        self.project(&(p + r * c))
    }
    #[inline(always)]
    fn lift(&self, m: &Vector3<f64>, z: f64) -> Motion {
        Motion { angular: self.n * m.x, linear: self.e1 * m.y + self.e2 * m.z + self.n * z }
    }
}

/// The three passes in the plane `axes`; with `lift` the 6-D body velocities and
/// accelerations too.
#[inline(always)]
fn recursion<P: PlaneAxes>(
    model: &Model,
    plane: &PlaneHint,
    axes: P,
    data: &mut Data,
    v: &DVector<f64>,
    tau: &DVector<f64>,
    lift: bool,
) -> Result<(), DynamicsError> {
    let nv = model.dof();
    let joints = &plane.joints[..nv];
    let v = &v.as_slice()[..nv];
    let tau = &tau.as_slice()[..nv];
    let work = &mut data.aba.planar.joints[..nv];

    // Pass 1, outwards: subspaces, velocities, velocity-product accelerations, body
    // inertias and bias forces.
    for i in 0..nv {
        let joint = &joints[i];
        let s = if joint.revolute {
            // S = σ (1, p × n) with p × n = (p₂, −p₁) in the plane.
            let p = work[i].position;
            let sign = joint.axis_sign;
            Vector3::new(sign, sign * p.y, -sign * p.x)
        } else {
            let a = work[i].slide;
            Vector3::new(0.0, a.x, a.y)
        };
        let vj = s * v[i];
        let (vi, c) = match joint.parent {
            Some(p) => {
                let vp = work[p].velocity;
                // v_λ × vⱼ = (0, ω_λ J vⱼ − ωⱼ J v_λ), J (x, y) = (−y, x).
                let c = Vector2::new(vj.x * vp.z - vp.x * vj.z, vp.x * vj.y - vj.x * vp.y);
                (vp + vj, c)
            }
            None => (vj, Vector2::zeros()),
        };
        let m = joint.mass;
        let com = work[i].center_of_mass;
        let h = com * m;
        let inertia = Symmetric3 {
            ww: joint.normal_inertia + h.dot(&com),
            wx: -h.y,
            wy: h.x,
            xx: m,
            xy: 0.0,
            yy: m,
        };
        // The linear part of I v, then v ×* (I v) = (v₁ f₂ − v₂ f₁, ω J f).
        let f = Vector2::new(m * vi.y - h.y * vi.x, m * vi.z + h.x * vi.x);
        let w = &mut work[i];
        w.subspace = s;
        w.velocity = vi;
        w.bias_acceleration = c;
        w.bias = Vector3::new(vi.y * f.y - vi.z * f.x, -vi.x * f.y, vi.x * f.x);
        w.articulated = inertia;
    }

    // Pass 2, inwards: articulated inertias and bias forces.
    for i in (0..nv).rev() {
        let w = &mut work[i];
        let (s, ia) = (w.subspace, w.articulated);
        let u = if joints[i].revolute {
            ia.mul(&s)
        } else {
            // S = (0, a): only the linear columns of Iᴬ are needed.
            ia.mul_linear(s.y, s.z)
        };
        let armature = joints[i].armature;
        let d = if armature != 0.0 { s.dot(&u) + armature } else { s.dot(&u) };
        let di = 1.0 / d;
        // D positive and finite: 1/D > 0 rules out D = +∞, and NaN fails both tests.
        if !(d > 0.0 && di > 0.0) {
            return Err(DynamicsError::SingularMassMatrix { pivot: i, value: d });
        }
        let ui = tau[i] - s.dot(&w.bias);
        w.u = u;
        w.d_inv = di;
        w.u_scalar = ui;
        if let Some(p) = joints[i].parent {
            // The parent gains Iᴬ − U Uᵀ/D and pᴬ + Iᴬ c + U (u − Uᵀc)/D, c = (0, c₁, c₂).
            let c = w.bias_acceleration;
            let u_c = u.y * c.x + u.z * c.y;
            let pa = w.bias + ia.mul_linear(c.x, c.y) + u * ((ui - u_c) * di);
            let uk = u * di;
            let parent = &mut work[p];
            parent.bias += pa;
            let dst = &mut parent.articulated;
            dst.ww += ia.ww - u.x * uk.x;
            dst.wx += ia.wx - u.x * uk.y;
            dst.wy += ia.wy - u.x * uk.z;
            dst.xx += ia.xx - u.y * uk.y;
            dst.xy += ia.xy - u.y * uk.z;
            dst.yy += ia.yy - u.z * uk.z;
        }
    }

    // Pass 3, outwards: accelerations, from the world's a₀ = (0, −g) in the plane, and
    // the 6-D results the general path leaves: out of the plane a body has no velocity
    // and the world's acceleration −g·n.
    let g = model.gravity();
    let world = {
        let g = axes.project(&g);
        Vector3::new(0.0, -g.x, -g.y)
    };
    let g_normal = -plane.normal.dot(&g);
    let ddq = &mut data.ddq.as_mut_slice()[..nv];
    let velocities = &mut data.velocities[..nv];
    let accelerations = &mut data.accelerations[..nv];
    for i in 0..nv {
        let ap = match joints[i].parent {
            Some(p) => work[p].acceleration,
            None => world,
        };
        let w = &mut work[i];
        let c = w.bias_acceleration;
        let a = Vector3::new(ap.x, ap.y + c.x, ap.z + c.y);
        let qdd = (w.u_scalar - w.u.dot(&a)) * w.d_inv;
        ddq[i] = qdd;
        let a = a + w.subspace * qdd;
        w.acceleration = a;
        if lift {
            velocities[i] = axes.lift(&w.velocity, 0.0);
            accelerations[i] = axes.lift(&a, g_normal);
        }
    }
    Ok(())
}

#[cfg(all(test, target_arch = "x86_64", feature = "fast-kernels"))]
mod tests {
    use super::*;
    use crate::kinematics::joint_kinematics;

    /// The AVX2 build gives bit-identical accelerations to the baseline build (no fused
    /// multiply-add, no reordered sums), so results do not depend on the CPU.
    #[test]
    #[cfg(all(target_arch = "x86_64", feature = "fast-kernels"))]
    #[allow(unsafe_code)]
    fn avx2_and_baseline_builds_agree_bit_for_bit() {
        if !std::is_x86_feature_detected!("avx2") {
            return;
        }
        let model = crate::builtin::paper_model();
        let plane = model.hints().plane.clone().expect("the paper model is planar");
        let n = model.dof();
        let mut data = Data::new(&model);
        let mut next = crate::math::test_uniforms(0x2545_F491_4F6C_DD1D_u64);
        for _ in 0..200 {
            let q = DVector::from_fn(n, |_, _| 3.0 * next());
            let v = DVector::from_fn(n, |_, _| 2.0 * next());
            let tau = DVector::from_fn(n, |_, _| 50.0 * next());
            joint_kinematics(&model, &mut data, &q);
            planar_recursion(&model, &plane, &mut data, None, &v, &tau).unwrap();
            let baseline = data.ddq.clone();
            // SAFETY: AVX2 is present (checked above).
            unsafe { planar_recursion_avx2(&model, &plane, &mut data, None, &v, &tau).unwrap() };
            for i in 0..n {
                assert_eq!(baseline[i].to_bits(), data.ddq[i].to_bits(), "q̈[{i}]");
            }
            // The same with the placements computed in the plane.
            planar_recursion(&model, &plane, &mut data, Some(&q), &v, &tau).unwrap();
            let baseline = data.ddq.clone();
            // SAFETY: AVX2 is present (checked above).
            unsafe {
                planar_recursion_avx2(&model, &plane, &mut data, Some(&q), &v, &tau).unwrap()
            };
            for i in 0..n {
                assert_eq!(baseline[i].to_bits(), data.ddq[i].to_bits(), "in-plane q̈[{i}]");
            }
        }
    }
}
