"""CDF files of every feature and data type, with a reference reading of each.

Usage: make_cdf_features.py OUTDIR

Writes OUTDIR/*.cdf and OUTDIR/manifest.json. Files come from cdflib and
pycdfpp where they can write the feature; CDF 2.x files and Huffman /
adaptive-Huffman compression (which no installed tool writes) come from the
small writer below (cdf_hand.py), made to the CDF internal format. Each
variable's reference values are those of cdflib where cdflib reads the
file, else pycdfpp, else (Huffman only) the values the writer was given;
the manifest says which. tests/it/cdf/features.rs reads every file with
fgmcal and compares variable by variable, record by record, byte for byte.
"""

import json
import os
import sys

import cdflib
import numpy as np
import pycdfpp
from cdflib.cdfwrite import CDF as W

sys.path.insert(0, os.path.dirname(__file__))
import cdf_hand  # noqa: E402

N = 300
RNG = np.random.default_rng(19)

# (CDF type code, name, numpy dtype) of the numeric types.
NUMERIC = [
    (1, "CDF_INT1", np.int8),
    (2, "CDF_INT2", np.int16),
    (4, "CDF_INT4", np.int32),
    (8, "CDF_INT8", np.int64),
    (11, "CDF_UINT1", np.uint8),
    (12, "CDF_UINT2", np.uint16),
    (14, "CDF_UINT4", np.uint32),
    (21, "CDF_REAL4", np.float32),
    (22, "CDF_REAL8", np.float64),
    (31, "CDF_EPOCH", np.float64),
    (33, "CDF_TIME_TT2000", np.int64),
    (41, "CDF_BYTE", np.int8),
    (44, "CDF_FLOAT", np.float32),
    (45, "CDF_DOUBLE", np.float64),
]
V2_CODES = {1, 2, 4, 11, 12, 14, 21, 22, 31, 41, 44, 45}


def values(code, dt, n, dims):
    shape = (n,) + tuple(dims)
    if np.issubdtype(dt, np.integer):
        info = np.iinfo(dt)
        v = RNG.integers(info.min, info.max, size=shape, dtype=dt, endpoint=True)
        flat = v.reshape(-1)
        flat[:2] = [info.min, info.max]
        if code == 33:
            # TT2000 around 2016, increasing, as time variables are.
            flat[:] = 520_000_000_000_000_000 + np.arange(flat.size, dtype=np.int64) * 125_000_000
        # Runs of zeros make RLE do something.
        flat[5:40] = 0
        return v
    if code == 31:
        return 63_600_000_000_000.0 + np.arange(np.prod(shape), dtype=np.float64).reshape(shape) * 125.0
    v = (RNG.standard_normal(shape) * 1e3).astype(dt)
    flat = v.reshape(-1)
    flat[:4] = [np.finfo(dt).max, np.finfo(dt).tiny, -1e31 if dt == np.float32 else -1e300, 0.0]
    flat[5:40] = 0.0
    return v


def epoch16(n):
    s = 6.3e10 + np.arange(n, dtype=np.float64)
    ps = (np.arange(n, dtype=np.float64) * 7919.0) % 1e12
    return s + 1j * ps


def strings(n, width):
    letters = "abcdefghijklmnopqrstuvwxyz"
    return ["".join(letters[(i * 7 + k) % 26] for k in range(1 + i % width)) for i in range(n)]


def le_hex(a):
    a = np.asarray(a)
    if a.dtype.kind == "c":
        a = a.astype("<c16")
    else:
        a = a.astype(a.dtype.newbyteorder("<"))
    return np.ascontiguousarray(a).tobytes().hex()


def ref_entry(arr, code, records, reader):
    if code in (51, 52):
        return {"type": code, "records": records, "strings": [str(s) for s in np.asarray(arr).reshape(-1)], "reader": reader}
    return {"type": code, "records": records, "hex": le_hex(arr), "reader": reader}


MANIFEST = []


def reference(path, feature, expect_vars, reader="cdflib", given=None):
    """Read every variable back with the reference reader and record it."""
    out = {}
    if reader == "cdflib":
        c = cdflib.CDF(path)
        for name in expect_vars:
            inq = c.varinq(name)
            recs = inq.Last_Rec + 1 if inq.Rec_Vary else 1
            arr = c.varget(name)
            if arr is None:
                arr = np.array([])
            out[name] = ref_entry(arr, inq.Data_Type, recs, "cdflib")
    elif reader == "pycdfpp":
        c = pycdfpp.load(path)
        for name in expect_vars:
            v = c[name]
            code = int(v.type.value)
            arr = v.values if code not in (51, 52) else v.values_encoded
            if code in (51, 52):
                arr = np.array([s.decode() if isinstance(s, bytes) else s for s in np.asarray(arr).reshape(-1)])
            elif code == 32:
                arr = np.asarray(v.values_encoded)
            recs = v.shape[0] if v.is_nrv is False else 1
            out[name] = ref_entry(arr, code, recs, "pycdfpp")
    else:
        for name, (code, arr, recs) in given.items():
            out[name] = ref_entry(arr, code, recs, "writer")
    if given is not None and reader != "writer":
        # The hand writer is checked by the reference reader's values.
        for name, (code, arr, recs) in given.items():
            mine = ref_entry(arr, code, recs, reader)
            assert mine == out[name], f"{path}: {name}: the reference reader disagrees with the writer"
    MANIFEST.append({"file": os.path.basename(path), "feature": feature, "vars": out})


def cdflib_file(path, feature, spec=None, var_opts=None, with_strings=True, big=False, rvars=False):
    """Every data type through cdflib's writer."""
    if os.path.exists(path):
        os.remove(path)
    spec = dict(spec or {})
    if big:
        spec["Encoding"] = 1  # NETWORK (big-endian)
    if rvars:
        spec["rDim_sizes"] = [3]
    f = W(path, cdf_spec=spec)
    f.write_globalattrs({"Project": {0: "fgmcal"}, "n": {0: [1.5, 2.5]}})
    names = []
    for i, (code, tname, dt) in enumerate(NUMERIC):
        dims = [3] if i % 2 == 0 else []
        if rvars:
            dims = [3]
        data = values(code, dt, N, dims)
        vs = {
            "Variable": f"v_{tname}",
            "Data_Type": code,
            "Num_Elements": 1,
            "Rec_Vary": True,
            "Dim_Sizes": dims,
            "Block_Factor": 64,
        }
        if rvars:
            vs["Var_Type"] = "rVariable"
            vs["Dim_Vary"] = [True]
        vs.update(var_opts or {})
        f.write_var(vs, var_attrs={"UNITS": "x", "FILLVAL": data.reshape(-1)[:1]}, var_data=data)
        names.append(vs["Variable"])
    if not rvars:
        vs = {"Variable": "v_CDF_EPOCH16", "Data_Type": 32, "Num_Elements": 1, "Rec_Vary": True, "Dim_Sizes": [], "Block_Factor": 64}
        vs.update(var_opts or {})
        f.write_var(vs, var_data=epoch16(N))
        names.append("v_CDF_EPOCH16")
    if with_strings and not rvars:
        for code, tname in [(51, "CDF_CHAR"), (52, "CDF_UCHAR")]:
            vs = {"Variable": f"v_{tname}", "Data_Type": code, "Num_Elements": 8, "Rec_Vary": True, "Dim_Sizes": [], "Block_Factor": 64}
            vs.update(var_opts or {})
            f.write_var(vs, var_data=strings(N, 8))
            names.append(vs["Variable"])
        # Non-record-varying label variable, as ISTP files carry.
        f.write_var({"Variable": "label", "Data_Type": 51, "Num_Elements": 4, "Rec_Vary": False, "Dim_Sizes": [3]},
                    var_data=np.array(["Bx", "By", "Bz"]))
        names.append("label")
    f.close()
    reference(path, feature, names)


def sparse_file(path, mode):
    if os.path.exists(path):
        os.remove(path)
    f = W(path, cdf_spec={})
    names = []
    recs = [0, 1, 2, 10, 11, 40, 41, 42, 99]
    for code, tname, dt in NUMERIC:
        data = values(code, dt, len(recs), [])
        pad = data.reshape(-1)[1:2]
        f.write_var({"Variable": f"v_{tname}", "Data_Type": code, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": [], "Sparse": mode, "Pad": pad, "Block_Factor": 4},
                    var_data=[recs, data])
        names.append(f"v_{tname}")
    f.close()
    reference(path, f"sparse records ({mode})", names)


def virtual_file(path):
    """Pad values and virtual records: MaxRec beyond the last block."""
    given = {}
    vs = []
    for code, tname, dt in NUMERIC:
        if code == 31 or code == 33:
            continue
        data = values(code, dt, 20, [])
        pad = values(code, dt, 50, []).reshape(-1)[45:46]
        vs.append(cdf_hand.Var(f"v_{tname}", code, data, pad=pad, max_rec=49))
        full = np.concatenate([data, np.repeat(pad, 30)])
        given[f"v_{tname}"] = (code, full, 50)
    cdf_hand.write(path, vs, version=3)
    # cdflib reads virtual records as 0, pycdfpp (as the CDF library) as the pad value.
    reference(path, "pad values and virtual records", list(given), reader="pycdfpp", given=given)


def hand_file(path, feature, version, compression=None, whole=None, reader="cdflib", release=None):
    vs = []
    given = {}
    for i, (code, tname, dt) in enumerate(NUMERIC):
        if version == 2 and code not in V2_CODES:
            continue
        dims = [3] if i % 2 == 0 else []
        data = values(code, dt, N, dims)
        vs.append(cdf_hand.Var(f"v_{tname}", code, data, dims=dims, compression=compression, block=64))
        given[f"v_{tname}"] = (code, data, N)
    if version == 3:
        e16 = epoch16(N)
        vs.append(cdf_hand.Var("v_CDF_EPOCH16", 32, e16, compression=compression, block=64))
        given["v_CDF_EPOCH16"] = (32, e16, N)
    for code, tname in [(51, "CDF_CHAR"), (52, "CDF_UCHAR")]:
        s = strings(N, 8)
        vs.append(cdf_hand.Var(f"v_{tname}", code, s, num_elems=8, compression=compression, block=64))
        given[f"v_{tname}"] = (code, np.array(s), N)
    cdf_hand.write(path, vs, version=version, whole=whole, release=release)
    reference(path, feature, list(given), reader=reader, given=given)


def pycdfpp_file(path, feature, var_compression=None, file_compression=None, reader="cdflib"):
    c = pycdfpp.CDF()
    names = []
    types = {
        np.int8: pycdfpp.DataType.CDF_INT1,
        np.int16: pycdfpp.DataType.CDF_INT2,
        np.int32: pycdfpp.DataType.CDF_INT4,
        np.int64: pycdfpp.DataType.CDF_INT8,
        np.uint8: pycdfpp.DataType.CDF_UINT1,
        np.uint16: pycdfpp.DataType.CDF_UINT2,
        np.uint32: pycdfpp.DataType.CDF_UINT4,
        np.float32: pycdfpp.DataType.CDF_FLOAT,
        np.float64: pycdfpp.DataType.CDF_DOUBLE,
    }
    for i, (code, tname, dt) in enumerate(NUMERIC):
        if code in (31, 33):
            continue  # pycdfpp takes times as datetime64 only
        dims = [3] if i % 2 == 0 else []
        data = values(code, dt, N, dims)
        t = getattr(pycdfpp.DataType, tname)
        kw = {}
        if var_compression is not None:
            kw["compression"] = var_compression
        c.add_variable(f"v_{tname}", values=data, data_type=t, **kw)
        names.append(f"v_{tname}")
    if file_compression is not None:
        c.compression = file_compression
    if os.path.exists(path):
        os.remove(path)
    assert pycdfpp.save(c, path)
    reference(path, feature, names, reader=reader)


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    p = lambda n: os.path.join(out, n)  # noqa: E731
    cdflib_file(p("types_plain.cdf"), "all types, uncompressed, row-major")
    cdflib_file(p("types_gzip.cdf"), "GZIP variables", var_opts={"Compress": 6})
    cdflib_file(p("types_column_major.cdf"), "column-major", spec={"Majority": "column_major"})
    cdflib_file(p("types_big_endian.cdf"), "big-endian encoding", big=True)
    cdflib_file(p("types_file_gzip.cdf"), "whole-file GZIP", spec={"Compressed": 6})
    cdflib_file(p("types_checksum.cdf"), "MD5 checksum", spec={"Checksum": True})
    cdflib_file(p("rvariables.cdf"), "rVariables", rvars=True)
    sparse_file(p("sparse_pad.cdf"), "pad_sparse")
    sparse_file(p("sparse_prev.cdf"), "prev_sparse")
    virtual_file(p("virtual_records.cdf"))
    pycdfpp_file(p("types_rle.cdf"), "RLE variables", var_compression=pycdfpp.CompressionType.rle_compression,
                 reader="pycdfpp")
    pycdfpp_file(p("types_file_rle.cdf"), "whole-file RLE", file_compression=pycdfpp.CompressionType.rle_compression)
    hand_file(p("v25_plain.cdf"), "CDF 2.5, uncompressed", 2, release=5)
    hand_file(p("v26_plain.cdf"), "CDF 2.6, uncompressed", 2)
    hand_file(p("v26_gzip.cdf"), "CDF 2.6, GZIP variables", 2, compression=(5, 6))
    hand_file(p("v26_file_gzip.cdf"), "CDF 2.6, whole-file GZIP", 2, whole=(5, 6))
    hand_file(p("v26_file_rle.cdf"), "CDF 2.6, whole-file RLE", 2, whole=(1, 0))
    hand_file(p("v3_hand_gzip.cdf"), "hand writer, CDF 3 GZIP variables (writer check)", 3, compression=(5, 6))
    hand_file(p("v3_huff.cdf"), "Huffman variables", 3, compression=(2, 0), reader="writer")
    hand_file(p("v3_ahuff.cdf"), "adaptive-Huffman variables", 3, compression=(3, 0), reader="writer")
    hand_file(p("v3_file_huff.cdf"), "whole-file Huffman", 3, whole=(2, 0), reader="writer")
    hand_file(p("v3_file_ahuff.cdf"), "whole-file adaptive Huffman", 3, whole=(3, 0), reader="writer")
    hand_file(p("v26_huff.cdf"), "CDF 2.6, Huffman variables", 2, compression=(2, 0), reader="writer")
    # The writer's Huffman streams decode with its own decoder (a round trip).
    cdf_hand.self_check()
    with open(p("manifest.json"), "w") as f:
        json.dump(MANIFEST, f)


if __name__ == "__main__":
    main()
