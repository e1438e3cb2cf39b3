"""xarray, h5py, cdflib and pycdfpp open every product format; the variables,
dims, dtypes, FILLVAL types and ISTP attributes follow schemas/l2.json and the
attribute set of the real MMS FGM L2 file; the formats agree value for value."""
import json
from pathlib import Path

import cdflib
import cdflib.xarray
import h5py
import numpy as np
import pycdfpp
import pytest
import xarray as xr

from conftest import REALFILE, ROOT

SCHEMA = json.loads((ROOT / "schemas" / "l2.json").read_text())
CASES = [
    ("mms1/fgm/srvy/l2/2016/07/mms1_fgm_srvy_l2_20160702_v1.3.0", "mms1_fgm", "l2"),
    ("mms1/dfg/srvy/l2pre/2016/07/mms1_dfg_srvy_l2pre_20160702_v1.3.0", "mms1_dfg", "l2pre"),
]
NP = {"float32": np.float32, "uint32": np.uint32, "uint8": np.uint8, "tt2000": np.int64}


def names(p, lvl):
    return {v["name"].replace("{p}", p).replace("{lvl}", lvl): v for v in SCHEMA["variables"]}


def real_to_ours(name, p, lvl):
    return name.replace("mms1_fgm_", p + "_").replace("_brst_l2", f"_srvy_{lvl}")


@pytest.fixture(scope="module")
def real():
    return cdflib.CDF(str(REALFILE))


@pytest.mark.parametrize("stem,p,lvl", CASES)
def test_xarray_netcdf(sample_products, stem, p, lvl):
    ds = xr.open_dataset(sample_products / f"{stem}.nc", mask_and_scale=False)
    expect = names(p, lvl)
    assert set(expect) <= set(ds.variables), set(expect) - set(ds.variables)
    for n, spec in expect.items():
        v = ds[n]
        assert list(v.dims) == spec["dims"], n
        if spec["type"] in NP:
            assert v.dtype == NP[spec["type"]], (n, v.dtype)
            if "FILLVAL" in v.attrs:
                assert np.asarray(v.attrs["FILLVAL"]).dtype == v.dtype, n
                assert np.asarray(v.attrs["VALIDMIN"]).dtype == v.dtype, n
    for k in ["Project", "Source_name", "Discipline", "Data_type", "Descriptor", "Data_version",
              "Logical_file_id", "Logical_source", "Logical_source_description", "Mission_group",
              "PI_name", "PI_affiliation", "TEXT", "Instrument_type", "Generated_by",
              "Generation_date", "Parents"]:
        assert k in ds.attrs, k
    assert ds.attrs["Logical_file_id"] == Path(stem).name
    # With masking, the fill sample becomes NaN.
    dm = xr.open_dataset(sample_products / f"{stem}.nc")
    assert np.isnan(dm[f"{p}_b_gse_srvy_{lvl}"].values[10]).all()


@pytest.mark.parametrize("stem,p,lvl", CASES)
def test_istp_attributes_cover_the_real_file(sample_products, real, stem, p, lvl):
    ours = cdflib.CDF(str(sample_products / f"{stem}.cdf"))
    info = real.cdf_info()
    our_vars = set(ours.cdf_info().zVariables)
    for rv in info.zVariables:
        ov = real_to_ours(rv, p, lvl)
        assert ov in our_vars, ov
        missing = set(real.varattsget(rv)) - set(ours.varattsget(ov))
        assert not missing, (ov, missing)
        rt, ot = real.varinq(rv).Data_Type_Description, ours.varinq(ov).Data_Type_Description
        # The real file stores some scalars as CDF_FLOAT; REAL4 is the same type.
        assert rt.replace("CDF_FLOAT", "CDF_REAL4") == ot.replace("CDF_FLOAT", "CDF_REAL4"), ov
    missing = set(real.globalattsget()) - set(ours.globalattsget())
    assert not missing, missing


@pytest.mark.parametrize("stem,p,lvl", CASES)
def test_formats_agree(sample_products, stem, p, lvl):
    nc = xr.open_dataset(sample_products / f"{stem}.nc", mask_and_scale=False)
    cd = cdflib.CDF(str(sample_products / f"{stem}.cdf"))
    pp = pycdfpp.load(str(sample_products / f"{stem}.cdf"))
    h5 = h5py.File(sample_products / f"{stem}.h5", "r")
    for n, spec in names(p, lvl).items():
        a = nc[n].values
        if spec["type"] == "string":
            labels = [s.strip() for s in cd.varget(n)]
            assert labels == spec["values"], n
            assert [x.decode() if isinstance(x, bytes) else x for x in h5[n][()]] == spec["values"]
            continue
        b = cd.varget(n)
        c = np.asarray(pp[n].values) if spec["type"] != "tt2000" else np.asarray(pp[n].values).astype("datetime64[ns]").astype(np.int64)
        d = h5[n][()]
        assert b.dtype == a.dtype and d.dtype == a.dtype, n
        np.testing.assert_array_equal(a, b, err_msg=n)
        np.testing.assert_array_equal(a, d, err_msg=n)
        if spec["type"] != "tt2000":
            np.testing.assert_array_equal(a, c, err_msg=n)
        for k, av in nc[n].attrs.items():
            if k == "_FillValue":  # NetCDF only, equal to FILLVAL
                assert av == nc[n].attrs["FILLVAL"], n
                continue
            cv = cd.varattsget(n)[k]
            if isinstance(av, str):
                assert cv == av, (n, k)
            else:
                np.testing.assert_array_equal(np.asarray(cv), np.asarray(av), err_msg=f"{n}.{k}")
                assert np.asarray(cv).dtype == np.asarray(av).dtype, (n, k)
            hv = h5[n].attrs[k]
            if isinstance(av, str):
                assert (hv.decode() if isinstance(hv, bytes) else hv) == av, (n, k)
            else:
                np.testing.assert_array_equal(np.asarray(hv), np.asarray(av), err_msg=f"h5 {n}.{k}")
    # cdflib's xarray front end reads the same values.
    xa = cdflib.xarray.cdf_to_xarray(str(sample_products / f"{stem}.cdf"), to_datetime=False, fillval_to_nan=False)
    for n in (f"{p}_b_gse_srvy_{lvl}", f"{p}_flag_srvy_{lvl}", f"{p}_stemp_srvy_{lvl}"):
        np.testing.assert_array_equal(np.asarray(xa[n].values), nc[n].values, err_msg=f"cdf_to_xarray {n}")
    assert cd.globalattsget()["Parents"] == ["NC>mms1_afg_srvy_l1_20160702_v1.0.0", "CSV>mms1_afg_cal_v1.3.0"]
