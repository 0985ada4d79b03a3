"""`flexbase.sweep` and `flexbase.sweep_merge` write the CLI's files byte for byte
(`flexbase sweep`, `flexbase sweep merge`) and fail with its messages."""

import pathlib
import threading
import time

import pytest

import flexbase

# A small sampled study of the paper system: 0.3 s runs, 2 variants × 3 platforms.
SET = ["controller.variant=proposed,reference", "simulation.duration=0.3"]
SAMPLE = ["plant.base_stiffness_scale=uniform(0.8, 1.2)"]
SAMPLES = 3
SEED = 2006


def scenario(repo):
    """The study's scenario, as an absolute path: `sweep.json` records it as given, so
    the CLI and the bindings get the same string."""
    return str(repo / "scenarios" / "paper_study.toml")


def files(directory):
    """Every file under `directory` (hidden ones included), name -> bytes."""
    root = pathlib.Path(directory)
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def assert_identical(a, b):
    fa, fb = files(a), files(b)
    assert sorted(fa) == sorted(fb), f"{a} and {b} hold different files"
    differ = [name for name in fa if fa[name] != fb[name]]
    assert not differ, f"files differ between {a} and {b}: {differ}"


def cli_sweep(run_cli, repo, out, *extra):
    args = ["sweep", scenario(repo)]
    for s in SET:
        args += ["--set", s]
    for s in SAMPLE:
        args += ["--sample", s]
    run_cli(*args, "--samples", SAMPLES, "--seed", SEED, "--out", out, *extra)


def test_sweep_writes_the_cli_files(run_cli, repo, tmp_path):
    cli_sweep(run_cli, repo, tmp_path / "cli")
    result = flexbase.sweep(
        scenario(repo), set=SET, sample=SAMPLE, samples=SAMPLES, seed=SEED,
        out=tmp_path / "py", threads=2,
    )
    assert_identical(tmp_path / "py", tmp_path / "cli")
    assert result["dir"] == str(tmp_path / "py")
    assert len(result["sweep"]["runs"]) == 2 * SAMPLES
    assert [v["variant"] for v in result["study"]["variants"]] == ["proposed (N = 3)", "reference"]


def test_shards_merge_into_the_cli_files(run_cli, repo, tmp_path):
    cli_sweep(run_cli, repo, tmp_path / "cli")
    dirs = []
    for i, shard in enumerate(["0/2", (1, 2)]):
        r = flexbase.sweep(
            scenario(repo), set=SET, sample=SAMPLE, samples=SAMPLES, seed=SEED,
            shard=shard, out=tmp_path / "shards", threads=1,
        )
        assert r["dir"] == str(tmp_path / "shards" / f"shard-{i}-of-2")
        assert r["study"] is None and r["sweep"]["shard"]["index"] == i
        dirs.append(r["dir"])
    merged = flexbase.sweep_merge(dirs[::-1], tmp_path / "merged")
    assert_identical(tmp_path / "merged", tmp_path / "cli")
    assert merged["study"]["runs"] == 2 * SAMPLES
    # The CLI's merge of the same shards writes the same bytes.
    run_cli("sweep", "merge", *dirs, "--out", tmp_path / "cli_merged")
    assert_identical(tmp_path / "merged", tmp_path / "cli_merged")


def test_sweep_releases_the_gil(repo, tmp_path):
    """The main thread keeps running Python while a sweep runs in another thread."""
    thread = threading.Thread(
        target=flexbase.sweep,
        args=(scenario(repo),),
        kwargs=dict(set=SET, sample=SAMPLE, samples=SAMPLES, seed=SEED, out=tmp_path / "g",
                    threads=1),
    )
    ticks = 0
    thread.start()
    while thread.is_alive():
        ticks += 1
        time.sleep(0.001)
    thread.join()
    assert (tmp_path / "g" / "study.json").is_file()
    # Holding the GIL, the sweep would let this loop run only before and after it.
    assert ticks >= 5, f"the main thread ran {ticks} times during the sweep"


def cli_error(run_cli, *args):
    p = run_cli(*args, check=False)
    assert p.returncode == 2, p.stderr
    return p.stderr.strip().removeprefix("flexbase: error: ")


def test_bad_input_raises_value_error_with_the_cli_message(run_cli, repo, tmp_path):
    bad = "plant.base_stiffness_scale=normal(1, -0.1)"
    message = cli_error(
        run_cli, "sweep", "paper", "--sample", bad, "--samples", 2, "--out", tmp_path / "c"
    )
    with pytest.raises(ValueError) as e:
        flexbase.sweep("paper", sample=[bad], samples=2, out=tmp_path / "p")
    assert str(e.value) == message
    assert "σ must be ≥ 0" in message
    with pytest.raises(ValueError, match="--sample needs --samples N"):
        flexbase.sweep("paper", sample=SAMPLE, out=tmp_path / "p")
    with pytest.raises(ValueError, match="--threads: must be at least 1, got 0"):
        flexbase.sweep("paper", threads=0, out=tmp_path / "p")
    with pytest.raises(ValueError, match="--shard"):
        flexbase.sweep("paper", shard="3/2", out=tmp_path / "p")
    message = cli_error(run_cli, "sweep", "merge", tmp_path / "none", "--out", tmp_path / "m")
    with pytest.raises(ValueError) as e:
        flexbase.sweep_merge([tmp_path / "none"], tmp_path / "m")
    assert str(e.value) == message
    with pytest.raises(TypeError):
        flexbase.sweep("paper", set="controller.variant=reference", out=tmp_path / "p")
