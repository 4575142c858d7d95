"""Episodes per second through `Experiment.evaluate` against `ehatune bench`, on bench's workload.

    python examples/python/throughput.py [--threads 2] [--ehatune target/release/ehatune]

The workload is `ehatune bench`'s, read from its `--json` report (`workload`: the experiment
file and the candidates), so both run the same episodes: 64 gain-scheduled candidates (kp
300-1200 V/m, switched gain 0-5000 V/m inside 2-20 µm, gated integral gain 0-2000 V/(m·s)) × 16
friction scenarios (static, Coulomb and Stribeck ±20 %), each a 10 mm step of 3 s. `evaluate` also scores each candidate's
robust margins, which `bench` does not run; they cost the same whatever the number of
scenarios, so the episodes' rate is read from the difference between 16 scenarios and 1:
(64 × 15 episodes) / (t16 − t1). The two run in turns, `--repeats` rounds of one evaluate pass
of each size and one `ehatune bench` process, so a machine whose speed wanders slows both alike;
the ratio printed is that of the two medians (bench's own figure is the median of its passes
over 2 s; one evaluate pass is 0.05-0.1 s, so a round's own ratio wanders more).
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import time

import ehatune



def timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--repeats", type=int, default=11)
    ap.add_argument("--ehatune", default=os.environ.get("EHATUNE_BIN") or shutil.which("ehatune") or "target/release/ehatune")
    a = ap.parse_args()

    def bench_json() -> dict:
        out = subprocess.run([a.ehatune, "bench", "--no-accuracy", "--json", "--threads", str(a.threads)],
                             check=True, capture_output=True, text=True).stdout
        return json.loads(out)

    # bench's own experiment and candidates, as it reports them: the same episodes
    workload = bench_json()["workload"]
    e = ehatune.Experiment.from_toml(workload["experiment_toml"], set={"controller.kind": "scheduled"})
    cands = workload["candidates"]
    assert len(cands) == 64, len(cands)

    def bench() -> float:
        return bench_json()["episodes_per_s"]

    e.evaluate(cands, scenarios=16, threads=a.threads)  # warm-up
    rounds = []
    for _ in range(a.repeats):
        t16 = timed(lambda: e.evaluate(cands, scenarios=16, threads=a.threads))
        t1 = timed(lambda: e.evaluate(cands, scenarios=1, threads=a.threads))
        rounds.append((t16, t1, 64 * 15 / max(t16 - t1, 1e-9), bench()))
    t16 = statistics.median(r[0] for r in rounds)
    t1 = statistics.median(r[1] for r in rounds)
    rate = statistics.median(r[2] for r in rounds)
    b = statistics.median(r[3] for r in rounds)
    ratio = rate / b
    print(f"{a.threads} threads, medians of {a.repeats} rounds: evaluate {rate:.0f} episodes/s (64 candidates × 16 "
          f"scenarios in {t16 * 1e3:.1f} ms, of which {t1 * 1e3:.1f} ms is 64 × 1 scenario with the margins); "
          f"ehatune bench {b:.0f} episodes/s; ratio {ratio:.3f} (the rounds' own ratios: "
          + ", ".join(f"{r[2] / r[3]:.2f}" for r in rounds) + ")")
    print(f"a whole evaluate call, margins included: {64 * 16 / t16:.0f} episodes/s, "
          f"{64 / t16:.0f} candidates/s")

if __name__ == "__main__":
    main()
