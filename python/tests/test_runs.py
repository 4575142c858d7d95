"""tune, Run, export and verify from Python; Ctrl-C leaves a run that resumes to the same bytes."""

import json
import os
import signal
import time

import numpy as np
import pytest

import ehatune
from conftest import DEFAULT, REPO, SMALL, cli


def test_a_tune_writes_the_run_the_command_line_writes(tmp_path):
    calls = []
    d = ehatune.tune(DEFAULT, out=tmp_path / "py", set=SMALL, threads=2, progress=lambda s, n, t: calls.append((s, n, t)))
    assert d == str(tmp_path / "py")
    args = []
    for k, v in SMALL.items():
        args += ["--set", f"{k}={v}"]
    cli("tune", str(DEFAULT), "--quiet", "--threads", "1", "--out", str(tmp_path / "cli"), *args)
    for f in ("evaluations.csv", "best.json"):
        assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f
    # progress: stages by name, positions that never go back within a stage
    stages = [s for s, _, _ in calls]
    assert "design" in stages and len(calls) > 5
    for (s0, n0, _), (s1, n1, _) in zip(calls, calls[1:]):
        if s0 == s1:
            assert n1 >= n0


def test_run_reads_a_run_folder(tmp_path):
    d = ehatune.tune(DEFAULT, out=tmp_path / "r", set=SMALL, threads=2)
    run = ehatune.Run(d)
    best = json.loads((tmp_path / "r" / "best.json").read_text())
    assert run.best == best
    assert run.manifest["command"] == "tune"
    ev = run.evaluations
    n = run.manifest["evaluations"]
    if not isinstance(ev, dict):  # pandas installed
        ev = {k: ev[k].to_numpy() for k in ev.columns}
    assert len(ev["objective"]) == n and ev["feasible"].dtype == np.bool_
    assert ev["stage"][0] == "design"
    # the best row's objective is the best's
    assert np.min(ev["objective"][ev["feasible"]]) <= best["objective"] + 1e-12 or not ev["feasible"].any()
    js = run.export("json", out=tmp_path / "c.json")
    assert json.loads(open(js).read())["si"]["kp_v_per_m"] == best["controller"]["kp"]
    c = run.export("c", out=tmp_path / "fw")
    assert os.path.isfile(os.path.join(c, "ehatune_controller.h"))
    with pytest.raises(ehatune.UsageError, match="format"):
        run.export("yaml")
    # the run's experiment with the run's controller: the best's episode
    sim = run.experiment.simulate(controller=d, scenario=0)
    assert sim["settling_time_s"] is not None


def test_ctrl_c_stops_the_tune_and_resume_finishes_it_identically(tmp_path):
    # a process started in the background inherits SIGINT ignored; Python then never raises
    signal.signal(signal.SIGINT, signal.default_int_handler)
    whole = ehatune.tune(DEFAULT, out=tmp_path / "whole", set=SMALL, threads=2)
    seen = [0]

    def interrupt_at_the_third_report(stage, done, total):
        seen[0] += 1
        if seen[0] == 3:
            os.kill(os.getpid(), signal.SIGINT)
            # the operation waits here while the caller sees the interrupt (it polls every
            # 50 ms), so the stop comes at the next batch however fast the rest of the run is
            time.sleep(0.3)

    with pytest.raises(KeyboardInterrupt, match="resumes where it stopped"):
        ehatune.tune(DEFAULT, out=tmp_path / "cut", set=SMALL, threads=2, progress=interrupt_at_the_third_report)
    cut_rows = len((tmp_path / "cut" / "evaluations.csv").read_text().splitlines())
    whole_rows = len((tmp_path / "whole" / "evaluations.csv").read_text().splitlines())
    assert 1 < cut_rows < whole_rows, "the interrupt came mid-run and kept what was done"
    ehatune.tune(resume=tmp_path / "cut", threads=1)
    for f in ("evaluations.csv", "best.json"):
        assert (tmp_path / "cut" / f).read_bytes() == (tmp_path / "whole" / f).read_bytes(), f
    assert whole == str(tmp_path / "whole")


def test_an_exception_in_progress_stops_the_run_and_is_raised(tmp_path):
    def broken(stage, done, total):
        raise ValueError("progress bar broke")

    with pytest.raises(ValueError, match="progress bar broke"):
        ehatune.tune(DEFAULT, out=tmp_path / "p", set=SMALL, threads=2, progress=broken)
    # what was written resumes
    ehatune.tune(resume=tmp_path / "p", threads=2)
    assert ehatune.Run(tmp_path / "p").manifest["status"] == "complete"


def test_verify_signs_off_the_tuned_controller(tmp_path):
    d = ehatune.tune(DEFAULT, out=tmp_path / "v", set=SMALL, threads=2)
    v = ehatune.verify(d, scenarios=16, threads=2)
    assert v == os.path.join(d, "verify")
    report = json.loads(open(os.path.join(v, "verify.json")).read())
    assert report["monte_carlo"]["scenarios"] == 16
    assert report["candidate"] == ehatune.Run(d).best["index"]
    assert report["verdict"] in ("pass", "fail", "undecided")
    assert len(open(os.path.join(v, "per-scenario.csv")).read().splitlines()) == 17


def test_a_set_up_warning_and_a_withheld_firmware_are_python_warnings(tmp_path):
    from conftest import REPO

    # the example rig's tune finds nothing better than the rig's own controller on its
    # held-out set: the command line says so and writes no firmware; so does the binding
    with pytest.warns(ehatune.SetupWarning) as record:
        d = ehatune.tune(REPO / "experiments" / "fit" / "tune.toml", out=tmp_path / "rig", threads=2)
    texts = [str(w.message) for w in record]
    assert any("no firmware was written" in t and "force=True" in t for t in texts), texts
    assert not os.path.exists(os.path.join(d, "firmware"))
    assert ehatune.Run(d).best["warnings"]


def test_plan_is_the_plan_the_command_line_prints_and_writes(tmp_path):
    fit = str(REPO / "experiments" / "fit" / "fit.toml")
    p = ehatune.plan(fit, count=2, pressure_noise_pa=None, out=tmp_path / "py")
    assert p == json.loads(cli("plan", fit, "--count", "2", "--no-pressure", "--json").stdout)
    assert len(p["chosen"]) == 2 and len(p["recordings"]) > 2
    cli("plan", fit, "--count", "2", "--no-pressure", "--out", str(tmp_path / "cli"))
    for f in ("plan.json", "plan.md", "fit.toml"):
        assert (tmp_path / "py" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f
    with pytest.raises(ehatune.UsageError, match="count 0"):
        ehatune.plan(fit, count=0)
    with pytest.raises(ehatune.UsageError, match="not empty"):
        ehatune.plan(fit, out=tmp_path / "py")
