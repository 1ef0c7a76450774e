"""Cold start in motion, traced (not run by tests): ubk's 6D inclination error (through
trace/, the filter of this checkout) and VQF's, every 0.25 s over the first seconds after a
start `AT` s into the first motion phase of a trial.

    python3 trace.py TRIAL.csv.gz AT [SECS]
"""

import subprocess
import sys

import numpy as np
from vqf import VQF

from eval_vqf import load, qmul

TRACE = "/tmp/cs/trace-target/release/fusion-trace"


def incl_err(est, truth):
    n = lambda q: q / np.linalg.norm(q, axis=1, keepdims=True)
    e = n(qmul(n(est), n(truth) * np.array([1, -1, -1, -1])))
    return np.degrees(2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0, 1)))


def main():
    d = load(sys.argv[1])
    at = float(sys.argv[2])
    secs = float(sys.argv[3]) if len(sys.argv) > 3 else 8.0
    first = int(np.argmax(d["moving"]))
    c = int(np.searchsorted(d["t"], d["t"][first] + at))
    e = int(np.searchsorted(d["t"], d["t"][c] + secs))
    sl = slice(c, e)
    m = np.column_stack([d["t"][sl], d["gyr"][sl], d["acc"][sl], d["mag"][sl]])
    np.savetxt("/tmp/cs/trace_in.csv", m, delimiter=",", header="t,gx,gy,gz,ax,ay,az,mx,my,mz",
               comments="")
    out = subprocess.run([TRACE, "/tmp/cs/trace_in.csv"], check=True, capture_output=True,
                         text=True).stdout
    u = np.array([[float(v) for v in l.split(",")] for l in out.split()])
    v = VQF(d["dt"])
    o = v.updateBatch(d["gyr"][sl].copy(), d["acc"][sl].copy(), d["mag"][sl].copy())
    eu = incl_err(u[:, :4], d["opt"][sl])
    ev = incl_err(o["quat6D"], d["opt"][sl])
    t = d["t"][sl] - d["t"][c]
    rate = np.degrees(np.linalg.norm(d["gyr"][sl], axis=1))
    accn = np.linalg.norm(d["acc"][sl], axis=1)
    print("  t    ubk   vqf  rest  |gyr|deg/s |acc|  ubk bias deg/s")
    step = max(1, int(0.25 / d["dt"]))
    for k in list(range(0, min(len(t), 30))) + list(range(30, len(t), step)):
        print("%5.2f %5.2f %5.2f %3d %8.1f %6.2f  %s" % (
            t[k], eu[k], ev[k], u[k, 4], rate[k], accn[k],
            " ".join("%+.2f" % np.degrees(b) for b in u[k, 5:8])))
    print("rms first 5 s: ubk %.2f vqf %.2f" % (
        np.sqrt(np.nanmean(eu[t < 5] ** 2)), np.sqrt(np.nanmean(ev[t < 5] ** 2))))


if __name__ == "__main__":
    main()
