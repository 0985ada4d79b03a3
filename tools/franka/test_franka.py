"""The short FR3 harness run (< 2 min) and the facts it must show.

    /tmp/franka-venv/bin/python -m pytest tools/franka/test_franka.py -q

Skipped (with the reason) when pylibfranka, franky-sim, mujoco or flexbase is missing.
Runs as root in a private network namespace (run.py re-executes itself with
`unshare --net`).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

for mod in ("pylibfranka", "franky_sim", "mujoco", "pinocchio", "flexbase"):
    pytest.importorskip(mod)


def short_run(tmp_path_factory, *extra):
    out = tmp_path_factory.mktemp("fr3")
    p = subprocess.run([sys.executable, str(HERE / "run.py"), "--short", "--out", str(out),
                        *extra], capture_output=True, text=True, timeout=110)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return short_run(tmp_path_factory)


def test_connect_reply_layout():
    from sim_server import connect_reply_bytes, parse_connect_reply

    original = parse_connect_reply(connect_reply_bytes(False))
    patched = parse_connect_reply(connect_reply_bytes(True))
    # franky-sim: header size 20, status as uint16 -> libfranka reads version 0x0a00.
    assert original["size"] == 20 and original["version_as_libfranka_reads_it"] == 2560
    assert not original["strict_ok"]
    assert patched["size"] == 15 and patched["bytes"] == 15
    assert patched["status"] == 0 and patched["version_as_libfranka_reads_it"] == 10


def test_models_agree(results):
    v = results["verification"]
    assert v["max_abs_tool_position_diff_m"] < 1e-12
    assert v["max_abs_tool_rotation_entry_diff"] < 1e-12
    # fr3.xml's inertias are fr3_clean.urdf's rounded to 6 digits
    assert v["max_rel_mass_matrix_diff"] < 1e-5
    assert v["max_rel_gravity_diff"] < 1e-5
    assert v["settled_base_max_abs_diff"] < 1e-7


def test_loopback_only(results):
    assert results["sockets"]["all_ok"], json.dumps(results["sockets"], indent=1)
    for r in results["sockets"]["reach_proposed"]["server_sockets"]:
        assert r["local"].startswith("127.0.0.1:")


def test_lockstep_is_deterministic_and_on_time(results):
    assert results["determinism"]["bitwise_identical"]
    for name in ("reach_proposed", "reach_reference"):
        run = results["runs"][name]
        assert run["client"]["exception"] is None
        assert run["timing"]["command_lateness_steps"] == {str(0): run["steps"]}
        assert run["timing"]["held_steps"] == 0
        assert run["max_ncon"] == 0
        assert run["gravity_libfranka_vs_server_max_abs_nm"] < 1e-4  # float32 state


def test_proposed_beats_reference_through_the_real_loop(results):
    p = results["runs"]["reach_proposed"]["final_tool_error_m"]
    r = results["runs"]["reach_reference"]["final_tool_error_m"]
    assert p < r / 3, (p, r)


def test_real_loop_matches_flexbase_simulate(results):
    """The same system in flexbase's own simulator with the same 1 ms hold ends within
    5 µm of the real loop (measured 0.8 µm proposed, 0.2 µm reference). The two differ in
    what no model change removes: the state crosses the wire as float32 (q to 1.2e-7 rad,
    and θ̇ enters the damping every cycle), franky-sim integrates with MuJoCo's
    implicitfast where flexbase uses RK4, and fr3.xml's inertias are fr3_clean.urdf's
    rounded to 6 digits (1.3e-7 relative in M)."""
    assert results["system"]["armature_in_flexbase"], results["system"]["armature_note"]
    for key in ("reach_proposed", "reach_reference"):
        c = results["comparison"][key]
        assert c["flexbase_simulate_final_tool_error_m"] is not None, results[
            "flexbase_simulate"][key]
        assert c["final_tool_position_gap_m"] < 5e-6, c


def test_every_command_received_obeys_libfranka_rate_limit(results):
    """libfranka's limitRate allows 1000 N·m/s per joint, per 1 ms command, on the torque
    sent; pylibfranka's writeOnce does not run it, so flexbase must. Measured on every
    command the simulator received, in every run: reach, hold and every fault and recovery
    (the state's float32 does not touch the command, which is sent as float64)."""
    for name, run in results["runs"].items():
        assert run["max_dtau_received_nm"] <= 1000.0 * 1e-3 * (1 + 1e-9), (name, run[
            "max_dtau_received_per_joint_nm"])


def test_faults(results):
    """Faults through the real loop, against the fault-free run (bit-identical before the
    fault). Tolerances: a NaN θ̇ runs the law on θ̇ differenced from θ, so the tool follows
    the nominal run to the float32 state's noise (1 µm; measured 44 nm); a NaN sample holds
    one command and blends back over 50 ms (0.1 mm; measured 50 µm); a 4-cycle stall holds
    the last command in the simulator (10 µm; measured 0.94 µm); the 4-decimal quaternion
    is normalised and used (its rotation is 1e-4 rad from the typed one; 10 µm)."""
    runs = results["runs"]
    nan = runs["fault_nan_rates_5"]
    assert nan["client"]["exception"] is None
    assert nan["fault_result"]["client_actions"].get("rate_from_position") == 5
    assert nan["fault_vs_nominal"]["identical_before_fault"]
    assert nan["fault_vs_nominal"]["max_tool_deviation_m"] < 1e-6
    sample = runs["fault_nan_sample_1"]
    assert sample["fault_result"]["client_actions"].get("hold") == 1
    assert sample["fault_vs_nominal"]["max_tool_deviation_m"] < 1e-4
    stall = runs["fault_stall_4"]
    assert stall["fault_result"]["held_steps_server"] == 4
    assert stall["fault_result"]["lateness_max_steps"] == 4
    assert stall["fault_vs_nominal"]["identical_before_fault"]
    assert stall["fault_vs_nominal"]["max_tool_deviation_m"] < 1e-5
    typo = runs["fault_mistyped_target"]
    assert typo["client"]["exception"] is None
    assert typo["client"].get("targets_normalised", 0) > 0
    assert typo["fault_result"]["tool_displacement_during_max_m"] < 1e-5
