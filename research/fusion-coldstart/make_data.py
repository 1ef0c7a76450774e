"""Test data for issue 19 (not run by tests): BROAD trials resampled to 100 Hz with the gyro
held at 50 Hz and the accelerometer at 26 Hz (`held`), and the same with linear
interpolation between those sensor samples (`interp`; `interp_causal` one sensor period late,
as a live stream must). Magnetometer held at the gyro's 50 Hz,
the optical reference and `movement` sampled at 100 Hz. Written in the IMU CSV layout
(docs/IMU-CSV.md), so `ubk eval fusion --dir OUT/held` reads them.

    python3 make_data.py ../../../shared/data/broad /tmp/cs/data
"""

import gzip
import pathlib
import sys

import numpy as np

COLS = ["t_s", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z",
        "mag_x", "mag_y", "mag_z", "opt_w", "opt_x", "opt_y", "opt_z", "movement"]
OUT_HZ = 100.0
GYRO_HZ = 50.0
ACCEL_HZ = 26.0
MODES = ["held", "interp", "interp_causal"]


def load(path):
    d = np.genfromtxt(gzip.open(path, "rt"), delimiter=",", names=True)
    return {c: d[c] for c in COLS}


def sensor_at(t_src, x_src, rate_hz, t_out, mode):
    """A sensor sampled at `rate_hz` (nearest source sample), then delivered at `t_out`
    either held (the last value) or linearly interpolated between its samples."""
    t_s = np.arange(t_src[0], t_src[-1], 1.0 / rate_hz)
    idx = np.clip(np.searchsorted(t_src, t_s), 0, len(t_src) - 1)
    x_s = x_src[idx]
    if mode == "held":
        j = np.clip(np.searchsorted(t_s, t_out, side="right") - 1, 0, len(t_s) - 1)
        return x_s[j]
    # Linear interpolation: `interp` as offline resampling does it (towards the next
    # sample); `interp_causal` one sensor period late, as a live stream can only
    # interpolate between samples it has received.
    delay = 1.0 / rate_hz if mode == "interp_causal" else 0.0
    return np.interp(t_out - delay, t_s, x_s)


def resample(d, mode):
    t = d["t_s"]
    t_out = np.arange(t[0] + 0.05, t[-1], 1.0 / OUT_HZ)
    out = {"t_s": t_out - t_out[0]}
    for c in ["gyr_x", "gyr_y", "gyr_z", "mag_x", "mag_y", "mag_z"]:
        out[c] = sensor_at(t, d[c], GYRO_HZ, t_out, mode)
    for c in ["acc_x", "acc_y", "acc_z"]:
        out[c] = sensor_at(t, d[c], ACCEL_HZ, t_out, mode)
    near = np.clip(np.searchsorted(t, t_out), 0, len(t) - 1)
    for c in ["opt_w", "opt_x", "opt_y", "opt_z", "movement"]:
        out[c] = d[c][near]
    return out


def write(path, out):
    with gzip.open(path, "wt") as f:
        f.write(",".join(COLS) + "\n")
        m = np.column_stack([out[c] for c in COLS])
        for row in m:
            f.write(",".join("%.9g" % v for v in row) + "\n")


def main():
    src = pathlib.Path(sys.argv[1])
    dst = pathlib.Path(sys.argv[2])
    for mode in MODES:
        (dst / mode).mkdir(parents=True, exist_ok=True)
    for p in sorted(src.glob("*.csv.gz")):
        d = load(p)
        for mode in MODES:
            write(dst / mode / p.name, resample(d, mode))
        print(p.name)


if __name__ == "__main__":
    main()
