"""Cross-checks of the in-house CDF codec against cdflib and pycdfpp.

Run from the crate root: /work/venv/bin/python -m pytest tests/python/test_cdf_codec.py
The Rust side runs through `$FGMCAL_CARGO run --quiet --example ...` (default `cargo`).
The real file defaults to ../shared/realdata/... beside the crate; override with
FGMCAL_CDF_REALFILE.
"""
import os
import pathlib
import subprocess

import cdflib
import cdflib.xarray
import numpy as np
import pycdfpp
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
REAL = pathlib.Path(
    os.environ.get(
        "FGMCAL_CDF_REALFILE",
        ROOT.parent / "shared/realdata/mms1_fgm_brst_l2_20151016130524_v4.18.1.cdf",
    )
)
CARGO = os.environ.get("FGMCAL_CARGO", "cargo")
N = 1000


def run_example(name, *args):
    subprocess.run([CARGO, "run", "--quiet", "--example", name, "--", *map(str, args)], cwd=ROOT, check=True)


def same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype.kind in "fc" and b.dtype.kind in "fc":
        return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)


def cdflib_compare(orig_path, copy_path, check_block_factor=True):
    a = cdflib.CDF(str(orig_path))
    b = cdflib.CDF(str(copy_path), validate=True)  # validate: MD5 if present
    ia, ib = a.cdf_info(), b.cdf_info()
    assert ia.zVariables + ia.rVariables == ib.zVariables
    assert [list(x)[0] for x in ia.Attributes] == [list(x)[0] for x in ib.Attributes]
    ga, gb = a.globalattsget(), b.globalattsget()
    assert list(ga) == list(gb)
    for name in ga:
        assert len(ga[name]) == len(gb[name])
        for ea, eb in zip(ga[name], gb[name]):
            assert same(ea, eb), name
        for i in range(len(ga[name])):
            assert a.attget(name, i).Data_Type == b.attget(name, i).Data_Type, name
    for v in ia.zVariables + ia.rVariables:
        va, vb = a.varinq(v), b.varinq(v)
        keys = ["Data_Type", "Num_Elements", "Dim_Sizes", "Rec_Vary", "Compress", "Last_Rec"]
        if check_block_factor:
            keys.append("Block_Factor")
        for k in keys:
            assert getattr(va, k) == getattr(vb, k), (v, k)
        assert same(va.Pad, vb.Pad), v
        assert same(a.varget(v), b.varget(v)), v
        aa, ab = a.varattsget(v), b.varattsget(v)
        assert list(aa) == list(ab), v
        for k in aa:
            assert same(aa[k], ab[k]), (v, k)
            assert a.attget(k, v).Data_Type == b.attget(k, v).Data_Type, (v, k)


def pycdfpp_compare(orig_path, copy_path):
    a, b = pycdfpp.load(str(orig_path)), pycdfpp.load(str(copy_path))
    assert list(a.keys()) == list(b.keys())
    assert list(a.attributes.keys()) == list(b.attributes.keys())
    for name in a.attributes.keys():
        x, y = a.attributes[name], b.attributes[name]
        assert len(x) == len(y), name
        for i in range(len(x)):
            assert x.type(i) == y.type(i), name
            assert same(x[i], y[i]), name
    for v in a.keys():
        x, y = a[v], b[v]
        assert x.type == y.type and x.shape == y.shape and x.is_nrv == y.is_nrv, v
        assert x.compression == y.compression, v
        assert same(x.values, y.values), v
        assert list(x.attributes.keys()) == list(y.attributes.keys()), v
        for k in x.attributes.keys():
            assert x.attributes[k].type() == y.attributes[k].type(), (v, k)
            assert same(x.attributes[k].value, y.attributes[k].value), (v, k)


@pytest.fixture(scope="module")
def real_copy(tmp_path_factory):
    assert REAL.exists(), f"real file missing: {REAL}"
    out = tmp_path_factory.mktemp("rw") / "copy.cdf"
    run_example("cdf_rewrite", REAL, out)
    return out


def test_rewrite_real_cdflib(real_copy):
    cdflib_compare(REAL, real_copy)
    b = cdflib.CDF(str(real_copy))
    assert b.varget("mms1_fgm_stemp_brst_l2")[0] == np.float32(-10.608034)
    assert b.cdf_info().Checksum


def test_rewrite_real_pycdfpp(real_copy):
    pycdfpp_compare(REAL, real_copy)


# ---- a Rust-written file with every type ----

SCALARS = {
    "s_int1": ("CDF_INT1", np.int8, lambda i: ((i % 200) - 100).astype(np.int8), -128),
    "s_int2": ("CDF_INT2", np.int16, lambda i: (i * 30 - 15000).astype(np.int16), -32768),
    "s_int4": ("CDF_INT4", np.int32, lambda i: (i * 100000 - 7).astype(np.int32), -2147483648),
    "s_int8": ("CDF_INT8", np.int64, lambda i: i * 10_000_000_000 - 1, np.iinfo(np.int64).min),
    "s_uint1": ("CDF_UINT1", np.uint8, lambda i: (i % 250).astype(np.uint8), 255),
    "s_uint2": ("CDF_UINT2", np.uint16, lambda i: (i * 60).astype(np.uint16), 65535),
    "s_uint4": ("CDF_UINT4", np.uint32, lambda i: (i * 4_000_000).astype(np.uint32), 4294967295),
    "s_float": ("CDF_FLOAT", np.float32, lambda i: i.astype(np.float32) / np.float32(3.0), np.float32(-1e31)),
    "s_double": ("CDF_DOUBLE", np.float64, lambda i: i / 7.0, -1e31),
    "s_byte": ("CDF_BYTE", np.int8, lambda i: (i % 100).astype(np.int8), -128),
    "s_epoch": ("CDF_EPOCH", np.float64, lambda i: 63_600_000_000_000.0 + i * 125.0, -1e31),
}

GLOBAL_TYPES = {
    "Project": "CDF_CHAR", "TEXT": "CDF_CHAR", "g_int1": "CDF_INT1", "g_int2": "CDF_INT2",
    "g_int4": "CDF_INT4", "g_int8": "CDF_INT8", "g_uint1": "CDF_UINT1", "g_uint2": "CDF_UINT2",
    "g_uint4": "CDF_UINT4", "g_real4": "CDF_REAL4", "g_real8": "CDF_REAL8", "g_float": "CDF_FLOAT",
    "g_double": "CDF_DOUBLE", "g_byte": "CDF_BYTE", "g_epoch": "CDF_EPOCH", "g_tt2000": "CDF_TIME_TT2000",
}


def expected():
    i = np.arange(N, dtype=np.int64)
    k = np.arange(N * 4, dtype=np.int64)
    e = {
        "Epoch": ("CDF_TIME_TT2000", 498272793048243059 + i * 7_812_500),
        "b_gse": ("CDF_REAL4", (((k * 37) % 1000).astype(np.float32) * np.float32(0.125) - np.float32(60.0)).reshape(N, 4)),
        "matrix": ("CDF_REAL8", (np.arange(N * 6) * 0.5 - 3.0).reshape(N, 2, 3)),
        "nrv_vec": ("CDF_INT4", np.array([1, -2, 3], dtype=np.int32)),
    }
    for name, (t, dt, f, _) in SCALARS.items():
        e[name] = (t, np.asarray(f(i), dtype=dt))
    return e


@pytest.fixture(scope="module", params=["flat", "nested"])
def sample(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("sample") / f"sample_{request.param}.cdf"
    if request.param == "nested":
        run_example("cdf_sample", out, "--nested")
    else:
        run_example("cdf_sample", out)
    return out


def test_sample_cdflib(sample):
    f = cdflib.CDF(str(sample), validate=True)
    info = f.cdf_info()
    assert info.Majority == "Row_major" and info.Encoding == 6 and info.Checksum
    for name, (t, want) in expected().items():
        vi = f.varinq(name)
        assert vi.Data_Type_Description == t, name
        assert same(f.varget(name), want), name
        if name in SCALARS or name in ("Epoch", "b_gse"):
            assert f.attget("FILLVAL", name).Data_Type == t, name  # FILLVAL in the variable's type
    for name, (_, dt, _, fill) in SCALARS.items():
        assert f.varattsget(name)["FILLVAL"] == dt(fill), name
    assert f.varinq("b_gse").Compress == 6
    assert f.varinq("matrix").Compress == 9
    assert f.varinq("Epoch").Compress == 0
    assert f.varinq("empty_b").Last_Rec == -1  # zero-record variable
    assert np.asarray(f.varget("empty_b")).shape == (0, 4)
    assert list(f.varget("label_b_gse")) == ["Bx GSE    ", "By GSE    ", "Bz GSE    ", "Bt        "]
    lab = f.varinq("label_b_gse")
    assert lab.Num_Elements == 10 and lab.Dim_Sizes == [4] and not lab.Rec_Vary
    g = f.globalattsget()
    assert g["TEXT"] == ["first entry", "second entry"]
    assert same(g["g_real4"][0], np.array([1.5, -2.25], dtype=np.float32))
    assert g["g_tt2000"][0] == 498272793048243059
    for name, t in GLOBAL_TYPES.items():
        assert f.attget(name, 0).Data_Type == t, name


def test_sample_xarray(sample):
    ds = cdflib.xarray.cdf_to_xarray(str(sample), to_datetime=False, fillval_to_nan=False)
    for name, (_, want) in expected().items():
        assert same(ds[name].values, want), name
    assert list(ds["b_gse"].dims) == ["Epoch", "dim0"] or ds["b_gse"].dims[0] == "Epoch"
    assert list(ds["label_b_gse"].values) == ["Bx GSE    ", "By GSE    ", "Bz GSE    ", "Bt        "]


def test_sample_pycdfpp(sample):
    c = pycdfpp.load(str(sample))
    for name, (t, want) in expected().items():
        v = c[name]
        assert str(v.type).endswith(t), name
        got = np.asarray(v.values)
        if got.dtype.names:  # pycdfpp wraps time types in a one-field record
            got = got[got.dtype.names[0]]
        if name == "nrv_vec":
            got = got.reshape(-1)
        assert same(got, want), name
        if "FILLVAL" in v.attributes:
            assert str(v.attributes["FILLVAL"].type()).endswith(t), name
    assert str(c["b_gse"].compression).endswith("gzip_compression")
    assert c["label_b_gse"].is_nrv
    assert c["empty_b"].shape == (0, 4)
    assert [s for s in np.asarray(c["label_b_gse"].values_encoded).reshape(-1)] == [
        "Bx GSE    ", "By GSE    ", "Bz GSE    ", "Bt        "]
    for name, t in GLOBAL_TYPES.items():
        assert str(c.attributes[name].type(0)).endswith(t), name
    assert c.attributes["TEXT"][1] == "second entry"


# ---- files written by cdflib: column-major, sparse records, whole-file compression ----

def write_cdflib_file(path, majority, compressed_file, sparse):
    spec = {"Majority": majority, "Checksum": True, "Compressed": compressed_file}
    with cdflib.cdfwrite.CDF(str(path), cdf_spec=spec, delete=True) as w:
        w.write_globalattrs({"Project": {0: "test"}, "Num": {0: [np.int16(3), np.int16(4)]}})
        recs = 300
        data = (np.arange(recs * 6, dtype=np.float32) * 0.5).reshape(recs, 2, 3)
        w.write_var(
            {"Variable": "m", "Data_Type": cdflib.cdfwrite.CDF.CDF_REAL4, "Num_Elements": 1,
             "Rec_Vary": True, "Dim_Sizes": [2, 3], "Compress": 6, "Block_Factor": 64},
            var_attrs={"FILLVAL": [np.float32(-1e31), "CDF_REAL4"]}, var_data=data)
        t = np.arange(recs, dtype=np.int64) * 1000
        w.write_var(
            {"Variable": "t", "Data_Type": cdflib.cdfwrite.CDF.CDF_TIME_TT2000, "Num_Elements": 1,
             "Rec_Vary": True, "Dim_Sizes": []}, var_data=t)
        if sparse:
            recnums = [0, 1, 2, 10, 11, 40]
            vals = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
            w.write_var(
                {"Variable": "sp", "Data_Type": cdflib.cdfwrite.CDF.CDF_REAL8, "Num_Elements": 1,
                 "Rec_Vary": True, "Dim_Sizes": [], "Sparse": sparse, "Pad": np.array([-7.0])},
                var_data=[recnums, vals])


@pytest.mark.parametrize(
    "majority,compressed_file,sparse",
    [("Column_major", False, None), ("Column_major", True, None), ("Row_major", False, "pad_sparse"),
     ("Row_major", False, "prev_sparse")],
)
def test_cdflib_written_files(tmp_path, majority, compressed_file, sparse):
    src = tmp_path / "src.cdf"
    write_cdflib_file(src, majority, compressed_file, sparse)
    out = tmp_path / "copy.cdf"
    run_example("cdf_rewrite", src, out)
    a, b = cdflib.CDF(str(src)), cdflib.CDF(str(out), validate=True)
    for v in a.cdf_info().zVariables:
        assert same(a.varget(v), b.varget(v)), v
    # Record 7 as stored (cdflib writes the C-order bytes); column-major means
    # the first index varies fastest.
    order = "F" if majority == "Column_major" else "C"
    assert same(b.varget("m")[7], (np.arange(6, dtype=np.float32) * 0.5 + 21.0).reshape(2, 3, order=order))
    p = pycdfpp.load(str(src))
    assert same(np.asarray(p["m"].values), b.varget("m"))
    if sparse:
        sp = b.varget("sp")
        assert sp[10] == 4.0 and sp[40] == 6.0
        assert sp[5] == (-7.0 if sparse == "pad_sparse" else 3.0)
