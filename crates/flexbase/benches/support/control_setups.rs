//! Controller and plant set-ups shared by `benches/control.rs` and
//! `examples/control_calls.rs`: the paper's planar model, `bench_1p3` with its planar task
//! (x, z and the rotation about y) and N = 3, and `bench_6p7` with the full pose task and
//! N = 5, with the gains of `models/README`.

#![allow(dead_code)]

use flexbase::controller::{
    Controller, ControllerSettings, Estimator, Iterations, PlanarPoseTask, SpatialPoseTask, Task,
};
use flexbase::{aba_accelerations, Data, Model};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// A controller and one state to step it at.
pub struct ControlSetup {
    pub controller: Controller,
    pub theta: DVector<f64>,
    pub theta_dot: DVector<f64>,
    pub target: Vec<f64>,
}

fn diag(v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_diagonal(&DVector::from_row_slice(v))
}

fn wave(n: usize, phase: f64, amp: f64) -> DVector<f64> {
    DVector::from_fn(n, |i, _| amp * (1.3 * i as f64 + phase).sin())
}

/// The controller for `model` (`paper`, `bench_1p3` or `bench_6p7`) with N iterations.
pub fn control_setup(name: &str, model: Model, iterations: usize) -> ControlSetup {
    let frame = model.tool_frame().expect("tool frame");
    let task = match name {
        "paper" => Task::Planar(flexbase::builtin::paper_task(&model)),
        "bench_1p3" => Task::Planar(PlanarPoseTask {
            frame,
            // f = (z, x, angle about z × x = y)
            axis_u: Vector3::z(),
            axis_w: Vector3::x(),
            tool_axis: Vector3::x(),
            stiffness: diag(&[100.0, 100.0, 50.0]),
            damping: diag(&[20.0, 20.0, 10.0]),
            angle_center: 0.0,
        }),
        _ => Task::Pose(SpatialPoseTask {
            frame,
            translational_stiffness: Matrix3::from_diagonal_element(1000.0),
            rotational_stiffness: Matrix3::from_diagonal_element(100.0),
            damping: diag(&[60.0, 60.0, 60.0, 6.0, 6.0, 6.0]),
        }),
    };
    let n = model.arm_dof();
    let settings =
        ControllerSettings { iterations: Iterations::Fixed(iterations), ..Default::default() };
    let mut controller = Controller::new(model, task, settings).expect("valid controller");
    let theta = if name == "paper" {
        DVector::from_row_slice(&flexbase::builtin::PAPER_INITIAL_POSTURE)
    } else if name.starts_with("panda") {
        // The Panda's "ready" posture of the shipped scenarios, slightly off its symmetry.
        DVector::from_row_slice(&[0.1, -0.785, 0.05, -2.356, 0.02, 1.571, 0.785])
    } else {
        wave(n, 0.4, 0.8)
    };
    let mut target = controller.target_at(&theta);
    target[0] += 0.05;
    target[1] -= 0.03;
    ControlSetup { controller, theta_dot: wave(n, 1.1, 0.3), theta, target }
}

/// [`control_setup`] with the base estimator `estimator` (the fixed point with N =
/// `iterations`, or Newton).
pub fn control_setup_with(
    name: &str,
    model: Model,
    iterations: usize,
    estimator: Estimator,
) -> ControlSetup {
    let mut s = control_setup(name, model, iterations);
    let settings = ControllerSettings { estimator, ..s.controller.settings().clone() };
    let c = &s.controller;
    s.controller =
        Controller::new(c.model().clone(), c.task().clone(), settings).expect("valid controller");
    s
}

/// The plant alone (base springs and dampers, zero arm torque): one classic RK4 step of
/// `dt` from `(q, v)`, in place. `k*` and `tau` are scratch.
pub struct PlantRk4 {
    pub data: Data,
    pub q: DVector<f64>,
    pub v: DVector<f64>,
    stage_q: DVector<f64>,
    stage_v: DVector<f64>,
    kq: [DVector<f64>; 4],
    kv: [DVector<f64>; 4],
    tau: DVector<f64>,
}

impl PlantRk4 {
    pub fn new(model: &Model) -> Self {
        let n = model.dof();
        let z = || DVector::zeros(n);
        Self {
            data: Data::new(model),
            q: wave(n, 0.4, 0.3),
            v: wave(n, 1.1, 0.2),
            stage_q: z(),
            stage_v: z(),
            kq: [z(), z(), z(), z()],
            kv: [z(), z(), z(), z()],
            tau: z(),
        }
    }

    fn accel(&mut self, model: &Model, k: usize) {
        let (m, n) = (model.base_dof(), model.dof());
        let (kb, db) = (model.base_stiffness().as_slice(), model.base_damping().as_slice());
        let (q, v) = (&self.stage_q.as_slice()[..n], &self.stage_v.as_slice()[..n]);
        let tau = &mut self.tau.as_mut_slice()[..n];
        tau.fill(0.0);
        // K_b and D_b are column-major m×m.
        for j in 0..m {
            let (qj, vj) = (q[j], v[j]);
            for i in 0..m {
                tau[i] -= kb[j * m + i] * qj + db[j * m + i] * vj;
            }
        }
        let a = aba_accelerations(model, &mut self.data, &self.stage_q, &self.stage_v, &self.tau)
            .expect("positive articulated inertias");
        self.kv[k].as_mut_slice()[..n].copy_from_slice(&a.as_slice()[..n]);
        self.kq[k].as_mut_slice()[..n].copy_from_slice(v);
    }

    pub fn step(&mut self, model: &Model, dt: f64) {
        let n = model.dof();
        self.stage_q.copy_from(&self.q);
        self.stage_v.copy_from(&self.v);
        self.accel(model, 0);
        for (k, c) in [(1, 0.5), (2, 0.5), (3, 1.0)] {
            let (q, v) = (&self.q.as_slice()[..n], &self.v.as_slice()[..n]);
            let (kq, kv) = (&self.kq[k - 1].as_slice()[..n], &self.kv[k - 1].as_slice()[..n]);
            let sq = &mut self.stage_q.as_mut_slice()[..n];
            let sv = &mut self.stage_v.as_mut_slice()[..n];
            for i in 0..n {
                sq[i] = q[i] + c * dt * kq[i];
                sv[i] = v[i] + c * dt * kv[i];
            }
            self.accel(model, k);
        }
        let [kq0, kq1, kq2, kq3] = &self.kq;
        let [kv0, kv1, kv2, kv3] = &self.kv;
        let q = &mut self.q.as_mut_slice()[..n];
        let v = &mut self.v.as_mut_slice()[..n];
        for i in 0..n {
            q[i] += dt / 6.0 * (kq0[i] + 2.0 * kq1[i] + 2.0 * kq2[i] + kq3[i]);
            v[i] += dt / 6.0 * (kv0[i] + 2.0 * kv1[i] + 2.0 * kv2[i] + kv3[i]);
        }
    }
}
