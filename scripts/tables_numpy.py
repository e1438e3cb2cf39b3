#!/usr/bin/env python3
"""The tables chain of fgmcal (`fgmcal offsets` + `fgmcal tables`) written independently
in NumPy/SciPy, as the baseline the issue-16 speed goal is measured against.

    scripts/tables_numpy.py L1_ROOT OUT_DIR [--spacecraft mms1,...] [--instruments afg,dfg]
                            [--reader h5py|netcdf4] [--profile FILE]

For every instrument of the archive (L1 contract, /work/shared/contract/L1.md):

1. reads every daily L1 file once (h5py by default: it was the faster reader here);
2. plans the orbits: perigees from |pos_gse| (local minimum within +-6 h, re-centred
   parabola over +-300 s), numbered from the default anchor (docs/offsets.md §10);
3. per orbit, calibrates with the prior, cuts ~15-min intervals of whole spins and
   estimates the two spin-plane offsets of every interval: cubic B-spline nuisance in
   spin phase (banded Gram, scipy.linalg.cholesky_banded), Gauss-Newton on |B_perp|
   from the algebraic start, sigma from the power-law background of the side bands,
   the rejection rules of docs/offsets.md §7 and §9. All intervals of an orbit are
   solved together: one sparse basis matrix, one block-banded factorisation, vector
   state for the iteration;
4. the preliminary, orbit-constant table (mean of the good ROI offsets, else the
   previous orbit's value);
5. the temperature model of docs/temperature-model.md: smoothed T_S and dT_S/dt,
   eclipse stretches, penalised fits of the adiabatic branch (1 degC knots) and of the
   eclipse difference (adaptive bins of >= 15 points) with the switch-transient terms,
   per-orbit levels, jump tests at orbit boundaries and at candidate times (spin-period
   steps, residual steps), 7-orbit windows blended in time, seams at eclipse edges;
6. the final table: the model at every low-range sample, compressed into connected
   linear segments within 10 pT (feasible-polygon greedy), checked at every sample.

Writes, under OUT_DIR/<sc>/<inst>/: offsets/<sc>_<inst>_offsets_numpy.csv (one row per
interval), cal/<sc>_<inst>_cal_v1.1.0.csv (preliminary) and cal/<sc>_<inst>_cal_v1.2.0.csv
(final), in the table format of the output contract (§4).

Single process, single thread (NumPy's own vectorisation only). Deliberate differences
from fgmcal are listed in docs/bench.md.
"""

import os

# One thread: the script is single-process and single-threaded by design, and BLAS
# threads only slowed its many small solves (measured: the temperature-model fit took
# 3x the CPU time with OpenBLAS's default threads on this 2-core machine).
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import datetime  # noqa: E402
import functools  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import re  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

import numpy as np  # noqa: E402
import scipy.fft  # noqa: E402
import scipy.linalg  # noqa: E402
import scipy.sparse  # noqa: E402
from cdflib import cdfepoch  # noqa: E402

NS = 1_000_000_000
DAY_NS = 86_400 * NS
B123_FILL = -1e31
EARTH_RADIUS_KM = 6371.2

# Defaults of fgmcal's Config (fgmcal config --print-defaults).
CFG = dict(
    orbit=dict(candidate_half_window_s=21600.0, refine_half_width_s=300.0,
               min_fit_samples=5, roi_min_re=9.0, max_interp_gap_s=1800.0),
    anchor=dict(tt2000_ns=520_668_488_184_000_000, number=479),
    intervals=dict(target_duration_s=900.0, min_duration_fraction=0.5, min_spins=3,
                   gap_tolerance=1.5, max_invalid_fraction=0.01, required_range=0,
                   spin_period_min_s=15.0, spin_period_max_s=25.0,
                   spin_period_tolerance_s=0.1),
    estimator=dict(tolerance_nt=1e-6, max_iterations=30, min_spins=3, min_bperp_nt=1.0,
                   max_invalid_fraction=0.05, max_gap_factor=1.5, sigma_threshold_nt=0.02,
                   psd_band_inner=1.08, psd_band_outer=1.8, min_psd_bins=4.0),
    thermal=dict(dtdt_window_s=600.0, temp_window_s=3600.0, dtdt_threshold=-0.0005,
                 min_stretch_s=600.0, min_points=5, max_gap_s=900.0),
    tempmodel=dict(block_orbits=7, block_stride=1, a_bin_width=1.0, a_penalty=1.0,
                   e_min_per_bin=15, e_min_points=4, e_penalty=1.0, clip_nsigma=5.0,
                   clip_iterations=3, min_window_points=20, jump_min_nt=0.05,
                   jump_nsigma=5.0, fit_drift=True,
                   recovery_knots_s=[0.0, 900.0, 1800.0, 3600.0, 5400.0, 7200.0, 10800.0,
                                     14400.0, 21600.0, 32400.0],
                   recovery_penalty=1.0,
                   onset_knots_s=[0.0, 600.0, 1200.0, 1800.0, 2700.0, 3600.0, 5400.0, 7200.0],
                   onset_penalty=1.0, candidate_before_s=3600.0, candidate_after_s=900.0,
                   spin_step_half=30, spin_step_min_rel=1e-4, seam_ramp_s=600.0,
                   residual_steps=True),
    compress=dict(tolerance_nt=0.010, margin=1e-6),
    prelim=dict(min_intervals=5),
)

AUX_MARGIN_NS = 600 * NS

REASONS = {1: "data_gap", 2: "range_change", 3: "wrong_range", 4: "too_many_invalid",
           5: "spin_period_off_nominal", 6: "too_short", 7: "too_few_spins",
           8: "weak_spin_plane_field", 9: "not_converged", 10: "degenerate_geometry",
           11: "insufficient_spectrum", 12: "sigma_too_large", 13: "no_temperature",
           14: "no_calibration"}


def log(msg):
    print(msg, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- time

def day_start_tt2000(date):
    y, m, d = date
    return int(cdfepoch.compute_tt2000([y, m, d, 0, 0, 0, 0, 0, 0]))


def format_utc(times):
    """ISO 8601 with nanoseconds, as the table contract writes valid_from_utc."""
    times = np.atleast_1d(np.asarray(times, dtype=np.int64))
    b = np.asarray(cdfepoch.breakdown_tt2000(times)).reshape(-1, 9)
    return ["%04d-%02d-%02dT%02d:%02d:%02d.%03d%03d%03dZ" % tuple(int(v) for v in r) for r in b]


def parse_utc(s):
    m = re.match(r"(\d{4})-(\d\d)-(\d\d)(?:T(\d\d):(\d\d):(\d\d)(?:\.(\d{1,9}))?)?Z?$", s.strip())
    if not m:
        raise ValueError(f"not a UTC time: {s!r}")
    y, mo, d = (int(m.group(i)) for i in (1, 2, 3))
    h, mi, sec = (int(m.group(i) or 0) for i in (4, 5, 6))
    frac = (m.group(7) or "").ljust(9, "0")
    ns = int(frac) if frac else 0
    return int(cdfepoch.compute_tt2000([y, mo, d, h, mi, sec, ns // 1_000_000,
                                        (ns // 1000) % 1000, ns % 1000]))


def round_half_away(x):
    return math.floor(x + 0.5) if x >= 0 else -math.floor(-x + 0.5)


# -------------------------------------------------------------------------- archive

L1_RE = re.compile(r"^(mms[1-4])_(afg|dfg)_srvy_l1_(\d{4})(\d\d)(\d\d)_v(\d+)\.(\d+)\.(\d+)\.nc$")
PRIOR_RE = re.compile(r"^(mms[1-4])_(afg|dfg)_prior_cal_v(\d+)\.(\d+)\.(\d+)\.csv$")


def scan_archive(root):
    """{(sc, inst): {date: path}} (highest version per day) and {(sc, inst): prior path}."""
    days, priors = defaultdict(dict), {}
    best = {}
    for dirpath, _, files in os.walk(root):
        for f in files:
            m = L1_RE.match(f)
            if m:
                sc, inst = m.group(1), m.group(2)
                date = tuple(int(m.group(i)) for i in (3, 4, 5))
                ver = tuple(int(m.group(i)) for i in (6, 7, 8))
                key = (sc, inst, date)
                if key not in best or ver > best[key][0]:
                    best[key] = (ver, os.path.join(dirpath, f))
                continue
            m = PRIOR_RE.match(f)
            if m:
                key = (m.group(1), m.group(2))
                ver = tuple(int(m.group(i)) for i in (3, 4, 5))
                if key not in priors or ver > priors[key][0]:
                    priors[key] = (ver, os.path.join(dirpath, f))
    for (sc, inst, date), (_, path) in best.items():
        days[(sc, inst)][date] = path
    return {k: dict(sorted(v.items())) for k, v in days.items()}, \
        {k: v[1] for k, v in priors.items()}


PARAM_COLS = ["G1", "G2", "G3", "dTheta1", "dTheta2", "dPhi1", "dPhi2", "U3a", "U3b",
              "O1", "O2", "O3"]


def read_prior(path):
    """{'low'|'high': (valid_from ns array, params array (n, 12))}, header lines."""
    header, rows = [], {"low": [], "high": []}
    cols = None
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            if line.startswith("#"):
                k, _, v = line[1:].partition(":")
                header.append((k.strip(), v.strip()))
                continue
            if cols is None:
                cols = line.split(",")
                continue
            f = dict(zip(cols, line.split(",")))
            rows[f["range"]].append((parse_utc(f["valid_from_utc"]),
                                     [float(f[c]) for c in PARAM_COLS]))
    out = {}
    for r, v in rows.items():
        v.sort(key=lambda x: x[0])
        out[r] = (np.array([x[0] for x in v], dtype=np.int64),
                  np.array([x[1] for x in v], dtype=float).reshape(-1, 12))
    return out, header


def sensor_matrix(p):
    """M of the contract's sensor model for one parameter row (12 values)."""
    g1, g2, g3, dt1, dt2, dp1, dp2, a, b = p[:9]

    def row(g, th, ph):
        th, ph = math.radians(th), math.radians(ph)
        return [g * math.sin(th) * math.cos(ph), g * math.sin(th) * math.sin(ph), g * math.cos(th)]

    c = math.sqrt(max(1.0 - a * a - b * b, 0.0))
    return np.array([row(g1, 90.0 - dt1, dp1), row(g2, 90.0 - dt2, 90.0 + dp2),
                     [g3 * a, g3 * b, g3 * c]])


# ----------------------------------------------------------------------------- L1 read

L1_VARS = ["epoch", "b_123", "range", "hk_epoch", "temp_sensor", "sun_epoch",
           "state_epoch", "pos_gse"]


def read_day(path, reader):
    if reader == "h5py":
        import h5py
        with h5py.File(path, "r") as f:
            return {n: f[n][()] for n in L1_VARS}
    import netCDF4
    with netCDF4.Dataset(path) as f:
        f.set_auto_maskandscale(False)
        return {n: f.variables[n][:] for n in L1_VARS}


class Archive1:
    """One instrument's archive in memory: samples concatenated, aux series merged as
    fgmcal's AuxFilter takes them (a day's own samples, and its 10-min margins only
    where the neighbouring day has no file)."""

    def __init__(self, days, reader):
        dates = list(days)
        starts = {d: day_start_tt2000(d) for d in dates}
        have = set(dates)
        ep, b, rg = [], [], []
        aux = {"hk": ([], []), "sun": ([], []), "state": ([], [])}
        for d in dates:
            x = read_day(days[d], reader)
            y, m, dd = d
            nd = datetime.date(y, m, dd) + datetime.timedelta(days=1)
            pd = datetime.date(y, m, dd) - datetime.timedelta(days=1)
            own0, own1 = starts[d], day_start_tt2000((nd.year, nd.month, nd.day))
            prev_has = (pd.year, pd.month, pd.day) in have
            next_has = (nd.year, nd.month, nd.day) in have

            def keep(t):
                k = (t >= own0) & (t < own1)
                if not prev_has:
                    k |= (t < own0) & (t >= own0 - AUX_MARGIN_NS)
                if not next_has:
                    k |= (t >= own1) & (t < own1 + AUX_MARGIN_NS)
                return k

            ep.append(x["epoch"].astype(np.int64))
            b.append(x["b_123"])
            rg.append(x["range"].astype(np.uint8))
            for name, tv, vv in (("hk", "hk_epoch", "temp_sensor"), ("sun", "sun_epoch", None),
                                 ("state", "state_epoch", "pos_gse")):
                t = x[tv].astype(np.int64)
                k = keep(t)
                aux[name][0].append(t[k])
                if vv is not None:
                    aux[name][1].append(x[vv][k])
        self.epoch = np.concatenate(ep)
        self.b_123 = np.concatenate(b)
        self.range = np.concatenate(rg)
        if np.any(np.diff(self.epoch) <= 0):
            raise SystemExit("epoch not strictly increasing across the archive")

        def merge(name):
            t = np.concatenate(aux[name][0])
            o = np.argsort(t, kind="stable")
            t = t[o]
            u = np.r_[True, t[1:] != t[:-1]]
            v = np.concatenate(aux[name][1])[o][u] if aux[name][1] else None
            return t[u], v

        self.hk_t, hk_v = merge("hk")
        self.hk_v = hk_v.astype(np.float32)
        self.sun_t, _ = merge("sun")
        self.state_t, self.pos = merge("state")
        self.first_day_start = starts[dates[0]]

    def span(self, t0, t1):
        """Sample slice [t0, t1) and aux slices [t0 - 10 min, t1 + 10 min)."""
        i0, i1 = np.searchsorted(self.epoch, [t0, t1])
        lo, hi = t0 - AUX_MARGIN_NS, t1 + AUX_MARGIN_NS

        def cut(t):
            return slice(*np.searchsorted(t, [lo, hi]))
        return slice(i0, i1), cut(self.hk_t), cut(self.sun_t), cut(self.state_t)


# ------------------------------------------------------------------------------ orbit

def clean_states(t, pos):
    ok = np.all(np.isfinite(pos), axis=1)
    t, pos = t[ok], pos[ok]
    o = np.argsort(t, kind="stable")
    t, pos = t[o], pos[o]
    u = np.r_[True, t[1:] != t[:-1]]
    t, pos = t[u], pos[u]
    return t, np.sqrt(np.einsum("ij,ij->i", pos, pos))


def parabola_vertex(tau, r, scale):
    x = tau / scale
    y = r - r.mean()
    p = np.vander(x, 5, increasing=True)
    s = p.sum(axis=0)
    bb = (p[:, :3] * y[:, None]).sum(axis=0)
    a = np.array([[s[0], s[1], s[2]], [s[1], s[2], s[3]], [s[2], s[3], s[4]]])
    try:
        c = np.linalg.solve(a, bb)
    except np.linalg.LinAlgError:
        return None
    if not c[2] > 0:
        return None
    return -c[1] / (2 * c[2]) * scale, r.mean() + c[0] - c[1] ** 2 / (4 * c[2])


def find_perigees(t, pos, cfg):
    t, r = clean_states(t, pos)
    n = len(t)
    if n < cfg["min_fit_samples"]:
        raise SystemExit(f"orbit planning: only {n} usable state vectors")
    hw = int(cfg["candidate_half_window_s"] * NS)
    fw = cfg["refine_half_width_s"]
    lo = np.searchsorted(t, t - hw, side="left")
    hi = np.searchsorted(t, t + hw, side="right")
    idx = np.arange(n)
    local = np.zeros(n, bool)
    local[1:-1] = (r[1:-1] <= r[:-2]) & (r[1:-1] <= r[2:])
    cand = idx[local & (idx != lo) & (idx + 1 != hi)]
    out = []
    for i in cand:
        w = r[lo[i]:hi[i]]
        k = np.arange(lo[i], hi[i])
        if not np.all((w > r[i]) | ((w == r[i]) & (k >= i))):
            continue
        if t[0] > t[i] - hw // 4 or t[-1] < t[i] + hw // 4:
            continue
        p = refine_perigee(t, r, i, fw, cfg["min_fit_samples"])
        if p is not None and (not out or (p - out[-1]) > cfg["candidate_half_window_s"] * NS):
            out.append(p)
    return out


def refine_perigee(t, r, i, half, min_samples):
    t_ref = int(t[i])
    centre = 0.0
    for _ in range(8):
        lo_t = t_ref + int((centre - half) * NS)
        hi_t = t_ref + int((centre + half) * NS)
        a = np.searchsorted(t, lo_t, "left")
        b = np.searchsorted(t, hi_t, "right")
        if b - a < min_samples:
            return None
        c_t = t_ref + int(centre * NS)
        if t[a] >= c_t or t[b - 1] <= c_t:
            return None
        tau = (t[a:b] - c_t).astype(float) / NS
        v = parabola_vertex(tau, r[a:b], half)
        if v is None or abs(v[0]) > half:
            return None
        centre += v[0]
        if abs(v[0]) < 1e-3:
            break
    return t_ref + int(round_half_away(centre * NS))


def number_orbits(p, anchor):
    p = sorted(set(p))
    if len(p) < 2:
        return None
    sp = np.diff(np.array(p, dtype=np.int64)).astype(float)

    def local(k):
        v = sorted(sp[j] for j in range(max(k - 3, 0), min(k + 4, len(sp))) if j != k)
        if not v:
            return sp[k]
        return min(v[(len(v) - 1) // 2], sp[k])

    count = [0] * len(p)
    steps = [1] * len(sp)
    for k in range(len(sp)):
        lk = local(k)
        s = max(round_half_away(sp[k] / lk), 1) if sp[k] > 1.5 * lk else 1
        steps[k] = s
        count[k + 1] = count[k] + s
    dist = [abs(x - anchor["tt2000_ns"]) for x in p]
    ka = int(np.argmin(dist))
    half = 0.5 * (local(ka) if ka < len(sp) else local(ka - 1))
    if dist[ka] > half:
        return None
    base = anchor["number"] - count[ka]
    return [(base + count[k], p[k], p[k + 1]) for k in range(len(sp)) if steps[k] == 1]


def plan_orbits(arc, cfg):
    per = find_perigees(arc.state_t, arc.pos, cfg["orbit"])
    orbits = number_orbits(per, cfg["anchor"])
    notes = []
    if orbits is None and len(per) >= 2:
        period = (per[-1] - per[0]) / (len(per) - 1)
        k = round_half_away((per[0] - cfg["anchor"]["tt2000_ns"]) / period)
        notes.append("anchor outside the archive: numbered with the mean period %.1f h"
                     % (period / 3.6e12))
        orbits = number_orbits(per, dict(tt2000_ns=per[0], number=cfg["anchor"]["number"] + k))
    if not orbits:
        raise SystemExit("orbit planning: no orbit between two perigees")
    return orbits, notes


def radius_at(t_state, r_km, times, max_gap_ns):
    """r in Earth radii at `times` (linear between states, NaN across long gaps)."""
    k = np.searchsorted(t_state, times, side="right")
    out = np.full(len(times), np.nan)
    n = len(t_state)
    exact = (k > 0) & (t_state[np.maximum(k - 1, 0)] == times)
    out[exact] = r_km[k[exact] - 1] / EARTH_RADIUS_KM
    inner = (k > 0) & (k < n) & ~exact
    ki = k[inner]
    ta, tb = t_state[ki - 1], t_state[ki]
    ok = (tb - ta) <= max_gap_ns
    w = (times[inner] - ta).astype(float) / (tb - ta).astype(float)
    v = (r_km[ki - 1] * (1 - w) + r_km[ki] * w) / EARTH_RADIUS_KM
    out[np.flatnonzero(inner)[ok]] = v[ok]
    return out


# ---------------------------------------------------------------------------- thermal

def local_fit(t, y, half_ns, min_points, degree, zone_edges=None, chunk=256):
    """Local polynomial regression (uniform kernel, degree 1 or 2) at every sample;
    with zone_edges a window never crosses an edge. Returns (level, slope per s).

    The window sums of u^k and u^k v (u = (t_j - t_i)/half, v = y_j - y_i) come from
    cumulative sums, taken per chunk of rows about a local origin so that the
    binomial expansion keeps full precision."""
    n = len(t)
    lev = np.full(n, np.nan)
    slo = np.full(n, np.nan)
    if n == 0:
        return lev, slo
    t = t.astype(np.int64)
    lo = np.searchsorted(t, t - half_ns, "left")
    hi = np.searchsorted(t, t + half_ns, "right")
    if zone_edges is not None and len(zone_edges):
        z = np.searchsorted(zone_edges, t, "right")
        zs = np.searchsorted(z, np.arange(z.max() + 1), "left")
        ze = np.searchsorted(z, np.arange(z.max() + 1), "right")
        lo = np.maximum(lo, zs[z])
        hi = np.minimum(hi, ze[z])
    scale = float(max(half_ns, 1))
    per_s = 1e9 / scale
    need = max(min_points, degree + 1)
    kmax = 2 * degree
    binom = [[math.comb(k, a) for a in range(k + 1)] for k in range(kmax + 1)]
    for c0 in range(0, n, chunk):
        c1 = min(c0 + chunk, n)
        a0, b0 = int(lo[c0:c1].min()), int(hi[c0:c1].max())
        ref = (c0 + c1) // 2
        U = (t[a0:b0] - t[ref]).astype(float) / scale
        Y = y[a0:b0] - y[ref]
        pw = [np.ones_like(U)]
        for _ in range(kmax):
            pw.append(pw[-1] * U)
        C = [np.r_[0.0, np.cumsum(p)] for p in pw]
        D = [np.r_[0.0, np.cumsum(p * Y)] for p in pw[:degree + 1]]
        L, H = lo[c0:c1] - a0, hi[c0:c1] - a0
        S = [c[H] - c[L] for c in C]
        R = [d[H] - d[L] for d in D]
        Ui = U[c0 - a0:c1 - a0]
        yi = Y[c0 - a0:c1 - a0]
        mU = [np.ones_like(Ui)]
        for _ in range(kmax):
            mU.append(mU[-1] * -Ui)
        s = [sum(binom[k][q] * S[q] * mU[k - q] for q in range(k + 1)) for k in range(kmax + 1)]
        r = [sum(binom[k][q] * (R[q] - yi * S[q]) * mU[k - q] for q in range(k + 1))
             for k in range(degree + 1)]
        ok = (H - L) >= need
        ii = np.arange(c0, c1)
        y0 = y[c0:c1]
        s0 = (H - L).astype(float)
        if degree == 2:
            def det3(a, b, c, d, e, f, g, h, k):
                return a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g)
            d = det3(s0, s[1], s[2], s[1], s[2], s[3], s[2], s[3], s[4])
            d0 = det3(r[0], s[1], s[2], r[1], s[2], s[3], r[2], s[3], s[4])
            d1 = det3(s0, r[0], s[2], s[1], r[1], s[3], s[2], r[2], s[4])
            good = ok & (np.abs(d) > 1e-12 * s0 ** 3) & np.isfinite(d)
            with np.errstate(all="ignore"):
                lev[ii[good]] = (y0 + d0 / d)[good]
                slo[ii[good]] = (d1 / d * per_s)[good]
            rest = ok & ~good
        else:
            rest = ok
        det = s0 * s[2] - s[1] * s[1]
        flat = rest & ((det <= 1e-12 * s0 * s0) | ~np.isfinite(det))
        lin = rest & ~flat
        with np.errstate(all="ignore"):
            lev[ii[flat]] = (y0 + r[0] / s0)[flat]
            slo[ii[lin]] = ((s0 * r[1] - s[1] * r[0]) / det * per_s)[lin]
            lev[ii[lin]] = (y0 + (s[2] * r[0] - s[1] * r[1]) / det)[lin]
    return lev, slo


class Smoothed:
    """Smoothed T_S and dT_S/dt at the housekeeping times, and the eclipse stretches."""

    def __init__(self, hk_t, temp, cfg):
        ok = np.isfinite(temp)
        self.t = hk_t[ok].astype(np.int64)
        y = temp[ok].astype(np.float64)
        self.max_gap = int(cfg["max_gap_s"] * NS)

        def half(w):
            return int(w * 0.5 * NS)
        _, self.dtdt = local_fit(self.t, y, half(cfg["dtdt_window_s"]), cfg["min_points"], 1)
        self.stretches = self.find_stretches(cfg["dtdt_threshold"], cfg["min_stretch_s"])
        edges = np.sort(self.stretches.ravel())
        self.t_s, _ = local_fit(self.t, y, half(cfg["temp_window_s"]), 3, 2, zone_edges=edges)

    def find_stretches(self, thr, min_len_s):
        t, n = self.t, len(self.t)
        min_len = int(max(min_len_s, 0.0) * NS)
        below = self.dtdt < thr
        if n == 0 or not below.any():
            return np.zeros((0, 2), np.int64)
        gap_ok = np.diff(t) <= self.max_gap
        # A run continues from i to i+1 when both are below and the gap is short.
        cont = below[:-1] & below[1:] & gap_ok
        starts = np.flatnonzero(below & ~np.r_[False, cont])
        ends = np.flatnonzero(below & ~np.r_[cont, False])
        runs = []
        for s, i in zip(starts, ends):
            st = t[s - 1] + (t[s] - t[s - 1]) // 2 if s > 0 and t[s] - t[s - 1] <= self.max_gap else t[s]
            en = t[i] + (t[i + 1] - t[i]) // 2 if i + 1 < n and t[i + 1] - t[i] <= self.max_gap else t[i] + 1
            runs.append([int(st), int(en)])
        joined = []
        for r in runs:
            if joined and r[0] - joined[-1][1] < min_len:
                joined[-1][1] = r[1]
            else:
                joined.append(r)
        joined = [r for r in joined if r[1] - r[0] >= min_len]
        return np.array(joined, dtype=np.int64).reshape(-1, 2)

    def _locate(self, x):
        ts, n = self.t, len(self.t)
        x = np.asarray(x, dtype=np.int64)
        i = np.zeros(len(x), np.int64)
        w = np.zeros(len(x))
        ok = np.zeros(len(x), bool)
        if n == 0:
            return i, w, ok
        before = x < ts[0]
        after = x >= ts[-1]
        ok[before] = ts[0] - x[before] <= self.max_gap
        ok[after] = x[after] - ts[-1] <= self.max_gap
        i[after] = n - 1
        inner = ~before & ~after
        k = np.searchsorted(ts, x[inner], "right") - 1
        a, b = ts[k], ts[k + 1]
        ok[inner] = (b - a) <= self.max_gap
        i[inner] = k
        w[inner] = (x[inner] - a).astype(float) / (b - a).astype(float)
        return i, w, ok

    def _lerp(self, v, i, w, ok):
        j = np.minimum(i + 1, len(v) - 1)
        with np.errstate(invalid="ignore"):
            out = np.where(w == 0.0, v[i], v[i] + w * (v[j] - v[i]))
        out[~ok] = np.nan
        return out

    def _interp(self, v, x):
        """v at times x: linear between housekeeping samples, the end value up to
        max_gap beyond the ends, NaN beyond that and inside longer gaps."""
        x = np.atleast_1d(np.asarray(x, dtype=np.int64))
        ts = self.t
        if len(ts) == 0:
            return np.full(len(x), np.nan)
        if len(x) < 64 or np.any(x[1:] < x[:-1]):
            return self._lerp(v, *self._locate(x))
        t0 = ts[0]
        out = np.interp((x - t0).astype(float), (ts - t0).astype(float), v)
        out[:np.searchsorted(x, ts[0] - self.max_gap, "left")] = np.nan
        out[np.searchsorted(x, ts[-1] + self.max_gap, "right"):] = np.nan
        g = np.flatnonzero(np.diff(ts) > self.max_gap)
        if len(g):
            a = np.searchsorted(x, ts[g], "left")
            b = np.searchsorted(x, ts[g + 1], "left")
            for i, j in zip(a, b):
                out[i:j] = np.nan
        return out

    def temp_at(self, x):
        return self._interp(self.t_s, x)

    def dtdt_at(self, x):
        return self._interp(self.dtdt, x)


# -------------------------------------------------------------------------- intervals

def make_intervals(times, valid, rng, sun, cfg):
    """List of (i0, i1, bounds array, reason code or 0): docs/offsets.md §9."""
    if len(times) < 2 or len(sun) < 2:
        return []
    cadence = float(np.median(np.diff(times)))
    p = sun[(sun >= times[0] - 0.5 * cadence) & (sun <= times[-1] + cadence)]
    if len(p) < 2:
        return []
    periods = np.diff(p)
    nom = periods[(periods >= cfg["spin_period_min_s"]) & (periods <= cfg["spin_period_max_s"])]
    med_all = float(np.median(nom if len(nom) else periods))
    limit = cfg["target_duration_s"] + 0.5 * med_all
    n_sp = len(periods)
    out = []
    j0 = 0
    starts = np.searchsorted(times, p, "left")
    while j0 < n_sp:
        last = int(np.searchsorted(p, p[j0] + limit, "right")) - 1
        j1 = max(j0 + 1, min(n_sp, last))
        bounds = p[j0:j1 + 1]
        i0, i1 = int(starts[j0]), int(starts[j1])
        out.append((i0, i1, bounds, check_interval(times, valid, rng, i0, i1, bounds, cadence, cfg)))
        j0 = j1
    return out


def check_interval(times, valid, rng, i0, i1, bounds, cadence, cfg):
    start, end = bounds[0], bounds[-1]
    ts = times[i0:i1]
    n_spins = len(bounds) - 1
    r = rng[i0:i1]
    if len(r):
        if np.any(r != r[0]):
            return 2
        if cfg["required_range"] is not None and r[0] != cfg["required_range"]:
            return 3
    if len(ts) == 0:
        max_gap = end - start
    else:
        d = np.diff(ts)
        max_gap = max(d.max() if len(d) else 0.0, ts[0] - start, end - ts[-1])
    if len(ts) >= 2:
        d = np.sort(np.diff(ts))
        local = d[(len(d) - 1) * 9 // 10]
    else:
        local = cadence
    if max_gap > cfg["gap_tolerance"] * local:
        return 1
    n_bad = int(np.count_nonzero(~valid[i0:i1]))
    if len(ts) == 0 or n_bad / len(ts) > cfg["max_invalid_fraction"]:
        return 4
    per = np.diff(bounds)
    med = float(np.median(per))
    if np.any((per < cfg["spin_period_min_s"]) | (per > cfg["spin_period_max_s"])):
        return 5
    if np.max(np.abs(per - med)) > cfg["spin_period_tolerance_s"]:
        return 5
    if n_spins < cfg["min_spins"]:
        return 7
    if end - start < cfg["min_duration_fraction"] * cfg["target_duration_s"]:
        return 6
    return 0


# -------------------------------------------------------------------------- estimator

def cubic_bspline_values(x):
    """The four uniform cubic B-spline values at fractional spin phase x (N x 4)."""
    x2 = x * x
    x3 = x2 * x
    omx = 1.0 - x
    return np.column_stack([omx * omx * omx / 6.0, (3 * x3 - 6 * x2 + 4) / 6.0,
                            (-3 * x3 + 3 * x2 + 3 * x + 1) / 6.0, x3 / 6.0])


def concat_ranges(starts, lengths):
    """Indices start_k + 0..len_k-1 for all k, concatenated."""
    lengths = np.asarray(lengths, dtype=np.int64)
    tot = int(lengths.sum())
    if tot == 0:
        return np.zeros(0, np.int64)
    rep = np.repeat(np.asarray(starts, np.int64) - np.r_[0, np.cumsum(lengths)[:-1]], lengths)
    return np.arange(tot, dtype=np.int64) + rep


class SplineBatch:
    """The valid samples of several intervals with their spline nuisance bases: one
    sparse basis matrix (samples x basis functions, interval blocks side by side) and
    the banded Cholesky factor of its block-diagonal Gram matrix."""

    def __init__(self, bx, by, iid, j, vals, nb, cb=None):
        self.bx, self.by, self.iid, self.j, self.vals, self.nb = bx, by, iid, j, vals, nb
        self.K = len(nb)
        self.off = np.r_[0, np.cumsum(nb)[:-1]]
        self.NB = int(nb.sum())
        n = len(bx)
        self.sstart = np.searchsorted(iid, np.arange(self.K), "left")
        base = self.off[iid] + j
        B = scipy.sparse.csr_matrix(
            (vals.ravel(), (base[:, None] + np.arange(4)).ravel(), np.arange(0, 4 * n + 1, 4)),
            shape=(n, self.NB))
        self.BT = B.T
        self.bad = np.zeros(self.K, bool)
        if cb is None:
            cb = self._factor(B)
        self.cb = cb

    def _factor(self, B):
        G = (self.BT @ B).tocsr()
        ab = np.zeros((4, self.NB))
        for k in range(4):
            ab[3 - k, k:] = G.diagonal(k)
        diag = ab[3]
        mx = np.maximum.reduceat(diag, self.off)
        self.bad |= ~(mx > 0) | ~np.isfinite(mx)
        ab[3] += 1e-10 * np.repeat(np.where(self.bad, 1.0, mx), self.nb)
        try:
            return scipy.linalg.cholesky_banded(ab, lower=False, check_finite=False)
        except np.linalg.LinAlgError:
            # Find the blocks that are not positive definite; give them identity.
            for k in range(self.K):
                s = slice(self.off[k], self.off[k] + self.nb[k])
                try:
                    scipy.linalg.cholesky_banded(ab[:, s], lower=False, check_finite=False)
                except np.linalg.LinAlgError:
                    self.bad[k] = True
                    ab[:, s] = 0.0
                    ab[3, s] = 1.0
            return scipy.linalg.cholesky_banded(ab, lower=False, check_finite=False)

    def subset(self, ids):
        ids = np.asarray(ids)
        rows = concat_ranges(self.sstart[ids], np.diff(np.r_[self.sstart, len(self.bx)])[ids])
        remap = np.full(self.K, -1)
        remap[ids] = np.arange(len(ids))
        cols = concat_ranges(self.off[ids], self.nb[ids])
        sub = SplineBatch(self.bx[rows], self.by[rows], remap[self.iid[rows]], self.j[rows],
                          self.vals[rows], self.nb[ids], cb=self.cb[:, cols])
        sub.bad = self.bad[ids]
        return sub

    def normal(self, R):
        """Projected normal equations per interval for regressors R[:, 0], R[:, 1] and
        response R[:, 2]: A (3, K) as (a00, a01, a11), b (2, K), cost, scale."""
        g = self.BT @ R
        z = scipy.linalg.cho_solve_banded((self.cb, False), g, check_finite=False)

        def gz(a, b):     # per interval: g_a . (B'B)^-1 g_b
            return np.add.reduceat(g[:, a] * z[:, b], self.off)

        def ss(a, b):     # per interval: sum over samples of R_a R_b
            return np.add.reduceat(R[:, a] * R[:, b], self.sstart)
        a00 = ss(0, 0) - gz(0, 0)
        a01 = ss(0, 1) - gz(0, 1)
        a11 = ss(1, 1) - gz(1, 1)
        b0 = ss(0, 2) - gz(0, 2)
        b1 = ss(1, 2) - gz(1, 2)
        syy = ss(2, 2)
        cost = syy - gz(2, 2)
        return np.stack([a00, a01, a11]), np.stack([b0, b1]), cost, syy

    def eval(self, d):
        """Normal equations of the Gauss-Newton step at offsets d (K, 2)."""
        ex = self.bx - d[self.iid, 0]
        ey = self.by - d[self.iid, 1]
        R = np.zeros((len(ex), 3))
        m = np.sqrt(ex * ex + ey * ey, out=R[:, 2])
        pos = m > 0
        np.divide(ex, m, out=R[:, 0], where=pos)
        np.divide(ey, m, out=R[:, 1], where=pos)
        A, b, cost, scale = self.normal(R)
        ok = np.isfinite(cost) & np.isfinite(b).all(axis=0)
        return A, b, cost, scale, ok


def solve2(A, b):
    a00, a01, a11 = A
    det = a00 * a11 - a01 * a01
    ok = (a00 > 0) & (a11 > 0) & (det > 1e-9 * a00 * a11) & np.isfinite(det)
    with np.errstate(all="ignore"):
        x = np.stack([(a11 * b[0] - a01 * b[1]) / det, (a00 * b[1] - a01 * b[0]) / det], axis=1)
    return x, ok


@functools.lru_cache(maxsize=16)
def hann(nd):
    w = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nd) / max(nd - 1, 1))
    return w, float(np.dot(w, w))


def band_psd_batch(items, cfg):
    """Background PSD at f_s per interval (docs/offsets.md §6), NaN where the spectrum
    is insufficient. items: list of (mc, fs, f0)."""
    inner, outer, min_bins = cfg["psd_band_inner"], cfg["psd_band_outer"], cfg["min_psd_bins"]
    K = len(items)
    psd = np.full(K, np.nan)
    bands = []
    for k, (x, fs, f0) in enumerate(items):
        n = len(x)
        if n < 8 or not fs > 0 or not f0 > 0 or f0 * outer >= 0.5 * fs:
            continue
        dur = n / fs
        lo_b, hi_b = (f0 / outer, f0 / inner), (f0 * inner, f0 * outer)
        if (lo_b[1] - lo_b[0]) * dur < min_bins or (hi_b[1] - hi_b[0]) * dur < min_bins:
            continue
        y = np.diff(x)
        nd = len(y)
        y = y - y.sum() / nd
        w, wsum2 = hann(nd)
        if not wsum2 > 0:
            continue
        ln = scipy.fft.next_fast_len(nd, real=True)
        Y = scipy.fft.rfft(y * w, n=ln)
        df = fs / ln
        norm = 2.0 / (fs * wsum2)
        out = []
        for lo, hi in (lo_b, hi_b):
            j0 = max(int(math.ceil(lo / df)), 1)
            j1 = min(int(math.floor(hi / df)), ln // 2 - 1)
            jj = np.arange(j0, j1 + 1)
            f = jj * df
            s = np.sin(np.pi * f / fs)
            out.append((f / f0, (Y[jj].real ** 2 + Y[jj].imag ** 2) * norm / (4 * s * s)))
        if len(out[0][0]) == 0 or len(out[1][0]) == 0:
            continue
        bands.append((k, out[0], out[1], (lo_b[1] - lo_b[0]) * dur, (hi_b[1] - hi_b[0]) * dur))
    if not bands:
        return psd
    # Power-law index by bisection, all intervals at once (bins padded with weight 0).
    ks = np.array([b[0] for b in bands])
    W = max(max(len(b[1][0]), len(b[2][0])) for b in bands)

    def pad(sel):
        X = np.ones((len(bands), W))
        P = np.zeros((len(bands), W))
        M = np.zeros((len(bands), W))
        for r, b in enumerate(bands):
            xx, pp = sel(b)
            X[r, :len(xx)] = xx
            P[r, :len(xx)] = pp
            M[r, :len(xx)] = 1.0
        return X, P, M
    Xl, Pl, Ml = pad(lambda b: b[1])
    Xh, Ph, Mh = pad(lambda b: b[2])
    nl, nh = Ml.sum(1), Mh.sum(1)
    m_lo, m_hi = Pl.sum(1) / nl, Ph.sum(1) / nh
    good = (m_lo > 0) & (m_hi > 0) & np.isfinite(m_lo) & np.isfinite(m_hi)
    lXl, lXh = np.log(Xl), np.log(Xh)

    def shape(lX, M, n, a):    # mean of (f/f_s)^a over the bins of a band
        return (np.exp(lX * a[:, None]) * M).sum(1) / n

    def ratio(a):
        return np.log(shape(lXh, Mh, nh, a) / shape(lXl, Ml, nl, a))
    with np.errstate(all="ignore"):
        target = np.log(m_hi / m_lo)
        a_lo, a_hi = np.full(len(bands), -8.0), np.full(len(bands), 8.0)
        r_lo, r_hi = ratio(a_lo), ratio(a_hi)
        for _ in range(60):
            mid = 0.5 * (a_lo + a_hi)
            below = ratio(mid) < target
            a_lo = np.where(below, mid, a_lo)
            a_hi = np.where(below, a_hi, mid)
        a = np.where(target <= r_lo, -8.0, np.where(target >= r_hi, 8.0, 0.5 * (a_lo + a_hi)))
        s_lo = m_lo / shape(lXl, Ml, nl, a)
        s_hi = m_hi / shape(lXh, Mh, nh, a)
        c_lo, c_hi = (lXl * Ml).sum(1) / nl, (lXh * Mh).sum(1) / nh
        lam = np.clip(-c_lo / (c_hi - c_lo), 0.0, 1.0)
        hann_var = 1.0 + 8.0 / 9.0 + 1.0 / 18.0
        v_lo = hann_var / np.array([b[3] for b in bands])
        v_hi = hann_var / np.array([b[4] for b in bands])
        bias = 1.0 - 0.5 * lam * (1 - lam) * (v_lo + v_hi)
        p = np.sqrt(s_lo * s_hi) / np.maximum(bias, 0.5)
    p[~good] = np.nan
    psd[ks] = np.where(np.isfinite(p), p, np.nan)
    return psd


def estimate_intervals(times, bx, by, ivs, cfg):
    """Estimate d and its covariance for every interval of one orbit, all at once.

    ivs: list of (i0, i1, bounds). Returns per interval: reason code (0 accepted),
    d (2,), cov (2, 2) (NaN where the solve did not get that far)."""
    K = len(ivs)
    reason = np.zeros(K, np.int64)
    d_out = np.full((K, 2), np.nan)
    cov_out = np.full((K, 2, 2), np.nan)
    pieces = []
    meta = []
    for k, (i0, i1, bounds) in enumerate(ivs):
        n_spins = len(bounds) - 1
        if n_spins < max(cfg["min_spins"], 1):
            reason[k] = 7
            continue
        ts = times[i0:i1]
        n = len(ts)
        if n < 2:
            reason[k] = 1
            continue
        dts = np.diff(ts)
        max_gap = max(dts.max(), ts[0] - bounds[0], bounds[-1] - ts[-1])
        cadence = float(np.median(dts))
        if max_gap > cfg["max_gap_factor"] * cadence:
            reason[k] = 1
            continue
        valid = np.isfinite(bx[i0:i1]) & np.isfinite(by[i0:i1])
        nv = int(valid.sum())
        if 1.0 - nv / n > cfg["max_invalid_fraction"] or nv < 4:
            reason[k] = 4
            continue
        vi = np.flatnonzero(valid)
        tv = ts[vi]
        j = np.clip(np.searchsorted(bounds, tv, "right") - 1, 0, n_spins - 1)
        frac = np.clip((tv - bounds[j]) / (bounds[j + 1] - bounds[j]), 0.0, 1.0)
        pieces.append((i0 + vi, j, frac, len(pieces)))
        meta.append((k, i0, i1, valid, cadence, n_spins, bounds[-1] - bounds[0]))
    if not pieces:
        return reason, d_out, cov_out
    idx = np.concatenate([p[0] for p in pieces])
    iid = np.concatenate([np.full(len(p[0]), p[3]) for p in pieces])
    jj = np.concatenate([p[1] for p in pieces])
    frac = np.concatenate([p[2] for p in pieces])
    nb = np.array([m[5] + 3 for m in meta])
    batch = SplineBatch(bx[idx], by[idx], iid, jj, cubic_bspline_values(frac), nb)
    Kb = batch.K
    state = np.zeros(Kb, np.int64)       # 0 running, 1 converged, 2 not converged, >2 reason
    state[batch.bad] = 10
    # Algebraic start: |B'|^2 regressed on 2B'x, 2B'y (the circle centre).
    A, b, _, _ = batch.normal(np.column_stack([batch.bx, batch.by, batch.bx ** 2 + batch.by ** 2]))
    x, ok = solve2(A, b)
    d = 0.5 * x
    state[(state == 0) & ~ok] = 10

    def medians(dd):
        ex = batch.bx - dd[batch.iid, 0]
        ey = batch.by - dd[batch.iid, 1]
        m = np.sqrt(ex * ex + ey * ey)
        ends = np.r_[batch.sstart[1:], len(m)]
        return np.array([np.median(m[s:e]) for s, e in zip(batch.sstart, ends)])
    med0 = medians(np.nan_to_num(d))
    weak = ~(med0 >= cfg["min_bperp_nt"]) | ~np.isfinite(d).all(axis=1)
    state[(state == 0) & weak] = 8
    d = np.where(np.isfinite(d), d, 0.0)
    A, b, cost, scale, ok = batch.eval(d)
    state[(state == 0) & ~ok] = 10
    it = np.zeros(Kb, np.int64)
    tol, max_it = cfg["tolerance_nt"], cfg["max_iterations"]
    while True:
        run = np.flatnonzero(state == 0)
        if len(run) == 0:
            break
        sub = batch if len(run) == Kb else batch.subset(run)
        cur_A, cur_b = A[:, run], b[:, run]
        cur_cost, cur_scale = cost[run], scale[run]
        delta, ok = solve2(cur_A, cur_b)
        state[run[~ok]] = 10
        it[run] += 1
        norm = np.hypot(delta[:, 0], delta[:, 1])
        step = np.ones(len(run))
        pending = ok.copy()
        d_run = d[run].copy()
        new_A, new_b = cur_A.copy(), cur_b.copy()
        new_cost, new_scale = cur_cost.copy(), cur_scale.copy()
        while pending.any():
            trial = d[run] + step[:, None] * np.nan_to_num(delta)
            eA, eb, ec, es, eok = sub.eval(trial)
            accept = pending & eok & ((ec <= cur_cost + 1e-10 * cur_scale) | (step < 1e-3))
            fail = pending & ~eok & (step < 1e-3)
            state[run[fail]] = 10
            d_run[accept] = trial[accept]
            new_A[:, accept], new_b[:, accept] = eA[:, accept], eb[:, accept]
            new_cost[accept], new_scale[accept] = ec[accept], es[accept]
            pending &= ~accept & ~fail
            step = np.where(pending, step * 0.5, step)
        d[run] = d_run
        A[:, run], b[:, run], cost[run], scale[run] = new_A, new_b, new_cost, new_scale
        done = (state[run] == 0) & (norm * step < tol)
        state[run[done]] = 1
        out_of_steps = (state[run] == 0) & (it[run] >= max_it)
        state[run[out_of_steps]] = 2
    fitted = (state == 1) | (state == 2)
    medf = medians(d)
    items = []
    fk = np.flatnonzero(fitted)
    for q in fk:
        k, i0, i1, valid, cadence, n_spins, dur = meta[q]
        mc = np.full(i1 - i0, np.nan)
        vi = np.flatnonzero(valid)
        mc[vi] = np.sqrt((bx[i0:i1][vi] - d[q, 0]) ** 2 + (by[i0:i1][vi] - d[q, 1]) ** 2)
        if len(vi) < len(mc):
            mc = np.interp(np.arange(len(mc)), vi, mc[vi])
        items.append((mc, 1.0 / cadence, n_spins / dur))
    psd = band_psd_batch(items, cfg)
    for r, q in enumerate(fk):
        k = meta[q][0]
        a00, a01, a11 = A[:, q]
        det = a00 * a11 - a01 * a01
        if not (a00 > 0 and a11 > 0 and det > 1e-9 * a00 * a11):
            reason[k] = 10
            continue
        ainv = np.array([[a11, -a01], [-a01, a00]]) / det
        white = 0.5 * items[r][1] * psd[r]
        cov = white * ainv
        sig = np.sqrt(np.diag(cov))
        d_out[k] = d[q]
        cov_out[k] = cov
        if state[q] == 2:
            reason[k] = 9
        elif not medf[q] >= cfg["min_bperp_nt"]:
            reason[k] = 8
        elif not np.isfinite(psd[r]):
            reason[k] = 11
        elif not max(sig[0], sig[1]) <= cfg["sigma_threshold_nt"]:
            reason[k] = 12
    for q in np.flatnonzero(~fitted):
        reason[meta[q][0]] = state[q]
    return reason, d_out, cov_out


def round_ns(x):
    return (np.sign(x) * np.floor(np.abs(x) + 0.5)).astype(np.int64)


class Prior:
    def __init__(self, path):
        self.rows, self.header = read_prior(path)
        self.minv = {}
        self.mat = {}
        for r, (t, p) in self.rows.items():
            self.mat[r] = [sensor_matrix(q) for q in p]
            self.minv[r] = [np.linalg.inv(m) for m in self.mat[r]]

    def row_index(self, rng_name, t):
        return np.searchsorted(self.rows[rng_name][0], t, "right") - 1

    def calibrate_xy(self, epoch, b123, rng):
        """OMB x and y with the prior (step semantics): M^-1 (b_123 - O), NaN for fill
        samples and before the first row. (The z component is not needed here.)"""
        n = len(epoch)
        bx, by = np.full(n, np.nan), np.full(n, np.nan)
        good = np.all(b123 > B123_FILL / 10, axis=1) & np.all(np.isfinite(b123), axis=1)
        b = b123.astype(np.float64)
        for code, name in ((0, "low"), (1, "high")):
            tr, pr = self.rows[name]
            if len(tr) == 0:
                continue
            k = np.searchsorted(tr, epoch, "right") - 1
            sel = (rng == 0) if code == 0 else (rng != 0)
            for q in range(len(tr)):
                m = sel & good & (k == q)
                whole = m.all()
                if not whole and not m.any():
                    continue
                mi, o = self.minv[name][q], pr[q, 9:12]
                x = b if whole else b[m]
                d0, d1, d2 = x[:, 0] - o[0], x[:, 1] - o[1], x[:, 2] - o[2]
                vx = mi[0, 0] * d0 + mi[0, 1] * d1 + mi[0, 2] * d2
                vy = mi[1, 0] * d0 + mi[1, 1] * d1 + mi[1, 2] * d2
                if whole:
                    bx, by = vx, vy
                else:
                    bx[m], by[m] = vx, vy
        return bx, by


def orbit_offsets(arc, prior, orbit, cfg):
    """The interval rows of one orbit (dict of arrays), as fgmcal's offsets stage."""
    number, t0, t1 = orbit
    s, hs, ss, sts = arc.span(t0, t1)
    epoch, rng = arc.epoch[s], arc.range[s]
    bx, by = prior.calibrate_xy(epoch, arc.b_123[s], rng)
    times = (epoch - t0).astype(float) * 1e-9
    valid = np.isfinite(bx)
    sun = (arc.sun_t[ss] - t0).astype(float) * 1e-9
    ivs = make_intervals(times, valid, rng, sun, cfg["intervals"])
    therm = Smoothed(arc.hk_t[hs], arc.hk_v[hs], cfg["thermal"])
    n = len(ivs)
    rows = {k: np.zeros(n, dt) for k, dt in (
        ("t_center", np.int64), ("t_start", np.int64), ("t_end", np.int64), ("o1", float),
        ("o2", float), ("sigma1", float), ("sigma2", float), ("good", bool),
        ("reason", np.int64), ("temp_sensor", float), ("dtemp_dt", float),
        ("orbit", np.int64), ("roi", bool), ("range", np.int64), ("n_samples", np.int64),
        ("n_spins", np.int64))}
    if n == 0:
        return rows
    start_s = np.array([iv[2][0] for iv in ivs])
    end_s = np.array([iv[2][-1] for iv in ivs])
    rows["t_start"] = t0 + round_ns(start_s * 1e9)
    rows["t_end"] = t0 + round_ns(end_s * 1e9)
    rows["t_center"] = t0 + round_ns(0.5 * (start_s + end_s) * 1e9)
    rows["reason"] = np.array([iv[3] for iv in ivs])
    rows["orbit"][:] = number
    rows["n_samples"] = np.array([iv[1] - iv[0] for iv in ivs])
    rows["n_spins"] = np.array([len(iv[2]) - 1 for iv in ivs])
    rows["range"] = np.array([rng[iv[0]] if iv[0] < len(rng) else 0 for iv in ivs])
    rows["o1"][:] = rows["o2"][:] = rows["sigma1"][:] = rows["sigma2"][:] = np.nan
    # Mean smoothed T_S over each interval, else the value at its centre.
    ts_f = np.where(np.isfinite(therm.t_s), therm.t_s, 0.0)
    cs = np.r_[0.0, np.cumsum(ts_f)]
    cn = np.r_[0, np.cumsum(np.isfinite(therm.t_s))]
    a = np.searchsorted(therm.t, rows["t_start"], "left")
    bq = np.searchsorted(therm.t, rows["t_end"], "left")
    cnt = cn[bq] - cn[a]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = (cs[bq] - cs[a]) / cnt
    mid = rows["t_start"] // 2 + rows["t_end"] // 2
    rows["temp_sensor"] = np.where(cnt > 0, mean, therm.temp_at(mid))
    rows["dtemp_dt"] = therm.dtdt_at(rows["t_center"])
    st, r_km = clean_states(arc.state_t[sts], arc.pos[sts])
    r_re = radius_at(st, r_km, rows["t_center"], int(cfg["orbit"]["max_interp_gap_s"] * NS))
    rows["roi"] = r_re >= cfg["orbit"]["roi_min_re"]
    todo = np.flatnonzero(rows["reason"] == 0)
    if len(todo):
        reason, d, cov = estimate_intervals(times, bx, by,
                                            [ivs[k][:3] for k in todo], cfg["estimator"])
        for q, k in enumerate(todo):
            if reason[q] != 0:
                rows["reason"][k] = reason[q]
                continue
            name = "low" if rows["range"][k] == 0 else "high"
            ri = prior.row_index(name, rows["t_center"][k])
            if ri < 0:
                rows["reason"][k] = 14
                continue
            minv = prior.minv[name][ri]
            kk = minv[:2, :2]
            kinv = np.linalg.inv(kk)
            do = kinv @ d[q]
            c = kinv @ cov[q] @ kinv.T
            p = prior.rows[name][1][ri]
            rows["o1"][k], rows["o2"][k] = p[9] + do[0], p[10] + do[1]
            rows["sigma1"][k] = math.sqrt(max(c[0, 0], 0.0))
            rows["sigma2"][k] = math.sqrt(max(c[1, 1], 0.0))
            rows["good"][k] = True
    bad_t = rows["good"] & ~(np.isfinite(rows["temp_sensor"]) & np.isfinite(rows["dtemp_dt"]))
    rows["good"][bad_t] = False
    rows["reason"][bad_t] = 13
    return rows


# ----------------------------------------------------------------------------- prelim

def orbit_constant(orbits, rows, prior_o, min_intervals):
    """Per orbit (number, start): mean of the good ROI offsets, or the previous value."""
    out = []
    prev, prev_src = prior_o, "prior"
    ok = rows["good"] & rows["roi"] & np.isfinite(rows["o1"]) & np.isfinite(rows["o2"])
    for number, start in orbits:
        sel = ok & (rows["orbit"] == number)
        n = int(sel.sum())
        if n >= max(min_intervals, 1):
            o, src = (float(np.mean(rows["o1"][sel])), float(np.mean(rows["o2"][sel]))), "own"
        else:
            o, src = prev, ("prior" if prev_src == "prior" else "previous_orbit")
        prev, prev_src = o, ("prior" if src == "prior" else "own")
        out.append(dict(orbit=number, start=start, o=o, n_good=n, source=src))
    return out


def fmt_num(x):
    """Shortest round-trip decimal without exponent (as fgmcal's table writer)."""
    return np.format_float_positional(float(x), unique=True, trim="-")


def write_table(path, header, low_rows, prior):
    """header: [(key, value)]; low_rows: [(t, params (12,))]; high rows from the prior."""
    lines = ["valid_from_utc,range," + ",".join(PARAM_COLS)]
    t_low = [r[0] for r in low_rows]
    for ts, (t, p) in zip(format_utc(t_low) if t_low else [], low_rows):
        lines.append(ts + ",low," + ",".join(fmt_num(v) for v in p))
    th, ph = prior.rows["high"]
    for ts, p in zip(format_utc(th) if len(th) else [], ph):
        lines.append(ts + ",high," + ",".join(fmt_num(v) for v in p))
    rows_text = "\n".join(lines) + "\n"
    head = "".join(f"# {k}: {v}\n" for k, v in header)
    head += f"# data_sha256: {hashlib.sha256(rows_text.encode()).hexdigest()}\n"
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".part"
    with open(tmp, "w") as fh:
        fh.write(head + rows_text)
    os.replace(tmp, path)


def prior_params_at(prior, t):
    tl, pl = prior.rows["low"]
    k = np.searchsorted(tl, t, "right") - 1
    return pl[max(k, 0)].copy()


OFFSET_COLS = ["t_center", "t_start", "t_end", "orbit", "o1", "o2", "sigma1", "sigma2", "good",
               "reason", "temp_sensor", "dtemp_dt", "roi", "range", "n_samples", "n_spins"]


def write_offsets_csv(path, rows, end_orbit):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = path + ".part"
    with open(tmp, "w") as fh:
        fh.write(",".join(OFFSET_COLS) + ",end_orbit\n")
        cols = [rows[c] for c in OFFSET_COLS] + [end_orbit]
        for vals in zip(*cols):
            fh.write(",".join(repr(float(v)) if isinstance(v, (float, np.floating))
                              else str(int(v)) for v in vals) + "\n")
    os.replace(tmp, path)


def concat_rows(parts):
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}


# ------------------------------------------------------------------ temperature model

class FitFail(Exception):
    pass


def pw_basis(knots, x):
    """(j, w) of the linear B-spline basis, clamped beyond the end knots."""
    m = len(knots)
    j = np.zeros(len(x), np.int64)
    w = np.zeros(len(x))
    if m < 2:
        return j, w
    right = x >= knots[-1]
    inner = (x > knots[0]) & ~right
    j[right] = m - 2
    w[right] = 1.0
    ji = np.searchsorted(knots, x[inner], "right") - 1
    j[inner] = ji
    w[inner] = (x[inner] - knots[ji]) / (knots[ji + 1] - knots[ji])
    return j, w


def pw_eval(knots, coef, x):
    if len(coef) == 1:
        return np.where(np.isnan(x), np.nan, coef[0])
    return np.interp(x, knots, coef)


def a_knots(temps, h):
    k0 = math.floor(temps.min() / h)
    k1 = math.ceil(temps.max() / h)
    if k1 <= k0:
        k1 = k0 + 1
    return (k0 + np.arange(int(round(k1 - k0)) + 1)) * h


def e_knots(temps, per_bin, min_points):
    n = len(temps)
    if n < max(min_points, 1):
        return None
    t = np.sort(temps)
    nb = n // max(per_bin, 1)
    if nb == 0:
        return np.array([t[n // 2]])
    k = [t[(b * (n - 1)) // nb] for b in range(nb + 1)]
    out = [k[0]]
    for v in k[1:]:
        if not v <= out[-1] + 1e-9:
            out.append(v)
    if len(out) < 2:
        return np.array([t[n // 2]])
    return np.array(out)


def slope_penalty(knots, m, off, lam, np_):
    """lam * D'D for the slope-difference penalty on knots (first m coefficients free)."""
    P = np.zeros((np_, np_))
    for j in range(1, len(knots) - 1):
        h0, h1 = knots[j] - knots[j - 1], knots[j + 1] - knots[j]
        s = 0.5 * (h0 + h1)
        d = [(j - 1, s / h0), (j, -s / h0 - s / h1), (j + 1, s / h1)]
        for r, xr in d:
            for c, xc in d:
                if r < m and c < m:
                    P[off + r, off + c] += lam * xr * xc
    return P


def fit_axis(o, n_pieces, drift, cfg):
    """Penalised least-squares fit of one axis of one window (docs §2). o: dict of
    arrays temp, y, w, ecl, piece, days, rec, ons."""
    n = len(o["y"])
    active = np.ones(n, bool)
    it = 0
    rk_cfg = np.array(cfg["recovery_knots_s"])
    sk_cfg = np.array(cfg["onset_knots_s"])
    while True:
        used = active
        nu = int(used.sum())
        if nu < max(cfg["min_window_points"], 3):
            raise FitFail("too few")
        amb = used & ~o["ecl"]
        n_a = int(amb.sum())
        ak = a_knots(o["temp"][amb] if n_a else o["temp"][used], cfg["a_bin_width"])
        ek = e_knots(o["temp"][used & o["ecl"]], cfg["e_min_per_bin"], cfg["e_min_points"]) \
            if n_a else None
        ma = len(ak)
        me = 0 if ek is None else len(ek)
        rk = rk_cfg if (len(rk_cfg) >= 2 and n_a and np.isfinite(o["rec"][used]).any()) else None
        mr = 0 if rk is None else len(rk) - 1
        r0 = ma + me
        sk = sk_cfg if (len(sk_cfg) >= 2 and ek is not None and
                        np.isfinite(o["ons"][used & o["ecl"]]).any()) else None
        ms = 0 if sk is None else len(sk) - 1
        s0 = r0 + mr
        has = np.zeros(n_pieces, bool)
        has[o["piece"][used]] = True
        col = np.full(n_pieces, -1)
        npar = ma + me + mr + ms
        first = True
        for p in range(n_pieces):
            if has[p]:
                if first:
                    first = False
                else:
                    col[p] = npar
                    npar += 1
        dcol = -1
        if drift:
            dcol = npar
            npar += 1
        # Dense design matrix of every point (clipped ones too, for their residuals).
        X = np.zeros((n, npar))
        rows = np.arange(n)
        j, w = pw_basis(ak, o["temp"])
        X[rows, j] += 1 - w
        X[rows, j + 1] += w
        e = o["ecl"]
        if ek is not None:
            if me == 1:
                X[e, ma] = 1.0
            else:
                j, w = pw_basis(ek, o["temp"][e])
                re = rows[e]
                X[re, ma + j] += 1 - w
                X[re, ma + j + 1] += w
        for knots, m, off, sel, tau in ((rk, mr, r0, ~e, o["rec"]), (sk, ms, s0, e, o["ons"])):
            if knots is None:
                continue
            q = sel & np.isfinite(tau)
            q[q] = tau[q] < knots[m]
            j, w = pw_basis(knots, tau[q])
            rq = rows[q]
            X[rq, off + j] += 1 - w
            last = j + 1 < m
            X[rq[last], off + j[last] + 1] += w[last]
        pc = col[o["piece"]]
        hp = pc >= 0
        X[rows[hp], pc[hp]] = 1.0
        if drift:
            X[:, dcol] = o["days"]
        Xu = X[used]
        wu = o["w"][used]
        N = Xu.T @ (Xu * wu[:, None])
        rhs = Xu.T @ (wu * o["y"][used])
        wbar = wu.sum() / nu
        la = cfg["a_penalty"] * wbar
        D = np.zeros((max(ma - 2, 0), npar))
        for q in range(1, ma - 1):
            D[q - 1, q - 1:q + 2] = (1.0, -2.0, 1.0)
        N += la * (D.T @ D)
        if ek is not None:
            N += slope_penalty(ek, me, ma, cfg["e_penalty"] * wbar, npar)
            N[range(ma, ma + me), range(ma, ma + me)] += 1e-6 * wbar
        for knots, off, m, pen in ((rk, r0, mr, cfg["recovery_penalty"]),
                                   (sk, s0, ms, cfg["onset_penalty"])):
            if knots is None:
                continue
            N += slope_penalty(knots, m, off, pen * wbar, npar)
            N[range(off, off + m), range(off, off + m)] += 1e-6 * wbar
        N[range(ma), range(ma)] += 1e-9 * wbar
        if drift:
            N[dcol, dcol] += 1e-9 * wbar
        try:
            cf = scipy.linalg.cho_factor(N, lower=True)
            x = scipy.linalg.cho_solve(cf, rhs)
        except (np.linalg.LinAlgError, ValueError):
            raise FitFail("singular")
        if not np.all(np.isfinite(x)):
            raise FitFail("singular")
        z = (o["y"] - X @ x) * np.sqrt(o["w"])
        chi2 = float(np.sum(z[used] ** 2))
        dof = nu - npar
        chi_red = math.sqrt(chi2 / dof) if dof > 0 else 1.0
        az = np.sort(np.abs(z[used]))
        mad = 1.4826 * az[len(az) // 2]
        lim = cfg["clip_nsigma"] * max(mad, 1.0)
        new_active = np.abs(z) <= lim
        if not np.array_equal(new_active, active) and it < cfg["clip_iterations"]:
            active = new_active
            it += 1
            continue
        s2 = max(chi_red, 1.0) ** 2
        cov = np.full((n_pieces, n_pieces), np.nan)
        lp = np.flatnonzero(col >= 0)
        fixed = np.flatnonzero(has & (col < 0))
        if len(lp):
            E = np.zeros((npar, len(lp)))
            E[col[lp], np.arange(len(lp))] = 1.0
            V = scipy.linalg.cho_solve(cf, E)[col[lp]] * s2
            cov[np.ix_(lp, lp)] = V
            if len(fixed):
                f = fixed[0]
                cov[lp, f] = 0.0
                cov[f, lp] = 0.0
        if len(fixed):
            cov[fixed[0], fixed[0]] = 0.0
        levels = np.where(has, np.where(col >= 0, x[np.maximum(col, 0)], 0.0), np.nan)
        return dict(
            a=(ak, x[:ma].copy()),
            e=None if ek is None else (ek, x[ma:ma + me].copy()),
            r=None if rk is None else (rk, np.r_[x[r0:r0 + mr], 0.0]),
            s=None if sk is None else (sk, np.r_[x[s0:s0 + ms], 0.0]),
            levels=levels, drift=float(x[dcol]) if drift else 0.0, cov=cov,
            n_used=nu, chi2=chi2, chi_red=chi_red)


def level_diff(f, p, q):
    lp, lq = f["levels"][p], f["levels"][q]
    if np.isnan(lp) or np.isnan(lq):
        return None
    c = f["cov"]
    var = c[p, p] + c[q, q] - 2 * c[p, q]
    return lq - lp, math.sqrt(max(var, 0.0))


def since_exit(st, t):
    k = np.searchsorted(st[:, 0], t, "right")
    out = np.full(len(t), np.nan)
    m = k > 0
    out[m] = np.maximum(t[m] - st[k[m] - 1, 1], 0).astype(float) * 1e-9
    return out


def since_entry(st, t):
    k = np.searchsorted(st[:, 0], t, "right")
    out = np.full(len(t), np.nan)
    m = k > 0
    out[m] = (t[m] - st[k[m] - 1, 0]).astype(float) * 1e-9
    return out


def window_range(n, centre, block):
    if n <= block:
        return 0, n - 1
    lo = min(max(centre - (block - 1) // 2, 0), n - block)
    return lo, lo + block - 1


class Cells:
    """The orbits split at the candidate times, with the observations of each cell."""

    def __init__(self, orbits, obs, splits):
        t1, orb, first = [], [], []
        for k, (_, a, b) in enumerate(orbits):
            first.append(len(t1))
            for s in splits:
                if a < s < b:
                    t1.append(s)
                    orb.append(k)
            t1.append(b)
            orb.append(k)
        first.append(len(t1))
        self.t1 = np.array(t1, np.int64)
        self.orbit = np.array(orb, np.int64)
        self.first = np.array(first, np.int64)
        self.obs = []
        self.cstart = []
        for ax in obs:
            c = np.searchsorted(self.t1, ax["t"], "right")
            c = np.clip(c, self.first[ax["k"]], self.first[ax["k"] + 1] - 1)
            o = np.argsort(c, kind="stable")
            axs = {key: v[o] for key, v in ax.items()}
            axs["cell"] = c[o]
            self.obs.append(axs)
            self.cstart.append(np.searchsorted(axs["cell"], np.arange(len(self.t1) + 1), "left"))
        cnt = sum(np.diff(cs) for cs in self.cstart)
        self.has_data = cnt > 0

    def window(self, lo, hi, piece_of_cell, n_pieces, drift_ref, cfg):
        out = []
        c0, c1 = self.first[lo], self.first[hi + 1]
        for ax, cs in zip(self.obs, self.cstart):
            s = slice(cs[c0], cs[c1])
            o = {k: ax[k][s] for k in ("temp", "y", "w", "ecl", "rec", "ons")}
            o["piece"] = piece_of_cell[ax["cell"][s]]
            o["days"] = ((ax["t"][s] - drift_ref).astype(float) / DAY_NS
                         if drift_ref is not None else np.zeros(s.stop - s.start))
            out.append(fit_axis(o, n_pieces, drift_ref is not None, cfg))
        return out


class TempModel:
    def __init__(self, smoothed, jumps, windows, cfg):
        self.sm, self.jumps, self.windows, self.cfg = smoothed, jumps, windows, cfg
        self.jt = np.array([j["t"] for j in jumps], np.int64)
        self.centres = np.array([w["t_centre"] for w in windows], np.int64)
        self.seams = []
        self.seams = self.make_seams()

    def eval(self, t, with_seams=True):
        """o1(t), o2(t) (2 x n), NaN where T_S is not covered. t: sorted int64.

        The sorted times are cut at every change point of the mapping (window centres,
        jumps, stretch edges): inside a piece the branch, the segment and the pair of
        blended windows are fixed, so each piece is a few vectorised interpolations."""
        t = np.asarray(t, dtype=np.int64)
        n = len(t)
        out = np.zeros((2, n))
        if n == 0:
            return out
        temp = self.sm.temp_at(t)
        st = self.sm.stretches
        cps = np.unique(np.r_[self.centres, self.jt, st.ravel()])
        cut = np.r_[0, np.searchsorted(t, cps, "left"), n]
        m = len(self.windows)
        for a, b in zip(cut[:-1], cut[1:]):
            if a >= b:
                continue
            t0 = t[a]
            ts = t[a:b]
            tp = temp[a:b]
            k = int(np.searchsorted(st[:, 0], t0, "right")) if len(st) else 0
            ecl = k > 0 and t0 < st[k - 1, 1]
            if k == 0:
                rec = None
            elif ecl:
                rec = (ts - st[k - 1, 0]).astype(float) * 1e-9
            else:
                rec = (ts - st[k - 1, 1]).astype(float) * 1e-9
            seg = int(np.searchsorted(self.jt, t0, "right"))
            nc = int(np.searchsorted(self.centres, t0, "right"))
            if nc == 0 or nc == m:
                parts = [(self.windows[min(nc, m - 1)], 1.0)]
            else:
                c0, c1 = self.centres[nc - 1], self.centres[nc]
                w = (ts - c0).astype(float) / float(c1 - c0)
                parts = [(self.windows[nc - 1], 1.0 - w), (self.windows[nc], w)]
            for win, wt in parts:
                days = (ts - win["t_centre"]).astype(float) / DAY_NS
                for axis in range(2):
                    f = win["fits"][axis]
                    v = np.interp(tp, *f["a"]) + (win["levels"][seg, axis] + f["drift"] * days)
                    if ecl:
                        if f["e"] is not None:
                            v += pw_eval(*f["e"], tp)
                        if f["s"] is not None and rec is not None:
                            v += np.interp(rec, *f["s"])     # 0 from the last knot on
                    elif f["r"] is not None and rec is not None:
                        v += np.interp(rec, *f["r"])
                    out[axis, a:b] += wt * v
        if with_seams:
            for sm in self.seams:
                lo = np.searchsorted(t, sm["t"] - sm["before"], "left")
                mid = np.searchsorted(t, sm["t"], "left")
                hi = np.searchsorted(t, sm["t"] + sm["after"], "left")
                f1 = 1.0 - (sm["t"] - t[lo:mid]).astype(float) / sm["before"]
                f2 = -(1.0 - (t[mid:hi] - sm["t"]).astype(float) / sm["after"])
                for axis in range(2):
                    out[axis, lo:mid] += f1 * sm["half"][axis]
                    out[axis, mid:hi] += f2 * sm["half"][axis]
        return out

    def make_seams(self):
        ramp = int(self.cfg["seam_ramp_s"] * 1e9)
        if ramp <= 0:
            return []
        edges = np.unique(self.sm.stretches.ravel())
        fences = np.unique(np.r_[edges, self.jt])
        seams = []
        for tb in edges:
            k = np.searchsorted(fences, tb, "left")
            prev = fences[k - 1] if k > 0 else None
            nxt = fences[k + 1] if k + 1 < len(fences) else None
            before = ramp if prev is None else min(ramp, (tb - prev) // 2)
            after = ramp if nxt is None else min(ramp, (nxt - tb) // 2)
            if before <= 0 or after <= 0:
                continue
            v = self.eval(np.array([tb - 1, tb]), with_seams=False)
            half = 0.5 * (v[:, 1] - v[:, 0])
            if np.all(np.isfinite(half)):
                seams.append(dict(t=int(tb), half=half, before=int(before), after=int(after)))
        return seams

    def kink_times(self):
        """Where o(t) has a kink between housekeeping times: window centres, stretch
        edges, the knots of the switch-transient terms, the ends of the seam ramps."""
        st = self.sm.stretches
        rk = (np.asarray(self.cfg["recovery_knots_s"]) * 1e9).astype(np.int64)
        sk = (np.asarray(self.cfg["onset_knots_s"]) * 1e9).astype(np.int64)
        seams = [(x["t"] - x["before"], x["t"], x["t"] + x["after"]) for x in self.seams]
        return np.unique(np.r_[self.centres, st.ravel(), (st[:, 1, None] + rk).ravel(),
                               (st[:, 0, None] + sk).ravel(),
                               np.array(seams, np.int64).ravel()]).astype(np.int64)

    def breaks(self):
        b = set(int(x) for x in self.jt)
        st = set(s["t"] for s in self.seams)
        for e in self.sm.stretches.ravel():
            if int(e) not in st:
                b.add(int(e))
        return sorted(b)

    def is_eclipse(self, t):
        st = self.sm.stretches
        if len(st) == 0:
            return np.zeros(len(t), bool)
        k = np.searchsorted(st[:, 0], t, "right")
        return (k > 0) & (t < st[np.maximum(k - 1, 0), 1])


def spin_period_steps(sun, half, min_rel):
    half = max(half, 2)
    if len(sun) < 2 * half + 2:
        return []
    p = np.diff(sun).astype(float) * 1e-9
    med = np.sort(p)[len(p) // 2]
    ok = (p > 0.8 * med) & (p < 1.2 * med)
    pz = np.where(ok, p, 0.0)
    cs = np.r_[0.0, np.cumsum(pz)]
    cn = np.r_[0, np.cumsum(ok)]
    n = len(p)
    d = np.zeros(n)
    k = np.arange(half, max(n - half, half))
    nb, na = cn[k] - cn[k - half], cn[k + half] - cn[k]
    with np.errstate(invalid="ignore", divide="ignore"):
        diff = (cs[k + half] - cs[k]) / na - (cs[k] - cs[k - half]) / nb
    enough = (nb >= half // 2) & (na >= half // 2)
    d[k[enough]] = diff[enough]
    thr = min_rel * med
    out = []
    i = 0
    ad = np.abs(d)
    while i < n:
        if ad[i] < thr:
            i += 1
            continue
        j, best = i, i
        while j < n and (ad[j] >= thr or j < i + half):
            if ad[j] > ad[best]:
                best = j
            j += 1
        out.append(int(sun[best]))
        i = j + half
    return out


def prepare_obs(samples, smoothed, orbits, cfg):
    """Usable observations per axis (sorted by time), docs §2."""
    n = len(orbits)
    index = {o[0]: k for k, o in enumerate(orbits)}
    starts = np.array([o[1] for o in orbits], np.int64)
    ends = np.array([o[2] for o in orbits], np.int64)
    t = samples["t_center"]
    k = np.array([index.get(int(x), -1) for x in samples["orbit"]], np.int64)
    miss = k < 0
    if miss.any():
        kk = np.searchsorted(starts, t[miss], "right") - 1
        ok = (kk >= 0) & (t[miss] < ends[np.maximum(kk, 0)])
        k[miss] = np.where(ok, kk, -1)
    dtdt = samples["dtemp_dt"].copy()
    nf = ~np.isfinite(dtdt)
    if nf.any():
        dtdt[nf] = smoothed.dtdt_at(t[nf])
    usable = (k >= 0) & samples["good"] & np.isfinite(samples["temp_sensor"]) & np.isfinite(dtdt)
    ecl = dtdt < cfg["thermal"]["dtdt_threshold"]
    st = smoothed.stretches
    rec = np.where(ecl, np.nan, since_exit(st, t)) if len(st) else np.full(len(t), np.nan)
    ons = np.where(ecl, since_entry(st, t), np.nan) if len(st) else np.full(len(t), np.nan)
    obs = []
    for ax in (1, 2):
        y, sg = samples[f"o{ax}"], samples[f"sigma{ax}"]
        m = usable & np.isfinite(y) & np.isfinite(sg) & (sg > 0)
        o = np.argsort(t[m], kind="stable")
        sel = np.flatnonzero(m)[o]
        obs.append(dict(t=t[sel], k=k[sel], temp=samples["temp_sensor"][sel], y=y[sel],
                        w=1.0 / sg[sel] ** 2, ecl=ecl[sel], rec=rec[sel], ons=ons[sel]))
    return obs, n


def fit_with_candidates(samples, smoothed, orbits, candidates, cfg):
    tcfg = cfg["tempmodel"]
    obs, n = prepare_obs(samples, smoothed, orbits, cfg)
    block = tcfg["block_orbits"]
    starts = np.array([o[1] for o in orbits], np.int64)
    trial_cfg = dict(tcfg, clip_iterations=0)
    splits = []
    for c in sorted(candidates):
        k = int(np.searchsorted(starts, c, "right")) - 1
        if k < 0 or c >= orbits[k][2]:
            continue
        a = c - int(tcfg["candidate_before_s"] * 1e9)
        b = c + int(tcfg["candidate_after_s"] * 1e9)
        ts = obs[0]["t"][obs[0]["k"] == k]
        best = None
        for t0, t1 in zip(ts[:-1], ts[1:]):
            tb = int(t0 // 2 + t1 // 2)
            if tb < a or tb > b:
                continue
            cells = Cells(orbits, obs, sorted(splits + [tb]))
            lo, hi = window_range(n, k, max(block, 2))
            c0 = cells.first[lo]
            npc = cells.first[hi + 1] - c0
            piece = np.arange(len(cells.t1)) - c0
            try:
                f = cells.window(lo, hi, piece, npc, None, trial_cfg)
            except FitFail:
                continue
            chi2 = f[0]["chi2"] + f[1]["chi2"]
            if best is None or chi2 < best[0]:
                best = (chi2, tb)
        if best is not None:
            splits = sorted(splits + [best[1]])
    cells = Cells(orbits, obs, splits)
    nc = len(cells.t1)
    has_data = np.flatnonzero(cells.has_data)
    tests, jump_after = [], []
    for p, q in zip(has_data[:-1], has_data[1:]):
        lo, hi = window_range(n, cells.orbit[p], max(block, 2))
        lo, hi = min(lo, cells.orbit[p]), max(hi, cells.orbit[q])
        c0 = cells.first[lo]
        npc = cells.first[hi + 1] - c0
        try:
            f = cells.window(lo, hi, np.arange(nc) - c0, npc, None, tcfg)
        except FitFail:
            continue
        d0, d1 = level_diff(f[0], p - c0, q - c0), level_diff(f[1], p - c0, q - c0)
        if d0 is None or d1 is None:
            continue
        d, sg = (d0[0], d1[0]), (d0[1], d1[1])
        jump = any(abs(d[a]) >= tcfg["jump_min_nt"] and abs(d[a]) > tcfg["jump_nsigma"] * sg[a]
                   for a in range(2))
        if jump:
            jump_after.append(p)
        tests.append(dict(t=int(cells.t1[p]), orbit_before=orbits[cells.orbit[p]][0],
                          orbit_after=orbits[cells.orbit[q]][0], d=d, sigma=sg, jump=jump))
    ja = np.array(jump_after, np.int64)
    seg_of_cell = np.searchsorted(np.sort(ja), np.arange(nc), "left")
    n_seg = len(jump_after) + 1
    jumps = []
    for p in jump_after:
        later = has_data[has_data > p]
        q = int(later[0]) if len(later) else p
        lo, hi = window_range(n, cells.orbit[p], max(block, 2))
        lo, hi = min(lo, cells.orbit[p]), max(hi, cells.orbit[q])
        s0 = seg_of_cell[cells.first[lo]]
        npc = seg_of_cell[cells.first[hi + 1] - 1] - s0 + 1
        ref = int(cells.t1[p]) if tcfg["fit_drift"] else None
        try:
            f = cells.window(lo, hi, seg_of_cell - s0, npc, ref, tcfg)
        except FitFail:
            continue
        sp, sq = seg_of_cell[p] - s0, seg_of_cell[q] - s0
        d, sg = [np.nan, np.nan], [np.nan, np.nan]
        for a in range(2):
            r = level_diff(f[a], sp, sq)
            if r is not None:
                d[a], sg[a] = r
        jumps.append(dict(t=int(cells.t1[p]), orbit_before=orbits[cells.orbit[p]][0],
                          orbit_after=orbits[cells.orbit[q]][0], d=d, sigma=sg))
    centres = list(range(0, n, tcfg["block_stride"]))
    if centres[-1] != n - 1:
        centres.append(n - 1)
    windows, skipped = [], []
    for c in centres:
        lo, hi = window_range(n, c, block)
        s0 = seg_of_cell[cells.first[lo]]
        npc = seg_of_cell[cells.first[hi + 1] - 1] - s0 + 1
        t_centre = orbits[c][1] + (orbits[c][2] - orbits[c][1]) // 2
        ref = t_centre if tcfg["fit_drift"] else None
        try:
            f = cells.window(lo, hi, seg_of_cell - s0, npc, ref, tcfg)
        except FitFail:
            skipped.append(orbits[c][0])
            continue
        levels = np.zeros((n_seg, 2))
        for s in range(n_seg):
            local = min(max(s - s0, 0), npc - 1)
            for a in range(2):
                lv = f[a]["levels"]
                have = np.flatnonzero(np.isfinite(lv))
                if len(have):
                    levels[s, a] = lv[have[np.argmin(np.abs(have - local))]]
        windows.append(dict(first_orbit=orbits[lo][0], last_orbit=orbits[hi][0],
                            t_centre=int(t_centre), fits=f, levels=levels))
    if not windows:
        raise SystemExit("temperature model: no window could be fitted")
    m = TempModel(smoothed, jumps, windows, tcfg)
    m.tests, m.skipped = tests, skipped
    return m


def residual_step_candidates(model, samples, min_nt, nsigma):
    ok = (samples["good"] & np.isfinite(samples["o1"]) & np.isfinite(samples["o2"]) &
          np.isfinite(samples["sigma1"]) & np.isfinite(samples["sigma2"]) &
          (samples["sigma1"] > 0) & (samples["sigma2"] > 0))
    out = []
    for orb in np.unique(samples["orbit"][ok]):
        sel = np.flatnonzero(ok & (samples["orbit"] == orb))
        if len(sel) < 8:
            continue
        sel = sel[np.argsort(samples["t_center"][sel], kind="stable")]
        t = samples["t_center"][sel]
        mv = model.eval(t)
        best = None
        n = len(sel)
        for axis in range(2):
            r = samples[f"o{axis + 1}"][sel] - mv[axis]
            w = 1.0 / samples[f"sigma{axis + 1}"][sel] ** 2
            if not np.all(np.isfinite(r)):
                continue
            chi = max(math.sqrt(float(np.sum(r * r * w)) / n), 1.0)
            cw, cwr = np.cumsum(w), np.cumsum(w * r)
            k = np.arange(4, n - 4 + 1)        # split before sample k
            bw, bwr = cw[k - 1], cwr[k - 1]
            aw, awr = cw[-1] - bw, cwr[-1] - bwr
            d = awr / aw - bwr / bw
            s = np.sqrt(1.0 / bw + 1.0 / aw) * chi
            z = np.abs(d) / s
            good = (np.abs(d) >= min_nt) & (z >= nsigma)
            if good.any():
                i = int(np.flatnonzero(good)[np.argmax(z[good])])
                if best is None or z[i] > best[0]:
                    best = (z[i], int(t[k[i] - 1] // 2 + t[k[i]] // 2))
        if best is not None:
            out.append(best[1])
    return sorted(out)


def fit_auto(samples, hk_t, hk_v, orbits, candidates, cfg):
    tcfg = cfg["tempmodel"]
    smoothed = Smoothed(hk_t, hk_v, cfg["thermal"])
    m = fit_with_candidates(samples, smoothed, orbits, candidates, cfg)
    if not tcfg["residual_steps"]:
        return m
    before = int(tcfg["candidate_before_s"] * 1e9)
    after = int(tcfg["candidate_after_s"] * 1e9)
    hour = 3_600 * NS
    new = [c for c in residual_step_candidates(m, samples, tcfg["jump_min_nt"], tcfg["jump_nsigma"])
           if not any(x - before <= c <= x + after for x in candidates)
           and not any(abs(j["t"] - c) < hour for j in m.jumps)
           and not any(abs(o[1] - c) < hour or abs(o[2] - c) < hour for o in orbits)]
    if not new:
        return m
    return fit_with_candidates(samples, smoothed, orbits, list(candidates) + new, cfg)


# ------------------------------------------------------------------------ compression
# The feasible-polygon greedy of docs/temperature-model.md §5, in plain Python: it is
# sequential by nature (each sample clips the polygons the previous ones left).

MAX_VERTICES = 16
GRID_TOLERANCE_MARGIN = 0.01


def _clip(poly, tau, lo, hi):
    """Clip the convex polygon poly (list of (a, b)) to lo <= a + b*tau <= hi, in one
    pass over its edges (the two Sutherland-Hodgman passes fused)."""
    v = [a + b * tau for a, b in poly]
    vmin, vmax = min(v), max(v)
    if vmin >= lo and vmax <= hi:
        return poly
    if vmax < lo or vmin > hi:
        return []
    out = []
    n = len(poly)
    for i in range(n):
        p, vp = poly[i], v[i]
        j = i + 1 if i + 1 < n else 0
        vq = v[j]
        if lo <= vp <= hi:
            out.append(p)
        c_lo = (vp < lo) != (vq < lo)
        c_hi = (vp > hi) != (vq > hi)
        if c_lo or c_hi:
            q = poly[j]
            da, db, dv = q[0] - p[0], q[1] - p[1], vq - vp
            s1 = (lo - vp) / dv if c_lo else None
            s2 = (hi - vp) / dv if c_hi else None
            if s1 is not None and s2 is not None and s2 < s1:
                s1, s2 = s2, s1
            for s in (s1, s2):
                if s is not None:
                    out.append((p[0] + s * da, p[1] + s * db))
    ded = []
    for w in out:
        if ded and abs(w[0] - ded[-1][0]) <= 1e-15 and abs(w[1] - ded[-1][1]) <= 1e-21:
            continue
        ded.append(w)
    return ded


def _prune(p):
    while len(p) > MAX_VERTICES:
        n = len(p)
        best, bk = None, 0
        for i in range(n):
            a, b, c = p[i - 1], p[i], p[(i + 1) % n]
            ar = abs((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]))
            if best is None or ar < best:
                best, bk = ar, i
        p = p[:bk] + p[bk + 1:]
    return p


def _project(p, tau):
    v = [a + b * tau for a, b in p]
    return min(v), max(v)


def _chord_point(p, tau, v):
    n = len(p)
    g = [a + b * tau - v for a, b in p]
    pts = []
    for i in range(n):
        ga, gb = g[i], g[(i + 1) % n]
        a, b = p[i], p[(i + 1) % n]
        if ga == 0.0:
            pts.append(a)
        if (ga < 0.0 < gb) or (ga > 0.0 > gb):
            s = ga / (ga - gb)
            pts.append((a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])))
    if not pts:
        q = min(p, key=lambda x: abs(x[0] + x[1] * tau - v))
        bm = q[1]
    else:
        bs = [q[1] for q in pts]
        bm = 0.5 * (min(bs) + max(bs))
    return v - bm * tau, bm


def _centre(p):
    n = len(p)
    return sum(q[0] for q in p) / n, sum(q[1] for q in p) / n


def _compress_piece(ts, y1, y2, eps, start, end, out):
    """One piece between forced breaks; knots (t, o1, o2) appended to out."""
    segs = []
    t0 = ts[0]
    iv = [(y1[0] - eps, y1[0] + eps), (y2[0] - eps, y2[0] + eps)]
    poly = None
    t_last = t0
    ys = (y1, y2)
    for i in range(1, len(ts)):
        t = ts[i]
        yv = (ys[0][i], ys[1][i])
        while True:
            tau = (t - t0) * 1e-9
            if tau == 0.0:
                if poly is not None:
                    new = [_clip(poly[c], 0.0, yv[c] - eps, yv[c] + eps) for c in range(2)]
                    if not new[0] or not new[1]:
                        raise SystemExit(f"compress: samples at {t} differ by more than 2 eps")
                    poly = new
                else:
                    for c in range(2):
                        iv[c] = (max(iv[c][0], yv[c] - eps), min(iv[c][1], yv[c] + eps))
                        if iv[c][0] > iv[c][1]:
                            raise SystemExit(f"compress: samples at {t} differ by more than 2 eps")
                break
            if poly is None:
                poly = []
                for c in range(2):
                    lo, hi = iv[c]
                    ylo, yhi = yv[c] - eps, yv[c] + eps
                    poly.append([(lo, (ylo - lo) / tau), (hi, (ylo - hi) / tau),
                                 (hi, (yhi - hi) / tau), (lo, (yhi - lo) / tau)])
                t_last = t
                break
            new0 = _clip(poly[0], tau, yv[0] - eps, yv[0] + eps)
            new1 = _clip(poly[1], tau, yv[1] - eps, yv[1] + eps) if len(new0) >= 3 else []
            if len(new0) >= 3 and len(new1) >= 3:
                poly = [_prune(new0), _prune(new1)]
                t_last = t
                break
            te = (t_last - t0) * 1e-9
            nxt = [_project(poly[0], te), _project(poly[1], te)]
            segs.append((t0, t_last, poly, iv))
            t0, iv, poly = t_last, nxt, None
    segs.append((t0, t_last, poly, iv))
    lines = [None] * len(segs)
    for j in range(len(segs) - 1, -1, -1):
        s0, se, pl, ivj = segs[j]
        ln = []
        for c in range(2):
            if pl is None:
                ln.append((0.5 * (ivj[c][0] + ivj[c][1]), 0.0))
            elif j == len(segs) - 1:
                ln.append(_centre(pl[c]))
            else:
                ln.append(_chord_point(pl[c], (se - s0) * 1e-9, lines[j + 1][c][0]))
        lines[j] = ln

    def val(ln, t0, t):
        tau = (t - t0) * 1e-9
        return ln[0][0] + ln[0][1] * tau, ln[1][0] + ln[1][1] * tau

    n0 = len(out)
    out.append((start, *val(lines[0], segs[0][0], start)))
    for j in range(1, len(segs)):
        out.append((segs[j][0], lines[j][0][0], lines[j][1][0]))
    if end > out[-1][0]:
        out.append((end, *val(lines[-1], segs[-1][0], end)))
    j = n0 + 1
    while j < len(out):
        if out[j][0] <= out[j - 1][0]:
            del out[j]
        else:
            j += 1


def piece_bounds(t, breaks):
    """Index ranges of the pieces between forced breaks (t < tb and t >= tb)."""
    cuts = np.searchsorted(t, breaks, "left")
    edges = np.unique(np.r_[0, cuts, len(t)])
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if a < b]


def piece_knots(t, o1, o2, breaks, eps, first):
    """Knots of the piece holding the (finite, sorted) samples t: its first knot at the
    previous break (or at its first sample for the first piece), its last at the next
    break - 1 ns (or at its last sample)."""
    kb = int(np.searchsorted(breaks, t[0], "right"))      # breaks <= first sample
    start = int(t[0]) if first or kb == 0 else int(breaks[kb - 1])
    end = int(breaks[kb]) - 1 if kb < len(breaks) else int(t[-1])
    out = []
    _compress_piece(t.tolist(), o1.tolist(), o2.tolist(), eps, start, end, out)
    return out


def compress(t, o1, o2, breaks, tol, margin):
    """Knots (t, O1, O2) of the connected linear table through the finite samples."""
    eps = tol * (1.0 - margin)
    fin = np.isfinite(o1) & np.isfinite(o2)
    t, o1, o2 = t[fin], o1[fin], o2[fin]
    br = np.unique(np.asarray(breaks, np.int64))
    out = []
    for k, (a, b) in enumerate(piece_bounds(t, br)):
        out += piece_knots(t[a:b], o1[a:b], o2[a:b], br, eps, k == 0)
    return out


def table_eval(knots, t):
    """The table at sorted times t as the contract reads it: linear between rows, the
    last row held after the end, NaN before the first. t is cut at the rows, so each
    row interval is one slice."""
    kt = np.array([k[0] for k in knots], np.int64)
    kv = np.array([[k[1], k[2]] for k in knots])
    out = np.full((2, len(t)), np.nan)
    cut = np.searchsorted(t, kt, "left")
    for i in range(len(kt)):
        a, b = cut[i], (cut[i + 1] if i + 1 < len(kt) else len(t))
        if a >= b:
            continue
        if i + 1 < len(kt):
            f = (t[a:b] - kt[i]).astype(float) / float(kt[i + 1] - kt[i])
            for c in range(2):
                out[c, a:b] = kv[i, c] + f * (kv[i + 1, c] - kv[i, c])
        else:
            out[:, a:b] = kv[i][:, None]
    return out


def deviation(knots, t, o, chunk=1 << 20):
    """|table - o| per sample (max over both components), inf before the first row."""
    out = np.empty(len(t))
    for a in range(0, len(t), chunk):
        b = min(a + chunk, len(t))
        oc = o[:, a:b]
        d = np.max(np.abs(table_eval(knots, t[a:b]) - oc), axis=0)
        fin = np.isfinite(oc).all(axis=0)
        d = np.where(fin, d, 0.0)
        d[fin & ~np.isfinite(d)] = np.inf
        out[a:b] = d
    return out


def compress_checked(t, o, breaks, ccfg, grid_t, kinks):
    """Compress on the first sample at or after every grid time (the housekeeping
    times), the samples on both sides of every kink of the model, and the first and
    last sample of every piece; check the bound at every sample of each piece, and
    compress a piece again with the samples that break it added, until none does; then
    one final check of the whole table at every sample."""
    tol = ccfg["tolerance_nt"]
    # 1 % below the tolerance on the grid: the model is smooth between housekeeping
    # times, so the bound then nearly always holds at every sample in one round.
    eps = tol * (1.0 - GRID_TOLERANCE_MARGIN) * (1.0 - ccfg["margin"])
    fin = np.isfinite(o).all(axis=0)
    tf, of = t[fin], o[:, fin]
    br = np.unique(np.asarray(breaks, np.int64))
    grid = np.zeros(len(tf), bool)
    grid[np.clip(np.searchsorted(tf, grid_t, "left"), 0, len(tf) - 1)] = True
    kk = np.searchsorted(tf, kinks, "left")
    grid[np.clip(np.r_[kk, kk - 1], 0, len(tf) - 1)] = True
    knots, rounds = [], 0
    for k, (a, b) in enumerate(piece_bounds(tf, br)):
        grid[a] = grid[b - 1] = True
        while True:
            g = a + np.flatnonzero(grid[a:b])
            kn = piece_knots(tf[g], of[0, g], of[1, g], br, eps, k == 0)
            rounds += 1
            bad = np.flatnonzero(deviation(kn, tf[a:b], of[:, a:b]) > tol)
            if len(bad) == 0:
                break
            grid[a + bad] = True
        knots += kn
    dev = deviation(knots, t, o)
    return knots, dev, rounds, int(grid.sum())


# ----------------------------------------------------------------------------- stages

def run_instrument(sc, inst, days, prior_path, out_dir, cfg, reader, timing):
    def lap(name, t0):
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        timing[f"{sc} {inst} {name}"] = (time.perf_counter() - t0[0], time.process_time() - t0[1], rss)
        return time.perf_counter(), time.process_time()

    t = time.perf_counter(), time.process_time()
    arc = Archive1(days, reader)
    prior = Prior(prior_path)
    n_vec = len(arc.epoch)
    log(f"{sc} {inst}: {len(days)} days, {n_vec} vectors read")
    t = lap("read", t)
    orbits, notes = plan_orbits(arc, cfg)
    for n in notes:
        log(f"  note: {n}")
    parts = []
    for k, o in enumerate(orbits):
        parts.append(orbit_offsets(arc, prior, o, cfg))
        log(f"  offsets: orbit {o[0]} ({k + 1}/{len(orbits)}), "
            f"{int(parts[-1]['good'].sum())}/{len(parts[-1]['good'])} good")
    rows = concat_rows(parts)
    t = lap("offsets", t)
    # Preliminary table: one row per orbit; the first from the archive's first day.
    starts = [(o[0], o[1]) for o in orbits]
    starts[0] = (starts[0][0], min(starts[0][1], arc.first_day_start))
    tl, pl = prior.rows["low"]
    prior_o = (pl[0][9], pl[0][10]) if len(tl) else (0.0, 0.0)
    values = orbit_constant(starts, rows, prior_o, cfg["prelim"]["min_intervals"])
    low = []
    for v in values:
        p = prior_params_at(prior, v["start"])
        p[9], p[10] = v["o"]
        low.append((v["start"], p))
    cal = os.path.join(out_dir, sc, inst, "cal")
    head = [("sc", sc), ("inst", inst), ("version", "1.1.0"), ("kind", "preliminary"),
            ("offset_interpolation", "step"),
            ("parents", os.path.basename(prior_path)),
            ("method", "orbit-constant: mean of the good dynamic offsets in the ROI, previous "
                       "orbit where fewer than min_intervals (scripts/tables_numpy.py)"),
            ("orbits", f"{orbits[0][0]}-{orbits[-1][0]}"),
            ("software", "scripts/tables_numpy.py (NumPy %s, SciPy %s)"
             % (np.__version__, scipy.__version__))]
    write_table(os.path.join(cal, f"{sc}_{inst}_cal_v1.1.0.csv"), head, low, prior)
    t = lap("preliminary", t)

    # Partial orbits at the archive ends (longer than 1 h) get their offsets too.
    t_first, t_last = int(arc.epoch[0]), int(arc.epoch[-1])
    all_orbits = list(orbits)
    extra = []
    first, last = orbits[0], orbits[-1]
    for o in ([(first[0] - 1, t_first, first[1])] if first[1] - t_first > 3600 * NS else []) + \
             ([(last[0] + 1, last[2], t_last + 1)] if t_last - last[2] > 3600 * NS else []):
        extra.append(orbit_offsets(arc, prior, o, cfg))
        all_orbits.append(o)
    all_orbits.sort(key=lambda o: o[1])
    samples = concat_rows(parts + extra)
    end_flag = np.r_[np.zeros(len(rows["t_center"]), np.int64),
                     np.ones(len(samples["t_center"]) - len(rows["t_center"]), np.int64)]
    write_offsets_csv(os.path.join(out_dir, sc, inst, "offsets", f"{sc}_{inst}_offsets_numpy.csv"),
                      samples, end_flag)
    t = lap("end orbits", t)
    tc = cfg["tempmodel"]
    candidates = []
    for _, a, b in all_orbits:
        s = arc.sun_t[np.searchsorted(arc.sun_t, a, "left"):np.searchsorted(arc.sun_t, b, "left")]
        candidates += [c for c in spin_period_steps(s, tc["spin_step_half"], tc["spin_step_min_rel"])
                       if a < c < b]
    model = fit_auto(samples, arc.hk_t, arc.hk_v, all_orbits, candidates, cfg)
    t = lap("temperature model", t)
    ccfg = cfg["compress"]
    jt = set(int(j["t"]) for j in model.jumps)
    breaks = []
    for tb in model.breaks():
        if tb in jt:
            breaks.append(tb)
            continue
        v = model.eval(np.array([tb - 1, tb]))
        step = np.max(np.abs(v[:, 1] - v[:, 0]))
        if not np.isfinite(step) or step > 0.5 * ccfg["tolerance_nt"]:
            breaks.append(tb)
    t_low = arc.epoch[arc.range == 0]
    arc.epoch = arc.b_123 = arc.range = None     # not needed from here on
    o = model.eval(t_low)
    t = lap("model at every sample", t)
    knots, dev, rounds, n_grid = compress_checked(t_low, o, breaks, ccfg, model.sm.t,
                                                  model.kink_times())
    # The model at the first sample after every housekeeping time, for compare_tables.py.
    gi = np.unique(np.clip(np.searchsorted(t_low, model.sm.t), 0, len(t_low) - 1))
    gi = gi[np.isfinite(o[:, gi]).all(axis=0)]
    np.savez(os.path.join(cal, f"{sc}_{inst}_model_numpy.npz"), t=t_low[gi], o1=o[0, gi], o2=o[1, gi])
    max_dev = float(dev.max()) if len(dev) else 0.0
    t = lap("compression", t)
    if max_dev > ccfg["tolerance_nt"]:
        raise SystemExit(f"{sc} {inst}: table deviates by {max_dev} nT")
    kt = np.array([k[0] for k in knots], np.int64)
    ecl = model.is_eclipse(t_low)
    stats = []
    for number, a, b in all_orbits:
        i0, i1 = np.searchsorted(t_low, [a, b])
        stats.append(dict(orbit=number, rows=int(np.count_nonzero((kt >= a) & (kt < b))),
                          max_deviation_nt=float(dev[i0:i1].max()) if i1 > i0 else 0.0,
                          jumps=sum(1 for j in model.jumps if a <= j["t"] < b),
                          eclipse_fraction=float(ecl[i0:i1].mean()) if i1 > i0 else 0.0))
    jumps_text = "; ".join(
        f"{format_utc(j['t'])[0]} orbit {j['orbit_before']}->{j['orbit_after']} "
        f"dO1 {j['d'][0]:+.4f}±{j['sigma'][0]:.4f} dO2 {j['d'][1]:+.4f}±{j['sigma'][1]:.4f} nT"
        for j in model.jumps) or "none"
    low = []
    for k in knots:
        p = prior_params_at(prior, k[0])
        p[9], p[10] = k[1], k[2]
        low.append((k[0], p))
    head = [("sc", sc), ("inst", inst), ("version", "1.2.0"), ("kind", "final"),
            ("offset_interpolation", "linear"), ("parents", os.path.basename(prior_path)),
            ("method", "temperature model: adiabatic (1 degC bins) and eclipse (adaptive bins "
                       ">= 15 points) branches on 7-orbit windows, jumps normalised, mapped "
                       "through T_S(t), compressed to connected linear segments "
                       "(scripts/tables_numpy.py)"),
            ("orbits", f"{all_orbits[0][0]}-{all_orbits[-1][0]}"),
            ("jumps", jumps_text), ("max_deviation_nt", f"{max_dev:.6f}"),
            ("orbit_stats", json.dumps(stats, separators=(",", ":"))),
            ("compression", f"{n_grid} grid samples (housekeeping times), {rounds} piece compressions, "
                            f"checked at {len(t_low)} low-range samples"),
            ("software", "scripts/tables_numpy.py (NumPy %s, SciPy %s)"
             % (np.__version__, scipy.__version__))]
    write_table(os.path.join(cal, f"{sc}_{inst}_cal_v1.2.0.csv"), head, low, prior)
    t = lap("final table", t)
    log(f"{sc} {inst}: final table {len(knots)} low-range rows, max deviation "
        f"{max_dev * 1e3:.2f} pT, {len(model.jumps)} jumps; grid {n_grid} samples, "
        f"{rounds} piece compressions")
    for j in model.jumps:
        log(f"  jump at {format_utc(j['t'])[0]} (orbit {j['orbit_before']} -> {j['orbit_after']}): "
            f"dO1 {j['d'][0] * 1e3:+.1f} ± {j['sigma'][0] * 1e3:.1f} pT, "
            f"dO2 {j['d'][1] * 1e3:+.1f} ± {j['sigma'][1] * 1e3:.1f} pT")
    return n_vec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("l1_root")
    ap.add_argument("out_dir")
    ap.add_argument("--spacecraft", default="mms1,mms2,mms3,mms4")
    ap.add_argument("--instruments", default="afg,dfg")
    ap.add_argument("--reader", choices=["h5py", "netcdf4"], default="h5py")
    ap.add_argument("--profile", metavar="FILE", help="write cProfile statistics to FILE")
    a = ap.parse_args(argv)
    days, priors = scan_archive(a.l1_root)
    want = [(s, i) for s in a.spacecraft.split(",") for i in a.instruments.split(",")]
    todo = [k for k in want if k in days]
    if not todo:
        raise SystemExit(f"no L1 files for {a.spacecraft} {a.instruments} under {a.l1_root}")
    prof = cProfile.Profile() if a.profile else None
    if prof:
        prof.enable()
    timing = {}
    t0 = time.perf_counter()
    n = 0
    for sc, inst in todo:
        if (sc, inst) not in priors:
            raise SystemExit(f"no prior calibration for {sc} {inst} under {a.l1_root}")
        n += run_instrument(sc, inst, days[(sc, inst)], priors[(sc, inst)], a.out_dir, CFG,
                            a.reader, timing)
    wall = time.perf_counter() - t0
    if prof:
        prof.disable()
        prof.dump_stats(a.profile)
    log(f"  {'stage':40s} {'wall s':>7s} {'CPU s':>7s}   peak RSS so far")
    for k, (v, c, rss) in timing.items():
        log(f"  {k:40s} {v:7.2f} {c:7.2f}   {rss:6.0f} MiB")
    log(f"total {wall:.1f} s for {n} vectors ({n / wall:.0f} vectors/s)")


if __name__ == "__main__":
    main()
