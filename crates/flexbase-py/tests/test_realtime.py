"""The real-time step from Python (issue 21): `step_realtime` agrees with the library's
`step` where both apply, grades faults by what is still valid, never raises for a bad sample,
writes the torque in the configured convention, and rate-limits every command sent."""

import math

import numpy as np
import pytest

import flexbase

READY = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4])


def panda(repo, **kw):
    return flexbase.Controller(repo / "scenarios" / "panda6_reach_proposed.toml", **kw)


def test_step_realtime_equals_step_on_a_good_sample(repo):
    a, b = panda(repo), panda(repo)
    target = a.target_at(READY)
    rng = np.random.default_rng(21)
    for _ in range(20):
        theta = READY + rng.uniform(-0.2, 0.2, 7)
        rate = rng.uniform(-0.3, 0.3, 7)
        want = a.step(theta, rate, target).tau
        got = b.step_realtime(1e-3, theta, rate, target)
        assert got.ok and got.error is None and got.fault_action == "none"
        np.testing.assert_array_equal(got.tau, want)
    d = got.to_dict()
    assert d["fault_action"] == "none" and len(d["tau"]) == 7


def test_faults_are_graded_and_never_raise(repo):
    c = panda(repo)
    target = c.target_at(READY)
    good = c.step_realtime(1e-3, READY, np.zeros(7), target)
    # A bad target: the stored one is kept and the law runs.
    bad = c.step_realtime(1e-3, READY, np.zeros(7), np.full(7, np.nan))
    assert not bad.ok and bad.error_kind == "non_finite_input"
    assert bad.fault_action == "target_rejected"
    np.testing.assert_allclose(bad.tau, good.tau, atol=1e-12)
    off = target.copy()
    off[3:] *= 1.01
    r = c.step_realtime(1e-3, READY, np.zeros(7), off)
    assert r.error_kind == "not_unit_quaternion" and r.fault_action == "target_rejected"
    np.testing.assert_array_equal(c.stored_target, target)
    # A quaternion typed to 4 decimals is normalised.
    typed = np.round(c.target_at(READY + 0.2), 4)
    r = c.step_realtime(1e-3, READY, np.zeros(7), typed)
    assert r.ok and r.target_normalised
    # A NaN rate: the law on the rate differenced from the angles.
    r = c.step_realtime(1e-3, READY + 1e-4, np.full(7, np.nan))
    assert r.fault_action == "rate_from_position" and np.all(np.isfinite(r.tau))
    # A NaN angle and a lost sample: the policy holds.
    r = c.step_realtime(1e-3, np.full(7, np.nan), np.zeros(7))
    assert r.fault_action == "hold" and np.all(np.isfinite(r.tau))
    r = c.step_without_sample(1e-3)
    assert r.error_kind == "no_sample" and r.fault_action == "hold"
    # A period that is no period: the law with the nominal one, and said so.
    r = c.step_realtime(float("nan"), READY, np.zeros(7))
    assert r.error_kind == "invalid_period" and r.fault_action == "recovering" and r.overrun


def test_firmware_convention_and_gravity(repo):
    total = panda(repo)
    without = panda(repo, torque_output="without_fixed_base_gravity")
    assert without.torque_output == "without_fixed_base_gravity"
    target = total.target_at(READY)
    a = total.step_realtime(1e-3, READY, np.zeros(7), target).tau
    firmware = np.arange(7.0) + 1.0
    b = without.step_realtime(1e-3, READY, np.zeros(7), target, fixed_base_gravity=firmware).tau
    np.testing.assert_allclose(b + firmware, a, atol=1e-12)
    with pytest.raises(ValueError, match="fixed_base_gravity"):
        total.step_realtime(1e-3, READY, np.zeros(7), target, fixed_base_gravity=firmware)
    with pytest.raises(ValueError, match="torque_output"):
        panda(repo, torque_output="firmware")


def test_activate_and_the_rate_limit_on_every_command(repo):
    c = panda(repo, torque_output="without_fixed_base_gravity", torque_rate_limits=[1000.0] * 7)
    c.activate(READY)
    assert c.stored_target is not None
    rng = np.random.default_rng(5)
    previous = np.zeros(7)
    theta = READY.copy()
    for k in range(600):
        theta = theta + rng.uniform(-3e-4, 3e-4, 7)
        roll = rng.uniform()
        if roll < 0.05:
            r = c.step_without_sample(1e-3)
        elif roll < 0.1:
            r = c.step_realtime(1e-3, np.full(7, np.nan), np.zeros(7))
        elif roll < 0.15:
            r = c.step_realtime(4e-3, theta, np.full(7, np.inf))
        else:
            target = c.stored_target.copy()
            target[0] += 0.1 * min(k / 300, 1.0) / 300
            r = c.step_realtime(1e-3, theta, np.zeros(7), target)
        assert np.max(np.abs(r.tau - previous)) <= 1.0 + 1e-12, k
        previous = r.tau
    with pytest.raises(ValueError, match="theta"):
        c.activate(np.zeros(6))
