"""BROAD trials cut to start `AT` s into their first motion phase (default 5), at the
original rate, in the IMU CSV layout (not run by tests): `ubk eval fusion --dir OUT` then
scores whole takes that start cold in motion, with no rest to measure the gyro bias from.

    python3 make_cut.py ../../../shared/data/broad /tmp/cs/data/cut [AT]
"""

import pathlib
import sys

import numpy as np

from make_data import COLS, load, write


def main():
    src = pathlib.Path(sys.argv[1])
    dst = pathlib.Path(sys.argv[2])
    at = float(sys.argv[3]) if len(sys.argv) > 3 else 5.0
    dst.mkdir(parents=True, exist_ok=True)
    for p in sorted(src.glob("*.csv.gz")):
        d = load(p)
        first = int(np.argmax(d["movement"] > 0.5))
        c = int(np.searchsorted(d["t_s"], d["t_s"][first] + at))
        out = {k: d[k][c:] for k in COLS}
        out["t_s"] = out["t_s"] - out["t_s"][0]
        write(dst / p.name, out)
        print(p.name, flush=True)


if __name__ == "__main__":
    main()
