#!/usr/bin/env python3
"""Disk margins of the paper's linear EHA by python-control, independently of ehatune.

    pip install control==0.10.2 && scripts/disk-margins.py

Builds the loop from the paper's equations (Eq. 2 motor, Eq. 3 pressure, Eq. 5 load, the
Nomenclature's values, viscous B = 760 N·s/m, friction none) as a state-space model, closes it
with P 585 and P 3585, and prints the symmetric (skew 0) disk margin α, its gain margin (dB)
and phase margin (degrees) by `control.disk_margins`, for the continuous loop and for the
sampled loop (the plant's ZOH equivalent at T_s = 1 ms, `c2d(..., "zoh")`). The Rust test
`disk_margins_match_python_control` (sim/src/linear.rs) holds the figures printed here.
"""

import numpy as np
import control as ct

# the paper's Nomenclature (ehatune's plant defaults)
M, B = 20.0, 760.0
A = 5.05e-4
V0 = 6.1e-5
BETA = 2.1e8
XI, L = 1.5e-13, 2e-15
DP = 1.6925e-7
NUM, DEN = [0.2779, 40.55], [5.78e-5, 0.01016, 1.0]
TS = 1e-3

# hydraulics from pump flow Q to position x: states [dP, v, x]
c = V0 / (2 * BETA)
k_leak = XI + L / 2
Ah = np.array([[-k_leak / c, -A / c, 0.0], [A / M, -B / M, 0.0], [0.0, 1.0, 0.0]])
Bh = np.array([[1.0 / c], [0.0], [0.0]])
Ch = np.array([[0.0, 0.0, 1.0]])
hyd = ct.ss(Ah, Bh, Ch, 0.0)
motor = ct.tf(NUM, DEN)
plant = ct.series(motor, DP, hyd)  # volts -> position

for kp in (585.0, 3585.0):
    lc = kp * plant
    w = np.logspace(-3, 5, 400001)
    dm, dgm, dpm = ct.disk_margins(lc, w)
    print(f"continuous P {kp:.0f}: alpha {dm:.6f}  DGM {dgm:.4f} dB  DPM {dpm:.4f} deg")
    ld = kp * ct.c2d(ct.ss(plant), TS, "zoh")
    wd = np.logspace(-3, np.log10(np.pi / TS * (1 - 1e-9)), 400001)
    dm, dgm, dpm = ct.disk_margins(ld, wd)
    print(f"sampled    P {kp:.0f}: alpha {dm:.6f}  DGM {dgm:.4f} dB  DPM {dpm:.4f} deg")
