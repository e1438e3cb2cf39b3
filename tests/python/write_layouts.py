"""Write one set of values in several NetCDF-4 storage layouts, as other producers
might: the fast chunk reader (src/io/h5chunks.rs) must either read each variable
with exactly the library's values or step aside.

usage: write_layouts.py OUTDIR  -> OUTDIR/<layout>.nc and OUTDIR/layouts.json
"""
import json
import os
import sys

import netCDF4
import numpy as np

N = 40_003  # not a multiple of any chunk size below


def values():
    rng = np.random.default_rng(7)
    t0 = 521_000_000_000_000_000
    return {
        "epoch": (t0 + np.arange(N, dtype=np.int64) * 62_500_000),
        "b_123": (rng.normal(0, 50, (N, 3))).astype(np.float32),
        "range": (rng.random(N) < 0.1).astype(np.uint8),
        "pos_gse": rng.normal(0, 4e4, (N // 7, 3)),
    }


# name: (createVariable keyword arguments, whether the fast path must read it: one
# answer for every variable, or one per variable)
LAYOUTS = {
    "shuffle_deflate": (dict(zlib=True, complevel=1, shuffle=True, chunksizes=(4096,)), True),
    "deflate_only": (dict(zlib=True, complevel=6, shuffle=False, chunksizes=(2500,)), True),
    # libnetcdf's default chunks: 512 rows in 1-D, one row in 2-D on an unlimited
    # dimension (40 003 and 5714 chunks): past the fast path's chunk limit.
    "default_chunks": (dict(zlib=True, shuffle=True),
                       {"epoch": True, "b_123": False, "range": True, "pos_gse": False}),
    "shuffle_only_odd_chunks": (dict(zlib=False, shuffle=True, chunksizes=(1000,)), True),
    "uncompressed_chunked": (dict(zlib=False, shuffle=False, chunksizes=(4096,)), True),
    "fletcher32": (dict(zlib=True, shuffle=True, fletcher32=True), False),
    "big_endian": (dict(zlib=True, shuffle=True, endian="big"), False),
    "contiguous": (dict(contiguous=True), False),
}


def main(outdir):
    os.makedirs(outdir, exist_ok=True)
    v = values()
    out = {}
    for name, (kw, fast) in LAYOUTS.items():
        path = os.path.join(outdir, name + ".nc")
        with netCDF4.Dataset(path, "w", format="NETCDF4") as d:
            unlimited = not kw.get("contiguous")
            d.createDimension("time", None if unlimited else N)
            d.createDimension("state_time", None if unlimited else N // 7)
            d.createDimension("comp", 3)
            for var, dims in [("epoch", ("time",)), ("b_123", ("time", "comp")),
                              ("range", ("time",)), ("pos_gse", ("state_time", "comp"))]:
                k = dict(kw)
                if k.get("chunksizes") and len(dims) == 2:
                    k["chunksizes"] = (k["chunksizes"][0], 3)
                if k.get("chunksizes") is None:
                    k.pop("chunksizes", None)
                x = d.createVariable(var, v[var].dtype, dims, **k)
                x[:] = v[var]
            if unlimited:
                # A variable on a shared unlimited dimension that is shorter than
                # it: libnetcdf pads it with its fill value.
                s = d.createVariable("short", np.float32, ("time",), zlib=True, shuffle=True)
                s[: N // 2] = v["b_123"][: N // 2, 0]
        out[name] = fast
    with open(os.path.join(outdir, "layouts.json"), "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main(sys.argv[1])
