"""The robot side: pylibfranka's synchronous torque loop with flexbase as the controller.

    readOnce -> (θ = state.q, θ̇ = state.dq) -> FlexbaseAdapter.command -> writeOnce(Torques)

`FlexbaseAdapter.command(dt, q, dq, g_firmware)` returns the torque in the robot's
(firmware) convention, without the fixed-base gravity the robot adds itself, from
`Controller.step_realtime`: flexbase's own fault policy, target check, firmware convention
and rate limit (docs/realtime.md; the C++ libfranka callback there mirrors this loop).

Gravity: the robot adds g_fw(θ), its own fixed-base model's gravity. The adapter hands
flexbase what it is given as `g_firmware`: by default libfranka's `Model.gravity(state)`
(the model libfranka builds from the URDF the robot serves, with the robot's end effector
and the gravity vector from the state; franky-sim needs patch P4 for the latter), so the two
cancel exactly. `--gravity flexbase` lets flexbase subtract its own g_m(0, θ) instead (the
`without_fixed_base_gravity` default), to measure what the model mismatch costs.

Run by run.py; alone: python client.py --scenario S.toml --out client.npz [--fault ...]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

# libfranka's kMaxTorqueRate (N·m/s per joint, per 1 ms command): what Robot::control's
# limitRate would enforce, which pylibfranka's writeOnce does not run.
LIBFRANKA_MAX_TORQUE_RATE = 1000.0


class FlexbaseAdapter:
    """flexbase's compliance controller behind the robot's torque interface, on
    `Controller.step_realtime`: the fault policy (graded: a bad target keeps the stored
    one, a bad θ̇ runs the law on θ̇ differenced from θ, a bad θ holds then ramps to
    gravity), the target check and the firmware convention are flexbase's own
    (`torque_output="without_fixed_base_gravity"`, the firmware's gravity handed over as
    `fixed_base_gravity`), and so is the rate limit on what is sent, at libfranka's
    1000 N·m/s per 1 ms command."""

    def __init__(self, scenario_path: str, gravity: str = "libfranka"):
        import flexbase

        self.scenario = flexbase.Scenario.load(scenario_path)
        self.controller = flexbase.Controller(
            self.scenario, torque_output="without_fixed_base_gravity",
            torque_rate_limits=[LIBFRANKA_MAX_TORQUE_RATE] * 7)
        self.gravity = gravity
        self.t = 0.0
        self.target_override = None
        self.last_target = None
        self.last_result = None
        self.last_g_fw = None
        self.step_time = float("nan")
        self.active = False

    def set_target(self, target, normalize: bool = False):
        """A target in task coordinates (pose: x, y, z, qw, qx, qy, qz), used from the next
        command on instead of the scenario's signal; flexbase checks it (a quaternion within
        1e-3 of unit norm is normalised, a worse one refused and the stored target kept).
        `normalize`: scale the quaternion to unit length first."""
        target = np.array(target, dtype=float)
        if normalize:
            target[3:] /= np.linalg.norm(target[3:])
        self.target_override = target

    def scenario_target(self, t: float) -> np.ndarray:
        return np.asarray(self.scenario.target(t)[0], dtype=float)

    def command(self, dt, q, dq, g_firmware=None):
        """τ_out (N·m, 7) in the firmware convention for one cycle of dt seconds (libfranka
        reports 0 on the first: the nominal period is used), and what happened."""
        q = np.asarray(q, dtype=float)
        dq = np.asarray(dq, dtype=float)
        if not self.active:  # take over the arm: seeds the fault policy and the limiter
            self.controller.activate(q)
            self.active = True
        self.t += dt
        target = self.target_override if self.target_override is not None else \
            self.scenario_target(self.t)
        kw = {}
        if self.gravity == "libfranka" and g_firmware is not None:
            g = np.asarray(g_firmware, dtype=float)
            if np.all(np.isfinite(g)):
                self.last_g_fw = g
            kw["fixed_base_gravity"] = self.last_g_fw
        t0 = time.perf_counter()
        r = self.controller.step_realtime(dt if dt > 0 else 1e-3, q, dq, target, **kw)
        self.step_time = time.perf_counter() - t0
        rejected = r.fault_action == "target_rejected"
        self.last_target = (np.asarray(self.controller.stored_target, dtype=float)
                            if self.controller.stored_target is not None else target)
        self.last_result = self.controller.last_output()
        tau = np.asarray(r.tau, dtype=float)
        if self.gravity == "flexbase":
            g = np.asarray(self.controller.model.gravity_torques(
                np.concatenate([np.zeros(self.controller.model.base_dof), q]))[
                    self.controller.model.base_dof:]) if np.all(np.isfinite(q)) else None
            if g is not None:
                self.last_g_fw = g
        g = self.last_g_fw if self.last_g_fw is not None else np.zeros(len(tau))
        info = {"action": {"none": "law"}.get(r.fault_action, r.fault_action),
                "target_rejected": rejected, "tau_total": tau + g,
                "target_normalised": bool(r.target_normalised)}
        if not r.ok and "target_error" not in info and rejected:
            info["target_error"] = r.error
        return tau, info


# ------------------------------------------------------------------------ loop ----


def run(args) -> dict:
    import pylibfranka as pf

    robot = pf.Robot(args.host, pf.RealtimeConfig.kIgnore)
    state = robot.read_once()
    franka_model = robot.load_model()
    adapter = FlexbaseAdapter(args.scenario, gravity=args.gravity)
    rows = {k: [] for k in ("t", "dt", "message_time", "q", "dq", "tau_total", "tau_out",
                            "g_fw", "g_libfranka", "base_estimate", "action", "target_rejected",
                            "latency_adapter", "latency_step", "latency_gravity",
                            "cycle_wall", "wall",
                            "target")}
    result = {"exception": None, "fault": args.fault}
    ctl = robot.start_torque_control()
    t = 0.0
    cycle = 0
    fault_left = 0
    stalled = False
    mistyped = None
    last_wall = time.perf_counter()
    cpu_start = time.process_time()
    try:
        while True:
            state, duration = ctl.readOnce()
            wall = time.perf_counter()
            dt = duration.to_sec()
            t += dt
            q = np.array(state.q, dtype=float)
            dq = np.array(state.dq, dtype=float)
            t0 = time.perf_counter()
            g_lf = np.array(franka_model.gravity(state), dtype=float)
            t1 = time.perf_counter()
            fault_now = args.fault != "none" and t >= args.fault_time - 1e-9
            if fault_now and args.fault in ("nan_rates", "nan_sample") and \
                    fault_left == 0 and not stalled:
                fault_left = args.fault_cycles
                stalled = True  # once
            if fault_left > 0:
                dq[:] = np.nan
                if args.fault == "nan_sample":
                    q[:] = np.nan
                fault_left -= 1
            if fault_now and args.fault == "mistyped_target" and mistyped is None:
                good = adapter.scenario_target(t)
                mistyped = good.copy()
                mistyped[3:] = np.round(mistyped[3:], 4)
                adapter.set_target(mistyped, normalize=args.target_policy == "normalize")
                result["mistyped_target"] = mistyped.tolist()
                result["correct_target"] = good.tolist()
                result["mistyped_quaternion_norm_minus_1"] = float(
                    np.linalg.norm(mistyped[3:]) - 1.0)
            tau_out, info = adapter.command(dt, q, dq, g_lf)
            t2 = time.perf_counter()
            r = adapter.last_result
            rows["t"].append(t)
            rows["dt"].append(dt)
            rows["message_time"].append(state.time.to_sec())
            rows["q"].append(q)
            rows["dq"].append(dq)
            rows["tau_total"].append(info["tau_total"])
            rows["tau_out"].append(tau_out)
            rows["g_fw"].append(adapter.last_g_fw)
            rows["g_libfranka"].append(g_lf)
            est = getattr(r, "base_estimate", None)
            rows["base_estimate"].append(np.asarray(est) if est is not None
                                         else np.full(6, np.nan))
            rows["action"].append(info["action"])
            rows["target_rejected"].append(info["target_rejected"])
            if info.get("target_normalised"):
                result["targets_normalised"] = result.get("targets_normalised", 0) + 1
            if info.get("target_error") and "target_error" not in result:
                result["target_error"] = info["target_error"]
            rows["latency_adapter"].append(t2 - t1)
            rows["latency_step"].append(adapter.step_time)
            adapter.step_time = float("nan")
            rows["latency_gravity"].append(t1 - t0)
            rows["cycle_wall"].append(wall - last_wall)
            rows["wall"].append(wall)
            rows["target"].append(adapter.last_target if adapter.last_target is not None
                                  else np.full(7, np.nan))
            last_wall = wall
            cycle += 1
            if args.fault == "stall" and fault_now and not stalled:
                stalled = True
                result["stall_at_t"] = t
                time.sleep(args.stall_sleep)
            if args.fault == "nan_torque_unguarded" and fault_now and not stalled:
                stalled = True
                result["nan_torque_at_t"] = t
                tau_out = np.full(7, np.nan)
            finish = t >= args.duration - 1e-9
            cmd = pf.Torques([float(v) for v in tau_out])
            if finish:
                cmd.motion_finished = True
            ctl.writeOnce(cmd)
            if finish:
                break
    except Exception as e:  # what libfranka does with it is the measurement
        result["exception"] = f"{type(e).__name__}: {e}"
    result["cycles"] = cycle
    result["t_end"] = t
    cpu = time.process_time() - cpu_start
    result["cpu_s"] = cpu
    result["cpu_per_cycle_us"] = 1e6 * cpu / max(cycle, 1)
    out = {}
    for k, v in rows.items():
        if k == "action":
            out[k] = np.array(v, dtype="U24")
        else:
            out[k] = np.array(v, dtype=float)
    np.savez(args.out, **out)
    del ctl
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--duration", type=float, required=True, help="simulated seconds")
    ap.add_argument("--out", required=True)
    ap.add_argument("--gravity", choices=["libfranka", "flexbase"], default="libfranka")
    ap.add_argument("--fault", default="none",
                    choices=["none", "nan_rates", "nan_sample", "mistyped_target", "stall",
                             "nan_torque_unguarded"])
    ap.add_argument("--fault-time", type=float, default=0.5)
    ap.add_argument("--fault-cycles", type=int, default=5)
    ap.add_argument("--target-policy", choices=["reject", "normalize"], default="reject",
                    help="mistyped_target: hand it to flexbase as typed, or normalised")
    ap.add_argument("--stall-sleep", type=float, default=0.0, help="wall seconds")
    args = ap.parse_args()
    result = run(args)
    print("RESULT " + json.dumps(result), flush=True)


if __name__ == "__main__":
    sys.exit(main())
