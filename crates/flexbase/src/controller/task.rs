//! Task potentials: the Cartesian coordinates the controller makes compliant, through
//! their potential `V_c` and its gradients (NOTES §8).
//!
//! Each task reads the tool frame's placement and Jacobian from a [`Data`] after
//! [`crate::forward_kinematics`] and [`crate::frame_jacobian`], and fills a
//! [`TaskEvaluation`]: the error `e`, the velocity Jacobian used for damping, the potential
//! `V_c` and its gradient `(∂V_c/∂q)ᵀ` over all DoF (base first, then arm).

use nalgebra::{DMatrix, DVector, Matrix3, UnitQuaternion, Vector3};

use crate::data::Data;

/// The result of evaluating a task potential at one configuration.
#[derive(Clone, Debug)]
pub struct TaskEvaluation {
    /// Task error `e` (r entries; planar: m, m, rad; pose: m, m, m, then 2ε in the target
    /// frame (≈ rotation vector, rad); position: m).
    pub error: DVector<f64>,
    /// Task velocity Jacobian (r×dof): planar rows are `∂e/∂q`; pose rows map q̇ to the
    /// tool twist (linear, angular; world axes); position rows to the linear velocity.
    pub jacobian: DMatrix<f64>,
    /// Potential `V_c` (J).
    pub potential: f64,
    /// Gradient `(∂V_c/∂q)ᵀ` over all DoF (N·m, N): base entries `∂V_c/∂x_b`, then arm.
    pub gradient: DVector<f64>,
    /// The pose task's `η = cos(ϑ/2) ≥ 0`, the scalar part of the relative rotation's unit
    /// quaternion (ϑ the rotation error angle), kept from the rotation itself: rebuilt as
    /// `√(1 − |ε|²)` it loses its relative precision near ϑ = 180°. 1 for other tasks.
    pub orientation_scalar: f64,
}

impl TaskEvaluation {
    /// Buffers for a task of dimension `r` on a model with `dof` DoF.
    pub fn new(r: usize, dof: usize) -> Self {
        Self {
            error: DVector::zeros(r),
            jacobian: DMatrix::zeros(r, dof),
            potential: 0.0,
            gradient: DVector::zeros(dof),
            orientation_scalar: 1.0,
        }
    }
}

/// A task potential `V_c(q; f₀)` on the pose of one frame.
pub trait TaskPotential {
    /// Task dimension r.
    fn dim(&self) -> usize;
    /// Number of target coordinates (planar 3: x, y, angle; pose 7: x, y, z, qw, qx, qy,
    /// qz; position 3).
    fn target_len(&self) -> usize;
    /// Index of the tool frame in the model.
    fn frame(&self) -> usize;
    /// The task's target coordinates of the frame at the placement in `data` (the target
    /// for which the error is zero there).
    fn target_at(&self, data: &Data, out: &mut [f64]);
    /// Evaluates error, Jacobian, potential and gradient at the placement and frame
    /// Jacobian in `data`, for target `target` (task coordinates).
    fn evaluate(&self, data: &Data, target: &[f64], eval: &mut TaskEvaluation) {
        self.evaluate_columns(data, target, eval, eval.gradient.len());
    }
    /// [`TaskPotential::evaluate`] with the Jacobian and gradient only for the first
    /// `columns` DoF (the others are left as they were; [`Data::jacobian`] needs only those
    /// columns). The base estimate needs only the base columns. The potential may be left
    /// stale unless `columns` is the number of DoF.
    fn evaluate_columns(
        &self,
        data: &Data,
        target: &[f64],
        eval: &mut TaskEvaluation,
        columns: usize,
    );
    /// The rate of change of `V_c` due to the target moving alone,
    /// `∂V_c/∂f₀ · ḟ₀` (W), with `target_rate` the time derivative of the target
    /// coordinates. Uses the error stored in `eval` by [`TaskPotential::evaluate`].
    fn target_power(&self, eval: &TaskEvaluation, target: &[f64], target_rate: &[f64]) -> f64;
    /// The target's task velocity `ẋ_d` and acceleration `ẍ_d` (r each, in the units and
    /// axes of the task velocity `J q̇` that the damping acts on) for a target moving with
    /// `target_rate` and `target_acceleration` (the first and second time derivatives of the
    /// target coordinates, `target_len` each). For the feed-forward of a moving target
    /// ([`super::TargetFeedforward`]). The default, for a task whose target coordinates are
    /// its task coordinates (`target_len == dim`: the planar and position tasks), copies
    /// them; otherwise it writes zeros, so a custom task whose target lives on a manifold
    /// must override it. Allocation-free.
    fn target_velocity(
        &self,
        target: &[f64],
        target_rate: &[f64],
        target_acceleration: &[f64],
        velocity: &mut [f64],
        acceleration: &mut [f64],
    ) {
        let _ = target;
        let r = self.dim();
        if self.target_len() == r {
            velocity[..r].copy_from_slice(&target_rate[..r]);
            acceleration[..r].copy_from_slice(&target_acceleration[..r]);
        } else {
            velocity[..r].fill(0.0);
            acceleration[..r].fill(0.0);
        }
    }
    /// The leading `dof`×`dof` block of the Hessian `∂²V_c/∂q²` (N·m/rad², N/m, N/rad),
    /// written to `out` (at least `dof`×`dof`; the rest is left as it was). Reads the
    /// placement and frame Jacobian in `data` and the error in `eval` after
    /// [`TaskPotential::evaluate_columns`] with at least `dof` columns at the same
    /// configuration and `target`. Allocation-free.
    ///
    /// Exact second derivatives from the Jacobian columns `(ℓ_c, ω_c)` (tool-point linear
    /// and angular velocity per unit joint rate): for a ⪯ b (a supports b)
    /// `∂ℓ_b/∂q_a = ω_a × ℓ_b`, `∂ω_b/∂q_a = ω_a × ω_b`, and two DoF that both move the
    /// tool are always so ordered (DoF are numbered parents first). With `V_c = ½eᵀK e`
    /// this is `H = JᵀK J + Σᵢ (K e)ᵢ ∂²eᵢ/∂q²` (NOTES §2, `H_c` for the base block).
    ///
    /// # Panics
    /// If `out` is smaller than `dof`×`dof` (a caller bug).
    fn potential_hessian(
        &self,
        data: &Data,
        target: &[f64],
        eval: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    );
    /// Cartesian damping `D_d` (r×r) acting on the task velocity `J q̇`.
    fn damping(&self) -> &DMatrix<f64>;
    /// Whether `target` is a valid target (finite; unit quaternion for poses).
    fn target_is_valid(&self, target: &[f64]) -> bool {
        target.len() == self.target_len() && target.iter().all(|v| v.is_finite())
    }
    /// The stiffness `K_d` (r×r) when the potential is the quadratic `½eᵀK_d e`: the
    /// controller then checks it positive definite. `None` (the default) for other
    /// potentials, whose convexity is the implementer's to ensure.
    fn stiffness(&self) -> Option<DMatrix<f64>> {
        None
    }
}

/// The paper's planar task: two position coordinates of the tool in a plane and its
/// rotation angle about the plane's normal (r = 3).
///
/// With orthonormal in-plane axes `u`, `w` (world) and normal `n = u × w`:
/// `f = (uᵀp, wᵀp, φ)`, `φ = atan2(wᵀr, uᵀr)`, `r = R·a` the tool's in-plane reference
/// axis `a`. The angle error is the angle of the relative rotation, wrapped into
/// `(c − π, c + π]` about the centre `c` = [`PlanarPoseTask::angle_center`]: with `c = 0`
/// it is `atan2(sin(φ−φ₀), cos(φ−φ₀))`. The [`super::Controller`] moves `c` to the last
/// cycle's error once that exceeds π/2, so the error follows the winding: continuous
/// through ±π (no torque jump of 2πK_φ there), at the price that a target turned by a
/// whole turn is unwound, not ignored. Stiffness `K_d` and damping `D_d` act on
/// `(uᵀp, wᵀp, φ)`: N/m, N/m, N·m/rad and N·s/m, N·s/m, N·m·s/rad.
#[derive(Clone, Debug)]
pub struct PlanarPoseTask {
    /// Tool frame index.
    pub frame: usize,
    /// First in-plane axis u (world, unit).
    pub axis_u: Vector3<f64>,
    /// Second in-plane axis w (world, unit, orthogonal to u).
    pub axis_w: Vector3<f64>,
    /// The tool's in-plane reference axis in the tool frame (unit).
    pub tool_axis: Vector3<f64>,
    /// Stiffness K_d (3×3, SPD).
    pub stiffness: DMatrix<f64>,
    /// Damping D_d (3×3, SPD).
    pub damping: DMatrix<f64>,
    /// The centre `c` (rad) of the interval `(c − π, c + π]` the angle error is wrapped
    /// into; 0 for a new task (the controller keeps it, see above).
    pub angle_center: f64,
}

/// `d` wrapped into `(c − π, c + π]`: with `c = 0` into (−π, π].
#[inline(always)]
pub(crate) fn wrap_angle_about(d: f64, c: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let d = d - c;
    let mut wrapped = d - tau * (d / tau).round();
    if wrapped <= -std::f64::consts::PI {
        wrapped += tau;
    }
    wrapped + c
}

/// For `V_c = ½ eᵀKe`: the potential (only on a full evaluation, `columns` = all DoF) and
/// the gradient `JᵀKe` over the first `columns` DoF.
fn quadratic_potential_and_gradient(k: &DMatrix<f64>, eval: &mut TaskEvaluation, columns: usize) {
    let ke = gradient_from(k, eval, columns);
    if columns == eval.gradient.len() {
        // ½ eᵀ(Ke) with the Ke the gradient used.
        let e = eval.error.as_slice();
        let mut s = 0.0;
        for (ei, kei) in e.iter().zip(&ke) {
            s += ei * kei;
        }
        eval.potential = 0.5 * s;
    }
}

/// `∂V_c/∂f₀ · ḟ₀ = −ḟ₀ᵀ K e` for `V_c = ½ eᵀKe`, `e = f − f₀`.
fn quadratic_target_power(k: &DMatrix<f64>, e: &DVector<f64>, rate: &[f64]) -> f64 {
    let mut p = 0.0;
    for i in 0..e.len() {
        for j in 0..e.len() {
            p -= rate[i] * k[(i, j)] * e[j];
        }
    }
    p
}

/// The linear (rows 0–2) and angular (rows 3–5) parts of Jacobian column `c`.
#[inline]
fn jacobian_column(data: &Data, c: usize) -> (Vector3<f64>, Vector3<f64>) {
    let col = &data.jacobian.as_slice()[6 * c..6 * c + 6];
    (Vector3::new(col[0], col[1], col[2]), Vector3::new(col[3], col[4], col[5]))
}

/// `m v` for a 3×3 `m`, written out (nalgebra's generic product costs ~3× here).
#[inline]
fn mul3(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let a = m.as_slice();
    Vector3::new(
        a[0] * v.x + a[3] * v.y + a[6] * v.z,
        a[1] * v.x + a[4] * v.y + a[7] * v.z,
        a[2] * v.x + a[5] * v.y + a[8] * v.z,
    )
}

/// `a b` for 3×3 matrices, written out (the generic product's loops are not unrolled).
#[inline]
fn mul3x3(a: &Matrix3<f64>, b: &Matrix3<f64>) -> Matrix3<f64> {
    let (a, b) = (a.as_slice(), b.as_slice());
    let mut c = [0.0; 9];
    for (j, cj) in c.chunks_exact_mut(3).enumerate() {
        let (b0, b1, b2) = (b[3 * j], b[3 * j + 1], b[3 * j + 2]);
        cj[0] = a[0] * b0 + a[3] * b1 + a[6] * b2;
        cj[1] = a[1] * b0 + a[4] * b1 + a[7] * b2;
        cj[2] = a[2] * b0 + a[5] * b1 + a[8] * b2;
    }
    Matrix3::from_column_slice(&c)
}

/// Column b of a task Hessian written as `H[a, b] = ℓ_a·y_lin + ω_a·y_ang` for a ≤ b
/// (every task's second derivatives are linear in the Jacobian column of the ancestor
/// a), mirrored into row b. On raw column-major slices (checked indexing triples the cost).
fn fill_hessian_column(
    data: &Data,
    b: usize,
    y_lin: &Vector3<f64>,
    y_ang: &Vector3<f64>,
    out: &mut DMatrix<f64>,
) {
    let rows = out.nrows();
    let (y0, y1, y2, y3, y4, y5) = (y_lin.x, y_lin.y, y_lin.z, y_ang.x, y_ang.y, y_ang.z);
    let out = out.as_mut_slice();
    let jac = data.jacobian.as_slice()[..6 * (b + 1)].chunks_exact(6);
    for (h, col) in out[rows * b..rows * b + b + 1].iter_mut().zip(jac) {
        *h = col[0] * y0 + col[1] * y1 + col[2] * y2 + col[3] * y3 + col[4] * y4 + col[5] * y5;
    }
    // The mirror into row b (strided).
    for a in 0..b {
        out[b + rows * a] = out[a + rows * b];
    }
}

#[track_caller]
fn check_hessian_size(out: &DMatrix<f64>, dof: usize) {
    assert!(out.nrows() >= dof && out.ncols() >= dof, "out is smaller than {dof}×{dof}");
}

/// `gradient = Jᵀ K e` for the first `columns` DoF, without allocation. On raw
/// column-major slices: nalgebra's checked `(i, j)` indexing doubles the cost here.
fn gradient_from(k: &DMatrix<f64>, eval: &mut TaskEvaluation, columns: usize) -> [f64; 6] {
    let r = eval.error.len();
    let (k, e) = (&k.as_slice()[..r * r], &eval.error.as_slice()[..r]);
    let mut ke = [0.0; 6];
    for j in 0..r {
        let (col, ej) = (&k[j * r..j * r + r], e[j]);
        for i in 0..r {
            ke[i] += col[i] * ej;
        }
    }
    let jac = &eval.jacobian.as_slice()[..r * columns];
    let gradient = &mut eval.gradient.as_mut_slice()[..columns];
    for c in 0..columns {
        let col = &jac[c * r..c * r + r];
        let mut s = 0.0;
        for i in 0..r {
            s += col[i] * ke[i];
        }
        gradient[c] = s;
    }
    ke
}

impl TaskPotential for PlanarPoseTask {
    fn dim(&self) -> usize {
        3
    }
    fn target_len(&self) -> usize {
        3
    }
    fn frame(&self) -> usize {
        self.frame
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        let p = data.frame_positions[self.frame];
        let r = data.frame_rotations[self.frame] * self.tool_axis;
        out[0] = self.axis_u.dot(&p);
        out[1] = self.axis_w.dot(&p);
        out[2] = crate::math::atan2(self.axis_w.dot(&r), self.axis_u.dot(&r));
    }
    fn evaluate_columns(
        &self,
        data: &Data,
        target: &[f64],
        eval: &mut TaskEvaluation,
        columns: usize,
    ) {
        let p = data.frame_positions[self.frame];
        let r = data.frame_rotations[self.frame] * self.tool_axis;
        let (a, b) = (self.axis_u.dot(&r), self.axis_w.dot(&r));
        // The relative rotation angle from the target direction to (a, b), in (c − π, c + π]:
        // with c = 0 the same as atan2(sin(φ − φ₀), cos(φ − φ₀)) without a sin/cos per pass.
        let angle = wrap_angle_about(crate::math::atan2(b, a) - target[2], self.angle_center);
        eval.error[0] = self.axis_u.dot(&p) - target[0];
        eval.error[1] = self.axis_w.dot(&p) - target[1];
        eval.error[2] = angle;
        // dφ/dt = ωᵀ (r × (a w − b u)) / (a² + b²): exact for any motion.
        let d = r.cross(&(self.axis_w * a - self.axis_u * b)) / (a * a + b * b);
        let jac = &data.jacobian;
        for c in 0..columns {
            let col = jac.fixed_view::<6, 1>(0, c);
            let lin = col.fixed_rows::<3>(0);
            let ang = col.fixed_rows::<3>(3);
            eval.jacobian[(0, c)] = self.axis_u.dot(&lin);
            eval.jacobian[(1, c)] = self.axis_w.dot(&lin);
            eval.jacobian[(2, c)] = d.dot(&ang);
        }
        quadratic_potential_and_gradient(&self.stiffness, eval, columns);
    }
    fn potential_hessian(
        &self,
        data: &Data,
        _target: &[f64],
        eval: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        check_hessian_size(out, dof);
        let k = Matrix3::from_column_slice(&self.stiffness.as_slice()[..9]);
        let ke = mul3(&k, &Vector3::new(eval.error[0], eval.error[1], eval.error[2]));
        let (u, w) = (&self.axis_u, &self.axis_w);
        // The world force on the tool point of the two position rows.
        let force = u * ke[0] + w * ke[1];
        // φ = atan2(β, α) of the tool axis r = R a, (α, β) = (uᵀr, wᵀr): its gradient
        // g_r = ∂φ/∂r and second derivatives in (α, β); ∂φ/∂q_c = ω_c·(r × g_r).
        let r = data.frame_rotations[self.frame] * self.tool_axis;
        let (alpha, beta) = (u.dot(&r), w.dot(&r));
        let rho2 = alpha * alpha + beta * beta;
        let g_r = (w * alpha - u * beta) / rho2;
        let d = r.cross(&g_r);
        let phi_aa = 2.0 * alpha * beta / (rho2 * rho2);
        let phi_ab = (beta * beta - alpha * alpha) / (rho2 * rho2);
        // (α_a, β_a) = ω_a·(r × u, r × w): the in-plane rates of r.
        let (r_u, r_w) = (r.cross(u), r.cross(w));
        let jac = &eval.jacobian;
        for b in 0..dof {
            let (lin_b, ang_b) = jacobian_column(data, b);
            let kj_b = mul3(&k, &Vector3::new(jac[(0, b)], jac[(1, b)], jac[(2, b)]));
            let s_b = ang_b.cross(&r);
            let (alpha_b, beta_b) = (u.dot(&s_b), w.dot(&s_b));
            // JᵀKJ: ∂e/∂q_a = (uᵀℓ_a, wᵀℓ_a, dᵀω_a). Position: ∂²p/∂q_a∂q_b = ω_a × ℓ_b.
            // Angle: ∂²r/∂q_a∂q_b = ω_a × (ω_b × r).
            let y_lin = u * kj_b[0] + w * kj_b[1];
            let angle = r_u * (phi_aa * alpha_b + phi_ab * beta_b)
                + r_w * (phi_ab * alpha_b - phi_aa * beta_b)
                + s_b.cross(&g_r);
            let y_ang = d * kj_b[2] + lin_b.cross(&force) + angle * ke[2];
            fill_hessian_column(data, b, &y_lin, &y_ang, out);
        }
    }
    fn target_power(&self, eval: &TaskEvaluation, _target: &[f64], rate: &[f64]) -> f64 {
        // V_c = ½ eᵀKe with ∂e/∂f₀ = −1 (the angle error's derivative too).
        quadratic_target_power(&self.stiffness, &eval.error, rate)
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// Position of the tool frame origin only (r = 3), for redundant use. Stiffness (N/m) and
/// damping (N·s/m) act in world axes.
#[derive(Clone, Debug)]
pub struct PositionTask {
    /// Tool frame index.
    pub frame: usize,
    /// Stiffness K_d (3×3, SPD, world axes).
    pub stiffness: DMatrix<f64>,
    /// Damping D_d (3×3, SPD, world axes).
    pub damping: DMatrix<f64>,
}

impl TaskPotential for PositionTask {
    fn dim(&self) -> usize {
        3
    }
    fn target_len(&self) -> usize {
        3
    }
    fn frame(&self) -> usize {
        self.frame
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        let p = data.frame_positions[self.frame];
        out[..3].copy_from_slice(p.as_slice());
    }
    fn evaluate_columns(
        &self,
        data: &Data,
        target: &[f64],
        eval: &mut TaskEvaluation,
        columns: usize,
    ) {
        let p = data.frame_positions[self.frame];
        for i in 0..3 {
            eval.error[i] = p[i] - target[i];
            for c in 0..columns {
                eval.jacobian[(i, c)] = data.jacobian[(i, c)];
            }
        }
        quadratic_potential_and_gradient(&self.stiffness, eval, columns);
    }
    fn potential_hessian(
        &self,
        data: &Data,
        _target: &[f64],
        eval: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        check_hessian_size(out, dof);
        let k = Matrix3::from_column_slice(&self.stiffness.as_slice()[..9]);
        let force = mul3(&k, &Vector3::new(eval.error[0], eval.error[1], eval.error[2]));
        for b in 0..dof {
            // ℓ_aᵀKℓ_b + (Ke)·(ω_a × ℓ_b).
            let (lin_b, _) = jacobian_column(data, b);
            fill_hessian_column(data, b, &mul3(&k, &lin_b), &lin_b.cross(&force), out);
        }
    }
    fn target_power(&self, eval: &TaskEvaluation, _target: &[f64], rate: &[f64]) -> f64 {
        quadratic_target_power(&self.stiffness, &eval.error, rate)
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// Full spatial pose (r = 6) with the unit-quaternion potential
/// `V_c = ½ Δpᵀ K_t Δp + 2 εᵀ K_o ε`.
///
/// `Δp = p − p₀` in world axes, and `(η, ε)` the unit quaternion of the relative rotation
/// `R₀ᵀR` (tool relative to target, in target-frame axes). The potential is smooth on
/// SO(3), invariant under `(η, ε) → (−η, −ε)`, equals `½ϑᵀK_oϑ` for small angles and is
/// bounded. `K_t` (N/m) acts in world axes, `K_o` (N·m/rad) in the target frame's axes;
/// the 6×6 damping `D_d` (N·s/m, N·m·s/rad) acts on the tool twist (linear velocity,
/// angular velocity) in world axes.
#[derive(Clone, Debug)]
pub struct SpatialPoseTask {
    /// Tool frame index.
    pub frame: usize,
    /// Translational stiffness K_t (3×3, SPD, world axes; N/m).
    pub translational_stiffness: Matrix3<f64>,
    /// Rotational stiffness K_o (3×3, SPD, target-frame axes; N·m/rad).
    pub rotational_stiffness: Matrix3<f64>,
    /// Damping D_d (6×6, SPD, on the world-aligned tool twist).
    pub damping: DMatrix<f64>,
}

impl SpatialPoseTask {
    fn target_rotation(target: &[f64]) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            target[3], target[4], target[5], target[6],
        ))
    }
    /// The world moment `m` with `V̇_o = ωᵀm` for tool angular velocity ω (world).
    fn orientation_moment(&self, eval: &TaskEvaluation, r0: &UnitQuaternion<f64>) -> Vector3<f64> {
        let eps = Vector3::new(eval.error[3], eval.error[4], eval.error[5]) * 0.5;
        let eta = self.last_eta(eval);
        let k_eps = self.rotational_stiffness * eps;
        let m_target = (k_eps * eta + eps.cross(&k_eps)) * 2.0;
        r0 * m_target
    }
    fn last_eta(&self, eval: &TaskEvaluation) -> f64 {
        // Kept by `evaluate` (η ≥ 0): rebuilt from |ε| it would lose precision near 180°.
        eval.orientation_scalar
    }
}

impl TaskPotential for SpatialPoseTask {
    fn dim(&self) -> usize {
        6
    }
    fn target_len(&self) -> usize {
        7
    }
    fn frame(&self) -> usize {
        self.frame
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        let iso = data.frame_placement(self.frame);
        out[..3].copy_from_slice(iso.translation.vector.as_slice());
        let q = iso.rotation.into_inner();
        out[3] = q.w;
        out[4] = q.i;
        out[5] = q.j;
        out[6] = q.k;
    }
    fn target_is_valid(&self, target: &[f64]) -> bool {
        target.len() == 7
            && target.iter().all(|v| v.is_finite())
            && (target[3..].iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs() < 1e-6
    }
    fn evaluate_columns(
        &self,
        data: &Data,
        target: &[f64],
        eval: &mut TaskEvaluation,
        columns: usize,
    ) {
        let p = data.frame_positions[self.frame];
        let dp = p - Vector3::new(target[0], target[1], target[2]);
        let r0 = Self::target_rotation(target);
        let rel = r0.to_rotation_matrix().matrix().transpose() * data.frame_rotations[self.frame];
        // Closed form (Shepperd): `rel` is a product of rotation matrices, orthonormal to
        // rounding; nalgebra's `from_matrix` would re-orthonormalise iteratively (~30 % of
        // a 6+7 control step).
        let rot = nalgebra::Rotation3::from_matrix_unchecked(rel);
        let mut q = UnitQuaternion::from_rotation_matrix(&rot).into_inner();
        // Sign-invariant potential: pick η ≥ 0 so that (η, ε) is reproducible.
        if q.w < 0.0 {
            q = -q;
        }
        let eps = Vector3::new(q.i, q.j, q.k);
        for i in 0..3 {
            eval.error[i] = dp[i];
            eval.error[3 + i] = 2.0 * eps[i];
        }
        eval.orientation_scalar = q.w;
        let jac = &data.jacobian;
        for c in 0..columns {
            for i in 0..6 {
                eval.jacobian[(i, c)] = jac[(i, c)];
            }
        }
        let kt_dp = self.translational_stiffness * dp;
        eval.potential = 0.5 * dp.dot(&kt_dp) + 2.0 * eps.dot(&(self.rotational_stiffness * eps));
        let m = self.orientation_moment(eval, &r0);
        for c in 0..columns {
            let col = jac.fixed_view::<6, 1>(0, c);
            eval.gradient[c] = col.fixed_rows::<3>(0).dot(&kt_dp) + col.fixed_rows::<3>(3).dot(&m);
        }
    }
    fn potential_hessian(
        &self,
        data: &Data,
        target: &[f64],
        eval: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        check_hessian_size(out, dof);
        let kt = &self.translational_stiffness;
        let kt_dp = mul3(kt, &Vector3::new(eval.error[0], eval.error[1], eval.error[2]));
        let r0 = Self::target_rotation(target);
        let moment = self.orientation_moment(eval, &r0);
        // The moment's rate along a tool rotation ω (world): ṁ = W ω with
        // W = R₀ Ω R₀ᵀ, Ω = −Kε εᵀ + (ηK − [Kε]ₓ + [ε]ₓK)(ηI − [ε]ₓ), from ε̇ = ½(ηI − [ε]ₓ)ω₀
        // and η̇ = −½εᵀω₀ (ω₀ = R₀ᵀω, the relative rotation's angular velocity). The loop
        // needs Wᵀ = R₀ΩᵀR₀ᵀ, Ωᵀ = −ε(Kε)ᵀ + (ηI + [ε]ₓ)(ηK + [Kε]ₓ − K[ε]ₓ) (K = Kᵀ).
        let eps = Vector3::new(eval.error[3], eval.error[4], eval.error[5]) * 0.5;
        let eta = self.last_eta(eval);
        let ko = &self.rotational_stiffness;
        let k_eps = mul3(ko, &eps);
        let eps_x = eps.cross_matrix();
        let a_transpose = ko * eta + k_eps.cross_matrix() - mul3x3(ko, &eps_x);
        let omega_transpose =
            mul3x3(&(Matrix3::identity() * eta + eps_x), &a_transpose) - eps * k_eps.transpose();
        let r0m = r0.to_rotation_matrix().into_inner();
        let w_transpose = mul3x3(&mul3x3(&r0m, &omega_transpose), &r0m.transpose());
        for b in 0..dof {
            // ℓ_aᵀK_tℓ_b + (K_tΔp)·(ω_a × ℓ_b) + ω_bᵀWω_a + m·(ω_a × ω_b).
            let (lin_b, ang_b) = jacobian_column(data, b);
            let y_ang = lin_b.cross(&kt_dp) + mul3(&w_transpose, &ang_b) + ang_b.cross(&moment);
            fill_hessian_column(data, b, &mul3(kt, &lin_b), &y_ang, out);
        }
    }
    fn target_power(&self, eval: &TaskEvaluation, target: &[f64], rate: &[f64]) -> f64 {
        let dp = Vector3::new(eval.error[0], eval.error[1], eval.error[2]);
        let trans =
            -Vector3::new(rate[0], rate[1], rate[2]).dot(&(self.translational_stiffness * dp));
        // Target angular velocity (world): ω₀ = 2 vec(q̇₀ ⊗ q₀*). A target rotating at ω₀
        // changes R₀ᵀR as the tool rotating at −ω₀ would.
        let q0 = nalgebra::Quaternion::new(target[3], target[4], target[5], target[6]);
        let dq0 = nalgebra::Quaternion::new(rate[3], rate[4], rate[5], rate[6]);
        let w0 = (dq0 * q0.conjugate()).vector() * 2.0;
        let r0 = Self::target_rotation(target);
        trans - Vector3::new(w0[0], w0[1], w0[2]).dot(&self.orientation_moment(eval, &r0))
    }
    fn target_velocity(
        &self,
        target: &[f64],
        rate: &[f64],
        accel: &[f64],
        velocity: &mut [f64],
        acceleration: &mut [f64],
    ) {
        // The tool twist the damping acts on: linear velocity, then the world angular
        // velocity ω₀ = 2 vec(q̇₀ ⊗ q₀*), and ω̇₀ = 2 vec(q̈₀ ⊗ q₀* + q̇₀ ⊗ q̇₀*) (unit q₀).
        let q0 = nalgebra::Quaternion::new(target[3], target[4], target[5], target[6]);
        let dq0 = nalgebra::Quaternion::new(rate[3], rate[4], rate[5], rate[6]);
        let ddq0 = nalgebra::Quaternion::new(accel[3], accel[4], accel[5], accel[6]);
        let w0 = (dq0 * q0.conjugate()).vector() * 2.0;
        let dw0 = (ddq0 * q0.conjugate() + dq0 * dq0.conjugate()).vector() * 2.0;
        for i in 0..3 {
            velocity[i] = rate[i];
            velocity[3 + i] = w0[i];
            acceleration[i] = accel[i];
            acceleration[3 + i] = dw0[i];
        }
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
}

/// The task potential a [`super::Controller`] makes compliant: one of the built-in ones,
/// or a user's own ([`Task::Custom`]).
#[derive(Clone, Debug)]
#[non_exhaustive]
pub enum Task {
    /// The paper's planar pose task.
    Planar(PlanarPoseTask),
    /// Full spatial pose.
    Pose(SpatialPoseTask),
    /// Position only.
    Position(PositionTask),
    /// A user-defined potential ([`CustomTask`]).
    Custom(CustomTask),
}

/// A user-defined task potential: any [`TaskPotential`] (a built-in [`Task`] too, which
/// is how `examples/control_calls.rs` measures the indirection) of dimension 1 to
/// [`super::MAX_TASK_DIM`] with at most [`MAX_TARGET_LEN`] target coordinates, shared by the
/// controller's clones (it is evaluated through `&self`).
///
/// **Contract** (what the built-in tasks do too): [`TaskPotential::evaluate_columns`] and
/// [`TaskPotential::potential_hessian`] read only the placement of the task frame
/// ([`Data::frame_placement`] of [`TaskPotential::frame`], or [`Data::frame_rotations`] and
/// [`Data::frame_positions`] at that index) and the first `columns` columns of
/// [`Data::jacobian`] (the frame's world-aligned Jacobian, linear rows first); `dim`,
/// `target_len`, `frame` and `damping` are constant (read once, in [`CustomTask::new`]); the rigid-arm shortcut
/// ([`super::BasePass::RigidArm3d`]) updates exactly those, and leaves the arm's own
/// placements stale within a cycle. `V_c` must be a potential (its gradient is what the
/// law commands) with a positive definite Hessian at the target for the stability results
/// to hold; `damping` must be symmetric positive definite (checked). The shadow check
/// ([`super::Controller::enable_shadow_check`]) verifies the contract on a run.
///
/// The cost: one indirect call per evaluation, against the built-ins' direct ones
/// (measured in `benches/control.rs`, the header's custom-task rows).
#[derive(Clone)]
pub struct CustomTask {
    potential: std::sync::Arc<dyn TaskPotential + Send + Sync>,
    name: &'static str,
    /// `dim`, `target_len`, `frame` and `damping`, read once in [`CustomTask::new`]: the
    /// controller sizes its buffers by them, so a potential whose answers changed later
    /// cannot make a step index past them.
    dim: usize,
    target_len: usize,
    frame: usize,
    damping: DMatrix<f64>,
}

/// A shared potential is a potential (so an `Arc` the caller keeps, e.g. to change the
/// potential's interior state between steps, can be given to [`CustomTask::new`]).
impl<T: TaskPotential + ?Sized> TaskPotential for std::sync::Arc<T> {
    fn dim(&self) -> usize {
        (**self).dim()
    }
    fn target_len(&self) -> usize {
        (**self).target_len()
    }
    fn frame(&self) -> usize {
        (**self).frame()
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        (**self).target_at(data, out)
    }
    fn evaluate(&self, data: &Data, target: &[f64], eval: &mut TaskEvaluation) {
        (**self).evaluate(data, target, eval)
    }
    fn evaluate_columns(&self, d: &Data, t: &[f64], e: &mut TaskEvaluation, columns: usize) {
        (**self).evaluate_columns(d, t, e, columns)
    }
    fn target_power(&self, eval: &TaskEvaluation, target: &[f64], rate: &[f64]) -> f64 {
        (**self).target_power(eval, target, rate)
    }
    fn target_velocity(&self, t: &[f64], r: &[f64], a: &[f64], v: &mut [f64], dv: &mut [f64]) {
        (**self).target_velocity(t, r, a, v, dv)
    }
    fn potential_hessian(
        &self,
        data: &Data,
        target: &[f64],
        eval: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        (**self).potential_hessian(data, target, eval, dof, out)
    }
    fn damping(&self) -> &DMatrix<f64> {
        (**self).damping()
    }
    fn target_is_valid(&self, target: &[f64]) -> bool {
        (**self).target_is_valid(target)
    }
    fn stiffness(&self) -> Option<DMatrix<f64>> {
        (**self).stiffness()
    }
}

/// The most target coordinates a task may have (a pose's 7, with one to spare).
pub const MAX_TARGET_LEN: usize = 8;

impl CustomTask {
    /// Wraps `potential`; `name` names it in reports and errors (e.g. `"line"`).
    ///
    /// Its [`TaskPotential::dim`], [`TaskPotential::target_len`], [`TaskPotential::frame`]
    /// and [`TaskPotential::damping`] are read here, once, and used from then on.
    pub fn new(name: &'static str, potential: impl TaskPotential + Send + Sync + 'static) -> Self {
        let (dim, target_len, frame) = (potential.dim(), potential.target_len(), potential.frame());
        let damping = potential.damping().clone();
        Self { potential: std::sync::Arc::new(potential), name, dim, target_len, frame, damping }
    }

    /// The name given to [`CustomTask::new`].
    pub fn name(&self) -> &'static str {
        self.name
    }
}

impl CustomTask {
    /// After the user's evaluation: buffers of another size than the controller gave it
    /// (a broken contract) are replaced by ones of the right size full of NaN, so the step
    /// reports [`super::ControlError::NonFiniteOutput`] and the fault policy commands,
    /// instead of an out-of-bounds panic later (this allocates, on that error only).
    #[cold]
    fn repair(shape: (usize, usize), eval: &mut TaskEvaluation) {
        let (r, dof) = shape;
        *eval = TaskEvaluation::new(r, dof);
        eval.error.fill(f64::NAN);
        eval.jacobian.fill(f64::NAN);
        eval.gradient.fill(f64::NAN);
        eval.potential = f64::NAN;
    }

    #[inline]
    fn check_shape(&self, shape: (usize, usize), eval: &mut TaskEvaluation) {
        let (r, dof) = shape;
        let kept = eval.error.len() == r
            && eval.gradient.len() == dof
            && eval.jacobian.nrows() == r
            && eval.jacobian.ncols() == dof;
        if !kept {
            Self::repair(shape, eval);
        }
    }
}

impl std::fmt::Debug for CustomTask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CustomTask")
            .field("name", &self.name)
            .field("dim", &self.dim)
            .field("frame", &self.frame)
            .finish_non_exhaustive()
    }
}

impl Task {
    #[inline]
    fn inner(&self) -> &dyn TaskPotential {
        match self {
            Task::Planar(t) => t,
            Task::Pose(t) => t,
            Task::Position(t) => t,
            Task::Custom(t) => &*t.potential,
        }
    }
    /// Short name: `planar`, `pose`, `position`, or the custom task's name.
    pub fn kind_name(&self) -> &'static str {
        match self {
            Task::Planar(_) => "planar",
            Task::Pose(_) => "pose",
            Task::Position(_) => "position",
            Task::Custom(t) => t.name,
        }
    }
    /// The stiffness as an r×r matrix (pose: block-diagonal K_t, K_o; a custom task: its
    /// [`TaskPotential::stiffness`], or zeros when it has none).
    pub fn stiffness_matrix(&self) -> DMatrix<f64> {
        match self {
            Task::Planar(t) => t.stiffness.clone(),
            Task::Position(t) => t.stiffness.clone(),
            Task::Pose(t) => {
                let mut k = DMatrix::zeros(6, 6);
                k.view_mut((0, 0), (3, 3)).copy_from(&t.translational_stiffness);
                k.view_mut((3, 3), (3, 3)).copy_from(&t.rotational_stiffness);
                k
            }
            Task::Custom(t) => {
                let r = t.dim;
                t.potential.stiffness().unwrap_or_else(|| DMatrix::zeros(r, r))
            }
        }
    }
}

impl TaskPotential for Task {
    // One match each (these are read several times per step): the built-ins' constants,
    // a custom task's values read at its construction.
    #[inline]
    fn dim(&self) -> usize {
        match self {
            Task::Planar(t) => t.dim(),
            Task::Pose(t) => t.dim(),
            Task::Position(t) => t.dim(),
            Task::Custom(t) => t.dim,
        }
    }
    #[inline]
    fn target_len(&self) -> usize {
        match self {
            Task::Planar(t) => t.target_len(),
            Task::Pose(t) => t.target_len(),
            Task::Position(t) => t.target_len(),
            Task::Custom(t) => t.target_len,
        }
    }
    #[inline]
    fn frame(&self) -> usize {
        match self {
            Task::Planar(t) => t.frame,
            Task::Pose(t) => t.frame,
            Task::Position(t) => t.frame,
            Task::Custom(t) => t.frame,
        }
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        self.inner().target_at(data, out)
    }
    fn evaluate_columns(
        &self,
        data: &Data,
        target: &[f64],
        eval: &mut TaskEvaluation,
        columns: usize,
    ) {
        if let Task::Custom(t) = self {
            let shape = (eval.error.len(), eval.gradient.len());
            t.potential.evaluate_columns(data, target, eval, columns);
            t.check_shape(shape, eval);
            return;
        }
        self.inner().evaluate_columns(data, target, eval, columns)
    }
    fn potential_hessian(
        &self,
        data: &Data,
        target: &[f64],
        eval: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        if let Task::Custom(t) = self {
            // A resized `out` (a broken contract) becomes NaN of the right size: Newton
            // then falls back to the fixed point (`NewtonFallback::NonFinite`).
            let shape = out.shape();
            t.potential.potential_hessian(data, target, eval, dof, out);
            if out.shape() != shape {
                *out = DMatrix::from_element(shape.0, shape.1, f64::NAN);
            }
            return;
        }
        self.inner().potential_hessian(data, target, eval, dof, out)
    }
    fn target_power(&self, eval: &TaskEvaluation, target: &[f64], rate: &[f64]) -> f64 {
        self.inner().target_power(eval, target, rate)
    }
    fn target_velocity(&self, t: &[f64], r: &[f64], a: &[f64], v: &mut [f64], dv: &mut [f64]) {
        self.inner().target_velocity(t, r, a, v, dv)
    }
    fn damping(&self) -> &DMatrix<f64> {
        match self {
            Task::Custom(t) => &t.damping,
            _ => self.inner().damping(),
        }
    }
    fn target_is_valid(&self, target: &[f64]) -> bool {
        self.inner().target_is_valid(target)
    }
    fn stiffness(&self) -> Option<DMatrix<f64>> {
        match self {
            Task::Custom(t) => t.potential.stiffness(),
            _ => Some(self.stiffness_matrix()),
        }
    }
}
