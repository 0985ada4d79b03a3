#!/usr/bin/env python3
"""A sampled study of the paper system on Ray: n shards, each a Ray task, merged.

The study (docs/studies.md): `scenarios/paper_study.toml` (paper simulation 1, 5 s,
sampled 1 kHz control) with the proposed and the reference controller, over platforms
whose base stiffness K_b is drawn from uniform(0.8, 1.2) × nominal:

    flexbase sweep scenarios/paper_study.toml \\
      --set controller.variant=proposed,reference \\
      --sample plant.base_stiffness_scale='uniform(0.8, 1.2)' --samples N --seed 2006

Each of the `--shards` slices runs as a Ray task (`flexbase.sweep(..., shard=(i, n),
threads=1)`, one CPU each) writing `OUT/shard-i-of-n`; the driver then joins them with
`flexbase.sweep_merge` into `OUT/merged` and checks that every file there is
byte-identical to the unsharded run in `OUT/unsharded` (the CLI binary's `flexbase sweep`
when one is found or given with `--cli`, else `flexbase.sweep` without a shard). Exits 1
if a file differs.

By default Ray starts a local cluster with `--workers` CPUs (`ray.init(address="local",
num_cpus=...)`).
With `--address` it joins a running cluster instead (`ray start --head` on one node,
`ray start --address=HEAD:6379` on the others; docs/studies.md, "On Ray"): then every node
needs this repository at the same path (the scenario path is absolute and recorded in
`sweep.json`) and `OUT` on a file system all nodes share.

    pip install ./crates/flexbase-py ray
    python examples/ray/ray_study.py --samples 100 --shards 4 --workers 2
"""

import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import time

import flexbase

REPO = pathlib.Path(__file__).resolve().parents[2]
SCENARIO = str(REPO / "scenarios" / "paper_study.toml")
SET = ["controller.variant=proposed,reference"]
SAMPLE = ["plant.base_stiffness_scale=uniform(0.8, 1.2)"]


def files(directory):
    """Every file under `directory` (names relative to it, hidden files included) ->
    its bytes."""
    root = pathlib.Path(directory)
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def differences(merged, unsharded):
    """The files that differ between two output directories (missing on either side
    included); empty when they are byte-identical."""
    a, b = files(merged), files(unsharded)
    return sorted(name for name in a.keys() | b.keys() if a.get(name) != b.get(name))


def find_cli(given):
    """The CLI binary: `given`, else $FLEXBASE_CLI, else target/release/flexbase; None if
    none exists."""
    for candidate in (given, os.environ.get("FLEXBASE_CLI"), REPO / "target/release/flexbase"):
        if candidate and pathlib.Path(candidate).is_file():
            return pathlib.Path(candidate)
    return None


def run_unsharded(cli, out, samples, seed, extra_set):
    """The reference: the whole study in one process, into `out`."""
    if cli is not None:
        args = [str(cli), "sweep", SCENARIO]
        for s in SET + extra_set:
            args += ["--set", s]
        for s in SAMPLE:
            args += ["--sample", s]
        args += ["--samples", str(samples), "--seed", str(seed), "--out", str(out)]
        subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
        return f"the CLI ({cli})"
    flexbase.sweep(
        SCENARIO, set=SET + extra_set, sample=SAMPLE, samples=samples, seed=seed, out=out
    )
    return "flexbase.sweep without a shard"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=40, help="platforms (default 40)")
    parser.add_argument("--seed", type=int, default=2006)
    parser.add_argument("--shards", type=int, default=4, help="Ray tasks (default 4)")
    parser.add_argument("--workers", type=int, default=2, help="CPUs of the local cluster")
    parser.add_argument("--duration", type=float, help="simulation.duration (s; default 5)")
    parser.add_argument("--address", help="a running Ray cluster (`ray start --head`)")
    parser.add_argument("--cli", help="the flexbase binary for the unsharded run")
    parser.add_argument("--out", default=str(REPO / "results" / "ray_study"))
    args = parser.parse_args()

    import ray  # the one optional dependency: pip install ray

    out = pathlib.Path(args.out).resolve()
    shutil.rmtree(out, ignore_errors=True)
    extra_set = [] if args.duration is None else [f"simulation.duration={args.duration}"]

    if args.address:
        ray.init(address=args.address)
    else:
        # address="local": a new cluster even when a `ray start` one runs on this machine.
        ray.init(address="local", num_cpus=args.workers, include_dashboard=False)
    cpus = ray.cluster_resources().get("CPU", 0)
    print(f"Ray: {cpus:g} CPUs")

    @ray.remote(num_cpus=1)
    def run_shard(index, count):
        # One CPU per task, so one thread per shard; the GIL is released inside.
        result = flexbase.sweep(
            SCENARIO,
            set=SET + extra_set,
            sample=SAMPLE,
            samples=args.samples,
            seed=args.seed,
            shard=(index, count),
            threads=1,
            out=str(out),
        )
        return result["dir"]

    start = time.perf_counter()
    dirs = ray.get([run_shard.remote(i, args.shards) for i in range(args.shards)])
    ran = time.perf_counter() - start
    merged = flexbase.sweep_merge(dirs, out / "merged")
    runs = len(merged["sweep"]["runs"])
    print(f"{runs} runs in {args.shards} Ray tasks on {cpus:g} CPUs: {ran:.2f} s")
    ray.shutdown()

    for row in merged["study"]["variants"]:
        p = row["e_t_m"]
        print(f"  {row['variant']}: e_t p50 {p['p50']:.3e} m, p95 {p['p95']:.3e} m")

    reference = run_unsharded(find_cli(args.cli), out / "unsharded", args.samples, args.seed,
                              extra_set)
    bad = differences(out / "merged", out / "unsharded")
    if bad:
        print(f"FAIL: merged shards differ from {reference} in: {', '.join(bad)}")
        return 1
    n = len(files(out / "merged"))
    print(f"merged == unsharded run by {reference}: {n} files byte-identical ({out})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
