"""The MuJoCo example, shortened (`--short`: 3 s per simulation): MuJoCo simulating
examples/mujoco/paper_planar.xml with the flexbase controller in the loop agrees with
flexbase's own simulator under the same 1 ms zero-order hold (the example's tolerances),
and MuJoCo's tool site agrees with flexbase's kinematics. Skipped without `mujoco`."""

import json
import subprocess
import sys

import pytest


def test_mujoco_example_short(repo, tmp_path):
    try:
        import mujoco  # noqa: F401
    except ImportError:
        pytest.skip("mujoco is not installed (pip install mujoco): MuJoCo example not run")
    script = repo / "examples" / "mujoco" / "paper_mujoco.py"
    p = subprocess.run(
        [sys.executable, str(script), "--short", "--no-figures", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=600,
    )
    print(p.stdout)
    assert p.returncode == 0, p.stdout + p.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["short"] and summary["failures"] == []
    names = [r["name"] for r in summary["runs"]]
    assert names == ["sim1_proposed_n3", "sim1_reference", "sim2_proposed_n3", "sim2_proposed_n5"]
    for run in summary["runs"]:
        diff = run["max_trajectory_difference_vs_sampled"]
        assert diff["e_t"] < 1e-6 and diff["x_b"] < 1e-6 and diff["e_r"] < 5e-6, run["name"]
        assert run["kinematic_check"] < 1e-12
    # Simulation 1 has no wrench: the two RK4 integrators then agree to rounding.
    assert summary["runs"][0]["max_trajectory_difference_vs_sampled"]["e_t"] < 1e-9
