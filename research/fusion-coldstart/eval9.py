"""ubk's 9D after cold starts in motion, quickly (not run by tests): the filter of this
checkout through trace/ (a small release build, no ubk-cli), scored with eval_vqf.py's
metric, with the magnetometer lag and gyro scale `ubk eval fusion` estimates on BROAD.

    python3 eval9.py BROAD_DIR CUT_DIR [whole]
BROAD_DIR: cold starts 5 and 10 s into each trial's first motion phase, first 5 s scored
(`ubk eval fusion`'s "cold" columns); CUT_DIR (make_cut.py): whole takes. Prints per trial
and the means: cold 9D total, cold 6D inclination, cut 9D total, cut 9D heading; with
`whole` also the whole BROAD trials' 9D total and heading.
"""

import multiprocessing
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np

from eval_vqf import errors, load
from trace9 import GYRO_SCALE, MAG_LAG_SECS, TRACE

SCORED_SECS = 5.0


def run_ubk(d, sl):
    m = np.column_stack([d["t"][sl], d["gyr"][sl], d["acc"][sl], d["mag"][sl]])
    with tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False) as f:
        np.savetxt(f, m, delimiter=",", header="t,gx,gy,gz,ax,ay,az,mx,my,mz", comments="",
                   fmt="%.9g")
        name = f.name
    try:
        out = subprocess.run([TRACE, name, MAG_LAG_SECS, GYRO_SCALE], check=True,
                             capture_output=True, text=True).stdout
    finally:
        os.unlink(name)
    u = np.array([[float(v) for v in l.split(",")] for l in out.split()])
    return u[:, 8:12], u[:, :4]


def cold(path):
    d = load(path)
    first = int(np.argmax(d["moving"]))
    res = []
    for at in (5.0, 10.0):
        c = int(np.searchsorted(d["t"], d["t"][first] + at))
        e = int(np.searchsorted(d["t"], d["t"][c] + SCORED_SECS))
        q9, q6 = run_ubk(d, slice(c, e))
        m = d["moving"][c:e]
        t9, _, _ = errors(q9, d["opt"][c:e], m)
        _, _, i6 = errors(q6, d["opt"][c:e], m)
        res.append((t9, i6))
    return np.mean(res, axis=0)


def whole(path):
    d = load(path)
    q9, q6 = run_ubk(d, slice(0, len(d["t"])))
    t9, h9, _ = errors(q9, d["opt"], d["moving"])
    return t9, h9


def main():
    broad = sorted(pathlib.Path(sys.argv[1]).glob("*.csv.gz"))
    cut = sorted(pathlib.Path(sys.argv[2]).glob("*.csv.gz"))
    with multiprocessing.Pool(2) as pool:
        c = pool.map(cold, broad)
        w = pool.map(whole, cut)
        full = pool.map(whole, broad) if sys.argv[3:] == ["whole"] else [(np.nan, np.nan)] * len(c)
    for p, a, b, f in zip(broad, c, w, full):
        print("%-48s cold %6.2f %6.2f  cut %6.2f %6.2f  whole %5.2f %5.2f" % (
            p.name[:-7], a[0], a[1], b[0], b[1], f[0], f[1]))
    a, b, f = (np.mean(x, axis=0) for x in (c, w, full))
    print("%-48s cold %6.2f %6.2f  cut %6.2f %6.2f  whole %5.2f %5.2f" % (
        "mean", a[0], a[1], b[0], b[1], f[0], f[1]))


if __name__ == "__main__":
    main()
