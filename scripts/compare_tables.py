#!/usr/bin/env python3
"""Compare the outputs of `fgmcal offsets` + `fgmcal tables` with those of
scripts/tables_numpy.py, instrument by instrument:

    scripts/compare_tables.py FGMCAL_OUT NUMPY_OUT [--grid-s 1] [--json FILE]

- per-interval offsets (fgmcal: <out>/<sc>/<inst>/offsets/*.nc; NumPy:
  <out>/<sc>/<inst>/offsets/<sc>_<inst>_offsets_numpy.csv, plan orbits only), matched
  on the interval centre: agreement of the good/rejected flag and of the reason code,
  median / p95 / max |difference| of O1, O2 and of their sigma over the intervals good
  in both, in pT;
- the preliminary tables (step): largest |difference| of the low-range O1, O2 rows;
- the final tables (linear): both evaluated on a common grid (every --grid-s seconds
  over the span both cover), rms and max |difference| of O1, O2 in pT, row counts,
  and the jumps each table's header lists.

Prints a Markdown table; exits 1 if an instrument is missing from either output.
"""

import argparse
import glob
import json
import os
import re
import sys

import numpy as np
from cdflib import cdfepoch


def parse_utc(values):
    comps = []
    for s in values:
        m = re.match(r"(\d{4})-(\d\d)-(\d\d)T(\d\d):(\d\d):(\d\d)(?:\.(\d{1,9}))?Z?$", s.strip())
        if not m:
            raise SystemExit(f"not a UTC time: {s!r}")
        ns = int((m.group(7) or "").ljust(9, "0"))
        comps.append([int(m.group(i)) for i in range(1, 7)] +
                     [ns // 1_000_000, (ns // 1000) % 1000, ns % 1000])
    return np.atleast_1d(np.asarray(cdfepoch.compute_tt2000(comps), dtype=np.int64))


def read_table(path):
    header, rows, cols = {}, [], None
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            if line.startswith("#"):
                k, _, v = line[1:].partition(":")
                header[k.strip()] = v.strip()
            elif cols is None:
                cols = line.split(",")
            else:
                rows.append(dict(zip(cols, line.split(","))))
    low = [r for r in rows if r["range"] == "low"]
    t = parse_utc([r["valid_from_utc"] for r in low]) if low else np.zeros(0, np.int64)
    o = np.array([[float(r["O1"]), float(r["O2"])] for r in low]).reshape(-1, 2)
    return header, t, o


def tables_of(out, sc, inst):
    """{kind: [paths]}: the highest version of each table; a final table stored in
    blocks of days (`{sc}_{inst}_cal_YYYYMMDD_v*.csv`) gives one path per block."""
    found = {}
    pat = re.compile(r"_cal_(?:(\d{8})_)?v(\d+)\.(\d+)\.(\d+)\.csv$")
    for p in glob.glob(os.path.join(out, sc, inst, "cal", f"{sc}_{inst}_cal_*.csv")):
        m = pat.search(p)
        if not m:
            continue
        with open(p) as fh:
            kind = next((x.split(":", 1)[1].strip() for x in fh if x.startswith("# kind:")), None)
        key = (kind, m.group(1))
        v = tuple(int(x) for x in m.groups()[1:])
        if kind and (key not in found or v > found[key][0]):
            found[key] = (v, p)
    out_ = {}
    for (kind, _), (_, p) in sorted(found.items(), key=lambda kv: (kv[0][0], kv[0][1] or "")):
        out_.setdefault(kind, []).append(p)
    return out_


def read_tables(paths):
    """The blocks' headers and their low-range rows in time order, a row that two
    neighbouring blocks share at their edge taken once."""
    heads, ts, os_ = [], [], []
    for p in paths:
        h, t, o = read_table(p)
        heads.append(h)
        ts.append(t)
        os_.append(o)
    t = np.concatenate(ts) if ts else np.zeros(0, np.int64)
    o = np.concatenate(os_) if os_ else np.zeros((0, 2))
    k = np.argsort(t, kind="stable")
    t, o = t[k], o[k]
    keep = np.ones(len(t), bool)
    keep[1:] = ~((t[1:] == t[:-1]) & np.all(o[1:] == o[:-1], axis=1))
    return heads, t[keep], o[keep]


def eval_linear(t, o, x):
    n = np.searchsorted(t, x, "right")
    out = np.full((len(x), 2), np.nan)
    ok = n > 0
    i = np.maximum(n - 1, 0)
    j = np.minimum(n, len(t) - 1)
    f = np.zeros(len(x))
    inner = ok & (n < len(t))
    f[inner] = (x[inner] - t[i[inner]]) / (t[j[inner]] - t[i[inner]])
    v = o[i] + f[:, None] * (o[j] - o[i])
    out[ok] = v[ok]
    return out


def read_fgmcal_offsets(out, sc, inst):
    import netCDF4
    parts = []
    for p in sorted(glob.glob(os.path.join(out, sc, inst, "offsets", "*.nc"))):
        with netCDF4.Dataset(p) as d:
            d.set_auto_mask(False)
            parts.append({k: np.asarray(d.variables[k][:]) for k in
                          ("t_center", "o1", "o2", "sigma1", "sigma2", "good", "reason")})
    if not parts:
        return None
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def read_numpy_offsets(out, sc, inst):
    p = os.path.join(out, sc, inst, "offsets", f"{sc}_{inst}_offsets_numpy.csv")
    if not os.path.exists(p):
        return None
    a = np.genfromtxt(p, delimiter=",", names=True, dtype=None, encoding=None)
    a = a[a["end_orbit"] == 0]
    return {"t_center": a["t_center"].astype(np.int64), "o1": a["o1"].astype(float),
            "o2": a["o2"].astype(float), "sigma1": a["sigma1"].astype(float),
            "sigma2": a["sigma2"].astype(float), "good": a["good"].astype(bool),
            "reason": a["reason"].astype(int)}


def pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float("nan")


def compare(fg_out, np_out, sc, inst, grid_s):
    r = {"instrument": f"{sc} {inst}"}
    a, b = read_fgmcal_offsets(fg_out, sc, inst), read_numpy_offsets(np_out, sc, inst)
    if a is None or b is None:
        r["error"] = "offsets missing in " + ("fgmcal" if a is None else "NumPy") + " output"
        return r
    common, ia, ib = np.intersect1d(a["t_center"], b["t_center"], return_indices=True)
    r["intervals"] = [len(a["t_center"]), len(b["t_center"]), len(common)]
    ga, gb = a["good"][ia].astype(bool), b["good"][ib]
    r["flag_agreement"] = float(np.mean(ga == gb)) if len(common) else float("nan")
    same_reason = a["reason"][ia] == b["reason"][ib]
    r["reason_agreement"] = float(np.mean(same_reason)) if len(common) else float("nan")
    r["good"] = [int(ga.sum()), int(gb.sum())]
    both = ga & gb
    do = 1e3 * np.abs(np.r_[a["o1"][ia][both] - b["o1"][ib][both], a["o2"][ia][both] - b["o2"][ib][both]])
    ds = 1e3 * np.abs(np.r_[a["sigma1"][ia][both] - b["sigma1"][ib][both],
                            a["sigma2"][ia][both] - b["sigma2"][ib][both]])
    r["offset_diff_pT"] = {"median": pct(do, 50), "p95": pct(do, 95),
                           "max": float(do.max()) if len(do) else float("nan")}
    r["sigma_diff_pT"] = {"median": pct(ds, 50), "p95": pct(ds, 95),
                          "max": float(ds.max()) if len(ds) else float("nan")}
    ta, tb = tables_of(fg_out, sc, inst), tables_of(np_out, sc, inst)
    if "preliminary" in ta and "preliminary" in tb:
        _, t1, o1 = read_tables(ta["preliminary"])
        _, t2, o2 = read_tables(tb["preliminary"])
        if len(t1) == len(t2) and np.array_equal(t1, t2):
            r["preliminary_max_diff_pT"] = float(1e3 * np.abs(o1 - o2).max())
        else:
            r["preliminary_max_diff_pT"] = f"rows differ ({len(t1)} vs {len(t2)})"
    if "final" not in ta or "final" not in tb:
        r["error"] = "final table missing in " + ("fgmcal" if "final" not in ta else "NumPy") + " output"
        return r
    hs1, t1, o1 = read_tables(ta["final"])
    hs2, t2, o2 = read_tables(tb["final"])
    r["final_blocks"] = [len(hs1), len(hs2)]
    lo, hi = max(t1[0], t2[0]), min(t1[-1], t2[-1])
    x = np.arange(lo, hi, int(grid_s * 1e9), dtype=np.int64)
    d = 1e3 * (eval_linear(t1, o1, x) - eval_linear(t2, o2, x))
    r["final_rows"] = [len(t1), len(t2)]
    r["final_grid_points"] = len(x)
    r["final_rms_pT"] = float(np.sqrt(np.mean(d ** 2)))
    r["final_max_pT"] = float(np.abs(d).max())
    r["final_p99_pT"] = pct(np.abs(d).ravel(), 99)
    r["max_deviation_nt"] = [max((h.get("max_deviation_nt", "nan") for h in hs), key=float)
                             for hs in (hs1, hs2)]

    mp = os.path.join(np_out, sc, inst, "cal", f"{sc}_{inst}_model_numpy.npz")
    if os.path.exists(mp):
        m = np.load(mp)
        for name, (tt, oo) in (("fgmcal", (t1, o1)), ("numpy", (t2, o2))):
            v = eval_linear(tt, oo, m["t"]) - np.column_stack([m["o1"], m["o2"]])
            r[f"{name}_table_vs_numpy_model_max_pT"] = float(1e3 * np.nanmax(np.abs(v)))
        r["model_points"] = int(len(m["t"]))

    def jumps(h):
        v = h.get("jumps", "none")
        return [] if v == "none" else v.split("; ")
    j1 = sorted({j for h in hs1 for j in jumps(h)})
    j2 = sorted({j for h in hs2 for j in jumps(h)})
    r["jumps"] = [len(j1), len(j2)]
    r["jumps_identical_text"] = j1 == j2
    return r


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fgmcal_out")
    ap.add_argument("numpy_out")
    ap.add_argument("--grid-s", type=float, default=1.0)
    ap.add_argument("--json", metavar="FILE")
    a = ap.parse_args()
    insts = sorted({tuple(os.path.normpath(p).split(os.sep)[-3:-1]) for p in
                    glob.glob(os.path.join(a.fgmcal_out, "mms*", "*", "cal"))
                    + glob.glob(os.path.join(a.numpy_out, "mms*", "*", "cal"))
                    })
    if not insts:
        raise SystemExit("no instruments found")
    res = [compare(a.fgmcal_out, a.numpy_out, sc, inst, a.grid_s) for sc, inst in insts]
    print("| instrument | intervals (fgmcal / NumPy / matched) | good (fgmcal / NumPy) | flag agreement | "
          "reason agreement | \\|ΔO\\| median / p95 / max, pT | \\|Δσ\\| max, pT | "
          "preliminary max \\|Δ\\|, pT | "
          "final rows (fgmcal / NumPy) | final table Δ rms / p99 / max, pT | "
          "max \\|table − NumPy model\\| (fgmcal / NumPy table), pT | jumps (fgmcal / NumPy, same text) |")
    print("|" + "---|" * 12)
    bad = False
    for r in res:
        if "error" in r and "intervals" not in r:
            print(f"| {r['instrument']} | {r['error']} |" + " |" * 10)
            bad = True
            continue
        od, sd = r["offset_diff_pT"], r["sigma_diff_pT"]
        pre = r.get("preliminary_max_diff_pT", "–")
        pre = f"{pre:.2e}" if isinstance(pre, float) else pre
        fin = (f"{r['final_rms_pT']:.3f} / {r['final_p99_pT']:.3f} / {r['final_max_pT']:.3f}"
               if "final_rms_pT" in r else r.get("error", "–"))
        rows = f"{r['final_rows'][0]} / {r['final_rows'][1]}" if "final_rows" in r else "–"
        mv = (f"{r['fgmcal_table_vs_numpy_model_max_pT']:.3f} / {r['numpy_table_vs_numpy_model_max_pT']:.3f}"
              if "model_points" in r else "–")
        jm = (f"{r['jumps'][0]} / {r['jumps'][1]}, {'yes' if r['jumps_identical_text'] else 'no'}"
              if "jumps" in r else "–")
        print(f"| {r['instrument']} | {' / '.join(map(str, r['intervals']))} | "
              f"{r['good'][0]} / {r['good'][1]} | {100 * r['flag_agreement']:.2f} % | "
              f"{100 * r['reason_agreement']:.2f} % | "
              f"{od['median']:.2e} / {od['p95']:.2e} / {od['max']:.2e} | "
              f"{sd['max']:.2e} | {pre} | {rows} | {fin} | {mv} | {jm} |")
        bad |= "error" in r
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(res, fh, indent=1)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
