#!/usr/bin/env python3
"""Regenerates madgwick_marg_golden.csv: Madgwick's MARG filter run by an independent
implementation (the `ahrs` package's `Madgwick.updateMARG`, the 2010 report's equations)
over the committed BROAD slice, for the Rust golden test (tests/golden.rs).

    python3 -m venv /tmp/fusion-venv && /tmp/fusion-venv/bin/pip install numpy==2.4.6 ahrs==0.4.0
    /tmp/fusion-venv/bin/python crates/fusion/golden/regenerate.py

Both sides get the same inputs: the initial orientation is an e-compass (TRIAD) of the
first sample computed here in numpy (x north, y west, z up: NWU), and every later sample is
integrated over dt = t[k] - t[k-1] from the slice's own timestamps. The output is
`t_s,qw,qx,qy,qz`, sensor to NWU (the filter's native frame), one row per slice sample,
printed with 17 significant digits.
"""
import pathlib

import numpy as np
from ahrs.filters import Madgwick

BETA = 0.1  # rad/s, mocap_fusion::DEFAULT_MADGWICK_BETA
HERE = pathlib.Path(__file__).resolve().parent
SLICE = HERE.parents[2] / "tests/fixtures/broad/06_undisturbed_fast_rotation_A_rows10000-12999.csv"
OUT = HERE / "madgwick_marg_golden.csv"


def ecompass_nwu(acc, mag):
    """q_nwu_sensor from one reading: rows of R are north, west, up in sensor coordinates."""
    up = acc / np.linalg.norm(acc)
    west = np.cross(up, mag)
    west /= np.linalg.norm(west)
    north = np.cross(west, up)
    r = np.array([north, west, up])
    # Rotation matrix to quaternion (Shepperd's method, largest-diagonal branch).
    w, x, y, z = np.sqrt(np.maximum(0.0, [1 + r[0, 0] + r[1, 1] + r[2, 2], 1 + r[0, 0] - r[1, 1] - r[2, 2],
                                          1 - r[0, 0] + r[1, 1] - r[2, 2], 1 - r[0, 0] - r[1, 1] + r[2, 2]])) / 2
    k = int(np.argmax([w, x, y, z]))
    if k == 0:
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)]
    elif k == 1:
        q = [(r[2, 1] - r[1, 2]) / (4 * x), x, (r[0, 1] + r[1, 0]) / (4 * x), (r[0, 2] + r[2, 0]) / (4 * x)]
    elif k == 2:
        q = [(r[0, 2] - r[2, 0]) / (4 * y), (r[0, 1] + r[1, 0]) / (4 * y), y, (r[1, 2] + r[2, 1]) / (4 * y)]
    else:
        q = [(r[1, 0] - r[0, 1]) / (4 * z), (r[0, 2] + r[2, 0]) / (4 * z), (r[1, 2] + r[2, 1]) / (4 * z), z]
    q = np.array(q)
    return q / np.linalg.norm(q) * (1 if q[0] >= 0 else -1)


def main():
    data = np.genfromtxt(SLICE, delimiter=",", skip_header=1)
    t, gyr, acc, mag = data[:, 0], data[:, 1:4], data[:, 4:7], data[:, 7:10]
    assert np.all(np.linalg.norm(gyr, axis=1) > 0), "ahrs returns q unchanged for an all-zero gyro"
    filt = Madgwick(gain=BETA)
    q = np.zeros((len(t), 4))
    q[0] = ecompass_nwu(acc[0], mag[0])
    for k in range(1, len(t)):
        q[k] = filt.updateMARG(q[k - 1], gyr=gyr[k], acc=acc[k], mag=mag[k], dt=t[k] - t[k - 1])
    with OUT.open("w") as out:
        out.write("t_s,qw,qx,qy,qz\n")
        for tk, qk in zip(t, q):
            out.write(f"{tk:.6f}," + ",".join(f"{v:.17g}" for v in qk) + "\n")
    print(f"wrote {len(t)} rows to {OUT}")


if __name__ == "__main__":
    main()
