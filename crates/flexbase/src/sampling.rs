//! Sampled (Monte Carlo) studies over a scenario: scenario keys drawn from distributions
//! (`plant.base_stiffness_scale=normal(1, 0.1)`), alone or on top of a [`Sweep`] grid,
//! and the deterministic, balanced slicing of any study into shards for a batch engine.
//!
//! Point `p` of a study with `G` grid points and `N` samples is grid point `p / N` with
//! sample `p % N`: every grid point sees the same `N` sampled platforms (common random
//! numbers, so variants are compared on the same platforms). Sample `s` draws its values
//! from its own generator seeded by `(seed, s)` ([`SampleRng::for_sample`]), one draw per
//! sampled key in the order given, so a sample's values do not depend on the thread
//! count, the shard count or which other samples run.
//!
//! ```
//! use flexbase::sampling::{SampleAxis, Study};
//! use flexbase::sweep::SweepAxis;
//! let grid = vec![SweepAxis::parse("controller.variant=proposed,reference").unwrap()];
//! let sampled = vec![SampleAxis::parse("plant.base_stiffness_scale=uniform(0.8, 1.2)").unwrap()];
//! let study = Study::new(flexbase::scenario::PAPER_SIM1, grid, sampled, 100, 7).unwrap();
//! assert_eq!(study.len(), 200);
//! // Point 100 is the reference controller on the same platform (sample 0) as point 0.
//! assert_eq!(study.split(100), (1, 0));
//! let k = study.sample_values(0)[0];
//! assert!((0.8..1.2).contains(&k));
//! assert_eq!(study.spec(100).unwrap().plant.unwrap().base_stiffness_scale, Some(k));
//! ```

use nalgebra::{DMatrix, DVector};
use toml::Table;

use crate::identify::parameters::{entry_values, with_symmetric_entries};
use crate::scenario::ScenarioSpec;
use crate::sweep::{check_key_value, set_key, to_spec, Sweep, SweepAxis, SweepError, Value};

/// A study that cannot be set up: each variant names the flag text, key or value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SamplingError {
    /// A `KEY=DIST` that does not parse, or a distribution with bad parameters.
    #[error("`{assignment}`: {message}")]
    Distribution {
        /// The assignment as given.
        assignment: String,
        /// What is wrong.
        message: String,
    },
    /// A shard that is not `i/n` with `0 ≤ i < n`.
    #[error("shard `{text}`: {message}")]
    Shard {
        /// The shard as given.
        text: String,
        /// What is wrong.
        message: String,
    },
    /// No samples (`--samples 0`) while keys are sampled, or samples without keys.
    #[error("{0}")]
    Samples(String),
    /// The same key sampled twice, or both sampled and swept.
    #[error("key `{key}` is {message}")]
    DuplicateKey {
        /// The dotted key.
        key: String,
        /// `sampled twice` or `both sampled and swept`.
        message: &'static str,
    },
    /// An `identify.json` that cannot give a multivariate normal ([`MatrixNormal`]).
    #[error("`{key}=identify({source_name})`: {message}")]
    Identify {
        /// The sampled key.
        key: String,
        /// The file as given.
        source_name: String,
        /// What is wrong, naming the field.
        message: String,
    },
    /// A grid or key error from [`crate::sweep`].
    #[error(transparent)]
    Sweep(#[from] SweepError),
}

/// A distribution of one scalar scenario value.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum Distribution {
    /// Normal with mean `mean` and standard deviation `std_dev` (≥ 0), in the key's unit.
    Normal {
        /// Mean μ.
        mean: f64,
        /// Standard deviation σ.
        std_dev: f64,
    },
    /// Uniform on `[low, high)`, in the key's unit.
    Uniform {
        /// Lower bound a.
        low: f64,
        /// Upper bound b (> a).
        high: f64,
    },
    /// `exp(Y)` with `Y` normal(μ, σ): μ and σ are those of the logarithm (median e^μ).
    LogNormal {
        /// μ of ln X.
        log_mean: f64,
        /// σ of ln X (≥ 0).
        log_std_dev: f64,
    },
}

impl Distribution {
    /// Parses `normal(μ, σ)`, `uniform(a, b)` or `lognormal(μ, σ)` (spaces anywhere).
    ///
    /// # Errors
    /// Another name, not two numbers, a non-finite parameter, σ < 0, or b ≤ a; the
    /// message names the distribution and the parameter.
    pub fn parse(text: &str) -> Result<Self, String> {
        let t = text.trim();
        let form = "expected normal(μ, σ), uniform(a, b) or lognormal(μ, σ)";
        let open = t.find('(').ok_or_else(|| format!("`{t}`: {form}"))?;
        let inner = t[open + 1..]
            .strip_suffix(')')
            .ok_or_else(|| format!("`{t}`: missing `)` ({form})"))?;
        let name = t[..open].trim();
        let numbers = inner
            .split(',')
            .map(|p| {
                p.trim()
                    .parse::<f64>()
                    .map_err(|_| format!("`{t}`: `{}` is not a number", p.trim()))
            })
            .collect::<Result<Vec<f64>, String>>()?;
        let &[a, b] = numbers.as_slice() else {
            return Err(format!("`{t}`: {name} takes two numbers, got {}", numbers.len()));
        };
        if !(a.is_finite() && b.is_finite()) {
            return Err(format!("`{t}`: parameters must be finite"));
        }
        let sigma = |s: f64, what: &str| {
            if s < 0.0 {
                Err(format!("`{t}`: {what} must be ≥ 0, got {s}"))
            } else {
                Ok(s)
            }
        };
        match name {
            "normal" => Ok(Distribution::Normal { mean: a, std_dev: sigma(b, "σ")? }),
            "lognormal" => {
                Ok(Distribution::LogNormal { log_mean: a, log_std_dev: sigma(b, "σ of ln X")? })
            }
            "uniform" if b > a => Ok(Distribution::Uniform { low: a, high: b }),
            "uniform" => Err(format!("`{t}`: uniform(a, b) needs a < b, got a = {a}, b = {b}")),
            other => Err(format!("`{t}`: unknown distribution `{other}` ({form})")),
        }
    }

    /// One draw, using the generator's next one or two numbers.
    pub fn draw(&self, rng: &mut SampleRng) -> f64 {
        match *self {
            Distribution::Normal { mean, std_dev } => mean + std_dev * rng.standard_normal(),
            Distribution::Uniform { low, high } => low + (high - low) * rng.uniform(),
            Distribution::LogNormal { log_mean, log_std_dev } => {
                (log_mean + log_std_dev * rng.standard_normal()).exp()
            }
        }
    }

    /// The median (μ, (a + b)/2, e^μ): the value the schema is checked with up front.
    pub fn median(&self) -> f64 {
        match *self {
            Distribution::Normal { mean, .. } => mean,
            Distribution::Uniform { low, high } => 0.5 * (low + high),
            Distribution::LogNormal { log_mean, .. } => log_mean.exp(),
        }
    }
}

/// The SplitMix64 finaliser (Steele, Lea and Flood 2014): a bijection of `u64` that mixes
/// every input bit into every output bit.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The golden-ratio increment of SplitMix64.
const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// A SplitMix64 generator: one per sample, seeded from the study seed and the sample
/// index, so samples are independent of the order in which they run.
#[derive(Clone, Debug)]
pub struct SampleRng {
    state: u64,
}

impl SampleRng {
    /// The generator of sample `index` of a study seeded with `seed`.
    pub fn for_sample(seed: u64, index: u64) -> Self {
        SampleRng { state: mix64(mix64(seed ^ GOLDEN) ^ index.wrapping_mul(GOLDEN)) }
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(GOLDEN);
        mix64(self.state)
    }

    /// Uniform on `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A standard normal draw (Box–Muller, the cosine branch; `u₁` in `(0, 1]`).
    pub fn standard_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// One sampled key and its distribution.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleAxis {
    /// Dotted key path, e.g. `plant.base_stiffness_scale`.
    pub key: String,
    /// Its distribution.
    pub distribution: Distribution,
}

impl SampleAxis {
    /// Parses `KEY=DIST`, e.g. `plant.payload.mass=uniform(0.9, 1.1)`.
    ///
    /// # Errors
    /// No `=`, an empty key or a bad distribution ([`SamplingError::Distribution`]).
    pub fn parse(assignment: &str) -> Result<Self, SamplingError> {
        let bad = |message: String| SamplingError::Distribution {
            assignment: assignment.into(),
            message,
        };
        let (key, dist) =
            assignment.split_once('=').ok_or_else(|| bad("expected KEY=DIST".into()))?;
        let key = key.trim();
        if key.is_empty() {
            return Err(bad("empty key".into()));
        }
        let distribution = Distribution::parse(dist).map_err(bad)?;
        Ok(SampleAxis { key: key.to_string(), distribution })
    }
}

/// At most this many draws of a [`MatrixNormal`] per sample are tried for a positive
/// definite matrix before the sample is reported as failed.
pub const MAX_MATRIX_REDRAWS: usize = 1000;

/// A multivariate normal over the estimated entries of a symmetric matrix key, read from
/// an `identify.json` (`flexbase identify fit`): the matrix is `K̂ + Σ_k δ_k E_k` with
/// `K̂` its `stiffness` (N/m, N·m/rad), `δ ~ N(0, C)`, `C` its `covariance` over its
/// `parameters` (`K[a,b]`, row and column base joints `a`, `b`), `E_k` the symmetric unit
/// matrix of entry `k`; entries that were not estimated (fixed) stay at `K̂`. A draw that
/// is not positive definite is redrawn (truncating the normal to the SPD cone), at most
/// [`MAX_MATRIX_REDRAWS`] times.
///
/// With `plant.base_stiffness` as the key, a study samples plants from what the
/// identification leaves uncertain while the controller keeps the scenario's model:
/// point the scenario at the identified overlay (`identify.overlay.toml`) so that the
/// controller is given `K̂`, as on the robot.
#[derive(Clone, Debug, PartialEq)]
pub struct MatrixNormal {
    key: String,
    source: String,
    mean: DMatrix<f64>,
    entries: Vec<(usize, usize)>,
    names: Vec<String>,
    covariance: DMatrix<f64>,
    factor: DMatrix<f64>,
}

impl MatrixNormal {
    /// The distribution of `key` from what `identify.json` holds: `base_joints` (the base
    /// joint names, m), `stiffness` (`K̂`, m×m), the `parameters`' names (`K[a,b]` of base
    /// joints) and their `covariance` (p×p). `source` names the file, for messages and the
    /// study's description.
    ///
    /// # Errors
    /// [`SamplingError::Identify`] naming the field: wrong sizes, non-finite or asymmetric
    /// matrices, a name that is not `K[a,b]` of base joints, no parameters, a covariance
    /// that is not positive semi-definite.
    pub fn new(
        key: &str,
        source: &str,
        joints: &[String],
        mean: DMatrix<f64>,
        parameter_names: &[String],
        covariance: DMatrix<f64>,
    ) -> Result<Self, SamplingError> {
        let bad = |message: String| SamplingError::Identify {
            key: key.into(),
            source_name: source.into(),
            message,
        };
        let check = |field: &str, a: &DMatrix<f64>, n: usize| -> Result<(), SamplingError> {
            if a.nrows() != n || a.ncols() != n {
                return Err(bad(format!(
                    "`{field}`: {}×{}, expected {n}×{n}",
                    a.nrows(),
                    a.ncols()
                )));
            }
            if let Some(x) = a.iter().find(|x| !x.is_finite()) {
                return Err(bad(format!("`{field}`: {x} is not finite")));
            }
            let asym = (a - a.transpose()).abs().max();
            if asym > 1e-9 * a.abs().max().max(f64::MIN_POSITIVE) {
                return Err(bad(format!("`{field}` is not symmetric (|A − Aᵀ| = {asym:e})")));
            }
            Ok(())
        };
        check("stiffness", &mean, joints.len())?;
        let mut entries = Vec::with_capacity(parameter_names.len());
        for (k, name) in parameter_names.iter().enumerate() {
            let pair = name
                .strip_prefix("K[")
                .and_then(|n| n.strip_suffix(']'))
                .and_then(|n| n.split_once(','))
                .and_then(|(a, b)| {
                    Some((joints.iter().position(|j| j == a)?, joints.iter().position(|j| j == b)?))
                })
                .ok_or_else(|| {
                    bad(format!("`parameters`[{k}]: `{name}` is not K[a,b] of base joints"))
                })?;
            entries.push((pair.0.min(pair.1), pair.0.max(pair.1)));
        }
        let names = parameter_names.to_vec();
        if entries.is_empty() {
            return Err(bad("`parameters`: empty (nothing was identified)".into()));
        }
        check("covariance", &covariance, entries.len())?;
        // A factor F with F Fᵀ = C from the symmetric eigendecomposition, so a positive
        // semi-definite C (a parameter known exactly) works too.
        let eigen = covariance.clone().symmetric_eigen();
        let floor = -1e-12 * eigen.eigenvalues.abs().max();
        if let Some(low) = eigen.eigenvalues.iter().find(|&&l| l < floor) {
            return Err(bad(format!(
                "`covariance` is not positive semi-definite (eigenvalue {low:e})"
            )));
        }
        let roots = DMatrix::from_diagonal(&eigen.eigenvalues.map(|l| l.max(0.0).sqrt()));
        let factor = &eigen.eigenvectors * roots;
        Ok(MatrixNormal {
            key: key.to_string(),
            source: source.to_string(),
            mean,
            entries,
            names,
            covariance,
            factor,
        })
    }

    /// The sampled key.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The file the distribution was read from, as given.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// The mean matrix `K̂`.
    pub fn mean(&self) -> &DMatrix<f64> {
        &self.mean
    }

    /// The covariance `C` of the entries (their units squared).
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.covariance
    }

    /// The entries' names (`K[a,b]`).
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The column names of the drawn entries in a study's outputs: `KEY[a,b]`.
    pub fn columns(&self) -> Vec<String> {
        self.names.iter().map(|n| format!("{}{}", self.key, &n[1..])).collect()
    }

    /// `K̂ + Σ δ_k E_k`.
    fn matrix(&self, values: &DVector<f64>) -> DMatrix<f64> {
        with_symmetric_entries(&self.mean, &self.entries, values)
    }

    /// One positive definite draw: the entries' values and the matrix; `None` when
    /// [`MAX_MATRIX_REDRAWS`] draws were all indefinite.
    pub fn draw(&self, rng: &mut SampleRng) -> Option<MatrixDraw> {
        let p = self.entries.len();
        let centre = entry_values(&self.mean, &self.entries);
        for _ in 0..MAX_MATRIX_REDRAWS {
            let z = DVector::from_fn(p, |_, _| rng.standard_normal());
            let values = &centre + &self.factor * z;
            let k = self.matrix(&values);
            if k.clone().cholesky().is_some() {
                return Some((values, k));
            }
        }
        None
    }

    /// The matrix as a TOML value (rows).
    fn toml_value(k: &DMatrix<f64>) -> Value {
        Value::Array(
            (0..k.nrows())
                .map(|i| Value::Array((0..k.ncols()).map(|j| Value::Float(k[(i, j)])).collect()))
                .collect(),
        )
    }
}

/// One positive definite draw of a [`MatrixNormal`]: the entries' values and the matrix.
type MatrixDraw = (DVector<f64>, DMatrix<f64>);

/// The most points (grid points × samples) one `flexbase sweep` process runs: the CLI
/// builds every point of its run or shard before the first starts, about 28 kB each for
/// the paper scenario and 60 kB for the Panda on its 6-DoF base (peak resident memory of
/// 1000 against 10,000 points), so the limit bounds that at about 1.1 and 2.4 GB. A larger
/// study runs in shards (`--shard i/n`), each within the limit. The grid alone is bounded
/// by [`crate::sweep::MAX_SWEEP_POINTS`].
pub const MAX_STUDY_POINTS: usize = 40_000;

/// A grid (possibly empty) times `samples` sampled platforms.
#[derive(Clone, Debug)]
pub struct Study {
    base: Table,
    grid: Option<Sweep>,
    sampled: Vec<SampleAxis>,
    matrix: Option<MatrixNormal>,
    samples: usize,
    seed: u64,
}

impl Study {
    /// The study of `scenario_text` over the grid `axes` (may be empty) and `samples`
    /// draws of the `sampled` keys with `seed`. Without sampled keys, `samples` must be
    /// 1 (a plain grid). Every sampled key is checked up front with its median value.
    ///
    /// # Errors
    /// As [`Sweep::new`]; no grid and no sampled key; `samples` 0 (or not 1 without
    /// sampled keys); a key sampled twice or both swept and sampled; a sampled key the
    /// schema rejects ([`SweepError::Value`]).
    pub fn new(
        scenario_text: &str,
        axes: Vec<SweepAxis>,
        sampled: Vec<SampleAxis>,
        samples: usize,
        seed: u64,
    ) -> Result<Self, SamplingError> {
        Self::with_matrix(scenario_text, axes, sampled, None, samples, seed)
    }

    /// As [`Study::new`], with a matrix key drawn from a multivariate normal (`matrix`,
    /// drawn after the scalar keys from the same per-sample generator), which counts as a
    /// sampled key.
    ///
    /// # Errors
    /// As [`Study::new`]; the matrix key also sampled or swept; its mean matrix rejected by
    /// the scenario schema ([`SweepError::Value`]).
    pub fn with_matrix(
        scenario_text: &str,
        axes: Vec<SweepAxis>,
        sampled: Vec<SampleAxis>,
        matrix: Option<MatrixNormal>,
        samples: usize,
        seed: u64,
    ) -> Result<Self, SamplingError> {
        let base: Table = toml::from_str(scenario_text)
            .map_err(|e| SweepError::Scenario(e.to_string().trim().to_string()))?;
        let any_sampled = !sampled.is_empty() || matrix.is_some();
        if !any_sampled && axes.is_empty() {
            return Err(SamplingError::Samples("give a --set grid or --sample keys".into()));
        }
        if !any_sampled && samples != 1 {
            return Err(SamplingError::Samples(format!(
                "--samples {samples} without any --sample KEY=DIST"
            )));
        }
        if samples == 0 {
            return Err(SamplingError::Samples("--samples: must be at least 1, got 0".into()));
        }
        for (i, s) in sampled.iter().enumerate() {
            if sampled[..i].iter().any(|o| o.key == s.key) {
                return Err(SamplingError::DuplicateKey {
                    key: s.key.clone(),
                    message: "sampled twice",
                });
            }
            if axes.iter().any(|a| a.key == s.key) {
                return Err(SamplingError::DuplicateKey {
                    key: s.key.clone(),
                    message: "both sampled and swept",
                });
            }
            check_key_value(&base, &s.key, &Value::Float(s.distribution.median()))?;
        }
        if let Some(m) = &matrix {
            if sampled.iter().any(|s| s.key == m.key) || axes.iter().any(|a| a.key == m.key) {
                return Err(SamplingError::DuplicateKey {
                    key: m.key.clone(),
                    message: "both sampled and swept, or sampled twice",
                });
            }
            check_key_value(&base, &m.key, &MatrixNormal::toml_value(&m.mean))?;
        }
        let grid = if axes.is_empty() { None } else { Some(Sweep::new(scenario_text, axes)?) };
        Ok(Study { base, grid, sampled, matrix, samples, seed })
    }

    /// The matrix key drawn from a multivariate normal, if any.
    pub fn matrix(&self) -> Option<&MatrixNormal> {
        self.matrix.as_ref()
    }

    /// Whether any key is sampled (scalar or matrix).
    pub fn is_sampled(&self) -> bool {
        !self.sampled.is_empty() || self.matrix.is_some()
    }

    /// The names of the sampled values of a sample, in the order of
    /// [`Study::sample_values`]: the scalar keys, then the matrix key's entries
    /// (`KEY[a,b]`).
    pub fn sample_columns(&self) -> Vec<String> {
        let mut names: Vec<String> = self.sampled.iter().map(|s| s.key.clone()).collect();
        if let Some(m) = &self.matrix {
            names.extend(m.columns());
        }
        names
    }

    /// The scalar draws and the matrix draw (`Some(None)`: no positive definite draw).
    fn draws(&self, sample: usize) -> (Vec<f64>, Option<Option<MatrixDraw>>) {
        let mut rng = SampleRng::for_sample(self.seed, sample as u64);
        let scalars = self.sampled.iter().map(|s| s.distribution.draw(&mut rng)).collect();
        let matrix = self.matrix.as_ref().map(|m| m.draw(&mut rng));
        (scalars, matrix)
    }

    /// The grid's keys and values (empty without a grid).
    pub fn axes(&self) -> &[SweepAxis] {
        self.grid.as_ref().map_or(&[], |g| g.axes())
    }

    /// The sampled keys.
    pub fn sampled(&self) -> &[SampleAxis] {
        &self.sampled
    }

    /// Samples per grid point.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Number of grid points (1 without a grid).
    pub fn grid_len(&self) -> usize {
        self.grid.as_ref().map_or(1, |g| g.len())
    }

    /// Number of points: grid points × samples.
    pub fn len(&self) -> usize {
        self.grid_len() * self.samples
    }

    /// Whether the study is empty (never, for a built study).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// `(grid point, sample)` of point `index`.
    ///
    /// # Panics
    /// `index >= self.len()` (a caller bug).
    #[track_caller]
    pub fn split(&self, index: usize) -> (usize, usize) {
        assert!(index < self.len(), "study point {index} of {}", self.len());
        (index / self.samples, index % self.samples)
    }

    /// `(key, value label)` of each grid axis at point `index`.
    #[track_caller]
    pub fn grid_assignments(&self, index: usize) -> Vec<(String, String)> {
        let (g, _) = self.split(index);
        self.grid.as_ref().map_or_else(Vec::new, |grid| grid.assignments(g))
    }

    /// The value index of each grid axis at point `index`.
    #[track_caller]
    pub fn grid_indices(&self, index: usize) -> Vec<usize> {
        let (g, _) = self.split(index);
        self.grid.as_ref().map_or_else(Vec::new, |grid| grid.indices(g))
    }

    /// The sampled values of sample `sample`, named by [`Study::sample_columns`]: the
    /// scalar keys' draws, then the matrix key's entries (NaN when no draw was positive
    /// definite; [`Study::document`] then fails).
    pub fn sample_values(&self, sample: usize) -> Vec<f64> {
        let (mut values, matrix) = self.draws(sample);
        if let (Some(m), Some(draw)) = (&self.matrix, matrix) {
            match draw {
                Some((v, _)) => values.extend(v.iter()),
                None => values.extend(std::iter::repeat(f64::NAN).take(m.names.len())),
            }
        }
        values
    }

    /// The scenario document of point `index`: the grid point's, with the sampled keys set.
    ///
    /// # Errors
    /// Keys that cannot be set together.
    #[track_caller]
    pub fn document(&self, index: usize) -> Result<Table, SweepError> {
        let (g, s) = self.split(index);
        let mut doc = match &self.grid {
            Some(grid) => grid.document(g)?,
            None => self.base.clone(),
        };
        let (scalars, matrix) = self.draws(s);
        for (axis, x) in self.sampled.iter().zip(scalars) {
            set_key(&mut doc, &axis.key, Value::Float(x))?;
        }
        if let (Some(m), Some(draw)) = (&self.matrix, matrix) {
            let Some((_, k)) = draw else {
                return Err(SweepError::Value {
                    key: m.key.clone(),
                    value: format!("identify({})", m.source),
                    message: format!(
                        "no positive definite draw in {MAX_MATRIX_REDRAWS} tries for sample {s}"
                    ),
                });
            };
            set_key(&mut doc, &m.key, MatrixNormal::toml_value(&k))?;
        }
        Ok(doc)
    }

    /// The parsed scenario of point `index`.
    ///
    /// # Errors
    /// As [`Study::document`], or values the schema rejects ([`SweepError::Value`] naming
    /// every key of the point).
    #[track_caller]
    pub fn spec(&self, index: usize) -> Result<ScenarioSpec, SweepError> {
        let doc = self.document(index)?;
        to_spec(doc).map_err(|message| {
            let (_, s) = self.split(index);
            let (mut keys, mut values): (Vec<_>, Vec<_>) =
                self.grid_assignments(index).into_iter().unzip();
            for (column, x) in self.sample_columns().into_iter().zip(self.sample_values(s)) {
                keys.push(column);
                values.push(x.to_string());
            }
            SweepError::Value { key: keys.join(", "), value: values.join(", "), message }
        })
    }
}

/// Shard `index` of `count`: a deterministic, balanced slice of a study's points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// Zero-based shard index, `< count`.
    pub index: usize,
    /// Number of shards (≥ 1).
    pub count: usize,
}

impl Shard {
    /// The whole study as one shard.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Parses `i/n` (zero-based `i`, `0 ≤ i < n`).
    ///
    /// # Errors
    /// Not two integers separated by `/`, `n` = 0 or `i ≥ n`.
    pub fn parse(text: &str) -> Result<Self, SamplingError> {
        let bad = |message: String| SamplingError::Shard { text: text.into(), message };
        let (i, n) = text.split_once('/').ok_or_else(|| bad("expected i/n".into()))?;
        let parse = |s: &str| {
            s.trim().parse::<usize>().map_err(|_| bad(format!("`{}` is not an index", s.trim())))
        };
        Shard::new(parse(i)?, parse(n)?).map_err(bad)
    }

    /// Shard `index` of `count`.
    ///
    /// # Errors
    /// `count` = 0 or `index ≥ count`, with a message saying so.
    pub fn new(index: usize, count: usize) -> Result<Self, String> {
        if count == 0 {
            return Err("the shard count must be at least 1".into());
        }
        if index >= count {
            return Err(format!("shard index {index} must be below the count {count} (0-based)"));
        }
        Ok(Shard { index, count })
    }

    /// The points `[start, end)` of this shard among `total`: consecutive slices whose
    /// sizes differ by at most one, the larger first.
    pub fn range(&self, total: usize) -> std::ops::Range<usize> {
        let (q, r) = (total / self.count, total % self.count);
        let start = self.index * q + self.index.min(r);
        start..start + q + usize::from(self.index < r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 2-DoF base with a full K̂ and a correlated covariance of its three entries.
    fn two_dof() -> MatrixNormal {
        let joints = ["base_z".to_string(), "base_roll".to_string()];
        let mean = DMatrix::from_row_slice(2, 2, &[1.0e5, 2.0e3, 2.0e3, 3.0e4]);
        let names: Vec<String> =
            ["K[base_z,base_z]", "K[base_z,base_roll]", "K[base_roll,base_roll]"]
                .map(String::from)
                .to_vec();
        let sd = DVector::from_vec(vec![2.0e3, 5.0e2, 6.0e2]);
        let corr = DMatrix::from_row_slice(3, 3, &[1.0, 0.5, -0.3, 0.5, 1.0, 0.2, -0.3, 0.2, 1.0]);
        let c = DMatrix::from_fn(3, 3, |i, j| corr[(i, j)] * sd[i] * sd[j]);
        MatrixNormal::new("plant.base_stiffness", "id.json", &joints, mean, &names, c).unwrap()
    }

    /// The draws of a matrix key have the identified mean and covariance (20,000 draws:
    /// the means to 4 standard errors, each covariance entry to 5 % of its scale), are
    /// symmetric, and keep an entry that was not estimated at K̂.
    #[test]
    fn matrix_normal_draws_have_the_identified_mean_and_covariance() {
        let d = two_dof();
        let n = 20_000;
        let draws: Vec<DVector<f64>> = (0..n)
            .map(|s| {
                let (v, k) = d.draw(&mut SampleRng::for_sample(3, s)).unwrap();
                assert_eq!(k[(0, 1)], k[(1, 0)]);
                assert_eq!((k[(0, 0)], k[(0, 1)], k[(1, 1)]), (v[0], v[1], v[2]));
                v
            })
            .collect();
        let mean = draws.iter().fold(DVector::zeros(3), |a, v| a + v) / n as f64;
        let c = d.covariance();
        for (k, centre) in [1.0e5, 2.0e3, 3.0e4].iter().enumerate() {
            let se = (c[(k, k)] / n as f64).sqrt();
            assert!((mean[k] - centre).abs() < 4.0 * se, "entry {k}: {} vs {centre}", mean[k]);
        }
        let cov = draws.iter().fold(DMatrix::zeros(3, 3), |a, v| {
            let e = v - &mean;
            a + &e * e.transpose()
        }) / (n - 1) as f64;
        for i in 0..3 {
            for j in 0..3 {
                let scale = (c[(i, i)] * c[(j, j)]).sqrt();
                assert!((cov[(i, j)] - c[(i, j)]).abs() < 0.05 * scale, "C[{i},{j}]");
            }
        }
        assert_eq!(d.columns()[1], "plant.base_stiffness[base_z,base_roll]");
        // A diagonal-only fit: the off-diagonal entry stays at K̂.
        let joints = ["base_z".to_string(), "base_roll".to_string()];
        let diag = MatrixNormal::new(
            "plant.base_stiffness",
            "id.json",
            &joints,
            d.mean().clone(),
            &["K[base_roll,base_roll]".to_string()],
            DMatrix::from_element(1, 1, 1.0e4),
        )
        .unwrap();
        let (_, k) = diag.draw(&mut SampleRng::for_sample(1, 0)).unwrap();
        assert_eq!((k[(0, 0)], k[(0, 1)]), (1.0e5, 2.0e3));
    }

    /// Draws that are not positive definite are redrawn: with a standard deviation as
    /// large as K̂ every accepted draw is SPD; with K̂ itself indefinite none is, and the
    /// sample reports it instead of a matrix.
    #[test]
    fn matrix_normal_draws_are_positive_definite_or_reported() {
        let joints = ["a".to_string()];
        let name = ["K[a,a]".to_string()];
        let wide = MatrixNormal::new(
            "k",
            "f",
            &joints,
            DMatrix::from_element(1, 1, 1.0),
            &name,
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        for s in 0..500 {
            let (v, _) = wide.draw(&mut SampleRng::for_sample(9, s)).unwrap();
            assert!(v[0] > 0.0);
        }
        let hopeless = MatrixNormal::new(
            "k",
            "f",
            &joints,
            DMatrix::from_element(1, 1, -1.0e6),
            &name,
            DMatrix::from_element(1, 1, 1.0),
        )
        .unwrap();
        assert!(hopeless.draw(&mut SampleRng::for_sample(9, 0)).is_none());
    }

    /// Bad identify.json contents name the field.
    #[test]
    fn matrix_normal_refuses_bad_fields() {
        let joints = ["a".to_string(), "b".to_string()];
        let k = DMatrix::identity(2, 2);
        let names = ["K[a,b]".to_string()];
        let c = DMatrix::from_element(1, 1, 1.0);
        let err = |mean: DMatrix<f64>, names: &[String], c: DMatrix<f64>| {
            MatrixNormal::new("k", "f.json", &joints, mean, names, c).unwrap_err().to_string()
        };
        assert!(err(DMatrix::identity(3, 3), &names, c.clone())
            .contains("`stiffness`: 3×3, expected 2×2"));
        let asym = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        assert!(err(asym, &names, c.clone()).contains("`stiffness` is not symmetric"));
        assert!(
            err(k.clone(), &["K[a,z]".to_string()], c.clone()).contains("`K[a,z]` is not K[a,b]")
        );
        assert!(err(k.clone(), &[], DMatrix::zeros(0, 0)).contains("`parameters`: empty"));
        assert!(err(k.clone(), &names, DMatrix::from_element(1, 1, -1.0))
            .contains("not positive semi-definite"));
        assert!(
            err(k.clone(), &names, DMatrix::from_element(1, 1, f64::NAN)).contains("not finite")
        );
        assert!(err(k, &names, DMatrix::identity(2, 2)).contains("`covariance`: 2×2, expected 1×1"));
    }

    #[test]
    fn distributions_parse_and_bad_ones_name_the_parameter() {
        assert_eq!(
            Distribution::parse("normal(1, 0.1)"),
            Ok(Distribution::Normal { mean: 1.0, std_dev: 0.1 })
        );
        assert_eq!(
            Distribution::parse(" uniform( -1 ,2 )"),
            Ok(Distribution::Uniform { low: -1.0, high: 2.0 })
        );
        let e = |t: &str| Distribution::parse(t).unwrap_err();
        assert!(
            e("normal(1, -0.1)").contains("σ must be ≥ 0, got -0.1"),
            "{}",
            e("normal(1,-0.1)")
        );
        assert!(e("uniform(2, 1)").contains("a < b"));
        assert!(e("gamma(1, 2)").contains("unknown distribution `gamma`"));
        assert!(e("normal(1)").contains("takes two numbers, got 1"));
        assert!(e("normal(1, x)").contains("`x` is not a number"));
        assert!(e("normal(nan, 1)").contains("finite"));
        assert!(e("normal(1, 2").contains("missing `)`"));
        let a = SampleAxis::parse("plant.payload.mass=lognormal(0, 0.1)").unwrap();
        assert_eq!(a.key, "plant.payload.mass");
        assert!(SampleAxis::parse("plant.payload.mass").is_err());
    }

    /// Moments of many draws match the distributions' (4σ of the estimator).
    #[test]
    fn draws_have_the_distributions_moments() {
        let n = 20_000;
        let moments = |d: Distribution| {
            let xs: Vec<f64> =
                (0..n).map(|s| d.draw(&mut SampleRng::for_sample(11, s as u64))).collect();
            let mean = xs.iter().sum::<f64>() / n as f64;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            (xs, mean, var)
        };
        let (_, mean, var) = moments(Distribution::Normal { mean: 2.0, std_dev: 0.5 });
        assert!((mean - 2.0).abs() < 4.0 * 0.5 / (n as f64).sqrt(), "{mean}");
        assert!((var - 0.25).abs() < 4.0 * 0.25 * (2.0 / n as f64).sqrt(), "{var}");
        let (xs, mean, var) = moments(Distribution::Uniform { low: 1.0, high: 3.0 });
        assert!(xs.iter().all(|x| (1.0..3.0).contains(x)));
        assert!((mean - 2.0).abs() < 4.0 * (1.0f64 / 3.0).sqrt() / (n as f64).sqrt());
        assert!((var - 1.0 / 3.0).abs() < 0.02, "{var}");
        let (xs, _, _) = moments(Distribution::LogNormal { log_mean: 0.5, log_std_dev: 0.2 });
        let logs: Vec<f64> = xs.iter().map(|x| x.ln()).collect();
        let log_mean = logs.iter().sum::<f64>() / n as f64;
        assert!((log_mean - 0.5).abs() < 4.0 * 0.2 / (n as f64).sqrt(), "{log_mean}");
    }

    #[test]
    fn a_samples_values_depend_only_on_seed_and_index() {
        let d = Distribution::Normal { mean: 0.0, std_dev: 1.0 };
        let a = d.draw(&mut SampleRng::for_sample(5, 42));
        assert_eq!(a.to_bits(), d.draw(&mut SampleRng::for_sample(5, 42)).to_bits());
        assert_ne!(a, d.draw(&mut SampleRng::for_sample(5, 43)));
        assert_ne!(a, d.draw(&mut SampleRng::for_sample(6, 42)));
    }

    #[test]
    fn shards_are_balanced_disjoint_and_cover_the_study() {
        for total in [0, 1, 7, 10, 101] {
            for count in 1..=12 {
                let ranges: Vec<_> =
                    (0..count).map(|i| Shard::new(i, count).unwrap().range(total)).collect();
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges[count - 1].end, total);
                for w in ranges.windows(2) {
                    assert_eq!(w[0].end, w[1].start);
                }
                let sizes: Vec<usize> = ranges.iter().map(|r| r.len()).collect();
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "{total}/{count}: {sizes:?}");
            }
        }
        assert_eq!(Shard::parse("2/4"), Ok(Shard { index: 2, count: 4 }));
        for bad in ["4/4", "1/0", "a/2", "1", "-1/2"] {
            assert!(Shard::parse(bad).is_err(), "`{bad}` parsed");
        }
    }

    #[test]
    fn a_study_checks_its_keys_up_front() {
        let text = crate::scenario::PAPER_SIM1;
        let s = |a: &str| vec![SampleAxis::parse(a).unwrap()];
        let err = Study::new(text, vec![], s("plant.nonsense=normal(1, 0.1)"), 10, 1).unwrap_err();
        assert!(err.to_string().contains("plant.nonsense"), "{err}");
        let err = Study::new(text, vec![], s("plant.base_stiffness_scale=normal(1, 0.1)"), 0, 1)
            .unwrap_err();
        assert!(err.to_string().contains("--samples"), "{err}");
        let grid = vec![SweepAxis::parse("plant.base_stiffness_scale=1,2").unwrap()];
        let err = Study::new(text, grid, s("plant.base_stiffness_scale=normal(1, 0.1)"), 3, 1)
            .unwrap_err();
        assert!(err.to_string().contains("both sampled and swept"), "{err}");
    }
}
