"""Make part of an L1 day bad on purpose: broadband noise added to b_123.

The offsets method (docs/offsets.md) estimates the spin-plane offset in 15-min
intervals and rejects an interval whose error, estimated from the background spectrum
either side of the spin frequency (~0.05 Hz), exceeds 20 pT. White Gaussian noise of
sigma 3 nT at 0.5-1 S/s is a background of 4-6 nT/sqrt(Hz), so nearly every interval
of the spoiled span is rejected (SigmaTooLarge) while the file stays valid L1.

    span = spoil(day_file(archive, "mms1", "afg", "2016-07-05"), "2016-07-05T02:00:00Z", hours=12)
    orbits_touched(orbit_spans(out / "mms1/afg/offsets"), span.first_ns, span.last_ns)

The file is changed in place with h5py: only values of b_123 inside the span, dtype,
chunking, compression, fill values, epoch and every attribute are kept (fill samples
stay fill). Times are TT2000 ns throughout; UTC strings are converted with the leap
seconds below.

Command line: python spoil.py FILE START_UTC [--hours H] [--sigma NT] [--seed N]
"""
import argparse
import calendar
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

# TAI-UTC in seconds from each date on (IERS Bulletin C); TT2000 counts them.
LEAP_SECONDS = [
    ((1999, 1, 1), 32),
    ((2006, 1, 1), 33),
    ((2009, 1, 1), 34),
    ((2012, 7, 1), 35),
    ((2015, 7, 1), 36),
    ((2017, 1, 1), 37),
]
# 2000-01-01T12:00:00 TT (TT2000 zero) is 2000-01-01T11:58:55.816 UTC.
_J2000_POSIX_NS = calendar.timegm((2000, 1, 1, 11, 58, 55)) * 10**9 + 816_000_000
_FILL_THRESHOLD = -1e30
_ISO = re.compile(r"^(\d{4})-(\d\d)-(\d\d)(?:[T ](\d\d):(\d\d)(?::(\d\d)(?:\.(\d{1,9}))?)?)?Z?$")


def utc_to_tt2000(text):
    """TT2000 ns of an ISO UTC time ('2016-07-03T17:47:28.136510313Z', ns kept)."""
    m = _ISO.match(text.strip())
    if not m:
        raise ValueError(f"not an ISO UTC time: {text!r}")
    y, mo, d, hh, mi, ss = (int(g) if g else 0 for g in m.groups()[:6])
    frac = m.group(7) or ""
    frac_ns = int(frac.ljust(9, "0")) if frac else 0
    leaps = None
    for since, n in LEAP_SECONDS:
        if (y, mo, d) >= since:
            leaps = n
    if leaps is None:
        raise ValueError(f"{text}: before the leap-second table")
    posix_ns = calendar.timegm((y, mo, d, hh, mi, ss)) * 10**9 + frac_ns
    return posix_ns - _J2000_POSIX_NS + (leaps - 32) * 10**9


@dataclass
class Spoiled:
    path: Path
    first_ns: int  # TT2000 of the first spoiled sample
    last_ns: int  # TT2000 of the last spoiled sample
    samples: int  # samples in the span (fill samples included, left as fill)
    sigma_nt: float
    seed: int


def day_file(archive, sc, inst, date):
    """The L1 NetCDF-4 file of one day (date 'YYYY-MM-DD') in an archive."""
    y, m, d = date.split("-")
    files = sorted(Path(archive, sc, inst, "srvy", "l1", y, m).glob(f"{sc}_{inst}_srvy_l1_{y}{m}{d}_v*.nc"))
    if len(files) != 1:
        raise FileNotFoundError(f"{archive}: {len(files)} L1 files for {sc} {inst} {date}")
    return files[0]


def spoil(path, start_utc, hours=12.0, sigma_nt=3.0, seed=20160705):
    """Add Gaussian noise (sigma_nt, independent per sample and component, fixed seed)
    to b_123 for the samples with epoch in [start, start + hours)."""
    path = Path(path)
    t0 = utc_to_tt2000(start_utc)
    t1 = t0 + int(round(hours * 3600e9))
    with h5py.File(path, "r+") as f:
        epoch = f["epoch"][...]
        i0, i1 = np.searchsorted(epoch, [t0, t1], side="left")
        if i1 - i0 < 2:
            raise ValueError(f"{path}: no samples in {start_utc} + {hours} h")
        b = f["b_123"]
        block = b[i0:i1, :]
        noise = np.random.default_rng(seed).normal(0.0, sigma_nt, size=block.shape)
        valid = block > _FILL_THRESHOLD
        block = np.where(valid, block + noise, block).astype(b.dtype)
        b[i0:i1, :] = block
        first, last = int(epoch[i0]), int(epoch[i1 - 1])
    return Spoiled(path, first, last, int(i1 - i0), sigma_nt, seed)


def _attr(f, name):
    v = f.attrs[name]
    if isinstance(v, np.ndarray):
        v = v.reshape(-1)[0] if v.size == 1 else v
    if isinstance(v, (bytes, np.bytes_)):
        v = v.decode()
    return v


def orbit_spans(offsets_dir):
    """{orbit: (start_ns, end_ns)} in TT2000 from the global attributes orbit,
    orbit_start, orbit_end (UTC) of every dynamic-offset product file in a folder."""
    spans = {}
    for p in sorted(Path(offsets_dir).glob("*_offsets_orbit*_v*.nc")):
        with h5py.File(p, "r") as f:
            n = int(_attr(f, "orbit"))
            spans[n] = (utc_to_tt2000(_attr(f, "orbit_start")), utc_to_tt2000(_attr(f, "orbit_end")))
    return spans


def orbits_touched(spans, first_ns, last_ns):
    """The orbits of spans ({orbit: (start, end)}, end exclusive) that overlap
    [first_ns, last_ns]."""
    return sorted(n for n, (s, e) in spans.items() if s <= last_ns and first_ns < e)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file", type=Path)
    ap.add_argument("start", help="UTC, e.g. 2016-07-05T02:00:00Z")
    ap.add_argument("--hours", type=float, default=12.0)
    ap.add_argument("--sigma", type=float, default=3.0, help="nT")
    ap.add_argument("--seed", type=int, default=20160705)
    a = ap.parse_args(argv)
    s = spoil(a.file, a.start, a.hours, a.sigma, a.seed)
    print(f"{s.path}: {s.samples} samples, TT2000 {s.first_ns} .. {s.last_ns}, sigma {s.sigma_nt} nT, seed {s.seed}")


if __name__ == "__main__":
    sys.exit(main())
