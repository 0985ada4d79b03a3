"""The projected null space from Python: a step on the Panda's 6-DoF base with
`[controller.nullspace] projection = "static"` agrees with `flexbase torque --json` to
1e-12, `nullspace_projection` switches the projector (and refuses an unknown name), and
the projected term does not act on the task (J_m τ_n = 0 for the static projector)."""

import json

import numpy as np
import pytest

import flexbase

from test_agreement import agree, vec

SCENARIO = "scenarios/panda6_reach_nullspace.toml"
THETA = np.array([0.1, -0.7, 0.1, -2.3, 0.1, 1.6, 0.8])
THETA_DOT = np.array([0.1, -0.05, 0.2, 0.0, -0.1, 0.05, 0.2])


def test_projected_step_agrees_with_cli(repo, run_cli):
    controller = flexbase.Controller(str(repo / SCENARIO))
    assert controller.nullspace_projection == "static"
    args = ["torque", SCENARIO, "--theta", vec(THETA), "--theta-dot", vec(THETA_DOT), "--json"]
    expected = json.loads(run_cli(*args).stdout)
    got = controller.step(THETA, THETA_DOT).to_dict()
    agree(got, expected)
    assert got["nullspace_projection"] == "static"
    assert got["nullspace_regularised"] is False
    assert np.max(np.abs(got["tau_nullspace_projection"])) > 1e-3


def test_nullspace_projection_switches_and_refuses_unknown_names(repo):
    controller = flexbase.Controller(str(repo / SCENARIO))
    unprojected = controller.step(THETA, THETA_DOT).to_dict()
    controller.nullspace_projection = "unprojected"
    plain = controller.step(THETA, THETA_DOT).to_dict()
    assert np.all(np.asarray(plain["tau_nullspace_projection"]) == 0.0)
    assert not np.allclose(plain["tau_nullspace"], unprojected["tau_nullspace"])
    controller.nullspace_projection = "dynamically_consistent"
    assert controller.nullspace_projection == "dynamically_consistent"
    dc = controller.step(THETA, THETA_DOT).to_dict()
    assert dc["nullspace_projection"] == "dynamically_consistent"
    with pytest.raises(ValueError, match="`sideways` is not one of"):
        controller.nullspace_projection = "sideways"
    assert controller.nullspace_projection == "dynamically_consistent"
    # A controller without a null-space term says so.
    bare = flexbase.Controller(str(repo / "scenarios/panda6_reach_proposed.toml"))
    assert bare.nullspace_projection is None
    with pytest.raises(ValueError, match="no null-space term"):
        bare.nullspace_projection = "static"
