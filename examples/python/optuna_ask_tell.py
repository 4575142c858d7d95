"""Optuna searches ehatune's main job through `Experiment.evaluate`, a batch of trials at a time.

    python examples/python/optuna_ask_tell.py [--trials 1024] [--batch 16] [--compare]

Each batch of asked trials is scored in one call (the episodes in parallel, the interpreter
released), on the same `--scenarios` scenarios of `--seed` as `ehatune simulate --scenarios N
--seed S` would score each. The best trial is then scored on `--fresh` scenarios of another
seed, so it can be compared with `ehatune tune`'s result. `--compare` also runs the first
`--compare-trials` trials as one `ehatune simulate` process per trial (the way a script shells
out without the binding), checks that the objectives agree bit for bit, and prints both rates.
"""

import argparse
import json
import os
import shutil
import subprocess
import time

import optuna

import ehatune


def suggest(trial: "optuna.trial.Trial", free: list) -> dict:
    return {
        f["name"]: trial.suggest_float(f["name"], f["low"], f["high"], log=f["scale"] == "log")
        for f in free
    }


def cli_objective(binary: str, experiment: str, params: dict, scenarios: int, seed: int) -> float:
    """One trial the way a script without the binding scores it: an `ehatune simulate` process."""
    args = [binary, "simulate", experiment, "--scenarios", str(scenarios), "--seed", str(seed), "--json",
            "--set", 'controller.kind="scheduled"']
    for k, v in params.items():
        args += ["--set", f"controller.{k}={v!r}"]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    return json.loads(out)["objective"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", default="experiments/default.toml")
    ap.add_argument("--trials", type=int, default=1024)
    ap.add_argument("--batch", type=int, default=16, help="trials asked and scored together")
    ap.add_argument("--scenarios", type=int, default=64)
    ap.add_argument("--seed", type=int, default=2026, help="the tuning scenarios' seed")
    ap.add_argument("--fresh", type=int, default=1024, help="fresh scenarios the best is scored on")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--compare", action="store_true", help="also time one `ehatune simulate` process per trial")
    ap.add_argument("--compare-trials", type=int, default=64)
    ap.add_argument("--ehatune", default=os.environ.get("EHATUNE_BIN") or shutil.which("ehatune") or "target/release/ehatune")
    a = ap.parse_args()

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # the controller family a tune searches: the experiment's [controller] as the scheduled one
    e = ehatune.load(a.experiment, set={"controller.kind": "scheduled"})
    free = e.free
    study = optuna.create_study(direction="minimize", sampler=optuna.samplers.TPESampler(seed=1))
    t0 = time.perf_counter()
    done = 0
    while done < a.trials:
        trials = [study.ask() for _ in range(min(a.batch, a.trials - done))]
        params = [suggest(t, free) for t in trials]
        scores = e.evaluate(params, scenarios=a.scenarios, seed=a.seed, threads=a.threads)
        for t, y in zip(trials, scores["objective"]):
            study.tell(t, float(y))
        done += len(trials)
    wall = time.perf_counter() - t0
    best = study.best_trial
    print(f"optuna through evaluate: {a.trials} trials in {wall:.2f} s ({a.trials / wall:.1f} trials/s), "
          f"best objective {best.value:.4f} on the {a.scenarios} tuning scenarios")
    for k, v in best.params.items():
        print(f"  {k} = {v:.6g}")
    fresh = e.evaluate([best.params], scenarios=a.fresh, seed=a.seed + 1)
    print(f"the best on {a.fresh} fresh scenarios (seed {a.seed + 1}): objective {fresh['objective'][0]:.4f}, "
          f"feasible {bool(fresh['feasible'][0])}, GM {fresh['min_gain_margin_db'][0]:.2f} dB, "
          f"PM {fresh['min_phase_margin_deg'][0]:.1f}°")

    if a.compare:
        n = min(a.compare_trials, len(study.trials))
        trials = study.trials[:n]
        t1 = time.perf_counter()
        by_cli = [cli_objective(a.ehatune, a.experiment, t.params, a.scenarios, a.seed) for t in trials]
        cli_wall = time.perf_counter() - t1
        t2 = time.perf_counter()
        by_lib = e.evaluate([t.params for t in trials], scenarios=a.scenarios, seed=a.seed, threads=a.threads)
        lib_wall = time.perf_counter() - t2
        same = all(float(x) == y for x, y in zip(by_lib["objective"], by_cli))
        print(f"the same {n} trials: one `ehatune simulate` process each {n / cli_wall:.1f} trials/s, "
              f"one evaluate call {n / lib_wall:.1f} trials/s ({cli_wall / lib_wall:.1f}×); "
              f"objectives identical bit for bit: {'yes' if same else 'NO'}")
        if not same:
            raise SystemExit("the binding and the command line disagree")


if __name__ == "__main__":
    main()
