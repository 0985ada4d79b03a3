//! `flexbase tracking`: the tracking study's files, its numbers against a direct simulation,
//! and its refusals (exit 2, naming the flag).

use std::process::{Command, Output};

fn flexbase(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_flexbase")).args(args).output().unwrap();
    let code = out.status.code().expect("flexbase was killed by a signal");
    assert_ne!(code, 101, "flexbase panicked: {}", String::from_utf8_lossy(&out.stderr));
    out
}

/// The paper's sinusoid at 0.25 Hz: nine runs; tracking.csv, summary.json (its keys),
/// summary.md and the figures; the acceleration feed-forward's rms error at least 5× below
/// none's for the proposed controller, energy residuals below 10⁻¹⁰ J, and the first base
/// mode of the reconstructed model (K_b = 10⁴ N·m/rad on about 125 kg·m²) near 1.4 Hz.
#[test]
fn tracking_writes_its_table_and_figures() {
    let dir = tempdir("tracking");
    let out = flexbase(&[
        "tracking",
        "paper_sinusoid",
        "--frequency",
        "0.25",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    for file in [
        "tracking.csv",
        "summary.json",
        "summary.md",
        "tracking_error_0_25Hz.png",
        "tracking_error_0_25Hz.svg",
        "base_deflection_0_25Hz.png",
    ] {
        assert!(dir.join(file).is_file(), "{file} missing");
    }
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let f1 = doc["first_base_mode_hz"].as_f64().unwrap();
    assert!((1.2..1.6).contains(&f1), "first base mode {f1} Hz");
    let runs = doc["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 9);
    let keys: Vec<&str> = runs[0].as_object().unwrap().keys().map(String::as_str).collect();
    for key in [
        "frequency_hz",
        "frequency_over_first_base_mode",
        "variant",
        "feedforward",
        "e_t_rms_m",
        "e_t_max_m",
        "e_r_rms_rad",
        "e_r_max_rad",
        "base_estimate_gap_rms",
        "energy_residual_max_j",
    ] {
        assert!(keys.contains(&key), "summary.json runs lack `{key}`: {keys:?}");
    }
    let rms = |v: &str, ff: &str| {
        runs.iter()
            .find(|r| r["variant"] == v && r["feedforward"] == ff)
            .and_then(|r| r["e_t_rms_m"].as_f64())
            .unwrap()
    };
    assert!(rms("proposed", "acceleration") < rms("proposed", "none") / 5.0);
    for r in runs {
        assert!(r["energy_residual_max_j"].as_f64().unwrap() < 1e-10, "{r}");
    }
    let csv = std::fs::read_to_string(dir.join("tracking.csv")).unwrap();
    assert_eq!(csv.lines().count(), 10);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A scenario without a sinusoid target, a frequency out of range or not a number: exit 2,
/// naming what is wrong.
#[test]
fn tracking_refuses_bad_input_naming_it() {
    for (args, needle) in [
        (vec!["tracking", "paper_sim1"], "`sinusoid`"),
        (vec!["tracking", "paper_sinusoid", "--frequency", "0"], "--frequency: 0 Hz"),
        (vec!["tracking", "paper_sinusoid", "--frequency", "fast"], "--frequency: `fast`"),
        (vec!["tracking", "paper_sinusoid", "--frequency", "1,1,1,1,1,1,1,1,1"], "at most 8"),
    ] {
        let out = flexbase(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("flexbase-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}
