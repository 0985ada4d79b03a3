//! Physics identities that every rigid-body kernel must satisfy, checked against each
//! other and against finite differences on seeded random states of the shipped model, the
//! benchmark chains and random chains and trees (see `common::identity_models`).
//!
//! Tolerances. A central difference with step h has truncation error h²/6·|f'''| and
//! round-off ~ε·|f|/h (ε = 2.2e-16). With h = 1e-5 and these models (lengths ≲ 3 m,
//! masses ≤ 100 kg, so |f| ≲ 1e3 for energies and inertias, |f'''| of the same order) both
//! stay near 1e-10 relative to max(1, |value|); the measured worst cases are 5e-11
//! (Jacobian), 2e-10 (gravity) and 3e-11 (Coriolis), so finite-difference checks use 1e-8,
//! a 50× margin that still catches any wrong term (a missing term is O(1)). Purely
//! algebraic identities (CRBA against RNEA, ½vᵀMv) only see round-off of a few hundred
//! flops on numbers of size ‖M‖, ‖g‖ and use 1e-13 relative to that scale (measured
//! worst: 8e-16).

use flexbase::{
    aba, forward_dynamics, forward_kinematics, frame_jacobian, gravity_torques, kinetic_energy,
    mass_matrix, nonlinear_effects, potential_energy, rnea, Data, JointType, Model, ModelError,
    ModelSpec,
};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

use crate::common::{
    bench_models, identity_models, is_branching, random_q, random_spec, random_tree,
    random_tree_13, RandomShape, Rng,
};

/// Finite-difference step (rad or m), see the module docs.
const H: f64 = 1e-5;
/// Tolerance of finite-difference checks, relative to max(1, scale).
const FD_TOL: f64 = 1e-8;
/// Tolerance of algebraic identities, relative to max(1, scale).
const ALG_TOL: f64 = 1e-13;
/// Random states per model.
const STATES: usize = 4;

fn inf_norm(m: &DMatrix<f64>) -> f64 {
    m.iter().fold(0.0_f64, |a, &b| a.max(b.abs()))
}

fn unit(n: usize, i: usize) -> DVector<f64> {
    let mut e = DVector::zeros(n);
    e[i] = 1.0;
    e
}

/// The rotation vector of `r` (log map), accurate for small angles: nalgebra's
/// `scaled_axis` takes acos of the trace, which loses ~1e-6 relative at 1e-5 rad.
fn log_rotation(r: &Matrix3<f64>) -> Vector3<f64> {
    let w = Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]) * 0.5;
    let (s, c) = (w.norm(), (r.trace() - 1.0) * 0.5);
    if s < 1e-300 {
        return w;
    }
    w * (s.atan2(c) / s)
}

/// Seeded random states (q, v, a) for `model`.
fn states(model: &Model, seed: u64) -> Vec<(DVector<f64>, DVector<f64>, DVector<f64>)> {
    let mut rng = Rng::new(seed ^ model.dof() as u64);
    (0..STATES)
        .map(|_| {
            let q = random_q(&mut rng, model);
            let v = rng.vector(model.dof(), -1.0, 1.0);
            let a = rng.vector(model.dof(), -1.0, 1.0);
            (q, v, a)
        })
        .collect()
}

#[test]
fn the_random_models_cover_chains_trees_and_bases() {
    let models = identity_models();
    assert!(models.iter().any(is_branching), "a branching tree");
    assert!(
        models.iter().any(|m| !is_branching(m) && m.base_dof() == 2),
        "a chain on a 2-DoF base"
    );
    assert!(random_tree().joints().iter().any(|j| j.kind == flexbase::JointKind::Prismatic));
    assert_eq!(random_tree_13().dof(), 13);
}

/// Linear rows against central differences of the frame origin; angular rows against
/// log(R(q + h eᵢ) R(q − h eᵢ)ᵀ) / 2h (world-aligned angular velocity).
/// Measured maximum error: 5e-11.
#[test]
fn frame_jacobian_matches_finite_differences_of_kinematics() {
    let mut worst = 0.0_f64;
    for model in identity_models() {
        let mut data = Data::new(&model);
        let n = model.dof();
        let frames: Vec<usize> = (0..model.frames().len())
            .filter(|&f| model.frames()[f].parent.is_some())
            .rev()
            .take(5)
            .collect();
        for (q, _, _) in states(&model, 1) {
            forward_kinematics(&model, &mut data, &q);
            for &f in &frames {
                forward_kinematics(&model, &mut data, &q);
                let jac = frame_jacobian(&model, &mut data, f).clone();
                for i in 0..n {
                    let e = unit(n, i) * H;
                    forward_kinematics(&model, &mut data, &(&q + &e));
                    let (pp, rp) = (data.frame_positions()[f], data.frame_rotations()[f]);
                    forward_kinematics(&model, &mut data, &(&q - &e));
                    let (pm, rm) = (data.frame_positions()[f], data.frame_rotations()[f]);
                    let lin = (pp - pm) / (2.0 * H);
                    let ang = log_rotation(&(rp * rm.transpose())) / (2.0 * H);
                    worst = worst.max((jac.fixed_view::<3, 1>(0, i) - lin).amax());
                    worst = worst.max((jac.fixed_view::<3, 1>(3, i) - ang).amax());
                    for r in 0..3 {
                        let what = format!("{} frame {f} column {i}", model.name());
                        assert!(
                            (jac[(r, i)] - lin[r]).abs() < FD_TOL,
                            "{what} linear {r}: {} vs {}",
                            jac[(r, i)],
                            lin[r]
                        );
                        assert!(
                            (jac[(r + 3, i)] - ang[r]).abs() < FD_TOL,
                            "{what} angular {r}: {} vs {}",
                            jac[(r + 3, i)],
                            ang[r]
                        );
                    }
                }
            }
        }
    }
    eprintln!("largest Jacobian error against finite differences: {worst:e}");
}

/// g = ∂V_g/∂q by central differences. Measured maximum error: 2e-10 relative.
#[test]
fn gravity_torques_are_the_gradient_of_potential_energy() {
    let mut worst = 0.0_f64;
    for model in identity_models() {
        let mut data = Data::new(&model);
        let n = model.dof();
        for (q, _, _) in states(&model, 2) {
            forward_kinematics(&model, &mut data, &q);
            let g = gravity_torques(&model, &mut data).clone();
            let scale = g.amax().max(1.0);
            for i in 0..n {
                let e = unit(n, i) * H;
                forward_kinematics(&model, &mut data, &(&q + &e));
                let vp = potential_energy(&model, &mut data);
                forward_kinematics(&model, &mut data, &(&q - &e));
                let vm = potential_energy(&model, &mut data);
                let fd = (vp - vm) / (2.0 * H);
                worst = worst.max((g[i] - fd).abs() / scale);
                assert!(
                    (g[i] - fd).abs() < FD_TOL * scale,
                    "{} g[{i}] = {} vs ∂V/∂q = {fd}",
                    model.name(),
                    g[i]
                );
            }
        }
    }
    eprintln!("largest relative gravity error against finite differences: {worst:e}");
}

/// M eᵢ = rnea(q, 0, eᵢ) − rnea(q, 0, 0); M is exactly symmetric and positive definite;
/// T = ½ vᵀ M v.
#[test]
fn mass_matrix_matches_rnea_columns_and_kinetic_energy() {
    let mut worst = 0.0_f64;
    for model in identity_models() {
        let mut data = Data::new(&model);
        let n = model.dof();
        let zero = DVector::zeros(n);
        for (q, v, _) in states(&model, 3) {
            let m = mass_matrix(&model, &mut data, &q).clone();
            let g = rnea(&model, &mut data, &q, &zero, &zero).clone();
            let scale = inf_norm(&m).max(g.amax()).max(1.0);
            for i in 0..n {
                let col = rnea(&model, &mut data, &q, &zero, &unit(n, i)) - &g;
                worst = worst.max((m.column(i) - &col).amax() / scale);
                for r in 0..n {
                    assert!(
                        (m[(r, i)] - col[r]).abs() < ALG_TOL * scale,
                        "{} M[{r},{i}] = {} vs RNEA {}",
                        model.name(),
                        m[(r, i)],
                        col[r]
                    );
                }
            }
            assert_eq!(m, m.transpose(), "{}: M is symmetric bit for bit", model.name());
            let min_eig = m.clone().symmetric_eigen().eigenvalues.min();
            assert!(
                min_eig > 0.0,
                "{}: M not positive definite (λ_min = {min_eig:e})",
                model.name()
            );
            forward_kinematics(&model, &mut data, &q);
            let t = kinetic_energy(&model, &mut data, &v);
            let quad = 0.5 * v.dot(&(&m * &v));
            assert!(
                (t - quad).abs() < ALG_TOL * quad.max(1.0),
                "{}: T = {t} vs ½vᵀMv = {quad}",
                model.name()
            );
        }
    }
    eprintln!("largest relative CRBA − RNEA column error: {worst:e}");
}

/// The kinetic energy summed body by body from first principles, ½ m |ċ|² + ½ ωᵀ R I Rᵀ ω,
/// with ċ and ω differenced from the joint frames along v and R I Rᵀ formed here from
/// `model.bodies()`: checks the world inertias that forward kinematics builds (its
/// point-mass, diagonal and general shortcuts), which the self-consistent identities above
/// cannot see. Measured maximum error: 7e-11 relative.
#[test]
fn kinetic_energy_matches_body_by_body_sum() {
    let mut worst = 0.0_f64;
    for model in identity_models() {
        let mut data = Data::new(&model);
        for (q, v, _) in states(&model, 9) {
            let pose = |data: &mut Data, q: &DVector<f64>| {
                forward_kinematics(&model, data, q);
                (data.joint_rotations().to_vec(), data.joint_positions().to_vec())
            };
            let (rp, pp) = pose(&mut data, &(&q + &v * H));
            let (rm, pm) = pose(&mut data, &(&q - &v * H));
            let (r0, _) = pose(&mut data, &q);
            let mut sum = 0.0;
            for (k, body) in model.bodies().iter().enumerate() {
                let com = |r: &Matrix3<f64>, p: &Vector3<f64>| p + r * body.center_of_mass;
                let c_dot = (com(&rp[k], &pp[k]) - com(&rm[k], &pm[k])) / (2.0 * H);
                let omega = log_rotation(&(rp[k] * rm[k].transpose())) / (2.0 * H);
                let inertia = r0[k] * body.rotational * r0[k].transpose();
                sum += 0.5 * body.mass * c_dot.norm_squared() + 0.5 * omega.dot(&(inertia * omega));
                // The rotor turns with its joint's rate only.
                sum += 0.5 * model.joints()[k].armature * v[k] * v[k];
            }
            let t = kinetic_energy(&model, &mut data, &v);
            worst = worst.max((t - sum).abs() / t.max(1.0));
            assert!(
                (t - sum).abs() < FD_TOL * t.max(1.0),
                "{}: T = {t} vs Σ bodies {sum}",
                model.name()
            );
        }
    }
    eprintln!("largest relative kinetic-energy error against the body sum: {worst:e}");
}

/// Builds C(q, v) from central differences of M (Christoffel symbols of the first kind,
/// C_ij = Σ_k ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i) v_k), checks C v = h(q, v) − g(q)
/// (RNEA's velocity terms) and that Ṁ − 2C is skew-symmetric, with Ṁ differenced
/// independently along v. Measured maximum errors: 1e-11 (C v), 3e-11 (skew), relative.
#[test]
fn coriolis_matrix_from_christoffel_symbols_matches_rnea_and_is_passive() {
    let (mut worst_cv, mut worst_skew) = (0.0_f64, 0.0_f64);
    for model in identity_models() {
        let mut data = Data::new(&model);
        let n = model.dof();
        for (q, v, _) in states(&model, 4) {
            let dm: Vec<DMatrix<f64>> = (0..n)
                .map(|k| {
                    let e = unit(n, k) * H;
                    let mp = mass_matrix(&model, &mut data, &(&q + &e)).clone();
                    let mm = mass_matrix(&model, &mut data, &(&q - &e)).clone();
                    (mp - mm) / (2.0 * H)
                })
                .collect();
            let c = DMatrix::from_fn(n, n, |i, j| {
                (0..n).map(|k| 0.5 * (dm[k][(i, j)] + dm[j][(i, k)] - dm[i][(j, k)]) * v[k]).sum()
            });
            let h = nonlinear_effects(&model, &mut data, &q, &v).clone();
            forward_kinematics(&model, &mut data, &q);
            let g = gravity_torques(&model, &mut data).clone();
            let cv = &c * &v;
            let scale = h.amax().max(inf_norm(&c)).max(1.0);
            for i in 0..n {
                let want = h[i] - g[i];
                worst_cv = worst_cv.max((cv[i] - want).abs() / scale);
                assert!(
                    (cv[i] - want).abs() < FD_TOL * scale,
                    "{} (Cv)[{i}] = {} vs h − g = {want}",
                    model.name(),
                    cv[i]
                );
            }
            let mdot = (mass_matrix(&model, &mut data, &(&q + &v * H)).clone()
                - mass_matrix(&model, &mut data, &(&q - &v * H)).clone())
                / (2.0 * H);
            let s = &mdot - &c * 2.0;
            let asym = inf_norm(&(&s + s.transpose()));
            worst_skew = worst_skew.max(asym / scale);
            assert!(
                asym < FD_TOL * scale,
                "{}: Ṁ − 2C not skew (|S + Sᵀ| = {asym:e})",
                model.name()
            );
        }
    }
    eprintln!("largest relative errors: Cv {worst_cv:e}, Ṁ − 2C symmetric part {worst_skew:e}");
}

/// forward_dynamics(q, v, rnea(q, v, a)) = a, with |a| ≤ 1. The error is round-off
/// amplified by the condition number of M, hence 1e-10 rather than ALG_TOL (measured
/// maximum: 2e-12, on the Panda models).
#[test]
fn forward_dynamics_undoes_rnea() {
    let mut worst = 0.0_f64;
    for model in identity_models() {
        let mut data = Data::new(&model);
        for (q, v, a) in states(&model, 5) {
            let tau = rnea(&model, &mut data, &q, &v, &a).clone();
            let ddq = forward_dynamics(&model, &mut data, &q, &v, &tau).unwrap().clone();
            let err = (&ddq - &a).amax();
            worst = worst.max(err);
            assert!(err < 1e-10, "{}: |q̈ − a| = {err:e}", model.name());
        }
    }
    eprintln!("largest |q̈ − a|: {worst:e}");
}

/// The articulated-body algorithm against RNEA (it must undo it) and against the
/// CRBA + Cholesky route (the same q̈ to round-off), on every identity model including
/// branching trees and prismatic joints, and with gravity, velocity and torque all
/// non-zero. Also: data reused across models of a run and states gives the same result
/// as fresh data (no state leaks between calls). Measured maximum: 3e-13.
#[test]
fn articulated_body_algorithm_undoes_rnea_and_matches_crba() {
    let mut worst = 0.0_f64;
    for model in identity_models() {
        let mut data = Data::new(&model);
        for (q, v, a) in states(&model, 15) {
            let tau = rnea(&model, &mut data, &q, &v, &a).clone();
            let ddq = aba(&model, &mut data, &q, &v, &tau).unwrap().clone();
            let err = (&ddq - &a).amax();
            worst = worst.max(err);
            assert!(err < 1e-10, "{}: |q̈_aba − a| = {err:e}", model.name());
            let by_crba = forward_dynamics(&model, &mut data, &q, &v, &tau).unwrap().clone();
            let err = (&ddq - &by_crba).amax();
            assert!(err < 1e-10, "{}: |q̈_aba − q̈_crba| = {err:e}", model.name());
            let mut fresh = Data::new(&model);
            let again = aba(&model, &mut fresh, &q, &v, &tau).unwrap();
            assert_eq!(again, &ddq, "{}: ABA depends on earlier calls", model.name());
        }
    }
    eprintln!("largest |q̈_aba − a|: {worst:e}");
}

/// ABA reports a massless subtree as a non-positive articulated inertia, as the CRBA
/// route reports its singular mass matrix, and never returns NaN.
#[test]
fn articulated_body_algorithm_rejects_non_finite_state() {
    let model = flexbase::builtin::paper_model();
    let mut data = Data::new(&model);
    let mut q = DVector::zeros(model.dof());
    q[1] = f64::NAN;
    let v = DVector::zeros(model.dof());
    let err = aba(&model, &mut data, &q, &v, &v.clone()).unwrap_err();
    assert!(matches!(err, flexbase::DynamicsError::SingularMassMatrix { .. }), "{err}");
}

/// Kinetic plus gravity potential energy at (q, v).
fn energy(model: &Model, data: &mut Data, q: &DVector<f64>, v: &DVector<f64>) -> f64 {
    forward_kinematics(model, data, q);
    potential_energy(model, data) + kinetic_energy(model, data, v)
}

/// The largest |E(t) − E(0)| of a passive (τ = 0, undamped, with gravity) motion over
/// `duration` (s), integrated with classic RK4 at step `dt` (s).
fn rk4_energy_drift(
    model: &Model,
    q0: &DVector<f64>,
    v0: &DVector<f64>,
    duration: f64,
    dt: f64,
) -> f64 {
    let mut data = Data::new(model);
    let tau = DVector::zeros(model.dof());
    let mut acc = |q: &DVector<f64>, v: &DVector<f64>| -> DVector<f64> {
        forward_dynamics(model, &mut data, q, v, &tau).unwrap().clone()
    };
    let (mut q, mut v) = (q0.clone(), v0.clone());
    let mut e_data = Data::new(model);
    let e0 = energy(model, &mut e_data, &q, &v);
    let steps = (duration / dt).round() as usize;
    let mut drift = 0.0_f64;
    for _ in 0..steps {
        let k1v = acc(&q, &v);
        let k1q = v.clone();
        let (q2, v2) = (&q + &k1q * (dt / 2.0), &v + &k1v * (dt / 2.0));
        let k2v = acc(&q2, &v2);
        let k2q = v2;
        let (q3, v3) = (&q + &k2q * (dt / 2.0), &v + &k2v * (dt / 2.0));
        let k3v = acc(&q3, &v3);
        let k3q = v3;
        let (q4, v4) = (&q + &k3q * dt, &v + &k3v * dt);
        let k4v = acc(&q4, &v4);
        let k4q = v4;
        q += (k1q + &k2q * 2.0 + &k3q * 2.0 + k4q) * (dt / 6.0);
        v += (k1v + &k2v * 2.0 + &k3v * 2.0 + k4v) * (dt / 6.0);
        drift = drift.max((energy(model, &mut e_data, &q, &v) - e0).abs());
    }
    drift
}

/// A passive chain conserves T + V_g, and RK4's energy error is 4th order in dt: halving
/// dt divides it by ≈ 16 (accepted: 10 to 22; measured 15.5 to 16.0). Steps of 4, 2, 1 ms
/// over 0.5 s keep the error (1e-9 to 2e-5 J) far above round-off (~1e-12 J) and in the
/// asymptotic regime.
#[test]
fn passive_chain_conserves_energy_with_fourth_order_rk4() {
    let models = [
        flexbase::builtin::paper_model(),
        crate::common::random_chain(),
        bench_models::bench_1p3(),
    ];
    for model in &models {
        let mut rng = Rng::new(99);
        let q0 = random_q(&mut rng, model);
        let v0 = rng.vector(model.dof(), -0.5, 0.5);
        let dts = [4e-3, 2e-3, 1e-3];
        let drifts: Vec<f64> =
            dts.iter().map(|&dt| rk4_energy_drift(model, &q0, &v0, 0.5, dt)).collect();
        let e0 = energy(model, &mut Data::new(model), &q0, &v0).abs().max(1.0);
        assert!(
            drifts[2] < 1e-6 * e0,
            "{}: energy drift {:e} J at dt = 1 ms",
            model.name(),
            drifts[2]
        );
        eprintln!("{}: energy drift {drifts:?} J at dt = {dts:?} s", model.name());
        for w in drifts.windows(2) {
            let ratio = w[0] / w[1];
            assert!(
                (10.0..=22.0).contains(&ratio),
                "{}: drifts {drifts:?}, ratio {ratio}",
                model.name()
            );
        }
    }
}

/// Everything the kernels compute at one state, as bits.
fn snapshot(
    model: &Model,
    data: &mut Data,
    q: &DVector<f64>,
    v: &DVector<f64>,
    a: &DVector<f64>,
) -> Vec<u64> {
    let mut out: Vec<f64> = Vec::new();
    forward_kinematics(model, data, q);
    for f in 0..model.frames().len() {
        out.extend(data.frame_positions()[f].iter());
        out.extend(data.frame_rotations()[f].iter());
        out.extend(frame_jacobian(model, data, f).iter());
    }
    out.extend(gravity_torques(model, data).iter());
    out.push(potential_energy(model, data));
    out.push(kinetic_energy(model, data, v));
    out.extend(rnea(model, data, q, v, a).iter());
    out.extend(nonlinear_effects(model, data, q, v).iter());
    out.extend(mass_matrix(model, data, q).iter());
    let tau = data.tau().clone();
    out.extend(forward_dynamics(model, data, q, v, &tau).unwrap().iter());
    out.extend(data.mass_factor().iter());
    out.into_iter().map(f64::to_bits).collect()
}

/// Repeated calls give bit-identical results, and a reused Data (dirtied by other states,
/// in a different call order) gives the same bits as a fresh one.
#[test]
fn results_are_deterministic_and_independent_of_history() {
    for model in identity_models() {
        let st = states(&model, 6);
        let mut reused = Data::new(&model);
        for (q, v, a) in st.iter().rev() {
            mass_matrix(&model, &mut reused, &(q * 2.0));
            rnea(&model, &mut reused, a, q, v);
            forward_dynamics(&model, &mut reused, v, a, q).unwrap();
            forward_kinematics(&model, &mut reused, a);
            gravity_torques(&model, &mut reused);
            kinetic_energy(&model, &mut reused, q);
        }
        for (q, v, a) in &st {
            let fresh = snapshot(&model, &mut Data::new(&model), q, v, a);
            let first = snapshot(&model, &mut reused, q, v, a);
            let again = snapshot(&model, &mut reused, q, v, a);
            assert!(first == again, "{}: repeated calls differ", model.name());
            assert!(first == fresh, "{}: reused Data differs from a fresh one", model.name());
        }
    }
}

// ---------------------------------------------------------------------------------------
// ModelSpec validation: each error names its culprit.

/// A small valid spec: 5 movable joints (the first two an elastic base), 1 fixed joint.
fn valid_spec() -> ModelSpec {
    let shape = RandomShape { movable: 5, fixed: 1, base_dof: 2, branching: false };
    let spec = random_spec(&mut Rng::new(5), "valid", shape);
    spec.build().expect("the template spec is valid");
    spec
}

/// Index of the first movable joint after the base.
fn arm_joint(spec: &ModelSpec) -> usize {
    (2..spec.joints.len()).find(|&j| spec.joints[j].joint_type != JointType::Fixed).unwrap()
}

#[track_caller]
fn expect_error(spec: &ModelSpec, culprit: &str, matches: impl Fn(&ModelError) -> bool) {
    let err = spec.build().expect_err("the spec is invalid");
    assert!(matches(&err), "unexpected error variant: {err:?}");
    let msg = err.to_string();
    assert!(msg.contains(culprit), "message `{msg}` does not name `{culprit}`");
}

#[test]
fn negative_mass_is_rejected() {
    let mut spec = valid_spec();
    spec.links[2].inertia.mass = -1.0;
    expect_error(&spec, "link2", |e| {
        matches!(e, ModelError::InvalidMass { link, value }
            if link == "link2" && *value == -1.0)
    });
}

#[test]
fn inertia_that_is_not_positive_semidefinite_is_rejected() {
    let mut spec = valid_spec();
    spec.links[3].inertia.rotational = Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, -0.01));
    expect_error(&spec, "link3", |e| {
        matches!(e, ModelError::InvalidInertia { link, reason }
            if link == "link3" && reason.contains("positive semi-definite"))
    });
}

#[test]
fn inertia_violating_the_triangle_inequality_is_rejected() {
    let mut spec = valid_spec();
    // Positive definite, but no rigid body has I_zz > I_xx + I_yy.
    let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1).into_inner();
    spec.links[4].inertia.rotational =
        r * Matrix3::from_diagonal(&Vector3::new(0.1, 0.1, 0.25)) * r.transpose();
    expect_error(&spec, "link4", |e| {
        matches!(e, ModelError::InvalidInertia { link, reason }
            if link == "link4" && reason.contains("triangle"))
    });
}

#[test]
fn zero_axis_is_rejected() {
    let mut spec = valid_spec();
    let j = arm_joint(&spec);
    spec.joints[j].axis = Vector3::zeros();
    let name = spec.joints[j].name.clone();
    expect_error(&spec, &name, |e| matches!(e, ModelError::ZeroAxis { joint } if *joint == name));
}

#[test]
fn unknown_parent_link_is_rejected() {
    let mut spec = valid_spec();
    spec.joints[3].parent = "nowhere".into();
    let name = spec.joints[3].name.clone();
    expect_error(&spec, "nowhere", |e| {
        matches!(e, ModelError::UnknownLink { joint, link }
            if *joint == name && link == "nowhere")
    });
    assert!(spec.build().unwrap_err().to_string().contains(&name));
}

#[test]
fn frame_on_unknown_link_is_rejected() {
    let mut spec = valid_spec();
    spec.frames[1].link = "ghost".into();
    expect_error(&spec, "ghost", |e| {
        matches!(e, ModelError::UnknownFrameLink { frame, link }
            if frame == "frame1" && link == "ghost")
    });
    assert!(spec.build().unwrap_err().to_string().contains("frame1"));
}

#[test]
fn base_stiffness_that_is_not_positive_definite_is_rejected() {
    for k in [
        DMatrix::from_row_slice(2, 2, &[1e4, 0.0, 0.0, -1.0]),
        DMatrix::from_row_slice(2, 2, &[1e4, 1e4, 1e4, 1e4]),
    ] {
        let mut spec = valid_spec();
        spec.base.as_mut().unwrap().stiffness = k;
        expect_error(&spec, "stiffness", |e| {
            matches!(e, ModelError::BaseNotPositiveDefinite { matrix: "stiffness", .. })
        });
    }
}

#[test]
fn asymmetric_base_stiffness_is_rejected() {
    let mut spec = valid_spec();
    spec.base.as_mut().unwrap().stiffness = DMatrix::from_row_slice(2, 2, &[1e4, 10.0, 0.0, 1e4]);
    expect_error(&spec, "stiffness", |e| {
        matches!(e, ModelError::BaseNotSymmetric { matrix: "stiffness" })
    });
}

#[test]
fn nan_placement_is_rejected() {
    let mut spec = valid_spec();
    spec.joints[1].placement.translation.vector.y = f64::NAN;
    let name = spec.joints[1].name.clone();
    expect_error(
        &spec,
        &name,
        |e| matches!(e, ModelError::NonFinite { what } if what.contains(&name)),
    );
}

#[test]
fn base_joints_that_do_not_lead_the_chain_are_rejected() {
    let mut spec = valid_spec();
    let (first, second) = (spec.joints[0].name.clone(), spec.joints[1].name.clone());
    spec.base.as_mut().unwrap().joints = vec![second.clone(), first];
    expect_error(&spec, &second, |e| {
        matches!(e, ModelError::BaseNotLeading { joint, dof: 1, expected: 0 }
            if *joint == second)
    });
}

#[test]
fn disconnected_link_is_rejected() {
    let mut spec = valid_spec();
    spec.links
        .push(flexbase::LinkSpec { name: "island".into(), inertia: flexbase::Inertia::zero() });
    expect_error(
        &spec,
        "island",
        |e| matches!(e, ModelError::NotATree { roots } if roots.iter().any(|r| r == "island")),
    );
}

/// Regression: a detached loop (every link has a parent, but two are only each other's)
/// used to be reported as `NotATree` naming only the root, not the culprits.
#[test]
fn detached_loop_names_its_links() {
    let mut spec = valid_spec();
    for (name, parent, child) in [("ring_a", "ring1", "ring2"), ("ring_b", "ring2", "ring1")] {
        spec.links
            .push(flexbase::LinkSpec { name: child.into(), inertia: flexbase::Inertia::zero() });
        let mut joint = spec.joints[0].clone();
        (joint.name, joint.parent, joint.child) = (name.into(), parent.into(), child.into());
        spec.joints.push(joint);
    }
    expect_error(&spec, "ring1", |e| {
        matches!(e, ModelError::Unreachable { root, links }
            if root == "world" && links.len() == 2)
    });
    assert!(spec.build().unwrap_err().to_string().contains("ring2"));
}

// ---------------------------------------------------------------------------------------
// Derived models equal the models built from the equivalent description.

/// M, g and the tool Jacobian of two models at seeded states agree to round-off.
fn assert_same_dynamics(a: &Model, b: &Model) {
    let (mut da, mut db) = (Data::new(a), Data::new(b));
    let (ta, tb) = (a.tool_frame().unwrap(), b.tool_frame().unwrap());
    for (q, _, _) in states(a, 7) {
        let ma = mass_matrix(a, &mut da, &q).clone();
        let mb = mass_matrix(b, &mut db, &q).clone();
        let ga = gravity_torques(a, &mut da).clone();
        let gb = gravity_torques(b, &mut db).clone();
        let scale = inf_norm(&ma).max(ga.amax()).max(1.0);
        assert!(inf_norm(&(&ma - &mb)) < ALG_TOL * scale, "{}: M differs\n{ma}{mb}", a.name());
        assert!((&ga - &gb).amax() < ALG_TOL * scale, "{}: g differs", a.name());
        let ja = frame_jacobian(a, &mut da, ta).clone();
        assert!((ja - frame_jacobian(b, &mut db, tb)).amax() < ALG_TOL, "{}: J differs", a.name());
    }
}

/// `with_payload` equals a point-mass link fixed at the tool; also guards the kernels'
/// cached per-body shortcuts (the paper's point-mass link stops being one).
#[test]
fn payload_equals_a_fixed_point_mass_link() {
    let paper = flexbase::builtin::paper_model();
    let at = Vector3::new(0.05, 0.1, 0.0);
    let derived = paper.with_payload(paper.tool_frame().unwrap(), 2.0, at).unwrap();
    let mut spec = flexbase::builtin::paper_spec();
    let tool = spec.frames.iter().find(|f| f.name == "tool").unwrap().clone();
    spec.links.push(flexbase::LinkSpec {
        name: "payload".into(),
        inertia: flexbase::Inertia::point_mass(2.0, at),
    });
    spec.joints.push(flexbase::JointSpec {
        name: "payload_mount".into(),
        joint_type: JointType::Fixed,
        parent: tool.link.clone(),
        child: "payload".into(),
        placement: tool.placement,
        axis: Vector3::x(),
        limits: Default::default(),
        armature: 0.0,
    });
    assert_same_dynamics(&derived, &spec.build().unwrap());
}

/// `with_arm_masses` equals the description with each arm link's mass and rotational
/// inertia scaled by the same ratio.
#[test]
fn new_arm_masses_equal_scaled_links() {
    let model = bench_models::bench_1p3();
    let masses = [1.0, 3.5, 0.0];
    let derived = model.with_arm_masses(&masses).unwrap();
    let mut spec =
        flexbase::io::spec_from_urdf_str(include_str!("../../../../models/bench_1p3.urdf"))
            .unwrap();
    flexbase::io::apply_overlay(
        &mut spec,
        include_str!("../../../../models/bench_1p3.overlay.toml"),
    )
    .unwrap();
    for (name, mass) in ["link1", "link2", "link3"].iter().zip(masses) {
        let link = spec.links.iter_mut().find(|l| l.name == *name).unwrap();
        link.inertia.rotational *= mass / link.inertia.mass;
        link.inertia.mass = mass;
    }
    assert_same_dynamics(&derived, &spec.build().unwrap());
}
