#!/usr/bin/env python3
"""Throughput of sweeps: runs per core-second on CLI threads and on Ray workers, and the
per-run overhead of a Ray task against a thread (issue 17, "Measured, in a benchmark").

Workloads (each a grid over `plant.base_stiffness_scale`, so every run is a plain
simulation without the sampled study's per-run assumption check):

- `paper`: `scenarios/paper_study.toml`, paper simulation 1, 5 s with sampled 1 kHz
  control (RK4 at 1 ms, N = 3);
- `panda`: `scenarios/panda6_reach_proposed.toml`, the Panda on its 6-DoF base (pose
  task, N = 5, control at every RK4 stage), shortened to 5 s (`simulation.duration=5`);
- `tiny`: the paper scenario for 10 ms (10 steps), where a run costs almost nothing and
  what is left is the per-run overhead.

Rows: `flexbase sweep … --threads T` (T = 1, 2; wall time of the process, and its user +
system CPU time), and the same runs as Ray tasks on a local cluster of W = 1, 2 workers
(`ray.init(num_cpus=W)`; one shard per worker, `flexbase.sweep(…, shard=(i, W),
threads=1)`, then `flexbase.sweep_merge`, timed apart; CPU is the workers' process time
over the calls, without Ray's own processes). "runs/core·s" is runs / (wall × cores
used), "runs/CPU·s" runs / CPU time: on a shared machine the second is the steadier. For the overhead: `tiny` as one CLI sweep on one thread (s per run), as one
Ray task per run on one worker (each `flexbase.sweep` of a one-point shard), as the same
`flexbase.sweep` calls in the driver without Ray, and a Ray task that does nothing.

    pip install ./crates/flexbase-py ray
    cargo build --release -p flexbase-cli
    python examples/ray/bench_ray.py [--repeat 2] [--cli target/release/flexbase]

Times are wall clock on whatever else the machine is running; `--repeat` keeps the best.
"""

import argparse
import os
import pathlib
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import flexbase

REPO = pathlib.Path(__file__).resolve().parents[2]

# name -> (scenario, extra --set, runs)
WORKLOADS = {
    "paper": ("scenarios/paper_study.toml", [], 100),
    "panda": ("scenarios/panda6_reach_proposed.toml", ["simulation.duration=5"], 12),
}
TINY = ("scenarios/paper_study.toml", ["simulation.duration=0.01"], 200)


def grid(runs):
    """`--set plant.base_stiffness_scale=…`: `runs` values from 0.8 to 1.2."""
    values = [0.8 + 0.4 * i / max(runs - 1, 1) for i in range(runs)]
    return "plant.base_stiffness_scale=" + ",".join(repr(round(v, 6)) for v in values)


def sets(workload):
    scenario, extra, runs = workload
    return str(REPO / scenario), extra + [grid(runs)], runs


def cli_run(cli, workload, threads, out):
    """(wall s, CPU s) of `flexbase sweep` on `threads` threads."""
    scenario, set_, _ = sets(workload)
    args = [str(cli), "sweep", scenario]
    for s in set_:
        args += ["--set", s]
    args += ["--threads", str(threads), "--out", str(out), "--force"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def ray_run(ray, task, workload, shards, out):
    """(wall s of the shards, their CPU s in the workers, wall s of the merge) with
    `shards` Ray tasks."""
    scenario, set_, _ = sets(workload)
    shutil.rmtree(out, ignore_errors=True)
    start = time.perf_counter()
    done = ray.get([task.remote(scenario, set_, i, shards, str(out)) for i in range(shards)])
    wall = time.perf_counter() - start
    start = time.perf_counter()
    if shards > 1:
        flexbase.sweep_merge([d for d, _ in done], out / "merged")
    return wall, sum(c for _, c in done), time.perf_counter() - start


def best(repeat, measure):
    """The smallest first element of `repeat` calls of `measure()` (the least contended)."""
    return min((measure() for _ in range(repeat)), key=lambda r: r[0])


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cli", help="flexbase binary (default target/release/flexbase)")
    parser.add_argument("--repeat", type=int, default=2, help="repeats; the best is kept")
    parser.add_argument("--workloads", default="paper,panda", help="comma-separated")
    args = parser.parse_args()
    cli = pathlib.Path(args.cli or os.environ.get("FLEXBASE_CLI") or REPO / "target/release/flexbase")
    if not cli.is_file():
        sys.exit(f"no CLI binary at {cli}: cargo build --release -p flexbase-cli")
    import ray

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    tmp = pathlib.Path(tempfile.mkdtemp(prefix="flexbase-bench-"))
    rows = []  # (workload, engine, cores, runs, wall, cpu or None)
    names = [n for n in args.workloads.split(",") if n]

    for name in names:
        w = WORKLOADS[name]
        for threads in (1, 2):
            wall, cpu = best(args.repeat, lambda: cli_run(cli, w, threads, tmp / f"cli-{name}"))
            rows.append((name, f"CLI --threads {threads}", threads, w[2], wall, cpu))
            print(rows[-1], flush=True)

    overhead = {}
    for workers in (1, 2):
        # address="local": a new cluster even when a `ray start` one runs on this machine.
        ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False,
                 object_store_memory=80 * 1024 * 1024)

        @ray.remote(num_cpus=1)
        def shard(scenario, set_, index, count, out):
            # CPU time of the worker process (its one sweep thread) over the call.
            cpu = time.process_time()
            result = flexbase.sweep(scenario, set=set_, shard=(index, count), threads=1, out=out)
            return result["dir"], time.process_time() - cpu

        @ray.remote(num_cpus=1)
        def nothing():
            return None

        # Start every worker process and import flexbase in it before timing.
        ray.get([shard.remote(*sets(TINY)[:2], i, workers, str(tmp / "warm")) for i in range(workers)])
        for name in names:
            w = WORKLOADS[name]
            wall, cpu, merge = best(args.repeat, lambda: ray_run(ray, shard, w, workers, tmp / f"ray-{name}"))
            rows.append((name, f"Ray, {workers} worker{'s' if workers > 1 else ''}", workers, w[2], wall, cpu))
            print(rows[-1], f"merge {merge:.3f} s", flush=True)
        if workers == 1:
            n = TINY[2]
            overhead["ray_run"] = best(args.repeat, lambda: ray_run(ray, shard, TINY, n, tmp / "ray-tiny"))[0] / n
            start = time.perf_counter()
            ray.get([nothing.remote() for _ in range(1000)])
            overhead["ray_noop"] = (time.perf_counter() - start) / 1000
        ray.shutdown()
    overhead["thread_run"] = best(args.repeat, lambda: cli_run(cli, TINY, 1, tmp / "cli-tiny"))[0] / TINY[2]

    def calls():
        # The same one-point shards as the Ray tasks, called in this process: the cost of
        # a `flexbase.sweep` call (parse, build, stage and write its files) without Ray.
        scenario, set_, n = sets(TINY)
        shutil.rmtree(tmp / "call-tiny", ignore_errors=True)
        start = time.perf_counter()
        for i in range(n):
            flexbase.sweep(scenario, set=set_, shard=(i, n), threads=1, out=tmp / "call-tiny")
        return (time.perf_counter() - start,)

    overhead["call_run"] = best(args.repeat, calls)[0] / TINY[2]

    print()
    print("| workload | engine | cores | runs | wall (s) | runs/s | runs/core·s | CPU (s) | runs/CPU·s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, engine, cores, runs, wall, cpu in rows:
        print(f"| {name} | {engine} | {cores} | {runs} | {wall:.2f} | {runs / wall:.1f} "
              f"| {runs / wall / cores:.1f} | {cpu:.2f} | {runs / cpu:.1f} |")
    print()
    print(f"per run, tiny (10-step) runs: one CLI sweep on 1 thread {overhead['thread_run'] * 1e3:.2f} ms; "
          f"one Ray task per run on 1 worker {overhead['ray_run'] * 1e3:.2f} ms; "
          f"one flexbase.sweep call per run, no Ray {overhead['call_run'] * 1e3:.2f} ms; "
          f"a Ray task that does nothing {overhead['ray_noop'] * 1e3:.2f} ms")
    print(f"Ray task overhead against a thread: {(overhead['ray_run'] - overhead['thread_run']) * 1e3:.2f} ms per run")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
