//! A user's own task potential ([`Task::Custom`], issue 16): a built-in task behind the
//! custom indirection gives its torques bit for bit; a genuinely new potential (the tool's horizontal
//! position only, r = 2) runs through every estimator and pass, its Hessian matches the
//! residual's differences, and bad custom tasks are refused by name.

use flexbase::controller::{
    BasePass, Controller, ControllerConfigError, ControllerSettings, CustomTask, Estimator,
    Iterations, PositionTask, Task, TaskEvaluation, TaskPotential,
};
use flexbase::{Data, Model};
use nalgebra::{DMatrix, DVector, Matrix2, Vector3};

use crate::common::{panda_mobile_3dof, panda_mobile_6dof, Rng};

/// The tool's horizontal position (world x, y; m) held by `V = ½eᵀK e`, height and
/// orientation free: r = 2, written from the frame's placement and Jacobian alone.
struct Horizontal {
    frame: usize,
    stiffness: Matrix2<f64>,
    damping: DMatrix<f64>,
}

impl TaskPotential for Horizontal {
    fn dim(&self) -> usize {
        2
    }
    fn target_len(&self) -> usize {
        2
    }
    fn frame(&self) -> usize {
        self.frame
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        let p = data.frame_placement(self.frame).translation.vector;
        out.copy_from_slice(&[p.x, p.y]);
    }
    fn evaluate_columns(&self, d: &Data, t: &[f64], e: &mut TaskEvaluation, columns: usize) {
        let p = d.frame_placement(self.frame).translation.vector;
        e.error[0] = p.x - t[0];
        e.error[1] = p.y - t[1];
        let force = self.stiffness * nalgebra::Vector2::new(e.error[0], e.error[1]);
        e.potential = 0.5 * (e.error[0] * force.x + e.error[1] * force.y);
        let jac = d.jacobian();
        for c in 0..columns {
            e.jacobian[(0, c)] = jac[(0, c)];
            e.jacobian[(1, c)] = jac[(1, c)];
            e.gradient[c] = jac[(0, c)] * force.x + jac[(1, c)] * force.y;
        }
    }
    fn target_power(&self, eval: &TaskEvaluation, _target: &[f64], rate: &[f64]) -> f64 {
        let force = self.stiffness * nalgebra::Vector2::new(eval.error[0], eval.error[1]);
        -(force.x * rate[0] + force.y * rate[1])
    }
    fn potential_hessian(
        &self,
        d: &Data,
        _t: &[f64],
        e: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        // H[a, b] = ℓ_aᵀ P K P ℓ_b + ω_a·(ℓ_b × F) for a ⪯ b (∂ℓ_b/∂q_a = ω_a × ℓ_b), with
        // P the horizontal projection and F = P K e; zero columns for DoF that do not
        // move the tool make the support test unnecessary.
        let f2 = self.stiffness * nalgebra::Vector2::new(e.error[0], e.error[1]);
        let force = Vector3::new(f2.x, f2.y, 0.0);
        let jac = d.jacobian();
        let col = |c: usize| {
            (
                Vector3::new(jac[(0, c)], jac[(1, c)], jac[(2, c)]),
                Vector3::new(jac[(3, c)], jac[(4, c)], jac[(5, c)]),
            )
        };
        for b in 0..dof {
            let (lb, _) = col(b);
            let kb = self.stiffness * nalgebra::Vector2::new(lb.x, lb.y);
            for a in 0..=b {
                let (la, wa) = col(a);
                let h = la.x * kb.x + la.y * kb.y + wa.dot(&lb.cross(&force));
                out[(a, b)] = h;
                out[(b, a)] = h;
            }
        }
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.damping
    }
    fn stiffness(&self) -> Option<DMatrix<f64>> {
        Some(DMatrix::from_column_slice(2, 2, self.stiffness.as_slice()))
    }
}

/// [`Horizontal`] breaking the contract on demand: another dimension, a resized error
/// buffer (switched on between steps), a resized Hessian.
struct Broken {
    inner: Horizontal,
    dim: usize,
    resize_error: std::sync::atomic::AtomicBool,
    resize_hessian: bool,
}

impl Broken {
    fn new(inner: Horizontal, dim: usize) -> Self {
        Self { inner, dim, resize_error: false.into(), resize_hessian: false }
    }
}

impl TaskPotential for Broken {
    fn dim(&self) -> usize {
        self.dim
    }
    fn target_len(&self) -> usize {
        2
    }
    fn frame(&self) -> usize {
        self.inner.frame
    }
    fn target_at(&self, data: &Data, out: &mut [f64]) {
        self.inner.target_at(data, out)
    }
    fn evaluate_columns(&self, d: &Data, t: &[f64], e: &mut TaskEvaluation, c: usize) {
        self.inner.evaluate_columns(d, t, e, c);
        if self.resize_error.load(std::sync::atomic::Ordering::Relaxed) {
            e.error = DVector::zeros(5);
        }
    }
    fn target_power(&self, e: &TaskEvaluation, t: &[f64], r: &[f64]) -> f64 {
        self.inner.target_power(e, t, r)
    }
    fn potential_hessian(
        &self,
        d: &Data,
        t: &[f64],
        e: &TaskEvaluation,
        dof: usize,
        out: &mut DMatrix<f64>,
    ) {
        if self.resize_hessian {
            *out = DMatrix::zeros(1, 1);
        } else {
            self.inner.potential_hessian(d, t, e, dof, out)
        }
    }
    fn damping(&self) -> &DMatrix<f64> {
        &self.inner.damping
    }
}

fn tool(model: &Model) -> usize {
    model.frame_index("tool").unwrap_or(model.frames().len() - 1)
}

fn horizontal(model: &Model) -> Task {
    Task::Custom(CustomTask::new(
        "horizontal",
        Horizontal {
            frame: tool(model),
            stiffness: Matrix2::new(900.0, 50.0, 50.0, 700.0),
            damping: DMatrix::identity(2, 2) * 40.0,
        },
    ))
}

fn ready(model: &Model) -> DVector<f64> {
    let n = model.arm_dof();
    let mut theta = DVector::zeros(n);
    let ready = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785];
    theta.rows_mut(0, n.min(7)).copy_from_slice(&ready[..n.min(7)]);
    theta
}

/// Wrapped in a [`CustomTask`], the built-in position task commands the same torques to
/// the last bit (the wrapper adds an indirect call, nothing else).
#[test]
fn a_delegating_custom_task_equals_the_built_in_bit_for_bit() {
    let model = panda_mobile_6dof();
    let builtin = Task::Position(PositionTask {
        frame: tool(&model),
        stiffness: DMatrix::from_diagonal(&DVector::from_vec(vec![900.0, 700.0, 1100.0])),
        damping: DMatrix::identity(3, 3) * 30.0,
    });
    // A Task is itself a TaskPotential: the built-in behind the custom indirection.
    let custom = Task::Custom(CustomTask::new("wrapped_position", builtin.clone()));
    assert_eq!(custom.kind_name(), "wrapped_position");
    let mut rng = Rng::new(16);
    for settings in [
        ControllerSettings { iterations: Iterations::Fixed(5), ..Default::default() },
        ControllerSettings { estimator: Estimator::Newton { steps: 2 }, ..Default::default() },
    ] {
        let mut a = Controller::new(model.clone(), builtin.clone(), settings.clone()).unwrap();
        let mut b = Controller::new(model.clone(), custom.clone(), settings).unwrap();
        assert_eq!(a.base_pass(), b.base_pass());
        for _ in 0..20 {
            let theta = &ready(&model) + rng.vector(model.arm_dof(), -0.3, 0.3);
            let rate = rng.vector(model.arm_dof(), -0.5, 0.5);
            let mut goal = a.target_at(&theta);
            goal.iter_mut().for_each(|g| *g += rng.uniform(-0.05, 0.05));
            let x = a.step(&theta, &rate, &goal, None).unwrap().clone();
            let y = b.step(&theta, &rate, &goal, None).unwrap().clone();
            assert_eq!(x.tau, y.tau);
            assert_eq!(x.base_estimate, y.base_estimate);
            assert_eq!(x.potential_v0, y.potential_v0);
        }
    }
}

/// A new potential: its base Hessian (Newton's) equals central differences of the
/// residual, Newton and the fixed point agree at convergence, every pass agrees with the
/// direct one, and the tool's horizontal error is what the controller reports.
#[test]
fn a_new_custom_potential_runs_through_every_estimator_and_pass() {
    let model = panda_mobile_3dof();
    let (m, n) = (model.base_dof(), model.arm_dof());
    let mut rng = Rng::new(17);
    let mut c = Controller::new(model.clone(), horizontal(&model), Default::default()).unwrap();
    for _ in 0..5 {
        let theta = &ready(&model) + rng.vector(n, -0.3, 0.3);
        let mut goal = c.target_at(&theta);
        goal[0] += 0.04;
        goal[1] -= 0.03;
        let x = rng.vector(m, -2e-3, 2e-3);
        let mut h = DMatrix::zeros(m, m);
        c.base_hessian(&x, &theta, &goal, &mut h);
        let (mut rp, mut rm) = (DVector::zeros(m), DVector::zeros(m));
        for j in 0..m {
            let step = 1e-6;
            let mut xp = x.clone();
            xp[j] += step;
            let mut xm = x.clone();
            xm[j] -= step;
            c.base_residual(&xp, &theta, &goal, &mut rp);
            c.base_residual(&xm, &theta, &goal, &mut rm);
            let column = (&rp - &rm) / (2.0 * step);
            let scale = h.amax().max(1.0);
            let d = (column - h.column(j)).amax();
            assert!(d < 1e-6 * scale, "H_0 column {j} differs from differences by {d:e}");
        }
    }
    let theta = ready(&model);
    let mut goal = c.target_at(&theta);
    goal[0] += 0.02;
    let converged = |settings: ControllerSettings, pass: Option<BasePass>| {
        let mut c = Controller::new(model.clone(), horizontal(&model), settings).unwrap();
        if let Some(pass) = pass {
            c.set_base_pass(pass).unwrap();
        }
        c.step(&theta, &DVector::zeros(n), &goal, None).unwrap().clone()
    };
    let tolerance = ControllerSettings {
        iterations: Iterations::Tolerance { tolerance: 1e-13, max_iterations: 200 },
        ..Default::default()
    };
    let newton =
        ControllerSettings { estimator: Estimator::Newton { steps: 4 }, ..tolerance.clone() };
    let reference = converged(tolerance.clone(), Some(BasePass::Direct3d));
    for out in [
        converged(tolerance, Some(BasePass::RigidArm3d)),
        converged(newton.clone(), Some(BasePass::Direct3d)),
        converged(newton, None),
    ] {
        let d = (&out.tau - &reference.tau).amax();
        assert!(d < 1e-9 * reference.tau.amax(), "τ differs by {d:e}: {:?}", out.diagnostics);
        assert!(out.diagnostics.converged, "{:?}", out.diagnostics);
    }
    // The controller's error is the tool's horizontal offset at its estimate, 2 entries.
    assert_eq!(reference.task_error.len(), 2);
    assert!((reference.task_error[0] + 0.02).abs() < 5e-3, "{}", reference.task_error);
}

/// A custom task with a dimension or target length the controller cannot hold, or
/// non-SPD gains, is refused by name; the real-time gain setters refuse a custom task.
#[test]
fn bad_custom_tasks_and_gain_changes_are_refused_by_name() {
    let model = panda_mobile_3dof();
    let part = |damping: DMatrix<f64>| Horizontal {
        frame: tool(&model),
        stiffness: Matrix2::identity() * 100.0,
        damping,
    };
    for dim in [0, 7] {
        let task =
            Task::Custom(CustomTask::new("wide", Broken::new(part(DMatrix::identity(2, 2)), dim)));
        let err = Controller::new(model.clone(), task, Default::default()).unwrap_err();
        assert_eq!(
            err,
            ControllerConfigError::CustomTaskSize { task: "wide", what: "dim", value: dim, max: 6 }
        );
        assert!(err.to_string().contains("custom task `wide`: dim is"), "{err}");
    }
    let indefinite = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, -1.0]));
    let task = Task::Custom(CustomTask::new("horizontal", part(indefinite)));
    let err = Controller::new(model.clone(), task, Default::default()).unwrap_err();
    assert_eq!(err, ControllerConfigError::NotPositiveDefinite { what: "task damping" });
    let mut c = Controller::new(model.clone(), horizontal(&model), Default::default()).unwrap();
    for err in [
        c.set_task_stiffness(&[100.0, 0.0, 0.0, 100.0], 0.0).unwrap_err(),
        c.set_task_damping(&[10.0, 0.0, 0.0, 10.0], 0.0).unwrap_err(),
    ] {
        assert_eq!(err, ControllerConfigError::CustomTaskGains { task: "horizontal" });
    }
}

/// A custom task that breaks the contract by resizing its buffers does not panic the step:
/// the step reports a non-finite output and the fault policy commands (holding the last
/// good torque), and Newton falls back to the fixed point when the Hessian is resized.
#[test]
fn a_custom_task_that_resizes_its_buffers_is_a_fault_not_a_panic() {
    use flexbase::controller::ControlError;
    use std::sync::atomic::Ordering;
    let model = panda_mobile_3dof();
    let mut task = Broken::new(
        Horizontal {
            frame: tool(&model),
            stiffness: Matrix2::identity() * 300.0,
            damping: DMatrix::identity(2, 2) * 20.0,
        },
        2,
    );
    task.resize_hessian = true;
    // The test keeps a handle to break the contract between steps (an Arc of a potential
    // is a potential).
    let broken = std::sync::Arc::new(task);
    let settings =
        ControllerSettings { estimator: Estimator::Newton { steps: 2 }, ..Default::default() };
    let task = Task::Custom(CustomTask::new("resizing", broken.clone()));
    let mut c = Controller::new(model.clone(), task, settings).unwrap();
    let theta = ready(&model);
    let goal = c.target_at(&theta);
    let zero = DVector::zeros(model.arm_dof());
    // The resized Hessian: Newton falls back to the fixed point, the step succeeds.
    let good = c.step(&theta, &zero, &goal, None).unwrap().clone();
    assert!(good.diagnostics.newton_fallback.is_some(), "{:?}", good.diagnostics);
    // The resized evaluation: a fault, the last good torque held, no panic.
    broken.resize_error.store(true, Ordering::Relaxed);
    let err = c.step(&theta, &zero, &goal, None).unwrap_err();
    assert_eq!(err, ControlError::NonFiniteOutput);
    assert_eq!(c.output().tau, good.tau, "the default policy holds the last good torque");
}
