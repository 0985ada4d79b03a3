//! Time signals for targets and external wrenches: constants, ramps, the paper's
//! prefiltered step and a smooth oscillation.

/// The time shape `s(t)` of a [`Signal`] (dimensionless, 0 before the start).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Shape {
    /// `s = 0` (the signal is its offset).
    Constant,
    /// A linear ramp from 0 at `start` (s) to 1 at `start + duration` (s), then 1.
    Ramp {
        /// Start time (s).
        start: f64,
        /// Rise time (s), > 0.
        duration: f64,
    },
    /// The step response of `1/(s² + 2s + 1)` from `start` (s):
    /// `s(t) = 1 − (1 + τ)e^(−τ)`, `τ = t − start` (the paper's prefiltered step).
    PrefilteredStep {
        /// Start time (s).
        start: f64,
    },
    /// A smooth periodic motion from `start` (s) with `period` (s):
    /// `s(t) = ½(1 − cos(2πτ/period))`, `τ = t − start`. It leaves 0 at rest (value and
    /// rate continuous), swings between 0 and 1 and never settles: for soak runs.
    Oscillation {
        /// Start time (s).
        start: f64,
        /// Period (s), > 0.
        period: f64,
    },
}

impl Shape {
    /// `(s(t), ds/dt)`.
    pub fn value_and_rate(&self, t: f64) -> (f64, f64) {
        match *self {
            Shape::Constant => (0.0, 0.0),
            Shape::Ramp { start, duration } => {
                let tau = t - start;
                if tau <= 0.0 {
                    (0.0, 0.0)
                } else if tau >= duration {
                    (1.0, 0.0)
                } else {
                    (tau / duration, 1.0 / duration)
                }
            }
            Shape::PrefilteredStep { start } => {
                let tau = t - start;
                if tau <= 0.0 {
                    (0.0, 0.0)
                } else {
                    let e = (-tau).exp();
                    (1.0 - (1.0 + tau) * e, tau * e)
                }
            }
            Shape::Oscillation { start, period } => {
                let tau = t - start;
                if tau <= 0.0 {
                    (0.0, 0.0)
                } else {
                    let omega = std::f64::consts::TAU / period;
                    let (sin, cos) = (omega * tau).sin_cos();
                    (0.5 * (1.0 - cos), 0.5 * omega * sin)
                }
            }
        }
    }
}

/// A vector signal `offset + amplitude · s(t)`; at most 8 components.
#[derive(Clone, Debug, PartialEq)]
pub struct Signal {
    /// Value before the shape starts.
    pub offset: Vec<f64>,
    /// Change scaled by the shape.
    pub amplitude: Vec<f64>,
    /// Time shape.
    pub shape: Shape,
}

impl Signal {
    /// A constant signal.
    pub fn constant(value: Vec<f64>) -> Self {
        let n = value.len();
        Self { offset: value, amplitude: vec![0.0; n], shape: Shape::Constant }
    }
    /// Number of components.
    pub fn len(&self) -> usize {
        self.offset.len()
    }
    /// Whether the signal has no components.
    pub fn is_empty(&self) -> bool {
        self.offset.is_empty()
    }
    /// Writes the value and its time derivative at `t` (s) without allocation.
    pub fn eval(&self, t: f64, value: &mut [f64], rate: &mut [f64]) {
        let (s, ds) = self.shape.value_and_rate(t);
        for i in 0..self.offset.len() {
            value[i] = self.offset[i] + self.amplitude[i] * s;
            rate[i] = self.amplitude[i] * ds;
        }
    }
}
