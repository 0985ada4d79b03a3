"""A moving target's feed-forward from Python: on the Panda circle scenario
(`feedforward = "acceleration"`), `set_target_rate` then `step` agrees with
`flexbase torque --target-rate … --target-acceleration … --json` to 1e-12, and bad rates are
refused with ValueError."""

import json

import numpy as np
import pytest

import flexbase

from test_agreement import agree, vec

SCENARIO = "scenarios/panda6_circle.toml"
THETA = np.array([0.1, -0.7, 0.1, -2.3, 0.1, 1.6, 0.8])
THETA_DOT = np.array([0.1, -0.05, 0.2, 0.0, -0.1, 0.05, 0.2])
RATE = np.array([0.1, -0.05, 0.02, 0.0, 0.01, -0.02, 0.005])
ACCELERATION = np.array([0.5, 0.2, -0.1, 0.0, 0.0, 0.0, 0.0])


def test_feedforward_step_agrees_with_cli(repo, run_cli):
    controller = flexbase.Controller(str(repo / SCENARIO))
    assert controller.feedforward == "acceleration"
    controller.set_target_rate(RATE, ACCELERATION)
    got = controller.step(THETA, THETA_DOT).to_dict()
    args = ["torque", SCENARIO, "--theta", vec(THETA), "--theta-dot", vec(THETA_DOT),
            "--target-rate", vec(RATE), "--target-acceleration", vec(ACCELERATION), "--json"]
    expected = json.loads(run_cli(*args).stdout)
    agree(got, expected)
    assert np.max(np.abs(got["tau_feedforward"])) > 1e-3


def test_bad_target_rates_are_refused(repo):
    controller = flexbase.Controller(str(repo / SCENARIO))
    with pytest.raises(ValueError, match="target_rate"):
        controller.set_target_rate(np.zeros(6))
    with pytest.raises(ValueError, match="target_acceleration"):
        controller.set_target_rate(RATE, np.full(7, np.nan))
