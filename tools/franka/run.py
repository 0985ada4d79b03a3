"""Orchestrates the FR3 harness: flexbase behind pylibfranka, over the Franka network
protocol, against franky-sim (MuJoCo), all on loopback; then `flexbase simulate` of the
same system for comparison. Writes results.json into --out.

    python tools/franka/run.py [--short] [--out DIR]

Needs the venv of requirements.txt with flexbase installed (README.md). Every process has
a hard timeout. By default it re-executes itself in a private network namespace
(`unshare --net`, loopback only: libfranka binds its own UDP socket to 0.0.0.0, which this
harness cannot change), and it asserts that every socket of the run is on loopback.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
sys.path.insert(0, str(HERE))
import system as fsys  # noqa: E402

PY = sys.executable


# ------------------------------------------------------------------- sockets ----


def in_private_loopback_netns() -> bool:
    """The only network interface is `lo` (a namespace of our own: `unshare --net`)."""
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    names = [l.split(":")[1].strip().split("@")[0] for l in links.splitlines() if l.strip()]
    return names == ["lo"]


def socket_snapshot() -> list:
    """Every TCP listener and bound UDP socket (`ss -H -lntup` + `ss -H -anup`)."""
    rows = []
    for flags in ("-H -lntp", "-H -anup"):
        out = subprocess.run(["ss", *flags.split()], capture_output=True, text=True).stdout
        for line in out.splitlines():
            parts = line.split()
            if len(parts) < 5:
                continue
            proto = "tcp" if "t" in flags else "udp"
            local = parts[3]
            pids = [int(p) for p in re.findall(r"pid=(\d+)", line)]
            rows.append({"proto": proto, "state": parts[0], "local": local, "pids": pids})
    return rows


def loopback(addr: str) -> bool:
    host = addr.rsplit(":", 1)[0].strip("[]")
    return host.startswith("127.") or host == "::1"


def check_sockets(snapshots, server_pid, netns: bool) -> dict:
    seen = {}
    for snap in snapshots:
        for r in snap:
            seen[(r["proto"], r["local"], tuple(r["pids"]))] = r
    rows = list(seen.values())
    server = [r for r in rows if server_pid in r["pids"]]
    others = [r for r in rows if server_pid not in r["pids"]]
    server_ok = bool(server) and all(loopback(r["local"]) for r in server)
    wildcard = [r for r in rows if not loopback(r["local"])]
    ok = server_ok and (not wildcard or netns)
    return {"ok": ok, "server_sockets": server, "other_sockets": others,
            "non_loopback_bound": wildcard, "private_loopback_netns": netns,
            "note": ("sockets bound to a wildcard address are libfranka's own UDP socket "
                     "(it binds 0.0.0.0); inside this private network namespace the only "
                     "interface is lo, so it is reachable from loopback only")
            if wildcard and netns else ""}


# ---------------------------------------------------------------- processes ----


def run_case(name, system, scenario, duration, out, *, stepping="lockstep",
             miss_period=0.05, fault="none", fault_time=0.5, fault_cycles=5, stall_sleep=0.0,
             gravity="libfranka", target_policy="reject", nominal=None, timeout=None):
    """One server + client session. Returns the parsed outputs and the logs' paths."""
    out = Path(out)
    srv_log, cli_log = out / f"{name}.server.npz", out / f"{name}.client.npz"
    timeout = timeout or (60.0 + 40.0 * duration)
    server = subprocess.Popen(
        [PY, str(HERE / "sim_server.py"), "--system", system.dir, "--log", str(srv_log),
         "--stepping", stepping, "--miss-period", repr(miss_period),
         "--max-wall", repr(timeout)],
        stdout=subprocess.PIPE, stderr=open(out / f"{name}.server.err", "w"), text=True)
    ready = None
    t0 = time.time()
    try:
        while time.time() - t0 < 60:
            line = server.stdout.readline()
            if not line:
                break
            if line.startswith("READY "):
                ready = json.loads(line[6:])
                break
        if ready is None:
            raise RuntimeError(f"{name}: server did not start (see {name}.server.err)")
        client = subprocess.Popen(
            [PY, str(HERE / "client.py"), "--scenario", scenario, "--duration", repr(duration),
             "--out", str(cli_log), "--gravity", gravity, "--fault", fault,
             "--fault-time", repr(fault_time), "--fault-cycles", str(fault_cycles),
             "--stall-sleep", repr(stall_sleep), "--target-policy", target_policy],
            stdout=subprocess.PIPE, stderr=open(out / f"{name}.client.err", "w"), text=True)
        snaps = []
        t1 = time.time()
        while client.poll() is None:
            if time.time() - t1 > timeout:
                client.kill()
                raise RuntimeError(f"{name}: client timed out after {timeout} s")
            snaps.append(socket_snapshot())
            time.sleep(0.25)
        result = None
        for line in client.stdout.read().splitlines():
            if line.startswith("RESULT "):
                result = json.loads(line[7:])
        if result is None:
            raise RuntimeError(f"{name}: client failed (see {name}.client.err)")
        try:
            rest, _ = server.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            server.terminate()
            rest, _ = server.communicate(timeout=10)
        done = None
        for line in (rest or "").splitlines():
            if line.startswith("DONE "):
                done = json.loads(line[5:])
    finally:
        for p in (server,):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    return {"name": name, "ready": ready, "done": done, "client": result, "q0": system.theta0,
            "server_log": str(srv_log), "client_log": str(cli_log), "snapshots": snaps,
            "scenario": scenario, "duration": duration, "stepping": stepping,
            "miss_period": miss_period, "fault": fault, "fault_time": fault_time,
            "fault_cycles": fault_cycles, "stall_sleep": stall_sleep, "gravity": gravity,
            "target_policy": target_policy, "nominal": nominal}


def flexbase_cli() -> str:
    exe = os.environ.get("FLEXBASE_CLI") or str(REPO / "target" / "release" / "flexbase")
    if not Path(exe).exists():
        raise FileNotFoundError(f"{exe}: build it with `cargo build --release -p flexbase-cli`"
                                " or set FLEXBASE_CLI")
    return exe


def flexbase_simulate(scenario, out_dir) -> dict:
    exe = flexbase_cli()
    t0 = time.time()
    p = subprocess.run([exe, "simulate", scenario, "--out", str(out_dir), "--force"],
                       capture_output=True, text=True, timeout=600)
    wall = time.time() - t0
    if p.returncode != 0:
        return {"ok": False, "error": (p.stderr or p.stdout).strip().splitlines()[-1],
                "wall_s": wall}
    summary = json.loads((Path(out_dir) / "summary.json").read_text())["runs"][0]
    with open(Path(out_dir) / "trace.csv") as f:
        rows = list(csv.reader(f))
    header, last = rows[0], rows[-1]
    return {"ok": True, "wall_s": wall, "summary": summary, "header": header,
            "final": [float(v) for v in last]}


# ------------------------------------------------------------------ analysis ----


def quat_to_mat(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rotation_angle(r):
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def tool_error(pos, rot, target):
    e_t = float(np.linalg.norm(np.asarray(pos) - target[:3]))
    e_r = rotation_angle(np.asarray(rot).reshape(3, 3) @ quat_to_mat(target[3:]).T)
    return e_t, e_r


def percentiles(x, scale=1.0):
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not len(x):
        return None
    return {"median": float(np.median(x) * scale), "p99": float(np.percentile(x, 99) * scale),
            "max": float(np.max(x) * scale), "n": int(len(x))}


def analyze(run, scenario_obj, nominal_log=None) -> dict:
    s = dict(np.load(run["server_log"]))
    c = dict(np.load(run["client_log"]))
    steps = s["step"]
    t = steps * 1e-3
    res = {"steps": int(len(steps)), "server": run["done"], "client": run["client"]}
    if not len(steps):
        return res
    targets = np.array([scenario_obj.target(float(tt))[0] for tt in t])
    e = np.array([tool_error(p, r, g) for p, r, g in zip(s["tool_pos"], s["tool_rot"],
                                                           targets)])
    res["t_final"] = float(t[-1])
    res["final_tool_error_m"] = float(e[-1, 0])
    res["final_tool_rotation_error_rad"] = float(e[-1, 1])
    res["final_base_deflection"] = s["base_q"][-1].tolist()
    res["final_base_estimate"] = c["base_estimate"][-1].tolist() if len(c["t"]) else None
    res["max_tool_error_m"] = float(np.max(e[:, 0]))
    # Torque rates, per 1 ms command, as the simulator received them (firmware convention)
    # and as it applied them (with its gravity, after its clipping).
    recv = s["recv_tau"][~s["recv_finished"].astype(bool)]
    d_recv = np.abs(np.diff(recv, axis=0)) if len(recv) > 1 else np.zeros((1, 7))
    d_app = np.abs(np.diff(s["tau_applied"], axis=0)) if len(steps) > 1 else np.zeros((1, 7))
    res["max_dtau_received_nm"] = float(np.max(d_recv))
    res["max_dtau_received_per_joint_nm"] = np.max(d_recv, axis=0).tolist()
    res["max_dtau_applied_nm"] = float(np.max(d_app))
    res["max_abs_tau_received_nm"] = float(np.max(np.abs(recv))) if len(recv) else None
    # Timing: the client's controller step, its loop, the server's round trip (state sent
    # to command received, wall) and how late each applied command was in sim clock.
    sent = dict(zip(s["sent_id"].tolist(), s["sent_wall"].tolist()))
    rtt = [w - sent[m] for w, m, f in zip(s["recv_wall"], s["recv_message_id"],
                                          s["recv_finished"]) if m in sent and not f]
    late = s["lateness_steps"]
    res["timing"] = {
        "adapter_step_us": percentiles(c["latency_adapter"], 1e6),
        "flexbase_step_us": percentiles(c["latency_step"], 1e6),
        "libfranka_gravity_us": percentiles(c["latency_gravity"], 1e6),
        "client_cycle_ms": percentiles(c["cycle_wall"][1:], 1e3),
        "server_round_trip_ms": percentiles(rtt, 1e3),
        "command_lateness_steps": {str(int(k)): int(v) for k, v in
                                   zip(*np.unique(late, return_counts=True))},
        "held_steps": int(np.sum(s["held"])),
        "client_dt_ms": {str(round(float(k) * 1e3, 3)): int(v) for k, v in
                         zip(*np.unique(c["dt"], return_counts=True))},
        "wall_s": float(s["wall"][-1] - s["wall"][0]),
        "real_time_factor": float(t[-1] / max(1e-9, s["wall"][-1] - s["wall"][0])),
    }
    # The client's state m is the server's state after step sent_step[m]; the server's row
    # k holds the gravity it added at the state after step k (and q there).
    step_of = dict(zip(s["sent_id"].tolist(), s["sent_step"].tolist()))
    ids = np.rint(c["message_time"] * 1000).astype(int)
    pairs = [(i, step_of[m]) for i, m in enumerate(ids) if m in step_of and
             step_of[m] < len(steps)]
    ci = np.array([p[0] for p in pairs])
    si = np.array([p[1] for p in pairs])
    res["gravity_libfranka_vs_server_max_abs_nm"] = float(np.max(np.abs(
        c["g_libfranka"][ci] - s["gravity"][si])))
    q_server = np.vstack([s["q"][0:1] * 0 + np.array(run["q0"]), s["q"]])  # state k: row k-1
    res["state_quantisation_max_abs_rad"] = float(np.nanmax(np.abs(c["q"][ci] - q_server[si])))
    res["max_ncon"] = int(np.max(s["ncon"]))
    if run["fault"] != "none":
        kf = int(round(run["fault_time"] * 1000))
        ref = s["tool_pos"][max(0, kf - 1)]
        win = slice(kf, min(len(steps), kf + 500))
        disp = np.linalg.norm(s["tool_pos"] - ref, axis=1)
        applied_win = s["tau_applied"][max(0, kf - 1):win.stop]
        # received commands in the window (by receipt step)
        rmask = (s["recv_step"] >= kf - 1) & (s["recv_step"] < win.stop) & \
            ~s["recv_finished"].astype(bool)
        rw = s["recv_tau"][rmask]
        if nominal_log is not None:
            nom = np.load(nominal_log)
            n = min(len(nom["tool_pos"]), len(steps))
            dev = np.linalg.norm(s["tool_pos"][:n] - nom["tool_pos"][:n], axis=1)
            dtau = np.abs(s["tau_applied"][:n] - nom["tau_applied"][:n])
            res["fault_vs_nominal"] = {
                "nominal": run["nominal"],
                "identical_before_fault": bool(np.array_equal(
                    s["tool_pos"][:max(0, kf - 1)], nom["tool_pos"][:max(0, kf - 1)])),
                "max_tool_deviation_m": float(np.max(dev)),
                "max_tool_deviation_in_window_m": float(np.max(dev[kf:win.stop]))
                if win.stop > kf else None,
                "tool_deviation_end_m": float(dev[n - 1]),
                "max_abs_torque_deviation_applied_nm": float(np.max(dtau)),
                "max_base_deviation": float(np.max(np.abs(s["base_q"][:n]
                                                          - nom["base_q"][:n]))),
            }
        res["fault_result"] = {
            "fault_step": kf,
            # from the tool's position before the fault (for a hold; mid-reach it is the
            # reach itself: see fault_vs_nominal)
            "tool_displacement_during_max_m": float(np.max(disp[win])) if win.stop > kf
            and nominal_log is None else None,
            "tool_displacement_end_m": float(disp[-1]) if nominal_log is None else None,
            "t_end": float(t[-1]),
            "max_dtau_received_in_window_nm": float(np.max(np.abs(np.diff(rw, axis=0))))
            if len(rw) > 1 else None,
            "max_dtau_applied_in_window_nm": float(np.max(np.abs(np.diff(applied_win,
                                                                         axis=0))))
            if len(applied_win) > 1 else None,
            "client_actions": {str(k): int(v) for k, v in
                               zip(*np.unique(c["action"], return_counts=True))},
            "targets_rejected": int(np.sum(c["target_rejected"])),
            "held_steps_server": int(np.sum(s["held"])),
            "lateness_max_steps": int(np.max(late)),
        }
    return res


def final_tool_error_flexbase(sim, system, scenario_obj) -> dict:
    import flexbase

    if not sim["ok"]:
        return sim
    header, final = sim["header"], sim["final"]
    names = [h.split(" [")[0] for h in header]
    col = {n: i for i, n in enumerate(names)}
    model = flexbase.Model.load(system.urdf, system.overlay)
    try:
        q = np.array([final[col[f"q_{j}"]] for j in model.joint_names])
    except KeyError:
        q = None
    out = {"ok": True, "wall_s": sim["wall_s"],
           "summary_steady_state": sim["summary"].get("steady_state"),
           "energy_residual_max": sim["summary"].get("energy_residual_max")}
    if q is not None:
        t_final = final[col["time"]] if "time" in col else scenario_obj.duration
        p, r = model.frame_pose(q, "tool")
        e_t, e_r = tool_error(p, r, np.array(scenario_obj.target(t_final)[0]))
        out.update({"t_final": t_final, "final_tool_error_m": e_t,
                    "final_tool_rotation_error_rad": e_r,
                    "final_base_deflection": q[:6].tolist(), "final_theta": q[6:].tolist(),
                    "final_tool_pos": p.tolist()})
    else:
        out["columns"] = names[:40]
    return out


def digest(path) -> str:
    s = np.load(path)
    h = hashlib.sha256()
    for k in ("tau_cmd", "tau_applied", "q", "dq", "base_q", "tool_pos"):
        h.update(np.ascontiguousarray(s[k]).tobytes())
    return h.hexdigest()


def versions() -> dict:
    from importlib.metadata import version

    out = {"python": platform.python_version()}
    for p in ("pylibfranka", "franky-sim", "mujoco", "pin", "numpy", "flexbase"):
        try:
            out[p] = version(p)
        except Exception:
            out[p] = None
    return out


# ---------------------------------------------------------------------- main ----


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--short", action="store_true", help="the test's version (< 2 min)")
    ap.add_argument("--out", default=None, help="results directory (default: a temp dir)")
    ap.add_argument("--armature", choices=["auto", "on", "off"], default="auto")
    ap.add_argument("--netns", choices=["auto", "on", "off"], default="auto",
                    help="re-run inside `unshare --net` (auto: when not already inside one)")
    ap.add_argument("--miss-period", type=float, default=0.05)
    ap.add_argument("--skip-deadline", action="store_true")
    ap.add_argument("--bench", type=float, default=None, metavar="SECONDS",
                    help="only the latency benchmark: a reach and hold of SECONDS simulated "
                         "seconds, lock-step and deadline (the results' `bench`)")
    args = ap.parse_args(argv)

    netns = in_private_loopback_netns()
    if args.netns != "off" and not netns and not os.environ.get("FLEXBASE_FRANKA_NETNS"):
        cmd = ["unshare", "--net", "--", "sh", "-c", 'ip link set lo up && exec "$@"', "sh",
               PY, str(Path(__file__).resolve()), *(argv if argv is not None else sys.argv[1:])]
        env = dict(os.environ, FLEXBASE_FRANKA_NETNS="1")
        try:
            return subprocess.run(cmd, env=env).returncode
        except FileNotFoundError:
            if args.netns == "on":
                raise
    out = Path(args.out or tempfile.mkdtemp(prefix="fr3-harness-"))
    out.mkdir(parents=True, exist_ok=True)
    short = args.short
    # The reach settles by 4 s (the comparison with flexbase simulate is of the settled tool);
    # --short drops cases, not time.
    reach_t = 4.0
    hold_t = 1.0 if short else 1.5
    fault_t = 0.7  # mid-reach (the reach moves from 0.2 to 1.2 s)
    hold_fault_t = 0.4 if short else 0.5
    t_start = time.time()
    system = fsys.build(out / "system", armature=args.armature, duration=reach_t,
                        hold_duration=hold_t)
    import flexbase
    from sim_server import connect_reply_bytes, parse_connect_reply

    results = {
        "versions": versions(),
        "flexbase_cli": flexbase_cli(),
        "short": short,
        "system": {"mount_link0_in_platform_m": system.mount, "theta0": system.theta0,
                   "x_b0": system.x_b0, "target0": system.target0,
                   "armature": system.armature,
                   "armature_in_flexbase": system.armature_in_flexbase,
                   "armature_note": system.armature_note, "dir": system.dir},
        "verification": fsys.verify(system),
        "connect_reply": {"original": parse_connect_reply(connect_reply_bytes(False)),
                          "patched": parse_connect_reply(connect_reply_bytes(True))},
        "private_loopback_netns": netns,
    }
    scen = {k: flexbase.Scenario.load(v) for k, v in system.scenarios.items()}
    mp = args.miss_period
    # Faults: during the reach (mid-motion, t = fault_t), compared with the fault-free run
    # of the same scenario (lock-step runs are bitwise identical up to the fault), and a
    # mistyped target while holding.
    mid = {"fault_time": fault_t, "nominal": "reach_proposed"}
    if args.bench:
        # The benchmark: the step's latency inside the libfranka loop, how late each command
        # was in the simulator's clock, and CPU per cycle on each side, over a long run.
        reach_t = args.bench
        system = fsys.build(out / "system", armature=args.armature, duration=reach_t,
                            hold_duration=hold_t)
        scen = {k: flexbase.Scenario.load(v) for k, v in system.scenarios.items()}
        bench_cases = [("bench_lockstep", "reach_proposed", reach_t, {"miss_period": mp}),
                       ("bench_deadline", "reach_proposed", reach_t, {"stepping": "deadline"})]
    cases = [
        ("reach_proposed", "reach_proposed", reach_t, {}),
        ("reach_proposed_repeat", "reach_proposed", reach_t, {}),
        ("reach_reference", "reach_reference", reach_t, {}),
        ("fault_nan_rates_5", "reach_proposed", reach_t,
         {"fault": "nan_rates", "fault_cycles": 5, **mid}),
        ("fault_nan_sample_1", "reach_proposed", reach_t,
         {"fault": "nan_sample", "fault_cycles": 1, **mid}),
        ("fault_stall_4", "reach_proposed", reach_t,
         {"fault": "stall", "stall_sleep": 4 * mp + mp / 2, **mid}),
        ("fault_mistyped_target", "hold_proposed", hold_t,
         {"fault": "mistyped_target", "fault_time": hold_fault_t}),
    ]
    if not short:
        cases += [
            ("fault_nan_rates_30", "reach_proposed", reach_t,
             {"fault": "nan_rates", "fault_cycles": 30, **mid}),
            ("fault_mistyped_target_normalized", "hold_proposed", hold_t,
             {"fault": "mistyped_target", "fault_time": hold_fault_t,
              "target_policy": "normalize"}),
            ("fault_nan_torque_unguarded", "reach_proposed", reach_t,
             {"fault": "nan_torque_unguarded", **mid}),
            ("reach_proposed_flexbase_gravity", "reach_proposed", reach_t,
             {"gravity": "flexbase"}),
        ]
        if not args.skip_deadline:
            cases += [
                ("deadline_reach_proposed", "reach_proposed", reach_t,
                 {"stepping": "deadline"}),
                ("deadline_fault_stall_4", "reach_proposed", reach_t,
                 {"stepping": "deadline", "fault": "stall", "stall_sleep": 0.004,
                  "fault_time": fault_t, "nominal": "deadline_reach_proposed"}),
            ]
    if args.bench:
        cases = bench_cases
    runs, analyses, sockets = {}, {}, {}
    for name, sc, dur, kw in cases:
        kw = dict(kw)
        if kw.get("stepping", "lockstep") == "lockstep":
            kw.setdefault("miss_period", mp)
        run = run_case(name, system, system.scenarios[sc], dur, out, **kw)
        runs[name] = run
        nominal = kw.get("nominal")
        analyses[name] = analyze(run, scen[sc],
                                 runs[nominal]["server_log"] if nominal else None)
        sockets[name] = check_sockets(run["snapshots"], run["ready"]["pid"], netns)
        analyses[name]["sockets_ok"] = sockets[name]["ok"]
        brief = {k: analyses[name].get(k) for k in ("final_tool_error_m",
                                                      "max_dtau_received_nm")}
        print(f"{name}: {json.dumps(brief)}", flush=True)
    results["runs"] = analyses
    if args.bench:
        results["bench"] = {
            name: {"steps": a["steps"], "timing": a["timing"],
                   "client_cpu_per_cycle_us": a["client"].get("cpu_per_cycle_us"),
                   "server_cpu_per_step_us": a["server"].get("cpu_per_step_us"),
                   "final_tool_error_m": a.get("final_tool_error_m"),
                   "max_dtau_received_nm": a.get("max_dtau_received_nm")}
            for name, a in analyses.items()}
        results["sockets"] = {"all_ok": all(v["ok"] for v in sockets.values())}
        results["wall_s"] = time.time() - t_start
        (out / "results.json").write_text(json.dumps(results, indent=1))
        print(json.dumps(results["bench"], indent=1))
        return 0 if results["sockets"]["all_ok"] else 1
    results["run_settings"] = {k: {kk: v[kk] for kk in (
        "scenario", "duration", "stepping", "miss_period", "fault", "fault_time",
        "fault_cycles", "stall_sleep", "gravity", "target_policy", "nominal")}
        for k, v in runs.items()}
    results["sockets"] = {"all_ok": all(v["ok"] for v in sockets.values()),
                          "reach_proposed": sockets["reach_proposed"]}
    results["determinism"] = {
        "reach_proposed_digest": digest(runs["reach_proposed"]["server_log"]),
        "repeat_digest": digest(runs["reach_proposed_repeat"]["server_log"]),
    }
    results["determinism"]["bitwise_identical"] = (
        results["determinism"]["reach_proposed_digest"]
        == results["determinism"]["repeat_digest"])
    sims = {}
    for v in ("proposed", "reference"):
        key = f"reach_{v}"
        sims[key] = final_tool_error_flexbase(
            flexbase_simulate(system.scenarios[key], out / f"simulate_{key}"), system,
            scen[key])
    results["flexbase_simulate"] = sims
    cmp = {}
    for v in ("proposed", "reference"):
        key = f"reach_{v}"
        a, b = analyses[key], sims[key]
        cmp[key] = {"real_loop_final_tool_error_m": a.get("final_tool_error_m"),
                    "flexbase_simulate_final_tool_error_m": b.get("final_tool_error_m"),
                    "real_loop_final_rotation_error_rad":
                        a.get("final_tool_rotation_error_rad"),
                    "flexbase_simulate_final_rotation_error_rad":
                        b.get("final_tool_rotation_error_rad")}
        if a.get("final_tool_error_m") is not None and b.get("final_tool_pos") is not None:
            s = np.load(runs[key]["server_log"])
            cmp[key]["final_tool_position_gap_m"] = float(np.linalg.norm(
                s["tool_pos"][-1] - np.array(b["final_tool_pos"])))
            cmp[key]["final_base_gap"] = float(np.max(np.abs(
                s["base_q"][-1] - np.array(b["final_base_deflection"]))))
    results["comparison"] = cmp
    results["wall_s"] = time.time() - t_start
    (out / "results.json").write_text(json.dumps(results, indent=1))
    print(summary_text(results))
    print(f"results: {out / 'results.json'}")
    if not results["sockets"]["all_ok"]:
        print("FAILED: a socket of the run is bound beyond loopback (see results.json "
              "`sockets`)", file=sys.stderr)
        return 1
    return 0


def summary_text(r) -> str:
    nan = float("nan")
    lines = []
    for k, c in r["comparison"].items():
        fb = c["flexbase_simulate_final_tool_error_m"]
        lines.append(f"{k}: final tool error real loop {c['real_loop_final_tool_error_m']:.3e} m,"
                     f" flexbase simulate {fb if fb is not None else nan:.3e} m,"
                     f" gap {c.get('final_tool_position_gap_m', nan):.2e} m")
    for name, a in r["runs"].items():
        extra = ""
        fr = a.get("fault_result", {})
        if "fault_vs_nominal" in a:
            dev = a["fault_vs_nominal"]["max_tool_deviation_m"]
            extra = f", max deviation from nominal {dev:.2e} m"
        elif fr.get("tool_displacement_during_max_m") is not None:
            extra = f", tool displacement {fr['tool_displacement_during_max_m']:.2e} m"
        if a["client"].get("exception"):
            extra += f", {a['client']['exception']}"
        held = a["timing"]["held_steps"] if "timing" in a else "-"
        lines.append(f"  {name}: e_t {a.get('final_tool_error_m', nan):.3e} m, max dtau "
                     f"received {a.get('max_dtau_received_nm', nan):.3g} N·m, held {held}"
                     + extra)
    lines.append(f"deterministic: {r['determinism']['bitwise_identical']}, sockets on "
                 f"loopback: {r['sockets']['all_ok']}, wall {r['wall_s']:.0f} s")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
