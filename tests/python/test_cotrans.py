"""GSE -> GSM of fgmcal against pySPEDAS cotrans (the community reference).

Runs the Rust example `examples/calibrate_gsm.rs` (through `$FGMCAL_CARGO`, default
`cargo`, from the crate root) at epochs across 2015-2026 and compares its GSM vectors
with `pyspedas.cotrans_tools.cotrans_lib.subgse2gsm` and with the public
`pyspedas.cotrans` on a tplot variable. Required: max relative difference < 1e-6.

TT2000 values come from cdflib (independent of fgmcal's leap-second table); pySPEDAS
gets the same instants as Unix seconds.
"""

import os
import subprocess
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pytest

cdflib = pytest.importorskip("cdflib")
pyspedas = pytest.importorskip("pyspedas")
from pyspedas.cotrans_tools.cotrans_lib import subgse2gsm  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
CARGO = os.environ.get("FGMCAL_CARGO", "cargo")
TOL = 1e-6

# (year, month, day, hour, minute, second, microsecond): 12 epochs, 2015-2026, including
# both sides of the 2016-12-31 leap second, a leap day, the 2020 and 2025 IGRF epochs
# and the 2025-2030 secular-variation branch.
EPOCHS = [
    (2015, 3, 17, 4, 13, 0, 250000),
    (2015, 10, 16, 13, 5, 24, 500000),
    (2016, 6, 21, 0, 0, 0, 1),
    (2016, 12, 31, 23, 59, 59, 999000),
    (2017, 1, 1, 0, 0, 0, 500000),
    (2018, 9, 9, 18, 45, 33, 123456),
    (2020, 1, 1, 0, 0, 0, 0),
    (2020, 2, 29, 12, 0, 0, 0),
    (2022, 12, 21, 6, 30, 15, 750000),
    (2024, 12, 31, 23, 59, 30, 0),
    (2025, 7, 4, 9, 8, 7, 654321),
    (2026, 8, 15, 21, 7, 42, 987654),
]

VECTORS = np.array(
    [
        [10.0, -20.0, 30.0],
        [-5000.0, 1200.0, 35000.0],
        [0.3, 0.1, -0.7],
        [65000.0, -12000.0, -4000.0],
    ]
)


def tt2000(e):
    y, mo, d, h, mi, s, us = e
    return int(cdflib.cdfepoch.compute_tt2000([y, mo, d, h, mi, s, us // 1000, us % 1000, 0]))


def unix(e):
    y, mo, d, h, mi, s, us = e
    return datetime(y, mo, d, h, mi, s, us, tzinfo=timezone.utc).timestamp()


def run_rust(rows, mode=None):
    args = [CARGO, "run", "--quiet", "--example", "calibrate_gsm", "--"]
    if mode:
        args.append(mode)
    for t, v in rows:
        args += [str(t)] + [repr(float(x)) for x in v]
    out = subprocess.run(args, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert len(lines) == len(rows)
    res = []
    for line, (t, _) in zip(lines, rows):
        f = line.split()
        assert int(f[0]) == t
        res.append([float(x) for x in f[2:5]])
    return np.array(res), [ln.split()[1] for ln in lines]


def rel(a, b):
    return np.max(np.abs(a - b), axis=1) / np.linalg.norm(b, axis=1)


@pytest.fixture(scope="module")
def rust_gsm():
    rows = [(tt2000(e), v) for e in EPOCHS for v in VECTORS]
    return run_rust(rows)


def test_utc_of_tt2000_matches_cdflib(rust_gsm):
    _, utc = rust_gsm
    for k, e in enumerate(EPOCHS):
        y, mo, d, h, mi, s, us = e
        want = f"{y:04d}-{mo:02d}-{d:02d}T{h:02d}:{mi:02d}:{s:02d}.{us:06d}000Z"
        assert utc[k * len(VECTORS)] == want


def test_gsm_matches_subgse2gsm(rust_gsm):
    ours, _ = rust_gsm
    times = np.repeat([unix(e) for e in EPOCHS], len(VECTORS))
    data = np.tile(VECTORS, (len(EPOCHS), 1))
    ref = subgse2gsm(list(times), data, quiet=True)
    r = rel(ours, ref)
    print(f"max relative difference vs subgse2gsm: {r.max():.3e}")
    assert r.max() < TOL, r
    # X is untouched and the rotation keeps length.
    assert np.array_equal(ours[:, 0], data[:, 0])
    assert np.allclose(np.linalg.norm(ours, axis=1), np.linalg.norm(data, axis=1), rtol=1e-14)


def test_gsm_matches_cotrans_on_tplot_variable(rust_gsm):
    from pyspedas import cotrans, get_data, store_data

    ours, _ = rust_gsm
    times = np.array([unix(e) for e in EPOCHS])
    worst = 0.0
    for j, v in enumerate(VECTORS):
        store_data("fgmcal_b_gse", data={"x": times, "y": np.tile(v, (len(EPOCHS), 1))})
        cotrans("fgmcal_b_gse", "fgmcal_b_gsm", coord_in="gse", coord_out="gsm")
        ref = np.asarray(get_data("fgmcal_b_gsm").y, dtype=float)
        r = rel(ours[j :: len(VECTORS)], ref)
        worst = max(worst, r.max())
    print(f"max relative difference vs cotrans: {worst:.3e}")
    assert worst < TOL


def test_positions_gsm_matches_cotrans():
    # Positions go through calibrate::positions (f32 output, as stored).
    epochs = sorted(EPOCHS)
    pos = np.array([[60000.0, -35000.0, 12000.0]] * len(epochs))
    pos[:, 1] += np.arange(len(epochs)) * 1000.0
    rows = [(tt2000(e), p) for e, p in zip(epochs, pos)]
    ours, _ = run_rust(rows, mode="--positions")
    ref = subgse2gsm([unix(e) for e in epochs], pos, quiet=True)
    r = rel(ours, ref)
    print(f"max relative difference of r_gsm (f32) vs subgse2gsm: {r.max():.3e}")
    assert r.max() < TOL


def test_dense_series_matches_subgse2gsm():
    """The interpolating clock used inside `calibrate` (series of increasing times):
    16 S/s-like times with sub-second offsets across a UTC midnight, plus runs on
    other days, one of them ending just before the 2016-12-31 leap second."""
    rng = np.random.default_rng(5)
    starts = [
        (2015, 8, 1, 23, 58, 0, 0),
        (2016, 12, 31, 23, 57, 0, 0),
        (2019, 5, 5, 11, 0, 0, 0),
        (2025, 12, 31, 23, 59, 0, 0),
    ]
    rows, unix_t, data = [], [], []
    for st in starts:
        t_tt = tt2000(st)
        t_ux = unix(st)
        # ~3 minutes at 16 S/s, thinned: every 37th sample plus jitter (whole µs).
        offs_us = np.arange(0, 179_000_000, 62_500 * 37) + rng.integers(0, 1000, 78)
        for o in offs_us:
            v = rng.uniform(-40000, 40000, 3)
            rows.append((t_tt + int(o) * 1000, v))
            unix_t.append(t_ux + o * 1e-6)
            data.append(v)
    ours, utc = run_rust(rows, mode="--series")
    ref = subgse2gsm(unix_t, np.array(data), quiet=True)
    r = rel(ours, ref)
    print(f"max relative difference, interpolating clock vs subgse2gsm: {r.max():.3e} over {len(rows)} vectors")
    assert r.max() < TOL
    # None of these times falls inside the leap second (pySPEDAS cannot represent it).
    assert not any(":60." in u for u in utc)


REALDATA = ROOT.parent / "shared" / "realdata" / "mms1_fgm_brst_l2_20151016130524_v4.18.1.cdf"


@pytest.mark.skipif(not REALDATA.exists(), reason="shared/realdata not beside the crate")
def test_real_mms_l2_gse_to_gsm_convention():
    """The SDC's own GSE and GSM vectors in a real L2 file: our rotation reproduces
    its GSM to ~2e-4 relative (the SDC uses another solar ephemeris and IGRF
    generation, ~0.01 degree); a sign or axis error would show at the 1e-1 level."""
    c = cdflib.CDF(str(REALDATA))
    t = c.varget("Epoch")
    gse = c.varget("mms1_fgm_b_gse_brst_l2")[:, :3].astype(float)
    gsm = c.varget("mms1_fgm_b_gsm_brst_l2")[:, :3].astype(float)
    idx = np.linspace(0, len(t) - 1, 15).astype(int)
    ours, _ = run_rust([(int(t[i]), gse[i]) for i in idx])
    r = rel(ours, gsm[idx])
    print(f"real L2 file: max relative difference of GSM vs the SDC's: {r.max():.3e}")
    assert r.max() < 1e-3
