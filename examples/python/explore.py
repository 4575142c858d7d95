"""Load an experiment, simulate its nominal step, plot the response, and score a row of gains.

    python examples/python/explore.py [--experiment experiments/default.toml] [--out explore.png]

The plot: the 10 mm step (position and target, mm), the last second's tracking error at the
encoder's resolution (µm, with the ±band), the motor voltage (V), and the objective of 16
values of kp, each scored on the same scenarios as `ehatune simulate --scenarios N` would.
"""

import argparse
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ehatune  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--experiment", default="experiments/default.toml")
    ap.add_argument("--out", default="explore.png", help="the figure (PNG or SVG)")
    ap.add_argument("--scenario", type=int, default=0,
                    help="the scenario to plot (default 0: a 10 mm step at the main job's seed); -1 for the nominal episode")
    ap.add_argument("--scenarios", type=int, default=16, help="scenarios per kp value")
    a = ap.parse_args()

    t0 = time.perf_counter()
    e = ehatune.load(a.experiment)
    step = e.simulate(scenario=None if a.scenario < 0 else a.scenario)
    tr = step["trace"]
    what = "nominal episode" if a.scenario < 0 else f"scenario {a.scenario}"
    for k, v in step.get("draws", {}).items():
        print(f"  {k} = {v}")
    print(f"{e.name}, {what}: settling {step['settling_time_s']} s, overshoot {step['overshoot_pct']:.2f} %, "
          f"limit cycle {step['limit_cycle']}  ({time.perf_counter() - t0:.2f} s)")

    # a proportional controller (no switched gain) from kp 300 to 3000 V/m, the rest of the
    # experiment's controller unchanged
    kps = np.linspace(300.0, 3000.0, 16)
    t1 = time.perf_counter()
    scores = e.evaluate([{"kp": float(k), "switched_gain": 0.0} for k in kps], scenarios=a.scenarios)
    dt = time.perf_counter() - t1
    print(f"16 kp values × {a.scenarios} scenarios in {dt:.2f} s "
          f"({16 * a.scenarios / dt:.0f} episodes/s with margins)")

    fig, ax = plt.subplots(4, 1, figsize=(8, 11), constrained_layout=True)
    t = tr["t_s"]
    ax[0].plot(t, tr["x_ref_m"] * 1e3, "k--", lw=1, label="target")
    ax[0].plot(t, tr["x_m"] * 1e3, label="load position")
    ax[0].set(xlabel="time (s)", ylabel="position (mm)", title=f"{e.name}: {what} (the experiment's controller)")
    ax[0].legend()
    tail = t >= t[-1] - 1.0
    band = step["band_m"] * 1e6
    ax[1].step(t[tail], (tr["x_ref_m"] - tr["x_meas_m"])[tail] * 1e6, where="post", label="error read (encoder)")
    ax[1].plot(t[tail], (tr["x_ref_m"] - tr["x_m"])[tail] * 1e6, lw=1, label="true error")
    ax[1].axhspan(-band, band, color="g", alpha=0.12, label=f"±{band:g} µm band")
    ax[1].set(xlabel="time (s)", ylabel="error (µm)", title="the last second, at the encoder's resolution")
    ax[1].legend(loc="upper right")
    ax[2].plot(t, tr["u_v"])
    ax[2].set(xlabel="time (s)", ylabel="motor voltage (V)")
    feas = scores["feasible"]
    ax[3].plot(kps[feas], scores["raw_objective"][feas], "o", label="meets GM/PM")
    ax[3].plot(kps[~feas], scores["raw_objective"][~feas], "x", label="violates GM/PM")
    ax[3].set(xlabel="kp (V/m)", ylabel="objective before penalties",
              title=f"P controller: objective over {a.scenarios} scenarios (the same for every kp)")
    ax[3].legend()
    fig.savefig(a.out, dpi=110)
    print(f"figure: {a.out}")


if __name__ == "__main__":
    main()
