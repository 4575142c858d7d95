"""The examples of examples/python run, on a small budget."""

import importlib.util
import os
import subprocess
import sys

import pytest

from conftest import REPO, binary


def need(module: str) -> None:
    if importlib.util.find_spec(module) is None:
        if os.environ.get("EHATUNE_REQUIRE_EXAMPLES"):
            pytest.fail(f"{module} is not installed (CI installs it: pip install {module})")
        pytest.skip(f"{module} is not installed")


def run(script: str, *args: str) -> str:
    out = subprocess.run([sys.executable, str(REPO / "examples" / "python" / script), *args],
                         cwd=REPO, capture_output=True, text=True, env={**os.environ, "EHATUNE_BIN": str(binary())})
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_explore_plots_a_step_and_a_kp_scan(tmp_path):
    need("matplotlib")
    png = tmp_path / "explore.png"
    out = run("explore.py", "--out", str(png), "--scenarios", "4")
    assert png.stat().st_size > 10_000
    assert "scenario 0: settling" in out and "reference.steps" in out


def test_optuna_ask_and_tell_through_evaluate_agrees_with_the_command_line():
    need("optuna")
    out = run("optuna_ask_tell.py", "--trials", "32", "--batch", "8", "--scenarios", "8", "--fresh", "32",
              "--compare", "--compare-trials", "4")
    assert "optuna through evaluate: 32 trials" in out
    assert "objectives identical bit for bit: yes" in out


def test_throughput_compares_evaluate_with_bench():
    out = run("throughput.py", "--threads", "1", "--repeats", "1")
    assert "evaluate" in out and "ehatune bench" in out and "ratio" in out
