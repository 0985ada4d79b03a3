#!/usr/bin/env python3
"""The numbers of the table in docs/panda.md "A 7-DoF arm on a compliant mobile base" from
`flexbase simulate` output directories (standard library only).

    python3 tools/panda/table.py /tmp/panda3_reach_proposed /tmp/panda3_reach_reference ...
    python3 tools/panda/table.py --wrench 0,20,-20,2,0,2 --stiffness 1500,100 DIR ...

For each DIR (summary.json and trace.csv of one run) it prints, at the end of the run:
e_t (m) and e_r (rad) of the real tool, the largest energy residual (J), and the arm's
self-motion: the largest |θ_i(T) − θ_i(0)| (rad) and |θ̇_i(T)| (rad/s). With --wrench
F (N), M (N·m) (world axes) and --stiffness K_t (N/m), K_o (N·m/rad), isotropic, it also
prints the deviation from the designed static compliance: |Δp − F/K_t| (m) and
|e_r − asin(|M|/K_o)| (rad), the angle at which K_o·sin(ϑ) (the moment of the potential
2εᵀK_oε) balances |M|. With --urdf FILE it prints when an arm joint first leaves its
URDF limits (the simulator does not enforce them).
"""
import argparse
import csv
import json
import math
import os
import xml.etree.ElementTree as ET


def read_trace(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    names = [c.split(" [")[0] for c in rows[0]]
    return [dict(zip(names, map(float, r))) for r in rows[1:]]


def limits(urdf):
    out = {}
    for j in ET.parse(urdf).getroot().iter("joint"):
        lim = j.find("limit")
        if j.get("type") == "revolute" and lim is not None:
            out["q_" + j.get("name")] = (float(lim.get("lower")), float(lim.get("upper")))
    return out


def main():
    p = argparse.ArgumentParser()
    p.add_argument("dirs", nargs="+")
    p.add_argument("--wrench", help="Fx,Fy,Fz,Mx,My,Mz (N, N·m, world axes)")
    p.add_argument("--stiffness", help="K_t,K_o (N/m, N·m/rad), isotropic")
    p.add_argument("--urdf", help="report when an arm joint leaves this URDF's limits")
    a = p.parse_args()
    for d in a.dirs:
        with open(os.path.join(d, "summary.json")) as f:
            run = json.load(f)["runs"][0]
        trace = read_trace(os.path.join(d, "trace.csv"))
        first, last = trace[0], trace[-1]
        arm = [k for k in last if k.startswith("q_panda")]
        drift = max(abs(last[k] - first[k]) for k in arm)
        rate = max(abs(last["qd_" + k[2:]]) for k in arm)
        ss = run["steady_state"]
        line = (f"{run['name']:24s} e_t {ss['e_t']:.2e} m  e_r {ss['e_r']:.2e} rad  "
                f"energy residual {run['energy_residual_max']:.1e} J  "
                f"self-motion {drift:.2f} rad, {rate:.1e} rad/s")
        if a.wrench:
            fx, fy, fz, mx, my, mz = map(float, a.wrench.split(","))
            kt, ko = map(float, a.stiffness.split(","))
            dp = math.dist([last["error_x"], last["error_y"], last["error_z"]],
                           [fx / kt, fy / kt, fz / kt])
            dr = abs(ss["e_r"] - math.asin(math.hypot(mx, my, mz) / ko))
            line += f"  |Δp − F/K_t| {dp:.1e} m  |e_r − asin(|M|/K_o)| {dr:.1e} rad"
        if a.urdf:
            lim = limits(a.urdf)
            out = next(((r["time"], k) for r in trace for k in arm
                        if not lim[k][0] <= r[k] <= lim[k][1]), None)
            line += "  within limits" if out is None else f"  {out[1][2:]} leaves its limits at {out[0]:.2f} s"
        print(line)


if __name__ == "__main__":
    main()
