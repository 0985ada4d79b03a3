"""Shared fixtures: the repository root and the `flexbase` CLI binary to compare with."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]
# Cargo's output directory: $CARGO_TARGET_DIR when set (relative to the repo), else target/.
TARGET = REPO / os.environ.get("CARGO_TARGET_DIR", "target")


def _newest_cli():
    """The newest of target/release/flexbase and target/debug/flexbase (the latter is
    built by `cargo test --workspace`), or None."""
    found = [TARGET / p / "flexbase" for p in ("release", "debug")]
    found = [p for p in found if p.is_file()]
    return max(found, key=lambda p: p.stat().st_mtime) if found else None


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def cli():
    """Path of the flexbase CLI: $FLEXBASE_CLI, else the newest built binary, else
    `cargo build --release -p flexbase-cli` now."""
    env = os.environ.get("FLEXBASE_CLI")
    if env:
        return pathlib.Path(env)
    path = _newest_cli()
    if path is None:
        subprocess.run(
            ["cargo", "build", "--release", "-p", "flexbase-cli"], cwd=REPO, check=True
        )
        path = TARGET / "release" / "flexbase"
    return path


@pytest.fixture(scope="session")
def run_cli(cli):
    """Runs the CLI with arguments; returns the CompletedProcess (text)."""

    def run(*args, check=True):
        p = subprocess.run(
            [str(cli), *map(str, args)], cwd=REPO, capture_output=True, text=True
        )
        if check and p.returncode != 0:
            raise AssertionError(f"flexbase {' '.join(map(str, args))} failed:\n{p.stderr}")
        return p

    return run
