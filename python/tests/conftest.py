"""Shared fixtures: the repository, the ehatune binary, small budgets."""

import os
import pathlib
import subprocess

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
DEFAULT = REPO / "experiments" / "default.toml"
# a complete tune in a few seconds (the command line's tests use the same)
SMALL = {"scenarios.count": 4, "search.candidates": 24, "search.iterations": 8, "search.starts": 1}


def binary() -> pathlib.Path:
    """The command line to compare against: EHATUNE_BIN, else the release build of this clone."""
    p = pathlib.Path(os.environ.get("EHATUNE_BIN", REPO / "target" / "release" / "ehatune"))
    if not p.is_file():
        pytest.fail(f"{p} is missing: build it with `cargo build --release -p ehatune-cli` (or set EHATUNE_BIN)")
    return p


def cli(*args: str, check: bool = True, env: dict = None) -> subprocess.CompletedProcess:
    """Runs the command line in the repository (with `env` added to the environment)."""
    out = subprocess.run([str(binary()), *args], cwd=REPO, capture_output=True, text=True,
                         env={**os.environ, **(env or {})})
    if check and out.returncode != 0:
        raise AssertionError(f"ehatune {' '.join(args)} failed ({out.returncode}):\n{out.stderr}")
    return out


@pytest.fixture
def in_repo(monkeypatch):
    """Run the test from the repository (experiment paths as the README gives them)."""
    monkeypatch.chdir(REPO)
