//! A stable-toolchain fuzz harness for the model TOML, overlay, URDF, scenario and sweep
//! `--set` parsers (cargo-fuzz needs nightly). Each execution takes a shipped file from `models/` or
//! `scenarios/` (or a previously found crash), applies random mutations — bit flips, byte
//! insertions and deletions, tokens such as `nan`, chunk copies, splices with other files,
//! truncation — and feeds it to the parser and builder of its kind (a scenario is also
//! built on the paper model and run for one control step), catching panics with
//! `std::panic::catch_unwind`. Every panicking input is saved under
//! `crates/flexbase/tests/fuzz_corpus/`, which the integration tests replay.
//!
//! ```sh
//! cargo run --release -p flexbase --example fuzz_parsers -- 1000000 [SEED]
//! ```
//!
//! Exits 1 if any input panicked.

#[path = "../tests/integration/fuzz_targets.rs"]
mod fuzz_targets;

use std::collections::hash_map::DefaultHasher;
use std::hash::{Hash, Hasher};
use std::panic::{self, AssertUnwindSafe};
use std::path::PathBuf;
use std::time::Instant;

use fuzz_targets::{Fixtures, Kind, Mutator, SEEDS};

fn main() {
    let mut args = std::env::args().skip(1);
    let executions: u64 = match args.next().map(|a| a.parse()) {
        None => 100_000,
        Some(Ok(n)) => n,
        Some(Err(e)) => {
            eprintln!("usage: fuzz_parsers [EXECUTIONS] [SEED]: {e}");
            std::process::exit(2);
        }
    };
    let seed: u64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0x5EED);
    let corpus = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus");

    // Silence the default hook (one line per panic is printed below instead).
    panic::set_hook(Box::new(|_| {}));
    let fixtures = Fixtures::new();
    let mut rng = Mutator::new(seed);
    let (mut panics, start) = (0u64, Instant::now());
    let mut input = Vec::new();
    for i in 0..executions {
        let (kind, _, text) = SEEDS[rng.below(SEEDS.len())];
        // Mostly the seed's own parser, sometimes another one (cross-format confusion).
        let kind = if rng.below(8) == 0 { Kind::ALL[rng.below(Kind::ALL.len())] } else { kind };
        input.clear();
        input.extend_from_slice(text.as_bytes());
        rng.mutate(&mut input);
        let result = panic::catch_unwind(AssertUnwindSafe(|| fixtures.run(kind, &input)));
        if let Err(payload) = result {
            panics += 1;
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            let mut h = DefaultHasher::new();
            input.hash(&mut h);
            let path = corpus.join(format!("{}-{:016x}.bin", kind.name(), h.finish()));
            let _ = std::fs::create_dir_all(&corpus);
            match std::fs::write(&path, &input) {
                Ok(()) => eprintln!("execution {i}: panic `{message}` saved as {}", path.display()),
                Err(e) => eprintln!("execution {i}: panic `{message}`; could not save: {e}"),
            }
        }
        if (i + 1) % 100_000 == 0 {
            eprintln!(
                "{} executions, {panics} panics, {:.0} exec/s",
                i + 1,
                (i + 1) as f64 / start.elapsed().as_secs_f64()
            );
        }
    }
    println!(
        "{executions} executions (seed {seed}), {panics} panics, {:.1} s",
        start.elapsed().as_secs_f64()
    );
    if panics > 0 {
        std::process::exit(1);
    }
}
