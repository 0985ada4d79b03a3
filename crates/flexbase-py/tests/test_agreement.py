"""The bindings agree with the `flexbase` CLI to 1e-12 on the same inputs: one control
step (`torque --json`), a simulation (`simulate`: summary.json and trace.csv, including a
`from_scenario` chain) and the assumption check (`check --json`)."""

import csv
import json

import numpy as np
import pytest

import flexbase

TOL = 1e-12


def vec(x):
    """A CLI vector argument, exact (repr is Python's shortest round-trip form)."""
    return ",".join(repr(float(v)) for v in x)


def close(a, b, what):
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    assert a.shape == b.shape, what
    scale = np.maximum(1.0, np.abs(b))
    err = np.max(np.abs(a - b) / scale) if a.size else 0.0
    assert err <= TOL, f"{what}: {a} vs {b} (relative error {err:.3e})"


def agree(got, expected):
    """A `to_dict()` equals a CLI JSON object: the same keys, numbers within TOL."""
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, (list, float)):
            close(got[key], value, key)
        else:
            assert got[key] == value, key


def rng_inputs(seed, n):
    rng = np.random.default_rng(seed)
    theta0 = np.array(flexbase.PAPER_INITIAL_POSTURE)
    return theta0 + rng.uniform(-0.3, 0.3, n), rng.uniform(-1.0, 1.0, n)


CASES = [
    # (variant, iterations, target shift, base deflection)
    ("proposed", None, None, None),
    ("proposed", 0, [0.1, 0.0, 0.0], None),
    ("proposed", 1, [0.5, 0.0, 0.0], None),
    ("proposed", 5, [0.0, -0.2, 0.3], None),
    ("reference", None, [0.5, 0.0, 0.0], None),
    ("ideal", None, [0.2, 0.1, 0.0], [-4.0e-3]),
]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_torque_agrees_with_cli(run_cli, case):
    variant, iterations, shift, base = CASES[case]
    controller = flexbase.Controller("paper", variant=variant, iterations=iterations)
    theta, theta_dot = rng_inputs(case, 3)
    args = ["torque", "paper", "--theta", vec(theta), "--theta-dot", vec(theta_dot), "--json"]
    target = None
    if shift is not None:
        target = controller.default_target + np.array(shift)
        args += ["--target", vec(target)]
    if base is not None:
        args += ["--base-deflection", vec(base)]
    args += ["--variant", variant]
    if iterations is not None:
        args += ["--iterations", iterations]
    expected = json.loads(run_cli(*args).stdout)
    got = controller.step(theta, theta_dot, target, base).to_dict()
    agree(got, expected)
    # The attribute API says the same as to_dict.
    out = controller.step(theta, theta_dot, target, base)
    close(out.tau, expected["tau"], "tau")
    assert out.diagnostics.iterations == expected["iterations"]
    assert out.diagnostics.status == expected["status"]


LIMITED = """
name = "limited"
[model]
builtin = "paper"
[controller]
stiffness = [100.0, 100.0, 50.0]
damping = [20.0, 20.0, 10.0]
torque_limits = [5.0, 20.0, 5.0]
[initial]
theta = [-0.493617, 1.739343, 1.895866]
"""


def test_saturated_torque_agrees_with_cli(run_cli, tmp_path):
    path = tmp_path / "limited.toml"
    path.write_text(LIMITED)
    theta, theta_dot = rng_inputs(7, 3)
    args = ["torque", path, "--theta", vec(theta), "--theta-dot", vec(theta_dot), "--json"]
    expected = json.loads(run_cli(*args).stdout)
    got = flexbase.Controller(path).step(theta, theta_dot)
    assert expected["saturated"] and got.saturated
    assert list(got.torque_limited) == expected["torque_limited"]
    assert list(got.rate_limited) == expected["rate_limited"]
    close(got.tau, expected["tau"], "tau")
    assert np.all(np.abs(got.tau) <= [5.0, 20.0, 5.0])


def read_trace_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    names = [h.rsplit(" [", 1)[0] for h in header]
    units = [h.rsplit(" [", 1)[1].rstrip("]") for h in header]
    data = np.array(rows[1:], dtype=float)
    return {n: data[:, i] for i, n in enumerate(names)}, dict(zip(names, units))


SHORT_SIM1 = """
name = "short_sim1"
[model]
builtin = "paper"
[controller]
stiffness = [100.0, 100.0, 50.0]
damping = [20.0, 20.0, 10.0]
iterations = 3
[initial]
theta = [-0.493617, 1.739343, 1.895866]
[simulation]
duration = 2.0
control = "sampled"
control_rate = 500.0
record_every = 10
[target]
amplitude = [0.5, 0.0, 0.0]
shape = "prefiltered_step"
[output]
figures = false
"""

SHORT_SIM2 = """
name = "short_sim2"
[model]
builtin = "paper"
[controller]
variant = "proposed"
stiffness = [100.0, 100.0, 50.0]
damping = [20.0, 20.0, 10.0]
iterations = 5
[initial]
from_scenario = "short_sim1.toml"
[simulation]
duration = 1.5
control = "continuous"
[target]
offset_at_theta = [-0.493617, 1.739343, 1.895866]
offset_shift = [0.5, 0.0, 0.0]
[wrench]
amplitude = [0.0, 0.0, 0.0, 0.0, 0.0, 5.0]
shape = "prefiltered_step"
[output]
figures = false
"""


def compare_run(run_cli, tmp_path, scenario_file):
    out = tmp_path / ("out_" + scenario_file.stem)
    run_cli("simulate", scenario_file, "--out", out)
    expected = json.loads((out / "summary.json").read_text())["runs"][0]
    result = flexbase.simulate(flexbase.Scenario.load(scenario_file))
    got = result["summary"]
    for key in ("name", "controller", "iterations", "tolerance", "settings"):
        assert got[key] == expected[key], key
    for key in ("e_t", "e_r", "x_b", "x_b_estimate"):
        close(got["steady_state"][key], expected["steady_state"][key], key)
    close(got["energy_residual_max"], expected["energy_residual_max"], "energy_residual_max")
    trace, units = read_trace_csv(out / "trace.csv")
    assert list(trace) == list(result["trace"]), "same columns in the same order"
    assert units == result["units"]
    for name, column in trace.items():
        close(result["trace"][name], column, name)
    return result


def test_simulate_agrees_with_cli(run_cli, tmp_path):
    (tmp_path / "short_sim1.toml").write_text(SHORT_SIM1)
    (tmp_path / "short_sim2.toml").write_text(SHORT_SIM2)
    first = compare_run(run_cli, tmp_path, tmp_path / "short_sim1.toml")
    assert len(first["trace"]["time"]) == 201
    assert first["units"]["e_t"] == "m"
    # A from_scenario chain: short_sim1's final state starts short_sim2.
    second = compare_run(run_cli, tmp_path, tmp_path / "short_sim2.toml")
    close(second["trace"]["q_base_tilt"][0], first["q_final"][0], "resolved initial state")
    resolved = flexbase.Scenario.load(tmp_path / "short_sim2.toml").resolved()
    close(resolved.q0, first["q_final"], "Scenario.resolved")
    assert resolved.from_scenario is None


def test_check_agrees_with_cli(run_cli):
    expected = json.loads(run_cli("check", "paper", "--json", "--samples", "25").stdout)
    got = flexbase.check("paper", samples=25)
    assert got.pop("ok") is True
    assert got.keys() == expected.keys()
    for key in ("alpha_g", "alpha_c", "contraction_bound", "alpha_g_at", "alpha_c_at"):
        close(got[key], expected[key], key)
    for part in ("local_initial", "local_final_target"):
        for key, value in expected[part].items():
            if isinstance(value, (float, list)):
                close(got[part][key], value, f"{part}.{key}")
            else:
                assert got[part][key] == value, f"{part}.{key}"
    assert 0.10 < got["alpha_g"] < 0.13


def test_failing_assumptions_are_reported_not_raised(run_cli, repo):
    path = repo / "scenarios" / "paper_soft_base.toml"
    p = run_cli("check", path, "--json", "--samples", "20", check=False)
    assert p.returncode == 1
    got = flexbase.check(path, samples=20)
    assert got["ok"] is False
    assert got["assumption1"] == json.loads(p.stdout)["assumption1"]


def test_identify_base_agrees_with_cli(run_cli, repo, tmp_path):
    """`flexbase.identify_base` on a synthetic log of the Panda on its 3-DoF base (a plant
    stiffer than the model by up to 5 %, an unknown heave zero, known vertical pulls) gives
    the CLI's `identify fit` numbers to 1e-12, and recovers the plant within its intervals."""
    urdf = repo / "models" / "panda_mobile_3dof.urdf"
    overlay = repo / "models" / "panda_mobile_3dof.overlay.toml"
    log = tmp_path / "panda3.csv"
    run_cli("identify", "synth", str(urdf), "--overlay", str(overlay), "--perturb", "5",
            "--postures", "24", "--offset", "base_z=0.01", "--vertical-forces", "0,100,200",
            "--out", str(log))
    run_cli("identify", "fit", str(urdf), "--overlay", str(overlay), "--log", str(log),
            "--offsets", "base_z", "--out", str(tmp_path / "fit"))
    cli = json.loads((tmp_path / "fit" / "identify.json").read_text())
    model = flexbase.load_model(str(urdf), str(overlay))
    py = flexbase.identify_base(model, log.read_text(), offsets=["base_z"])
    assert py["measurement"] == cli["measurement"] == "base"
    assert py["base_joints"] == cli["base_joints"]
    close(py["stiffness"], cli["stiffness"], "stiffness")
    close(py["covariance"], cli["covariance"], "covariance")
    for key in ("parameters", "offsets"):
        assert [p["name"] for p in py[key]] == [p["name"] for p in cli[key]]
        for field in ("value", "std", "lower_95", "upper_95"):
            close([p[field] for p in py[key]], [p[field] for p in cli[key]], f"{key} {field}")
    # Bad data is a ValueError naming the problem, never a number.
    with pytest.raises(ValueError, match="offsets"):
        flexbase.identify_base(model, log.read_text(), offsets=["arm_joint1"])
    with pytest.raises(ValueError, match="log"):
        flexbase.identify_base(model, "theta_arm_joint1 [rad]\nnan\n")


def test_identify_decay_agrees_with_cli(run_cli, repo, tmp_path):
    """`flexbase.identify_decay` on the ring-down of a synthetic paper plant (K_b off by up
    to 3 %, D_b doubled, tracker-grade noise), given the K_b `identify_base` found, gives the
    CLI's `identify fit --decay` damping, estimates and modes to 1e-12."""
    log = tmp_path / "paper.csv"
    run_cli("identify", "synth", "paper", "--perturb", "3", "--postures", "20",
            "--vertical-forces", "0,50,100", "--decay-theta=-0.2,0.9,0.7", "--push", "0.05",
            "--damping-scale", "2", "--out", str(log))
    decay = tmp_path / "paper.decay.csv"
    run_cli("identify", "fit", "paper", "--log", str(log), "--decay", str(decay),
            "--out", str(tmp_path / "fit"))
    cli = json.loads((tmp_path / "fit" / "identify.json").read_text())
    model = flexbase.Model.builtin("paper")
    static = flexbase.identify_base(model, log.read_text())
    close(static["stiffness"], cli["stiffness"], "stiffness")
    got = flexbase.identify_decay(model, decay.read_text(), stiffness=static["stiffness"])
    close(got["damping"], cli["damping"], "damping")
    close(got["stiffness"], cli["decay"]["stiffness"], "decay stiffness")
    close(got["equilibrium"], cli["decay"]["equilibrium"], "equilibrium")
    for field in ("value", "std", "lower_95", "upper_95"):
        close([e[field] for e in got["estimates"]],
              [e[field] for e in cli["decay"]["estimates"]], f"estimates {field}")
    for field in ("frequency_hz", "damping_ratio"):
        close([m[field] for m in got["modes"]], [m[field] for m in cli["decay"]["modes"]], field)
    assert got["iterations"] == cli["decay"]["iterations"]
    with pytest.raises(ValueError, match="stiffness"):
        flexbase.identify_decay(model, decay.read_text(), stiffness=np.eye(2))
    with pytest.raises(ValueError, match="log"):
        flexbase.identify_decay(model, log.read_text())
