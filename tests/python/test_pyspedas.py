"""pySPEDAS 2.x loads our L2 and L2pre CDF files offline from a local
MMS_DATA_DIR (no_update=True): the tplot variables _bvec/_btot exist, flagged
samples are NaN, the values equal ours, and the log has no warnings about our
files. The products are made by the fgmcal binary from simulated archives."""
import logging
import os
import subprocess
from pathlib import Path

import cdflib
import numpy as np
import pytest

from conftest import ROOT

BIN = os.environ.get("FGMCAL_BIN", str(ROOT / "target" / "debug" / "fgmcal"))


def fgmcal(*args):
    subprocess.run([BIN, *map(str, args)], check=True, stdout=subprocess.DEVNULL)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("mms_data")
    # L2 (AFG) and L2pre AFG from the committed 1x archive.
    l1 = ROOT / "testdata" / "sim1x" / "l1"
    fgmcal("offsets", "--l1", l1, "--out", out)
    fgmcal("products", "--level", "l2pre", "--l1", l1, "--out", out, "--format", "cdf")
    fgmcal("tables", "--offsets", out, "--l1", l1, "--out", out)
    fgmcal("products", "--level", "l2", "--l1", l1, "--out", out, "--format", "cdf")
    # L2pre DFG from a small simulated archive with both instruments.
    sim = tmp_path_factory.mktemp("sim")
    fgmcal("simulate", "--out", sim, "--phase", "1x", "--start", "2016-07-01", "--days", "3",
           "--spacecraft", "mms1", "--instruments", "dfg", "--seed", "7",
           "--rate-slow", "0.5", "--rate-fast", "1")
    fgmcal("offsets", "--l1", sim / "l1", "--out", out)
    fgmcal("products", "--level", "l2pre", "--l1", sim / "l1", "--out", out, "--format", "cdf")
    os.environ["MMS_DATA_DIR"] = str(out)
    # pySPEDAS reads MMS_DATA_DIR when first imported; another test may have
    # imported it already, so set its configuration as the variable would.
    from pyspedas.projects.mms.config import CONFIG
    CONFIG["local_data_dir"] = str(out)
    return out


def load(caplog, **kw):
    import pyspedas
    from pyspedas import get_data

    with caplog.at_level(logging.WARNING):
        names = pyspedas.projects.mms.fgm(trange=["2016-07-02", "2016-07-03"], probe="1",
                                          data_rate="srvy", no_update=True, **kw)
    return names, get_data


def ours(path, var):
    c = cdflib.CDF(str(path))
    b = c.varget(var).astype(np.float64)
    flag = c.varget(var.replace("_b_gse_", "_flag_"))
    b[b <= -1e30] = np.nan
    b[flag != 0] = np.nan
    return b, flag


@pytest.mark.parametrize("level,inst", [("l2", "fgm"), ("l2pre", "afg"), ("l2pre", "dfg")])
def test_pyspedas_loads_our_files(data_dir, caplog, level, inst):
    kw = {"level": level}
    if level == "l2pre":
        kw["instrument"] = inst
    names, get_data = load(caplog, **kw)
    p = f"mms1_{inst}"
    for v in (f"{p}_b_gse_srvy_{level}_bvec", f"{p}_b_gse_srvy_{level}_btot"):
        assert v in names, (v, names)
    files = sorted((data_dir / "mms1" / inst / "srvy" / level / "2016" / "07").glob(f"*_20160702_v*.cdf"))
    assert len(files) == 1, files
    b, flag = ours(files[0], f"{p}_b_gse_srvy_{level}")
    t, vec = get_data(f"{p}_b_gse_srvy_{level}_bvec")
    _, tot = get_data(f"{p}_b_gse_srvy_{level}_btot")
    assert vec.shape[0] == b.shape[0]
    np.testing.assert_array_equal(np.isnan(vec), np.isnan(b[:, :3]))
    np.testing.assert_allclose(vec, b[:, :3], rtol=0, atol=0, equal_nan=True)
    np.testing.assert_allclose(tot, b[:, 3], rtol=0, atol=0, equal_nan=True)
    assert (flag != 0).any() and np.isnan(vec[flag != 0]).all(), "flagged samples must become NaN"
    ours_warned = [r.getMessage() for r in caplog.records
                   if r.levelno >= logging.WARNING and ("mms1_" in r.getMessage() or "fill" in r.getMessage().lower())]
    assert not ours_warned, ours_warned
