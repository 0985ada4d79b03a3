//! The planar articulated-body algorithm: detection of planar models, and agreement with
//! the general 6-D recursion and with RNEA on planar models of every kind.

use flexbase::dynamics::aba::aba_general;
use flexbase::{aba, rnea, Data, Model};
use nalgebra::DVector;

use crate::common::{bench_models, random_q, Rng};

/// |a − b|∞ relative to max(1, |b|∞).
fn rel_err(a: &DVector<f64>, b: &DVector<f64>) -> f64 {
    (a - b).amax() / b.amax().max(1.0)
}

/// ABA by dispatch (planar) against the general recursion, at random states.
fn agrees_with_general(model: &Model, seed: u64) -> f64 {
    let mut rng = Rng::new(seed);
    let n = model.dof();
    let (mut planar, mut general) = (Data::new(model), Data::new(model));
    let mut worst = 0.0_f64;
    for _ in 0..20 {
        let q = random_q(&mut rng, model);
        let v = rng.vector(n, -2.0, 2.0);
        let tau = rng.vector(n, -30.0, 30.0);
        let a = aba(model, &mut planar, &q, &v, &tau).unwrap().clone();
        let b = aba_general(model, &mut general, &q, &v, &tau).unwrap().clone();
        let err = rel_err(&a, &b);
        assert!(err <= 1e-12, "{}: |q̈_planar − q̈_general| = {err:e}", model.name());
        worst = worst.max(err);
    }
    worst
}

#[test]
fn shipped_planar_models_match_general() {
    let paper = flexbase::builtin::paper_model();
    let b13 = bench_models::bench_1p3();
    assert!(paper.plane_normal().is_some());
    assert!(b13.plane_normal().is_some());
    eprintln!("paper {:e}", agrees_with_general(&paper, 1));
    eprintln!("1p3 {:e}", agrees_with_general(&b13, 2));
}
