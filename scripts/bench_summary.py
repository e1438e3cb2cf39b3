"""Summary of a `make bench` run (scripts/bench.sh): Markdown tables and the goals on stdout.

Steps missing from the run (BENCH_ONLY) are left out of the summary.
"""

import json
import re
import statistics
import sys
from pathlib import Path

work = Path(sys.argv[1])


def machine():
    m = {}
    for line in (work / "machine.txt").read_text().splitlines():
        k, _, v = line.partition("=")
        m[k] = v
    return m


def have(name):
    return (work / f"{name}.time").exists()


def gnu_time(name):
    """Wall seconds, peak RSS (MiB) and CPU seconds from /usr/bin/time -v."""
    t = (work / f"{name}.time").read_text()
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1))
    wall = re.search(r"Elapsed \(wall clock\) time.*: (.+)", t).group(1).strip()
    secs = 0.0
    for p in (float(x) for x in wall.split(":")):
        secs = secs * 60 + p
    cpu = float(re.search(r"User time \(seconds\): ([\d.]+)", t).group(1)) + float(
        re.search(r"System time \(seconds\): ([\d.]+)", t).group(1)
    )
    return secs, rss / 1024, cpu


def load(name):
    p = work / f"{name}.loadavg"
    v = [float(x) for x in p.read_text().split()] if p.exists() else []
    return f"{sum(v) / len(v):.1f}/{max(v):.1f}" if v else "–"


def tree_rss(name):
    """Largest summed RSS (MiB) of the binary's processes, sampled every second."""
    p = work / f"{name}.rss"
    v = [int(x) for x in p.read_text().split()] if p.exists() else []
    return max(v) / 1024 if v else float("nan")


def report(name):
    return json.loads((work / f"{name}.json").read_text())


def vectors(name):
    return sum(i["vectors"] for i in report(name)["instruments"])


goals = []


def goal(text, value, ok):
    goals.append((text, value, "met" if ok else "**NOT met**"))


m = machine()
print(f"machine: {m['nproc']} cores, {m['cpu']}, {int(m['mem_kb']) / 2**20:.1f} GiB RAM; commit {m.get('commit', '?')}")
print(f"load average before {m['load_before']}, after {m.get('load_after', '?')}")
print()
print("| step | wall s | CPU s | peak RSS MiB (largest process / all) | vectors | vectors/s | load mean/max |")
print("|---|---|---|---|---|---|---|")


def row(label, name, vec=None):
    w, rss, cpu = gnu_time(name)
    v = f"{vec:,}" if vec else "–"
    rate = f"{vec / w:,.0f}" if vec else "–"
    print(f"| {label} | {w:.1f} | {cpu:.1f} | {rss:.0f} / {tree_rss(name):.0f} | {v} | {rate} | {load(name)} |")


stage_runs = []
for arch, label in [("bench", "bench archive, 8 instruments x 8 days"), ("week", "week, mms3 AFG+DFG x 7 days")]:
    if not have(f"{arch}_nccopy"):
        continue
    runs = [n for n in (f"{arch}_jobs1", f"{arch}_jobs2", f"{arch}_default") if have(n)]
    vec = vectors(runs[-1]) if runs else None
    mib = int((work / f"{arch}_nccopy.bytes").read_text()) / 2**20
    row(f"{label}: nccopy floor ({mib:.0f} MiB)", f"{arch}_nccopy", vec)
    row(f"{label}: read floor (`fgmcal validate`)", f"{arch}_read", vec)
    fw = gnu_time(f"{arch}_nccopy")[0]
    for n in runs:
        row(f"{label}: reprocess `{n.split('_', 1)[1]}`", n, vectors(n))
        stage_runs.append(n)
        ratio = gnu_time(n)[0] / fw
        fmt = "NetCDF-4 + CDF" if n.endswith("default") else "NetCDF-4"
        if not n.endswith("jobs1"):
            goal(f"reprocess ({label}, {fmt}, 2 threads) <= 3x the nccopy floor", f"{ratio:.2f}x", ratio <= 3)
    if have(f"{arch}_jobs1") and have(f"{arch}_jobs2"):
        s = gnu_time(f"{arch}_jobs1")[0] / gnu_time(f"{arch}_jobs2")[0]
        goal(f"speed-up 1 -> 2 threads ({label})", f"{s:.2f}x", s >= 1.8)

for name, label in [
    ("mem_days7", "mms2 DFG, 7 of 28 days, 8/16 S/s"),
    ("mem_days28", "mms2 DFG, 28 days, 8/16 S/s"),
    ("year_days28", "mms2 DFG, 28 of 365 days, 0.5/1 S/s"),
    ("year_days365", "mms2 DFG, 365 days, 0.5/1 S/s"),
]:
    if have(name):
        row(f"reprocess {label}", name, vectors(name))
        stage_runs.append(name)
print()

chain = sorted(int(p.stem.rsplit("_", 1)[1]) for p in work.glob("chain_fgmcal_*.time"))
if chain:
    fg = [gnu_time(f"chain_fgmcal_{i}") for i in chain]
    npy = [gnu_time(f"chain_numpy_{i}") for i in chain if have(f"chain_numpy_{i}")]
    print("tables chain on the week (`fgmcal offsets` + `fgmcal tables` against `scripts/tables_numpy.py`), alternated:")
    print()
    print("| run | fgmcal wall s | fgmcal CPU s | fgmcal peak RSS MiB | NumPy wall s | NumPy CPU s | NumPy peak RSS MiB | wall ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for i, (a, b) in enumerate(zip(fg, npy)):
        print(f"| {i + 1} | {a[0]:.2f} | {a[2]:.2f} | {a[1]:.0f} | {b[0]:.2f} | {b[2]:.2f} | {b[1]:.0f} | {b[0] / a[0]:.2f}x |")
    ratios = [b[0] / a[0] for a, b in zip(fg, npy)]
    med = statistics.median(ratios)
    cpu = statistics.median(b[2] / a[2] for a, b in zip(fg, npy))
    print()
    print(f"median wall ratio {med:.2f}x, median CPU ratio {cpu:.2f}x (NumPy is single-threaded; fgmcal uses every core)")
    print()
    goal("tables chain >= 5x the NumPy script (wall, median of the pairs)", f"{med:.2f}x", med >= 5)
    cmp = work / "chain_compare.txt"
    if cmp.exists():
        print("agreement of the two chains' final tables (scripts/compare_tables.py):")
        print()
        print("```")
        print(cmp.read_text().rstrip())
        print("```")
        print()

if stage_runs:
    print("per stage, summed over instruments (in 2-thread runs stages of different instruments overlap):")
    print()
    print("| run | offsets s | tables s | products s | vectors/s of the whole run |")
    print("|---|---|---|---|---|")
    for n in stage_runs:
        r = report(n)
        st = {k: sum(i["times"][k] for i in r["instruments"]) for k in ["offsets_s", "tables_s", "products_s"]}
        print(
            f"| {n} | {st['offsets_s']:.1f} | {st['tables_s']:.1f} | {st['products_s']:.1f} | "
            f"{vectors(n) / gnu_time(n)[0]:,.0f} |"
        )
        errs = r.get("errors") or []
        if errs:
            print(f"| {n} errors: {errs} | | | | |")
    print()

rss = {n: gnu_time(n)[1] for n in ("mem_days7", "mem_days28", "year_days28", "year_days365") if have(n)}
if rss:
    big = max(rss.values())
    goal("peak RSS <= 1 GiB (largest of the memory runs)", f"{big:.0f} MiB", big <= 1024)
if "mem_days7" in rss and "mem_days28" in rss:
    a, b = rss["mem_days7"], rss["mem_days28"]
    goal("peak RSS for 28 days no larger than for 7 (5 % allowance for allocator noise)", f"{b:.0f} vs {a:.0f} MiB", b <= a * 1.05)
if "year_days28" in rss and "year_days365" in rss:
    a, b = rss["year_days28"], rss["year_days365"]
    goal("peak RSS for a year no larger than for 28 days (5 % allowance)", f"{b:.0f} vs {a:.0f} MiB", b <= a * 1.05)

if goals:
    print("| goal | measured | verdict |")
    print("|---|---|---|")
    for g in goals:
        print(f"| {g[0]} | {g[1]} | {g[2]} |")
