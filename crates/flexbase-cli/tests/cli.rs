//! Tests of the real `flexbase` binary: arguments, output, exit codes.

use std::path::PathBuf;
use std::process::{Command, Output};

use serde_json::Value;

/// A file of the workspace's `models/` directory.
fn model_file(name: &str) -> String {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models").join(name);
    root.to_str().unwrap().to_owned()
}

/// Runs `flexbase ARGS`; never a panic (exit code 101) or a signal.
fn flexbase(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_flexbase")).args(args).output().unwrap();
    let code = out.status.code().expect("flexbase was killed by a signal");
    assert_ne!(code, 101, "flexbase panicked: {}", String::from_utf8_lossy(&out.stderr));
    out
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[track_caller]
fn json_ok(args: &[&str]) -> Value {
    let out = flexbase(args);
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

#[track_caller]
fn fails_with_input_error(args: &[&str], needles: &[&str]) -> String {
    let out = flexbase(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(out.stdout.is_empty(), "nothing on stdout on error");
    for needle in needles {
        assert!(err.contains(needle), "stderr should mention `{needle}`: {err}");
    }
    err
}

fn numbers(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

const THETA0: &str = "0,-0.493617,1.739343,1.895866";

#[test]
fn inspect_paper_json_has_exactly_the_documented_keys_and_values() {
    let doc = json_ok(&["inspect", "paper", "--json", "--q", THETA0]);
    let mut keys: Vec<&str> = doc.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        [
            "base_dof",
            "dof",
            "frame",
            "gravity",
            "jacobian",
            "joints",
            "kinetic_energy",
            "mass_matrix",
            "nonlinear_effects",
            "potential_energy"
        ]
    );
    assert_eq!(doc["dof"], 4);
    assert_eq!(doc["base_dof"], 1);
    assert_eq!(doc["joints"], serde_json::json!(["base_tilt", "joint1", "joint2", "joint3"]));
    let frame = &doc["frame"];
    let mut frame_keys: Vec<&str> = frame.as_object().unwrap().keys().map(String::as_str).collect();
    frame_keys.sort_unstable();
    assert_eq!(frame_keys, ["name", "position", "rotation"]);
    assert_eq!(frame["name"], "tool");
    let p = numbers(&frame["position"]);
    assert!(
        (p[0] + 0.2369).abs() < 1e-4 && (p[1] - 1.4).abs() < 1e-4 && p[2].abs() < 1e-12,
        "{p:?}"
    );
    let rotation = frame["rotation"].as_array().unwrap();
    assert_eq!(rotation.len(), 3);
    assert!(rotation.iter().all(|r| r.as_array().unwrap().len() == 3));
    // Link 3 points down: the tool x axis is −y in the world.
    assert!((rotation[1][0].as_f64().unwrap() + 1.0).abs() < 1e-3);
    let jacobian = doc["jacobian"].as_array().unwrap();
    assert_eq!(jacobian.len(), 6);
    assert!(jacobian.iter().all(|r| r.as_array().unwrap().len() == 4));
    // Planar: every joint rotates about world z.
    assert_eq!(numbers(&jacobian[5]), [1.0, 1.0, 1.0, 1.0]);
    // θ₀ puts the total centre of mass above the base joint: no gravity torque there.
    let g = numbers(&doc["gravity"]);
    assert_eq!(g.len(), 4);
    assert!(g[0].abs() < 1e-3, "{g:?}");
    let m = doc["mass_matrix"].as_array().unwrap();
    assert_eq!(m.len(), 4);
    assert!(m.iter().all(|r| r.as_array().unwrap().len() == 4));
    // At rest: no velocity terms, no kinetic energy.
    let h = numbers(&doc["nonlinear_effects"]);
    assert!(h.iter().zip(&g).all(|(h, g)| (h - g).abs() < 1e-9), "{h:?} vs {g:?}");
    assert_eq!(doc["kinetic_energy"].as_f64(), Some(0.0));
    assert!(doc["potential_energy"].as_f64().unwrap().is_finite());
}

#[test]
fn negative_leading_values_are_accepted() {
    let doc =
        json_ok(&["inspect", "paper", "--json", "--q", "-0.49,1.74,1.90,0", "--v", "-1,0,0,0"]);
    assert_eq!(doc["dof"], 4);
    assert!(doc["kinetic_energy"].as_f64().unwrap() > 0.0);
    let same = json_ok(&["inspect", "paper", "--json", "--q=-0.49,1.74,1.90,0", "--v=-1,0,0,0"]);
    assert_eq!(doc, same);
}

#[test]
fn paper_model_file_is_the_builtin() {
    let file = model_file("paper_planar.toml");
    assert_eq!(
        json_ok(&["inspect", &file, "--json", "--q", THETA0]),
        json_ok(&["inspect", "paper", "--json", "--q", THETA0])
    );
}

#[test]
fn inspect_bench_6p7_urdf_with_overlay() {
    let (urdf, overlay) = (model_file("bench_6p7.urdf"), model_file("bench_6p7.overlay.toml"));
    let doc = json_ok(&["inspect", &urdf, "--overlay", &overlay, "--json"]);
    assert_eq!(doc["dof"], 13);
    assert_eq!(doc["base_dof"], 6);
    assert_eq!(doc["joints"][0], "base_x");
    assert_eq!(doc["frame"]["name"], "tool");
    // Arm joints 1, 3, 5, 7 sit 0.3 m apart above the platform; the tool 0.1 m beyond.
    let p = numbers(&doc["frame"]["position"]);
    assert!(p[0].abs() < 1e-12 && p[1].abs() < 1e-12 && (p[2] - 1.3).abs() < 1e-12, "{p:?}");
    assert_eq!(doc["mass_matrix"].as_array().unwrap().len(), 13);
    // A different frame by name: every URDF link is a frame.
    let doc = json_ok(&["inspect", &urdf, "--overlay", &overlay, "--json", "--frame", "platform"]);
    assert_eq!(numbers(&doc["frame"]["position"]), [0.0, 0.0, 0.0]);
}

#[test]
fn inspect_panda_mobile_models() {
    // The Panda on its 3-DoF and 6-DoF platform at the ready posture and x_b = 0: the tool
    // centre point 0.3069 m ahead of and 0.4869 m above panda_link0 (the DH chain plus the
    // hand's 0.1034 m, checked against the DH table in the library's tests), which sits on
    // the 0.5 m platform 0.2 m ahead of its centre; a symmetric mass matrix with positive
    // 2×2 principal minors whose heave entry is the total mass, 80 kg + the arm's 16.06 kg.
    let ready =
        "0,-0.7853981633974483,0,-2.356194490192345,0,1.5707963267948966,0.7853981633974483";
    for (stem, m) in [("panda_mobile_3dof", 3), ("panda_mobile_6dof", 6)] {
        let (urdf, overlay) =
            (model_file(&format!("{stem}.urdf")), model_file(&format!("{stem}.overlay.toml")));
        let q = format!("{}{ready}", "0,".repeat(m));
        let doc = json_ok(&["inspect", &urdf, "--overlay", &overlay, "--q", &q, "--json"]);
        assert_eq!(doc["dof"], m + 7);
        assert_eq!(doc["base_dof"], m);
        assert_eq!(doc["joints"][m], "panda_joint1");
        assert_eq!(doc["frame"]["name"], "tool");
        let p = numbers(&doc["frame"]["position"]);
        let want = [0.2 + 0.3069, 0.0, 0.5 + 0.4869];
        for i in 0..3 {
            assert!((p[i] - want[i]).abs() < 2e-4, "{stem}: tool at {p:?}, want ≈ {want:?}");
        }
        let mm: Vec<Vec<f64>> =
            doc["mass_matrix"].as_array().unwrap().iter().map(numbers).collect();
        let z = if m == 3 { 0 } else { 2 };
        assert!((mm[z][z] - 96.062132).abs() < 1e-9, "{stem}: M_zz = {}", mm[z][z]);
        for i in 0..m + 7 {
            assert!(mm[i][i] > 0.0, "{stem}: M[{i}][{i}] = {}", mm[i][i]);
            for j in 0..m + 7 {
                assert_eq!(mm[i][j], mm[j][i], "{stem}: M not symmetric at {i},{j}");
                assert!(
                    i == j || mm[i][i] * mm[j][j] > mm[i][j] * mm[i][j],
                    "{stem}: minor {i},{j}"
                );
            }
        }
    }
}

#[test]
fn text_output_is_readable_with_units() {
    let out = flexbase(&["inspect", "paper", "--q", THETA0]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let text = String::from_utf8(out.stdout).unwrap();
    for needle in
        ["paper_planar", "position (m, world)", "kinetic energy (J)", "mass matrix", "-0.236"]
    {
        assert!(text.contains(needle), "`{needle}` missing from:\n{text}");
    }
}

#[test]
fn wrong_length_q_names_both_lengths() {
    fails_with_input_error(&["inspect", "paper", "--q", "0,1,2"], &["--q", "expected 4", "got 3"]);
    fails_with_input_error(
        &["inspect", "paper", "--v", "0,1,2,3,4"],
        &["--v", "expected 4", "got 5"],
    );
}

#[test]
fn non_numbers_and_nan_in_q_are_rejected() {
    fails_with_input_error(&["inspect", "paper", "--q", "0,nan,0,0"], &["--q", "finite"]);
    fails_with_input_error(&["inspect", "paper", "--q", "0,inf,0,0"], &["--q", "finite"]);
    fails_with_input_error(&["inspect", "paper", "--q", "0,x,0,0"], &["--q", "`x`"]);
}

#[test]
fn unknown_frame_lists_the_available_ones() {
    fails_with_input_error(
        &["inspect", "paper", "--frame", "gripper"],
        &["gripper", "tool", "link3"],
    );
}

#[test]
fn missing_tool_frame_asks_for_one() {
    fails_with_input_error(&["inspect", &model_file("bench_6p7.urdf")], &["--frame", "tool"]);
}

#[test]
fn bad_files_are_input_errors_naming_the_file() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let garbage_toml = dir.join("garbage.toml");
    std::fs::write(&garbage_toml, "this is = = not TOML\n[[[").unwrap();
    let garbage_urdf = dir.join("garbage.urdf");
    std::fs::write(&garbage_urdf, "<robot name=\"x\"><link").unwrap();
    let bad_value = dir.join("nan_mass.toml");
    let paper = std::fs::read_to_string(model_file("paper_planar.toml")).unwrap();
    std::fs::write(&bad_value, paper.replacen("mass = 100.0", "mass = nan", 1)).unwrap();
    for path in [&garbage_toml, &garbage_urdf] {
        let path = path.to_str().unwrap();
        fails_with_input_error(&["inspect", path], &[path]);
    }
    let bad_value = bad_value.to_str().unwrap();
    fails_with_input_error(&["inspect", bad_value], &[bad_value, "links[1].mass"]);
    fails_with_input_error(&["inspect", "/nonexistent/model.toml"], &["/nonexistent/model.toml"]);
    fails_with_input_error(&["inspect", "robot.sdf"], &["robot.sdf", "paper"]);
    let overlay = garbage_toml.to_str().unwrap();
    fails_with_input_error(&["inspect", "paper", "--overlay", overlay], &["overlay", overlay]);
}

#[test]
fn overlay_that_breaks_the_model_is_an_input_error() {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let overlay = dir.join("negative_stiffness.overlay.toml");
    std::fs::write(
        &overlay,
        "[base]\njoints = [\"base_tilt\"]\nstiffness = [-1.0]\ndamping = [0.0]\n",
    )
    .unwrap();
    fails_with_input_error(
        &["inspect", "paper", "--overlay", overlay.to_str().unwrap()],
        &["positive definite"],
    );
}

#[test]
fn usage_errors_exit_with_2() {
    fails_with_input_error(&["inspect"], &["MODEL"]);
    fails_with_input_error(&["inspect", "paper", "--bogus"], &["--bogus"]);
    assert_eq!(flexbase(&["--help"]).status.code(), Some(0));
}

fn scenario_file(name: &str) -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios").join(name);
    p.to_str().unwrap().to_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("flexbase-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn torque_json_has_exactly_the_documented_keys() {
    let doc = json_ok(&[
        "torque",
        "paper",
        "--theta",
        "-0.49,1.74,1.9",
        "--theta-dot",
        "0.1,0,-0.1",
        "--json",
    ]);
    for key in [
        "variant",
        "tau",
        "tau_gravity",
        "tau_stiffness",
        "tau_damping",
        "base_estimate",
        "iterations",
        "converged",
        "residual",
        "contraction_estimate",
        "task_error",
    ] {
        assert!(doc.get(key).is_some(), "missing key {key}");
    }
    assert_eq!(doc["variant"], "proposed");
    assert_eq!(doc["iterations"], 3);
    let tau = numbers(&doc["tau"]);
    let parts: Vec<Vec<f64>> =
        ["tau_gravity", "tau_stiffness", "tau_damping"].iter().map(|k| numbers(&doc[*k])).collect();
    for i in 0..3 {
        assert!((tau[i] - parts.iter().map(|p| p[i]).sum::<f64>()).abs() < 1e-9);
    }
    let rho = doc["contraction_estimate"].as_f64().unwrap();
    assert!(rho > 0.1 && rho < 0.2, "contraction {rho}");
}

#[test]
fn torque_variants_and_iterations() {
    let reference = json_ok(&[
        "torque",
        "paper",
        "--theta",
        "-0.49,1.74,1.9",
        "--variant",
        "reference",
        "--json",
    ]);
    assert_eq!(numbers(&reference["base_estimate"]), vec![0.0]);
    let n0 =
        json_ok(&["torque", "paper", "--theta", "-0.49,1.74,1.9", "--iterations", "0", "--json"]);
    assert_eq!(
        numbers(&n0["tau"]),
        numbers(&reference["tau"]),
        "N = 0 is the reference controller"
    );
    let ideal = json_ok(&[
        "torque",
        "paper",
        "--theta",
        "-0.49,1.74,1.9",
        "--variant",
        "ideal",
        "--base-deflection",
        "-0.004",
        "--json",
    ]);
    assert_eq!(numbers(&ideal["base_estimate"]), vec![-0.004]);
    let target = json_ok(&[
        "torque",
        "paper",
        "--theta",
        "-0.49,1.74,1.9",
        "--target",
        "-0.1,1.4,-1.57",
        "--json",
    ]);
    assert_eq!(numbers(&target["task_error"]).len(), 3);
}

#[test]
fn torque_with_the_newton_estimator() {
    let theta = "-0.39,1.64,2.0";
    let fixed = json_ok(&["torque", "paper", "--theta", theta, "--json"]);
    assert_eq!(fixed["estimator"], "fixed_point");
    assert_eq!(fixed["newton_fallback"], Value::Null);
    let newton = json_ok(&["torque", "paper", "--theta", theta, "--estimator", "newton", "--json"]);
    assert_eq!(newton["estimator"], "newton");
    assert_eq!(newton["status"], "converged");
    assert_eq!(newton["iterations"], 2);
    assert_eq!(newton["newton_fallback"], Value::Null);
    assert!(newton["residual"].as_f64().unwrap() < 1e-13, "{newton}");
    // The same fixed point as the converged paper iteration, to rounding.
    let converged = json_ok(&["torque", "paper", "--theta", theta, "--iterations", "60", "--json"]);
    let (a, b) = (numbers(&newton["base_estimate"]), numbers(&converged["base_estimate"]));
    assert!((a[0] - b[0]).abs() < 1e-15, "{a:?} vs {b:?}");
    let one = json_ok(&[
        "torque",
        "paper",
        "--theta",
        theta,
        "--estimator",
        "newton",
        "--newton-steps",
        "1",
        "--json",
    ]);
    assert_eq!((one["estimator"].as_str(), one["iterations"].as_u64()), (Some("newton"), Some(1)));
    // A base too soft for the arm: Newton's Hessian is indefinite, the fixed point does not
    // contract either, the law falls back to x̄ = 0.
    let soft = scenario_file("paper_soft_base.toml");
    let doc = json_ok(&["torque", &soft, "--theta", theta, "--estimator", "newton", "--json"]);
    assert_eq!(doc["newton_fallback"], "indefinite_hessian");
    assert_eq!(doc["status"], "not_contracting");
    assert_eq!(numbers(&doc["base_estimate"]), vec![0.0]);
    let out = flexbase(&["torque", "paper", "--theta", theta, "--estimator", "newton"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("Newton, 2 steps"), "{text}");
    fails_with_input_error(
        &["torque", "paper", "--theta", theta, "--estimator", "gauss"],
        &["--estimator", "gauss"],
    );
    fails_with_input_error(
        &["torque", "paper", "--theta", theta, "--estimator", "fixed_point", "--newton-steps", "2"],
        &["--newton-steps"],
    );
    fails_with_input_error(
        &["torque", "paper", "--theta", theta, "--estimator", "newton", "--newton-steps", "1000"],
        &["newton_steps"],
    );
}

#[test]
fn torque_bad_input_exits_2() {
    fails_with_input_error(&["torque", "paper", "--theta", "1,2"], &["--theta", "3"]);
    fails_with_input_error(
        &["torque", "paper", "--theta", "1,2,3", "--target", "1,2"],
        &["--target"],
    );
    fails_with_input_error(
        &["torque", "paper", "--theta", "1,2,3", "--variant", "magic"],
        &["magic"],
    );
    fails_with_input_error(&["torque", "nosuch", "--theta", "1,2,3"], &["nosuch"]);
}

#[test]
fn check_reports_the_paper_assumptions() {
    let doc = json_ok(&["check", "paper", "--json", "--samples", "100"]);
    let alpha_g = doc["alpha_g"].as_f64().unwrap();
    assert!((alpha_g - 0.12).abs() < 0.01, "α_g = {alpha_g}");
    let rho = doc["local_final_target"]["contraction_factor"].as_f64().unwrap();
    assert!((rho - 0.14).abs() < 0.01, "local contraction {rho}");
    assert_eq!(doc["assumption1"], true);
    assert_eq!(doc["assumption2"], true);
}

#[test]
fn check_fails_for_a_too_soft_base() {
    let out = flexbase(&["check", &scenario_file("paper_soft_base.toml"), "--samples", "20"]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("assumption 1"));
}

#[test]
fn check_accepts_every_shipped_scenario() {
    // All but `paper_soft_base`, where Assumption 1 fails on purpose.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".toml") && n != "paper_soft_base.toml")
        .collect();
    names.sort();
    assert!(names.len() >= 16, "{names:?}");
    for name in &names {
        let out = flexbase(&["check", &scenario_file(name), "--samples", "20"]);
        assert_eq!(out.status.code(), Some(0), "{name}: {}", stderr(&out));
    }
}

#[test]
fn check_reports_both_assumptions_for_the_panda_on_both_bases() {
    for name in ["panda3_reach_proposed.toml", "panda6_reach_proposed.toml"] {
        let doc = json_ok(&["check", &scenario_file(name), "--json", "--samples", "100"]);
        let (alpha_g, alpha_c) =
            (doc["alpha_g"].as_f64().unwrap(), doc["alpha_c"].as_f64().unwrap());
        assert!(
            alpha_g > 0.0 && alpha_c > 0.0 && alpha_g + alpha_c < 1.0,
            "{name}: {alpha_g}, {alpha_c}"
        );
        assert_eq!(doc["assumption1"], true, "{name}");
        assert_eq!(doc["assumption2"], true, "{name}");
        let local = &doc["local_initial"];
        let rho = local["contraction_factor"].as_f64().unwrap();
        assert!(rho < alpha_g + alpha_c, "{name}: local factor {rho} above the sampled bound");
        assert!(local["h0_min_eigenvalue"].as_f64().unwrap() > 0.0, "{name}: x̄_b minimises V_0");
    }
}

#[test]
fn simulate_writes_trace_summary_and_figures() {
    let dir = temp_dir("simulate");
    let text = std::fs::read_to_string(scenario_file("paper_sim1.toml"))
        .unwrap()
        .replace("duration = 30.0", "duration = 2.0");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, text).unwrap();
    // Outputs go to a directory of their own (one holding other files is refused).
    let dir = dir.join("out");
    let out = flexbase(&["simulate", scenario.to_str().unwrap(), "--out", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let run = &summary["runs"][0];
    for key in ["name", "controller", "iterations", "steady_state", "energy_residual_max"] {
        assert!(run.get(key).is_some(), "missing {key}");
    }
    for key in ["e_t", "e_r", "x_b", "x_b_estimate"] {
        assert!(run["steady_state"].get(key).is_some(), "missing steady_state.{key}");
    }
    assert!(run["energy_residual_max"].as_f64().unwrap() < 1e-8);
    let csv = std::fs::read_to_string(dir.join("trace.csv")).unwrap();
    assert!(csv.starts_with("time [s],q_base_tilt [rad]"), "{}", &csv[..80]);
    assert_eq!(csv.lines().count(), 2002, "header + 2001 rows");
    for fig in [
        "error_translation.png",
        "error_translation.svg",
        "base_deflection.png",
        "energy_balance.png",
    ] {
        assert!(dir.join(fig).metadata().unwrap().len() > 1000, "{fig}");
    }
}

#[test]
fn paper_reproduces_every_claim() {
    let dir = temp_dir("paper");
    let out = flexbase(&["paper", "--out", dir.to_str().unwrap(), "--no-animation"]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let names: Vec<&str> =
        summary["runs"].as_array().unwrap().iter().map(|r| r["name"].as_str().unwrap()).collect();
    for name in
        ["sim1_proposed_n3", "sim1_reference", "sim1_ideal", "sim2_proposed_n3", "sim2_proposed_n5"]
    {
        assert!(names.contains(&name), "missing run {name}");
    }
    // Every claim reproduces but the paper's own numeric bound for N = 3 (1.8e-5 m), which
    // the reconstructed model misses by ~16 % (it measures ~2.1e-5 m, as the issue expects).
    for claim in summary["claims"].as_array().unwrap() {
        let strict = claim["claim"].as_str().unwrap().starts_with("the paper's bound");
        assert_eq!(claim["reproduced"], !strict, "{claim}");
    }
    for fig in [
        "fig3_postures",
        "fig4_position_x",
        "fig5_translational_error",
        "fig6_orientation_error",
        "fig7_base_deflection",
        "fig8_sim2_orientation_error",
        "fig9_sim2_translational_error",
        "energy_balance",
    ] {
        for ext in ["png", "svg"] {
            assert!(dir.join(format!("{fig}.{ext}")).exists(), "{fig}.{ext}");
        }
    }
    assert!(dir.join("summary.md").exists());
}

/// One row of `docs/errors.md`: a file (a shipped one with one edit) or arguments, and
/// the message fragment the run must print.
enum BadInput {
    /// `inspect` (or `check` for a scenario) on `contents` saved as `name`.
    File { name: &'static str, contents: Vec<u8> },
    /// `torque paper ARGS`.
    Args(&'static [&'static str]),
    /// `sweep paper --out DIR ARGS`.
    Sweep(&'static [&'static str]),
}

fn edited(relative: &str, from: &str, to: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(relative);
    let text = std::fs::read_to_string(path).unwrap();
    assert!(text.contains(from), "{relative} has no `{from}`");
    text.replacen(from, to, 1).into_bytes()
}

#[test]
fn bad_inputs_in_docs_errors_md_exit_2_with_their_message() {
    use BadInput::{Args, File, Sweep};
    let model = |from, to| edited("models/paper_planar.toml", from, to);
    let scenario = |from, to| edited("scenarios/paper_sim1.toml", from, to);
    let cycle = br#"<robot name="loop"><link name="a"/><link name="b"/>
<joint name="j1" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/></joint>
<joint name="j2" type="revolute"><parent link="b"/><child link="a"/><axis xyz="0 0 1"/></joint>
</robot>"#;
    let islands = br#"<robot name="islands"><link name="world"/><link name="arm"/><link name="stray"/>
<joint name="j1" type="revolute"><parent link="world"/><child link="arm"/><axis xyz="0 0 1"/></joint>
</robot>"#;
    let paper = edited("models/paper_planar.toml", "", "");
    let rows: Vec<(BadInput, &str)> = vec![
        (
            File { name: "m.toml", contents: model("mass = 100.0", "mass = nan") },
            "`links[1].mass`: must be a finite number, got NaN",
        ),
        (
            File {
                name: "m.toml",
                contents: model("com = [1.0, 0.0, 0.0]", "com = [inf, 0.0, 0.0]"),
            },
            "`links[1].com[0]`: must be a finite number, got inf",
        ),
        (
            File { name: "m.toml", contents: model("mass = 100.0", "mass = -1.0") },
            "link `column`: mass must be finite and non-negative, got -1",
        ),
        (
            File {
                name: "m.toml",
                contents: model(
                    "com = [1.0, 0.0, 0.0]",
                    "com = [1.0, 0.0, 0.0]\ninertia = { ixx = 1.0, iyy = 1.0, izz = 5.0 }",
                ),
            },
            "link `column`: rotational inertia is not physical",
        ),
        (
            File {
                name: "m.toml",
                contents: model("stiffness = [10000.0]", "stiffness = [-10000.0]"),
            },
            "base stiffness is not positive definite",
        ),
        (
            File {
                name: "m.toml",
                contents: model("gravity = [0.0, -9.81, 0.0]", "gravity = [0.0, -9.81]"),
            },
            "`gravity`: must have 3 entries, got 2",
        ),
        (
            File {
                name: "m.toml",
                contents: model("tool_frame = \"tool\"", "tool_frame = \"tool\"\ncolour = \"red\""),
            },
            "unknown field `colour`",
        ),
        (
            File {
                name: "m.toml",
                contents: model("tool_frame = \"tool\"", "tool_frame = \"gripper\""),
            },
            "unknown frame `gripper`",
        ),
        (
            File {
                name: "m.toml",
                contents: model("joints = [\"base_tilt\"]", "joints = [\"base_spring\"]"),
            },
            "unknown joint `base_spring`",
        ),
        (
            File { name: "m.toml", contents: model("child = \"link1\"", "child = \"ghost\"") },
            "refers to unknown link `ghost`",
        ),
        (File { name: "m.toml", contents: Vec::new() }, "missing field `name`"),
        (File { name: "m.toml", contents: paper[..900].to_vec() }, "TOML parse error"),
        (
            File { name: "m.toml", contents: vec![0xff, 0xfe, 0x00, 0x9f, 0x80, 0x12] },
            "it is not UTF-8 text",
        ),
        (
            File { name: "m.urdf", contents: cycle.to_vec() },
            "the links do not form a single tree: root candidates []",
        ),
        (
            File { name: "m.urdf", contents: islands.to_vec() },
            "root candidates [\"world\", \"stray\"]",
        ),
        (
            File {
                name: "m.urdf",
                contents: edited(
                    "models/bench_1p3.urdf",
                    "<mass value=\"5.0\"/>",
                    "<mass value=\"nan\"/>",
                ),
            },
            "must be a finite number, got NaN",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario(
                    "stiffness = [100.0, 100.0, 50.0]",
                    "stiffness = [100.0, -100.0, 50.0]",
                ),
            },
            "task stiffness must be symmetric positive definite",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario(
                    "stiffness = [100.0, 100.0, 50.0]",
                    "stiffness = [100.0, 100.0]",
                ),
            },
            "`controller.stiffness`: expected 3 diagonal entries, got 2",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario(
                    "stiffness = [100.0, 100.0, 50.0]",
                    "stiffness = [100.0, inf, 50.0]",
                ),
            },
            "`controller.stiffness`: non-finite entry inf",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario("iterations = 3", "iterations = 3\ngain = 2"),
            },
            "unknown field `gain`",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario(
                    "variant = \"proposed\"",
                    "variant = \"proposed\"\nframe = \"gripper\"",
                ),
            },
            "`controller.frame`: unknown frame `gripper`",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario(
                    "iterations = 3",
                    "iterations = 3\ntorque_limits = [10.0, 0.0, 5.0]",
                ),
            },
            "setting `torque_limits[1]` = 0 must be finite and positive",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario("iterations = 3", "iterations = 3\nestimator = \"gauss\""),
            },
            "`controller.estimator`: `gauss` is not `fixed_point` or `newton`",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario("iterations = 3", "iterations = 3\nnewton_steps = 2"),
            },
            "`controller.newton_steps`: needs `estimator = \"newton\"`",
        ),
        (
            File { name: "s.toml", contents: scenario("duration = 30.0", "duration = -1.0") },
            "`simulation.duration`: must be finite and positive, got -1",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario("[initial]", "[plant]\nbase_stiffness = [-5.0]\n\n[initial]"),
            },
            "`plant.base_stiffness`: base stiffness is not positive definite",
        ),
        (
            File {
                name: "s.toml",
                contents: scenario(
                    "[initial]",
                    "[controller.nullspace]\nstiffness = [1.0, -1.0, 1.0]\n\n[initial]",
                ),
            },
            "`controller.nullspace.stiffness`: must be symmetric positive definite",
        ),
        (Args(&["--theta", "nan,1,2"]), "--theta: entry 0 must be finite, got NaN"),
        (
            Args(&["--theta", "1,2,3", "--theta-dot", "inf,0,0"]),
            "--theta-dot: entry 0 must be finite, got inf",
        ),
        (
            Args(&["--theta", "1,2"]),
            "--theta: expected 3 comma-separated values (one per DoF), got 2",
        ),
        (Args(&["--theta", "1,,2"]), "--theta: entry 1 `` is not a number"),
        (
            Args(&["--theta", "1,2,3", "--estimator", "gauss"]),
            "--estimator: `gauss` is not fixed_point or newton",
        ),
        (Args(&["--theta", "1,2,x"]), "--theta: entry 2 `x` is not a number"),
        (
            Args(&["--theta", "1,2,3", "--target", "1,2"]),
            "--target: expected 3 comma-separated finite values for the planar task",
        ),
        (
            Sweep(&["--set", "plant.bogus=1"]),
            "`plant.bogus` = `1`: unknown field `bogus`",
        ),
        (
            Sweep(&["--set", "plant.base_stiffness_scale=1,abc"]),
            "`plant.base_stiffness_scale` = `abc`: invalid type: string \"abc\", expected f64",
        ),
        (
            Sweep(&["--set", "controller.iterations=2.5"]),
            "`controller.iterations` = `2.5`: invalid type: floating point `2.5`, expected usize",
        ),
        (
            Sweep(&["--set", "plant.base_stiffness_scale=-1"]),
            "sweep point plant.base_stiffness_scale=-1: scenario: `plant.base_stiffness_scale`: must be positive, got -1",
        ),
        (
            Sweep(&["--set", "controller.variant=proposed,magic"]),
            "sweep point controller.variant=magic: scenario: `controller.variant`: `magic` is not `proposed`, `reference` or `ideal`",
        ),
        (
            Sweep(&["--set", "controller.stiffness[3]=1"]),
            "key `controller.stiffness[3]`: index 3 is out of range: `controller.stiffness` has 3 entries",
        ),
        (Sweep(&["--set", "simulation.duration"]), "`simulation.duration`: expected KEY=V1,V2,…"),
        (
            Sweep(&["--set", "simulation.duration=1", "--set", "simulation.duration=2"]),
            "key `simulation.duration` is swept twice",
        ),
        (Sweep(&["--set", "simulation.duration=1", "--threads", "0"]), "--threads: must be at least 1, got 0"),
    ];
    let docs = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs/errors.md"),
    )
    .unwrap();
    let dir = std::env::temp_dir().join(format!("flexbase-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (i, (input, fragment)) in rows.into_iter().enumerate() {
        assert!(docs.contains(fragment), "docs/errors.md lacks row {i}: `{fragment}`");
        match input {
            File { name, contents } => {
                let path = dir.join(format!("{i}-{name}"));
                std::fs::write(&path, contents).unwrap();
                let path = path.to_str().unwrap();
                let command = if name.starts_with("s.") { "check" } else { "inspect" };
                let err = fails_with_input_error(&[command, path], &[fragment]);
                assert!(err.contains(&format!("{i}-{name}")), "row {i}: the file is named: {err}");
            }
            Args(args) => {
                let mut all = vec!["torque", "paper"];
                all.extend_from_slice(args);
                fails_with_input_error(&all, &[fragment]);
            }
            Sweep(args) => {
                let out = dir.join(format!("{i}-sweep"));
                let mut all = vec!["sweep", "paper", "--out", out.to_str().unwrap()];
                all.extend_from_slice(args);
                fails_with_input_error(&all, &[fragment]);
                assert!(!out.exists(), "row {i}: nothing is written on bad input");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `flexbase sweep paper --out DIR ARGS…` and returns the output.
fn sweep_paper(dir: &std::path::Path, args: &[&str]) -> Output {
    let mut all = vec!["sweep", "paper", "--out", dir.to_str().unwrap()];
    all.extend_from_slice(args);
    flexbase(&all)
}

/// Issue 5/6: a sweep's files do not depend on the thread count (each run is independent
/// and deterministic, results are collected in grid order), and a row has the summary's
/// steady-state fields.
#[test]
fn sweep_threads_1_and_2_write_byte_identical_csv_and_json() {
    let grid = [
        "--set",
        "plant.base_stiffness_scale=0.75,1.25",
        "--set",
        "controller.variant=proposed,reference",
        "--set",
        "simulation.duration=0.2",
    ];
    let (one, two) = (temp_dir("sweep-1"), temp_dir("sweep-2"));
    for (dir, threads) in [(&one, "1"), (&two, "2")] {
        let mut args = grid.to_vec();
        args.extend(["--threads", threads]);
        let out = sweep_paper(dir, &args);
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains(&format!("4 runs on {threads} thread")), "{text}");
    }
    for file in ["sweep.csv", "sweep.json"] {
        let (a, b) =
            (std::fs::read(one.join(file)).unwrap(), std::fs::read(two.join(file)).unwrap());
        assert!(a == b, "{file} differs between --threads 1 and 2");
    }
    let csv = std::fs::read_to_string(one.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5, "{csv}");
    assert_eq!(
        lines[0],
        "plant.base_stiffness_scale,controller.variant,simulation.duration,controller,iterations,\
         e_t [m],e_r [rad],x_b_base_tilt [rad],x_b_estimate_base_tilt [rad],energy_residual_max [J],status"
    );
    assert!(lines[1].starts_with("0.75,proposed,0.2,proposed,3,") && lines[1].ends_with(",ok"));
    assert!(lines[4].starts_with("1.25,reference,0.2,reference,0,"), "{}", lines[4]);
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(doc["keys"][0], "plant.base_stiffness_scale");
    let runs = doc["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for (i, run) in runs.iter().enumerate() {
        assert_eq!(run["index"], i);
        assert_eq!(run["status"], "ok");
        for key in ["e_t", "e_r", "x_b", "x_b_estimate"] {
            assert!(run["steady_state"].get(key).is_some(), "run {i}: steady_state.{key}");
        }
        assert!(run.get("wall_time_s").is_none(), "timing would differ between runs");
        // Continuous control, matching models: the balance closes.
        assert!(run["energy_residual_max"].as_f64().unwrap() < 1e-9);
    }
    assert_eq!(runs[3]["parameters"]["plant.base_stiffness_scale"], 1.25);
    assert_eq!(runs[3]["steady_state"]["x_b_estimate"][0], 0.0, "reference: x̄ = 0");
    // The softer plant tilts more.
    let tilt = |r: &Value| r["steady_state"]["x_b"][0].as_f64().unwrap().abs();
    assert!(tilt(&runs[0]) > tilt(&runs[2]));
    for ext in ["png", "svg"] {
        assert!(one.join(format!("sweep_e_t.{ext}")).metadata().unwrap().len() > 5000);
    }
}

/// The same run through `sweep` and through `simulate` has the same summary values.
#[test]
fn a_sweep_row_matches_simulate_and_one_numeric_key_is_a_line_plot() {
    let dir = temp_dir("sweep-line");
    let out = sweep_paper(
        &dir,
        &["--set", "controller.iterations=0,3", "--set", "simulation.duration=0.1"],
    );
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(dir.join("sweep_e_t.png").exists() && dir.join("sweep_e_t.svg").exists());
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    let row = &doc["runs"][1];
    assert_eq!(row["iterations"], 3);
    let scenario = dir.join("short.toml");
    let text = std::fs::read_to_string(scenario_file("paper_sim1.toml"))
        .unwrap()
        .replace("duration = 30.0", "duration = 0.1");
    std::fs::write(&scenario, text).unwrap();
    let sim_dir = dir.join("simulate");
    let out =
        flexbase(&["simulate", scenario.to_str().unwrap(), "--out", sim_dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(sim_dir.join("summary.json")).unwrap())
            .unwrap();
    let run = &summary["runs"][0];
    assert_eq!(row["steady_state"], run["steady_state"]);
    assert_eq!(row["energy_residual_max"], run["energy_residual_max"]);
}

/// A run that fails (an explicit integrator at a stiffness of 10⁹ N/m, the largest gain
/// accepted) is a `failed` row; the others are written, and the sweep exits 1.
#[test]
fn a_failed_run_is_a_row_and_the_sweep_exits_1() {
    let dir = temp_dir("sweep-failed");
    let out = sweep_paper(
        &dir,
        &[
            "--set",
            "controller.stiffness=[100;100;50],[1e9;1e9;1e9]",
            "--set",
            "simulation.duration=0.2",
        ],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(stderr(&out).contains("1 of 2 runs failed"), "{}", stderr(&out));
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[1].starts_with("[100;100;50],") && lines[1].ends_with(",ok"), "{csv}");
    assert!(lines[2].starts_with("[1000000000;") && lines[2].ends_with(",,failed"), "{csv}");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap()).unwrap();
    assert_eq!(doc["runs"][1]["status"], "failed");
    assert!(doc["runs"][1]["steady_state"].is_null());
    assert!(doc["runs"][1]["error"].as_str().unwrap().contains("not finite"), "{}", doc["runs"][1]);
    assert!(dir.join("sweep_e_t.png").exists());
}

/// A small sampled study of the paper scenario: two variants × 5 sampled platforms.
const STUDY: [&str; 10] = [
    "--set",
    "controller.variant=proposed,reference",
    "--set",
    "simulation.duration=0.3",
    "--sample",
    "plant.base_stiffness_scale=uniform(0.8, 1.2)",
    "--sample",
    "plant.payload.mass=normal(1, 0.1)",
    "--samples",
    "5",
];

/// Issue 17: a sampled study writes the same bytes on 1 and 2 threads and when run as
/// shards (one of them from the Slurm array's variables) joined by `sweep merge`; its
/// rows carry the sampled values (within the uniform's bounds, the same platforms for
/// both variants), and its summary counts every run, with ordered percentiles.
#[test]
fn a_sampled_study_is_the_same_on_threads_and_merged_shards() {
    let root = temp_dir("study");
    let whole = root.join("whole");
    let mut args = STUDY.to_vec();
    args.extend(["--threads", "1"]);
    let out = sweep_paper(&whole, &args);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let two = root.join("two");
    let mut args = STUDY.to_vec();
    args.extend(["--threads", "2"]);
    assert_eq!(sweep_paper(&two, &args).status.code(), Some(0));
    let shards = root.join("shards");
    for i in 0..3 {
        let shard = format!("{i}/3");
        let mut args = vec!["sweep", "paper", "--out", shards.to_str().unwrap()];
        args.extend(STUDY);
        if i != 1 {
            args.extend(["--shard", &shard]);
        }
        let mut command = Command::new(env!("CARGO_BIN_EXE_flexbase"));
        command.args(&args);
        if i == 1 {
            // Slurm numbers array tasks from SLURM_ARRAY_TASK_MIN (here 1-based).
            command.env("SLURM_ARRAY_TASK_ID", "2").env("SLURM_ARRAY_TASK_COUNT", "3");
            command.env("SLURM_ARRAY_TASK_MIN", "1");
        }
        let out = command.output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    }
    let merged = root.join("merged");
    let dirs: Vec<String> = (0..3)
        .rev()
        .map(|i| shards.join(format!("shard-{i}-of-3")).to_str().unwrap().to_owned())
        .collect();
    let mut args = vec!["sweep", "merge", "--out", merged.to_str().unwrap()];
    args.extend(dirs.iter().map(String::as_str));
    let out = flexbase(&args);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    for file in ["sweep.csv", "sweep.json", "study.json", "study.md", "study_cdf.svg"] {
        let a = std::fs::read(whole.join(file)).unwrap();
        assert_eq!(a, std::fs::read(two.join(file)).unwrap(), "{file}: 1 vs 2 threads");
        assert_eq!(a, std::fs::read(merged.join(file)).unwrap(), "{file}: merged shards");
    }
    let csv = std::fs::read_to_string(whole.join("sweep.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 10);
    for (k, row) in rows.iter().enumerate() {
        let scale: f64 = row[2].parse().unwrap();
        assert!((0.8..1.2).contains(&scale), "{row:?}");
        assert_eq!(row[4], (k % 5).to_string(), "sample column");
        // Common random numbers: sample s is the same platform for both variants.
        assert_eq!(row[2..5], rows[k % 5][2..5]);
    }
    let study: Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("study.json")).unwrap()).unwrap();
    let variants = study["variants"].as_array().unwrap();
    assert_eq!(variants.len(), 2);
    for v in variants {
        assert_eq!(v["runs"], 5);
        let p = &v["e_t_m"];
        let p: Vec<f64> = ["p5", "p50", "p95", "p99"].map(|k| p[k].as_f64().unwrap()).to_vec();
        assert!(p.windows(2).all(|w| w[0] <= w[1]), "{p:?}");
        // e_r is signed on the planar task; the study reports its magnitude.
        assert!(v["e_r_rad"]["p5"].as_f64().unwrap() >= 0.0, "{v}");
    }
    assert!(whole.join("study_cdf.png").metadata().unwrap().len() > 5000);
    let _ = std::fs::remove_dir_all(&root);
}

/// Issue 17: `sweep merge` refuses a missing, a duplicate and a mismatched shard (another
/// seed), and a directory that is not a shard, naming them; exit 2.
#[test]
fn sweep_merge_refuses_missing_duplicate_and_mismatched_shards() {
    let root = temp_dir("merge-bad");
    let run = |seed: &str, shard: &str, out: &std::path::Path| {
        let mut args = STUDY.to_vec();
        args.extend(["--seed", seed, "--shard", shard, "--set", "simulation.step=0.002"]);
        let out = sweep_paper(out, &args);
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    };
    let (a, b) = (root.join("a"), root.join("b"));
    run("1", "0/2", &a);
    run("1", "1/2", &a);
    run("2", "1/2", &b);
    let s =
        |dir: &PathBuf, i: usize| dir.join(format!("shard-{i}-of-2")).to_str().unwrap().to_owned();
    let out = root.join("out");
    let out = out.to_str().unwrap();
    fails_with_input_error(&["sweep", "merge", "--out", out, &s(&a, 0)], &["missing shard 1 of 2"]);
    fails_with_input_error(
        &["sweep", "merge", "--out", out, &s(&a, 0), &s(&a, 0)],
        &["shard 0 of 2 given twice"],
    );
    fails_with_input_error(
        &["sweep", "merge", "--out", out, &s(&a, 0), &s(&b, 1)],
        &["is a shard of another study", "`seed` differs"],
    );
    fails_with_input_error(
        &["sweep", "merge", "--out", out, a.to_str().unwrap()],
        &["cannot read", "sweep.json"],
    );
    fails_with_input_error(&["sweep", "merge", "--out", out], &["give the shard directories"]);
    let _ = std::fs::remove_dir_all(&root);
}

/// Issue 17: bad distributions, sample counts and shards exit 2 naming the flag and value.
#[test]
fn bad_samples_and_shards_name_the_flag_and_the_value() {
    let dir = temp_dir("study-bad");
    let d = dir.to_str().unwrap();
    let sweep = |extra: &[&str], needles: &[&str]| {
        let mut args = vec!["sweep", "paper", "--out", d];
        args.extend_from_slice(extra);
        fails_with_input_error(&args, needles);
    };
    let k = "plant.base_stiffness_scale";
    sweep(
        &["--sample", &format!("{k}=normal(1, -0.1)"), "--samples", "3"],
        &["--sample", "normal(1, -0.1)", "σ must be ≥ 0, got -0.1"],
    );
    sweep(&["--sample", &format!("{k}=uniform(2, 1)"), "--samples", "3"], &["a < b"]);
    sweep(
        &["--sample", &format!("{k}=beta(2, 1)"), "--samples", "3"],
        &["unknown distribution `beta`"],
    );
    sweep(&["--sample", &format!("{k}=normal(1, 0.1)")], &["--sample needs --samples N"]);
    sweep(&["--sample", &format!("{k}=normal(1, 0.1)"), "--samples", "0"], &["--samples", "got 0"]);
    sweep(&["--sample", "plant.nonsense=normal(1, 0.1)", "--samples", "2"], &["plant.nonsense"]);
    sweep(
        &["--set", "controller.variant=proposed", "--shard", "3/3"],
        &["--shard", "`3/3`", "below the count 3"],
    );
    sweep(&["--samples", "3", "--set", "controller.variant=proposed"], &["--samples needs"]);
    sweep(&[], &["give a --set grid or --sample keys"]);
}

/// `identify synth` then `identify fit` on the paper system: the overlay written is
/// loadable and holds the plant's K_b within its reported interval; the JSON has the
/// documented keys; bad logs exit 2 naming the line and column.
#[test]
fn identify_synth_then_fit_recovers_the_plant_and_rejects_bad_logs() {
    let dir = temp_dir("identify");
    let log = dir.join("paper.csv");
    let log_s = log.to_str().unwrap();
    let out = flexbase(&[
        "identify",
        "synth",
        "paper",
        "--perturb",
        "3",
        "--postures",
        "20",
        "--vertical-forces",
        "0,50,100",
        "--decay-theta=-0.2,0.9,0.7",
        "--push",
        "0.05",
        "--out",
        log_s,
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let truth_text = std::fs::read_to_string(dir.join("paper.plant.toml")).unwrap();
    let truth: f64 = truth_text
        .lines()
        .find_map(|l| l.strip_prefix("stiffness = [["))
        .and_then(|l| l.trim_end_matches("]]").parse().ok())
        .expect("the plant overlay has a 1×1 stiffness");
    let fit_dir = dir.join("fit");
    let fit_s = fit_dir.to_str().unwrap();
    let decay = dir.join("paper.decay.csv");
    let out = flexbase(&[
        "identify",
        "fit",
        "paper",
        "--log",
        log_s,
        "--out",
        fit_s,
        "--decay",
        decay.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(fit_dir.join("identify.json")).unwrap())
            .unwrap();
    for key in [
        "stiffness",
        "damping",
        "parameters",
        "offsets",
        "covariance",
        "reduced_chi2",
        "dof",
        "postures",
        "measurement",
    ] {
        assert!(doc.get(key).is_some(), "identify.json lacks `{key}`");
    }
    let p = &doc["parameters"][0];
    let (lo, hi) = (p["lower_95"].as_f64().unwrap(), p["upper_95"].as_f64().unwrap());
    assert!(lo <= truth && truth <= hi, "truth {truth} outside [{lo}, {hi}]");
    assert_eq!(doc["postures"].as_array().unwrap().len(), 20);
    for f in [
        "identify.md",
        "measured_vs_predicted_base_tilt.png",
        "measured_vs_predicted_base_tilt.svg",
    ] {
        assert!(fit_dir.join(f).exists(), "{f} written");
    }
    // The overlay is ready to use: the model loads with it and has the identified K_b.
    let overlay = fit_dir.join("identify.overlay.toml");
    let json = json_ok(&["inspect", "paper", "--overlay", overlay.to_str().unwrap(), "--json"]);
    assert!(json.get("dof").is_some());
    assert!(std::fs::read_to_string(&overlay)
        .unwrap()
        .contains(&format!("{:?}", doc["stiffness"][0][0].as_f64().unwrap())));

    // A NaN cell: its line (header = 1) and column.
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut cells: Vec<String> = lines[3].split(',').map(String::from).collect();
    cells[3] = "NaN".into();
    lines[3] = cells.join(",");
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, lines.join("\n")).unwrap();
    fails_with_input_error(
        &["identify", "fit", "paper", "--log", bad.to_str().unwrap(), "--out", fit_s],
        &["line 4", "base_base_tilt [rad]", "not finite"],
    );
    // A wrong unit in the header.
    let wrong = dir.join("unit.csv");
    std::fs::write(&wrong, text.replacen("base_base_tilt [rad]", "base_base_tilt [deg]", 1))
        .unwrap();
    fails_with_input_error(
        &["identify", "fit", "paper", "--log", wrong.to_str().unwrap(), "--out", fit_s],
        &["line 1", "unit `deg`"],
    );
    // One posture: too few.
    let one = dir.join("one.csv");
    std::fs::write(&one, lines[..2].join("\n")).unwrap();
    fails_with_input_error(
        &["identify", "fit", "paper", "--log", one.to_str().unwrap(), "--out", fit_s],
        &["too few postures"],
    );
}

/// On the 6-DoF base, gravity alone leaves surge and sway unidentified: exit 2, naming
/// them; with them held (`--fix`), the fit succeeds.
#[test]
fn identify_names_the_directions_gravity_does_not_load() {
    let dir = temp_dir("identify6");
    let log = dir.join("p6.csv");
    let (urdf, overlay) =
        (model_file("panda_mobile_6dof.urdf"), model_file("panda_mobile_6dof.overlay.toml"));
    let out = flexbase(&[
        "identify",
        "synth",
        &urdf,
        "--overlay",
        &overlay,
        "--perturb",
        "2",
        "--coupling",
        "0",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let fit_dir = dir.join("fit");
    let base = [
        "identify",
        "fit",
        &urdf,
        "--overlay",
        &overlay,
        "--log",
        log.to_str().unwrap(),
        "--out",
        fit_dir.to_str().unwrap(),
        "--structure",
        "diagonal",
    ];
    fails_with_input_error(
        &base,
        &["not identifiable", "no posture loads base_x", "no posture loads base_y"],
    );
    let mut fixed = base.to_vec();
    fixed.extend(["--fix", "base_x,base_y,base_yaw"]);
    let out = flexbase(&fixed);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    fails_with_input_error(
        &[&base[..], &["--fix", "joint9"]].concat(),
        &["--fix", "`joint9` is not a base joint"],
    );
}

// ---- Issue 15 (hardening, round two) ----

/// Writes `text` to `dir/name` (creating `dir`) and returns the path as a string.
fn write_file(dir: &std::path::Path, name: &str, text: &str) -> String {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_owned()
}

/// paper_sim1, 0.2 s long, with `from` replaced by `to`.
fn short_sim1(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(scenario_file("paper_sim1.toml")).unwrap();
    let text = text.replacen("duration = 30.0", "duration = 0.2", 1);
    assert!(from.is_empty() || text.contains(from), "`{from}` not in paper_sim1");
    if from.is_empty() {
        text
    } else {
        text.replacen(from, to, 1)
    }
}

#[test]
fn a_closed_stdout_exits_quietly_without_a_broken_pipe_panic() {
    // The read end is closed before the child starts, so every write gets EPIPE.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = Command::new(env!("CARGO_BIN_EXE_flexbase"))
        .args(["torque", "paper", "--theta", "-0.49,1.74,1.9", "--json"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "stderr: {}", stderr(&out));
    assert!(out.stderr.is_empty(), "quiet: {}", stderr(&out));
}

#[test]
fn a_sweep_value_with_50000_nested_brackets_is_an_input_error() {
    let value = format!("controller.iterations={}1{}", "[".repeat(50_000), "]".repeat(50_000));
    let dir = temp_dir("deep-set");
    let err = fails_with_input_error(
        &["sweep", "paper", "--set", &value, "--out", dir.to_str().unwrap()],
        &["nested 50000 deep", "at most 8"],
    );
    // The 100,000-character value is not echoed whole.
    assert!(err.len() < 2000, "{} characters", err.len());
}

#[test]
fn devices_fifos_and_oversized_files_are_refused_as_input() {
    fails_with_input_error(
        &["inspect", "paper", "--overlay", "/dev/zero"],
        &["`/dev/zero`", "not a regular file"],
    );
    let dir = temp_dir("special-files");
    std::fs::create_dir_all(&dir).unwrap();
    let link = dir.join("random.toml");
    std::os::unix::fs::symlink("/dev/urandom", &link).unwrap();
    fails_with_input_error(&["inspect", link.to_str().unwrap()], &["not a regular file"]);
    let fifo = dir.join("fifo.toml");
    let made = Command::new("mkfifo").arg(&fifo).status().map(|s| s.success()).unwrap_or(false);
    if made {
        fails_with_input_error(&["check", fifo.to_str().unwrap()], &["not a regular file"]);
    }
    let big = write_file(&dir, "big.toml", &"#".repeat((4 << 20) + 1));
    fails_with_input_error(&["inspect", &big], &["4194305 bytes", "4 MiB"]);
}

#[test]
fn sweep_threads_are_capped_at_the_number_of_points() {
    let dir = temp_dir("threads");
    let scenario = write_file(&dir, "s.toml", &short_sim1("", ""));
    let out_dir = dir.join("out");
    let out = flexbase(&[
        "sweep",
        &scenario,
        "--set",
        "controller.iterations=1,2",
        "--threads",
        "10000",
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("2 runs on 2 threads"), "{text}");
}

#[test]
fn check_bounds_its_samples_and_base_box_and_resolves_from_scenario() {
    fails_with_input_error(
        &["check", "paper", "--samples", "100000000000"],
        &["--samples", "100000"],
    );
    // α_g = α_c = 0 and "assumptions hold" was reported for this box.
    fails_with_input_error(&["check", "paper", "--base-box", "1e16"], &["--base-box", "1e16"]);
    let dir = temp_dir("check-from");
    let own = dir.join("self.toml");
    let text =
        short_sim1("theta = [-0.493617, 1.739343, 1.895866]", "from_scenario = \"self.toml\"");
    write_file(&dir, "self.toml", &text);
    fails_with_input_error(&["check", own.to_str().unwrap()], &["from_scenario"]);
    let text =
        short_sim1("theta = [-0.493617, 1.739343, 1.895866]", "from_scenario = \"/etc/passwd\"");
    let passwd = write_file(&dir, "passwd.toml", &text);
    fails_with_input_error(&["check", &passwd], &["/etc/passwd"]);
}

#[test]
fn torque_flags_that_change_nothing_are_refused() {
    let theta = "-0.49,1.74,1.9";
    fails_with_input_error(
        &["torque", "paper", "--theta", theta, "--newton-steps", "3"],
        &["--newton-steps", "--estimator newton"],
    );
    fails_with_input_error(
        &[
            "torque",
            "paper",
            "--theta",
            theta,
            "--variant",
            "reference",
            "--base-deflection",
            "0.01",
        ],
        &["--base-deflection", "ideal"],
    );
    fails_with_input_error(
        &["torque", "paper", "--theta", theta, "--variant", "ideal", "--iterations", "5"],
        &["--iterations", "proposed"],
    );
    // The scenario's own Newton estimator takes `--newton-steps` alone.
    let newton = scenario_file("paper_newton.toml");
    let doc = json_ok(&["torque", &newton, "--theta", theta, "--newton-steps", "1", "--json"]);
    assert_eq!(doc["estimator"], "newton");
}

#[test]
fn simulate_out_refuses_a_foreign_directory_and_replaces_its_own_outputs() {
    let dir = temp_dir("out-safety");
    let scenario = write_file(&dir, "s.toml", &short_sim1("", ""));
    let foreign = dir.join("foreign");
    write_file(&foreign, "notes.txt", "mine");
    fails_with_input_error(
        &["simulate", &scenario, "--out", foreign.to_str().unwrap()],
        &["not empty", "--force"],
    );
    assert!(!foreign.join("summary.json").exists());
    let forced = flexbase(&["simulate", &scenario, "--out", foreign.to_str().unwrap(), "--force"]);
    assert_eq!(forced.status.code(), Some(0), "{}", stderr(&forced));
    assert_eq!(std::fs::read_to_string(foreign.join("notes.txt")).unwrap(), "mine");
    assert!(foreign.join("summary.json").exists() && foreign.join("trace.csv").exists());

    // Our own output directory is replaced, with a note, and holds no partial files.
    let out = dir.join("out");
    assert_eq!(
        flexbase(&["simulate", &scenario, "--out", out.to_str().unwrap()]).status.code(),
        Some(0)
    );
    let again = flexbase(&["simulate", &scenario, "--out", out.to_str().unwrap()]);
    assert_eq!(again.status.code(), Some(0));
    assert!(
        stderr(&again).contains("replacing the outputs of the previous run"),
        "{}",
        stderr(&again)
    );
    let names: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.starts_with(".flexbase-partial")), "{names:?}");
    let listed = std::fs::read_to_string(out.join(".flexbase-outputs")).unwrap();
    for name in &names {
        assert!(name == ".flexbase-outputs" || listed.lines().any(|l| l == name), "{name}");
    }
}

#[test]
fn a_failed_run_leaves_no_summary_of_the_previous_run() {
    let dir = temp_dir("failed-run");
    let good = write_file(&dir, "good.toml", &short_sim1("", ""));
    // The controller fails at its first step: a torque limit of zero is refused only by
    // the control law... so use a plant that goes unstable: a huge wrench at t > 0.
    let bad = write_file(
        &dir,
        "bad.toml",
        &short_sim1("", "")
            .replace("[target]", "[wrench]\noffset = [1e6, 1e6, 0.0, 0.0, 0.0, 1e6]\n\n[target]"),
    );
    let out = dir.join("out");
    assert_eq!(
        flexbase(&["simulate", &good, "--out", out.to_str().unwrap()]).status.code(),
        Some(0)
    );
    assert!(out.join("summary.json").exists());
    let failed = flexbase(&["simulate", &bad, "--out", out.to_str().unwrap()]);
    if failed.status.code() == Some(0) {
        // The wrench did not break the run; nothing to check about failures here.
        assert!(out.join("summary.json").exists());
        return;
    }
    assert_eq!(failed.status.code(), Some(1), "{}", stderr(&failed));
    assert!(!out.join("summary.json").exists(), "a stale summary was left");
    assert!(!out.join("trace.csv").exists(), "a stale trace was left");
}

#[test]
fn an_unwritable_out_is_found_before_the_run() {
    let dir = temp_dir("unwritable");
    // A regular file in the way: no user (root included) can create a directory in it.
    let blocker = write_file(&dir, "file", "x");
    let scenario = write_file(
        &dir,
        "long.toml",
        &short_sim1("duration = 0.2", "duration = 3000.0\nrecord_every = 1000"),
    );
    let out = format!("{blocker}/out");
    // If --out were checked after the run, this would simulate 3000 s first.
    fails_with_input_error(&["simulate", &scenario, "--out", &out], &["--out", "cannot create"]);
}

#[test]
fn control_characters_and_huge_numbers_do_not_reach_the_terminal_raw() {
    let dir = temp_dir("escapes");
    let text = short_sim1("name = \"paper_sim1\"", "name = \"x\\u001b[31mred\\u0000\"");
    let scenario = write_file(&dir, "esc.toml", &text);
    let out = flexbase(&["check", &scenario]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!stdout.contains('\u{1b}') && !stdout.contains('\u{0}'), "{stdout:?}");
    assert!(stdout.contains("x\\u{1b}[31mred\\u{0}"), "{stdout}");
    // Rust prints 1e300 as 301 digits; messages show it in scientific notation.
    let err = fails_with_input_error(&["check", "paper", "--base-box", "1e300"], &["1e300"]);
    assert!(!err.contains("0000000000000000000000"), "{err}");
}

#[test]
fn a_toml_error_does_not_echo_a_file_that_is_not_toml() {
    let err = fails_with_input_error(
        &["inspect", "paper", "--overlay", "/etc/passwd"],
        &["/etc/passwd", "not valid TOML at line 1"],
    );
    assert!(!err.contains("root:"), "{err}");
}

#[test]
fn overflowing_inputs_name_the_key_or_flag_and_exit_2() {
    let dir = temp_dir("overflow");
    let model = std::fs::read_to_string(model_file("paper_planar.toml")).unwrap().replacen(
        "mass = 5.0",
        "mass = 1e308",
        1,
    );
    let heavy = write_file(&dir, "heavy.toml", &model);
    fails_with_input_error(&["inspect", &heavy], &["link `link1`", "1e308", "1e9"]);
    let zero = write_file(
        &dir,
        "zero.toml",
        &short_sim1("[initial]", "[plant]\narm_masses = [0.0, 0.0, 0.0]\n\n[initial]"),
    );
    let out = dir.join("out");
    fails_with_input_error(
        &["simulate", &zero, "--out", out.to_str().unwrap()],
        &["plant.arm_masses", "joint `joint1`"],
    );
    fails_with_input_error(
        &["torque", "paper", "--theta", "-0.49,1.74,1.9", "--target", "1e154,0,0"],
        &["--target", "1e154"],
    );
}

/// Issues 15 and 17: a study whose runs would not fit in memory (every run of a process is
/// built up front) is refused before anything runs, naming the count, the limit and the
/// number of shards that would fit; a shard within the limit is accepted up to the run.
#[test]
fn a_study_beyond_the_per_process_limit_is_refused_with_the_shards_it_needs() {
    let out = temp_dir("study-limit");
    let dir = out.to_str().unwrap();
    let base = [
        "sweep",
        "paper",
        "--sample",
        "plant.base_stiffness_scale=uniform(0.8, 1.2)",
        "--samples",
        "50000",
        "--set",
        "controller.variant=proposed,reference",
        "--out",
        dir,
    ];
    fails_with_input_error(&base, &["100000 runs", "at most 40000", "--shard i/n (n ≥ 3)"]);
    fails_with_input_error(
        &[&base[..], &["--shard", "0/2"]].concat(),
        &["50000 in this shard", "at most 40000"],
    );
    assert!(!out.join("sweep.json").exists());
}

/// Issue 17: `--sample plant.base_stiffness=identify(identify.json)` draws plants from the
/// fit's multivariate normal: on the paper system (after `identify synth` and `fit`), the
/// drawn K_b of 200 samples has the fit's mean (4 standard errors) and standard deviation
/// (±20 %), the CSV names the entry, the description carries the mean and covariance, two
/// merged shards equal the whole run byte for byte, the merge refuses an identify.json
/// that changed, and bad files exit 2 naming the field.
#[test]
fn a_study_samples_plants_from_an_identified_covariance() {
    let dir = temp_dir("study-identify");
    let log = dir.join("paper.csv");
    let out = flexbase(&[
        "identify",
        "synth",
        "paper",
        "--perturb",
        "3",
        "--postures",
        "12",
        "--out",
        log.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let fit = dir.join("fit");
    let out = flexbase(&[
        "identify",
        "fit",
        "paper",
        "--log",
        log.to_str().unwrap(),
        "--out",
        fit.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let identify: Value =
        serde_json::from_str(&std::fs::read_to_string(fit.join("identify.json")).unwrap()).unwrap();
    let (k_hat, std) = (
        identify["parameters"][0]["value"].as_f64().unwrap(),
        identify["parameters"][0]["std"].as_f64().unwrap(),
    );
    let sample = format!("plant.base_stiffness=identify({})", fit.join("identify.json").display());
    let study = |out: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "sweep",
            "paper",
            "--set",
            "simulation.duration=0.02",
            "--sample",
            &sample,
            "--samples",
            "200",
            "--seed",
            "11",
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        flexbase(&args)
    };
    let whole = dir.join("whole");
    let out = study(&whole, &[]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(stderr(&out).contains("note: the controller's K_b differs"), "{}", stderr(&out));
    let csv = std::fs::read_to_string(whole.join("sweep.csv")).unwrap();
    assert!(csv
        .starts_with("simulation.duration,\"plant.base_stiffness[base_tilt,base_tilt]\",sample,"));
    let k: Vec<f64> =
        csv.lines().skip(1).map(|l| l.split(',').nth(1).unwrap().parse().unwrap()).collect();
    assert_eq!(k.len(), 200);
    let mean = k.iter().sum::<f64>() / 200.0;
    let sd = (k.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 199.0).sqrt();
    assert!((mean - k_hat).abs() < 4.0 * std / 200f64.sqrt(), "mean {mean} vs K̂ {k_hat}");
    assert!((sd / std - 1.0).abs() < 0.2, "sd {sd} vs {std}");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("sweep.json")).unwrap()).unwrap();
    let described = &doc["sampled"]["plant.base_stiffness"];
    assert_eq!(described["mean"][0][0].as_f64(), Some(k_hat));
    assert_eq!(described["entries"][0], "K[base_tilt,base_tilt]");
    let shards = dir.join("shards");
    for i in 0..2 {
        let shard = format!("{i}/2");
        let out = study(&shards, &["--shard", &shard]);
        assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    }
    let merged = dir.join("merged");
    let shard_dirs: Vec<String> =
        (0..2).map(|i| shards.join(format!("shard-{i}-of-2")).display().to_string()).collect();
    let merge = |out: &std::path::Path| {
        let mut args = vec!["sweep", "merge", "--out", out.to_str().unwrap()];
        args.extend(shard_dirs.iter().map(String::as_str));
        flexbase(&args)
    };
    let out = merge(&merged);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    for file in ["sweep.csv", "sweep.json", "study.json", "study.md"] {
        assert_eq!(
            std::fs::read(whole.join(file)).unwrap(),
            std::fs::read(merged.join(file)).unwrap(),
            "{file}: merged shards"
        );
    }
    // The fit changed after the shards ran: the merge refuses.
    let mut changed = identify.clone();
    changed["stiffness"][0][0] = serde_json::json!(k_hat * 1.01);
    std::fs::write(fit.join("identify.json"), changed.to_string()).unwrap();
    let out = merge(&dir.join("merged2"));
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("changed since the shards ran"), "{}", stderr(&out));
    // Bad files name the field; a missing file names the path.
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"base_joints": ["base_tilt"], "stiffness": [[1.0]], "parameters": [{"name": "K[base_tilt,base_tilt]"}], "covariance": [[-1.0]]}"#).unwrap();
    let bad_sample = format!("plant.base_stiffness=identify({})", bad.display());
    fails_with_input_error(
        &[
            "sweep",
            "paper",
            "--sample",
            &bad_sample,
            "--samples",
            "2",
            "--out",
            dir.join("b").to_str().unwrap(),
        ],
        &["--sample", "`covariance` is not positive semi-definite"],
    );
    fails_with_input_error(
        &[
            "sweep",
            "paper",
            "--sample",
            "plant.base_stiffness=identify(/nonexistent/identify.json)",
            "--samples",
            "2",
            "--out",
            dir.join("b").to_str().unwrap(),
        ],
        &["/nonexistent/identify.json"],
    );
}

/// Regression: a K̂ sampled into another key than `plant.base_stiffness` (here the Panda
/// 3-DoF base's 3×3 into the paper's 3×3 task stiffness) was compared with the controller's
/// 1×1 K_b before the key was looked at, and the subtraction of the two shapes panicked.
#[test]
fn an_identified_covariance_sampled_into_another_key_runs_without_the_k_b_note() {
    let dir = temp_dir("study-identify-other-key");
    let log = dir.join("panda.csv");
    let (urdf, overlay) =
        (model_file("panda_mobile_3dof.urdf"), model_file("panda_mobile_3dof.overlay.toml"));
    let log_s = log.to_str().unwrap();
    let synth = ["identify", "synth", &urdf, "--overlay", &overlay, "--perturb", "2"];
    let out = flexbase(&[&synth[..], &["--out", log_s]].concat());
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let fit = dir.join("fit");
    let out = flexbase(&[
        "identify",
        "fit",
        &urdf,
        "--overlay",
        &overlay,
        "--log",
        log_s,
        "--out",
        fit.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    let sample = format!("controller.stiffness=identify({})", fit.join("identify.json").display());
    let study = dir.join("study");
    let out = flexbase(&[
        "sweep",
        "paper",
        "--set",
        "simulation.duration=0.02",
        "--sample",
        &sample,
        "--samples",
        "2",
        "--seed",
        "1",
        "--out",
        study.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", stderr(&out));
    assert!(!stderr(&out).contains("note: the controller's K_b"), "{}", stderr(&out));
    let csv = std::fs::read_to_string(study.join("sweep.csv")).unwrap();
    assert!(
        csv.starts_with("simulation.duration,\"controller.stiffness[base_z,base_z]\","),
        "{csv}"
    );
    assert_eq!(csv.lines().count(), 3, "{csv}");
}

/// `FLEXBASE_SHADOW_CHECK=1` (issue 16): the test build of the binary (debug assertions on)
/// runs a Panda simulation with every fast evaluation pass repeated by the direct one, and
/// its summary equals the unchecked run's (the check only compares). A release build
/// refuses the variable with exit code 2 (not testable from this debug build).
#[test]
fn the_shadow_check_runs_a_simulation_through_the_binary() {
    let dir = temp_dir("shadow");
    let text = std::fs::read_to_string(scenario_file("panda6_reach_proposed.toml"))
        .unwrap()
        .replace("duration = 20.0", "duration = 0.3")
        .replace("\"../models/", &format!("\"{}/", model_file("").trim_end_matches('/')));
    assert!(text.contains("duration = 0.3"), "the scenario's duration line moved");
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, text).unwrap();
    let mut summaries = Vec::new();
    for shadow in ["1", "0"] {
        let out_dir = dir.join(format!("out-{shadow}"));
        let out = Command::new(env!("CARGO_BIN_EXE_flexbase"))
            .args(["simulate", scenario.to_str().unwrap(), "--out", out_dir.to_str().unwrap()])
            .env("FLEXBASE_SHADOW_CHECK", shadow)
            .output()
            .unwrap();
        let err = stderr(&out);
        if cfg!(debug_assertions) || shadow == "0" {
            assert_eq!(out.status.code(), Some(0), "shadow {shadow}: {err}");
            summaries.push(std::fs::read_to_string(out_dir.join("summary.json")).unwrap());
        } else {
            assert_eq!(out.status.code(), Some(2), "{err}");
            assert!(err.contains("FLEXBASE_SHADOW_CHECK=1"), "{err}");
        }
    }
    if summaries.len() == 2 {
        let strip = |s: &str| {
            let mut v: Value = serde_json::from_str(s).unwrap();
            v.as_object_mut().unwrap().retain(|k, _| k == "runs");
            for run in v["runs"].as_array_mut().unwrap() {
                run.as_object_mut().unwrap().retain(|k, _| !k.contains("time") && k != "wall");
            }
            v
        };
        assert_eq!(strip(&summaries[0]), strip(&summaries[1]));
    }
}

/// `torque --base-pass` (issue 16): every pass that applies gives the same torques to
/// rounding and names itself in `base_pass`; an unknown name or a pass that does not apply
/// is an input error naming the flag and the passes that do.
#[test]
fn torque_base_pass_picks_the_evaluation_and_refuses_what_does_not_apply() {
    let default = json_ok(&["torque", "paper", "--theta=-0.49,1.74,1.9", "--json"]);
    assert_eq!(default["base_pass"], "planar_rigid_arm");
    let tau = |v: &Value| -> Vec<f64> {
        v["tau"].as_array().unwrap().iter().map(|t| t.as_f64().unwrap()).collect()
    };
    let reference = tau(&default);
    for pass in ["direct_3d", "rigid_arm_3d", "planar", "planar_rigid_arm"] {
        let v =
            json_ok(&["torque", "paper", "--theta=-0.49,1.74,1.9", "--base-pass", pass, "--json"]);
        assert_eq!(v["base_pass"], pass);
        for (a, b) in tau(&v).iter().zip(&reference) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{pass}: {a} vs {b}");
        }
    }
    fails_with_input_error(
        &["torque", "paper", "--theta=-0.49,1.74,1.9", "--base-pass", "bogus"],
        &["--base-pass", "`bogus`", "direct_3d"],
    );
    let panda = scenario_file("panda6_reach_proposed.toml");
    fails_with_input_error(
        &["torque", &panda, "--theta=0,-0.785,0,-2.356,0,1.571,0.785", "--base-pass", "planar"],
        &["--base-pass", "`planar` does not apply", "direct_3d, rigid_arm_3d"],
    );
}
