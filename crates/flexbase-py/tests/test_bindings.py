"""The Python API: loading models and scenarios, the controller's outputs and their
consistency, derived scenarios, and errors raised as Python exceptions with the library's
messages."""

import numpy as np
import pytest

import flexbase

THETA0 = np.array(flexbase.PAPER_INITIAL_POSTURE)


def test_builtin_model(repo):
    m = flexbase.Model.builtin("paper")
    assert (m.dof, m.base_dof, m.arm_dof) == (4, 1, 3)
    assert m.joint_names == ["base_tilt", "joint1", "joint2", "joint3"]
    assert m.tool_frame == "tool"
    np.testing.assert_array_equal(m.gravity, [0.0, -9.81, 0.0])
    np.testing.assert_array_equal(m.base_stiffness, [[10000.0]])
    np.testing.assert_array_equal(m.base_damping, [[1400.0]])
    assert m.total_mass == pytest.approx(112.5)
    position, rotation = m.frame_pose(np.r_[0.0, THETA0])
    assert position[0] == pytest.approx(-0.2369, abs=1e-4)
    assert position[1] == pytest.approx(1.4000, abs=1e-4)
    assert rotation.shape == (3, 3)
    # The same model from the shipped TOML file, by text and by path.
    text = (repo / "models" / "paper_planar.toml").read_text()
    q = np.r_[0.01, THETA0]
    for other in (flexbase.Model.from_toml(text), flexbase.load_model(repo / "models" / "paper_planar.toml")):
        np.testing.assert_array_equal(other.gravity_torques(q), m.gravity_torques(q))
        np.testing.assert_array_equal(other.mass_matrix(q), m.mass_matrix(q))


def test_urdf_with_overlay(repo):
    urdf = repo / "models" / "bench_1p3.urdf"
    overlay = repo / "models" / "bench_1p3.overlay.toml"
    by_path = flexbase.Model.load(urdf, overlay=overlay)
    by_text = flexbase.Model.from_urdf(urdf.read_text(), overlay.read_text())
    assert by_path.base_dof == 1 and by_path.arm_dof == 3
    assert by_path.tool_frame == "tool"
    q = np.linspace(0.1, 0.4, by_path.dof)
    np.testing.assert_array_equal(by_path.gravity_torques(q), by_text.gravity_torques(q))
    # Without the overlay there is no elastic base.
    assert flexbase.Model.from_urdf(urdf.read_text()).base_dof == 0


def test_step_outputs_are_consistent():
    c = flexbase.Controller("paper")
    assert (c.variant, c.iterations, c.task, c.frame, c.target_len) == ("proposed", 3, "planar", "tool", 3)
    np.testing.assert_array_equal(np.diag(c.stiffness), [100.0, 100.0, 50.0])
    np.testing.assert_array_equal(np.diag(c.damping), [20.0, 20.0, 10.0])
    theta_dot = np.array([0.1, -0.2, 0.3])
    target = c.default_target + [0.5, 0.0, 0.0]
    out = c.step(THETA0, theta_dot, target)
    assert isinstance(out.tau, np.ndarray) and out.tau.dtype == np.float64 and out.tau.shape == (3,)
    np.testing.assert_allclose(out.tau, out.tau_gravity + out.tau_stiffness + out.tau_damping, rtol=0, atol=1e-12)
    d = out.diagnostics
    assert d.iterations == 3 and d.status in ("converged", "iteration_limit")
    assert 0.1 < d.contraction_estimate < 0.2
    assert out.base_estimate.shape == (1,) and out.task_error.shape == (3,)
    # Lists work as inputs too, and torque() is step().tau.
    np.testing.assert_array_equal(c.torque(list(THETA0), list(theta_dot), list(target)), out.tau)
    # The default target has zero error at the initial posture with x_b = 0.
    np.testing.assert_allclose(c.target_at(THETA0), c.default_target, atol=1e-15)
    # Reference: the base is ignored; the true error at x_b differs from the estimate's.
    ref = flexbase.Controller("paper", variant="reference").step(THETA0)
    np.testing.assert_array_equal(ref.base_estimate, [0.0])
    assert ref.diagnostics.iterations == 0 and ref.diagnostics.status == "not_estimated"
    e_true = c.task_error_at(THETA0, [-4e-3])
    assert abs(e_true[0]) > 1e-3


def test_scenarios_and_replace(repo):
    s = flexbase.Scenario.builtin("paper_sim1")
    assert (s.name, s.variant, s.iterations, s.task, s.control) == ("paper_sim1", "proposed", 3, "planar", "continuous")
    assert s.duration == 30.0 and s.step == 0.001 and s.integrator == "rk4"
    np.testing.assert_array_equal(s.q0, np.r_[0.0, THETA0])
    value, rate = s.target(1.0)
    x0 = s.target(0.0)[0]
    assert value[0] - x0[0] == pytest.approx(0.5 * (1 - 2 * np.exp(-1.0)))
    assert rate[0] == pytest.approx(0.5 * np.exp(-1.0))
    r = s.replace(variant="reference", duration=0.5, control="sampled", control_rate=500.0, q0=np.r_[0.001, THETA0])
    assert (r.variant, r.duration, r.control, r.control_rate) == ("reference", 0.5, "sampled", 500.0)
    assert s.variant == "proposed", "replace returns a copy"
    t = s.replace(tolerance=1e-10, max_iterations=40)
    assert t.tolerance == 1e-10 and t.iterations == 40
    s2 = flexbase.Scenario.builtin("paper_sim2")
    assert s2.from_scenario == "paper_sim1"
    np.testing.assert_allclose(s2.wrench(40.0)[0], [0, 0, 0, 0, 0, 5.0], rtol=1e-15, atol=0)
    assert s2.wrench_frame == "tool"
    by_path = flexbase.load_scenario(repo / "scenarios" / "paper_mismatch.toml")
    assert by_path.control == "sampled" and by_path.control_rate == 1000.0
    assert by_path.controller_model.base_stiffness[0, 0] == pytest.approx(13000.0)
    assert by_path.plant.base_stiffness[0, 0] == 10000.0


def test_simulate_returns_arrays_and_summary():
    s = flexbase.Scenario.builtin("paper_sim1").replace(duration=0.2, record_every=2)
    result = flexbase.simulate(s, name="tiny")
    trace = result["trace"]
    assert len(trace["time"]) == 101 and trace["time"][-1] == pytest.approx(0.2)
    assert result["units"]["q_base_tilt"] == "rad" and result["units"]["tau_joint1"] == "N*m"
    summary = result["summary"]
    assert summary["name"] == "tiny" and summary["controller"] == "proposed"
    assert summary["steady_state"]["e_t"] == trace["e_t"][-1]
    assert summary["steady_state"]["x_b"] == [result["q_final"][0]]
    assert summary["energy_residual_max"] < 1e-9
    assert result["q_final"].shape == (4,) and result["q_dot_final"].shape == (4,)


# ---- errors -------------------------------------------------------------------------


def test_step_input_errors_raise_value_error():
    c = flexbase.Controller("paper")
    with pytest.raises(ValueError, match="theta has 2 entries, expected 3"):
        c.step([0.0, 1.0])
    with pytest.raises(ValueError, match="theta_dot has 4 entries, expected 3"):
        c.step(THETA0, np.zeros(4))
    with pytest.raises(ValueError, match="target has 2 entries, expected 3"):
        c.step(THETA0, None, [0.0, 1.0])
    with pytest.raises(ValueError, match="theta is not finite"):
        c.step([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="ideal variant needs the true base deflection"):
        flexbase.Controller("paper", variant="ideal").step(THETA0)
    with pytest.raises(ValueError, match="base_deflection has 2 entries"):
        flexbase.Controller("paper", variant="ideal").step(THETA0, None, None, [0.0, 0.0])
    with pytest.raises((TypeError, ValueError)):
        c.step("not a vector")
    with pytest.raises((TypeError, ValueError)):
        c.step(np.zeros((3, 1)))
    # After an error the controller still works.
    assert np.all(np.isfinite(c.step(THETA0).tau))


def test_settings_errors_raise_value_error():
    with pytest.raises(ValueError, match="`fancy` is not `proposed`, `reference` or `ideal`"):
        flexbase.Controller("paper", variant="fancy")
    with pytest.raises(ValueError, match="at most 1000 iterations"):
        flexbase.Controller("paper", iterations=5000)
    with pytest.raises(ValueError, match="either `iterations` or `tolerance`"):
        flexbase.Scenario.builtin("paper").replace(iterations=3, tolerance=1e-9)
    with pytest.raises(ValueError, match="tolerance"):
        flexbase.Controller("paper", tolerance=-1.0)
    with pytest.raises(ValueError, match="q0: expected 4 values, got 3"):
        flexbase.Scenario.builtin("paper").replace(q0=THETA0)
    with pytest.raises(ValueError, match="control: `fast`"):
        flexbase.Scenario.builtin("paper").replace(control="fast")


def test_model_and_scenario_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown built-in model `nope`"):
        flexbase.Model.builtin("nope")
    with pytest.raises(ValueError, match="unknown model `model.xml`"):
        flexbase.load_model("model.xml")
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        flexbase.load_model(tmp_path / "missing.toml")
    with pytest.raises(FileNotFoundError, match="missing.toml"):
        flexbase.load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="unknown scenario"):
        flexbase.load_scenario("nope")
    bad = 'name = "x"\n[model]\nbuiltin = "paper"\n[controller]\nstiffness = [1.0, 1.0]\ndamping = [1.0, 1.0, 1.0]\n'
    with pytest.raises(ValueError, match=r"controller\.stiffness.*expected 3 diagonal entries, got 2"):
        flexbase.Scenario.from_toml(bad)
    with pytest.raises(ValueError, match="unknown field `colour`"):
        flexbase.Scenario.from_toml('name = "x"\ncolour = 1\n')
    with pytest.raises(ValueError, match=r"links\[1\]\.mass|mass"):
        flexbase.Model.from_toml('name = "m"\n[[links]]\nname = "w"\n[[links]]\nname = "r"\nmass = -1.0\n'
                                 '[[joints]]\nname = "j"\ntype = "revolute"\nparent = "w"\nchild = "r"\naxis = [0, 0, 1]\n')
    with pytest.raises(ValueError, match="URDF"):
        flexbase.Model.from_urdf("<robot name='r'><link name='a'/></rob>")
    with pytest.raises(ValueError, match="q has 3 entries, the model has 4 DoF"):
        flexbase.Model.builtin("paper").frame_pose([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown frame `hand`"):
        flexbase.Model.builtin("paper").frame_pose(np.zeros(4), "hand")


def test_run_failure_raises_run_error():
    # A huge initial base velocity makes the state blow up: a failed run, not bad input.
    s = flexbase.Scenario.builtin("paper_sim1").replace(duration=1.0, step=0.05, q_dot0=[1e6, 0.0, 0.0, 0.0])
    with pytest.raises(flexbase.RunError):
        flexbase.simulate(s)
    assert issubclass(flexbase.RunError, RuntimeError)


def test_base_pass_picks_the_evaluation_and_refuses_what_does_not_apply(repo):
    """Issue 16: every evaluation strategy gives the same torques to rounding; an unknown
    or inapplicable one is a ValueError naming those that apply."""
    c = flexbase.Controller("paper")
    assert c.base_pass == "planar_rigid_arm"
    assert c.applicable_passes == ["direct_3d", "rigid_arm_3d", "planar", "planar_rigid_arm"]
    theta = flexbase.PAPER_INITIAL_POSTURE
    reference = c.step(theta, [0.1, -0.2, 0.3]).tau
    for name in c.applicable_passes:
        other = flexbase.Controller("paper")
        other.base_pass = name
        assert other.base_pass == name
        tau = other.step(theta, [0.1, -0.2, 0.3]).tau
        assert np.allclose(tau, reference, rtol=1e-12, atol=1e-12), name
    with pytest.raises(ValueError, match="`bogus` is not direct_3d"):
        c.base_pass = "bogus"
    panda = flexbase.Controller(str(repo / "scenarios" / "panda6_reach_proposed.toml"))
    assert panda.applicable_passes == ["direct_3d", "rigid_arm_3d"]
    with pytest.raises(ValueError, match="does not apply"):
        panda.base_pass = "planar"
