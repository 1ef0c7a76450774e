"""Cold start in motion, 9D traced (not run by tests): ubk's and VQF's heading and
inclination errors every 0.25 s after a start `AT` s into the first motion phase of a trial,
with ubk's "field disturbed" flag and the magnetometer's own heading (the reading rotated
into the world by the optical reference: constant where the field is the earth's).

    python3 trace9.py TRIAL.csv.gz AT [SECS [STEP_SECS]]
Needs trace/ built into /tmp/hd/trace-target (CARGO_TARGET_DIR); the magnetometer lag and
gyro scale are those `ubk eval fusion` estimates on BROAD.
"""

import subprocess
import sys

import numpy as np
from vqf import VQF

from eval_vqf import load, qmul

TRACE = "/tmp/hd/trace-target/release/fusion-trace"
MAG_LAG_SECS = "0.01059"
GYRO_SCALE = "-0.000463,0.001685,0.003390"


def err(est, truth):
    """Heading and inclination error (degrees) of each sample."""
    n = lambda q: q / np.linalg.norm(q, axis=1, keepdims=True)
    e = n(qmul(n(est), n(truth) * np.array([1, -1, -1, -1])))
    head = np.degrees(2 * np.arctan2(e[:, 3], np.abs(e[:, 0])) * np.sign(e[:, 0] + 1e-30))
    inc = np.degrees(2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0, 1)))
    return head, inc


def rotate(q, v):
    w = q[:, :1]
    u = q[:, 1:]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def main():
    d = load(sys.argv[1])
    at = float(sys.argv[2])
    secs = float(sys.argv[3]) if len(sys.argv) > 3 else 8.0
    first = int(np.argmax(d["moving"]))
    c = int(np.searchsorted(d["t"], d["t"][first] + at))
    e = int(np.searchsorted(d["t"], d["t"][c] + secs))
    sl = slice(c, e)
    m = np.column_stack([d["t"][sl], d["gyr"][sl], d["acc"][sl], d["mag"][sl]])
    np.savetxt("/tmp/hd/trace_in.csv", m, delimiter=",",
               header="t,gx,gy,gz,ax,ay,az,mx,my,mz", comments="")
    out = subprocess.run([TRACE, "/tmp/hd/trace_in.csv", MAG_LAG_SECS, GYRO_SCALE], check=True,
                         capture_output=True, text=True).stdout
    u = np.array([[float(v) for v in l.split(",")] for l in out.split()])
    v = VQF(d["dt"])
    o = v.updateBatch(d["gyr"][sl].copy(), d["acc"][sl].copy(), d["mag"][sl].copy())
    opt = d["opt"][sl]
    hu, iu = err(u[:, 8:12], opt)
    hv, iv = err(o["quat9D"], opt)
    mw = rotate(opt / np.linalg.norm(opt, axis=1, keepdims=True), d["mag"][sl])
    mag_head = np.degrees(np.arctan2(mw[:, 0], mw[:, 1]))
    mag_dip = np.degrees(np.arctan2(-mw[:, 2], np.hypot(mw[:, 0], mw[:, 1])))
    mag_norm = np.linalg.norm(d["mag"][sl], axis=1)
    t = d["t"][sl] - d["t"][c]
    print("  t   head ubk  vqf   inc ubk  vqf  dist  mag head  dip  norm  |gyr|deg/s")
    step = max(1, int((float(sys.argv[4]) if len(sys.argv) > 4 else 0.25) / d["dt"]))
    for k in list(range(0, min(len(t), 20, step), 2)) + list(range(step, len(t), step)):
        print("%5.2f %8.2f %6.2f %7.2f %5.2f %4d %8.1f %5.1f %5.1f %8.1f" % (
            t[k], hu[k], hv[k], iu[k], iv[k], u[k, 12], mag_head[k], mag_dip[k], mag_norm[k],
            np.degrees(np.linalg.norm(d["gyr"][c + k]))))
    w = t < 5
    rms = lambda x: np.sqrt(np.nanmean(x[w] ** 2))
    print("rms first 5 s: heading ubk %.2f vqf %.2f, inclination ubk %.2f vqf %.2f; "
          "ubk disturbed %.0f %% of it" % (rms(hu), rms(hv), rms(iu), rms(iv),
                                          100 * np.mean(u[w, 12])))


if __name__ == "__main__":
    main()
