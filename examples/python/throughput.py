"""Episodes per second through `Experiment.evaluate` against `ehatune bench`, on bench's workload.

    python examples/python/throughput.py [--threads 2] [--ehatune target/release/ehatune]

The workload is `ehatune bench`'s: 64 gain-scheduled candidates (kp 300-1200 V/m, switched gain
0-5000 V/m inside 2-20 µm, gated integral gain 0-2000 V/(m·s)) × 16 friction scenarios (static,
Coulomb and Stribeck ±20 %), each a 10 mm step of 3 s. `evaluate` also scores each candidate's
robust margins, which `bench` does not run; they cost the same whatever the number of
scenarios, so the episodes' rate is read from the difference between 16 scenarios and 1:
(64 × 15 episodes) / (t16 − t1). Each timing is the median of `--repeats` passes.
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import time

import numpy as np

import ehatune

WORKLOAD = """
duration_s = 3.0
seed = 1
[reference]
steps = [{ time_s = 0.0, size = 0.01 }]
[scenarios]
count = 16
[scenarios.vary]
"friction.static" = { dist = "uniform", low = 23.52, high = 35.28 }
"friction.coulomb" = { dist = "uniform", low = 9.04, high = 13.56 }
"friction.stribeck_velocity" = { dist = "uniform", low = 0.0008, high = 0.0012 }
"""


def median_time(f, repeats: int) -> float:
    f()  # warm-up
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=os.cpu_count())
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--ehatune", default=os.environ.get("EHATUNE_BIN") or shutil.which("ehatune") or "target/release/ehatune")
    a = ap.parse_args()

    e = ehatune.Experiment.from_toml(WORKLOAD, set={"controller.kind": "scheduled"})
    rng = np.random.default_rng(8)
    cands = [{"kp": rng.uniform(300, 1200), "switched_gain": rng.uniform(0, 5000),
              "switch_threshold": rng.uniform(2e-6, 20e-6), "ki": rng.uniform(0, 2000)} for _ in range(64)]
    t16 = median_time(lambda: e.evaluate(cands, scenarios=16, threads=a.threads), a.repeats)
    t1 = median_time(lambda: e.evaluate(cands, scenarios=1, threads=a.threads), a.repeats)
    rate = 64 * 15 / (t16 - t1)
    out = subprocess.run([a.ehatune, "bench", "--no-accuracy", "--json", "--threads", str(a.threads)],
                         check=True, capture_output=True, text=True).stdout
    bench = json.loads(out)
    b = bench["episodes_per_s"]
    print(f"{a.threads} threads: evaluate {rate:.0f} episodes/s (64 candidates × 16 scenarios in {t16 * 1e3:.1f} ms, "
          f"of which {t1 * 1e3:.1f} ms is 64 × 1 scenario with the margins); ehatune bench {b:.0f} episodes/s; "
          f"ratio {rate / b:.3f}")
    print(f"a whole evaluate call, margins included: {64 * 16 / t16:.0f} episodes/s, "
          f"{64 / t16:.0f} candidates/s")


if __name__ == "__main__":
    main()
