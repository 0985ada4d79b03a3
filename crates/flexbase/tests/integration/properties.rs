//! Property tests (issue 6): the control step never panics and never returns a
//! non-finite torque over random states, targets and extreme but valid gains; the model,
//! URDF, overlay and scenario parsers never panic on arbitrary or mutated text; and every
//! input in `tests/fuzz_corpus/` (crashes found by `examples/fuzz_parsers.rs`) replays
//! without a panic.
//!
//! 64 cases per property by default (CI time); set `PROPTEST_CASES` for more.

use flexbase::builtin;
use flexbase::controller::{
    Controller, ControllerSettings, Estimator, Iterations, PlanarPoseTask, Task,
};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

use crate::fuzz_targets::{Fixtures, Kind, Mutator, SEEDS};

fn config() -> ProptestConfig {
    let mut c = ProptestConfig::default();
    if std::env::var_os("PROPTEST_CASES").is_none() {
        c.cases = 64;
    }
    c
}

fn log_uniform(lo: f64, hi: f64) -> impl Strategy<Value = f64> {
    (lo.ln()..hi.ln()).prop_map(f64::exp)
}

fn gains() -> impl Strategy<Value = DMatrix<f64>> {
    prop::collection::vec(log_uniform(1e-3, 1e6), 3)
        .prop_map(|d| DMatrix::from_diagonal(&DVector::from_vec(d)))
}

proptest! {
    #![proptest_config(config())]

    #[test]
    fn the_control_step_never_panics_or_returns_a_non_finite_torque(
        theta in prop::collection::vec(-10.0f64..10.0, 3),
        theta_dot in prop::collection::vec(-100.0f64..100.0, 3),
        target in prop::collection::vec(-10.0f64..10.0, 3),
        stiffness in gains(),
        damping in gains(),
        base_stiffness in log_uniform(1e2, 1e7),
        base_damping in log_uniform(1e-3, 1e5),
        n in 0usize..=20,
        tolerance_mode in any::<bool>(),
        warm_start in any::<bool>(),
        limits in prop::option::of(prop::collection::vec(log_uniform(1e-3, 1e4), 3)),
        steps in 1usize..4,
        newton_steps in prop::option::of(0usize..=5),
    ) {
        let model = builtin::paper_model()
            .with_base(
                DMatrix::from_element(1, 1, base_stiffness),
                DMatrix::from_element(1, 1, base_damping),
            )
            .unwrap();
        let task = Task::Planar(PlanarPoseTask { stiffness, damping, ..builtin::paper_task(&model) });
        let iterations = if tolerance_mode {
            Iterations::Tolerance { tolerance: 1e-9, max_iterations: n }
        } else {
            Iterations::Fixed(n)
        };
        let estimator = match newton_steps {
            Some(steps) => Estimator::Newton { steps },
            None => Estimator::FixedPoint,
        };
        let settings = ControllerSettings {
            iterations,
            estimator,
            warm_start,
            torque_limits: limits.clone(),
            torque_rate_limits: limits,
            ..Default::default()
        };
        let mut c = Controller::new(model, task, settings).unwrap();
        let (theta, theta_dot) = (DVector::from_vec(theta), DVector::from_vec(theta_dot));
        for _ in 0..steps {
            match c.step(&theta, &theta_dot, &target, None) {
                Ok(out) => {
                    prop_assert!(out.tau.iter().all(|t| t.is_finite()), "{:?}", out.tau);
                    prop_assert!(out.base_estimate.iter().all(|x| x.is_finite()));
                }
                Err(_) => prop_assert!(c.output().tau.iter().all(|t| *t == 0.0)),
            }
        }
    }

    #[test]
    fn parsers_never_panic_on_arbitrary_text(text in ".{0,400}") {
        Fixtures::new().run_all(text.as_bytes());
    }

    #[test]
    fn parsers_never_panic_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        Fixtures::new().run_all(&bytes);
    }

    #[test]
    fn parsers_never_panic_on_mutated_shipped_files(seed in any::<u64>(), which in 0..SEEDS.len()) {
        let (kind, _, text) = SEEDS[which];
        let mut data = text.as_bytes().to_vec();
        Mutator::new(seed).mutate(&mut data);
        let fixtures = Fixtures::new();
        fixtures.run(kind, &data);
        // The same bytes against a parser they were not written for.
        fixtures.run(Kind::ALL[(seed % Kind::ALL.len() as u64) as usize], &data);
    }
}

/// Every file in `tests/fuzz_corpus/` (inputs that once panicked) replays into every
/// target without a panic.
#[test]
fn the_fuzz_corpus_replays_without_a_panic() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus");
    let fixtures = Fixtures::new();
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).expect("tests/fuzz_corpus exists") {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "md") {
            continue;
        }
        fixtures.run_all(&std::fs::read(&path).unwrap());
        count += 1;
    }
    eprintln!("replayed {count} corpus files");
}
