#!/usr/bin/env python3
"""Tracking errors of `flexbase simulate` runs with a moving target (docs/tracking.md),
standard library only.

    python3 tools/tracking/table.py [--from T] DIR ...

For each DIR (trace.csv and summary.json of one run) it prints the scenario name, the
controller, and over t ≥ T (default: the last half of the run) the rms and max of the real
tool's translational error e_t (m) and rotation error e_r (rad), the rms of the base
deflection's tool-frame effect |x_b − x̄_b| (the estimate's error, in the K-free Euclidean
norm of the base coordinates), and the largest energy residual (J).
"""
import argparse
import csv
import json
import math
import os


def read_trace(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    names = [c.split(" [")[0] for c in rows[0]]
    return names, [list(map(float, r)) for r in rows[1:]]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--from", dest="start", type=float, default=None)
    ap.add_argument("dirs", nargs="+")
    args = ap.parse_args()
    for d in args.dirs:
        names, rows = read_trace(os.path.join(d, "trace.csv"))
        col = {n: i for i, n in enumerate(names)}
        with open(os.path.join(d, "summary.json")) as f:
            run = json.load(f)["runs"][0]
        t_end = rows[-1][col["time"]]
        start = args.start if args.start is not None else 0.5 * t_end
        window = [r for r in rows if r[col["time"]] >= start - 1e-12]
        base = [n for n in names if n.startswith("q_base_")]
        est = ["base_estimate_" + n[2:] for n in base]

        def rms(xs):
            return math.sqrt(sum(x * x for x in xs) / len(xs))

        e_t = [r[col["e_t"]] for r in window]
        e_r = [r[col["e_r"]] for r in window]
        gap = [
            math.sqrt(sum((r[col[b]] - r[col[e]]) ** 2 for b, e in zip(base, est)))
            for r in window
        ]
        residual = max(abs(r[col["energy_residual"]]) for r in rows)
        print(
            f"{run['name']:<24} {run['controller']:<9} t ≥ {start:.1f} s: "
            f"e_t rms {rms(e_t):.2e} max {max(e_t):.2e} m  "
            f"e_r rms {rms(e_r):.2e} max {max(e_r):.2e} rad  "
            f"|x_b − x̄_b| rms {rms(gap):.1e}  energy residual {residual:.1e} J"
        )


if __name__ == "__main__":
    main()
