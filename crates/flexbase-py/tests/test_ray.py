"""A sharded study on Ray (issue 17): three shards, each a Ray task on a local cluster with
two workers, merged with `flexbase.sweep_merge`, byte-identical to the CLI's unsharded
`flexbase sweep`. Skipped, with the reason, when `ray` cannot be imported
(`pip install ray`; .ci/python tries it)."""

import os

import pytest

from test_sweep import SAMPLE, SAMPLES, SEED, SET, assert_identical, cli_sweep, scenario

try:
    import ray
except Exception as e:  # ImportError, or a broken install
    pytest.skip(
        f"ray is not importable ({type(e).__name__}: {e}); `pip install ray` to run the "
        "Ray study test",
        allow_module_level=True,
    )

import flexbase

SHARDS = 3


@pytest.fixture(scope="module")
def local_cluster():
    """A local Ray cluster of two worker CPUs, shut down after the module."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(
        address="local",  # a new cluster, even if a `ray start` one runs here
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        object_store_memory=80 * 1024 * 1024,
    )
    yield
    ray.shutdown()


def test_shards_as_ray_tasks_merge_into_the_cli_files(local_cluster, run_cli, repo, tmp_path):
    path, out = scenario(repo), str(tmp_path / "shards")

    # Defined here, so Ray ships it by value to workers that cannot import this module.
    @ray.remote(num_cpus=1)
    def run_shard(index, count):
        result = flexbase.sweep(
            path, set=SET, sample=SAMPLE, samples=SAMPLES, seed=SEED,
            shard=(index, count), threads=1, out=out,
        )
        return result["dir"], os.getpid()

    done = ray.get([run_shard.remote(i, SHARDS) for i in range(SHARDS)])
    dirs = [d for d, _ in done]
    assert dirs == [f"{out}/shard-{i}-of-{SHARDS}" for i in range(SHARDS)]
    assert os.getpid() not in {pid for _, pid in done}, "the shards ran in the driver"
    merged = flexbase.sweep_merge(dirs, tmp_path / "merged")
    assert merged["study"]["runs"] == 2 * SAMPLES
    cli_sweep(run_cli, repo, tmp_path / "cli")
    assert_identical(tmp_path / "merged", tmp_path / "cli")
