"""Side by side: our CDF codec and Python cdflib on the same data (a day of 16 S/s,
1.4 M records of [f32; 4] plus TT2000, GZIP 6). Not a test; `make bench-cdf`.

usage: bench_cdf_cdflib.py OUR_FILE.cdf
"""
import sys
import tempfile
import time
from pathlib import Path

import cdflib
import numpy as np
from cdflib.cdfwrite import CDF as CDFWriter


def main(path):
    t = time.perf_counter()
    c = cdflib.CDF(path)
    ep = c.varget("Epoch")
    b = c.varget("b_gse")
    tr = time.perf_counter() - t
    n = len(ep)
    payload = n * (8 + 16) / 1e6
    print(f"cdflib read of our file: {tr:.2f} s, {payload / tr:.1f} MB/s of payload ({n} records)")
    with tempfile.TemporaryDirectory() as d:
        out = str(Path(d) / "cdflib.cdf")
        t = time.perf_counter()
        w = CDFWriter(out, cdf_spec={"Compressed": 0, "Checksum": True})
        w.write_var({"Variable": "Epoch", "Data_Type": 33, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": [], "Compress": 6}, var_attrs={}, var_data=ep)
        w.write_var({"Variable": "b_gse", "Data_Type": 21, "Num_Elements": 1, "Rec_Vary": True,
                     "Dim_Sizes": [4], "Compress": 6}, var_attrs={}, var_data=b.astype(np.float32))
        w.close()
        tw = time.perf_counter() - t
        print(f"cdflib write of the same data: {tw:.2f} s, {payload / tw:.1f} MB/s of payload")


if __name__ == "__main__":
    main(sys.argv[1])
