"""cdflib reading every variable of one L1 day as CDF (the file that
examples/cdf_l1_bench.rs writes), best of N. Not a test; `make bench-cdf`.

usage: bench_cdf_l1_cdflib.py DAY.cdf [repetitions]
"""
import sys
import time

import cdflib


def main(path, reps):
    best = float("inf")
    nbytes = 0
    for _ in range(reps):
        t = time.perf_counter()
        c = cdflib.CDF(path)
        nbytes = sum(c.varget(v).nbytes for v in c.cdf_info().zVariables)
        best = min(best, time.perf_counter() - t)
    print(f"cdflib, every variable of the CDF day: {best:.3f} s, {nbytes / 1e6 / best:.0f} MB/s of values (best of {reps})")


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 3)
