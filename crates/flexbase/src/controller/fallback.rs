//! The continuous fall-back from a non-contracting estimate to `x̄ = 0` (the rationale is
//! in [`super::realtime`]): a cross-fade of the base point the law is evaluated at, with
//! hysteresis.
//!
//! Input per cycle: whether the estimate failed, its contraction estimate ρ, the law's base
//! point of the last cycle, the period (s) and the settings' threshold, hysteresis and
//! blend time. Output: the base point for this cycle's law (written over the fresh
//! estimate when it differs from it) and the weight of the fall-back in it.

use nalgebra::DVector;

/// The fall-back's state.
#[derive(Clone, Debug)]
pub(super) struct Fallback {
    /// In fall-back (the law's goal is x̄ = 0).
    active: bool,
    /// The cross-fade's progress since the last switch (1: done).
    fade: f64,
    /// The fall-back's weight in the law's base point (0: the paper's law; 1: x̄ = 0).
    weight: f64,
    /// The law's base point at the last switch (m, rad).
    from: DVector<f64>,
}

/// What the fall-back reads of the settings.
pub(super) struct FallbackSettings {
    /// Enter at a step ratio ρ at or above this.
    pub(super) divergence_ratio: f64,
    /// Leave only below `divergence_ratio − hysteresis`.
    pub(super) hysteresis: f64,
    /// The cross-fade's duration (s); 0 switches at once.
    pub(super) blend_time: f64,
}

impl Fallback {
    /// For `m` base coordinates, not in fall-back (set-up; allocates).
    pub(super) fn new(m: usize) -> Self {
        Self { active: false, fade: 1.0, weight: 0.0, from: DVector::zeros(m) }
    }

    /// Forgets the fall-back and any cross-fade.
    pub(super) fn reset(&mut self) {
        self.active = false;
        self.fade = 1.0;
        self.weight = 0.0;
        self.from.fill(0.0);
    }

    /// Whether the law's goal is x̄ = 0.
    pub(super) fn active(&self) -> bool {
        self.active
    }

    /// The fall-back's weight in the law's base point (0 to 1).
    pub(super) fn weight(&self) -> f64 {
        self.weight
    }

    /// Whether a cycle whose estimate did not fail (`failed` false) leaves everything as
    /// it is: not in fall-back and no cross-fade running (the common case, checked inline
    /// before [`Fallback::update`]).
    #[inline]
    pub(super) fn idle(&self, failed: bool) -> bool {
        !failed && !self.active && self.fade >= 1.0
    }

    /// One cycle: from whether the estimate `failed` and its contraction estimate, the
    /// last cycle's law point `last` and the period `dt` (s), updates the state and, during
    /// a cross-fade or in fall-back, overwrites `x` (the fresh estimate) with the law's base
    /// point. Returns whether `x` was changed (the law must then be evaluated there).
    pub(super) fn update(
        &mut self,
        settings: &FallbackSettings,
        failed: bool,
        contraction: Option<f64>,
        last: &DVector<f64>,
        dt: f64,
        x: &mut DVector<f64>,
    ) -> bool {
        if self.idle(failed) {
            // The paper's law at the fresh estimate (the common case).
            return false;
        }
        let leave = settings.divergence_ratio - settings.hysteresis;
        let switch = if failed {
            !self.active
        } else {
            self.active && !matches!(contraction, Some(rho) if rho >= leave)
        };
        if switch {
            self.active = !self.active;
            self.from.copy_from(last);
            self.fade = 0.0;
        }
        let change = if settings.blend_time > 0.0 { dt / settings.blend_time } else { 1.0 };
        self.fade = (self.fade + change).min(1.0);
        let c = self.fade;
        let changed = if self.active {
            // Towards x̄ = 0 (the estimate is not usable).
            for i in 0..x.len() {
                x[i] = if c >= 1.0 { 0.0 } else { (1.0 - c) * self.from[i] };
            }
            true
        } else if c < 1.0 {
            for i in 0..x.len() {
                x[i] = (1.0 - c) * self.from[i] + c * x[i];
            }
            true
        } else {
            false
        };
        self.weight = match (self.active, c >= 1.0) {
            (true, _) => c,
            (false, false) => 1.0 - c,
            (false, true) => 0.0,
        };
        changed
    }
}
