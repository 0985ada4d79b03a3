//! The parser fuzz targets and their seeds, shared by the stable fuzz harness
//! (`examples/fuzz_parsers.rs`, which includes this file by path), the property tests and
//! the corpus replay test. A target returns normally on any input — `Ok` or a typed
//! error — and a panic is a bug.

// Included by two crates (the integration tests and the example); each uses a subset.
#![allow(dead_code)]

use flexbase::io::{apply_overlay, model_from_toml_str, model_from_urdf_str, spec_from_urdf_str};
use flexbase::scenario::ScenarioSpec;
use flexbase::Model;
use nalgebra::DVector;

/// Which parser an input is meant for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A flexbase TOML model file.
    ModelToml,
    /// A TOML overlay (applied to the shipped URDF `bench_1p3`).
    Overlay,
    /// A URDF file (alone and with the shipped overlay).
    Urdf,
    /// A scenario file (parsed, then built on the paper model, then one control step).
    Scenario,
    /// A `flexbase sweep --set KEY=V1,V2,…` assignment (parsed, then set on the paper
    /// scenario, each point parsed and built on the paper model).
    SweepSet,
}

impl Kind {
    /// All kinds.
    pub const ALL: [Kind; 5] =
        [Kind::ModelToml, Kind::Overlay, Kind::Urdf, Kind::Scenario, Kind::SweepSet];
    /// A short name for corpus file names.
    pub fn name(self) -> &'static str {
        match self {
            Kind::ModelToml => "model",
            Kind::Overlay => "overlay",
            Kind::Urdf => "urdf",
            Kind::Scenario => "scenario",
            Kind::SweepSet => "sweep",
        }
    }
}

/// The shipped files, the seeds of every mutation.
pub const SEEDS: &[(Kind, &str, &str)] = &[
    (
        Kind::ModelToml,
        "models/paper_planar.toml",
        include_str!("../../../../models/paper_planar.toml"),
    ),
    (
        Kind::Overlay,
        "models/bench_1p3.overlay.toml",
        include_str!("../../../../models/bench_1p3.overlay.toml"),
    ),
    (
        Kind::Overlay,
        "models/bench_6p7.overlay.toml",
        include_str!("../../../../models/bench_6p7.overlay.toml"),
    ),
    (Kind::Urdf, "models/bench_1p3.urdf", include_str!("../../../../models/bench_1p3.urdf")),
    (Kind::Urdf, "models/bench_6p7.urdf", include_str!("../../../../models/bench_6p7.urdf")),
    (
        Kind::Overlay,
        "models/panda_mobile_6dof.overlay.toml",
        include_str!("../../../../models/panda_mobile_6dof.overlay.toml"),
    ),
    (
        Kind::Urdf,
        "models/panda_mobile_3dof.urdf",
        include_str!("../../../../models/panda_mobile_3dof.urdf"),
    ),
    (
        Kind::Scenario,
        "scenarios/panda3_wrench_proposed.toml",
        include_str!("../../../../scenarios/panda3_wrench_proposed.toml"),
    ),
    (
        Kind::Scenario,
        "scenarios/paper_sim1.toml",
        include_str!("../../../../scenarios/paper_sim1.toml"),
    ),
    (
        Kind::Scenario,
        "scenarios/paper_sim2.toml",
        include_str!("../../../../scenarios/paper_sim2.toml"),
    ),
    (
        Kind::Scenario,
        "scenarios/paper_mismatch.toml",
        include_str!("../../../../scenarios/paper_mismatch.toml"),
    ),
    (
        Kind::Scenario,
        "scenarios/paper_heavy_arm.toml",
        include_str!("../../../../scenarios/paper_heavy_arm.toml"),
    ),
    (
        Kind::Scenario,
        "scenarios/paper_soft_base.toml",
        include_str!("../../../../scenarios/paper_soft_base.toml"),
    ),
    (Kind::SweepSet, "--set", "plant.base_stiffness_scale=0.5,1,1.5"),
    (Kind::SweepSet, "--set", "controller.variant=proposed,reference,ideal"),
    (Kind::SweepSet, "--set", "controller.stiffness=[100;100;50],[[100;0;0];[0;100;0];[0;0;50]]"),
    (Kind::SweepSet, "--set", "controller.stiffness[2]=10,1e4,nan"),
    (Kind::SweepSet, "--set", "initial.theta=[0.1,0.2,0.3],[-0.5;1.7;1.9]"),
    (Kind::SweepSet, "--set", "simulation.duration=1,'2',\"x\",true"),
];

/// The seeds of one kind.
pub fn seeds_of(kind: Kind) -> impl Iterator<Item = &'static str> {
    SEEDS.iter().filter(move |s| s.0 == kind).map(|s| s.2)
}

/// Fixed inputs of the targets, built once.
pub struct Fixtures {
    paper: Model,
    bench_urdf: &'static str,
    bench_overlay: &'static str,
}

impl Fixtures {
    /// Builds the paper model once.
    pub fn new() -> Self {
        Self {
            paper: flexbase::builtin::paper_model(),
            bench_urdf: include_str!("../../../../models/bench_1p3.urdf"),
            bench_overlay: include_str!("../../../../models/bench_1p3.overlay.toml"),
        }
    }

    /// Feeds `input` (lossily decoded as UTF-8) to the target of `kind`.
    pub fn run(&self, kind: Kind, input: &[u8]) {
        let text = String::from_utf8_lossy(input);
        let text = text.as_ref();
        match kind {
            Kind::ModelToml => {
                let _ = model_from_toml_str(text);
            }
            Kind::Overlay => {
                if let Ok(mut spec) = spec_from_urdf_str(self.bench_urdf) {
                    if apply_overlay(&mut spec, text).is_ok() {
                        let _ = spec.build();
                    }
                }
            }
            Kind::Urdf => {
                let _ = model_from_urdf_str(text, None);
                let _ = model_from_urdf_str(text, Some(self.bench_overlay));
            }
            Kind::Scenario => self.scenario(text),
            Kind::SweepSet => self.sweep(text),
        }
    }

    /// Feeds `input` to every target.
    pub fn run_all(&self, input: &[u8]) {
        for kind in Kind::ALL {
            self.run(kind, input);
        }
    }

    fn sweep(&self, text: &str) {
        use flexbase::sweep::{Sweep, SweepAxis};
        let Ok(axis) = SweepAxis::parse(text) else { return };
        let _ = axis.labels();
        let Ok(sweep) = Sweep::new(flexbase::scenario::PAPER_SIM1, vec![axis]) else { return };
        for index in 0..sweep.len().min(4) {
            let _ = sweep.assignments(index);
            if let Ok(spec) = sweep.spec(index) {
                let _ = spec.build(self.paper.clone());
            }
        }
    }

    fn scenario(&self, text: &str) {
        let Ok(spec) = ScenarioSpec::from_toml_str(text) else { return };
        let _ = spec.model_ref();
        let Ok(mut s) = spec.build(self.paper.clone()) else { return };
        let m = s.plant.base_dof();
        let n = s.plant.arm_dof();
        if s.q0.len() != m + n || s.controller.model().arm_dof() != n {
            return;
        }
        let theta: DVector<f64> = s.q0.rows(m, n).into_owned();
        let theta_dot: DVector<f64> = s.q_dot0.rows(m, n).into_owned();
        let base: DVector<f64> = s.q0.rows(0, m).into_owned();
        let target = s.inputs.target.offset.clone();
        if let Ok(out) = s.controller.step(&theta, &theta_dot, &target, Some(&base)) {
            assert!(out.tau.iter().all(|t| t.is_finite()), "Ok with a non-finite torque");
        }
    }
}

/// Deterministic mutations (a tiny SplitMix64 generator): bit flips, byte insertions and
/// deletions, repeated chunks and splices with another seed.
pub struct Mutator(u64);

impl Mutator {
    /// A mutator with a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }
    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// A uniform index below `n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// Applies 1–8 random mutations to `data` in place.
    pub fn mutate(&mut self, data: &mut Vec<u8>) {
        // Tokens that steer TOML, URDF and numbers toward interesting values.
        const TOKENS: &[&str] = &[
            "nan",
            "inf",
            "-inf",
            "-1.0",
            "0",
            "0.0",
            "1e308",
            "-1e308",
            "1e-320",
            "[]",
            "[[",
            "]]",
            "\"",
            "=",
            "\n",
            "{",
            "}",
            "<",
            ">",
            "/>",
            "</link>",
            "<joint",
            "\u{0}",
            "\u{feff}",
            "é",
            "[[links]]",
            "[[joints]]",
            "[base]",
            "[controller]",
            "true",
            "9999999999999999999999",
            "-0",
            ",",
            "#",
            "'''",
        ];
        let count = 1 + self.below(8);
        for _ in 0..count {
            let len = data.len();
            match self.below(8) {
                0 if len > 0 => {
                    let i = self.below(len);
                    data[i] ^= 1 << self.below(8);
                }
                1 => {
                    let i = self.below(len + 1);
                    data.insert(i, self.next_u64() as u8);
                }
                2 if len > 0 => {
                    let i = self.below(len);
                    let n = 1 + self.below((len - i).min(16));
                    data.drain(i..i + n);
                }
                3 => {
                    let i = self.below(len + 1);
                    let t = TOKENS[self.below(TOKENS.len())].as_bytes();
                    data.splice(i..i, t.iter().copied());
                }
                4 if len > 0 => {
                    // Replace a number-ish run with a token.
                    let i = self.below(len);
                    let mut j = i;
                    while j < len && (data[j].is_ascii_digit() || b".-+e".contains(&data[j])) {
                        j += 1;
                    }
                    let t = TOKENS[self.below(TOKENS.len())].as_bytes();
                    data.splice(i..j.max(i + 1).min(len), t.iter().copied());
                }
                5 if len > 0 => {
                    // Duplicate a chunk.
                    let i = self.below(len);
                    let n = 1 + self.below((len - i).min(64));
                    let chunk: Vec<u8> = data[i..i + n].to_vec();
                    let at = self.below(data.len() + 1);
                    data.splice(at..at, chunk);
                }
                6 => {
                    // Splice: a prefix of this input with a suffix of any seed.
                    let other = SEEDS[self.below(SEEDS.len())].2.as_bytes();
                    let cut = self.below(len + 1);
                    let from = self.below(other.len() + 1);
                    data.truncate(cut);
                    data.extend_from_slice(&other[from..]);
                }
                7 if len > 0 => {
                    data.truncate(self.below(len));
                }
                _ => {
                    let i = self.below(len + 1);
                    data.insert(i, b"\n ;:=[]{}<>\"'/\\#x0"[self.below(17)]);
                }
            }
        }
    }
}
