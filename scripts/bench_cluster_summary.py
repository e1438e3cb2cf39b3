#!/usr/bin/env python3
"""make bench-cluster's numbers (scripts/bench-cluster.sh).

  bench_cluster_summary.py run DIR CPUS FORMATS FILES   one run's figures as JSON
  bench_cluster_summary.py table RESULT.json...         the tables of docs/cluster.md

A run's figures come from what the run left: the tasks' fragments (CPU-s, wall,
peak RSS of each work task), the shards' parts (merge and reconcile tasks), the run
report (the fold), the screening results, Slurm's job completion log (start and
end of every array element, 1 s resolution), the scripts (--time, --mem), and
/usr/bin/time of `fgmcal slurm submit --wait` and of `fgmcal plan`.
"""
import datetime as dt
import glob
import json
import os
import re
import sqlite3
import statistics
import sys

CHAIN = ["screen", "offsets", "fits", "tables", "products", "merge-products", "reconcile", "fold"]


def usage_file(p):
    wall, user, sys_, kb = open(p).read().split()[-4:]
    return {"wall_s": float(wall), "cpu_s": float(user) + float(sys_), "peak_mib": int(kb) / 1024}


def jobcomp(p):
    """Array elements by job name: (start, end) in s."""
    out = {}
    for line in open(p):
        f = dict(x.split("=", 1) for x in line.split() if "=" in x)
        name = f.get("Name", "")
        m = re.match(r"fgmcal-(?:[0-9a-f]{12}-)?(.*)$", name)
        if not m:
            continue
        job = m.group(1)
        if job.startswith("screen-"):
            job = "screen"
        elif job.startswith("plan-"):
            job = "plan"
        t = lambda k: dt.datetime.fromisoformat(f[k]).timestamp()
        out.setdefault(job, []).append((t("StartTime"), t("EndTime"), f.get("JobState")))
    return out


def run(d, cpus, formats, files, archive, ref):
    run_dir = [p for p in glob.glob(f"{d}/out/slurm/*/plan.json")][0].rsplit("/", 1)[0]
    plan = json.load(open(f"{run_dir}/plan.json"))
    report = json.load(open(f"{run_dir}/report.json"))
    tasks = plan["tasks"]
    stages = {}
    for t in tasks:
        s = t["stage"] if t["stage"] != "merge" else "merge-" + t["merges"]
        x = stages.setdefault(s, {"tasks": 0, "cpu_s": 0.0, "max_cpu_s": 0.0, "max_wall_s": 0.0,
                                  "max_rss_mib": 0.0, "est_max_cpu_s": 0.0, "entries": 0})
        x["tasks"] += 1
        x["est_max_cpu_s"] = max(x["est_max_cpu_s"], t["cost"]["cpu_s"])
        if t["stage"] in ("offsets", "fits", "tables", "products"):
            f = json.load(open(f"{run_dir}/fragments/{t['id']}.json"))
            r = f["report"]
            c, w = r.get("cpu_s", 0.0), r["seconds"]
            x["max_rss_mib"] = max(x["max_rss_mib"], r.get("max_rss_mib", 0.0))
            x["entries"] += len(f["entries"])
        elif t["stage"] in ("merge", "reconcile"):
            con = sqlite3.connect(f"file:{run_dir}/shards/{t['id']}.sqlite?mode=ro", uri=True)
            part = json.loads(con.execute("SELECT value FROM shard_meta WHERE key='part'").fetchone()[0])
            c, w = part["cpu_s"], part["seconds"]
            x["entries"] += con.execute("SELECT COUNT(*) FROM products").fetchone()[0]
            con.close()
        else:
            c = w = report["total_s"]
        x["cpu_s"] += c
        x["max_cpu_s"] = max(x["max_cpu_s"], c)
        x["max_wall_s"] = max(x["max_wall_s"], w)
    # Screening tasks.
    screen = {"tasks": 0, "cpu_s": 0.0, "max_cpu_s": 0.0, "max_wall_s": 0.0}
    for p in glob.glob(f"{d}/out/slurm/screen/*/results/*.json"):
        r = json.load(open(p))
        screen["tasks"] += 1
        screen["cpu_s"] += r.get("cpu_s", 0.0)
        screen["max_cpu_s"] = max(screen["max_cpu_s"], r.get("cpu_s", 0.0))
        screen["max_wall_s"] = max(screen["max_wall_s"], r.get("seconds", 0.0))
    stages["screen"] = screen
    # Scripts: elements, --time, --mem.
    for p in glob.glob(f"{run_dir}/*.sbatch") + glob.glob(f"{d}/out/slurm/screen/*/screen.sbatch"):
        name = os.path.basename(p)[:-7]
        text = open(p).read()
        arr = re.search(r"^#SBATCH --array=([0-9,-]+)", text, re.M).group(1)
        n = sum(int(b) - int(a) + 1 if b else 1 for a, _, b in (r.partition("-") for r in arr.split(",")))
        x = stages.setdefault(name, {})
        x["elements"] = n
        x["time"] = re.search(r"^#SBATCH --time=(\S+)", text, re.M).group(1)
        x["mem"] = re.search(r"^#SBATCH --mem=(\S+)", text, re.M).group(1)
    # Slurm's view: each job's span and its longest element.
    jc = jobcomp(f"{d}/jobcomp.txt")
    t_first = min(s for v in jc.values() for s, _, _ in v)
    t_last = max(e for v in jc.values() for _, e, _ in v)
    for name, v in jc.items():
        x = stages.setdefault(name, {})
        x["span_s"] = max(e for _, e, _ in v) - min(s for s, _, _ in v)
        x["start_s"] = min(s for s, _, _ in v) - t_first
        x["end_s"] = max(e for _, e, _ in v) - t_first
        x["longest_element_s"] = max(e - s for s, e, _ in v)
        x["states"] = sorted(set(st for _, _, st in v))
    vectors = sum(i["vectors"] for i in report["instruments"])
    # Products CPU by instrument kind (AFG writes L2pre and L2, DFG L2pre alone).
    kinds = {}
    for t in tasks:
        if t["stage"] != "products":
            continue
        ip = plan["instruments"][t["instrument"]]
        r = json.load(open(f"{run_dir}/fragments/{t['id']}.json"))["report"]
        k = kinds.setdefault(ip["instrument"], {"cpu_s": 0.0, "vectors": 0, "days": 0})
        k["cpu_s"] += r.get("cpu_s", 0.0)
        k["vectors"] += t["cost"]["vectors"]
        k["days"] += len(r["products"].get("l2pre", []))
    work = [s for s in stages if s not in ("screen",)]
    total_cpu = sum(stages[s].get("cpu_s", 0.0) for s in stages)
    crit_cpu = sum(stages.get(s, {}).get("max_cpu_s", 0.0) for s in CHAIN)
    crit_wall = sum(stages.get(s, {}).get("longest_element_s", 0) for s in CHAIN)
    return {
        "bench": "run", "archive": archive, "cpus": int(cpus), "formats": formats, "files_identical": int(files),
        "reference": usage_file(f"{ref}/time.txt"), "products_by_instrument": kinds,
        "vectors": vectors, "l1_files": sum(len(i["days"]) for i in plan["instruments"]),
        "submit": usage_file(f"{d}/submit-time.txt"), "plan": usage_file(f"{d}/plan-time.txt"),
        "plan_bytes": os.path.getsize(f"{run_dir}/plan.json"),
        "slurm_span_s": t_last - t_first, "total_cpu_s": total_cpu,
        "critical_path_cpu_s": crit_cpu, "critical_path_wall_s": crit_wall,
        "stages": stages, "work": work,
    }


def table(paths):
    runs = [json.load(open(p)) for p in paths]
    rows = [r for r in runs if r["bench"] == "run"]
    merges = sorted((r for r in runs if r["bench"] == "merge"), key=lambda r: r["records"])
    order = ["screen", "offsets", "fits", "tables", "products", "merge-offsets", "merge-fits",
             "merge-tables", "merge-products", "reconcile", "fold"]
    by = {}
    for r in rows:
        by.setdefault((r["archive"], r["formats"], r["cpus"]), []).append(r)
    print("## Runs (medians over repeats)\n")
    print("| archive | formats | CPUs | runs | vectors | tasks | total CPU-s | CPU-µs/vector | reprocess --jobs 2 wall s (CPU-s) | critical path CPU-s | critical path wall s | Slurm span s | submit --wait wall s | plan wall s (CPU-s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    med = lambda v: statistics.median(v)
    for (a, f, c), rs in sorted(by.items(), key=lambda k: (k[0][0], k[0][1], -k[0][2])):
        ntasks = sum(rs[0]["stages"][s].get("tasks", 0) for s in order if s in rs[0]["stages"])
        cpu = med([r["total_cpu_s"] for r in rs])
        ref = rs[0]["reference"]
        print(f"| {a} | {f} | {c} | {len(rs)} | {rs[0]['vectors']} | {ntasks} | {cpu:.0f} | {cpu / rs[0]['vectors'] * 1e6:.2f} "
              f"| {ref['wall_s']:.0f} ({ref['cpu_s']:.0f}) "
              f"| {med([r['critical_path_cpu_s'] for r in rs]):.1f} | {med([r['critical_path_wall_s'] for r in rs]):.0f} "
              f"| {med([r['slurm_span_s'] for r in rs]):.0f} | {med([r['submit']['wall_s'] for r in rs]):.0f} "
              f"| {med([r['plan']['wall_s'] for r in rs]):.1f} ({med([r['plan']['cpu_s'] for r in rs]):.1f}) |")
    for (a, f, c), rs in sorted(by.items(), key=lambda k: (k[0][0], k[0][1], -k[0][2])):
        if c != max(k[2] for k in by if k[:2] == (a, f)):
            continue
        r = rs[0]
        print(f"\n## Stages: {a} archive, {f}, {c} CPUs advertised (run 1 of {len(rs)})\n")
        print("| job | tasks | elements | CPU-s | largest task CPU-s (model) | longest task wall s | peak RSS MiB | --time | --mem | span s | start–end s |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for s in order:
            x = r["stages"].get(s)
            if not x:
                continue
            print(f"| {s} | {x.get('tasks', '')} | {x.get('elements', '')} | {x.get('cpu_s', 0):.1f} "
                  f"| {x.get('max_cpu_s', 0):.2f} ({x.get('est_max_cpu_s', 0):.2f}) | {x.get('max_wall_s', 0):.2f} "
                  f"| {x.get('max_rss_mib', 0):.0f} | {x.get('time', '')} | {x.get('mem', '')} "
                  f"| {x.get('span_s', '')} | {x.get('start_s', '')}–{x.get('end_s', '')} |")
        for k, v in sorted(r["products_by_instrument"].items()):
            print(f"\nproducts of {k}: {v['cpu_s']:.1f} CPU-s for {v['vectors']} vectors, {v['days']} instrument-days: "
                  f"{v['cpu_s'] / max(v['vectors'], 1) * 1e6:.2f} µs/vector, {v['cpu_s'] / max(v['days'], 1):.2f} CPU-s/instrument-day")
    if merges:
        print("\n## Merge of simulated fragment records\n")
        print("| records (+ table entries) | days | merge tasks | largest merge task s | merge CPU-s | reconcile tasks | largest reconcile s | reconcile CPU-s | fold s | catalogue MB | old single merge s |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for m in merges:
            old = m.get("old_merge", {}).get("wall_s")
            print(f"| {m['records']} (+{m['table_entries']}) | {m['days']} | {m['merge_tasks']['n']} | {m['merge_tasks']['max_s']:.2f} "
                  f"| {m['merge_tasks']['cpu_s']:.1f} | {m['reconcile_tasks']['n']} | {m['reconcile_tasks']['max_s']:.2f} "
                  f"| {m['reconcile_tasks']['cpu_s']:.1f} | {m['fold']['wall_s']:.2f} | {m['catalogue_bytes'] / 1e6:.0f} "
                  f"| {'' if old is None else f'{old:.1f}'} |")
        m = merges[-1]
        print(f"\nplan of {m['days']} days: {sum(m['tasks'].values())} tasks, cut in {m['plan']['cut_s']:.2f} s, "
              f"{m['plan']['bytes'] / 1e6:.1f} MB, read in {m['plan']['read_s']:.2f} s")
        print("\n| job | tasks | elements | per element | largest element CPU-s | --time | --mem |")
        print("|---|---|---|---|---|---|---|")
        for j in m["jobs_at_1000"]:
            print(f"| {j['job']} | {j['tasks']} | {j['elements']} | {j['group']} | {j['largest_element_cpu_s']:.0f} | {j['time']} | {j['mem_mib']}M |")


if __name__ == "__main__":
    if sys.argv[1] == "run":
        print(json.dumps(run(*sys.argv[2:8])))
    else:
        table(sys.argv[2:])
