"""Experiment.evaluate, simulate and analyze give the command line's numbers, bit for bit."""

import csv
import json

import numpy as np
import pytest

import ehatune
from conftest import DEFAULT, cli

# the family a tune searches, so that a candidate is the same controller on both sides
SCHEDULED = {"controller.kind": "scheduled"}
CANDIDATES = [
    {"kp": 800.0, "switched_gain": 2000.0, "switch_threshold": 1e-5, "ki": 500.0, "integral_threshold": 2e-6},
    {"kp": 1234.5678, "switched_gain": 0.0, "switch_threshold": 3.3e-5, "ki": 0.0, "integral_threshold": 4e-6},
    {"kp": 2900.0, "switched_gain": 4000.0, "switch_threshold": 2e-6, "ki": 1900.0, "integral_threshold": 1e-6},
]


def cli_scores(c: dict, scenarios: int, seed: int) -> dict:
    sets = ["--set", 'controller.kind="scheduled"']
    for k, v in c.items():
        sets += ["--set", f"controller.{k}={v!r}"]
    out = cli("simulate", str(DEFAULT), "--scenarios", str(scenarios), "--seed", str(seed), "--json", *sets)
    return json.loads(out.stdout)


def test_each_candidate_scores_as_simulate_scenarios_scores_it():
    e = ehatune.load(DEFAULT, set=SCHEDULED)
    got = e.evaluate(CANDIDATES, scenarios=12, seed=5)
    assert got["objective"].shape == (3,) and got["feasible"].dtype == np.bool_
    for i, c in enumerate(CANDIDATES):
        want = cli_scores(c, 12, 5)
        assert got["objective"][i] == want["objective"], c
        assert got["raw_objective"][i] == want["score"]["raw"], c
        assert bool(got["feasible"][i]) == want["score"]["feasible"], c
        assert got["unsettled_rate"][i] == want["aggregate"]["unsettled_rate"]
        assert got["limit_cycle_rate"][i] == want["aggregate"]["limit_cycle_rate"]
        for metric, stats in want["aggregate"]["metrics"].items():
            assert got[f"{metric}_mean"][i] == stats["mean"], metric
        # the worst margins over the schedule's regions (the nominal plant's are in the JSON;
        # the evaluation's are over the uncertain plant, never better)
        nominal_gm = min(r["continuous"]["gain_margin_db"] or np.inf for r in want["regions"])
        assert got["min_gain_margin_db"][i] <= nominal_gm + 1e-9


def test_an_array_in_free_order_is_the_same_candidates_as_dicts():
    e = ehatune.load(DEFAULT, set=SCHEDULED)
    names = [f["name"] for f in e.free]
    assert names == sorted(names) and all(f["gain"] for f in e.free)
    rows = np.array([[c[n] for n in names] for c in CANDIDATES])
    a = e.evaluate(rows, scenarios=6, seed=9)
    b = e.evaluate(CANDIDATES, scenarios=6, seed=9)
    c = e.evaluate(rows.tolist(), scenarios=6, seed=9)
    assert a.keys() == b.keys() == c.keys()
    for k in a:
        assert a[k].tobytes() == b[k].tobytes() == c[k].tobytes(), k


def test_the_thread_count_changes_no_number():
    e = ehatune.load(DEFAULT, set=SCHEDULED)
    one = e.evaluate(CANDIDATES, scenarios=8, seed=3, threads=1)
    two = e.evaluate(CANDIDATES, scenarios=8, seed=3, threads=2)
    three = e.evaluate(CANDIDATES, scenarios=8, seed=3, threads=3)
    for k in one:
        assert one[k].tobytes() == two[k].tobytes() == three[k].tobytes(), k


def test_the_default_scenarios_and_seed_are_the_experiments():
    e = ehatune.load(DEFAULT, set={**SCHEDULED, "scenarios.count": 5})
    assert e.evaluate(CANDIDATES[:1])["objective"][0] == e.evaluate(CANDIDATES[:1], scenarios=5, seed=2026)["objective"][0]
    want = cli_scores(CANDIDATES[0], 5, 2026)
    assert e.evaluate(CANDIDATES[:1])["objective"][0] == want["objective"]


def test_simulate_gives_the_trace_and_metrics_of_the_command_line(tmp_path):
    e = ehatune.load(DEFAULT)
    got = e.simulate(scenario=0)
    trace = tmp_path / "trace.csv"
    out = cli("simulate", str(DEFAULT), "--scenario", "0", "--json", "--trace", str(trace))
    want = json.loads(out.stdout)
    assert {k: v for k, v in got.items() if k not in ("trace", "scenario", "draws")} == want
    assert got["scenario"] == 0 and got["draws"]["reference.steps"] == [{"size": 0.01, "time_s": 0.0}]
    with open(trace, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(got["trace"].keys()) == list(rows[0].keys())
    for name, values in got["trace"].items():
        assert values.dtype == np.float64 and len(values) == len(rows)
        assert values.tolist() == [float(r[name]) for r in rows], name
    # a 10 mm step: the load gets there
    assert abs(got["trace"]["x_m"][-1] - 0.01) < 5e-6


def test_simulate_takes_a_controller_as_a_dict_and_as_a_run_folder(tmp_path):
    e = ehatune.load(DEFAULT)
    p585 = e.simulate(controller={"kind": "p", "kp": 585.0}, scenario=0)
    nlp = e.simulate(scenario=0)
    assert p585["settling_time_s"] != nlp["settling_time_s"]
    with pytest.raises(ehatune.UsageError, match="run folder"):
        e.simulate(controller=tmp_path)


def test_analyze_is_the_analyze_json_document():
    e = ehatune.load(DEFAULT)
    want = json.loads(cli("analyze", str(DEFAULT), "--json").stdout)
    assert e.analyze() == want


def test_from_toml_reads_text_as_the_file_reads():
    text = DEFAULT.read_text()
    a = ehatune.Experiment.from_toml(text, base_dir=DEFAULT.parent, set={"scenarios.count": 3})
    b = ehatune.load(DEFAULT, set={"scenarios.count": 3})
    assert a.evaluate(CANDIDATES[:1])["objective"].tobytes() == b.evaluate(CANDIDATES[:1])["objective"].tobytes()


def test_override_values_reach_the_experiment_to_the_last_bit():
    for x in (0.1 + 0.2, 5e-324, 2.0 ** 0.5 * 1000, 600.0):
        e = ehatune.load(DEFAULT, set={"controller.kp": x})
        assert e.controller["kp"] == x
    e = ehatune.load(DEFAULT, set={"controller.delay_samples": 2, "controller.kind": "p"})
    assert e.controller["delay_samples"] == 2 and e.controller["kind"] == "p"
    assert ehatune.load(DEFAULT, set={"controller.kp": np.float64(0.1) + 0.2}).controller["kp"] == 0.1 + 0.2
