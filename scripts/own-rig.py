#!/usr/bin/env python3
"""The user's path on a rig of one's own, end to end, against its truth.

    scripts/own-rig.py TRUTH.toml OUT_DIR [--bin target/release/ehatune] [--fit-set KEY=VALUE]

TRUTH.toml describes the rig as it is (an experiment file: its plant, friction, encoder,
controller and whatever it does that the fitted model class does not: another friction law,
a transport lag). Only this script reads it, to play the rig: it records the steps a user
would record (the rig's own controller, `simulate --trace`, keeping what a rig measures:
time, target, encoder reading, command, pressure) and, at the end, runs the exported gains on
it. ehatune itself sees what a user would give it: the nameplate in rig.toml (mass, cylinder,
chamber, pump, motor, DAC range, the encoder and its noise at standstill), the recordings, and
the files `init` wrote.

Steps: init -> nameplate into rig.toml -> recordings into data/ -> fit (fitted.toml beside
tune.toml) -> tune -> verify -> the exported gains, and the rig's own P and NL-P, on the truth
for 30 s at 10 mm, 1 mm, 50 um and 5 um steps. Prints a table and writes OUT_DIR/summary.json.
"""

import argparse
import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

NAMEPLATE = {
    "plant": ["mass", "area", "volume", "displacement", "motor_num", "motor_den", "u_max"],
    "encoder": ["resolution", "noise"],
}
STEPS = [("10 mm", 0.01), ("1 mm", 1e-3), ("50 um", 50e-6), ("5 um", 5e-6)]
KEEP = ["t_s", "x_ref_m", "x_meas_m", "u_v", "dp_pa"]


def run(cmd, **kw):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if p.returncode not in (0, 1):
        sys.exit(f"{' '.join(map(str, cmd))} exited {p.returncode}:\n{p.stderr}")
    return p


def toml_value(v):
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(float(v)) if isinstance(v, (int, float)) else json.dumps(v)


def write_nameplate(rig: Path, truth: dict):
    text = rig.read_text()
    section = None
    out = []
    for line in text.splitlines():
        m = re.match(r"^\[(\w+)\]", line)
        if m:
            section = m.group(1)
        m = re.match(r"^(\w+) = ", line)
        if m and section in NAMEPLATE and m.group(1) in NAMEPLATE[section]:
            key = m.group(1)
            if key in truth.get(section, {}):
                line = f"{key} = {toml_value(truth[section][key])}  # from the nameplate"
        out.append(line)
    rig.write_text("\n".join(out) + "\n")


def record(bin_, truth_path: Path, csv: Path, sets):
    args = [bin_, "simulate", truth_path, "--trace", csv]
    for s in sets:
        args += ["--set", s]
    run(args)
    rows = csv.read_text().splitlines()
    head = rows[0].split(",")
    idx = [head.index(k) for k in KEEP]
    csv.write_text("\n".join(",".join(r.split(",")[i] for i in idx) for r in rows) + "\n")


def refit(bin_, truth_path: Path, out: Path, law: str, count: int):
    """Plan under another friction law, record the plan from the truth, fit it, and put its
    fitted.toml where tune.toml includes it."""
    sets = ["--set", f"friction.model={law}", "--set",
            'fit.free."friction.stribeck_velocity"={ low = 1e-4, high = 2e-2, scale = "log" }']
    plan = out / "plan"
    p = run([bin_, "plan", out / "fit.toml", "--count", count, "--out", plan, "--json", *sets])
    chosen = json.loads(p.stdout)
    for i, c in enumerate(chosen["chosen"]):
        r = chosen["recordings"][c]
        name = r["name"]
        ref = (plan / "references" / f"{name}.csv").read_text()
        trace = plan / "data" / f"{name}.csv"
        dur = f"duration_s={r['duration_s']}"
        if r["open_loop"]:
            run([bin_, "simulate", truth_path, "--command", plan / "references" / f"{name}.csv",
                 "--set", dur, "--set", f"seed={21 + i}", "--trace", trace])
        else:
            table = plan / f"{name}-table.csv"
            table.write_text(ref.replace("t_s,x_ref_m", "t_s,value", 1))
            run([bin_, "simulate", truth_path, "--set", dur, "--set",
                 f"reference.csv={json.dumps(str(table))}", "--set", f"seed={21 + i}",
                 "--trace", trace])
        rows = trace.read_text().splitlines()
        head = rows[0].split(",")
        idx = [head.index(k) for k in KEEP]
        trace.write_text("\n".join(",".join(x.split(",")[j] for j in idx) for x in rows) + "\n")
    held = json.dumps(str((out / "data" / "step-5mm.csv").resolve()))
    return run([bin_, "fit", plan / "fit.toml", "--quiet", "--out", out / "runs" / "refit",
                "--set", f"fit.holdout=[{{ csv = {held} }}]",
                "--set", f"fit.write_fitted={json.dumps(str((out / 'fitted.toml').resolve()))}"])


def on_truth(bin_, truth_path: Path, lag_sets, controller=None, ctrl_sets=()):
    out = {}
    for name, size in STEPS:
        args = [bin_, "simulate", truth_path, "--json", "--set", "duration_s=30.5",
                "--set", f"reference.steps=[{{time_s = 0.5, size = {size}}}]"]
        if controller:
            args += ["--controller", controller]
        for s in list(lag_sets) + list(ctrl_sets):
            args += ["--set", s]
        p = run(args)
        m = json.loads(p.stdout)
        out[name] = {
            "settling_s": m["settling_time_s"],
            "limit_cycle": m["limit_cycle"],
            "final_error_m": m["final_error_m"],
        }
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("truth", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--bin", default="target/release/ehatune")
    ap.add_argument("--refit-law", metavar="MODEL",
                    help="after the first fit, do what its MODEL MISMATCH alarm suggests: plan "
                         "recordings under friction.model=MODEL with the Stribeck velocity "
                         "free (`ehatune plan --count N --out plan`), record them from the "
                         "truth (open-loop ones with `simulate --command`), fit plan/fit.toml "
                         "and use its fitted.toml for the tune")
    ap.add_argument("--plan-count", type=int, default=4)
    ap.add_argument("--fit-set", metavar="KEY=VALUE", action="append", default=[],
                    help="a --set for the fit (repeatable): what a user adds to fit.toml after "
                         "the MODEL MISMATCH alarm, e.g. 'fit.free.\"plant.relief_pressure\"="
                         "{ low = 1e6, high = 2e7, scale = \"log\" }' and the starting "
                         "'plant.relief_pressure=8e6'")
    a = ap.parse_args()
    bin_ = Path(a.bin).resolve()
    truth_path = a.truth.resolve()
    truth = tomllib.loads(truth_path.read_text())
    if a.out.exists():
        shutil.rmtree(a.out)
    run([bin_, "init", a.out])
    write_nameplate(a.out / "rig.toml", truth)
    data = a.out / "data"
    data.mkdir()
    # what a user records with the rig's own controller
    record(bin_, truth_path, data / "step-10mm.csv",
           ["duration_s=2.0", "reference.steps=[{ time_s = 0.1, size = 0.01 }]", "seed=1"])
    record(bin_, truth_path, data / "step-20um.csv",
           ["duration_s=1.5", "reference.steps=[{ time_s = 0.1, size = 2e-5 }]", "seed=2"])
    record(bin_, truth_path, data / "ramp-5mm-s.csv",
           ["duration_s=2.0", "reference.ramps=[{ start_s = 0.1, end_s = 1.1, rate = 0.005 }]",
            "seed=4"])
    record(bin_, truth_path, data / "step-5mm.csv",
           ["duration_s=2.0", "reference.steps=[{ time_s = 0.1, size = 0.005 }]", "seed=3"])
    fit = a.out / "fit.toml"
    fit.write_text(fit.read_text().replace(
        '  { csv = "data/step-20um.csv" },\n',
        '  { csv = "data/step-20um.csv" },\n  { csv = "data/ramp-5mm-s.csv" },\n'))
    runs = a.out / "runs"
    fit_sets = [x for kv in a.fit_set for x in ("--set", kv)]
    f = run([bin_, "fit", fit, "--quiet", "--out", runs / "fit", *fit_sets])
    if a.refit_law:
        f = refit(bin_, truth_path, a.out, a.refit_law, a.plan_count)
    t = run([bin_, "tune", a.out / "tune.toml", "--quiet", "--out", runs / "tune"])
    v = run([bin_, "verify", runs / "tune", "--quiet"])
    fw = runs / "tune" / "firmware" / "controller.json"
    lag = truth.get("controller", {}).get("delay_samples")
    lag_sets = [f"controller.delay_samples={lag}"] if lag else []
    summary = {
        "fit": f.stdout.splitlines()[:12],
        "tune": t.stdout.splitlines(),
        "tune_warnings": [l for l in t.stderr.splitlines() if l.startswith("warning")],
        "verify": [l for l in v.stdout.splitlines() if "verdict" in l or "%" in l],
        "exported": on_truth(bin_, truth_path, lag_sets, fw) if fw.exists() else None,
        "own_p": on_truth(bin_, truth_path, lag_sets),
        "own_nl_p": on_truth(bin_, truth_path, lag_sets, None, [
            "controller.kind=nl-p", "controller.switched_gain=3000",
            "controller.switch_threshold=5e-6"]),
    }
    (a.out / "summary.json").write_text(json.dumps(summary, indent=2))
    print("\n".join(summary["fit"]))
    print("\n".join(summary["tune"]))
    print("\n".join(summary["tune_warnings"]))
    print("\n".join(summary["verify"]))
    print(f"\n{'step':<8} {'exported':>22} {'own P':>22} {'own NL-P':>22}   (30 s on the truth)")
    for name, _ in STEPS:
        def cell(who):
            if who is None:
                return "no firmware"
            r = who[name]
            s = "unsettled" if r["settling_s"] is None else f"{r['settling_s']:.3f} s"
            return s + (" hunts" if r["limit_cycle"] else "")
        print(f"{name:<8} {cell(summary['exported']):>22} {cell(summary['own_p']):>22} "
              f"{cell(summary['own_nl_p']):>22}")


if __name__ == "__main__":
    main()
