"""Summary of a `make bench` run (scripts/bench.sh): a Markdown table on stdout."""

import json
import re
import sys
from pathlib import Path

work = Path(sys.argv[1])


def machine():
    m = {}
    for line in (work / "machine.txt").read_text().splitlines():
        k, _, v = line.partition("=")
        m[k] = v
    return m


def gnu_time(name):
    """Wall seconds and peak RSS (MiB) from /usr/bin/time -v."""
    t = (work / f"{name}.time").read_text()
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", t).group(1))
    wall = re.search(r"Elapsed \(wall clock\) time.*: (.+)", t).group(1).strip()
    parts = [float(x) for x in wall.split(":")]
    secs = 0.0
    for p in parts:
        secs = secs * 60 + p
    cpu = float(re.search(r"User time \(seconds\): ([\d.]+)", t).group(1)) + float(
        re.search(r"System time \(seconds\): ([\d.]+)", t).group(1)
    )
    return secs, rss / 1024, cpu


def load(name):
    p = work / f"{name}.loadavg"
    v = [float(x) for x in p.read_text().split()] if p.exists() else []
    return (sum(v) / len(v), max(v)) if v else (float("nan"), float("nan"))


def tree_rss(name):
    """Largest summed RSS (MiB) of the binary's processes, sampled every second."""
    p = work / f"{name}.rss"
    v = [int(x) for x in p.read_text().split()] if p.exists() else []
    return max(v) / 1024 if v else float("nan")


m = machine()
print(f"machine: {m['nproc']} cores, {m['cpu']}, {int(m['mem_kb']) / 2**20:.1f} GiB RAM")
print(f"load average before {m['load_before']}, after {m.get('load_after', '?')}")
print(f"product formats: {m['formats']}")
print()
fw, frss, fcpu = gnu_time("nccopy")
fl = load("nccopy")
fbytes = int((work / "nccopy.bytes").read_text())
print("| step | wall s | CPU s | peak RSS MiB (largest process / all processes) | vectors | vectors/s | load mean/max |")
print("|---|---|---|---|---|---|---|")
rows = {}
for name in ["jobs1", "jobs2", "days4"]:
    r = json.loads((work / f"{name}.json").read_text())
    wall, rss, cpu = gnu_time(name)
    vec = sum(i["vectors"] for i in r["instruments"])
    lm, lx = load(name)
    rows[name] = (r, wall, rss, vec, tree_rss(name))
    print(
        f"| reprocess {name} | {wall:.1f} | {cpu:.1f} | {rss:.0f} / {tree_rss(name):.0f} | {vec} | {vec / wall:,.0f} | {lm:.1f}/{lx:.1f} |"
    )
vec8 = rows["jobs2"][3]
print(f"| nccopy L1 (I/O floor) | {fw:.1f} | {fcpu:.1f} | {frss:.0f} | {vec8} | {vec8 / fw:,.0f} | {fl[0]:.1f}/{fl[1]:.1f} |")
print()
print("per stage (summed over instruments), vectors/s of the L1 vectors processed:")
print()
print("| run | offsets s | l2pre s | tables s | l2 s | offsets v/s | l2pre v/s | tables v/s | l2 v/s |")
print("|---|---|---|---|---|---|---|---|---|")
for name, (r, wall, rss, vec, _) in rows.items():
    st = {k: sum(i["times"][k] for i in r["instruments"]) for k in ["offsets_s", "l2pre_s", "tables_s", "l2_s"]}
    # L2 is made from AFG alone.
    vl2 = sum(i["vectors"] for i in r["instruments"] if i["instrument"] == "afg")
    per = [vec / st["offsets_s"], vec / st["l2pre_s"], vec / st["tables_s"], vl2 / max(st["l2_s"], 1e-9)]
    print(
        f"| {name} | {st['offsets_s']:.1f} | {st['l2pre_s']:.1f} | {st['tables_s']:.1f} | {st['l2_s']:.1f} | "
        + " | ".join(f"{x:,.0f}" for x in per)
        + " |"
    )
print()
j1, j2, d4 = rows["jobs1"], rows["jobs2"], rows["days4"]
speed = j1[1] / j2[1]
ratio = j2[1] / fw
print(f"end-to-end (2 threads) / I/O floor: {ratio:.2f} (goal <= 1.5): {'met' if ratio <= 1.5 else 'NOT met'}")
print(f"speed-up 2 threads / 1 thread: {speed:.2f} (goal >= 1.8): {'met' if speed >= 1.8 else 'NOT met'}")
print(
    f"peak RSS 8 days {j2[2]:.0f} MiB (all processes {j2[4]:.0f}), 4 days {d4[2]:.0f} MiB "
    f"(all processes {d4[4]:.0f}) (goal: 8 days no larger): "
    + ("met" if j2[2] <= d4[2] * 1.05 else "NOT met")
    + " (largest process, 5 % allowance for allocator noise)"
)
print(f"bytes: L1 copy {fbytes / 2**20:.0f} MiB, products of the 8-day run {int((work / 'jobs2.bytes').read_text()) / 2**20:.0f} MiB")
if (work / "nccopy_products.time").exists():
    pw, _, pcpu = gnu_time("nccopy_products")
    pbytes = int((work / "nccopy_products.bytes").read_text())
    print(
        f"for scale: nccopy of the 8-day run's L2pre/L2 products ({pbytes / 2**20:.0f} MiB) took {pw:.1f} s "
        f"({pcpu:.1f} CPU s); L1 + products copied: {fw + pw:.1f} s, the 2-thread run / that: {j2[1] / (fw + pw):.2f}"
    )
errs = [e for r in (j1[0], j2[0], d4[0]) for e in r["errors"]]
if errs:
    print("errors:", errs)
