"""An independent L1 producer: writes one L1 daily file with the Python netCDF4
library, following ../shared/contract/L1.md section 2 as written (names, types,
dims, units), without any of fgmcal's schema code. It also writes the values it
wrote as JSON so that the Rust reader can be compared value for value.

usage: write_l1_contract.py OUTDIR
"""
import json
import math
import os
import sys

import netCDF4
import numpy as np

NS = 1_000_000_000
# TT2000 of 2016-07-02T00:00:00 UTC (TAI-UTC = 36 s): computed from the definition.
DAY0 = (int(np.datetime64("2016-07-02T00:00:00", "s").astype(np.int64)) - 946728000 + 4) * NS + 64_184_000_000
DAY1 = DAY0 + 86400 * NS


def main(outdir):
    rng = np.random.default_rng(7)
    name = "mms2_dfg_srvy_l1_20160702_v2.1.3.nc"
    path = os.path.join(outdir, name)
    # 30 min at 8 S/s then 30 min at 16 S/s, with a 5-min gap between.
    t_a = DAY0 + 3600 * NS + np.arange(30 * 60 * 8, dtype=np.int64) * (NS // 8)
    t_b = t_a[-1] + 300 * NS + np.arange(30 * 60 * 16, dtype=np.int64) * (NS // 16)
    epoch = np.concatenate([t_a, t_b])
    n = epoch.size
    b = rng.normal(0.0, 30.0, size=(n, 3)).astype(np.float32)
    b[17] = -1e31  # an invalid sample: legitimate fill
    rng_code = np.zeros(n, dtype=np.uint8)
    rng_code[: n // 10] = 1
    hk = np.arange(DAY0 - 600 * NS, DAY1 + 600 * NS, 10 * NS, dtype=np.int64)
    ts = (np.round((5.0 + 2.0 * np.sin(np.arange(hk.size) / 500.0)) / 0.1) * 0.1).astype(np.float32)
    te = (20.0 + 0.5 * np.cos(np.arange(hk.size) / 300.0)).astype(np.float32)
    sun = np.arange(DAY0 - 599 * NS, DAY1 + 599 * NS, 19_987_000_000, dtype=np.int64)
    st = np.arange(DAY0 - 600 * NS, DAY1 + 600 * NS, 30 * NS, dtype=np.int64)
    ang = np.arange(st.size) / 2000.0
    pos = np.stack([60000 * np.cos(ang), 60000 * np.sin(ang), 5000 + 0 * ang], axis=1)
    ax = np.stack([0.02 * np.cos(ang), 0.02 * np.sin(ang), np.ones_like(ang)], axis=1)
    ax /= np.linalg.norm(ax, axis=1)[:, None]

    with netCDF4.Dataset(path, "w", format="NETCDF4") as ds:
        ds.spacecraft = "mms2"
        ds.instrument = "dfg"
        ds.data_level = "l1"
        ds.data_version = "2.1.3"
        ds.setncattr("sensor1_azimuth_deg", np.float64(-33.25))
        ds.source = "independent Python netCDF4 producer (fgmcal test)"
        ds.createDimension("time", None)
        ds.createDimension("hk_time", hk.size)
        ds.createDimension("sun_time", sun.size)
        ds.createDimension("state_time", st.size)
        ds.createDimension("comp", 3)

        def var(vname, dtype, dims, data, units=None, **kw):
            v = ds.createVariable(vname, dtype, dims, **kw)
            if units is not None:
                v.units = units
            v[:] = data
            return v

        var("epoch", "i8", ("time",), epoch, "ns")
        vb = var("b_123", "f4", ("time", "comp"), b, "nT", fill_value=np.float32(-1e31))
        vb.FILLVAL = np.float32(-1e31)
        var("range", "u1", ("time",), rng_code)
        var("hk_epoch", "i8", ("hk_time",), hk, "ns")
        var("temp_sensor", "f4", ("hk_time",), ts, "degC")
        var("temp_electronics", "f4", ("hk_time",), te, "degC")
        var("sun_epoch", "i8", ("sun_time",), sun, "ns")
        var("state_epoch", "i8", ("state_time",), st, "ns")
        var("pos_gse", "f8", ("state_time", "comp"), pos, "km")
        var("spin_axis_gse", "f8", ("state_time", "comp"), ax)

    values = {
        "file": name,
        "sensor1_azimuth_deg": -33.25,
        "epoch": epoch.tolist(),
        "b_123": [float(x) for x in b.reshape(-1)],
        "range": rng_code.tolist(),
        "hk_epoch": hk.tolist(),
        "temp_sensor": [float(x) for x in ts],
        "temp_electronics": [float(x) for x in te],
        "sun_epoch": sun.tolist(),
        "state_epoch": st.tolist(),
        "pos_gse": [float(x) for x in pos.reshape(-1)],
        "spin_axis_gse": [float(x) for x in ax.reshape(-1)],
    }
    for k, v in values.items():
        if isinstance(v, list) and v and isinstance(v[0], float):
            assert all(math.isfinite(x) or x == -1e31 for x in v), k
    with open(os.path.join(outdir, "values.json"), "w") as f:
        json.dump(values, f)


if __name__ == "__main__":
    main(sys.argv[1])
