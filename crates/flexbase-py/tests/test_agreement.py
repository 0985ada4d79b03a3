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
    assert got.keys() == expected.keys()
    for key, value in expected.items():
        if isinstance(value, list) or isinstance(value, float):
            close(got[key], value, key)
        else:
            assert got[key] == value, key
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
