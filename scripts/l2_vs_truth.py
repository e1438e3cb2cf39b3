#!/usr/bin/env python3
"""L2 DMPA minus the simulator's truth, per day and per hour, for output trees side by side.

Usage: l2_vs_truth.py TRUTH_DIR SC DAY[,DAY...] OUT [OUT...]

TRUTH_DIR holds <sc>_<inst>_truth_<YYYYMMDD>.nc (e.g. testdata/sim1x/truth/mms1/afg).
Only samples in low range, outside active periods and without flags count. Prints
rms per spin-plane component and p99 of |error| per day, and the rms per UTC hour.
"""
import glob
import sys

import netCDF4
import numpy as np


def load(path, names):
    d = netCDF4.Dataset(path)
    d.set_auto_mask(False)
    return [d[n][:] for n in names]


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    truth_dir, sc, days, outs = sys.argv[1], sys.argv[2], sys.argv[3].split(","), sys.argv[4:]
    for day in days:
        (tf,) = glob.glob(f"{truth_dir}/*_truth_{day}.nc")
        te, tb, tr, ta = load(tf, ["epoch", "b_dmpa", "range", "active"])
        for out in outs:
            files = glob.glob(f"{out}/{sc}/fgm/srvy/l2/{day[:4]}/{day[4:6]}/{sc}_fgm_srvy_l2_{day}_v*.nc")
            if not files:
                print(f"{day} {out}: no L2 file")
                continue
            ep, b, fl = load(
                sorted(files)[-1],
                ["Epoch", f"{sc}_fgm_b_dmpa_srvy_l2", f"{sc}_fgm_flag_srvy_l2"],
            )
            k = np.minimum(np.searchsorted(te, ep), len(te) - 1)
            ok = (te[k] == ep) & (fl == 0) & (tr[k] == 0) & (ta[k] == 0)
            d = b[ok, :2].astype(np.float64) - tb[k[ok], :2]
            rms = np.sqrt(np.mean(d**2, axis=0)) * 1e3
            p99 = np.percentile(np.abs(d), 99) * 1e3
            print(f"{day} {out}: {ok.sum()} samples, rms {rms[0]:.1f} / {rms[1]:.1f} pT, p99 |error| {p99:.1f} pT")
            hour = (ep[ok] - ep[0]) // 3_600_000_000_000
            cells = []
            for h in range(24):
                m = hour == h
                cells.append(f"{np.sqrt(np.mean(d[m] ** 2)) * 1e3:4.0f}" if m.sum() > 100 else "   -")
            print("  rms per hour (pT):", " ".join(cells))


if __name__ == "__main__":
    main()
