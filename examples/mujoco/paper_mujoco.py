#!/usr/bin/env python3
"""The flexbase controller driving a MuJoCo simulation of the paper's planar system.

MuJoCo simulates `paper_planar.xml` (the reconstructed model of shared/paper/NOTES.md §7)
with RK4 at 1 ms; every step the flexbase controller sees only the arm angles θ and rates
θ̇ (qpos[1:], qvel[1:]), computes τ, and MuJoCo holds it over the step (ctrl, gear 1).
Runs, 30 s each, as `flexbase paper`:

- simulation 1: the target moves 0.5 m in x along s(t) = 1 − (1 + t)e^(−t), with the
  proposed controller (N = 3) and the reference controller (base ignored);
- simulation 2: from simulation 1's final state (proposed, N = 3), a moment 5·s(t) N·m
  about z at the tool (xfrc_applied on link 3), with N = 3 and N = 5.

The same runs are made by flexbase's own simulator twice: as `flexbase paper` does
(control at every RK4 stage, "continuous") and with the control held over each 1 ms step
("sampled", as in the MuJoCo loop). The script prints the steady-state numbers side by
side (with `results/paper/summary.json` when present), writes
`<out>/summary.json` and, with matplotlib, figures; it exits 1 if an agreement check fails.

Tolerances, and what was measured (30 s runs, `results/mujoco/summary.json`):
- MuJoCo vs flexbase with the same 1 ms hold ("flexbase 1ms"): two classic RK4
  integrators of the same equations. They differ only by MuJoCo's 1e-9 kg·m² point-mass
  inertias (≤ 1e-8 relative) and by the wrench of simulation 2, which MuJoCo holds over
  each step at its mid-step value while flexbase evaluates it at every RK4 stage: a
  second-order difference in h that the fast link-3 mode (0.1 kg·m²) turns into a
  transient angle difference. Measured, max over the whole run: simulation 1 e_t 1.6e-11 m;
  simulation 2 e_t 6e-8 m, e_r 8e-7 rad. Asserted: e_t, x_b 1e-6; e_r 5e-6 rad.
- MuJoCo vs `flexbase paper` (control at every RK4 stage): the 1 ms hold and the
  integrators shape the transients (differences ~1e-5 m at 3 s), but not the
  equilibrium, which solves the same static equations (gravity, base spring, the
  controller's τ(θ), the wrench) whatever the integrator, the hold or the inertia. At 30 s
  the transients have decayed below rounding: the steady states agree to ~1e-15 m, and
  1e-9 m is asserted (the brief aimed at 1e-6 m).

e_t is flexbase's definition: the real tool's error f(x_b, θ) − f₀ at the plant's state
(as in flexbase's trace and summary; "e_t true" is the same number, kept for older
summaries), from MuJoCo's state (flexbase's kinematics there match MuJoCo's tool site to
1e-12 m). The error the controller sees at its estimate, e(x̄_b, θ), is traced as
e_t_controller.

Usage: python examples/mujoco/paper_mujoco.py [--short] [--out DIR] [--no-figures]
`--short` runs 3 s per simulation (for CI; no steady state, so only the trajectory
agreement with flexbase is checked, to the same tolerances).
"""

import argparse
import json
import math
import pathlib
import subprocess
import sys
import time

import mujoco
import numpy as np

import flexbase

HERE = pathlib.Path(__file__).resolve().parent
REPO = HERE.parents[1]
MJCF = HERE / "paper_planar.xml"

# Agreement asserted (m for e_t, rad for e_r and the base); see the module docstring.
# MuJoCo vs flexbase with the same 1 ms hold, max over the whole run:
TRAJECTORY_TOL = {"e_t": 1e-6, "e_r": 5e-6, "x_b": 1e-6, "x_b_estimate": 1e-6}
# MuJoCo vs flexbase paper (control at every RK4 stage), final values at 30 s:
STEADY_TOL = 1e-9


def wrench_midpoint(scenario, t, h):
    return scenario.wrench(t + 0.5 * h)[0]


def wrench_average(scenario, t, h):
    w = lambda s: scenario.wrench(s)[0]
    return (w(t) + 4.0 * w(t + 0.5 * h) + w(t + h)) / 6.0


WRENCH_HOLD = wrench_midpoint


def run_mujoco(model, controller, scenario, qpos0, qvel0, duration):
    """Simulates `duration` s in MuJoCo with `controller` in the loop; returns a trace."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    data.qvel[:] = qvel0
    mujoco.mj_forward(model, data)
    h = model.opt.timestep
    steps = round(duration / h)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")
    link3 = model.site_bodyid[tool]
    rows = steps + 1
    trace = {k: np.zeros(rows) for k in ("time", "x_b", "x_b_estimate", "e_t", "e_r", "e_t_true", "e_t_controller", "tool_x")}
    trace["q"] = np.zeros((rows, model.nq))
    kinematic_check = 0.0

    def record(i, t, out, target):
        # After an RK4 mj_step, data's kinematics are those of the last stage, not of the
        # new qpos: recompute them before reading the tool site.
        mujoco.mj_kinematics(model, data)
        e = out.task_error
        x_b = data.qpos[:1].copy()
        e_true = controller.task_error_at(data.qpos[1:], x_b, target)
        # flexbase's kinematics on MuJoCo's state vs MuJoCo's own tool site.
        nonlocal kinematic_check
        kinematic_check = max(kinematic_check, float(np.max(np.abs(data.site_xpos[tool][:2] - target[:2] - e_true[:2]))))
        trace["time"][i] = t
        trace["x_b"][i] = x_b[0]
        trace["x_b_estimate"][i] = out.base_estimate[0]
        # flexbase's e_t and e_r are the real tool's error f(x_b, θ) − f₀; e_t_controller
        # is the error the controller sees at its estimate, e(x̄_b, θ).
        trace["e_t"][i] = math.hypot(e_true[0], e_true[1])
        trace["e_r"][i] = e_true[2]
        trace["e_t_true"][i] = trace["e_t"][i]
        trace["e_t_controller"][i] = math.hypot(e[0], e[1])
        trace["tool_x"][i] = data.site_xpos[tool][0]
        trace["q"][i] = data.qpos

    start = time.perf_counter()
    for k in range(steps + 1):
        t = k * h
        target = scenario.target(t)[0]
        out = controller.step(data.qpos[1:], data.qvel[1:], target)
        record(k, t, out, target)
        if k == steps:
            break
        data.ctrl[:] = out.tau
        # The wrench (world axes, at the tool) held over the step at WRENCH_HOLD(t);
        # xfrc_applied acts at the body's centre of mass, so a force's point of application
        # is moved to the tool (data's kinematics are current: record() ran them).
        w = WRENCH_HOLD(scenario, t, h)
        arm = data.site_xpos[tool] - data.xipos[link3]
        data.xfrc_applied[link3, :3] = w[:3]
        data.xfrc_applied[link3, 3:] = w[3:] + np.cross(arm, w[:3])
        mujoco.mj_step(model, data)
    trace["wall_time_s"] = time.perf_counter() - start
    trace["kinematic_check"] = kinematic_check
    trace["qpos_final"] = data.qpos.copy()
    trace["qvel_final"] = data.qvel.copy()
    return trace


def run_flexbase(scenario, name):
    result = flexbase.simulate(scenario, name=name)
    tr = result["trace"]
    return {
        "time": tr["time"],
        "x_b": tr["q_base_tilt"],
        "x_b_estimate": tr["base_estimate_base_tilt"],
        "e_t": tr["e_t"],
        "e_r": tr["e_r"],
        "q_final": result["q_final"],
        "q_dot_final": result["q_dot_final"],
        "summary": result["summary"],
        "trace": tr,
    }


def true_error(controller, scenario, q, t):
    e = controller.task_error_at(q[1:], q[:1], scenario.target(t)[0])
    return math.hypot(e[0], e[1])


def reference_summary(names):
    """`flexbase paper`'s runs from results/paper/summary.json (running the built CLI,
    target/release/flexbase, to make it if missing), or None."""
    path = REPO / "results" / "paper" / "summary.json"
    cli = REPO / "target" / "release" / "flexbase"
    if not path.is_file() and cli.is_file():
        print("running `flexbase paper --no-animation` for results/paper/summary.json ...")
        subprocess.run([str(cli), "paper", "--no-animation", "--out", str(path.parent)], cwd=REPO,
                       stdout=subprocess.DEVNULL, check=False)
    if not path.is_file():
        print("(no results/paper/summary.json: the `flexbase paper` column is the bindings' run "
              "of the same scenarios)")
        return None, None
    runs = {r["name"]: r for r in json.loads(path.read_text())["runs"]}
    if not all(n in runs for n in names):
        return None, None
    return runs, path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--short", action="store_true", help="3 s per simulation (CI)")
    parser.add_argument("--out", type=pathlib.Path, default=REPO / "results" / "mujoco")
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    duration = 3.0 if args.short else 30.0
    args.out.mkdir(parents=True, exist_ok=True)

    model = mujoco.MjModel.from_xml_path(str(MJCF))
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and model.opt.timestep == 1e-3
    sim1 = flexbase.Scenario.builtin("paper_sim1").replace(duration=duration)
    sim2 = flexbase.Scenario.builtin("paper_sim2").replace(duration=duration)

    runs = {}  # name -> {"mujoco": trace, "continuous": trace, "sampled": trace}
    controllers = {}

    def both(name, scenario, variant, iterations, mj_q0, mj_v0, fb_q0, fb_v0, fb_q0_sampled, fb_v0_sampled):
        c = flexbase.Controller(scenario, variant=variant, iterations=iterations)
        controllers[name] = c
        print(f"  {name}: MuJoCo ...", end="", flush=True)
        mj = run_mujoco(model, c, scenario, mj_q0, mj_v0, duration)
        print(f" {mj['wall_time_s']:.1f} s; flexbase ...", flush=True)
        s = scenario.replace(variant=variant, iterations=iterations)
        cont = run_flexbase(s.replace(q0=fb_q0, q_dot0=fb_v0), name)
        samp = run_flexbase(
            s.replace(q0=fb_q0_sampled, q_dot0=fb_v0_sampled, control="sampled", control_rate=1000.0, energy_audit=False),
            name,
        )
        runs[name] = {"mujoco": mj, "continuous": cont, "sampled": samp}

    print(f"simulation 1 ({duration:g} s)")
    q0, v0 = sim1.q0, sim1.q_dot0
    both("sim1_proposed_n3", sim1, "proposed", 3, q0, v0, q0, v0, q0, v0)
    both("sim1_reference", sim1, "reference", None, q0, v0, q0, v0, q0, v0)
    print(f"simulation 2 ({duration:g} s) from simulation 1's final state (proposed, N = 3)")
    first = runs["sim1_proposed_n3"]
    for n in (3, 5):
        both(
            f"sim2_proposed_n{n}", sim2, "proposed", n,
            first["mujoco"]["qpos_final"], first["mujoco"]["qvel_final"],
            first["continuous"]["q_final"], first["continuous"]["q_dot_final"],
            first["sampled"]["q_final"], first["sampled"]["q_dot_final"],
        )

    # ---- comparison ---------------------------------------------------------------
    paper_runs, paper_path = (None, None) if args.short else reference_summary(list(runs))
    failures = []
    table = []
    for name, r in runs.items():
        mj, cont, samp = r["mujoco"], r["continuous"], r["sampled"]
        c = controllers[name]
        scenario = sim1 if name.startswith("sim1") else sim2
        row = {"name": name}
        for label, tr in (("mujoco", mj), ("flexbase_sampled", samp), ("flexbase_paper", cont)):
            q_final = tr["q"][-1] if label == "mujoco" else tr["q_final"]
            row[label] = {
                "e_t": float(tr["e_t"][-1]),
                "e_t_true": true_error(c, scenario, q_final, duration),
                "e_r": float(tr["e_r"][-1]),
                "x_b": float(tr["x_b"][-1]),
                "x_b_estimate": float(tr["x_b_estimate"][-1]),
            }
        if paper_runs is not None:
            ss = paper_runs[name]["steady_state"]
            row["summary_json"] = {"e_t": ss["e_t"], "e_r": ss["e_r"], "x_b": ss["x_b"][0], "x_b_estimate": ss["x_b_estimate"][0]}
        # Whole-trajectory agreement with the same hold (same time grid, every 1 ms).
        n = len(mj["time"])
        assert len(samp["time"]) == n and np.allclose(samp["time"], mj["time"])
        traj = {k: float(np.max(np.abs(mj[k] - samp[k]))) for k in ("e_t", "e_r", "x_b", "x_b_estimate")}
        steady = {k: abs(row["mujoco"][k] - row["flexbase_paper"][k]) for k in ("e_t", "e_t_true", "e_r", "x_b", "x_b_estimate")}
        row["max_trajectory_difference_vs_sampled"] = traj
        row["steady_difference_vs_paper"] = steady
        row["kinematic_check"] = mj["kinematic_check"]
        table.append(row)
        for k, v in traj.items():
            if v > TRAJECTORY_TOL[k]:
                failures.append(f"{name}: max |MuJoCo − flexbase (sampled)| of {k} = {v:.2e} > {TRAJECTORY_TOL[k]:g}")
        if mj["kinematic_check"] > 1e-12:
            failures.append(f"{name}: MuJoCo's tool site and flexbase's kinematics differ by {mj['kinematic_check']:.2e} m")
        if not args.short:
            for k, v in steady.items():
                if v > STEADY_TOL:
                    failures.append(f"{name}: steady-state |MuJoCo − flexbase paper| of {k} = {v:.2e} > {STEADY_TOL:g}")

    # The paper's claims must reappear in MuJoCo (full runs only: they are steady-state).
    # e_t is flexbase's definition: the real tool's error at the plant's state.
    by = {row["name"]: row["mujoco"] for row in table}
    claims = []
    if not args.short:
        claims = [
            ("reference: millimetre static error", all(1e-3 < by["sim1_reference"][k] < 1e-2 for k in ("e_t", "e_t_true"))),
            ("proposed N = 3: about 2e-5 m (1e-5 .. 3e-5; the paper's bound 1.8e-5 m is for its own, lost model)", 1e-5 < by["sim1_proposed_n3"]["e_t"] < 3e-5),
            ("sim 2: e_r → 0.1 rad (N = 3, N = 5)", all(abs(abs(by[f"sim2_proposed_n{n}"]["e_r"]) - 0.1) < 1e-3 for n in (3, 5))),
            ("sim 2: N = 5 more accurate than N = 3", by["sim2_proposed_n5"]["e_t_true"] < by["sim2_proposed_n3"]["e_t_true"]),
        ]
        for claim, ok in claims:
            if not ok:
                failures.append(f"claim not reproduced in MuJoCo: {claim}")

    print()
    print(f"steady state at t = {duration:g} s (e_t: the real tool's error f(x_b, θ) − f₀, as in flexbase's summary)")
    header = f"{'run':<18} {'quantity':<13} {'MuJoCo':>14} {'flexbase 1ms':>14} {'flexbase paper':>14}"
    if paper_runs is not None:
        header += f" {'summary.json':>14}"
    print(header)
    for row in table:
        for k, unit in (("e_t", "m"), ("e_t_true", "m"), ("e_r", "rad"), ("x_b", "rad"), ("x_b_estimate", "rad")):
            line = f"{row['name']:<18} {k + ' [' + unit + ']':<13} {row['mujoco'][k]:>14.6e} {row['flexbase_sampled'][k]:>14.6e} {row['flexbase_paper'][k]:>14.6e}"
            if paper_runs is not None:
                v = row["summary_json"].get(k)
                line += f" {v:>14.6e}" if v is not None else f" {'':>14}"
            print(line)
    print()
    print("agreement (max over the run vs flexbase with the same 1 ms hold; final value vs flexbase paper):")
    for row in table:
        t, s = row["max_trajectory_difference_vs_sampled"], row["steady_difference_vs_paper"]
        print(f"  {row['name']:<18} trajectory: e_t {t['e_t']:.1e} m, e_r {t['e_r']:.1e} rad, x_b {t['x_b']:.1e} rad;"
              f"  steady: e_t {s['e_t']:.1e} m, e_t true {s['e_t_true']:.1e} m, x_b {s['x_b']:.1e} rad")
    if paper_path is not None:
        print(f"(summary.json column: {paper_path.relative_to(REPO)})")
    for claim, ok in claims:
        print(f"  MuJoCo reproduces: {claim}: {'yes' if ok else 'NO'}")

    summary = {
        "duration_s": duration,
        "short": args.short,
        "tolerances": {"trajectory_vs_sampled": TRAJECTORY_TOL, "steady_vs_paper": STEADY_TOL},
        "runs": table,
        "claims": [{"claim": c, "reproduced": ok} for c, ok in claims],
        "failures": failures,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not args.no_figures:
        write_figures(args.out, runs, sim1, duration)
    print(f"wrote {args.out}")
    if failures:
        print("FAILED:\n  " + "\n  ".join(failures), file=sys.stderr)
        return 1
    return 0


def write_figures(out, runs, sim1, duration):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib is not installed: no figures (pip install matplotlib)")
        return
    colours = {"sim1_proposed_n3": "C0", "sim1_reference": "C3", "sim2_proposed_n3": "C0", "sim2_proposed_n5": "C2"}

    def fig(name, title, ylabel, keys, quantity, log=False, extra=None):
        f, ax = plt.subplots(figsize=(7, 4))
        for k in keys:
            mj, fb = runs[k]["mujoco"], runs[k]["continuous"]
            y_mj, y_fb = quantity(mj), quantity(fb)
            if log:
                y_mj, y_fb = np.abs(y_mj), np.abs(y_fb)
            ax.plot(mj["time"], y_mj, color=colours[k], label=f"{k} (MuJoCo)")
            ax.plot(fb["time"], y_fb, color="k", ls=":", lw=1, label=f"{k} (flexbase)")
        if extra:
            extra(ax)
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        f.tight_layout()
        f.savefig(out / f"{name}.png", dpi=120)
        plt.close(f)

    plant = sim1.plant
    joints = [f"q_{j}" for j in plant.joint_names]

    def tool_x(trace):
        q = np.column_stack([trace[j] for j in joints])
        return np.array([plant.frame_pose(qi)[0][0] for qi in q])

    def desired_x(ax):
        t = runs["sim1_proposed_n3"]["mujoco"]["time"]
        ax.plot(t, [sim1.target(ti)[0][0] for ti in t], color="0.5", ls="--", label="desired x")

    fig("sim1_tool_x", "Simulation 1: tool x (Fig. 4)", "x [m]", ["sim1_proposed_n3", "sim1_reference"],
        lambda tr: tr["tool_x"] if "tool_x" in tr else tool_x(tr["trace"]), extra=desired_x)
    fig("sim1_translation_error", "Simulation 1: translational error e_t (Fig. 5)", "e_t [m]",
        ["sim1_proposed_n3", "sim1_reference"], lambda tr: tr["e_t"], log=True)
    fig("sim1_orientation_error", "Simulation 1: orientation error (Fig. 6)", "e_r [rad]",
        ["sim1_proposed_n3", "sim1_reference"], lambda tr: tr["e_r"])
    fig("sim1_base_deflection", "Simulation 1: base deflection x_b (Fig. 7)", "x_b [rad]",
        ["sim1_proposed_n3", "sim1_reference"], lambda tr: tr["x_b"])
    fig("sim2_orientation_error", "Simulation 2: orientation error (Fig. 8)", "e_r [rad]",
        ["sim2_proposed_n3", "sim2_proposed_n5"], lambda tr: tr["e_r"])
    fig("sim2_translation_error", "Simulation 2: translational error e_t (Fig. 9)", "e_t [m]",
        ["sim2_proposed_n3", "sim2_proposed_n5"], lambda tr: tr["e_t"], log=True)

    f, ax = plt.subplots(figsize=(7, 4))
    for k in runs:
        mj, samp = runs[k]["mujoco"], runs[k]["sampled"]
        ax.plot(mj["time"], np.abs(mj["e_t"] - samp["e_t"]) + 1e-18, label=k)
    ax.set_yscale("log")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|e_t(MuJoCo) − e_t(flexbase, 1 ms hold)| [m]")
    ax.set_title("MuJoCo vs flexbase with the same zero-order hold")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    f.tight_layout()
    f.savefig(out / "mujoco_vs_flexbase.png", dpi=120)
    plt.close(f)


if __name__ == "__main__":
    sys.exit(main())
