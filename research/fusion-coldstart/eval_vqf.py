"""VQF (the `vqf` PyPI package, default parameters, online) on the same data and with the same
metric as `ubk eval fusion` (not run by tests): whole trials, and cold starts in motion
(`--cold-start-at`: seconds into each trial's first motion phase; the first 5 s scored).

    python3 eval_vqf.py DIR [AT_SECS,...]      # DIR: BROAD or make_data.py output
Prints one line per trial and the means, then a JSON line.
"""

import gzip
import json
import pathlib
import sys

import numpy as np
from vqf import VQF

SCORED_SECS = 5.0


def load(path):
    d = np.genfromtxt(gzip.open(path, "rt"), delimiter=",", names=True)
    t = d["t_s"]
    col = lambda *n: np.ascontiguousarray(np.column_stack([d[c] for c in n]), dtype=float)
    return {
        "t": t,
        "gyr": col("gyr_x", "gyr_y", "gyr_z"),
        "acc": col("acc_x", "acc_y", "acc_z"),
        "mag": col("mag_x", "mag_y", "mag_z"),
        "opt": col("opt_w", "opt_x", "opt_y", "opt_z"),
        "moving": d["movement"] > 0.5,
        "dt": (t[-1] - t[0]) / (len(t) - 1),
    }


def qmul(a, b):
    w1, x1, y1, z1 = a.T
    w2, x2, y2, z2 = b.T
    return np.column_stack([
        w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
        w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
        w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
    ])


def errors(est, truth, mask):
    """BROAD's RMS total / heading / inclination errors (degrees) over `mask` samples."""
    n = lambda q: q / np.linalg.norm(q, axis=1, keepdims=True)
    t = n(truth)
    e = n(qmul(n(est), t * np.array([1, -1, -1, -1])))
    ok = mask & np.all(np.isfinite(truth), axis=1)
    e = e[ok]
    tot = 2 * np.arccos(np.clip(np.abs(e[:, 0]), 0, 1))
    head = 2 * np.arctan2(np.abs(e[:, 3]), np.abs(e[:, 0]))
    inc = 2 * np.arccos(np.clip(np.sqrt(e[:, 0] ** 2 + e[:, 3] ** 2), 0, 1))
    rms = lambda x: float(np.degrees(np.sqrt(np.mean(x * x))))
    return rms(tot), rms(head), rms(inc)


def run_vqf(d, start=0):
    v = VQF(d["dt"])
    out = v.updateBatch(d["gyr"][start:].copy(), d["acc"][start:].copy(), d["mag"][start:].copy())
    return out["quat9D"], out["quat6D"]


def main():
    folder = pathlib.Path(sys.argv[1])
    cuts = [float(s) for s in (sys.argv[2] if len(sys.argv) > 2 else "5,10").split(",")]
    rows = []
    for p in sorted(folder.glob("*.csv.gz")):
        d = load(p)
        q9, q6 = run_vqf(d)
        tot9, _, inc9 = errors(q9, d["opt"], d["moving"])
        _, _, inc6 = errors(q6, d["opt"], d["moving"])
        first = int(np.argmax(d["moving"]))
        cold = []
        for at in cuts:
            c = int(np.searchsorted(d["t"], d["t"][first] + at))
            c9, c6 = run_vqf(d, c)
            win = d["t"][c:] < d["t"][c] + SCORED_SECS
            m = d["moving"][c:] & win
            ct9, _, _ = errors(c9, d["opt"][c:], m)
            _, _, ci6 = errors(c6, d["opt"][c:], m)
            cold.append((ct9, ci6))
        cold = np.mean(cold, axis=0)
        row = {"trial": p.name[:-7], "total_deg_9d": tot9, "inclination_deg_9d": inc9,
               "inclination_deg_6d": inc6, "cold_start_total_deg_9d": float(cold[0]),
               "cold_start_inclination_deg_6d": float(cold[1])}
        rows.append(row)
        print("%-48s %6.2f %6.2f %6.2f  cold %6.2f %6.2f" % (
            row["trial"], tot9, inc9, inc6, cold[0], cold[1]), flush=True)
    mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0] if k != "trial"}
    print("%-48s %6.2f %6.2f %6.2f  cold %6.2f %6.2f" % (
        "mean", mean["total_deg_9d"], mean["inclination_deg_9d"], mean["inclination_deg_6d"],
        mean["cold_start_total_deg_9d"], mean["cold_start_inclination_deg_6d"]))
    print(json.dumps({"mean": mean, "cold_start_at_secs": cuts, "per_trial": rows}))


if __name__ == "__main__":
    main()
