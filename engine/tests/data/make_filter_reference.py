#!/usr/bin/env python3
"""Make the reference vectors for the report's zero-phase filter test.

Run once from this folder:  python3 make_filter_reference.py
Made with scipy 1.17.1 and numpy 2.4.6 (pip install scipy numpy). It writes
filter_reference.csv: a test signal x sampled at 1000 Hz (two sines, a step
and deterministic pseudo-noise) and y2 = sosfiltfilt(butter(2, 50 Hz)), y4 =
sosfiltfilt(butter(4, 20 Hz)), y3 = sosfiltfilt(butter(3, 120 Hz)), all with
scipy's default padding (odd, 3 x taps). Values are printed with 17
significant digits, so they read back exactly. The Rust test
(engine/tests/report_filter.rs) only reads this file.
"""
import numpy as np
from scipy import signal

fs = 1000.0
n = 2000
t = np.arange(n) / fs
# Deterministic pseudo-noise (a linear congruential generator), no RNG state.
state = 12345
noise = np.empty(n)
for i in range(n):
    state = (1103515245 * state + 12345) % (2**31)
    noise[i] = state / 2**31 - 0.5
x = 20.0 * np.sin(2 * np.pi * 2.0 * t) + 3.0 * np.sin(2 * np.pi * 80.0 * t) + 0.5 * noise
x[1200:] += 5.0  # a step

cases = [(2, 50.0), (4, 20.0), (3, 120.0)]
outs = []
for order, fc in cases:
    sos = signal.butter(order, fc, btype="low", fs=fs, output="sos")
    outs.append(signal.sosfiltfilt(sos, x))

with open("filter_reference.csv", "w") as f:
    f.write("x,y_order2_50hz,y_order4_20hz,y_order3_120hz\n")
    for i in range(n):
        f.write(",".join("%.17g" % v for v in (x[i], outs[0][i], outs[1][i], outs[2][i])) + "\n")
