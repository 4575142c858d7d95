#!/usr/bin/env python3
"""How often the fit's intervals hold the truth, over rigs drawn at random.

    scripts/coverage.py OUT_DIR [--rigs 20] [--seed 1] [--bin target/release/ehatune]
                        [--no-dp] [--open-loop] [--fit experiments/fit]

Each rig is the example rig of experiments/fit (its nameplate, rig.toml) with friction and
bulk modulus drawn inside fit.toml's bounds: Coulomb 8-30 N, static 1.3-2.5 x Coulomb (and 15-80 N), viscous
500-3000 N*s/m (log-uniform), bulk modulus 1.0-2.4e8 Pa (log-uniform). Only this script knows
the draw (OUT_DIR/rig-NN/truth.toml): it records the four traces make-data.sh records
(`simulate --trace` of the truth with encoder noise, keeping time, target, reading, pressure
and command; with --no-dp the pressure column is dropped), then runs `ehatune fit` on a copy
of fit.toml (with --open-loop, every trace replayed with `mode = "open-loop"`: driven by its
recorded command) and compares fit.json's intervals with the truth.

Prints one line per rig and a table per parameter (held / rigs, the fitted error, the
interval's half-width), writes OUT_DIR/coverage.json.
"""

import argparse
import json
import math
import random
import shutil
import subprocess
import sys
import time
from pathlib import Path

RECORDINGS = [
    # (file, duration s, seed, reference, controller overrides)
    ("step-10mm.csv", 2.0, 1, "reference.steps=[{ time_s = 0.1, size = 0.01 }]", []),
    ("step-20um.csv", 1.5, 2, "reference.steps=[{ time_s = 0.1, size = 2e-5 }]",
     ["controller.kind=nl-p", "controller.switched_gain=2500", "controller.switch_threshold=5e-6"]),
    ("ramp-5mm-s.csv", 2.0, 4, "reference.ramps=[{ start_s = 0.1, end_s = 1.1, rate = 0.005 }]", []),
    ("hold-5mm.csv", 2.0, 3, "reference.steps=[{ time_s = 0.1, size = 0.005 }]", []),
]


def draw(rng: random.Random) -> dict:
    coulomb = rng.uniform(8.0, 30.0)
    return {
        "friction.coulomb": coulomb,
        # 1.3-2.5 x Coulomb, inside fit.toml's bounds for static friction (15-80 N)
        "friction.static": max(15.0, 1.3 * coulomb) + rng.uniform(0.0, 1.0) * (min(80.0, 2.5 * coulomb) - max(15.0, 1.3 * coulomb)),
        "friction.viscous": math.exp(rng.uniform(math.log(500.0), math.log(3000.0))),
        "plant.bulk_modulus": math.exp(rng.uniform(math.log(1.0e8), math.log(2.4e8))),
    }


def run(cmd):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stderr}")
    return p


def keep(path: Path, dp: bool):
    lines = path.read_text().splitlines()
    head = lines[0].split(",")
    cols = ["t_s", "x_ref_m", "x_meas_m", "u_v"] + (["dp_pa"] if dp else [])
    idx = [head.index(c) for c in cols]
    out = [",".join(cols)] + [",".join(l.split(",")[i] for i in idx) for l in lines[1:]]
    path.write_text("\n".join(out) + "\n")


def rig(bin_: Path, fit_dir: Path, out: Path, truth: dict, dp: bool, open_loop: bool = False) -> dict:
    out.mkdir(parents=True)
    (out / "data").mkdir()
    shutil.copy(fit_dir / "rig.toml", out / "rig.toml")
    text = (fit_dir / "fit.toml").read_text()
    if open_loop:
        text = text.replace('{ csv = "', '{ mode = "open-loop", csv = "')
    (out / "fit.toml").write_text(text)
    lines = ['include = ["rig.toml"]', "[plant]", f"bulk_modulus = {truth['plant.bulk_modulus']!r}",
             "[friction]"] + [f"{k.split('.')[1]} = {v!r}" for k, v in truth.items() if k.startswith("friction.")]
    (out / "truth.toml").write_text("\n".join(lines) + "\n")
    for name, duration, seed, reference, sets in RECORDINGS:
        trace = out / "data" / name
        cmd = [bin_, "simulate", out / "truth.toml", "--set", f"duration_s={duration}", "--set", reference,
               "--set", f"seed={seed}", "--trace", trace]
        for s in sets:
            cmd += ["--set", s]
        run(cmd)
        keep(trace, dp)
    t0 = time.monotonic()
    run([bin_, "fit", out / "fit.toml", "--out", out / "run", "--quiet"])
    wall = time.monotonic() - t0
    fit = json.loads((out / "run" / "fit.json").read_text())
    result = {"wall_s": wall, "alarm": bool(fit.get("mismatch")), "parameters": {}}
    for p in fit["parameters"]:
        t = truth[p["name"]]
        result["parameters"][p["name"]] = {
            "truth": t,
            "value": p["value"],
            "low": p["interval_low"],
            "high": p["interval_high"],
            "held": p["interval_low"] <= t <= p["interval_high"],
            "error_pct": 100.0 * (p["value"] - t) / t,
            "half_width_pct": 50.0 * (p["interval_high"] - p["interval_low"]) / p["value"],
        }
    return result


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--rigs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--bin", type=Path, default=Path("target/release/ehatune"))
    ap.add_argument("--fit", type=Path, default=Path("experiments/fit"))
    ap.add_argument("--no-dp", action="store_true", help="record without the pressure column")
    ap.add_argument("--open-loop", action="store_true", help="replay every trace driven by its recorded command")
    a = ap.parse_args()
    if a.out.exists() and any(a.out.iterdir()):
        sys.exit(f"{a.out} exists and is not empty")
    rng = random.Random(a.seed)
    results = []
    for i in range(a.rigs):
        truth = draw(rng)
        r = rig(a.bin.resolve(), a.fit.resolve(), a.out / f"rig-{i:02}", truth, not a.no_dp, a.open_loop)
        results.append(r)
        ps = r["parameters"]
        print(f"rig {i:2}: " + "  ".join(
            f"{n.split('.')[1][:4]} {'ok ' if p['held'] else 'OUT'} {p['error_pct']:+6.1f}% ±{p['half_width_pct']:.1f}%"
            for n, p in ps.items()) + f"  {r['wall_s']:.1f} s" + ("  ALARM" if r["alarm"] else ""), flush=True)
    names = list(results[0]["parameters"])
    held = sum(p["held"] for r in results for p in r["parameters"].values())
    total = len(results) * len(names)
    print(f"\nheld the truth: {held} of {total} ({100.0 * held / total:.0f} %)")
    print(f"{'parameter':<22} {'held':>6} {'|error| median':>15} {'half-width median':>18} {'|error|/half-width max':>23}")
    for n in names:
        ps = [r["parameters"][n] for r in results]
        med = lambda v: sorted(v)[len(v) // 2]
        ratio = max(abs(p["error_pct"]) / max(p["half_width_pct"], 1e-12) for p in ps)
        print(f"{n:<22} {sum(p['held'] for p in ps):>3}/{len(ps):<2} {med([abs(p['error_pct']) for p in ps]):>14.1f}% "
              f"{med([p['half_width_pct'] for p in ps]):>17.1f}% {ratio:>23.2f}")
    print(f"fit wall: {sum(r['wall_s'] for r in results) / len(results):.1f} s mean")
    (a.out / "coverage.json").write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
