//! Time signals for targets and external wrenches: constants, ramps, the paper's
//! prefiltered step, a smooth oscillation, and a sinusoid with a quadrature part (a
//! circle) faded in from rest.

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
    /// A sinusoid faded in from rest: `s(t) = w(τ) sin(2πτ/period)` and its quadrature
    /// part `c(t) = w(τ)(1 − cos(2πτ/period))` ([`Signal::quadrature`]), `τ = t − start`,
    /// with the envelope `w` rising from 0 to 1 over `ramp` (s) by the quintic smoothstep
    /// `10u³ − 15u⁴ + 6u⁵` (value, rate and acceleration continuous). An amplitude `a` on
    /// one coordinate and a quadrature `a` on another trace a circle of radius `a` through
    /// the offset, centred `a` along the second; an amplitude alone, a sine about the offset.
    Sinusoid {
        /// Start time (s).
        start: f64,
        /// Period (s), > 0.
        period: f64,
        /// Fade-in time (s), ≥ 0 (0: no fade, a jump in the rate at the start).
        ramp: f64,
    },
}

impl Shape {
    /// `(s(t), ds/dt)`.
    pub fn value_and_rate(&self, t: f64) -> (f64, f64) {
        let (s, ds, _) = self.value_rate_acceleration(t);
        (s, ds)
    }

    /// `(s(t), ds/dt, d²s/dt²)` (the ramp's acceleration is 0 between its kinks).
    pub fn value_rate_acceleration(&self, t: f64) -> (f64, f64, f64) {
        if let Shape::Sinusoid { .. } = self {
            return self.sinusoid(t).0;
        }
        let (s, ds) = self.value_and_rate_of_scalar(t);
        let dds = match *self {
            Shape::PrefilteredStep { start } if t > start => {
                let tau = t - start;
                (1.0 - tau) * (-tau).exp()
            }
            Shape::Oscillation { start, period } if t > start => {
                let omega = std::f64::consts::TAU / period;
                0.5 * omega * omega * (omega * (t - start)).cos()
            }
            _ => 0.0,
        };
        (s, ds, dds)
    }

    /// The quadrature part `(c(t), dc/dt, d²c/dt²)` of [`Shape::Sinusoid`]; zeros for the
    /// other shapes.
    pub fn quadrature(&self, t: f64) -> (f64, f64, f64) {
        match self {
            Shape::Sinusoid { .. } => self.sinusoid(t).1,
            _ => (0.0, 0.0, 0.0),
        }
    }

    /// `((s, ṡ, s̈), (c, ċ, c̈))` of [`Shape::Sinusoid`].
    fn sinusoid(&self, t: f64) -> ((f64, f64, f64), (f64, f64, f64)) {
        let Shape::Sinusoid { start, period, ramp } = *self else {
            return ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
        };
        let tau = t - start;
        if tau <= 0.0 {
            return ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
        }
        // The envelope w(τ) and its derivatives.
        let (w, dw, ddw) =
            if ramp > 0.0 && tau < ramp { quintic_step(tau / ramp, ramp) } else { (1.0, 0.0, 0.0) };
        let omega = std::f64::consts::TAU / period;
        let (sin, cos) = (omega * tau).sin_cos();
        // Products with w: (w f)' = w' f + w f', (w f)'' = w'' f + 2 w' f' + w f''.
        let product =
            |f: f64, df: f64, ddf: f64| (w * f, dw * f + w * df, ddw * f + 2.0 * dw * df + w * ddf);
        let s = product(sin, omega * cos, -omega * omega * sin);
        let c = product(1.0 - cos, omega * sin, omega * omega * cos);
        (s, c)
    }

    fn value_and_rate_of_scalar(&self, t: f64) -> (f64, f64) {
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
            Shape::Sinusoid { .. } => (0.0, 0.0),
        }
    }
}

/// The quintic smoothstep `w(u) = 10u³ − 15u⁴ + 6u⁵` at `u ∈ [0, 1]` of a span of `span`
/// seconds, with its time derivatives: `(w, dw/dt, d²w/dt²)` (0 and 1 at the ends with zero
/// rate and acceleration).
fn quintic_step(u: f64, span: f64) -> (f64, f64, f64) {
    let (u2, u3) = (u * u, u * u * u);
    (
        10.0 * u3 - 15.0 * u3 * u + 6.0 * u3 * u2,
        (30.0 * u2 - 60.0 * u3 + 30.0 * u2 * u2) / span,
        (60.0 * u - 180.0 * u2 + 120.0 * u3) / (span * span),
    )
}

/// A waypoint segment: its start and end displacements and the smoothstep's `(w, ẇ, ẅ)`.
type Segment<'a> = (&'a [f64], &'a [f64], (f64, f64, f64));

/// The zero displacement a path starts from (as many as a signal has components).
const ZEROS: [f64; 8] = [0.0; 8];

/// A vector signal `offset + amplitude · s(t) + quadrature · c(t) + path(t)`; at most 8
/// components (`c` is [`Shape::quadrature`], zero but for the sinusoid; `path` the
/// [`Signal::waypoints`], zero without them).
#[derive(Clone, Debug, PartialEq)]
pub struct Signal {
    /// Value before the shape starts.
    pub offset: Vec<f64>,
    /// Change scaled by the shape.
    pub amplitude: Vec<f64>,
    /// Time shape.
    pub shape: Shape,
    /// Change scaled by the shape's quadrature part (empty: none).
    pub quadrature: Vec<f64>,
    /// A path of waypoints added to the rest (empty: none): `(time (s), displacement from
    /// the offset)` in increasing time, the first at rest at zero displacement is implied at
    /// `t = 0`; between two waypoints the displacement moves by the quintic smoothstep
    /// `10u³ − 15u⁴ + 6u⁵` of the segment's time, so the path stops at every waypoint with
    /// continuous rate and acceleration (a pick-and-place motion). After the last, it holds.
    pub waypoints: Vec<(f64, Vec<f64>)>,
}

impl Signal {
    /// A constant signal.
    pub fn constant(value: Vec<f64>) -> Self {
        let n = value.len();
        Self {
            offset: value,
            amplitude: vec![0.0; n],
            shape: Shape::Constant,
            quadrature: Vec::new(),
            waypoints: Vec::new(),
        }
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
        if !self.quadrature.is_empty() {
            let (c, dc, _) = self.shape.quadrature(t);
            for i in 0..self.offset.len() {
                value[i] += self.quadrature[i] * c;
                rate[i] += self.quadrature[i] * dc;
            }
        }
        if let Some((a, b, w)) = self.segment(t) {
            for i in 0..self.offset.len() {
                let d = b[i] - a[i];
                value[i] += a[i] + d * w.0;
                rate[i] += d * w.1;
            }
        }
    }

    /// The waypoint segment at `t`: its start and end displacements and the smoothstep's
    /// `(w, ẇ, ẅ)` there; `None` without waypoints.
    fn segment(&self, t: f64) -> Option<Segment<'_>> {
        let last = self.waypoints.last()?;
        let zero: &[f64] = &ZEROS[..self.offset.len().min(ZEROS.len())];
        let mut t0 = 0.0;
        let mut a = zero;
        for (t1, b) in &self.waypoints {
            if t < *t1 {
                let span = t1 - t0;
                if t <= t0 || span <= 0.0 {
                    return Some((a, a, (0.0, 0.0, 0.0)));
                }
                return Some((a, b, quintic_step((t - t0) / span, span)));
            }
            t0 = *t1;
            a = b;
        }
        Some((&last.1, &last.1, (0.0, 0.0, 0.0)))
    }

    /// Writes the second time derivative at `t` (s) without allocation.
    pub fn eval_acceleration(&self, t: f64, acceleration: &mut [f64]) {
        let (_, _, dds) = self.shape.value_rate_acceleration(t);
        for i in 0..self.offset.len() {
            acceleration[i] = self.amplitude[i] * dds;
        }
        if !self.quadrature.is_empty() {
            let (_, _, ddc) = self.shape.quadrature(t);
            for i in 0..self.offset.len() {
                acceleration[i] += self.quadrature[i] * ddc;
            }
        }
        if let Some((a, b, w)) = self.segment(t) {
            for i in 0..self.offset.len() {
                acceleration[i] += (b[i] - a[i]) * w.2;
            }
        }
    }
}
