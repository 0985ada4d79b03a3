//! Synthetic experiments with a known truth: postures, a perturbed plant `K_b` the
//! identifier is not told, and measurements from the plant's static equilibrium (or, for
//! ring-downs, its dynamics) with seeded Gaussian sensor noise.

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3, Vector6};

use super::equilibrium::StaticEquilibrium;
use super::tool_fit::ToolMeasurement;
use super::StaticPosture;
use crate::Model;

/// A small seeded generator (xorshift64*) with uniform and Gaussian draws; the same seed
/// gives the same draws on every platform.
#[derive(Clone, Debug)]
pub struct NoiseRng {
    state: u64,
    spare: Option<f64>,
}

impl NoiseRng {
    /// A generator from `seed` (any value; 0 is remapped).
    pub fn new(seed: u64) -> Self {
        let mut state = seed ^ 0x9E37_79B9_7F4A_7C15;
        if state == 0 {
            state = 0x2545_F491_4F6C_DD1D;
        }
        let mut rng = Self { state, spare: None };
        for _ in 0..4 {
            rng.next_u64();
        }
        rng
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state ^= self.state >> 12;
        self.state ^= self.state << 25;
        self.state ^= self.state >> 27;
        self.state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    /// Uniform on [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }

    /// Standard normal (Box–Muller).
    pub fn gaussian(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = self.uniform(f64::MIN_POSITIVE, 1.0);
        let u2 = self.uniform(0.0, 1.0);
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// How [`random_postures`] draws postures.
#[derive(Clone, Debug, PartialEq)]
pub struct PostureSampling {
    /// Fraction of each joint's range kept clear at both ends (0–0.5).
    pub limit_margin: f64,
    /// Half-width (rad, m) of the range around 0 for joints without limits.
    pub unlimited_range: f64,
    /// Smallest accepted ratio of the arm Jacobian's smallest to largest singular value
    /// (over its non-zero rows): postures closer to a singularity are redrawn.
    pub min_singular_ratio: f64,
    /// Payload masses (kg) at the tool origin, used in turn (empty: none).
    pub payloads: Vec<f64>,
}

impl Default for PostureSampling {
    fn default() -> Self {
        Self {
            limit_margin: 0.1,
            unlimited_range: 1.5,
            min_singular_ratio: 0.05,
            payloads: Vec::new(),
        }
    }
}

/// The wrench of a point payload `mass` (kg) at the tool origin: the force `mass·g`.
pub fn payload_wrench(model: &Model, mass: f64) -> Vector6<f64> {
    let f = model.gravity() * mass;
    Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0)
}

/// The arm Jacobian's conditioning (smallest over largest singular value over its
/// non-zero rows) at `theta` with zero base deflection.
pub fn arm_conditioning(eq: &mut StaticEquilibrium, theta: &DVector<f64>) -> f64 {
    let m = eq.model().base_dof();
    let j = eq.tool_arm_jacobian(&DVector::zeros(m), theta);
    let rows: Vec<usize> = (0..6).filter(|&r| j.row(r).norm() > 1e-9).collect();
    let jr = DMatrix::from_fn(rows.len(), j.ncols(), |a, c| j[(rows[a], c)]);
    let s = jr.singular_values();
    let rank = rows.len().min(j.ncols());
    let mut sorted: Vec<f64> = s.iter().copied().collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    if rank == 0 || sorted[0] <= 0.0 {
        return 0.0;
    }
    sorted[rank - 1] / sorted[0]
}

/// Adds known pulls along gravity at the tool (N, downwards; `forces[i % len]` to posture
/// `i`, in turn) to the postures' wrenches: the known loads that make a heave stiffness
/// separable from a sensor zero. An empty `forces` adds nothing.
pub fn add_vertical_pulls(model: &Model, postures: &mut [StaticPosture], forces: &[f64]) {
    if forces.is_empty() {
        return;
    }
    let down = model.gravity().normalize();
    for (i, p) in postures.iter_mut().enumerate() {
        let f = down * forces[i % forces.len()];
        p.wrench[0] += f.x;
        p.wrench[1] += f.y;
        p.wrench[2] += f.z;
    }
}

/// `count` postures of `model`'s arm drawn uniformly within the joint limits (with the
/// margin), away from singularities, with the payloads in turn; the same `seed` gives the
/// same postures.
pub fn random_postures(
    model: &Model,
    count: usize,
    seed: u64,
    sampling: &PostureSampling,
) -> Vec<StaticPosture> {
    let (m, n) = (model.base_dof(), model.arm_dof());
    let frame = model.tool_frame().unwrap_or(model.frames().len() - 1);
    let mut eq = StaticEquilibrium::new(model, frame);
    let mut rng = NoiseRng::new(seed);
    let mut out = Vec::with_capacity(count);
    let mut attempts = 0;
    while out.len() < count && attempts < 1000 * count.max(1) {
        attempts += 1;
        let theta = DVector::from_iterator(
            n,
            model.joints()[m..].iter().map(|j| match (j.limits.lower, j.limits.upper) {
                (Some(lo), Some(hi)) if hi > lo => {
                    let pad = sampling.limit_margin * (hi - lo);
                    rng.uniform(lo + pad, hi - pad)
                }
                _ => rng.uniform(-sampling.unlimited_range, sampling.unlimited_range),
            }),
        );
        if arm_conditioning(&mut eq, &theta) < sampling.min_singular_ratio {
            continue;
        }
        let wrench = if sampling.payloads.is_empty() {
            Vector6::zeros()
        } else {
            payload_wrench(model, sampling.payloads[out.len() % sampling.payloads.len()])
        };
        out.push(StaticPosture::new(theta, wrench));
    }
    out
}

/// A plant `K_b` off `nominal` as the experiments ask: each diagonal entry scaled
/// by a factor drawn from ±[10 %, 40 %], and (with `coupling` > 0) each off-diagonal entry
/// set to `c·sqrt(K_ii K_jj)` with `c` uniform in ±`coupling`; redrawn until positive
/// definite.
pub fn perturbed_stiffness(nominal: &DMatrix<f64>, seed: u64, coupling: f64) -> DMatrix<f64> {
    let m = nominal.nrows();
    let mut rng = NoiseRng::new(seed);
    loop {
        let mut k = nominal.clone();
        for i in 0..m {
            let size = rng.uniform(0.1, 0.4);
            let sign = if rng.uniform(0.0, 1.0) < 0.5 { -1.0 } else { 1.0 };
            k[(i, i)] *= 1.0 + sign * size;
        }
        for i in 0..m {
            for j in i + 1..m {
                let c = rng.uniform(-coupling, coupling);
                let v = c * (k[(i, i)] * k[(j, j)]).sqrt();
                k[(i, j)] = v;
                k[(j, i)] = v;
            }
        }
        if k.clone().cholesky().is_some() {
            return k;
        }
    }
}

/// Measured base deflections of `plant` at `postures`: the equilibrium plus `offset`
/// (m, rad; per coordinate, the sensor's zero) plus Gaussian noise of standard deviation
/// `noise` (per coordinate).
///
/// # Errors
/// The posture index and reason where the plant has no equilibrium.
pub fn base_deflections(
    plant: &Model,
    postures: &[StaticPosture],
    noise: &[f64],
    offset: &DVector<f64>,
    seed: u64,
) -> Result<Vec<DVector<f64>>, (usize, String)> {
    let frame = plant.tool_frame().unwrap_or(plant.frames().len() - 1);
    let mut eq = StaticEquilibrium::new(plant, frame);
    let mut rng = NoiseRng::new(seed);
    postures
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let x = eq.solve(plant.base_stiffness(), &p.theta, &p.wrench).map_err(|e| (i, e))?;
            Ok(DVector::from_fn(x.len(), |j, _| x[j] + offset[j] + noise[j] * rng.gaussian()))
        })
        .collect()
}

/// Measured tool poses of `plant` at `postures`: position with Gaussian noise
/// `position_noise` (m) per coordinate, and, with `rotation_noise` = Some(σ), the rotation
/// perturbed by a random rotation vector of σ (rad) per coordinate.
///
/// # Errors
/// The posture index and reason where the plant has no equilibrium.
pub fn tool_poses(
    plant: &Model,
    postures: &[StaticPosture],
    position_noise: f64,
    rotation_noise: Option<f64>,
    seed: u64,
) -> Result<Vec<ToolMeasurement>, (usize, String)> {
    let frame = plant.tool_frame().ok_or((0, "the plant has no tool frame".to_string()))?;
    let mut eq = StaticEquilibrium::new(plant, frame);
    let mut rng = NoiseRng::new(seed);
    postures
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let x = eq.solve(plant.base_stiffness(), &p.theta, &p.wrench).map_err(|e| (i, e))?;
            let (pos, rot) = eq.tool_pose(&x, &p.theta);
            let noisy = pos + Vector3::from_fn(|_, _| position_noise * rng.gaussian());
            let rotation = rotation_noise.map(|s| {
                let w = Vector3::from_fn(|_, _| s * rng.gaussian());
                let r: Matrix3<f64> = *Rotation3::from_scaled_axis(w).matrix();
                r * rot
            });
            Ok(ToolMeasurement { position: noisy, rotation })
        })
        .collect()
}

/// A ring-down of `plant`'s base with the arm locked at `theta`: from the static
/// equilibrium, a push gives the base the rate `push` (m/s, rad/s per coordinate); the
/// full nonlinear base dynamics `M_bb ẍ + h_b(q, q̇) + K_b x + D_b ẋ = 0` (θ̇ = 0; flexbase's
/// CRBA and RNEA) are integrated by RK4 with steps of `dt / substeps`, and sampled every
/// `dt` seconds for `duration` seconds with Gaussian noise `noise` (per coordinate).
/// Returns the sample times (s) and deflections (m, rad).
///
/// # Errors
/// No static equilibrium at `theta`, or a singular base mass matrix.
pub fn free_decay(
    plant: &Model,
    theta: &DVector<f64>,
    push: &DVector<f64>,
    duration: f64,
    dt: f64,
    noise: &[f64],
    seed: u64,
) -> Result<(Vec<f64>, Vec<DVector<f64>>), String> {
    let (m, n) = (plant.base_dof(), plant.arm_dof());
    let frame = plant.tool_frame().unwrap_or(plant.frames().len() - 1);
    let mut eq = StaticEquilibrium::new(plant, frame);
    let x_eq = eq.solve(plant.base_stiffness(), theta, &Vector6::zeros())?;
    let mut data = crate::Data::new(plant);
    let (k, d) = (plant.base_stiffness().clone(), plant.base_damping().clone());
    let mut accel = |x: &DVector<f64>, v: &DVector<f64>| -> Result<DVector<f64>, String> {
        let mut q = DVector::zeros(m + n);
        q.rows_mut(0, m).copy_from(x);
        q.rows_mut(m, n).copy_from(theta);
        let mut qd = DVector::zeros(m + n);
        qd.rows_mut(0, m).copy_from(v);
        let h = crate::nonlinear_effects(plant, &mut data, &q, &qd).rows(0, m).into_owned();
        let mbb = crate::mass_matrix(plant, &mut data, &q).view((0, 0), (m, m)).into_owned();
        let f = -(h + &k * x + &d * v);
        mbb.cholesky()
            .map(|c| c.solve(&f))
            .ok_or_else(|| "the base mass matrix is singular".to_string())
    };
    let substeps = 10;
    let h = dt / substeps as f64;
    let samples = (duration / dt).floor() as usize + 1;
    let mut rng = NoiseRng::new(seed);
    let (mut x, mut v) = (x_eq, push.clone());
    let mut times = Vec::with_capacity(samples);
    let mut out = Vec::with_capacity(samples);
    for s in 0..samples {
        times.push(s as f64 * dt);
        out.push(DVector::from_fn(m, |j, _| x[j] + noise[j] * rng.gaussian()));
        for _ in 0..substeps {
            let a1 = accel(&x, &v)?;
            let (x2, v2) = (&x + &v * (h / 2.0), &v + &a1 * (h / 2.0));
            let a2 = accel(&x2, &v2)?;
            let (x3, v3) = (&x + &v2 * (h / 2.0), &v + &a2 * (h / 2.0));
            let a3 = accel(&x3, &v3)?;
            let (x4, v4) = (&x + &v3 * h, &v + &a3 * h);
            let a4 = accel(&x4, &v4)?;
            x += (&v + &v2 * 2.0 + &v3 * 2.0 + &v4) * (h / 6.0);
            v += (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
    }
    Ok((times, out))
}
